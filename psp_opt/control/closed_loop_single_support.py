"""Single support in the closed loop (:mod:`.closed_loop`): one stance, exact per control period.

:func:`single_support_phase` runs step k's stance from the end of the previous dual support
(or the start of the walk) to the start of the next dual support, or to the final stop.

Integration is exact per control period
---------------------------------------
With constant controls (and a constant external force) each horizontal axis of the heading
frame obeys ``q'' = W^2 (q - s) + F_q / m``, solved in closed form as a pendulum about the
shifted pivot ``s - F_q / (m W^2)`` (:func:`~psp_opt.model.pendulum.propagate_1d`); ``s`` is
the DP's pivot ``q_f + k tau / (m g)`` (k = +1 sagittal, -1 lateral). Without an external
force ``W`` is the commanded omega; with one, ``W^2 = omega^2 kappa`` with
``kappa = 1 + (a F_x + b F_y - F_z) / (m g)`` (surface slopes a, b), which keeps the leg
force axial for the unforced pendulum (no flywheel moment from the push itself). Events
inside a period (DS start, push, pulse end, final stop) are found in closed form
(:func:`~psp_opt.model.pendulum.time_to_position`) and cut the period.

Height and omega
----------------
The CoM stays on the step's CoM surface: a commanded ``omega != sqrt(g/h)`` is realised at
the planned height by the leg force together with the flywheel, which supplies the extra
moment (written to the samples by :mod:`.closed_loop_result`).

The policy is looked up every control period and held constant over it; a sample is taken at
the period's midpoint and on both sides of every event (:data:`.closed_loop_types.EVENT_GAP_S`
apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.control.closed_loop_run import ClosedLoopRun
from psp_opt.control.closed_loop_types import EVENT_GAP_S
from psp_opt.control.live_walk import LiveStep
from psp_opt.control.robust_types import ControllerState
from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.pendulum import CoMSurface, propagate_1d, time_to_crossing, time_to_position

_MIN_LEG_FORCE_RATIO = 0.05
"""Smallest ``kappa`` (leg force over the unforced one) an external force may leave."""


@dataclass(frozen=True, eq=False)
class _PeriodMotion:
    """The closed-form motion over one control period: each horizontal axis of the stance's
    heading frame a pendulum about a shifted pivot, the height on the step's CoM surface.

    Attributes:
        step: the stance step (its heading frame ``e``, ``n``, world (2,)).
        surface: the CoM surface the stance keeps to.
        s_m, sd_mps, l_m, ld_mps: sagittal and lateral position and velocity at the start.
        omega_s, omega_l: frequencies of the sagittal and lateral pendulums (1/s).
        pivot_s_m, pivot_l_m: their pivots (m, heading frame).
        force_W: the external force acting over the period (3,) (N, world frame).
    """

    step: LiveStep
    surface: CoMSurface
    s_m: float
    sd_mps: float
    l_m: float
    ld_mps: float
    omega_s: float
    omega_l: float
    pivot_s_m: float
    pivot_l_m: float
    force_W: np.ndarray

    def state_at(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position, velocity and acceleration (3,) (m, m/s, m/s^2, world) ``tau`` s
        after the period's start."""
        st, a_z = self.step, self.surface
        xs = propagate_1d(self.s_m, self.sd_mps, self.pivot_s_m, self.omega_s, tau)
        xl = propagate_1d(self.l_m, self.ld_mps, self.pivot_l_m, self.omega_l, tau)
        pp = np.empty(3)
        vv = np.empty(3)
        aa = np.empty(3)
        pp[:2] = float(xs.position) * st.e + float(xl.position) * st.n
        vv[:2] = float(xs.velocity) * st.e + float(xl.velocity) * st.n
        acc_s = float(xs.acceleration)
        acc_l = float(xl.acceleration)
        aa[:2] = acc_s * st.e + acc_l * st.n
        pp[2] = a_z.a * pp[0] + a_z.b * pp[1] + a_z.c
        vv[2] = a_z.a * vv[0] + a_z.b * vv[1]
        aa[2] = a_z.a * aa[0] + a_z.b * aa[1]
        return pp, vv, aa


def _period_motion(
    run: ClosedLoopRun, k: int, st: LiveStep, surface: CoMSurface, t: float, p, v
) -> tuple[_PeriodMotion, float]:
    """The controls of the period starting at ``t`` s with the CoM at ``p``, ``v`` (3,)
    (m, m/s), and the motion they give; returns it and the swing foot's lift-off time (s)."""
    m = run.mass_kg
    mg = m * run.gravity_mps2
    s, sd, l, ld = run.controller.frame_state(st, p, v)
    w = st.omega
    lift = run.steps[k - 1].t_end if k > 0 else -math.inf
    cmd = run.controller.update(ControllerState(t, k, *run.world.sense(t, p, v), lift))
    ws, ts, tl = cmd.omega, cmd.tau_sagittal_nm, cmd.tau_lateral_nm
    run.controls.append((t, k, float(ws), float(ts), float(tl)))
    # external force over this period (pulse ends cut the period)
    fw = run.external_force_W(t)
    kappa = 1.0 + (surface.a * fw[0] + surface.b * fw[1] - fw[2]) / mg
    if kappa < _MIN_LEG_FORCE_RATIO:
        raise InfeasiblePlanError(
            f"the external force {fw.tolist()} N lifts the CoM off the leg",
            constraint="external_force",
            step=k,
        )
    sk = math.sqrt(kappa)
    Ws, Wl = ws * sk, w * sk
    piv_s = st.s_f + ts / mg - float(st.e @ fw[:2]) / (m * Ws * Ws)
    piv_l = st.l_f - tl / mg - float(st.n @ fw[:2]) / (m * Wl * Wl)
    return _PeriodMotion(st, surface, s, sd, l, ld, Ws, Wl, piv_s, piv_l, fw), lift


