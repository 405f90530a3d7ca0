"""Largest recoverable push of the reduced-order closed loop per terrain x direction x phase.

    .venv/bin/python -m bench.bench_robustness [--steps 8] [--push-step 2] [--iterations 6]
        [--terrains flat,convex,inclined,circular] [--phases 0.2,0.5,0.8] [--jobs 2]
        [--viability] [--check-fraction 0.7]

Each value is a bisection (``--iterations`` halvings of [0, ``--dv-max``] m/s, by default the
viability search's own cap of 3 m/s, so that a ratio of 1 can be seen) over whole closed-loop
runs of :func:`psp_opt.control.closed_loop.simulate_plan_closed_loop` with a velocity impulse
at ``--phase`` of the push step's single support, both stages on. Directions: forward,
backward, outward (towards the stance foot's side), inward (towards the swing foot's side).
With ``--viability`` the table also prints the reduced model's viability limit
(:mod:`psp_opt.control.viability`) and the ratio recovered / limit, twice: ``limit`` with
instantaneous transfers and the whole flywheel (an idealised bound), ``loop`` under the loop's
own rules (dual supports of 0.1 s around each switch, the shortest its recovery horizons use,
the pivot shift off in them, the horizons' 0.6 share of the flywheel torque and 0.9 share of
the friction coefficient). ``nan``: the
NLP found no verified recovery. ``--check-fraction F`` replaces the bisection by one push per
cell at the first bisection value at or above F of the loop's-rules limit (a lower bound of
the recovered push; printed negative if it was not recovered).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from tqdm import tqdm

from psp_opt.control.robust_controller import DEFAULT_OPTIONS
from psp_opt.control.robustness import PUSH_DIRECTIONS, directed_push_recovered, largest_push
from psp_opt.control.stepping import FRICTION_SHARE
from psp_opt.control.viability import ViabilityOptions
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain

LOOP_MODEL = {
    "dual_support_s": 0.1,
    "flywheel_share": DEFAULT_OPTIONS.recovery_torque_share,
    "friction_share": FRICTION_SHARE,
}
"""The viability options that give the closed loop's own rules (see the module docstring)."""


def _limit(plan, k, direction, phase, **kw) -> float:
    from psp_opt.control.viability import ViabilityOptions, viability_limit
    from psp_opt.errors import InfeasiblePlanError

    try:
        return viability_limit(plan, k, direction, phase, ViabilityOptions(**kw)).dv_mps
    except InfeasiblePlanError:
        return float("nan")


def _one(job):
    kind, steps, seed, k, direction, phase, iterations, viability, dv_max, check = job
    plan = plan_walk(make_terrain(kind, steps, seed), steps)
    if check is not None:
        return _check(plan, kind, k, direction, phase, iterations, dv_max, check)
    dv = largest_push(plan, direction, k, phase, iterations=iterations, dv_max=dv_max)
    limit = loop = float("nan")
    if viability:
        limit = _limit(plan, k, direction, phase)
        loop = _limit(plan, k, direction, phase, **LOOP_MODEL)
    return kind, direction, phase, dv, limit, loop


def _check(plan, kind, k, direction, phase, iterations, dv_max, fraction):
    """One push per cell: the first value of the bisection's grid (``dv_max / 2^iterations``
    apart) at or above ``fraction`` of the loop's-rules limit; its ``dv`` is negated if it
    was not recovered (a lower bound of the recovered push when it was)."""
    limit = _limit(plan, k, direction, phase)
    loop = _limit(plan, k, direction, phase, **LOOP_MODEL)
    grid = dv_max / 2**iterations
    dv = math.ceil(fraction * loop / grid) * grid
    ok = directed_push_recovered(plan, dv, direction, k, phase)
    return kind, direction, phase, dv if ok else -dv, limit, loop


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--push-step", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--terrains", default="flat,convex,inclined,circular")
    ap.add_argument("--directions", default=",".join(PUSH_DIRECTIONS))
    ap.add_argument("--phases", default="0.2,0.5,0.8")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--viability", action="store_true")
    ap.add_argument(
        "--dv-max",
        type=float,
        default=ViabilityOptions().dv_max_mps,
        help="upper end of the bisection (m/s); default the viability search's own cap",
    )
    ap.add_argument(
        "--check-fraction",
        type=float,
        default=None,
        help="instead of bisecting, one push per cell at the first bisection value at or above"
        " this fraction of the loop's-rules limit; a negative dv means it was not recovered",
    )
    args = ap.parse_args(argv)
    jobs = [
        (
            kind,
            args.steps,
            args.seed,
            args.push_step,
            d,
            float(ph),
            args.iterations,
            args.viability,
            args.dv_max,
            args.check_fraction,
        )
        for kind, d, ph in itertools.product(
            args.terrains.split(","), args.directions.split(","), args.phases.split(",")
        )
    ]
    t0 = time.perf_counter()
    rows = []
    bar = tqdm(total=len(jobs), desc="bench_robustness", unit="cell", file=sys.stderr)
    with bar, ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(_one, jobs):  # each cell as soon as it is in (in order)
            rows.append(row)
            cells = " ".join(f"{x:.3f}" if isinstance(x, float) else str(x) for x in row)
            bar.write(f"  done: {cells}")
            bar.update(1)
    head = (
        f"{'terrain':<9} {'direction':<9} {'phase':>5} {'dv (m/s)':>9} {'limit':>7} {'ratio':>6}"
        f" {'loop':>7} {'ratio':>6}"
    )
    print(head)
    print("-" * len(head))
    for kind, direction, phase, dv, limit, loop in rows:
        print(
            f"{kind:<9} {direction:<9} {phase:5.2f} {dv:9.3f} {limit:7.3f} {dv / limit:6.2f}"
            f" {loop:7.3f} {dv / loop:6.2f}"
        )
    print(
        f"({args.iterations} bisection steps of [0, {args.dv_max:g}] m/s per value,"
        f" {time.perf_counter() - t0:.0f} s wall)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
