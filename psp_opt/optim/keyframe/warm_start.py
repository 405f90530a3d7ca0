"""Warm starts of the keyframe NLP, and its designs turned back into the planner's steps.

:func:`design_from_plan` reads the NLP variables off an existing plan (the heuristic one),
:func:`analytic_warm_start` makes them without the planner; :func:`specs_from_design` turns
a design into :class:`~psp_opt.planning.planner.StepSpec` and :func:`make_exact` re-derives
the surfaces' offsets by the planner's closed forms so that :func:`plan_from_steps` accepts
them.
"""

from __future__ import annotations

import numpy as np

from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import CoMSurface
from psp_opt.optim.keyframe.options import KeyframeDesign, ProblemData
from psp_opt.optim.keyframe.problem import KeyframeNlp
from psp_opt.plan import Plan
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.automaton import Stance
from psp_opt.planning.keyframes import FootholdHint, Keyframe
from psp_opt.planning.lateral import clamp_step_width, lateral_foot
from psp_opt.planning.planner import StepSpec
from psp_opt.planning.transition import NextOrbit, find_transition, time_to_apex
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import Terrain


def design_from_plan(
    plan: Plan, hints: list[FootholdHint], stop_at_end: bool = True
) -> KeyframeDesign:
    """The NLP variables of an existing plan (e.g. the heuristic one), as a warm start."""
    st = plan.steps
    N = len(st)
    v = np.array([s.apex_velocity_mps for s in st])
    h = np.array([s.apex_height_m for s in st])
    slope = np.empty(N)
    shift = np.empty((N, 2))
    D = np.array([s.lateral_apex_offset_m for s in st])
    sp = np.empty(N - 1)
    sm = np.empty(N - 1)
    for k, s in enumerate(st):
        e, n = heading_frame(s.heading_rad)
        slope[k] = s.surface.a * e[0] + s.surface.b * e[1]
        d = s.foot_W[:2] - np.array([hints[k].x_m, hints[k].y_m])
        shift[k] = (float(e @ d), float(n @ d))
    for k in range(N - 1):
        P = st[k].transition_com_W[:2]
        e0, _ = heading_frame(st[k].heading_rad)
        e1, n1 = heading_frame(st[k + 1].heading_rad)
        sp[k] = float(e0 @ (P - st[k].foot_W[:2]))
        sm[k] = float(e1 @ (P - st[k + 1].foot_W[:2]))
        if stop_at_end and k == N - 2:
            D[N - 1] = float(n1 @ (P - st[k + 1].foot_W[:2]))
    if stop_at_end:
        v[-1] = 0.0
    return KeyframeDesign(v, h, slope, shift, D, sp, sm)


def plan_stretches(plan: Plan) -> np.ndarray:
    """Dual-support retiming (s) the planner applied before each step, (N,).

    Phase k spans ``[t_switch_k - half_k, t_switch_k + stretch_{k+1} + half_k]``, so
    ``stretch_{k+1} = liftoff_k + touchdown_{k+1} - 2 t_switch_k``.
    """
    st = plan.steps
    out = np.full(len(st), 0.005)
    for k in range(1, len(st)):
        t = st[k - 1].transition_time_s
        out[k] = st[k - 1].liftoff_time_s + st[k].touchdown_time_s - 2.0 * t
    return out


def analytic_warm_start(nlp: KeyframeNlp, data: ProblemData, speed_mps: float) -> KeyframeDesign:
    """A warm start without the planner: nominal keyframes, feet on the path points."""
    N = nlp.n_steps
    r = nlp.robot
    w = r.omega_nominal
    half_w = 0.5 * nlp.planner_options.step_width_m
    v = np.full(N, speed_mps)
    if nlp.options.stop_at_end:
        v[-1] = 0.0
    left = data.stance_left
    D = -left * 0.5 * half_w
    shift = np.column_stack([np.zeros(N), left * half_w])
    shift[0, 1] = -D[0]
    sp = np.full(N - 1, 0.2)
    sm = np.full(N - 1, -0.2)
    del w
    return KeyframeDesign(
        v, np.full(N, r.apex_height_m), data.params["slope_ref"].copy(), shift, D, sp, sm
    )


