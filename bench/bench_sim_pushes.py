"""Largest lateral force pulse the Drake biped recovers from, with and without the lateral DP.

.venv/bin/python bench/bench_sim_pushes.py [--kinds flat,convex] [--seed 1] [--steps 7]
    [--step 2] [--duration 0.1] [--hi 400] [--iterations 6] [--jobs 2]

For each terrain kind, push direction (+: to the left of the heading, -: to the right) and
``lateral_dp`` off/on (the rest of the controller at its defaults): bisection over the force F
(N) of a ``duration`` pulse at mid-stance of ``step`` (``parse_push``) in ``[0, hi]``. A run
is recovered when the biped does not fall and lands every planned touchdown. Reports the
largest recovered force and the smallest failed one (the bracket after ``iterations``).
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor


def recovered(
    kind: str, seed: int, steps: int, step: int, force: float, duration: float, lateral_dp: bool
) -> bool:
    """One run: True if the lateral push of ``force`` N is recovered."""
    from psp_opt.planning import plan_walk
    from psp_opt.sim.controller import ControllerGains
    from psp_opt.sim.plan_adapter import parse_push, simulate_plan
    from psp_opt.sim.simulate import SimulationConfig
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain(kind, steps, seed), steps)
    push = parse_push(f"step={step},force={force},direction=lateral,duration={duration}", plan)
    gains = ControllerGains(lateral_dp=lateral_dp)
    res = simulate_plan(plan, [push], SimulationConfig(gains=gains))
    return not res.fell and len(res.touchdowns) == len(plan.steps)


def bisect(kind, seed, steps, step, duration, sign, lateral_dp, hi, iterations) -> dict:
    """Bracket ``(largest recovered, smallest failed)`` force magnitude (N)."""
    lo, up = 0.0, float(hi)
    if recovered(kind, seed, steps, step, sign * up, duration, lateral_dp):
        return {"ok": up, "fail": float("inf")}
    for _ in range(iterations):
        mid = 0.5 * (lo + up)
        if recovered(kind, seed, steps, step, sign * mid, duration, lateral_dp):
            lo = mid
        else:
            up = mid
    return {"ok": lo, "fail": up}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", default="flat,convex")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=7)
    parser.add_argument("--step", type=int, default=2)
    parser.add_argument("--duration", type=float, default=0.1)
    parser.add_argument("--hi", type=float, default=400.0)
    parser.add_argument("--iterations", type=int, default=6)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    cases = [
        (kind, sign, lat)
        for kind in args.kinds.split(",")
        for sign in (1.0, -1.0)
        for lat in (False, True)
    ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [
            pool.submit(
                bisect,
                kind,
                args.seed,
                args.steps,
                args.step,
                args.duration,
                sign,
                lat,
                args.hi,
                args.iterations,
            )
            for kind, sign, lat in cases
        ]
        rows = [f.result() for f in futures]
    print(
        f"lateral pulse {args.duration} s at mid-stance of step {args.step}, {args.steps}-step "
        f"plans (seed {args.seed}), bisection over [0, {args.hi}] N, {args.iterations} iterations"
    )
    print(f"{'kind':<8}{'dir':>5}{'lateral_dp':>12}{'recovered N':>13}{'failed N':>10}{'N s':>7}")
    for (kind, sign, lat), r in zip(cases, rows, strict=True):
        print(
            f"{kind:<8}{'+' if sign > 0 else '-':>5}{'on' if lat else 'off':>12}"
            f"{r['ok']:>13.1f}{r['fail']:>10.1f}{r['ok'] * args.duration:>7.1f}"
        )
    print(f"total wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
