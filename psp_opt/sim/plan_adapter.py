"""Turn a :class:`psp_opt.plan.Plan` into the controller's :class:`SampledReference`.

* Each :class:`~psp_opt.plan.PlanStep` becomes a contact interval of its stance foot
  (``touchdown_time_s`` .. ``liftoff_time_s``, foothold ``foot_W``, normal of its block).
* The plan starts in single support at an apex: the other foot starts in mid-swing beside the
  stance foot (``hip_width_m`` across the heading, ``INITIAL_SWING_LIFT_M`` up).
* The plan ends in single support on its last (stopping) step. So that the robot can stand
  afterwards, the free foot lands beside the last foothold at the plan's end, and the CoM then
  moves in ``settle_s`` (quintic) to above the midpoint of the feet at the same height above them.
* The heading is that of the most recent step in contact; the CoM samples are the plan's.
* The plan's ground forces (``samples.forces`` of the steps in ``samples.contacts``) become
  per-foot planned forces (zero while a foot is planned in the air; NaN in the settle phase,
  which the plan does not cover), and its ``flywheel_torque`` (the torque of the wheels on the
  body) is kept: the whole-body QP's feedforward (``w_ff_force``, ``w_ff_wheel``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.model.contact import Mode
from psp_opt.model.frames import heading_frame_3d
from psp_opt.sim.reference import ContactInterval, SampledReference
from psp_opt.sim.simulate import Push, SimulationConfig, simulate
from psp_opt.validation import finite

INITIAL_SWING_LIFT_M = 0.05
"""Height of the initially swinging foot above its stance foot's height at t = 0 (m)."""


def _normal(plan, step) -> np.ndarray:
    i = step.block_index
    if 0 <= i < len(plan.terrain.blocks):
        return np.asarray(plan.terrain.blocks[i].normal_W, float)
    return plan.terrain.normal_at(float(step.foot_W[0]), float(step.foot_W[1]))


def _side_sign(foot: str) -> float:
    return 1.0 if foot == "left" else -1.0


def _ground_z(terrain, xy, default: float) -> float:
    i = terrain.block_index_at(float(xy[0]), float(xy[1]))
    return default if i is None else terrain.blocks[i].height_at(float(xy[0]), float(xy[1]))


def plan_foot_forces(plan) -> dict:
    """The plan's ground forces per foot: ``{"left": (N, 3), "right": (N, 3)}`` (N).

    Sample ``i``'s force rows ``samples.forces_W[i]`` belong to the steps
    ``samples.contacts[i]``; each is added to its step's stance foot (zero when none).
    """
    S = plan.samples
    out = {"left": np.zeros((len(S.t_s), 3)), "right": np.zeros((len(S.t_s), 3))}
    for i, (contacts, forces) in enumerate(zip(S.contacts, S.forces_W, strict=True)):
        for k, f in zip(contacts, np.asarray(forces).reshape(-1, 3), strict=True):
            out[plan.steps[k].stance][i] += f
    return out


def reference_from_plan(plan, settle_s: float = 1.0, dt_s: float = 0.005) -> SampledReference:
    """The controller reference executing ``plan`` (see module docstring).

    Args:
        plan: a :class:`psp_opt.plan.Plan`.
        settle_s: duration of the final move to double support (s).
        dt_s: sample period of the appended settle phase (s).
    """
    steps = plan.steps
    if not steps:
        raise InvalidParameterError("plan has no steps")
    S = plan.samples
    robot = plan.robot
    intervals = _step_intervals(plan)
    first = steps[0]
    other0 = "left" if first.stance == "right" else "right"
    initial = {
        first.stance: np.asarray(first.foot_W, float),
        other0: np.asarray(first.foot_W, float)
        + robot.hip_width_m * _side_sign(other0) * heading_frame_3d(first.heading_rad)[1]
        + np.array([0.0, 0.0, INITIAL_SWING_LIFT_M]),
    }
    final = _final_support(plan, intervals)
    intervals.append(final)
    # Heading per sample: from the latest step in contact.
    headings = np.array([steps[max(c) if c else 0].heading_rad for c in S.contacts])
    headings = np.unwrap(headings)
    t_extra, com_x, vel_x, acc_x = _settle_phase(plan, final, settle_s, dt_s)
    unplanned = np.full((len(t_extra), 3), np.nan)
    forces = {f: np.vstack([a, unplanned]) for f, a in plan_foot_forces(plan).items()}
    return SampledReference(
        t_s=np.concatenate([S.t_s, t_extra]),
        com_W=np.vstack([S.com_W, com_x]),
        com_velocity_W=np.vstack([S.com_velocity_W, vel_x]),
        com_acceleration_W=np.vstack([S.com_acceleration_W, acc_x]),
        heading_rad=np.concatenate([headings, np.full(len(t_extra), headings[-1])]),
        flywheel_torque_W=np.vstack([S.flywheel_torque_W, np.zeros((len(t_extra), 3))]),
        intervals=tuple(intervals),
        initial_feet_W=initial,
        robot=robot,
        foot_forces_W=forces,
    )


