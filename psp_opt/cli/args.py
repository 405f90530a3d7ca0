"""The one way the ``psp`` command line parses its arguments.

:class:`Parser` turns argparse errors into :class:`UsageError` (printed as one line, exit 2),
and :func:`number` builds the ``type=`` of every numeric option: integers or finite floats,
optionally bounded. :data:`positive_int` and :data:`finite_float` are its two common cases.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


class UsageError(Exception):
    """A command line that argparse rejected (unknown option, bad value, ...)."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit 2 (raised as :class:`UsageError`)."""

    def error(self, message: str):  # noqa: D401
        raise UsageError(f"{self.prog}: {message}")


def _bound_text(kind: type, lo: float | None, hi: float | None) -> str:
    what = "an integer" if kind is int else "a finite number"
    if kind is int and lo == 1 and hi is None:
        return "a positive integer"
    if lo is not None and hi is not None:
        return f"{what} in [{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{what} >= {lo:g}"
    if hi is not None:
        return f"{what} <= {hi:g}"
    return "finite" if kind is float else what


def number(
    kind: type = float, lo: float | None = None, hi: float | None = None
) -> Callable[[str], float]:
    """An argparse ``type``: ``kind`` (``int`` or ``float``) read from text, finite, in [lo, hi].

    A bad value raises ``argparse.ArgumentTypeError`` naming the value and the bounds, which
    :class:`Parser` reports as one line.
    """

    def parse(text: str):
        try:
            v = kind(text)
        except (TypeError, ValueError) as exc:
            noun = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from exc
        bad = (
            (kind is float and not math.isfinite(v))
            or (lo is not None and v < lo)
            or (hi is not None and v > hi)
        )
        if bad:
            raise argparse.ArgumentTypeError(f"must be {_bound_text(kind, lo, hi)}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


positive_int = number(int, lo=1)
"""argparse type: an integer >= 1."""

finite_float = number(float)
"""argparse type: a finite float (rejects nan and inf)."""


def add_terrain_kind(parser: argparse.ArgumentParser, **kwargs) -> None:
    """Add ``--terrain`` choosing one of :data:`psp_opt.terrain.generators.TERRAIN_KINDS`."""
    from psp_opt.terrain.generators import TERRAIN_KINDS

    kwargs.setdefault("help", "generated terrain kind")
    parser.add_argument("--terrain", choices=TERRAIN_KINDS, **kwargs)


def add_seed(parser: argparse.ArgumentParser) -> None:
    """Add ``--seed`` (an integer, default 0)."""
    parser.add_argument(
        "--seed", type=number(int), default=0, metavar="S", help="terrain seed (default 0)"
    )
