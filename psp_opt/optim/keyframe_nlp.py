"""Keyframe and CoM-surface optimisation with CasADi + IPOPT (issue 4).

The heuristics of :func:`~psp_opt.planning.planner.plan_walk` (apex velocities scaled by
height changes, nominal apex heights, surfaces aimed at the next apex targets, footholds at
the block centres) are replaced by one small nonlinear programme over all steps. Its
solution becomes a list of :class:`~psp_opt.planning.planner.StepSpec` and goes through
:func:`~psp_opt.planning.planner.plan_from_steps`, so the result is the same
:class:`~psp_opt.plan.Plan` as the planner's, checked by the same code.

Model (exact, closed form; each step in its own heading frame ``e_k``, ``n_k``)
----------------------------------------------------------------------------------
The PIPM's horizontal dynamics ``p'' = w^2 (p - f)`` are isotropic, so in step ``k``'s
frame the sagittal and lateral offsets from the foot both follow ``x'' = w^2 x``. With the
lateral rule of the planner (the lateral velocity vanishes at the sagittal apex) a regular
step (apex velocity ``v > 0``) is, with ``tau`` the time from its apex::

    s(tau) = (v / w) sinh(w tau),        l(tau) = D cosh(w tau)

(``D``: lateral CoM offset from the foot at apex). Written with the sagittal offset ``s`` as
the independent variable (``q = w s / v``, ``c = sqrt(1 + q^2)``)::

    P = F + s e + D c n,     V = v c e + D w q n,     tau(s) = asinh(q) / w

A stopping last step (apex velocity 0, the lateral capture rule) moves on
``(s, l) = (S, L) e^{-w t}`` from its transition offsets ``(S, L)``.

Decision variables per step ``k``: apex velocity ``v_k``, apex height ``h_k`` (so
``w_k = sqrt(g/h_k)``), the CoM surface's slope along the heading ``slope_k`` (no lateral
slope, like the planner; its offset follows from the foot and ``h_k``), the foothold's
sagittal and lateral shift from the path point ``(u_k, lat_k)``, the lateral apex offset
``D_k``, and per transition ``k -> k+1`` its sagittal position in both frames
(``s+_k`` after apex ``k``, ``s-_k`` before apex ``k+1``). The initial CoM is over foot 0
sagittally and on the path centre line laterally.

Constraints (names as reported by :class:`~psp_opt.errors.InfeasiblePlanError`):

* ``orbit_intersection``: at each transition both orbits give the same CoM position and
  velocity (4 equations; with the energies keyed by the apex velocities this is the
  phase-space intersection of the planner, including the lateral rule and heading changes);
* ``com_height_continuity``: both CoM surfaces have the same height there;
* ``foothold_on_block``: the foot lies inside its block's top face by ``foot_margin_m``
  (4 linear edge constraints), and within ``foothold_shift_max_m`` of its path point;
* ``leg_length``: the dual-support phase is approximated by the transition and the states
  ``dual_support_half_s`` before it on the current arc and after it on the next one; both
  legs must be inside the leg range (with ``leg_margin_m``) at these three points; over a
  single-support arc the shortest leg is ``h / sqrt(1 + slope^2)`` (ignoring the lateral
  offset), bounded below;
* ``friction_cone``: the pendulum force (along the leg) at both ends of each
  single-support arc lies in the block's cone of ``mu (1 - friction_margin)``;
* ``vertical_velocity_jump``: the CoM's vertical velocity changes by
  ``(slope_{k+1} - slope_k) s'`` at a transition; the dual-support quintic makes that change
  within ``2 half`` s, so it is bounded (too large a jump drives the quintic towards free
  fall, unloading the feet and tilting their forces out of the cones);
* ``step_length_max``, ``step_width``: horizontal foot distances (the width across the new
  heading, as the planner measures it, so that its clamp never acts);
* ``min_swing_time``: ``tau(s+_k) - tau(s-_{k-1}) - 2 half - stretch_k`` (closed-form,
  smooth ``asinh``) at least ``min_swing_time_s`` plus a margin; ``stretch_k`` is the
  dual-support retiming the planner applies, taken from the warm start;
* ``swing_clearance``: the swing foot of step ``k`` (from foot ``k-1`` to ``k+1``) must clear
  the highest top-face point it passes over (block ``k`` and the edges it shares with blocks
  ``k-1`` and ``k+1``, and both footholds) by ``clearance_m``. Expressed on the CoM: at apex
  ``k``, a swing leg retracted to ``leg_length_min_m`` hanging below the CoM clears that
  height, ``z_f,k + h_k - l_min - clearance >= z_edge``. (Conservative: the real swing leg
  is inclined and reaches the edges away from the apex.)

Objective (each term normalised to O(1) per step): mean apex speed at ``speed_mps`` and
each apex speed near it; smooth apex velocities and heights (squared differences); CoM
surfaces that follow the terrain (Remark 1: apex heights near the nominal one and slopes
near the terrain's central-difference slope at each foothold); footholds near the path
points; and, with ``robustness_weight``, a smooth surrogate of the margin to the viability
limit (:mod:`psp_opt.control.viability`) with room for re-placement
(:mod:`psp_opt.optim.keyframe.robustness`): for a push at mid-stance of each step
``1 <= k <= N-2`` and each direction (forward, backward, inward, outward), the push that
moving foot ``k+1`` absorbs, ``dv = w (rho e^{-w tau} + r (1 - e^{-w tau}))`` with ``rho`` the
room the foot has to move that way (to its block's edges, to the step-length and step-width
limits), ``tau`` the time from the push to the switch onto it (the swing foot's earliest
landing after its minimum swing time, so swing-time slack counts) and ``r`` the flywheel's
pivot shift. The smallest over all rows (epigraph variable) and the mean of the soft minima
per step and direction are rewarded, over ``PUSH_SCALE_MPS``. It replaces the Theorem's
flywheel-only bundle radius, which rewards only the DP's share of a recovery (0-0.06 m/s of
pushes) while re-placement does most of the work. The Theorem's ``sigma_0^max`` per
transition is still reported::

    sigma_0^max_k = eps + 2 v_k^2 s+_k tau_max / (m g)

The NLP is built once per (number of steps, robot, options) and cached; terrain, path,
stance sides, speed goal, robustness weight and tightening margins are parameters. Every
solve is warm-started from the heuristic plan (:func:`plan_walk`). After the solve the
CoM-surface offsets are re-derived by the planner's exact closed forms (a fixed point that
moves them by about the solver tolerance), then :func:`plan_from_steps` builds and checks
the plan. If that check fails on a constraint the NLP approximates (dual-support legs,
swing time with the actual retiming), the margins at the failing step are tightened and
the NLP is re-solved (at most ``max_tightenings`` times).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from psp_opt.errors import InfeasiblePlanError, InvalidParameterError, SolverError
from psp_opt.model.contact import Stance, parse_stance
from psp_opt.optim.keyframe.closed_forms import (
    apex_orbit_state,
    orbit_time,
    recoverability_sigma,
    recoverable_push,
)
from psp_opt.optim.keyframe.options import (
    DEFAULT_NLP_OPTIONS,
    DEFAULT_PLANNER_OPTIONS,
    DEFAULT_ROBUSTNESS_WEIGHT,
    FOOT_SCALE_M,
    H_SCALE_M,
    SLOPE_SCALE,
    V_SCALE_MPS,
    ConstraintViolation,
    KeyframeDesign,
    KeyframeNlpOptions,
    KeyframeSolution,
    ProblemData,
)
from psp_opt.optim.keyframe.problem import KeyframeNlp
from psp_opt.optim.keyframe.variables import clearance_height, inward_edges
from psp_opt.optim.keyframe.warm_start import (
    analytic_warm_start,
    design_from_plan,
    make_exact,
    plan_stretches,
    specs_from_design,
)
from psp_opt.plan import Plan
from psp_opt.planning.keyframes import FootholdHint, footholds_from_terrain
from psp_opt.planning.planner import PlannerOptions, StepSpec, plan_from_steps, plan_walk
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain

__all__ = [
    "DEFAULT_NLP_OPTIONS",
    "DEFAULT_PLANNER_OPTIONS",
    "DEFAULT_ROBUSTNESS_WEIGHT",
    "FOOT_SCALE_M",
    "H_SCALE_M",
    "NLP_CACHE_SIZE",
    "SLOPE_SCALE",
    "V_SCALE_MPS",
    "ConstraintViolation",
    "KeyframeDesign",
    "KeyframeNlp",
    "KeyframeNlpOptions",
    "KeyframeSolution",
    "OptimizationResult",
    "ProblemData",
    "analytic_warm_start",
    "apex_orbit_state",
    "clearance_height",
    "design_from_plan",
    "get_nlp",
    "inward_edges",
    "make_exact",
    "optimize_plan",
    "optimize_plan_details",
    "orbit_time",
    "plan_stretches",
    "recoverability_sigma",
    "recoverable_push",
    "specs_from_design",
    "swing_clearance_margins",
]

NLP_CACHE_SIZE = 8
"""Most :class:`KeyframeNlp` instances :func:`get_nlp` keeps (least recently used go first)."""

_NLP_CACHE: OrderedDict[tuple, KeyframeNlp] = OrderedDict()


def get_nlp(
    n_steps: int,
    robot: RobotDescription = DEFAULT_ROBOT,
    planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
) -> KeyframeNlp:
    """The cached :class:`KeyframeNlp` of this size, robot and options (built on first use).

    The cache holds the :data:`NLP_CACHE_SIZE` most recently used problems.
    """
    key = (n_steps, robot, planner_options, options)
    nlp = _NLP_CACHE.get(key)
    if nlp is None:
        nlp = KeyframeNlp(n_steps, robot, planner_options, options)
        _NLP_CACHE[key] = nlp
        while len(_NLP_CACHE) > NLP_CACHE_SIZE:
            _NLP_CACHE.popitem(last=False)
    else:
        _NLP_CACHE.move_to_end(key)
    return nlp


@dataclass(frozen=True)
class OptimizationResult:
    """An optimised plan with what the optimiser did.

    Attributes:
        plan: the plan (``plan.extra["optimizer"]`` holds the summary).
        specs: the steps given to :func:`plan_from_steps`.
        solution: the last NLP solve.
        warm_start: the warm-start design, and ``warm_start_objective`` its objective.
        heuristic_plan: the heuristic plan used as warm start (``None`` if it failed).
        tightenings: how many re-solves with tightened margins were needed.
    """

    plan: Plan
    specs: list[StepSpec]
    solution: KeyframeSolution
    warm_start: KeyframeDesign
    warm_start_objective: float
    heuristic_plan: Plan | None
    tightenings: int


def _raise_infeasible(sol: KeyframeSolution) -> None:
    v = sol.violations
    names = []
    for c in v:
        if c.name not in names:
            names.append(c.name)
    detail = "; ".join(f"{c.name} at step {c.step} by {c.amount:.3g}" for c in v[:6])
    more = f" (+{len(v) - 6} more)" if len(v) > 6 else ""
    raise InfeasiblePlanError(
        f"the keyframe NLP found no feasible point (IPOPT: {sol.status}); violated at the "
        f"returned point: {detail}{more}",
        constraint=",".join(names) if names else "nlp_not_converged",
        step=v[0].step if v else None,
    )


def _foothold_hints(terrain: Terrain, n_steps: int | None, hints) -> list[FootholdHint]:
    if hints is None:
        if n_steps is None:
            raise InvalidParameterError("give n_steps or hints")
        return list(footholds_from_terrain(terrain, n_steps))
    return list(hints[:n_steps] if n_steps is not None else hints)


def _heuristic_plan(terrain, hints, speed_mps, robot, options, first_stance, stop_at_end):
    """The planner's plan on the same hints (unchecked), or None if it fails."""
    try:
        return plan_walk(
            terrain,
            len(hints),
            hints=list(hints),
            speed_mps=speed_mps,
            robot=robot,
            options=replace(options, check=False),
            first_stance=first_stance,
            stop_at_end=stop_at_end,
        )
    except InfeasiblePlanError:
        return None


