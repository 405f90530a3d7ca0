"""``psp plan``: plan a walk over a generated or loaded terrain and write psp-plan/1 JSON."""

from __future__ import annotations

import argparse
import time

from psp_opt.cli.args import add_seed, add_terrain_kind, finite_float, positive_int
from psp_opt.errors import InvalidParameterError


def plan_from_args(args: argparse.Namespace):
    """``(plan, planning seconds)`` for the ``plan`` command's arguments."""
    from psp_opt.planning import PlannerOptions, footholds_from_terrain, load_keyframes, plan_walk
    from psp_opt.terrain.blocks import load_terrain
    from psp_opt.terrain.generators import make_terrain

    if args.terrain_file:
        terrain = load_terrain(args.terrain_file)
    else:
        terrain = make_terrain(args.terrain, args.steps, args.seed)
    options = PlannerOptions(dt_s=args.dt)
    keyframes = load_keyframes(args.keyframes_file) if args.keyframes_file else None
    n = args.steps
    if keyframes is not None and len(keyframes) < n:
        raise InvalidParameterError(
            f"--steps {n} but the keyframes file has only {len(keyframes)} keyframes"
        )
    if keyframes is not None:
        keyframes = keyframes[:n]
    hints = footholds_from_terrain(
        terrain, n, list(range(n - 1, -1, -1)) if args.backward else None
    )
    t0 = time.perf_counter()
    plan = plan_walk(
        terrain,
        n,
        keyframes=keyframes,
        hints=hints,
        speed_mps=args.speed,
        options=options,
        backward=args.backward,
    )
    return plan, time.perf_counter() - t0


def write_summary_plot(plan, path: str) -> None:
    """The plan's summary figure as PNG (announced on stdout)."""
    from psp_opt.viz import plot_plan_summary, save_figure

    save_figure(plot_plan_summary(plan), path)
    print(f"plot -> {path}")


def print_margins(plan) -> None:
    """One line of the plan's limit margins, then its warnings."""
    m = plan.margins()
    print(
        f"flywheel moment <= {m['max_flywheel_torque_nm']:.2f} N m "
        f"(limit {plan.robot.flywheel_torque_max_nm}), friction angle <= "
        f"{m['max_friction_angle_deg']:.1f} deg, legs {m['leg_length_min_m']:.3f}.."
        f"{m['leg_length_max_m']:.3f} m"
    )
    for w in plan.warnings:
        print(f"warning: {w}")


def cmd_plan(args: argparse.Namespace) -> int:
    """``psp plan``: plan and write psp-plan/1 JSON (and a plot)."""
    plan, seconds = plan_from_args(args)
    plan.to_json(args.out)
    print(
        f"planned {len(plan.steps)} steps over {plan.duration_s:.2f} s in "
        f"{seconds * 1e3:.1f} ms -> {args.out}"
    )
    print_margins(plan)
    if args.plot:
        write_summary_plot(plan, args.plot)
    return 0


def add_commands(subparsers) -> None:
    """Add ``plan`` to the ``psp`` sub-parsers."""
    p = subparsers.add_parser("plan", help="plan a walk and write psp-plan/1 JSON")
    src = p.add_mutually_exclusive_group(required=True)
    add_terrain_kind(src)
    src.add_argument("--terrain-file", help="terrain file (TOML or JSON list of blocks)")
    p.add_argument("--keyframes-file", help="keyframes file (TOML or JSON)")
    p.add_argument("--steps", type=positive_int, required=True, help="number of steps")
    add_seed(p)
    p.add_argument("--speed", type=finite_float, default=0.6, help="average apex speed, m/s")
    p.add_argument("--dt", type=finite_float, default=0.005, help="sampling period, s")
    p.add_argument(
        "--backward", action="store_true", help="walk backward, retracing the path from its far end"
    )
    p.add_argument("--out", required=True, help="output plan JSON")
    p.add_argument("--plot", help="write a summary figure (PNG)")
    p.set_defaults(func=cmd_plan)
