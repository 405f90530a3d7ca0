"""Do plans designed for recovery recover larger pushes? Heuristic vs optimised plans, closed loop.

    PYTHONPATH=. .venv/bin/python -m bench.bench_robust_plans [--cases convex:41,inclined:42]
        [--steps 8] [--push-step 2] [--phase 0.5] [--directions forward,inward,outward]
        [--iterations 4] [--dv-max-sagittal 1.6] [--dv-max-lateral 1.6] [--weight 5]
        [--run-timeout 45] [--no-viability]

For every terrain (kind:seed) three plans on the same foothold hints: the heuristic one
(:func:`~psp_opt.planning.planner.plan_walk`), the keyframe NLP's with the robustness term at
``--weight`` (:func:`~psp_opt.optim.keyframe_nlp.optimize_plan`; its term is the push that
re-placing the next foothold absorbs, :mod:`psp_opt.optim.keyframe.robustness`) and the NLP's
with weight 0. For each plan and direction: the largest velocity impulse (m/s) at ``--phase``
of step ``--push-step``'s single support that the *reduced* closed loop
(:func:`~psp_opt.control.closed_loop.simulate_plan_closed_loop`, the normal robust controller,
foot re-placement on) recovers, judged as :func:`psp_opt.control.robustness.largest_push`
judges it (the run finishes the plan, the flywheel moment within the robot's limit); by
bisection over ``[0, dv_max]`` **without testing dv_max itself** (a failing run is the slow
one): ``--iterations`` halvings, so a value is a lower bound with resolution
``dv_max / 2^iterations``, and ``dv_max - resolution`` means "at least that". A run using
more than ``--run-timeout`` seconds of CPU time (not wall time: the machine is shared)
counts as a failure (counted in the table's ``t/o``; 0 waits
forever). Also printed: the NLP's surrogate (``sur``, m/s, the soft minimum for that step and
direction) and the reduced model's viability limit under the loop's rules (``via``,
``bench_robustness.LOOP_MODEL``, reachable blocks; nan: none found). No timed assertions.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.bench_robustness import LOOP_MODEL, _limit  # noqa: E402
from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop  # noqa: E402
from psp_opt.control.robustness import signed_push  # noqa: E402
from psp_opt.errors import InfeasiblePlanError  # noqa: E402
from psp_opt.optim.keyframe.room import PUSH_DIRECTIONS as SURROGATE_DIRECTIONS  # noqa: E402
from psp_opt.optim.keyframe_nlp import (  # noqa: E402
    DEFAULT_ROBUSTNESS_WEIGHT,
    design_from_plan,
    get_nlp,
    optimize_plan,
)
from psp_opt.planning import footholds_from_terrain, plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


class _RunTimeout(BaseException):
    """A closed-loop run over its time budget (a BaseException: no ``except Exception`` in
    the loop swallows it; raised inside an IPOPT solve it comes back as KeyboardInterrupt,
    :func:`psp_opt.optim.ipopt.interruptible`)."""


_ALARM = {"rang": False}


def _on_alarm(signum, frame):
    _ALARM["rang"] = True
    raise _RunTimeout


def recovered(plan, direction: str, step: int, phase: float, dv: float, timeout_s: float):
    """``(True / False, timed out)``: the closed loop recovers the push (as ``largest_push``
    judges: the run finishes, the flywheel moment within the limit)."""
    axis, sign = signed_push(plan, step, direction)
    d = Disturbance(sign * dv, axis, step=step, phase=phase)
    _ALARM["rang"] = False
    if timeout_s > 0:
        signal.signal(signal.SIGPROF, _on_alarm)
        signal.setitimer(signal.ITIMER_PROF, timeout_s)
    try:
        r = simulate_plan_closed_loop(plan, [d])
    except InfeasiblePlanError:
        return False, False
    except (_RunTimeout, KeyboardInterrupt):  # raised inside IPOPT: CasADi reports it so
        if not _ALARM["rang"]:
            raise
        return False, True
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0)
    return r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm + 1e-9, False


def bisect(plan, direction, step, phase, dv_max, iterations, timeout_s):
    """``(largest recovered dv (m/s), timeouts)``; dv_max itself is never tried."""
    lo, hi, timeouts = 0.0, float(dv_max), 0
    for _ in range(int(iterations)):
        mid = 0.5 * (lo + hi)
        ok, late = recovered(plan, direction, step, phase, mid, timeout_s)
        timeouts += late
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo, timeouts


def plans_of(kind: str, seed: int, steps: int, weight: float) -> dict:
    """``(terrain, plans)``: the terrain and its three plans by name."""
    terrain = make_terrain(kind, steps, seed)
    plans = {
        "heuristic": plan_walk(terrain, steps),
        "optimised": optimize_plan(terrain, steps, robustness_weight=weight),
        "weight 0": optimize_plan(terrain, steps, robustness_weight=0.0),
    }
    return terrain, plans


def surrogate(terrain, plan, steps: int, step: int) -> dict:
    """The NLP's surrogate (m/s) per direction at ``step`` for any plan on the path's hints."""
    hints = list(footholds_from_terrain(terrain, steps))
    nlp = get_nlp(steps)
    data = nlp.problem_data(terrain, hints)
    margins = nlp.robustness_margins(design_from_plan(plan, hints), data)[step - 1]
    return dict(zip(SURROGATE_DIRECTIONS, margins, strict=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="convex:41,inclined:42,circular:43")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--push-step", type=int, default=2)
    ap.add_argument("--phase", type=float, default=0.5)
    ap.add_argument("--directions", default="forward,inward,outward")
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--dv-max-sagittal", type=float, default=1.6)
    ap.add_argument("--dv-max-lateral", type=float, default=1.6)
    ap.add_argument("--weight", type=float, default=DEFAULT_ROBUSTNESS_WEIGHT)
    ap.add_argument("--run-timeout", type=float, default=45.0, help="CPU s per run; 0: none")
    ap.add_argument("--no-viability", action="store_true")
    args = ap.parse_args(argv)
    t0, rows = time.perf_counter(), []
    for case in args.cases.split(","):
        kind, seed = case.split(":")
        terrain, plans = plans_of(kind, int(seed), args.steps, args.weight)
        for direction in args.directions.split(","):
            axis = "sagittal" if direction in ("forward", "backward") else "lateral"
            dv_max = args.dv_max_sagittal if axis == "sagittal" else args.dv_max_lateral
            cells = []
            for name, plan in plans.items():
                dv, late = bisect(
                    plan,
                    direction,
                    args.push_step,
                    args.phase,
                    dv_max,
                    args.iterations,
                    args.run_timeout,
                )
                sur = surrogate(terrain, plan, args.steps, args.push_step)[direction]
                via = float("nan")
                if not args.no_viability:
                    via = _limit(plan, args.push_step, direction, args.phase, **LOOP_MODEL)
                cells.append((dv, late, sur, via))
                print(
                    f"  {case} {direction} {name}: dv {dv:.3f} t/o {late} sur {sur:.3f} "
                    f"via {via:.3f} ({time.perf_counter() - t0:.0f} s)",
                    file=sys.stderr,
                )
            rows.append((case, direction, cells))
    _print_table(rows, args)
    print(f"({time.perf_counter() - t0:.0f} s wall)")
    return 0


def _print_table(rows, args) -> None:
    names = ("heuristic", "optimised", "weight 0")
    head = f"{'terrain':<12} {'direction':<9}" + "".join(
        f" | {n:>9}: {'dv':>5} {'t/o':>3} {'sur':>5} {'via':>5}" for n in names
    )
    print(head)
    print("-" * len(head))
    for case, direction, cells in rows:
        line = f"{case:<12} {direction:<9}"
        for dv, late, sur, via in cells:
            line += f" | {'':>9}  {dv:5.3f} {late:>3d} {sur:5.3f} {via:5.3f}"
        print(line)
    res_s = args.dv_max_sagittal / 2**args.iterations
    res_l = args.dv_max_lateral / 2**args.iterations
    print(
        f"({args.steps}-step plans, push at step {args.push_step}, phase {args.phase}; "
        f"optimised: weight {args.weight}; dv by {args.iterations} halvings, resolution "
        f"{res_s:.3f} m/s sagittal, {res_l:.3f} m/s lateral; sur: the NLP's surrogate; "
        f"via: viability limit under the loop's rules)"
    )


if __name__ == "__main__":
    raise SystemExit(main())
