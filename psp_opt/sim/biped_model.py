"""The point-foot biped with three reaction wheels, generated as URDF from a RobotDescription.

The model is the prismatic inverted pendulum with a flywheel made physical:

* ``torso`` -- the floating base, carrying most of the mass; its frame origin is the hip centre.
* per leg (``left`` at +y, ``right`` at -y, ``hip_width_m`` apart):
  ``{side}_hip_roll`` (revolute about torso x) -> ``{side}_hip_pitch`` (revolute about y) ->
  ``{side}_leg_length`` (prismatic along the thigh's -z; the joint position *is* the hip-to-foot
  distance in metres, limited to ``[leg_length_min_m, leg_length_max_m]``) -> ``{side}_shin``
  whose frame origin is the centre of the foot sphere.
* ``pitch_wheel`` (continuous joint about torso y) and ``roll_wheel`` (about torso x): the flywheel
  of the paper, effort-limited to ``flywheel_torque_max_nm``, with the rotor inertia
  ``flywheel_inertia_kgm2`` about its axis (a thin ring: half of it about a diameter) and the
  joint velocity limit ``flywheel_speed_max_radps`` (Drake does not enforce velocity limits in
  the dynamics; the whole-body QP does, :mod:`psp_opt.sim.controller`).
* ``yaw_wheel`` (about torso z), the same ring with the same limits: not in the reduced model,
  which has no yaw. Point feet have no torsional friction and the hips no yaw joint, so
  without it only the feet's horizontal forces (coupled to the CoM's motion) resist the swing
  leg's yaw reaction; in long recovery swings the torso yawed past 1 rad and fell.

Only the feet collide (spheres of radius :data:`FOOT_RADIUS_M`); the torso and legs are visual.
The total mass equals ``RobotDescription.mass_kg`` exactly (the torso takes the remainder).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription

FOOT_RADIUS_M = 0.02
"""Radius of the collision sphere of each point foot (m)."""

SIDES = ("left", "right")
"""Leg names; ``left`` is at +y of the torso."""

MODEL_DIR = Path(__file__).resolve().parents[2] / "models" / "psp_biped"
"""Directory of the checked-in model (``psp_biped.urdf``, ``package.xml``)."""

URDF_PATH = MODEL_DIR / "psp_biped.urdf"
"""The checked-in URDF, equal to ``biped_urdf(DEFAULT_ROBOT)``."""


@dataclass(frozen=True)
class BipedMassBudget:
    """How the total mass is split between links (kg) and the wheel geometry (m).

    Attributes:
        hip_kg: each hip-roll link.
        thigh_kg: each hip-pitch link (the upper leg, hip to mid-leg).
        shin_kg: each prismatic link (lower leg ending in the foot).
        wheel_kg: each reaction wheel (a thin ring).
        wheel_radius_m: ring radius of each wheel (drawn; the wheel's inertia is the robot's
            ``flywheel_inertia_kgm2``, equal to ``wheel_kg wheel_radius_m^2`` by default).
        thigh_length_m: length of the upper-leg cylinder (below the hip).
        shin_length_m: length of the lower-leg cylinder (above the foot).
    """

    hip_kg: float = 0.3
    thigh_kg: float = 1.2
    shin_kg: float = 0.4
    wheel_kg: float = 1.0
    wheel_radius_m: float = 0.25
    thigh_length_m: float = 0.45
    shin_length_m: float = 0.5

    def torso_kg(self, total_kg: float) -> float:
        """Torso mass (kg) so that the whole robot weighs ``total_kg``."""
        rest = 2 * (self.hip_kg + self.thigh_kg + self.shin_kg) + 3 * self.wheel_kg
        torso = total_kg - rest
        if torso <= 0.5 * total_kg:
            raise InvalidParameterError(
                f"robot mass {total_kg} kg too small for the limb masses ({rest} kg)"
            )
        return torso


DEFAULT_BUDGET = BipedMassBudget()

TORSO_SIZE_M = (0.25, 0.3, 0.4)
"""Torso box size (x, y, z) (m); its centre is TORSO_COM_Z_M above the hip centre."""

TORSO_COM_Z_M = 0.1
"""Height of the torso's centre of mass above the hip centre (m)."""

HIP_EFFORT_NM = 250.0
LEG_EFFORT_N = 1500.0
HIP_VELOCITY_RADPS = 20.0
LEG_VELOCITY_MPS = 5.0


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (m / 12 * (sy**2 + sz**2), m / 12 * (sx**2 + sz**2), m / 12 * (sx**2 + sy**2))


