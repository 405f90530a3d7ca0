"""Dual support in the closed loop (:mod:`.closed_loop`), ported from the planner.

:func:`dual_support_phase` runs the phase from step k to step k + 1.

A dual-support phase starts when the sagittal coordinate reaches the step's DS-start
position. The switch itself is the guard crossing of the *virtual* continuation of the
stance (the unforced pendulum from the DS-start state, in closed form): its state is the
transition state used by Eq. (16), the lateral rule and ``sigma_at_transitions``. The next
step's virtual arc starts there (projected onto its planned CoM surface), and the CoM
follows a quintic (:func:`~psp_opt.planning.multicontact.quintic_coefficients`) from the
DS-start state (position, velocity and acceleration of the controlled stance) to that arc's
state ``half`` seconds after its start, matching position, velocity and acceleration; the
next stance then continues from there. Forces are split with
:func:`~psp_opt.planning.multicontact.split_contact_forces`; the flywheel takes the
residual moment (its largest value is reported; above the robot's limit it is a warning).
Timing: while no disturbance has acted and the next foot is where the plan put it, the
plan's own phase (start, ``half``, duration) is used, so an unpushed run reproduces the
plan; otherwise the phase lasts ``tau_guard + half + stretch`` with the stretch picked like
the planner's retiming (:func:`retimed_duration`: coarse-to-fine over ``[-0.5, 1.5] half``,
least flywheel moment). There is no separate height blend: the quintic joins the two CoM
surfaces. An impulse during the phase restarts the quintic from the new state; a force
pulse moves the CoM off it (the two contacts resist it). Samples are taken twice per
control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.control.closed_loop_run import ClosedLoopRun
from psp_opt.control.closed_loop_types import EVENT_GAP_S
from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.pendulum import CoMSurface, propagate_1d, time_to_crossing, time_to_position
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.multicontact import (
    cone_components,
    quintic_coefficients,
    quintic_eval,
    split_contact_forces,
)
from psp_opt.planning.schedule import DS_STRETCH_CANDIDATES

_MIN_DS_S = 0.04
"""Shortest retimed dual-support phase (s)."""
_IMPULSE_DS_REST_S = 0.1
"""After an impulse inside a dual-support phase the phase lasts at least this long (s)."""


def _cone_excess(forces: np.ndarray, normals, mu: float) -> float:
    """Largest ``|f_t| - mu f_n`` (N, >= 0) of the (N, 2, 3) forces on their feet's faces."""
    worst = 0.0
    for fn, ft in cone_components(forces, normals):
        worst = max(worst, float(np.max(ft - mu * fn)), float(np.max(-fn)))
    return worst


def retimed_duration(
    run: ClosedLoopRun, k: int, ends, d0: float, half: float, top: float | None = None
) -> float:
    """Duration (s) of dual-support phase k with the least flywheel moment.

    Args:
        ends: the quintic's end states ``(p0, v0, a0, p1, v1, a1)`` ((3,) m, m/s, m/s^2).
        d0: the unstretched duration (s); ``half``: the stretch unit (s).
        top: when given, the end at most ``top`` half durations after ``d0``, and ``d0``
            itself while its moment and forces are admissible.
    """
    cur, nxt = run.steps[k], run.steps[k + 1]
    nrm = (run.normal(k), run.normal(k + 1))

    def cost(dur, points=12):
        c = quintic_coefficients(*ends, dur)
        tau = np.linspace(0.0, dur, points)
        pp, _, aa = quintic_eval(c, tau)
        f2, tq, _ = split_contact_forces(
            pp, aa, cur.foot, nxt.foot, nrm[0], nrm[1], run.mass_kg, run.gravity_mps2, run.mu
        )
        # a duration whose forces leave a friction cone costs more than any moment
        return float(np.max(np.abs(tq))) + 1e4 * _cone_excess(f2, nrm, run.mu)

    def best(cands):
        cands = [c for c in cands if d0 + c * half >= _MIN_DS_S]
        if top is not None:
            cands = [c for c in cands if c <= top] or [min(top, 0.0)]
        vals = [cost(d0 + c * half) for c in cands]
        return cands[int(np.argmin(vals))]

    # the horizon's own timing, while its moment and forces are admissible at the density
    # the phase is sampled at (twice per control period): a coarser check lets a peak
    # between its points exceed the limit
    dense = int(math.ceil(d0 / (0.5 * run.options.control_period_s))) + 1
    if top is not None and cost(d0, max(dense, 12)) <= run.robot.flywheel_torque_max_nm:
        return d0
    c0 = best(DS_STRETCH_CANDIDATES)
    step = float(DS_STRETCH_CANDIDATES[1] - DS_STRETCH_CANDIDATES[0])
    c1 = best(c0 + np.linspace(-step, step, 11))
    return d0 + c1 * half


