"""One trial of a campaign: plan on the perceived terrain, push, simulate, measure.

Outcomes:

* ``walked``: the walk reached its final stop (and, reduced, the independent limit checks
  of :func:`psp_opt.planning.checks.check_plan_limits` hold for the world's run);
* ``fell``: the run failed. Reduced: the closed loop raised
  :class:`~psp_opt.errors.InfeasiblePlanError` (no recovery within the robot's limits,
  a leg or friction-cone violation in the world, e.g. a slip on a floor with less friction
  than planned) or the world's run breaks a limit (``flywheel_torque``); ``constraint``
  and ``failed_step`` name it. Drake: the fall detector fired (:func:`drake_fall`:
  ``constraint`` is the criterion, ``torso_tilt`` or ``com_height``; ``failed_step`` the
  last plan step whose foot had landed; ``fall_stage`` and ``fall_time_s`` when).
* ``infeasible``: the planner found no plan on the perceived terrain (nothing was run);
  ``constraint`` and ``failed_step`` are the planner's.
* ``error``: anything else raised; ``message`` holds the exception. It never stops the
  campaign.

Reduced-order trials run :func:`~psp_opt.control.closed_loop.simulate_plan_closed_loop`
with a :class:`~psp_opt.control.world.WorldErrors` (true mass, friction, terrain, noisy
and delayed state). The push is a velocity impulse of ``push_delta_v_mps`` in the
direction's axis and sign (:func:`~psp_opt.control.robustness.signed_push`) at
``push_phase`` of the push step's single support.

Drake trials run :func:`psp_opt.sim.plan_adapter.simulate_plan` with the plan (made on the
perceived terrain) and the same :class:`~psp_opt.control.world.WorldErrors`, plus the CoM
offset: the world's MultibodyPlant carries the payload and the CoM offset and has the true
friction and terrain, the controller keeps a plant of the nominal robot and the perceived
terrain, and is told the world's state delayed and noisy (:mod:`psp_opt.sim.world_model`).
The push is a force pulse of ``m dv / duration_s`` N (the planned mass) lasting
``push_duration_s``. ``max_stance_slip_m`` is the largest slide of a stance foot (Drake).
Both simulators apply every model error they accept, so ``model_errors_not_applied`` is
empty (the column stays for the files of earlier campaigns).
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, replace

import numpy as np

from psp_opt.campaign.trials import TrialSpec
from psp_opt.errors import InfeasiblePlanError, PspError
from psp_opt.terrain.blocks import Block, Terrain

OUTCOMES = ("walked", "fell", "infeasible", "error")
FALL_STAGES = ("walking", "last_step", "standing")
"""Where a Drake fall came: before the plan's last step landed; after it landed (its
stance, up to the closing touchdown beside it); after the closing touchdown (the final
double support, standing)."""
LOADED_CONTACT_FRACTION = 0.05
"""Contacts with a normal force below this fraction of the weight are left out of the
friction ratio (as in the Drake log)."""


@dataclass(frozen=True)
class TrialResult:
    """What one trial measured (units in the names; NaN where not measured).

    Attributes:
        spec: the trial.
        outcome: one of :data:`OUTCOMES`.
        steps_completed: steps whose stance was reached before the end or the failure.
        constraint: the violated limit (``fell`` / ``infeasible``), or None.
        failed_step: the step the failure names, or -1.
        max_touchdown_error_m: largest distance between a landed foot and its target.
        min_leg_margin_m: smallest distance of a stance leg's length from its limits.
        max_friction_ratio: largest |f_t| / f_n over loaded contacts.
        max_flywheel_torque_nm: largest flywheel moment component (reduced; NaN Drake).
        wheel_saturated: a flywheel limit was reached.
        replaced_steps: number of footholds the controller re-placed.
        model_errors_not_applied: comma-separated model errors the simulator did not apply.
        wall_s: wall time of the trial (s).
        message: the failure's or error's message, or None.
        max_stance_slip_m: largest horizontal slide of a stance foot (Drake; NaN reduced).
        fall_time_s: simulated time at which the fall detector fired (s; Drake falls only).
        fall_stage: where a Drake fall came (:data:`FALL_STAGES`), or None.
    """

    spec: TrialSpec
    outcome: str
    steps_completed: int = 0
    constraint: str | None = None
    failed_step: int = -1
    max_touchdown_error_m: float = math.nan
    min_leg_margin_m: float = math.nan
    max_friction_ratio: float = math.nan
    max_flywheel_torque_nm: float = math.nan
    wheel_saturated: bool = False
    replaced_steps: int = 0
    model_errors_not_applied: str = ""
    wall_s: float = 0.0
    message: str | None = None
    max_stance_slip_m: float = math.nan
    fall_time_s: float = math.nan
    fall_stage: str | None = None

    def row(self) -> dict:
        """The flat Parquet row (spec columns first)."""
        out = self.spec.columns()
        for name in self.__dataclass_fields__:
            if name != "spec":
                out[name] = getattr(self, name)
        return out


def perceived_terrain(terrain: Terrain, offsets_m) -> Terrain:
    """``terrain`` with block ``i`` moved up by ``offsets_m[i]`` (m)."""
    if len(offsets_m) == 0:
        return terrain
    blocks = tuple(
        Block(np.asarray(b.corners_W) + np.array([0.0, 0.0, dz]), b.bottom_z_m + dz)
        for b, dz in zip(terrain.blocks, offsets_m, strict=True)
    )
    return Terrain(blocks, terrain.kind, terrain.seed, terrain.path_W)


def make_plan(spec: TrialSpec, terrain: Terrain):
    """The trial's plan over ``terrain`` (heuristic keyframes or the CasADi optimiser), for
    the campaign's robot (``spec.robot``)."""
    from psp_opt.campaign.config import robot_with

    robot = robot_with(spec.robot)
    if spec.planner == "optimized":
        from psp_opt.optim.keyframe_nlp import optimize_plan

        return optimize_plan(terrain, spec.steps, speed_mps=spec.speed_mps, robot=robot)
    from psp_opt.planning import plan_walk

    return plan_walk(terrain, spec.steps, speed_mps=spec.speed_mps, robot=robot)


