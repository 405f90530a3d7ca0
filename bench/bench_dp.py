"""Benchmark of the recovery DP: optimised vs plain reference, and policy lookup.

Run:  .venv/bin/python bench/bench_dp.py [--repeat 3]

Measures in one run, side by side, the Table I DP build (21 x 21 controls) and a
101 x 101 control grid with :func:`psp_opt.control.solve_dp_tables` and with the plain
per-state reference :func:`bench.dp_reference.solve_dp_reference`, checks that both give
the same value tables, and times the online lookup ``policy(x, xdot)``; prints a
markdown table.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.dp_reference import solve_dp_reference  # noqa: E402
from psp_opt.control import DPParameters, Policy, solve_dp_tables  # noqa: E402


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def lookup_time(policy: Policy, n: int = 200_000) -> float:
    rng = np.random.default_rng(1)
    xs = rng.uniform(0.9, 1.5, n).tolist()
    vs = rng.uniform(0.4, 1.2, n).tolist()
    policy(1.1, 0.7)
    t0 = time.perf_counter()
    for x, v in zip(xs, vs, strict=True):
        policy(x, v)
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the fast DP")
    args = ap.parse_args()
    rows = []
    for res in ((21, 21), (101, 101)):
        p = replace(DPParameters(), control_resolution=res)
        t_fast, fast = best_of(lambda p=p: solve_dp_tables(p), args.repeat)
        t_ref, ref = best_of(lambda p=p: solve_dp_reference(p), 1)
        fin = np.isfinite(ref.value)
        same = np.array_equal(fin, np.isfinite(fast.value)) and np.allclose(
            fast.value[fin], ref.value[fin], rtol=1e-9
        )
        pol = Policy.from_tables(p, fast)
        rows.append((res, len(fast.stages_m) - 1, len(fast.states_mps), t_fast, t_ref, same, pol))
    print(
        "| controls | stages x states | DP build (s) | reference build (s) | speed-up "
        "| same values | lookup (us/query) |"
    )
    print("|---|---|---|---|---|---|---|")
    for res, ns, nv, tf, tr, same, pol in rows:
        print(
            f"| {res[0]}x{res[1]} | {ns}x{nv} | {tf:.3f} | {tr:.2f} | {tr / tf:.0f}x "
            f"| {'yes' if same else 'NO'} | {lookup_time(pol) * 1e6:.2f} |"
        )


if __name__ == "__main__":
    main()
