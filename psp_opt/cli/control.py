"""``psp policy``, ``psp recover`` and ``psp push``: the recovery controller's commands.

``psp policy [--config F.toml] [--robot robot.toml] --out policy.npz``
    Build the sagittal DP policy (Table I defaults, overridden by
    :meth:`~psp_opt.control.dp.DPParameters.from_file`) and write it; prints the build time
    and the table size. With ``--robot``, the flywheel side (mass, gravity, torque range)
    is the robot's (:func:`dp_parameters_for_robot`).

``psp recover --initial X XDOT [--policy policy.npz] [--robot robot.toml] --out rec.json
[--plot rec.png]``
    Closed-loop recovery of one step from (X m, XDOT m/s) with the policy (built with
    Table I defaults, for ``--robot`` if given, when none is given), written as
    psp-recovery/1 (:func:`psp_opt.control.closed_loop_1d.recovery_document`). With both
    ``--policy`` and ``--robot``, the policy must have been built for that robot.

``psp push --terrain KIND --steps N [--seed S] --push-step K [--phase P] (--delta-v DV |
--force F --duration D) --direction {sagittal,lateral} [--robot robot.toml] --out push.json
[--plot push.png]``
    Plan a walk, push the robot at the fraction P of step K's single support by a velocity
    impulse of DV m/s or a force pulse of F N lasting D s, and run the robust controller in
    closed loop (:func:`psp_opt.control.closed_loop.simulate_plan_closed_loop`); prints
    every re-placed foothold (``re-placed steps:``, plan step indices with the sagittal and
    lateral move from ``nominal_footholds``; :mod:`psp_opt.sim.replacements`) and the run's
    warnings (``warning: step K: limit step_width_min was binding ...``); writes the
    run as psp-plan/1 with ``disturbances`` (and ``recovery``, ``controls``,
    ``nominal_footholds``; a force pulse adds ``samples.external_force``). A push that no
    recovery within the limits absorbs is a result, not an error: one line naming the
    violated limit and exit code 1 (``--out`` is not written).

``psp recover`` exits with 0 whether or not the state is recovered (it studies one state
and says which); bad input exits with 2.
"""

from __future__ import annotations

import argparse
import time

from psp_opt.cli.args import (
    add_allow_large,
    add_robot,
    add_seed,
    add_terrain_kind,
    announce,
    check_outputs,
    number,
    robot_from_args,
)
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError

MAX_DELTA_V_MPS = 10.0
"""Largest ``--delta-v`` magnitude (m/s), far beyond any recoverable push."""

MAX_FORCE_N = 1.0e4
"""Largest ``--force`` magnitude (N): 34 times the default robot's weight."""

MAX_DURATION_S = 10.0
"""Longest ``--duration`` (s)."""

MAX_RECOVER_POSITION_M = 100.0
"""Largest ``--initial X`` magnitude (m)."""

MAX_RECOVER_SPEED_MPS = 50.0
"""Largest ``--initial XDOT`` magnitude (m/s)."""


TABLE_ONE_DEFAULT = (
    "Table I's 1 kg pendulum; with a file, the DP's mass, gravity and torque range are the robot's"
)
"""What ``policy`` and ``recover`` use without ``--robot`` (their help text)."""


def dp_parameters_for_robot(params, args: argparse.Namespace):
    """``params`` for the robot of ``--robot``: its flywheel side (mass, gravity, torque range
    and weight) rescaled by :func:`psp_opt.control.dp.scaled_to_robot`; unchanged without
    ``--robot`` (Table I's 1 kg pendulum, or the ``--config`` file's values)."""
    if not getattr(args, "robot", None):
        return params
    from psp_opt.control.dp import scaled_to_robot

    return scaled_to_robot(params, robot_from_args(args))


def check_policy_robot(policy, args: argparse.Namespace) -> None:
    """With ``--robot``, refuse a ``--policy`` built for another robot: one line naming the
    first of mass (kg), gravity (m/s^2) and flywheel torque range (N m) that differs."""
    if not getattr(args, "robot", None):
        return
    robot, p = robot_from_args(args), policy.parameters
    lim = robot.flywheel_torque_max_nm
    checks = (
        ("mass_kg", p.mass_kg, robot.mass_kg, p.mass_kg == robot.mass_kg),
        ("gravity_mps2", p.gravity_mps2, robot.gravity_mps2, p.gravity_mps2 == robot.gravity_mps2),
        ("tau_range", list(p.tau_range), f"within ±{lim:g}", max(map(abs, p.tau_range)) <= lim),
    )
    for name, theirs, mine, ok in checks:
        if not ok:
            raise InvalidParameterError(
                f"--policy {args.policy!r} was built for another robot: its {name} is "
                f"{theirs!r}, --robot {args.robot!r} needs {mine!r} (build it with psp policy "
                f"--robot, or leave --robot out)"
            )


