"""Benchmark: start-up of the ``psp`` command line, and a whole ``psp plan``, against the floors.

Each case is a whole process, run the same number of times in an interleaved order (one of
each case per round, so load on the machine falls on all of them alike):

* ``python -c pass``: the interpreter's own start-up, the floor;
* ``python -c "import numpy"``: the floor of any command that computes (every plan is numpy
  arrays), also with ``OPENBLAS_NUM_THREADS=1``, the single BLAS thread ``psp plan`` asks
  for (:func:`psp_opt.cli.plan.single_threaded_blas`);
* ``python -m psp_opt.cli --help`` and ``python -m psp_opt.cli plan --help``: building the
  parser of every command (no numpy, scipy, casadi, Drake or matplotlib is imported);
* ``psp --help``: the console-script entry point (``.venv/bin/psp``), when installed;
* ``python -m psp_opt.cli plan --terrain circular --steps 25``: a whole 25-step plan
  written to a temporary file (it imports numpy, not scipy, casadi, Drake or matplotlib).

The processes run as an installed package does: with byte code cached (the environment's
``PYTHONDONTWRITEBYTECODE`` is dropped and ``PYTHONPYCACHEPREFIX`` points into a temporary
folder, which the warm-up round fills), so no case compiles the package's sources.

Prints, for each case, the median and minimum wall time (ms), the median CPU time
(user + system, ms: what the process itself used, less sensitive to other processes on a
shared machine than the wall time) and the ratios of the medians to ``python -c pass`` and
to ``import numpy``; while it runs, one line a round (each case's wall time in that
round). Run::

    .venv/bin/python bench/bench_cli_startup.py             # 15 rounds
    .venv/bin/python bench/bench_cli_startup.py --rounds 5
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PASS = "python -c pass"
NUMPY = 'python -c "import numpy"'
NUMPY_1 = 'python -c "import numpy", 1 BLAS thread'
PLAN = "python -m psp_opt.cli plan (25 steps)"


def cases(tmp: Path) -> dict[str, list[str]]:
    """Name -> argv of every process measured."""
    py = sys.executable
    out = {
        PASS: [py, "-c", "pass"],
        NUMPY: [py, "-c", "import numpy"],
        NUMPY_1: ["env", "OPENBLAS_NUM_THREADS=1", py, "-c", "import numpy"],
        "python -m psp_opt.cli --help": [py, "-m", "psp_opt.cli", "--help"],
        "python -m psp_opt.cli plan --help": [py, "-m", "psp_opt.cli", "plan", "--help"],
    }
    entry = Path(py).with_name("psp")
    if entry.exists():
        out["psp --help"] = [str(entry), "--help"]
    out[PLAN] = [
        py,
        *("-m", "psp_opt.cli", "plan", "--terrain", "circular", "--steps", "25"),
        *("--out", str(tmp / "plan.json")),
    ]
    return out


def environment(tmp: Path) -> dict[str, str]:
    """The processes' environment: byte code cached under ``tmp`` (see the module text)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    return env


def run_seconds(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one run of ``argv`` (cpu: the child's user + system time);
    raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    """Measure every case for ``--rounds`` rounds and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15, help="runs of each case (default 15)")
    args = ap.parse_args()
    print(
        f"{args.rounds} rounds, {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
        f"load average {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    with tempfile.TemporaryDirectory() as tmp:
        runs = cases(Path(tmp))
        env = environment(Path(tmp))
        for argv in runs.values():  # warm the file cache and the byte code once
            run_seconds(argv, env)
        walls: dict[str, list[float]] = {name: [] for name in runs}
        cpus: dict[str, list[float]] = {name: [] for name in runs}
        for i in range(args.rounds):
            for name, argv in runs.items():
                wall, cpu = run_seconds(argv, env)
                walls[name].append(wall)
                cpus[name].append(cpu)
            line = " ".join(f"{w[-1] * 1e3:.0f}" for w in walls.values())
            print(f"round {i + 1}/{args.rounds}: wall ms {line}", flush=True)
    print(
        f"{'case':44s} {'wall ms':>8s} {'min':>6s} {'cpu ms':>7s} "
        f"{'/ pass':>7s} {'/ numpy':>8s} (wall; cpu)"
    )
    base = {k: (statistics.median(walls[k]), statistics.median(cpus[k])) for k in (PASS, NUMPY)}
    for name in runs:
        wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
        ratios = [f"{wall / base[k][0]:.2f}; {cpu / base[k][1]:.2f}" for k in (PASS, NUMPY)]
        print(
            f"{name:44s} {wall * 1e3:8.1f} {min(walls[name]) * 1e3:6.1f} {cpu * 1e3:7.1f} "
            f"{ratios[0]:>11s} {ratios[1]:>11s}",
            flush=True,
        )
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
