"""Physical reaction-wheel limits: description, URDF, torque bounds, saturation in Drake."""

import dataclasses

import numpy as np
import pytest

from psp_opt.robot import DEFAULT_ROBOT

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.biped_model import biped_urdf  # noqa: E402
from psp_opt.sim.controller import WholeBodyController, wheel_motor_torques  # noqa: E402
from psp_opt.sim.plan_adapter import parse_push, reference_from_plan  # noqa: E402
from psp_opt.sim.reference import standing_reference  # noqa: E402
from psp_opt.sim.simulate import simulate  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


def _plant(robot=DEFAULT_ROBOT, time_step=0.0, gravity=True):
    from pydrake.all import MultibodyPlant, Parser

    plant = MultibodyPlant(time_step)
    Parser(plant).AddModelsFromString(biped_urdf(robot), "urdf")
    if not gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    return plant


def test_torque_bounds_fall_to_zero_at_the_speed_limit():
    robot = dataclasses.replace(DEFAULT_ROBOT, flywheel_speed_max_radps=100.0)
    plant = _plant(robot, 1e-3)
    ctrl = WholeBodyController(plant, standing_reference(robot=robot))
    I, T, u_max = robot.flywheel_inertia_kgm2, ctrl._gains.wheel_limit_time_s, 30.0
    margin = u_max * T / I  # 9.6 rad/s: the band in which the bound falls
    lo, hi = ctrl.wheel_torque_bounds(np.array([0.0, 100.0 - margin]))
    np.testing.assert_allclose(lo, [-u_max, -u_max])
    np.testing.assert_allclose(hi, [u_max, u_max])
    # Half-way through the band half the torque; at the limit none that speeds the wheel
    # up, past it a braking torque (full torque to slow it down stays allowed).
    lo, hi = ctrl.wheel_torque_bounds(np.array([100.0 - margin / 2, -100.0 + margin / 2]))
    np.testing.assert_allclose(hi, [u_max / 2, u_max])
    np.testing.assert_allclose(lo, [-u_max, -u_max / 2])
    lo, hi = ctrl.wheel_torque_bounds(np.array([100.0, -100.0 - margin / 4]))
    np.testing.assert_allclose(hi, [0.0, u_max])
    np.testing.assert_allclose(lo, [-u_max, u_max / 4])
    lo, hi = ctrl.wheel_torque_bounds(np.array([130.0, 0.0]))
    np.testing.assert_allclose([lo[0], hi[0]], [-u_max, -u_max])


def _momentum_W(plant, ctx):
    """Angular momentum (3,) of the robot about its CoM, and of the wheels' spin (N m s)."""
    p_com = plant.CalcCenterOfMassPositionInWorld(ctx)
    total, spin = np.zeros(3), np.zeros(3)
    for index in plant.GetBodyIndices(plant.GetModelInstanceByName("psp_biped")):
        body = plant.get_body(index)
        X_WB = plant.EvalBodyPoseInWorld(ctx, body)
        V_WB = plant.EvalBodySpatialVelocityInWorld(ctx, body)
        M_BBo_W = body.CalcSpatialInertiaInBodyFrame(ctx).ReExpress(X_WB.rotation())
        total += (M_BBo_W * V_WB).Shift(p_com - X_WB.translation()).rotational()
        if body.name() in ("pitch_wheel", "roll_wheel"):
            a = X_WB.rotation().matrix()[:, 1 if body.name() == "pitch_wheel" else 0]
            spin += DEFAULT_ROBOT.flywheel_inertia_kgm2 * (V_WB.rotational() @ a) * a
    return total, spin


