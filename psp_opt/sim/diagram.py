"""The simulation diagram: plant, scene graph, biped, terrain, controller, pushes, meshcat.

``MultibodyPlant`` (point contact, SAP, 1 ms) + ``SceneGraph``, the biped and the terrain
blocks, the :class:`~psp_opt.sim.controller.WholeBodyController`, a :class:`PushSource`
applying force pulses to the torso, and optionally a ``MeshcatVisualizer``.

The simulated plant is the *world* (the true robot and terrain of a
:class:`~psp_opt.control.world.WorldErrors`); the controller computes with its own plant of
the nominal robot, and, with estimation errors, is told the state through a
:class:`~psp_opt.sim.world_model.StateEstimator` (:mod:`psp_opt.sim.world_model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from psp_opt.control.world import WorldErrors
from psp_opt.robot import RobotDescription
from psp_opt.sim.biped_model import TORSO_COM_Z_M, biped_urdf
from psp_opt.sim.controller import ControllerGains, WholeBodyController
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.terrain_geometry import register_terrain
from psp_opt.sim.world_model import (
    StateEstimator,
    add_world_biped,
    controller_plant,
    world_robot,
    world_terrain,
)
from psp_opt.terrain.blocks import Terrain, box_block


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


@dataclass
class BuiltDiagram:
    """Handles into a built simulation diagram.

    ``plant`` is the world's (simulated) plant, ``controller_plant`` the controller's model,
    ``terrain`` the world's terrain, ``estimator`` the :class:`StateEstimator` or None.
    """

    diagram: object
    plant: object
    scene_graph: object
    controller: WholeBodyController
    visualizer: object | None
    controller_plant: object = None
    terrain: Terrain | None = None
    estimator: StateEstimator | None = None


def build_diagram(
    reference: SampledReference,
    terrain: Terrain | None = None,
    pushes=(),
    config: SimulationConfig | None = None,
    meshcat=None,
    robust=None,
    world: WorldErrors | None = None,
) -> BuiltDiagram:
    """Plant + scene graph + biped + terrain + controller + pushes (+ meshcat).

    ``terrain`` is the controller's (the plan's, perceived); ``world`` how the simulated
    world differs from the controller's model (None: not at all): the simulated plant is
    built from the true robot and terrain, the controller's from ``reference.robot``.
    ``robust``: the :class:`psp_opt.sim.robust.RobustLayer` (the robust controller) of the
    whole-body controller, or None (plan tracking).
    """
    config = config or SimulationConfig()
    robot = reference.robot
    terrain = terrain if terrain is not None else flat_terrain()
    true_terrain = world_terrain(terrain, world)
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(
        time_step=config.time_step_s, contact_model="point", discrete_contact_approximation="sap"
    )
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    add_world_biped(plant, robot, world)
    register_terrain(plant, true_terrain, world_robot(robot, world))
    plant.Finalize()
    model = controller_plant(robot)
    controller = builder.AddSystem(
        WholeBodyController(plant, reference, terrain, config.gains, robust, model_plant=model)
    )
    state = plant.get_state_output_port()
    estimator = None
    if world is not None and world.estimation_errors:
        estimator = builder.AddSystem(StateEstimator(plant, world, config.time_step_s))
        builder.Connect(state, estimator.get_input_port(0))
        state = estimator.get_output_port(0)
    builder.Connect(state, controller.get_input_port(0))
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
    return BuiltDiagram(
        diagram, plant, scene_graph, controller, visualizer, model, true_terrain, estimator
    )
