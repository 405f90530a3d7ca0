"""Whole-body QP controller for the point-foot biped (a Drake ``LeafSystem``).

At every control tick (default 500 Hz) one QP is solved with ``MathematicalProgram`` + OSQP over
``x = [vdot (nv), u (nu), f_1 .. f_k (3 each)]`` (``f_i`` the world-frame force on the robot at
stance contact ``i``):

* equality: floating-base + joint dynamics ``M vdot + C v = tau_g + B u + sum J_i^T f_i``;
  stance contacts do not accelerate, ``J_i vdot + Jdot_i v = -k_d v_i``;
* inequality: friction pyramid ``|f.t_j| <= mu_eff f.n``, ``f_min <= f.n <= f_max``;
  effort limits ``|u| <= u_max`` (wheel torque limit = ``flywheel_torque_max_nm``);
* costs (``Add2NormSquaredCost``, weights in :class:`ControllerGains`): CoM acceleration
  ``a_ref + Kp (p_ref - p) + Kd (v_ref - v)``, torso orientation (upright, yaw = heading),
  swing-foot acceleration along a :class:`~psp_opt.sim.swing.SwingTrajectory`, wheel speed
  damping, and small regularisation. The moment about the CoM that the point feet cannot make is
  thus taken by the reaction wheels (and, when they saturate, by the torso).

Contact modes are switched by detected touchdown: a swing foot becomes a stance foot when its
normal contact force exceeds ``touchdown_force_n``, or when it touches with its centre within
``touchdown_height_m`` of the target (past half of its swing), and a stance foot
lifts off at its planned liftoff time only if the other foot is then in stance. Per-foot modes
and the touchdown log live in the system's abstract state (:class:`ControllerMemory`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import ContactResults
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from psp_opt.errors import InvalidParameterError
from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.swing import SwingTrajectory, earliest_apex, retimed, swing_apex_z

WHEELS = ("pitch_wheel", "roll_wheel")
"""The reaction-wheel joints (about the torso's y and x axes); their motors are ``{name}_motor``."""


REPLACEMENT_RULES = ("robust", "dcm", "none")
"""Values of :attr:`ControllerGains.replacement`."""


@dataclass(frozen=True)
class ControllerGains:
    """Gains and weights of the whole-body QP (SI units; weights dimensionless).

    Attributes:
        period_s: control period (s).
        com_kp, com_kd: CoM PD gains (1/s^2, 1/s).
        ori_kp, ori_kd: torso orientation PD gains (1/s^2, 1/s).
        swing_kp, swing_kd: swing-foot PD gains (1/s^2, 1/s).
        w_com, w_ori, w_swing, w_wheel: task weights. ``w_com`` is 200 (was 10): at 10 the
            QP's CoM acceleration missed its target by 1.0-1.1 m/s^2 RMS horizontally on the
            5-step convex walk of tests/test_sim_robust.py (the PD terms then held the CoM
            within 3 cm of the plan), at 50 by 0.5 and at 200 by 0.27-0.28 (CoM within 5-9
            mm, wheels under 171 rad/s); a recovery horizon's motion, which has no
            time-indexed plan to fall back on, needs the acceleration realised.
            ``w_ori`` is 0.2 (0.5 at ``w_com`` 10, 1.0 before that): at 0.5 with ``w_com`` 200 the
            QP still missed the horizon's CoM acceleration in pushed runs (a 10 N s backward push
            fell, recovered at 0.2). At ``w_com`` 10: with 1.0 the upright torso is bought with
            wheel momentum, 420-520 rad/s in the pushed test runs; with 0.1 the wheels do more of
            the CoM tracking, long walks drift (500-700 rad/s after 25 steps on convex ground) and
            pushes move the next foothold less. With 0.5 the tests' walks stay under 400 rad/s (the
            100 N lateral push of tests/test_sim_robust.py reaches 396) and 25-step walks under 300,
            the torso within 1 degree of upright.
        w_vdot, w_u, w_f: regularisation weights on vdot, u, f.
        wheel_kd: wheel speed damping (1/s) of the wheel task ``wdot = -wheel_kd w``
            (``wdot`` the wheel's acceleration relative to the torso), weight ``w_wheel``.
        wheel_momentum_gain: momentum management while walking (1/s): the CoM target leans
            so that gravity spins the wheels down at this rate (``_momentum_dump_offset``).
            0.25, with ``w_wheel`` 2e-4 (scaled with ``w_com``): the demo's 25-step circular
            walk (``psp demo``) saturated both wheels at 400 rad/s and fell at step 22
            without either, at step 25 with only one of them, and walked with both (wheels
            under 260 rad/s). With ``w_com`` 10 the lean made some walks fall.
        wheel_momentum_gain_standing: the same in the final double support (1/s), where the
            CoM target is also kept on the line between the feet (``_com_target``): without
            it the QP held the CoM 1-2 cm off that line with the wheels, which then spun up
            without end (the 25-step walks ended at 600-700 rad/s). 0.5: at 1.0 the torso
            tilted up to 0.46 rad while the demo's walk dumped 200 rad/s of wheel speed at
            its end, 0.34 at 0.5.
        wheel_momentum_offset_max_m: bound on that lean (m).
        wheel_limit_time_s: the wheels' speed-limit margin (s): towards its limit a wheel may
            get at most the torque that would bring it there in this time (so the torque that
            spins it further falls linearly to 0 at the limit; ``wheel_torque_bounds``).
        w_ff_force: weight (1/N^2; the tasks' residuals are in m/s^2 and rad/s^2) of the
            feedforward pulling each stance contact force towards that foot's planned force
            plus its share of the CoM feedback (``_planned_stance_forces``; off when the
            reference has no forces). 6e-3, scaled with ``w_com`` (3e-4 at ``w_com`` 10): on
            the tests' convex walk it brings the contact forces 31 % closer to the plan's
            (22.7 vs 32.6 N RMS), the CoM error unchanged (2.4 mm).
        w_ff_wheel: weight (1/(N m)^2) pulling the wheel motor torques towards the ones that
            exert the plan's flywheel torque on the torso (``planned_wheel_torques``). Small
            (2e-2, scaled with ``w_com``): 10x that brings them 24 % closer to the plan's
            (6.5 vs 8.7 N m RMS) on that walk.
        stance_kd: contact velocity damping (1/s) in the stance constraint.
        mu_margin: fraction of the friction coefficient used by the QP's friction pyramid
            (``pyramid_sides`` faces inscribed in the cone of ``mu_margin mu``: the largest
            planned ``|f_t| / f_n`` is ``mu_margin mu / cos(pi / sides)``).
        pyramid_sides: number of faces of that pyramid (4 or 8; 8 loses less of the cone and
            bounds the diagonal ratio, which 4 faces let reach ``sqrt 2 mu_margin mu``).
        f_normal_min_n, f_normal_max_n: normal force bounds of a stance foot (N).
        f_normal_hold_n: in double support the least normal force of each stance foot (N),
            so that a lightly loaded foot does not chatter on its contact; it ramps down to
            ``f_normal_min_n`` over ``liftoff_ramp_s`` before the foot's planned liftoff.
            Off by default (= ``f_normal_min_n``): with the soft landings it is not needed for
            the friction cone, and 15-25 N cost push margin (the demo plan fell at 130 N with
            it, recovered without).
        touchdown_ramp_s: a newly landed foot's friction limit grows from
            ``touchdown_mu_scale`` of the pyramid's to all of it over this time (s) (the QP
            does not ask the fresh contact for tangential force while its load builds up).
        touchdown_force_n: normal force that marks a touchdown (N) ...
        touchdown_height_m: ... or any contact force (> 1 N) with the foot centre less than
            this above its target (m).
        swing_clearance_m: swing apex above the highest obstacle (m).
        min_swing_time_s: shortest swing (s).
        step_adjust_gain: fraction of the predicted capture-point (DCM) error at touchdown
            added to the swing foot's target (0 = land exactly on the planned foothold).
        step_adjust_max_m: bound on that horizontal adjustment (m).
        step_adjust_deadband_m: predicted errors smaller than this are ignored (the QP's CoM
            tracking handles them); larger ones are corrected beyond it (m).
        foothold_margin_m: adjusted footholds stay this far inside the planned block (m).
        robust_dp: apply the first stage of the robust controller (its DP command as a CoM
            acceleration change, :mod:`psp_opt.sim.robust`) in single support, when the
            controller was given a :class:`~psp_opt.sim.robust.RobustLayer`.
        lateral_dp: the robust controller's lateral DP policies (``tau_x``, roll wheel).
        replacement: ``"robust"``: the robust controller's second stage (recovery horizons of
            footholds and switch times, :mod:`psp_opt.control.stepping`; the capture-point rule
            only on a step the controller gave up, logged); ``"dcm"``: the capture-point (DCM)
            rule above on every step; ``"none"``.
        replacement_min_m: re-placements smaller than this do not count as re-placed (m).
        retarget_until: swing progress (0..1) after which the swing target is frozen, so that
            the foot does not land moving sideways.
        retime_until: swing progress (0..1) after which a recovery horizon no longer moves the
            swing's touchdown time (a late change speeds the descent up: the foot then landed
            sliding). Its target follows the horizon up to ``retarget_until``: freezing it at
            0.5 too made the 12 N s lateral push of tests/test_sim_robust.py fall.
    """

    period_s: float = 0.002
    com_kp: float = 60.0
    com_kd: float = 16.0
    ori_kp: float = 150.0
    ori_kd: float = 25.0
    swing_kp: float = 600.0
    swing_kd: float = 50.0
    w_com: float = 200.0
    w_ori: float = 0.2
    w_swing: float = 5.0
    w_wheel: float = 2e-4
    w_vdot: float = 1e-4
    w_u: float = 1e-6
    w_f: float = 1e-6
    wheel_kd: float = 1.0
    wheel_momentum_gain: float = 0.25
    wheel_momentum_gain_standing: float = 0.5
    wheel_momentum_offset_max_m: float = 0.03
    wheel_limit_time_s: float = 0.02
    w_ff_force: float = 6e-3
    w_ff_wheel: float = 2e-2
    stance_kd: float = 10.0
    mu_margin: float = 0.65
    pyramid_sides: int = 8
    f_normal_min_n: float = 5.0
    f_normal_max_n: float = 1500.0
    f_normal_hold_n: float = 5.0
    liftoff_ramp_s: float = 0.04
    touchdown_ramp_s: float = 0.04
    touchdown_mu_scale: float = 0.3
    touchdown_force_n: float = 15.0
    touchdown_height_m: float = 0.003
    swing_clearance_m: float = 0.06
    min_swing_time_s: float = 0.15
    step_adjust_gain: float = 1.0
    step_adjust_max_m: float = 0.25
    step_adjust_deadband_m: float = 0.08
    foothold_margin_m: float = 0.03
    robust_dp: bool = True
    lateral_dp: bool = True
    replacement: str = "robust"
    replacement_min_m: float = 0.01
    retarget_until: float = 0.7
    retime_until: float = 0.5

    def __post_init__(self) -> None:
        if self.replacement not in REPLACEMENT_RULES:
            raise InvalidParameterError(
                f"replacement must be one of {REPLACEMENT_RULES}, got {self.replacement!r}"
            )


@dataclass(frozen=True)
class FootMode:
    """Mode of one foot.

    Attributes:
        foot: ``"left"``/``"right"``.
        in_stance: True in stance.
        interval_index: index in ``reference.intervals_of(foot)`` of the current stance (stance)
            or of the targeted next stance (swing); -1 if none.
        contact_W: (3,) contact point in stance (m), or None.
        normal_W: (3,) contact normal in stance.
        swing: the swing trajectory (swing), or None.
        replaced: the swing target is a re-placed foothold (second stage or DCM rule).
        since_s: time the mode began (touchdown or liftoff) (s); -inf for the initial mode.
    """

    foot: str
    in_stance: bool
    interval_index: int
    contact_W: np.ndarray | None = None
    normal_W: np.ndarray | None = None
    swing: SwingTrajectory | None = None
    replaced: bool = False
    since_s: float = -math.inf


@dataclass(frozen=True)
class TouchdownRecord:
    """One detected touchdown: plan step, foot, time (s), contact points (3,) (m).

    ``planned_W`` is the foothold in force when the foot landed (the swing's target, after any
    re-placement); ``plan_W`` is the plan's original foothold of that step; ``replaced`` is
    True if the swing target had been re-placed (beyond the plan's translation ``offset_W``).
    """

    step: int
    foot: str
    t_s: float
    planned_W: np.ndarray
    actual_W: np.ndarray
    plan_W: np.ndarray | None = None
    replaced: bool = False


@dataclass(frozen=True)
class ControllerMemory:
    """The controller's abstract state.

    ``offset_W`` (3,) is the horizontal translation of the plan being executed: after a foot
    lands off its planned foothold (step adjustment), the rest of the plan (CoM reference and
    later footholds) is executed translated by the landing error.
    """

    feet: tuple[FootMode, ...]
    touchdowns: tuple[TouchdownRecord, ...] = ()
    qp_failures: int = 0
    offset_W: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def replacements(self) -> int:
        """Number of touchdowns on a re-placed foothold."""
        return sum(td.replaced for td in self.touchdowns)

    def mode(self, foot: str) -> FootMode:
        return next(m for m in self.feet if m.foot == foot)


@dataclass
class ControllerStats:
    """Diagnostics (mutable): wall time per QP tick (s) and the first stage's log."""

    tick_wall_s: list = field(default_factory=list)
    robust: list = field(default_factory=list)
    """The robust controller's log per single-support tick: ``(t, step, sigma, omega, tau_y,
    tracking, tau_x)`` (``tracking`` 1 in plan tracking, 0 while a recovery horizon runs)."""
    loaded_normal_n: float = math.inf
    """Contacts above this normal force (N) enter ``friction_ticks`` (set by the simulator)."""
    friction_ticks: list = field(default_factory=list)
    """Per tick, the largest ``|f_t| / f_n`` of the feet's loaded point contacts (0 if none)."""
    com_task: list = field(default_factory=list)
    """Per solved tick ``(t, a_des (3), a_qp (3))``: the CoM acceleration the QP was asked
    for and the one its solution makes (m/s^2, world)."""
    wheels: list = field(default_factory=list)
    """Per tick ``(t, w_pitch, w_roll, u_pitch, u_roll, saturated_pitch, saturated_roll)``:
    wheel speeds relative to the torso (rad/s), motor torques (N m) and 0/1 saturation flags
    (see ``_log_wheels``)."""


def wheel_motor_torques(R_WT: np.ndarray, flywheel_torque_W: np.ndarray) -> np.ndarray:
    """Motor torques (2,) of the (pitch, roll) wheels that exert ``flywheel_torque_W`` (3,)
    on the torso (the torque of the wheels on the body: psp-plan/1's ``flywheel_torque``).

    ``R_WT`` (3, 3) is the torso's orientation; the pitch wheel spins about its y axis, the
    roll wheel about its x axis. A motor torque ``u`` about a wheel's axis ``a`` acts ``+u a``
    on the wheel and ``-u a`` on the torso, so ``u = -a . flywheel_torque_W``; the part of
    the torque along the torso's z axis, which no wheel makes, is dropped.
    """
    R = np.asarray(R_WT, float)
    tau = np.asarray(flywheel_torque_W, float)
    return np.array([-(R[:, 1] @ tau), -(R[:, 0] @ tau)])


def foot_contact_forces_W(plant, contact_results, foot_bodies: dict) -> dict:
    """Net contact force (3,) on each foot body, world frame (N), from ``ContactResults``.

    ``PointPairContactInfo.contact_force()`` acts on body B; it is negated when the foot is A.
    """
    out = {foot: np.zeros(3) for foot in foot_bodies}
    index_to_foot = {body.index(): foot for foot, body in foot_bodies.items()}
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyB_index() in index_to_foot:
            out[index_to_foot[info.bodyB_index()]] += info.contact_force()
        elif info.bodyA_index() in index_to_foot:
            out[index_to_foot[info.bodyA_index()]] -= info.contact_force()
    return out


def loaded_friction_ratio(contact_results, foot_bodies: dict, min_normal_n: float) -> float:
    """Largest ``|f_t| / f_n`` over the feet's point contacts with ``f_n >= min_normal_n``."""
    feet = {body.index() for body in foot_bodies.values()}
    out = 0.0
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyA_index() not in feet and info.bodyB_index() not in feet:
            continue
        f = np.asarray(info.contact_force())
        n = np.asarray(info.point_pair().nhat_BA_W)
        fn = abs(float(f @ n))
        if fn >= min_normal_n:
            out = max(out, float(np.linalg.norm(f - (f @ n) * n)) / fn)
    return out


def _check_same_layout(plant, model_plant) -> None:
    """Raise unless ``model_plant`` has ``plant``'s state size, actuators and robot bodies
    (same names at the same indices)."""
    sizes = [
        (p.num_positions(), p.num_velocities(), p.num_actuators()) for p in (plant, model_plant)
    ]
    names = ("torso", *WHEELS, *(f"{s}_shin" for s in SIDES))
    index = [[p.GetBodyByName(n).index() for n in names] for p in (plant, model_plant)]
    if sizes[0] != sizes[1] or index[0] != index[1]:
        raise InvalidParameterError(
            f"the controller's plant (sizes {sizes[1]}, bodies {index[1]}) does not match the "
            f"simulated plant's (sizes {sizes[0]}, bodies {index[0]})"
        )


class WholeBodyController(LeafSystem):
    """Whole-body QP tracking a :class:`SampledReference` (see module docstring).

    Ports: input ``state`` (plant state), input ``contact_results`` (``ContactResults``),
    output ``actuation`` (nu), held between ticks.

    ``plant`` is the simulated plant (its state and contact results arrive on the ports);
    ``model_plant``, if given, is the controller's own model of the robot (a finalized plant
    with the same biped, parsed first, so bodies, joints and actuators have the same indices):
    the QP's dynamics, Jacobians and CoM come from it (:mod:`psp_opt.sim.world_model`).
    """

    def __init__(
        self,
        plant,
        reference: SampledReference,
        terrain=None,
        gains=None,
        robust=None,
        model_plant=None,
    ):
        super().__init__()
        self._robust = robust
        self._com_target_override = None
        if model_plant is not None:
            _check_same_layout(plant, model_plant)
            plant = model_plant
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._ref = reference
        self._terrain = terrain
        self._gains = gains or ControllerGains()
        self._robot = reference.robot
        self.stats = ControllerStats()
        if robust is not None:
            self.stats.robust = robust.log
        self._world = plant.world_frame()
        self._torso = plant.GetBodyByName("torso")
        self._feet = {s: plant.GetBodyByName(f"{s}_shin") for s in SIDES}
        self._nv, self._nu = plant.num_velocities(), plant.num_actuators()
        self._B = plant.MakeActuationMatrix()
        self._u_max = np.array(
            [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
        )
        wheels = [plant.GetJointByName(n) for n in WHEELS]
        self._wheel_v = [j.velocity_start() for j in wheels]
        self._wheel_u = [plant.GetJointActuatorByName(f"{n}_motor").input_start() for n in WHEELS]
        self._wheel_max = np.array([j.velocity_upper_limits()[0] for j in wheels])
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        for k, v in (("eps_abs", 1e-5), ("eps_rel", 1e-5), ("max_iter", 4000)):
            self._options.SetOption(OsqpSolver.id(), k, v)
        self._x_guess = None
        self._dp_accel = np.zeros(3)
        self._com_feedback_W = np.zeros(3)

        self._state_port = self.DeclareVectorInputPort(
            "state", plant.num_positions() + plant.num_velocities()
        )
        self._contact_port = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self._u_index = self.DeclareDiscreteState(self._nu)
        self._mem_index = self.DeclareAbstractState(AbstractValue.Make(self.initial_memory()))
        self.DeclareVectorOutputPort("actuation", BasicVector(self._nu), self._calc_actuation)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._gains.period_s, 0.0, self._update)

    # ---- modes -----------------------------------------------------------------------------

    def initial_memory(self) -> ControllerMemory:
        """Modes at t = 0 from the reference's schedule and initial foot positions."""
        feet = []
        for foot in SIDES:
            ivs = self._ref.intervals_of(foot)
            idx = next(
                (i for i, iv in enumerate(ivs) if iv.touchdown_time_s <= 0.0 < iv.liftoff_time_s),
                None,
            )
            if idx is not None:
                feet.append(
                    FootMode(foot, True, idx, self._ref.initial_foot_W(foot), ivs[idx].normal_W)
                )
            else:
                nxt = next((i for i, iv in enumerate(ivs) if iv.touchdown_time_s > 0.0), -1)
                start = self._ref.initial_foot_W(foot) + np.array([0, 0, FOOT_RADIUS_M])
                feet.append(FootMode(foot, False, nxt, swing=self._make_swing(foot, nxt, start, 0)))
        return ControllerMemory(tuple(feet))

    def _foothold(self, iv, shift_W) -> np.ndarray:
        """Planned foothold of ``iv`` moved horizontally by ``shift_W``, kept on its block."""
        p = np.asarray(iv.foothold_W, float)
        d = np.array([shift_W[0], shift_W[1], 0.0])
        n = np.linalg.norm(d)
        if n > self._gains.step_adjust_max_m:
            d *= self._gains.step_adjust_max_m / n
        if self._terrain is None:
            return p + d
        i = self._terrain.block_index_at(p[0], p[1])
        if i is None:
            return p
        block = self._terrain.blocks[i]
        for _ in range(12):
            q = p + d
            if block.contains(q[0], q[1], self._gains.foothold_margin_m):
                return np.array([q[0], q[1], block.height_at(q[0], q[1])])
            d *= 0.6
        return p

    def _shift_s(self) -> float:
        """The plan's clock minus the simulation's (s): nonzero after a recovery horizon."""
        return self._robust.time_shift_s if self._robust is not None else 0.0

    def _liftoff_time(self, m: FootMode) -> float:
        """Simulation time (s) stance foot ``m`` lifts off: a recovery horizon's, else the
        plan's (shifted to the simulation clock)."""
        iv = self._ref.intervals_of(m.foot)[m.interval_index]
        if self._robust is not None:
            t = self._robust.liftoff_time(iv.step)
            if t is not None:
                return t
        return iv.liftoff_time_s - self._shift_s()

    def _horizon_target(self, iv):
        """The recovery horizon's :class:`~psp_opt.sim.robust.SwingTarget` of ``iv``'s step."""
        if self._robust is None or self._gains.replacement != "robust":
            return None
        return self._robust.swing_target(iv.step)

    def _make_swing(self, foot, idx, start_W, t_s, offset_W=None) -> SwingTrajectory | None:
        ivs = self._ref.intervals_of(foot)
        if idx < 0 or idx >= len(ivs):
            return None
        iv = ivs[idx]
        offset_W = np.zeros(3) if offset_W is None else offset_W
        g = self._gains
        horizon = self._horizon_target(iv)
        if horizon is not None:
            target = horizon.foothold_W + FOOT_RADIUS_M * np.asarray(iv.normal_W)
            t_td = horizon.touchdown_time_s
        else:
            target = self._foothold(iv, offset_W) + FOOT_RADIUS_M * np.asarray(iv.normal_W)
            t_td = iv.touchdown_time_s - self._shift_s()
        return self._swing(start_W, target, t_s, max(t_td, t_s + g.min_swing_time_s))

    def _swing(self, start_W, target_W, t0_s, t1_s) -> SwingTrajectory:
        g = self._gains
        apex = swing_apex_z(self._terrain, start_W, target_W, g.swing_clearance_m, FOOT_RADIUS_M)
        traj = SwingTrajectory(np.array(start_W), np.asarray(target_W, float), t0_s, t1_s, apex)
        return earliest_apex(traj, self._terrain, g.swing_clearance_m, FOOT_RADIUS_M)

    def _update_modes(
        self, t, mem: ControllerMemory, forces_W, foot_pos_W, com=None
    ) -> ControllerMemory:
        """Touchdowns, liftoffs and swing retargeting; ``com`` = (p, v) of the CoM or None."""
        g = self._gains
        feet = {m.foot: m for m in mem.feet}
        touchdowns = list(mem.touchdowns)
        # Touchdowns first.
        for foot, m in feet.items():
            if m.in_stance or m.swing is None:
                continue
            ivs = self._ref.intervals_of(foot)
            iv = ivs[m.interval_index]
            n = np.asarray(iv.normal_W)
            progress = (t - m.swing.t0_s) / (m.swing.t1_s - m.swing.t0_s)
            fn = float(forces_W[foot] @ n)
            height = float((foot_pos_W[foot] - m.swing.target_W) @ n)
            touching = fn > g.touchdown_force_n or (fn > 1.0 and height < g.touchdown_height_m)
            if progress > 0.5 and touching:
                actual = foot_pos_W[foot] - FOOT_RADIUS_M * n
                in_force = np.asarray(m.swing.target_W) - FOOT_RADIUS_M * n
                feet[foot] = FootMode(foot, True, m.interval_index, actual, n, since_s=t)
                touchdowns.append(
                    TouchdownRecord(
                        iv.step,
                        foot,
                        t,
                        in_force,
                        actual,
                        np.asarray(iv.foothold_W, float),
                        m.replaced,
                    )
                )
                off = actual - np.asarray(iv.foothold_W)
                mem = replace(mem, offset_W=np.array([off[0], off[1], 0.0]))
                if self._robust is not None and com is not None:
                    self._robust.touchdown(t, iv.step, actual, com[0], com[1], iv.touchdown_time_s)
        # Then liftoffs.
        for foot, m in feet.items():
            other = feet["right" if foot == "left" else "left"]
            if not m.in_stance or not other.in_stance:
                continue
            if t >= self._liftoff_time(m):
                nxt = m.interval_index + 1
                start = foot_pos_W[foot]
                feet[foot] = FootMode(
                    foot,
                    False,
                    nxt,
                    swing=self._make_swing(foot, nxt, start, t, mem.offset_W),
                    since_s=t,
                )
        # Step adjustment (second stage): retarget swing feet.
        if g.replacement != "none" and com is not None:
            for foot, m in feet.items():
                if m.in_stance or m.swing is None:
                    continue
                if (t - m.swing.t0_s) / (m.swing.t1_s - m.swing.t0_s) > g.retarget_until:
                    continue
                feet[foot] = self._retarget(t, mem, com, m, foot_pos_W[foot])
        return replace(mem, feet=tuple(feet[s] for s in SIDES), touchdowns=tuple(touchdowns))

    def _retarget(self, t, mem, com, m: FootMode, foot_W) -> FootMode:
        """Swing foot ``m`` with its target (and, for a recovery horizon, its touchdown time)
        updated by the second stage in force (see ``ControllerGains.replacement``)."""
        g = self._gains
        iv = self._ref.intervals_of(m.foot)[m.interval_index]
        n = np.asarray(iv.normal_W)
        horizon = self._horizon_target(iv)
        if horizon is not None:
            target = horizon.foothold_W + FOOT_RADIUS_M * n
            sw = m.swing
            if (t - sw.t0_s) / (sw.t1_s - sw.t0_s) < g.retime_until:
                sw = retimed(sw, t, horizon.touchdown_time_s, 0.5 * g.min_swing_time_s)
            return replace(m, swing=replace(sw, target_W=target), replaced=True)
        robust = g.replacement == "robust" and self._robust is not None
        if robust and not self._robust.fell_back(iv.step):
            return m
        err = self._replacement_dcm(t, mem, com, m)
        target = self._foothold(iv, mem.offset_W + err) + FOOT_RADIUS_M * n
        moved = bool(np.linalg.norm(err) > g.replacement_min_m)
        return replace(m, swing=replace(m.swing, target_W=target), replaced=moved)

    def _replacement_dcm(self, t, mem, com, m) -> np.ndarray:
        """Capture-point rule: predicted DCM error at touchdown beyond the dead band (3,)."""
        g = self._gains
        ref = self._ref.sample(t + self._shift_s())
        om = self._robot.omega_nominal
        xi = com[0] + com[1] / om
        xi_ref = ref.com_W + mem.offset_W + ref.com_velocity_W / om
        err = (xi - xi_ref) * math.exp(om * max(m.swing.t1_s - t, 0.0))
        err[2] = 0.0
        size = float(np.linalg.norm(err))
        dead = g.step_adjust_deadband_m
        err = err * (max(size - dead, 0.0) / size) if size > 0 else err
        return g.step_adjust_gain * err

    def _robust_tick(self, t, mem, p_com, v_com) -> None:
        """The robust layer's output for this tick: the first stage's CoM acceleration change
        (``_dp_accel``) or, while a recovery horizon runs, the pendulum CoM target."""
        self._dp_accel = np.zeros(3)
        self._com_target_override = None
        if self._robust is None:
            return
        stance = [m for m in mem.feet if m.in_stance]
        swing = [m for m in mem.feet if not m.in_stance]
        steps = [self._ref.intervals_of(m.foot)[m.interval_index].step for m in stance]
        lift = swing[0].since_s if swing else -math.inf
        out = self._robust.tick(t, steps, p_com, v_com, lift)
        if self._gains.robust_dp:
            self._dp_accel = out.delta_acceleration_W
        self._com_target_override = out.target

    # ---- Drake callbacks ---------------------------------------------------------------------

    def _calc_actuation(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._u_index).get_value())

    def _update(self, context, state):
        t0 = time.perf_counter()
        t = context.get_time()
        x = self._state_port.Eval(context)
        self._plant.SetPositionsAndVelocities(self._ctx, x)
        contact = self._contact_port.Eval(context)
        forces = foot_contact_forces_W(self._plant, contact, self._feet)
        if math.isfinite(self.stats.loaded_normal_n):
            self.stats.friction_ticks.append(
                loaded_friction_ratio(contact, self._feet, self.stats.loaded_normal_n)
            )
        foot_pos = {
            f: self._plant.EvalBodyPoseInWorld(self._ctx, b).translation()
            for f, b in self._feet.items()
        }
        mem = context.get_abstract_state(self._mem_index).get_value()
        p_com = self._plant.CalcCenterOfMassPositionInWorld(self._ctx)
        v_com = self._plant.CalcCenterOfMassTranslationalVelocityInWorld(self._ctx)
        mem = self._update_modes(t, mem, forces, foot_pos, (p_com, v_com))
        self._robust_tick(t, mem, p_com, v_com)
        u, ok = self._solve_qp(t, mem)
        if not ok:
            mem = replace(mem, qp_failures=mem.qp_failures + 1)
            u = context.get_discrete_state(self._u_index).get_value().copy()
        state.get_mutable_discrete_state().get_mutable_vector(self._u_index).SetFromVector(u)
        state.get_mutable_abstract_state(self._mem_index).set_value(mem)
        self.stats.tick_wall_s.append(time.perf_counter() - t0)
        return EventStatus.Succeeded()

    # ---- the QP ------------------------------------------------------------------------------

    def _point_jacobian(self, body, p_W):
        """Translational Jacobian (3, nv) and bias acceleration (3,) of the body point at p_W."""
        plant, ctx, W = self._plant, self._ctx, self._world
        X_WB = plant.EvalBodyPoseInWorld(ctx, body)
        p_B = X_WB.inverse().multiply(p_W)
        F = body.body_frame()
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, F, p_B, W, W)
        b = plant.CalcBiasTranslationalAcceleration(ctx, JacobianWrtVariable.kV, F, p_B, W, W)
        return J, b.reshape(3)

    def _task(self, prog, X, J, b_des, weight) -> None:
        """Cost ``weight |J vdot - b_des|^2`` (``J`` acts on the vdot block of ``X``)."""
        A = np.zeros((J.shape[0], X.size))
        A[:, : self._nv] = J
        s = math.sqrt(weight)
        prog.Add2NormSquaredCost(s * A, s * b_des, X)

    def _pyramid_rows(self, t, m, n, cols, nx, mu, n_stance):
        """Friction pyramid and normal-force rows ``(A, lb, ub)`` of stance foot ``m``."""
        g = self._gains
        t1 = np.cross(n, [0.0, 1.0, 0.0])
        if np.linalg.norm(t1) < 1e-6:
            t1 = np.cross(n, [1.0, 0.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        age = t - m.since_s
        mu_k = mu * min(
            1.0, g.touchdown_mu_scale + (1.0 - g.touchdown_mu_scale) * age / g.touchdown_ramp_s
        )
        rows, lb, ub = [], [], []
        half = max(g.pyramid_sides // 2, 2)
        for j in range(half):
            th = math.pi * j / half
            tj = math.cos(th) * t1 + math.sin(th) * t2
            for sgn in (1.0, -1.0):
                row = np.zeros(nx)
                row[cols] = mu_k * n - sgn * tj
                rows.append(row)
                lb.append(0.0)
                ub.append(np.inf)
        f_lo = g.f_normal_min_n
        if n_stance == 2:
            t_lo = self._liftoff_time(m)
            hold = min(1.0, max(0.0, (t_lo - t) / g.liftoff_ramp_s))
            f_lo = max(f_lo, g.f_normal_hold_n * hold)
        row = np.zeros(nx)
        row[cols] = n
        rows.append(row)
        lb.append(f_lo)
        ub.append(g.f_normal_max_n)
        return rows, lb, ub

    def _add_dynamics_and_contacts(self, prog, X, t, stance, v) -> None:
        """Equations of motion, non-accelerating stance contacts, friction pyramids."""
        plant, ctx, g = self._plant, self._ctx, self._gains
        nv, nu, nx = self._nv, self._nu, X.size
        A_dyn = np.zeros((nv, nx))
        A_dyn[:, :nv] = plant.CalcMassMatrix(ctx)
        A_dyn[:, nv : nv + nu] = -self._B
        mu = g.mu_margin * self._robot.friction_coefficient
        A_fric, lb_fric, ub_fric = [], [], []
        A_eq, b_eq = [], []
        for k, m in enumerate(stance):
            body = self._feet[m.foot]
            p_foot = plant.EvalBodyPoseInWorld(ctx, body).translation()
            n = np.asarray(m.normal_W, float)
            Jc, bc = self._point_jacobian(body, p_foot - FOOT_RADIUS_M * n)
            cols = slice(nv + nu + 3 * k, nv + nu + 3 * k + 3)
            A_dyn[:, cols] = -Jc.T
            A_st = np.zeros((3, nx))
            A_st[:, :nv] = Jc
            A_eq.append(A_st)
            b_eq.append(-bc - g.stance_kd * (Jc @ v))
            rows, lb, ub = self._pyramid_rows(t, m, n, cols, nx, mu, len(stance))
            A_fric += rows
            lb_fric += lb
            ub_fric += ub
        A_eq.insert(0, A_dyn)
        b_eq.insert(0, plant.CalcGravityGeneralizedForces(ctx) - plant.CalcBiasTerm(ctx))
        prog.AddLinearEqualityConstraint(np.vstack(A_eq), np.concatenate(b_eq), X)
        if A_fric:
            prog.AddLinearConstraint(np.array(A_fric), np.array(lb_fric), np.array(ub_fric), X)

    def _add_tracking_costs(self, prog, X, t, mem, ref, v) -> None:
        """CoM, torso orientation and swing-foot acceleration tasks."""
        plant, ctx, W, g = self._plant, self._ctx, self._world, self._gains
        p_com = plant.CalcCenterOfMassPositionInWorld(ctx)
        J_com = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, W, W
        )
        b_com = plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, JacobianWrtVariable.kV, W, W
        )
        v_com = J_com @ v
        pend = self._com_target_override
        if pend is not None:  # a recovery horizon: the pendulum is the target
            a_com = (
                pend.com_acceleration_W
                + g.com_kp * (pend.com_W - p_com)
                + g.com_kd * (pend.com_velocity_W - v_com)
            )
        else:
            a_com = (
                ref.com_acceleration_W
                + g.com_kp * (self._com_target(mem, ref, v) - p_com)
                + g.com_kd * (ref.com_velocity_W - v_com)
                + self._dp_accel
            )
        self._task(prog, X, J_com, a_com - b_com, g.w_com)
        self._com_task = (J_com, b_com, a_com)
        self._com_feedback_W = a_com - ref.com_acceleration_W
        # Torso orientation.
        X_WT = plant.EvalBodyPoseInWorld(ctx, self._torso)
        R_des = RotationMatrix.MakeZRotation(ref.heading_rad)
        aa = R_des.multiply(X_WT.rotation().inverse()).ToAngleAxis()
        err_W = aa.axis() * aa.angle()
        J_t = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, self._torso.body_frame(), np.zeros(3), W, W
        )[:3]
        b_t = plant.CalcBiasSpatialAcceleration(
            ctx, JacobianWrtVariable.kV, self._torso.body_frame(), np.zeros(3), W, W
        ).rotational()
        alpha = g.ori_kp * err_W - g.ori_kd * (J_t @ v)
        self._task(prog, X, J_t, alpha - b_t, g.w_ori)
        # Swing feet.
        for m in mem.feet:
            if m.in_stance or m.swing is None:
                continue
            body = self._feet[m.foot]
            p_foot = plant.EvalBodyPoseInWorld(ctx, body).translation()
            Jf, bf = self._point_jacobian(body, p_foot)
            pd, vd, ad = m.swing.evaluate(t)
            a_des = ad + g.swing_kp * (pd - p_foot) + g.swing_kd * (vd - Jf @ v)
            self._task(prog, X, Jf, a_des - bf, g.w_swing)

    # ---- wheels and feedforward ----------------------------------------------------------------

    def wheel_torque_bounds(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque bounds (2,), (2,) of the (pitch, roll) wheel motors at wheel speeds ``w`` (2,).

        The effort limit, and the speed limit ``w_max``: a wheel spinning towards ``+-w_max``
        may get at most the torque that brings it to the limit in ``wheel_limit_time_s``,
        ``I (w_max -+ w) / T``, so the torque that would spin it further falls linearly to 0
        at the limit; past the limit (the torso turning under a wheel without torque) the
        motor must brake it back at that rate. The torque that slows a wheel is not limited.
        """
        I, T = self._robot.flywheel_inertia_kgm2, self._gains.wheel_limit_time_s
        u_max, w_max = self._u_max[self._wheel_u], self._wheel_max
        w = np.asarray(w, float)
        hi = np.clip(I * (w_max - w) / T, -u_max, u_max)
        lo = np.clip(-I * (w_max + w) / T, -u_max, u_max)
        return lo, hi

    def planned_wheel_torques(self, flywheel_torque_W: np.ndarray) -> np.ndarray:
        """:func:`wheel_motor_torques` for the torso's current orientation."""
        R = self._plant.EvalBodyPoseInWorld(self._ctx, self._torso).rotation().matrix()
        return wheel_motor_torques(R, flywheel_torque_W)

    def wheel_momentum_W(self, w: np.ndarray) -> np.ndarray:
        """Angular momentum (3,) of the wheels' spin relative to the torso at speeds ``w`` (2,)
        (N m s, world frame): ``I (w_pitch y_T + w_roll x_T)``."""
        R = self._plant.EvalBodyPoseInWorld(self._ctx, self._torso).rotation().matrix()
        return self._robot.flywheel_inertia_kgm2 * (w[0] * R[:, 1] + w[1] * R[:, 0])

    def _standing_segment(self, mem) -> tuple[np.ndarray, np.ndarray] | None:
        """The two contact points (3,), (3,) when both feet are down for good (their planned
        stances never end: the final double support), else None."""
        if not all(m.in_stance and m.contact_W is not None for m in mem.feet):
            return None
        if any(
            math.isfinite(self._ref.intervals_of(m.foot)[m.interval_index].liftoff_time_s)
            for m in mem.feet
        ):
            return None
        a, b = (np.asarray(m.contact_W, float) for m in mem.feet)
        return a, b

    def _com_target(self, mem, ref, v) -> np.ndarray:
        """CoM position target (3,): the reference moved by the plan's offset, plus the
        momentum-management lean (``_momentum_dump_offset``).

        Standing on both feet for good, the target is first brought (horizontally) onto the
        segment between the contact points: off that line the point feet cannot hold the
        CoM and the wheels would have to, spinning up without end. There the lean uses
        ``wheel_momentum_gain_standing``: only leaning can hand the wheels' momentum about
        that line to the ground.
        """
        g = self._gains
        p = ref.com_W + mem.offset_W
        segment = self._standing_segment(mem)
        if segment is None:
            return p + self._momentum_dump_offset(v, g.wheel_momentum_gain)
        a, b = segment
        d = (b - a)[:2]
        s = float(np.clip((p[:2] - a[:2]) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
        p = p.copy()
        p[:2] = a[:2] + s * d
        return p + self._momentum_dump_offset(v, g.wheel_momentum_gain_standing)

    def _momentum_dump_offset(self, v, gain: float) -> np.ndarray:
        """CoM position offset (3,) (m) that hands the wheels' momentum ``h`` to the ground.

        With the CoM held ``e`` (horizontal) off its reference, gravity on the displaced
        pendulum makes the contact force's moment about the CoM change by ``-m g (e x e_z)``;
        with ``e = gain (e_z x h) / (m g)`` that is ``-gain h``, which (the body kept
        upright) spins the wheels down at that rate (1/s). Its norm is bounded by
        ``wheel_momentum_offset_max_m``.
        """
        if gain <= 0:
            return np.zeros(3)
        h = self.wheel_momentum_W(v[self._wheel_v])
        e = gain * np.cross([0.0, 0.0, 1.0], h) / self._robot.weight_n
        e[2] = 0.0
        n = float(np.linalg.norm(e))
        if n > self._gains.wheel_momentum_offset_max_m:
            e *= self._gains.wheel_momentum_offset_max_m / n
        return e

    def _add_wheel_and_feedforward_costs(self, prog, X, stance, ref, v, lo, hi) -> None:
        """Wheel momentum management (``wdot = -wheel_kd w``), and the plan's feedforward:
        each stance force towards its foot's planned force, the wheel torques towards the
        planned flywheel torque (within the speed-limited bounds ``lo``, ``hi``)."""
        g = self._gains
        nv, nu, nx = self._nv, self._nu, X.size
        Jw = np.zeros((2, nv))
        Jw[[0, 1], self._wheel_v] = 1.0
        self._task(prog, X, Jw, -g.wheel_kd * v[self._wheel_v], g.w_wheel)
        if g.w_ff_wheel > 0:
            A = np.zeros((2, nx))
            A[[0, 1], [nv + self._wheel_u[0], nv + self._wheel_u[1]]] = 1.0
            u_ff = np.clip(self.planned_wheel_torques(ref.flywheel_torque_W), lo, hi)
            s = math.sqrt(g.w_ff_wheel)
            prog.Add2NormSquaredCost(s * A, s * u_ff, X)
        for k, f_ff in self._planned_stance_forces(stance, ref):
            A = np.zeros((3, nx))
            A[:, nv + nu + 3 * k : nv + nu + 3 * k + 3] = np.eye(3)
            s = math.sqrt(g.w_ff_force)
            prog.Add2NormSquaredCost(s * A, s * f_ff, X)

    def _planned_stance_forces(self, stance, ref) -> list:
        """``(k, f)`` per stance contact ``k`` with a planned force: the plan's force of that
        foot plus its share (the plan's normal-force share among the stance feet) of the CoM
        feedback ``m (a_des - a_ref)``, so that the feedforward sets the plan's force
        distribution without undoing the CoM tracking. Empty without plan forces."""
        planned = ref.foot_forces_W
        if self._gains.w_ff_force <= 0 or planned is None or not stance:
            return []
        f = [np.asarray(planned.get(m.foot, np.full(3, np.nan)), float) for m in stance]
        if not all(np.all(np.isfinite(fk)) for fk in f):
            return []
        fn = np.array(
            [max(float(fk @ np.asarray(m.normal_W)), 0.0) for fk, m in zip(f, stance, strict=True)]
        )
        if fn.sum() <= 1e-6 * self._robot.weight_n:
            return []
        feedback = self._robot.mass_kg * self._com_feedback_W
        return [(k, fk + fn[k] / fn.sum() * feedback) for k, fk in enumerate(f)]

    def _log_wheels(self, t, w, u_wheel, lo, hi) -> None:
        """Append ``(t, w_pitch, w_roll, u_pitch, u_roll, sat_pitch, sat_roll)`` to
        ``stats.wheels`` (``u`` the commanded motor torques, NaN when the QP failed).

        A wheel is saturated when its speed limit lowers the torque bound in its direction of
        spin below the effort limit and the command sits on that bound (within 1 % of the
        effort limit): the controller would have spun it further.
        """
        u_max = self._u_max[self._wheel_u]
        tol = 0.01 * u_max
        bound = np.where(w >= 0.0, hi, lo)
        limited = np.abs(bound) < u_max - 1e-9
        sat = limited & (np.abs(u_wheel - bound) <= tol)
        self.stats.wheels.append((t, *map(float, w), *map(float, u_wheel), *map(float, sat)))

    def _solve_qp(self, t, mem: ControllerMemory):
        g = self._gains
        nv, nu = self._nv, self._nu
        v = self._plant.GetVelocities(self._ctx)
        stance = [m for m in mem.feet if m.in_stance]
        nx = nv + nu + 3 * len(stance)
        iu_ = slice(nv, nv + nu)
        prog = MathematicalProgram()
        X = prog.NewContinuousVariables(nx, "x")
        self._add_dynamics_and_contacts(prog, X, t, stance, v)
        w = v[self._wheel_v]
        w_lo, w_hi = self.wheel_torque_bounds(w)
        u_lo, u_hi = -self._u_max.copy(), self._u_max.copy()
        u_lo[self._wheel_u], u_hi[self._wheel_u] = w_lo, w_hi
        lb = np.full(nx, -np.inf)
        ub = np.full(nx, np.inf)
        lb[iu_], ub[iu_] = u_lo, u_hi
        prog.AddBoundingBoxConstraint(lb, ub, X)
        ref = self._ref.sample(t + self._shift_s())
        if self._com_target_override is not None:  # the plan's forces are not the horizon's
            ref = replace(ref, foot_forces_W=None, flywheel_torque_W=np.zeros(3))
        self._add_tracking_costs(prog, X, t, mem, ref, v)
        self._add_wheel_and_feedforward_costs(prog, X, stance, ref, v, w_lo, w_hi)
        reg = np.zeros(nx)
        reg[:nv], reg[iu_], reg[nv + nu :] = g.w_vdot, g.w_u, g.w_f
        prog.Add2NormSquaredCost(np.diag(np.sqrt(reg)), np.zeros(nx), X)

        guess = self._x_guess if self._x_guess is not None and len(self._x_guess) == nx else None
        result = self._solver.Solve(prog, guess, self._options)
        if not result.is_success():
            self._log_wheels(t, w, np.full(2, np.nan), w_lo, w_hi)
            return np.zeros(nu), False
        sol = result.GetSolution(X)
        self._x_guess = sol
        J, b, a_des = self._com_task
        self.stats.com_task.append((t, *a_des, *(J @ sol[:nv] + b)))
        u = np.clip(sol[iu_], u_lo, u_hi)
        self._log_wheels(t, w, u[self._wheel_u], w_lo, w_hi)
        return u, True

    # ---- accessors ---------------------------------------------------------------------------

    @property
    def model_plant(self):
        """The plant the QP's dynamics, Jacobians and CoM come from (the controller's model)."""
        return self._plant

    def memory(self, context) -> ControllerMemory:
        """The controller's memory in (its own sub-)context."""
        return context.get_abstract_state(self._mem_index).get_value()


def torso_rpy(plant, plant_context) -> np.ndarray:
    """Torso roll, pitch, yaw (3,) (rad)."""
    X_WT: RigidTransform = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("torso"))
    return RollPitchYaw(X_WT.rotation()).vector()