def _step_intervals(plan) -> list[ContactInterval]:
    """One contact interval per plan step (the last one never lifts off)."""
    steps = plan.steps
    intervals = []
    for k, st in enumerate(steps):
        lo = st.liftoff_time_s if k < len(steps) - 1 else math.inf
        if not math.isfinite(lo) and k < len(steps) - 1:
            lo = steps[k + 1].touchdown_time_s
        intervals.append(
            ContactInterval(
                st.stance,
                st.index,
                np.asarray(st.foot_W, float),
                _normal(plan, st),
                float(st.touchdown_time_s),
                float(lo),
            )
        )
    return intervals


def _final_support(plan, intervals) -> ContactInterval:
    """The free foot landing beside the last foothold at the plan's end."""
    last = plan.steps[-1]
    free = "left" if last.stance == "right" else "right"
    final_xy = (
        np.asarray(last.foot_W, float)
        + plan.robot.hip_width_m * _side_sign(free) * heading_frame_3d(last.heading_rad)[1]
    )
    final_foot = np.array([final_xy[0], final_xy[1], 0.0])
    final_foot[2] = _ground_z(plan.terrain, final_xy, float(last.foot_W[2]))
    free_ivs = [iv for iv in intervals if iv.foot == free]
    t_final_td = max(plan.duration_s, (free_ivs[-1].liftoff_time_s if free_ivs else 0.0) + 0.3)
    return ContactInterval(
        free,
        len(plan.steps),
        final_foot,
        plan.terrain.normal_at(final_foot[0], final_foot[1])
        if plan.terrain.block_index_at(final_foot[0], final_foot[1]) is not None
        else np.array([0.0, 0.0, 1.0]),
        t_final_td,
        math.inf,
    )


def _settle_phase(plan, final: ContactInterval, settle_s: float, dt_s: float):
    """Samples after the plan: times (M,) and CoM p, v, a (M, 3) of the quintic move to above
    the midpoint of the last foothold and the final foot, starting 0.1 s after it lands."""
    S, last = plan.samples, plan.steps[-1]
    p_end = S.com_W[-1]
    height = p_end[2] - float(last.foot_W[2])
    final_foot = np.asarray(final.foothold_W, float)
    mid = 0.5 * (np.asarray(last.foot_W, float) + final_foot)
    p_goal = np.array([mid[0], mid[1], max(last.foot_W[2], final_foot[2]) + height])
    t_settle_start = final.touchdown_time_s + 0.1
    t_end = float(S.t_s[-1])
    t_extra = np.arange(t_end + dt_s, t_settle_start + settle_s + 0.5 + 1e-9, dt_s)
    s = np.clip((t_extra - t_settle_start) / settle_s, 0.0, 1.0)
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    dh = (30 * s**2 - 60 * s**3 + 30 * s**4) / settle_s
    ddh = (60 * s - 180 * s**2 + 120 * s**3) / settle_s**2
    d = p_goal - p_end
    return t_extra, p_end + h[:, None] * d, dh[:, None] * d, ddh[:, None] * d


PUSH_SPEC = "step=K,force=F[,direction=sagittal|lateral][,duration=D][,phase=P]"
"""The form of a push for :func:`parse_push` (and ``psp simulate --push``)."""

PUSH_KEYS = ("step", "force", "direction", "duration", "phase")


MAX_PUSH_FORCE_N = 1.0e4
"""Largest push force accepted (N): 34 times the default robot's weight."""

MAX_PUSH_DURATION_S = 10.0
"""Longest push accepted (s)."""


def single_support_window(plan, k: int) -> tuple[float, float]:
    """``(t_start, t_end)`` (s) of step ``k``'s single support.

    From the plan's ``modes`` entry ``(mode, t_start, t_end, (k,))`` with mode ``left`` or
    ``right``; a plan without modes falls back to the previous step's liftoff (0 for step 0)
    to the next step's touchdown (the plan's end for the last step).
    """
    for mode, t0, t1, steps in plan.modes:
        if mode in (Mode.LEFT, Mode.RIGHT) and tuple(steps) == (k,):
            return float(t0), float(t1)
    steps = plan.steps
    t0 = steps[k - 1].liftoff_time_s if k > 0 else 0.0
    t1 = steps[k + 1].touchdown_time_s if k + 1 < len(steps) else plan.duration_s
    return float(t0), float(t1)


def _push_fields(spec: str) -> dict:
    """``key -> value`` strings of a push spec; unknown keys and missing ones are errors."""
    fields = {}
    for item in spec.replace(" ", "").split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InvalidParameterError(f"push spec must be {PUSH_SPEC!r}, got {spec!r}")
        if key not in PUSH_KEYS:
            raise InvalidParameterError(
                f"unknown push key {key!r} in {spec!r} (known: {', '.join(PUSH_KEYS)})"
            )
        fields[key] = value
    for key in ("step", "force"):
        if key not in fields:
            raise InvalidParameterError(f"push spec {spec!r} lacks {key}= (form {PUSH_SPEC!r})")
    return fields