def run_trial(spec: TrialSpec) -> TrialResult:
    """Run one trial; never raises (an unexpected exception is an ``error`` row)."""
    t0 = time.perf_counter()
    try:
        result = _run(spec)
    except Exception as exc:  # noqa: BLE001 - a campaign records, it never aborts
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({last.filename.rsplit('/', 1)[-1]}:{last.lineno})"
        result = TrialResult(spec, "error", message=f"{type(exc).__name__}: {exc}{where}")
    return replace(result, wall_s=time.perf_counter() - t0)


def _run(spec: TrialSpec) -> TrialResult:
    from psp_opt.terrain.generators import make_terrain

    truth = make_terrain(spec.terrain_kind, spec.steps, spec.terrain_seed)
    seen = perceived_terrain(truth, spec.height_offsets_m)
    try:
        plan = make_plan(spec, seen)
    except InfeasiblePlanError as exc:
        step = -1 if exc.step is None else int(exc.step)
        return TrialResult(spec, "infeasible", 0, exc.constraint, step, message=str(exc))
    except PspError as exc:
        return TrialResult(spec, "infeasible", 0, type(exc).__name__, message=str(exc))
    if spec.simulator == "drake":
        return _run_drake(spec, plan, truth)
    return _run_reduced(spec, plan, truth)


def _world(spec: TrialSpec, truth: Terrain):
    from psp_opt.control.world import WorldErrors

    mu = None if math.isnan(spec.friction_coefficient) else spec.friction_coefficient
    return WorldErrors(
        mass_fraction=spec.mass_fraction,
        friction_coefficient=mu,
        terrain=truth if spec.height_offsets_m else None,
        com_position_noise_m=spec.com_position_noise_m,
        com_velocity_noise_mps=spec.com_velocity_noise_mps,
        latency_s=spec.latency_s,
        seed=spec.seed,
        com_offset_m=(
            spec.com_offset_m * math.cos(spec.com_offset_direction_rad),
            spec.com_offset_m * math.sin(spec.com_offset_direction_rad),
            0.0,
        ),
    )


def _run_reduced(spec: TrialSpec, plan, truth: Terrain) -> TrialResult:
    from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
    from psp_opt.control.robustness import signed_push
    from psp_opt.planning.checks import check_plan_limits

    pushes = []
    if spec.push_direction != "none" and spec.push_delta_v_mps > 0.0:
        axis, sign = signed_push(plan, spec.push_step, spec.push_direction)
        pushes.append(
            Disturbance(
                sign * spec.push_delta_v_mps, axis, step=spec.push_step, phase=spec.push_phase
            )
        )
    world = _world(spec, truth)
    try:
        res = simulate_plan_closed_loop(plan, pushes, world=world)
    except InfeasiblePlanError as exc:
        step = -1 if exc.step is None else int(exc.step)
        return TrialResult(spec, "fell", max(step, 0), exc.constraint, step, message=str(exc))
    run = res.plan
    r = plan.robot
    world_robot = replace(
        r,
        mass_kg=r.mass_kg * (1.0 + spec.mass_fraction),
        friction_coefficient=world.friction_coefficient or r.friction_coefficient,
    )
    m = _reduced_metrics(run, plan.terrain, world_robot)
    metrics = dict(
        max_flywheel_torque_nm=res.max_flywheel_torque_nm,
        wheel_saturated=bool(res.max_flywheel_torque_nm > r.flywheel_torque_max_nm + 1e-9),
        replaced_steps=len(set(res.replaced_steps)),
        **m,
    )
    try:
        check_plan_limits(replace(run, robot=world_robot))
    except InfeasiblePlanError as exc:
        step = -1 if exc.step is None else int(exc.step)
        msg = f"the world's run breaks a limit: {exc}"
        return TrialResult(
            spec, "fell", len(run.steps), exc.constraint, step, message=msg, **metrics
        )
    return TrialResult(spec, "walked", len(run.steps), **metrics)


