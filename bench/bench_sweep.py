"""Campaign throughput: trials per minute on a LocalCluster of 1 and of 2 workers.

Runs the same reduced-order campaign (``--trials`` pushed walks of ``--steps`` steps over
flat, convex and inclined ground with a payload error) on a fresh LocalCluster of 1 worker
and of 2 workers, alternately, ``--repeats`` times, each into a new directory, and prints
the median throughput of each and their ratio. The throughput counts the trials' execution
from the first submission to the last row written; the cluster's start-up (a few seconds)
is printed apart. The rows of every run are checked to be the same (wall times aside).

    .venv/bin/python bench/bench_sweep.py [--trials 24] [--steps 6] [--repeats 1]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.results import read_trials
from psp_opt.campaign.sweep import run_campaign, without_wall_times


def bench_config(trials: int, steps: int) -> dict:
    """The benchmark campaign (reduced simulator)."""
    return {
        "campaign": {"simulator": "reduced", "trials": trials, "seed": 2024, "steps": steps},
        "terrain": {"kinds": ["flat", "convex", "inclined"]},
        "push": {
            "step": 2,
            "directions": ["forward", "backward", "outward", "inward"],
            "delta_v_mps": [0.0, 1.2],
            "phase": [0.2, 0.8],
        },
        "model_error": {"mass_fraction": [-0.1, 0.1]},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    config = config_from_dict(bench_config(args.trials, args.steps))
    rate: dict[int, list[float]] = {1: [], 2: []}
    start: dict[int, list[float]] = {1: [], 2: []}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for workers in (1, 2):
                out = Path(tmp) / f"w{workers}-{rep}"
                t0 = time.perf_counter()
                run = run_campaign(config, out, workers=workers, progress=False)
                total = time.perf_counter() - t0
                assert run.ran == args.trials and run.workers == workers
                rate[workers].append(run.trials_per_minute)
                start[workers].append(total - run.wall_s)
                rows.append(without_wall_times(read_trials(out)[0]))
                print(
                    f"repeat {rep}: {workers} worker(s): {run.ran} trials in {run.wall_s:.1f} s "
                    f"= {run.trials_per_minute:.1f} trials/min (+{total - run.wall_s:.1f} s "
                    f"cluster start/stop and I/O)"
                )
    assert all(r == rows[0] for r in rows), "the runs' rows differ"
    r1, r2 = statistics.median(rate[1]), statistics.median(rate[2])
    print(
        f"\n{args.trials} reduced-order trials of {args.steps} steps, median of {args.repeats}:"
        f"\n  1 worker : {r1:.1f} trials/min"
        f"\n  2 workers: {r2:.1f} trials/min"
        f"\n  scaling ratio 2/1: {r2 / r1:.2f} (identical rows in every run)"
    )


if __name__ == "__main__":
    main()