class _Tightening:
    """The per-transition margins tightened after a failed plan check."""

    def __init__(self, data: ProblemData, n_steps: int) -> None:
        self.n_steps = n_steps
        self.leg_extra = np.zeros(n_steps - 1)
        self.mu_scale = np.ones(n_steps - 1)
        self.jump_max = data.params["jump_max"].copy()
        self.stretch = data.params["stretch"].copy()

    def tighten(self, exc: InfeasiblePlanError, data: ProblemData) -> ProblemData:
        """Tighten around the failing step; re-raise ``exc`` if its constraint has no margin."""
        N = self.n_steps
        k = exc.step if exc.step is not None else 0
        if exc.constraint in ("leg_length", "friction_cone", "flywheel_torque"):
            for j in (k - 1, k):
                if 0 <= j < N - 1:
                    self.leg_extra[j] += 0.02
                    self.mu_scale[j] *= 0.85
                    self.jump_max[j] *= 0.6
        elif exc.constraint in ("min_swing_time", "phase_timing"):
            for j in (k - 1, k):
                if 0 <= j < N:
                    self.stretch[j] += 0.02
        else:
            raise exc
        params = dict(data.params)
        params.update(
            leg_extra=self.leg_extra.copy(),
            mu_scale=self.mu_scale.copy(),
            stretch=self.stretch.copy(),
            jump_max=self.jump_max.copy(),
        )
        return replace(data, params=params)


