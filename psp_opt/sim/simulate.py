"""Run the biped in Drake on a terrain under the whole-body QP, and log a psp-sim/1 record.

:func:`simulate` builds the diagram (:mod:`psp_opt.sim.diagram`), poses the biped
(:mod:`psp_opt.sim.initial_state`), draws the reference in meshcat
(:mod:`psp_opt.sim.meshcat_scene`), runs and logs; the record and its psp-sim/1 format are
:mod:`psp_opt.sim.result`. Every name of those modules that callers used from here is still
importable from here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from psp_opt.control.world import WorldErrors
from psp_opt.errors import InvalidParameterError
from psp_opt.sim.biped_model import SIDES
from psp_opt.sim.controller import WHEELS, foot_contact_forces_W, loaded_friction_ratio, torso_rpy
from psp_opt.sim.diagram import (
    BuiltDiagram,
    PushSource,
    SimulationConfig,
    add_biped,
    build_diagram,
    flat_terrain,
)
from psp_opt.sim.initial_state import leg_ik, pose_biped, set_initial_state
from psp_opt.sim.meshcat_scene import (
    draw_reference,
    frame_camera,
    recording_meshcat,
    start_camera,
    write_replay,
)
from psp_opt.sim.plant_signals import actuated_joints
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.result import (
    FRICTION_RATIO_MIN_NORMAL_N,
    LOADED_CONTACT_FRACTION,
    SIM_FORMAT,
    Push,
    SimulationResult,
)
from psp_opt.sim.world_model import start_on_true_ground
from psp_opt.terrain.blocks import Terrain

__all__ = [
    "BuiltDiagram",
    "FRICTION_RATIO_MIN_NORMAL_N",
    "LOADED_CONTACT_FRACTION",
    "Push",
    "PushSource",
    "SIM_FORMAT",
    "SimulationConfig",
    "SimulationResult",
    "add_biped",
    "build_diagram",
    "draw_reference",
    "flat_terrain",
    "frame_camera",
    "friction_ratio",
    "leg_ik",
    "pose_biped",
    "set_initial_state",
    "simulate",
    "PROGRESS_CHUNK_S",
]

PROGRESS_CHUNK_S = 0.2
"""Simulated time between two calls of :func:`simulate`'s ``progress`` (s)."""


def friction_ratio(
    plant, contact_results, foot_bodies: dict, min_normal_n: float = FRICTION_RATIO_MIN_NORMAL_N
) -> float:
    """Largest ``|f_t| / f_n`` over the feet's point contacts with ``f_n >= min_normal_n``
    (0 if none carries that load)."""
    return loaded_friction_ratio(contact_results, foot_bodies, min_normal_n)


