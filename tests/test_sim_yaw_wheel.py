"""The yaw wheel holds the heading through a long recovery support (Drake)."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.plan_adapter import parse_push, simulate_plan  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


def test_yaw_wheel_carries_the_swing_legs_yaw_reaction_of_a_pushed_walk():
    # A backward 0.5 m/s pulse at mid-stance of step 2 (7-step convex plan, seed 1): its
    # recovery horizon re-places three footholds, with long swings beside the stance foot.
    # Before the yaw wheel (ef1b416) the swing leg's reaction turned the torso to -1.4 rad
    # in a 1.0 s support of this push, and it fell: point feet have no torsional friction
    # and the hips no yaw joint.
    plan = plan_walk(make_terrain("convex", 7, 1), 7)
    push = parse_push("step=2,force=-150,direction=sagittal,duration=0.1,phase=0.5", plan)
    res = simulate_plan(plan, [push])
    assert not res.fell
    assert any(e["kind"] == "replaced" for e in res.recovery_events)
    k = res.joint_names.index("yaw_wheel")
    w = res.joint_velocities[:, k]
    u = res.joint_torques[:, k]
    # The heading is held (the reduced model has no yaw) ...
    assert np.abs(res.torso_rpy[:, 2]).max() < 0.02
    # ... by the wheel: it spins up (measured 11.6 rad/s, 13.6 N m) within its limits.
    assert np.abs(w).max() > 3.0
    assert np.abs(w).max() < plan.robot.flywheel_speed_max_radps
    assert np.abs(u).max() <= plan.robot.flywheel_torque_max_nm + 1e-9
