"""The recovery horizon applied: N footholds and switch times solved, followed and re-solved.

:class:`RecoveryHorizon` is a part of
:class:`~psp_opt.control.robust_controller.RobustController`. When the state leaves R(eps) it
poses the terrain-aware horizon of :mod:`psp_opt.control.stepping` from the current state
(:meth:`RecoveryHorizon._problem`), solves it (with a longer horizon and shorter dual supports
before giving up), applies it to the live walk (switch time, footholds, blocks, no DP on the
recovery stances), predicts the stance under its pivot shift in closed form, re-solves it when
the state drifts off the prediction or a re-placed foot lands, and falls back to Eq. (16) with
an event when nothing is admissible.

While a push still acts (a re-solve finds the velocity leaving the prediction faster than
``push_acceleration_mps2``) the first touchdown is held ``push_commit_delay_s`` further
ahead, so that the swing foot does not land on a foothold solved from part of the push. With
``swing_speed_max_mps`` the first foothold stays within reach of the one the swing is heading
to; with ``recovery_torque_share_max`` a horizon that fits nowhere else may use more of the
flywheel.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from psp_opt.control.live_walk import ActiveRecovery
from psp_opt.control.robust_types import ControllerState
from psp_opt.control.stepping import (
    NextStance,
    RecoveryProblem,
    StepTarget,
    rejoining_surface,
    solve_recovery,
)
from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.pendulum import CoMSurface
from psp_opt.planning.lateral import lateral_apex_offset
from psp_opt.planning.transition import time_to_apex


class RecoveryHorizon:
    """The recovery horizon of :class:`~psp_opt.control.robust_controller.RobustController`."""

    def _on_prediction(self, rec: ActiveRecovery, t: float, p, v) -> bool:
        """True while the state is where the horizon's first stance predicts it."""
        pp, vv = self._predict(rec.stance, rec.t_solved, rec.com_W, rec.com_velocity_W, t)
        return bool(
            np.linalg.norm(pp - p[:2]) < self.opt.replan_position_m
            and np.linalg.norm(vv - v[:2]) < self.opt.replan_velocity_mps
        )

    def shift_window(self, k: int) -> tuple[float, float, np.ndarray]:
        """(start s, end s, (2,) world xy shift m) of the horizon's pivot shift on stance k:
        from :attr:`~psp_opt.control.stepping.RecoveryPlan.shift_start_s` to the stance's
        dual-support start; (inf, inf, 0) when no horizon acts on stance k."""
        rec = self.recovery
        if rec is None or rec.stance != k or rec.plan.pivot_shifts_m is None:
            return math.inf, math.inf, np.zeros(2)
        st = self.steps[k]
        r_s, r_l = rec.plan.pivot_shifts_m[0]
        t_ds = float(rec.plan.switch_times_s[0]) - self.half[k]
        return rec.plan.shift_start_s, t_ds, r_s * st.e + r_l * st.n

    def pivot_shift_at(self, k: int, t: float) -> np.ndarray:
        """(2,) world xy pivot shift (m) the horizon applies on stance k at time ``t`` (s)
        (from 1 ns before its start: a loop's clock may reach it by a sum of periods)."""
        t_on, t_ds, shift = self.shift_window(k)
        return shift if t_on - 1e-9 <= t < t_ds else np.zeros(2)

    def _predict(self, k: int, t0: float, p, v, t: float):
        """Horizontal (P, V) at ``t`` of stance k from (p, v) at ``t0`` under the horizon's
        pivot shift (:meth:`shift_window`), unforced outside it (closed form)."""
        st = self.steps[k]
        w, u = st.omega, st.foot[:2]
        t_shift, t_ds, shift = self.shift_window(k)
        t_on = t0 if math.isinf(t_ds) else min(max(t0, t_shift), t_ds)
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

    def _problem(
        self, state: ControllerState, k: int, end: int, p, v, half: float, share=None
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
        share = self.opt.recovery_torque_share if share is None else share
        r_max = share * self.robot.flywheel_torque_max_nm / (self.m * self.g)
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
            state.t_s + half + 2.0 * self.opt.control_period_s + self._commit_delay(state.t_s),
            r_max,
            1.5 * half,
            tuple(self.terrain.blocks[cur.block].plane) if cur.block is not None else None,
            last.transition_com_W.copy() if end < len(nom) - 1 else None,
            self._next_stance(end),
            self._swing_target(k),
            self.opt.swing_speed_max_mps,
        )

    def _swing_target(self, k: int) -> np.ndarray:
        """(3,) the foothold the swing foot of step k + 1 is heading to (m): the horizon's
        re-placed one, else the live walk's."""
        nxt = self.steps[k + 1]
        return (nxt.recovery_foot if nxt.recovery_foot is not None else nxt.foot).copy()

    def _commit_delay(self, t: float) -> float:
        """How much later (s) than otherwise the first touchdown of a horizon solved at ``t``
        may be: ``push_commit_delay_s`` while a push acts (felt at this re-solve), else 0."""
        return self.opt.push_commit_delay_s if self.push_felt_s == t else 0.0

    def _next_stance(self, end: int) -> NextStance | None:
        """The plan's step after terminal step ``end`` (None after the last one)."""
        if end >= len(self.nom.steps) - 1:
            return None
        nxt = self.steps[end + 1]
        face = tuple(self.terrain.blocks[nxt.block].plane)
        surf = (nxt.surface.a, nxt.surface.b, nxt.surface.c)
        return NextStance(nxt.foot.copy(), surf, face, self.half[end])

    def _solve_horizon(self, state: ControllerState, k: int, p, v, other_blocks: bool = True):
        """(solution, terminal step, half dual support s) of the horizon from this state
        (``other_blocks``: see :func:`~psp_opt.control.stepping.solve_recovery`)."""
        n = len(self.steps)
        end = self.recovery.end if self.recovery is not None else k + self.opt.recovery_steps
        end = min(max(end, k + 1), n - 1)
        guess = None
        old = self.recovery
        if old is not None and old.end == end and k >= old.stance:
            skip = k - old.stance
            guess = (old.plan.switch_times_s[skip:], old.plan.footholds_W[skip:])
        half = min(self.half[k], self.opt.recovery_half_ds_s)
        prob = self._problem(state, k, end, p, v, half)
        sol = solve_recovery(prob, self.robot, self.terrain, guess=guess, other_blocks=other_blocks)
        if not sol.feasible:
            # before giving up: one more step of horizon (outward pushes need a short step, a
            # wide one and one back), then shorter dual supports
            for h, e in ((half, end + 1), (0.5 * half, end), (0.5 * half, end + 1)):
                if e > n - 1:
                    continue
                alt = solve_recovery(
                    self._problem(state, k, e, p, v, h),
                    self.robot,
                    self.terrain,
                    other_blocks=other_blocks,
                )
                if alt.feasible:
                    return alt, e, h
            # ... and, where allowed, more of the flywheel than a horizon plans with
            top = self.opt.recovery_torque_share_max
            if top is not None and top > self.opt.recovery_torque_share:
                alt = solve_recovery(
                    self._problem(state, k, end, p, v, half, top),
                    self.robot,
                    self.terrain,
                    guess=guess,
                    other_blocks=other_blocks,
                )
                if alt.feasible:
                    return alt, end, half
        return sol, end, half

    def _plan_recovery(self, state: ControllerState, k: int, p, v, kind: str) -> bool:
        """Solve the horizon from this state and apply it; False if none is admissible.

        A re-solve that finds nothing keeps the horizon solved before: within its stance as
        it was, after a touchdown its remainder (the next switches and footholds); it is
        re-solved again every ``RETRY_S``. Only without one is it ``no_recovery`` and the
        Eq. (16) fallback.
        """
        old = self.recovery
        other = kind != "replanned" or self.opt.resolve_other_blocks
        sol, end, half = self._solve_horizon(state, k, p, v, other)
        if sol.feasible:
            self._apply_horizon(state, k, p, v, sol, end, half)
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
            return True
        failure = {
            "constraint": sol.worst_constraint,
            "violations": {a: float(b) for a, b in sol.violations.items()},
        }
        if kind == "replanned" and old is not None and old.stance == k:
            # the state drifted off the horizon within its stance and no new one fits: keep
            # following the one solved before (re-solved again at the next touchdown)
            self._event(state.t_s, k + 1, "replan_failed", **failure)
            self.recovery = replace(
                old, t_solved=state.t_s, com_W=p.copy(), com_velocity_W=v.copy(), stale=True
            )
            return False
        rest = self._remainder(old, state, k) if kind == "replanned" else None
        if rest is not None:
            self._event(state.t_s, k + 1, "replan_failed", kept="remainder", **failure)
            self._apply_horizon(state, k, p, v, rest, old.end, self.half[k])
            self.recovery.stale = True
            return False
        self._event(state.t_s, k + 1, "no_recovery", **failure, solver=sol.status)
        self.recovery = None
        self.steps[k].recovery_dp = True
        self.steps[k].approach = 1.0
        self._fallback(state, k, p, v)
        return False

    def _remainder(self, old: ActiveRecovery | None, state: ControllerState, k: int):
        """What is left of ``old`` for stance k after its first touchdown (a
        :class:`~psp_opt.control.stepping.RecoveryPlan`), or None: no horizon, no switch
        left, or its next dual support would have had to start already."""
        if old is None or old.stance != k - 1 or len(old.plan.switch_times_s) < 2:
            return None
        plan = old.plan
        if float(plan.switch_times_s[1]) - self.half[k] <= state.t_s + self.opt.control_period_s:
            return None
        lift = state.swing_liftoff_s if math.isfinite(state.swing_liftoff_s) else state.t_s
        return replace(
            plan,
            switch_times_s=plan.switch_times_s[1:],
            footholds_W=plan.footholds_W[1:],
            blocks=plan.blocks[1:],
            pivot_shifts_m=None if plan.pivot_shifts_m is None else plan.pivot_shifts_m[1:],
            surfaces=None if plan.surfaces is None else plan.surfaces[1:],
            approach=None if plan.approach is None else plan.approach[1:],
            shift_start_s=max(state.t_s, lift),
        )

    def _apply_horizon(self, state: ControllerState, k: int, p, v, sol, end: int, half: float):
        """Execute horizon ``sol`` (stance k to terminal step ``end``) from this state."""
        self.recovery = ActiveRecovery(k, end, state.t_s, p.copy(), v.copy(), sol)
        st = self.steps[k]
        st.recovery_dp = False
        for j in range(k, end):
            self.half[j] = min(self.half[j], half)
            self.steps[j].recovery_timing = True
        self._set_switch_time(k, state.t_s, p, v, float(sol.switch_times_s[0]))
        st.approach = float(sol.approach[0]) if sol.approach else 1.0
        for j, idx in enumerate(range(k + 1, end + 1)):
            self.steps[idx].recovery_foot = sol.footholds_W[j].copy()
            self.steps[idx].recovery_block = int(sol.blocks[j])
            self.steps[idx].replaced = True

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
        P_T, _ = self._predict(k, t, p, v, max(T, t))
        st.s_trans = float(st.e @ P_T)
        st.s_ds = float(st.e @ self._predict(k, t, p, v, max(T - self.half[k], t))[0])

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
