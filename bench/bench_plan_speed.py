"""Benchmark: ``plan_walk`` wall time per terrain kind, against an earlier implementation.

The current checkout and a baseline commit's ``psp_opt`` (``git archive``, into a temporary
folder) plan the same walks: every terrain kind, seeds, step counts. Each is timed in its own
child process (``OPENBLAS_NUM_THREADS=1``), the two alternating round by round so that a
busy machine slows both alike. Every timed call is ``plan_walk(make_terrain(kind, n, seed),
n)`` after one warm-up call; the table gives, per kind and step count, the medians over
seeds, repeats and rounds of the wall time (``time.perf_counter``) and of the process's CPU
time (``time.process_time``, which a busy machine inflates less), the median over seeds of
each walk's smallest CPU time (what other processes disturb least: they only add time), and
the ratios baseline / current. The children
also hash every plan's psp-plan/1 JSON and return its sampled CoM: the bench says in how
many walks the two implementations planned the same walk bit for bit, and how far apart
(largest CoM difference, m) the others are (the secant steps of the transition's fixed point,
since 0dcb53c, move plans off flat ground by about 1e-12 m).

The default baseline, 226f44a, is the last commit before the planner's speed-up.

Run::

    .venv/bin/python bench/bench_plan_speed.py            # seeds 0 1 2; 8, 10, 12, 25 steps
    .venv/bin/python bench/bench_plan_speed.py --quick    # seed 0, fewer repeats
    .venv/bin/python bench/bench_plan_speed.py --baseline HEAD~3
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "226f44a"
"""The last commit before the planner's speed-up (same plans, slower)."""
KINDS = ("flat", "stairs", "convex", "concave", "inclined", "circular")


def child(root: str, kinds, steps, seeds, repeats: int) -> dict:
    """Time ``plan_walk`` with the ``psp_opt`` under ``root``: ``{key: [(wall s, CPU s), ...]}``
    and the plans' digests."""
    import hashlib

    sys.path.insert(0, root)
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    times, digests, coms = {}, {}, {}
    for kind in kinds:
        for n in steps:
            for seed in seeds:
                terrain = make_terrain(kind, n, seed)
                key = f"{kind}/{n}/{seed}"
                plan = plan_walk(terrain, n)  # warm-up
                text = json.dumps(plan.to_dict(), sort_keys=True)
                digests[key] = hashlib.sha256(text.encode()).hexdigest()
                coms[key] = plan.samples.com_W.tolist()
                ts = []
                for _ in range(repeats):
                    t0, c0 = time.perf_counter(), time.process_time()
                    plan_walk(terrain, n)
                    ts.append((time.perf_counter() - t0, time.process_time() - c0))
                times[key] = ts
    return {"times": times, "digests": digests, "com": coms}


def _run_child(root: Path, args) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        str(root),
        "--kinds",
        *args.kinds,
        "--steps",
        *map(str, args.steps),
        "--seeds",
        *map(str, args.seeds),
        "--repeats",
        str(args.repeats),
    ]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True, cwd="/")
    return json.loads(out.stdout)


def _export(rev: str, dest: Path) -> None:
    """``psp_opt`` of commit ``rev`` into ``dest`` (``git archive``)."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "psp_opt"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def table(current: dict, baseline: dict, kinds, steps) -> str:
    """Markdown rows: kind, steps, current and baseline medians (ms, wall and CPU), ratios."""
    out = [
        "| terrain | steps | plan_walk now, wall / CPU (median) / CPU (min) | baseline, wall / "
        "CPU / CPU min | baseline / now, wall / CPU / CPU min |",
        "|---|---|---|---|---|",
    ]
    for n in steps:
        for kind in kinds:
            row = []
            for runs in (current, baseline):
                ts = [t for k, v in runs.items() if k.startswith(f"{kind}/{n}/") for t in v]
                med = [statistics.median(t[i] for t in ts) for i in (0, 1)]
                row.append((*med, _min_per_walk(runs, kind, n)))
            (aw, ac, am), (bw, bc, bm) = row
            out.append(
                f"| {kind} | {n} | {aw * 1e3:.2f} / {ac * 1e3:.2f} / {am * 1e3:.2f} ms | "
                f"{bw * 1e3:.2f} / {bc * 1e3:.2f} / {bm * 1e3:.2f} ms | "
                f"{bw / aw:.2f}x / {bc / ac:.2f}x / {bm / am:.2f}x |"
            )
    return "\n".join(out)


def _min_per_walk(runs: dict, kind: str, n: int) -> float:
    """The median over a kind's walks (seeds) of each walk's smallest CPU time (s): the
    estimate that other processes on a shared machine disturb least (they only add time)."""
    walks = [min(t[1] for t in v) for k, v in runs.items() if k.startswith(f"{kind}/{n}/")]
    return statistics.median(walks)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare with")
    ap.add_argument("--kinds", nargs="+", default=list(KINDS))
    ap.add_argument("--steps", type=int, nargs="+", default=[8, 10, 12, 25])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per walk and round")
    ap.add_argument("--rounds", type=int, default=3, help="alternating child runs of each")
    ap.add_argument("--quick", action="store_true", help="seed 0, 3 repeats, 2 rounds")
    ap.add_argument("--child", metavar="ROOT", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        res = child(args.child, args.kinds, args.steps, args.seeds, args.repeats)
        print(json.dumps(res))
        return 0
    if args.quick:
        args.seeds, args.repeats, args.rounds = [0], 3, 2
    with tempfile.TemporaryDirectory() as tmp:
        _export(args.baseline, Path(tmp))
        runs: dict[str, list[dict]] = {"now": [], "baseline": []}
        trees = {"now": ROOT, "baseline": Path(tmp)}
        for r in range(args.rounds):
            order = ("now", "baseline") if r % 2 == 0 else ("baseline", "now")
            for name in order:
                runs[name].append(_run_child(trees[name], args))
    merged = {
        name: {k: [t for run in rs for t in run["times"][k]] for k in rs[0]["times"]}
        for name, rs in runs.items()
    }
    now, base = runs["now"][0], runs["baseline"][0]
    n_plans = len(now["digests"])
    n_same = sum(now["digests"][k] == base["digests"][k] for k in now["digests"])
    apart = plans_apart_m(now["com"], base["com"])
    print(
        f"# plan_walk against {args.baseline}\n\nPython {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f}; seeds {args.seeds}, {args.repeats} repeats x "
        f"{args.rounds} rounds per walk, children alternating; medians of wall time "
        "(time.perf_counter) and CPU time (time.process_time, steadier on a busy machine).\n"
    )
    print(table(merged["now"], merged["baseline"], args.kinds, args.steps))
    print(
        f"\nSame plans (psp-plan/1 JSON, sha256) as {args.baseline}: {n_same} of {n_plans} "
        f"walks; the largest CoM difference of the others: {apart:.3g} m."
    )
    return 0 if apart <= PLANS_APART_TOL_M else 1


PLANS_APART_TOL_M = 1e-9
"""Largest CoM difference (m) between the two implementations' plans that the bench accepts
as the same walk (exit code 0); a sample grid that changed is infinitely far apart."""


def plans_apart_m(now: dict, base: dict) -> float:
    """Largest CoM difference (m) between two children's sampled CoMs (key -> (N, 3) lists),
    ``inf`` where the two sample grids differ in length; 0 for no walks."""
    worst = 0.0
    for k, a in now.items():
        a, b = np.asarray(a), np.asarray(base[k])
        worst = max(worst, float(np.abs(a - b).max()) if a.shape == b.shape else math.inf)
    return worst


if __name__ == "__main__":
    raise SystemExit(main())