def cmd_policy(args: argparse.Namespace) -> int:
    """``psp policy``: build a DP policy and write it as ``.npz``."""
    from psp_opt.control.dp import DPParameters
    from psp_opt.control.policy import build_policy

    check_outputs(args, ("--out", "out", False))
    params = DPParameters.from_file(args.config) if args.config else DPParameters()
    params = dp_parameters_for_robot(params, args)
    t0 = time.perf_counter()
    policy = build_policy(params, allow_large=args.allow_large, announce=announce, progress=True)
    dt = time.perf_counter() - t0
    policy.save(args.out)
    print(
        f"built {args.out} in {dt:.3f} s: {policy.n_stages} stages x "
        f"{len(policy.states_mps)} states ({policy.table_size} entries), "
        f"{params.control_resolution[0]}x{params.control_resolution[1]} controls"
    )
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    """``psp recover``: one closed-loop step from the given state, as psp-recovery/1."""
    from psp_opt.control.closed_loop_1d import recovery_document, simulate_closed_loop
    from psp_opt.control.dp import DPParameters
    from psp_opt.control.policy import build_policy, load_policy
    from psp_opt.files import atomic_path, write_json

    check_outputs(args, ("--out", "out", False), ("--plot", "plot", True))
    x0, xd0 = args.initial
    if not (abs(x0) <= MAX_RECOVER_POSITION_M and abs(xd0) <= MAX_RECOVER_SPEED_MPS):
        raise InvalidParameterError(
            f"--initial must lie within ±{MAX_RECOVER_POSITION_M:g} m and "
            f"±{MAX_RECOVER_SPEED_MPS:g} m/s, got {x0:g} {xd0:g}"
        )
    if args.policy:
        policy = load_policy(args.policy)
        check_policy_robot(policy, args)
        build_s = float(policy.build_seconds)
    else:
        t0 = time.perf_counter()
        policy = build_policy(dp_parameters_for_robot(DPParameters(), args))
        build_s = time.perf_counter() - t0
    result = simulate_closed_loop(policy, x0, xd0)
    doc = recovery_document(policy, result, (x0, xd0), build_s)
    write_json(args.out, doc, indent=1)
    if args.plot:
        from psp_opt.viz.recovery import plot_recoveries

        with atomic_path(args.plot) as tmp:
            plot_recoveries(policy, [result], path=tmp)
    state = "recovered" if result.recovered else "NOT recovered"
    print(
        f"{state}: sigma {result.sigma[0]:.3g} -> {result.sigma[-1]:.3g} "
        f"(epsilon {result.epsilon:.3g}), J = {result.cost:.4g}; wrote {args.out}"
    )
    return 0  # a study of one state: "NOT recovered" is reported, not an exit code


def _disturbance(args: argparse.Namespace):
    """``(Disturbance, description)`` of the push command's arguments."""
    from psp_opt.control.closed_loop import Disturbance

    n, k = args.steps, args.push_step
    if k > n - 2:
        raise InvalidParameterError(
            f"--push-step {k} out of range: a {n}-step walk can be pushed at steps 0..{n - 2}"
        )
    if (args.delta_v is None) == (args.force is None):
        raise InvalidParameterError("give either --delta-v DV or --force F --duration D")
    if args.force is None:
        if args.duration is not None:
            raise InvalidParameterError("--duration goes with --force, not --delta-v")
        dist = Disturbance(args.delta_v, args.direction, step=k, phase=args.phase)
        return dist, f"{args.delta_v:+.3f} m/s"
    if args.duration is None:
        raise InvalidParameterError("--force needs --duration D (s)")
    if args.duration <= 0.0:
        raise InvalidParameterError(f"--duration must be > 0, got {args.duration!r}")
    if args.duration > MAX_DURATION_S:
        raise InvalidParameterError(
            f"--duration must be at most {MAX_DURATION_S:g} s, got {args.duration!r}"
        )
    dist = Disturbance.force_pulse(
        args.force, args.duration, args.direction, step=k, phase=args.phase
    )
    return dist, f"{args.force:+.1f} N x {args.duration:.3f} s"


