"""The paper's two-stage robust controller (Section IV) as the whole-body QP's outer loop.

No Drake here. :func:`build_recovery` turns a :class:`psp_opt.plan.Plan` into one
:class:`StepRecovery` per walking step: the step's sagittal DP policy
(:func:`psp_opt.control.build_step_policies` on Table I's grid, :func:`scaled_to_robot` to the
robot's mass and wheel torque limit), its recoverability bundle R(eps, zeta_trans)
(:func:`psp_opt.control.compute_bundles`) and the data of the next step that Eq. (16) needs.

Coordinates. Step k's sagittal axis is its heading ``e_k``: ``q = e_k . p`` (horizontal CoM
position, m), ``q' = e_k . v``; the stance foot is at ``q_f = e_k . foot_k``. The horizontal
PIPM is isotropic, so the projection obeys ``q'' = w^2 (q - q_f) - w^2 tau_y / (m g)`` on any
linear CoM surface (tau_y about the heading frame's lateral axis ``n_k = z x e_k``, paper
convention of :mod:`psp_opt.control.dp`). The planned orbit holds in single support only (the
dual-support quintics leave it, |sigma| ~ 5e-3), so both stages act in single support.

First stage (Eq. 13 + Eq. 14). Each control tick the measured (q, q') is looked up in the
policy through the boundary layer (:class:`BoundaryLayerController`, entry control remembered
per step). The QP's CoM acceleration target gets

    delta a = e_k [ w^2 (q - q_f) - w^2 tau / (m g) - w_ref^2 (q - q_f) ]  (+ the surface's z),

the difference between the pendulum under the DP's ``(omega, tau_y)`` and under the plan's
``(omega_ref, 0)`` at the measured state; on the planned orbit (inside the bundle) it is 0.
The moment ``tau_y`` that the feet cannot make is the centroidal moment the QP's dynamics
constraint then assigns to the pitch wheel; omega's change is the vertical-force modulation
``f = m w^2 (p - pivot)`` made by the same acceleration target.

Second stage (Eq. 16). If the measured state lies outside the recoverability bundle of its
step (the closed loop of the first stage cannot reach the transition inside B(eps)), the
transition state is predicted (the first stage's exact reduced-order closed loop from the
measured state, :func:`simulate_closed_loop`; the free pendulum if the state is off the
policy's grid) and the next foot is re-placed by Eq. (16) (:func:`n_step_replacement`, so
that a foot beyond ``step_length_max`` is clipped to it). The re-placement is applied as the
difference between Eq. (16) at the predicted and at the planned transition state, along
``e_k``, so that the plan's own foothold is kept when nothing is disturbed. Laterally the
controller moves the next foot by the capture-point form of the lateral rule (Eq. 16 with a
zero lateral velocity at the next apex: the lateral DCM error predicted to touchdown) beyond a
dead band. The planner's full rule ``y_f = y_t + y_t' coth(w T) / w`` at the predicted
transition state was tried first and overshoots in Drake (a 10 N s lateral push made it step
25 cm and fall, the capture-point form recovers with 11-15 cm): the whole-body QP keeps
correcting the lateral CoM during the rest of the swing, which the open-loop rule ignores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from psp_opt.control import (
    BoundaryLayerController,
    DPParameters,
    Policy,
    StepSpec,
    build_policy,
    build_step_policies,
    compute_bundles,
    n_step_replacement,
    scaled_to_robot,
)
from psp_opt.control.closed_loop_1d import simulate_closed_loop
from psp_opt.errors import PspError


@dataclass(frozen=True, eq=False)
class LateralRecovery:
    """Lateral first stage of one step: the lateral DP policy (``tau_x``) after the turnaround.

    Attributes:
        policy: the lateral DP policy (:mod:`psp_opt.control.dp` axis ``"lateral"``, omega
            fixed at the step's planned omega, control ``tau_x``), ``q = n_k . p``.
        start_m, stop_m: its stage range (m): from just after the lateral turnaround (the
            planned orbit's lateral speed 0.05 m/s) to the lateral position at the planned
            transition.
    """

    policy: Policy
    start_m: float
    stop_m: float
    controller: BoundaryLayerController = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller", BoundaryLayerController(self.policy))

    @property
    def foot_l(self) -> float:
        return self.policy.parameters.foot_m

    def active(self, l: float, ldot: float) -> bool:
        """True inside the stage range, moving away from the foot (the policy's direction)."""
        d = self.policy.direction
        return bool(d * (l - self.start_m) >= 0.0 and d * (self.stop_m - l) > 0.0 and d * ldot > 0)

    def sigma(self, l: float, ldot: float) -> float:
        """Lateral manifold value w.r.t. the planned lateral orbit (m^4/s^2)."""
        return float(self.policy.sigma(l, ldot))

    def acceleration_correction(self, l: float, ldot: float, mass_kg: float, g: float):
        """``(delta a_l (m/s^2, along n_k), tau_x (N m), sigma)`` through the boundary layer.

        The lateral pendulum under ``tau_x`` pivots about ``l_f - tau_x / (m g)`` (paper sign
        convention, k = -1): ``l'' = w^2 (l - l_f) + w^2 tau_x / (m g)``; the change from the
        plan's ``w^2 (l - l_f)`` is ``w^2 tau_x / (m g)``.
        """
        _, tau = self.controller(l, ldot)
        w = self.policy.parameters.omega_ref
        return w * w * tau / (mass_kg * g), float(tau), self.sigma(l, ldot)


@dataclass(frozen=True, eq=False)
class StepRecovery:
    """First- and second-stage data of one plan step (see module docstring).

    Attributes:
        step: plan step index k.
        e_W: (2,) heading unit vector (sagittal axis).
        n_W: (2,) lateral unit vector (z x e).
        surface_ab: (a, b) slopes of the step's CoM surface ``z = a x + b y + c``.
        policy: the sagittal DP policy (stages from the previous transition to this one).
        recoverable: (N+1, S) bool, the recoverability bundle on the policy's grid.
        omega_ref: planned omega (1/s).
        next_apex_velocity_mps, next_omega: the next step's planned apex velocity and omega.
        lateral_T_s: time from this step's transition to the next step's sagittal apex (s).
        transition_time_s: planned transition time (s).
        lateral: the lateral first stage (:class:`LateralRecovery`), or None.
    """

    step: int
    e_W: np.ndarray
    n_W: np.ndarray
    surface_ab: tuple[float, float]
    policy: Policy
    recoverable: np.ndarray
    omega_ref: float
    next_apex_velocity_mps: float
    next_omega: float
    lateral_T_s: float
    transition_time_s: float
    lateral: LateralRecovery | None = None
    controller: BoundaryLayerController = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller", BoundaryLayerController(self.policy))

    @property
    def foot_q(self) -> float:
        return self.policy.parameters.foot_m

    def state(self, p_W, v_W) -> tuple[float, float]:
        """Sagittal (q, q') of a CoM state (m, m/s)."""
        return float(self.e_W @ np.asarray(p_W)[:2]), float(self.e_W @ np.asarray(v_W)[:2])

    def sigma(self, q: float, qdot: float) -> float:
        """Eq. (12) relative to this step's planned orbit (m^4/s^2)."""
        return float(self.policy.sigma(q, qdot))

    def in_stages(self, q: float) -> bool:
        s = self.policy.stages_m
        return bool(min(s[0], s[-1]) <= q <= max(s[0], s[-1]))

    def is_recoverable(self, q: float, qdot: float) -> bool:
        """True if (q, q') lies in R(eps, zeta_trans) (nearest grid cell of the stage)."""
        pol = self.policy
        v = pol.states_mps
        speed = pol.direction * qdot
        if not self.in_stages(q) or speed < v[0] or speed > v[-1]:
            return False
        n = pol.stage_index(q)
        j = int(round((speed - v[0]) / (v[1] - v[0])))
        return bool(self.recoverable[n, min(max(j, 0), len(v) - 1)])

    def first_stage(self, q: float, qdot: float) -> tuple[float, float]:
        """``(omega, tau_y)`` of the policy through the boundary layer (Eq. 14)."""
        return self.controller(q, qdot)

    def acceleration_correction_W(self, q: float, qdot: float, mass_kg: float, g: float):
        """``(delta a (3,), omega, tau_y, sigma)``: first-stage CoM acceleration change."""
        om, tau = self.first_stage(q, qdot)
        qf = self.foot_q
        a_dp = om * om * (q - qf) - om * om * tau / (mass_kg * g)
        da = a_dp - self.omega_ref**2 * (q - qf)
        out = np.zeros(3)
        out[:2] = da * self.e_W
        a, b = self.surface_ab
        out[2] = a * out[0] + b * out[1]
        return out, om, tau, self.sigma(q, qdot)

    def predicted_transition_speed(self, q: float, qdot: float) -> float:
        """Sagittal speed at the planned transition from (q, q') (m/s), NaN if it turns back."""
        pol = self.policy
        q_t = pol.transition_m
        try:
            res = simulate_closed_loop(pol, float(q), float(qdot))
            if res.completed:
                return float(abs(res.xdot_mps[-1]))
            return math.nan
        except PspError:
            pass
        w = self.omega_ref
        qf = self.foot_q
        v2 = qdot * qdot + w * w * ((q_t - qf) ** 2 - (q - qf) ** 2)
        return math.sqrt(v2) if v2 > 0 else math.nan

    def sagittal_replacement(self, q: float, qdot: float, step_length_max_m: float) -> float:
        """Eq. (16) shift (m, along ``e_W``) of the next foot for the measured state."""
        q_t = self.policy.transition_m
        v_nom = self.policy.parameters.desired_terminal_speed
        v_dist = self.predicted_transition_speed(q, qdot)
        # A stopping next step (apex velocity 0) would make Eq. (16) the capture point; in
        # Drake that long last step followed by the final support fell after a push (the
        # stop cannot absorb it), so the stopping step keeps its planned foot.
        v_next, w_next = self.next_apex_velocity_mps, self.next_omega
        if not math.isfinite(v_dist) or v_next <= 0:
            return 0.0
        if v_dist < v_next or v_nom < v_next:
            # Too slow for the next apex: Eq. (16) has no real root; step at the transition
            # (shorter) as the capture-point limit of Eq. (16) suggests.
            return float(
                (q_t + v_dist / w_next) - (q_t + math.sqrt(max(v_nom**2 - v_next**2, 0)) / w_next)
            )
        nominal = q_t + math.sqrt(v_nom**2 - v_next**2) / w_next
        try:
            feet = n_step_replacement(
                q_t, v_dist, v_next, w_next, self.foot_q, step_length_max_m, max_steps=3
            )
            foot = feet[0]
        except PspError:
            foot = self.foot_q + step_length_max_m
        return float(foot - nominal)


def _apex_time_after(plan, k: int) -> float:
    """Time (s) from step k's transition to step k+1's sagittal apex (CoM over its foot)."""
    st, nxt = plan.steps[k], plan.steps[k + 1]
    S = plan.samples
    e = np.array([math.cos(nxt.heading_rad), math.sin(nxt.heading_rad)])
    rel = (S.com_W[:, :2] - nxt.foot_W[:2]) @ e
    after = np.nonzero((S.t_s > st.transition_time_s) & (rel >= 0.0))[0]
    if after.size == 0:
        return 0.3
    return float(S.t_s[after[0]] - st.transition_time_s)


def lateral_recovery(plan, k: int, base: DPParameters) -> LateralRecovery | None:
    """Step k's lateral DP (as :mod:`psp_opt.control.closed_loop` builds it), or None.

    The policy acts on ``l = n_k . p`` after the lateral turnaround: stages from where the
    planned lateral orbit (offset ``lateral_apex_offset_m`` from the foot at the sagittal
    apex, zero lateral velocity there) moves away from the foot at 0.05 m/s, to the planned
    transition; omega fixed at the step's, control ``tau_x`` over ``base``'s torque range.
    The weights are moved to the lateral manifold's scale: ``beta (c_sag / off^2)^2`` and
    ``epsilon off^2 / c_sag`` with ``c_sag = v_apex^2 / w^2``. None for steps with an offset
    below 1 mm or a stage range shorter than 1 cm.
    """
    st = plan.steps[k]
    off = float(st.lateral_apex_offset_m)
    if abs(off) < 1e-3:
        return None
    e = np.array([math.cos(st.heading_rad), math.sin(st.heading_rad)])
    n = np.array([-e[1], e[0]])
    w, v = float(st.omega), float(st.apex_velocity_mps)
    l_f = float(n @ st.foot_W[:2])
    sgn = 1.0 if off > 0 else -1.0
    start = l_f + sgn * math.sqrt(off * off + (0.05 / w) ** 2)
    stop = float(n @ st.transition_com_W[:2])
    if sgn * (stop - start) < 0.01:
        return None
    c_sag = v * v / (w * w)
    params = replace(
        base,
        axis="lateral",
        foot_m=l_f,
        omega_ref=w,
        omega_range=(w, w),
        control_resolution=(1, base.control_resolution[1]),
        apex_offset_m=off,
        apex_velocity_mps=v,
        stage_start_m=start,
        stage_stop_m=stop,
        stage_step_m=0.002,
        state_min_mps=0.01,
        state_max_mps=1.2,
        state_step_mps=0.01,
        beta=base.beta * (c_sag / (off * off)) ** 2,
        epsilon=base.epsilon * (off * off) / c_sag,
    )
    try:
        return LateralRecovery(build_policy(params), start, stop)
    except PspError:
        return None


def build_recovery(
    plan, base: DPParameters | None = None, lateral: bool = True
) -> dict[int, StepRecovery]:
    """``{step index: StepRecovery}`` for every step with a forward orbit and a next step.

    Args:
        plan: a :class:`psp_opt.plan.Plan`.
        base: DP parameters before :func:`scaled_to_robot` (default Table I).
        lateral: also build each step's lateral DP (:func:`lateral_recovery`).

    Steps without a transition (the last), turnarounds and steps whose orbit has no forward
    speed over the stage range are left out (the QP tracks the plan there).
    """
    robot = plan.robot
    base = scaled_to_robot(base if base is not None else DPParameters(), robot)
    S = plan.samples
    specs, meta = [], []
    for k, st in enumerate(plan.steps[:-1]):
        if st.turnaround or st.apex_velocity_mps <= 0 or not np.isfinite(st.transition_time_s):
            continue
        e = np.array([math.cos(st.heading_rad), math.sin(st.heading_rad)])
        start_xy = plan.steps[k - 1].transition_com_W[:2] if k > 0 else S.com_W[0, :2]
        q0, q1 = float(e @ start_xy), float(e @ st.transition_com_W[:2])
        qf = float(e @ st.foot_W[:2])
        if not q1 > q0 + 2 * base.stage_step_m:
            continue
        try:
            spec = StepSpec(qf, st.omega, st.apex_velocity_mps, q0, q1)
        except PspError:
            continue
        specs.append(spec)
        meta.append((k, e))
    try:
        policies = build_step_policies(specs, base)
    except PspError:
        return {}
    out = {}
    for (k, e), pol in zip(meta, policies, strict=True):
        st, nxt = plan.steps[k], plan.steps[k + 1]
        out[k] = StepRecovery(
            step=k,
            e_W=e,
            n_W=np.array([-e[1], e[0]]),
            surface_ab=(float(st.surface.a), float(st.surface.b)),
            policy=pol,
            recoverable=compute_bundles(pol).recoverable,
            omega_ref=float(st.omega),
            next_apex_velocity_mps=float(nxt.apex_velocity_mps),
            next_omega=float(nxt.omega),
            lateral_T_s=_apex_time_after(plan, k),
            transition_time_s=float(st.transition_time_s),
            lateral=lateral_recovery(plan, k, base) if lateral else None,
        )
    return out
