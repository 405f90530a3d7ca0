"""Prismatic inverted pendulum with a flywheel on a linear CoM surface (paper Eqs. 3-5, 8-10).

Conventions (world frame W, z up, SI units):

* CoM ``p = (x, y, z)``, point foot ``p_f``, mass ``m``, gravity ``g`` along ``-z``.
* The ground reaction force on the robot is ``f = m (p'' + g e_z)``.
* ``tau`` is the paper's flywheel moment ``tau_com``: the rate of change of the
  flywheel's angular momentum, i.e. the torque the body's motors apply *to the
  flywheel*. The moment balance about the CoM reads ``(p - p_f) x f + tau = 0``
  (paper Eq. 3). The torque the flywheel exerts *on the body* is ``-tau``; that is
  what the psp-plan/1 field ``flywheel_torque`` stores, so that there the moments
  of the contact forces about the CoM plus ``flywheel_torque`` sum to zero.
* With this sign, ``tau_y > 0`` decelerates forward (+x) motion, as in the paper's
  Theorem: ``x'' = w^2 (x - x_f) - w^2/(m g) (tau_y + b tau_z)``.

On the surface ``z = a x + b y + c`` the moment balance gives exactly::

    x'' = w^2 (x - x_f) - w^2/(m g) (tau_y + b tau_z)
    y'' = w^2 (y - y_f) + w^2/(m g) (tau_x + a tau_z)
    z'' = a x'' + b y''
    w^2 = g / h,   h = a x_f + b y_f + c - z_f

A point foot transmits no moment, so ``tau`` must be perpendicular to ``p - p_f``
(the component of the moment balance along the leg): given ``tau_x`` and ``tau_y``,
:func:`point_foot_yaw_torque` returns the ``tau_z`` that makes it so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.robot import GRAVITY_MPS2
from psp_opt.validation import finite, finite_array


@dataclass(frozen=True)
class CoMSurface:
    """A linear CoM surface ``z = a x + b y + c`` in the world frame.

    Attributes:
        a: slope dz/dx (dimensionless).
        b: slope dz/dy (dimensionless).
        c: height offset (m).
    """

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        for name in ("a", "b", "c"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))

    def height(self, x, y):
        """CoM height ``z`` (m) on the surface at horizontal position (x, y) (m); broadcasts."""
        return self.a * np.asarray(x) + self.b * np.asarray(y) + self.c

    def apex_height(self, foot_W) -> float:
        """Height ``h`` (m) of the surface above the foot ``foot_W`` (3,) (Eq. 5)."""
        if type(foot_W) is np.ndarray and foot_W.shape == (3,) and foot_W.dtype == np.float64:
            # the planner's hot path: a finite foot gives a finite height (checked below)
            h = float(self.a * foot_W[0] + self.b * foot_W[1] + self.c - foot_W[2])
            if math.isfinite(h):
                return h
        f = finite_array("foot_W", foot_W, (3,))
        return float(self.a * f[0] + self.b * f[1] + self.c - f[2])

    def omega(self, foot_W, gravity_mps2: float = GRAVITY_MPS2) -> float:
        """Phase-space asymptotic slope ``sqrt(g / h)`` (1/s) for a foot below the surface."""
        h = self.apex_height(foot_W)
        if h <= 0.0:
            raise InvalidParameterError(
                f"CoM surface {self.as_list()} is not above the foot {list(foot_W)} (h = {h:.4g} m)"
            )
        return math.sqrt(gravity_mps2 / h)

    def as_list(self) -> list[float]:
        """``[a, b, c]``."""
        return [self.a, self.b, self.c]


def point_foot_yaw_torque(leg_W, tau_x: float, tau_y: float) -> float:
    """The ``tau_z`` (N m) that makes ``tau`` perpendicular to the leg ``leg_W = p - p_f`` (3,).

    A point foot cannot transmit a moment, so the component of ``tau`` along the
    leg must vanish: ``r . tau = 0``.
    """
    r = finite_array("leg_W", leg_W, (3,))
    if r[2] <= 0.0:
        raise InvalidParameterError(f"the CoM must be above the foot, got leg vector {r.tolist()}")
    return float(-(r[0] * tau_x + r[1] * tau_y) / r[2])


def pendulum_acceleration(
    p_W,
    foot_W,
    surface: CoMSurface,
    tau=(0.0, 0.0, 0.0),
    mass_kg: float = 1.0,
    gravity_mps2: float = GRAVITY_MPS2,
) -> np.ndarray:
    """CoM acceleration (m/s^2, shape (3,)) of the PIPM with a flywheel (Eq. 4, signs above).

    Args:
        p_W: CoM position (3,), on ``surface`` (only x, y are used).
        foot_W: stance-foot position (3,).
        surface: the step's CoM surface.
        tau: flywheel moment ``(tau_x, tau_y, tau_z)`` (N m), paper convention.
        mass_kg: total mass (kg).
        gravity_mps2: g (m/s^2).
    """
    p = np.asarray(p_W, dtype=float)
    f = np.asarray(foot_W, dtype=float)
    tx, ty, tz = (float(t) for t in tau)
    w2 = surface.omega(f, gravity_mps2) ** 2
    mg = mass_kg * gravity_mps2
    xdd = w2 * (p[0] - f[0]) - w2 / mg * (ty + surface.b * tz)
    ydd = w2 * (p[1] - f[1]) + w2 / mg * (tx + surface.a * tz)
    return np.array([xdd, ydd, surface.a * xdd + surface.b * ydd])


def moment_balance_residual(
    p_W, pdd_W, foot_W, tau, mass_kg: float, gravity_mps2: float = GRAVITY_MPS2
) -> np.ndarray:
    """``(p - p_f) x f + tau`` (N m, (3,)) with ``f = m (p'' + g e_z)``: zero when balanced."""
    p = np.asarray(p_W, dtype=float)
    force = mass_kg * (np.asarray(pdd_W, dtype=float) + np.array([0.0, 0.0, gravity_mps2]))
    return np.cross(p - np.asarray(foot_W, dtype=float), force) + np.asarray(tau, dtype=float)


@dataclass(frozen=True)
class PendulumState1D:
    """One horizontal axis of the pendulum: position (m), velocity (m/s), acceleration (m/s^2)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def propagate_1d(x0: float, xd0: float, pivot: float, omega: float, t) -> PendulumState1D:
    """Closed-form solution of ``x'' = w^2 (x - pivot)`` (Eqs. 9-10), broadcast over ``t`` (s).

    ``pivot`` is the foot for a zero flywheel moment, or the shifted pivot
    ``x_f + tau_y / (m g)`` for a constant one.
    """
    t = np.asarray(t, dtype=float)
    xt0 = x0 - pivot
    ch = np.cosh(omega * t)
    sh = np.sinh(omega * t)
    xt = xt0 * ch + xd0 / omega * sh
    xd = omega * xt0 * sh + xd0 * ch
    return PendulumState1D(xt + pivot, xd, omega**2 * xt)


