"""``psp optimize``: optimise keyframes, CoM surfaces and footholds (CasADi + IPOPT).

``psp optimize --terrain KIND --steps N --seed S [--speed 0.6] [--robustness-weight W]
[--robot robot.toml] --out plan.json [--plot plan.png]``
    Optimise over a generated terrain, warm-started from the heuristic planner
    (:func:`psp_opt.optim.keyframe_nlp.optimize_plan`), and write psp-plan/1 JSON with an
    ``"optimizer"`` block (status, solve_seconds, iterations, objective, ...). IPOPT
    stopping without success is an error (exit 2) naming its status, unless
    ``--allow-fallback``.
"""

from __future__ import annotations

import argparse
import time

from psp_opt.cli.args import (
    add_allow_large,
    add_robot,
    add_seed,
    add_speed,
    add_terrain_kind,
    announce,
    number,
    robot_from_args,
)
from psp_opt.cli.plan import write_summary_plot

MAX_ROBUSTNESS_WEIGHT = 1.0e4
"""Largest ``--robustness-weight``: far above the useful range (default 5), far below
weights that overflow IPOPT's scaling."""


def check_nlp_size(n_steps: int, allow_large: bool) -> bool:
    """Refuse a keyframe NLP above :data:`psp_opt.sizes.MAX_NLP_VARIABLES` variables; return
    whether it is a large job that ``allow_large`` accepts (it then shows progress)."""
    from psp_opt.sizes import MAX_NLP_VARIABLES, check_size, is_large, nlp_variables_estimate

    est = check_size(
        f"keyframe NLP variables ({n_steps} steps)",
        nlp_variables_estimate(n_steps),
        MAX_NLP_VARIABLES,
        allow_large,
        announce,
    )
    return is_large(est, MAX_NLP_VARIABLES)


def cmd_optimize(args: argparse.Namespace) -> int:
    """``psp optimize``: optimise a plan and write it (and a plot)."""
    from psp_opt.cli.args import check_outputs
    from psp_opt.optim.keyframe_nlp import optimize_plan
    from psp_opt.sizes import StageProgress, show_progress
    from psp_opt.terrain.generators import make_terrain

    check_outputs(args, ("--out", "out", False), ("--plot", "plot", True))
    large = check_nlp_size(args.steps, args.allow_large)
    robot = robot_from_args(args)
    terrain = make_terrain(args.terrain, args.steps, args.seed)
    names = ("warm start + IPOPT", "write", *(("plot",) if args.plot else ()))
    with StageProgress(names, "psp optimize", show_progress(large)) as stages:
        stages.start("warm start + IPOPT")
        t0 = time.perf_counter()
        plan = optimize_plan(
            terrain,
            args.steps,
            speed_mps=args.speed,
            robustness_weight=robustness_weight_from_args(args),
            allow_fallback=args.allow_fallback,
            robot=robot,
        )
        total = time.perf_counter() - t0
        stages.start("write")
        plan.to_json(args.out)
        if args.plot:
            stages.start("plot")
            write_summary_plot(plan, args.plot, quiet=True)
    opt = plan.extra["optimizer"]
    print(
        f"optimised {len(plan.steps)} steps over {plan.duration_s:.2f} s: IPOPT {opt['status']} "
        f"in {opt['iterations']} iterations, {opt['solve_seconds'] * 1e3:.1f} ms "
        f"(total {total * 1e3:.0f} ms), objective {opt['objective']:.4g} "
        f"(warm start {opt['warm_start_objective']:.4g}) -> {args.out}"
    )
    m = plan.margins()
    print(
        f"flywheel moment <= {m['max_flywheel_torque_nm']:.2f} N m, friction angle <= "
        f"{m['max_friction_angle_deg']:.1f} deg, legs {m['leg_length_min_m']:.3f}.."
        f"{m['leg_length_max_m']:.3f} m, smallest recoverable sigma "
        f"{min(opt['recoverability_sigma_max']):.3g}"
    )
    for w in plan.warnings:
        print(f"warning: {w}")
    if args.plot:
        print(f"plot -> {args.plot}")
    return 0


HELP_DEFAULT_ROBUSTNESS_WEIGHT = 5.0
"""The default ``--robustness-weight`` the help text names: that of
:data:`psp_opt.optim.keyframe.options.DEFAULT_ROBUSTNESS_WEIGHT`, which is read only when
the command runs (it imports numpy and the planner; ``psp --help`` does not), and which a
test keeps equal to this."""


def robustness_weight_from_args(args: argparse.Namespace) -> float:
    """``--robustness-weight``, or the optimiser's default when it was not given."""
    if args.robustness_weight is not None:
        return args.robustness_weight
    from psp_opt.optim.keyframe.options import DEFAULT_ROBUSTNESS_WEIGHT

    return DEFAULT_ROBUSTNESS_WEIGHT


def add_commands(subparsers) -> None:
    """Add ``optimize`` to the ``psp`` sub-parsers."""
    p = subparsers.add_parser(
        "optimize", help="optimise keyframes, CoM surfaces and footholds (CasADi + IPOPT)"
    )
    add_terrain_kind(p, required=True)
    p.add_argument("--steps", type=number(int, lo=2), required=True, help="number of steps")
    add_seed(p)
    add_speed(p, "mean apex speed goal")
    p.add_argument(
        "--robustness-weight",
        type=number(float, lo=0.0, hi=MAX_ROBUSTNESS_WEIGHT),
        default=None,
        help="weight of the re-placement robustness margin "
        f"(default {HELP_DEFAULT_ROBUSTNESS_WEIGHT:g}, 0 switches it off)",
    )
    p.add_argument(
        "--allow-fallback",
        action="store_true",
        help="when IPOPT stops without success, use its last point if it violates no "
        "constraint (default: an error naming IPOPT's status)",
    )
    add_robot(p)
    add_allow_large(p)
    p.add_argument("--out", required=True, help="output plan JSON")
    p.add_argument("--plot", help="write a summary figure (PNG)")
    p.set_defaults(func=cmd_optimize)
