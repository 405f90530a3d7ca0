"""The result of a closed-loop run (:mod:`.closed_loop`): its samples, checks and plan.

:func:`assemble_result` turns the run's log (:class:`~.closed_loop_run.ClosedLoopRun`) into
a :class:`~.closed_loop_types.PlanClosedLoopResult`: the samples in time order with their
contact forces and flywheel moments, checked against the robot's limits (leg length,
friction cones, minimum swing time), the re-placed steps and the single and dual support
modes, and the document's extra fields.

* The flywheel moment written to the samples in single support is the exact Newton-Euler
  one, ``flywheel_torque = (p - p_f) x f`` with the contact force
  ``f = m (p'' + g e_z) - F_ext``; in dual support it is the residual moment of the force
  split. The commanded controls are logged separately (``controls``).
* Force pulses are listed in ``disturbances`` as ``{"t", "force", "duration", ...}`` and the
  samples then carry ``external_force`` (N, per sample):
  ``sum(forces) + external_force = m (p'' + g e_z)``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np

from psp_opt.control.closed_loop_run import ClosedLoopRun
from psp_opt.control.closed_loop_types import PlanClosedLoopResult
from psp_opt.errors import InfeasiblePlanError
from psp_opt.limits import cone_outside, contact_rows, join_contact_rows, leg_outside
from psp_opt.model.contact import Mode
from psp_opt.plan import Plan, PlanSamples, PlanStep


def _sample_arrays(run: ClosedLoopRun, rows: list[tuple], feet_W: np.ndarray):
    """The samples' columns from the time-ordered rows (see ``ClosedLoopRun.samples``).

    Returns ``(T, P, V, A, C, FX, forces, fly, lam)``: times (N,) s, CoM position, velocity
    and acceleration (N, 3) (m, m/s, m/s^2), contacts (step indices per sample), external
    force (N, 3) N, contact forces (per sample (n_contacts, 3) N), flywheel moment (N, 3)
    N m and the force split (N,); a single support's force and moment are computed here
    from the CoM's motion and the foot ``feet_W`` (n_steps, 3) m.
    """
    m, g = run.mass_kg, run.gravity_mps2
    T = np.array([r[0] for r in rows])
    P = np.array([r[1] for r in rows])
    V = np.array([r[2] for r in rows])
    A = np.array([r[3] for r in rows])
    C = [r[4] for r in rows]
    FX = np.array([r[5] for r in rows])
    forces: list[np.ndarray] = []
    fly = np.zeros((T.size, 3))
    lam = np.ones(T.size)
    ss = np.array([len(c) == 1 for c in C])
    K1 = np.array([c[0] for c in C])
    F_ss = m * (A + np.array([0.0, 0.0, g])) - FX
    fly[ss] = np.cross(P[ss] - feet_W[K1[ss]], F_ss[ss])
    for i, r in enumerate(rows):
        if ss[i]:
            forces.append(F_ss[i][None, :])
        else:
            forces.append(np.asarray(r[6]))
            fly[i] = r[7]
            lam[i] = r[8]
    return T, P, V, A, C, FX, forces, fly, lam


def _check_contacts(run: ClosedLoopRun, T, P, C, forces, feet_W) -> None:
    """:class:`InfeasiblePlanError` at the first sample whose leg (CoM ``P`` (N, 3) m to a
    foot of ``feet_W``) leaves the robot's range or whose contact force leaves the friction
    cone of its foot's face."""
    mu = run.mu
    normals = np.array([run.normal(k) for k in range(len(feet_W))])
    c = contact_rows(P, feet_W, normals, *join_contact_rows(C, forces))
    leg_bad = leg_outside(c.leg_length_m, run.robot)
    bad = np.nonzero(leg_bad | cone_outside(c.normal_force_n, c.tangential_force_n, mu))[0]
    if not bad.size:
        return
    j = bad[0]  # the first (sample, contact) in time order; its leg is checked first
    i, kk = int(c.sample[j]), int(c.step[j])
    if leg_bad[j]:
        raise run.leg_error(float(c.leg_length_m[j]), kk, T[i])
    raise InfeasiblePlanError(
        f"contact force {np.round(c.force_W[j], 2).tolist()} N of foot {kk} at "
        f"t = {T[i]:.3f} s leaves the friction cone (mu = {mu})",
        constraint="friction_cone",
        step=kk,
    )


def _check_swing_times(run: ClosedLoopRun) -> None:
    """:class:`InfeasiblePlanError` when a foot lands sooner after it lifted off than the
    robot's minimum swing time: a push that needs such a step is not recoverable within
    the robot's limits."""
    steps, r = run.steps, run.robot
    for j in range(2, len(steps)):
        swing = steps[j].t_start - steps[j - 2].t_end
        if math.isfinite(swing) and swing < r.min_swing_time_s - 1e-9:
            raise InfeasiblePlanError(
                f"the foot of step {j} would swing {swing:.3f} s, less than the "
                f"{r.min_swing_time_s} s minimum swing time",
                constraint="min_swing_time",
                step=j,
            )


