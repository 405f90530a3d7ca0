"""The whole-body QP (a mixin of :class:`psp_opt.sim.controller.WholeBodyController`).

One ``MathematicalProgram`` per tick over ``x = [vdot (nv), u (nu), f_1 .. f_k (3 each)]``:
the equations of motion, non-accelerating stance contacts, friction pyramids and normal-force
bounds, effort (and wheel speed) limits; the CoM, torso orientation and swing-foot tasks as
costs. The wheel and feedforward costs are :mod:`psp_opt.sim.controller_wheels`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import MathematicalProgram

from psp_opt.sim.biped_model import FOOT_RADIUS_M
from psp_opt.sim.controller_memory import ControllerMemory
from psp_opt.sim.swing import above_riser


class WholeBodyQP:
    """The QP of the whole-body controller: its constraints, tracking tasks and solve.

    A mixin: it uses the attributes :class:`~psp_opt.sim.controller.WholeBodyController` sets
    (the model plant ``_plant`` and its context ``_ctx``, ``_gains``, sizes ``_nv``, ``_nu``,
    the actuation matrix ``_B``, effort limits ``_u_max`` (nu,), the wheels' velocity and
    actuation indices ``_wheel_v``, ``_wheel_u``, the solver, its options and warm start) and
    the methods of :class:`~psp_opt.sim.controller_modes.FootModes` and
    :class:`~psp_opt.sim.controller_wheels.WheelsAndFeedforward`.
    """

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
            if m.replaced and self._terrain is not None:
                pd, vd, ad = above_riser(
                    self._terrain, m.swing.target_W, p_foot, pd, vd, ad, FOOT_RADIUS_M
                )
            a_des = ad + g.swing_kp * (pd - p_foot) + g.swing_kd * (vd - Jf @ v)
            self._task(prog, X, Jf, a_des - bf, g.w_swing)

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
        u_lo[self._yaw_u], u_hi[self._yaw_u] = self.yaw_wheel_torque_bounds(v[self._yaw_v])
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