def _plan_of_design(terrain, hints, design, *, robot, options, first_stance):
    """``(specs, plan)`` of a design, through the planner's exact closed forms and checks."""
    specs, com0 = specs_from_design(terrain, hints, design, robot)
    specs = make_exact(specs, com0, robot, first_stance)
    plan = plan_from_steps(
        terrain,
        specs,
        robot=robot,
        options=options,
        first_stance=first_stance,
        start_com_W=com0,
    )
    return specs, plan


def _starting_point(nlp, terrain, hints, speed_mps, robustness_weight, first_stance):
    """``(heuristic plan or None, problem data, warm-start design)`` of the first solve.

    The planner's plan on the same hints warm-starts the NLP and gives the dual-support
    stretches; without it the analytic warm start is used.
    """
    nlp_options = nlp.options
    heuristic = _heuristic_plan(
        terrain,
        hints,
        speed_mps,
        nlp.robot,
        nlp.planner_options,
        first_stance,
        nlp_options.stop_at_end,
    )
    data = nlp.problem_data(
        terrain,
        hints,
        speed_mps=speed_mps,
        robustness_weight=robustness_weight,
        first_stance=first_stance,
        stretch_s=plan_stretches(heuristic) if heuristic is not None else None,
    )
    if heuristic is not None:
        warm = design_from_plan(heuristic, hints, nlp_options.stop_at_end)
    else:
        warm = analytic_warm_start(nlp, data, speed_mps)
    return heuristic, data, warm


