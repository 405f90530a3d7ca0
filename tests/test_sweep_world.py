"""WorldErrors: the reduced loop's world differs from the controller's model, for real."""

import numpy as np
import pytest

from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
from psp_opt.control.world import WorldErrors
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain


@pytest.fixture(scope="module")
def plan():
    return plan_walk(make_terrain("convex", 5, 3), 5)


PUSH = [Disturbance(0.3, "sagittal", step=2, phase=0.5)]


def test_no_errors_is_the_model_itself(plan):
    a = simulate_plan_closed_loop(plan, PUSH)
    b = simulate_plan_closed_loop(plan, PUSH, world=WorldErrors())
    np.testing.assert_array_equal(a.plan.samples.com_W, b.plan.samples.com_W)
    assert "world" not in a.plan.extra and b.plan.extra["world"]["mass_fraction"] == 0.0


def test_a_payload_takes_a_smaller_velocity_change_and_heavier_contact_forces(plan):
    a = simulate_plan_closed_loop(plan, PUSH)
    b = simulate_plan_closed_loop(plan, PUSH, world=WorldErrors(mass_fraction=0.25))
    dv_a = np.array(a.plan.extra["disturbances"][0]["delta_velocity"])
    dv_b = np.array(b.plan.extra["disturbances"][0]["delta_velocity"])
    np.testing.assert_allclose(dv_b, dv_a / 1.25, rtol=1e-12)
    # single-support contact force = m_true (a + g) at every sample
    s = b.plan.samples
    g = plan.robot.gravity_mps2
    ss = [i for i, c in enumerate(s.contacts) if len(c) == 1]
    f = np.array([s.forces_W[i][0] for i in ss])
    m_true = 1.25 * plan.robot.mass_kg
    np.testing.assert_allclose(f[:, 2], m_true * (s.com_acceleration_W[ss, 2] + g), rtol=1e-9)
    # before the push the runs agree (the idle flywheel shifts no pivot); after it they part
    t_push = a.plan.extra["disturbances"][0]["t"]
    sa = a.plan.samples

    def com_at(samples, t):
        return np.array([np.interp(t, samples.t_s, samples.com_W[:, i]) for i in range(3)])

    np.testing.assert_allclose(com_at(sa, 0.9 * t_push), com_at(s, 0.9 * t_push), atol=1e-9)
    t_late = t_push + 0.3
    assert np.linalg.norm(com_at(sa, t_late) - com_at(s, t_late)) > 1e-3


def test_a_slippery_floor_is_a_friction_cone_failure(plan):
    simulate_plan_closed_loop(plan, PUSH)  # the robot's mu = 1 holds
    with pytest.raises(InfeasiblePlanError) as e:
        simulate_plan_closed_loop(plan, PUSH, world=WorldErrors(friction_coefficient=0.05))
    assert e.value.constraint == "friction_cone"


def test_the_feet_land_on_the_true_terrain(plan):
    true = make_terrain("convex", 5, 3)
    offsets = [0.0, 0.012, -0.015, 0.008, 0.0]
    from psp_opt.campaign.runner import perceived_terrain

    seen = perceived_terrain(true, offsets)
    p = plan_walk(seen, 5)
    r = simulate_plan_closed_loop(p, [], world=WorldErrors(terrain=true))
    for st, dz in zip(r.plan.steps, offsets, strict=True):
        x, y, z = st.foot_W
        assert z == pytest.approx(true.blocks[st.block_index].height_at(x, y), abs=1e-12)
        assert z - seen.blocks[st.block_index].height_at(x, y) == pytest.approx(-dz, abs=1e-12)
    assert r.plan.terrain is true


def test_noise_and_latency_change_what_the_controller_does_deterministically():
    short = plan_walk(make_terrain("flat", 3, 0), 3)
    w = WorldErrors(com_velocity_noise_mps=0.003, seed=4)
    a = simulate_plan_closed_loop(short, world=w)
    b = simulate_plan_closed_loop(short, world=w)
    c = simulate_plan_closed_loop(short, world=WorldErrors(com_velocity_noise_mps=0.003, seed=5))
    ref = simulate_plan_closed_loop(short)

    def ctl(r):
        return np.array(r.plan.extra["controls"]["tau_sagittal"])

    np.testing.assert_array_equal(ctl(a), ctl(b))
    n = min(ctl(a).size, ctl(c).size, ctl(ref).size)
    assert not np.array_equal(ctl(a)[:n], ctl(c)[:n])
    assert not np.array_equal(ctl(a)[:n], ctl(ref)[:n])
    d = simulate_plan_closed_loop(
        short, [Disturbance(0.3, "sagittal", step=0)], world=WorldErrors(latency_s=0.03)
    )
    e = simulate_plan_closed_loop(short, [Disturbance(0.3, "sagittal", step=0)])
    n = min(ctl(d).size, ctl(e).size)
    assert not np.array_equal(ctl(d)[:n], ctl(e)[:n])


@pytest.mark.parametrize(
    "kw",
    [
        dict(mass_fraction=-1.0),
        dict(friction_coefficient=0.0),
        dict(com_position_noise_m=-0.1),
        dict(latency_s=float("nan")),
        dict(seed=-1),
    ],
)
def test_bad_world_errors(kw):
    with pytest.raises(InvalidParameterError):
        WorldErrors(**kw)
