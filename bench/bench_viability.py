"""Benchmark: the viability limit (largest recoverable push, m/s) of the reduced model.

Run:  .venv/bin/python -m bench.bench_viability [--step 2] [--terrains flat convex ...]
      [--n-steps 3] [--no-flywheel] [--reaction-time 0.15] [--blocks planned]

For 8-step plans (``plan_walk``, seed 0) on each terrain, prints a markdown table of
:func:`psp_opt.control.viability.viability_table` for a push at one step: the four directions
(forward, backward, outward = towards the stance foot's side, inward = towards the swing
foot's side) x push phases 0.2 / 0.5 / 0.8 of that step's single support. A limit marked
``>=`` is the search bound ``dv_max`` (binding); ``*`` marks a verified lower bound whose
IPOPT solve did not converge. Also the time outside IPOPT (the NLP's build, once per terrain,
the starts and the NumPy re-checks), the total and per-entry IPOPT time, and the wall time.
"""

from __future__ import annotations

import argparse
import sys
import time

from tqdm import tqdm

from psp_opt.control.viability import DIRECTIONS, ViabilityOptions, viability_table
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain

PHASES = (0.2, 0.5, 0.8)
TERRAINS = ("flat", "convex", "inclined", "circular")


def cell(res, dv_max: float) -> str:
    if res.dv_mps != res.dv_mps:  # nan
        return "failed"
    mark = ">=" if res.dv_mps >= dv_max - 1e-6 else ""
    return f"{mark}{res.dv_mps:.2f}{'' if res.success else '*'}"


def run(kind: str, step: int, opt: ViabilityOptions) -> tuple[list, float, float]:
    plan = plan_walk(make_terrain(kind, 8, 0), 8)
    t0 = time.perf_counter()
    table = viability_table(plan, step, PHASES, DIRECTIONS, opt)
    wall = time.perf_counter() - t0
    return table, wall, wall - sum(r.solve_time_s for r in table)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=2, help="push step index (default 2)")
    ap.add_argument("--terrains", nargs="+", default=list(TERRAINS), choices=TERRAINS)
    ap.add_argument("--n-steps", type=int, default=3, help="recovery steps N (default 3)")
    ap.add_argument("--no-flywheel", action="store_true", help="no flywheel pivot shift")
    ap.add_argument("--reaction-time", type=float, default=0.0, help="s before touchdown")
    ap.add_argument("--blocks", default="reachable", choices=("reachable", "planned"))
    args = ap.parse_args()
    opt = ViabilityOptions(
        n_steps=args.n_steps,
        flywheel=not args.no_flywheel,
        reaction_time_s=args.reaction_time,
        blocks=args.blocks,
    )
    print(
        f"viability limit dv (m/s), push at step {args.step}, N = {opt.n_steps}, flywheel "
        f"{'on' if opt.flywheel else 'off'}, reaction {opt.reaction_time_s} s, blocks "
        f"{opt.blocks}, dv_max {opt.dv_max_mps} m/s\n"
    )
    head = " | ".join(f"{d} {p}" for d in DIRECTIONS for p in PHASES)
    times = "build + checks (s) | IPOPT total (s) | IPOPT per entry (s) | wall (s)"
    print(f"| terrain | {head} | {times} |")
    print("|---" * (len(DIRECTIONS) * len(PHASES) + 5) + "|")
    bar = tqdm(args.terrains, desc="bench_viability", unit="terrain", file=sys.stderr)
    for kind in bar:
        bar.set_postfix_str(kind)
        table, wall, other = run(kind, args.step, opt)
        ipopt = sum(r.solve_time_s for r in table)
        cells = " | ".join(cell(r, opt.dv_max_mps) for r in table)
        bar.write(
            f"| {kind} | {cells} | {other:.2f} | {ipopt:.1f} | {ipopt / len(table):.2f} "
            f"| {wall:.1f} |",
            file=sys.stdout,
        )


if __name__ == "__main__":
    main()
