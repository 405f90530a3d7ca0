"""What the whole-body controller executes: a sampled CoM reference and a contact schedule.

:class:`SampledReference` is the controller's only view of a plan: at time ``t`` it gives the CoM
position, velocity and acceleration (world frame), the heading, the planned flywheel moment, and,
per foot, the contact intervals (touchdown time, liftoff time, foothold). Synthetic references
(standing, weight shift, a DCM walk on flat ground) are built here; ``psp_opt.sim.plan_adapter``
builds one from a :class:`psp_opt.plan.Plan`. No Drake here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription

FEET = ("left", "right")


@dataclass(frozen=True)
class ContactInterval:
    """One planned stance of one foot.

    Attributes:
        foot: ``"left"`` or ``"right"``.
        step: plan step index (for logs), or -1 for an initial/final support that is no step.
        foothold_W: (3,) contact point on the ground (m).
        normal_W: (3,) unit upward surface normal at the foothold.
        touchdown_time_s: planned touchdown (s); <= 0 for a foot already down at t = 0.
        liftoff_time_s: planned liftoff (s); ``inf`` if the foot stays down.
    """

    foot: str
    step: int
    foothold_W: np.ndarray
    normal_W: np.ndarray
    touchdown_time_s: float
    liftoff_time_s: float


@dataclass(frozen=True)
class ReferenceSample:
    """The CoM reference at one time; all vectors (3,) in the world frame (m, m/s, m/s^2, N m).

    ``foot_forces_W`` maps each foot to its planned ground force on the robot (3,) (N; zero
    while the plan has that foot in the air, NaN where the plan says nothing), or is None when
    the reference carries no forces.
    """

    com_W: np.ndarray
    com_velocity_W: np.ndarray
    com_acceleration_W: np.ndarray
    heading_rad: float
    flywheel_torque_W: np.ndarray
    foot_forces_W: dict | None = None


class CoMReference(Protocol):
    """The interface the controller needs from a plan."""

    duration_s: float

    def sample(self, t_s: float) -> ReferenceSample: ...

    def intervals_of(self, foot: str) -> tuple[ContactInterval, ...]: ...

    def initial_foot_W(self, foot: str) -> np.ndarray: ...


@dataclass(frozen=True)
class SampledReference:
    """A CoM reference sampled in time plus a per-foot contact schedule.

    Attributes:
        t_s: (N,) increasing sample times (s), ``t_s[0] = 0``.
        com_W, com_velocity_W, com_acceleration_W: (N, 3) CoM p, v, a (m, m/s, m/s^2).
        heading_rad: (N,) torso yaw reference (rad).
        flywheel_torque_W: (N, 3) planned moment about the CoM not produced by the feet: the
            torque the flywheel exerts on the body (psp-plan/1's ``flywheel_torque``) (N m).
        intervals: contact intervals of both feet, each foot's in time order.
        initial_feet_W: ``{"left": (3,), "right": (3,)}`` foot contact points at t = 0 (m).
        robot: the robot the reference was made for.
        foot_forces_W: ``{"left": (N, 3), "right": (N, 3)}`` planned ground forces on the robot
            at each foot (N): zero while that foot is planned in the air, NaN where the plan
            gives none (the controller then has no force feedforward); or None.
    """

    t_s: np.ndarray
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    com_acceleration_W: np.ndarray
    heading_rad: np.ndarray
    flywheel_torque_W: np.ndarray
    intervals: tuple[ContactInterval, ...]
    initial_feet_W: dict = field(compare=False)
    robot: RobotDescription = DEFAULT_ROBOT
    foot_forces_W: dict | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if n < 2 or np.any(np.diff(self.t_s) <= 0):
            raise InvalidParameterError("reference times must be >= 2 increasing samples")
        for name in ("com_W", "com_velocity_W", "com_acceleration_W", "flywheel_torque_W"):
            if np.shape(getattr(self, name)) != (n, 3):
                raise InvalidParameterError(f"{name} must have shape ({n}, 3)")
        for foot in FEET:
            ivs = self.intervals_of(foot)
            if any(
                b.touchdown_time_s < a.liftoff_time_s
                for a, b in zip(ivs[:-1], ivs[1:], strict=True)
            ):
                raise InvalidParameterError(f"{foot} contact intervals overlap")
        if self.foot_forces_W is not None:
            for foot in FEET:
                if np.shape(self.foot_forces_W.get(foot)) != (n, 3):
                    raise InvalidParameterError(f"foot_forces_W[{foot!r}] must have shape ({n}, 3)")

    @property
    def duration_s(self) -> float:
        """Last sample time (s)."""
        return float(self.t_s[-1])

    def sample(self, t_s: float) -> ReferenceSample:
        """Linear interpolation of the samples at ``t_s`` (clamped to the sampled range)."""
        t = float(np.clip(t_s, self.t_s[0], self.t_s[-1]))
        i = int(np.clip(np.searchsorted(self.t_s, t) - 1, 0, len(self.t_s) - 2))
        s = (t - self.t_s[i]) / (self.t_s[i + 1] - self.t_s[i])

        def lerp(a):
            return (1 - s) * a[i] + s * a[i + 1]

        vel = lerp(self.com_velocity_W)
        acc = lerp(self.com_acceleration_W)
        if t_s > self.t_s[-1]:
            vel, acc = vel * 0.0, acc * 0.0
        forces = None
        if self.foot_forces_W is not None:
            forces = {f: lerp(np.asarray(self.foot_forces_W[f])) for f in FEET}
        return ReferenceSample(
            lerp(self.com_W),
            vel,
            acc,
            float(lerp(self.heading_rad)),
            lerp(self.flywheel_torque_W),
            forces,
        )

    def intervals_of(self, foot: str) -> tuple[ContactInterval, ...]:
        """That foot's contact intervals in time order."""
        return tuple(
            sorted(
                (iv for iv in self.intervals if iv.foot == foot), key=lambda iv: iv.touchdown_time_s
            )
        )

    def initial_foot_W(self, foot: str) -> np.ndarray:
        """(3,) contact point of ``foot`` at t = 0 (m)."""
        return np.asarray(self.initial_feet_W[foot], dtype=float)

    def planned_in_contact(self, foot: str, t_s: float) -> bool:
        """True if the schedule has ``foot`` down at ``t_s``."""
        return any(iv.touchdown_time_s <= t_s < iv.liftoff_time_s for iv in self.intervals_of(foot))


UP = np.array([0.0, 0.0, 1.0])


def standing_reference(
    duration_s: float = 2.0,
    com_height_m: float | None = None,
    stance_width_m: float | None = None,
    robot: RobotDescription = DEFAULT_ROBOT,
    com_y_amplitude_m: float = 0.0,
    shift_period_s: float = 2.0,
) -> SampledReference:
    """Both feet down at ``(0, ±stance_width/2, 0)``; CoM above the midpoint.

    With ``com_y_amplitude_m > 0`` the CoM sways sideways, ``y = A sin(2 pi t / period)``
    (a weight shift), with consistent velocity and acceleration.
    """
    h = robot.apex_height_m if com_height_m is None else com_height_m
    w = robot.hip_width_m if stance_width_m is None else stance_width_m
    t = np.arange(0.0, duration_s + 1e-9, 0.01)
    k = 2 * math.pi / shift_period_s
    com = np.zeros((len(t), 3))
    vel = np.zeros_like(com)
    acc = np.zeros_like(com)
    com[:, 2] = h
    com[:, 1] = com_y_amplitude_m * np.sin(k * t)
    vel[:, 1] = com_y_amplitude_m * k * np.cos(k * t)
    acc[:, 1] = -com_y_amplitude_m * k**2 * np.sin(k * t)
    feet = {"left": np.array([0.0, w / 2, 0.0]), "right": np.array([0.0, -w / 2, 0.0])}
    intervals = tuple(ContactInterval(f, -1, feet[f], UP, 0.0, math.inf) for f in FEET)
    return SampledReference(
        t, com, vel, acc, np.zeros(len(t)), np.zeros_like(com), intervals, feet, robot
    )


def _quintic(s):
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def dcm_walk_reference(
    n_steps: int = 4,
    step_length_m: float = 0.25,
    step_width_m: float | None = None,
    step_time_s: float = 0.5,
    com_height_m: float | None = None,
    start_time_s: float = 1.0,
    settle_time_s: float = 1.5,
    robot: RobotDescription = DEFAULT_ROBOT,
    dt_s: float = 0.002,
) -> SampledReference:
    """A walk on flat ground with instantaneous support exchange (a point-foot LIPM gait).

    The divergent component of motion xi = p + v / omega is planned backwards from rest over the
    final feet, ``xi_ini,k = f_k + (xi_eos,k - f_k) exp(-omega T)``; during single support on foot
    ``f_k`` the CoM obeys p'' = omega^2 (p - f_k) exactly. An initial double-support phase of
    ``start_time_s`` moves xi from the feet midpoint to ``xi_ini,0``; a final one brings it to the
    midpoint of the last two feet. The right foot steps first (the left is the first stance).
    """
    h = robot.apex_height_m if com_height_m is None else com_height_m
    w = robot.hip_width_m if step_width_m is None else step_width_m
    g = robot.gravity_mps2
    om = math.sqrt(g / h)
    # Footholds: initial right (-1) and left (0) side by side; then alternate.
    feet_seq = []  # (foot, position)
    for k in range(n_steps + 1):
        foot = "left" if k % 2 == 0 else "right"
        x = step_length_m * k if k < n_steps else step_length_m * (n_steps - 1)
        y = w / 2 if foot == "left" else -w / 2
        feet_seq.append((foot, np.array([x, y, 0.0])))
    init_right = np.array([0.0, -w / 2, 0.0])
    # Stance k = 0..n_steps-1 on feet_seq[k], each step_time_s long; final double support on
    # feet_seq[n_steps-1] and feet_seq[n_steps].
    p_last = 0.5 * (feet_seq[n_steps - 1][1] + feet_seq[n_steps][1])
    xi_eos = p_last.copy()
    xi_ini = [None] * n_steps
    decay = math.exp(-om * step_time_s)
    for k in reversed(range(n_steps)):
        f = feet_seq[k][1]
        xi_ini[k] = f + (xi_eos - f) * decay
        xi_eos = xi_ini[k]
    t_end = start_time_s + n_steps * step_time_s + settle_time_s
    t = np.arange(0.0, t_end + 1e-9, dt_s)
    xi = np.zeros((len(t), 3))
    mid0 = 0.5 * (feet_seq[0][1] + init_right)
    for i, ti in enumerate(t):
        if ti < start_time_s:
            xi[i] = mid0 + (xi_ini[0] - mid0) * _quintic(ti / start_time_s)
        elif ti < start_time_s + n_steps * step_time_s:
            k = int((ti - start_time_s) // step_time_s)
            f = feet_seq[k][1]
            tau = ti - start_time_s - k * step_time_s
            xi[i] = f + (xi_ini[k] - f) * math.exp(om * tau)
        else:
            xi[i] = p_last.copy()
    # CoM from p' = -omega (p - xi), integrated exactly per sample (xi piecewise constant-ish).
    com = np.zeros_like(xi)
    com[0] = mid0
    for i in range(1, len(t)):
        a = math.exp(-om * dt_s)
        com[i] = xi[i - 1] + (com[i - 1] - xi[i - 1]) * a
    com[:, 2] = h
    vel = np.gradient(com, t, axis=0)
    acc = np.gradient(vel, t, axis=0)
    vel[:, 2] = 0.0
    acc[:, 2] = 0.0
    intervals = [ContactInterval("right", -1, init_right, UP, -math.inf, start_time_s + 0.0)]
    for k in range(n_steps + 1):
        foot, pos = feet_seq[k]
        td = start_time_s + k * step_time_s if k > 0 else -math.inf
        lo = start_time_s + (k + 1) * step_time_s if k < n_steps - 1 else math.inf
        intervals.append(ContactInterval(foot, k, pos, UP, td, lo))
    feet0 = {"left": feet_seq[0][1], "right": init_right}
    return SampledReference(
        t, com, vel, acc, np.zeros(len(t)), np.zeros_like(com), tuple(intervals), feet0, robot
    )
