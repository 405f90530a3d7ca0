"""A designed step: the planner's unit between the step designs and the assembled plan."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.model.pendulum import CoMSurface
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.keyframes import FootholdHint, Keyframe


@dataclass(frozen=True)
class StepDesign:
    """One designed step: keyframe, foothold, CoM surface and single-support arc."""

    hint: FootholdHint
    keyframe: Keyframe
    foot_W: np.ndarray
    surface: CoMSurface
    omega: float
    arc: SingleSupportArc
    binding: tuple[str, ...]
    switch_local_s: float = math.nan  # local arc time of the guard crossing onto the next step
    # the stretch (s) of the dual-support phase onto the next step, when the design fixes it
    # (explicit keyframes, :mod:`psp_opt.planning.keyed_slopes`); nan: the retiming picks it
    stretch_s: float = math.nan
    # the half duration (s) of that phase, when the design fixes it; nan: the planner's
    half_s: float = math.nan


def replaced(obj, **changes):
    """``dataclasses.replace(obj, **changes)`` for the planner's frozen dataclasses whose
    ``__init__`` only stores the fields (:class:`StepDesign`,
    :class:`~psp_opt.planning.arc.SingleSupportArc`), without running it: a copy of the
    instance's attributes with ``changes``. Cached properties are copied too, so only for
    changes they do not depend on (an arc's ``start_floats`` does not depend on ``t0_s``)."""
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new
