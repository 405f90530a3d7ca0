"""Closed-loop reduced-order run of the robust hybrid automaton along a :class:`Plan` (Sec. IV).

What is simulated
-----------------
The 3D prismatic pendulum with a flywheel, one stance foot at a time, driven by the
two-stage robust controller of the paper:

* **First stage (DP + boundary layer).** Every step except the final stop gets a sagittal
  DP policy in its heading frame (``q = e_k . p``, controls ``(omega, tau_y')``) and, for
  the half step after the lateral turnaround, a lateral one (``q = n_k . p``, control
  ``tau_x'``, omega fixed at the step's ``sqrt(g/h)``). The policies are built once for
  the plan (and rebuilt only for a step whose foot, slope or stage range the second
  stage changed) from :func:`~psp_opt.control.dp.table_one_parameters` moved to the step
  and passed through :func:`~psp_opt.control.dp.scaled_to_robot` with a robot whose
  flywheel limit is ``torque_share`` of the real one (the rest is left for the moment
  that omega modulation costs, below); the omega range is ``omega_ref +- omega_span``.
  The policy (with Eq. 14 inside ``|sigma| <= epsilon``) is looked up every control
  period (default 2 ms) and held constant over it.
* **Second stage (foot re-placement).** At a control update with ``|sigma| > epsilon``
  the closed loop predicts, with the exact stage model of the DP, where the policy takes
  the state at the transition. If it does not end inside B(eps) (the state is outside
  the recoverability bundle R) the next foot is re-placed by Eq. (16) from the transition
  state (re-evaluated at the actual transition), kept within the step-length limit and
  on the top face of its block (clipped, the limit reported in ``binding``), and the
  lateral foot re-placed by the lateral rule. If one step cannot absorb the push the
  following steps are re-placed in turn (N-step recovery, checked up front with
  :func:`~psp_opt.control.replacement.n_step_replacement`); when no recovery within the
  limits exists :class:`~psp_opt.errors.InfeasiblePlanError` names the limit.

Model choices (documented)
--------------------------
* **Integration is exact per control period.** With constant controls each horizontal
  axis of the heading frame obeys ``q'' = w^2 (q - s)`` with the shifted pivot
  ``s = q_f + k tau / (m g)`` of the DP (k = +1 sagittal, -1 lateral), solved in closed
  form (:func:`~psp_opt.model.pendulum.propagate_1d`); events inside a period (guard
  crossing, push, mid-stance) are found in closed form
  (:func:`~psp_opt.model.pendulum.time_to_position`) and cut the period.
* **Height and omega.** The CoM stays on the step's CoM surface ``z = a x + b y + c``
  (plus the transition blend below): changing the height to change omega would need
  ``z'' = w^2 (z - z_f) - g``, which diverges from any fixed height, or a jump of the
  height, which is not a motion. So omega modulation does **not** change the CoM height
  here: a commanded ``omega != sqrt(g/h)`` is realised at the planned height by the leg
  force together with the flywheel, which supplies the extra moment
  ``~ m (q - q_f) (g - h w^2)``. The flywheel moment written to the samples is the
  exact Newton-Euler one, ``flywheel_torque = (p - p_f) x f`` with ``f = m (p'' + g e_z)``
  (so ``tau = -flywheel_torque`` is the realised paper moment; it satisfies
  ``r . tau = 0``, i.e. its ``tau_z`` is :func:`~psp_opt.model.pendulum.point_foot_yaw_torque`
  of its ``tau_x, tau_y``); the commanded controls are logged separately (``controls``).
* **Guards.** A step ends when its sagittal coordinate reaches its transition position
  (the DP's last stage): the planned one, or the one recomputed in closed form from the
  re-placed feet (the intersection of the two steps' orbits). On the planned orbit this is
  exactly the automaton's orbit guard.
* **Dual support is instantaneous.** At a switch the next step keeps its planned CoM
  surface; where the two surfaces' slopes differ, the CoM's height offset from it and
  its vertical velocity mismatch are carried over by a quintic height offset whose rate
  decays to zero over ``blend_s`` (no velocity jump), after which a second quintic
  brings the offset ``d0 + d0' blend_s / 2`` back to zero over ``2 blend_s``. The
  horizontal motion keeps the
  step's omega; the realised flywheel moment covers the offset. The final stop step
  runs without a DP (its manifold is degenerate) until the CoM is ``stop_distance_m``
  from the foot.
* **Disturbances** are velocity impulses, in the stance step's heading frame
  (sagittal ``e_k`` or lateral ``n_k``), with the vertical component that keeps the CoM
  velocity tangent to the surface, at a given time or at mid-stance of a given step (the
  CoM passing over the foot). The samples hold the left and right limits of every jump
  (1e-9 s apart); :func:`split_at_disturbances` cuts a document there so that each piece
  is a continuous psp-plan/1 run.

Samples are taken at the midpoint of every control period and on both sides of every
event, so the trapezoid checks of ``tests/plan_checks.py`` see smooth motion.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from psp_opt.control.boundary_layer import BoundaryLayerController
from psp_opt.control.dp import DPParameters, scaled_to_robot, stage_transition, table_one_parameters
from psp_opt.control.policy import Policy, build_policy
from psp_opt.control.replacement import foot_replacement, n_step_replacement
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.pendulum import CoMSurface, propagate_1d, time_to_position
from psp_opt.plan import Plan, PlanSamples, PlanStep
from psp_opt.planning.lateral import lateral_apex_offset, lateral_foot
from psp_opt.planning.multicontact import quintic_coefficients, quintic_eval
from psp_opt.planning.transition import time_to_apex
from psp_opt.validation import finite, positive

DIRECTIONS = ("sagittal", "lateral")
_EVENT_GAP_S = 1e-9
"""Time between the left- and right-limit samples of an event (s)."""


@dataclass(frozen=True)
class Disturbance:
    """A velocity impulse.

    Attributes:
        delta_v_mps: size of the velocity change (m/s), signed (forward / left positive).
        direction: ``"sagittal"`` (along the stance step's heading) or ``"lateral"`` (its
            left normal).
        step: apply at mid-stance of this step (the CoM passing over its foot), or
        t_s: apply at this time (s). Exactly one of ``step`` and ``t_s``.
    """

    delta_v_mps: float
    direction: str = "sagittal"
    step: int | None = None
    t_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta_v_mps", finite("delta_v_mps", self.delta_v_mps))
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


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Tuning of :func:`simulate_plan_closed_loop`.

    Attributes:
        control_period_s: policy lookup period (s).
        torque_share: share of the robot's flywheel limit given to the DP's own torque
            range (the rest covers the moment omega modulation costs at fixed height).
        omega_span: half-width of the DP's omega range around each step's omega (1/s).
        replacement: enable the second stage (foot re-placement).
        lateral_dp: enable the lateral DP policies (else tau_x = 0; the lateral rule alone).
        lateral_tolerance_m: the lateral rule moves a planned foot only when its foot
            differs from the planned one by more than this (m), or the step is re-placed.
        max_recovery_steps: largest number of consecutive steps whose re-placed foot may be
            clipped by a limit before the push counts as unrecoverable.
        blend_s: duration of the height blend after a switch between sloped surfaces (s).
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
    lateral_tolerance_m: float = 0.01
    max_recovery_steps: int = 3
    blend_s: float = 0.2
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
        positive("blend_s", self.blend_s)
        positive("stop_distance_m", self.stop_distance_m)
        if int(self.max_recovery_steps) != self.max_recovery_steps or self.max_recovery_steps < 1:
            raise InvalidParameterError("max_recovery_steps must be an integer >= 1")


DEFAULT_OPTIONS = ClosedLoopOptions()
"""The default :class:`ClosedLoopOptions`."""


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
    start_s: float = math.nan
    binding: list[str] = field(default_factory=list)
    replaced: bool = False
    t_start: float = math.nan
    t_end: float = math.nan
    trans_p: np.ndarray | None = None
    trans_v: np.ndarray | None = None
    lateral_offset: float = 0.0

    @property
    def s_f(self) -> float:
        return float(self.e @ self.foot[:2])

    @property
    def l_f(self) -> float:
        return float(self.n @ self.foot[:2])


@dataclass(frozen=True, eq=False)
class PlanClosedLoopResult:
    """A closed-loop run along a plan.

    Attributes:
        plan: the run as a :class:`Plan` (re-placed footholds, closed-loop samples); its
            ``extra`` holds ``disturbances``, ``controls``, ``recovery``,
            ``nominal_footholds`` and ``closed_loop`` (options and summary).
        nominal: the plan that was executed.
        events: recovery events (dicts: ``t``, ``step``, ``kind``, ...).
        sigma_at_transitions: (n-1,) sagittal sigma of each step at its transition,
            w.r.t. the orbit the step was executing (m^4/s^2).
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


