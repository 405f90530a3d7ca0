"""Robot-limit checks of a plan: leg lengths, unilateral contact, friction cones, flywheel.

:func:`check_plan_limits` is the one check; it reads the contact quantities from
:func:`psp_opt.limits.contact_samples`, as :meth:`~psp_opt.plan.Plan.margins` does.
"""

from __future__ import annotations

import numpy as np

from psp_opt.errors import InfeasiblePlanError
from psp_opt.limits import cone_outside, contact_samples, leg_outside
from psp_opt.plan import Plan


def check_plan_limits(plan: Plan, normals: list[np.ndarray] | None = None) -> None:
    """Raise :class:`InfeasiblePlanError` at the first sample violating a robot limit.

    Checks leg lengths of every contact, unilateral contact and friction cones, and the
    flywheel torque bound. ``normals`` are the steps' contact normals (default
    :func:`psp_opt.limits.contact_normals`: each step's block, the block under the foot
    for ``block_index`` -1).
    """
    r = plan.robot
    s = plan.samples
    mu = r.friction_coefficient
    c = contact_samples(plan, normals)
    si, ki, leg = c.sample, c.step, c.leg_length_m
    bad = np.nonzero(leg_outside(leg, r))[0]
    if bad.size:
        j = bad[0]
        raise InfeasiblePlanError(
            f"leg length {leg[j]:.3f} m at t = {s.t_s[si[j]]:.3f} s is outside "
            f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
            constraint="leg_length",
            step=int(ki[j]),
        )
    fn, ft = c.normal_force_n, c.tangential_force_n
    bad = np.nonzero(cone_outside(fn, ft, mu))[0]
    if bad.size:
        j = bad[0]
        raise InfeasiblePlanError(
            f"contact force {np.round(c.force_W[j], 2).tolist()} N at t = {s.t_s[si[j]]:.3f} s "
            f"leaves the friction cone (mu = {mu})",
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
