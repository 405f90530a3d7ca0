"""Foot modes and swings of the whole-body controller (a mixin of
:class:`psp_opt.sim.controller.WholeBodyController`).

Touchdown is detected from the contact force (or contact near the target past half of the
swing), a stance foot lifts off at its planned (or recovery horizon's) liftoff time only if
the other foot is then in stance and landed before it (the feet alternate), and a swing
foot's target follows the second stage in force
(:attr:`~psp_opt.sim.controller_gains.ControllerGains.replacement`) until ``retarget_until``
of its swing.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.controller_memory import ControllerMemory, FootMode, TouchdownRecord
from psp_opt.sim.swing import (
    RedirectedSwing,
    SwingTrajectory,
    clear_of_terrain,
    earliest_apex,
    follow_horizon,
    retimed,
    swing_apex_z,
)


class FootModes:
    """Modes, swings and the robust layer's tick of the whole-body controller.

    A mixin: it uses the attributes :class:`~psp_opt.sim.controller.WholeBodyController` sets
    (``_ref`` the :class:`~psp_opt.sim.reference.SampledReference`, ``_gains``, ``_terrain``,
    ``_robust`` the :class:`~psp_opt.sim.robust.RobustLayer` or None, ``_robot``) and sets
    ``_dp_accel`` (3,) (m/s^2) and ``_com_target_override`` for the QP.
    """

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

    def _stance_step(self, m: FootMode) -> int:
        """Plan step of stance foot ``m``'s interval."""
        return self._ref.intervals_of(m.foot)[m.interval_index].step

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
        traj = earliest_apex(traj, self._terrain, g.swing_clearance_m, FOOT_RADIUS_M)
        return clear_of_terrain(traj, self._terrain, FOOT_RADIUS_M)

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
        # Then liftoffs: only the trailing foot (the one of the earlier plan step; -1, an
        # initial or final support, orders nothing) lifts, whatever the clocks say, so the
        # feet alternate (a horizon's stale plan clock once lifted the foot that had just
        # landed).
        for foot, m in feet.items():
            other = feet["right" if foot == "left" else "left"]
            if not m.in_stance or not other.in_stance:
                continue
            if 0 <= self._stance_step(other) < self._stance_step(m):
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
                feet[foot] = self._retarget(t, mem, com, m, foot_pos_W[foot])
        return replace(mem, feet=tuple(feet[s] for s in SIDES), touchdowns=tuple(touchdowns))

    def _retarget(self, t, mem, com, m: FootMode, foot_W) -> FootMode:
        """Swing foot ``m`` with its target (and, for a recovery horizon, its touchdown time)
        updated by the second stage in force (see ``ControllerGains.replacement``)."""
        g = self._gains
        iv = self._ref.intervals_of(m.foot)[m.interval_index]
        n = np.asarray(iv.normal_W)
        horizon = self._horizon_target(iv)
        sw = m.swing
        progress = (t - sw.t0_s) / (sw.t1_s - sw.t0_s)
        if horizon is not None:
            target = horizon.foothold_W + FOOT_RADIUS_M * n
            if progress >= g.retime_until or isinstance(sw, RedirectedSwing):
                path = follow_horizon(
                    sw,
                    t,
                    target,
                    horizon.touchdown_time_s,
                    self._terrain,
                    g.swing_clearance_m,
                    FOOT_RADIUS_M,
                )
                return replace(m, swing=path, replaced=True)
            sw = retimed(sw, t, horizon.touchdown_time_s, 0.5 * g.min_swing_time_s)
            apex = sw.apex_z_m
            if progress < sw.apex_at:  # still rising: clear the obstacles on the way there
                apex = max(
                    apex,
                    swing_apex_z(
                        self._terrain, sw.start_W, target, g.swing_clearance_m, FOOT_RADIUS_M
                    ),
                )
            return replace(m, swing=replace(sw, target_W=target, apex_z_m=apex), replaced=True)
        if progress > g.retarget_until:
            return m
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
        steps = [self._stance_step(m) for m in stance]
        lift = swing[0].since_s if swing else -math.inf
        out = self._robust.tick(t, steps, p_com, v_com, lift)
        if self._gains.robust_dp:
            self._dp_accel = out.delta_acceleration_W
        self._com_target_override = out.target
