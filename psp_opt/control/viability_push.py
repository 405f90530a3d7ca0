"""The push of the viability search (:mod:`psp_opt.control.viability`): its direction and
phase, the pushed state, and the closed-form pendulum that carries it."""

from __future__ import annotations

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.plan import Plan
from psp_opt.validation import finite

DIRECTIONS = ("forward", "backward", "outward", "inward")
"""Push directions in the push step's heading frame: along it (forward), against it
(backward), towards the stance foot's side (outward) and towards the swing foot's (inward)."""


def lip_propagate(c0, v0, pivot, omega: float, t):
    """Closed-form LIP ``c'' = w^2 (c - pivot)``: ``(c, c')`` (m, m/s) ``t`` (s) later."""
    lib = np if isinstance(t, float | int | np.ndarray | np.floating) else __import__("casadi")
    ch, sh = lib.cosh(omega * t), lib.sinh(omega * t)
    return pivot + (c0 - pivot) * ch + v0 / omega * sh, (c0 - pivot) * omega * sh + v0 * ch


def check_push(direction: str, phase: float) -> float:
    """``phase`` as a float after checking it (in [0, 1]) and ``direction`` (in
    :data:`DIRECTIONS`); :class:`InvalidParameterError` naming the bad value otherwise."""
    if direction not in DIRECTIONS:
        raise InvalidParameterError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not 0.0 <= finite("phase", phase) <= 1.0:
        raise InvalidParameterError(f"phase must be in [0, 1], got {phase!r}")
    return float(phase)


def push_state(plan: Plan, st, direction: str, phase: float) -> tuple[np.ndarray, str]:
    """The push's parameter vector without the blocks, and what bounds ``T_1``.

    ``st`` is the viability set-up of ``plan`` (its push step ``st.k``, single support
    ``st.t_ss``, frames, omegas). The vector: the CoM (2,) and velocity (2,) at the push time
    (m, m/s, before the push), the push's unit direction (2,), the push time and the earliest
    first touchdown (s).
    """
    s, t_p = plan.samples, st.t_ss[0] + phase * (st.t_ss[1] - st.t_ss[0])
    single = np.flatnonzero([tuple(c) == (st.k,) for c in s.contacts])
    i = int(single[np.argmin(np.abs(s.t_s[single] - t_p))])  # nearest single-support sample
    c, v, dt = s.com_W[i, :2], s.com_velocity_W[i, :2], float(t_p - s.t_s[i])
    c0, v0 = lip_propagate(c, v, st.foot0[:2], st.w[0], dt)
    out = st.side[0] * st.nl[0]  # towards the stance foot's side
    d = {"forward": st.e[0], "backward": -st.e[0], "outward": out, "inward": -out}[direction]
    react, swing = t_p + st.opt.reaction_time_s, st.liftoff_s + plan.robot.min_swing_time_s
    p = np.concatenate([c0, v0, d, [t_p, max(react, swing)]])
    return p, "reaction_time" if react >= swing else "swing_time[1]"
