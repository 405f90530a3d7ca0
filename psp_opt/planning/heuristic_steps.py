"""Step design for heuristic keyframes: CoM surfaces that follow the terrain (Remark 1).

Step 0 starts at its apex (:func:`~psp_opt.planning.surfaces.first_step`). For each next
step the transition is found in closed form (:mod:`psp_opt.planning.transition`), the
lateral foot is placed (:func:`~psp_opt.planning.surfaces.place_lateral`) and the next CoM
surface is designed: it passes through the transition point, has no lateral slope, and
rises along the heading towards the midpoint of the next two target apex points (the target
apex height above each foothold). The surface fixes the apex height and hence ``omega``,
which moves the transition: the three are solved together by a fixed-point iteration,
accelerated by secant steps (converged to 1e-12 1/s in four to five evaluations off flat
ground, one on level ground). Explicit keyframes are met exactly instead,
by :func:`~psp_opt.planning.surfaces.design_keyed_steps`.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.contact import Stance
from psp_opt.model.frames import heading_components, heading_frame
from psp_opt.model.pendulum import CoMSurface
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.keyframes import FootholdHint, Keyframe
from psp_opt.planning.options import PlannerOptions
from psp_opt.planning.step_design import StepDesign, replaced
from psp_opt.planning.surfaces import (
    first_step,
    foot_height,
    place_lateral_xy,
    surface_through,
    target_apex_points,
)
from psp_opt.planning.transition import NextOrbit, find_transition, guard_terms
from psp_opt.robot import RobotDescription


def _surface_target(targets: np.ndarray, j: int) -> np.ndarray:
    """The point the CoM surface of step j aims at: midway to the next target apex."""
    if j + 1 < len(targets):
        return 0.5 * (targets[j] + targets[j + 1])
    return targets[j]


def _next_omega(w, w_new, residual, w_last, residual_last) -> float:
    """The next iterate of the fixed point ``w = F(w)`` (1/s): the secant root of
    ``F(w) - w`` through this iterate and the last one, or the plain step ``F(w)``.

    ``F`` is a contraction (about 3e-3 on rough ground), so the plain step gains two to three
    digits per iteration; the secant step converges superlinearly and saves about half of the
    iterations (each a transition, a lateral placement and a terrain query). The secant step
    is taken only when it stays within half a residual of the plain step (``F`` is piecewise
    smooth: a lateral limit that starts binding, or a foot that changes block, bends it);
    the convergence test (``|F(w) - w| < 1e-12``) is the same for both.
    """
    if w_last is None or residual == residual_last:
        return w_new
    w_secant = w - residual * (w - w_last) / (residual - residual_last)
    if abs(w_secant - w_new) <= 0.5 * abs(residual):
        return w_secant
    return w_new


def _apex_height_in_leg_range(h: float, robot: RobotDescription, k: int) -> float:
    """``h``, the apex height (m) of step k's CoM surface above its foot, if the legs reach
    it; else an :class:`InfeasiblePlanError` (``apex_height``) naming the step."""
    if not robot.leg_length_min_m < h < robot.leg_length_max_m:
        raise InfeasiblePlanError(
            f"the CoM surface puts the apex {h:.3f} m above the foot, outside the leg "
            f"range ({robot.leg_length_min_m}, {robot.leg_length_max_m}) m",
            constraint="apex_height",
            step=k,
        )
    return h


def _solve_step(
    terrain,
    prev: StepDesign,
    hint: FootholdHint,
    kf: Keyframe,
    targets,
    k: int,
    n: int,
    stance: str,
    robot: RobotDescription,
    opt: PlannerOptions,
    g: float,
    use_guess: bool,
):
    """Transition, lateral foot and CoM surface of step k, solved together (fixed point);
    also whether a transition was solved from a guess (``use_guess`` and more than one
    iteration)."""
    # scalar arithmetic in the loop; the dot products are sums from 0.0, as numpy's
    e0, e1 = heading_components(kf.heading_rad)
    hint_xy = np.array([hint.x_m, hint.y_m])
    s_hint = 0.0 + float(hint_xy[0]) * e0 + float(hint_xy[1]) * e1
    tx, ty, tz = _surface_target(targets, k).tolist()
    arc = prev.arc
    fx, fy = arc.start_floats[4:]
    hint_pair = (float(hint_xy[0]), float(hint_xy[1]))
    prev_foot = (float(prev.foot_W[0]), float(prev.foot_W[1]))
    w = math.sqrt(g / kf.apex_height_m)
    terms = guard_terms(arc, kf.heading_rad, s_hint)  # the same for every omega
    t_guess, guessed = None, False
    w_last = residual_last = None  # the previous iterate and its residual, for the secant
    for _it in range(opt.max_iterations):
        energy = kf.orbital_energy(w)
        nxt = NextOrbit(kf.heading_rad, s_hint, w, energy)
        guessed = guessed or t_guess is not None
        t_star = find_transition(
            arc, nxt, prev.keyframe.heading_rad, step=k, guess_s=t_guess, terms=terms
        )
        t_guess = t_star if use_guess else None
        rx, ry, vx, vy = arc.horizontal_state_at(t_star)
        px, py = rx + fx, ry + fy  # the CoM at the transition, as arc.state_at gives it
        pz = arc.surface.a * px + arc.surface.b * py + arc.surface.c
        foot_xy, binding = place_lateral_xy(
            prev_foot, hint_pair, kf.heading_rad, (px, py), (vx, vy), w, energy, stance, robot
        )
        z_f = foot_height(terrain, hint, foot_xy, opt.foot_margin_m, k)
        fx_new, fy_new = foot_xy
        ds = 0.0 + (tx - px) * e0 + (ty - py) * e1
        apex_z_target = z_f + kf.apex_height_m
        if k + 1 < n and abs(ds) > 1e-6:
            slope = (tz - pz) / ds
        else:
            ds_f = 0.0 + (fx_new - px) * e0 + (fy_new - py) * e1
            slope = (apex_z_target - pz) / ds_f if abs(ds_f) > 1e-6 else 0.0
        # surface_through((px, py, pz), heading, slope) and its apex_height above the foot,
        # in floats (the same operations); the surface is made once the iteration ends
        sa, sb = slope * e0, slope * e1
        sc = pz - sa * px - sb * py
        if not (math.isfinite(sa) and math.isfinite(sb) and math.isfinite(sc)):
            surface_through((px, py, pz), kf.heading_rad, slope)  # raises, naming it
        h = _apex_height_in_leg_range(sa * fx_new + sb * fy_new + sc - z_f, robot, k)
        w_new = math.sqrt(g / h)
        residual = w_new - w
        if abs(residual) < 1e-12:
            w = w_new
            break
        w_next = _next_omega(w, w_new, residual, w_last, residual_last)
        w, w_last, residual_last = w_next, w, residual
    else:
        raise InfeasiblePlanError(
            "transition and CoM surface did not converge",
            constraint="surface_fixed_point",
            step=k,
        )
    foot = np.array([foot_xy[0], foot_xy[1], z_f])
    return t_star, foot, CoMSurface(sa, sb, sc), w, binding, guessed


def design_heuristic_steps(terrain, hints, kfs, robot, opt, first_stance) -> list[StepDesign]:
    """The steps of heuristic keyframes ``kfs`` over ``hints`` (module docstring): step 0
    at its apex, then each step's transition, lateral foot and terrain-following CoM
    surface; the arguments are :func:`~psp_opt.planning.surfaces.design_keyed_steps`'."""
    g = robot.gravity_mps2
    targets = target_apex_points(terrain, hints, kfs)
    n = len(hints)
    designs = [first_step(terrain, hints, kfs, targets, robot, opt, first_stance)]
    # ---- following steps ---------------------------------------------------------------
    for k in range(1, n):
        prev = designs[-1]
        hint, kf = hints[k], kfs[k]
        e, nrm = heading_frame(kf.heading_rad)
        hint_xy = np.array([hint.x_m, hint.y_m])
        stance = Stance(first_stance).at_step(k)
        for use_guess in (True, False):
            t_star, foot, surf, w, binding, guessed = _solve_step(
                terrain, prev, hint, kf, targets, k, n, stance, robot, opt, g, use_guess
            )
            if not guessed:  # solved without a guess: the pass without one would be this one
                break
            # confirm that Newton from the previous iterate kept the first valid root
            nxt = NextOrbit(kf.heading_rad, float(e @ hint_xy), w, kf.orbital_energy(w))
            t_full = find_transition(prev.arc, nxt, prev.keyframe.heading_rad, step=k)
            if abs(t_full - t_star) < 1e-9:
                break
        designs[-1] = replaced(prev, switch_local_s=t_star)
        q = prev.arc.state_floats(t_star)  # the CoM there, its velocity along surf
        p_new, v_new = np.array(q[:3]), np.array([q[3], q[4], surf.a * q[3] + surf.b * q[4]])
        arc = SingleSupportArc(prev.arc.t0_s + t_star, p_new, v_new, foot, surf, w)
        designs.append(StepDesign(hint, kf, foot, surf, w, arc, binding))
    return designs
