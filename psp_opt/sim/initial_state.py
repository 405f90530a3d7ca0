"""The biped's initial pose and velocity: leg IK, CoM placement, stance feet kept still."""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from psp_opt.planning.automaton import Stance
from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.reference import SampledReference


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
            y = half_w if foot == Stance.LEFT else -half_w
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