def _switch_at_guard(run: ClosedLoopRun, k: int, t_a: float, pa, va):
    """The transition k -> k + 1: the guard crossing of the unforced continuation of the
    stance from the DS-start state (``t_a`` s; ``pa``, ``va`` (3,) m, m/s), logged on step k
    (``t_guard``, ``trans_p``, ``trans_v``, its sigma) and told to the controller.

    Returns:
        ``(tau_guard_s, t_guard_s, P, V, moved)``: the time from the DS start to the guard,
        the guard's time (s), the CoM there (3,) (m, m/s) and whether the controller moved
        the next foot.
    """
    cur = run.steps[k]
    s, sd, l, ld = run.controller.frame_state(cur, pa, va)
    w = cur.omega
    # a landing held back by the swing time may come after the transition point
    if cur.approach > 0.0:
        tau_g = 0.0 if s >= cur.s_trans else time_to_position(s, sd, cur.s_trans, cur.s_f, w)
    else:
        back = time_to_crossing(s, sd, cur.s_trans, cur.s_f, w, -1.0)
        tau_g = 0.0 if s <= cur.s_trans else back
    if not math.isfinite(tau_g):
        raise InfeasiblePlanError(
            f"the CoM turns back before the transition of step {k}",
            constraint="orbit",
            step=k,
        )
    xs = propagate_1d(s, sd, cur.s_f, w, tau_g)
    xl = propagate_1d(l, ld, cur.l_f, w, tau_g)
    P = np.empty(3)
    V = np.empty(3)
    P[:2] = float(xs.position) * cur.e + float(xl.position) * cur.n
    V[:2] = float(xs.velocity) * cur.e + float(xl.velocity) * cur.n
    sa = cur.surface
    P[2] = sa.a * P[0] + sa.b * P[1] + sa.c
    V[2] = sa.a * V[0] + sa.b * V[1]
    t_g = t_a + tau_g
    cur.t_guard = t_g
    cur.trans_p, cur.trans_v = P.copy(), V.copy()
    ctl = run.controller
    run.sigma_at_transitions.append(ctl.sigma_sag(cur, float(xs.position), float(xs.velocity)))
    moved = ctl.switch(k, *run.world.sense(t_g, P, V, delayed=False), t_g)
    return tau_g, t_g, P, V, moved


def _phase_duration(
    run: ClosedLoopRun, k: int, ends, tau_g: float, moved: bool
) -> tuple[float, bool]:
    """Duration (s) of dual-support phase k and whether it is the plan's: the plan's while
    nothing has acted and the next foot is the planned one, else retimed (or stretched like
    the plan's). ``ends``: the quintic's end states, ``tau_g``: DS start to guard (s)."""
    half = run.half_ds_s[k]
    plan_d = run.ds_plan_s[k]
    nominal = plan_d is not None and not any(run.applied) and not moved
    if nominal:
        return plan_d, nominal
    if run.options.retime_dual_support:
        top = 0.5 if run.steps[k].recovery_timing else None
        return retimed_duration(run, k, ends, tau_g + half, half, top), nominal
    stretch = 0.0 if plan_d is None else plan_d - 2.0 * half
    return max(tau_g + half + stretch, _MIN_DS_S), nominal


