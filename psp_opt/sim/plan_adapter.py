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

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.sim.reference import ContactInterval, SampledReference
from psp_opt.sim.simulate import Push, SimulationConfig, simulate

INITIAL_SWING_LIFT_M = 0.05
"""Height of the initially swinging foot above its stance foot's height at t = 0 (m)."""


def _normal(plan, step) -> np.ndarray:
    i = step.block_index
    if 0 <= i < len(plan.terrain.blocks):
        return np.asarray(plan.terrain.blocks[i].normal_W, float)
    return plan.terrain.normal_at(float(step.foot_W[0]), float(step.foot_W[1]))


def _lateral(heading: float) -> np.ndarray:
    return np.array([-math.sin(heading), math.cos(heading), 0.0])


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
    first, last = steps[0], steps[-1]
    other0 = "left" if first.stance == "right" else "right"
    initial = {
        first.stance: np.asarray(first.foot_W, float),
        other0: np.asarray(first.foot_W, float)
        + robot.hip_width_m * _side_sign(other0) * _lateral(first.heading_rad)
        + np.array([0.0, 0.0, INITIAL_SWING_LIFT_M]),
    }
    # Final support: the free foot lands beside the last foothold at the plan's end.
    t_end = float(S.t_s[-1])
    free = "left" if last.stance == "right" else "right"
    final_xy = np.asarray(last.foot_W, float) + robot.hip_width_m * _side_sign(free) * _lateral(
        last.heading_rad
    )
    final_foot = np.array([final_xy[0], final_xy[1], 0.0])
    final_foot[2] = _ground_z(plan.terrain, final_xy, float(last.foot_W[2]))
    free_ivs = [iv for iv in intervals if iv.foot == free]
    t_final_td = max(t_end, (free_ivs[-1].liftoff_time_s if free_ivs else 0.0) + 0.3)
    intervals.append(
        ContactInterval(
            free,
            len(steps),
            final_foot,
            plan.terrain.normal_at(final_foot[0], final_foot[1])
            if plan.terrain.block_index_at(final_foot[0], final_foot[1]) is not None
            else np.array([0.0, 0.0, 1.0]),
            t_final_td,
            math.inf,
        )
    )
    # Heading per sample: from the latest step in contact.
    headings = np.array([steps[max(c) if c else 0].heading_rad for c in S.contacts])
    headings = np.unwrap(headings)
    # Settle phase.
    p_end = S.com_W[-1]
    height = p_end[2] - float(last.foot_W[2])
    mid = 0.5 * (np.asarray(last.foot_W, float) + final_foot)
    p_goal = np.array([mid[0], mid[1], max(last.foot_W[2], final_foot[2]) + height])
    t_settle_start = t_final_td + 0.1
    t_extra = np.arange(t_end + dt_s, t_settle_start + settle_s + 0.5 + 1e-9, dt_s)
    s = np.clip((t_extra - t_settle_start) / settle_s, 0.0, 1.0)
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    dh = (30 * s**2 - 60 * s**3 + 30 * s**4) / settle_s
    ddh = (60 * s - 180 * s**2 + 120 * s**3) / settle_s**2
    d = p_goal - p_end
    com_x = p_end + h[:, None] * d
    vel_x = dh[:, None] * d
    acc_x = ddh[:, None] * d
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


def parse_push(spec: str, plan) -> Push:
    """A push from ``"step=K,force=F,direction=sagittal|lateral,duration=D"``.

    The pulse starts at mid-stance of step K (halfway between its touchdown and liftoff, or
    its touchdown + 0.2 s for the last step); ``force`` F (N, signed) points along the step's
    heading (sagittal) or 90 degrees to its left (lateral). ``duration`` defaults to 0.1 s.
    """
    try:
        fields = dict(kv.split("=", 1) for kv in spec.replace(" ", "").split(","))
        k = int(fields["step"])
        force = float(fields["force"])
        direction = fields.get("direction", "sagittal")
        duration = float(fields.get("duration", 0.1))
    except (KeyError, ValueError) as exc:
        raise InvalidParameterError(
            f"push spec must be 'step=K,force=F,direction=sagittal|lateral,duration=D', "
            f"got {spec!r}"
        ) from exc
    if not 0 <= k < len(plan.steps):
        raise InvalidParameterError(f"push step {k} outside the plan's {len(plan.steps)} steps")
    if direction not in ("sagittal", "lateral"):
        raise InvalidParameterError(f"push direction must be sagittal or lateral, got {direction}")
    if duration <= 0:
        raise InvalidParameterError(f"push duration must be > 0, got {duration}")
    st = plan.steps[k]
    lo = st.liftoff_time_s
    t0 = 0.5 * (st.touchdown_time_s + lo) if math.isfinite(lo) else st.touchdown_time_s + 0.2
    t0 = max(t0, 0.0)
    e = (
        np.array([math.cos(st.heading_rad), math.sin(st.heading_rad), 0.0])
        if direction == "sagittal"
        else _lateral(st.heading_rad)
    )
    return Push(float(t0), force * e, duration)


def simulate_plan(
    plan,
    pushes=(),
    config: SimulationConfig | None = None,
    *,
    record_html=None,
    meshcat=None,
    robust: bool | None = None,
):
    """Execute ``plan`` in Drake under the whole-body QP and the robust layer.

    Args:
        plan: a :class:`psp_opt.plan.Plan` (its terrain is simulated).
        pushes: :class:`~psp_opt.sim.simulate.Push` pulses.
        config: settings (gains ``robust_dp`` / ``lateral_dp`` / ``replacement`` select the
            robust stages).
        record_html, meshcat: see :func:`~psp_opt.sim.simulate.simulate`.
        robust: build the DP policies and bundles (:func:`psp_opt.sim.robust.build_recovery`);
            default: if the gains use either stage.

    Returns:
        The :class:`~psp_opt.sim.simulate.SimulationResult`.
    """
    config = config or SimulationConfig()
    g = config.gains
    if robust is None:
        robust = g.robust_dp or g.lateral_dp or g.replacement == "eq16"
    recovery = None
    if robust:
        from psp_opt.sim.robust import build_recovery

        recovery = build_recovery(plan, lateral=g.lateral_dp)
    return simulate(
        reference_from_plan(plan),
        plan.terrain,
        pushes,
        config,
        meshcat=meshcat,
        record_html=record_html,
        recovery=recovery,
    )
