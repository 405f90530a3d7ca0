"""The DP's wall-clock budgets, measured against them (they were test assertions once).

Run:  .venv/bin/python bench/bench_dp_budgets.py [--repeat 3]

Two budgets: one online policy lookup ``policy(x, xdot)`` within 20 us (the hybrid
controller's per-tick budget for it), and the 25 per-step policies of a walk
(:func:`psp_opt.control.steps.build_step_policies`, Table I grid) within 10 s. Prints a
markdown table with the best time of ``--repeat`` runs and its ratio to the budget
(below 1 is within budget); the exit code is 0 either way, timings are not checks.
"""

from __future__ import annotations

import argparse
import time

from psp_opt.control import DPParameters, build_policy
from psp_opt.control.steps import StepSpec, build_step_policies

LOOKUP_BUDGET_S = 20e-6
STEP_POLICIES_BUDGET_S = 10.0


def lookup_seconds(n: int = 20_000) -> float:
    """Mean time (s) of one scalar lookup along a line of CoM positions."""
    pol = build_policy(DPParameters())
    pol(1.2, 0.6)
    t0 = time.perf_counter()
    for i in range(n):
        pol(1.1 + 1e-5 * i, 0.7)
    return (time.perf_counter() - t0) / n


def step_policies_seconds(n_steps: int = 25) -> float:
    """Time (s) to build the policies of ``n_steps`` steps 0.6 m apart."""
    steps = [
        StepSpec(1.2 + 0.6 * k, 3.13 + 0.01 * (k % 3), 0.6, 0.9 + 0.6 * k, 1.5 + 0.6 * k)
        for k in range(n_steps)
    ]
    t0 = time.perf_counter()
    build_step_policies(steps)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of N")
    args = ap.parse_args()
    rows = [
        ("policy lookup (us/query)", lookup_seconds, LOOKUP_BUDGET_S, 1e6),
        ("25 step policies (s)", step_policies_seconds, STEP_POLICIES_BUDGET_S, 1.0),
    ]
    print("| what | best | budget | ratio |")
    print("|---|---|---|---|")
    for name, fn, budget, scale in rows:
        best = min(fn() for _ in range(args.repeat))
        print(f"| {name} | {best * scale:.3g} | {budget * scale:.3g} | {best / budget:.3f} |")


if __name__ == "__main__":
    main()
