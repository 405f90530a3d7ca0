"""Contact modes: the stance foot of a step and the hybrid automaton's discrete modes.

Both are string enumerations (``StrEnum``) whose values are the strings of psp-plan/1
(``"left"``, ``"right"``, ``"dual"``): a member equals its string, hashes like it and is
written by ``json`` as it, so files and code that hold the plain strings keep working, and
``Stance("left")`` parses one. They live in the model layer so that
:class:`~psp_opt.plan.PlanStep` can carry them.
"""

from __future__ import annotations

from enum import StrEnum

from psp_opt.errors import InvalidParameterError


class Mode(StrEnum):
    """Discrete modes q_l, q_r and q_d of the hybrid automaton (paper Def. 3)."""

    LEFT = "left"
    RIGHT = "right"
    DUAL = "dual"


class Stance(StrEnum):
    """The stance foot of a single-contact step.

    A ``StrEnum``: ``Stance.LEFT == "left"``, so plans, JSON documents and code that hold the
    plain strings compare equal to it, and ``Stance("left")`` parses one.
    """

    LEFT = "left"
    RIGHT = "right"

    @property
    def other(self) -> Stance:
        """The swing foot's side."""
        return Stance.RIGHT if self is Stance.LEFT else Stance.LEFT

    @property
    def mode(self) -> Mode:
        """The single-contact :class:`Mode` of this stance."""
        return Mode(self.value)

    def at_step(self, k: int) -> Stance:
        """The stance of step ``k`` of a walk whose step 0 stands on this foot (feet
        alternate)."""
        return self if k % 2 == 0 else self.other


def parse_stance(value, what: str = "stance") -> Stance:
    """``value`` (a :class:`Stance` or its string) as a :class:`Stance`;
    :class:`~psp_opt.errors.InvalidParameterError` naming ``what`` for anything else."""
    if isinstance(value, Stance):
        return value
    if not isinstance(value, str) or value not in tuple(Stance):
        raise InvalidParameterError(f"{what} must be 'left' or 'right', got {value!r}")
    return Stance(value)


def parse_mode(value) -> Mode:
    """``value`` (a :class:`Mode` or its string) as a :class:`Mode`;
    :class:`~psp_opt.errors.InvalidParameterError` for anything else."""
    if isinstance(value, Mode):
        return value
    if not isinstance(value, str) or value not in tuple(Mode):
        raise InvalidParameterError(f"mode must be 'left', 'right' or 'dual', got {value!r}")
    return Mode(value)
