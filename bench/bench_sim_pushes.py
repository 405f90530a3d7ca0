"""Largest push the Drake biped recovers from, per terrain x direction x phase, vs viability.

.venv/bin/python -m bench.bench_sim_pushes [--kinds flat,convex] [--seed 1] [--steps 7]
    [--step 2] [--phases 0.2,0.5,0.8] [--directions forward,backward,outward,inward]
    [--duration 0.1] [--hi 500] [--iterations 5] [--jobs 2] [--viability]

Each value is a bisection over the force F (N) of a ``duration`` pulse on the torso at
``phase`` of ``step``'s single support (``parse_push``), in ``[0, hi]``, with the robust
controller at its defaults (:class:`psp_opt.sim.robust.RobustLayer` around the reduced loop's
:class:`~psp_opt.control.robust_controller.RobustController`). A run is recovered when the
biped does not fall and lands every planned step. Directions: forward, backward, outward
(towards the stance foot's side), inward (towards the swing foot's side). The pulse's
velocity change is ``F duration / m``; with ``--viability`` the table also prints the reduced
model's viability limit for an impulse at the same phase (:mod:`psp_opt.control.viability`)
and the ratio (a 0.1 s pulse is a little weaker than the impulse of the same size: the CoM
moves on under it), idealised (``limit``) and under the reduced loop's own rules (``loop``,
``bench.bench_robustness.LOOP_MODEL``). Bisection assumes that recovery is monotonic in the
force; in Drake it is not quite (a failed force can lie below a recovered one), so the values
are the largest forces recovered along the bisection.
"""

from __future__ import annotations

import argparse
import itertools
import time
from concurrent.futures import ProcessPoolExecutor


def recovered(kind, seed, steps, step, direction, phase, force, duration) -> bool:
    """One Drake run: True if the push of ``force`` N (magnitude) is recovered."""
    from psp_opt.control.robustness import signed_push
    from psp_opt.planning import plan_walk
    from psp_opt.sim.plan_adapter import parse_push, simulate_plan
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain(kind, steps, seed), steps)
    axis, sign = signed_push(plan, step, direction)
    spec = f"step={step},force={sign * force},direction={axis},duration={duration},phase={phase}"
    res = simulate_plan(plan, [parse_push(spec, plan)])
    return not res.fell and len(res.touchdowns) == len(plan.steps)


def _one(job) -> dict:
    kind, seed, steps, step, direction, phase, duration, hi, iterations, viability = job
    lo, up = 0.0, float(hi)
    if recovered(kind, seed, steps, step, direction, phase, up, duration):
        lo, up = up, float("inf")
    else:
        for _ in range(iterations):
            mid = 0.5 * (lo + up)
            if recovered(kind, seed, steps, step, direction, phase, mid, duration):
                lo = mid
            else:
                up = mid
    limit = loop = float("nan")
    if viability:
        from bench.bench_robustness import LOOP_MODEL, _limit
        from psp_opt.planning import plan_walk
        from psp_opt.terrain.generators import make_terrain

        plan = plan_walk(make_terrain(kind, steps, seed), steps)
        limit = _limit(plan, step, direction, phase)
        loop = _limit(plan, step, direction, phase, **LOOP_MODEL)
    return {"ok": lo, "fail": up, "limit": limit, "loop": loop}


def main(argv: list[str] | None = None) -> int:
    from psp_opt.robot import DEFAULT_ROBOT

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", default="flat,convex")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=7)
    parser.add_argument("--step", type=int, default=2)
    parser.add_argument("--phases", default="0.2,0.5,0.8")
    parser.add_argument("--directions", default="forward,backward,outward,inward")
    parser.add_argument("--duration", type=float, default=0.1)
    parser.add_argument("--hi", type=float, default=500.0)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--viability", action="store_true")
    args = parser.parse_args(argv)
    cases = list(
        itertools.product(
            args.kinds.split(","),
            args.directions.split(","),
            [float(p) for p in args.phases.split(",")],
        )
    )
    jobs = [
        (k, args.seed, args.steps, args.step, d, ph, args.duration, args.hi, args.iterations,
         args.viability)
        for k, d, ph in cases
    ]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(_one, jobs))
    m = DEFAULT_ROBOT.mass_kg
    print(
        f"{args.duration} s pulses at step {args.step} of {args.steps}-step plans (seed "
        f"{args.seed}), bisection over [0, {args.hi}] N, {args.iterations} iterations"
    )
    print(
        f"{'kind':<9}{'direction':<10}{'phase':>6}{'recovered N':>13}{'failed N':>10}"
        f"{'dv m/s':>8}{'limit':>7}{'ratio':>7}{'loop':>7}{'ratio':>7}"
    )
    for (kind, d, ph), r in zip(cases, rows, strict=True):
        dv = r["ok"] * args.duration / m
        ratio, ratio_loop = (dv / r[x] if r[x] > 0 else float("nan") for x in ("limit", "loop"))
        print(
            f"{kind:<9}{d:<10}{ph:>6.2f}{r['ok']:>13.1f}{r['fail']:>10.1f}{dv:>8.2f}"
            f"{r['limit']:>7.2f}{ratio:>7.2f}{r['loop']:>7.2f}{ratio_loop:>7.2f}"
        )
    print(f"total wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
