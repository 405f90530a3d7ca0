"""Closed-loop reduced-order run of the robust hybrid automaton along a :class:`Plan` (Sec. IV).

What is simulated
-----------------
The 3D prismatic pendulum with a flywheel, one stance foot at a time, joined by dual-support
phases around every switch, driven by the two-stage robust controller of the paper:

* **First stage (DP + boundary layer).** Every step except the final stop gets a sagittal
  DP policy in its heading frame (``q = e_k . p``, controls ``(omega, tau_y')``) and, for
  the half step after the lateral turnaround, a lateral one (``q = n_k . p``, control
  ``tau_x'``, omega fixed at the step's ``sqrt(g/h)``). The policies are built once for
  the plan (and rebuilt only for a step whose foot, slope or stage range the second
  stage changed) from :func:`~psp_opt.control.dp.table_one_parameters` moved to the step
  and passed through :func:`~psp_opt.control.dp.scaled_to_robot` with a robot whose
  flywheel limit is ``torque_share`` of the real one (the rest is left for the moment
  that omega modulation costs, see :mod:`.closed_loop_single_support`); the omega range
  is ``omega_ref +- omega_span``.
  The sagittal stages run from the end of the previous dual-support phase to the start of
  the next one (the position ``half`` seconds before the guard on the step's nominal
  orbit): from there the motion to the guard is the unforced pendulum, which conserves
  sigma. The policy (with Eq. 14 inside ``|sigma| <= epsilon``) is looked up every control
  period (default 2 ms) and held constant over it.
* **Second stage (foot re-placement).** At a control update with ``|sigma| > epsilon``
  the closed loop predicts, with the exact stage model of the DP, where the policy takes
  the state. If it does not end inside B(eps) (the state is outside the recoverability
  bundle R) the next foot is re-placed by Eq. (16) from the transition state (re-evaluated
  at the actual transition), kept within the step-length limit and on the top face of its
  block (clipped, the limit reported in ``binding``). If one step cannot absorb the push
  the following steps are re-placed in turn (N-step recovery, checked up front with
  :func:`~psp_opt.control.replacement.n_step_replacement`); when no recovery within the
  limits exists :class:`~psp_opt.errors.InfeasiblePlanError` names the limit.
* **Lateral placement (lateral apex targeting).** At every transition the next lateral
  foot ``u1`` is chosen, together with a provisional following one ``u2``, so that two
  steps later, at the sagittal apex of step k+2, the lateral CoM offset from its foot and
  the lateral velocity are those the same two-step pendulum model gives for the plan's
  own transition state and feet (its lateral quasi-limit cycle: the planned apex offset,
  zero lateral velocity). Only ``u1`` is used; the next transition solves again (receding
  horizon, two-step deadbeat on the lateral orbital energy *and* phase). The one-step rule
  of the planner (zero lateral velocity at the next apex) only preserves a perturbed
  cycle: after a lateral push it keeps its larger amplitude and offset. Feet are clamped
  to the step-width limits (reported); the final stop uses the lateral capture point.
  The dead band ``lateral_tolerance_m`` keeps a planned foot unless the rule moves it by
  more, the step is re-placed, or the previous foot was moved (a recovery in progress).

Where it lives
--------------
* :mod:`.closed_loop_types`: :class:`Disturbance`, :data:`ClosedLoopOptions`,
  :class:`PlanClosedLoopResult` (what goes in and comes out; the disturbances' model).
* :mod:`.closed_loop_run`: :class:`~.closed_loop_run.ClosedLoopRun`, the state the phases
  share (plan, world, controller, disturbances, logs).
* :mod:`.closed_loop_single_support`: a stance, integrated exactly per control period
  (closed-form pendulums about shifted pivots; height and omega).
* :mod:`.closed_loop_dual_support`: the switch at the virtual guard and the quintic dual
  support (ported from the planner; its timing and retiming).
* :mod:`.closed_loop_result`: the samples (contact forces, Newton-Euler flywheel moment),
  the limit checks and the result's plan and extra fields.

World errors
------------
``world=`` (:class:`~psp_opt.control.world.WorldErrors`): the integrator simulates the true
mass, ground friction and terrain, and tells the controller a noisy, delayed state; the
controller, its policies and the plan keep the plan's model.

Samples are taken at the midpoint of every control period (twice per period in dual
support) and on both sides of every event, so the trapezoid checks of
``tests/plan_checks.py`` see smooth motion. :func:`split_at_disturbances` cuts a document
at its impulses.
"""

from __future__ import annotations

import numpy as np

