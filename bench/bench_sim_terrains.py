"""Walk 25 planned steps in Drake on every terrain kind and seed; tabulate falls and errors.

.venv/bin/python bench/bench_sim_terrains.py [--kinds convex,circular] [--seeds 0-9]
    [--steps 25] [--jobs 2] [--set robust_dp=false] [--json out.json]

For each kind and seed: ``make_terrain(kind, steps, seed)``, ``plan_walk`` (seeds for which it
raises ``InfeasiblePlanError`` are skipped and listed), ``simulate`` with the default
controller (gains overridden by ``--set name=value``), then per kind:

* falls: runs whose CoM dropped or whose torso tipped (``SimulationResult.fell``);
* max touchdown error (cm): largest ``|actual - planned|`` over all touchdowns, ``planned``
  being the foothold in force at touchdown (after any re-placement);
* max friction ratio: largest ``|f_t| / f_n`` of any foot's point contact (from Drake's
  ``ContactResults``, normal force > 5 N) over all logged samples (mu = 1 at the ground);
* loaded: the same over loaded contacts only (normal force > 5 % of m g), at every control
  tick (500 Hz, ``SimulationResult.friction_ratio_ticks``): the largest ratio and the share
  (%) of ticks above 0.95 mu (a loaded foot at the cone's edge is sliding);
* RTF: simulated seconds / wall seconds of the closed loop (one process per run).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor

KINDS = ("flat", "stairs", "convex", "concave", "inclined", "circular")
SEED_FREE = ("flat", "stairs")
"""Kinds whose terrain does not depend on the seed: run once (seed 0), reported as such."""


def _parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def _parse_value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        return float(text)


def run_one(kind: str, seed: int, steps: int, overrides: dict) -> dict:
    """Plan and simulate one (kind, seed); a dict of the measured quantities."""
    import numpy as np

    from psp_opt.errors import InfeasiblePlanError
    from psp_opt.planning import plan_walk
    from psp_opt.sim.controller import ControllerGains
    from psp_opt.sim.plan_adapter import simulate_plan
    from psp_opt.sim.simulate import SimulationConfig
    from psp_opt.terrain.generators import make_terrain

    terrain = make_terrain(kind, steps, seed)
    try:
        plan = plan_walk(terrain, steps)
    except InfeasiblePlanError as exc:
        return {"kind": kind, "seed": seed, "skipped": str(exc)}
    gains = dataclasses.replace(ControllerGains(), **overrides)
    res = simulate_plan(plan, config=SimulationConfig(gains=gains))
    errors = [float(np.linalg.norm(td.actual_W - td.planned_W)) for td in res.touchdowns]
    ratio = res.friction_ratio
    ticks = res.friction_ratio_ticks
    mu = plan.robot.friction_coefficient
    return {
        "kind": kind,
        "seed": seed,
        "fell": bool(res.fell),
        "touchdowns": len(res.touchdowns),
        "planned_touchdowns": len(plan.steps),  # steps 1.. plus the final support
        "max_td_error_m": max(errors) if errors else float("nan"),
        "max_friction_ratio": float(np.nanmax(ratio)) if ratio.size else float("nan"),
        "max_loaded_ratio": float(np.max(ticks)) / mu if ticks.size else float("nan"),
        "ticks": int(ticks.size),
        "ticks_above_095": int(np.count_nonzero(ticks > 0.95 * mu)),
        "sim_s": res.sim_seconds,
        "wall_s": res.wall_seconds,
        "qp_failures": res.qp_failures,
        "replacements": int(getattr(res, "replacements", 0)),
    }


def _row(kind: str, runs: list[dict]) -> str:
    done = [r for r in runs if "skipped" not in r]
    skipped = [r["seed"] for r in runs if "skipped" in r]
    falls = [r["seed"] for r in done if r["fell"]]
    if not done:
        dashes = f"{'-':>7}{'-':>10}{'-':>10}{'-':>9}{'-':>11}{'-':>7}"
        return f"{kind:<10}{0:>6}{dashes}  skipped {skipped}"
    td = max(r["max_td_error_m"] for r in done)
    fr = max(r["max_friction_ratio"] for r in done)
    lr = max(r["max_loaded_ratio"] for r in done)
    share = 100 * sum(r["ticks_above_095"] for r in done) / max(sum(r["ticks"] for r in done), 1)
    rtf = sum(r["sim_s"] for r in done) / sum(r["wall_s"] for r in done)
    text = (
        f"{kind:<10}{len(done):>6}{len(falls):>7}{100 * td:>10.2f}{fr:>10.3f}{lr:>9.3f}"
        f"{share:>11.3f}{rtf:>7.2f}"
    )
    if falls:
        text += f"  fell: seeds {falls}"
    if skipped:
        text += f"  skipped (InfeasiblePlanError): seeds {skipped}"
    if kind in SEED_FREE:
        text += "  (terrain independent of the seed: one run)"
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--steps", type=int, default=25)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], help="gain override name=value")
    parser.add_argument("--json", help="write every run's numbers here")
    args = parser.parse_args()
    kinds = args.kinds.split(",")
    seeds = _parse_seeds(args.seeds)
    overrides = {k: _parse_value(v) for k, v in (s.split("=", 1) for s in args.set)}
    jobs = [(k, s) for k in kinds for s in (seeds[:1] if k in SEED_FREE else seeds)]
    t0 = time.perf_counter()
    results: list[dict] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_one, k, s, args.steps, overrides) for k, s in jobs]
        for fut in futures:
            r = fut.result()
            results.append(r)
            if "skipped" in r:
                print(f"  {r['kind']} seed {r['seed']}: skipped ({r['skipped']})", flush=True)
            else:
                print(
                    f"  {r['kind']} seed {r['seed']}: {'FELL' if r['fell'] else 'ok'} "
                    f"td {r['touchdowns']}/{r['planned_touchdowns']} "
                    f"err {100 * r['max_td_error_m']:.2f} cm "
                    f"fric {r['max_friction_ratio']:.3f} loaded {r['max_loaded_ratio']:.3f} "
                    f"({r['ticks_above_095']} ticks > 0.95 mu) "
                    f"rtf {r['sim_s'] / r['wall_s']:.2f}"
                    f" replaced {r['replacements']}",
                    flush=True,
                )
    print(f"\n{args.steps} steps, seeds {args.seeds}, overrides {overrides or 'none'}")
    print(
        f"{'kind':<10}{'seeds':>6}{'falls':>7}{'td cm':>10}{'|ft|/fn':>10}{'loaded':>9}"
        f"{'>0.95mu %':>11}{'RTF':>7}"
    )
    for kind in kinds:
        print(_row(kind, [r for r in results if r["kind"] == kind]))
    print(f"total wall {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
