"""The Drake world and the controller's model are separate objects (psp_opt.sim.world_model):
a payload, a CoM offset, a slippery floor, a mis-perceived terrain, a noisy and delayed state
estimate are the world's, the controller's plant and the plan stay the nominal robot's."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.campaign.runner import perceived_terrain  # noqa: E402
from psp_opt.control.world import WorldErrors  # noqa: E402
from psp_opt.errors import InvalidParameterError  # noqa: E402
from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.diagram import build_diagram  # noqa: E402
from psp_opt.sim.plan_adapter import reference_from_plan, simulate_plan  # noqa: E402
from psp_opt.sim.simulate import SimulationConfig  # noqa: E402
from psp_opt.sim.world_model import StateEstimator  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def plan():
    return plan_walk(make_terrain("flat", 3, 0), 3)


@pytest.fixture(scope="module")
def short(plan):
    """The plan's duration and 0.3 s more: the walk, not the settle (a third of the time)."""
    return SimulationConfig(duration_s=plan.duration_s + 0.3)


@pytest.fixture(scope="module")
def nominal(plan, short):
    return simulate_plan(plan, config=short)


def _friction(scene_graph, plant, body_names=None):
    """Static friction coefficient of every collision geometry of ``plant`` (of the named
    bodies, or of the world body's, the terrain, if None)."""
    inspector = scene_graph.model_inspector()
    bodies = (
        [plant.world_body()] if body_names is None else [plant.GetBodyByName(n) for n in body_names]
    )
    out = []
    for body in bodies:
        for gid in plant.GetCollisionGeometriesForBody(body):
            props = inspector.GetProximityProperties(gid)
            out.append(props.GetProperty("material", "coulomb_friction").static_friction())
    return out


def test_the_controller_plant_is_the_nominal_robot_and_not_the_world(plan):
    ref = reference_from_plan(plan)
    world = WorldErrors(mass_fraction=0.2, friction_coefficient=0.3)
    built = build_diagram(ref, plan.terrain, world=world)
    model = built.controller.model_plant
    assert model is not built.plant and model is built.controller_plant
    assert model.num_positions() == built.plant.num_positions()
    m_world = built.plant.CalcTotalMass(built.plant.CreateDefaultContext())
    m_model = model.CalcTotalMass(model.CreateDefaultContext())
    assert m_model == pytest.approx(plan.robot.mass_kg, abs=1e-9)
    assert m_world - m_model == pytest.approx(0.2 * plan.robot.mass_kg, abs=1e-9)
    # the true friction on the feet and on every terrain block; the model has no geometry
    feet = _friction(built.scene_graph, built.plant, ["left_shin", "right_shin"])
    ground = _friction(built.scene_graph, built.plant)
    assert feet == [0.3, 0.3] and ground and set(ground) == {0.3}
    assert plan.robot.friction_coefficient == 1.0
    assert not model.geometry_source_is_registered()
    # without world errors the controller still has a plant of its own
    plain = build_diagram(ref, plan.terrain)
    assert plain.controller.model_plant is not plain.plant
    with pytest.raises(InvalidParameterError, match="same layout"):
        build_diagram(ref, plan.terrain, world=WorldErrors(terrain=make_terrain("convex", 5, 1)))


def test_a_com_offset_moves_the_worlds_com_and_not_the_models(plan):
    ref = reference_from_plan(plan)
    offset = np.array([0.03, -0.01, 0.005])
    built = build_diagram(ref, plan.terrain, world=WorldErrors(com_offset_m=tuple(offset)))
    world, model = built.plant, built.controller.model_plant
    cw, cm = world.CreateDefaultContext(), model.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(3):  # any pose: a rotated torso, bent legs
        q = model.GetPositions(cm).copy()
        quat = rng.normal(size=4)
        q[:4] = quat / np.linalg.norm(quat)
        q[4:7] = rng.normal(size=3)
        q[7:] = rng.uniform(-0.4, 0.4, q.size - 7)
        q[[model.GetJointByName(f"{s}_leg_length").position_start() for s in ("left", "right")]] = (
            0.9
        )
        world.SetPositions(cw, q)
        model.SetPositions(cm, q)
        R = world.EvalBodyPoseInWorld(cw, world.GetBodyByName("torso")).rotation().matrix()
        d = world.CalcCenterOfMassPositionInWorld(cw) - model.CalcCenterOfMassPositionInWorld(cm)
        np.testing.assert_allclose(d, R @ offset, atol=1e-6)  # the URDF's 6 digits
    assert world.CalcTotalMass(cw) == pytest.approx(model.CalcTotalMass(cm), abs=1e-12)


def test_a_payload_is_carried_by_the_world_and_the_robot_still_walks(plan, short, nominal):
    res = simulate_plan(plan, config=short, world=WorldErrors(mass_fraction=0.2))
    assert not res.fell and not nominal.fell
    assert res.mass_kg == pytest.approx(1.2 * plan.robot.mass_kg, abs=1e-9)
    assert nominal.mass_kg == pytest.approx(plan.robot.mass_kg, abs=1e-9)
    assert {td.step for td in res.touchdowns} == {1, 2, 3}
    assert max(np.linalg.norm(td.actual_W - td.planned_W) for td in res.touchdowns) < 0.02
    assert res.world["mass_fraction"] == 0.2 and nominal.world is None
    # the ground carries the true weight (mean vertical force over the walk, the CoM
    # starting and ending near rest vertically), 20 % more than the nominal run's
    for run, m in ((nominal, plan.robot.mass_kg), (res, 1.2 * plan.robot.mass_kg)):
        fz = run.contact_forces_W["left"][:, 2] + run.contact_forces_W["right"][:, 2]
        assert fz[10:].mean() == pytest.approx(m * G, rel=0.03)


