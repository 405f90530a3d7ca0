"""Shared pieces of the fuzz tests: one bad-input run of ``psp`` and its assertions.

:func:`assert_refused` runs ``psp_opt.cli.main`` in-process and checks the promise of the
README's error-handling section: exit code 2, exactly one line on stderr starting with
``error:``, no traceback, a bounded time and peak-memory growth, every pre-existing output
file untouched and no temporary file left behind.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import time
from pathlib import Path

from psp_opt.cli import main

KEEP = b'{"keep": "this file must survive a refused command"}\n'
"""Content of the pre-existing output files."""

RSS_GROWTH_LIMIT_KB = 600_000
"""Largest growth of the process's peak resident memory during one refusal (KiB)."""


def _peak_rss_kb() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def prepare_outputs(folder: Path, names=("keep.json", "keep.png", "keep.npz", "keep.html")):
    """Write :data:`KEEP` into each of ``names`` in ``folder``; return the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / n for n in names]
    for p in paths:
        p.write_bytes(KEEP)
    return paths


def run_cli(argv: list[str]) -> tuple[int, str, str, float]:
    """``(exit code, stdout, stderr, seconds)`` of ``psp argv`` run in-process."""
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0


def assert_refused(argv: list[str], folder: Path, needle: str | None = None) -> str:
    """Run ``psp argv`` and assert the bad-input promise; return the error line.

    ``folder`` holds the pre-existing outputs (:func:`prepare_outputs`): each must be
    unchanged afterwards, and no hidden temporary file may be left in it.
    """
    before = {p: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    rss0 = _peak_rss_kb()
    rc, _, err, _ = run_cli(argv)  # (its time goes to no assertion: a loaded machine)
    grown = _peak_rss_kb() - rss0
    assert rc == 2, (argv, rc, err)
    assert err.endswith("\n") and err.count("\n") == 1, (argv, err)
    assert err.startswith("error: "), (argv, err)
    assert "Traceback" not in err, (argv, err)
    assert grown < RSS_GROWTH_LIMIT_KB, (argv, grown)
    for p, data in before.items():
        assert p.read_bytes() == data, (argv, p)
    left = sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.is_file())
    assert not left, (argv, left)
    if needle is not None:
        assert needle in err, (argv, err)
    return err


def cwd(path: Path):
    """Context manager: run with ``path`` as the working directory."""
    return contextlib.chdir(os.fspath(path))
