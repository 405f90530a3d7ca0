"""Phase-space planning over rough terrain: keyframes + footholds -> :class:`~psp_opt.plan.Plan`.

With explicit keyframes the CoM surfaces are designed through the keyframes' apex points
(:mod:`psp_opt.planning.surfaces`). With the heuristic keyframes the planner runs the hybrid
automaton forward, step by step:

1. Step 0 starts at its apex: CoM above the foot sagittally, offset laterally for
   the quasi-limit cycle, moving at the keyed apex velocity.
2. For each next step, the transition is found in closed form
   (:mod:`psp_opt.planning.transition`), the lateral foot is placed
   (:mod:`psp_opt.planning.lateral`) and the next CoM surface is designed (Remark 1):
   it passes through the transition point, has no lateral slope, and rises along the
   heading towards the midpoint of the next two target apex points (target apex height
   above each foothold), so it follows the terrain slope. The surface fixes the apex
   height and hence ``omega``, which moves the transition: the three are solved
   together by a fixed-point iteration (converged to 1e-12 1/s in a few iterations);
   :mod:`psp_opt.planning.heuristic_steps`.
3. The switch is smoothed by a dual-support phase of ``2 * dual_support_half_s``
   centred on the guard crossing, with a quintic CoM and a force split
   (:mod:`psp_opt.planning.multicontact`).
4. The run is sampled on a uniform grid and checked: leg lengths, friction cones,
   flywheel torque, step length and width, swing time. A violated constraint raises
   :class:`~psp_opt.errors.InfeasiblePlanError` naming it and the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from psp_opt.errors import InfeasiblePlanError, InvalidParameterError, KeyframeError
from psp_opt.model.contact import Stance, parse_stance
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import CoMSurface
from psp_opt.plan import Plan
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.assembly import StepDesign, assemble_plan
from psp_opt.planning.checks import check_plan_limits
from psp_opt.planning.heuristic_steps import design_heuristic_steps
from psp_opt.planning.keyframes import (
    FootholdHint,
    Keyframe,
    footholds_from_terrain,
    heuristic_keyframes,
)
from psp_opt.planning.options import DEFAULT_PLANNER_OPTIONS, PlannerOptions
from psp_opt.planning.surfaces import keyed_step_designs, place_lateral
from psp_opt.planning.transition import NextOrbit, find_transition
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain

__all__ = [
    "PlannerOptions",
    "StepSpec",
    "check_plan_limits",
    "plan_from_steps",
    "plan_to_specs",
    "plan_walk",
]


def plan_walk(
    terrain: Terrain,
    n_steps: int | None = None,
    *,
    keyframes: list[Keyframe] | None = None,
    hints: list[FootholdHint] | None = None,
    speed_mps: float = 0.6,
    robot: RobotDescription = DEFAULT_ROBOT,
    options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    stop_at_end: bool = True,
    backward: bool = False,
    first_stance: Stance | str = Stance.RIGHT,
) -> Plan:
    """Plan a walk over ``terrain``.

    Args:
        terrain: the terrain; its path gives one foothold hint per block.
        n_steps: number of steps (default: one per hint / keyframe).
        keyframes: explicit keyframes, met exactly: every step's CoM surface passes through
            its apex point (:mod:`psp_opt.planning.surfaces`); one that cannot be met raises
            :class:`~psp_opt.errors.KeyframeError` naming the step and the limit. Default:
            :func:`heuristic_keyframes`, whose apex heights are targets of the
            terrain-following surfaces (the plan reports keyed and achieved apexes).
        hints: explicit foothold hints, one per step (default:
            :func:`footholds_from_terrain`); only their coordinate along the heading, and
            their block, count (:mod:`psp_opt.planning.keyframes`).
        speed_mps: average apex speed of the heuristic keyframes (m/s).
        robot: robot description.
        options: planner options.
        stop_at_end: heuristic keyframes stop on the last step.
        backward: walk backward (negative apex velocities, facing along the path); with the
            default hints the footholds retrace the path from step ``n_steps - 1`` to 0.
        first_stance: stance foot of step 0, a :class:`~psp_opt.model.contact.Stance` or
            ``"right"`` / ``"left"``.

    Raises:
        InvalidParameterError: bad arguments.
        InfeasiblePlanError: a constraint cannot be met (names it and the step);
            :class:`~psp_opt.errors.KeyframeError` for explicit keyframes.
        TerrainError: a foothold is on no block.
    """
    first_stance = parse_stance(first_stance, "first_stance")
    hints = _walk_hints(terrain, n_steps, keyframes, hints, backward, first_stance)
    heuristic = keyframes is None
    if heuristic:
        keyframes = heuristic_keyframes(terrain, hints, speed_mps, robot, stop_at_end, backward)
    if len(keyframes) != len(hints):
        raise InvalidParameterError(
            f"{len(keyframes)} keyframes for {len(hints)} footholds: give one keyframe per step"
        )
    _check_keyframe_sequence(keyframes)
    if heuristic:
        return _plan_with_apex_repair(terrain, hints, keyframes, robot, options, first_stance)
    return _plan_keyed(terrain, hints, keyframes, robot, options, first_stance)


def _plan_keyed(terrain, hints, keyframes, robot, options, first_stance) -> Plan:
    """The plan of explicit keyframes: the first of the designs through their apex points
    (:func:`keyed_step_designs`, best first) whose plan passes the checks. Explicit
    keyframes are never changed: none passing raises the first design's error, naming the
    keyframe and the limit."""
    first: InfeasiblePlanError | None = None
    try:
        for designs in keyed_step_designs(terrain, hints, keyframes, robot, options, first_stance):
            try:
                return assemble_plan(terrain, designs, robot, options, first_stance, keyed=True)
            except InfeasiblePlanError as exc:
                first = first or exc
    except InfeasiblePlanError as exc:
        first = first or exc
    raise _keyframe_error(first) from first


def _walk_hints(
    terrain: Terrain,
    n_steps: int | None,
    keyframes: list[Keyframe] | None,
    hints: list[FootholdHint] | None,
    backward: bool,
    first_stance: Stance,
) -> list[FootholdHint]:
    """The checked arguments' foothold hints of :func:`plan_walk`, ``n_steps`` of them."""
    if n_steps is not None and (
        isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1
    ):
        raise InvalidParameterError(f"n_steps must be a positive integer, got {n_steps!r}")
    if hints is None:
        count = (
            n_steps if n_steps is not None else (len(keyframes) if keyframes is not None else None)
        )
        if count is None:
            raise InvalidParameterError("give n_steps, keyframes or hints")
        # backward walking retraces the path from its far end, still facing along it
        sequence = list(range(count - 1, -1, -1)) if backward else None
        hints = footholds_from_terrain(terrain, count, sequence)
    if n_steps is not None and len(hints) < n_steps:
        raise InvalidParameterError(f"{n_steps} steps asked but only {len(hints)} foothold hints")
    if n_steps is not None:
        hints = hints[:n_steps]
    return hints


