"""Closed-loop reduced-order run of the robust hybrid automaton along a :class:`Plan` (Sec. IV).

What is simulated
-----------------
The 3D prismatic pendulum with a flywheel, one stance foot at a time, joined by dual-support
phases around every switch, driven by the two-stage robust controller of the paper:

* **First stage (DP + boundary layer).** Every step except the final stop gets a sagittal
  DP policy in its heading frame (``q = e_k . p``, controls ``(omega, tau_y')``) and, for
  the half step after the lateral turnaround, a lateral one (``q = n_k . p``, control
  ``tau_x'``, omega fixed at the step's ``sqrt(g/h)``). The policies are built once for
  the plan (and rebuilt only for a step whose foot, slope or stage range the second
  stage changed) from :func:`~psp_opt.control.dp.table_one_parameters` moved to the step
  and passed through :func:`~psp_opt.control.dp.scaled_to_robot` with a robot whose
  flywheel limit is ``torque_share`` of the real one (the rest is left for the moment
  that omega modulation costs, below); the omega range is ``omega_ref +- omega_span``.
  The sagittal stages run from the end of the previous dual-support phase to the start of
  the next one (the position ``half`` seconds before the guard on the step's nominal
  orbit): from there the motion to the guard is the unforced pendulum, which conserves
  sigma. The policy (with Eq. 14 inside ``|sigma| <= epsilon``) is looked up every control
  period (default 2 ms) and held constant over it.
* **Second stage (foot re-placement).** At a control update with ``|sigma| > epsilon``
  the closed loop predicts, with the exact stage model of the DP, where the policy takes
  the state. If it does not end inside B(eps) (the state is outside the recoverability
  bundle R) the next foot is re-placed by Eq. (16) from the transition state (re-evaluated
  at the actual transition), kept within the step-length limit and on the top face of its
  block (clipped, the limit reported in ``binding``). If one step cannot absorb the push
  the following steps are re-placed in turn (N-step recovery, checked up front with
  :func:`~psp_opt.control.replacement.n_step_replacement`); when no recovery within the
  limits exists :class:`~psp_opt.errors.InfeasiblePlanError` names the limit.
* **Lateral placement (lateral apex targeting).** At every transition the next lateral
  foot ``u1`` is chosen, together with a provisional following one ``u2``, so that two
  steps later, at the sagittal apex of step k+2, the lateral CoM offset from its foot and
  the lateral velocity are those the same two-step pendulum model gives for the plan's
  own transition state and feet (its lateral quasi-limit cycle: the planned apex offset,
  zero lateral velocity). Only ``u1`` is used; the next transition solves again (receding
  horizon, two-step deadbeat on the lateral orbital energy *and* phase). The one-step rule
  of the planner (zero lateral velocity at the next apex) only preserves a perturbed
  cycle: after a lateral push it keeps its larger amplitude and offset. Feet are clamped
  to the step-width limits (reported); the final stop uses the lateral capture point.
  The dead band ``lateral_tolerance_m`` keeps a planned foot unless the rule moves it by
  more, the step is re-placed, or the previous foot was moved (a recovery in progress).

Dual support (ported from the planner)
--------------------------------------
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
the planner's retiming (coarse-to-fine over ``[-0.5, 1.5] half``, least flywheel moment).
There is no separate height blend: the quintic joins the two CoM surfaces.

Model choices (documented)
--------------------------
* **Integration is exact per control period.** With constant controls (and a constant
  external force) each horizontal axis of the heading frame obeys
  ``q'' = W^2 (q - s) + F_q / m``, solved in closed form as a pendulum about the shifted
  pivot ``s - F_q / (m W^2)`` (:func:`~psp_opt.model.pendulum.propagate_1d`); ``s`` is the
  DP's pivot ``q_f + k tau / (m g)`` (k = +1 sagittal, -1 lateral). Without an external
  force ``W`` is the commanded omega; with one, ``W^2 = omega^2 kappa`` with
  ``kappa = 1 + (a F_x + b F_y - F_z) / (m g)`` (surface slopes a, b), which keeps the leg
  force axial for the unforced pendulum (no flywheel moment from the push itself). Events
  inside a period (DS start, push, pulse end, mid-stance) are found in closed form
  (:func:`~psp_opt.model.pendulum.time_to_position`) and cut the period.
* **Height and omega.** In single support the CoM stays on the step's CoM surface: a
  commanded ``omega != sqrt(g/h)`` is realised at the planned height by the leg force
  together with the flywheel, which supplies the extra moment. The flywheel moment written
  to the samples is the exact Newton-Euler one, ``flywheel_torque = (p - p_f) x f`` with the
  contact force ``f = m (p'' + g e_z) - F_ext``; the commanded controls are logged separately
  (``controls``).
* **Disturbances** are velocity impulses or force pulses (a constant horizontal force on
  the CoM for a duration), in the stance step's heading frame (sagittal ``e_k`` or lateral
  ``n_k``; a pulse keeps its world direction), at a given time or at mid-stance of a given
  step (the CoM passing over the foot). An impulse keeps the CoM velocity tangent to the
  surface; during a dual-support phase it restarts the quintic from the new state. A pulse
  during dual support is resisted by the two contacts (the CoM keeps its quintic). The
  samples hold the left and right limits of every jump (1e-9 s apart).
  :func:`split_at_disturbances` cuts a document at its impulses. Force pulses are listed in
  ``disturbances`` as ``{"t", "force", "duration", ...}`` and the samples then carry
  ``external_force`` (N, per sample): ``sum(forces) + external_force = m (p'' + g e_z)``.

* **World errors** (``world=``, :class:`~psp_opt.control.world.WorldErrors`): the
  integrator simulates the true mass, ground friction and terrain, and tells the controller
  a noisy, delayed state; the controller, its policies and the plan keep the plan's model.

Samples are taken at the midpoint of every control period (twice per period in dual
support) and on both sides of every event, so the trapezoid checks of
``tests/plan_checks.py`` see smooth motion.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import numpy as np

from psp_opt.control.robust_controller import (
    DEFAULT_OPTIONS,
    ControllerOptions,
    ControllerState,
    RobustController,
    _Step,
)
from psp_opt.control.world import WorldErrors, WorldState
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.limits import step_normal
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import propagate_1d, time_to_crossing, time_to_position
from psp_opt.plan import Plan, PlanSamples
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.multicontact import (
    quintic_coefficients,
    quintic_eval,
    split_contact_forces,
)
from psp_opt.validation import finite, positive

ClosedLoopOptions = ControllerOptions
"""The options of :func:`simulate_plan_closed_loop` are the controller's."""
DIRECTIONS = ("sagittal", "lateral")
_EVENT_GAP_S = 1e-9
"""Time between the left- and right-limit samples of an event (s)."""
DS_STRETCH_CANDIDATES = np.linspace(-0.5, 1.5, 11)
"""Coarse stretches of a retimed dual-support phase, in units of its half duration."""
_MIN_DS_S = 0.04
"""Shortest retimed dual-support phase (s)."""
_IMPULSE_DS_REST_S = 0.1
"""After an impulse inside a dual-support phase the phase lasts at least this long (s)."""


