"""CoM surfaces through the keyframe apex points (paper Def. 4 and Remark 1).

A keyframe's apex is the instant the CoM passes over the stance foot along the step's
heading; its apex height ``h`` is the CoM height above the foot then. Every step's CoM
surface here is a plane ``z = z_f + h + sigma e . (p - p_f)`` with no lateral slope, so the
height on the line over the foot is exactly ``z_f + h`` wherever the CoM crosses it, and
``omega = sqrt(g / h)`` is fixed by the keyframe. The horizontal motion of the pendulum
depends on the surfaces only through ``omega``, so with explicit keyframes the transitions
(closed form, :mod:`psp_opt.planning.transition`) and the lateral feet are found in one
pass, without the heuristic planner's fixed-point iteration.

What is left to design is the slope ``sigma`` of each plane. One plane per step through
the transition point *and* the apex (the paper's continuous piecewise-linear surface) has
its slope forced by the previous plane; over uneven ground, or with apex heights that
alternate, that chain zig-zags and diverges from step to step (``sigma_k d+ +
sigma_k+1 d- = dz`` at every switch). So consecutive planes are not required to meet at the
switch: the surface *breaks* there, and the dual-support quintic (paper Remark 2), which
the CoM follows around every switch anyway, joins the two planes. The slopes of all steps
are chosen together by least squares: the vertical accelerations of those quintics
(their boundary values, hence the accelerations, are affine in the slopes), plus
:data:`SLOPE_WEIGHT` times the deviations from the terrain aims (the secant to the next
apex point, as the heuristic planner aims), subject to hard linear limits at samples of
the whole run: every leg in its range and the total contact force in the friction cones
(:mod:`psp_opt.planning.keyed_slopes`). Single-support arcs stay exact pendulums on their
planes (Newton-Euler exact, no flywheel moment); transitions stay closed form.

A keyframe that cannot be met raises :class:`~psp_opt.errors.KeyframeError` naming the
step and the limit (apex height outside the leg range, the leg at the apex longer than
the robot's leg, the apex falling inside a dual-support phase, no slopes within the
limits: then the limits that contradict each other are named).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from psp_opt.errors import InfeasiblePlanError, KeyframeError
from psp_opt.model.contact import Stance
from psp_opt.model.frames import heading_components, heading_frame
from psp_opt.model.pendulum import CoMSurface
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.assembly import check_step_lengths
from psp_opt.planning.keyed_slopes import constrained_slopes
from psp_opt.planning.keyframes import FootholdHint, Keyframe
from psp_opt.planning.lateral import clamp_step_width, lateral_foot
from psp_opt.planning.multicontact import quintic_coefficients
from psp_opt.planning.options import PlannerOptions
from psp_opt.planning.step_design import StepDesign
from psp_opt.planning.transition import NextOrbit, find_transition, time_to_apex
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import Terrain


def surface_through(point_W, heading: float, slope: float) -> CoMSurface:
    """The plane through ``point_W`` (3,) (m) rising by ``slope`` along ``heading`` (rad),
    level across."""
    c, s = heading_components(heading)
    a, b = slope * c, slope * s
    return CoMSurface(a, b, float(point_W[2] - a * point_W[0] - b * point_W[1]))


def foot_height(
    terrain: Terrain, hint: FootholdHint, xy: np.ndarray, margin: float, step: int
) -> float:
    """Height (m) of the foothold ``xy`` (2,) on the hint's block, kept ``margin`` inside it."""
    block = terrain.blocks[hint.block_index]
    if not block.contains(xy[0], xy[1], margin):
        raise InfeasiblePlanError(
            f"foothold ({xy[0]:.3f}, {xy[1]:.3f}) m is not on block {hint.block_index} "
            f"with a {margin} m margin (edge distance {block.signed_margin(*xy):.3f} m)",
            constraint="foothold_on_block",
            step=step,
        )
    return block.height_at(xy[0], xy[1])


