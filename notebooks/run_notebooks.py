"""Run the example notebooks from their percent scripts and write them with their outputs.

Each notebook ``NN_name.ipynb`` is paired (jupytext, ``jupytext.toml``) with the percent
script ``NN_name.py``, its plain-text source. This script reads the script, runs it in a
fresh Jupyter kernel and writes the ``.ipynb`` with every output, so the notebooks read on a
code host without being run::

    .venv/bin/python notebooks/run_notebooks.py            # all of them
    .venv/bin/python notebooks/run_notebooks.py 04 06      # those whose names start so

``tests/test_notebooks.py`` runs them the same way (:func:`execute`).
"""

from __future__ import annotations

import base64
import io
import sys
import tempfile
from pathlib import Path

import jupytext
import nbformat
from nbclient import NotebookClient
from PIL import Image

HERE = Path(__file__).resolve().parent
KERNEL = "python3"
TIMEOUT_S = 600
PNG_COLOURS = 256


def sources() -> list[Path]:
    """The percent scripts of the notebooks, in order."""
    return sorted(HERE.glob("[0-9][0-9]_*.py"))


def read_source(script: Path) -> nbformat.NotebookNode:
    """The notebook of a percent script (code cells not run)."""
    return jupytext.read(script, fmt="py:percent")


def execute(nb: nbformat.NotebookNode, cwd: Path) -> nbformat.NotebookNode:
    """Run every cell of ``nb`` in a new kernel started in ``cwd``; ``nb`` gets the outputs.

    A failing cell raises ``nbclient.exceptions.CellExecutionError`` with its traceback.
    """
    nb.metadata["kernelspec"] = {
        "display_name": "Python 3",
        "language": "python",
        "name": KERNEL,
    }
    client = NotebookClient(
        nb,
        kernel_name=KERNEL,
        timeout=TIMEOUT_S,
        resources={"metadata": {"path": str(cwd)}},
    )
    client.execute()
    return nb


def palette_png(b64: str) -> str:
    """A base64 PNG re-encoded with a palette of at most ``PNG_COLOURS`` colours.

    Matplotlib writes antialiased RGBA images; a palette without dithering looks the same
    and is about three times smaller, which keeps the committed notebooks small.
    """
    image = Image.open(io.BytesIO(base64.b64decode(b64))).convert("RGB")
    image = image.quantize(PNG_COLOURS, Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    return base64.b64encode(out.getvalue()).decode("ascii")


def shrink_figures(nb: nbformat.NotebookNode) -> None:
    """Re-encode every PNG output of ``nb`` with :func:`palette_png`."""
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "image/png" in data:
                data["image/png"] = palette_png(data["image/png"])


def refresh(script: Path) -> Path:
    """Run ``script`` and write its paired ``.ipynb`` with the outputs; returns its path."""
    nb = read_source(script)
    with tempfile.TemporaryDirectory() as cwd:
        execute(nb, Path(cwd))
    shrink_figures(nb)
    target = script.with_suffix(".ipynb")
    jupytext.write(nb, target, fmt="ipynb")
    return target


def main(prefixes: list[str]) -> None:
    for script in sources():
        if not prefixes or script.name.startswith(tuple(prefixes)):
            print(refresh(script), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