def _plan_with_apex_repair(
    terrain: Terrain,
    hints: list[FootholdHint],
    keyframes: list[Keyframe],
    robot: RobotDescription,
    options: PlannerOptions,
    first_stance: Stance,
) -> Plan:
    """Plan heuristic keyframes; a leg too long at a step (after a big step down) is repaired
    by a lower apex there (:data:`HEURISTIC_APEX_STEP_M`, at most
    :data:`HEURISTIC_APEX_RETRIES` times), with a warning in the plan."""
    lowered: list[str] = []
    for attempt in range(HEURISTIC_APEX_RETRIES + 1):
        try:
            designs = design_heuristic_steps(
                terrain, hints, keyframes, robot, options, first_stance
            )
            plan = assemble_plan(terrain, designs, robot, options, first_stance)
            break
        except InfeasiblePlanError as exc:
            if exc.constraint != "leg_length" or exc.step is None:
                raise
            if attempt == HEURISTIC_APEX_RETRIES:
                raise
            kf = keyframes[exc.step]
            h = kf.apex_height_m - HEURISTIC_APEX_STEP_M
            if h <= robot.leg_length_min_m:
                raise
            keyframes = list(keyframes)
            keyframes[exc.step] = replace(kf, apex_height_m=h)
            lowered.append(
                f"step {exc.step}: heuristic apex height lowered to {h:.2f} m to keep the "
                f"leg within {robot.leg_length_max_m} m"
            )
    if lowered:
        plan = replace(plan, warnings=plan.warnings + tuple(lowered))
    return plan


def _keyframe_error(exc: InfeasiblePlanError) -> InfeasiblePlanError:
    """An explicit keyframe's plan broke a limit: say so, naming the step and the limit."""
    if isinstance(exc, KeyframeError) or exc.step is None:
        return exc
    detail = str(exc).split(": ", 1)[-1]
    return KeyframeError(
        f"keyframe {exc.step} cannot be met: {detail}",
        step=exc.step,
        limit=_LIMIT_OF.get(exc.constraint, exc.constraint),
        constraint=exc.constraint,
    )


