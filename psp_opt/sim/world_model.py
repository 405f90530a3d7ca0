"""The Drake world and the controller's model of it, as separate objects.

A :class:`~psp_opt.control.world.WorldErrors` (the reduced-order loop's, reused) says how the
simulated world differs from what the controller believes:

* the **world's plant** (:func:`add_world_biped`, :func:`world_robot`) is the biped of the
  *true* robot: its torso carries the unmodelled payload (``mass_fraction``: the torso's mass
  grows by ``mass_kg u``, its box inertia in proportion), its CoM is moved so that the whole
  robot's CoM lies ``com_offset_m`` (torso frame) from the model's, and its feet and the
  true terrain's blocks have the true friction coefficient (both the same, so Drake's
  combined coefficient ``2 mu1 mu2 / (mu1 + mu2)`` is that value);
* the **controller's plant** (:func:`controller_plant`) is a separate, plain (continuous,
  geometry-free) MultibodyPlant of the nominal robot: the whole-body QP's mass matrix, bias,
  gravity, Jacobians and CoM come from it, the plan and the DP policies from the nominal
  robot as before;
* the **state the controller is told** (:class:`StateEstimator`) is the world's, delayed by
  ``latency_s`` (rounded to the plant's time step) and with zero-mean Gaussian noise of
  ``com_position_noise_m`` / ``com_velocity_noise_mps`` on the floating base's translation
  and translational velocity, which moves the estimated CoM by exactly that much. The
  noise is drawn per plant step from ``(seed, step index)``: a run is reproducible. Contact
  results reach the controller undelayed and noise-free;
* the **terrain**: the controller and the reference keep the plan's (perceived) terrain,
  the world simulates ``WorldErrors.terrain`` (same block layout). The robot starts with
  its stance foot on the true ground (:func:`start_on_true_ground`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem

from psp_opt.control.world import WorldErrors
from psp_opt.errors import InvalidParameterError
from psp_opt.robot import RobotDescription
from psp_opt.sim.biped_model import SIDES, biped_urdf
from psp_opt.terrain.blocks import Terrain


def world_robot(robot: RobotDescription, world: WorldErrors | None) -> RobotDescription:
    """The true robot of the world: ``robot`` with the payload's mass and the true friction."""
    if world is None:
        return robot
    mu = world.friction_coefficient
    return replace(
        robot,
        mass_kg=robot.mass_kg * (1.0 + world.mass_fraction),
        friction_coefficient=robot.friction_coefficient if mu is None else float(mu),
    )


def add_world_biped(plant, robot: RobotDescription, world: WorldErrors | None):
    """Parse the world's biped (:func:`world_robot`, CoM offset) into ``plant``; returns its
    model instance."""
    offset = (0.0, 0.0, 0.0) if world is None else world.com_offset_m
    text = biped_urdf(world_robot(robot, world), com_offset_m=offset)
    (instance,) = Parser(plant).AddModelsFromString(text, "urdf")
    return instance


def controller_plant(robot: RobotDescription):
    """A finalized continuous MultibodyPlant of the nominal ``robot`` alone (no terrain, no
    scene graph): the controller's model."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(biped_urdf(robot), "urdf")
    plant.Finalize()
    return plant


def world_terrain(terrain: Terrain, world: WorldErrors | None) -> Terrain:
    """The terrain the world simulates: ``world.terrain`` if given (it must have the
    controller's ``terrain``'s block layout), else ``terrain``."""
    if world is None or world.terrain is None:
        return terrain
    if len(world.terrain.blocks) != len(terrain.blocks):
        raise InvalidParameterError(
            f"the world terrain has {len(world.terrain.blocks)} blocks, the controller's "
            f"{len(terrain.blocks)}: they must have the same layout"
        )
    return world.terrain


def start_on_true_ground(plant, plant_context, reference, model: Terrain, true: Terrain) -> float:
    """Raise the posed robot by the true minus the perceived ground height under its initial
    stance foot, so that the foot starts on the world's ground; returns that shift (m)."""
    stance = [f for f in SIDES if reference.planned_in_contact(f, 0.0)]
    if model is true or not stance:
        return 0.0
    x, y = (float(c) for c in reference.initial_foot_W(stance[0])[:2])
    i = model.block_index_at(x, y)
    if i is None:
        return 0.0
    dz = true.blocks[i].height_at(x, y) - model.blocks[i].height_at(x, y)
    q = plant.GetPositions(plant_context).copy()
    torso = plant.GetBodyByName("torso")
    q[torso.floating_positions_start() + 6] += dz
    plant.SetPositions(plant_context, q)
    return float(dz)


class StateEstimator(LeafSystem):
    """The state the controller is told: the world's, delayed and noisy (module docstring).

    Ports: input ``state`` (the world plant's state), output ``estimate`` (same size).
    """

    def __init__(self, plant, world: WorldErrors, time_step_s: float):
        super().__init__()
        nq, nv = plant.num_positions(), plant.num_velocities()
        self._nx = nq + nv
        torso = plant.GetBodyByName("torso")
        p0 = torso.floating_positions_start() + 4
        v0 = nq + torso.floating_velocities_start_in_v() + 3
        self._p, self._v = slice(p0, p0 + 3), slice(v0, v0 + 3)
        self._world = world
        self._dt = float(time_step_s)
        self._n = int(round(world.latency_s / self._dt))
        self._input = self.DeclareVectorInputPort("state", self._nx)
        if self._n > 0:
            self._buffer = self.DeclareDiscreteState(self._n * self._nx)
            self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._shift)
            self.DeclareInitializationDiscreteUpdateEvent(self._fill)
        self.DeclareVectorOutputPort("estimate", BasicVector(self._nx), self._calc)

    @property
    def delay_s(self) -> float:
        """The latency applied (s): ``latency_s`` rounded to the plant's time step."""
        return self._n * self._dt

    def _fill(self, context, discrete_state):
        x = self._input.Eval(context)
        discrete_state.get_mutable_vector(0).SetFromVector(np.tile(x, self._n))

    def _shift(self, context, discrete_state):
        buf = context.get_discrete_state(0).get_value()
        x = self._input.Eval(context)
        discrete_state.get_mutable_vector(0).SetFromVector(np.concatenate([buf[self._nx :], x]))

    def _calc(self, context, output):
        if self._n > 0:
            x = context.get_discrete_state(0).get_value()[: self._nx].copy()
        else:
            x = np.array(self._input.Eval(context), dtype=float)
        w = self._world
        if w.com_position_noise_m > 0.0 or w.com_velocity_noise_mps > 0.0:
            k = int(round(context.get_time() / self._dt))
            rng = np.random.default_rng([w.seed, k])
            x[self._p] += rng.normal(0.0, w.com_position_noise_m, 3)
            x[self._v] += rng.normal(0.0, w.com_velocity_noise_mps, 3)
        output.SetFromVector(x)