def _rod_inertia(m: float, length: float, r: float = 0.03) -> tuple[float, float, float]:
    # solid cylinder along z
    ixx = m / 12 * (3 * r**2 + length**2)
    return (ixx, ixx, 0.5 * m * r**2)


def _inertial(m: float, xyz, ixyz) -> str:
    x, y, z = xyz
    ixx, iyy, izz = ixyz
    return (
        f"    <inertial>\n"
        f'      <origin xyz="{x:.6g} {y:.6g} {z:.6g}" rpy="0 0 0"/>\n'
        f'      <mass value="{m:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" '
        f'iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n'
        f"    </inertial>\n"
    )


def _visual(geometry: str, xyz=(0, 0, 0), rpy=(0, 0, 0), rgba="0.6 0.6 0.6 1") -> str:
    return (
        f"    <visual>\n"
        f'      <origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}" '
        f'rpy="{rpy[0]:.6g} {rpy[1]:.6g} {rpy[2]:.6g}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material><color rgba="{rgba}"/></material>\n'
        f"    </visual>\n"
    )


def _transmission(joint: str) -> str:
    return (
        f'  <transmission name="{joint}_transmission" type="SimpleTransmission">\n'
        f'    <joint name="{joint}"/>\n'
        f'    <actuator name="{joint}_motor"/>\n'
        f"  </transmission>\n"
    )


def biped_urdf(
    robot: RobotDescription = DEFAULT_ROBOT,
    budget: BipedMassBudget = DEFAULT_BUDGET,
    com_offset_m=(0.0, 0.0, 0.0),
) -> str:
    """URDF text of the biped for ``robot``.

    Args:
        robot: total mass, leg-length range, hip width, friction, flywheel torque and speed
            limits and the flywheel inertia.
        budget: limb masses and sizes.
        com_offset_m: (x, y, z) shift of the whole robot's CoM in the torso frame (m), made
            by moving the torso's CoM by ``com_offset_m mass_kg / torso mass`` (the world of
            a CoM-offset error, :mod:`psp_opt.sim.world_model`).

    Returns:
        The URDF document (str). ``biped_urdf()`` equals the checked-in
        ``models/psp_biped/psp_biped.urdf``.
    """
    m_torso = budget.torso_kg(robot.mass_kg)
    shift = np.asarray(com_offset_m, float).reshape(3) * robot.mass_kg / m_torso
    mu = robot.friction_coefficient
    out = ['<?xml version="1.0"?>\n']
    out.append(
        "<!-- Generated by psp_opt.sim.biped_model.biped_urdf(); do not edit by hand.\n"
        f"     mass {robot.mass_kg:g} kg, leg length {robot.leg_length_min_m:g}.."
        f"{robot.leg_length_max_m:g} m, hip width {robot.hip_width_m:g} m,\n"
        f"     wheel torque {robot.flywheel_torque_max_nm:g} N m, wheel inertia "
        f"{robot.flywheel_inertia_kgm2:g} kg m^2, wheel speed {robot.flywheel_speed_max_radps:g} "
        f"rad/s, mu {mu:g}. -->\n"
    )
    out.append('<robot name="psp_biped">\n')
    sx, sy, sz = TORSO_SIZE_M
    out.append('  <link name="torso">\n')
    torso_com = shift + np.array([0.0, 0.0, TORSO_COM_Z_M])
    out.append(_inertial(m_torso, torso_com, _box_inertia(m_torso, sx, sy, sz)))
    out.append(
        _visual(f'<box size="{sx:g} {sy:g} {sz:g}"/>', (0, 0, TORSO_COM_Z_M), rgba="0.2 0.4 0.8 1")
    )
    out.append("  </link>\n")
    out += _wheels(robot, budget)
    for side in SIDES:
        out += _leg(robot, budget, side)
    out.append("</robot>\n")
    return "".join(out)


def _joint(name, kind, parent, child, xyz, axis, limit) -> list[str]:
    return [
        f'  <joint name="{name}" type="{kind}">\n',
        f'    <parent link="{parent}"/>\n',
        f'    <child link="{child}"/>\n',
        f'    <origin xyz="{xyz}" rpy="0 0 0"/>\n',
        f'    <axis xyz="{axis}"/>\n',
        f"    <limit {limit}/>\n",
        "  </joint>\n",
        _transmission(name),
    ]


