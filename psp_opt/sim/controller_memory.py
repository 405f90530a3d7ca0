"""The whole-body controller's records: per-foot modes, touchdowns, its abstract state and its
diagnostics.

:class:`FootMode` and :class:`ControllerMemory` (the Drake system's abstract state) are
frozen; :class:`ControllerStats` is the mutable per-tick log of
:class:`psp_opt.sim.controller.WholeBodyController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.sim.swing import RedirectedSwing, SwingTrajectory


@dataclass(frozen=True)
class FootMode:
    """Mode of one foot.

    Attributes:
        foot: ``"left"``/``"right"``.
        in_stance: True in stance.
        interval_index: index in ``reference.intervals_of(foot)`` of the current stance (stance)
            or of the targeted next stance (swing); -1 if none.
        contact_W: (3,) contact point in stance (m), or None.
        normal_W: (3,) contact normal in stance.
        swing: the swing path (swing): the planned :class:`SwingTrajectory`, or a
            :class:`RedirectedSwing` once a recovery horizon redirected it; None in stance.
        replaced: the swing target is a re-placed foothold (second stage or DCM rule).
        since_s: time the mode began (touchdown or liftoff) (s); -inf for the initial mode.
    """

    foot: str
    in_stance: bool
    interval_index: int
    contact_W: np.ndarray | None = None
    normal_W: np.ndarray | None = None
    swing: SwingTrajectory | RedirectedSwing | None = None
    replaced: bool = False
    since_s: float = -math.inf


@dataclass(frozen=True)
class TouchdownRecord:
    """One detected touchdown: plan step, foot, time (s), contact points (3,) (m).

    ``planned_W`` is the foothold in force when the foot landed (the swing's target, after any
    re-placement); ``plan_W`` is the plan's original foothold of that step; ``replaced`` is
    True if the swing target had been re-placed (beyond the plan's translation ``offset_W``).
    """

    step: int
    foot: str
    t_s: float
    planned_W: np.ndarray
    actual_W: np.ndarray
    plan_W: np.ndarray | None = None
    replaced: bool = False


@dataclass(frozen=True)
class ControllerMemory:
    """The controller's abstract state.

    ``offset_W`` (3,) is the horizontal translation of the plan being executed: after a foot
    lands off its planned foothold (step adjustment), the rest of the plan (CoM reference and
    later footholds) is executed translated by the landing error.
    """

    feet: tuple[FootMode, ...]
    touchdowns: tuple[TouchdownRecord, ...] = ()
    qp_failures: int = 0
    offset_W: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def replacements(self) -> int:
        """Number of touchdowns on a re-placed foothold."""
        return sum(td.replaced for td in self.touchdowns)

    def mode(self, foot: str) -> FootMode:
        return next(m for m in self.feet if m.foot == foot)


@dataclass
class ControllerStats:
    """Diagnostics (mutable): wall time per QP tick (s) and the first stage's log."""

    tick_wall_s: list = field(default_factory=list)
    robust: list = field(default_factory=list)
    """The robust controller's log per single-support tick: ``(t, step, sigma, omega, tau_y,
    tracking, tau_x)`` (``tracking`` 1 in plan tracking, 0 while a recovery horizon runs)."""
    loaded_normal_n: float = math.inf
    """Contacts above this normal force (N) enter ``friction_ticks`` (set by the simulator)."""
    friction_ticks: list = field(default_factory=list)
    """Per tick, the largest ``|f_t| / f_n`` of the feet's loaded point contacts (0 if none)."""
    com_task: list = field(default_factory=list)
    """Per solved tick ``(t, a_des (3), a_qp (3))``: the CoM acceleration the QP was asked
    for and the one its solution makes (m/s^2, world)."""
    wheels: list = field(default_factory=list)
    """Per tick ``(t, w_pitch, w_roll, u_pitch, u_roll, saturated_pitch, saturated_roll)``:
    wheel speeds relative to the torso (rad/s), motor torques (N m) and 0/1 saturation flags
    (see ``_log_wheels``)."""
