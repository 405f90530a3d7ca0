"""Largest recoverable mid-stance push, by bisection over the closed loop, vs capturability.

Two notions of "recovered" for a push of ``dv`` (m/s) at mid-stance of ``step``:

* **first stage only**: the closed loop without foot re-placement finishes the plan, the
  state never left R (no re-placement was asked for), the pushed step's sagittal sigma
  at its transition is inside B(eps) and the next foot did not move (the lateral rule
  stayed in its dead band there; later lateral-rule corrections are normal walking);
* **with re-placement**: the closed loop with both stages finishes the plan without an
  :class:`~psp_opt.errors.InfeasiblePlanError`.

In both, the realised flywheel moment (single and dual support) must stay within the
robot's limit.

Both are monotone enough in ``dv`` for a bisection on ``[0, dv_max]``.

Capturability comparison (Koolen et al. 2012, :func:`capturability_limits`), same limits:
sagittally the CoM speed over the foot after the push, ``v_apex + dv``, against ``v_N``
with ``l_max = step_length_max``; laterally the push ``dv`` itself (the planned lateral
speed at mid-stance is 0) against ``v_N`` with ``l_max = step_width_max``. Both use the
step's omega, its single-support duration as the step time, ``N = max_recovery_steps``
and the flywheel's capture radius ``r_max = tau_max / (m g)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from psp_opt.control.closed_loop import (
    DEFAULT_OPTIONS,
    ClosedLoopOptions,
    Disturbance,
    simulate_plan_closed_loop,
)
from psp_opt.control.replacement import capturability_limits
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.contact import Stance
from psp_opt.plan import Plan


def push_recovered(
    plan: Plan,
    dv: float,
    direction: str,
    step: int,
    *,
    replacement: bool,
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
) -> bool:
    """True if the closed loop recovers from the push (see the module docstring)."""
    opt = replace(options, replacement=replacement)
    try:
        r = simulate_plan_closed_loop(plan, [Disturbance(dv, direction, step=step)], opt)
    except InfeasiblePlanError:
        return False
    if r.max_flywheel_torque_nm > plan.robot.flywheel_torque_max_nm + 1e-9:
        return False  # e.g. a dual-support phase that needs more than the flywheel has
    if replacement:
        return True
    outside = any(e["kind"] == "outside_R" for e in r.events)
    moved = any(e["kind"] != "outside_R" and e["step"] == step + 1 for e in r.events)
    return bool(not outside and not moved and abs(r.sigma_at_transitions[step]) <= r.epsilon)


def largest_recoverable_push(
    plan: Plan,
    direction: str,
    step: int,
    *,
    replacement: bool,
    dv_max: float = 2.0,
    iterations: int = 10,
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
) -> float:
    """Bisection for the largest ``dv`` (m/s, >= 0) recovered; 0 if even tiny pushes fail."""

    def ok(dv: float) -> bool:
        return push_recovered(plan, dv, direction, step, replacement=replacement, options=options)

    return _bisect(ok, dv_max, iterations)


def _bisect(ok, dv_max: float, iterations: int) -> float:
    """Largest ``dv`` in [0, dv_max] with ``ok(dv)`` by bisection (``dv_max`` if it holds)."""
    lo, hi = 0.0, float(dv_max)
    if ok(hi):
        return hi
    for _ in range(int(iterations)):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def capturability_reference(
    plan: Plan, direction: str, step: int, n_steps: int = 3
) -> tuple[float, float]:
    """``(v_N, speed_offset)``: capturability limit (m/s) and the planned speed it is
    compared with on top of the push (``v_apex`` sagittally, 0 laterally)."""
    st = plan.steps[step]
    r = plan.robot
    nxt = plan.steps[step + 1]
    dt = float(nxt.transition_time_s - st.transition_time_s)
    if not math.isfinite(dt) or dt <= 0.0:
        dt = float(st.liftoff_time_s - st.touchdown_time_s)
    l_max = r.step_length_max_m if direction == "sagittal" else r.step_width_max_m
    r_max = r.flywheel_torque_max_nm / r.weight_n
    v = capturability_limits(st.omega, l_max, dt, n_steps, r_max)[-1]
    return v, (st.apex_velocity_mps if direction == "sagittal" else 0.0)


PUSH_DIRECTIONS = ("forward", "backward", "outward", "inward")
"""Push directions: along / against the heading; lateral towards the stance foot's side
(outward) or towards the swing foot's side (inward)."""


def signed_push(plan: Plan, step: int, direction: str) -> tuple[str, float]:
    """``(axis, sign)`` of a push ``direction`` at ``step`` (axis sagittal or lateral)."""
    if direction not in PUSH_DIRECTIONS:
        raise InvalidParameterError(
            f"direction must be one of {PUSH_DIRECTIONS}, got {direction!r}"
        )
    if direction in ("forward", "backward"):
        return "sagittal", 1.0 if direction == "forward" else -1.0
    stance_left = plan.steps[step].stance == Stance.LEFT
    towards_stance = 1.0 if stance_left else -1.0
    return "lateral", towards_stance if direction == "outward" else -towards_stance


def largest_push(
    plan: Plan,
    direction: str,
    step: int,
    phase: float = 0.5,
    *,
    dv_max: float = 2.0,
    iterations: int = 8,
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
) -> float:
    """Bisection for the largest impulse (m/s, >= 0) in ``direction`` at ``phase`` of
    ``step``'s single support that the closed loop (both stages) recovers."""

    def ok(dv: float) -> bool:
        return directed_push_recovered(plan, dv, direction, step, phase, options=options)

    return _bisect(ok, dv_max, iterations)


def directed_push_recovered(
    plan: Plan,
    dv: float,
    direction: str,
    step: int,
    phase: float = 0.5,
    *,
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
) -> bool:
    """True if the closed loop (both stages) recovers from an impulse of ``dv`` (m/s) in
    ``direction`` (:data:`PUSH_DIRECTIONS`) at ``phase`` of ``step``'s single support,
    within the flywheel's torque limit."""
    axis, sign = signed_push(plan, step, direction)
    d = Disturbance(sign * dv, axis, step=step, phase=phase)
    try:
        r = simulate_plan_closed_loop(plan, [d], options)
    except InfeasiblePlanError:
        return False
    return r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm + 1e-9


@dataclass(frozen=True)
class RobustnessRow:
    """One line of the robustness table (speeds in m/s)."""

    terrain: str
    direction: str
    dv_first_stage: float
    dv_replacement: float
    capturability: float
    speed_offset: float

    @property
    def ratio(self) -> float:
        """(planned speed + largest recovered push) / capturability limit."""
        return (self.speed_offset + self.dv_replacement) / self.capturability


def robustness_table(
    plans: dict[str, Plan],
    step: int = 2,
    *,
    iterations: int = 10,
    dv_max: float = 2.0,
    options: ClosedLoopOptions = DEFAULT_OPTIONS,
) -> list[RobustnessRow]:
    """Rows for every (terrain name, plan) and both directions."""
    rows = []
    for name, plan in plans.items():
        for direction in ("sagittal", "lateral"):
            kw = dict(dv_max=dv_max, iterations=iterations, options=options)
            d1 = largest_recoverable_push(plan, direction, step, replacement=False, **kw)
            d2 = largest_recoverable_push(plan, direction, step, replacement=True, **kw)
            v, off = capturability_reference(plan, direction, step, options.max_recovery_steps)
            rows.append(RobustnessRow(name, direction, d1, d2, v, off))
    return rows
