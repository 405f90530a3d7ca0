"""The example notebooks: committed with their outputs, paired with their percent scripts,
and run in a real Jupyter kernel.

Each ``notebooks/NN_name.ipynb`` is the output of ``notebooks/run_notebooks.py`` on its
paired percent script ``NN_name.py`` (jupytext). The committed ``.ipynb`` must hold the
script's cells, every code cell run, no error and every figure shown once at a modest
size. Each script is then run here in a new kernel (``run_notebooks.execute``), as
Jupyter would, followed by one cell that checks a number the notebook computed
(``tests/notebook_checks.py``).
"""

from __future__ import annotations

import base64
import hashlib
import importlib.util
import io
import re
import struct
from pathlib import Path

import nbformat
import pytest
from nbclient.exceptions import CellExecutionError
from notebook_checks import CHECKS

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
TESTS_DIR = Path(__file__).resolve().parent
MAX_PNG_WIDTH_PX = 1400
MAX_NOTEBOOK_BYTES = 600_000
ANSI_COLOUR = re.compile(r"\x1b\[[0-9;]*m")


def _load_runner():
    spec = importlib.util.spec_from_file_location(
        "run_notebooks", NOTEBOOK_DIR / "run_notebooks.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RUNNER = _load_runner()
SCRIPTS = RUNNER.sources()


def _cells(nb) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source) for c in nb.cells]


def _png_size(b64: str) -> tuple[int, int]:
    """(width, height) of a base64 PNG, from its IHDR chunk."""
    raw = base64.b64decode(b64)
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", raw[16:24])


def _figures(cell) -> list[str]:
    return [
        o["data"]["image/png"] for o in cell.get("outputs", []) if "image/png" in o.get("data", {})
    ]


def _check_outputs(nb, name: str) -> int:
    """No errors, and each figure shown once per cell; returns the number of figures."""
    n_figures = 0
    for i, cell in enumerate(c for c in nb.cells if c.cell_type == "code"):
        errors = [o for o in cell.outputs if o["output_type"] == "error"]
        assert not errors, f"{name} code cell {i}: {errors[0].get('ename')}"
        pngs = _figures(cell)
        digests = [hashlib.sha1(p.encode()).hexdigest() for p in pngs]
        assert len(set(digests)) == len(digests), f"{name} code cell {i} shows a figure twice"
        for o in cell.outputs:
            text = o.get("data", {}).get("text/plain", "")
            assert not ("<Figure size" in text and "image/png" not in o["data"]), (
                f"{name} code cell {i} prints a figure's repr instead of drawing it"
            )
        n_figures += len(pngs)
    assert n_figures, f"{name} shows no figure"
    return n_figures


def test_every_notebook_has_its_script_and_a_check():
    ipynbs = sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.ipynb"))
    assert [p.stem for p in SCRIPTS] == [p.stem for p in ipynbs]
    assert sorted(p.name[:2] for p in SCRIPTS) == sorted(CHECKS)
    assert not (NOTEBOOK_DIR / "build_notebooks.py").exists()


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_committed_notebook_is_its_script_run(script):
    path = script.with_suffix(".ipynb")
    assert path.stat().st_size <= MAX_NOTEBOOK_BYTES, f"{path.name}: {path.stat().st_size} B"
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata["kernelspec"]["language"] == "python"
    assert nb.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    assert nb.cells[0].cell_type == "markdown"
    assert _cells(nb) == _cells(RUNNER.read_source(script)), (
        f"{path.name} is stale: run .venv/bin/python notebooks/run_notebooks.py {script.name[:2]}"
    )
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), (
        f"{path.name} was not run top to bottom in one kernel"
    )
    _check_outputs(nb, path.name)
    for cell in code:
        for png in _figures(cell):
            width, _ = _png_size(png)
            assert width <= MAX_PNG_WIDTH_PX, f"{path.name}: a {width} px wide figure"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_notebook_runs_in_a_kernel_and_draws(script, tmp_path):
    nb = RUNNER.read_source(script)
    check = (
        f"import sys\nsys.path.insert(0, {str(TESTS_DIR)!r})\n"
        f"import notebook_checks\nnotebook_checks.check({script.stem!r}, globals())"
    )
    nb.cells.append(nbformat.v4.new_code_cell(check))
    try:
        RUNNER.execute(nb, tmp_path)
    except CellExecutionError as e:  # the cell's traceback, without terminal colours
        pytest.fail(f"{script.name}: {ANSI_COLOUR.sub('', str(e))}", pytrace=False)
    _check_outputs(nb, script.name)
    out = "".join(o.get("text", "") for o in nb.cells[-1].outputs)
    out += "".join(o.get("data", {}).get("text/plain", "") for o in nb.cells[-1].outputs)
    assert f"{script.stem}: checked" in out


def test_png_size_reads_the_header():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    buf = io.BytesIO()
    Figure(figsize=(3, 2), dpi=50).savefig(buf, format="png")
    assert _png_size(base64.b64encode(buf.getvalue()).decode()) == (150, 100)
