"""Largest recoverable mid-stance push, first stage only and with foot re-placement, vs the
N-step capturability limit for the same step-length (sagittal) / step-width (lateral) limit.

    .venv/bin/python -m bench.bench_robustness [--steps 8] [--push-step 2] [--iterations 10]

Prints one row per terrain and direction: the largest velocity change (m/s) recovered by
the DP first stage alone, with re-placement (both by bisection over the closed loop of
:mod:`psp_opt.control.closed_loop`), the capturability limit v_N (m/s, N =
max_recovery_steps, flywheel capture radius included), the planned speed it is compared with
on top of the push, and the ratio (planned speed + push) / v_N.
"""

from __future__ import annotations

import argparse
import time

from psp_opt.control.robustness import robustness_table
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--push-step", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--terrains",
        default="flat,convex,inclined,circular",
        help="comma-separated terrain kinds",
    )
    args = ap.parse_args(argv)
    plans = {
        kind: plan_walk(make_terrain(kind, args.steps, args.seed), args.steps)
        for kind in args.terrains.split(",")
    }
    t0 = time.perf_counter()
    rows = robustness_table(plans, args.push_step, iterations=args.iterations)
    dt = time.perf_counter() - t0
    head = (
        f"{'terrain':<9} {'direction':<9} {'dv 1st stage':>12} {'dv re-place':>11} "
        f"{'v_N capt.':>9} {'planned v':>9} {'ratio':>6}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r.terrain:<9} {r.direction:<9} {r.dv_first_stage:12.3f} {r.dv_replacement:11.3f} "
            f"{r.capturability:9.3f} {r.speed_offset:9.3f} {r.ratio:6.2f}"
        )
    print(f"({args.iterations} bisection steps per value, {dt:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
