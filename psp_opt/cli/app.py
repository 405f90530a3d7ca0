"""The ``psp`` parser and entry point: one sub-parser per command, from one module per group."""

from __future__ import annotations

import argparse
import os
import sys

from psp_opt.cli import campaign, control, demo, optimize, plan, sim
from psp_opt.cli.args import Parser, UsageError
from psp_opt.errors import PspError

COMMAND_GROUPS = (plan, demo, control, optimize, sim, campaign)
"""The modules whose ``add_commands(subparsers)`` make up ``psp``, in help order."""


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``psp`` argument parser with every subcommand; with ``command``, the parser that
    runs that command alone (the other commands' arguments are not built; the whole parser
    if ``command`` names no command, so that its error lists them all)."""
    parser = Parser(prog="psp", description="Robust phase-space planning for bipeds.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    adder = sub if command is None else _OnlyCommand(sub, command)
    for group in COMMAND_GROUPS:
        group.add_commands(adder)
    if command is not None and not adder.found:
        return build_parser()
    return parser


class _Unused:
    """Stands for the parser of a command that is not run: every call does nothing."""

    def __getattr__(self, name: str):
        return self._nothing

    def _nothing(self, *args, **kwargs):
        return self


class _OnlyCommand:
    """Sub-parsers that build the parser of one command (``found`` once it was added)."""

    def __init__(self, sub, command: str) -> None:
        self._sub, self._command, self.found = sub, command, False

    def add_parser(self, name: str, **kwargs):
        if name != self._command:
            return _Unused()
        self.found = True
        return self._sub.add_parser(name, **kwargs)


def command_named(argv: list[str] | None) -> str | None:
    """The command ``argv`` (default ``sys.argv[1:]``) names: its first word, unless that is
    an option (``psp --help``) or there is none."""
    words = sys.argv[1:] if argv is None else argv
    return words[0] if words and not words[0].startswith("-") else None


EXIT_OK = 0
"""Exit code: the command did what it was asked."""

EXIT_RESULT = 1
"""Exit code: a result, not an error: a simulated fall (``simulate``), an unrecovered
push (``push``) or state (``recover``)."""

EXIT_BAD_INPUT = 2
"""Exit code: bad input (arguments, files, output paths, size limits, solver failure); the
message is one line on stderr and no output file is touched."""

EXIT_INTERNAL = 3
"""Exit code: an unexpected exception (a bug); one line on stderr, the traceback with
``PSP_TRACEBACK=1``."""

MAX_MESSAGE_CHARS = 500
"""Longest error line printed."""


def one_line(text: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` on one line (whitespace runs collapsed), at most ``limit`` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``psp`` console script: the command's exit code.

    0 ok; 1 a simulated fall or an unrecovered push (a result); 2 bad input: usage errors,
    any :class:`~psp_opt.errors.PspError` and running out of memory print one line on
    stderr; 3 an unexpected exception (a bug; one line, the traceback with
    ``PSP_TRACEBACK=1``); 130 an interrupt.
    """
    try:
        parser = build_parser(command_named(argv))
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, PspError) as exc:
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(
            "error: out of memory (lower the job's size; the limits are in the README)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the output was piped into a command that stopped reading
        return 0
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, unless the user asks for the traceback
        if os.environ.get("PSP_TRACEBACK"):
            raise
        print(
            f"internal error: {type(exc).__name__}: {one_line(exc, 300)} "
            "(a bug; PSP_TRACEBACK=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