def target_apex_points(terrain: Terrain, hints, kfs) -> np.ndarray:
    """(N, 3) keyed apex points over the hints: hint (x, y), block height + apex height."""
    pts = []
    for h, kf in zip(hints, kfs, strict=True):
        z = terrain.blocks[h.block_index].height_at(h.x_m, h.y_m)
        pts.append((h.x_m, h.y_m, z + kf.apex_height_m))
    return np.array(pts)


def place_lateral(
    prev_foot_W: np.ndarray,
    foot_xy: np.ndarray,
    heading: float,
    P,
    V,
    omega: float,
    energy: float,
    stance: str,
    robot: RobotDescription,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Lateral foot placement at the transition state (P, V) within the step-width limits.

    ``foot_xy`` (2,) gives the foot's sagittal coordinate; ``P``, ``V``: the CoM position (m)
    and velocity (m/s) there, of which x and y are read. Returns the foot (2,) with its
    lateral coordinate from :func:`lateral_foot`, and the limits that were binding.
    """
    xy, binding = place_lateral_xy(
        prev_foot_W, foot_xy, heading, P, V, omega, energy, stance, robot
    )
    return np.array(xy), binding


def place_lateral_xy(
    prev_foot_W, foot_xy, heading: float, P, V, omega: float, energy: float, stance: str, robot
) -> tuple[tuple[float, float], tuple[str, ...]]:
    """:func:`place_lateral` with the foot as two floats ``(x, y)`` (m): the same numbers,
    for the planner's fixed-point loop (any sequences of numbers as arguments)."""
    c, s = heading_components(heading)  # e = (c, s), nrm = (-s, c)
    # the dot products as sums from 0.0: the numbers of numpy's dot of 2-vectors
    fx, fy = float(foot_xy[0]), float(foot_xy[1])
    px, py, vx, vy = float(P[0]), float(P[1]), float(V[0]), float(V[1])
    s0 = 0.0 + (px - fx) * c + (py - fy) * s
    T = time_to_apex(s0, 0.0 + vx * c + vy * s, omega, energy)
    l_f = lateral_foot(0.0 + px * -s + py * c, 0.0 + vx * -s + vy * c, omega, T)
    prev_l = 0.0 + float(prev_foot_W[0]) * -s + float(prev_foot_W[1]) * c
    l_f, binding = clamp_step_width(
        l_f, prev_l, stance, robot.step_width_min_m, robot.step_width_max_m
    )
    shift = l_f - (0.0 + fx * -s + fy * c)
    return (fx + shift * -s, fy + shift * c), binding


def first_step(
    terrain: Terrain,
    hints: list[FootholdHint],
    kfs: list[Keyframe],
    targets: np.ndarray,
    robot: RobotDescription,
    opt: PlannerOptions,
    first_stance: Stance,
) -> StepDesign:
    """Step 0, started at its apex: the CoM over the hint at the keyed height, the foot
    offset laterally for the quasi-limit cycle, the plane aimed midway to the next apex."""
    g = robot.gravity_mps2
    h0, kf0 = hints[0], kfs[0]
    e0, n0 = heading_frame(kf0.heading_rad)
    w0 = math.sqrt(g / kf0.apex_height_m)
    if len(hints) > 1:
        L0 = float(np.linalg.norm(targets[1, :2] - targets[0, :2]))
        tau = math.asinh(0.5 * L0 * w0 / abs(kf0.apex_velocity_mps)) / w0
        d0 = 0.5 * opt.step_width_m / math.cosh(w0 * tau)
        tgt = 0.5 * (targets[0] + targets[1])
    else:
        d0 = 0.5 * opt.step_width_m
        tgt = targets[0]
    side = 1.0 if first_stance == Stance.RIGHT else -1.0  # CoM left of a right foot
    hint_xy = np.array([h0.x_m, h0.y_m])
    foot_xy = hint_xy - side * d0 * n0
    z_f = foot_height(terrain, h0, foot_xy, opt.foot_margin_m, 0)
    apex = np.array([hint_xy[0], hint_xy[1], z_f + kf0.apex_height_m])
    ds = float(e0 @ (tgt[:2] - apex[:2]))
    slope = (tgt[2] - apex[2]) / ds if abs(ds) > 1e-6 else 0.0
    surf = surface_through(apex, kf0.heading_rad, slope)
    foot = np.array([foot_xy[0], foot_xy[1], z_f])
    v0 = np.array([kf0.apex_velocity_mps * e0[0], kf0.apex_velocity_mps * e0[1], 0.0])
    v0[2] = surf.a * v0[0] + surf.b * v0[1]
    arc = SingleSupportArc(0.0, apex, v0, foot, surf, surf.omega(foot, g))
    return StepDesign(h0, kf0, foot, surf, arc.omega, arc, ())


def _check_apex(kf: Keyframe, foot: np.ndarray, P, V, omega: float, robot, k: int) -> None:
    """The keyed apex height must lie inside the leg range, with the leg at the apex too."""
    h = kf.apex_height_m
    lo, hi = robot.leg_length_min_m, robot.leg_length_max_m
    if not lo < h < hi:
        raise KeyframeError(
            f"keyframe {k}: apex height {h:.3f} m is outside the leg range ({lo}, {hi}) m",
            step=k,
            limit="leg_length_min_m" if h <= lo else "leg_length_max_m",
            constraint="apex_height",
        )
    e, nrm = heading_frame(kf.heading_rad)
    T = time_to_apex(
        float(e @ (P[:2] - foot[:2])), float(e @ V[:2]), omega, kf.orbital_energy(omega)
    )
    if not math.isfinite(T):
        return
    arc = SingleSupportArc(0.0, P, V, foot, CoMSurface(0.0, 0.0, 0.0), omega)
    lateral = float(nrm @ (arc.state_at(T)[0][:2] - foot[:2]))
    leg = math.hypot(h, lateral)
    if leg > hi:
        raise KeyframeError(
            f"keyframe {k}: at the apex the leg is {leg:.3f} m long (apex height {h:.3f} m, "
            f"lateral offset {lateral:.3f} m), more than leg_length_max_m = {hi} m",
            step=k,
            limit="leg_length_max_m",
            constraint="apex_height",
        )


def _quintic_rows(duration_s: float, n_pts: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions and accelerations, each (n_pts, 6), at ``n_pts`` times over
    ``[0, duration_s]`` of the quintic whose boundary values are
    ``b = [x0, v0, a0, x1, v1, a1]``, as rows applied to ``b``."""
    C = quintic_coefficients(*np.eye(6), duration_s)  # (6 coefficients, 6 boundary values)
    tau = np.linspace(0.0, duration_s, n_pts)[:, None]
    pos = np.hstack([tau**0, tau, tau**2, tau**3, tau**4, tau**5])
    acc = np.hstack([0 * tau, 0 * tau, 2 + 0 * tau, 6 * tau, 12 * tau**2, 20 * tau**3])
    return pos @ C, acc @ C


def _sagittal(arc: SingleSupportArc, e: np.ndarray, t_local: float) -> np.ndarray:
    """``[s, s', s'']`` of ``arc`` along ``e`` (2,) relative to its foot at ``t_local`` (s)."""
    p, v, a = arc.state_at(t_local)
    return np.array([float(e @ (p[:2] - arc.foot_W[:2])), float(e @ v[:2]), float(e @ a[:2])])


def _acceleration_rows(designs: list[StepDesign], apex_z, half_s: float):
    """Vertical accelerations of the dual-support quintics, ``M sigma + m``, at
    :data:`DS_SAMPLES` times of every phase (each ``2 half_s`` around its switch): affine in
    the slopes, as the quintics' boundary values are."""
    n = len(designs)
    acc_rows, acc_consts = [], []
    for k, d in enumerate(designs[:-1]):
        e = heading_frame(d.keyframe.heading_rad)[0]
        d1 = designs[k + 1]
        ta = max(d.switch_local_s - half_s, 0.0)
        T = d.switch_local_s - ta + half_s
        _, Aq = _quintic_rows(T, DS_SAMPLES)
        B = np.zeros((6, 2))
        B[:3, 0] = _sagittal(d.arc, e, ta)
        B[3:, 1] = _sagittal(d1.arc, heading_frame(d1.keyframe.heading_rad)[0], half_s)
        c = np.array([apex_z[k], 0.0, 0.0, apex_z[k + 1], 0.0, 0.0])
        row = np.zeros((DS_SAMPLES, n))
        row[:, k : k + 2] = Aq @ B
        acc_rows.append(row)
        acc_consts.append(Aq @ c)
    M = np.vstack(acc_rows) if acc_rows else np.zeros((0, n))
    m = np.concatenate(acc_consts) if acc_consts else np.zeros(0)
    return M, m


def _slopes(
    terrain: Terrain,
    designs: list[StepDesign],
    apex_z,
    robot: RobotDescription,
    opt: PlannerOptions,
    weight: float,
):
    """Slopes (N,) of the planes through the apex points (module docstring), each with the
    dual-support stretches (s) they need or None (the retiming's) and the dual-support
    halves (s) or None (the planner's), best first.

    Each dual-support phase k joins arc k at ``switch - half`` to arc k+1 at ``half``; its
    CoM height is a quintic whose boundary values are linear in the two slopes, and so are
    its vertical accelerations at :data:`DS_SAMPLES` times. The slopes minimise the sum of
    their squares ((m/s^2)^2) plus ``weight`` times the squared deviations from the terrain
    aims, with every leg in its range and the total contact force in the friction cones as
    hard limits (:func:`~psp_opt.planning.keyed_slopes.constrained_slopes`).
    """
    n = len(designs)
    aims = np.array([_aim(designs, apex_z, k) for k in range(n)])
    M, m = _acceleration_rows(designs, apex_z, opt.dual_support_half_s)
    sq = math.sqrt(weight)
    lhs = np.vstack([M, sq * np.eye(n)])
    rhs = np.concatenate([-m, sq * aims])
    normals = [terrain.blocks[d.hint.block_index].normal_W for d in designs]
    return constrained_slopes(
        designs, apex_z, lhs, rhs, normals, robot, opt, lambda sl: _on_planes(designs, apex_z, sl)
    )


DS_SAMPLES = 9
"""Vertical accelerations sampled per dual-support phase by :func:`_slopes`."""
SLOPE_WEIGHT = 1.0
"""Weight ((m/s^2)^2 per unit slope^2) of the terrain aims against the dual-support
accelerations in :func:`_slopes`. Over 120 explicit-keyframe walks (25 steps, six terrain
kinds, seeds 0-9, the heuristic keyframes given explicitly and randomised ones: apex
heights 0.95-1.08 m, speeds x0.8-1.2) the default robot plans 98 (54 + 44; 77 with the
earlier penalty rows); the other 22 raise a KeyframeError naming limits that no slopes
keep at any of the dual-support timings tried (21 friction cones, 1 leg). CPU per walk:
planned 0.10-0.50 s (median 0.15), refused 0.58-1.05 s; 0.02-0.05 s with the penalty
rows."""


def keyed_step_designs(
    terrain: Terrain,
    hints: list[FootholdHint],
    kfs: list[Keyframe],
    robot: RobotDescription,
    opt: PlannerOptions,
    first_stance: Stance,
    slope_weight: float = SLOPE_WEIGHT,
) -> list[StepDesign]:
    """Steps whose CoM surfaces pass through the keyframes' apex points (module docstring),
    one design after another, best first (a generator: the caller keeps the first whose
    plan passes its checks); the same footholds and horizontal motion in each, different
    slopes and dual-support timings."""
    g = robot.gravity_mps2
    targets = target_apex_points(terrain, hints, kfs)
    n = len(hints)
    first = first_step(terrain, hints, kfs, targets, robot, opt, first_stance)
    # 1. the horizontal motion: transitions and lateral feet (planes level through the apexes)
    designs = [first]
    apex_z = [float(first.foot_W[2] + kfs[0].apex_height_m)]
    for k in range(1, n):
        prev, hint, kf = designs[-1], hints[k], kfs[k]
        e, _ = heading_frame(kf.heading_rad)
        hint_xy = np.array([hint.x_m, hint.y_m])
        stance = Stance(first_stance).at_step(k)
        w = math.sqrt(g / kf.apex_height_m)
        energy = kf.orbital_energy(w)
        nxt = NextOrbit(kf.heading_rad, float(e @ hint_xy), w, energy)
        t_star = find_transition(prev.arc, nxt, prev.keyframe.heading_rad, step=k)
        P, V, _ = prev.arc.state_at(t_star)
        foot_xy, binding = place_lateral(
            prev.foot_W, hint_xy, kf.heading_rad, P, V, w, energy, stance, robot
        )
        foot = np.array([*foot_xy, foot_height(terrain, hint, foot_xy, opt.foot_margin_m, k)])
        _check_apex(kf, foot, P, V, w, robot, k)
        apex_z.append(float(foot[2] + kf.apex_height_m))
        level = CoMSurface(0.0, 0.0, apex_z[-1])
        designs[-1] = replace(prev, switch_local_s=t_star)
        arc = SingleSupportArc(prev.arc.t0_s + t_star, P.copy(), V.copy(), foot, level, w)
        designs.append(StepDesign(hint, kf, foot, level, w, arc, binding))
    check_step_lengths(designs, robot)  # the footholds' limits before the slopes'
    # 2. the slopes, then the arcs on their planes
    for slopes, stretch, half in _slopes(terrain, designs, apex_z, robot, opt, slope_weight):
        placed = _on_planes(designs, apex_z, slopes)
        # the dual-support timing the slopes were designed for, where it is not the planner's
        fixed = placed[:-1]
        if stretch is not None:
            fixed = [replace(d, stretch_s=float(x)) for d, x in zip(fixed, stretch, strict=True)]
        if half is not None:
            fixed = [replace(d, half_s=float(x)) for d, x in zip(fixed, half, strict=True)]
        yield fixed + placed[-1:]


def design_keyed_steps(
    terrain: Terrain,
    hints: list[FootholdHint],
    kfs: list[Keyframe],
    robot: RobotDescription,
    opt: PlannerOptions,
    first_stance: Stance,
    slope_weight: float = SLOPE_WEIGHT,
) -> list[StepDesign]:
    """The first (best) design of :func:`keyed_step_designs`."""
    args = (terrain, hints, kfs, robot, opt, first_stance, slope_weight)
    return next(keyed_step_designs(*args))


def _on_planes(designs: list[StepDesign], apex_z, slopes) -> list[StepDesign]:
    """``designs`` with their arcs on the planes of ``slopes`` through the apex points."""
    out = []
    for d, z, sl in zip(designs, apex_z, slopes, strict=True):
        surf = surface_through(np.array([*d.foot_W[:2], z]), d.keyframe.heading_rad, float(sl))
        p0, v0 = d.arc.p0_W.copy(), d.arc.v0_W.copy()
        p0[2] = float(surf.height(p0[0], p0[1]))
        v0[2] = surf.a * v0[0] + surf.b * v0[1]
        arc = replace(d.arc, p0_W=p0, v0_W=v0, surface=surf)
        out.append(replace(d, surface=surf, arc=arc))
    return out


def _aim(designs: list[StepDesign], apex_z: list[float], k: int) -> float:
    """Terrain slope of step k: the secant to the next apex point (the last: from the one
    before) along the step's heading."""
    j0, j1 = (k, k + 1) if k + 1 < len(designs) else (k - 1, k)
    if j0 < 0:
        return 0.0
    e, _ = heading_frame(designs[k].keyframe.heading_rad)
    ds = float(e @ (designs[j1].foot_W[:2] - designs[j0].foot_W[:2]))
    return (apex_z[j1] - apex_z[j0]) / ds if abs(ds) > 1e-6 else 0.0
