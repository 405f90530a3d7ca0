"""Swing-foot trajectories that clear the terrain between two footholds.

The foot rises to an apex height ``clearance_m`` above the highest terrain point under the
straight line between the footholds (block edges included, sampled), moves horizontally only
while it is high enough (between 15 % and 85 % of the swing), then comes down onto the target,
aiming ``sink_m`` below it so that touchdown is detected by the contact force rather than by the
clock. After the planned touchdown time the target keeps descending at ``late_descent_mps``.
All positions are of the foot-sphere centre in the world frame (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InvalidParameterError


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


@dataclass(frozen=True)
class SwingTrajectory:
    """Foot-centre path from ``start_W`` (at ``t0_s``) to ``target_W`` (at ``t1_s``).

    Attributes:
        start_W, target_W: (3,) foot-sphere centre at liftoff and at touchdown (m).
        t0_s, t1_s: liftoff and planned touchdown times (s).
        apex_z_m: highest foot-centre height (m).
        sink_m: how far below ``target_W`` the descent aims (m).
        late_descent_mps: descent speed after ``t1_s`` while no contact is detected (m/s).
    """

    start_W: np.ndarray
    target_W: np.ndarray
    t0_s: float
    t1_s: float
    apex_z_m: float
    sink_m: float = 0.01
    late_descent_mps: float = 0.2

    def __post_init__(self) -> None:
        if not self.t1_s > self.t0_s:
            raise InvalidParameterError("swing needs t1_s > t0_s")

    def evaluate(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Foot-centre position, velocity, acceleration (3,) each at ``t_s``."""
        T = self.t1_s - self.t0_s
        s = (t_s - self.t0_s) / T
        p0, p1 = np.asarray(self.start_W), np.asarray(self.target_W)
        p = np.zeros(3)
        v = np.zeros(3)
        a = np.zeros(3)
        # Horizontal: smoothstep over s in [0.15, 0.85].
        h, dh, ddh = _smooth((s - 0.15) / 0.7)
        d = p1[:2] - p0[:2]
        p[:2] = p0[:2] + d * h
        v[:2] = d * dh / (0.7 * T)
        a[:2] = d * ddh / (0.7 * T) ** 2
        # Vertical: up to the apex over [0, 0.5], down to target - sink over [0.5, 1].
        z1 = p1[2] - self.sink_m
        if s < 0.5:
            z, dz, ddz = _smooth(s / 0.5)
            span = self.apex_z_m - p0[2]
            p[2] = p0[2] + span * z
        else:
            z, dz, ddz = _smooth((s - 0.5) / 0.5)
            span = z1 - self.apex_z_m
            p[2] = self.apex_z_m + span * z
        v[2] = span * dz / (0.5 * T)
        a[2] = span * ddz / (0.5 * T) ** 2
        if s > 1.0:
            p[2] = z1 - self.late_descent_mps * (t_s - self.t1_s)
            v[2] = -self.late_descent_mps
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
        s = np.linspace(0.0, 1.0, n_samples)
        xs = p0[0] + s * (p1[0] - p0[0])
        ys = p0[1] + s * (p1[1] - p0[1])
        heights = terrain.height_profile(xs, ys)
        if np.any(np.isfinite(heights)):
            z = max(z, float(np.nanmax(heights)) + foot_radius_m)
    return z + clearance_m
