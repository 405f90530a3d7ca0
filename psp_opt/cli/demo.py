"""``psp demo``: the whole pipeline (:func:`psp_opt.demo.run_demo`) into one folder."""

from __future__ import annotations

import argparse

from psp_opt.cli.args import add_robot, number, robot_from_args, seed_int
from psp_opt.cli.optimize import MAX_ROBUSTNESS_WEIGHT

DEMO_OUTPUTS = (
    "plan.json",
    "plan_optimized.json",
    "summary.png",
    "summary_optimized.png",
    "sim.json",
    "sim.html",
    "sim.png",
)
"""Files of the demo whose paths are checked before it starts (the figures among them)."""


def cmd_demo(args: argparse.Namespace) -> int:
    """``psp demo``: plan, optimise, push and simulate 25 steps, one line per stage with its
    wall time, and a progress bar on stderr for the stages that take more than a second."""
    from psp_opt.demo import run_demo
    from psp_opt.files import check_output_dir

    check_output_dir(args.out_dir, "--out-dir", DEMO_OUTPUTS)
    robot = robot_from_args(args)
    run_demo(args.out_dir, args.seed, args.robustness_weight, _report, robot=robot, progress=True)
    return 0


def _report(line: str) -> None:
    """One stage's line on stdout, flushed (it comes between the stages' bars on stderr)."""
    print(line, flush=True)


def add_commands(subparsers) -> None:
    """Add ``demo`` to the ``psp`` sub-parsers."""
    d = subparsers.add_parser(
        "demo", help="plan, optimise, push and simulate 25 steps over rough terrain"
    )
    d.add_argument("--out-dir", default="out", help="output folder (default out/)")
    d.add_argument("--seed", type=seed_int, default=0, help="terrain seed (default 0)")
    d.add_argument(
        "--robustness-weight",
        type=number(float, lo=0.0, hi=MAX_ROBUSTNESS_WEIGHT),
        default=None,
        help="weight of the re-placement robustness margin (default: psp optimize's)",
    )
    add_robot(d)
    d.set_defaults(func=cmd_demo)
