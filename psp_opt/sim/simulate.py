"""Run the biped in Drake on a terrain under the whole-body QP, and log a psp-sim/1 record.

The diagram: ``MultibodyPlant`` (point contact, SAP, 1 ms) + ``SceneGraph``, the biped and the
terrain blocks, the :class:`~psp_opt.sim.controller.WholeBodyController`, a :class:`PushSource`
applying force pulses to the torso, and optionally a ``MeshcatVisualizer`` (recorded to a
self-contained HTML replay).

psp-sim/1 (JSON)::

    {"format": "psp-sim/1", "mass": kg,
     "samples": {"t": [s], "com": [[x,y,z]], "com_velocity": [[..]], "torso_rpy": [[r,p,y]],
                 "contact_forces": {"left": [[fx,fy,fz]], "right": [..]},
                 "friction_ratio": [r], "friction_ratio_loaded": [r],
                 "wheel_speed": [[w_pitch, w_roll]], "wheel_saturated": [bool]},
     "wheels": {"speed_max": rad/s, "max_abs_speed": [p, r], "saturated_fraction": [p, r],
                "saturated": bool},
     "touchdowns": [{"step", "foot", "t", "planned": [x,y,z], "actual": [x,y,z],
                     "plan_foothold": [x,y,z], "replaced": bool}],
     "pushes": [{"t", "force": [fx,fy,fz], "duration", "step", "phase", "direction",
                 "force_n"}],
     "first_stage": {"t", "step", "sigma", "omega", "tau_y", "tracking", "tau_x"}
                    (lists, 100 Hz),
     "recovery_events": [{"t", "step", "kind", ...}]  (the robust controller's decisions),
     "fell": bool, "sim_seconds": s, "wall_seconds": s}

``contact_forces`` are the net forces of the ground on each foot, world frame (N).
``friction_ratio`` is, per sample, the largest ``|f_t| / f_n`` over the feet's point contacts
in Drake's ``ContactResults`` (normal and tangential parts along each contact's own normal;
contacts with ``f_n`` below :data:`FRICTION_RATIO_MIN_NORMAL_N` ignored; 0 if none);
``friction_ratio_loaded`` the same over loaded contacts (``f_n`` above
:data:`LOADED_CONTACT_FRACTION` of the weight).
``wheel_speed`` is each reaction wheel's speed relative to the torso (rad/s) at the sample;
``wheel_saturated`` is true when a wheel was saturated at any control tick since the previous
sample (its speed limit ``speed_max`` held its torque at the bound, see
:meth:`~psp_opt.sim.controller.WholeBodyController.wheel_torque_bounds`); ``max_abs_speed`` and
``saturated_fraction`` are over all control ticks.
``planned`` of a touchdown is the foothold in force when the foot landed: the plan's, or the
re-placed one after a step adjustment (see :mod:`psp_opt.sim.controller`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from psp_opt.errors import InvalidParameterError
from psp_opt.files import write_json, write_text
from psp_opt.robot import RobotDescription
from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES, TORSO_COM_Z_M, biped_urdf
from psp_opt.sim.controller import (
    WHEELS,
    ControllerGains,
    WholeBodyController,
    foot_contact_forces_W,
    loaded_friction_ratio,
    torso_rpy,
)
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.terrain_geometry import register_terrain
from psp_opt.terrain.blocks import Terrain, box_block

SIM_FORMAT = "psp-sim/1"

FRICTION_RATIO_MIN_NORMAL_N = 5.0
"""Contacts with a smaller normal force are left out of the friction ratio (N)."""

LOADED_CONTACT_FRACTION = 0.05
"""A contact counts as loaded above this fraction of the weight (``friction_ratio_loaded``)."""


def friction_ratio(
    plant, contact_results, foot_bodies: dict, min_normal_n: float = FRICTION_RATIO_MIN_NORMAL_N
) -> float:
    """Largest ``|f_t| / f_n`` over the feet's point contacts with ``f_n >= min_normal_n``
    (0 if none carries that load)."""
    return loaded_friction_ratio(contact_results, foot_bodies, min_normal_n)


@dataclass(frozen=True)
class Push:
    """A force pulse on the torso's centre of mass.

    Attributes:
        t_s: start time (s).
        force_W: (3,) constant force in the world frame during the pulse (N).
        duration_s: pulse length (s).
        step, phase, direction, force_n: how it was specified, or None: the plan step whose
            single support it falls in, the fraction of that single support where it starts,
            ``"sagittal"``/``"lateral"`` and the signed magnitude (N)
            (:func:`psp_opt.sim.plan_adapter.parse_push`).
    """

    t_s: float
    force_W: np.ndarray
    duration_s: float
    step: int | None = None
    phase: float | None = None
    direction: str | None = None
    force_n: float | None = None

    def to_dict(self) -> dict:
        return {
            "t": float(self.t_s),
            "force": np.asarray(self.force_W, float).tolist(),
            "duration": float(self.duration_s),
            "step": None if self.step is None else int(self.step),
            "phase": None if self.phase is None else float(self.phase),
            "direction": self.direction,
            "force_n": None if self.force_n is None else float(self.force_n),
        }


@dataclass(frozen=True)
class SimulationConfig:
    """Simulation settings.

    Attributes:
        time_step_s: plant step (s).
        duration_s: simulated time (s); None = reference duration + ``settle_s``.
        settle_s: extra time after the reference ends (s).
        log_period_s: sample period of the log (s).
        gains: controller gains.
        fall_height_m: the run counts as a fall when the CoM is less than this above the lowest
            stance contact (m) ...
        fall_tilt_rad: ... or the torso roll or pitch exceeds this (rad). The run stops there.
        realtime_rate: 0 = as fast as possible.
    """

    time_step_s: float = 1e-3
    duration_s: float | None = None
    settle_s: float = 0.5
    log_period_s: float = 0.01
    gains: ControllerGains = field(default_factory=ControllerGains)
    fall_height_m: float = 0.5
    fall_tilt_rad: float = 0.8
    realtime_rate: float = 0.0


def _plain(x):
    """JSON fallback for numpy values in event details."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