def optimize_plan_details(
    terrain: Terrain,
    n_steps: int | None = None,
    *,
    speed_mps: float = 0.6,
    robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
    robot: RobotDescription = DEFAULT_ROBOT,
    options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    nlp_options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    first_stance: Stance | str = Stance.RIGHT,
    hints: list[FootholdHint] | None = None,
    allow_fallback: bool = True,
) -> OptimizationResult:
    """Plan a forward walk over ``terrain`` with optimised keyframes, surfaces and feet.

    Args:
        terrain: the terrain; its path gives the foothold hints (one block per step).
        n_steps: number of steps (>= 2).
        speed_mps: mean apex speed goal (m/s).
        robustness_weight: weight of the recoverability term (0 switches it off).
        robot: robot description (limits).
        options: planner options (dual-support half duration, foot margin, sampling).
        nlp_options: weights, margins and solver settings.
        first_stance: stance foot of step 0, a :class:`~psp_opt.model.contact.Stance` or
            ``"right"`` / ``"left"`` (:class:`~psp_opt.errors.InvalidParameterError` for others).
        hints: explicit foothold hints (default: the terrain's path).
        allow_fallback: when IPOPT stops without success but its last point violates no
            constraint, use that point (the plan check still applies); False raises
            :class:`~psp_opt.errors.SolverError` naming IPOPT's status instead.

    Returns:
        The :class:`OptimizationResult`; its plan comes from :func:`plan_from_steps`, with
        ``plan.extra["optimizer"]`` = ``{"status", "solve_seconds", "iterations",
        "objective", ...}``.

    Raises:
        InfeasiblePlanError: the NLP has no feasible point (names the violated constraints
            and steps), or the plan check still fails after the tightenings.
        InvalidParameterError: bad arguments.
        SolverError: IPOPT did not succeed and ``allow_fallback`` is False.
    """
    first_stance = parse_stance(first_stance, "first_stance")
    hints = _foothold_hints(terrain, n_steps, hints)
    nlp = get_nlp(len(hints), robot, options, nlp_options)
    heuristic, data, warm = _starting_point(
        nlp, terrain, hints, speed_mps, robustness_weight, first_stance
    )
    warm_obj, _, _ = nlp.evaluate(warm, data)
    design_plan = partial(
        _plan_of_design, terrain, hints, robot=robot, options=options, first_stance=first_stance
    )
    sol, specs, plan, attempt, seconds, iters = _solve_until_the_plan_passes(
        nlp, data, warm, design_plan, nlp_options.max_tightenings, allow_fallback
    )
    summary = {
        "status": sol.status,
        "solve_seconds": seconds,
        "iterations": iters,
        "objective": sol.objective,
        "warm_start_objective": warm_obj,
        "warm_start": "plan_walk" if heuristic is not None else "analytic",
        "tightenings": attempt,
        "robustness_weight": float(robustness_weight),
        "speed_goal": float(speed_mps),
        "recoverability_sigma_max": sol.recoverability.tolist(),
        "n_variables": nlp.n_variables,
        "n_constraints": nlp.n_constraints,
        "build_seconds": nlp.build_seconds,
    }
    plan = replace(plan, extra={**plan.extra, "optimizer": summary})
    return OptimizationResult(plan, specs, sol, warm, warm_obj, heuristic, attempt)


