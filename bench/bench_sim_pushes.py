"""Largest push the Drake biped recovers from, per terrain x direction x phase, vs viability.

A thin config over ``psp sweep``: the grid campaign ``bench/campaigns/sim_pushes.toml``
(``design = "grid"``: every direction x phase x pulse size once, on one plan, no model
errors) runs on a LocalCluster (:func:`psp_opt.campaign.sweep.run_campaign`, resumable in
``--out``), then the rows of ``OUT/trials.parquet`` are tabulated per terrain kind,
direction and phase:

* the sizes in order, ``+`` walked, ``-`` fell (``i`` infeasible, ``e`` error);
* the largest size that walked (velocity change ``dv`` in m/s and the pulse ``m dv / T`` in
  N, the planned mass) and the smallest that fell;
* the 50 % point of a logistic fit of walked against ``dv`` (as ``psp sweep-report``);
* with ``--viability``, the reduced model's viability limit for an impulse at the same phase
  (:mod:`psp_opt.control.viability`), idealised (``limit``) and under the reduced loop's own
  rules (``loop``, ``bench.bench_robustness.LOOP_MODEL``), and the ratio of the largest
  walked size to each.

A walk is recovered when the fall detector never fires (outcome ``walked``). Recovery is not
monotonic in the size in Drake (a size that fell can lie below one that walked), which the
pattern column shows; the earlier version of this bench bisected the force instead.

    .venv/bin/python bench/bench_sim_pushes.py [--config bench/campaigns/sim_pushes.toml]
        [--out out/bench_sim_pushes] [--workers 2] [--phases 0.5] [--delta-v 0.25,0.5,1.0]
        [--directions forward,inward] [--viability] [--also DIR ...]

``--phases``, ``--delta-v`` and ``--directions`` replace the config's grid (and its number
of trials): another campaign, so give it another ``--out``; ``--also DIR`` tabulates the rows
of such a campaign (extra sizes near a cell's edge, for example) with this one's. The same
campaign runs with ``psp sweep bench/campaigns/sim_pushes.toml --out DIR``, and
``psp sweep-report DIR`` draws it.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.append(str(Path(__file__).resolve().parents[1]))  # bench.bench_robustness's limits

from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.report import logistic_p50
from psp_opt.campaign.results import read_trials
from psp_opt.campaign.sweep import run_campaign
from psp_opt.errors import InvalidParameterError, PspError
from psp_opt.files import read_input

CONFIG = Path(__file__).resolve().parent / "campaigns" / "sim_pushes.toml"
MARKS = {"walked": "+", "fell": "-", "infeasible": "i", "error": "e"}
CELL = ("terrain_kind", "push_direction", "push_phase")


def cell_summary(rows: list[dict]) -> dict:
    """One cell's rows (one terrain kind, direction and phase): its pattern, the largest
    size that walked and the smallest that fell (m/s; NaN if none), the 50 % point."""
    rs = sorted(rows, key=lambda r: r["push_delta_v_mps"])
    dv = np.array([r["push_delta_v_mps"] for r in rs], float)
    ok = np.array([r["outcome"] == "walked" for r in rs])
    tried = np.array([r["outcome"] in ("walked", "fell") for r in rs])
    p50, note = logistic_p50(dv[tried], ok[tried])
    return {
        "pattern": "".join(MARKS.get(r["outcome"], "?") for r in rs),
        "walked": float(dv[ok].max()) if ok.any() else math.nan,
        "fell": float(dv[tried & ~ok].min()) if (tried & ~ok).any() else math.nan,
        "p50": p50,
        "note": note,
        "monotonic": not (
            ok.any() and (tried & ~ok).any() and dv[tried & ~ok].min() < dv[ok].max()
        ),
    }


def viability_limits(config, kind: str, seed: int, direction: str, phase: float):
    """``(idealised, loop's rules)``: the reduced model's impulse limits (m/s) at the
    campaign's push on its plan over terrain ``kind`` of seed ``seed``."""
    from bench.bench_robustness import LOOP_MODEL, _limit
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain(kind, config.steps, seed), config.steps)
    k = config.push.step
    return _limit(plan, k, direction, phase), _limit(plan, k, direction, phase, **LOOP_MODEL)


