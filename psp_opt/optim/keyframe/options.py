"""Options, constants and value types of the keyframe NLP (no CasADi here).

:class:`KeyframeNlpOptions` holds the weights, margins and solver settings;
:class:`KeyframeDesign` the numeric decision variables, :class:`ProblemData` one instance's
parameters, :class:`KeyframeSolution` one solve and :class:`ConstraintViolation` one
violated constraint. The model they belong to is described in :mod:`psp_opt.optim.keyframe_nlp`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.planning.keyframes import FootholdHint
from psp_opt.planning.options import PlannerOptions
from psp_opt.validation import non_negative, positive

DEFAULT_ROBUSTNESS_WEIGHT = 5.0
"""Default weight of the re-placement robustness term (:mod:`.robustness`), kept at the old
term's value. Measured on convex 41, inclined 42 and circular 43, 8 steps: the smallest
surrogate margin (m/s) is 0.07-0.10 with weight 0, 0.30-0.36 with 5 (heuristic plans
0.16-0.28) at a 2-4 % lower mean apex speed, 0.41-0.43 with 20 at 8-11 % lower."""

V_SCALE_MPS = 0.1
"""Velocity scale of the objective's squared terms (m/s)."""
H_SCALE_M = 0.05
"""Height scale of the objective's squared terms (m)."""
SLOPE_SCALE = 0.2
"""Slope scale of the objective's squared terms."""
FOOT_SCALE_M = 0.1
"""Foothold-shift scale of the objective's squared terms (m)."""


@dataclass(frozen=True)
class KeyframeNlpOptions:
    """Weights, margins and solver settings of the keyframe NLP.

    Attributes:
        speed_weight: weight of the mean-apex-speed goal (each apex speed is also pulled
            towards the goal with a fifth of it).
        velocity_smoothness_weight: weight of squared consecutive apex-velocity changes.
        height_smoothness_weight: weight of squared consecutive apex-height changes.
        height_tracking_weight: weight of apex heights off the robot's nominal one.
        slope_weight: weight of surface slopes off the terrain slope (Remark 1).
        foothold_weight: weight of footholds off their path points.
        slope_smoothness_weight: weight of squared consecutive slope changes.
        velocity_min_mps, velocity_max_mps: bounds of the apex velocities (m/s).
        slope_max: bound of the slope's magnitude.
        foothold_shift_max_m: largest shift of a foothold from its path point, each axis (m).
        leg_margin_m: margin inside the leg-length range (m).
        step_length_margin_m: margin below ``step_length_max_m`` and inside the width range (m).
        swing_time_margin_s: margin above ``min_swing_time_s`` (s).
        friction_margin: the cone used is ``mu (1 - friction_margin)``.
        clearance_m: swing-foot clearance over block edges (m).
        vertical_velocity_jump_max_mps: largest change of the CoM's vertical velocity
            between the two surfaces at a transition, ``|slope_{k+1} - slope_k| s'`` (m/s);
            the dual-support quintic must make it within ``2 half`` seconds, and too large a
            jump drives its vertical acceleration towards free fall (unloaded, slipping feet).
        sigma_epsilon: ``eps`` of the Theorem's estimate ((m/s)^4 scaled, as sigma).
        stop_at_end: the last step stops over its foot (apex velocity 0).
        max_iterations: IPOPT iteration cap.
        tolerance: IPOPT ``tol``.
        max_tightenings: re-solves with tightened margins when the plan check fails.
    """

    speed_weight: float = 1.0
    velocity_smoothness_weight: float = 1.0
    height_smoothness_weight: float = 1.0
    height_tracking_weight: float = 1.0
    slope_weight: float = 0.2
    slope_smoothness_weight: float = 1.0
    foothold_weight: float = 0.1
    velocity_min_mps: float = 0.1
    velocity_max_mps: float = 1.5
    slope_max: float = 1.0
    foothold_shift_max_m: float = 0.15
    leg_margin_m: float = 0.01
    step_length_margin_m: float = 0.01
    swing_time_margin_s: float = 0.01
    friction_margin: float = 0.1
    clearance_m: float = 0.05
    vertical_velocity_jump_max_mps: float = 0.5
    sigma_epsilon: float = 2e-4
    stop_at_end: bool = True
    max_iterations: int = 500
    tolerance: float = 1e-9
    max_tightenings: int = 3

    def __post_init__(self) -> None:
        for name in (
            "speed_weight",
            "velocity_smoothness_weight",
            "height_smoothness_weight",
            "height_tracking_weight",
            "slope_weight",
            "foothold_weight",
            "leg_margin_m",
            "step_length_margin_m",
            "swing_time_margin_s",
            "clearance_m",
            "sigma_epsilon",
            "slope_smoothness_weight",
        ):
            non_negative(name, getattr(self, name))
        for name in ("velocity_min_mps", "velocity_max_mps", "slope_max", "tolerance"):
            positive(name, getattr(self, name))
        positive("foothold_shift_max_m", self.foothold_shift_max_m)
        if not 0.0 <= self.friction_margin < 1.0:
            raise InvalidParameterError(
                f"friction_margin must be in [0, 1), got {self.friction_margin}"
            )
        if self.velocity_min_mps >= self.velocity_max_mps:
            raise InvalidParameterError(
                f"velocity_min_mps ({self.velocity_min_mps}) must be < velocity_max_mps "
                f"({self.velocity_max_mps})"
            )
        if isinstance(self.max_iterations, bool) or int(self.max_iterations) < 1:
            raise InvalidParameterError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if int(self.max_tightenings) < 0:
            raise InvalidParameterError(f"max_tightenings must be >= 0, got {self.max_tightenings}")


