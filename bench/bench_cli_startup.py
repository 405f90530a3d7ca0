"""Benchmark: start-up of the ``psp`` command line against a bare ``python -c pass``.

Each case is a whole process, run the same number of times in an interleaved order (one of
each case per round, so load on the machine falls on all of them alike):

* ``python -c pass``: the interpreter's own start-up, the floor;
* ``python -m psp_opt.cli --help`` and ``python -m psp_opt.cli plan --help``: building the
  parser of every command (no numpy, scipy, casadi, Drake or matplotlib is imported);
* ``psp --help``: the console-script entry point (``.venv/bin/psp``), when installed;
* ``python -m psp_opt.cli plan --terrain circular --steps 25``: a whole 25-step plan
  written to a temporary file (it imports numpy and the planner's scipy).

Prints the median and minimum wall time (ms) of each case and its ratio to ``python -c pass``
(medians). Run::

    .venv/bin/python bench/bench_cli_startup.py             # 15 rounds
    .venv/bin/python bench/bench_cli_startup.py --rounds 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def cases(tmp: Path) -> dict[str, list[str]]:
    """Name -> argv of every process measured."""
    py = sys.executable
    out = {
        "python -c pass": [py, "-c", "pass"],
        "python -m psp_opt.cli --help": [py, "-m", "psp_opt.cli", "--help"],
        "python -m psp_opt.cli plan --help": [py, "-m", "psp_opt.cli", "plan", "--help"],
    }
    entry = Path(py).with_name("psp")
    if entry.exists():
        out["psp --help"] = [str(entry), "--help"]
    out["python -m psp_opt.cli plan (25 steps)"] = [
        py,
        *("-m", "psp_opt.cli", "plan", "--terrain", "circular", "--steps", "25"),
        *("--out", str(tmp / "plan.json")),
    ]
    return out


def wall_seconds(argv: list[str]) -> float:
    """Wall time (s) of one run of ``argv`` from start to exit; raises if it fails."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    """Measure every case for ``--rounds`` rounds and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15, help="runs of each case (default 15)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        runs = cases(Path(tmp))
        for argv in runs.values():  # warm the file cache (and the bytecode) once
            wall_seconds(argv)
        times: dict[str, list[float]] = {name: [] for name in runs}
        for _ in range(args.rounds):
            for name, argv in runs.items():
                times[name].append(wall_seconds(argv))
    base = statistics.median(times["python -c pass"])
    print(f"{args.rounds} rounds, {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    print(f"{'case':44s} {'median ms':>10s} {'min ms':>8s} {'/ pass':>7s}")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:44s} {med * 1e3:10.1f} {min(ts) * 1e3:8.1f} {med / base:7.2f}")


if __name__ == "__main__":
    main()
