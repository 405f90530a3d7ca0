"""The robust controller of paper Section IV as one object, for both closed loops.

:class:`RobustController` owns the live, re-planned walk (one :class:`_Step` per plan step:
foothold, block, CoM surface, omega, transition and dual-support positions), the per-step
sagittal and lateral DP policies, the boundary layer (Eq. 14), the recoverability test R(eps)
and the second stage (foot re-placement and re-planning). The reduced-order integrator of
:mod:`psp_opt.control.closed_loop` and the Drake whole-body controller call it through
:meth:`RobustController.update` (one :class:`ControllerState` in, one :class:`Command` out,
every control period) and :meth:`RobustController.switch` (the foothold of the next step,
final at the transition). Decisions and failures are :class:`ControllerEvent` items, logged in
both loops' outputs; nothing is substituted silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from psp_opt.control.boundary_layer import BoundaryLayerController
from psp_opt.control.dp import DPParameters, scaled_to_robot, stage_transition, table_one_parameters
from psp_opt.control.policy import Policy, build_policy
from psp_opt.control.replacement import foot_replacement, n_step_replacement
from psp_opt.control.stepping import (
    RecoveryPlan,
    RecoveryProblem,
    StepTarget,
    rejoining_surface,
    solve_recovery,
)
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import CoMSurface, time_to_position
from psp_opt.plan import Plan, PlanStep
from psp_opt.planning.lateral import clamp_step_width, lateral_apex_offset, lateral_foot
from psp_opt.planning.transition import time_to_apex
from psp_opt.validation import finite, positive


@dataclass(frozen=True)
class ControllerOptions:
    """Tuning of :func:`simulate_plan_closed_loop`.

    Attributes:
        control_period_s: policy lookup period (s).
        torque_share: share of the robot's flywheel limit given to the DP's own torque
            range (the rest covers the moment omega modulation costs at fixed height).
        omega_span: half-width of the DP's omega range around each step's omega (1/s).
        replacement: enable the second stage (foot re-placement).
        lateral_dp: enable the lateral DP policies (else tau_x = 0; the lateral rule alone).
        lateral_targeting: two-step lateral apex targeting (restores the planned lateral
            quasi-limit cycle); False: the planner's one-step rule (zero lateral velocity at
            the next apex).
        lateral_tolerance_m: the lateral rule moves a planned foot only when its foot
            differs from the planned one by more than this (m), the step is re-placed, or
            the previous foot was moved.
        max_recovery_steps: largest number of consecutive steps whose re-placed foot may be
            clipped by a limit before the push counts as unrecoverable (Eq. 16 fallback).
        recovery_steps: horizon N of the terrain-aware re-placement
            (:mod:`psp_opt.control.stepping`): the walk is back on its planned orbit N steps
            after the push.
        lateral_recovery_m: the state also counts as outside R when the lateral capture point
            predicted at the next switch is this far from the planned one (m).
        lateral_prediction_max_s: ... with the error's growth counted over at most this time
            (s): a loop that tracks the plan (Drake's QP) corrects small lateral errors itself,
            so that their free-pendulum growth until a distant switch (up to 12x before a
            stop) overstates them.
        sagittal_recovery_mps: with a value > 0, a state outside R sagittally counts only when
            the speed it reaches the transition with is this far from the plan's (m/s): a
            whole-body loop tracks the plan with errors that leave the thin bundle B(eps).
        recovery_half_ds_s: half duration of the dual-support phases of a recovery horizon (s)
            (their retiming is limited to +- half of it).
        recovery_torque_share: share of the flywheel limit the horizon may use as a pivot
            shift in single support (the DP is off on recovery stances).
        replan_position_m, replan_velocity_mps: the horizon is re-solved when the CoM is
            this far (m, m/s) from where its first stance predicts it.
        retime_dual_support: pick the duration of a perturbed dual-support phase by the
            least flywheel moment (else ``tau_guard + half`` plus the plan's stretch).
        stop_distance_m: the final stop ends this close to its foot (m).
        stop_speed_tolerance_mps: the run fails (``final_stop``) if the CoM arrives there
            faster than its capture orbit ``w |s - s_f|`` by more than this (m/s).
        base: DP parameters moved to each step (default: Table I).
    """

    control_period_s: float = 0.002
    torque_share: float = 0.5
    omega_span: float = 0.15
    replacement: bool = True
    lateral_dp: bool = True
    lateral_targeting: bool = True
    lateral_tolerance_m: float = 0.01
    max_recovery_steps: int = 3
    recovery_steps: int = 3
    lateral_recovery_m: float = 0.03
    lateral_prediction_max_s: float = math.inf
    sagittal_recovery_mps: float = 0.0
    recovery_half_ds_s: float = 0.1
    recovery_torque_share: float = 0.6
    replan_position_m: float = 0.005
    replan_velocity_mps: float = 0.02
    retime_dual_support: bool = True
    stop_distance_m: float = 0.02
    stop_speed_tolerance_mps: float = 0.1
    base: DPParameters | None = None

    def __post_init__(self) -> None:
        positive("control_period_s", self.control_period_s)
        if self.control_period_s > 0.05:
            raise InvalidParameterError(
                f"control_period_s must be <= 0.05 s, got {self.control_period_s}"
            )
        if not 0.0 < self.torque_share <= 1.0:
            raise InvalidParameterError(f"torque_share must be in (0, 1], got {self.torque_share}")
        for name in ("omega_span", "lateral_tolerance_m"):
            if finite(name, getattr(self, name)) < 0.0:
                raise InvalidParameterError(f"{name} must be >= 0")
        positive("stop_distance_m", self.stop_distance_m)
        if int(self.max_recovery_steps) != self.max_recovery_steps or self.max_recovery_steps < 1:
            raise InvalidParameterError("max_recovery_steps must be an integer >= 1")


DEFAULT_OPTIONS = ControllerOptions()
"""The default :class:`ControllerOptions`."""


@dataclass(frozen=True, eq=False)
class ControllerState:
    """What the controller is told every control period.

    Attributes:
        t_s: time (s).
        step: plan index of the stance step (single support).
        com_W, com_velocity_W: (3,) CoM position (m) and velocity (m/s), world frame.
        swing_liftoff_s: time the swinging foot (of step ``step + 1``) lifted off (s).
    """

    t_s: float
    step: int
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    swing_liftoff_s: float = -math.inf


@dataclass(frozen=True)
class ControllerEvent:
    """A decision or a failure of the controller.

    Attributes:
        t_s: time (s).
        step: plan step the event is about.
        kind: ``outside_R`` (the state left the recoverability bundle), ``recovery`` (a
            horizon of footholds and switch times was planned), ``replanned`` (re-solved from
            a new state), ``replaced`` / ``lateral_rule`` (a foothold moved at a switch),
            ``no_recovery`` (no admissible horizon: ``detail["constraint"]`` names the most
            violated constraint), ``fallback`` (Eq. 16 and the lateral rule used instead).
        detail: JSON-ready numbers of the decision.
    """

    t_s: float
    step: int
    kind: str
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """``{"t", "step", "kind", **detail}`` (the psp-plan/1 ``recovery`` entries)."""
        return {"t": float(self.t_s), "step": int(self.step), "kind": self.kind, **self.detail}


@dataclass(frozen=True, eq=False)
class Command:
    """The controller's output for one control period.

    Attributes:
        step: stance step.
        omega: commanded phase-space slope (1/s) of the sagittal pendulum.
        tau_sagittal_nm, tau_lateral_nm: flywheel moments (N m, paper sign convention:
            ``tau_y`` along the heading's lateral axis, ``tau_x`` along the heading).
        sigma: sagittal manifold value w.r.t. the orbit steered to (m^4/s^2).
        recovering: a re-placement horizon is being executed.
        next_foothold_W: (3,) foothold of step ``step + 1`` decided so far (m).
        next_switch_time_s: planned time of the next switch (s); NaN when position-driven.
        events: the events of this period.
    """

    step: int
    omega: float
    tau_sagittal_nm: float
    tau_lateral_nm: float
    sigma: float
    recovering: bool
    next_foothold_W: np.ndarray | None
    next_switch_time_s: float
    events: tuple[ControllerEvent, ...] = ()


@dataclass
class _Recovery:
    """The horizon being executed: from stance ``stance`` to the terminal step ``end``."""

    stance: int
    end: int
    t_solved: float
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    plan: RecoveryPlan
    t_shift_s: float = -math.inf  # the pivot shift acts from here (the swing's lift-off)
    stale: bool = False  # a re-solve failed: followed from the state then, retried regularly


RETRY_S = 0.05
"""A horizon kept after a failed re-solve is re-solved again after this long (s)."""


@dataclass
class _Step:
    """Mutable working copy of one step during the run."""

    plan: PlanStep
    foot: np.ndarray
    block: int
    surface: CoMSurface
    omega: float
    e: np.ndarray
    n: np.ndarray
    s_trans: float | None  # sagittal transition position (None: final step)
    s_ds: float | None = None  # sagittal position where the next dual support starts
    start_s: float = math.nan
    binding: list[str] = field(default_factory=list)
    replaced: bool = False
    moved: bool = False
    t_start: float = math.nan
    t_end: float = math.nan
    t_guard: float = math.nan
    trans_p: np.ndarray | None = None
    trans_v: np.ndarray | None = None
    lateral_offset: float = 0.0
    target_apex_mps: float | None = None  # recovery orbit's apex velocity (None: the plan's)
    recovery_foot: np.ndarray | None = None  # foothold decided by the second stage
    recovery_block: int | None = None
    recovery_dp: bool = True  # the DP first stage may act (off on non-terminal recovery steps)
    recovery_timing: bool = False  # the dual support after this step keeps the horizon's timing
    approach: float = 1.0  # direction of the CoM along e at the next switch (-1: a step back)

    @property
    def apex_velocity_mps(self) -> float:
        """Apex velocity the first stage steers to (m/s)."""
        return self.plan.apex_velocity_mps if self.target_apex_mps is None else self.target_apex_mps

    @property
    def s_f(self) -> float:
        return float(self.e @ self.foot[:2])

    @property
    def l_f(self) -> float:
        return float(self.n @ self.foot[:2])


@lru_cache(maxsize=512)
def _cached_policy(params: DPParameters) -> Policy:
    return build_policy(params)


def _r(x: float) -> float:
    """Round for cache keys (1e-9 m, 1e-9 1/s)."""
    return round(float(x), 9)


def _heading(th: float) -> tuple[np.ndarray, np.ndarray]:
    return heading_frame(th)


def _lateral_chain(l, ld, feet, omegas, durations) -> tuple[float, float]:
    """Lateral offset from the last foot and lateral velocity after a chain of stances.

    From lateral state (l, ld) (m, m/s), the lateral pendulum about ``feet[j]`` with
    ``omegas[j]`` for ``durations[j]`` s, in turn.
    """
    for u, w, d in zip(feet, omegas, durations, strict=True):
        x = l - u
        ch, sh = math.cosh(w * d), math.sinh(w * d)
        l, ld = u + x * ch + ld / w * sh, w * x * sh + ld * ch
    return l - feet[-1], ld


def _chain_timing(P, V, e, feet, omegas, speeds, offsets) -> list[float]:
    """Durations (s) of the stances of a chain of steps, the last one up to its apex.

    The first stance runs from the transition state (P, V) (frame ``e``); the others from
    their transition ``offsets[j-1]`` past the previous foot on the previous nominal orbit
    (apex speed ``speeds[j-1]``); each non-last stance ends at its guard ``offsets[j]``
    past its foot. ``feet`` (3,) each; headings taken as ``e`` throughout.
    """
    out = []
    s0, sd0 = float(e @ (P[:2] - feet[0][:2])), float(e @ V[:2])
    last = len(feet) - 1
    for j in range(len(feet)):
        w, v = omegas[j], speeds[j]
        t_apex = time_to_apex(s0, sd0, w, v * v)
        if j == last:
            out.append(t_apex)
            break
        x_tr = offsets[j]
        out.append(t_apex + math.asinh(w * x_tr / v) / w)
        s0 = x_tr - float(e @ (feet[j + 1][:2] - feet[j][:2]))
        sd0 = math.sqrt(v * v + (w * x_tr) ** 2)
    return out


class RobustController:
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
            if mode == "dual" and len(ks) == 2 and ks[1] == ks[0] + 1 and ks[0] < n - 1:
                k = ks[0]
                tt = plan.steps[k].transition_time_s
                if math.isfinite(tt) and ta < tt < tb:
                    self.half[k] = tt - ta
                    self.ds_plan[k] = tb - ta
        self.normals = [b.normal_W for b in self.terrain.blocks]
        self.steps: list[_Step] = []
        for st in plan.steps:
            e, nn = _heading(st.heading_rad)
            s_tr = None if math.isnan(st.transition_time_s) else float(e @ st.transition_com_W[:2])
            self.steps.append(
                _Step(st, st.foot_W.copy(), st.block_index, st.surface, st.omega, e, nn, s_tr)
            )
        for k in range(n - 1):
            self.steps[k].s_ds = self.ds_start_position(k)
        for st in self.steps:  # the plan's; a loop that reports transitions updates them
            st.lateral_offset = st.plan.lateral_apex_offset_m
        self.events: list[dict] = []
        self.clipped_run = 0
        self.recovery: _Recovery | None = None
        self._k = -1
        self._bl_s: BoundaryLayerController | None = None
        self._bl_l: BoundaryLayerController | None = None
        self._lat: tuple[Policy, float, float] | None = None
        self._new: list[ControllerEvent] = []

    # ---- policies -------------------------------------------------------------------
    def sagittal_policy(self, k: int) -> Policy | None:
        st = self.steps[k]
        if st.s_trans is None or st.apex_velocity_mps <= 0.0 or not st.recovery_dp:
            return None
        w = st.omega
        lo = max(w - self.opt.omega_span, 1e-3)
        res = (
            self.base.control_resolution
            if self.opt.omega_span > 0
            else (1, self.base.control_resolution[1])
        )
        params = replace(
            self.base,
            axis="sagittal",
            foot_m=_r(st.s_f),
            omega_ref=_r(w),
            omega_range=(_r(lo), _r(w + self.opt.omega_span)),
            apex_velocity_mps=_r(st.apex_velocity_mps),
            stage_start_m=_r(st.start_s),
            stage_stop_m=_r(st.s_ds),
            control_resolution=res,
        )
        if params.stage_stop_m - params.stage_start_m < 2 * params.stage_step_m:
            return None
        return _cached_policy(params)

    def lateral_policy(self, k: int) -> tuple[Policy, float, float] | None:
        st = self.steps[k]
        if not self.opt.lateral_dp or not st.recovery_dp or st.target_apex_mps is not None:
            return None
        off = st.lateral_offset
        if st.s_trans is None or abs(off) < 1e-3:
            return None
        w, v = st.omega, st.plan.apex_velocity_mps
        sgn = 1.0 if off > 0 else -1.0
        start = st.l_f + sgn * math.sqrt(off * off + (0.05 / w) ** 2)
        t2 = math.asinh(w * (st.s_ds - st.s_f) / v) / w
        stop = st.l_f + off * math.cosh(w * t2)
        if sgn * (stop - start) < 0.01:
            return None
        c_sag = v * v / (w * w)
        params = replace(
            self.base,
            axis="lateral",
            foot_m=_r(st.l_f),
            omega_ref=_r(w),
            omega_range=(_r(w), _r(w)),
            control_resolution=(1, self.base.control_resolution[1]),
            apex_offset_m=_r(off),
            apex_velocity_mps=_r(v),
            stage_start_m=_r(start),
            stage_stop_m=_r(stop),
            stage_step_m=0.002,
            state_min_mps=0.01,
            state_max_mps=1.2,
            state_step_mps=0.01,
            beta=self.base.beta * (c_sag / (off * off)) ** 2,
            epsilon=self.eps * (off * off) / c_sag,
        )
        return _cached_policy(params), start, stop

    # ---- helpers --------------------------------------------------------------------
    def frame_state(self, st: _Step, p, v):
        return (
            float(st.e @ p[:2]),
            float(st.e @ v[:2]),
            float(st.n @ p[:2]),
            float(st.n @ v[:2]),
        )

    def sigma_sag(self, st: _Step, s: float, sd: float) -> float:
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

    def speed_at_guard(self, st: _Step, s: float, sd: float) -> float:
        """Speed at the transition of the unforced continuation from (s, sd) (energy)."""
        w = st.omega
        return math.sqrt(
            max(sd * sd + w * w * ((st.s_trans - st.s_f) ** 2 - (s - st.s_f) ** 2), 0.0)
        )

    def predict(self, pol: Policy, s: float, sd: float) -> tuple[bool, float]:
        """(completes, speed at the policy's last stage) under the raw policy (exact)."""
        p = pol.parameters
        qs = pol.stages_m
        pts = [s, *qs[qs > s + 1e-9].tolist()]
        v = sd
        for i in range(len(pts) - 1):
            w, t = pol(pts[i], v)
            v1, ok = stage_transition(pts[i], pts[i + 1], v, w, p.pivot(t))
            if not bool(ok):
                return False, math.nan
            v = float(v1)
        return True, v

    # ---- second stage ---------------------------------------------------------------
    def lateral_targeting(self, k1: int, P, V) -> float | None:
        """Lateral apex targeting for step k1 from its transition state (P, V).

        Feet k1 and k1+1 are solved for so that at the sagittal apex of step k1+2 (with its
        foot where the plan put it) the lateral state is the one the same pendulum model
        gives for the plan's own transition state and feet: the planned lateral path and
        quasi-limit cycle in three steps. With only one apex step left it targets the apex
        of step k1+1 (cycle only). Returns foot k1's lateral coordinate (frame of k1), or
        None when the model does not apply (the final stop comes next).
        """
        n = len(self.steps)
        if not self.opt.lateral_targeting or k1 < 1 or k1 + 1 > n - 2:
            return None
        horizon = 3 if k1 + 2 <= n - 2 else 2
        idx = list(range(k1, k1 + horizon))
        nom = self.nom.steps
        P_nom = nom[k1 - 1].transition_com_W
        V_nom = nom[k1 - 1].transition_com_velocity_W
        if np.isnan(P_nom).any() or any(np.isnan(nom[j].transition_com_W).any() for j in idx):
            return None
        a = self.steps[k1]
        e, nrm = a.e, a.n
        h_a = a.surface.apex_height(a.foot)
        if not h_a > 0.0:
            return None
        speeds = [nom[j].apex_velocity_mps for j in idx]
        offsets = [
            float(self.steps[j].e @ (nom[j].transition_com_W[:2] - nom[j].foot_W[:2])) for j in idx
        ]
        feet_nom = [nom[j].foot_W for j in idx]
        feet_act = [a.foot] + [self.steps[j].foot for j in idx[1:]]
        w_nom = [nom[j].omega for j in idx]
        w_act = [math.sqrt(self.g / h_a)] + [self.steps[j].omega for j in idx[1:]]
        try:
            d_nom = _chain_timing(P_nom, V_nom, e, feet_nom, w_nom, speeds, offsets)
            d_act = _chain_timing(P, V, e, feet_act, w_act, speeds, offsets)
        except (ValueError, OverflowError, ZeroDivisionError):
            return None
        if not all(math.isfinite(x) and x > 0.0 for x in d_nom + d_act):
            return None
        u_nom = [float(nrm @ f[:2]) for f in feet_nom]
        target = np.array(
            _lateral_chain(float(nrm @ P_nom[:2]), float(nrm @ V_nom[:2]), u_nom, w_nom, d_nom)
        )
        l0, ld0 = float(nrm @ P[:2]), float(nrm @ V[:2])

        def f(u1, u2):
            u = [u1, u2, *u_nom[2:]]
            return np.array(_lateral_chain(l0, ld0, u, w_act, d_act))

        f0 = f(u_nom[0], u_nom[1])
        J = np.column_stack([f(u_nom[0] + 1.0, u_nom[1]) - f0, f(u_nom[0], u_nom[1] + 1.0) - f0])
        if abs(np.linalg.det(J)) < 1e-9:
            return None
        du = np.linalg.solve(J, target - f0)
        return u_nom[0] + float(du[0])

    def place_lateral(self, k1: int, P, V, binding: list[str]) -> float:
        """Lateral rule for step k1 at transition state (P, V): lateral coordinate (m)."""
        nxt, prev = self.steps[k1], self.steps[k1 - 1]
        l_f = self.lateral_targeting(k1, P, V)
        if l_f is None:
            s0 = float(nxt.e @ (P[:2] - nxt.foot[:2]))
            T = time_to_apex(s0, float(nxt.e @ V[:2]), nxt.omega, nxt.plan.orbital_energy)
            if not T > 1e-3:  # past the apex already (a landing held back): the capture point
                T = math.inf
            l_f = lateral_foot(float(nxt.n @ P[:2]), float(nxt.n @ V[:2]), nxt.omega, T)
        r = self.robot
        l_f, lim = clamp_step_width(
            l_f,
            float(nxt.n @ prev.foot[:2]),
            nxt.plan.stance,
            r.step_width_min_m,
            r.step_width_max_m,
        )
        binding.extend(lim)
        return l_f

    def plan_replacement(self, k, t, s, sd, ok, v_t, sig_t):
        """Second stage at detection time: decide and pre-place foot k+1 (final at switch)."""
        st, nxt = self.steps[k], self.steps[k + 1]
        if not ok:
            raise InfeasiblePlanError(
                f"after the push the CoM turns back before the transition of step {k} "
                f"(no forward recovery by stepping)",
                constraint="orbit",
                step=k,
            )
        width = abs(nxt.l_f - float(nxt.n @ st.foot[:2]))
        lim = self.robot.step_length_max_m
        lim_s = math.sqrt(max(lim * lim - width * width, 1e-6))
        remaining = len(self.steps) - 1 - k
        if nxt.plan.apex_velocity_mps > 0.0:
            feet = n_step_replacement(
                st.s_trans,
                v_t,
                nxt.plan.apex_velocity_mps,
                nxt.omega,
                float(nxt.e @ st.foot[:2]),
                lim_s,
                min(self.opt.max_recovery_steps, remaining),
            )
        else:
            feet = [foot_replacement(st.s_trans, v_t, 0.0, nxt.omega)]
            if feet[0] - float(nxt.e @ st.foot[:2]) > lim_s:
                raise InfeasiblePlanError(
                    f"the final stop needs a step of {feet[0] - float(nxt.e @ st.foot[:2]):.3f} m "
                    f"> step_length_max {lim} m",
                    constraint="step_length_max",
                    step=k + 1,
                )
        nxt.replaced = True
        self.events.append(
            {
                "t": t,
                "step": k,
                "kind": "outside_R",
                "sigma": self.sigma_sag(st, s, sd),
                "predicted_transition_sigma": sig_t,
                "predicted_transition_speed": v_t,
                "n_step_feet_sagittal": feet,
            }
        )

    def switch(self, k: int, P, V, t) -> bool:
        """Finalise step k+1 at the (virtual) transition state; True if its foot moved."""
        cur, nxt = self.steps[k], self.steps[k + 1]
        if nxt.recovery_foot is not None:
            return self._switch_recovery(k, P, V, t)
        binding: list[str] = []
        old_foot = nxt.foot.copy()
        s_new = float(nxt.e @ nxt.foot[:2])
        if nxt.replaced:
            s_t, sd_t = float(nxt.e @ P[:2]), float(nxt.e @ V[:2])
            s_new = self.sagittal_replacement(k, s_t, sd_t, binding)
        l_rule = self.place_lateral_at(k + 1, s_new, P, V, binding)
        l_new = nxt.l_f
        dl = abs(l_rule - nxt.l_f)
        if nxt.replaced or dl > self.opt.lateral_tolerance_m or (cur.moved and dl > 1e-4):
            l_new = l_rule
        else:
            binding = [b for b in binding if not b.startswith("step_width")]
        if nxt.replaced or l_new != nxt.l_f:
            self.set_foot(k + 1, s_new, l_new, binding)
        moved = float(np.max(np.abs(nxt.foot - old_foot)))
        # the planned surface is kept
        w_new = self._apex_omega(k + 1)
        r = self.robot
        if abs(w_new - nxt.omega) > 1e-9 or moved > 1e-9:
            nxt.omega = w_new if abs(w_new - nxt.plan.omega) > 1e-9 else nxt.plan.omega
            if nxt.s_trans is not None:
                nxt.s_trans = self.transition_position(k + 1)
                nxt.s_ds = self.ds_start_position(k + 1)
        dist = float(np.linalg.norm(nxt.foot[:2] - cur.foot[:2]))
        if dist > r.step_length_max_m + 1e-6:
            raise InfeasiblePlanError(
                f"step length {dist:.3f} m exceeds the {r.step_length_max_m} m limit",
                constraint="step_length_max",
                step=k + 1,
            )
        nxt.binding = binding
        if moved > 1e-9:
            nxt.moved = True
            clipped = any(
                b in ("step_length_max", "foothold_on_block", "step_width_max") for b in binding
            )
            self.clipped_run = self.clipped_run + 1 if clipped else 0
            self.events.append(
                {
                    "t": t,
                    "step": k + 1,
                    "kind": "replaced" if nxt.replaced else "lateral_rule",
                    "foot_before": old_foot.tolist(),
                    "foot_after": nxt.foot.tolist(),
                    "binding": list(binding),
                }
            )
            if self.clipped_run > self.opt.max_recovery_steps:
                raise InfeasiblePlanError(
                    f"{self.clipped_run} consecutive re-placed steps were clipped by "
                    f"{', '.join(binding)}: no recovery within the limits",
                    constraint=binding[0],
                    step=k + 1,
                )
        else:
            self.clipped_run = 0
        T = time_to_apex(
            float(nxt.e @ P[:2]) - nxt.s_f,
            float(nxt.e @ V[:2]),
            nxt.omega,
            nxt.plan.orbital_energy,
        )
        off, _ = lateral_apex_offset(
            float(nxt.n @ P[:2]), float(nxt.n @ V[:2]), nxt.l_f, nxt.omega, T
        )
        nxt.lateral_offset = off
        return moved > 1e-9

    def place_lateral_at(self, k1, s_new, P, V, binding):
        nxt = self.steps[k1]
        saved = nxt.foot.copy()
        xy = s_new * nxt.e + nxt.l_f * nxt.n
        nxt.foot = np.array([xy[0], xy[1], saved[2]])
        try:
            return self.place_lateral(k1, P, V, binding)
        finally:
            nxt.foot = saved

    def set_foot(self, k1: int, s_new: float, l_new: float, binding: list[str]) -> None:
        """Move foot k1 to heading-frame coords (s_new, l_new), clipped to its block."""
        st = self.steps[k1]
        base_xy = st.plan.foot_W[:2]
        xy = s_new * st.e + l_new * st.n
        block = self.terrain.blocks[st.block]
        margin = 0.03
        if not block.contains(xy[0], xy[1], margin):
            # clip along the segment from the planned foot (inside) to the wanted one
            lo, hi = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                q = base_xy + mid * (xy - base_xy)
                if block.contains(q[0], q[1], margin):
                    lo = mid
                else:
                    hi = mid
            xy = base_xy + lo * (xy - base_xy)
            binding.append("foothold_on_block")
        z = block.height_at(xy[0], xy[1])
        st.foot = np.array([xy[0], xy[1], z])

    def sagittal_replacement(self, k: int, s_t: float, sd_t: float, binding: list[str]) -> float:
        """Eq. (16) foot for step k+1 (sagittal coord in its frame), step-length clipped."""
        cur, nxt = self.steps[k], self.steps[k + 1]
        v_next = nxt.plan.apex_velocity_mps
        w = nxt.omega
        if sd_t < v_next:
            raise InfeasiblePlanError(
                f"transition speed {sd_t:.3f} m/s below the next apex velocity {v_next:.3f} m/s",
                constraint="apex_velocity",
                step=k + 1,
            )
        s_new = foot_replacement(s_t, sd_t, v_next, w)
        width = abs(nxt.l_f - float(nxt.n @ cur.foot[:2]))
        lim = self.robot.step_length_max_m
        lim_s = math.sqrt(max(lim * lim - width * width, 1e-6))
        s_prev = float(nxt.e @ cur.foot[:2])
        if s_new - s_prev > lim_s:
            s_new = s_prev + lim_s
            binding.append("step_length_max")
        return s_new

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
        ws, ts, tl = st.omega, 0.0, 0.0
        rec = self.recovery
        if (
            rec is not None
            and rec.stance == k
            and rec.plan.pivot_shifts_m is not None
            and state.t_s >= rec.t_shift_s - 1e-9
        ):
            r_s, r_l = rec.plan.pivot_shifts_m[0]
            ts, tl = self.m * self.g * r_s, -self.m * self.g * r_l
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

    def _begin_stance(self, k: int) -> None:
        self._k = k
        sag = self.sagittal_policy(k)
        self._lat = self.lateral_policy(k)
        self._bl_s = BoundaryLayerController(sag) if sag is not None else None
        self._bl_l = BoundaryLayerController(self._lat[0]) if self._lat is not None else None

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

    def _on_prediction(self, rec: _Recovery, t: float, p, v) -> bool:
        """True while the state is where the horizon's first stance predicts it."""
        pp, vv = self._predict(rec.stance, rec.t_solved, rec.com_W, rec.com_velocity_W, t)
        return bool(
            np.linalg.norm(pp - p[:2]) < self.opt.replan_position_m
            and np.linalg.norm(vv - v[:2]) < self.opt.replan_velocity_mps
        )

    def _predict(self, k: int, t0: float, p, v, t: float):
        """Horizontal (P, V) at ``t`` of stance k from (p, v) at ``t0`` under the horizon's
        pivot shift up to its dual-support start, unforced after it (closed form)."""
        st = self.steps[k]
        w, u = st.omega, st.foot[:2]
        shift = np.zeros(2)
        t_ds, t_on = math.inf, t0
        rec = self.recovery
        if rec is not None and rec.stance == k and rec.plan.pivot_shifts_m is not None:
            r_s, r_l = rec.plan.pivot_shifts_m[0]
            shift = r_s * st.e + r_l * st.n
            t_ds = float(rec.plan.switch_times_s[0]) - self.half[k]
            t_on = min(max(t0, rec.t_shift_s), t_ds)
        P, V = np.asarray(p[:2], float), np.asarray(v[:2], float)
        segments = (
            (u, min(t, t_on) - t0),
            (u + shift, min(t, t_ds) - max(t0, t_on)),
            (u, t - max(t0, t_ds)),
        )
        for piv, d in segments:
            if d <= 0.0:
                continue
            x = P - piv
            ch, sh = math.cosh(w * d), math.sinh(w * d)
            P, V = piv + x * ch + V / w * sh, x * w * sh + V * ch
        return P, V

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

    def _problem(
        self, state: ControllerState, k: int, end: int, p, v, half: float
    ) -> RecoveryProblem:
        nom = self.nom.steps
        targets = []
        for j in range(k + 1, end + 1):
            pj = nom[j]
            dur = pj.transition_time_s - nom[j - 1].transition_time_s
            st = self.steps[j]
            targets.append(
                StepTarget(
                    1.0 if pj.stance == "left" else -1.0,
                    pj.heading_rad,
                    pj.foot_W,
                    (st.surface.a, st.surface.b, st.surface.c),
                    float(dur) if math.isfinite(dur) else math.nan,
                    pj.block_index,
                )
            )
        last = nom[end]
        zeta = float(last.lateral_apex_offset_m) if last.apex_velocity_mps > 0.0 else 0.0
        cur = self.steps[k]
        r_max = (
            self.opt.recovery_torque_share * self.robot.flywheel_torque_max_nm / (self.m * self.g)
        )
        return RecoveryProblem(
            state.t_s,
            p,
            v,
            cur.foot,
            (cur.surface.a, cur.surface.b, cur.surface.c),
            cur.plan.heading_rad,
            state.swing_liftoff_s if math.isfinite(state.swing_liftoff_s) else state.t_s - 10.0,
            tuple(targets),
            float(last.apex_velocity_mps),
            zeta,
            half,
            state.t_s + half + 2.0 * self.opt.control_period_s,
            r_max,
            1.5 * half,
            tuple(self.terrain.blocks[cur.block].plane) if cur.block is not None else None,
            last.transition_com_W.copy() if end < len(nom) - 1 else None,
        )

    def _plan_recovery(self, state: ControllerState, k: int, p, v, kind: str) -> bool:
        """Solve the horizon from this state and apply it; False if none is admissible."""
        n = len(self.steps)
        end = self.recovery.end if self.recovery is not None else k + self.opt.recovery_steps
        end = min(max(end, k + 1), n - 1)
        guess = None
        old = self.recovery
        if old is not None and old.end == end and k >= old.stance:
            skip = k - old.stance
            guess = (old.plan.switch_times_s[skip:], old.plan.footholds_W[skip:])
        half = min(self.half[k], self.opt.recovery_half_ds_s)
        sol = solve_recovery(
            self._problem(state, k, end, p, v, half), self.robot, self.terrain, guess=guess
        )
        if not sol.feasible:
            # before giving up: one more step of horizon (outward pushes need a short step, a
            # wide one and one back), then shorter dual supports
            for h, e in ((half, end + 1), (0.5 * half, end), (0.5 * half, end + 1)):
                if e > n - 1:
                    continue
                alt = solve_recovery(self._problem(state, k, e, p, v, h), self.robot, self.terrain)
                if alt.feasible:
                    sol, end, half = alt, e, h
                    break
        if not sol.feasible and kind == "replanned" and old is not None and old.stance == k:
            # the state drifted off the horizon within its stance and no new one fits: keep
            # following the one solved before (re-solved again at the next touchdown)
            self._event(
                state.t_s,
                k + 1,
                "replan_failed",
                constraint=sol.worst_constraint,
                violations={a: float(b) for a, b in sol.violations.items()},
            )
            self.recovery = replace(
                old, t_solved=state.t_s, com_W=p.copy(), com_velocity_W=v.copy(), stale=True
            )
            return False
        if not sol.feasible:
            self._event(
                state.t_s,
                k + 1,
                "no_recovery",
                constraint=sol.worst_constraint,
                violations={a: float(b) for a, b in sol.violations.items()},
                solver=sol.status,
            )
            self.recovery = None
            self.steps[k].recovery_dp = True
            self.steps[k].approach = 1.0
            self._fallback(state, k, p, v)
            return False
        lift = state.swing_liftoff_s if math.isfinite(state.swing_liftoff_s) else state.t_s
        self.recovery = _Recovery(k, end, state.t_s, p.copy(), v.copy(), sol, lift)
        self._event(
            state.t_s,
            k + 1,
            kind,
            footholds=sol.footholds_W.tolist(),
            switch_times=sol.switch_times_s.tolist(),
            blocks=list(sol.blocks),
            terminal_step=end,
            approach=[float(a) for a in (sol.approach or ())],
        )
        st = self.steps[k]
        st.recovery_dp = False
        for j in range(k, end):
            self.half[j] = min(self.half[j], half)
            self.steps[j].recovery_timing = True
        self._set_switch_time(k, state.t_s, p, v, float(sol.switch_times_s[0]))
        for j, idx in enumerate(range(k + 1, end + 1)):
            self.steps[idx].recovery_foot = sol.footholds_W[j].copy()
            self.steps[idx].recovery_block = int(sol.blocks[j])
            self.steps[idx].replaced = True
        return True

    def _fallback(self, state, k, p, v) -> None:
        """Eq. (16) at the transition and the lateral rule (the earlier second stage)."""
        st = self.steps[k]
        s, sd = self.frame_state(st, p, v)[:2]
        self._event(state.t_s, k + 1, "fallback")
        v_t = self.speed_at_guard(st, s, sd) if sd > 0.0 else math.nan
        if not v_t > 0.0:
            failed = self.events[-2] if len(self.events) > 1 else {}
            raise InfeasiblePlanError(
                f"no admissible footholds from step {k + 1} on (the recovery horizon violates "
                f"{failed.get('constraint', 'its constraints')}) and the CoM does not reach the "
                f"transition of step {k} for Eq. (16)",
                constraint=str(failed.get("constraint", "recovery")),
                step=k + 1,
            )
        self.plan_replacement(k, state.t_s, s, sd, sd > 0.0, v_t, math.nan)

    def _set_switch_time(self, k: int, t: float, p, v, T: float) -> None:
        """Transition and dual-support start positions of step k for a switch at time T."""
        st = self.steps[k]
        P_T, V_T = self._predict(k, t, p, v, max(T, t))
        st.s_trans = float(st.e @ P_T)
        st.s_ds = float(st.e @ self._predict(k, t, p, v, max(T - self.half[k], t))[0])
        st.approach = 1.0 if float(st.e @ V_T) >= 0.0 else -1.0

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

    def _switch_recovery(self, k: int, P, V, t) -> bool:
        """Step k+1 lands on the foothold the horizon chose; re-solve what is left of it."""
        nxt = self.steps[k + 1]
        old = nxt.foot.copy()
        nxt.foot, nxt.block = nxt.recovery_foot.copy(), int(nxt.recovery_block)
        nxt.recovery_foot, nxt.recovery_block = None, None
        nxt.moved = nxt.replaced = True
        rec = self.recovery
        if rec is not None:
            # a re-placed step's CoM surface: its planned slopes through the switch point; the
            # terminal one's joins the switch point to the plan's next transition point
            cur = self.steps[k]
            z = float(cur.surface.height(P[0], P[1]))
            sb = nxt.surface
            rejoin = k + 1 == rec.end and np.all(np.isfinite(nxt.plan.transition_com_W))
            if k + 1 <= rec.end and not rejoin:
                nxt.surface = CoMSurface(sb.a, sb.b, z - sb.a * float(P[0]) - sb.b * float(P[1]))
            elif rejoin:
                q = nxt.plan.transition_com_W
                plan_surf = (nxt.plan.surface.a, nxt.plan.surface.b, nxt.plan.surface.c)
                nxt.surface = CoMSurface(*rejoining_surface(np, P, z, q, nxt.e, plan_surf))
        nxt.omega = self._apex_omega(k + 1)
        self._event(
            t,
            k + 1,
            "replaced",
            foot_before=old.tolist(),
            foot_after=nxt.foot.tolist(),
            binding=[],
            block=nxt.block,
        )
        rec = self.recovery
        if rec is None or k + 1 >= rec.end or nxt.s_trans is None:
            self.recovery = None
            nxt.target_apex_mps, nxt.recovery_dp = None, True
            if nxt.s_trans is not None:
                nxt.s_trans = self.transition_position(k + 1)
                nxt.s_ds = self.ds_start_position(k + 1)
        else:
            q, qd = float(nxt.e @ P[:2]) - nxt.s_f, float(nxt.e @ V[:2])
            energy = qd * qd - nxt.omega**2 * q * q
            nxt.target_apex_mps = math.sqrt(energy) if energy > 0.0 else 0.0
            nxt.recovery_dp = False
            lift = t + self.half[k]
            Pa, Va = np.asarray(P, float), np.asarray(V, float)
            self._plan_recovery(ControllerState(t, k + 1, Pa, Va, lift), k + 1, Pa, Va, "replanned")
        try:
            T = time_to_apex(
                float(nxt.e @ P[:2]) - nxt.s_f,
                float(nxt.e @ V[:2]),
                nxt.omega,
                nxt.apex_velocity_mps**2,
            )
            nxt.lateral_offset, _ = lateral_apex_offset(
                float(nxt.n @ P[:2]), float(nxt.n @ V[:2]), nxt.l_f, nxt.omega, T
            )
        except (ValueError, ZeroDivisionError, OverflowError, InfeasiblePlanError):
            nxt.lateral_offset = 0.0
        return True