def cmd_push(args: argparse.Namespace) -> int:
    """``psp push``: a pushed walk in the reduced-order closed loop, as psp-plan/1."""
    from psp_opt.cli.plan import check_plan_size
    from psp_opt.control.closed_loop import simulate_plan_closed_loop
    from psp_opt.files import atomic_path
    from psp_opt.planning import plan_walk
    from psp_opt.sizes import StageProgress, show_progress
    from psp_opt.terrain.generators import make_terrain

    check_outputs(args, ("--out", "out", False), ("--plot", "plot", True))
    dist, what = _disturbance(args)
    n = args.steps
    large = check_plan_size(n, 0.005, args.allow_large)
    robot = robot_from_args(args)
    names = ("plan", "closed loop", "write", *(("plot",) if args.plot else ()))
    with StageProgress(names, "psp push", show_progress(large)) as stages:
        stages.start("plan")
        plan = plan_walk(make_terrain(args.terrain, n, args.seed), n, robot=robot)
        stages.start("closed loop")
        t0 = time.perf_counter()
        try:
            result = simulate_plan_closed_loop(plan, [dist])
        except InfeasiblePlanError as exc:  # the push was not recovered: a result, exit 1
            failed = exc
        else:
            failed = None
            dt = time.perf_counter() - t0
            stages.start("write")
            result.plan.to_json(args.out)
            if args.plot:
                from psp_opt.viz.push import plot_push

                stages.start("plot")
                with atomic_path(args.plot) as tmp:
                    context = f"phase {args.phase:g}, {args.terrain} terrain, seed {args.seed}"
                    plot_push(result, context=context, path=tmp)
    if failed is not None:
        print(
            f"NOT recovered from a {what} {args.direction} push at step {args.push_step}: {failed}"
        )
        return 1
    print(
        f"recovered from a {what} {args.direction} push at step {args.push_step} in {dt:.2f} s; "
        f"max flywheel moment {result.max_flywheel_torque_nm:.1f} N m; wrote {args.out}"
    )
    print_closed_loop_replacements(result)
    return 0


def print_closed_loop_replacements(result) -> None:
    """Print every re-placed foothold of a closed-loop run (``re-placed steps: ...``: plan
    step indices, sagittal and lateral moves from ``nominal_footholds``, the cause), then
    the run's warnings (binding limits among them)."""
    from psp_opt.sim.replacements import binding_warnings, format_moves, moves_from_feet

    run, nominal = result.plan, result.nominal
    moves = moves_from_feet(
        [s.foot_W for s in run.steps],
        [s.foot_W for s in nominal.steps],
        [s.heading_rad for s in nominal.steps],
        result.events,
    )
    print(f"re-placed steps: {format_moves(moves)}")
    for w in (*run.warnings, *binding_warnings(moves, run.warnings)):
        print(f"warning: {w}")


def add_commands(subparsers) -> None:
    """Add ``policy``, ``recover`` and ``push`` to the ``psp`` sub-parsers."""
    p = subparsers.add_parser("policy", help="build a DP recovery policy (Eq. 13) to .npz")
    p.add_argument("--config", metavar="F", help="TOML or JSON file with DPParameters fields")
    p.add_argument("--out", required=True, metavar="policy.npz", help="output file")
    add_robot(p, TABLE_ONE_DEFAULT)
    add_allow_large(p)
    p.set_defaults(func=cmd_policy)

    r = subparsers.add_parser("recover", help="closed-loop recovery of one step (psp-recovery/1)")
    r.add_argument(
        "--initial",
        nargs=2,
        type=number(float),
        required=True,
        metavar=("X", "XDOT"),
        help="initial CoM position (m) and velocity (m/s)",
    )
    r.add_argument("--policy", metavar="policy.npz", help="policy file (default: Table I)")
    r.add_argument("--out", required=True, metavar="rec.json", help="output JSON")
    r.add_argument("--plot", metavar="rec.png", help="optional figure")
    add_robot(r, TABLE_ONE_DEFAULT)
    r.set_defaults(func=cmd_recover)

    u = subparsers.add_parser(
        "push", help="closed-loop walk with a mid-stance push (psp-plan/1 + disturbances)"
    )
    add_terrain_kind(u, required=True)
    u.add_argument(
        "--steps", type=number(int, lo=2), required=True, metavar="N", help="number of steps"
    )
    add_seed(u)
    u.add_argument(
        "--push-step", type=number(int, lo=0), required=True, metavar="K", help="step pushed"
    )
    u.add_argument(
        "--phase",
        type=number(float, lo=0.0, hi=1.0),
        default=0.5,
        metavar="F",
        help="when in the push step's single support, 0..1 (default 0.5, mid-stance)",
    )
    u.add_argument(
        "--delta-v",
        type=number(float, lo=-MAX_DELTA_V_MPS, hi=MAX_DELTA_V_MPS),
        metavar="DV",
        help="velocity impulse, m/s (< 0: backward or to -y)",
    )
    u.add_argument(
        "--force",
        type=number(float, lo=-MAX_FORCE_N, hi=MAX_FORCE_N),
        metavar="F",
        help="force pulse on the CoM, N (with --duration; signed)",
    )
    u.add_argument(
        "--duration",
        type=number(float),
        metavar="D",
        help=f"duration of the force pulse, s (0..{MAX_DURATION_S:g})",
    )
    u.add_argument("--direction", choices=("sagittal", "lateral"), default="sagittal")
    u.add_argument("--out", required=True, metavar="push.json", help="output JSON")
    u.add_argument("--plot", metavar="push.png", help="optional figure")
    add_robot(u)
    add_allow_large(u)
    u.set_defaults(func=cmd_push)
