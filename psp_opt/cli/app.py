"""The ``psp`` parser and entry point: one sub-parser per command, from one module per group."""

from __future__ import annotations

import argparse
import sys

from psp_opt.cli import campaign, control, demo, optimize, plan, sim
from psp_opt.cli.args import Parser, UsageError
from psp_opt.errors import PspError

COMMAND_GROUPS = (plan, demo, control, optimize, sim, campaign)
"""The modules whose ``add_commands(subparsers)`` make up ``psp``, in help order."""


def build_parser() -> argparse.ArgumentParser:
    """The ``psp`` argument parser with every subcommand."""
    parser = Parser(prog="psp", description="Robust phase-space planning for bipeds.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for group in COMMAND_GROUPS:
        group.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``psp`` console script: the command's exit code.

    Usage errors and any :class:`~psp_opt.errors.PspError` print one line on stderr and
    return 2; an interrupt returns 130.
    """
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, PspError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output was piped into a command that stopped reading
        return 0
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