def _on_surface(surface: CoMSurface, p, v) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (3,) (m, m/s) moved vertically onto ``surface``."""
    p1 = np.array([p[0], p[1], surface.a * p[0] + surface.b * p[1] + surface.c])
    v1 = np.array([v[0], v[1], surface.a * v[0] + surface.b * v[1]])
    return p1, v1


def _tangent(surface: CoMSurface, force_W: np.ndarray, m: float) -> np.ndarray:
    """Acceleration (3,) (m/s^2) of the horizontal part of ``force_W`` (N) on a mass ``m``
    (kg), tangent to ``surface``."""
    return np.array([force_W[0], force_W[1], surface.a * force_W[0] + surface.b * force_W[1]]) / m


@dataclass
class _Quintic:
    """The commanded CoM motion of a dual-support phase and a force pulse's deviation.

    Attributes:
        coeffs: the quintic's coefficients (time from ``t0_s``).
        t0_s, t_end_s: its start and the phase's end (s).
        end_p, end_v, end_a: the next stance's arc state at ``t_end_s`` (3,) (m, m/s, m/s^2).
        dp, dv: the deviation (3,) (m, m/s) from the quintic that force pulses have caused,
            at the start of the next segment (zero after a restart).
    """

    coeffs: np.ndarray
    t0_s: float
    t_end_s: float
    end_p: np.ndarray
    end_v: np.ndarray
    end_a: np.ndarray
    dp: np.ndarray
    dv: np.ndarray


def _restart_after_impulse(run: ClosedLoopRun, k: int, q: _Quintic, t: float, p, v) -> None:
    """After an impulse at ``t`` (s; CoM ``p``, new velocity ``v`` (3,) m, m/s) the next
    stance's arc restarts from the new state (on its surface) and the quintic from it."""
    nxt = run.steps[k + 1]
    sb = nxt.surface
    rem = max(q.t_end_s - t, _IMPULSE_DS_REST_S)
    p1, v1 = _on_surface(sb, p, v)
    arc = SingleSupportArc(0.0, p1, v1, nxt.foot.copy(), sb, nxt.omega)
    q.end_p, q.end_v, q.end_a = arc.state_at(rem)
    q.t_end_s = t + rem
    q.dp, q.dv = np.zeros(3), np.zeros(3)
    # the impulse jumps the acceleration too: start with the arc's own
    a_arc0 = arc.state_at(0.0)[2]
    q.coeffs = quintic_coefficients(p, v, a_arc0, q.end_p, q.end_v, q.end_a, rem)
    q.t0_s = t


def _next_event(run: ClosedLoopRun, q: _Quintic, t: float) -> tuple[float, object]:
    """Time (s) and kind of the next event of the phase after ``t``: ``"end"``,
    ``"pulse_end"`` or ``("push", i)`` (a timed disturbance)."""
    t_ev, ev = q.t_end_s, "end"
    tp = run.next_pulse_end_s(t)
    if tp < t_ev:
        t_ev, ev = tp, "pulse_end"
    for i, dd in enumerate(run.disturbances):
        if not run.applied[i] and dd.t_s is not None and dd.t_s < t_ev:
            t_ev, ev = max(dd.t_s, t), ("push", i)
    return t_ev, ev


def _sample_segment(run: ClosedLoopRun, k: int, q: _Quintic, t: float, t_ev: float, contacts):
    """Sample the phase from ``t`` to ``t_ev`` (s), twice per control period, with the
    contact forces and the residual flywheel moment; moves a force pulse's deviation on to
    ``t_ev``. ``contacts`` is ``(feet, normals)`` of the two feet.

    Returns the largest |flywheel moment| (N m) and the last sample's position and velocity.
    """
    feet, nrm = contacts
    sb = run.steps[k + 1].surface
    m = run.mass_kg
    h_samp = 0.5 * run.options.control_period_s
    m_int = max(1, int(math.ceil((t_ev - t) / h_samp - 1e-9)))
    times = np.linspace(t, t_ev, m_int + 1)
    times[0] = t + EVENT_GAP_S if t_ev - t > 2 * EVENT_GAP_S else t
    fw = run.external_force_W(times[0])
    # the push moves the CoM off the commanded quintic (tangent to the next surface)
    ad = _tangent(sb, fw, m)
    dp, dv = q.dp, q.dv
    tau = (times - t)[:, None]
    qp, qv, qa = quintic_eval(q.coeffs, times - q.t0_s)
    pp = qp + dp + dv * tau + 0.5 * ad * tau * tau
    vv = qv + dv + ad * tau
    acc = qa + ad
    f2, tq, lam = split_contact_forces(
        pp, acc - fw / m, feet[0], feet[1], nrm[0], nrm[1], m, run.gravity_mps2, run.mu
    )
    for j in range(times.size):
        run.record(times[j], pp[j], vv[j], acc[j], (k, k + 1), fw, f2[j], tq[j], lam[j])
    te = t_ev - t
    q.dp, q.dv = dp + dv * te + 0.5 * ad * te * te, dv + ad * te
    return float(np.max(np.abs(tq))), pp[-1], vv[-1]