@lru_cache(maxsize=512)
def _cached_policy(params: DPParameters) -> Policy:
    return build_policy(params)


def _r(x: float) -> float:
    """Round for cache keys (1e-9 m, 1e-9 1/s)."""
    return round(float(x), 9)


def _heading(th: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])


class _Runner:
    def __init__(self, plan: Plan, disturbances, options: ClosedLoopOptions):
        self.nom = plan
        self.opt = options
        self.robot = plan.robot
        self.m = plan.robot.mass_kg
        self.g = plan.robot.gravity_mps2
        self.terrain = plan.terrain
        n = len(plan.steps)
        if n < 2:
            raise InvalidParameterError("the closed loop needs a plan of at least 2 steps")
        for st in plan.steps:
            if st.turnaround:
                raise InvalidParameterError(
                    f"step {st.index} is a turnaround: the closed loop handles forward walks only"
                )
        self.dist = sorted(disturbances, key=lambda d: d.t_s if d.t_s is not None else -1.0)
        for d in self.dist:
            if d.step is not None and d.step > n - 2:
                raise InvalidParameterError(
                    f"push step {d.step} out of range: this plan has steps 0..{n - 2} "
                    f"before its final stop"
                )
        self.applied = [False] * len(self.dist)
        base = options.base if options.base is not None else table_one_parameters()
        share_robot = replace(
            plan.robot,
            flywheel_torque_max_nm=options.torque_share * plan.robot.flywheel_torque_max_nm,
        )
        self.base = scaled_to_robot(base, share_robot)
        self.eps = self.base.epsilon
        self.steps: list[_Step] = []
        for st in plan.steps:
            e, nn = _heading(st.heading_rad)
            s_tr = None if math.isnan(st.transition_time_s) else float(e @ st.transition_com_W[:2])
            self.steps.append(
                _Step(st, st.foot_W.copy(), st.block_index, st.surface, st.omega, e, nn, s_tr)
            )
        # samples
        self.T: list[float] = []
        self.P: list[np.ndarray] = []
        self.V: list[np.ndarray] = []
        self.A: list[np.ndarray] = []
        self.K: list[int] = []
        self.ctrl_log: list[tuple[float, int, float, float, float]] = []
        self.events: list[dict] = []
        self.dist_log: list[dict] = []
        self.sigma_tr: list[float] = []
        self.clipped_run = 0

    # ---- policies -------------------------------------------------------------------
    def sagittal_policy(self, k: int) -> Policy | None:
        st = self.steps[k]
        if st.s_trans is None or st.plan.apex_velocity_mps <= 0.0:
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
            apex_velocity_mps=_r(st.plan.apex_velocity_mps),
            stage_start_m=_r(st.start_s),
            stage_stop_m=_r(st.s_trans),
            control_resolution=res,
        )
        if params.stage_stop_m - params.stage_start_m < 2 * params.stage_step_m:
            return None
        return _cached_policy(params)

    def lateral_policy(self, k: int) -> tuple[Policy, float, float] | None:
        if not self.opt.lateral_dp:
            return None
        st = self.steps[k]
        off = st.lateral_offset
        if st.s_trans is None or abs(off) < 1e-3:
            return None
        w, v = st.omega, st.plan.apex_velocity_mps
        sgn = 1.0 if off > 0 else -1.0
        start = st.l_f + sgn * math.sqrt(off * off + (0.05 / w) ** 2)
        t2 = math.asinh(w * (st.s_trans - st.s_f) / v) / w
        stop = st.l_f + off * math.cosh(w * t2)
        if abs(stop - start) < 0.01:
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
        vv = st.plan.apex_velocity_mps
        w = st.omega
        return vv * vv / (w * w) * (sd * sd - vv * vv - w * w * (s - st.s_f) ** 2)

    def predict(self, pol: Policy, s: float, sd: float) -> tuple[bool, float]:
        """(completes, speed at the transition) under the raw policy, exact stage model."""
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
    def place_lateral(self, k1: int, P, V, binding: list[str]) -> float:
        """Lateral rule for step k1 at transition state (P, V): lateral coordinate (m)."""
        nxt, prev = self.steps[k1], self.steps[k1 - 1]
        s0 = float(nxt.e @ (P[:2] - nxt.foot[:2]))
        T = time_to_apex(s0, float(nxt.e @ V[:2]), nxt.omega, nxt.plan.orbital_energy)
        l_f = lateral_foot(float(nxt.n @ P[:2]), float(nxt.n @ V[:2]), nxt.omega, T)
        prev_l = float(nxt.n @ prev.foot[:2])
        sign = 1.0 if nxt.plan.stance == "left" else -1.0
        width = sign * (l_f - prev_l)
        r = self.robot
        if width < r.step_width_min_m:
            l_f = prev_l + sign * r.step_width_min_m
            binding.append("step_width_min")
        elif width > r.step_width_max_m:
            l_f = prev_l + sign * r.step_width_max_m
            binding.append("step_width_max")
        return l_f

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
            return -qc / qb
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

    # ---- samples --------------------------------------------------------------------
    def record(self, t, p, v, a, k):
        self.T.append(float(t))
        self.P.append(p.copy())
        self.V.append(v.copy())
        self.A.append(a.copy())
        self.K.append(k)

    def check_leg(self, st: _Step, p, k, t):
        leg = float(np.linalg.norm(p - st.foot))
        r = self.robot
        if not r.leg_length_min_m - 1e-9 <= leg <= r.leg_length_max_m + 1e-9:
            raise InfeasiblePlanError(
                f"leg length {leg:.3f} m at t = {t:.3f} s is outside "
                f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
                constraint="leg_length",
                step=k,
            )

    # ---- the run --------------------------------------------------------------------
    def run(self) -> PlanClosedLoopResult:
        nom = self.nom
        p = nom.samples.com_W[0].copy()
        v = nom.samples.com_velocity_W[0].copy()
        t = 0.0
        n = len(self.steps)
        self.steps[0].start_s = float(self.steps[0].e @ p[:2])
        self.steps[0].lateral_offset = nom.steps[0].lateral_apex_offset_m
        self.steps[0].t_start = 0.0
        blend = None  # (t0, coeffs) of the height offset
        pending = True  # record the next state as the right limit of an event
        k = 0
        t_limit = nom.duration_s + 5.0
        while True:
            st = self.steps[k]
            sag = self.sagittal_policy(k)
            lat = self.lateral_policy(k)
            ctrl_s = BoundaryLayerController(sag) if sag is not None else None
            ctrl_l = BoundaryLayerController(lat[0]) if lat is not None else None
            checked_replacement = k + 1 >= n or self.steps[k + 1].replaced
            final = st.s_trans is None
            a_z = st.surface
            while True:
                s, sd, l, ld = self.frame_state(st, p, v)
                w = st.omega
                # controls
                if ctrl_s is not None:
                    ws, ts = ctrl_s(s, sd)
                else:
                    ws, ts = w, 0.0
                tl = 0.0
                if ctrl_l is not None:
                    _, l0, l1 = lat
                    d = 1.0 if l1 > l0 else -1.0
                    if d * (l - l0) >= 0.0 and d * (l1 - l) > 0.0 and d * ld > 0:
                        _, tl = ctrl_l(l, ld)
                mg = self.m * self.g
                piv_s = st.s_f + ts / mg
                piv_l = st.l_f - tl / mg
                self.ctrl_log.append((t, k, float(ws), float(ts), float(tl)))
                # second stage: is the state outside R?
                if (
                    self.opt.replacement
                    and not checked_replacement
                    and sag is not None
                    and abs(self.sigma_sag(st, s, sd)) > self.eps
                ):
                    ok, v_t = self.predict(sag, s, sd)
                    sig_t = self.sigma_sag(st, st.s_trans, v_t) if ok else math.nan
                    if not ok or abs(sig_t) > self.eps:
                        self.plan_replacement(k, t, s, sd, ok, v_t, sig_t)
                    checked_replacement = True
                # events within this period
                dt = self.opt.control_period_s
                ev = None
                if not final:
                    tt = time_to_position(s, sd, st.s_trans, piv_s, ws)
                    if tt <= dt:
                        dt, ev = tt, "switch"
                else:
                    target = st.s_f - self.opt.stop_distance_m
                    tt = time_to_position(s, sd, target, piv_s, ws) if s < target else 0.0
                    if tt <= dt:
                        dt, ev = tt, "end"
                    if sd <= 0.0:
                        dt, ev = 0.0, "end"
                for i, dd in enumerate(self.dist):
                    if self.applied[i]:
                        continue
                    if dd.t_s is not None:
                        tt = dd.t_s - t
                    elif dd.step == k:
                        tt = time_to_position(s, sd, st.s_f, piv_s, ws) if s < st.s_f else 0.0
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

                def state_at(
                    tau,
                    s=s,
                    sd=sd,
                    l=l,
                    ld=ld,
                    ws=ws,
                    piv_s=piv_s,
                    piv_l=piv_l,
                    st=st,
                    a_z=a_z,
                    blend=blend,
                    t=t,
                    w=w,
                ):
                    xs = propagate_1d(s, sd, piv_s, ws, tau)
                    xl = propagate_1d(l, ld, piv_l, w, tau)
                    pp = np.empty(3)
                    vv = np.empty(3)
                    aa = np.empty(3)
                    pp[:2] = float(xs.position) * st.e + float(xl.position) * st.n
                    vv[:2] = float(xs.velocity) * st.e + float(xl.velocity) * st.n
                    aa[:2] = float(xs.acceleration) * st.e + float(xl.acceleration) * st.n
                    dz = np.zeros(3)
                    if blend is not None:
                        tb = t + tau - blend[0]
                        tb1 = self.opt.blend_s
                        if tb < tb1:
                            zq = quintic_eval(blend[1], [tb])
                        else:
                            zq = quintic_eval(blend[2], [min(tb - tb1, 2.0 * tb1)])
                        dz = np.array([zq[0][0, 0], zq[1][0, 0], zq[2][0, 0]])
                    pp[2] = a_z.a * pp[0] + a_z.b * pp[1] + a_z.c + dz[0]
                    vv[2] = a_z.a * vv[0] + a_z.b * vv[1] + dz[1]
                    aa[2] = a_z.a * aa[0] + a_z.b * aa[1] + dz[2]
                    return pp, vv, aa

                p0, v0, a0 = state_at(0.0)
                if pending:
                    self.record(t, p0, v0, a0, k)
                    pending = False
                if dt > 0.0:
                    pm, vm, am = state_at(0.5 * dt)
                    self.record(t + 0.5 * dt, pm, vm, am, k)
                    self.check_leg(st, pm, k, t)
                p, v, a = state_at(dt)
                t += dt
                if ev is None:
                    continue
                self.record(t, p, v, a, k)  # left limit of the event
                if ev == "end":
                    st.t_end = t
                    s_end, sd_end = self.frame_state(st, p, v)[:2]
                    excess = sd_end - st.omega * abs(s_end - st.s_f)
                    if excess > self.opt.stop_speed_tolerance_mps:
                        raise InfeasiblePlanError(
                            f"the final stop is not captured: the CoM reaches the last foot "
                            f"{excess:.3f} m/s faster than its capture orbit",
                            constraint="final_stop",
                            step=k,
                        )
                    return self.finish(t)
                if isinstance(ev, tuple):
                    i = ev[1]
                    dd = self.dist[i]
                    self.applied[i] = True
                    axis = st.e if dd.direction == "sagittal" else st.n
                    dv = np.zeros(3)
                    dv[:2] = dd.delta_v_mps * axis
                    dv[2] = a_z.a * dv[0] + a_z.b * dv[1]
                    v = v + dv
                    self.dist_log.append(
                        {
                            "t": t,
                            "step": k,
                            "direction": dd.direction,
                            "delta_v": dd.delta_v_mps,
                            "delta_velocity": dv.tolist(),
                        }
                    )
                    t += _EVENT_GAP_S
                    pending = True
                    checked_replacement = k + 1 >= n or self.steps[k + 1].replaced
                    if ctrl_s is not None:
                        ctrl_s.reset()
                    if ctrl_l is not None:
                        ctrl_l.reset()
                    continue
                # switch k -> k+1
                st.t_end = t
                st.trans_p, st.trans_v = p.copy(), v.copy()
                self.sigma_tr.append(self.sigma_sag(st, *self.frame_state(st, p, v)[:2]))
                blend = self.switch(k, p, v, t)
                k += 1
                t += _EVENT_GAP_S
                pending = True
                break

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

    def switch(self, k: int, P, V, t):
        """Finalise step k+1 at the actual transition state; returns the height blend."""
        cur, nxt = self.steps[k], self.steps[k + 1]
        binding: list[str] = []
        old_foot = nxt.foot.copy()
        s_new = float(nxt.e @ nxt.foot[:2])
        if nxt.replaced:
            s_t, sd_t = float(nxt.e @ P[:2]), float(nxt.e @ V[:2])
            s_new = self.sagittal_replacement(k, s_t, sd_t, binding)
        l_rule = self.place_lateral_at(k + 1, s_new, P, V, binding)
        l_new = nxt.l_f
        if nxt.replaced or abs(l_rule - nxt.l_f) > self.opt.lateral_tolerance_m:
            l_new = l_rule
        else:
            binding = [b for b in binding if not b.startswith("step_width")]
        if nxt.replaced or l_new != nxt.l_f:
            self.set_foot(k + 1, s_new, l_new, binding)
        moved = float(np.max(np.abs(nxt.foot - old_foot)))
        # the planned surface is kept; the CoM's height offset from it is blended below
        h = nxt.surface.apex_height(nxt.foot)
        r = self.robot
        if not r.leg_length_min_m < h < r.leg_length_max_m:
            raise InfeasiblePlanError(
                f"the re-placed foot puts the apex {h:.3f} m below the CoM surface",
                constraint="apex_height",
                step=k + 1,
            )
        w_new = math.sqrt(self.g / h)
        if abs(w_new - nxt.omega) > 1e-9 or moved > 1e-9:
            nxt.omega = w_new if abs(w_new - nxt.plan.omega) > 1e-9 else nxt.plan.omega
            if nxt.s_trans is not None:
                nxt.s_trans = self.transition_position(k + 1)
        dist = float(np.linalg.norm(nxt.foot[:2] - cur.foot[:2]))
        if dist > r.step_length_max_m + 1e-6:
            raise InfeasiblePlanError(
                f"step length {dist:.3f} m exceeds the {r.step_length_max_m} m limit",
                constraint="step_length_max",
                step=k + 1,
            )
        nxt.binding = binding
        if moved > 1e-9:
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
        s1 = float(nxt.e @ P[:2])
        nxt.start_s = s1
        nxt.t_start = t
        T = time_to_apex(s1 - nxt.s_f, float(nxt.e @ V[:2]), nxt.omega, nxt.plan.orbital_energy)
        off, _ = lateral_apex_offset(
            float(nxt.n @ P[:2]), float(nxt.n @ V[:2]), nxt.l_f, nxt.omega, T
        )
        nxt.lateral_offset = off
        sp = nxt.surface
        d0 = float(P[2] - sp.height(P[0], P[1]))
        dz = float(V[2] - (sp.a * V[0] + sp.b * V[1]))
        T = self.opt.blend_s
        d1 = d0 + 0.5 * dz * T
        coeffs = quintic_coefficients(d0, dz, 0.0, d1, 0.0, 0.0, T)
        back = quintic_coefficients(d1, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0 * T)
        return (t, coeffs, back)

    def place_lateral_at(self, k1, s_new, P, V, binding):
        nxt = self.steps[k1]
        saved = nxt.foot.copy()
        xy = s_new * nxt.e + nxt.l_f * nxt.n
        nxt.foot = np.array([xy[0], xy[1], saved[2]])
        try:
            return self.place_lateral(k1, P, V, binding)
        finally:
            nxt.foot = saved

    def finish(self, t_end: float) -> PlanClosedLoopResult:
        m, g = self.m, self.g
        T = np.array(self.T)
        order = np.argsort(T, kind="stable")
        T = T[order]
        P = np.array(self.P)[order]
        V = np.array(self.V)[order]
        A = np.array(self.A)[order]
        K = [self.K[i] for i in order]
        feet = np.array([s.foot for s in self.steps])
        F = m * (A + np.array([0.0, 0.0, g]))
        fly = np.cross(P - feet[K], F)
        legs = np.linalg.norm(P - feet[K], axis=1)
        r = self.robot
        bad = np.nonzero((legs < r.leg_length_min_m - 1e-9) | (legs > r.leg_length_max_m + 1e-9))[0]
        if bad.size:
            i = int(bad[0])
            raise InfeasiblePlanError(
                f"leg length {legs[i]:.3f} m at t = {T[i]:.3f} s is outside "
                f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
                constraint="leg_length",
                step=int(K[i]),
            )
        samples = PlanSamples(
            T,
            P,
            V,
            A,
            tuple((k,) for k in K),
            tuple(f[None, :] for f in F),
            fly,
            np.ones(T.size),
        )
        steps = []
        modes = []
        n_used = max(K) + 1
        for k, st in enumerate(self.steps[:n_used]):
            last = k == n_used - 1
            tp = st.trans_p if st.trans_p is not None and not last else np.full(3, np.nan)
            tv = st.trans_v if st.trans_v is not None and not last else np.full(3, np.nan)
            steps.append(
                replace(
                    st.plan,
                    foot_W=st.foot.copy(),
                    surface=st.surface,
                    omega=st.omega,
                    apex_height_m=st.surface.apex_height(st.foot),
                    lateral_apex_offset_m=st.lateral_offset,
                    touchdown_time_s=st.t_start,
                    liftoff_time_s=st.t_end,
                    transition_time_s=math.nan if last else st.t_end,
                    transition_com_W=tp,
                    transition_com_velocity_W=tv,
                    block_index=st.block,
                    binding=tuple(st.binding),
                )
            )
            modes.append((st.plan.stance, st.t_start, st.t_end, (k,)))
        warnings = [
            f"step {s.index}: limit {b} was binding for the re-placed foot"
            for s in steps
            for b in s.binding
        ]
        ctrl = np.array(self.ctrl_log)
        replaced = tuple(int(e["step"]) for e in self.events if e["kind"] == "replaced")
        max_fly = float(np.max(np.abs(fly)))
        if max_fly > self.robot.flywheel_torque_max_nm:
            warnings.append(
                f"the realised flywheel moment reaches {max_fly:.1f} N m > "
                f"{self.robot.flywheel_torque_max_nm} N m"
            )
        extra = {
            "disturbances": [
                {
                    "t": d["t"],
                    "delta_velocity": d["delta_velocity"],
                    "step": d["step"],
                    "direction": d["direction"],
                    "delta_v": d["delta_v"],
                }
                for d in self.dist_log
            ],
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
                "epsilon": self.eps,
                "sigma_at_transitions": list(self.sigma_tr),
                "max_flywheel_torque": max_fly,
            },
        }
        plan = Plan(
            self.robot, self.terrain, tuple(steps), samples, tuple(modes), tuple(warnings), extra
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
) -> PlanClosedLoopResult:
    """Run the robust hybrid controller along ``plan`` with the given velocity impulses.

    Args:
        plan: a forward-walking plan (no turnarounds) of at least two steps.
        disturbances: :class:`Disturbance` items.
        options: :class:`ClosedLoopOptions`.

    Raises:
        InvalidParameterError: bad arguments (push step out of range, NaN...).
        InfeasiblePlanError: no recovery within the robot's limits; ``constraint`` names
            the limit (``step_length_max``, ``foothold_on_block``, ``step_width_max``,
            ``leg_length``, ``apex_velocity``, ``orbit``...).
    """
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise InvalidParameterError(f"disturbances must be Disturbance items, got {d!r}")
    return _Runner(plan, list(disturbances), options).run()


def split_at_disturbances(doc: dict) -> list[dict]:
    """Cut a closed-loop psp-plan/1 document at its velocity impulses.

    Each piece keeps every field but holds only the samples between two impulses (the
    left-limit sample ends a piece, the right-limit one starts the next), so each piece
    is a continuous run that ``tests/plan_checks.check_plan_document`` can check.
    """
    t = np.asarray(doc["samples"]["t"], dtype=float)
    cuts = sorted(float(d["t"]) for d in doc.get("disturbances", []))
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
