"""The robust controller of paper Section IV as one object, for both closed loops.

:class:`RobustController` owns the live, re-planned walk (one :class:`LiveStep` per plan step:
foothold, block, CoM surface, omega, transition and dual-support positions), the per-step
sagittal and lateral DP policies, the boundary layer (Eq. 14), the recoverability test R(eps)
and the second stage (foot re-placement and re-planning). The reduced-order integrator of
:mod:`psp_opt.control.closed_loop` and the Drake whole-body controller call it through
:meth:`RobustController.update` (one :class:`ControllerState` in, one :class:`Command` out,
every control period) and :meth:`RobustController.switch` (the foothold of the next step,
final at the transition). Decisions and failures are :class:`ControllerEvent` items, logged in
both loops' outputs; nothing is substituted silently.

The object is assembled from one part per concept:

* :mod:`.robust_types`: the interface (options, state, command, events);
* :mod:`.live_walk`: the live walk (:class:`LiveStep`) and the horizon being executed;
* :mod:`.first_stage`: the DP policies and the boundary layer;
* this module: the orbit geometry of the live walk, :meth:`~RobustController.update`, the
  recoverability test R(eps) (sagittal bundle, lateral capture point, a CoM moving back) and
  :meth:`~RobustController.touchdown`;
* :mod:`.foot_placement`: the foothold of the next step at a switch (Eq. 16, lateral rule);
* :mod:`.recovery_horizon`: the terrain-aware N-step horizon solved, applied and re-solved.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from psp_opt.control.boundary_layer import BoundaryLayerController
from psp_opt.control.dp import scaled_to_robot, table_one_parameters
from psp_opt.control.first_stage import FirstStage
from psp_opt.control.foot_placement import FootPlacement
from psp_opt.control.live_walk import RETRY_S, ActiveRecovery, LiveStep
from psp_opt.control.policy import Policy
from psp_opt.control.recovery_horizon import RecoveryHorizon
from psp_opt.control.robust_types import (
    DEFAULT_OPTIONS,
    Command,
    ControllerEvent,
    ControllerOptions,
    ControllerState,
)
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.contact import Mode
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import time_to_position
from psp_opt.plan import Plan

__all__ = [
    "DEFAULT_OPTIONS",
    "RETRY_S",
    "ActiveRecovery",
    "Command",
    "ControllerEvent",
    "ControllerOptions",
    "ControllerState",
    "LiveStep",
    "RobustController",
]


class RobustController(FirstStage, FootPlacement, RecoveryHorizon):
    """See the module docstring."""

    def __init__(self, plan: Plan, options: ControllerOptions = DEFAULT_OPTIONS):
        self.nom = plan
        self.opt = options
        self.robot = plan.robot
        self.m = plan.robot.mass_kg
        self.g = plan.robot.gravity_mps2
        self.terrain = plan.terrain
        n = len(plan.steps)
        base = options.base if options.base is not None else table_one_parameters()
        share_robot = replace(
            plan.robot,
            flywheel_torque_max_nm=options.torque_share * plan.robot.flywheel_torque_max_nm,
        )
        self.base = scaled_to_robot(base, share_robot)
        self.eps = self.base.epsilon
        # the plan's dual-support phases: half (guard - start) and duration
        self.half = [0.1] * (n - 1)
        self.ds_plan: list[float | None] = [None] * (n - 1)
        for mode, ta, tb, ks in plan.modes:
            if mode == Mode.DUAL and len(ks) == 2 and ks[1] == ks[0] + 1 and ks[0] < n - 1:
                k = ks[0]
                tt = plan.steps[k].transition_time_s
                if math.isfinite(tt) and ta < tt < tb:
                    self.half[k] = tt - ta
                    self.ds_plan[k] = tb - ta
        self.normals = [b.normal_W for b in self.terrain.blocks]
        self.steps: list[LiveStep] = []
        for st in plan.steps:
            e, nn = heading_frame(st.heading_rad)
            s_tr = None if math.isnan(st.transition_time_s) else float(e @ st.transition_com_W[:2])
            self.steps.append(
                LiveStep(st, st.foot_W.copy(), st.block_index, st.surface, st.omega, e, nn, s_tr)
            )
        for k in range(n - 1):
            self.steps[k].s_ds = self.ds_start_position(k)
        for st in self.steps:  # the plan's; a loop that reports transitions updates them
            st.lateral_offset = st.plan.lateral_apex_offset_m
        self.events: list[dict] = []
        self.clipped_run = 0
        self.recovery: ActiveRecovery | None = None
        self._k = -1
        self._bl_s: BoundaryLayerController | None = None
        self._bl_l: BoundaryLayerController | None = None
        self._lat: tuple[Policy, float, float] | None = None
        self._new: list[ControllerEvent] = []
        self.push_felt_s = -math.inf
        """Last time (s) a re-solve found a push still acting (``push_acceleration_mps2``)."""

    # ---- the live walk's orbits --------------------------------------------------------
    def frame_state(self, st: LiveStep, p, v) -> tuple[float, float, float, float]:
        """(s, sd, l, ld): CoM position (m) and velocity (m/s) along step ``st``'s heading
        and its left normal; ``p``, ``v`` (>= 2,) world frame."""
        return (
            float(st.e @ p[:2]),
            float(st.e @ v[:2]),
            float(st.n @ p[:2]),
            float(st.n @ v[:2]),
        )

    def sigma_sag(self, st: LiveStep, s: float, sd: float) -> float:
        """Sagittal manifold value (m^4/s^2) of (s, sd) w.r.t. the orbit ``st`` steers to."""
        vv = st.apex_velocity_mps
        w = st.omega
        return vv * vv / (w * w) * (sd * sd - vv * vv - w * w * (s - st.s_f) ** 2)

    def ds_start_position(self, k: int) -> float:
        """Sagittal position ``half`` seconds before the guard on step k's nominal orbit."""
        st = self.steps[k]
        v, w = st.plan.apex_velocity_mps, st.omega
        x = st.s_trans - st.s_f
        sd = math.sqrt(v * v + (w * x) ** 2)
        h = self.half[k]
        return st.s_f + x * math.cosh(w * h) - sd / w * math.sinh(w * h)

    def speed_at_guard(self, st: LiveStep, s: float, sd: float) -> float:
        """Speed at the transition of the unforced continuation from (s, sd) (energy)."""
        w = st.omega
        return math.sqrt(
            max(sd * sd + w * w * ((st.s_trans - st.s_f) ** 2 - (s - st.s_f) ** 2), 0.0)
        )

    def transition_position(self, k: int) -> float | None:
        """Closed-form intersection of the orbits of steps k and k+1 (frame of step k)."""
        a = self.steps[k]
        if k + 1 >= len(self.steps):
            return None
        b = self.steps[k + 1]
        fa, fb = a.s_f, float(a.e @ b.foot[:2])
        wa, wb = a.omega, b.omega
        ea, eb = a.plan.apex_velocity_mps**2, b.plan.orbital_energy
        # ea + wa^2 (x - fa)^2 = eb + wb^2 (x - fb)^2
        qa = wa * wa - wb * wb
        qb = -2 * wa * wa * fa + 2 * wb * wb * fb
        qc = wa * wa * fa * fa - wb * wb * fb * fb + ea - eb
        if abs(qa) < 1e-12:
            roots = [-qc / qb]
        else:
            disc = qb * qb - 4 * qa * qc
            if disc < 0:
                raise InfeasiblePlanError(
                    "the orbits of the re-placed feet do not meet",
                    constraint="orbit_intersection",
                    step=k + 1,
                )
            roots = [(-qb + sg * math.sqrt(disc)) / (2 * qa) for sg in (1.0, -1.0)]
        between = [x for x in roots if fa - 1e-9 <= x <= fb + 1e-9]
        if not between:
            raise InfeasiblePlanError(
                "the orbits of the re-placed feet do not meet between the feet",
                constraint="orbit_intersection",
                step=k + 1,
            )
        return between[0]

    # ---- the one interface -------------------------------------------------------------
    def update(self, state: ControllerState) -> Command:
        """Controls of this period and the second stage's decisions (see the module doc)."""
        k = int(state.step)
        if not 0 <= k < len(self.steps):
            raise InvalidParameterError(f"stance step {k} is not a step of the plan")
        st = self.steps[k]
        p, v = np.asarray(state.com_W, float), np.asarray(state.com_velocity_W, float)
        if not math.isfinite(st.start_s):  # a loop that does not set it (Drake)
            st.start_s = float(st.e @ p[:2])
        if k != self._k:
            self._begin_stance(k)
        s, sd, l, ld = self.frame_state(st, p, v)
        # the horizon's pivot shift, over its window only (up to the dual support's start)
        shift = self.pivot_shift_at(k, state.t_s)
        ws = st.omega
        ts, tl = self.m * self.g * float(st.e @ shift), -self.m * self.g * float(st.n @ shift)
        if self._bl_s is not None and st.recovery_dp:
            ws, ts = self._bl_s(s, sd)
        if self._bl_l is not None and st.recovery_dp and tl == 0.0:
            _, l0, l1 = self._lat
            d = 1.0 if l1 > l0 else -1.0
            if d * (l - l0) >= 0.0 and d * (l1 - l) > 0.0 and d * ld > 0:
                _, tl = self._bl_l(l, ld)
        if self.opt.replacement and st.s_trans is not None:
            self._second_stage(state, k, p, v, s, sd)
        nxt = self.steps[k + 1] if k + 1 < len(self.steps) else None
        rec = self.recovery is not None and self.recovery.stance == k
        foot = None
        if nxt is not None:
            foot = (nxt.recovery_foot if nxt.recovery_foot is not None else nxt.foot).copy()
        events, self._new = tuple(self._new), []
        return Command(
            k,
            float(ws),
            float(ts),
            float(tl),
            self.sigma_sag(st, s, sd),
            rec,
            foot,
            float(self.recovery.plan.switch_times_s[0]) if rec else math.nan,
            events,
        )

    def touchdown(self, k1: int, foot_W, com_W, com_velocity_W, t_s: float) -> None:
        """Step ``k1``'s foot landed at ``foot_W`` (a loop that measures contact, e.g. Drake).

        The live walk takes the measured foothold (its block, the CoM surface through the
        switch point for a re-placed step, omega); a recovery horizon in progress is re-solved
        from this state for what is left of it. ``com_W``, ``com_velocity_W``: (3,) CoM state.
        """
        if not 0 < k1 < len(self.steps):
            raise InvalidParameterError(f"touchdown step {k1} is not a step after the first")
        nxt = self.steps[k1]
        foot = np.asarray(foot_W, float).copy()
        block = self.terrain.block_index_at(foot[0], foot[1])
        P, V = np.asarray(com_W, float), np.asarray(com_velocity_W, float)
        if nxt.recovery_foot is not None:
            nxt.recovery_foot = foot
            nxt.recovery_block = nxt.block if block is None else int(block)
            self._switch_recovery(k1 - 1, P, V, t_s)
            return
        nxt.foot, nxt.block = foot, nxt.block if block is None else int(block)
        h = nxt.surface.apex_height(nxt.foot)
        if self.robot.leg_length_min_m < h < self.robot.leg_length_max_m:
            nxt.omega = math.sqrt(self.g / h)

    def _event(self, t: float, step: int, kind: str, **detail) -> None:
        ev = ControllerEvent(float(t), int(step), kind, detail)
        self._new.append(ev)
        self.events.append(ev.to_dict())

    def _second_stage(self, state: ControllerState, k: int, p, v, s: float, sd: float) -> None:
        rec = self.recovery
        if rec is not None and rec.stance == k:
            since = state.t_s - rec.t_solved
            if since < 0.01:
                return
            # a horizon kept after a failed re-solve is tried again every RETRY_S: the state
            # moves on (a push may still be acting) and a new horizon may fit
            if self._on_prediction(rec, state.t_s, p, v) and not (rec.stale and since >= RETRY_S):
                return
            if rec.stale and since < self.opt.stale_retry_s:
                return
            if not rec.stale and self._push_acting(rec, state.t_s, v):
                self.push_felt_s = state.t_s
            self._plan_recovery(state, k, p, v, "replanned")
            return
        if k + 1 >= len(self.steps) or self.steps[k + 1].replaced:
            return
        st = self.steps[k]
        sag = self._bl_s.policy if self._bl_s is not None else None
        # moving backwards the CoM never reaches the transition (sigma, an energy, does not
        # see the direction: a reversed apex speed is on the same orbit)
        outside = sd <= 0.0 and st.apex_velocity_mps > 0.0
        if not outside and sag is not None and abs(self.sigma_sag(st, s, sd)) > self.eps:
            ok, v_ds = self.predict(sag, s, sd)
            outside = not ok or abs(self.sigma_sag(st, sag.stages_m[-1], v_ds)) > self.eps
            if outside and ok and self.opt.sagittal_recovery_mps > 0.0:
                x_t = st.s_trans - st.s_f
                v_plan = math.sqrt(st.apex_velocity_mps**2 + (st.omega * x_t) ** 2)
                v_t = self.speed_at_guard(st, sag.stages_m[-1], v_ds)
                outside = abs(v_t - v_plan) > self.opt.sagittal_recovery_mps
        if not outside and not self._lateral_outside(k, p, v, s, sd):
            return
        self._event(state.t_s, k, "outside_R", sigma=self.sigma_sag(st, s, sd))
        self._plan_recovery(state, k, p, v, "recovery")

    def _push_acting(self, rec: ActiveRecovery, t: float, v) -> bool:
        """The CoM velocity ``v`` left horizon ``rec``'s prediction faster than
        ``push_acceleration_mps2`` since it was solved: an external force still acts."""
        a_push = self.opt.push_acceleration_mps2
        since = t - rec.t_solved
        if not 0.0 < a_push < math.inf or since <= 0.0:
            return False
        _, vv = self._predict(rec.stance, rec.t_solved, rec.com_W, rec.com_velocity_W, t)
        return float(np.linalg.norm(np.asarray(v, float)[:2] - vv)) > a_push * since

    def _lateral_outside(self, k: int, p, v, s: float, sd: float) -> bool:
        """The lateral capture point predicted at the switch is off the planned one."""
        st, pl = self.steps[k], self.nom.steps[k]
        if not np.all(np.isfinite(pl.transition_com_W)) or sd <= 0.0:
            return False
        tau = time_to_position(s, sd, st.s_trans, st.s_f, st.omega)
        if not math.isfinite(tau):
            return True
        w = st.omega
        x = float(st.n @ p[:2]) - st.l_f
        xl = x * math.cosh(w * tau) + float(st.n @ v[:2]) / w * math.sinh(w * tau)
        xd = x * w * math.sinh(w * tau) + float(st.n @ v[:2]) * math.cosh(w * tau)
        n_pl = st.n
        ref = float(n_pl @ (pl.transition_com_W[:2] - pl.foot_W[:2]))
        ref += float(n_pl @ pl.transition_com_velocity_W[:2]) / pl.omega
        err = abs(xl + xd / w - ref)
        if tau > self.opt.lateral_prediction_max_s:
            err *= math.exp(-w * (tau - self.opt.lateral_prediction_max_s))
        return err > self.opt.lateral_recovery_m

    def _apex_omega(self, k1: int) -> float:
        """Omega (1/s) of step k1 on its foot; its apex height must be a leg length."""
        st = self.steps[k1]
        h = st.surface.apex_height(st.foot)
        r = self.robot
        if not r.leg_length_min_m < h < r.leg_length_max_m:
            raise InfeasiblePlanError(
                f"the re-placed foot puts the apex {h:.3f} m below the CoM surface",
                constraint="apex_height",
                step=k1,
            )
        return math.sqrt(self.g / h)
