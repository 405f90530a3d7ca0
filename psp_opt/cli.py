"""The ``psp`` command line: argument parsing only; every command calls the Python API.

Any :class:`~psp_opt.errors.PspError` (and any argument error) is printed as one line
on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from psp_opt.errors import InvalidParameterError, PspError


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit 2."""

    def error(self, message: str):  # noqa: D401
        raise _UsageError(f"{self.prog}: {message}")


class _UsageError(Exception):
    pass


def finite_float(text: str) -> float:
    """argparse type: a finite float (rejects nan and inf with a clear message)."""
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from exc
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v


def _plan_from_args(args) -> tuple:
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


def _write_plot(plan, path: str) -> None:
    from psp_opt.viz.plan_plots import plot_plan_summary, save_figure

    save_figure(plot_plan_summary(plan), path)


def cmd_plan(args) -> int:
    """``psp plan``: plan and write psp-plan/1 JSON (and a plot)."""
    plan, seconds = _plan_from_args(args)
    plan.to_json(args.out)
    print(
        f"planned {len(plan.steps)} steps over {plan.duration_s:.2f} s in "
        f"{seconds * 1e3:.1f} ms -> {args.out}"
    )
    m = plan.margins()
    print(
        f"flywheel moment <= {m['max_flywheel_torque_nm']:.2f} N m "
        f"(limit {plan.robot.flywheel_torque_max_nm}), friction angle <= "
        f"{m['max_friction_angle_deg']:.1f} deg, legs {m['leg_length_min_m']:.3f}.."
        f"{m['leg_length_max_m']:.3f} m"
    )
    for w in plan.warnings:
        print(f"warning: {w}")
    if args.plot:
        _write_plot(plan, args.plot)
        print(f"plot -> {args.plot}")
    return 0