def test_planned_flywheel_torque_is_the_torque_on_the_body():
    """psp-plan/1's flywheel_torque acts on the body: the motor torques that make it give the
    rest of the robot exactly that rate of angular momentum (tilted torso, no gravity)."""
    from pydrake.math import RigidTransform, RollPitchYaw

    plant = _plant(gravity=False)
    ctx = plant.CreateDefaultContext()
    torso = plant.GetBodyByName("torso")
    X = RigidTransform(RollPitchYaw(0.2, -0.3, 0.7), [0.0, 0.0, 1.0])
    plant.SetFreeBodyPose(ctx, torso, X)
    R = X.rotation().matrix()
    tau = 3.0 * R[:, 0] - 5.0 * R[:, 1] + 2.0 * R[:, 2]  # the z part no wheel can make
    u = np.zeros(plant.num_actuators())
    u[:2] = wheel_motor_torques(R, tau)
    assert plant.GetJointActuatorByName("pitch_wheel_motor").input_start() == 0
    np.testing.assert_allclose(u[:2], [5.0, -3.0])
    plant.get_actuation_input_port().FixValue(ctx, u)
    vdot = plant.get_generalized_acceleration_output_port().Eval(ctx)
    # From rest the momentum rate is M vdot: evaluate the momenta at v = vdot. No external
    # moment: the total is constant, and the rest of the robot gains what the spins lose.
    plant.SetVelocities(ctx, vdot)
    total, spin = _momentum_W(plant, ctx)
    np.testing.assert_allclose(total, 0.0, atol=1e-9)
    np.testing.assert_allclose(total - spin, 3.0 * R[:, 0] - 5.0 * R[:, 1], atol=1e-9)


@pytest.fixture(scope="module")
def flat_plan():
    return plan_walk(make_terrain("flat", 3, 0), 3)


def _with_speed_limit(plan, w_max):
    return dataclasses.replace(
        plan, robot=dataclasses.replace(plan.robot, flywheel_speed_max_radps=w_max)
    )


def test_small_speed_limit_saturates_the_wheels_of_a_pushed_walk(flat_plan):
    plan = _with_speed_limit(flat_plan, 5.0)
    push = parse_push("step=1,force=100,direction=sagittal,duration=0.1", plan)
    res = simulate(reference_from_plan(plan), plan.terrain, [push])
    assert res.wheel_speed_max_radps == 5.0
    w = res.wheel_ticks
    assert len(w) > 200
    # The wheels reach the limit and pass it by little: a wheel's speed is relative to the
    # torso, which turns under it (measured 6.2 rad/s with the torso weight 0.2, 5.3 at 0.5).
    assert np.abs(w[:, 1:3]).max() > 4.9
    assert np.abs(w[:, 1:3]).max() < 5.0 + 1.5
    assert np.abs(res.wheel_speed_radps).max() < 5.0 + 1.5
    assert res.wheel_saturated_fraction.max() > 0.05
    # At the limit no torque that would spin the wheel further.
    at_limit = np.abs(w[:, 1:3]) >= 5.0
    assert at_limit.any()
    assert np.all((w[:, 3:5] * np.sign(w[:, 1:3]))[at_limit] <= 1e-6)
    d = res.to_dict()
    assert d["wheels"]["saturated"] is True and d["wheels"]["speed_max"] == 5.0
    assert any(d["samples"]["wheel_saturated"])
    assert len(d["samples"]["wheel_speed"]) == len(d["samples"]["t"])
    from psp_opt.sim.plots import plot_simulation

    fig = plot_simulation(res, plan)
    wheels = fig.axes[4]
    assert wheels.get_ylabel() == "wheel speed (rad/s)"
    assert sorted(line.get_ydata()[0] for line in wheels.lines[2:]) == [-5.0, 5.0]
    assert len(wheels.collections) == 1  # the saturated spans
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_default_speed_limit_leaves_the_unpushed_walk_alone(flat_plan):
    ref = reference_from_plan(flat_plan)
    res = simulate(ref, flat_plan.terrain)
    assert not res.fell
    assert res.wheel_speed_max_radps == DEFAULT_ROBOT.flywheel_speed_max_radps
    assert res.wheel_saturated_fraction.max() == 0.0
    assert not res.to_dict()["wheels"]["saturated"]
    # The wheels are used, but stay out of the limit's margin, so the run is the same as
    # with (practically) unlimited wheels.
    assert 5.0 < np.abs(res.wheel_ticks[:, 1:3]).max() < 0.9 * res.wheel_speed_max_radps
    free = _with_speed_limit(flat_plan, 1e4)
    res_free = simulate(reference_from_plan(free), free.terrain)
    np.testing.assert_array_equal(res.com_W, res_free.com_W)
