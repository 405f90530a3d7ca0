"""From designed steps to a :class:`~psp_opt.plan.Plan`: one run of the hybrid automaton.

Given the single-support arc of every step (:class:`StepDesign`, each ending where the
guard onto the next step is crossed), this module schedules the dual-support phases
around the switches (:mod:`psp_opt.planning.schedule`), samples the run on a uniform grid
(closed-form arcs in single support, quintics with a force split in dual support), records
the automaton's mode sequence, reports each step's achieved apex, and checks the robot's
limits (:mod:`psp_opt.planning.checks`).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InfeasiblePlanError, KeyframeError
from psp_opt.limits import store_contact_rows
from psp_opt.model.contact import Mode, Stance
from psp_opt.model.frames import heading_components
from psp_opt.plan import Plan, PlanSamples, PlanStep
from psp_opt.planning.arc import arc_states
from psp_opt.planning.checks import check_plan_limits
from psp_opt.planning.lateral import lateral_apex_offset
from psp_opt.planning.multicontact import (
    quintic_coefficients,
    quintic_eval,
    quintic_eval_rows,
    split_dual_support,
)
from psp_opt.planning.options import PlannerOptions
from psp_opt.planning.schedule import (
    PhaseSchedule,
    check_swing_times,
    dual_support_halves,
    retime_dual_support,
    schedule_phases,
    stretch_dual_support,
)
from psp_opt.planning.step_design import StepDesign
from psp_opt.planning.transition import time_to_apex
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import Terrain

__all__ = ["APEX_TOLERANCE", "StepDesign", "assemble_plan", "check_step_lengths"]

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
    c, s = heading_components(d.keyframe.heading_rad)
    s0, sd0, _, _, _ = _heading_coordinates(d, c, s)
    T = (
        0.0
        if abs(s0) < 1e-12
        else time_to_apex(s0, sd0, d.omega, d.keyframe.orbital_energy(d.omega))
    )
    if not math.isfinite(T):
        return nan
    t = d.arc.t0_s + T
    i = min(max(bisect_right(bounds, t) - 1, 0), len(bounds) - 2)  # np.searchsorted's
    if i % 2 == 1 and i in quintics:
        ta, coeffs = quintics[i]
        p, v, _ = (x[0] for x in quintic_eval(coeffs, [t - ta]))
    else:
        src = designs[i // 2].arc
        p, v, _ = src.state_at(t - src.t0_s)
    return t, float(p[2] - d.foot_W[2]), 0.0 + float(v[0]) * c + float(v[1]) * s


def _heading_coordinates(d: StepDesign, c: float, s: float):
    """``(s0, s0', l0, l0', l_f)``: the step's initial CoM relative to its foot along the
    heading ``(c, s)`` (m) and its speed (m/s), its initial lateral position and speed, and
    the foot's lateral coordinate (m); numpy's dot products of 2-vectors, as sums from 0.0."""
    px, py = float(d.arc.p0_W[0]), float(d.arc.p0_W[1])
    vx, vy = float(d.arc.v0_W[0]), float(d.arc.v0_W[1])
    fx, fy = float(d.foot_W[0]), float(d.foot_W[1])
    dx, dy = float(d.arc.p0_W[0] - d.foot_W[0]), float(d.arc.p0_W[1] - d.foot_W[1])
    return (
        0.0 + dx * c + dy * s,
        0.0 + vx * c + vy * s,
        0.0 + px * -s + py * c,
        0.0 + vx * -s + vy * c,
        0.0 + fx * -s + fy * c,
    )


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


def check_step_lengths(designs: list[StepDesign], robot: RobotDescription) -> None:
    """Horizontal distance (m) between consecutive footholds <= the robot's step length."""
    for k in range(1, len(designs)):
        dist = float(np.linalg.norm(designs[k].foot_W[:2] - designs[k - 1].foot_W[:2]))
        if dist > robot.step_length_max_m:
            raise InfeasiblePlanError(
                f"step length {dist:.3f} m exceeds the {robot.step_length_max_m} m limit",
                constraint="step_length_max",
                step=k,
            )


@dataclass(frozen=True)
class SampledRun:
    """The sampled trajectories of a run, its mode sequence and its dual-support quintics.

    Attributes:
        samples: the trajectories on the uniform grid.
        modes: ``(mode, t_start_s, t_end_s, steps)`` of every phase.
        quintics: phase index (odd) -> ``(start time (s), coefficients (6, 3))``.
    """

    samples: PlanSamples
    modes: tuple[tuple[Mode, float, float, tuple[int, ...]], ...]
    quintics: dict[int, tuple[float, np.ndarray]]


