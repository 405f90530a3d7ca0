"""Benchmark the Drake simulation: real-time factor and wall time per whole-body QP tick.

.venv/bin/python bench/bench_sim.py [--terrain flat] [--steps 6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--terrain", default="flat")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from psp_opt.planning import plan_walk
    from psp_opt.sim.plan_adapter import reference_from_plan
    from psp_opt.sim.reference import standing_reference
    from psp_opt.sim.simulate import SimulationConfig, simulate
    from psp_opt.terrain.generators import make_terrain

    runs = [("stand 2 s", standing_reference(2.0), None)]
    terrain = make_terrain(args.terrain, args.steps, args.seed)
    t0 = time.perf_counter()
    plan = plan_walk(terrain, args.steps)
    print(f"plan_walk({args.terrain}, {args.steps}): {1e3 * (time.perf_counter() - t0):.1f} ms")
    runs.append((f"{args.terrain} {args.steps} steps", reference_from_plan(plan), terrain))
    print(f"{'run':<20}{'sim s':>8}{'wall s':>8}{'RTF':>7}{'QP ms':>8}{'p95 ms':>8}  fell")
    for name, ref, ter in runs:
        res = simulate(ref, ter, config=SimulationConfig(settle_s=0.0 if ter is None else 0.5))
        ticks = 1e3 * res.qp_tick_wall_s
        print(
            f"{name:<20}{res.sim_seconds:>8.2f}{res.wall_seconds:>8.2f}"
            f"{res.real_time_factor:>7.2f}{ticks.mean():>8.3f}{np.percentile(ticks, 95):>8.3f}"
            f"  {res.fell}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
