"""The robust controller in the Drake loop: :class:`RobustLayer` drives the whole-body QP with
:class:`psp_opt.control.robust_controller.RobustController`, the same object the reduced-order
loop calls (:mod:`psp_opt.control.closed_loop`). No Drake here.

Two modes, per control tick:

* **Tracking** (no recovery horizon): the QP tracks the plan's time-indexed CoM reference
  (translated by the last landing error, ``offset_W``, and shifted in time by
  :attr:`RobustLayer.time_shift_s` after a recovery). In single support the first stage adds
  the difference between the pendulum under the controller's command and under the plan's
  ``(omega, 0)`` at the measured state (zero on the planned orbit)::

      delta a = e [w_c^2 (s - s_f - tau_y / (m g)) - w^2 (s - s_f)] + n [w^2 tau_x / (m g)]

  (``s``, ``l`` the CoM along the step's heading ``e`` and lateral axis ``n``, ``s_f`` the
  stance foot, ``w`` the step's omega, ``w_c`` the commanded one; the vertical part follows
  the CoM surface's slopes). This is the paper's first stage (Eq. 13-14).
* **Recovery** (the controller's second stage planned a horizon of footholds and switch times,
  :mod:`psp_opt.control.stepping`): the plan's clock no longer applies, so the QP's CoM
  reference is the horizon's own motion, the reduced model the controller solved it on: in
  single support the pendulum about the live stance foot from the state the horizon was solved
  at, under its flywheel pivot shift from the swing's lift-off up to the dual support (the
  controller's own prediction, ``RobustController._predict``), on the step's CoM surface; in
  dual support the reduced loop's quintic from the touchdown state to the next stance's
  pendulum half a dual support after the switch. Swing feet go to the horizon's footholds and
  touch down at its switch times minus half a dual support (stepping early is allowed); the
  rear foot lifts off half a dual support after the switch. The controller re-solves the
  horizon whenever the CoM leaves that prediction by ``replan_position_m`` /
  ``replan_velocity_mps``. At each touchdown the controller is told the measured foothold and
  the state predicted at the switch (:meth:`RobustController.touchdown`), and re-solves the
  rest of the horizon. When the horizon ends (its terminal step lands on the planned orbit),
  the plan's reference resumes, shifted in time so that the terminal touchdown is the plan's.

Events (the controller's ``outside_R``, ``recovery``, ``replanned``, ``replaced``,
``no_recovery``, ``fallback``, and this layer's ``tracking`` when the controller gave up) are
the psp-sim/1 document's ``recovery_events``. A step whose horizon failed falls back to the
whole-body controller's capture-point rule, logged as such; nothing is substituted silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from psp_opt.control.robust_controller import (
    Command,
    ControllerOptions,
    ControllerState,
    RobustController,
)
from psp_opt.errors import InfeasiblePlanError
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.multicontact import quintic_coefficients, quintic_eval

DRAKE_OPTIONS = ControllerOptions(
    sagittal_recovery_mps=0.1,
    lateral_recovery_m=0.08,
    lateral_prediction_max_s=0.3,
    replan_position_m=0.02,
    replan_velocity_mps=0.08,
    recovery_torque_share=0.3,
    recovery_torque_share_max=1.0,
    stale_retry_s=0.05,
    resolve_other_blocks=False,
    swing_speed_max_mps=1.0,
)
"""Controller options for the whole-body loop: it tracks the plan with errors of a few cm and
cm/s, which must not count as leaving R(eps) (the reduced loop's 3 cm lateral threshold and the
bare bundle test would re-plan unpushed walks), and it follows a horizon's motion with errors of
1-2 cm that must not re-solve it every few ticks; a horizon kept after a failed re-solve is
re-solved every 50 ms at most, and re-solves do not search other block combinations (each
failing re-solve costs seconds of wall time; only a recovery's first solve searches them).
Its horizons plan with 0.3 of the flywheel (the QP's torso balance uses the rest) and take the
whole of it only when nothing else fits (a re-solve after a re-placed foot landed a few cm off
or late failed on 0.3 by 0.05 m of pivot shift, and the kept remainder led the CoM away: the
0.1 s inward pulse of 1.0 m/s at mid-stance fell, and walks with it). Its swing feet move at
about 1 m/s on average (the redirected swing's horizontal quintic, over 0.65 of the time
left, peaks near 3 m/s): a re-solve late in a swing keeps the new foothold within 1 m/s times
the time left to its touchdown of the one the foot is heading to (a re-solve 4 ms before a
touchdown moved the target 11 cm, and the foot landed 0.1 s late)."""


@dataclass(frozen=True, eq=False)
class ComTarget:
    """The QP's CoM target in recovery mode (world frame): position (3,) (m), velocity (3,)
    (m/s) and acceleration (3,) (m/s^2). Horizontally position and velocity are the measured
    ones (the pendulum is the feedback), vertically the CoM surface's."""

    com_W: np.ndarray
    com_velocity_W: np.ndarray
    com_acceleration_W: np.ndarray


@dataclass(frozen=True, eq=False)
class SwingTarget:
    """Where and when a swing foot of a recovery horizon lands: the contact point (3,) (m,
    world) and the touchdown time (s, simulation clock)."""

    foothold_W: np.ndarray
    touchdown_time_s: float


@dataclass(frozen=True, eq=False)
class LayerOutput:
    """One tick of the layer: the first stage's CoM acceleration change (3,) (m/s^2, tracking
    mode) or the pendulum target (recovery mode), and the controller's command (or None)."""

    delta_acceleration_W: np.ndarray
    target: ComTarget | None
    command: Command | None


class RobustLayer:
    """The Drake loop's use of one :class:`RobustController` (see the module docstring).

    Args:
        plan: the :class:`psp_opt.plan.Plan` executed.
        options: the controller's options (default :data:`DRAKE_OPTIONS`).
        first_stage: apply the DP first stage in tracking mode.
        replacement: apply the second stage's horizons (footholds, timing, pendulum mode).
    """

    def __init__(
        self,
        plan,
        options: ControllerOptions = DRAKE_OPTIONS,
        *,
        first_stage: bool = True,
        replacement: bool = True,
    ):
        self.plan = plan
        self.controller = RobustController(plan, replace(options, replacement=replacement))
        self.first_stage = first_stage
        self.time_shift_s = 0.0
        self.failed: str | None = None
        self.log: list[tuple] = []
        """First-stage rows ``(t, step, sigma, omega, tau_y, in_tracking (0/1), tau_x)``."""
        self._liftoff: dict[int, float] = {}
        self._ds: tuple[float, float, np.ndarray] | None = None  # (t0, duration, quintic)
        self._mg = plan.robot.mass_kg * plan.robot.gravity_mps2

    # ---- queries ------------------------------------------------------------------------
    @property
    def events(self) -> list[dict]:
        """The controller's events and this layer's, in order (psp-sim/1 ``recovery_events``)."""
        return self.controller.events

    @property
    def recovering(self) -> bool:
        """A recovery horizon is being executed (pendulum mode)."""
        return self.failed is None and self.controller.recovery is not None

    def reference_time(self, t_s: float) -> float:
        """The plan's clock at simulation time ``t_s`` (s)."""
        return t_s + self.time_shift_s

    def liftoff_time(self, step: int) -> float | None:
        """Simulation time (s) the stance foot of ``step`` lifts off, if a horizon set it."""
        return self._liftoff.get(step)

    def fell_back(self, step: int) -> bool:
        """The controller gave up on ``step``'s foothold (fallback or failure): the
        whole-body controller's capture-point rule places it."""
        if self.failed is not None:
            return True
        return any(e["kind"] == "fallback" and e["step"] == step for e in self.events)

    def swing_target(self, step: int) -> SwingTarget | None:
        """The horizon's foothold and touchdown time of ``step``'s swing foot, or None."""
        if not self.recovering:
            return None
        ctl = self.controller
        st = ctl.steps[step] if 0 < step < len(ctl.steps) else None
        rec = ctl.recovery
        if st is None or st.recovery_foot is None or rec.stance >= step:
            return None
        j = step - 1 - rec.stance
        times = rec.plan.switch_times_s
        if j >= len(times):
            return None
        t_td = float(times[j]) - ctl.half[step - 1]
        return SwingTarget(np.asarray(st.recovery_foot, float).copy(), t_td)

    # ---- the tick -----------------------------------------------------------------------
    def tick(self, t_s: float, stance_steps, com_W, com_velocity_W, swing_liftoff_s):
        """The layer's output for this control tick.

        Args:
            t_s: simulation time (s).
            stance_steps: plan steps of the feet in stance (1 in single, 2 in dual support).
            com_W, com_velocity_W: (3,) measured CoM state (m, m/s).
            swing_liftoff_s: liftoff time of the swinging foot (s), in single support.

        Returns:
            A :class:`LayerOutput`.
        """
        p, v = np.asarray(com_W, float), np.asarray(com_velocity_W, float)
        zero = np.zeros(3)
        steps = sorted(int(k) for k in stance_steps if 0 <= k < len(self.controller.steps))
        if self.failed is not None or not steps:
            return LayerOutput(zero, None, None)
        if len(steps) == 2:
            if self.recovering and self._ds is not None:
                return LayerOutput(zero, self._dual_target(t_s), None)
            return LayerOutput(zero, None, None)
        k = steps[0]
        if k >= len(self.controller.steps) - 1 and self.controller.steps[k].s_trans is None:
            return LayerOutput(zero, None, None)  # the final stop: plan tracking
        try:
            cmd = self.controller.update(ControllerState(t_s, k, p, v, swing_liftoff_s))
        except InfeasiblePlanError as exc:
            self._give_up(t_s, k, exc)
            return LayerOutput(zero, None, None)
        st = self.controller.steps[k]
        self.log.append(
            (
                t_s,
                k,
                cmd.sigma,
                cmd.omega,
                cmd.tau_sagittal_nm,
                0.0 if self.recovering else 1.0,
                cmd.tau_lateral_nm,
            )
        )
        if self.recovering:
            return LayerOutput(zero, self._single_target(t_s, k), cmd)
        if not self.first_stage:
            return LayerOutput(zero, None, cmd)
        s, _, _, _ = self.controller.frame_state(st, p, v)
        x = s - st.s_f
        w, wc = st.omega, cmd.omega
        d_s = wc * wc * (x - cmd.tau_sagittal_nm / self._mg) - w * w * x
        d_l = w * w * cmd.tau_lateral_nm / self._mg
        da = np.zeros(3)
        da[:2] = d_s * st.e + d_l * st.n
        da[2] = st.surface.a * da[0] + st.surface.b * da[1]
        return LayerOutput(da, None, cmd)

    def touchdown(self, t_s: float, step: int, foot_W, com_W, com_velocity_W, planned_td_s):
        """Step ``step``'s foot landed at ``foot_W`` (3,) at ``t_s``; ``planned_td_s`` is the
        plan's touchdown time of that step (for the time shift when a horizon ends)."""
        ctl = self.controller
        if self.failed is not None or not 0 < step < len(ctl.steps):
            return
        p, v = np.asarray(com_W, float), np.asarray(com_velocity_W, float)
        was = self.recovering
        self._ds = None
        t_sw, P, V = t_s, p, v
        if was and ctl.recovery.stance == step - 1:
            t_sw = max(float(ctl.recovery.plan.switch_times_s[0]), t_s)
            P, V = self._predicted(step - 1, t_s, p, v, t_sw)
            self._liftoff[step - 1] = t_sw + ctl.half[step - 1]
        try:
            ctl.touchdown(step, foot_W, P, V, t_sw)
        except InfeasiblePlanError as exc:
            self._give_up(t_s, step, exc)
            return
        if was and not self.recovering and math.isfinite(planned_td_s):
            self.time_shift_s = float(planned_td_s) - t_s
            self._event(t_s, step, "rejoined", time_shift_s=self.time_shift_s)
        elif was:
            self._ds = self._dual_support_quintic(step, t_s, p, v, t_sw, P, V)

    # ---- internals ----------------------------------------------------------------------
    def _event(self, t_s: float, step: int, kind: str, **detail) -> None:
        self.controller.events.append({"t": float(t_s), "step": int(step), "kind": kind, **detail})

    def _give_up(self, t_s: float, step: int, exc: InfeasiblePlanError) -> None:
        self.failed = str(exc)
        self._event(
            t_s,
            step,
            "tracking",
            constraint=getattr(exc, "constraint", None),
            message=str(exc),
        )

    def _predicted(self, k: int, t0: float, p, v, t1: float):
        """CoM state (3,), (3,) at ``t1`` of stance k's pendulum from (p, v) at ``t0``."""
        ctl = self.controller
        P2, V2 = ctl._predict(k, t0, p, v, t1)
        sf = ctl.steps[k].surface
        P = np.array([P2[0], P2[1], sf.height(P2[0], P2[1])])
        V = np.array([V2[0], V2[1], sf.a * V2[0] + sf.b * V2[1]])
        return P, V

    def _dual_support_quintic(self, k1: int, t_a: float, p, v, t_sw: float, P, V):
        """The reduced loop's dual-support motion: a quintic from the touchdown state
        ``(t_a, p, v)`` to step ``k1``'s pendulum half a dual support after the switch
        ``(t_sw, P, V)``. Returns ``(t_a, duration, coefficients)``."""
        ctl = self.controller
        rear, front = ctl.steps[k1 - 1], ctl.steps[k1]
        half = ctl.half[k1 - 1]
        a_a = self._pendulum_acceleration(rear, p)
        sb = front.surface
        p1 = np.array([P[0], P[1], sb.height(P[0], P[1])])
        v1 = np.array([V[0], V[1], sb.a * V[0] + sb.b * V[1]])
        arc = SingleSupportArc(0.0, p1, v1, front.foot.copy(), sb, front.omega)
        pb, vb, ab = arc.state_at(half)
        dur = max(t_sw + half - t_a, 0.05)
        return t_a, dur, quintic_coefficients(p, v, a_a, pb, vb, ab, dur)

    def _pendulum_acceleration(self, st, p, shift_W=(0.0, 0.0)) -> np.ndarray:
        """CoM acceleration (3,) of stance ``st``'s pendulum at ``p`` (pivot shifted by
        ``shift_W``, (2,) world xy m), tangent to its CoM surface."""
        u = st.foot[:2] + np.asarray(shift_W, float)
        a = np.zeros(3)
        a[:2] = st.omega**2 * (np.asarray(p, float)[:2] - u)
        a[2] = st.surface.a * a[0] + st.surface.b * a[1]
        return a

    def _single_target(self, t_s: float, k: int) -> ComTarget | None:
        """The horizon's predicted motion of stance k at ``t_s``."""
        ctl = self.controller
        rec, st = ctl.recovery, ctl.steps[k]
        if rec is None or rec.stance != k:
            return None
        P2, V2 = ctl._predict(k, rec.t_solved, rec.com_W, rec.com_velocity_W, t_s)
        shift_W = ctl.pivot_shift_at(k, t_s)
        sf = st.surface
        p = np.array([P2[0], P2[1], sf.height(P2[0], P2[1])])
        v = np.array([V2[0], V2[1], sf.a * V2[0] + sf.b * V2[1]])
        return ComTarget(p, v, self._pendulum_acceleration(st, p, shift_W))

    def _dual_target(self, t_s: float) -> ComTarget:
        t_a, dur, coeffs = self._ds
        tau = min(max(t_s - t_a, 0.0), dur)
        p, v, a = quintic_eval(coeffs, [tau])
        return ComTarget(p[0], v[0], a[0])