def _solve_until_the_plan_passes(nlp, data, start, design_plan, max_tightenings, allow_fallback):
    """Solve, and re-solve with tightened margins while the plan check fails.

    Returns ``(solution, specs, plan, tightenings, solve_seconds, iterations)``, the totals
    over all solves. ``design_plan(design)`` gives ``(specs, plan)`` or raises the plan
    check's :class:`InfeasiblePlanError`.
    """
    tightening = _Tightening(data, nlp.n_steps)
    last_error: InfeasiblePlanError | None = None
    total_seconds, total_iters = 0.0, 0
    for attempt in range(int(max_tightenings) + 1):
        sol = nlp.solve(data, start)
        total_seconds += sol.solve_seconds
        total_iters += sol.iterations
        if not sol.success and sol.violations:
            _raise_infeasible(sol)
        if not sol.success and not allow_fallback:
            raise SolverError(
                f"IPOPT stopped with status {sol.status} after {sol.iterations} iterations "
                "(allow a fallback to its last point with --allow-fallback)",
                status=sol.status,
            )
        try:
            specs, plan = design_plan(sol.design)
        except InfeasiblePlanError as exc:
            last_error = exc
            data = tightening.tighten(exc, data)
            start = sol.design
            continue
        return sol, specs, plan, attempt, total_seconds, total_iters
    assert last_error is not None
    raise InfeasiblePlanError(
        f"the optimised design still fails the plan check after {max_tightenings} "
        f"tightenings: {last_error}",
        constraint=last_error.constraint,
        step=last_error.step,
    )


def optimize_plan(terrain: Terrain, n_steps: int | None = None, **kwargs) -> Plan:
    """The plan of :func:`optimize_plan_details` (same arguments, keyword-only after
    ``n_steps``): a forward walk over ``terrain`` with optimised keyframes, surfaces and
    feet, ``plan.extra["optimizer"]`` holding the optimiser's summary."""
    return optimize_plan_details(terrain, n_steps, **kwargs).plan


def swing_clearance_margins(plan: Plan, clearance_m: float = DEFAULT_NLP_OPTIONS.clearance_m):
    """The NLP's swing-clearance constraint evaluated on any plan, (N-2,) (m, >= 0 when met).

    For each step ``0 < k < N-1``: ``z_apex,k - l_min - clearance_m - max(edge height, foot
    heights k-1 and k+1)``, ``z_apex,k`` the CoM height at apex (surface over foot ``k``).
    """
    st = plan.steps
    hints = [
        FootholdHint(float(s.foot_W[0]), float(s.foot_W[1]), s.heading_rad, s.block_index)
        for s in st
    ]
    lmin = plan.robot.leg_length_min_m
    out = []
    for k in range(1, len(st) - 1):
        top = st[k].foot_W[2] + st[k].apex_height_m - lmin - clearance_m
        obstacle = max(
            clearance_height(plan.terrain, hints, k), st[k - 1].foot_W[2], st[k + 1].foot_W[2]
        )
        out.append(top - obstacle)
    return np.array(out)