def specs_from_design(
    terrain: Terrain, hints, design: KeyframeDesign, robot: RobotDescription
) -> tuple[list[StepSpec], np.ndarray]:
    """StepSpecs (feet on their blocks, surfaces, keyframes) and the start CoM (3,) of a design."""
    specs = []
    for k, hh in enumerate(hints):
        e, n = heading_frame(hh.heading_rad)
        xy = (
            np.array([hh.x_m, hh.y_m])
            + design.foot_shift_m[k, 0] * e
            + design.foot_shift_m[k, 1] * n
        )
        block = terrain.blocks[hh.block_index]
        foot = np.array([xy[0], xy[1], block.height_at(*xy)])
        s = float(design.slope[k])
        c = foot[2] + design.apex_height_m[k] - s * float(e @ xy)
        surf = CoMSurface(s * e[0], s * e[1], c)
        kf = Keyframe(
            float(design.apex_velocity_mps[k]), float(design.apex_height_m[k]), hh.heading_rad
        )
        specs.append(StepSpec(foot, hh.block_index, surf, kf))
    e0, n0 = heading_frame(hints[0].heading_rad)
    f0 = specs[0].foot_W
    com0 = np.array([*(f0[:2] + design.lateral_offset_m[0] * n0), 0.0])
    com0[2] = specs[0].surface.height(com0[0], com0[1])
    del robot
    return specs, com0


def make_exact(
    specs: list[StepSpec],
    start_com_W: np.ndarray,
    robot: RobotDescription,
    first_stance: Stance,
    max_iterations: int = 50,
) -> list[StepSpec]:
    """Re-derive each surface's offset so it passes exactly through the actual transition.

    Runs the planner's forward recursion (closed-form transitions by
    :func:`find_transition`, the lateral rule) keeping each step's slope, apex velocity and
    sagittal foot, and moves the surface offset ``c`` (a fixed point with omega): the NLP
    meets height continuity to its tolerance, :func:`plan_from_steps` wants 1e-6 m.
    """
    g = robot.gravity_mps2
    out = [specs[0]]
    sp0 = specs[0]
    e0, _ = heading_frame(sp0.keyframe.heading_rad)
    w0 = sp0.surface.omega(sp0.foot_W, g)
    v0 = np.array(
        [sp0.keyframe.apex_velocity_mps * e0[0], sp0.keyframe.apex_velocity_mps * e0[1], 0.0]
    )
    v0[2] = sp0.surface.a * v0[0] + sp0.surface.b * v0[1]
    arc = SingleSupportArc(0.0, np.asarray(start_com_W, float), v0, sp0.foot_W, sp0.surface, w0)
    prev_heading = sp0.keyframe.heading_rad
    prev_foot = sp0.foot_W
    for k in range(1, len(specs)):
        sp = specs[k]
        kf = sp.keyframe
        e, n = heading_frame(kf.heading_rad)
        slope = sp.surface.a * e[0] + sp.surface.b * e[1]
        surf, foot = sp.surface, np.asarray(sp.foot_W, float).copy()
        stance = first_stance if k % 2 == 0 else Stance(first_stance).other
        for _ in range(max_iterations):
            w = surf.omega(foot, g)
            nxt = NextOrbit(kf.heading_rad, float(e @ foot[:2]), w, kf.orbital_energy(w))
            t = find_transition(arc, nxt, prev_heading, step=k)
            P, V, _ = arc.state_at(t)
            T = time_to_apex(float(e @ (P[:2] - foot[:2])), float(e @ V[:2]), w, nxt.energy)
            l_f = lateral_foot(float(n @ P[:2]), float(n @ V[:2]), w, T)
            l_f, _ = clamp_step_width(
                l_f,
                float(n @ prev_foot[:2]),
                stance,
                robot.step_width_min_m,
                robot.step_width_max_m,
            )
            foot_xy = foot[:2] + (l_f - float(n @ foot[:2])) * n
            c_new = float(P[2] - slope * float(e @ P[:2]))
            moved = abs(c_new - surf.c) + float(np.max(np.abs(foot_xy - foot[:2])))
            surf = CoMSurface(slope * e[0], slope * e[1], c_new)
            foot = np.array([foot_xy[0], foot_xy[1], foot[2]])
            if moved < 1e-14:
                break
        w = surf.omega(foot, g)
        v_new = V.copy()
        v_new[2] = surf.a * V[0] + surf.b * V[1]
        arc = SingleSupportArc(0.0, P.copy(), v_new, foot, surf, w)
        kf_new = Keyframe(kf.apex_velocity_mps, surf.apex_height(foot), kf.heading_rad)
        out.append(StepSpec(np.asarray(sp.foot_W, float), sp.block_index, surf, kf_new))
        prev_heading, prev_foot = kf.heading_rad, foot
    return out
