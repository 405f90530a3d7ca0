"""What the whole-body controller reads from and writes to the plant, without a QP: the
reaction-wheel joints and their motor torques, the contact forces on the feet, the friction
ratio of their loaded contacts, the torso's attitude, the check that the controller's
model plant has the simulated plant's layout, and the actuated joints the simulator logs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from psp_opt.errors import InvalidParameterError
from psp_opt.sim.biped_model import SIDES

WHEELS = ("pitch_wheel", "roll_wheel")
"""The reaction-wheel joints (about the torso's y and x axes); their motors are ``{name}_motor``.
They are the paper's flywheel: the plan's flywheel torque is theirs."""

YAW_WHEEL = "yaw_wheel"
"""The reaction wheel about the torso's z axis (motor ``yaw_wheel_motor``). Not part of the
reduced model, which has no yaw: it holds the heading the reduced model assumes, against the
yaw reaction of the swing leg, which the point feet (no torsional friction) and the hips (no
yaw joint) cannot resist."""


@dataclass(frozen=True)
class ActuatedJoint:
    """One actuated joint of the plant and where it sits in the plant's vectors.

    Attributes:
        name: the joint's name (``left_hip_roll``, ``pitch_wheel``, ...).
        kind: ``"revolute"`` (position in rad, torque in N m) or ``"prismatic"`` (m, N).
        q_index, v_index: its position and velocity in ``plant.GetPositions`` /
            ``GetVelocities``.
        u_index: its actuator's entry in the actuation vector.
    """

    name: str
    kind: str
    q_index: int
    v_index: int
    u_index: int


def actuated_joints(plant) -> tuple[ActuatedJoint, ...]:
    """The plant's one-degree-of-freedom actuated joints, in actuation-vector order (the
    biped's: the pitch, roll and yaw wheels, then each leg's hip roll, hip pitch and leg length)."""
    out = []
    for i in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(i)
        joint = actuator.joint()
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise InvalidParameterError(f"actuated joint {joint.name()!r} is not 1-dof")
        kind = joint.type_name()
        if kind not in ("revolute", "prismatic"):
            raise InvalidParameterError(f"actuated joint {joint.name()!r} is {kind}")
        out.append(
            ActuatedJoint(
                joint.name(),
                kind,
                joint.position_start(),
                joint.velocity_start(),
                actuator.input_start(),
            )
        )
    return tuple(sorted(out, key=lambda j: j.u_index))


def wheel_motor_torques(R_WT: np.ndarray, flywheel_torque_W: np.ndarray) -> np.ndarray:
    """Motor torques (2,) of the (pitch, roll) wheels that exert ``flywheel_torque_W`` (3,)
    on the torso (the torque of the wheels on the body: psp-plan/1's ``flywheel_torque``).

    ``R_WT`` (3, 3) is the torso's orientation; the pitch wheel spins about its y axis, the
    roll wheel about its x axis. A motor torque ``u`` about a wheel's axis ``a`` acts ``+u a``
    on the wheel and ``-u a`` on the torso, so ``u = -a . flywheel_torque_W``; the part of
    the torque along the torso's z axis, which no wheel makes, is dropped.
    """
    R = np.asarray(R_WT, float)
    tau = np.asarray(flywheel_torque_W, float)
    return np.array([-(R[:, 1] @ tau), -(R[:, 0] @ tau)])


def foot_contact_forces_W(plant, contact_results, foot_bodies: dict) -> dict:
    """Net contact force (3,) on each foot body, world frame (N), from ``ContactResults``.

    ``PointPairContactInfo.contact_force()`` acts on body B; it is negated when the foot is A.
    """
    out = {foot: np.zeros(3) for foot in foot_bodies}
    index_to_foot = {body.index(): foot for foot, body in foot_bodies.items()}
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyB_index() in index_to_foot:
            out[index_to_foot[info.bodyB_index()]] += info.contact_force()
        elif info.bodyA_index() in index_to_foot:
            out[index_to_foot[info.bodyA_index()]] -= info.contact_force()
    return out


def loaded_friction_ratio(contact_results, foot_bodies: dict, min_normal_n: float) -> float:
    """Largest ``|f_t| / f_n`` over the feet's point contacts with ``f_n >= min_normal_n``."""
    feet = {body.index() for body in foot_bodies.values()}
    out = 0.0
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if info.bodyA_index() not in feet and info.bodyB_index() not in feet:
            continue
        f = np.asarray(info.contact_force())
        n = np.asarray(info.point_pair().nhat_BA_W)
        fn = abs(float(f @ n))
        if fn >= min_normal_n:
            out = max(out, float(np.linalg.norm(f - (f @ n) * n)) / fn)
    return out


def check_same_layout(plant, model_plant) -> None:
    """Raise unless ``model_plant`` has ``plant``'s state size, actuators and robot bodies
    (same names at the same indices)."""
    sizes = [
        (p.num_positions(), p.num_velocities(), p.num_actuators()) for p in (plant, model_plant)
    ]
    names = ("torso", *WHEELS, YAW_WHEEL, *(f"{s}_shin" for s in SIDES))
    index = [[p.GetBodyByName(n).index() for n in names] for p in (plant, model_plant)]
    if sizes[0] != sizes[1] or index[0] != index[1]:
        raise InvalidParameterError(
            f"the controller's plant (sizes {sizes[1]}, bodies {index[1]}) does not match the "
            f"simulated plant's (sizes {sizes[0]}, bodies {index[0]})"
        )


def torso_rpy(plant, plant_context) -> np.ndarray:
    """Torso roll, pitch, yaw (3,) (rad)."""
    X_WT: RigidTransform = plant.EvalBodyPoseInWorld(plant_context, plant.GetBodyByName("torso"))
    return RollPitchYaw(X_WT.rotation()).vector()
