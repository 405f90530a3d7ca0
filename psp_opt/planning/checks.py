"""Robot-limit checks of a plan: leg lengths, unilateral contact, friction cones, flywheel."""

from __future__ import annotations

import numpy as np

from psp_opt.errors import InfeasiblePlanError
from psp_opt.plan import Plan


def check_plan_limits(plan: Plan, normals: list[np.ndarray] | None = None) -> None:
    """Raise :class:`InfeasiblePlanError` at the first sample violating a robot limit.

    Checks leg lengths of every contact, unilateral contact and friction cones, and the
    flywheel torque bound.
    """
    r = plan.robot
    s = plan.samples
    if normals is None:
        normals = [plan.terrain.blocks[st.block_index].normal_W for st in plan.steps]
    mu = r.friction_coefficient
    rows = [(i, k) for i, c in enumerate(s.contacts) for k in c]
    si = np.array([i for i, _ in rows])
    ki = np.array([k for _, k in rows])
    f = np.concatenate(s.forces_W, axis=0)
    feet = np.array([st.foot_W for st in plan.steps])
    nrm = np.array(normals)
    leg = np.linalg.norm(s.com_W[si] - feet[ki], axis=1)
    bad = np.nonzero((leg < r.leg_length_min_m - 1e-9) | (leg > r.leg_length_max_m + 1e-9))[0]
    if bad.size:
        j = bad[0]
        raise InfeasiblePlanError(
            f"leg length {leg[j]:.3f} m at t = {s.t_s[si[j]]:.3f} s is outside "
            f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
            constraint="leg_length",
            step=int(ki[j]),
        )
    fn = np.einsum("ij,ij->i", f, nrm[ki])
    ft = np.linalg.norm(f - fn[:, None] * nrm[ki], axis=1)
    bad = np.nonzero((fn < -1e-9) | (ft > mu * fn + 1e-6))[0]
    if bad.size:
        j = bad[0]
        raise InfeasiblePlanError(
            f"contact force {np.round(f[j], 2).tolist()} N at t = {s.t_s[si[j]]:.3f} s leaves "
            f"the friction cone (mu = {mu})",
            constraint="friction_cone",
            step=int(ki[j]),
        )
    tq = np.max(np.abs(s.flywheel_torque_W), axis=1)
    bad = np.nonzero(tq > r.flywheel_torque_max_nm)[0]
    if bad.size:
        i = bad[0]
        raise InfeasiblePlanError(
            f"flywheel torque {tq[i]:.2f} N m at t = {s.t_s[i]:.3f} s exceeds "
            f"{r.flywheel_torque_max_nm} N m",
            constraint="flywheel_torque",
            step=s.contacts[i][0] if s.contacts[i] else None,
        )