def _sample_run(
    designs: list[StepDesign],
    normals,
    sched: PhaseSchedule,
    first_stance: Stance,
    dt_s: float,
    m: float,
    g: float,
) -> SampledRun:
    """Sample every phase of the run every ``dt_s`` (s): arcs, quintics and forces (each kind
    of phase in one batch)."""
    n_samples = int(math.floor(sched.end_s / dt_s + 1e-9)) + 1
    t = np.arange(n_samples) * dt_s
    bounds = sched.bounds_s
    phase = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(bounds) - 2)
    modes, contacts, starts = _modes_and_contacts(bounds, phase, first_stance)
    com, vel, acc = (np.empty((n_samples, 3)) for _ in range(3))
    single = phase % 2 == 0
    arcs = [d.arc for d in designs]
    k = phase[single] // 2
    t0 = np.array([a.t0_s for a in arcs])
    com[single], vel[single], acc[single] = arc_states(arcs, k, t[single] - t0[k])
    quintics = _dual_support_quintics(designs, bounds)
    dual = np.flatnonzero(~single)
    if dual.size:
        i = phase[dual]
        coeffs = np.array([quintics[j][1] for j in range(1, len(bounds) - 1, 2)])[i // 2]
        com[dual], vel[dual], acc[dual] = quintic_eval_rows(coeffs, t[dual] - np.asarray(bounds)[i])
    total = m * (acc + np.array([0.0, 0.0, g]))  # the force of every single-support sample
    fly, lam, f2 = _split_dual_support(dual, phase, com, acc, designs, normals, m, g)
    forces = _contact_forces(phase, single, dual, starts, total, f2)
    samples = PlanSamples(t, com, vel, acc, tuple(contacts), forces[0], fly, lam)
    store_contact_rows(samples, *forces[1:])
    return SampledRun(samples, tuple(modes), quintics)


def _modes_and_contacts(bounds: list[float], phase: np.ndarray, first_stance: Stance):
    """The mode sequence ``(mode, t_start_s, t_end_s, steps)`` of the phases between
    ``bounds`` (s), the steps in contact at each sample (``phase``: (N,) its phase), and the
    first sample of every phase (and N)."""
    n_phases = len(bounds) - 1
    # the bounds are in order, so phase i holds the samples starts[i]:starts[i + 1]
    starts = np.searchsorted(phase, np.arange(n_phases + 1), side="left").tolist()
    modes = []
    contacts: list[tuple[int, ...]] = [()] * phase.size
    stance = Stance(first_stance)
    stance_modes = (stance.mode, stance.other.mode)  # steps 0, 2, ... and 1, 3, ...
    for i in range(n_phases):
        k = i // 2
        if i % 2 == 0:
            mode, steps = stance_modes[k % 2], (k,)
        else:
            mode, steps = Mode.DUAL, (k, k + 1)
        modes.append((mode, bounds[i], bounds[i + 1], steps))
        contacts[starts[i] : starts[i + 1]] = [steps] * (starts[i + 1] - starts[i])
    return modes, contacts, starts


def _contact_forces(phase, single, dual, starts, total, f2):
    """The forces of every sample, ``(forces_W, sample, step, rows)``: ``forces_W`` one
    (contacts, 3) array per sample, views of ``rows`` (M, 3), the forces of every (sample,
    contact) in sample order (``sample``, ``step``: (M,) their sample and step). ``total``:
    (N, 3) the samples' total force (that of a single-support sample's foot); ``f2``: the
    (D, 2, 3) forces of the dual-support samples ``dual``."""
    n_contacts = np.where(single, 1, 2)
    offsets = np.zeros(phase.size + 1, dtype=int)
    np.cumsum(n_contacts, out=offsets[1:])
    rows, step = np.empty((offsets[-1], 3)), np.empty(offsets[-1], dtype=int)
    at = offsets[:-1]
    rows[at[single]], step[at[single]] = total[single], phase[single] // 2
    if dual.size:
        rows[at[dual]], rows[at[dual] + 1] = f2[:, 0], f2[:, 1]
        step[at[dual]] = phase[dual] // 2
        step[at[dual] + 1] = phase[dual] // 2 + 1
    sample = np.repeat(np.arange(phase.size), n_contacts)
    forces: list[np.ndarray] = []
    for i in range(len(starts) - 1):  # one phase at a time: its samples all have 1 or 2 feet
        block = rows[offsets[starts[i]] : offsets[starts[i + 1]]]
        forces += list(block.reshape(-1, 1 + i % 2, 3))
    return tuple(forces), sample, step, rows


def _dual_support_quintics(
    designs: list[StepDesign], bounds: list[float]
) -> dict[int, tuple[float, np.ndarray]]:
    """Phase index (odd) -> ``(start time (s), quintic coefficients (6, 3))`` of every
    dual-support phase between ``bounds`` (s), all solved at once."""
    ends, durations = [], []
    for i in range(1, len(bounds) - 1, 2):
        d0, d1 = designs[i // 2], designs[i // 2 + 1]
        ta, tb = bounds[i], bounds[i + 1]
        ends.append(
            (*d0.arc.state_floats(ta - d0.arc.t0_s), *d1.arc.state_floats(tb - d1.arc.t0_s))
        )
        durations.append(tb - ta)
    if not ends:
        return {}
    E = np.array(ends).reshape(-1, 6, 3)  # (K, 6, 3)
    C = quintic_coefficients(*(E[:, j] for j in range(6)), durations)
    return {i: (bounds[i], C[i // 2]) for i in range(1, len(bounds) - 1, 2)}


def _split_dual_support(
    dual: np.ndarray,
    phase: np.ndarray,
    com: np.ndarray,
    acc: np.ndarray,
    designs: list[StepDesign],
    normals,
    m: float,
    g: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split the force of every dual-support sample between its two feet, all at once.

    ``dual``: indices of the dual-support samples; ``phase``: (N,) phase of every sample;
    ``com``, ``acc``: (N, 3) sampled CoM (m) and acceleration (m/s^2). Returns the flywheel
    torque (N, 3) (N m), the leading foot's share (N,) (1 in single support) and the (D, 2,
    3) forces (N) of the dual-support samples.
    """
    n = com.shape[0]
    fly, lam = np.zeros((n, 3)), np.ones(n)
    if dual.size == 0:
        return fly, lam, np.empty((0, 2, 3))
    ks = phase[dual] // 2
    feet = np.array([d.foot_W for d in designs])
    nrm = np.array(normals)
    f2, fly[dual], lam[dual] = split_dual_support(com[dual], acc[dual], ks, feet, nrm, m, g)
    return fly, lam, f2


def _plan_step(
    k: int,
    designs: list[StepDesign],
    sched: PhaseSchedule,
    run: SampledRun,
    first_stance: Stance,
    keyed: bool,
) -> PlanStep:
    """The :class:`PlanStep` of step ``k``: its phase times, transition, lateral and
    achieved apex (checked against an explicit keyframe when ``keyed``)."""
    n, d, half = len(designs), designs[k], sched.half_s
    stance = Stance(first_stance).at_step(k)
    touchdown = 0.0 if k == 0 else sched.switch_s[k - 1] - half[k - 1]
    liftoff = sched.end_s if k == n - 1 else designs[k + 1].arc.t0_s + half[k]
    if k < n - 1:
        nxt = designs[k + 1].arc
        tt, tp, tv = sched.switch_s[k], nxt.p0_W, d.arc.state_at(d.switch_local_s)[1]
    else:
        tt, tp, tv = math.nan, np.full(3, np.nan), np.full(3, np.nan)
    s0, sd0, l0, ld0, lf = _heading_coordinates(d, *heading_components(d.keyframe.heading_rad))
    energy = d.keyframe.orbital_energy(d.omega)
    T = time_to_apex(s0, sd0, d.omega, energy)
    off, _ = lateral_apex_offset(l0, ld0, lf, d.omega, T if k > 0 else 0.0)
    apex = _achieved_apex(d, sched.bounds_s, run.quintics, designs)
    if keyed and k < n - 1:
        _check_keyed_apex(d, apex, k)
    return PlanStep(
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


def assemble_plan(
    terrain: Terrain,
    designs: list[StepDesign],
    robot: RobotDescription,
    opt: PlannerOptions,
    first_stance: Stance,
    keyed: bool = False,
) -> Plan:
    """Schedule, sample and check the run of ``designs`` (module docstring).

    With ``keyed`` (explicit keyframes), every apex but the last must be met within
    :data:`APEX_TOLERANCE` (m and m/s), else :class:`~psp_opt.errors.KeyframeError`.
    """
    g, m = robot.gravity_mps2, robot.mass_kg
    half = dual_support_halves(designs, opt.dual_support_half_s, robot.min_swing_time_s)
    wide = [d.half_s for d in designs[:-1]]
    if wide and all(math.isfinite(x) for x in wide):
        half = np.array(wide)  # the keyed design's dual-support phases
    normals = [terrain.blocks[d.hint.block_index].normal_W for d in designs]
    fixed = [d.stretch_s for d in designs[:-1]]
    if fixed and all(math.isfinite(x) for x in fixed):
        designs = stretch_dual_support(designs, fixed)  # the keyed design's timing
    else:
        designs = retime_dual_support(designs, half, m, g)
    sched = schedule_phases(designs, half, opt)
    check_swing_times(designs, sched, robot)
    check_step_lengths(designs, robot)
    run = _sample_run(designs, normals, sched, first_stance, opt.dt_s, m, g)
    steps = tuple(
        _plan_step(k, designs, sched, run, first_stance, keyed) for k in range(len(designs))
    )
    warnings = tuple(
        f"step {k}: limit {b} was binding for the lateral foot placement"
        for k, d in enumerate(designs)
        for b in d.binding
    )
    plan = Plan(robot, terrain, steps, run.samples, run.modes, warnings)
    if opt.check:
        check_plan_limits(plan, normals)
    return plan