def cmd_demo(args) -> int:
    """``psp demo``: the whole pipeline on 25 steps of random rough ground along a circle.

    Plans (heuristic keyframes), optimises (CasADi), pushes the reduced-order closed loop
    (Examples 4 and 5), and, when Drake is installed, executes the optimised plan on the
    Drake biped with a sagittal push, writing a meshcat replay. Everything goes to
    ``--out-dir``.
    """
    from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
    from psp_opt.optim.keyframe_nlp import optimize_plan
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain
    from psp_opt.viz.plan_plots import (
        plot_com_accelerations,
        plot_forces,
        plot_phase_portraits,
        plot_plan_summary,
        plot_terrain_3d,
        plot_top_view,
        save_figure,
    )
    from psp_opt.viz.push import plot_lateral_push, plot_sagittal_push

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    terrain = make_terrain("circular", 25, args.seed)
    t0 = time.perf_counter()
    plan = plan_walk(terrain, 25)
    ms = (time.perf_counter() - t0) * 1e3
    plan.to_json(out / "plan.json")
    print(
        f"1/4 planned 25 steps over random rough circular terrain (seed {args.seed}) in "
        f"{ms:.1f} ms -> {out / 'plan.json'}"
    )
    for name, fn in [
        ("summary", plot_plan_summary),
        ("terrain_3d", plot_terrain_3d),
        ("top_view", plot_top_view),
        ("phase_portraits", plot_phase_portraits),
        ("forces", plot_forces),
        ("com_accelerations", plot_com_accelerations),
    ]:
        save_figure(fn(plan), out / f"{name}.png")
    weights = (
        {} if args.robustness_weight is None else {"robustness_weight": args.robustness_weight}
    )
    opt = optimize_plan(terrain, 25, **weights)
    info = opt.extra["optimizer"]
    opt.to_json(out / "plan_optimized.json")
    save_figure(plot_plan_summary(opt), out / "summary_optimized.png")
    print(
        f"2/4 optimised keyframes and CoM surfaces (robustness weight "
        f"{info['robustness_weight']:g}): {info['status']}, "
        f"{info['iterations']} iterations, {info['solve_seconds'] * 1e3:.0f} ms -> "
        f"{out / 'plan_optimized.json'}"
    )
    flat = plan_walk(make_terrain("flat", 8, 0), 8)
    sag = simulate_plan_closed_loop(flat, [Disturbance(0.5, "sagittal", step=2)])
    plot_sagittal_push(sag, path=out / "example4_sagittal_push.png")
    lat = simulate_plan_closed_loop(flat, [Disturbance(0.25, "lateral", step=2)])
    plot_lateral_push(lat, path=out / "example5_lateral_push.png")
    print(
        f"3/4 pushes on the reduced-order closed loop: sagittal 0.5 m/s re-placed steps "
        f"{list(sag.replaced_steps)}, lateral 0.25 m/s re-placed steps "
        f"{list(lat.replaced_steps)}"
    )
    try:
        import pydrake  # noqa: F401
    except ImportError:
        print("4/4 skipped the Drake simulation: install the 'sim' extra (pip install -e '.[sim]')")
        return 0
    from psp_opt.sim.demo import run_sim_demo

    summary = run_sim_demo(out, args.seed, plan=opt)
    push_n = math.hypot(*summary["push"]["force"])
    state = "FELL" if summary["fell"] else "walked all 25 steps"
    print(
        f"4/4 Drake biped {state} with a {push_n:.0f} N push "
        f"(re-placed steps {summary['replaced_steps']}), max touchdown error "
        f"{summary['max_touchdown_error_m'] * 100:.1f} cm, real-time factor "
        f"{summary['real_time_factor']:.2f} -> {out / 'sim.html'} (meshcat replay)"
    )
    print(f"wrote plans, figures, sim.json and sim.html in {out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``psp`` argument parser with every subcommand."""
    from psp_opt.terrain.generators import TERRAIN_KINDS

    parser = _Parser(prog="psp", description="Robust phase-space planning for bipeds.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("plan", help="plan a walk and write psp-plan/1 JSON")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--terrain", choices=TERRAIN_KINDS, help="generated terrain kind")
    src.add_argument("--terrain-file", help="terrain file (TOML or JSON list of blocks)")
    p.add_argument("--keyframes-file", help="keyframes file (TOML or JSON)")
    p.add_argument("--steps", type=positive_int, required=True, help="number of steps")
    p.add_argument("--seed", type=int, default=0, help="terrain seed (default 0)")
    p.add_argument("--speed", type=finite_float, default=0.6, help="average apex speed, m/s")
    p.add_argument("--dt", type=finite_float, default=0.005, help="sampling period, s")
    p.add_argument(
        "--backward", action="store_true", help="walk backward, retracing the path from its far end"
    )
    p.add_argument("--out", required=True, help="output plan JSON")
    p.add_argument("--plot", help="write a summary figure (PNG)")
    p.set_defaults(func=cmd_plan)

    d = sub.add_parser("demo", help="plan, optimise, push and simulate 25 steps over rough terrain")
    d.add_argument("--out-dir", default="out", help="output folder (default out/)")
    d.add_argument("--seed", type=int, default=0, help="terrain seed (default 0)")
    d.add_argument(
        "--robustness-weight",
        type=finite_float,
        default=None,
        help="weight of the recoverable-push margin in the optimiser (default: psp optimize's)",
    )
    d.set_defaults(func=cmd_demo)

    for module in (
        "psp_opt.control.cli_commands",
        "psp_opt.sim.cli_commands",
        "psp_opt.optim.cli_commands",
        "psp_opt.campaign.cli_commands",
    ):
        try:
            mod = __import__(module, fromlist=["add_commands"])
        except ModuleNotFoundError as exc:
            if exc.name is None or not module.startswith(exc.name):
                raise
            continue
        mod.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``psp`` console script."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except _UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except PspError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output was piped into a command that stopped reading
        return 0
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