DEFAULT_NLP_OPTIONS = KeyframeNlpOptions()
"""The default weights, margins and solver settings."""
DEFAULT_PLANNER_OPTIONS = PlannerOptions()
"""The planner's default options."""


@dataclass(frozen=True)
class KeyframeDesign:
    """Numeric values of the NLP's decision variables (N steps, N - 1 transitions).

    Attributes:
        apex_velocity_mps: (N,) apex velocities (m/s); 0 for a stopping last step.
        apex_height_m: (N,) CoM-surface height above each foot (m).
        slope: (N,) CoM-surface slopes along each heading.
        foot_shift_m: (N, 2) foot shift from its path point along (e_k, n_k) (m).
        lateral_offset_m: (N,) lateral CoM offset from the foot at apex, ``D_k`` (m); for a
            stopping last step its lateral offset at the transition, ``L`` (m).
        transition_after_m: (N-1,) sagittal offset ``s+_k`` of transition k from foot k (m).
        transition_before_m: (N-1,) sagittal offset ``s-_k`` of transition k from foot k+1
            in step k+1's frame (m) (``S`` for a stopping last step).
    """

    apex_velocity_mps: np.ndarray
    apex_height_m: np.ndarray
    slope: np.ndarray
    foot_shift_m: np.ndarray
    lateral_offset_m: np.ndarray
    transition_after_m: np.ndarray
    transition_before_m: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.apex_velocity_mps.size)


@dataclass(frozen=True)
class ProblemData:
    """The numeric parameters of one NLP instance (a terrain and a path).

    Attributes:
        hints: the foothold hints (path points, headings, blocks), one per step.
        stance_left: (N,) +1 where the step's stance foot is the left one, else -1.
        params: parameter name -> array, in the shapes the NLP declares.
    """

    hints: tuple[FootholdHint, ...]
    stance_left: np.ndarray
    params: dict = field(repr=False)


@dataclass(frozen=True)
class ConstraintViolation:
    """One violated constraint at a point: name, step, amount (in the constraint's units)."""

    name: str
    step: int
    amount: float


@dataclass(frozen=True)
class KeyframeSolution:
    """Result of one NLP solve.

    Attributes:
        design: the decision variables at the returned point.
        status: IPOPT's return status.
        success: IPOPT converged.
        solve_seconds: wall time of the solve (perf_counter) (s).
        iterations: IPOPT iterations.
        objective: objective at the returned point.
        violations: constraints violated at the returned point (empty when feasible).
        recoverability: (N-1,) the Theorem's sigma_0^max before each transition.
    """

    design: KeyframeDesign
    status: str
    success: bool
    solve_seconds: float
    iterations: int
    objective: float
    violations: tuple[ConstraintViolation, ...]
    recoverability: np.ndarray
