"""A single-support arc: the closed-form motion of one step of the pendulum (Eqs. 8-10)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from psp_opt.model.pendulum import CoMSurface


@dataclass(frozen=True)
class SingleSupportArc:
    """Unforced PIPM motion over one stance foot, in the world frame.

    Attributes:
        t0_s: global time of the arc's initial state (s).
        p0_W: initial CoM position (3,) (m), on ``surface``.
        v0_W: initial CoM velocity (3,) (m/s), tangent to ``surface``.
        foot_W: stance foot (3,) (m).
        surface: the step's CoM surface.
        omega: sqrt(g / h) (1/s), h the surface height above the foot.
    """

    t0_s: float
    p0_W: np.ndarray
    v0_W: np.ndarray
    foot_W: np.ndarray
    surface: CoMSurface
    omega: float

    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` (2,) each with ``p_xy - foot_xy = A e^{w t} + B e^{-w t}`` (m)."""
        d = self.p0_W[:2] - self.foot_W[:2]
        vw = self.v0_W[:2] / self.omega
        return 0.5 * (d + vw), 0.5 * (d - vw)

    def state(self, t_local) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (each (N, 3)) at local times ``t_local`` (N,) (s)."""
        t = np.atleast_1d(np.asarray(t_local, dtype=float))
        return arc_states([self], np.zeros(t.size, dtype=int), t)

    @cached_property
    def start_floats(self) -> tuple[float, float, float, float, float, float]:
        """``(x0 - x_f, y0 - y_f, x0', y0', x_f, y_f)`` (m, m/s) as floats, read once (the
        arrays of an arc are not changed after it is made)."""
        fx, fy = float(self.foot_W[0]), float(self.foot_W[1])
        dx = float(self.p0_W[0] - self.foot_W[0])
        dy = float(self.p0_W[1] - self.foot_W[1])
        return dx, dy, float(self.v0_W[0]), float(self.v0_W[1]), fx, fy

    def horizontal_state_at(self, t_local: float) -> tuple[float, float, float, float]:
        """``(x - x_f, y - y_f, x', y')`` (m, m/s) at one local time ``t_local`` (s), as floats
        (the scalar fast path of :meth:`state` and :meth:`state_at`)."""
        w = self.omega
        ch, sh = math.cosh(w * t_local), math.sinh(w * t_local)
        dx, dy, vx0, vy0, _, _ = self.start_floats
        return (
            dx * ch + vx0 / w * sh,
            dy * ch + vy0 / w * sh,
            w * dx * sh + vx0 * ch,
            w * dy * sh + vy0 * ch,
        )

    def state_floats(self, t_local: float) -> tuple[float, ...]:
        """:meth:`state_at`'s nine numbers as floats: position (m), velocity (m/s) and
        acceleration (m/s^2), x, y, z each."""
        rx, ry, vx, vy = self.horizontal_state_at(t_local)
        a, b = self.surface.a, self.surface.b
        fx, fy = self.start_floats[4:]
        x, y = rx + fx, ry + fy
        w2 = self.omega * self.omega
        return (
            *(x, y, a * x + b * y + self.surface.c),
            *(vx, vy, a * vx + b * vy),
            *(w2 * rx, w2 * ry, w2 * (a * rx + b * ry)),
        )

    def state_at(self, t_local: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Single-time version of :meth:`state`: three (3,) arrays (scalar fast path)."""
        q = self.state_floats(t_local)
        return np.array(q[:3]), np.array(q[3:6]), np.array(q[6:])


def arc_states(
    arcs: list[SingleSupportArc], arc_index: np.ndarray, t_local: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`SingleSupportArc.state` of many arcs at once.

    Args:
        arcs: the arcs.
        arc_index: (N,) which arc each time belongs to.
        t_local: (N,) local times on those arcs (s).

    Returns:
        Position (m), velocity (m/s), acceleration (m/s^2), each (N, 3).
    """
    t = np.asarray(t_local, dtype=float)
    table = np.array(
        [(*a.start_floats, a.omega, a.surface.a, a.surface.b, a.surface.c) for a in arcs]
    )  # per arc: p0 - foot (2), v0 (2), foot (2), omega, a, b, c
    dx, dy, vx0, vy0, fx, fy, w, a, b, c = table.T[:, arc_index]  # one row per column
    # one component at a time, the same operations as on the (N, 2) rows
    ch, sh = np.cosh(w * t), np.sinh(w * t)
    rx, ry = dx * ch + vx0 / w * sh, dy * ch + vy0 / w * sh
    vx, vy = w * dx * sh + vx0 * ch, w * dy * sh + vy0 * ch
    w2 = w * w
    ax, ay = w2 * rx, w2 * ry
    p = np.empty((t.size, 3))
    v = np.empty((t.size, 3))
    acc3 = np.empty((t.size, 3))
    p[:, 0], p[:, 1] = rx + fx, ry + fy
    p[:, 2] = a * p[:, 0] + b * p[:, 1] + c
    v[:, 0], v[:, 1], v[:, 2] = vx, vy, a * vx + b * vy
    acc3[:, 0], acc3[:, 1], acc3[:, 2] = ax, ay, a * ax + b * ay
    return p, v, acc3