_LIMIT_OF = {
    "leg_length": "leg_length_min_m..leg_length_max_m",
    "friction_cone": "friction_coefficient",
    "flywheel_torque": "flywheel_torque_max_nm",
    "step_length_max": "step_length_max_m",
    "min_swing_time": "min_swing_time_s",
    "foothold_on_block": "foot_margin_m",
}
"""The robot limit (or planner option) behind each constraint a check reports."""


HEURISTIC_APEX_RETRIES = 4
"""How often :func:`plan_walk` may lower a heuristic keyframe's apex height after a leg-length
violation, by :data:`HEURISTIC_APEX_STEP_M` each time (m)."""
HEURISTIC_APEX_STEP_M = 0.05


@dataclass(frozen=True)
class StepSpec:
    """A fully designed step, as an optimiser produces it.

    Attributes:
        foot_W: (3,) foothold (m); must lie on ``block_index``'s top face.
        block_index: terrain block under the foot.
        surface: the step's CoM surface (must pass above the foot).
        keyframe: the step's keyframe (apex velocity / turnaround; heading). Its apex height
            is ignored: the surface fixes it.
    """

    foot_W: np.ndarray
    block_index: int
    surface: CoMSurface
    keyframe: Keyframe


def plan_from_steps(
    terrain: Terrain,
    specs: list[StepSpec],
    *,
    robot: RobotDescription = DEFAULT_ROBOT,
    options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    first_stance: Stance | str = Stance.RIGHT,
    height_tolerance_m: float = 1e-6,
    start_com_W: np.ndarray | None = None,
    lateral_rule: bool = True,
) -> Plan:
    """Build the :class:`Plan` of fully designed steps (footholds, surfaces, keyframes).

    Step 0 starts at its apex (CoM above the foot sagittally, its lateral position given by
    the surface passing over ``foot + lateral offset``: the CoM starts at the lateral offset
    that the first step width implies, as in :func:`plan_walk`). Every transition is found
    in closed form on the designed orbits; the CoM must be on both surfaces there (within
    ``height_tolerance_m``), else :class:`InfeasiblePlanError` (``com_height_continuity``).
    ``start_com_W`` (3,), if given, fixes the initial CoM's horizontal position instead.

    With ``lateral_rule`` (default) the lateral coordinate of every foot after the first is
    re-placed by the lateral rule at the actual transition state (the given one is only a
    starting guess): the lateral pendulum is unstable, so feet fixed open loop amplify any
    rounding of the design by ``e^{w T}`` per step. ``lateral_rule=False`` takes the feet
    as given.
    """
    first_stance = parse_stance(first_stance, "first_stance")
    if not specs:
        raise InvalidParameterError("give at least one step")
    _check_keyframe_sequence([sp.keyframe for sp in specs])
    g = robot.gravity_mps2
    designs = [_first_spec_design(specs, options, first_stance, start_com_W, g)]
    for k in range(1, len(specs)):
        stance = first_stance.at_step(k)
        prev, design = _next_spec_design(
            terrain, designs[-1], specs[k], k, stance, robot, options, lateral_rule
        )
        _check_spec_transition(terrain, specs[k], design, k, height_tolerance_m)
        designs[-1] = prev
        designs.append(design)
    return assemble_plan(terrain, designs, robot, options, first_stance)


def _first_spec_design(
    specs: list[StepSpec],
    options: PlannerOptions,
    first_stance: Stance,
    start_com_W: np.ndarray | None,
    g: float,
) -> StepDesign:
    """Step 0 of :func:`plan_from_steps`, starting at its apex with the lateral offset of the
    first step width (or at ``start_com_W`` (3,), m)."""
    sp0 = specs[0]
    kf0 = sp0.keyframe
    e0, n0 = heading_frame(kf0.heading_rad)
    w0 = sp0.surface.omega(sp0.foot_W, g)
    if len(specs) > 1:
        L0 = float(np.linalg.norm(specs[1].foot_W[:2] - sp0.foot_W[:2]))
        tau = math.asinh(0.5 * L0 * w0 / abs(kf0.apex_velocity_mps)) / w0
        d0 = 0.5 * options.step_width_m / math.cosh(w0 * tau)
    else:
        d0 = 0.5 * options.step_width_m
    side = 1.0 if first_stance == Stance.RIGHT else -1.0
    xy = sp0.foot_W[:2] + side * d0 * n0
    if start_com_W is not None:
        xy = np.asarray(start_com_W, dtype=float)[:2]
    p0 = np.array([xy[0], xy[1], float(sp0.surface.height(xy[0], xy[1]))])
    v0 = np.array([kf0.apex_velocity_mps * e0[0], kf0.apex_velocity_mps * e0[1], 0.0])
    v0[2] = sp0.surface.a * v0[0] + sp0.surface.b * v0[1]
    hint0 = FootholdHint(float(xy[0]), float(xy[1]), kf0.heading_rad, sp0.block_index)
    arc = SingleSupportArc(0.0, p0, v0, np.asarray(sp0.foot_W, float), sp0.surface, w0)
    return StepDesign(hint0, kf0, arc.foot_W, sp0.surface, w0, arc, ())


