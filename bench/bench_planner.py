"""Benchmark: closed-form step transitions against the paper's / MATLAB demo's numerical method.

Both methods solve the same transitions, rebuilt from real ``plan_walk`` plans (arc start
states, feet, omegas, keyed orbital energies; see
:func:`bench.numerical_baseline.cases_from_plan`):

* closed form: ``find_transition`` (quartic in ``e^{wt}``), ``time_to_apex`` and
  ``lateral_foot`` (``l_t + l_t' coth(wT) / w``), as the planner calls them;
* baseline (:mod:`bench.numerical_baseline`): Euler at 0.1 ms forward and backward,
  degree-5 polynomial fits of ``x'(x)`` (the demo fits polynomials, the paper NURBS),
  root of their difference, then a secant search of the lateral foot (|l'| < 5e-3 m/s,
  at most 20 iterations, clamp +-0.4 m). ``loop`` steps the recurrence in Python like the
  demo's MATLAB loops; ``vectorised`` evaluates the same recurrence in NumPy.

Only straight-heading transitions are compared (flat, stairs, convex, concave,
inclined): the baseline is one-dimensional and does not apply to the circular terrain's
heading changes. The whole-plan timing covers every kind. BLAS is pinned to one thread
(the fits' least squares are tiny; threads only add noise on a shared machine).

Run::

    .venv/bin/python bench/bench_planner.py            # default: seeds 0 1 2, 25 steps
    .venv/bin/python bench/bench_planner.py --quick    # one seed, fewer repeats
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.append(str(Path(__file__).resolve().parents[1]))

import psp_opt.planning.heuristic_steps as heuristic_steps_module  # noqa: E402
import psp_opt.planning.planner as planner_module  # noqa: E402
from bench.numerical_baseline import (  # noqa: E402
    TransitionCase,
    axes,
    cases_from_plan,
    closed_form_transition,
    numerical_transition,
)
from psp_opt.planning.planner import plan_walk  # noqa: E402
from psp_opt.terrain.generators import TERRAIN_KINDS, make_terrain  # noqa: E402

STRAIGHT_KINDS = ("flat", "stairs", "convex", "concave", "inclined")


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _fmt_time(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:.0f} us"
    if s < 1.0:
        return f"{s * 1e3:.2f} ms"
    return f"{s:.2f} s"


def collect_cases(kinds, seeds, n_steps) -> tuple[list[TransitionCase], int, list[str]]:
    cases, skipped, failures = [], 0, []
    for kind in kinds:
        for seed in seeds:
            try:
                plan = plan_walk(make_terrain(kind, n_steps, seed), n_steps)
            except Exception as exc:  # a plan that fails is reported, not fatal
                failures.append(f"{kind} seed {seed}: {type(exc).__name__}: {exc}")
                continue
            for c in cases_from_plan(plan):
                if c.straight:
                    cases.append(c)
                else:
                    skipped += 1
    return cases, skipped, failures


def compare(cases, repeats_cf: int, repeats_num: int):
    rows = []
    for c in cases:
        cf = closed_form_transition(c)
        loop = numerical_transition(c, "loop")
        vec = numerical_transition(c, "vectorised")
        rows.append(
            {
                "kind": c.terrain_kind,
                "t_cf": _median_time(lambda c=c: closed_form_transition(c), repeats_cf),
                "t_loop": _median_time(lambda c=c: numerical_transition(c, "loop"), repeats_num),
                "t_vec": _median_time(
                    lambda c=c: numerical_transition(c, "vectorised"), repeats_num
                ),
                "ds": abs(loop.s_m - cf.s_m),
                "dv": abs(loop.sd_mps - cf.sd_mps),
                "dt": abs(loop.t_s - cf.t_s),
                "dlf": abs(loop.lateral_foot_m - cf.lateral_foot_m)
                if math.isfinite(cf.time_to_apex_s)
                else math.nan,
                "loop_vs_vec": max(abs(loop.s_m - vec.s_m), abs(loop.sd_mps - vec.sd_mps)),
                "iters": loop.iterations if math.isfinite(cf.time_to_apex_s) else -1,
                "converged": loop.converged or not math.isfinite(cf.time_to_apex_s),
                "replan": _replan_error(c, cf),
            }
        )
    return rows


def _replan_error(c: TransitionCase, cf) -> float:
    """How far the rebuilt closed-form transition is from the one recorded in the plan (m)."""
    e, _ = axes(c.nxt.heading_rad)
    return abs(cf.s_m - float(e @ c.planned_transition_W[:2]))


def _stat(vals, fn) -> float:
    v = np.asarray([x for x in vals if math.isfinite(x)])
    return float(fn(v)) if v.size else math.nan


def transition_table(rows) -> str:
    out = [
        "| terrain | n | closed form | baseline (loop) | baseline (vectorised) "
        "| ratio loop / vec | max / median dx (mm) | max / median dv (mm/s) "
        "| max / median d l_f (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    groups = [(k, [r for r in rows if r["kind"] == k]) for k in STRAIGHT_KINDS]
    groups.append(("all", rows))
    for name, rs in groups:
        if not rs:
            continue
        t_cf = np.median([r["t_cf"] for r in rs])
        t_loop = np.median([r["t_loop"] for r in rs])
        t_vec = np.median([r["t_vec"] for r in rs])

        def mm(key, scale=1e3, rs=rs):
            vals = [r[key] for r in rs]
            return f"{scale * _stat(vals, np.max):.3f} / {scale * _stat(vals, np.median):.3f}"

        out.append(
            f"| {name} | {len(rs)} | {_fmt_time(t_cf)} | {_fmt_time(t_loop)} | "
            f"{_fmt_time(t_vec)} | {t_loop / t_cf:.0f}x / {t_vec / t_cf:.0f}x | "
            f"{mm('ds')} | {mm('dv')} | {mm('dlf')} |"
        )
    return "\n".join(out)


def _count_transitions(terrain, n_steps: int) -> int:
    """find_transition calls in one plan_walk (the planning modules' names, wrapped briefly)."""
    modules = (planner_module, heuristic_steps_module)
    originals = [m.find_transition for m in modules]
    calls = []

    def counting(*args, **kwargs):
        calls.append(1)
        return originals[0](*args, **kwargs)

    for m in modules:
        m.find_transition = counting
    try:
        plan_walk(terrain, n_steps)
    finally:
        for m, original in zip(modules, originals, strict=True):
            m.find_transition = original
    return len(calls)


def plan_table(kinds, n_steps, seed, repeats, t_cf, t_loop, t_vec) -> str:
    out = [
        f"| terrain | plan_walk({n_steps} steps), median of {repeats} | find_transition calls "
        "| closed-form share | projected with baseline (loop / vectorised) |",
        "|---|---|---|---|---|",
    ]
    for kind in kinds:
        terrain = make_terrain(kind, n_steps, seed)
        try:
            plan_walk(terrain, n_steps)  # warm-up
        except Exception as exc:
            out.append(f"| {kind} | failed: {type(exc).__name__}: {exc} | | | |")
            continue
        t_plan = _median_time(lambda terrain=terrain: plan_walk(terrain, n_steps), repeats)
        n = _count_transitions(terrain, n_steps)
        share = n * t_cf / t_plan
        if kind in STRAIGHT_KINDS:
            p_loop = _fmt_time(t_plan + n * (t_loop - t_cf))
            p_vec = _fmt_time(t_plan + n * (t_vec - t_cf))
            proj = f"{p_loop} / {p_vec}"
        else:
            proj = "n/a (heading changes)"
        out.append(f"| {kind} | {_fmt_time(t_plan)} | {n} | {100 * share:.1f} % | {proj} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=3, help="repeats per baseline transition")
    ap.add_argument("--cf-repeats", type=int, default=25, help="repeats per closed-form one")
    ap.add_argument("--plan-repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="seed 0, 1 repeat, 3 plan repeats")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.repeats, args.cf_repeats, args.plan_repeats = [0], 1, 10, 3

    print(
        f"# psp-opt planner benchmark\n\nPython {platform.python_version()}, NumPy "
        f"{np.__version__}, {platform.machine()}, {os.cpu_count()} CPUs, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; seeds "
        f"{args.seeds}, {args.steps}-step plans; times are medians (time.perf_counter).\n"
    )
    cases, skipped, failures = collect_cases(TERRAIN_KINDS, args.seeds, args.steps)
    for f in failures:
        print(f"plan failed, skipped: {f}")
    t0 = time.perf_counter()
    rows = compare(cases, args.cf_repeats, args.repeats)
    wall = time.perf_counter() - t0
    print(
        f"## Step transition + lateral foot, per transition ({len(rows)} straight-heading "
        f"transitions; {skipped} heading-change transitions (circular) skipped: the 1D "
        "baseline does not apply)\n"
    )
    print(transition_table(rows))
    iters = [r["iters"] for r in rows if r["iters"] >= 0]
    n_stop = sum(1 for r in rows if r["iters"] < 0)
    print(
        f"\ndx, dv: transition position and velocity along the heading, baseline (loop) minus "
        f"closed form; d l_f: lateral foot (unclamped). Lateral search: {len(iters)} "
        f"transitions, iterations median {np.median(iters):.0f} / max {max(iters)} "
        f"(+1 first evaluation), all converged: {all(r['converged'] for r in rows)}; "
        f"{n_stop} transitions onto a stopping step have no apex (no lateral search, "
        f"capture point in closed form). Loop vs vectorised baseline: max "
        f"{max(r['loop_vs_vec'] for r in rows):.1e}. Closed form vs plan's recorded "
        f"transition: max {max(r['replan'] for r in rows):.1e} m. Comparison wall time "
        f"{wall:.1f} s.\n"
    )
    t_cf = float(np.median([r["t_cf"] for r in rows]))
    t_loop = float(np.median([r["t_loop"] for r in rows]))
    t_vec = float(np.median([r["t_vec"] for r in rows]))
    print(f"## Whole plan (seed {args.seeds[0]})\n")
    print(
        plan_table(TERRAIN_KINDS, args.steps, args.seeds[0], args.plan_repeats, t_cf, t_loop, t_vec)
    )
    print(
        "\nfind_transition calls: one per step and fixed-point iteration of the transition / "
        "CoM-surface loop. Projection: plan time + calls x (baseline - closed form) per "
        "transition; circular plans change heading, where the 1D baseline does not apply."
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
