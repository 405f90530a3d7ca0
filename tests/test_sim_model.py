"""The generated biped URDF: checked-in file is current, Drake loads it, mass and limits match."""

import numpy as np
import pytest

from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.sim.biped_model import URDF_PATH, biped_urdf


def test_checked_in_urdf_equals_generated():
    """Needs no Drake: the URDF text is generated from the robot description alone."""
    assert URDF_PATH.read_text() == biped_urdf(DEFAULT_ROBOT)


def _drake():
    """Skip the calling test when Drake is not installed."""
    pytest.importorskip("pydrake")


def _load(text=None):
    _drake()
    from pydrake.all import MultibodyPlant, Parser

    plant = MultibodyPlant(1e-3)
    parser = Parser(plant)
    if text is None:
        parser.AddModels(str(URDF_PATH))
    else:
        parser.AddModelsFromString(text, "urdf")
    plant.Finalize()
    return plant


def test_drake_loads_urdf_with_robot_mass_and_limits():
    plant = _load()
    ctx = plant.CreateDefaultContext()
    assert plant.CalcTotalMass(ctx) == pytest.approx(DEFAULT_ROBOT.mass_kg, abs=1e-9)
    assert plant.num_velocities() == 6 + 2 * 3 + 3  # base, legs, three wheels
    assert plant.num_actuators() == 9
    leg = plant.GetJointByName("left_leg_length")
    assert leg.position_lower_limits()[0] == pytest.approx(DEFAULT_ROBOT.leg_length_min_m)
    assert leg.position_upper_limits()[0] == pytest.approx(DEFAULT_ROBOT.leg_length_max_m)
    wheel = plant.GetJointActuatorByName("pitch_wheel_motor")
    assert wheel.effort_limit() == pytest.approx(DEFAULT_ROBOT.flywheel_torque_max_nm)
    # Leg joint position is the hip-to-foot distance.
    leg.set_translation(ctx, 0.9)
    X_WS = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("left_shin"))
    X_WH = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("left_hip"))
    assert np.linalg.norm(X_WS.translation() - X_WH.translation()) == pytest.approx(0.9)


def test_other_robot_mass_is_respected():
    robot = RobotDescription(mass_kg=45.0)
    plant = _load(biped_urdf(robot))
    assert plant.CalcTotalMass(plant.CreateDefaultContext()) == pytest.approx(45.0)


def test_wheel_inertia_and_speed_limit_come_from_the_description():
    robot = RobotDescription(flywheel_inertia_kgm2=0.1, flywheel_speed_max_radps=123.0)
    plant = _load(biped_urdf(robot))
    ctx = plant.CreateDefaultContext()
    for name, axis in (("pitch_wheel", 1), ("roll_wheel", 0), ("yaw_wheel", 2)):
        joint = plant.GetJointByName(name)
        assert joint.velocity_upper_limits()[0] == pytest.approx(123.0)
        assert joint.velocity_lower_limits()[0] == pytest.approx(-123.0)
        body = plant.GetBodyByName(name)
        inertia = (
            body.CalcSpatialInertiaInBodyFrame(ctx).CalcRotationalInertia().CopyToFullMatrix3()
        )
        # Spin axis: the description's inertia; a diameter: half of it (a thin ring).
        assert inertia[axis, axis] == pytest.approx(0.1)
        assert np.trace(inertia) - inertia[axis, axis] == pytest.approx(0.1)
        assert plant.GetJointActuatorByName(f"{name}_motor").effort_limit() == pytest.approx(
            robot.flywheel_torque_max_nm
        )
    # The checked-in model carries the default limits.
    default = _load().GetJointByName("pitch_wheel")
    assert default.velocity_upper_limits()[0] == DEFAULT_ROBOT.flywheel_speed_max_radps