def _next_spec_design(
    terrain: Terrain,
    prev: StepDesign,
    sp: StepSpec,
    k: int,
    stance: str,
    robot: RobotDescription,
    options: PlannerOptions,
    lateral_rule: bool,
) -> tuple[StepDesign, StepDesign]:
    """``(prev with its switch time, step k)``: the transition from ``prev`` onto the given
    step ``sp``, whose lateral foot the lateral rule re-places (``lateral_rule``) until it
    moves less than 1e-13 m."""
    kf = sp.keyframe
    foot = np.asarray(sp.foot_W, float).copy()
    block = terrain.blocks[sp.block_index]
    e, _ = heading_frame(kf.heading_rad)
    binding: tuple[str, ...] = ()
    for _it in range(options.max_iterations if lateral_rule else 1):
        w = sp.surface.omega(foot, robot.gravity_mps2)
        nxt = NextOrbit(kf.heading_rad, float(e @ foot[:2]), w, kf.orbital_energy(w))
        t_star = find_transition(prev.arc, nxt, prev.keyframe.heading_rad, step=k)
        P, V, _ = prev.arc.state_at(t_star)
        if not lateral_rule:
            break
        xy, binding = place_lateral(
            prev.foot_W, foot[:2], kf.heading_rad, P, V, w, nxt.energy, stance, robot
        )
        z = block.height_at(xy[0], xy[1])
        moved = float(np.max(np.abs(np.array([xy[0], xy[1], z]) - foot)))
        foot = np.array([xy[0], xy[1], z])
        if moved < 1e-13:
            break
    v_new = V.copy()
    v_new[2] = sp.surface.a * V[0] + sp.surface.b * V[1]
    hint = FootholdHint(float(foot[0]), float(foot[1]), kf.heading_rad, sp.block_index)
    arc = SingleSupportArc(prev.arc.t0_s + t_star, P.copy(), v_new, foot, sp.surface, w)
    design = StepDesign(hint, kf, foot, sp.surface, w, arc, binding)
    return replace(prev, switch_local_s=t_star), design


def _check_spec_transition(
    terrain: Terrain, sp: StepSpec, design: StepDesign, k: int, height_tolerance_m: float
) -> None:
    """Step k's foot is on its block's top face, and its transition CoM on its surface
    (within ``height_tolerance_m``, m)."""
    foot, block = design.foot_W, terrain.blocks[sp.block_index]
    if not block.contains(foot[0], foot[1]) or abs(block.height_at(*foot[:2]) - foot[2]) > 1e-6:
        raise InfeasiblePlanError(
            f"foothold {foot.tolist()} is not on the top face of block {sp.block_index}",
            constraint="foothold_on_block",
            step=k,
        )
    P = design.arc.p0_W
    dz = float(sp.surface.height(P[0], P[1]) - P[2])
    if abs(dz) > height_tolerance_m:
        raise InfeasiblePlanError(
            f"the CoM surfaces of steps {k - 1} and {k} are {dz:.4g} m apart at the transition",
            constraint="com_height_continuity",
            step=k,
        )


def plan_to_specs(plan: Plan) -> list[StepSpec]:
    """The :class:`StepSpec` list of ``plan`` (with ``start_com_W=plan.samples.com_W[0]``,
    :func:`plan_from_steps` reproduces it)."""
    out = []
    for st in plan.steps:
        turn = None
        if st.turnaround:
            turn = math.sqrt(max(-st.orbital_energy, 0.0)) / st.omega
        kf = Keyframe(st.apex_velocity_mps, st.apex_height_m, st.heading_rad, turn)
        out.append(StepSpec(st.foot_W.copy(), st.block_index, st.surface, kf))
    return out


def _check_keyframe_sequence(kfs: list[Keyframe]) -> None:
    if kfs[0].turnaround_offset_m is not None or kfs[0].apex_velocity_mps == 0.0:
        raise InvalidParameterError(
            "keyframe 0 must have a non-zero apex velocity (the plan starts at its apex)"
        )
    for k, kf in enumerate(kfs[:-1]):
        if kf.is_stop:
            raise InvalidParameterError(f"keyframe {k} stops (apex velocity 0) but is not the last")
