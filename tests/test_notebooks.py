"""The example notebooks: valid nbformat v4, up to date with their generator, and runnable.

Each notebook's code cells run in order in a fresh namespace (no Jupyter kernel): IPython
magics (lines starting with ``%`` or ``!``) are dropped, matplotlib uses Agg, and the
working directory is a temporary one. A cell's last expression is evaluated like Jupyter
displays it; the figures displayed or left open are drawn. Each notebook must produce a
figure and pass one check on a number it computes.
"""

from __future__ import annotations

import ast
import importlib.util
import io
import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


def _check_01(ns: dict) -> None:
    assert ns["max_error"] < 1e-8
    assert ns["pivot_error"] < 1e-8


def _check_02(ns: dict) -> None:
    dh = np.abs(ns["dh_100"])
    assert dh.size == 99 and dh.min() >= 0.1 and dh.max() <= 0.3
    assert all(len(p.steps) == 25 for p in ns["plans"].values())


def _check_03(ns: dict) -> None:
    assert ns["max_friction_angle_deg"] < 45.0
    v = ns["v_sagittal"]
    assert v.max() > 0.3 and v.min() < -0.3


def _check_04(ns: dict) -> None:
    assert [r.recovered for r in ns["recoveries"]] == [True, True]
    assert ns["recoveries"][0].sigma[0] > 0 > ns["recoveries"][1].sigma[0]
    assert ns["sigma0_max_mismatch"] < 1e-12
    assert not ns["big"].recovered


def _check_05(ns: dict) -> None:
    small, big = ns["small"], ns["big"]
    # the DP alone: no second stage, no foot moved along the heading, sigma back in B(eps)
    assert small.replaced_steps == ()
    assert not [e for e in small.events if e["kind"] in ("outside_R", "replaced")]
    assert np.abs(ns["small_sag"]).max() < 1e-9
    assert abs(ns["small_sigma"]) <= small.epsilon
    # Eq. (16): at least one foot re-placed forward, and the run stops nearly at rest
    assert len(big.replaced_steps) >= 1 and ns["big_sag"].max() > 0.05
    assert ns["big_final_speed"] < 0.15 and ns["big_final_distance"] < 0.05
    # the lateral push moves feet across the heading
    assert np.abs(ns["lateral_lat"]).max() > 0.05
    assert all(r.dv_replacement >= r.dv_first_stage for r in ns["rows"])
    assert len(ns["pieces"]) == 2


def _check_06(ns: dict) -> None:
    from psp_opt.planning import check_plan_limits

    summary = ns["summary"]
    assert summary["objective"] <= summary["warm_start_objective"]
    check_plan_limits(ns["optimised"])
    assert len(ns["sigma_optimised"]) == ns["N_STEPS"] - 1
    # the robustness term lifts the smallest recoverable push above the heuristic plan's
    assert ns["dv_optimised"].min() > ns["dv_heuristic"].min()
    assert ns["dv_optimised"].min() > ns["dv_no_robustness"].min()
    assert ns["collocation"].success


CHECKS = {
    "01_pendulum_and_manifolds.ipynb": _check_01,
    "02_rough_terrain_walking.ipynb": _check_02,
    "03_circular_walking.ipynb": _check_03,
    "04_dp_recovery.ipynb": _check_04,
    "05_push_recovery.ipynb": _check_05,
    "06_keyframe_optimisation.ipynb": _check_06,
}


def _load_builder():
    spec = importlib.util.spec_from_file_location(
        "build_notebooks", NOTEBOOK_DIR / "build_notebooks.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _source(cell: dict) -> str:
    src = cell["source"]
    return "".join(src) if isinstance(src, list) else src


def _strip_magics(code: str) -> str:
    return "\n".join(
        "" if line.lstrip().startswith(("%", "!")) else line for line in code.splitlines()
    )


def _run_cell(code: str, ns: dict, filename: str):
    """Execute ``code`` in ``ns``; return the value of a trailing expression (or None)."""
    tree = ast.parse(code, filename)
    last = None
    if tree.body and isinstance(tree.body[-1], ast.Expr):
        last = ast.Expression(tree.body.pop().value)
    exec(compile(tree, filename, "exec"), ns)
    return eval(compile(last, filename, "eval"), ns) if last is not None else None


def _figures_in(value) -> list[Figure]:
    if isinstance(value, Figure):
        return [value]
    if isinstance(value, list | tuple):
        return [f for v in value for f in _figures_in(v)]
    return []


def test_the_notebooks_are_the_ones_the_generator_writes():
    builder = _load_builder()
    assert sorted(builder.NOTEBOOKS) == [p.name for p in NOTEBOOKS] == sorted(CHECKS)
    for path in NOTEBOOKS:
        assert path.read_text(encoding="utf-8") == builder.render(builder.NOTEBOOKS[path.name]), (
            f"{path.name} is stale: run .venv/bin/python notebooks/build_notebooks.py"
        )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_valid_nbformat_v4(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb["nbformat"] == 4 and nb["nbformat_minor"] >= 0
    assert nb["metadata"]["kernelspec"]["language"] == "python"
    ids = [c.get("id") for c in nb["cells"]]
    assert len(set(ids)) == len(ids)
    kinds = {c["cell_type"] for c in nb["cells"]}
    assert kinds == {"markdown", "code"}
    assert nb["cells"][0]["cell_type"] == "markdown"
    for cell in nb["cells"]:
        assert isinstance(cell["metadata"], dict) and isinstance(cell["source"], list)
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None
            ast.parse(_strip_magics(_source(cell)))
        else:
            assert set(cell) == {"cell_type", "id", "metadata", "source"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_draws(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plt.close("all")
    nb = json.loads(path.read_text(encoding="utf-8"))
    ns: dict = {"__name__": "__main__"}
    shown: list[Figure] = []
    for i, cell in enumerate(c for c in nb["cells"] if c["cell_type"] == "code"):
        value = _run_cell(_strip_magics(_source(cell)), ns, f"{path.name}[code {i}]")
        shown.extend(_figures_in(value))
    figures = {id(f): f for f in shown + [plt.figure(n) for n in plt.get_fignums()]}
    assert figures, f"{path.name} produced no matplotlib figure"
    for fig in figures.values():  # what Jupyter's display would do
        fig.savefig(io.BytesIO(), format="png", dpi=30)
    plt.close("all")
    CHECKS[path.name](ns)