@dataclass(frozen=True)
class SimulationResult:
    """A run: time samples (N,), (N, 3) arrays, touchdowns, pushes (see module docstring)."""

    mass_kg: float
    t_s: np.ndarray
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    torso_rpy: np.ndarray
    contact_forces_W: dict
    touchdowns: tuple
    pushes: tuple
    fell: bool
    sim_seconds: float
    wall_seconds: float
    qp_tick_wall_s: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    qp_failures: int = 0
    friction_ratio: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    replacements: int = 0
    friction_ratio_loaded: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    """Per log sample, the friction ratio over loaded contacts only (``f_n`` above
    :data:`LOADED_CONTACT_FRACTION` of the weight)."""
    friction_ratio_ticks: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    """The same at every control tick (the controller's contact results, 500 Hz)."""
    first_stage: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 7)))
    """(M, 7) per single-support tick: t, step, sigma, omega, tau_y, tracking (0/1: 0 while a
    recovery horizon runs), tau_x."""
    wheel_speed_radps: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) per log sample, the (pitch, roll) wheel speeds relative to the torso (rad/s)."""
    wheel_ticks: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 7)))
    """(M, 7) per control tick: t, w_pitch, w_roll (rad/s), u_pitch, u_roll (motor torques,
    N m), saturated_pitch, saturated_roll (0/1)."""
    wheel_speed_max_radps: float = math.inf
    """The wheels' speed limit (rad/s)."""
    recovery_events: tuple = field(compare=False, default=())
    """The robust controller's events (dicts ``{"t", "step", "kind", ...}``: ``outside_R``,
    ``recovery``, ``replanned``, ``replaced``, ``no_recovery``, ``fallback``, ``rejoined``,
    ``tracking``), as :meth:`psp_opt.control.robust_controller.ControllerEvent.to_dict`."""

    @property
    def wheel_saturated_fraction(self) -> np.ndarray:
        """(2,) fraction of the control ticks at which each wheel was saturated."""
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        return w[:, 5:7].mean(axis=0) if len(w) else np.zeros(2)

    @property
    def wheel_saturated(self) -> np.ndarray:
        """(N,) per log sample: a wheel was saturated at a control tick since the last one."""
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        sat = np.concatenate([[0], np.cumsum(w[:, 5:7].max(axis=1))])
        idx = np.searchsorted(w[:, 0], self.t_s, side="right")
        prev = np.concatenate([[0], idx[:-1]])
        return sat[idx] > sat[prev]

    def _wheels_dict(self) -> dict:
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        speed = np.abs(w[:, 1:3]).max(axis=0) if len(w) else np.zeros(2)
        frac = self.wheel_saturated_fraction
        return {
            "speed_max": float(self.wheel_speed_max_radps),
            "max_abs_speed": speed.tolist(),
            "saturated_fraction": frac.tolist(),
            "saturated": bool(frac.max() > 0),
        }

    def to_dict(self) -> dict:
        """The psp-sim/1 document."""
        return {
            "format": SIM_FORMAT,
            "mass": self.mass_kg,
            "samples": {
                "t": self.t_s.tolist(),
                "com": self.com_W.tolist(),
                "com_velocity": self.com_velocity_W.tolist(),
                "torso_rpy": self.torso_rpy.tolist(),
                "contact_forces": {f: self.contact_forces_W[f].tolist() for f in SIDES},
                "friction_ratio": np.asarray(self.friction_ratio).tolist(),
                "friction_ratio_loaded": np.asarray(self.friction_ratio_loaded).tolist(),
                "wheel_speed": np.asarray(self.wheel_speed_radps).tolist(),
                "wheel_saturated": self.wheel_saturated.tolist(),
            },
            "wheels": self._wheels_dict(),
            "touchdowns": [
                {
                    "step": int(td.step),
                    "foot": td.foot,
                    "t": float(td.t_s),
                    "planned": np.asarray(td.planned_W).tolist(),
                    "actual": np.asarray(td.actual_W).tolist(),
                    "plan_foothold": None if td.plan_W is None else np.asarray(td.plan_W).tolist(),
                    "replaced": bool(td.replaced),
                }
                for td in self.touchdowns
            ],
            "pushes": [p.to_dict() for p in self.pushes],
            "first_stage": {
                name: self.first_stage[::5, j].tolist()
                for j, name in enumerate(
                    ("t", "step", "sigma", "omega", "tau_y", "tracking", "tau_x")
                )
            },
            "recovery_events": json.loads(json.dumps(list(self.recovery_events), default=_plain)),
            "fell": bool(self.fell),
            "sim_seconds": float(self.sim_seconds),
            "wall_seconds": float(self.wall_seconds),
        }

    def write_json(self, path) -> Path:
        """Write psp-sim/1 atomically, standard JSON (:func:`psp_opt.files.write_json`)."""
        return write_json(path, self.to_dict())

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_seconds / max(self.wall_seconds, 1e-9)


