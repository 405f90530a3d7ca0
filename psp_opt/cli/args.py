"""The one way the ``psp`` command line parses its arguments.

:class:`Parser` turns argparse errors into :class:`UsageError` (printed as one line, exit 2),
and :func:`number` builds the ``type=`` of every numeric option: integers or finite floats,
optionally bounded. :data:`positive_int` and :data:`finite_float` are its two common cases.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable


class UsageError(Exception):
    """A command line that argparse rejected (unknown option, bad value, ...)."""


def terminal_columns() -> int:
    """The terminal's width in columns as :func:`shutil.get_terminal_size` gives it: the
    ``COLUMNS`` variable, else the width of the terminal standard output is, else 80."""
    try:
        columns = int(os.environ["COLUMNS"])
    except (KeyError, ValueError):
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help formatter, told the terminal's width (:func:`terminal_columns`).

    Left to find it, argparse imports :mod:`shutil` (and with it the bz2 and lzma modules)
    for every option added, a few milliseconds of every ``psp`` command's start-up."""

    def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
        if width is None:
            width = terminal_columns() - 2
        super().__init__(prog, indent_increment, max_help_position, width)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit 2 (raised as :class:`UsageError`),
    with the :class:`HelpFormatter` by default."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401
        raise UsageError(f"{self.prog}: {message}")

    def _get_values(self, action, arg_strings):
        # argparse drops a lone "--" given as a value ("--steps=--") and passes the option
        # an empty list, unconverted; refuse it like any other missing value
        if action.nargs is None and action.option_strings and arg_strings == ["--"]:
            self.error(f"argument {'/'.join(action.option_strings)}: expected one argument")
        return super()._get_values(action, arg_strings)


def _bound_text(kind: type, lo: float | None, hi: float | None) -> str:
    what = "an integer" if kind is int else "a finite number"
    if kind is int and lo == 1 and hi is None:
        return "a positive integer"
    fmt = "d" if kind is int else "g"
    if lo is not None and hi is not None:
        return f"{what} in [{lo:{fmt}}, {hi:{fmt}}]"
    if lo is not None:
        return f"{what} >= {lo:{fmt}}"
    if hi is not None:
        return f"{what} <= {hi:{fmt}}"
    return "finite" if kind is float else what


INT_MAX = 2**63 - 1
"""Largest integer magnitude any option accepts (a 64-bit integer)."""