def _log_phase(run: ClosedLoopRun, k: int, times, nominal: bool, impulses: int, max_fly):
    """Log dual-support phase k (``times``: its start, guard and end, s; ``max_fly``: its
    largest residual flywheel moment, N m); a moment over the robot's limit is a warning."""
    t_a, t_g, t_b = times
    run.dual_support_log.append(
        {
            "steps": [k, k + 1],
            "t_start": float(t_a),
            "t_guard": float(t_g),
            "t_end": float(t_b),
            "plan_timing": bool(nominal),
            "impulses": impulses,
            "max_flywheel_torque": max_fly,
        }
    )
    limit = run.robot.flywheel_torque_max_nm
    if max_fly > limit:
        run.warnings.append(
            f"dual support {k}-{k + 1}: the residual flywheel moment reaches "
            f"{max_fly:.1f} N m > {limit} N m"
        )


def dual_support_phase(run: ClosedLoopRun, k: int, t_a: float, pa, va, aa):
    """Run dual-support phase k -> k + 1 from the DS-start state.

    Args:
        t_a: start of the phase (s); ``pa``, ``va``, ``aa``: the CoM state (3,) there (m,
            m/s, m/s^2, world frame), as the stance of step k left it.

    Returns:
        ``(t, p, v)`` after the phase (s; (3,) m, m/s), where step k + 1's stance starts.

    Raises:
        InfeasiblePlanError: the CoM turns back before the transition (``orbit``), or the
            controller's switch finds no recovery.
    """
    cur, nxt = run.steps[k], run.steps[k + 1]
    tau_g, t_g, P, V, moved = _switch_at_guard(run, k, t_a, pa, va)
    sb = nxt.surface
    p1, v1 = _on_surface(sb, P, V)
    arc = SingleSupportArc(0.0, p1, v1, nxt.foot.copy(), sb, nxt.omega)
    pb, vb, ab = arc.state_at(run.half_ds_s[k])
    # the quintic is the commanded motion: the acceleration an active pulse adds is not
    aa = aa - _tangent(sb, run.external_force_W(t_a + EVENT_GAP_S), run.mass_kg)
    dur, nominal = _phase_duration(run, k, (pa, va, aa, pb, vb, ab), tau_g, moved)
    coeffs = quintic_coefficients(pa, va, aa, pb, vb, ab, dur)
    q = _Quintic(coeffs, t_a, t_a + dur, pb, vb, ab, np.zeros(3), np.zeros(3))
    feet = (run.world.foot(cur.foot, cur.block), run.world.foot(nxt.foot, nxt.block))
    contacts = (feet, (run.normal(k), run.normal(k + 1)))
    t = t_a
    max_fly = 0.0
    impulses = 0
    while True:
        t_ev, ev = _next_event(run, q, t)
        fly, p_ev, v_ev = _sample_segment(run, k, q, t, t_ev, contacts)
        max_fly = max(max_fly, fly)
        if ev == "end":
            break
        t = t_ev
        if isinstance(ev, tuple):
            v_new = run.trigger(ev[1], t, k, p_ev, v_ev)
            if not run.disturbances[ev[1]].is_force_pulse:
                impulses += 1
                _restart_after_impulse(run, k, q, t, p_ev, v_new)
    cur.t_end = q.t_end_s
    nxt.t_start = t_a
    nxt.start_s = float(nxt.e @ q.end_p[:2])
    _log_phase(run, k, (t_a, t_g, q.t_end_s), nominal, impulses, max_fly)
    # a dual support that ends past the next one's start position leaves the next stance
    # the swing foot's minimum time all the same: single_support_phase holds its landing back
    return q.t_end_s + EVENT_GAP_S, q.end_p + q.dp, q.end_v + q.dv