class PushSource(LeafSystem):
    """Outputs the active pushes as ``ExternallyAppliedSpatialForce`` on the torso's CoM."""

    def __init__(self, plant, pushes):
        super().__init__()
        self._pushes = tuple(pushes)
        torso = plant.GetBodyByName("torso")
        self._body_index = torso.index()
        self._p_BoBcm_B = np.array([0.0, 0.0, TORSO_COM_Z_M])
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
        )

    def _calc(self, context, output):
        t = context.get_time()
        force = np.zeros(3)
        for p in self._pushes:
            if p.t_s <= t < p.t_s + p.duration_s:
                force = force + np.asarray(p.force_W, float)
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._body_index
        f.p_BoBq_B = self._p_BoBcm_B
        f.F_Bq_W = SpatialForce(np.zeros(3), force)
        output.set_value([f])


def flat_terrain(size_m: float = 20.0) -> Terrain:
    """One large level block with its top at z = 0."""
    return Terrain((box_block((size_m / 4, 0.0), size_m, size_m, 0.0),), kind="flat")


def add_biped(plant, robot: RobotDescription | None = None):
    """Parse the biped generated for ``robot`` into ``plant``; returns its model instance."""
    text = biped_urdf(robot) if robot is not None else biped_urdf()
    (instance,) = Parser(plant).AddModelsFromString(text, "urdf")
    return instance


