"""The keyframe NLP's robustness term: the push the next foothold's re-placement can absorb.

A smooth surrogate of the margin to the viability limit (:mod:`psp_opt.control.viability`)
for a push at mid-stance of step ``k`` (``1 <= k <= N-2``), in each of the four directions
of :data:`.room.PUSH_DIRECTIONS` (in the frame of the next foot ``j = k + 1``: forward ``e_j``,
backward ``-e_j``, inward ``side_j n_j`` towards the swing foot's side, outward the other
way).

Model (capture point ``xi = c + c'/w`` per axis, linear inverted pendulum). A velocity
impulse ``dv`` moves the capture point by ``dv / w``, and that offset grows as
``e^{w t}`` until the pendulum switches onto the re-placed foot; the flywheel's pivot shift
``r`` (at most :data:`FLYWHEEL_SHARE` of ``tau_max / (m g)``, the share the closed loop's
recovery horizons use) takes ``r (e^{w tau} - 1)`` off it. The re-placed foot can follow the
capture point as far as it has *room* ``rho`` (m) in the push direction. So the largest push
caught by the first re-placed step is::

    dv = w (rho e^{-w tau} + r (1 - e^{-w tau}))          (m/s)

Timing, in step k's orbit time from its apex: the transitions at ``-t_in`` and ``t_out``
(closed forms :func:`orbit_time`), the single support from ``-(t_in - H)`` to
``t_out - H``, the push at its middle ``t_p``, the swing foot's earliest touchdown ``t_e =
-(t_in - H) + t_swing_min`` (it lifted off as step k's single support began); the foot lands
at ``max(t_p, t_e)`` (smooth: a softplus of :data:`SOFTPLUS_S`) and the switch follows
``H`` later (the dual-support half duration), so ``tau = max(0, t_e - t_p) + H``. Swing time
slack therefore buys robustness: the foot can land right after the push.

Room ``rho`` in direction ``u`` (each a row; the term takes the smallest): distance of foot
``j`` from each edge of its block facing ``u`` (beyond the planner's foot margin), divided by
the cosine between ``u`` and the edge's outward normal (edges within 75 deg of parallel to
``u`` never limit); the step length ``(l_max - |dF|) |dF| / (dF . u)`` for forward and
inward (``dF = F_j - F_k``, smoothed); the step width to ``w_max`` (inward) and to ``w_min``
(outward). Leg lengths, friction cones and the second and third recovery steps are left out.

The objective rewards ``0.5 rmin + 0.5 mean``: ``rmin`` (epigraph variable) below every row
of every step and direction, and the mean over steps and directions of each direction's
soft minimum (log-sum-exp with :data:`SOFTMIN_MPS`), over :data:`PUSH_SCALE_MPS`.
"""

from __future__ import annotations

import casadi as ca

from psp_opt.optim.keyframe.closed_forms import orbit_time
from psp_opt.optim.keyframe.variables import Symbols
from psp_opt.robot import RobotDescription

FLYWHEEL_SHARE = 0.6
"""Share of ``tau_max / (m g)`` the pivot shift uses (the closed loop's
``recovery_torque_share``)."""
SOFTPLUS_S = 0.02
"""Smoothing of ``max(t_p, t_e)`` (s)."""
SOFTMIN_MPS = 0.02
"""Smoothing of each direction's minimum over its rows (m/s)."""
PUSH_SCALE_MPS = 0.25
"""Normalisation of the term (m/s): a typical margin of the default robot (room 0.1 m,
``tau`` 0.25 s)."""


def _softplus(x, scale: float):
    """Smooth ``max(x, 0)``: ``scale log(1 + e^{x / scale})`` (overflow-safe)."""
    y = x / scale
    return scale * (ca.fmax(y, 0) + ca.log1p(ca.exp(-ca.fabs(y))))


def switch_delay(v, w, sm_in, sp_out, half_s: float, swing_min_s: float):
    """``tau`` (s): from a push at mid-stance to the switch onto the re-placed foot."""
    t_in = orbit_time(v, w, sm_in, 0.0)
    t_out = orbit_time(v, w, 0.0, sp_out)
    t_p = 0.5 * (t_out - t_in)
    t_e = -(t_in - half_s) + swing_min_s
    return _softplus(t_e - t_p, SOFTPLUS_S) + half_s


def step_rooms(S: Symbols, k: int, r: RobotDescription, foot_margin_m: float) -> list:
    """The rooms (m) of foot ``k + 1`` for a push at step ``k``: four lists (per direction)."""
    j, P = k + 1, S.P
    F, Fk = S.F[j], S.F[k]
    dF = [F[0] - Fk[0], F[1] - Fk[1]]
    e, left = S.e[j], P["left"][j]
    n = S.n[j]
    u_in = [left * n[0], left * n[1]]
    length = ca.sqrt(dF[0] ** 2 + dF[1] ** 2 + 1e-9)
    slack = r.step_length_max_m - length
    rooms = [[], [], [], []]
    for d in range(4):
        for i in range(4):
            col = 4 * d + i
            dist = P["edge_n"][j, 2 * i] * F[0] + P["edge_n"][j, 2 * i + 1] * F[1]
            off = P["edge_o"][j, i] + foot_margin_m
            rooms[d].append(P["room_a"][j, col] * (dist - off) + P["room_far"][j, col])
    for d, u in ((0, e), (2, u_in)):
        along = dF[0] * u[0] + dF[1] * u[1]
        rooms[d].append(slack * length / ca.sqrt(along**2 + 0.05**2))
    width = u_in[0] * dF[0] + u_in[1] * dF[1]
    rooms[2].append(r.step_width_max_m - width)
    rooms[3].append(width - r.step_width_min_m)
    return rooms


def absorbed_push(w, rho, tau, r: RobotDescription):
    """``dv = w (rho e^{-w tau} + r (1 - e^{-w tau}))`` (m/s) for room ``rho`` (m)."""
    r_eff = FLYWHEEL_SHARE * r.flywheel_torque_max_nm / r.weight_n
    decay = ca.exp(-w * tau)
    return w * (rho * decay + r_eff * (1.0 - decay))


def softmin(values: list, scale: float):
    """Smooth minimum ``-scale log(sum e^{-x / scale})`` of scalars (<= their minimum)."""
    x = ca.vertcat(*values)
    m = ca.mmin(x)  # exact shift: the log-sum-exp of x - m is smooth wherever x's min is
    return m - scale * ca.log(ca.sum1(ca.exp(-(x - m) / scale)))


def replacement_margins(S: Symbols, r: RobotDescription, half_s: float, foot_margin_m: float):
    """``(rows, per_direction)``: every row's absorbed push (m/s) as one MX column, and the
    (N-2, 4) soft minima per step k = 1..N-2 and direction (MX); ``(None, None)`` for N < 3."""
    rows, per = [], []
    for k in range(1, S.n_steps - 1):
        tau = switch_delay(S.v[k], S.w[k], S.sm[k - 1], S.sp[k], half_s, r.min_swing_time_s)
        dvs = [
            [absorbed_push(S.w[k], rho, tau, r) for rho in rs]
            for rs in step_rooms(S, k, r, foot_margin_m)
        ]
        rows += [x for d in dvs for x in d]
        per.append(ca.horzcat(*[softmin(d, SOFTMIN_MPS) for d in dvs]))
    if not per:
        return None, None
    return ca.vertcat(*rows), ca.vertcat(*per)