def simulate(
    reference: SampledReference,
    terrain: Terrain | None = None,
    pushes=(),
    config: SimulationConfig | None = None,
    meshcat=None,
    record_html: str | Path | None = None,
    robust=None,
    world: WorldErrors | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SimulationResult:
    """Simulate the biped executing ``reference`` on ``terrain``.

    Args:
        reference: CoM reference and contact schedule (see :mod:`psp_opt.sim.reference`).
        terrain: the blocks (default: flat ground at z = 0).
        pushes: :class:`Push` pulses on the torso.
        config: settings.
        meshcat: a ``pydrake.geometry.Meshcat`` to draw into, or None. With ``record_html`` and
            no meshcat one is created on a free port.
        record_html: write a self-contained StaticHtml replay here.
        robust: the :class:`psp_opt.sim.robust.RobustLayer` (the robust controller, shared
            with the reduced-order loop); None = plan tracking with the DCM step adjustment.
        world: how the simulated world differs from the controller's model (payload, CoM
            offset, friction, true terrain, state-estimation noise and latency;
            :mod:`psp_opt.sim.world_model`); None = not at all. ``terrain`` is then the
            controller's (perceived) terrain, ``world.terrain`` the simulated one.
        progress: called with ``(t_s, duration_s)``, the simulated time reached and the
            run's duration (s), every :data:`PROGRESS_CHUNK_S` of simulated time and once at
            the end (also at a fall); e.g. :class:`psp_opt.sizes.SimulatedTimeBar`. None:
            quiet. It only watches: the simulator advances to the same log times with or
            without it, so the result is the same.

    Returns:
        The :class:`SimulationResult`; the run stops early at a fall.
    """
    config = config or SimulationConfig()
    if record_html is not None and meshcat is None:
        meshcat = recording_meshcat()  # prints no URL: it dies with the process
    terrain = terrain if terrain is not None else flat_terrain()
    built = build_diagram(reference, terrain, pushes, config, meshcat, robust, world)
    if meshcat is not None:
        draw_reference(meshcat, reference)
    plant = built.plant
    simulator = Simulator(built.diagram)
    root = simulator.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    set_initial_state(plant, plant_ctx, reference, reference.robot)
    start_on_true_ground(plant, plant_ctx, reference, terrain, built.terrain)
    simulator.set_target_realtime_rate(config.realtime_rate)
    simulator.Initialize()
    duration = _duration(reference, config)
    if built.visualizer is not None:
        built.visualizer.StartRecording()
    wall0 = time.perf_counter()
    log, fell = _run_and_log(simulator, built, config, duration, progress)
    wall = time.perf_counter() - wall0
    if built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        if record_html is not None:  # the camera follows the torso; #t=SECONDS opens there
            start_camera(meshcat, log["com"][0])
            write_replay(meshcat, record_html)
    return _result(built, root, reference, pushes, robust, world, log, fell, wall)


def _result(built, root, reference, pushes, robust, world, log, fell, wall) -> SimulationResult:
    """The :class:`SimulationResult` of a finished run (``log`` from :func:`_run_and_log`)."""
    plant, controller = built.plant, built.controller
    plant_ctx = plant.GetMyContextFromRoot(root)
    joints = actuated_joints(plant)
    mem = controller.memory(controller.GetMyContextFromRoot(root))
    stats = controller.stats
    return SimulationResult(
        mass_kg=float(plant.CalcTotalMass(plant_ctx)),
        t_s=np.array(log["t"]),
        com_W=np.array(log["com"]),
        com_velocity_W=np.array(log["vcom"]),
        torso_rpy=np.array(log["rpy"]),
        contact_forces_W={f: np.array(log[f]).reshape(-1, 3) for f in SIDES},
        touchdowns=mem.touchdowns,
        pushes=tuple(pushes),
        fell=fell,
        sim_seconds=float(root.get_time()),
        wall_seconds=wall,
        qp_tick_wall_s=np.array(stats.tick_wall_s),
        qp_failures=mem.qp_failures,
        friction_ratio=np.array(log["ratio"]),
        friction_ratio_loaded=np.array(log["loaded"]),
        friction_ratio_ticks=np.array(stats.friction_ticks),
        replacements=mem.replacements,
        first_stage=np.array(stats.robust, dtype=float).reshape(-1, 7),
        wheel_speed_radps=np.array(log["wheel"]).reshape(-1, 2),
        wheel_torque_nm=np.array(log["wheel_u"]).reshape(-1, 2),
        wheel_ticks=np.array(stats.wheels, dtype=float).reshape(-1, 7),
        wheel_speed_max_radps=float(reference.robot.flywheel_speed_max_radps),
        recovery_events=tuple(dict(e) for e in robust.events) if robust is not None else (),
        stance_slip_m=max(log["slip"], default=0.0),
        world=None if world is None else world.to_dict(),
        joint_names=tuple(j.name for j in joints),
        joint_types=tuple(j.kind for j in joints),
        joint_positions=np.array(log["q"]).reshape(-1, len(joints)),
        joint_velocities=np.array(log["v"]).reshape(-1, len(joints)),
        joint_torques=np.array(log["u"]).reshape(-1, len(joints)),
        foot_positions_W={f: np.array(log[f"{f}_foot"]).reshape(-1, 3) for f in SIDES},
        swing_foot=tuple(log["swing"]),
    )


def _duration(reference: SampledReference, config: SimulationConfig) -> float:
    """Simulated time (s): ``config.duration_s``, or the reference's plus ``settle_s``."""
    duration = config.duration_s
    if duration is None:
        duration = reference.duration_s + config.settle_s
    if duration <= 0:
        raise InvalidParameterError(f"simulation duration must be > 0, got {duration}")
    return duration


def _stance_slip(stances: dict, mem, plant, plant_ctx, feet_bodies: dict) -> float:
    """Largest horizontal distance (m) of a stance foot from where it was at the first sample
    of its stance (``stances`` maps ``(foot, stance start)`` to that point; updated)."""
    out = 0.0
    for m in mem.feet:
        if not m.in_stance:
            continue
        p = plant.EvalBodyPoseInWorld(plant_ctx, feet_bodies[m.foot]).translation()
        p0 = stances.setdefault((m.foot, m.since_s), p.copy())
        out = max(out, float(np.linalg.norm((p - p0)[:2])))
    return out


def _joint_indices(plant) -> dict:
    """Where :func:`_log_joints_and_feet` finds its values: the wheels' and the actuated
    joints' entries in the plant's positions (``q``), velocities (``v``, ``wheel``) and
    actuation (``u``, ``wheel_u``)."""
    joints = actuated_joints(plant)
    return {
        "wheel": [plant.GetJointByName(n).velocity_start() for n in WHEELS],
        "wheel_u": [plant.GetJointActuatorByName(f"{n}_motor").input_start() for n in WHEELS],
        "q": [j.q_index for j in joints],
        "v": [j.v_index for j in joints],
        "u": [j.u_index for j in joints],
    }


def _log_joints_and_feet(log, plant, plant_ctx, index: dict, feet_bodies: dict, mem) -> None:
    """Append a sample's ``wheel``, ``wheel_u``, ``q``, ``v``, ``u``, ``{foot}_foot`` and
    ``swing`` (see :func:`_run_and_log`) to ``log``; ``mem`` is the controller's memory."""
    v = plant.GetVelocities(plant_ctx)
    u = plant.get_net_actuation_output_port().Eval(plant_ctx)
    log["wheel"].append(v[index["wheel"]])
    log["wheel_u"].append(u[index["wheel_u"]])
    log["q"].append(plant.GetPositions(plant_ctx)[index["q"]])
    log["v"].append(v[index["v"]])
    log["u"].append(u[index["u"]])
    for f in SIDES:
        pose = plant.EvalBodyPoseInWorld(plant_ctx, feet_bodies[f])
        log[f"{f}_foot"].append(pose.translation().copy())
    swing = [m.foot for m in mem.feet if not m.in_stance]
    log["swing"].append(swing[0] if len(swing) == 1 else None)


def _run_and_log(
    simulator, built: BuiltDiagram, config: SimulationConfig, duration: float, progress=None
):
    """Advance to ``duration`` logging every ``log_period_s``; stop at a fall; tell
    ``progress`` (see :func:`simulate`) every :data:`PROGRESS_CHUNK_S` simulated.

    Returns ``(log, fell)``: ``log`` maps ``t``, ``com``, ``vcom``, ``rpy``, ``left``,
    ``right`` (contact forces), ``ratio``, ``loaded`` (friction ratios), ``wheel`` (wheel
    speeds), ``wheel_u`` (their motor torques), ``q``, ``v``, ``u`` (the actuated joints'
    positions, velocities and torques, :func:`~psp_opt.sim.plant_signals.actuated_joints`'
    order), ``left_foot``, ``right_foot`` (foot-sphere centres), ``swing`` (the foot the
    controller swings, or None) and ``slip`` (stance feet's slide, :func:`_stance_slip`) to
    per-sample lists. The torques are the plant's net actuation of its last step (sampled
    output port), i.e. the controller's command held since its last tick before the sample
    (zero at t = 0, before any step).
    """
    plant, controller = built.plant, built.controller
    root = simulator.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    ctrl_ctx = controller.GetMyContextFromRoot(root)
    feet_bodies = {f: plant.GetBodyByName(f"{f}_shin") for f in SIDES}
    index = _joint_indices(plant)
    loaded_n = LOADED_CONTACT_FRACTION * float(plant.CalcTotalMass(plant_ctx)) * 9.81
    controller.stats.loaded_normal_n = loaded_n
    keys = ("t", "com", "vcom", "rpy", *SIDES, "ratio", "loaded", "wheel", "wheel_u")
    keys += ("q", "v", "u", *(f"{f}_foot" for f in SIDES), "swing", "slip")
    log = {k: [] for k in keys}
    stances: dict = {}
    n_log = int(math.floor(duration / config.log_period_s + 1e-9))
    told = 0.0
    for k in range(n_log + 1):
        t = k * config.log_period_s
        if t > root.get_time():
            simulator.AdvanceTo(t)
        if progress is not None and (t >= told + PROGRESS_CHUNK_S or k == n_log):
            told = t
            progress(t, duration)
        com = plant.CalcCenterOfMassPositionInWorld(plant_ctx)
        rpy = torso_rpy(plant, plant_ctx)
        contact = plant.get_contact_results_output_port().Eval(plant_ctx)
        forces = foot_contact_forces_W(plant, contact, feet_bodies)
        log["ratio"].append(friction_ratio(plant, contact, feet_bodies))
        log["loaded"].append(friction_ratio(plant, contact, feet_bodies, loaded_n))
        log["t"].append(root.get_time())
        log["com"].append(com)
        log["vcom"].append(plant.CalcCenterOfMassTranslationalVelocityInWorld(plant_ctx))
        log["rpy"].append(rpy)
        for f in SIDES:
            log[f].append(forces[f])
        mem = controller.memory(ctrl_ctx)
        _log_joints_and_feet(log, plant, plant_ctx, index, feet_bodies, mem)
        log["slip"].append(_stance_slip(stances, mem, plant, plant_ctx, feet_bodies))
        ground = min(
            (m.contact_W[2] for m in mem.feet if m.in_stance and m.contact_W is not None),
            default=min(
                plant.EvalBodyPoseInWorld(plant_ctx, b).translation()[2]
                for b in feet_bodies.values()
            ),
        )
        if com[2] - ground < config.fall_height_m or max(abs(rpy[0]), abs(rpy[1])) > (
            config.fall_tilt_rad
        ):
            if progress is not None:
                progress(t, duration)
            return log, True
    return log, False