from psp_opt.control.closed_loop_dual_support import DS_STRETCH_CANDIDATES, dual_support_phase
from psp_opt.control.closed_loop_result import assemble_result
from psp_opt.control.closed_loop_run import ClosedLoopRun
from psp_opt.control.closed_loop_single_support import single_support_phase
from psp_opt.control.closed_loop_types import (
    DIRECTIONS,
    EVENT_GAP_S,
    ClosedLoopOptions,
    Disturbance,
    PlanClosedLoopResult,
)
from psp_opt.control.robust_controller import DEFAULT_OPTIONS
from psp_opt.control.world import WorldErrors
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.plan import Plan

__all__ = [
    "DEFAULT_OPTIONS",
    "DIRECTIONS",
    "DS_STRETCH_CANDIDATES",
    "ClosedLoopOptions",
    "Disturbance",
    "PlanClosedLoopResult",
    "simulate_plan_closed_loop",
    "split_at_disturbances",
]


def _walk(run: ClosedLoopRun) -> PlanClosedLoopResult:
    """Alternate the stances and the dual supports from the plan's initial CoM state until
    the final stop; returns the assembled result."""
    nom = run.nominal
    p = nom.samples.com_W[0].copy()
    v = nom.samples.com_velocity_W[0].copy()
    t = 0.0
    first = run.steps[0]
    first.start_s = float(first.e @ p[:2])
    first.lateral_offset = nom.steps[0].lateral_apex_offset_m
    first.t_start = 0.0
    k = 0
    while True:
        out = single_support_phase(run, k, t, p, v)
        if out is None:
            return assemble_result(run)
        t, p, v, a = out
        t, p, v = dual_support_phase(run, k, t, p, v, a)
        k += 1


def simulate_plan_closed_loop(
    plan: Plan,
    disturbances=(),
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
    *,
    world: WorldErrors | None = None,
) -> PlanClosedLoopResult:
    """Run the robust hybrid controller along ``plan`` with the given disturbances.

    Args:
        plan: a forward-walking plan (no turnarounds) of at least two steps.
        disturbances: :class:`Disturbance` items (velocity impulses, force pulses).
        options: :class:`ClosedLoopOptions`.
        world: the simulated world where it differs from the plan's model (true mass,
            ground friction, terrain, estimation noise and latency of the state the
            controller is told; :mod:`psp_opt.control.world`), or None. The result's plan
            then holds the world's footholds and terrain, and ``extra["world"]``.

    Raises:
        InvalidParameterError: bad arguments (push step out of range, NaN...).
        InfeasiblePlanError: no recovery within the robot's limits; ``constraint`` names
            the limit (``step_length_max``, ``foothold_on_block``, ``step_width_max``,
            ``leg_length``, ``friction_cone``, ``apex_velocity``, ``orbit``...).
    """
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise InvalidParameterError(f"disturbances must be Disturbance items, got {d!r}")
    if world is not None and not isinstance(world, WorldErrors):
        raise InvalidParameterError(f"world must be a WorldErrors, got {world!r}")
    run = ClosedLoopRun(plan, list(disturbances), options, world)
    try:
        return _walk(run)
    except InfeasiblePlanError as exc:
        failed = [e for e in run.events if e["kind"] == "no_recovery"]
        if not failed or failed[0]["constraint"] == exc.constraint:
            raise
        first = failed[0]
        raise InfeasiblePlanError(
            f"no recovery: at t = {first['t']:.3f} s no admissible footholds from step "
            f"{first['step']} on ({first['constraint']} is violated); the Eq. (16) fallback "
            f"then failed: {exc}",
            constraint=str(first["constraint"]),
            step=int(first["step"]),
        ) from exc


def split_at_disturbances(doc: dict) -> list[dict]:
    """Cut a closed-loop psp-plan/1 document at its velocity impulses.

    Each piece keeps every field but holds only the samples between two impulses (the
    left-limit sample ends a piece, the right-limit one starts the next), so each piece
    is a continuous run that ``tests/plan_checks.check_plan_document`` can check. Force
    pulses leave the motion continuous and do not cut it.
    """
    t = np.asarray(doc["samples"]["t"], dtype=float)
    cuts = sorted(float(d["t"]) for d in doc.get("disturbances", []) if "delta_velocity" in d)
    bounds = [0]
    for c in cuts:
        i = int(np.searchsorted(t, c + 0.5 * EVENT_GAP_S))
        bounds.append(i)
    bounds.append(t.size)
    out = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a < 2:
            continue
        piece = dict(doc)
        piece["samples"] = {k: v[a:b] for k, v in doc["samples"].items()}
        out.append(piece)
    return out
