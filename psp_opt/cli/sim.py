"""``psp simulate`` and ``psp playback``: the Drake biped (needs the ``sim`` extra).

Drake is imported only when a command runs.

``psp simulate --terrain KIND --steps N --seed S [--plan plan.json] [--push SPEC ...]
[--record sim.html] [--controller robust|track] [--robot robot.toml] [--world world.toml]
--out sim.json [--plot sim.png]``
    Plan a walk (or read ``--plan``) and execute it in Drake
    (:func:`psp_opt.sim.plan_adapter.simulate_plan`), with a progress bar in simulated
    seconds on stderr (:class:`psp_opt.sizes.SimulatedTimeBar`, shown once the run has
    taken a second); writes psp-sim/1. Exit code 1 if the
    robot fell. Prints the touchdowns of plan steps apart from the closing touchdown the
    simulator adds after the plan's end (index ``len(plan.steps)``, ``"closing": true`` in
    psp-sim/1), every re-placed foothold (``re-placed steps:``, plan step indices with the
    sagittal and lateral move; :mod:`psp_opt.sim.replacements`) and the warnings. The Drake
    biped is built from the plan's robot (``--robot``, or the built-in one); with ``--plan``,
    ``--robot`` must be the robot the plan was made for. ``--world`` makes the simulated
    world differ from the controller's model (:func:`psp_opt.control.world.load_world`).

``psp playback plan.json [--record plan.html] [--robot robot.toml]``
    Kinematic replay of a plan (IK from CoM and feet, no dynamics) in meshcat, on the
    plan's robot (``--robot``, if given, must be that robot).
"""

from __future__ import annotations

import argparse
import contextlib

from psp_opt.cli.args import (
    add_allow_large,
    add_robot,
    add_seed,
    add_terrain_kind,
    check_outputs,
    check_plan_robot,
    positive_int,
    require_drake,
    robot_from_args,
)


def _load_or_plan(args: argparse.Namespace):
    from psp_opt.plan import Plan

    if args.plan:
        plan = Plan.from_json(args.plan)
        check_plan_robot(plan, args, f"--plan {args.plan!r}")
        return plan
    from psp_opt.cli.plan import check_plan_size
    from psp_opt.planning import plan_walk

    check_plan_size(args.steps, 0.005, args.allow_large)
    robot = robot_from_args(args)
    from psp_opt.terrain.generators import make_terrain

    terrain = make_terrain(args.terrain, args.steps, args.seed)
    return plan_walk(terrain, args.steps, robot=robot)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``psp simulate``: execute a plan in Drake and write psp-sim/1."""
    check_outputs(
        args, ("--out", "out", False), ("--plot", "plot", True), ("--record", "record", False)
    )
    require_drake("simulate")
    plan = _load_or_plan(args)  # before Drake's slow imports: bad plans fail fast
    from psp_opt.control.world import load_world

    world = load_world(args.world) if args.world else None
    from psp_opt.files import atomic_path
    from psp_opt.sim.controller import ControllerGains
    from psp_opt.sim.plan_adapter import parse_push, simulate_plan
    from psp_opt.sim.simulate import SimulationConfig
    from psp_opt.sizes import SimulatedTimeBar

    pushes = [parse_push(spec, plan) for spec in args.push]
    gains = ControllerGains()
    if args.controller == "track":
        gains = ControllerGains(robust_dp=False, lateral_dp=False, replacement="dcm")
    config = SimulationConfig(gains=gains)
    with contextlib.ExitStack() as stack:
        html = stack.enter_context(atomic_path(args.record)) if args.record else None
        bar = stack.enter_context(SimulatedTimeBar("psp simulate"))
        result = simulate_plan(plan, pushes, config, record_html=html, world=world, progress=bar)
    result.write_json(args.out)
    if args.plot:
        from psp_opt.sim.plots import plot_simulation

        with atomic_path(args.plot) as tmp:
            plot_simulation(result, plan, tmp)
    ticks = result.qp_tick_wall_s
    wheels = result.to_dict()["wheels"]
    print(
        f"{'FELL' if result.fell else 'ok'}: {touchdown_summary(result)}, "
        f"{result.sim_seconds:.2f} s simulated in {result.wall_seconds:.2f} s "
        f"(real-time factor {result.real_time_factor:.2f}, "
        f"QP tick {1e3 * (ticks.mean() if ticks.size else 0):.2f} ms), wheels up to "
        f"{max(wheels['max_abs_speed']):.0f} of {wheels['speed_max']:.0f} rad/s, saturated "
        f"{100 * max(wheels['saturated_fraction']):.1f} % of ticks -> {args.out}"
    )
    print_sim_replacements(result, plan)
    return 1 if result.fell else 0


def touchdown_summary(result) -> str:
    """``5 touchdowns (plan steps 1-5) and the closing touchdown``: the touchdowns of plan
    steps counted apart from the closing one the simulator adds after the plan's end."""
    steps = sorted({int(td.step) for td in result.plan_touchdowns})
    span = "" if not steps else f" (plan steps {steps[0]}-{steps[-1]})"
    if steps and len(steps) == 1:
        span = f" (plan step {steps[0]})"
    closing = "the closing touchdown" if result.closing_touchdown else "no closing touchdown"
    return f"{len(result.plan_touchdowns)} touchdowns{span} and {closing}"


