"""The phases of a run: when each dual-support phase starts and ends.

The single-support arcs of the designed steps (:class:`~psp_opt.planning.step_design.StepDesign`)
meet at the guard crossings. Around each crossing a dual-support phase of ``2 half`` is
placed: ``half`` is shortened around steps too short for it, so that the swing foot keeps its
minimum time in the air (:func:`dual_support_halves`), and each phase is stretched or shrunk
to minimise the flywheel moment that the two point feet leave over
(:func:`retime_dual_support`). :func:`schedule_phases` then lists every phase's bounds
(:class:`PhaseSchedule`), and :func:`check_swing_times` checks them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.frames import heading_frame
from psp_opt.planning.multicontact import dual_support_moments
from psp_opt.planning.options import PlannerOptions
from psp_opt.planning.step_design import StepDesign, replaced
from psp_opt.planning.transition import time_to_apex
from psp_opt.robot import RobotDescription

DS_STRETCH_CANDIDATES = np.linspace(-0.5, 1.5, 11)
"""Coarse candidate stretches of a dual-support phase, in units of its half duration; the
search then refines around the best one on a grid 5 times finer."""


@dataclass(frozen=True)
class _PhaseEnds:
    """What every candidate timing of the K dual-support phases shares.

    Attributes:
        states: (K, 6, 3) position, velocity, acceleration where phase k leaves arc k
            (local time ``switch - half``) and joins arc k+1 (local time ``half``).
        feet_W: (N, 3) footholds (m) of the N steps.
    """

    states: np.ndarray
    feet_W: np.ndarray


def _phase_ends(designs: list[StepDesign], half: np.ndarray) -> _PhaseEnds:
    """The :class:`_PhaseEnds` of ``designs`` with dual-support halves ``half`` (s)."""
    ends = []
    for k, h in enumerate(half.tolist()):  # arc.state_at's numbers, as floats
        a, b = designs[k], designs[k + 1]
        ends.append((*a.arc.state_floats(a.switch_local_s - h), *b.arc.state_floats(h)))
    feet = np.array([d.foot_W for d in designs])
    return _PhaseEnds(np.array(ends).reshape(-1, 6, 3), feet)


def _ds_residuals(
    ends: _PhaseEnds,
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
    E = ends.states  # (K, 6, 3)
    K = E.shape[0]
    stretches = np.broadcast_to(np.asarray(stretches, dtype=float), (K, np.shape(stretches)[-1]))
    M = stretches.shape[1]
    dur = (2 * half[:, None] + stretches).ravel()  # (K M,)
    Eb = np.repeat(E, M, axis=0)  # (K M, 6, 3)
    x0, v0, a0, x1, v1, a1 = (Eb[:, i] for i in range(6))
    T = dur[:, None]
    # the quintic's c3..c5 in closed form: the boundary residuals r0, r1, r2 of position,
    # velocity and acceleration solve [T^3 T^4 T^5; 3T^2 4T^3 5T^4; 6T 12T^2 20T^3] c = r
    r0 = x1 - (x0 + v0 * T + 0.5 * a0 * T**2)
    r1 = (v1 - (v0 + a0 * T)) * T
    r2 = (a1 - a0) * (0.5 * T**2)
    inv3 = 1.0 / T**3
    c345 = (
        (10.0 * r0 - 4.0 * r1 + r2) * inv3,
        (-15.0 * r0 + 7.0 * r1 - 2.0 * r2) * (inv3 / T),
        (6.0 * r0 - 3.0 * r1 + r2) * (inv3 / T**2),
    )  # each (K M, 3)
    tau = np.linspace(0.0, 1.0, n_pts)[None, :] * dur[:, None]  # (K M, P)
    p, a = np.empty((3, K * M, n_pts)), np.empty((3, K * M, n_pts))  # components first
    for j in range(3):
        x0j, v0j, a0j = x0[:, j, None], v0[:, j, None], a0[:, j, None]
        c3, c4, c5 = (c[:, j, None] for c in c345)
        p[j] = x0j + tau * (v0j + tau * (0.5 * a0j + tau * (c3 + tau * (c4 + tau * c5))))
        a[j] = a0j + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
    shape = (3, K, M * n_pts)  # one row per phase: its candidates' points
    moment = dual_support_moments(p.reshape(shape), a.reshape(shape), ends.feet_W, m, g)
    return np.maximum.reduce([np.abs(x).reshape(K, M, n_pts).max(axis=2) for x in moment])


MIN_DUAL_SUPPORT_HALF_S = 0.03
"""Dual-support phases are not shortened below twice this (s) to make room for a swing."""


def dual_support_halves(designs: list[StepDesign], half_s: float, min_swing_s: float) -> np.ndarray:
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


def retime_dual_support(
    designs: list[StepDesign], half: np.ndarray, m: float, g: float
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
    ends = _phase_ends(designs, half)
    best = coarse[np.argmin(_ds_residuals(ends, half, coarse * hk, m, g), axis=1)]
    step = float(coarse[1] - coarse[0])
    fine = best[:, None] + np.linspace(-step, step, 11)[None, :]  # refine around each optimum
    costs = _ds_residuals(ends, half, fine * hk, m, g)
    stretch = fine[np.arange(len(best)), np.argmin(costs, axis=1)] * half
    return stretch_dual_support(designs, stretch)


def stretch_dual_support(designs: list[StepDesign], stretch) -> list[StepDesign]:
    """``designs`` with dual-support phase k lasting ``2 half + stretch[k]`` (s): arc k+1,
    and everything after it, shifted by the stretches before it."""
    out = [designs[0]]
    for k in range(1, len(designs)):
        prev = out[-1]
        t0 = prev.arc.t0_s + prev.switch_local_s + float(stretch[k - 1])
        out.append(replaced(designs[k], arc=replaced(designs[k].arc, t0_s=t0)))
    return out


def last_duration(d: StepDesign, opt: PlannerOptions) -> float:
    """Local duration (s) of the final step: to its apex, turning point, or stop distance."""
    e, _ = heading_frame(d.keyframe.heading_rad)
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


@dataclass(frozen=True)
class PhaseSchedule:
    """When each phase of the run starts and ends (global times, s).

    Attributes:
        half_s: (K,) half duration of each of the K = N - 1 dual-support phases (s).
        switch_s: K guard crossings (s); dual-support phase k spans
            ``[switch_s[k] - half_s[k], t0 of arc k+1 + half_s[k]]``.
        end_s: end of the run (s).
        bounds_s: the 2 N boundaries of the 2 N - 1 phases, single support (even index i,
            step i // 2) and dual support (odd index) alternating, from 0 to ``end_s`` (s).
    """

    half_s: np.ndarray
    switch_s: list[float]
    end_s: float
    bounds_s: list[float]


def schedule_phases(
    designs: list[StepDesign], half: np.ndarray, opt: PlannerOptions
) -> PhaseSchedule:
    """The :class:`PhaseSchedule` of retimed ``designs`` with dual-support halves ``half``."""
    n = len(designs)
    t_switch = [designs[k].arc.t0_s + designs[k].switch_local_s for k in range(n - 1)]
    t_end = designs[-1].arc.t0_s + last_duration(designs[-1], opt)
    bounds = [0.0]
    for k, ts in enumerate(t_switch):
        bounds += [ts - half[k], designs[k + 1].arc.t0_s + half[k]]
    bounds.append(t_end)
    return PhaseSchedule(half, t_switch, t_end, bounds)


def check_swing_times(
    designs: list[StepDesign], sched: PhaseSchedule, robot: RobotDescription
) -> None:
    """Every single support lasts >= 0 s, and every swing >= the robot's minimum swing time."""
    n, half = len(designs), sched.half_s
    for k in range(n):
        start = 0.0 if k == 0 else designs[k].arc.t0_s + half[k - 1]
        end = sched.end_s if k == n - 1 else sched.switch_s[k] - half[k]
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