def test_a_slippery_floor_makes_the_feet_slide(plan, short, nominal):
    slippery = simulate_plan(plan, config=short, world=WorldErrors(friction_coefficient=0.2))
    # the nominal floor (mu 1) holds the feet; the QP asks for up to 0.19 of the robot's mu
    # (0.65 before the yaw wheel, when the feet's horizontal forces also held the heading),
    # close enough to 0.2 that the slippery floor's cone binds
    assert nominal.stance_slip_m < 0.02
    assert np.nanmax(nominal.friction_ratio_loaded) > 0.15
    # at mu 0.2 the loaded contacts sit on the true cone and the feet slide (or it falls)
    assert np.nanmax(slippery.friction_ratio_loaded) == pytest.approx(0.2, abs=0.01)
    assert slippery.fell or slippery.stance_slip_m > 10 * max(nominal.stance_slip_m, 0.01)


def test_the_plan_is_made_on_the_perceived_terrain_and_the_feet_land_on_the_true_one(short):
    truth = make_terrain("flat", 3, 0)
    seen = perceived_terrain(truth, [0.02] * len(truth.blocks))  # perceived 2 cm too high
    plan = plan_walk(seen, 3)
    res = simulate_plan(plan, config=short, world=WorldErrors(terrain=truth))
    assert not res.fell
    for td in res.touchdowns:
        assert td.planned_W[2] == pytest.approx(0.02, abs=1e-9)  # the controller's target
        assert td.actual_W[2] == pytest.approx(0.0, abs=3e-3)  # the world's ground


def _estimates(world: WorldErrors, times):
    """The estimator's output at ``times`` for a plant state ``x(t) = t`` (every entry)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from psp_opt.sim.world_model import controller_plant

    plant = controller_plant(plan_walk(make_terrain("flat", 3, 0), 3).robot)
    nx = plant.num_positions() + plant.num_velocities()
    builder = DiagramBuilder()
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 10.0], np.array([[0.0] * nx, [10.0] * nx]).T)
    src = builder.AddSystem(TrajectorySource(ramp))
    est = builder.AddSystem(StateEstimator(plant, world, 1e-3))
    builder.Connect(src.get_output_port(0), est.get_input_port(0))
    sim = Simulator(builder.Build())
    sim.Initialize()
    ctx = est.GetMyContextFromRoot(sim.get_context())
    out = []
    for t in times:
        sim.AdvanceTo(t)
        out.append(est.get_output_port(0).Eval(ctx).copy())
    return est, np.array(out)


def test_the_controller_is_told_a_delayed_noisy_state():
    # just before the control ticks (after the delay's start): what a tick reads is the
    # estimate before that tick's updates
    ticks = np.arange(1, 801) * 2e-3 + 0.05
    times = ticks - 1e-6
    w = WorldErrors(latency_s=0.01, com_position_noise_m=0.005, com_velocity_noise_mps=0.02, seed=4)
    est, x = _estimates(w, times)
    assert est.delay_s == pytest.approx(0.01)
    nq = (x.shape[1] + 1) // 2  # positions: nq = nv + 1 (the base's quaternion)
    base_p, base_v = slice(4, 7), slice(nq + 3, nq + 6)  # torso x, y, z and vx, vy, vz
    others = np.ones(x.shape[1], bool)
    others[base_p] = others[base_v] = False
    # every entry is the state of 10 ms ago; the base translation and velocity carry noise
    late = np.repeat((ticks - 0.01)[:, None], others.sum(), axis=1)
    np.testing.assert_allclose(x[:, others], late, atol=1e-9)
    noise_p = x[:, base_p] - (ticks - 0.01)[:, None]
    noise_v = x[:, base_v] - (ticks - 0.01)[:, None]
    assert np.abs(noise_p.mean(axis=0)).max() < 0.001 and np.abs(noise_v.mean()) < 0.003
    np.testing.assert_allclose(noise_p.std(axis=0), 0.005, rtol=0.1)
    np.testing.assert_allclose(noise_v.std(axis=0), 0.02, rtol=0.1)
    # drawn from (seed, step): the same run again is the same, another seed another
    _, again = _estimates(w, times[:5])
    np.testing.assert_array_equal(again, x[:5])
    _, other = _estimates(WorldErrors(com_position_noise_m=0.005, seed=5), times[:5])
    assert not np.allclose(other[:, base_p], x[:5, base_p])
    # no latency: the current state (noise-free without noise)
    _, now = _estimates(WorldErrors(latency_s=0.0), times[:5])
    np.testing.assert_allclose(now, np.repeat(times[:5, None], x.shape[1], axis=1), atol=1e-12)


def test_psp_simulate_takes_a_world_file(tmp_path, capsys):
    import json

    from psp_opt.cli import main

    world = tmp_path / "world.toml"
    world.write_text(
        "mass_fraction = 0.2\nfriction_coefficient = 0.5\ncom_offset_m = [0.01, 0, 0]\n"
    )
    out = tmp_path / "sim.json"
    argv = ["simulate", "--terrain", "flat", "--steps", "2", "--out", str(out)]
    assert main([*argv, "--world", str(world)]) == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["mass"] == pytest.approx(36.0, abs=1e-9)
    assert doc["world"]["friction_coefficient"] == 0.5
    assert doc["world"]["com_offset_m"] == [0.01, 0.0, 0.0]
    assert np.asarray(doc["samples"]["friction_ratio_loaded"]).max() <= 0.5 + 1e-6
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    bad.write_text("payload = 0.2\n")
    assert main([*argv, "--world", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown key 'payload' in the world file" in err and "\n" not in err
    bad.write_text("latency_s = -0.1\n")
    assert main([*argv, "--world", str(bad)]) == 2
    assert "latency_s must be >= 0" in capsys.readouterr().err
