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
