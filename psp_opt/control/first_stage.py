"""The first stage of the robust controller: per-step sagittal and lateral DP policies.

:class:`FirstStage` is a part of :class:`~psp_opt.control.robust_controller.RobustController`
(it works on the controller's live walk ``self.steps`` and DP base ``self.base``): it builds
(cached) the sagittal policy over (omega, tau_y) and the lateral one over tau_x of each stance,
wraps them in the boundary layer (Eq. 14) at each stance's start, and predicts a policy's
outcome exactly (the recoverability test R(eps) of the second stage).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

from psp_opt.control.boundary_layer import BoundaryLayerController
from psp_opt.control.dp import DPParameters, stage_transition
from psp_opt.control.policy import Policy, build_policy


@lru_cache(maxsize=512)
def _cached_policy(params: DPParameters) -> Policy:
    return build_policy(params)


def _r(x: float) -> float:
    """Round for cache keys (1e-9 m, 1e-9 1/s)."""
    return round(float(x), 9)


class FirstStage:
    """The DP policies of :class:`~psp_opt.control.robust_controller.RobustController`."""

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

    def _begin_stance(self, k: int) -> None:
        self._k = k
        sag = self.sagittal_policy(k)
        self._lat = self.lateral_policy(k)
        self._bl_s = BoundaryLayerController(sag) if sag is not None else None
        self._bl_l = BoundaryLayerController(self._lat[0]) if self._lat is not None else None
