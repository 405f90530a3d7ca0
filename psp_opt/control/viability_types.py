"""Options and result of the viability search (:mod:`psp_opt.control.viability`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.validation import finite, non_negative, positive, positive_or_inf


@dataclass(frozen=True)
class ViabilityOptions:
    """Options of :func:`viability_limit`.

    Attributes:
        n_steps: recovery steps N (>= 1).
        flywheel: allow the flywheel's pivot shift (``r_max`` per axis).
        reaction_time_s: earliest first touchdown after the push (s).
        energy_tol_mps: terminal band of the sagittal apex speed (m/s).
        lateral_tol_m: terminal band of the lateral capture-point offset at apex (m).
        dv_max_mps: largest push searched (m/s).
        blocks: ``"reachable"`` (enumerate nearby blocks) or ``"planned"``.
        foot_margin_m: smallest distance of a foothold from its block's edges (m).
        max_stance_s: longest stance (s); keeps ``e^{w t}`` bounded.
        block_radius_m: a block is a candidate for step j within this distance of the planned
            foothold of step k+j (m); at most :data:`MAX_COMBINATIONS` combinations are solved.
        dual_support_s: a dual support of this length (s) around each switch ``T_j``: the foot
            lands ``d/2`` before it, the previous one lifts ``d/2`` after it (swings then last
            ``min_swing_time_s`` between them), the pendulum switches feet at ``T_j`` with the
            pivot shift off over the dual support, both legs within limits at its two ends; 0:
            instantaneous transfers. The reduced closed loop's recovery horizons have 0.1-0.2 s.
        flywheel_share: share of ``flywheel_torque_max_nm`` the pivot shift may use (the loop's
            horizons use ``recovery_torque_share``).
        friction_share: share of the robot's friction coefficient the legs may use (the
            loop's horizons use :data:`psp_opt.control.stepping.FRICTION_SHARE`).
        swing_speed_max_mps: the first foothold lies within this speed times the time from
            the push to its touchdown of the planned foothold (m/s; inf, default: free, the
            reduced model's feet; ``ControllerOptions.swing_speed_max_mps`` of the loop).
    """

    n_steps: int = 3
    flywheel: bool = True
    reaction_time_s: float = 0.0
    energy_tol_mps: float = 0.05
    lateral_tol_m: float = 0.02
    dv_max_mps: float = 3.0
    blocks: str = "reachable"
    foot_margin_m: float = 0.03
    max_stance_s: float = 1.0
    block_radius_m: float = 0.5
    dual_support_s: float = 0.0
    flywheel_share: float = 1.0
    friction_share: float = 1.0
    swing_speed_max_mps: float = math.inf

    def __post_init__(self) -> None:
        if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, int) or self.n_steps < 1:
            raise InvalidParameterError(f"n_steps must be an integer >= 1, got {self.n_steps!r}")
        if not isinstance(self.flywheel, bool):
            raise InvalidParameterError(f"flywheel must be a bool, got {self.flywheel!r}")
        if not 0.0 < finite("flywheel_share", self.flywheel_share) <= 1.0:
            raise InvalidParameterError(
                f"flywheel_share must be in (0, 1], got {self.flywheel_share}"
            )
        if not 0.0 < finite("friction_share", self.friction_share) <= 1.0:
            raise InvalidParameterError(
                f"friction_share must be in (0, 1], got {self.friction_share}"
            )
        for name in ("reaction_time_s", "foot_margin_m", "dual_support_s"):
            non_negative(name, getattr(self, name))
        for name in ("energy_tol_mps", "lateral_tol_m", "dv_max_mps", "max_stance_s"):
            positive(name, getattr(self, name))
        positive("block_radius_m", self.block_radius_m)
        positive_or_inf("swing_speed_max_mps", self.swing_speed_max_mps)
        if self.blocks not in ("reachable", "planned"):
            raise InvalidParameterError(f"blocks must be reachable or planned: {self.blocks!r}")


@dataclass(frozen=True)
class ViabilityResult:
    """The viability limit of one push and the recovery attaining it.

    Attributes:
        dv_mps: largest recoverable push (m/s); without ``success`` the best verified push
            found (a lower bound, 0 when only the plan's own continuation was verified).
        direction, phase, step, push_time_s: the push (name, phase in [0, 1], step k, time s).
        footholds_W, touchdown_times_s: (N, 3) footholds (m) and (N,) touchdown times (s).
        pivot_shifts_m: (N, 2) flywheel pivot shift of stances 0..N-1, (sagittal, lateral) in
            each stance's heading frame (m).
        blocks, terminal: (N,) terrain block of each foothold; ``"walk"`` or ``"stop"``.
        success, status: a converged IPOPT solution passed the NumPy re-evaluation; IPOPT's
            return status of the kept solution.
        binding: constraints active there (e.g. ``"step_width[1]:max"``, ``"dv:max"``).
        solve_time_s: total IPOPT time (s), without the NLP's build.
    """

    dv_mps: float
    direction: str
    phase: float
    step: int
    push_time_s: float
    footholds_W: np.ndarray
    touchdown_times_s: np.ndarray
    pivot_shifts_m: np.ndarray
    blocks: tuple[int, ...]
    terminal: str
    success: bool
    status: str
    binding: tuple[str, ...] = ()
    solve_time_s: float = 0.0
