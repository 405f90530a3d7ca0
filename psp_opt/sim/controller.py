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
lifts off at its planned liftoff time only if the other foot is then in stance and landed
before it (the feet alternate). Per-foot modes
and the touchdown log live in the system's abstract state (:class:`ControllerMemory`).

The controller is split by concept: its gains (:mod:`psp_opt.sim.controller_gains`), records
(:mod:`psp_opt.sim.controller_memory`), plant signals and wheel helpers
(:mod:`psp_opt.sim.plant_signals`), foot modes and swings (:mod:`psp_opt.sim.controller_modes`),
the QP (:mod:`psp_opt.sim.controller_qp`) and its wheel and feedforward costs
(:mod:`psp_opt.sim.controller_wheels`); this module is the Drake system, and every name
callers used from it is still importable from here.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.solvers import OsqpSolver, SolverOptions
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from psp_opt.sim.biped_model import SIDES
from psp_opt.sim.controller_gains import REPLACEMENT_RULES, ControllerGains
from psp_opt.sim.controller_memory import (
    ControllerMemory,
    ControllerStats,
    FootMode,
    TouchdownRecord,
)
from psp_opt.sim.controller_modes import FootModes
from psp_opt.sim.controller_qp import WholeBodyQP
from psp_opt.sim.controller_wheels import WheelsAndFeedforward
from psp_opt.sim.plant_signals import (
    WHEELS,
    YAW_WHEEL,
    check_same_layout,
    foot_contact_forces_W,
    loaded_friction_ratio,
    torso_rpy,
    wheel_motor_torques,
)
from psp_opt.sim.reference import SampledReference

__all__ = [
    "REPLACEMENT_RULES",
    "WHEELS",
    "ControllerGains",
    "ControllerMemory",
    "ControllerStats",
    "FootMode",
    "TouchdownRecord",
    "WholeBodyController",
    "foot_contact_forces_W",
    "loaded_friction_ratio",
    "torso_rpy",
    "wheel_motor_torques",
]


class WholeBodyController(FootModes, WholeBodyQP, WheelsAndFeedforward, LeafSystem):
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
            check_same_layout(plant, model_plant)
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
        yaw = plant.GetJointByName(YAW_WHEEL)
        self._yaw_v = yaw.velocity_start()
        self._yaw_u = plant.GetJointActuatorByName(f"{YAW_WHEEL}_motor").input_start()
        self._yaw_max = float(yaw.velocity_upper_limits()[0])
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

    # ---- accessors ---------------------------------------------------------------------------

    @property
    def model_plant(self):
        """The plant the QP's dynamics, Jacobians and CoM come from (the controller's model)."""
        return self._plant

    def memory(self, context) -> ControllerMemory:
        """The controller's memory in (its own sub-)context."""
        return context.get_abstract_state(self._mem_index).get_value()
