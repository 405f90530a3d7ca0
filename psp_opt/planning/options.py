"""Options of the phase-space planner."""

from __future__ import annotations

from dataclasses import dataclass

from psp_opt.errors import InvalidParameterError
from psp_opt.validation import positive


@dataclass(frozen=True)
class PlannerOptions:
    """Tuning of the planner.

    Attributes:
        dt_s: sampling period of the output trajectories (s).
        dual_support_half_s: half duration of each dual-support phase (s).
        step_width_m: nominal lateral distance between the feet, sets the initial
            lateral offset of the quasi-limit cycle (m).
        foot_margin_m: smallest distance of a foothold from its block's edges (m).
        stop_distance_m: a stopping step ends when the CoM is this close to the foot (m).
        max_iterations: cap on the transition / surface fixed-point iteration.
        check: run the constraint checks (leg length, friction, flywheel, swing time).
    """

    dt_s: float = 0.005
    dual_support_half_s: float = 0.1
    step_width_m: float = 0.2
    foot_margin_m: float = 0.03
    stop_distance_m: float = 0.02
    max_iterations: int = 30
    check: bool = True

    def __post_init__(self) -> None:
        for name in ("dt_s", "dual_support_half_s", "step_width_m", "stop_distance_m"):
            positive(name, getattr(self, name))
        if self.dt_s > 0.1:
            raise InvalidParameterError(f"dt_s must be <= 0.1 s, got {self.dt_s}")


DEFAULT_PLANNER_OPTIONS = PlannerOptions()
"""The options used when none are given."""