def _reduced_metrics(run, seen: Terrain, robot) -> dict:
    """Touchdown error (world foot vs the perceived target), leg margin, friction ratio."""
    td = 0.0
    for st in run.steps:
        x, y, z = (float(c) for c in st.foot_W)
        td = max(td, abs(z - seen.blocks[st.block_index].height_at(x, y)))
    s = run.samples
    rows = [(i, k) for i, c in enumerate(s.contacts) for k in c]
    si = np.array([i for i, _ in rows])
    ki = np.array([k for _, k in rows])
    feet = np.array([st.foot_W for st in run.steps])
    leg = np.linalg.norm(s.com_W[si] - feet[ki], axis=1)
    margin = np.minimum(leg - robot.leg_length_min_m, robot.leg_length_max_m - leg)
    f = np.concatenate(s.forces_W, axis=0)
    nrm = np.array([run.terrain.blocks[st.block_index].normal_W for st in run.steps])[ki]
    fn = np.einsum("ij,ij->i", f, nrm)
    ft = np.linalg.norm(f - fn[:, None] * nrm, axis=1)
    loaded = fn > LOADED_CONTACT_FRACTION * robot.mass_kg * robot.gravity_mps2
    ratio = float(np.max(ft[loaded] / fn[loaded])) if np.any(loaded) else math.nan
    return dict(
        max_touchdown_error_m=td,
        min_leg_margin_m=float(np.min(margin)),
        max_friction_ratio=ratio,
    )


def _run_drake(spec: TrialSpec, plan, truth: Terrain) -> TrialResult:
    from psp_opt.sim.plan_adapter import parse_push, simulate_plan

    pushes = []
    if spec.push_direction != "none" and spec.push_delta_v_mps > 0.0:
        from psp_opt.control.robustness import signed_push

        axis, sign = signed_push(plan, spec.push_step, spec.push_direction)
        force = sign * plan.robot.mass_kg * spec.push_delta_v_mps / spec.push_duration_s
        pushes.append(
            parse_push(
                f"step={spec.push_step},force={force!r},direction={axis},"
                f"duration={spec.push_duration_s!r},phase={spec.push_phase!r}",
                plan,
            )
        )
    res = simulate_plan(plan, pushes, world=_world(spec, truth))
    errors = [float(np.linalg.norm(td.actual_W - td.planned_W)) for td in res.touchdowns]
    touched = {int(td.step) for td in res.touchdowns}
    done = spec.steps if not res.fell else min(spec.steps, 1 + len(touched))
    ratio = np.asarray(res.friction_ratio_loaded, float)
    fall = drake_fall(res, len(plan.steps)) if res.fell else {}
    return TrialResult(
        spec,
        "fell" if res.fell else "walked",
        done,
        max_touchdown_error_m=max(errors) if errors else math.nan,
        max_friction_ratio=float(np.nanmax(ratio)) if ratio.size else math.nan,
        wheel_saturated=bool(np.any(res.wheel_saturated_fraction > 0.0)),
        replaced_steps=sum(1 for td in res.touchdowns if td.replaced),
        max_stance_slip_m=float(res.stance_slip_m),
        **fall,
    )


def drake_fall(res, plan_steps: int, config=None) -> dict:
    """The :class:`TrialResult` fields of a Drake run that fell: which criterion of the fall
    detector fired (``constraint``), the last plan step whose foot had landed
    (``failed_step``; 0 before any), ``fall_stage`` (:data:`FALL_STAGES`; the closing
    touchdown is step ``plan_steps``), ``fall_time_s`` and a one-line ``message``.

    Args:
        res: the :class:`~psp_opt.sim.simulate.SimulationResult` (it ends at the fall).
        plan_steps: the number of steps of the plan run.
        config: the run's :class:`~psp_opt.sim.diagram.SimulationConfig` (default: the
            default one, as :func:`_run_drake`'s), for the detector's thresholds.
    """
    from psp_opt.sim.diagram import SimulationConfig

    config = config or SimulationConfig()
    t = float(res.t_s[-1])
    tilt = float(np.max(np.abs(res.torso_rpy[-1][:2])))
    criterion = "torso_tilt" if tilt > config.fall_tilt_rad else "com_height"
    landed = [td for td in res.touchdowns if td.t_s <= t + 1e-9]
    plan_tds = [td for td in landed if int(td.step) < plan_steps]
    last = max(plan_tds, key=lambda td: td.t_s, default=None)
    if any(int(td.step) >= plan_steps for td in landed):
        stage = "standing"
    elif any(int(td.step) == plan_steps - 1 for td in plan_tds):
        stage = "last_step"
    else:
        stage = "walking"
    why = (
        f"torso tilt {tilt:.2f} rad > {config.fall_tilt_rad:g}"
        if criterion == "torso_tilt"
        else f"CoM less than {config.fall_height_m:g} m above the stance ground"
    )
    after = (
        "before any touchdown"
        if last is None
        else (f"{t - last.t_s:.2f} s after step {int(last.step)}'s touchdown")
    )
    return {
        "constraint": criterion,
        "failed_step": 0 if last is None else int(last.step),
        "fall_stage": stage,
        "fall_time_s": t,
        "message": f"fall detected at t = {t:.2f} s ({why}), {after}; stage {stage}",
    }