def leg_ik(p_hip_W, R_WT: np.ndarray, p_foot_center_W) -> tuple[float, float, float]:
    """Hip roll, hip pitch (rad) and leg length (m) putting the foot centre at a point.

    The foot in the hip frame is ``Rx(roll) Ry(pitch) (0, 0, -L)``.
    """
    d = R_WT.T @ (np.asarray(p_foot_center_W) - np.asarray(p_hip_W))
    L = float(np.linalg.norm(d))
    pitch = math.asin(float(np.clip(-d[0] / L, -1, 1)))
    roll = math.atan2(float(d[1]), float(-d[2]))
    return roll, pitch, L


def pose_biped(
    plant, plant_context, com_W, heading_rad: float, feet_W: dict, robot, iterations: int = 6
) -> None:
    """Set ``plant_context``'s positions: upright torso along ``heading_rad``, CoM at ``com_W``
    (3,) (m), foot centres at ``feet_W`` ({"left", "right"} -> (3,)) (m).

    Alternates leg IK for the torso pose and a shift of the torso by the remaining CoM error,
    ``iterations`` times.
    """
    R_WT = RotationMatrix.MakeZRotation(heading_rad)
    torso = plant.GetBodyByName("torso")
    half_w = 0.5 * robot.hip_width_m
    com_W = np.asarray(com_W, float)
    p_torso = com_W.copy()
    for _ in range(iterations):
        plant.SetFreeBodyPose(plant_context, torso, RigidTransform(R_WT, p_torso))
        for foot in SIDES:
            y = half_w if foot == "left" else -half_w
            p_hip = p_torso + R_WT.matrix() @ np.array([0.0, y, 0.0])
            roll, pitch, L = leg_ik(p_hip, R_WT.matrix(), feet_W[foot])
            L = float(np.clip(L, robot.leg_length_min_m, robot.leg_length_max_m))
            plant.GetJointByName(f"{foot}_hip_roll").set_angle(plant_context, roll)
            plant.GetJointByName(f"{foot}_hip_pitch").set_angle(plant_context, pitch)
            plant.GetJointByName(f"{foot}_leg_length").set_translation(plant_context, L)
        p_torso = p_torso + (com_W - plant.CalcCenterOfMassPositionInWorld(plant_context))


def set_initial_state(plant, plant_context, reference: SampledReference, robot) -> None:
    """Upright torso with the CoM at the reference's, stance feet on their contact points.

    The CoM velocity equals the reference's (base velocity set so, legs solved so that the
    stance feet do not move; swing legs move with the torso).
    """
    ref = reference.sample(0.0)
    feet = {}
    for foot in SIDES:
        p = reference.initial_foot_W(foot) + np.array([0.0, 0.0, FOOT_RADIUS_M])
        feet[foot] = p
    pose_biped(plant, plant_context, ref.com_W, ref.heading_rad, feet, robot, iterations=8)
    # Velocities: base translates with the reference CoM velocity; stance legs keep feet still.
    from pydrake.multibody.tree import JacobianWrtVariable

    nv = plant.num_velocities()
    W = plant.world_frame()
    v = np.zeros(nv)
    v[3:6] = ref.com_velocity_W
    stance = [f for f in SIDES if reference.planned_in_contact(f, 0.0)]
    for _ in range(3):
        plant.SetVelocities(plant_context, v)
        for foot in stance:
            body = plant.GetBodyByName(f"{foot}_shin")
            J = plant.CalcJacobianTranslationalVelocity(
                plant_context, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3), W, W
            )
            cols = [
                plant.GetJointByName(f"{foot}_{j}").velocity_start()
                for j in ("hip_roll", "hip_pitch", "leg_length")
            ]
            rest = [i for i in range(nv) if i not in cols]
            v[cols] = np.linalg.solve(J[:, cols], -J[:, rest] @ v[rest])
        plant.SetVelocities(plant_context, v)
        J_com = plant.CalcJacobianCenterOfMassTranslationalVelocity(
            plant_context, JacobianWrtVariable.kV, W, W
        )
        v[3:6] += ref.com_velocity_W - J_com @ v


