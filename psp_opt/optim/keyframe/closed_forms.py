"""Closed forms of the keyframe NLP, shared with its tests (floats and CasADi symbols alike).

The orbit of a regular step in its heading frame (:func:`apex_orbit_state`), the time along
it (:func:`orbit_time`), and the Theorem's recoverability margin as a manifold value
(:func:`recoverability_sigma`) and as an apex-speed push (:func:`recoverable_push`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from psp_opt.robot import RobotDescription


def apex_orbit_state(foot_xy, e, n, v, w, lateral_offset, s):
    """Horizontal CoM state of a regular step at sagittal offset ``s`` from its foot.

    Args:
        foot_xy: (2,) foot (m); e, n: (2,) sagittal / lateral unit vectors of the heading.
        v: apex velocity (> 0, m/s); w: omega (1/s); lateral_offset: ``D`` (m).
        s: sagittal offset from the foot (m).

    Returns:
        ``(P, V)``: lists of two coordinates each, position (m) and velocity (m/s).
    """
    q = w * s / v
    c = ca.sqrt(1.0 + q * q)
    lat = lateral_offset * c
    ld = lateral_offset * w * q
    sd = v * c
    P = [foot_xy[i] + s * e[i] + lat * n[i] for i in range(2)]
    V = [sd * e[i] + ld * n[i] for i in range(2)]
    return P, V


def orbit_time(v, w, s0, s1):
    """Time (s) from sagittal offset ``s0`` to ``s1`` on the orbit of apex velocity ``v > 0``.

    ``s = (v / w) sinh(w tau)`` gives ``tau = asinh(w s / v) / w`` (smooth; equal to
    ``ln(q + sqrt(1 + q^2)) / w``).
    """
    return (ca.asinh(w * s1 / v) - ca.asinh(w * s0 / v)) / w


def recoverability_sigma(v, s_after, robot: RobotDescription, epsilon: float):
    """The Theorem's sigma_0^max = eps + 2 v^2 (x_trans - x0) tau_max / (m g), x0 at apex."""
    return epsilon + 2.0 * v * v * s_after * robot.flywheel_torque_max_nm / robot.weight_n


def recoverable_push(v, h, s_after, robot: RobotDescription):
    """Largest apex-speed push (m/s) the flywheel alone absorbs before the transition.

    The flywheel at ``tau_max`` changes the orbital energy between apex and transition by at
    most ``2 w^2 s+ tau_max / (m g) = 2 s+ tau_max / (m h)``; a push from ``v`` to ``v + dv``
    at apex adds ``(v + dv)^2 - v^2`` to it, so ``dv = sqrt(v^2 + 2 s+ tau_max/(m h)) - v``.
    This is the Theorem's bundle radius expressed as a velocity: unlike ``sigma_0^max``, whose
    scale grows with ``v^2``, it does not reward walking faster (it shrinks with ``v``).
    Works on floats, numpy arrays and CasADi expressions.
    """
    gain = 2.0 * s_after * robot.flywheel_torque_max_nm / (robot.mass_kg * h)
    sqrt = ca.sqrt if isinstance(v, ca.MX | ca.SX | ca.DM) else np.sqrt
    return sqrt(v * v + gain) - v