@dataclass(frozen=True)
class Disturbance:
    """A velocity impulse or a force pulse on the CoM.

    Attributes:
        delta_v_mps: size of the velocity change (m/s) of an impulse, signed (forward / left
            positive); 0 for a force pulse.
        direction: ``"sagittal"`` (along the stance step's heading) or ``"lateral"`` (its
            left normal).
        step: apply during the single support of this step, at ``phase``, or
        t_s: apply (start the pulse) at this time (s). Exactly one of ``step`` and ``t_s``.
        force_n: force of a pulse (N), signed like ``delta_v_mps``; None for an impulse.
        duration_s: duration of the pulse (s), > 0; only with ``force_n``.
        phase: with ``step``, the fraction (0..1) of the step's planned single support at
            which the push starts: the run applies it when the CoM reaches the sagittal
            position the plan has at that time (0.5, the default, is mid-stance).
    """

    delta_v_mps: float = 0.0
    direction: str = "sagittal"
    step: int | None = None
    t_s: float | None = None
    force_n: float | None = None
    duration_s: float | None = None
    phase: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta_v_mps", finite("delta_v_mps", self.delta_v_mps))
        if not 0.0 <= finite("phase", self.phase) <= 1.0:
            raise InvalidParameterError(f"phase must be in [0, 1], got {self.phase}")
        if self.direction not in DIRECTIONS:
            raise InvalidParameterError(
                f"direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        if (self.step is None) == (self.t_s is None):
            raise InvalidParameterError("give exactly one of step and t_s for a disturbance")
        if self.step is not None and (
            isinstance(self.step, bool) or int(self.step) != self.step or self.step < 0
        ):
            raise InvalidParameterError(
                f"disturbance step must be an integer >= 0, got {self.step}"
            )
        if self.t_s is not None and finite("t_s", self.t_s) < 0.0:
            raise InvalidParameterError(f"disturbance time must be >= 0, got {self.t_s}")
        if self.force_n is not None:
            object.__setattr__(self, "force_n", finite("force_n", self.force_n))
            if self.duration_s is None:
                raise InvalidParameterError("a force pulse needs duration_s")
            object.__setattr__(self, "duration_s", positive("duration_s", self.duration_s))
            if self.delta_v_mps != 0.0:
                raise InvalidParameterError(
                    "give either delta_v_mps (impulse) or force_n (pulse), not both"
                )
        elif self.duration_s is not None:
            raise InvalidParameterError("duration_s is only for force pulses (give force_n)")

    @property
    def is_force_pulse(self) -> bool:
        """True for a force pulse, False for a velocity impulse."""
        return self.force_n is not None

    @classmethod
    def force_pulse(
        cls,
        force_n: float,
        duration_s: float,
        direction: str = "sagittal",
        *,
        step: int | None = None,
        t_s: float | None = None,
        phase: float = 0.5,
    ) -> Disturbance:
        """A force pulse of ``force_n`` N for ``duration_s`` s (see the class docstring)."""
        return cls(0.0, direction, step, t_s, force_n, duration_s, phase)


@dataclass(frozen=True, eq=False)
class PlanClosedLoopResult:
    """A closed-loop run along a plan.

    Attributes:
        plan: the run as a :class:`Plan` (re-placed footholds, closed-loop samples, dual
            and single support modes); its ``extra`` holds ``disturbances``, ``controls``,
            ``recovery``, ``nominal_footholds`` and ``closed_loop`` (options and summary,
            with the ``dual_support`` phases).
        nominal: the plan that was executed.
        events: recovery events (dicts: ``t``, ``step``, ``kind``, ...).
        sigma_at_transitions: (n-1,) sagittal sigma of each step at its transition (the
            guard crossing of the virtual unforced continuation), w.r.t. the orbit the
            step was executing (m^4/s^2).
        epsilon: sagittal bundle half-width (m^4/s^2).
        replaced_steps: indices of steps whose foot the second stage moved.
        max_flywheel_torque_nm: largest |component| of the realised flywheel moment.
    """

    plan: Plan
    nominal: Plan
    events: tuple[dict, ...]
    sigma_at_transitions: np.ndarray
    epsilon: float
    replaced_steps: tuple[int, ...]
    max_flywheel_torque_nm: float

    def to_dict(self) -> dict:
        """The psp-plan/1 document with the extra fields."""
        return self.plan.to_dict()


def _cone_excess(forces: np.ndarray, normals, mu: float) -> float:
    """Largest ``|f_t| - mu f_n`` (N, >= 0) of the (N, 2, 3) forces on their feet's faces."""
    worst = 0.0
    for j, n in enumerate(normals):
        fn = forces[:, j] @ n
        ft = np.linalg.norm(forces[:, j] - fn[:, None] * n, axis=1)
        worst = max(worst, float(np.max(ft - mu * fn)), float(np.max(-fn)))
    return worst


class _Runner:
    def __init__(self, plan: Plan, disturbances, options: ClosedLoopOptions, world=None):
        self.nom, self.opt = plan, options
        self.robot, self.terrain = plan.robot, plan.terrain
        self.world = WorldState(world, plan)  # the simulated world (mass, mu, terrain, sensor)
        self.m, self.g = self.world.mass_kg, plan.robot.gravity_mps2
        self.mu = self.world.friction_coefficient
        n = len(plan.steps)
        if n < 2:
            raise InvalidParameterError("the closed loop needs a plan of at least 2 steps")
        for st in plan.steps:
            if st.turnaround:
                raise InvalidParameterError(
                    f"step {st.index} is a turnaround: the closed loop handles forward walks only"
                )
            if st.index < n - 1 and st.apex_velocity_mps <= 0.0:
                raise InvalidParameterError(
                    f"step {st.index} has apex velocity {st.apex_velocity_mps}: the closed "
                    f"loop handles forward walks only"
                )
        self.dist = sorted(disturbances, key=lambda d: d.t_s if d.t_s is not None else -1.0)
        for d in self.dist:
            if d.step is not None and d.step > n - 2:
                raise InvalidParameterError(
                    f"push step {d.step} out of range: this plan has steps 0..{n - 2} "
                    f"before its final stop"
                )
        self.applied = [False] * len(self.dist)
        self.push_s = [self._phase_position(d) for d in self.dist]
        self.pulses: list[tuple[float, float, np.ndarray]] = []  # (t0, t1, F_W)
        self.ctl = RobustController(plan, options)
        ctl = self.ctl
        self.base, self.eps, self.half, self.ds_plan = ctl.base, ctl.eps, ctl.half, ctl.ds_plan
        self.steps, self.events = ctl.steps, ctl.events
        # samples: (t, p, v, a, contacts, external force, forces or None, flywheel or None, lam)
        self.rows: list[tuple] = []
        self.ctrl_log: list[tuple[float, int, float, float, float]] = []
        self.dist_log: list[dict] = []
        self.ds_log: list[dict] = []
        self.warnings: list[str] = []
        self.sigma_tr: list[float] = []

    def normal(self, k: int) -> np.ndarray:
        """Contact normal (3,) of step k's foot on its block (the one limit computation's rule
        for a block index of -1: the block under the foot)."""
        st = self.steps[k]
        terrain = self.world.terrain if self.world.terrain is not None else self.nom.terrain
        return step_normal(terrain, st.block, st.foot)

    def _phase_position(self, d: Disturbance) -> float:
        """Sagittal position (frame of ``d.step``) of the plan at the push's phase (m)."""
        if d.step is None:
            return math.nan
        ss = [(a, b) for m, a, b, ks in self.nom.modes if m != "dual" and tuple(ks) == (d.step,)]
        st = self.nom.steps[d.step]
        e = heading_frame(st.heading_rad)[0]
        if not ss:
            return float(e @ st.foot_W[:2])
        ta, tb = ss[0]
        tp = ta + d.phase * (tb - ta)
        S = self.nom.samples
        xy = [np.interp(tp, S.t_s, S.com_W[:, i]) for i in (0, 1)]
        return float(e @ np.array(xy))

    def ext_force(self, t: float) -> np.ndarray:
        """Sum of the force pulses active at time t (N)."""
        f = np.zeros(3)
        for t0, t1, fw in self.pulses:
            if t0 <= t < t1:
                f += fw
        return f

    def pulse_active(self, t: float) -> bool:
        return any(t0 <= t < t1 for t0, t1, _ in self.pulses)

    def next_pulse_end(self, t: float) -> float:
        ends = [t1 for _, t1, _ in self.pulses if t1 > t]
        return min(ends) if ends else math.inf

    # ---- samples --------------------------------------------------------------------
    def record(self, t, p, v, a, contacts, f_ext, forces=None, fly=None, lam=1.0):
        self.rows.append(
            (float(t), p.copy(), v.copy(), a.copy(), contacts, f_ext.copy(), forces, fly, lam)
        )
        self.world.log(t, p, v)

    def check_leg(self, st: _Step, p, k, t):
        leg = float(np.linalg.norm(p - self.world.foot(st.foot, st.block)))
        r = self.robot
        if not r.leg_length_min_m - 1e-9 <= leg <= r.leg_length_max_m + 1e-9:
            raise InfeasiblePlanError(
                f"leg length {leg:.3f} m at t = {t:.3f} s is outside "
                f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
                constraint="leg_length",
                step=k,
            )

    def trigger(self, i: int, t: float, k: int, p, v):
        """Apply disturbance i at time t during step k; returns the new velocity."""
        dd = self.dist[i]
        self.applied[i] = True
        st = self.steps[k]
        axis = st.e if dd.direction == "sagittal" else st.n
        if dd.is_force_pulse:
            fw = np.zeros(3)
            fw[:2] = dd.force_n * axis
            self.pulses.append((t, t + dd.duration_s, fw))
            self.dist_log.append(
                {
                    "t": float(t),
                    "force": fw.tolist(),
                    "duration": dd.duration_s,
                    "step": k,
                    "direction": dd.direction,
                    "force_n": dd.force_n,
                }
            )
            return v
        a_z = st.surface
        dv = np.zeros(3)
        dv[:2] = dd.delta_v_mps * self.robot.mass_kg / self.m * axis  # the impulse m_plan dv
        dv[2] = a_z.a * dv[0] + a_z.b * dv[1]
        self.dist_log.append(
            {
                "t": float(t),
                "delta_velocity": dv.tolist(),
                "step": k,
                "direction": dd.direction,
                "delta_v": dd.delta_v_mps,
            }
        )
        return v + dv

    # ---- the run --------------------------------------------------------------------
    def run(self) -> PlanClosedLoopResult:
        nom = self.nom
        p = nom.samples.com_W[0].copy()
        v = nom.samples.com_velocity_W[0].copy()
        t = 0.0
        self.steps[0].start_s = float(self.steps[0].e @ p[:2])
        self.steps[0].lateral_offset = nom.steps[0].lateral_apex_offset_m
        self.steps[0].t_start = 0.0
        k = 0
        while True:
            out = self.single_support(k, t, p, v)
            if out is None:
                return self.finish()
            t, p, v, a = out
            t, p, v = self.dual_support(k, t, p, v, a)
            k += 1

    def single_support(self, k: int, t: float, p, v):
        """Run step k's stance from (t, p, v); returns the DS-start (t, p, v, a), or None
        when the final stop is reached."""
        st = self.steps[k]
        final = st.s_trans is None
        a_z = st.surface
        mg = self.m * self.g
        t_limit = self.nom.duration_s + 5.0
        pending = True
        while True:
            s, sd, l, ld = self.ctl.frame_state(st, p, v)
            w = st.omega
            lift = self.steps[k - 1].t_end if k > 0 else -math.inf
            cmd = self.ctl.update(ControllerState(t, k, *self.world.sense(t, p, v), lift))
            ws, ts, tl = cmd.omega, cmd.tau_sagittal_nm, cmd.tau_lateral_nm
            final = st.s_trans is None
            self.ctrl_log.append((t, k, float(ws), float(ts), float(tl)))
            # external force over this period (pulse ends cut the period)
            fw = self.ext_force(t)
            kappa = 1.0 + (a_z.a * fw[0] + a_z.b * fw[1] - fw[2]) / mg
            if kappa < 0.05:
                raise InfeasiblePlanError(
                    f"the external force {fw.tolist()} N lifts the CoM off the leg",
                    constraint="external_force",
                    step=k,
                )
            sk = math.sqrt(kappa)
            Ws, Wl = ws * sk, w * sk
            piv_s = st.s_f + ts / mg - float(st.e @ fw[:2]) / (self.m * Ws * Ws)
            piv_l = st.l_f - tl / mg - float(st.n @ fw[:2]) / (self.m * Wl * Wl)
            # events within this period
            dt = self.opt.control_period_s
            ev = None
            if not final:
                if st.approach > 0.0:
                    tt = 0.0 if s >= st.s_ds else time_to_position(s, sd, st.s_ds, piv_s, Ws)
                else:  # a step back: the CoM passes the DS start moving backwards
                    tt = time_to_crossing(s, sd, st.s_ds, piv_s, Ws, -1.0)
                # the swing foot lands when the CoM is there, but not before its minimum swing
                tt = max(tt, lift + self.robot.min_swing_time_s - t)
                if tt <= dt:
                    dt, ev = tt, "ds"
            else:
                target = st.s_f - self.opt.stop_distance_m
                tt = time_to_position(s, sd, target, piv_s, Ws) if s < target else 0.0
                if tt <= dt:
                    dt, ev = tt, "end"
                if sd <= 0.0:
                    dt, ev = 0.0, "end"
            tp = self.next_pulse_end(t) - t
            if tp <= dt:
                dt, ev = tp, "pulse_end"
            for i, dd in enumerate(self.dist):
                if self.applied[i]:
                    continue
                if dd.t_s is not None:
                    tt = dd.t_s - t
                elif dd.step == k:
                    s_push = self.push_s[i]
                    tt = time_to_position(s, sd, s_push, piv_s, Ws) if s < s_push else 0.0
                else:
                    continue
                if tt <= dt:
                    dt, ev = max(tt, 0.0), ("push", i)
            if t + dt > t_limit:
                raise InfeasiblePlanError(
                    f"the closed loop did not finish within {t_limit:.1f} s",
                    constraint="duration",
                    step=k,
                )

            def state_at(tau, s=s, sd=sd, l=l, ld=ld, Ws=Ws, Wl=Wl, piv_s=piv_s, piv_l=piv_l):
                xs = propagate_1d(s, sd, piv_s, Ws, tau)
                xl = propagate_1d(l, ld, piv_l, Wl, tau)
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

            p0, v0, a0 = state_at(0.0)
            if pending:
                self.record(t, p0, v0, a0, (k,), fw)
                pending = False
            if dt > 0.0:
                pm, vm, am = state_at(0.5 * dt)
                self.record(t + 0.5 * dt, pm, vm, am, (k,), fw)
                self.check_leg(st, pm, k, t)
            p, v, a = state_at(dt)
            t += dt
            if ev is None:
                continue
            self.record(t, p, v, a, (k,), fw)  # left limit of the event
            if ev == "end":
                st.t_end = t
                s_end, sd_end = self.ctl.frame_state(st, p, v)[:2]
                excess = sd_end - st.omega * abs(s_end - st.s_f)
                if excess > self.opt.stop_speed_tolerance_mps:
                    raise InfeasiblePlanError(
                        f"the final stop is not captured: the CoM reaches the last foot "
                        f"{excess:.3f} m/s faster than its capture orbit",
                        constraint="final_stop",
                        step=k,
                    )
                return None
            if ev == "ds":
                return t, p, v, a
            if isinstance(ev, tuple):
                v = self.trigger(ev[1], t, k, p, v)
            t += _EVENT_GAP_S
            pending = True

    def retime(self, k, ends, d0: float, half: float, top: float | None = None) -> float:
        """Duration (s) of dual-support phase k with the least flywheel moment (its end at
        most ``top`` half durations after ``d0`` when given)."""
        cur, nxt = self.steps[k], self.steps[k + 1]
        nrm = (self.normal(k), self.normal(k + 1))

        def cost(dur):
            c = quintic_coefficients(*ends, dur)
            tau = np.linspace(0.0, dur, 12)
            pp, _, aa = quintic_eval(c, tau)
            f2, tq, _ = split_contact_forces(
                pp, aa, cur.foot, nxt.foot, nrm[0], nrm[1], self.m, self.g, self.mu
            )
            # a duration whose forces leave a friction cone costs more than any moment
            return float(np.max(np.abs(tq))) + 1e4 * _cone_excess(f2, nrm, self.mu)

        def best(cands):
            cands = [c for c in cands if d0 + c * half >= _MIN_DS_S]
            if top is not None:
                cands = [c for c in cands if c <= top] or [min(top, 0.0)]
            vals = [cost(d0 + c * half) for c in cands]
            return cands[int(np.argmin(vals))]

        if top is not None and cost(d0) <= self.robot.flywheel_torque_max_nm:
            return d0  # the horizon's own timing, while its moment and forces are admissible
        c0 = best(DS_STRETCH_CANDIDATES)
        step = float(DS_STRETCH_CANDIDATES[1] - DS_STRETCH_CANDIDATES[0])
        c1 = best(c0 + np.linspace(-step, step, 11))
        return d0 + c1 * half

    def dual_support(self, k: int, t_a: float, pa, va, aa):
        """Dual-support phase k -> k+1 from the DS-start state; returns (t, p, v) after it."""
        cur, nxt = self.steps[k], self.steps[k + 1]
        s, sd, l, ld = self.ctl.frame_state(cur, pa, va)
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
        self.sigma_tr.append(self.ctl.sigma_sag(cur, float(xs.position), float(xs.velocity)))
        moved = self.ctl.switch(k, *self.world.sense(t_g, P, V, delayed=False), t_g)
        sb = nxt.surface
        p1 = np.array([P[0], P[1], sb.a * P[0] + sb.b * P[1] + sb.c])
        v1 = np.array([V[0], V[1], sb.a * V[0] + sb.b * V[1]])
        arc = SingleSupportArc(0.0, p1, v1, nxt.foot.copy(), sb, nxt.omega)
        half = self.half[k]
        pb, vb, ab = arc.state_at(half)
        # the quintic is the commanded motion: the acceleration an active pulse adds is not
        f_a = self.ext_force(t_a + _EVENT_GAP_S)
        aa = aa - np.array([f_a[0], f_a[1], sb.a * f_a[0] + sb.b * f_a[1]]) / self.m
        plan_d = self.ds_plan[k]
        nominal = plan_d is not None and not any(self.applied) and not moved
        if nominal:
            dur = plan_d
        elif self.opt.retime_dual_support:
            top = 0.5 if cur.recovery_timing else None
            dur = self.retime(k, (pa, va, aa, pb, vb, ab), tau_g + half, half, top)
        else:
            stretch = 0.0 if plan_d is None else plan_d - 2.0 * half
            dur = max(tau_g + half + stretch, _MIN_DS_S)
        t_b = t_a + dur
        coeffs = quintic_coefficients(pa, va, aa, pb, vb, ab, dur)
        t0c = t_a
        feet = (self.world.foot(cur.foot, cur.block), self.world.foot(nxt.foot, nxt.block))
        nrm = (self.normal(k), self.normal(k + 1))
        t = t_a
        h_samp = 0.5 * self.opt.control_period_s
        max_fly = 0.0
        impulses = 0
        dp, dv = np.zeros(3), np.zeros(3)  # deviation from the quintic by a force pulse
        while True:
            t_ev, ev = t_b, "end"
            tp = self.next_pulse_end(t)
            if tp < t_ev:
                t_ev, ev = tp, "pulse_end"
            for i, dd in enumerate(self.dist):
                if not self.applied[i] and dd.t_s is not None and dd.t_s < t_ev:
                    t_ev, ev = max(dd.t_s, t), ("push", i)
            m_int = max(1, int(math.ceil((t_ev - t) / h_samp - 1e-9)))
            times = np.linspace(t, t_ev, m_int + 1)
            times[0] = t + _EVENT_GAP_S if t_ev - t > 2 * _EVENT_GAP_S else t
            fw = self.ext_force(times[0])
            # the push moves the CoM off the commanded quintic (tangent to the next surface)
            ad = np.array([fw[0], fw[1], sb.a * fw[0] + sb.b * fw[1]]) / self.m
            tau = (times - t)[:, None]
            qp, qv, qa = quintic_eval(coeffs, times - t0c)
            pp = qp + dp + dv * tau + 0.5 * ad * tau * tau
            vv = qv + dv + ad * tau
            acc = qa + ad
            f2, tq, lam = split_contact_forces(
                pp,
                acc - fw / self.m,
                feet[0],
                feet[1],
                nrm[0],
                nrm[1],
                self.m,
                self.g,
                self.mu,
            )
            max_fly = max(max_fly, float(np.max(np.abs(tq))))
            for j in range(times.size):
                self.record(times[j], pp[j], vv[j], acc[j], (k, k + 1), fw, f2[j], tq[j], lam[j])
            te = t_ev - t
            dp, dv = dp + dv * te + 0.5 * ad * te * te, dv + ad * te
            if ev == "end":
                break
            t = t_ev
            if isinstance(ev, tuple):
                v_new = self.trigger(ev[1], t, k, pp[-1], vv[-1])
                if not self.dist[ev[1]].is_force_pulse:
                    impulses += 1
                    # the next stance's arc restarts from the new state (on its surface)
                    rem = max(t_b - t, _IMPULSE_DS_REST_S)
                    q0, q1 = pp[-1], v_new
                    arc = SingleSupportArc(
                        0.0,
                        np.array([q0[0], q0[1], sb.a * q0[0] + sb.b * q0[1] + sb.c]),
                        np.array([q1[0], q1[1], sb.a * q1[0] + sb.b * q1[1]]),
                        nxt.foot.copy(),
                        sb,
                        nxt.omega,
                    )
                    pb, vb, ab = arc.state_at(rem)
                    t_b = t + rem
                    dp, dv = np.zeros(3), np.zeros(3)
                    # the impulse jumps the acceleration too: start with the arc's own
                    a_arc0 = arc.state_at(0.0)[2]
                    coeffs = quintic_coefficients(q0, q1, a_arc0, pb, vb, ab, rem)
                    t0c = t
        cur.t_end = t_b
        nxt.t_start = t_a
        nxt.start_s = float(nxt.e @ pb[:2])
        self.ds_log.append(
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
        if max_fly > self.robot.flywheel_torque_max_nm:
            self.warnings.append(
                f"dual support {k}-{k + 1}: the residual flywheel moment reaches "
                f"{max_fly:.1f} N m > {self.robot.flywheel_torque_max_nm} N m"
            )
        # a dual support that ends past the next one's start position leaves the next stance
        # the swing foot's minimum time all the same: single_support holds its landing back
        return t_b + _EVENT_GAP_S, pb + dp, vb + dv

    def finish(self) -> PlanClosedLoopResult:
        m, g = self.m, self.g
        rows = sorted(self.rows, key=lambda r: r[0])
        T = np.array([r[0] for r in rows])
        P = np.array([r[1] for r in rows])
        V = np.array([r[2] for r in rows])
        A = np.array([r[3] for r in rows])
        C = [r[4] for r in rows]
        FX = np.array([r[5] for r in rows])
        feet = np.array([self.world.foot(s.foot, s.block) for s in self.steps])
        forces: list[np.ndarray] = []
        fly = np.zeros((T.size, 3))
        lam = np.ones(T.size)
        ss = np.array([len(c) == 1 for c in C])
        K1 = np.array([c[0] for c in C])
        F_ss = m * (A + np.array([0.0, 0.0, g])) - FX
        fly[ss] = np.cross(P[ss] - feet[K1[ss]], F_ss[ss])
        for i, r in enumerate(rows):
            if ss[i]:
                forces.append(F_ss[i][None, :])
            else:
                forces.append(np.asarray(r[6]))
                fly[i] = r[7]
                lam[i] = r[8]
        r = self.robot
        mu = self.mu
        for i, c in enumerate(C):
            for j, kk in enumerate(c):
                leg = float(np.linalg.norm(P[i] - feet[kk]))
                if not r.leg_length_min_m - 1e-9 <= leg <= r.leg_length_max_m + 1e-9:
                    raise InfeasiblePlanError(
                        f"leg length {leg:.3f} m at t = {T[i]:.3f} s is outside "
                        f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
                        constraint="leg_length",
                        step=int(kk),
                    )
                f = forces[i][j]
                nrm = self.normal(kk)
                fn = float(f @ nrm)
                ft = float(np.linalg.norm(f - fn * nrm))
                if fn < -1e-9 or ft > mu * fn + 1e-6:
                    raise InfeasiblePlanError(
                        f"contact force {np.round(f, 2).tolist()} N of foot {kk} at "
                        f"t = {T[i]:.3f} s leaves the friction cone (mu = {mu})",
                        constraint="friction_cone",
                        step=int(kk),
                    )
        # a foot that lands too soon after it lifted off has no time to swing: a push that
        # needs such a step is not recoverable within the robot's limits
        for j in range(2, len(self.steps)):
            swing = self.steps[j].t_start - self.steps[j - 2].t_end
            if math.isfinite(swing) and swing < r.min_swing_time_s - 1e-9:
                raise InfeasiblePlanError(
                    f"the foot of step {j} would swing {swing:.3f} s, less than the "
                    f"{r.min_swing_time_s} s minimum swing time",
                    constraint="min_swing_time",
                    step=j,
                )
        has_pulse = any("force" in d for d in self.dist_log)
        samples = PlanSamples(
            T,
            P,
            V,
            A,
            tuple(tuple(c) for c in C),
            tuple(forces),
            fly,
            lam,
            FX if has_pulse else None,
        )
        steps = []
        modes = []
        n_used = int(max(max(c) for c in C)) + 1
        t_end = float(T[-1])
        for k, st in enumerate(self.steps[:n_used]):
            last = k == n_used - 1
            tp = st.trans_p if st.trans_p is not None and not last else np.full(3, np.nan)
            tv = st.trans_v if st.trans_v is not None and not last else np.full(3, np.nan)
            liftoff = t_end if last else st.t_end
            steps.append(
                replace(
                    st.plan,
                    foot_W=feet[k].copy(),
                    surface=st.surface,
                    omega=st.omega,
                    apex_height_m=st.surface.apex_height(st.foot),
                    lateral_apex_offset_m=st.lateral_offset,
                    touchdown_time_s=st.t_start,
                    liftoff_time_s=liftoff,
                    transition_time_s=math.nan if last else st.t_guard,
                    transition_com_W=tp,
                    transition_com_velocity_W=tv,
                    block_index=st.block,
                    binding=tuple(st.binding),
                )
            )
            ss_start = 0.0 if k == 0 else self.steps[k - 1].t_end
            ss_end = t_end if last else self.ds_log[k]["t_start"]
            modes.append((st.plan.stance, ss_start, ss_end, (k,)))
            if not last:
                modes.append(("dual", ss_end, st.t_end, (k, k + 1)))
        warnings = [
            f"step {s.index}: limit {b} was binding for the re-placed foot"
            for s in steps
            for b in s.binding
        ]
        warnings += self.warnings
        ctrl = np.array(self.ctrl_log)
        replaced = tuple(int(e["step"]) for e in self.events if e["kind"] == "replaced")
        max_fly = float(np.max(np.abs(fly)))
        if max_fly > self.robot.flywheel_torque_max_nm:
            warnings.append(
                f"the realised flywheel moment reaches {max_fly:.1f} N m > "
                f"{self.robot.flywheel_torque_max_nm} N m"
            )
        extra = {
            "disturbances": copy.deepcopy(self.dist_log),
            "controls": {
                "t": ctrl[:, 0].tolist(),
                "step": ctrl[:, 1].astype(int).tolist(),
                "omega": ctrl[:, 2].tolist(),
                "tau_sagittal": ctrl[:, 3].tolist(),
                "tau_lateral": ctrl[:, 4].tolist(),
            },
            "recovery": copy.deepcopy(self.events),
            "nominal_footholds": [s.foot_W.tolist() for s in self.nom.steps],
            "closed_loop": {
                "control_period": self.opt.control_period_s,
                "torque_share": self.opt.torque_share,
                "omega_span": self.opt.omega_span,
                "replacement": self.opt.replacement,
                "lateral_targeting": self.opt.lateral_targeting,
                "epsilon": self.eps,
                "sigma_at_transitions": list(self.sigma_tr),
                "max_flywheel_torque": max_fly,
                "dual_support": copy.deepcopy(self.ds_log),
            },
        }
        if self.world.given:
            extra["world"] = self.world.world.to_dict()
        terrain = self.world.terrain or self.terrain
        plan = Plan(
            self.robot, terrain, tuple(steps), samples, tuple(modes), tuple(warnings), extra
        )
        return PlanClosedLoopResult(
            plan,
            self.nom,
            tuple(self.events),
            np.array(self.sigma_tr),
            self.eps,
            replaced,
            max_fly,
        )


def simulate_plan_closed_loop(
    plan: Plan,
    disturbances=(),
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
    *,
    world: WorldErrors | None = None,
) -> PlanClosedLoopResult:
    """Run the robust hybrid controller along ``plan`` with the given disturbances.

    Args:
        plan: a forward-walking plan (no turnarounds) of at least two steps.
        disturbances: :class:`Disturbance` items (velocity impulses, force pulses).
        options: :class:`ClosedLoopOptions`.
        world: the simulated world where it differs from the plan's model (true mass,
            ground friction, terrain, estimation noise and latency of the state the
            controller is told; :mod:`psp_opt.control.world`), or None. The result's plan
            then holds the world's footholds and terrain, and ``extra["world"]``.

    Raises:
        InvalidParameterError: bad arguments (push step out of range, NaN...).
        InfeasiblePlanError: no recovery within the robot's limits; ``constraint`` names
            the limit (``step_length_max``, ``foothold_on_block``, ``step_width_max``,
            ``leg_length``, ``friction_cone``, ``apex_velocity``, ``orbit``...).
    """
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise InvalidParameterError(f"disturbances must be Disturbance items, got {d!r}")
    if world is not None and not isinstance(world, WorldErrors):
        raise InvalidParameterError(f"world must be a WorldErrors, got {world!r}")
    runner = _Runner(plan, list(disturbances), options, world)
    try:
        return runner.run()
    except InfeasiblePlanError as exc:
        failed = [e for e in runner.events if e["kind"] == "no_recovery"]
        if not failed or failed[0]["constraint"] == exc.constraint:
            raise
        first = failed[0]
        raise InfeasiblePlanError(
            f"no recovery: at t = {first['t']:.3f} s no admissible footholds from step "
            f"{first['step']} on ({first['constraint']} is violated); the Eq. (16) fallback "
            f"then failed: {exc}",
            constraint=str(first["constraint"]),
            step=int(first["step"]),
        ) from exc


def split_at_disturbances(doc: dict) -> list[dict]:
    """Cut a closed-loop psp-plan/1 document at its velocity impulses.

    Each piece keeps every field but holds only the samples between two impulses (the
    left-limit sample ends a piece, the right-limit one starts the next), so each piece
    is a continuous run that ``tests/plan_checks.check_plan_document`` can check. Force
    pulses leave the motion continuous and do not cut it.
    """
    t = np.asarray(doc["samples"]["t"], dtype=float)
    cuts = sorted(float(d["t"]) for d in doc.get("disturbances", []) if "delta_velocity" in d)
    bounds = [0]
    for c in cuts:
        i = int(np.searchsorted(t, c + 0.5 * _EVENT_GAP_S))
        bounds.append(i)
    bounds.append(t.size)
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a < 2:
            continue
        piece = dict(doc)
        piece["samples"] = {k: v[a:b] for k, v in doc["samples"].items()}
        out.append(piece)
    return out
