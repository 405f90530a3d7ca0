"""``psp plan``: plan a walk over a generated or loaded terrain and write psp-plan/1 JSON."""

from __future__ import annotations

import argparse
import os
import sys
import time

from psp_opt.cli.args import (
    add_allow_large,
    add_robot,
    add_seed,
    add_speed,
    add_terrain_kind,
    announce,
    check_outputs,
    number,
    positive_int,
    robot_from_args,
)
from psp_opt.errors import FileFormatError, InvalidParameterError

MAX_KEYFRAME_SPEED_MPS = 5.0
"""Largest keyframe apex speed read from a file (m/s); the planner's own limit is lower."""

MAX_KEYFRAME_VALUE = 100.0
"""Largest absolute apex height (m), heading (rad) or turnaround offset (m) in a file."""


def check_keyframes_file(path, backward: bool) -> None:
    """Strict check of a keyframes file before :func:`psp_opt.planning.load_keyframes`:
    ``.toml`` or ``.json``, no unknown keys, numbers must be numbers (not strings or
    booleans), bounded, and every apex velocity's sign must match the walking direction
    (``>= 0``, or ``<= 0`` with ``--backward``)."""
    from psp_opt.planning.keyframes import keyframe_rows

    rows = keyframe_rows(path)
    for i, row in enumerate(rows):
        for key in ("apex_velocity", "apex_height", "heading", "turnaround_offset"):
            if key not in row or (key == "turnaround_offset" and row[key] is None):
                continue
            v = row[key]
            bound = MAX_KEYFRAME_SPEED_MPS if key == "apex_velocity" else MAX_KEYFRAME_VALUE
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise FileFormatError(f"keyframe {i} {key} must be a number, got {v!r:.80}")
            if not abs(v) <= bound:
                raise FileFormatError(
                    f"keyframe {i} {key} is {v!r}: it must be finite and within ±{bound:g}"
                )
        v = row.get("apex_velocity")
        if isinstance(v, int | float) and (v > 0 if backward else v < 0):
            raise InvalidParameterError(
                f"keyframe {i} has apex_velocity {v!r}: "
                + (
                    "a backward walk (--backward) needs apex velocities <= 0"
                    if backward
                    else "negative apex velocities walk backward: give --backward"
                )
            )


def check_plan_size(n_steps: int, dt_s: float, allow_large: bool) -> bool:
    """Refuse a plan whose estimated samples exceed the limit (:mod:`psp_opt.sizes`);
    return whether it is a large job that ``allow_large`` accepts (it then shows progress)."""
    from psp_opt.sizes import MAX_PLAN_SAMPLES, check_size, is_large, plan_samples_estimate

    est = plan_samples_estimate(n_steps, dt_s)
    check_size(
        f"plan samples ({n_steps} steps at dt {dt_s:g} s)",
        est,
        MAX_PLAN_SAMPLES,
        allow_large,
        announce,
    )
    return is_large(est, MAX_PLAN_SAMPLES)


def plan_from_args(args: argparse.Namespace):
    """``(plan, planning seconds)`` for the ``plan`` command's arguments."""
    from psp_opt.planning import PlannerOptions, footholds_from_terrain, load_keyframes, plan_walk
    from psp_opt.terrain.blocks import load_terrain
    from psp_opt.terrain.generators import make_terrain

    check_plan_size(args.steps, args.dt, args.allow_large)
    if args.keyframes_file:
        check_keyframes_file(args.keyframes_file, args.backward)
    robot = robot_from_args(args)
    options = PlannerOptions(dt_s=args.dt)
    if args.terrain_file:
        terrain = load_terrain(args.terrain_file)
    else:
        terrain = make_terrain(args.terrain, args.steps, args.seed)
    keyframes = load_keyframes(args.keyframes_file) if args.keyframes_file else None
    n = args.steps
    if keyframes is not None and len(keyframes) < n:
        raise InvalidParameterError(
            f"--steps {n} but the keyframes file has only {len(keyframes)} keyframes"
        )
    if keyframes is not None and len(keyframes) > n:
        print(
            f"warning: the keyframes file has {len(keyframes)} keyframes; --steps {n} plans "
            f"with the first {n} and ignores the other {len(keyframes) - n}",
            file=sys.stderr,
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
        robot=robot,
    )
    return plan, time.perf_counter() - t0


def write_summary_plot(plan, path: str, quiet: bool = False) -> None:
    """The plan's summary figure, written atomically (announced on stdout unless ``quiet``)."""
    from psp_opt.files import atomic_path
    from psp_opt.viz import plot_plan_summary, save_figure

    fig = plot_plan_summary(plan)
    with atomic_path(path) as tmp:
        save_figure(fig, tmp)
    if not quiet:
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


def single_threaded_blas() -> None:
    """Ask OpenBLAS for one thread, if numpy is not imported yet and the user set nothing:
    the planner's matrices are 3 x 3 to 4 x 4, and starting BLAS threads costs a process
    about a tenth of its start-up (measured by bench/bench_cli_startup.py)."""
    if "numpy" not in sys.modules:
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ.setdefault(name, "1")


def cmd_plan(args: argparse.Namespace) -> int:
    """``psp plan``: plan and write psp-plan/1 JSON (and a plot)."""
    single_threaded_blas()
    from psp_opt.sizes import (
        MAX_PLAN_SAMPLES,
        StageProgress,
        is_large,
        on_terminal,
        plan_samples_estimate,
    )

    check_outputs(args, ("--out", "out", False), ("--plot", "plot", True))
    large = args.allow_large and is_large(
        plan_samples_estimate(args.steps, args.dt), MAX_PLAN_SAMPLES
    )
    # a plan takes milliseconds: a bar (and tqdm's import) only for a large job, or on a
    # terminal for the seconds that drawing --plot takes
    names = ("plan", "write", *(("plot",) if args.plot else ()))
    with StageProgress(names, "psp plan", large or bool(args.plot and on_terminal())) as stages:
        stages.start("plan")
        plan, seconds = plan_from_args(args)
        stages.start("write")
        plan.to_json(args.out)
        if args.plot:
            stages.start("plot")
            write_summary_plot(plan, args.plot, quiet=True)
    print(
        f"planned {len(plan.steps)} steps over {plan.duration_s:.2f} s in "
        f"{seconds * 1e3:.1f} ms -> {args.out}"
    )
    print_margins(plan)
    if args.plot:
        print(f"plot -> {args.plot}")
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
    add_speed(p, "average apex speed (--backward walks backward)")
    p.add_argument(
        "--dt", type=number(float, lo=1e-6, hi=0.1), default=0.005, help="sampling period, s"
    )
    add_robot(p)
    add_allow_large(p)
    p.add_argument(
        "--backward", action="store_true", help="walk backward, retracing the path from its far end"
    )
    p.add_argument("--out", required=True, help="output plan JSON")
    p.add_argument("--plot", help="write a summary figure (PNG)")
    p.set_defaults(func=cmd_plan)
