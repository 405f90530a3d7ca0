"""psp-sim/1's joint, wheel-torque and foot logs, on a short Drake run up three stairs: the
logged velocities are the positions' rates, the swing foot lands on the plan's footholds and
stays above the terrain, the wheels spin by their torques' impulse over their inertia, and
the file reads back to the same arrays (an older file without these logs reads too)."""

import copy
import json

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.errors import FileFormatError  # noqa: E402
from psp_opt.files import json_bytes  # noqa: E402
from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.plan_adapter import simulate_plan  # noqa: E402
from psp_opt.sim.result import SimulationResult  # noqa: E402
from psp_opt.sim.simulate import SimulationConfig  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

JOINTS = (
    "pitch_wheel",
    "roll_wheel",
    "yaw_wheel",
    "left_hip_roll",
    "left_hip_pitch",
    "left_leg_length",
    "right_hip_roll",
    "right_hip_pitch",
    "right_leg_length",
)
NEW_SAMPLES = (
    "wheel_torque",
    "joint_positions",
    "joint_velocities",
    "joint_torques",
    "foot_positions",
    "swing_foot",
    "swing_foot_position",
)


@pytest.fixture(scope="module")
def run():
    """Three steps up 0.1 m stairs, to just past the closing touchdown (about 2.2 s)."""
    plan = plan_walk(make_terrain("stairs", 3, seed=0), 3)
    res = simulate_plan(plan, config=SimulationConfig(duration_s=2.2))
    assert not res.fell
    return plan, res


def _swings(res) -> list[tuple[str, int, int]]:
    """``(foot, first, last)`` sample indices of each stretch with that foot in swing."""
    out, k, sw = [], 0, res.swing_foot
    while k < len(sw):
        if sw[k] is None:
            k += 1
            continue
        j = k
        while j + 1 < len(sw) and sw[j + 1] == sw[k]:
            j += 1
        out.append((sw[k], k, j))
        k = j + 1
    return out