def draw_reference(meshcat, reference: SampledReference, prefix: str = "/reference") -> None:
    """Draw the reference CoM path (line) and the planned footholds (spheres) in meshcat."""
    from pydrake.geometry import Rgba, Sphere

    meshcat.SetLine(f"{prefix}/com", np.asarray(reference.com_W).T, 2.0, Rgba(0.1, 0.7, 0.2, 1))
    for k, iv in enumerate(reference.intervals):
        path = f"{prefix}/footholds/{k}"
        color = Rgba(0.9, 0.2, 0.2, 0.8) if iv.foot == "right" else Rgba(0.2, 0.2, 0.9, 0.8)
        meshcat.SetObject(path, Sphere(0.025), color)
        meshcat.SetTransform(path, RigidTransform(np.asarray(iv.foothold_W, float)))
    frame_camera(meshcat, np.asarray(reference.com_W))


def frame_camera(meshcat, points_W: np.ndarray) -> None:
    """Point meshcat's camera at the middle of ``points_W`` (N, 3) from behind-left, above.

    The camera sits back far enough to see the whole path (the pose is part of the scene, so
    StaticHtml replays open framed too).
    """
    lo, hi = points_W.min(axis=0), points_W.max(axis=0)
    target = 0.5 * (lo + hi)
    target[2] = lo[2] - 0.5
    span = max(float(np.max(hi[:2] - lo[:2])), 2.0)
    camera = target + np.array([-0.35 * span, -0.9 * span, 0.6 * span])
    meshcat.SetCameraPose(camera, target)


@dataclass
class BuiltDiagram:
    """Handles into a built simulation diagram."""

    diagram: object
    plant: object
    scene_graph: object
    controller: WholeBodyController
    visualizer: object | None


def build_diagram(
    reference: SampledReference,
    terrain: Terrain | None = None,
    pushes=(),
    config: SimulationConfig | None = None,
    meshcat=None,
    robust=None,
) -> BuiltDiagram:
    """Plant + scene graph + biped + terrain + controller + pushes (+ meshcat).

    ``robust``: the :class:`psp_opt.sim.robust.RobustLayer` (the robust controller) of the
    whole-body controller, or None (plan tracking).
    """
    config = config or SimulationConfig()
    robot = reference.robot
    terrain = terrain if terrain is not None else flat_terrain()
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(
        time_step=config.time_step_s, contact_model="point", discrete_contact_approximation="sap"
    )
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    add_biped(plant, robot)
    register_terrain(plant, terrain, robot)
    plant.Finalize()
    controller = builder.AddSystem(
        WholeBodyController(plant, reference, terrain, config.gains, robust)
    )
    builder.Connect(plant.get_state_output_port(), controller.get_input_port(0))
    builder.Connect(plant.get_contact_results_output_port(), controller.get_input_port(1))
    builder.Connect(controller.get_output_port(0), plant.get_actuation_input_port())
    push = builder.AddSystem(PushSource(plant, pushes))
    builder.Connect(push.get_output_port(0), plant.get_applied_spatial_force_input_port())
    visualizer = None
    if meshcat is not None:
        params = MeshcatVisualizerParams()
        params.role = Role.kIllustration
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    diagram = builder.Build()
    return BuiltDiagram(diagram, plant, scene_graph, controller, visualizer)


