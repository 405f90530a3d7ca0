"""Walk planned steps in Drake on every terrain kind; tabulate falls and errors per kind.

A thin config over ``psp sweep``: the campaign ``bench/campaigns/sim_terrains.toml``
(unpushed Drake walks, the terrain kind and seed drawn per trial, no model errors) runs on a
LocalCluster (:func:`psp_opt.campaign.sweep.run_campaign`, resumable in ``--out``), then the
rows of ``OUT/trials.parquet`` are tabulated per kind:

* walked / fell / infeasible (the planner found no plan) / error;
* max touchdown error (cm): largest ``|actual - planned|`` over the touchdowns;
* max friction ratio: largest ``|f_t| / f_n`` over loaded contacts (mu = 1 at the ground);
* max stance slip (cm): largest slide of a stance foot;
* median wall time per trial (s).

    .venv/bin/python bench/bench_sim_terrains.py [--config bench/campaigns/sim_terrains.toml]
        [--out out/bench_sim_terrains] [--workers 2] [--trials N] [--steps N]

The same campaign runs with ``psp sweep bench/campaigns/sim_terrains.toml --out DIR``, and
``psp sweep-report DIR`` draws it.
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.results import read_trials
from psp_opt.campaign.sweep import run_campaign
from psp_opt.files import read_input

CONFIG = Path(__file__).resolve().parent / "campaigns" / "sim_terrains.toml"


def _max(values) -> float:
    v = [x for x in values if x is not None and not math.isnan(x)]
    return max(v) if v else math.nan


def table(rows: list[dict]) -> str:
    """The per-kind table of the campaign's rows."""
    head = (
        f"{'kind':<10}{'trials':>7}{'walked':>7}{'fell':>6}{'infeas':>7}{'error':>6}"
        f"{'td cm':>8}{'|ft|/fn':>9}{'slip cm':>9}{'wall s':>8}"
    )
    out = [head]
    for kind in dict.fromkeys(r["terrain_kind"] for r in sorted(rows, key=lambda r: r["trial"])):
        rs = [r for r in rows if r["terrain_kind"] == kind]
        n = {o: sum(r["outcome"] == o for r in rs) for o in ("walked", "fell", "infeasible")}
        err = len(rs) - sum(n.values())
        out.append(
            f"{kind:<10}{len(rs):>7}{n['walked']:>7}{n['fell']:>6}{n['infeasible']:>7}{err:>6}"
            f"{100 * _max(r['max_touchdown_error_m'] for r in rs):>8.2f}"
            f"{_max(r['max_friction_ratio'] for r in rs):>9.3f}"
            f"{100 * _max(r['max_stance_slip_m'] for r in rs):>9.2f}"
            f"{statistics.median(r['wall_s'] for r in rs):>8.1f}"
        )
        fell = [(r["terrain_seed"], r["steps_completed"]) for r in rs if r["outcome"] == "fell"]
        if fell:
            out[-1] += f"  fell (terrain seed, steps done): {fell}"
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(CONFIG))
    ap.add_argument("--out", default="out/bench_sim_terrains")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--trials", type=int, help="override campaign.trials")
    ap.add_argument("--steps", type=int, help="override campaign.steps (a new --out)")
    args = ap.parse_args()
    data = read_input(args.config, "campaign config")
    for key in ("trials", "steps"):
        if getattr(args, key) is not None:
            data["campaign"][key] = getattr(args, key)
    config = config_from_dict(data)
    run = run_campaign(config, args.out, workers=args.workers)
    rows, _ = read_trials(args.out)
    print(f"\n{config.steps} steps, {len(rows)} trials in {args.out}")
    print(table(rows))
    print(f"{run.ran} trials run now in {run.wall_s:.0f} s ({run.trials_per_minute:.2f} /min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