def _passing_times(x0: float, xd0: float, x1: float, pivot: float, omega: float):
    """Times ``t >= 0`` (s) at which the orbit from (x0, xd0) is at ``x1``, each with its
    velocity there (m/s): ``x - pivot = A e^{wt} + B e^{-wt}``, a quadratic in ``e^{wt}``."""
    a = 0.5 * ((x0 - pivot) + xd0 / omega)
    b = 0.5 * ((x0 - pivot) - xd0 / omega)
    c = x1 - pivot
    # a u^2 - c u + b = 0
    roots: list[float] = []
    if abs(a) < 1e-15:
        if abs(c) > 1e-15:
            roots.append(b / c)
    else:
        disc = c * c - 4.0 * a * b
        if disc >= 0.0:
            sq = math.sqrt(disc)
            # numerically stable pair
            q = 0.5 * (c + math.copysign(sq, c)) if c != 0.0 else 0.5 * sq
            roots.extend([q / a, b / q] if q != 0.0 else [0.0])
    out = []
    for u in roots:
        if u >= 1.0 - 1e-12:
            t = max(math.log(u) / omega, 0.0)
            ut = math.exp(omega * t)
            out.append((t, omega * (a * ut - b / ut)))
    return out


def time_to_position(x0: float, xd0: float, x1: float, pivot: float, omega: float) -> float:
    """First time ``t >= 0`` (s) at which the orbit from (x0, xd0) reaches ``x1`` (closed form).

    Writes ``x - pivot = A e^{wt} + B e^{-wt}`` and solves the quadratic in
    ``u = e^{wt}``. Returns ``math.inf`` if ``x1`` is never reached.
    """
    times = [t for t, _ in _passing_times(x0, xd0, x1, pivot, omega)]
    return min(times) if times else math.inf


def time_to_crossing(
    x0: float, xd0: float, x1: float, pivot: float, omega: float, direction: float
) -> float:
    """First time ``t >= 0`` (s) at which the orbit from (x0, xd0) passes ``x1`` moving in
    ``direction`` (+1: increasing x, -1: decreasing); ``math.inf`` if it never does.

    Unlike :func:`time_to_position` a passage in the other direction (before an orbit turns
    back) does not count; a state already at ``x1`` moving that way gives 0.
    """
    times = [t for t, v in _passing_times(x0, xd0, x1, pivot, omega) if direction * v > 0.0]
    return min(times) if times else math.inf