def number(
    kind: type = float, lo: float | None = None, hi: float | None = None
) -> Callable[[str], float]:
    """An argparse ``type``: ``kind`` (``int`` or ``float``) read from text, finite, in [lo, hi].

    A bad value raises ``argparse.ArgumentTypeError`` naming the value and the bounds, which
    :class:`Parser` reports as one line.
    """

    def parse(text: str):
        shown = repr(text if len(text) <= 40 else text[:37] + "...")
        try:
            v = kind(text)
        except (TypeError, ValueError) as exc:
            noun = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"not {noun}: {shown}") from exc
        bad = (
            (kind is float and not math.isfinite(v))
            or (kind is int and abs(v) > INT_MAX)
            or (lo is not None and v < lo)
            or (hi is not None and v > hi)
        )
        if bad:
            raise argparse.ArgumentTypeError(f"must be {_bound_text(kind, lo, hi)}, got {shown}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


positive_int = number(int, lo=1)
"""argparse type: an integer >= 1."""

finite_float = number(float)
"""argparse type: a finite float (rejects nan and inf)."""


def add_terrain_kind(parser: argparse.ArgumentParser, **kwargs) -> None:
    """Add ``--terrain`` choosing one of :data:`psp_opt.terrain.kinds.TERRAIN_KINDS`."""
    from psp_opt.terrain.kinds import TERRAIN_KINDS

    kwargs.setdefault("help", "generated terrain kind")
    parser.add_argument("--terrain", choices=TERRAIN_KINDS, **kwargs)


SEED_MAX = 2**32 - 1
"""Largest seed (numpy's legacy seeds are 32-bit)."""

seed_int = number(int, lo=0, hi=SEED_MAX)
"""argparse type: a seed, an integer in [0, 2^32 - 1]."""


def add_seed(parser: argparse.ArgumentParser) -> None:
    """Add ``--seed`` (an integer in [0, 2^32 - 1], default 0)."""
    parser.add_argument(
        "--seed", type=seed_int, default=0, metavar="S", help="terrain seed (default 0)"
    )


SPEED_RANGE_MPS = (0.05, 2.0)
"""Range of ``--speed`` (m/s): the planner's own; a negative speed is refused (``--backward``
walks backward)."""


def add_speed(parser: argparse.ArgumentParser, help_text: str) -> None:
    """Add ``--speed`` (m/s, in :data:`SPEED_RANGE_MPS`, default 0.6)."""
    lo, hi = SPEED_RANGE_MPS
    parser.add_argument(
        "--speed",
        type=number(float, lo=lo, hi=hi),
        default=0.6,
        help=f"{help_text}, m/s ({lo:g}..{hi:g})",
    )


def add_allow_large(parser: argparse.ArgumentParser) -> None:
    """Add ``--allow-large``: lift the size limits of :mod:`psp_opt.sizes`."""
    parser.add_argument(
        "--allow-large",
        action="store_true",
        help="run jobs above the size limits (samples, DP table, NLP variables)",
    )


def add_robot(parser: argparse.ArgumentParser, default: str = "the built-in robot") -> None:
    """Add ``--robot FILE``: a robot description (:func:`psp_opt.robot.load_robot`);
    ``default`` says what the command uses without it."""
    parser.add_argument(
        "--robot",
        metavar="FILE",
        help="robot description (TOML or JSON with the field names of RobotDescription; "
        f"default: {default})",
    )


def robot_from_args(args: argparse.Namespace):
    """The robot of ``--robot`` (:func:`psp_opt.robot.load_robot`), or the built-in one."""
    from psp_opt.robot import DEFAULT_ROBOT, load_robot

    path = getattr(args, "robot", None)
    return load_robot(path) if path else DEFAULT_ROBOT


def check_plan_robot(plan, args: argparse.Namespace, what: str) -> None:
    """With ``--robot``, refuse a plan file made for another robot (one line naming the
    first field that differs): a plan is executed by the robot it was made for."""
    if not getattr(args, "robot", None):
        return
    from psp_opt.errors import InvalidParameterError

    robot = robot_from_args(args)
    for name in robot.__dataclass_fields__:
        mine, theirs = getattr(robot, name), getattr(plan.robot, name)
        if mine != theirs:
            raise InvalidParameterError(
                f"{what} was made for another robot: its {name} is {theirs!r}, --robot "
                f"{args.robot!r} has {mine!r} (plan again with --robot, or leave --robot out)"
            )


def announce(line: str) -> None:
    """Print one progress line of an accepted large job (stdout, flushed)."""
    print(line, flush=True)


def check_outputs(args: argparse.Namespace, *named: tuple[str, str, bool]) -> None:
    """Check the output paths ``(flag, attribute, is_figure)`` of ``args`` before any work
    (the rule of :mod:`psp_opt.files`); raises :class:`~psp_opt.errors.OutputError`."""
    from psp_opt.files import check_outputs as check

    check(*((flag, getattr(args, attr), fig) for flag, attr, fig in named))


def require_drake(command: str) -> None:
    """Raise :class:`~psp_opt.errors.MissingDependencyError` (one line naming the extra to
    install) unless Drake can be imported."""
    from psp_opt.errors import MissingDependencyError

    try:
        import pydrake  # noqa: F401  (the package only: cheap)
    except ImportError as exc:
        raise MissingDependencyError(
            f"psp {command} needs Drake, which is not installed: "
            "pip install 'psp-opt[sim]' (or pip install drake)"
        ) from exc
