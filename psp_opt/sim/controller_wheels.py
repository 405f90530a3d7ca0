"""Reaction wheels and the plan's feedforward in the whole-body QP (a mixin of
:class:`psp_opt.sim.controller.WholeBodyController`).

The wheels' torque bounds (effort and speed limits), their momentum management (wheel speed
damping and the CoM lean that hands their momentum to the ground), the CoM position target,
the feedforward of the plan's contact forces and flywheel torque, and the wheels' log.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.sim.plant_signals import wheel_motor_torques


class WheelsAndFeedforward:
    """Wheel bounds, momentum management, CoM target and feedforward costs.

    A mixin: it uses the attributes :class:`~psp_opt.sim.controller.WholeBodyController` sets
    (``_robot``, ``_gains``, ``_plant``, ``_ctx``, ``_torso``, ``_ref``, ``_u_max``,
    ``_wheel_u``, ``_wheel_v``, ``_wheel_max`` (2,) (rad/s), ``stats``) and
    :meth:`~psp_opt.sim.controller_qp.WholeBodyQP._task`.
    """

    def wheel_torque_bounds(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque bounds (2,), (2,) of the (pitch, roll) wheel motors at wheel speeds ``w`` (2,).

        The effort limit, and the speed limit ``w_max``: a wheel spinning towards ``+-w_max``
        may get at most the torque that brings it to the limit in ``wheel_limit_time_s``,
        ``I (w_max -+ w) / T``, so the torque that would spin it further falls linearly to 0
        at the limit; past the limit (the torso turning under a wheel without torque) the
        motor must brake it back at that rate. The torque that slows a wheel is not limited.
        """
        return self._speed_limited(w, self._u_max[self._wheel_u], self._wheel_max)

    def yaw_wheel_torque_bounds(self, w_yaw: float) -> tuple[float, float]:
        """Torque bounds (N m) of the yaw wheel's motor at its speed ``w_yaw`` (rad/s): the
        rule of :meth:`wheel_torque_bounds`."""
        lo, hi = self._speed_limited(
            np.array([w_yaw]), self._u_max[[self._yaw_u]], np.array([self._yaw_max])
        )
        return float(lo[0]), float(hi[0])

    def _speed_limited(self, w, u_max, w_max) -> tuple[np.ndarray, np.ndarray]:
        """Effort- and speed-limited torque bounds (n,), (n,) of wheels at speeds ``w`` (n,)."""
        I, T = self._robot.flywheel_inertia_kgm2, self._gains.wheel_limit_time_s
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
        Jw = np.zeros((3, nv))
        Jw[[0, 1, 2], [*self._wheel_v, self._yaw_v]] = 1.0
        w_all = v[[*self._wheel_v, self._yaw_v]]
        self._task(prog, X, Jw, -g.wheel_kd * w_all, g.w_wheel)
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