def parse_push(spec: str, plan) -> Push:
    """A push from ``"step=K,force=F,direction=sagittal|lateral,duration=D,phase=P"``.

    The pulse starts at ``t_start + P (t_end - t_start)``, ``(t_start, t_end)`` the single
    support of step K (:func:`single_support_window`); ``phase`` P in [0, 1] defaults to 0.5
    (mid-stance). The force F (N, signed) points along the step's heading (``sagittal``,
    the default; negative: backward) or 90 degrees to its left (``lateral``; negative: to
    its right, -y of the step's heading frame). ``duration`` defaults to 0.1 s.

    Raises:
        InvalidParameterError: a malformed spec, an unknown key, a step outside the plan,
            a non-finite number, ``phase`` outside [0, 1], ``duration`` <= 0, or a force
            or duration above :data:`MAX_PUSH_FORCE_N` / :data:`MAX_PUSH_DURATION_S`.
    """
    fields = _push_fields(spec)
    try:
        k = int(fields["step"])
    except ValueError as exc:
        step = fields["step"]
        raise InvalidParameterError(f"push step must be an integer, got {step!r}") from exc
    force = finite("push force", fields["force"])
    direction = fields.get("direction", "sagittal")
    duration = finite("push duration", fields.get("duration", 0.1))
    phase = finite("push phase", fields.get("phase", 0.5))
    if not 0 <= k < len(plan.steps):
        raise InvalidParameterError(f"push step {k} outside the plan's {len(plan.steps)} steps")
    if direction not in ("sagittal", "lateral"):
        raise InvalidParameterError(f"push direction must be sagittal or lateral, got {direction}")
    if duration <= 0:
        raise InvalidParameterError(f"push duration must be > 0, got {duration}")
    if abs(force) > MAX_PUSH_FORCE_N or duration > MAX_PUSH_DURATION_S:
        raise InvalidParameterError(
            f"push force must be within ±{MAX_PUSH_FORCE_N:g} N and its duration at most "
            f"{MAX_PUSH_DURATION_S:g} s, got {force:g} N for {duration:g} s"
        )
    if not 0.0 <= phase <= 1.0:
        raise InvalidParameterError(f"push phase must be in [0, 1], got {phase}")
    t_start, t_end = single_support_window(plan, k)
    t0 = max(t_start + phase * (t_end - t_start), 0.0)
    heading = plan.steps[k].heading_rad
    sagittal, lateral = heading_frame_3d(heading)
    e = sagittal if direction == "sagittal" else lateral
    return Push(float(t0), force * e, duration, k, phase, direction, force)


def simulate_plan(
    plan,
    pushes=(),
    config: SimulationConfig | None = None,
    *,
    record_html=None,
    meshcat=None,
    robust: bool | None = None,
    world=None,
    progress=None,
):
    """Execute ``plan`` in Drake under the whole-body QP and the robust layer.

    Args:
        plan: a :class:`psp_opt.plan.Plan` (its terrain is simulated, unless ``world``
            gives the true one; the controller always uses the plan's).
        pushes: :class:`~psp_opt.sim.simulate.Push` pulses.
        config: settings (gains ``robust_dp`` / ``lateral_dp`` / ``replacement`` select the
            robust controller's stages).
        record_html, meshcat: see :func:`~psp_opt.sim.simulate.simulate`.
        robust: run the robust controller (:class:`psp_opt.sim.robust.RobustLayer` around
            :class:`psp_opt.control.robust_controller.RobustController`, the reduced-order
            loop's); default: if the gains use either stage.
        world: a :class:`psp_opt.control.world.WorldErrors`: the simulated world's payload,
            CoM offset, friction and terrain, the state-estimation noise and latency; the
            controller's plant, the plan and the DP policies stay the nominal robot's
            (:mod:`psp_opt.sim.world_model`). None: the world is the model.
        progress: called with ``(t_s, duration_s)`` as the run advances (simulated
            seconds; see :func:`~psp_opt.sim.simulate.simulate`); None: quiet.

    Returns:
        The :class:`~psp_opt.sim.simulate.SimulationResult`, with ``plan_steps`` =
        ``len(plan.steps)``: its closing touchdown (index ``len(plan.steps)``) is labelled
        as such in psp-sim/1 (``"closing": true``).
    """
    config = config or SimulationConfig()
    g = config.gains
    if robust is None:
        robust = g.robust_dp or g.lateral_dp or g.replacement == "robust"
    layer = None
    if robust:
        from psp_opt.sim.robust import DRAKE_OPTIONS, RobustLayer

        layer = RobustLayer(
            plan,
            replace(DRAKE_OPTIONS, lateral_dp=g.lateral_dp),
            first_stage=g.robust_dp,
            replacement=g.replacement == "robust",
        )
    result = simulate(
        reference_from_plan(plan),
        plan.terrain,
        pushes,
        config,
        meshcat=meshcat,
        record_html=record_html,
        robust=layer,
        world=world,
        progress=progress,
    )
    return replace(result, plan_steps=len(plan.steps))