def _stance_end_event(
    run: ClosedLoopRun, st: LiveStep, motion: _PeriodMotion, lift: float, t: float
) -> tuple[float, str | None]:
    """Time (s, from ``t``) to the end of the stance within a control period and its event:
    ``"ds"`` (the next dual support starts), ``"end"`` (the final stop) or None (beyond)."""
    s, sd, piv_s, Ws = motion.s_m, motion.sd_mps, motion.pivot_s_m, motion.omega_s
    dt = run.options.control_period_s
    ev = None
    if st.s_trans is not None:
        if st.approach > 0.0:
            tt = 0.0 if s >= st.s_ds else time_to_position(s, sd, st.s_ds, piv_s, Ws)
        else:  # a step back: the CoM passes the DS start moving backwards
            tt = time_to_crossing(s, sd, st.s_ds, piv_s, Ws, -1.0)
        # the swing foot lands when the CoM is there, but not before its minimum swing
        tt = max(tt, lift + run.robot.min_swing_time_s - t)
        if tt <= dt:
            dt, ev = tt, "ds"
    else:
        target = st.s_f - run.options.stop_distance_m
        tt = time_to_position(s, sd, target, piv_s, Ws) if s < target else 0.0
        if tt <= dt:
            dt, ev = tt, "end"
        if sd <= 0.0:
            dt, ev = 0.0, "end"
    return dt, ev


def _next_event(
    run: ClosedLoopRun, k: int, st: LiveStep, motion: _PeriodMotion, lift: float, t: float
) -> tuple[float, str | tuple[str, int] | None]:
    """Length (s) of the period starting at ``t`` and the event that ends it: None (a full
    control period), ``"ds"``, ``"end"``, ``"pulse_end"`` or ``("push", i)``."""
    s, sd, piv_s, Ws = motion.s_m, motion.sd_mps, motion.pivot_s_m, motion.omega_s
    dt, ev = _stance_end_event(run, st, motion, lift, t)
    tp = run.next_pulse_end_s(t) - t
    if tp <= dt:
        dt, ev = tp, "pulse_end"
    for i, dd in enumerate(run.disturbances):
        if run.applied[i]:
            continue
        if dd.t_s is not None:
            tt = dd.t_s - t
        elif dd.step == k:
            s_push = run.push_positions_m[i]
            tt = time_to_position(s, sd, s_push, piv_s, Ws) if s < s_push else 0.0
        else:
            continue
        if tt <= dt:
            dt, ev = max(tt, 0.0), ("push", i)
    return dt, ev


def _check_final_stop(run: ClosedLoopRun, k: int, st: LiveStep, p, v) -> None:
    """:class:`InfeasiblePlanError` when the CoM (``p``, ``v`` (3,), m, m/s) reaches the
    final stop faster than the capture orbit of the last foot allows."""
    s_end, sd_end = run.controller.frame_state(st, p, v)[:2]
    excess = sd_end - st.omega * abs(s_end - st.s_f)
    if excess > run.options.stop_speed_tolerance_mps:
        raise InfeasiblePlanError(
            f"the final stop is not captured: the CoM reaches the last foot "
            f"{excess:.3f} m/s faster than its capture orbit",
            constraint="final_stop",
            step=k,
        )


def single_support_phase(run: ClosedLoopRun, k: int, t: float, p, v):
    """Run step k's stance from time ``t`` (s) and CoM state ``p``, ``v`` (3,) (m, m/s,
    world frame).

    Returns:
        ``(t, p, v, a)`` at the start of the dual support to step k + 1 (s; (3,) m, m/s,
        m/s^2), or None when the final stop is reached (the stance's ``t_end`` is set).

    Raises:
        InfeasiblePlanError: the leg length, an external force that lifts the CoM off the
            leg, a final stop not captured, or a run that does not finish.
    """
    st = run.steps[k]
    surface = st.surface
    t_limit = run.nominal.duration_s + 5.0
    pending = True  # the period starts after an event: record its right limit
    while True:
        motion, lift = _period_motion(run, k, st, surface, t, p, v)
        dt, ev = _next_event(run, k, st, motion, lift, t)
        if t + dt > t_limit:
            raise InfeasiblePlanError(
                f"the closed loop did not finish within {t_limit:.1f} s",
                constraint="duration",
                step=k,
            )
        fw = motion.force_W
        if pending:
            p0, v0, a0 = motion.state_at(0.0)
            run.record(t, p0, v0, a0, (k,), fw)
            pending = False
        if dt > 0.0:
            pm, vm, am = motion.state_at(0.5 * dt)
            run.record(t + 0.5 * dt, pm, vm, am, (k,), fw)
            run.check_leg(pm, run.world.foot(st.foot, st.block), k, t)
        p, v, a = motion.state_at(dt)
        t += dt
        if ev is None:
            continue
        run.record(t, p, v, a, (k,), fw)  # left limit of the event
        if ev == "end":
            st.t_end = t
            _check_final_stop(run, k, st, p, v)
            return None
        if ev == "ds":
            return t, p, v, a
        if isinstance(ev, tuple):
            v = run.trigger(ev[1], t, k, p, v)
        t += EVENT_GAP_S
        pending = True