def same_campaign_rows(out: str, config) -> list[dict]:
    """The rows of the campaign in ``out``, which must push the same plan (terrain seed, steps,
    push step) with the same pulse duration as ``config``; else
    :class:`~psp_opt.errors.InvalidParameterError` naming the first trial that does not."""
    rows, _ = read_trials(out)
    p = config.push
    for r in rows:
        theirs = (r["terrain_seed"], r["steps"], r["push_step"], r["push_duration_s"])
        ours = (config.terrain_seed, config.steps, p.step, p.duration_s)
        if theirs != ours:
            raise InvalidParameterError(
                f"--also {out}: trial {r['trial']} pushes (terrain seed, steps, push step, "
                f"duration s) {theirs}, this campaign {ours}"
            )
    return rows


def table(rows: list[dict], config, viability: bool = False) -> str:
    """The per-cell table of a grid campaign's rows."""
    m = config.robot_description().mass_kg
    duration = config.push.duration_s
    head = (
        f"{'kind':<9}{'direction':<10}{'phase':>6}  {'sizes':<12}{'walked m/s':>11}{'N':>6}"
        f"{'fell m/s':>9}{'50% m/s':>9}"
    )
    if viability:
        head += f"{'limit':>7}{'ratio':>7}{'loop':>7}{'ratio':>7}"
    out = [head]
    cells = dict.fromkeys(tuple(r[c] for c in CELL) for r in sorted(rows, key=lambda r: r["trial"]))
    for kind, direction, phase in cells:
        rs = [r for r in rows if tuple(r[c] for c in CELL) == (kind, direction, phase)]
        s = cell_summary(rs)
        line = (
            f"{kind:<9}{direction:<10}{phase:>6.2f}  {s['pattern']:<12}{s['walked']:>11.3f}"
            f"{m * s['walked'] / duration:>6.0f}{s['fell']:>9.3f}{s['p50']:>9.3f}"
        )
        if viability:
            limit, loop = viability_limits(config, kind, rs[0]["terrain_seed"], direction, phase)
            line += "".join(
                f"{x:>7.2f}{s['walked'] / x if x > 0 else math.nan:>7.2f}" for x in (limit, loop)
            )
        if s["note"]:
            line += f"  50 %: {s['note']}"
        if not s["monotonic"]:
            line += "  (not monotonic)"
        out.append(line)
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(CONFIG))
    ap.add_argument("--out", default="out/bench_sim_pushes")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--phases", help="replace push.phase_grid, e.g. 0.5")
    ap.add_argument("--delta-v", help="replace push.delta_v_grid_mps (m/s), e.g. 0.25,0.5,1.0")
    ap.add_argument("--directions", help="replace push.directions, e.g. forward,inward")
    ap.add_argument("--viability", action="store_true")
    ap.add_argument(
        "--also",
        action="append",
        default=[],
        metavar="DIR",
        help="tabulate the rows of another campaign of the same plan and pulse with these "
        "(for example extra sizes near a cell's edge); repeatable",
    )
    args = ap.parse_args(argv)
    data = read_input(args.config, "campaign config")
    for key, value, conv in (
        ("phase_grid", args.phases, float),
        ("delta_v_grid_mps", args.delta_v, float),
        ("directions", args.directions, str),
    ):
        if value is not None:
            data["push"][key] = [conv(v) for v in value.split(",")]
    if any(v is not None for v in (args.phases, args.delta_v, args.directions)):
        push = data["push"]
        data["campaign"]["trials"] = math.prod(
            len(x)
            for x in (data["terrain"]["kinds"], push["directions"], push["phase_grid"])
            + (push["delta_v_grid_mps"],)
        )  # one run of the new grid
    config = config_from_dict(data)
    try:  # before the campaign, which may take an hour
        also = [r for other in args.also for r in same_campaign_rows(other, config)]
    except PspError as e:
        ap.error(str(e))
    run = run_campaign(config, args.out, workers=args.workers)
    rows, _ = read_trials(args.out)
    rows += also
    p = config.push
    print(
        f"\n{p.duration_s} s pulses at step {p.step} of {config.steps}-step plans (terrain seed "
        f"{config.terrain_seed}), {len(rows)} trials in {', '.join([args.out, *args.also])}"
    )
    print(table(rows, config, args.viability))
    print(f"{run.ran} trials run now in {run.wall_s:.0f} s ({run.trials_per_minute:.2f} /min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
