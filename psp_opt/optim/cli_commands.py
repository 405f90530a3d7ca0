"""CLI sub-command of the keyframe optimiser: ``optimize``.

``psp optimize --terrain KIND --steps N --seed S [--speed 0.6] [--robustness-weight W]
--out plan.json [--plot plan.png]``
    Optimise keyframes, CoM surfaces and footholds over a generated terrain (CasADi +
    IPOPT, warm-started from the heuristic planner) and write psp-plan/1 JSON with an
    ``"optimizer"`` block (status, solve_seconds, iterations, objective, ...).
"""

from __future__ import annotations

import time

from psp_opt.cli import finite_float, positive_int
from psp_opt.errors import InvalidParameterError
from psp_opt.optim.keyframe_nlp import DEFAULT_ROBUSTNESS_WEIGHT


def cmd_optimize(args) -> int:
    """``psp optimize``: optimise a plan and write it (and a plot)."""
    from psp_opt.optim.keyframe_nlp import optimize_plan
    from psp_opt.terrain.generators import make_terrain

    if args.steps < 2:
        raise InvalidParameterError(f"--steps must be at least 2 to optimise, got {args.steps}")
    if not 0.05 <= args.speed <= 2.0:
        raise InvalidParameterError(f"--speed must be in 0.05..2 m/s, got {args.speed}")
    if args.robustness_weight < 0.0:
        raise InvalidParameterError(
            f"--robustness-weight must be >= 0, got {args.robustness_weight}"
        )
    terrain = make_terrain(args.terrain, args.steps, args.seed)
    t0 = time.perf_counter()
    plan = optimize_plan(
        terrain,
        args.steps,
        speed_mps=args.speed,
        robustness_weight=args.robustness_weight,
    )
    total = time.perf_counter() - t0
    plan.to_json(args.out)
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
        from psp_opt.viz.plan_plots import plot_plan_summary, save_figure

        save_figure(plot_plan_summary(plan), args.plot)
        print(f"plot -> {args.plot}")
    return 0


def add_commands(subparsers) -> None:
    """Add ``optimize`` to the main CLI's sub-parsers."""
    from psp_opt.terrain.generators import TERRAIN_KINDS

    p = subparsers.add_parser(
        "optimize", help="optimise keyframes, CoM surfaces and footholds (CasADi + IPOPT)"
    )
    p.add_argument("--terrain", choices=TERRAIN_KINDS, required=True, help="terrain kind")
    p.add_argument("--steps", type=positive_int, required=True, help="number of steps (>= 2)")
    p.add_argument("--seed", type=int, default=0, help="terrain seed (default 0)")
    p.add_argument("--speed", type=finite_float, default=0.6, help="mean apex speed goal, m/s")
    p.add_argument(
        "--robustness-weight",
        type=finite_float,
        default=DEFAULT_ROBUSTNESS_WEIGHT,
        help="weight of the recoverable-push margin (default 5, 0 switches it off)",
    )
    p.add_argument("--out", required=True, help="output plan JSON")
    p.add_argument("--plot", help="write a summary figure (PNG)")
    p.set_defaults(func=cmd_optimize)