def _wheels(robot: RobotDescription, budget: BipedMassBudget) -> list[str]:
    """The three reaction wheels (pitch, roll, yaw): thin rings of ``flywheel_inertia_kgm2``
    about their axis (half of it about a diameter), effort and velocity limits from ``robot``."""
    r_w = budget.wheel_radius_m
    i_axis = robot.flywheel_inertia_kgm2
    i_diam = 0.5 * i_axis
    limit = (
        f'effort="{robot.flywheel_torque_max_nm:g}" velocity="{robot.flywheel_speed_max_radps:g}"'
    )
    out = []
    for name, k, rpy in (  # k: the spin axis (x 0, y 1, z 2) of the torso frame
        ("pitch_wheel", 1, (np.pi / 2, 0, 0)),
        ("roll_wheel", 0, (0, np.pi / 2, 0)),
        ("yaw_wheel", 2, (0, 0, 0)),
    ):
        axis = " ".join("1" if j == k else "0" for j in range(3))
        ixyz = tuple(i_axis if j == k else i_diam for j in range(3))
        out.append(f'  <link name="{name}">\n')
        out.append(_inertial(budget.wheel_kg, (0, 0, 0), ixyz))
        out.append(
            _visual(f'<cylinder radius="{r_w:g}" length="0.02"/>', rpy=rpy, rgba="0.9 0.6 0.1 0.6")
        )
        out.append("  </link>\n")
        out += _joint(name, "continuous", "torso", name, f"0 0 {TORSO_COM_Z_M:g}", axis, limit)
    return out


def _leg(robot: RobotDescription, budget: BipedMassBudget, side: str) -> list[str]:
    """Hip, thigh and shin (with the foot sphere) of one leg, and their three joints."""
    mu = robot.friction_coefficient
    y = 0.5 * robot.hip_width_m * (1 if side == "left" else -1)
    hip = f'effort="{HIP_EFFORT_NM:g}" velocity="{HIP_VELOCITY_RADPS:g}"'
    out = [f'  <link name="{side}_hip">\n']
    out.append(_inertial(budget.hip_kg, (0, 0, 0), _box_inertia(budget.hip_kg, 0.08, 0.06, 0.06)))
    out.append(_visual('<box size="0.08 0.06 0.06"/>', rgba="0.3 0.3 0.3 1"))
    out.append("  </link>\n")
    out += _joint(
        f"{side}_hip_roll", "revolute", "torso", f"{side}_hip", f"0 {y:g} 0", "1 0 0",
        f'lower="-0.6" upper="0.6" {hip}',
    )  # fmt: skip
    lt = budget.thigh_length_m
    out.append(f'  <link name="{side}_thigh">\n')
    out.append(_inertial(budget.thigh_kg, (0, 0, -lt / 2), _rod_inertia(budget.thigh_kg, lt)))
    out.append(
        _visual(f'<cylinder radius="0.03" length="{lt:g}"/>', (0, 0, -lt / 2), rgba="0.3 0.3 0.3 1")
    )
    out.append("  </link>\n")
    out += _joint(
        f"{side}_hip_pitch", "revolute", f"{side}_hip", f"{side}_thigh", "0 0 0", "0 1 0",
        f'lower="-1.2" upper="1.2" {hip}',
    )  # fmt: skip
    ls = budget.shin_length_m
    out.append(f'  <link name="{side}_shin">\n')
    out.append(_inertial(budget.shin_kg, (0, 0, ls / 2), _rod_inertia(budget.shin_kg, ls, 0.02)))
    out.append(
        _visual(f'<cylinder radius="0.02" length="{ls:g}"/>', (0, 0, ls / 2), rgba="0.7 0.7 0.7 1")
    )
    out.append(_visual(f'<sphere radius="{FOOT_RADIUS_M:g}"/>', rgba="0.1 0.1 0.1 1"))
    out.append("    <collision>\n")
    out.append(f'      <geometry><sphere radius="{FOOT_RADIUS_M:g}"/></geometry>\n')
    out.append("      <drake:proximity_properties>\n")
    out.append(f'        <drake:mu_dynamic value="{mu:g}"/>\n')
    out.append(f'        <drake:mu_static value="{mu:g}"/>\n')
    out.append("      </drake:proximity_properties>\n")
    out.append("    </collision>\n")
    out.append("  </link>\n")
    lmin, lmax = robot.leg_length_min_m, robot.leg_length_max_m
    out += _joint(
        f"{side}_leg_length", "prismatic", f"{side}_thigh", f"{side}_shin", "0 0 0", "0 0 -1",
        f'lower="{lmin:g}" upper="{lmax:g}" effort="{LEG_EFFORT_N:g}" '
        f'velocity="{LEG_VELOCITY_MPS:g}"',
    )  # fmt: skip
    return out


def write_default_model(directory: Path = MODEL_DIR) -> Path:
    """Write ``psp_biped.urdf`` for :data:`DEFAULT_ROBOT` into ``directory``; return its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "psp_biped.urdf"
    path.write_text(biped_urdf())
    return path
