"""The robust controller's interface: its options, the state it is told, the command and events.

:class:`~psp_opt.control.robust_controller.RobustController` takes a :class:`ControllerState`
every control period and returns a :class:`Command`; its decisions and failures are
:class:`ControllerEvent` items.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.control.dp import DPParameters
from psp_opt.errors import InvalidParameterError
from psp_opt.validation import finite, non_negative, positive, positive_or_inf


@dataclass(frozen=True)
class ControllerOptions:
    """Tuning of :func:`simulate_plan_closed_loop`.

    Attributes:
        control_period_s: policy lookup period (s).
        torque_share: share of the robot's flywheel limit given to the DP's own torque
            range (the rest covers the moment omega modulation costs at fixed height).
        omega_span: half-width of the DP's omega range around each step's omega (1/s).
        replacement: enable the second stage (foot re-placement).
        lateral_dp: enable the lateral DP policies (else tau_x = 0; the lateral rule alone).
        lateral_targeting: two-step lateral apex targeting (restores the planned lateral
            quasi-limit cycle); False: the planner's one-step rule (zero lateral velocity at
            the next apex).
        lateral_tolerance_m: the lateral rule moves a planned foot only when its foot
            differs from the planned one by more than this (m), the step is re-placed, or
            the previous foot was moved.
        max_recovery_steps: largest number of consecutive steps whose re-placed foot may be
            clipped by a limit before the push counts as unrecoverable (Eq. 16 fallback).
        recovery_steps: horizon N of the terrain-aware re-placement
            (:mod:`psp_opt.control.stepping`): the walk is back on its planned orbit N steps
            after the push.
        lateral_recovery_m: the state also counts as outside R when the lateral capture point
            predicted at the next switch is this far from the planned one (m).
        lateral_prediction_max_s: ... with the error's growth counted over at most this time
            (s): a loop that tracks the plan (Drake's QP) corrects small lateral errors itself,
            so that their free-pendulum growth until a distant switch (up to 12x before a
            stop) overstates them.
        sagittal_recovery_mps: with a value > 0, a state outside R sagittally counts only when
            the speed it reaches the transition with is this far from the plan's (m/s): a
            whole-body loop tracks the plan with errors that leave the thin bundle B(eps).
        recovery_half_ds_s: half duration of the dual-support phases of a recovery horizon (s)
            (their retiming is limited to +- half of it).
        recovery_torque_share: share of the flywheel limit the horizon may use as a pivot
            shift in single support (the DP is off on recovery stances).
        recovery_torque_share_max: a horizon that finds nothing within
            ``recovery_torque_share`` (and its longer and shorter-dual-support variants) is
            solved once more with this share (None: not; a loop whose tracking uses the rest
            of the flywheel plans with less and spends its reserve only when nothing else
            fits).
        replan_position_m, replan_velocity_mps: the horizon is re-solved when the CoM is
            this far (m, m/s) from where its first stance predicts it.
        retime_dual_support: pick the duration of a perturbed dual-support phase by the
            least flywheel moment (else ``tau_guard + half`` plus the plan's stretch).
        stale_retry_s: a horizon kept after a failed re-solve is re-solved at most this often
            (s), even off its prediction (0: whenever off it; it is re-solved at least every
            ``RETRY_S`` either way). A loop whose state follows a horizon with errors (Drake)
            may be off a stale horizon every period, and each failing re-solve takes seconds.
        resolve_other_blocks: a re-solve (``replanned``) that finds nothing on the planned
            blocks or a free solve's also tries other nearby block combinations, as the first
            solve of a recovery does (:func:`~psp_opt.control.stepping.solve_recovery`).
        push_acceleration_mps2: a re-solve within a stance counts as a push still acting
            when the CoM's velocity left the horizon's prediction faster than this (m/s^2:
            the velocity error over the time since the horizon was solved; 3 m/s^2 is 90 N on
            the default 30 kg robot); 0 or inf: never.
        push_commit_delay_s: while a push acts, the horizon's first touchdown is at least this
            much later (s) than the earliest one otherwise (half a dual support and two
            control periods ahead): the swing foot does not commit to a foothold computed
            from a push only partly felt; the horizon is re-solved when the push ends.
        swing_speed_max_mps: a horizon moves the first swing's foothold from the one it is
            heading to by at most this speed times the time left to the touchdown (m/s): a
            swing foot of finite speed (Drake's). inf (default): the reduced model's feet,
            which reach any foothold within the minimum swing time.
        stop_distance_m: the final stop ends this close to its foot (m).
        stop_speed_tolerance_mps: the run fails (``final_stop``) if the CoM arrives there
            faster than its capture orbit ``w |s - s_f|`` by more than this (m/s).
        base: DP parameters moved to each step (default: Table I).
    """

    control_period_s: float = 0.002
    torque_share: float = 0.5
    omega_span: float = 0.15
    replacement: bool = True
    lateral_dp: bool = True
    lateral_targeting: bool = True
    lateral_tolerance_m: float = 0.01
    max_recovery_steps: int = 3
    recovery_steps: int = 3
    lateral_recovery_m: float = 0.03
    lateral_prediction_max_s: float = math.inf
    sagittal_recovery_mps: float = 0.0
    recovery_half_ds_s: float = 0.1
    recovery_torque_share: float = 0.6
    recovery_torque_share_max: float | None = None
    replan_position_m: float = 0.005
    replan_velocity_mps: float = 0.02
    retime_dual_support: bool = True
    stale_retry_s: float = 0.0
    resolve_other_blocks: bool = True
    push_acceleration_mps2: float = 3.0
    push_commit_delay_s: float = 0.05
    swing_speed_max_mps: float = math.inf
    stop_distance_m: float = 0.02
    stop_speed_tolerance_mps: float = 0.1
    base: DPParameters | None = None

    def __post_init__(self) -> None:
        positive("control_period_s", self.control_period_s)
        if self.control_period_s > 0.05:
            raise InvalidParameterError(
                f"control_period_s must be <= 0.05 s, got {self.control_period_s}"
            )
        if not 0.0 < self.torque_share <= 1.0:
            raise InvalidParameterError(f"torque_share must be in (0, 1], got {self.torque_share}")
        for name in ("omega_span", "lateral_tolerance_m"):
            if finite(name, getattr(self, name)) < 0.0:
                raise InvalidParameterError(f"{name} must be >= 0")
        positive("stop_distance_m", self.stop_distance_m)
        positive_or_inf("swing_speed_max_mps", self.swing_speed_max_mps)
        top = self.recovery_torque_share_max
        if top is not None and not 0.0 < finite("recovery_torque_share_max", top) <= 1.0:
            raise InvalidParameterError(
                f"recovery_torque_share_max must be in (0, 1] or None, got {top}"
            )
        positive_or_inf("push_acceleration_mps2", self.push_acceleration_mps2, allow_zero=True)
        non_negative("push_commit_delay_s", self.push_commit_delay_s)
        if finite("stale_retry_s", self.stale_retry_s) < 0.0:
            raise InvalidParameterError(f"stale_retry_s must be >= 0, got {self.stale_retry_s}")
        if int(self.max_recovery_steps) != self.max_recovery_steps or self.max_recovery_steps < 1:
            raise InvalidParameterError("max_recovery_steps must be an integer >= 1")


DEFAULT_OPTIONS = ControllerOptions()
"""The default :class:`ControllerOptions`."""


@dataclass(frozen=True, eq=False)
class ControllerState:
    """What the controller is told every control period.

    Attributes:
        t_s: time (s).
        step: plan index of the stance step (single support).
        com_W, com_velocity_W: (3,) CoM position (m) and velocity (m/s), world frame.
        swing_liftoff_s: time the swinging foot (of step ``step + 1``) lifted off (s).
    """

    t_s: float
    step: int
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    swing_liftoff_s: float = -math.inf


@dataclass(frozen=True)
class ControllerEvent:
    """A decision or a failure of the controller.

    Attributes:
        t_s: time (s).
        step: plan step the event is about.
        kind: ``outside_R`` (the state left the recoverability bundle), ``recovery`` (a
            horizon of footholds and switch times was planned), ``replanned`` (re-solved from
            a new state), ``replan_failed`` (a re-solve found nothing admissible: the horizon
            solved before is kept, or with ``detail["kept"] == "remainder"`` what is left of it
            after a touchdown, and re-solved again every ``RETRY_S``), ``replaced`` /
            ``lateral_rule`` (a foothold moved at a switch), ``no_recovery`` (no admissible
            horizon: ``detail["constraint"]`` names the most violated constraint),
            ``fallback`` (Eq. 16 and the lateral rule used instead).
        detail: JSON-ready numbers of the decision.
    """

    t_s: float
    step: int
    kind: str
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """``{"t", "step", "kind", **detail}`` (the psp-plan/1 ``recovery`` entries)."""
        return {"t": float(self.t_s), "step": int(self.step), "kind": self.kind, **self.detail}


@dataclass(frozen=True, eq=False)
class Command:
    """The controller's output for one control period.

    Attributes:
        step: stance step.
        omega: commanded phase-space slope (1/s) of the sagittal pendulum.
        tau_sagittal_nm, tau_lateral_nm: flywheel moments (N m, paper sign convention:
            ``tau_y`` along the heading's lateral axis, ``tau_x`` along the heading).
        sigma: sagittal manifold value w.r.t. the orbit steered to (m^4/s^2).
        recovering: a re-placement horizon is being executed.
        next_foothold_W: (3,) foothold of step ``step + 1`` decided so far (m).
        next_switch_time_s: planned time of the next switch (s); NaN when position-driven.
        events: the events of this period.
    """

    step: int
    omega: float
    tau_sagittal_nm: float
    tau_lateral_nm: float
    sigma: float
    recovering: bool
    next_foothold_W: np.ndarray | None
    next_switch_time_s: float
    events: tuple[ControllerEvent, ...] = ()