def test_joints_are_named_with_units_and_logged_every_sample(run):
    _, res = run
    n = len(res.t_s)
    assert res.joint_names == JOINTS
    d = res.to_dict()
    units = d["joints"]
    assert units["position_units"] == ["rad"] * 5 + ["m"] + ["rad"] * 2 + ["m"]
    assert units["torque_units"] == ["N m"] * 5 + ["N"] + ["N m"] * 2 + ["N"]
    for a in (res.joint_positions, res.joint_velocities, res.joint_torques):
        assert a.shape == (n, len(JOINTS)) and np.all(np.isfinite(a))
    assert res.wheel_torque_nm.shape == (n, 2)
    for key in NEW_SAMPLES:
        assert len(d["samples"][key] if key != "foot_positions" else d["samples"][key]["left"]) == n
    # The wheels' columns are the wheel logs; the legs carry the weight in stance.
    np.testing.assert_array_equal(res.joint_velocities[:, :2], res.wheel_speed_radps)
    np.testing.assert_array_equal(res.joint_torques[:, :2], res.wheel_torque_nm)
    legs = res.joint_torques[:, [5, 8]]  # leg-length forces (N): push the body up
    assert np.median(legs.sum(axis=1)[len(legs) // 2 :]) > 0.5 * res.mass_kg * 9.81
    # Leg lengths are the hip-to-foot distances within the robot's range (m).
    lengths = res.joint_positions[:, [5, 8]]
    assert lengths.min() >= 0.55 - 1e-3 and lengths.max() <= 1.3 + 1e-3
    assert np.ptp(lengths) > 0.05


def test_joint_velocities_are_the_rates_of_the_logged_positions(run):
    _, res = run
    q, v, t = res.joint_positions, res.joint_velocities, res.t_s
    rate = np.diff(q, axis=0) / np.diff(t)[:, None]
    # The mean rate over a sample interval lies between the end velocities (to 0.1 rad/s
    # or m/s: the velocity is not monotonic at every impact) ...
    lo, hi = np.minimum(v[1:], v[:-1]), np.maximum(v[1:], v[:-1])
    assert np.all(rate >= lo - 0.1) and np.all(rate <= hi + 0.1)
    # ... and mostly near their mean (the legs move at up to 7 rad/s, the wheels 100).
    err = np.abs(rate - 0.5 * (v[1:] + v[:-1]))
    assert np.all(np.median(err, axis=0) < 0.03)
    assert np.abs(v[:, 2:]).max() > 1.0  # the legs did move


def test_swing_foot_lands_on_the_plans_footholds_above_the_terrain(run):
    plan, res = run
    r = res.foot_radius_m
    swings = _swings(res)
    # The plan's touchdowns (steps 1, 2) and the closing one end a swing of that foot.
    assert [s[0] for s in swings] == [td.foot for td in res.touchdowns]
    for (foot, first, last), td in zip(swings, res.touchdowns, strict=True):
        assert res.t_s[last] <= td.t_s < res.t_s[last + 1]
        assert res.swing_foot[last + 1] is None  # both feet down after the touchdown
        p = res.swing_foot_W[last]
        np.testing.assert_array_equal(p, res.foot_positions_W[foot][last])
        # The last sample before the touchdown is at the plan's foothold (foot-sphere
        # centre one radius above it), within 3 cm.
        assert np.linalg.norm(p - np.array([0, 0, r]) - td.plan_W) < 0.03
        # Above the terrain all along (5 mm for contact compliance), with a real swing
        # while the other (stance) foot stays put.
        pts = res.foot_positions_W[foot][first : last + 1]
        clearance = [x[2] - r - plan.terrain.height_at(x[0], x[1]) for x in pts]
        assert min(clearance) > -0.005 and max(clearance) > 0.05
        other = "right" if foot == "left" else "left"
        stance = res.foot_positions_W[other][first : last + 1]
        assert np.ptp(stance, axis=0).max() < 0.01
        assert np.linalg.norm(pts[-1, :2] - pts[0, :2]) > 0.3
    # NaN in double support.
    double = [k for k, f in enumerate(res.swing_foot) if f is None]
    assert double and np.all(np.isnan(res.swing_foot_W[double]))


def test_wheel_speeds_change_by_the_torques_impulse_over_the_inertia(run):
    plan, res = run
    from pydrake.math import RollPitchYaw

    inertia = plan.robot.flywheel_inertia_kgm2
    ticks = np.asarray(res.to_dict()["wheels"]["ticks"]["torque"], float)
    t_tick = np.asarray(res.to_dict()["wheels"]["ticks"]["t"], float)
    dt_tick = float(np.median(np.diff(t_tick)))
    assert np.all(np.isfinite(ticks)) and np.abs(ticks).max() > 1.0
    # A sample's torque is the command of the last tick before it, held by the plant.
    last = np.searchsorted(t_tick, res.t_s[1:] - 1e-9) - 1
    np.testing.assert_array_equal(res.wheel_torque_nm[1:], ticks[last])
    np.testing.assert_array_equal(res.wheel_torque_nm[0], [0.0, 0.0])
    # I d(w + omega_torso . axis)/dt = u: the wheel's speed relative to the torso follows
    # the impulse, less the torso's own turn about the wheel's axis (from torso_rpy).
    before = np.searchsorted(t_tick, res.t_s - 1e-9)  # ticks applied before each sample
    cum = np.vstack([np.zeros((1, 2)), np.cumsum(ticks * dt_tick, axis=0)])[before] / inertia
    rates = np.gradient(res.torso_rpy, res.t_s, axis=0)
    torso = np.zeros_like(cum)
    for k, (rpy, rpy_dt) in enumerate(zip(res.torso_rpy, rates, strict=True)):
        omega = RollPitchYaw(rpy).CalcAngularVelocityInParentFromRpyDt(rpy_dt)
        R = RollPitchYaw(rpy).ToRotationMatrix().matrix()
        torso[k] = omega @ R[:, 1], omega @ R[:, 0]  # pitch wheel: torso y; roll wheel: x
    w = res.wheel_speed_radps
    assert np.abs(w - w[0]).max(axis=0).min() > 10.0  # both wheels spun up
    drift = (w - w[0]) + (torso - torso[0]) - cum
    assert np.abs(drift).max() < 1.0  # rad/s, over changes of tens of rad/s
    assert np.abs(drift[-1]).max() < 0.2
    # With half the inertia the speeds would not add up.
    assert np.abs((w - w[0]) + (torso - torso[0]) - 2 * cum).max() > 5.0


def _same(a: SimulationResult, b: SimulationResult) -> None:
    for name in (
        "t_s",
        "com_W",
        "com_velocity_W",
        "torso_rpy",
        "friction_ratio",
        "friction_ratio_loaded",
        "wheel_speed_radps",
        "wheel_torque_nm",
        "wheel_ticks",
        "wheel_saturated",
        "joint_positions",
        "joint_velocities",
        "joint_torques",
        "swing_foot_W",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for f in ("left", "right"):
        np.testing.assert_array_equal(a.contact_forces_W[f], b.contact_forces_W[f])
        np.testing.assert_array_equal(a.foot_positions_W[f], b.foot_positions_W[f])
    assert a.swing_foot == b.swing_foot and a.joint_names == b.joint_names
    assert a.joint_types == b.joint_types and a.plan_steps == b.plan_steps
    assert [(td.step, td.foot, td.t_s) for td in a.touchdowns] == [
        (td.step, td.foot, td.t_s) for td in b.touchdowns
    ]
    for x, y in zip(a.touchdowns, b.touchdowns, strict=True):
        np.testing.assert_array_equal(x.actual_W, y.actual_W)
        np.testing.assert_array_equal(x.plan_W, y.plan_W)


def test_a_file_reads_back_to_the_same_arrays(run, tmp_path):
    _, res = run
    path = res.write_json(tmp_path / "sim.json")
    back = SimulationResult.from_json(path)
    _same(res, back)
    np.testing.assert_array_equal(back.first_stage, res.first_stage[::5])
    # Reading and writing again gives the same file.
    assert json_bytes(back.to_dict()) == path.read_bytes()
    assert SimulationResult.from_json(back.write_json(tmp_path / "again.json")).swing_foot == (
        res.swing_foot
    )


def test_an_older_file_without_the_new_logs_still_reads(run):
    _, res = run
    old = json.loads(json_bytes(res.to_dict()))
    for key in ("joints", "foot_radius"):
        del old[key]
    for key in NEW_SAMPLES:
        del old["samples"][key]
    del old["wheels"]["ticks"]
    back = SimulationResult.from_dict(copy.deepcopy(old))
    assert back.joint_names == () and back.joint_positions.shape == (0, 0)
    assert back.swing_foot == () and back.foot_positions_W == {}
    np.testing.assert_array_equal(back.wheel_saturated, res.wheel_saturated)
    np.testing.assert_array_equal(back.com_W, res.com_W)
    assert json.loads(json_bytes(back.to_dict())) == {
        **old,
        "joints": {
            k: [] for k in ("names", "types", "position_units", "velocity_units", "torque_units")
        },
        "foot_radius": res.foot_radius_m,
        "samples": {
            **old["samples"],
            **{k: [] for k in NEW_SAMPLES if k != "foot_positions"},
            "foot_positions": {"left": [], "right": []},
        },
    }


def test_a_malformed_file_is_a_file_format_error(run):
    _, res = run
    d = json.loads(json_bytes(res.to_dict()))
    d["samples"]["joint_positions"] = [row[:-1] for row in d["samples"]["joint_positions"]]
    with pytest.raises(FileFormatError, match="joint_positions"):
        SimulationResult.from_dict(d)
    with pytest.raises(FileFormatError, match="psp-sim/1"):
        SimulationResult.from_dict({"format": "psp-plan/1"})
