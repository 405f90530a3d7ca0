"""``psp demo``: the whole pipeline (:func:`psp_opt.demo.run_demo`) into one folder."""

from __future__ import annotations

import argparse

from psp_opt.cli.args import finite_float, number


def cmd_demo(args: argparse.Namespace) -> int:
    """``psp demo``: plan, optimise, push and simulate 25 steps, one line per stage."""
    from psp_opt.demo import run_demo

    run_demo(args.out_dir, args.seed, args.robustness_weight, report=print)
    return 0


def add_commands(subparsers) -> None:
    """Add ``demo`` to the ``psp`` sub-parsers."""
    d = subparsers.add_parser(
        "demo", help="plan, optimise, push and simulate 25 steps over rough terrain"
    )
    d.add_argument("--out-dir", default="out", help="output folder (default out/)")
    d.add_argument("--seed", type=number(int), default=0, help="terrain seed (default 0)")
    d.add_argument(
        "--robustness-weight",
        type=finite_float,
        default=None,
        help="weight of the recoverable-push margin in the optimiser (default: psp optimize's)",
    )
    d.set_defaults(func=cmd_demo)