def print_sim_replacements(result, plan) -> None:
    """Print every re-placed foothold of a Drake run (``re-placed steps: ...``: plan step
    indices, sagittal and lateral moves of the foothold in force from the plan's), where the
    closing touchdown landed, then the plan's warnings and any binding limit."""
    import numpy as np

    from psp_opt.sim.replacements import binding_warnings, format_moves, moves_from_touchdowns

    moves = moves_from_touchdowns(
        result.touchdowns, [s.heading_rad for s in plan.steps], result.recovery_events
    )
    print(f"re-placed steps: {format_moves(moves)}")
    td = result.closing_touchdown
    if td is not None:
        miss = float(np.linalg.norm(np.asarray(td.actual_W) - np.asarray(td.planned_W)))
        print(
            f"closing touchdown (index {td.step}, the {td.foot} foot beside step "
            f"{td.step - 1}'s after the plan's end): {100 * miss:.1f} cm from its target"
        )
    for w in (*plan.warnings, *binding_warnings(moves, plan.warnings)):
        print(f"warning: {w}")


def cmd_playback(args: argparse.Namespace) -> int:
    """``psp playback``: IK replay of a plan in meshcat."""
    check_outputs(args, ("--record", "record", False))
    require_drake("playback")
    from psp_opt.plan import Plan

    plan = Plan.from_json(args.plan)  # before Drake's slow imports: bad plans fail fast
    check_plan_robot(plan, args, f"plan {args.plan!r}")
    from psp_opt.files import atomic_path
    from psp_opt.sim.playback import playback, serve_playback

    if not args.record:  # a live viewer on localhost until Ctrl-C
        err = serve_playback(plan)
        print(f"posed {err.size} frames, CoM pose error max {1e3 * err.max():.2f} mm")
        return 0
    with contextlib.ExitStack() as stack:
        html = stack.enter_context(atomic_path(args.record)) if args.record else None
        err = playback(plan, record_html=html)
    print(
        f"posed {err.size} frames, CoM pose error max {1e3 * err.max():.2f} mm"
        + (f" -> {args.record}" if args.record else "")
    )
    return 0


def add_commands(subparsers) -> None:
    """Add ``simulate`` and ``playback`` to the ``psp`` sub-parsers."""
    sim = subparsers.add_parser(
        "simulate",
        help="execute a plan on the Drake biped (whole-body QP, real contact)",
        description="Plan a walk (or read --plan) and execute it in Drake; writes psp-sim/1.",
    )
    add_terrain_kind(sim, default="flat")
    sim.add_argument("--steps", type=positive_int, default=6, help="number of steps to plan")
    add_seed(sim)
    sim.add_argument("--plan", help="psp-plan/1 JSON to execute instead of planning")
    sim.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="SPEC",
        help='force pulse "step=K,force=F,direction=sagittal|lateral,duration=D,phase=P" '
        "(repeatable): F newtons (signed: negative pushes backward, or to the right of the "
        "step's heading) along (sagittal, default) or across (lateral) step K's heading for "
        "D seconds (default 0.1), starting at the fraction P in [0, 1] (default 0.5) of "
        "step K's single support",
    )
    sim.add_argument("--record", help="write a self-contained meshcat replay (HTML)")
    sim.add_argument("--out", required=True, help="psp-sim/1 JSON output")
    sim.add_argument("--plot", help="write a figure of the run (PNG)")
    add_robot(sim)
    sim.add_argument(
        "--world",
        metavar="FILE",
        help="TOML/JSON of the world's errors the controller does not model: mass_fraction "
        "(payload), friction_coefficient (floor), com_offset_m [x, y, z], com_position_noise_m, "
        "com_velocity_noise_mps, latency_s, seed",
    )
    add_allow_large(sim)
    sim.add_argument(
        "--controller",
        choices=("robust", "track"),
        default="robust",
        help="robust: the robust controller (DP first stage, recovery horizons; default); "
        "track: plan tracking with the capture-point step adjustment only",
    )
    sim.set_defaults(func=cmd_simulate)

    play = subparsers.add_parser(
        "playback",
        help="kinematic replay of a plan on the biped (IK from CoM and feet, no dynamics)",
    )
    play.add_argument("plan", help="psp-plan/1 JSON")
    play.add_argument("--record", help="write a self-contained meshcat replay (HTML)")
    add_robot(play)
    play.set_defaults(func=cmd_playback)