def simulate(
    reference: SampledReference,
    terrain: Terrain | None = None,
    pushes=(),
    config: SimulationConfig | None = None,
    meshcat=None,
    record_html: str | Path | None = None,
    robust=None,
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

    Returns:
        The :class:`SimulationResult`; the run stops early at a fall.
    """
    config = config or SimulationConfig()
    if record_html is not None and meshcat is None:
        from pydrake.geometry import Meshcat, MeshcatParams

        params = MeshcatParams()
        params.port = 0
        meshcat = Meshcat(params)
    built = build_diagram(reference, terrain, pushes, config, meshcat, robust)
    if meshcat is not None:
        draw_reference(meshcat, reference)
    plant, controller = built.plant, built.controller
    simulator = Simulator(built.diagram)
    root = simulator.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    set_initial_state(plant, plant_ctx, reference, reference.robot)
    simulator.set_target_realtime_rate(config.realtime_rate)
    simulator.Initialize()
    duration = _duration(reference, config)
    if built.visualizer is not None:
        built.visualizer.StartRecording()
    wall0 = time.perf_counter()
    log, fell = _run_and_log(simulator, built, config, duration)
    wall = time.perf_counter() - wall0
    if built.visualizer is not None:
        built.visualizer.StopRecording()
        built.visualizer.PublishRecording()
        if record_html is not None:
            write_text(record_html, meshcat.StaticHtml())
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
        wheel_ticks=np.array(stats.wheels, dtype=float).reshape(-1, 7),
        wheel_speed_max_radps=float(reference.robot.flywheel_speed_max_radps),
        recovery_events=tuple(dict(e) for e in robust.events) if robust is not None else (),
    )


def _duration(reference: SampledReference, config: SimulationConfig) -> float:
    """Simulated time (s): ``config.duration_s``, or the reference's plus ``settle_s``."""
    duration = config.duration_s
    if duration is None:
        duration = reference.duration_s + config.settle_s
    if duration <= 0:
        raise InvalidParameterError(f"simulation duration must be > 0, got {duration}")
    return duration


def _run_and_log(simulator, built: BuiltDiagram, config: SimulationConfig, duration: float):
    """Advance to ``duration`` logging every ``log_period_s``; stop at a fall.

    Returns ``(log, fell)``: ``log`` maps ``t``, ``com``, ``vcom``, ``rpy``, ``left``,
    ``right`` (contact forces), ``ratio``, ``loaded`` (friction ratios) and ``wheel`` (wheel
    speeds) to per-sample lists.
    """
    plant, controller = built.plant, built.controller
    root = simulator.get_mutable_context()
    plant_ctx = plant.GetMyMutableContextFromRoot(root)
    ctrl_ctx = controller.GetMyContextFromRoot(root)
    feet_bodies = {f: plant.GetBodyByName(f"{f}_shin") for f in SIDES}
    wheel_v = [plant.GetJointByName(n).velocity_start() for n in WHEELS]
    loaded_n = LOADED_CONTACT_FRACTION * float(plant.CalcTotalMass(plant_ctx)) * 9.81
    controller.stats.loaded_normal_n = loaded_n
    log = {k: [] for k in ("t", "com", "vcom", "rpy", *SIDES, "ratio", "loaded", "wheel")}
    n_log = int(math.floor(duration / config.log_period_s + 1e-9))
    for k in range(n_log + 1):
        t = k * config.log_period_s
        if t > root.get_time():
            simulator.AdvanceTo(t)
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
        log["wheel"].append(plant.GetVelocities(plant_ctx)[wheel_v])
        for f in SIDES:
            log[f].append(forces[f])
        mem = controller.memory(ctrl_ctx)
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
            return log, True
    return log, False