def _steps_and_modes(run: ClosedLoopRun, feet_W: np.ndarray, C, t_end: float):
    """The run's :class:`PlanStep` items (the steps it used, with their realised feet,
    timing and transitions) and its single and dual support modes ``(mode, t0, t1, steps)``
    (s), the last stance ending at ``t_end`` (s)."""
    steps: list[PlanStep] = []
    modes = []
    n_used = int(max(max(c) for c in C)) + 1
    for k, st in enumerate(run.steps[:n_used]):
        last = k == n_used - 1
        tp = st.trans_p if st.trans_p is not None and not last else np.full(3, np.nan)
        tv = st.trans_v if st.trans_v is not None and not last else np.full(3, np.nan)
        liftoff = t_end if last else st.t_end
        steps.append(
            replace(
                st.plan,
                foot_W=feet_W[k].copy(),
                surface=st.surface,
                omega=st.omega,
                apex_height_m=st.surface.apex_height(st.foot),
                lateral_apex_offset_m=st.lateral_offset,
                touchdown_time_s=st.t_start,
                liftoff_time_s=liftoff,
                transition_time_s=math.nan if last else st.t_guard,
                transition_com_W=tp,
                transition_com_velocity_W=tv,
                block_index=st.block,
                binding=tuple(st.binding),
            )
        )
        ss_start = 0.0 if k == 0 else run.steps[k - 1].t_end
        ss_end = t_end if last else run.dual_support_log[k]["t_start"]
        modes.append((st.plan.stance.mode, ss_start, ss_end, (k,)))
        if not last:
            modes.append((Mode.DUAL, ss_end, st.t_end, (k, k + 1)))
    return steps, modes


def _extra(run: ClosedLoopRun, max_fly_nm: float) -> dict:
    """The document's extra fields: disturbances, controls, recovery events, nominal
    footholds, the closed loop's options and summary (and the world, when one is given)."""
    ctrl = np.array(run.controls)
    opt = run.options
    extra = {
        "disturbances": copy.deepcopy(run.disturbance_log),
        "controls": {
            "t": ctrl[:, 0].tolist(),
            "step": ctrl[:, 1].astype(int).tolist(),
            "omega": ctrl[:, 2].tolist(),
            "tau_sagittal": ctrl[:, 3].tolist(),
            "tau_lateral": ctrl[:, 4].tolist(),
        },
        "recovery": copy.deepcopy(run.events),
        "nominal_footholds": [s.foot_W.tolist() for s in run.nominal.steps],
        "closed_loop": {
            "control_period": opt.control_period_s,
            "torque_share": opt.torque_share,
            "omega_span": opt.omega_span,
            "replacement": opt.replacement,
            "lateral_targeting": opt.lateral_targeting,
            "epsilon": run.epsilon,
            "sigma_at_transitions": list(run.sigma_at_transitions),
            "max_flywheel_torque": max_fly_nm,
            "dual_support": copy.deepcopy(run.dual_support_log),
        },
    }
    if run.world.given:
        extra["world"] = run.world.world.to_dict()
    return extra


def assemble_result(run: ClosedLoopRun) -> PlanClosedLoopResult:
    """The result of a finished run (see the module docstring).

    Raises:
        InfeasiblePlanError: a leg length, a friction cone or the minimum swing time is
            violated (``constraint`` names it).
    """
    rows = sorted(run.samples, key=lambda r: r[0])
    feet = np.array([run.world.foot(s.foot, s.block) for s in run.steps])
    T, P, V, A, C, FX, forces, fly, lam = _sample_arrays(run, rows, feet)
    _check_contacts(run, T, P, C, forces, feet)
    _check_swing_times(run)
    has_pulse = any("force" in d for d in run.disturbance_log)
    samples = PlanSamples(
        T,
        P,
        V,
        A,
        tuple(tuple(c) for c in C),
        tuple(forces),
        fly,
        lam,
        FX if has_pulse else None,
    )
    steps, modes = _steps_and_modes(run, feet, C, float(T[-1]))
    warnings = [
        f"step {s.index}: limit {b} was binding for the re-placed foot"
        for s in steps
        for b in s.binding
    ]
    warnings += run.warnings
    replaced = tuple(int(e["step"]) for e in run.events if e["kind"] == "replaced")
    max_fly = float(np.max(np.abs(fly)))
    limit = run.robot.flywheel_torque_max_nm
    if max_fly > limit:
        warnings.append(f"the realised flywheel moment reaches {max_fly:.1f} N m > {limit} N m")
    extra = _extra(run, max_fly)
    terrain = run.world.terrain or run.terrain
    plan = Plan(run.robot, terrain, tuple(steps), samples, tuple(modes), tuple(warnings), extra)
    return PlanClosedLoopResult(
        plan,
        run.nominal,
        tuple(run.events),
        np.array(run.sigma_at_transitions),
        run.epsilon,
        replaced,
        max_fly,
    )
