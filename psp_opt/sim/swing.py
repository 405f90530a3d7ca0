"""Swing-foot trajectories that clear the terrain between two footholds.

The foot rises to an apex height ``clearance_m`` above the highest terrain point under the
straight line between the footholds (block edges included, sampled), moves horizontally only
while it is high enough (between 15 % and 85 % of the swing), then comes down onto the target,
aiming ``sink_m`` below it so that touchdown is detected by the contact force rather than by the
clock. The apex is reached at ``apex_at`` of the swing (0.5; earlier when the path still
clears the terrain, :func:`earliest_apex`, which lengthens the descent of a step down). The
descent is a quintic from the apex (at rest) that ends, at ``approach_start`` of the swing,
moving down at ``late_descent_mps`` with zero acceleration; from there the foot descends
straight at that speed, which continues after the planned touchdown time while no contact is
detected. The foot thus meets the ground at about ``late_descent_mps`` (the smoothstep it
replaced reached the ground at 2-3 m/s on long steps: the foot bounced and, lightly loaded,
slid at the friction-cone edge).
All positions are of the foot-sphere centre in the world frame (m).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.planning.multicontact import quintic_coefficients, quintic_eval


def _smooth(s: float) -> tuple[float, float, float]:
    """Quintic smoothstep on [0, 1]: value, first and second derivative wrt s."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


def _hermite_v1(u: float) -> tuple[float, float, float]:
    """Quintic Hermite basis of the end velocity on [0, 1] (zero ends, zero end accelerations,
    unit end slope): value, first and second derivative wrt u."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 0.0, 1.0, 0.0
    return (
        -4 * u**3 + 7 * u**4 - 3 * u**5,
        -12 * u**2 + 28 * u**3 - 15 * u**4,
        -24 * u + 84 * u**2 - 60 * u**3,
    )


HORIZONTAL_END = 0.85
"""Swing fraction by which a :class:`SwingTrajectory`'s horizontal motion is done."""


