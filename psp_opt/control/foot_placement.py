"""Where the next foot lands: the second stage at a switch (Eq. 16 and the lateral rule).

:class:`FootPlacement` is a part of
:class:`~psp_opt.control.robust_controller.RobustController` (it works on the controller's
live walk ``self.steps``): at each (virtual) transition it finalises step k+1's foothold.
Outside a recovery horizon that is the plan's foot moved by the lateral rule (two-step lateral
apex targeting or the planner's one-step rule) and, for a re-placed step, Eq. (16)'s
sagittal foot, all clipped to the step limits and the foot's block; a horizon's footholds are
applied by :class:`~psp_opt.control.recovery_horizon.RecoveryHorizon`.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.control.replacement import foot_replacement, n_step_replacement
from psp_opt.errors import InfeasiblePlanError
from psp_opt.planning.lateral import clamp_step_width, lateral_apex_offset, lateral_foot
from psp_opt.planning.transition import time_to_apex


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


class FootPlacement:
    """The switch-time foot placement of the robust controller (see the module doc)."""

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
