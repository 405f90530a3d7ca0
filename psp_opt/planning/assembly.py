"""From designed steps to a :class:`~psp_opt.plan.Plan`: one run of the hybrid automaton.

Given the single-support arc of every step (:class:`StepDesign`, each ending where the
guard onto the next step is crossed), this module schedules the dual-support phases
around the switches (their durations, shortened around short steps so the swing foot
keeps its minimum time in the air, and their timing, stretched to minimise the moment the
two point feet cannot produce), samples the run on a uniform grid (closed-form arcs in
single support, quintics with a force split in dual support), records the automaton's
mode sequence, and checks the robot's limits (:mod:`psp_opt.planning.checks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from psp_opt.errors import InfeasiblePlanError, KeyframeError
from psp_opt.model.pendulum import CoMSurface
from psp_opt.plan import Plan, PlanSamples, PlanStep
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.automaton import Mode, other_foot
from psp_opt.planning.checks import check_plan_limits
from psp_opt.planning.keyframes import (
    FootholdHint,
    Keyframe,
    heading_unit,
)
from psp_opt.planning.lateral import lateral_apex_offset
from psp_opt.planning.multicontact import (
    quintic_coefficients,
    quintic_eval,
    split_contact_forces,
)
from psp_opt.planning.options import PlannerOptions
from psp_opt.planning.transition import time_to_apex
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import Terrain


@dataclass(frozen=True)
class StepDesign:
    """One designed step: keyframe, foothold, CoM surface and single-support arc."""

    hint: FootholdHint
    keyframe: Keyframe
    foot_W: np.ndarray
    surface: CoMSurface
    omega: float
    arc: SingleSupportArc
    binding: tuple[str, ...]
    switch_local_s: float = math.nan  # local arc time of the guard crossing onto the next step


DS_STRETCH_CANDIDATES = np.linspace(-0.5, 1.5, 11)
"""Coarse candidate stretches of a dual-support phase, in units of its half duration; the
search then refines around the best one on a grid 5 times finer."""


def _ds_residuals(
    designs: list[StepDesign],
    normals,
    half: np.ndarray,
    stretches: np.ndarray,
    m: float,
    g: float,
    n_pts: int = 12,
) -> np.ndarray:
    """Largest flywheel moment (N m) of every candidate stretch (s) of every phase, (K, M).

    ``stretches``: (M,) candidates shared by all phases, or (K, M) per phase.

    Phase k joins arc k at local time ``switch - half`` to arc k+1 at local time ``half``;
    both are local times, so all phases are evaluated in one batch.
    """
    K = len(designs) - 1
    stretches = np.broadcast_to(np.asarray(stretches, dtype=float), (K, np.shape(stretches)[-1]))
    M = stretches.shape[1]
    ends = []
    for k in range(K):
        pa, va, aa = designs[k].arc.state_at(designs[k].switch_local_s - half[k])
        pb, vb, ab = designs[k + 1].arc.state_at(half[k])
        ends.append((pa, va, aa, pb, vb, ab))
    E = np.array(ends)  # (K, 6, 3)
    dur = (2 * half[:, None] + stretches).ravel()  # (K M,)
    Eb = np.repeat(E, M, axis=0)  # (K M, 6, 3)
    x0, v0, a0, x1, v1, a1 = (Eb[:, i] for i in range(6))
    T = dur[:, None]
    Mx = np.empty((K * M, 3, 3))
    Mx[:, 0] = np.stack([dur**3, dur**4, dur**5], axis=1)
    Mx[:, 1] = np.stack([3 * dur**2, 4 * dur**3, 5 * dur**4], axis=1)
    Mx[:, 2] = np.stack([6 * dur, 12 * dur**2, 20 * dur**3], axis=1)
    rhs = np.stack([x1 - (x0 + v0 * T + 0.5 * a0 * T**2), v1 - (v0 + a0 * T), a1 - a0], axis=1)
    c345 = np.linalg.solve(Mx, rhs)  # (K M, 3, 3)
    tau = np.linspace(0.0, 1.0, n_pts)[None, :, None] * dur[:, None, None]  # (K M, P, 1)
    c3, c4, c5 = c345[:, None, 0], c345[:, None, 1], c345[:, None, 2]
    p = x0[:, None] + tau * (
        v0[:, None] + tau * (0.5 * a0[:, None] + tau * (c3 + tau * (c4 + tau * c5)))
    )
    a = a0[:, None] + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    feet = np.array([d.foot_W for d in designs])
    nrm = np.array(normals)
    rows = np.repeat(np.arange(K), M * n_pts)
    _, tq, _ = split_contact_forces(
        p.reshape(-1, 3),
        a.reshape(-1, 3),
        feet[rows],
        feet[rows + 1],
        nrm[rows],
        nrm[rows + 1],
        m,
        g,
    )
    return np.abs(tq).reshape(K, M, n_pts * 3).max(axis=2)


MIN_DUAL_SUPPORT_HALF_S = 0.03
"""Dual-support phases are not shortened below twice this (s) to make room for a swing."""


def _dual_support_halves(
    designs: list[StepDesign], half_s: float, min_swing_s: float
) -> np.ndarray:
    """Half duration (s) of each dual-support phase, (K,).

    ``half_s`` everywhere, except around steps too short for it: there both neighbouring
    phases shrink (not below :data:`MIN_DUAL_SUPPORT_HALF_S`) so that the swing foot still
    gets ``min_swing_s`` in the air. A step that is too short even then is reported by the
    swing-time check.
    """
    sl = np.array([d.switch_local_s for d in designs[:-1]])
    K = sl.size
    half = np.full(K, half_s)
    for k in range(K):
        # the swing of step k's single support is sl[k] - half[k-1] - half[k]
        if k > 0:
            half[k] = min(half[k], 0.5 * (sl[k] - min_swing_s))
        if k + 1 < K:
            half[k] = min(half[k], 0.5 * (sl[k + 1] - min_swing_s))
        half[k] = max(half[k], min(MIN_DUAL_SUPPORT_HALF_S, half_s))
    return half


def _retime_dual_support(
    designs: list[StepDesign], normals, half: np.ndarray, m: float, g: float
) -> list[StepDesign]:
    """Stretch or shrink each dual-support phase to minimise the flywheel moment it needs.

    The quintic joining the two arcs overshoots the pendulum accelerations when it spans
    exactly the instantaneous switch; letting the phase last ``2 half + stretch`` (the next
    arc, and everything after it, shifted by ``stretch``) removes most of that. The stretch
    is picked from :data:`DS_STRETCH_CANDIDATES` by the largest flywheel moment it needs.
    """
    if len(designs) < 2:
        return list(designs)
    coarse = DS_STRETCH_CANDIDATES
    hk = half[:, None]
    best = coarse[np.argmin(_ds_residuals(designs, normals, half, coarse * hk, m, g), axis=1)]
    step = float(coarse[1] - coarse[0])
    fine = best[:, None] + np.linspace(-step, step, 11)[None, :]  # refine around each optimum
    costs = _ds_residuals(designs, normals, half, fine * hk, m, g)
    stretch = fine[np.arange(len(best)), np.argmin(costs, axis=1)] * half
    out = [designs[0]]
    for k in range(1, len(designs)):
        prev = out[-1]
        t0 = prev.arc.t0_s + prev.switch_local_s + float(stretch[k - 1])
        out.append(replace(designs[k], arc=replace(designs[k].arc, t0_s=t0)))
    return out


def _last_duration(d: StepDesign, opt: PlannerOptions) -> float:
    """Local duration (s) of the final step: to its apex, turning point, or stop distance."""
    e, _ = heading_unit(d.keyframe.heading_rad)
    s0 = float(e @ (d.arc.p0_W[:2] - d.foot_W[:2]))
    sd0 = float(e @ d.arc.v0_W[:2])
    energy = d.keyframe.orbital_energy(d.omega)
    if d.keyframe.is_stop:
        # |s(t)| = stop distance on the converging orbit: s = s0 e^{-wt} when on the stable manifold
        a = 0.5 * (s0 + sd0 / d.omega)
        b = 0.5 * (s0 - sd0 / d.omega)
        target = math.copysign(opt.stop_distance_m, s0)
        # a u^2 - target u + b = 0, smallest u > 1
        disc = target * target - 4 * a * b
        if abs(a) < 1e-12:
            u = b / target
        elif disc >= 0:
            r = [(target + sq) / (2 * a) for sq in (math.sqrt(disc), -math.sqrt(disc))]
            r = [x for x in r if x > 1.0]
            u = min(r) if r else math.e
        else:
            u = math.e
        return max(math.log(max(u, 1.0 + 1e-9)) / d.omega, opt.dual_support_half_s * 2)
    T = time_to_apex(s0, sd0, d.omega, energy)
    if not math.isfinite(T):
        T = 1.0
    return max(T, opt.dual_support_half_s * 2)


APEX_TOLERANCE = 1e-3
"""How closely explicit keyframes are met: apex height (m) and apex velocity (m/s)."""


def _achieved_apex(
    d: StepDesign, bounds: list[float], quintics: dict, designs: list[StepDesign]
) -> tuple[float, float, float]:
    """``(time, height above the foot, sagittal velocity)`` when the CoM passes over the foot.

    The instant is the arc's closed-form one; the state is the sampled trajectory's (the arc
    in single support, the quintic if a dual-support phase covers that instant). All ``nan``
    when the CoM never passes over the foot (a stop or a turnaround).
    """
    nan = (math.nan, math.nan, math.nan)
    if d.keyframe.turnaround_offset_m is not None or d.keyframe.is_stop:
        return nan
    e, _ = heading_unit(d.keyframe.heading_rad)
    s0 = float(e @ (d.arc.p0_W[:2] - d.foot_W[:2]))
    sd0 = float(e @ d.arc.v0_W[:2])
    T = (
        0.0
        if abs(s0) < 1e-12
        else time_to_apex(s0, sd0, d.omega, d.keyframe.orbital_energy(d.omega))
    )
    if not math.isfinite(T):
        return nan
    t = d.arc.t0_s + T
    i = min(max(int(np.searchsorted(bounds, t, side="right")) - 1, 0), len(bounds) - 2)
    if i % 2 == 1 and i in quintics:
        ta, coeffs = quintics[i]
        p, v, _ = (x[0] for x in quintic_eval(coeffs, [t - ta]))
    else:
        src = designs[i // 2].arc
        p, v, _ = src.state_at(t - src.t0_s)
    return t, float(p[2] - d.foot_W[2]), float(e @ v[:2])


def _check_keyed_apex(d: StepDesign, apex: tuple[float, float, float], k: int) -> None:
    if math.isnan(apex[0]):
        return
    dh = apex[1] - d.keyframe.apex_height_m
    dv = apex[2] - d.keyframe.apex_velocity_mps
    if abs(dh) > APEX_TOLERANCE or abs(dv) > APEX_TOLERANCE:
        raise KeyframeError(
            f"keyframe {k} is missed by {dh * 1e3:.1f} mm and {dv * 1e3:.1f} mm/s: its apex "
            f"(t = {apex[0]:.3f} s) falls inside a dual-support phase",
            step=k,
            limit="dual_support_half_s",
            constraint="apex_in_dual_support",
        )


def assemble_plan(
    terrain: Terrain,
    designs: list[StepDesign],
    robot: RobotDescription,
    opt: PlannerOptions,
    first_stance: str,
    keyed: bool = False,
) -> Plan:
    """Schedule, sample and check the run of ``designs`` (module docstring).

    With ``keyed`` (explicit keyframes), every apex but the last must be met within
    :data:`APEX_TOLERANCE` (m and m/s), else :class:`~psp_opt.errors.KeyframeError`.
    """
    g, m = robot.gravity_mps2, robot.mass_kg
    n = len(designs)
    half = _dual_support_halves(designs, opt.dual_support_half_s, robot.min_swing_time_s)
    normals = [terrain.blocks[d.hint.block_index].normal_W for d in designs]
    designs = _retime_dual_support(designs, normals, half, m, g)
    # each dual-support phase k spans [t_switch[k] - half, arc_{k+1}.t0 + half]
    t_switch = [designs[k].arc.t0_s + designs[k].switch_local_s for k in range(n - 1)]
    t_end = designs[-1].arc.t0_s + _last_duration(designs[-1], opt)
    # single-support durations and swing times
    for k in range(n):
        start = 0.0 if k == 0 else designs[k].arc.t0_s + half[k - 1]
        end = t_end if k == n - 1 else t_switch[k] - half[k]
        if end - start < 0.0:
            raise InfeasiblePlanError(
                f"single support lasts {end - start:.3f} s, shorter than the dual-support phases",
                constraint="phase_timing",
                step=k,
            )
        if 0 < k < n - 1 and end - start < robot.min_swing_time_s - 1e-9:
            raise InfeasiblePlanError(
                f"the swing foot would be in the air {end - start:.3f} s, less than the "
                f"{robot.min_swing_time_s} s minimum swing time",
                constraint="min_swing_time",
                step=k + 1,
            )
    for k in range(1, n):
        dist = float(np.linalg.norm(designs[k].foot_W[:2] - designs[k - 1].foot_W[:2]))
        if dist > robot.step_length_max_m:
            raise InfeasiblePlanError(
                f"step length {dist:.3f} m exceeds the {robot.step_length_max_m} m limit",
                constraint="step_length_max",
                step=k,
            )
    n_samples = int(math.floor(t_end / opt.dt_s + 1e-9)) + 1
    t = np.arange(n_samples) * opt.dt_s
    com = np.empty((n_samples, 3))
    vel = np.empty((n_samples, 3))
    acc = np.empty((n_samples, 3))
    fly = np.zeros((n_samples, 3))
    lam = np.ones(n_samples)
    contacts: list[tuple[int, ...]] = [()] * n_samples
    forces: list[np.ndarray] = [np.zeros((0, 3))] * n_samples
    modes = []
    bounds = [0.0]
    for k, ts in enumerate(t_switch):
        bounds += [ts - half[k], designs[k + 1].arc.t0_s + half[k]]
    bounds.append(t_end)
    seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(bounds) - 2)
    quintics: dict[int, tuple[float, np.ndarray]] = {}
    for i in range(len(bounds) - 1):
        idx = np.nonzero(seg == i)[0]
        k = i // 2
        if i % 2 == 0:
            d = designs[k]
            stance = first_stance if k % 2 == 0 else other_foot(first_stance)
            modes.append((Mode(stance).value, bounds[i], bounds[i + 1], (k,)))
            if idx.size == 0:
                continue
            p, v, a = d.arc.state(t[idx] - d.arc.t0_s)
            com[idx], vel[idx], acc[idx] = p, v, a
            F = m * (a + np.array([0.0, 0.0, g]))
            for j, row in zip(idx, F, strict=True):
                contacts[j] = (k,)
                forces[j] = row[None, :]
        else:
            d0, d1 = designs[k], designs[k + 1]
            modes.append((Mode.DUAL.value, bounds[i], bounds[i + 1], (k, k + 1)))
            ta, tb = bounds[i], bounds[i + 1]
            pa, va, aa = d0.arc.state_at(ta - d0.arc.t0_s)
            pb, vb, ab = d1.arc.state_at(tb - d1.arc.t0_s)
            coeffs = quintic_coefficients(pa, va, aa, pb, vb, ab, tb - ta)
            quintics[i] = (ta, coeffs)
            if idx.size == 0:
                continue
            p, v, a = quintic_eval(coeffs, t[idx] - ta)
            com[idx], vel[idx], acc[idx] = p, v, a
            f2, tq, lm = split_contact_forces(
                p, a, d0.foot_W, d1.foot_W, normals[k], normals[k + 1], m, g
            )
            fly[idx] = tq
            lam[idx] = lm
            for j, row in zip(idx, f2, strict=True):
                contacts[j] = (k, k + 1)
                forces[j] = row
    samples = PlanSamples(t, com, vel, acc, tuple(contacts), tuple(forces), fly, lam)
    steps = []
    warnings = []
    for k, d in enumerate(designs):
        stance = first_stance if k % 2 == 0 else other_foot(first_stance)
        touchdown = 0.0 if k == 0 else t_switch[k - 1] - half[k - 1]
        liftoff = t_end if k == n - 1 else designs[k + 1].arc.t0_s + half[k]
        if k < n - 1:
            nxt = designs[k + 1].arc
            tt, tp, tv = t_switch[k], nxt.p0_W, d.arc.state_at(d.switch_local_s)[1]
        else:
            tt, tp, tv = math.nan, np.full(3, np.nan), np.full(3, np.nan)
        e, nrm = heading_unit(d.keyframe.heading_rad)
        s0 = float(e @ (d.arc.p0_W[:2] - d.foot_W[:2]))
        energy = d.keyframe.orbital_energy(d.omega)
        T = time_to_apex(s0, float(e @ d.arc.v0_W[:2]), d.omega, energy)
        off, _ = lateral_apex_offset(
            float(nrm @ d.arc.p0_W[:2]),
            float(nrm @ d.arc.v0_W[:2]),
            float(nrm @ d.foot_W[:2]),
            d.omega,
            T if k > 0 else 0.0,
        )
        apex = _achieved_apex(d, bounds, quintics, designs)
        if keyed and k < n - 1:
            _check_keyed_apex(d, apex, k)
        for b in d.binding:
            warnings.append(f"step {k}: limit {b} was binding for the lateral foot placement")
        steps.append(
            PlanStep(
                index=k,
                stance=stance,
                foot_W=d.foot_W,
                heading_rad=d.keyframe.heading_rad,
                surface=d.surface,
                omega=d.omega,
                apex_velocity_mps=d.keyframe.apex_velocity_mps,
                apex_height_m=d.surface.apex_height(d.foot_W),
                orbital_energy=energy,
                lateral_apex_offset_m=off,
                touchdown_time_s=touchdown,
                liftoff_time_s=liftoff,
                transition_time_s=tt,
                transition_com_W=tp,
                transition_com_velocity_W=tv,
                block_index=d.hint.block_index,
                turnaround=d.keyframe.turnaround_offset_m is not None,
                binding=d.binding,
                keyed_apex_height_m=d.keyframe.apex_height_m,
                keyed_apex_velocity_mps=d.keyframe.apex_velocity_mps,
                achieved_apex_time_s=apex[0],
                achieved_apex_height_m=apex[1],
                achieved_apex_velocity_mps=apex[2],
            )
        )
    plan = Plan(robot, terrain, tuple(steps), samples, tuple(modes), tuple(warnings))
    if opt.check:
        check_plan_limits(plan, normals)
    return plan