@dataclass(frozen=True)
class SwingTrajectory:
    """Foot-centre path from ``start_W`` (at ``t0_s``) to ``target_W`` (at ``t1_s``).

    Attributes:
        start_W, target_W: (3,) foot-sphere centre at liftoff and at touchdown (m).
        t0_s, t1_s: liftoff and planned touchdown times (s).
        apex_z_m: highest foot-centre height (m).
        sink_m: how far below ``target_W`` the descent aims at ``t1_s`` (m).
        late_descent_mps: speed of the final straight descent, from ``approach_start`` of the
            swing on and after ``t1_s`` while no contact is detected (m/s).
        approach_start: swing fraction (``apex_at``..1) where the final straight descent starts.
        apex_at: swing fraction (0..``approach_start``) at the apex.
        horizontal_start: swing fraction where the horizontal motion starts (it ends at
            :data:`HORIZONTAL_END`); later when a riser next to the lift-off foot is in the way
            (:func:`clear_of_terrain`).
    """

    start_W: np.ndarray
    target_W: np.ndarray
    t0_s: float
    t1_s: float
    apex_z_m: float
    sink_m: float = 0.01
    late_descent_mps: float = 0.3
    approach_start: float = 1.0
    apex_at: float = 0.5
    horizontal_start: float = 0.15

    def __post_init__(self) -> None:
        if not self.t1_s > self.t0_s:
            raise InvalidParameterError("swing needs t1_s > t0_s")
        if not 0.0 < self.apex_at < self.approach_start <= 1.0:
            raise InvalidParameterError("need 0 < apex_at < approach_start <= 1")
        if not 0.0 <= self.horizontal_start < HORIZONTAL_END:
            raise InvalidParameterError(
                f"need 0 <= horizontal_start < {HORIZONTAL_END}, got {self.horizontal_start}"
            )

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Foot-centre position, velocity, acceleration (3,) each at ``t_s``."""
        T = self.t1_s - self.t0_s
        s = (t_s - self.t0_s) / T
        p0, p1 = np.asarray(self.start_W), np.asarray(self.target_W)
        p = np.zeros(3)
        v = np.zeros(3)
        a = np.zeros(3)
        # Horizontal: smoothstep over s in [horizontal_start, HORIZONTAL_END].
        span_h = HORIZONTAL_END - self.horizontal_start
        h, dh, ddh = _smooth((s - self.horizontal_start) / span_h)
        d = p1[:2] - p0[:2]
        p[:2] = p0[:2] + d * h
        v[:2] = d * dh / (span_h * T)
        a[:2] = d * ddh / (span_h * T) ** 2
        # Vertical: up to the apex over [0, apex_at]; down over [apex_at, approach_start] to the
        # start of the straight final descent (quintic Hermite, end velocity -late_descent_mps).
        z1 = p1[2] - self.sink_m
        vd = self.late_descent_mps
        sa, s0 = self.approach_start, self.apex_at
        z_app = z1 + vd * (1.0 - sa) * T
        if s < s0:
            z, dz, ddz = _smooth(s / s0)
            span = self.apex_z_m - p0[2]
            p[2] = p0[2] + span * z
            v[2] = span * dz / (s0 * T)
            a[2] = span * ddz / (s0 * T) ** 2
        elif s < sa:
            Td = (sa - s0) * T
            z, dz, ddz = _smooth((s - s0) / (sa - s0))
            h, dh, ddh = _hermite_v1((s - s0) / (sa - s0))
            span = z_app - self.apex_z_m
            p[2] = self.apex_z_m + span * z - vd * Td * h
            v[2] = (span * dz - vd * Td * dh) / Td
            a[2] = (span * ddz - vd * Td * ddh) / Td**2
        else:
            p[2] = z1 - vd * (t_s - self.t1_s)
            v[2] = -vd
            a[2] = 0.0
        return p, v, a


def swing_apex_z(
    terrain, start_W, target_W, clearance_m: float, foot_radius_m: float, n_samples: int = 25
) -> float:
    """Apex foot-centre height (m): ``clearance_m`` above the highest obstacle.

    Obstacles are both ends (foot centres) and the terrain under the line between them raised by
    ``foot_radius_m``. ``terrain`` may be ``None`` (only the ends count). Points off every block
    are ignored.
    """
    p0, p1 = np.asarray(start_W, float), np.asarray(target_W, float)
    z = max(p0[2], p1[2])
    if terrain is not None:
        heights = _heights_along(terrain, p0, p1, n_samples)
        if np.any(np.isfinite(heights)):
            z = max(z, float(np.nanmax(heights)) + foot_radius_m)
    return z + clearance_m


def _heights_along(terrain, start_W, end_W, n_samples: int) -> np.ndarray:
    """Terrain heights (m, NaN off every block) at ``n_samples`` points evenly spaced on the
    horizontal line from ``start_W`` to ``end_W`` (both ends included), (n_samples,)."""
    p0, p1 = np.asarray(start_W, float)[:2], np.asarray(end_W, float)[:2]
    xy = p0 + np.linspace(0.0, 1.0, n_samples)[:, None] * (p1 - p0)
    return terrain.height_profile(xy[:, 0], xy[:, 1])


def earliest_apex(
    trajectory: SwingTrajectory,
    terrain,
    clearance_m: float,
    foot_radius_m: float,
    candidates=(0.3, 0.4),
    n_samples: int = 40,
) -> SwingTrajectory:
    """``trajectory`` with the earliest ``apex_at`` among ``candidates`` whose path keeps the
    foot sphere ``clearance_m / 2`` above the terrain between 15 % and 85 % of the swing
    (unchanged if none does, or without a terrain)."""
    if terrain is None:
        return trajectory
    ss = np.linspace(0.15, 0.85, n_samples)
    for c in sorted(candidates):
        if not c < trajectory.apex_at:
            continue
        cand = replace(trajectory, apex_at=c)
        bottom, ground = _bottom_and_ground(cand, terrain, foot_radius_m, ss)
        ok = ~np.isfinite(ground) | (bottom >= ground + 0.5 * clearance_m)
        if np.all(ok):
            return cand
    return trajectory


def _bottom_and_ground(trajectory, terrain, foot_radius_m: float, fractions: np.ndarray):
    """Height of the foot sphere's bottom and of the terrain under it (nan off every block),
    (M,) each (m), at the swing ``fractions`` (M,) of ``trajectory``."""
    T = trajectory.t1_s - trajectory.t0_s
    pts = np.array([trajectory.evaluate(trajectory.t0_s + si * T)[0] for si in fractions])
    return pts[:, 2] - foot_radius_m, terrain.height_profile(pts[:, 0], pts[:, 1])


def collides(trajectory, terrain, foot_radius_m: float, n_samples: int = 60) -> bool:
    """The foot sphere of ``trajectory`` dips into the terrain between 2 % and 90 % of its
    swing (its ends touch the ground by design) by more than 5 mm (a foot in contact sinks a
    few mm into the simulated ground, and a swing starts there)."""
    if terrain is None:
        return False
    ss = np.linspace(0.02, 0.9, n_samples)
    bottom, ground = _bottom_and_ground(trajectory, terrain, foot_radius_m, ss)
    return bool(np.any(np.isfinite(ground) & (bottom < ground - 5e-3)))


def clear_of_terrain(
    trajectory: SwingTrajectory,
    terrain,
    foot_radius_m: float,
    starts=(0.25, 0.35, 0.45),
) -> SwingTrajectory:
    """``trajectory``, or if it dips into the terrain (:func:`collides`: a foot lifting off
    next to a higher block's riser meets the riser while still low), the first of ``starts``
    as a later horizontal start (with the apex no earlier) that does not; unchanged if none
    does."""
    if not collides(trajectory, terrain, foot_radius_m):
        return trajectory
    for h in starts:
        if not h < trajectory.approach_start:
            continue
        cand = replace(
            trajectory,
            horizontal_start=h,
            apex_at=min(max(trajectory.apex_at, h), 0.5 * (h + trajectory.approach_start)),
        )
        if not collides(cand, terrain, foot_radius_m):
            return cand
    return trajectory


def retimed(
    traj: SwingTrajectory, t_s: float, t1_s: float, min_remaining_s: float
) -> SwingTrajectory:
    """``traj`` landing at ``t1_s`` instead, from ``t_s`` on, without a jump in position.

    The progress ``(t_s - t0) / (t1 - t0)`` at ``t_s`` is kept (so the foot's commanded
    position is continuous; only its speed changes): the remaining fraction of the swing is
    stretched or shrunk to end at ``max(t1_s, t_s + min_remaining_s)``. Before liftoff
    progress or after touchdown the trajectory is returned unchanged.
    """
    T = traj.t1_s - traj.t0_s
    s = (t_s - traj.t0_s) / T
    if not 0.0 <= s < 1.0:
        return traj
    t1 = max(float(t1_s), t_s + min_remaining_s)
    if abs(t1 - traj.t1_s) < 1e-4:
        return traj
    T_new = (t1 - t_s) / (1.0 - s)
    return replace(traj, t0_s=t1 - T_new, t1_s=t1)


@dataclass(frozen=True, eq=False)
class RedirectedSwing:
    """The rest of a swing sent to a new target or touchdown time mid-swing.

    A recovery horizon may move a swing foot's target late in its swing (a push at mid-stance
    leaves less than half a swing), when :class:`SwingTrajectory`'s fixed profile would jump
    or scuff. This path starts from the commanded foot state at ``redirect_s`` (so the
    reference is continuous in position and velocity) and, over the remaining time
    ``T = t1_s - redirect_s``:

    * horizontally: a quintic to the target at rest, done at ``horizontal_until`` of ``T``;
    * vertically: a quintic to ``hover_z_m`` (at rest) by ``rise_until`` of ``T``, held while
      the foot moves, then from ``horizontal_until`` a quintic down to ``sink_m`` below the
      target arriving at ``late_descent_mps`` with zero acceleration, continued straight down
      at that speed after ``t1_s`` while no contact is detected (as in
      :class:`SwingTrajectory`).

    ``t0_s`` stays the swing's lift-off, so swing progress ``(t - t0_s) / (t1_s - t0_s)``
    keeps its meaning (touchdown detection past half the swing). Positions are of the
    foot-sphere centre in the world frame (m).

    Attributes:
        start_W, start_velocity_W: (3,) commanded foot position (m) and velocity (m/s) at
            ``redirect_s``.
        target_W: (3,) foot-sphere centre at touchdown (m).
        t0_s: the swing's lift-off (s); redirect_s: start of this path (s), ``>= t0_s``;
            t1_s: planned touchdown (s), ``> redirect_s``.
        hover_z_m: height the foot moves across at (m).
        sink_m, late_descent_mps: as in :class:`SwingTrajectory`.
        rise_until, horizontal_until: fractions of the remaining time, ``0 < rise_until <
            horizontal_until < 1``.
        lift_first: the horizontal motion only brakes to rest (half the velocity times the
            rise) while the foot rises, and moves to the target from ``rise_until`` on (a foot
            low beside a riser).
    """

    start_W: np.ndarray
    start_velocity_W: np.ndarray
    target_W: np.ndarray
    t0_s: float
    redirect_s: float
    t1_s: float
    hover_z_m: float
    sink_m: float = 0.01
    late_descent_mps: float = 0.3
    rise_until: float = 0.3
    horizontal_until: float = 0.65
    lift_first: bool = False

    def __post_init__(self) -> None:
        if not self.t1_s > self.redirect_s >= self.t0_s:
            raise InvalidParameterError("a redirected swing needs t1_s > redirect_s >= t0_s")
        if not 0.0 < self.rise_until < self.horizontal_until < 1.0:
            raise InvalidParameterError("need 0 < rise_until < horizontal_until < 1")

    @cached_property
    def _pieces(self) -> dict:
        """The path's quintic pieces (:func:`_piece`), computed once."""
        T = self.t1_s - self.redirect_s
        p0, v0 = np.asarray(self.start_W, float), np.asarray(self.start_velocity_W, float)
        p1 = np.asarray(self.target_W, float)
        zero2 = np.zeros(2)
        t_rise, t_down = self.rise_until * T, self.horizontal_until * T
        pieces = {
            "rise": _piece(p0[2:], v0[2:], [self.hover_z_m], [0.0], t_rise),
            "down": _piece(
                [self.hover_z_m],
                [0.0],
                [p1[2] - self.sink_m],
                [-self.late_descent_mps],
                T - t_down,
            ),
        }
        if not self.lift_first:
            pieces["across"] = _piece(p0[:2], v0[:2], p1[:2], zero2, t_down)
        else:
            rest = p0[:2] + 0.5 * t_rise * v0[:2]
            pieces["brake"] = _piece(p0[:2], v0[:2], rest, zero2, t_rise)
            pieces["across"] = _piece(rest, zero2, p1[:2], zero2, t_down - t_rise)
        return pieces

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Foot-centre position, velocity, acceleration (3,) each at ``t_s``."""
        T = self.t1_s - self.redirect_s
        tau = max(t_s - self.redirect_s, 0.0)
        pieces = self._pieces
        p, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
        z1, vd = self.target_W[2] - self.sink_m, self.late_descent_mps
        t_rise, t_down = self.rise_until * T, self.horizontal_until * T
        if not self.lift_first:
            p[:2], v[:2], a[:2] = _at(pieces["across"], min(tau, T))
        elif tau < t_rise:
            p[:2], v[:2], a[:2] = _at(pieces["brake"], tau)
        else:
            p[:2], v[:2], a[:2] = _at(pieces["across"], min(tau, T) - t_rise)
        if tau < t_rise:
            z = _at(pieces["rise"], tau)
        elif tau < t_down:
            z = (np.array([self.hover_z_m]), np.zeros(1), np.zeros(1))
        elif tau < T:
            z = _at(pieces["down"], tau - t_down)
        else:
            z = (np.array([z1 - vd * (tau - T)]), np.array([-vd]), np.zeros(1))
        p[2], v[2], a[2] = z[0][0], z[1][0], z[2][0]
        return p, v, a


def _piece(x0, v0, x1, v1, duration_s: float):
    """A quintic from ``(x0, v0, 0)`` to ``(x1, v1, 0)`` over ``duration_s`` (s), (D,) ends:
    ``(coefficients, x1, v1, duration_s)`` for :func:`_at`."""
    x0, v0, x1, v1 = (np.atleast_1d(np.asarray(q, float)) for q in (x0, v0, x1, v1))
    c = quintic_coefficients(x0, v0, np.zeros_like(x0), x1, v1, np.zeros_like(x1), duration_s)
    return c, x1, v1, duration_s


def _at(piece, tau: float):
    """Position, velocity, acceleration (D,) of a :func:`_piece` at ``tau`` (s) after its
    start; after its end it moves on at its end velocity."""
    c, x1, v1, duration_s = piece
    if tau >= duration_s:
        return x1 + v1 * (tau - duration_s), v1.copy(), np.zeros_like(x1)
    p, v, a = quintic_eval(c, [tau])
    return p[0], v[0], a[0]


def redirected(
    swing,
    t_s: float,
    target_W,
    t1_s: float,
    terrain,
    clearance_m: float,
    foot_radius_m: float,
    n_samples: int = 25,
) -> RedirectedSwing:
    """``swing`` (a :class:`SwingTrajectory` or :class:`RedirectedSwing`) sent from its
    commanded state at ``t_s`` to ``target_W`` (3,) by ``t1_s`` (s, ``> t_s``). It moves
    across at half of ``clearance_m`` above the highest of the target and the terrain under
    its horizontal path (``n_samples`` points; ``terrain`` None: the target only)."""
    p, v, _ = swing.evaluate(t_s)
    target = np.asarray(target_W, float)
    path = RedirectedSwing(p, v, target, min(swing.t0_s, t_s), t_s, float(t1_s), target[2])
    path = replace(path, sink_m=swing.sink_m, late_descent_mps=swing.late_descent_mps)
    for lift_first in (False, True):
        cand = replace(path, lift_first=lift_first)
        cand = replace(cand, hover_z_m=_hover(cand, terrain, foot_radius_m, n_samples))
        cand = replace(cand, hover_z_m=cand.hover_z_m + 0.5 * clearance_m)
        if not collides(cand, terrain, foot_radius_m):
            return cand
    return cand


def _hover(path: RedirectedSwing, terrain, foot_radius_m: float, n_samples: int) -> float:
    """Highest foot-centre height (m) of the target and the terrain under ``path``'s
    horizontal motion (the quintic starts with the foot's velocity and may leave the
    straight line)."""
    t_end = path.redirect_s + path.horizontal_until * (path.t1_s - path.redirect_s)
    xy = np.array([path.evaluate(t)[0][:2] for t in np.linspace(path.redirect_s, t_end, n_samples)])
    top = float(path.target_W[2])
    if terrain is not None:
        heights = terrain.height_profile(xy[:, 0], xy[:, 1])
        if np.any(np.isfinite(heights)):
            top = max(top, float(np.nanmax(heights)) + foot_radius_m)
    return top


REDIRECT_MIN_S = 0.1
"""Shortest time (s) a redirected swing foot is given to reach a new target."""


def follow_horizon(
    swing,
    t_s: float,
    target_W,
    touchdown_s: float,
    terrain,
    clearance_m: float,
    foot_radius_m: float,
    min_time_s: float = REDIRECT_MIN_S,
):
    """``swing`` sent to a recovery horizon's ``target_W`` (3,) and ``touchdown_s`` (s) from
    ``t_s`` on (:func:`redirected`, at least ``min_time_s`` ahead), or ``swing`` itself when it
    already goes there (1 cm) then (10 ms), or lands there within ``min_time_s`` while the
    horizon's time is as close or already past (a stale horizon's time must not push the
    touchdown ahead of the foot every period)."""
    target = np.asarray(target_W, float)
    soon = t_s + min_time_s
    if np.linalg.norm(np.asarray(swing.target_W) - target) < 0.01:
        if abs(swing.t1_s - touchdown_s) < 0.01 or (touchdown_s < soon and swing.t1_s <= soon):
            return swing
    t1 = max(float(touchdown_s), soon)
    return redirected(swing, t_s, target, t1, terrain, clearance_m, foot_radius_m)


RISER_REACH_M = 0.02
"""A re-placed swing foot this close to its target (horizontally, m) follows its path down."""
RISER_MIN_M = 0.005
"""Terrain this much higher (m) between a swing foot and its target than under it is a riser."""
RISER_CLEARANCE_M = 0.01
"""A lagging swing foot's centre is held this far (m) above the riser's top plus its radius."""


def above_riser(terrain, target_W, foot_W, p_des, v_des, a_des, foot_radius_m: float):
    """The desired foot-centre (position, velocity, acceleration) (3,) each of a swing, with
    its height held above a riser between the measured foot centre ``foot_W`` (3,) and the
    swing's target ``target_W`` (3,) until the foot is within ``RISER_REACH_M`` of it
    horizontally (a path descends on time; a foot lagging it would hit the riser's face short
    of the target). Unchanged when the foot is that close, the terrain between is no higher
    than under the foot (``RISER_MIN_M``), or the path is above the riser anyway."""
    gap = np.asarray(target_W, float)[:2] - np.asarray(foot_W, float)[:2]
    if float(np.linalg.norm(gap)) < RISER_REACH_M:
        return p_des, v_des, a_des
    heights = _heights_along(terrain, foot_W, target_W, 9)
    if not np.isfinite(heights[0]):
        return p_des, v_des, a_des
    top = float(np.nanmax(heights))
    floor = top + foot_radius_m + RISER_CLEARANCE_M
    if top < heights[0] + RISER_MIN_M or p_des[2] >= floor:
        return p_des, v_des, a_des
    p, v, a = (np.array(x, float) for x in (p_des, v_des, a_des))
    p[2], v[2], a[2] = floor, max(float(v[2]), 0.0), 0.0
    return p, v, a
