"""The keyframe NLP's objective (each term normalised to O(1) per step).

Mean apex speed at the goal and each apex speed near it; smooth apex velocities, heights and
slopes; CoM surfaces that follow the terrain (Remark 1); footholds near their path points;
and, weighted by the parameter ``w_rob``, the smallest and the mean push that re-placing
the next foothold absorbs (:mod:`.robustness`).
"""

from __future__ import annotations

import casadi as ca

from psp_opt.optim.keyframe.options import (
    FOOT_SCALE_M,
    H_SCALE_M,
    SLOPE_SCALE,
    V_SCALE_MPS,
    KeyframeNlpOptions,
)
from psp_opt.optim.keyframe.robustness import PUSH_SCALE_MPS
from psp_opt.optim.keyframe.variables import Symbols
from psp_opt.robot import RobotDescription


def objective(S: Symbols, margins, r: RobotDescription, o: KeyframeNlpOptions) -> ca.MX:
    """The objective J of the keyframe NLP; ``margins`` the (N-2, 4) soft-minimum pushes
    (m/s) re-placement absorbs per step and direction (:mod:`.robustness`), or None."""
    N, nv, X, P = S.n_steps, S.n_free, S.X, S.P
    vref = P["v_ref"]
    vv = X["v"]
    J = o.speed_weight * ((ca.sum1(vv) / nv - vref) / V_SCALE_MPS) ** 2
    J += 0.2 * o.speed_weight * ca.sumsqr((vv - vref) / V_SCALE_MPS) / nv
    vfull = ca.vertcat(*S.v)
    J += o.velocity_smoothness_weight * ca.sumsqr(ca.diff(vfull) / V_SCALE_MPS) / (N - 1)
    J += o.height_smoothness_weight * ca.sumsqr(ca.diff(X["h"]) / H_SCALE_M) / (N - 1)
    J += o.height_tracking_weight * ca.sumsqr((X["h"] - r.apex_height_m) / H_SCALE_M) / N
    J += o.slope_weight * ca.sumsqr((X["slope"] - P["slope_ref"]) / SLOPE_SCALE) / N
    J += o.foothold_weight * ca.sumsqr(X["u"] / FOOT_SCALE_M) / N
    J += o.slope_smoothness_weight * ca.sumsqr(ca.diff(X["slope"]) / SLOPE_SCALE) / (N - 1)
    if margins is not None:
        mean = ca.sum1(ca.sum2(margins)) / margins.numel()
        J -= P["w_rob"] * (0.5 * X["rmin"] + 0.5 * mean) / PUSH_SCALE_MPS
    return J
