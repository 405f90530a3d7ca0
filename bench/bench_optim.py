"""Benchmark: heuristic keyframes (plan_walk) vs the CasADi keyframe NLP vs direct collocation.

For every rough terrain kind (convex, concave, inclined, circular) and ``--n`` random
terrains of ``--steps`` steps, one plan by each method, and:

* the share of plans satisfying every constraint: the plan builds (plan_walk /
  plan_from_steps raise nothing: footholds on blocks, transitions, height continuity, step
  length, swing time), :func:`psp_opt.planning.check_plan_limits` passes on every sample
  (legs, friction cones, flywheel torque), :meth:`Plan.margins` is within the robot's
  limits, and the swing clearance over block edges (the NLP's constraint, 5 cm margin,
  :func:`psp_opt.optim.keyframe_nlp.swing_clearance_margins`) holds;
* the median IPOPT solve time of the keyframe NLP (perf_counter around the solve, problem
  built once per size and reused; re-solves after tightenings included);
* the median solve time of the direct-collocation baseline (trapezoidal, ``--intervals``
  per step, same warm start) on the first ``--n-collocation`` terrains of each kind, and
  the ratio collocation / keyframe NLP on those same terrains.

Run::

    .venv/bin/python bench/bench_optim.py            # 100 terrains per kind, 25 steps
    .venv/bin/python bench/bench_optim.py --n 10     # quick
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.append(str(Path(__file__).resolve().parents[1]))

import casadi  # noqa: E402

from psp_opt.errors import InfeasiblePlanError  # noqa: E402
from psp_opt.optim.collocation import solve_collocation  # noqa: E402
from psp_opt.optim.keyframe_nlp import (  # noqa: E402
    DEFAULT_ROBUSTNESS_WEIGHT,
    optimize_plan_details,
    swing_clearance_margins,
)
from psp_opt.planning import check_plan_limits, footholds_from_terrain, plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

KINDS = ("convex", "concave", "inclined", "circular")


def plan_ok(plan) -> tuple[bool, str]:
    """Every constraint: sample limits, margins, swing clearance. Returns (ok, reason)."""
    try:
        check_plan_limits(plan)
    except InfeasiblePlanError as exc:
        return False, exc.constraint
    r = plan.robot
    m = plan.margins()
    if m["max_flywheel_torque_nm"] > r.flywheel_torque_max_nm:
        return False, "flywheel_torque"
    if m["max_friction_angle_deg"] > math.degrees(math.atan(r.friction_coefficient)) + 1e-6:
        return False, "friction_cone"
    if m["leg_length_min_m"] < r.leg_length_min_m - 1e-9:
        return False, "leg_length"
    if m["leg_length_max_m"] > r.leg_length_max_m + 1e-9:
        return False, "leg_length"
    if np.any(swing_clearance_margins(plan) < -1e-9):
        return False, "swing_clearance"
    return True, ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="terrains per kind (default 100)")
    ap.add_argument("--steps", type=int, default=25, help="steps per plan (default 25)")
    ap.add_argument(
        "--n-collocation", type=int, default=20, help="terrains per kind for the baseline"
    )
    ap.add_argument("--intervals", type=int, default=10, help="collocation intervals per step")
    ap.add_argument("--robustness-weight", type=float, default=DEFAULT_ROBUSTNESS_WEIGHT)
    args = ap.parse_args(argv)
    N = args.steps
    rows = []
    fail_reasons: dict[str, dict[str, int]] = {}
    for kind in KINDS:
        h_ok = o_ok = 0
        t_nlp, iters, t_col_pairs = [], [], []
        col_ok = 0
        reasons: dict[str, int] = {}
        for seed in range(args.n):
            terrain = make_terrain(kind, N, seed)
            try:
                ok, why = plan_ok(plan_walk(terrain, N))
            except InfeasiblePlanError as exc:
                ok, why = False, exc.constraint
            h_ok += ok
            if not ok:
                reasons[f"heuristic:{why}"] = reasons.get(f"heuristic:{why}", 0) + 1
            try:
                res = optimize_plan_details(terrain, N, robustness_weight=args.robustness_weight)
                ok, why = plan_ok(res.plan)
                t_nlp.append(res.plan.extra["optimizer"]["solve_seconds"])
                iters.append(res.plan.extra["optimizer"]["iterations"])
            except InfeasiblePlanError as exc:
                ok, why, res = False, exc.constraint, None
            o_ok += ok
            if not ok:
                reasons[f"optimised:{why}"] = reasons.get(f"optimised:{why}", 0) + 1
            if res is not None and seed < args.n_collocation:
                hints = footholds_from_terrain(terrain, N)
                col = solve_collocation(
                    terrain,
                    hints,
                    res.warm_start,
                    intervals=args.intervals,
                    robustness_weight=args.robustness_weight,
                )
                col_ok += col.success
                t_col_pairs.append(
                    (col.solve_seconds, res.plan.extra["optimizer"]["solve_seconds"])
                )
        tc = np.array(t_col_pairs) if t_col_pairs else np.full((1, 2), np.nan)
        rows.append(
            (
                kind,
                h_ok / args.n,
                o_ok / args.n,
                float(np.median(t_nlp)) if t_nlp else math.nan,
                float(np.median(iters)) if iters else math.nan,
                float(np.median(tc[:, 0])),
                float(np.median(tc[:, 0]) / np.median(tc[:, 1])),
                len(t_col_pairs),
                col_ok,
            )
        )
        fail_reasons[kind] = reasons
        print(f"... {kind} done", file=sys.stderr)
    print(
        f"\n{args.n} terrains per kind, {N} steps, robustness weight {args.robustness_weight}; "
        f"CasADi {casadi.__version__}, Python {platform.python_version()}, {platform.machine()}\n"
    )
    print(
        "| terrain | heuristic feasible | optimised feasible | NLP solve (median) | "
        "NLP iterations | collocation solve (median) | collocation / NLP | collocation runs |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for kind, h, o, tn, it, tcol, ratio, ncol, cok in rows:
        print(
            f"| {kind} | {h:.0%} | {o:.0%} | {tn * 1e3:.1f} ms | {it:.0f} | {tcol * 1e3:.1f} ms | "
            f"{ratio:.2f}x | {cok}/{ncol} converged |"
        )
    print()
    for kind, reasons in fail_reasons.items():
        if reasons:
            print(
                f"- {kind} failures: " + ", ".join(f"{k} x{v}" for k, v in sorted(reasons.items()))
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
