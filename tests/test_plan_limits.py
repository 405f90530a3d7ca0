"""psp-plan/1 round trip of every field, and the one limit computation (psp_opt.limits)."""

import dataclasses
import json
import math

import numpy as np
import pytest

from psp_opt.errors import InfeasiblePlanError
from psp_opt.limits import cone_outside, contact_normals, contact_samples, leg_outside
from psp_opt.plan import Plan
from psp_opt.planning import check_plan_limits, plan_walk
from psp_opt.robot import DEFAULT_ROBOT
from psp_opt.terrain.generators import make_terrain


@pytest.fixture(scope="module")
def inclined():
    return plan_walk(make_terrain("inclined", 6, 3), 6)


def _same(a, b, where):
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)
    elif isinstance(a, tuple | list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert a == b, where


def test_json_round_trip_keeps_every_field(inclined):
    assert inclined.samples.lam is not None
    back = Plan.from_dict(json.loads(json.dumps(inclined.to_dict())))
    _same(inclined.samples, back.samples, "samples")
    _same(inclined.steps, back.steps, "steps")
    _same(inclined.robot, back.robot, "robot")
    _same(inclined.modes, back.modes, "modes")
    _same(inclined.warnings, back.warnings, "warnings")
    assert back.to_dict() == json.loads(json.dumps(inclined.to_dict()))


def test_a_step_without_block_uses_the_block_under_its_foot(inclined):
    """block_index -1 (a file without "block") must not read the normal of blocks[-1]."""
    d = inclined.to_dict()
    for s in d["steps"]:
        del s["block"]
    unknown = Plan.from_dict(json.loads(json.dumps(d)))
    assert all(st.block_index == -1 for st in unknown.steps)
    # the inclined blocks do not all share one normal, so blocks[-1] would differ
    last = unknown.terrain.blocks[-1].normal_W
    truth = contact_normals(inclined)
    assert not np.allclose(truth, last)
    np.testing.assert_array_equal(contact_normals(unknown), truth)
    assert unknown.margins() == inclined.margins()
    check_plan_limits(unknown)


def test_a_foot_on_no_block_gets_the_vertical_normal(inclined):
    steps = list(inclined.steps)
    far = dataclasses.replace(steps[0], block_index=-1, foot_W=steps[0].foot_W + [50.0, 0, 0])
    plan = dataclasses.replace(inclined, steps=(far, *steps[1:]))
    np.testing.assert_array_equal(contact_normals(plan)[0], [0.0, 0.0, 1.0])


def test_contact_samples_match_a_per_sample_loop(inclined):
    c = contact_samples(inclined)
    s = inclined.samples
    row = 0
    for i, (contacts, forces) in enumerate(zip(s.contacts, s.forces_W, strict=True)):
        for k, f in zip(contacts, forces, strict=True):
            n = inclined.terrain.blocks[inclined.steps[k].block_index].normal_W
            assert (c.sample[row], c.step[row]) == (i, k)
            assert c.normal_force_n[row] == pytest.approx(f @ n, abs=1e-9)
            ft = np.linalg.norm(f - (f @ n) * n)
            assert c.tangential_force_n[row] == pytest.approx(ft, abs=1e-9)
            leg = np.linalg.norm(s.com_W[i] - inclined.steps[k].foot_W)
            assert c.leg_length_m[row] == pytest.approx(leg, abs=1e-12)
            row += 1
    assert row == len(c.sample)


def test_check_names_the_violated_limit(inclined):
    weak = dataclasses.replace(inclined.robot, flywheel_torque_max_nm=1.0)
    with pytest.raises(InfeasiblePlanError) as info:
        check_plan_limits(dataclasses.replace(inclined, robot=weak))
    assert info.value.constraint == "flywheel_torque"
    slippery = dataclasses.replace(inclined.robot, friction_coefficient=0.05)
    with pytest.raises(InfeasiblePlanError) as info:
        check_plan_limits(dataclasses.replace(inclined, robot=slippery))
    assert info.value.constraint == "friction_cone"


def test_the_planners_stored_rows_are_the_joined_ones(inclined):
    """The rows a planned plan keeps (limits.store_contact_rows) give what joining its
    samples' forces gives, bit for bit, and follow a change made to a sample's forces."""
    plan = plan_walk(make_terrain("inclined", 6, 3), 6)
    joined = dataclasses.replace(plan, samples=dataclasses.replace(plan.samples))
    assert getattr(joined.samples, "_contact_rows", None) is None
    stored, fresh = contact_samples(plan), contact_samples(joined)
    for f in dataclasses.fields(stored):
        a, b = getattr(stored, f.name), getattr(fresh, f.name)
        assert a.dtype == b.dtype and a.shape == b.shape, f.name
        np.testing.assert_array_equal(a, b, err_msg=f.name)
    stored.force_W[:] = 0.0  # a caller's change to the result leaves the plan alone
    j = next(i for i, c in enumerate(plan.samples.contacts) if len(c) == 2)
    plan.samples.forces_W[j][1] += 5.0
    row = int(np.flatnonzero(contact_samples(plan).sample == j)[1])
    np.testing.assert_array_equal(contact_samples(plan).force_W, contact_samples(joined).force_W)
    assert contact_samples(plan).force_W[row].tolist() == plan.samples.forces_W[j][1].tolist()


def test_a_copied_plan_joins_its_own_forces():
    """A pickled or deep-copied plan's forces are arrays of their own: its contact rows are
    joined from them (a change to them shows), not read from the copied stored rows."""
    import copy
    import pickle

    plan = plan_walk(make_terrain("convex", 5, 0), 5)
    for other in (pickle.loads(pickle.dumps(plan)), copy.deepcopy(plan)):
        j = next(i for i, c in enumerate(other.samples.contacts) if len(c) == 2)
        other.samples.forces_W[j][0] += 7.0
        row = int(np.flatnonzero(contact_samples(other).sample == j)[0])
        assert contact_samples(other).force_W[row].tolist() == other.samples.forces_W[j][0].tolist()
        assert contact_samples(plan).force_W[row].tolist() == plan.samples.forces_W[j][0].tolist()
        assert contact_samples(other).force_W[row].tolist() != plan.samples.forces_W[j][0].tolist()


def test_the_figures_friction_angles_use_the_block_under_a_foot_without_block(inclined):
    """The friction-angle figure's data (viz.plan_data) with block_index -1 equal those with
    the explicit block, and their largest angle is Plan.margins' (a vertical normal for -1,
    as the figures once assumed, reads a different angle on the inclined blocks)."""
    from psp_opt.viz.plan_data import friction_cone_angles_deg

    d = inclined.to_dict()
    for s in d["steps"]:
        del s["block"]
    unknown = Plan.from_dict(json.loads(json.dumps(d)))
    known = friction_cone_angles_deg(inclined)
    blind = friction_cone_angles_deg(unknown)
    for side in ("left", "right"):
        np.testing.assert_array_equal(blind[side], known[side])
    largest = max(np.nanmax(known["left"]), np.nanmax(known["right"]))
    assert largest == pytest.approx(inclined.margins()["max_friction_angle_deg"], abs=1e-9)
    assert largest == pytest.approx(unknown.margins()["max_friction_angle_deg"], abs=1e-9)
    # independently, per sample: the angle from the step's own block normal
    s = inclined.samples
    vertical = []
    for i, (contacts, forces) in enumerate(zip(s.contacts, s.forces_W, strict=True)):
        for k, f in zip(contacts, forces, strict=True):
            n = inclined.terrain.blocks[inclined.steps[k].block_index].normal_W
            fn = f @ n
            ft = np.linalg.norm(f - fn * n)
            side = inclined.steps[k].stance
            assert known[side][i] == pytest.approx(np.degrees(np.arctan2(ft, fn)), abs=1e-9)
            vertical.append(np.degrees(np.arctan2(np.linalg.norm(f[:2]), f[2])))
    assert abs(max(vertical) - largest) > 1.0


def test_the_limit_rules_agree_on_numbers_and_arrays():
    """leg_outside and cone_outside, used by the planner's check (arrays) and the closed loop
    (numbers and arrays), against the rules written out."""
    r = DEFAULT_ROBOT
    lo, hi = r.leg_length_min_m, r.leg_length_max_m
    legs = [lo - 1e-3, lo, 0.5 * (lo + hi), hi, hi + 1e-8, math.nan]
    want = [True, False, False, False, True, True]
    assert [bool(leg_outside(x, r)) for x in legs] == want
    assert leg_outside(np.array(legs), r).tolist() == want
    mu = 0.5
    forces = [(100.0, 10.0), (100.0, 50.0), (100.0, 50.1), (-1.0, 0.0), (0.0, 0.0)]
    want = [ft > mu * fn + 1e-6 or fn < -1e-9 for fn, ft in forces]
    assert want == [False, False, True, True, False]
    assert [bool(cone_outside(fn, ft, mu)) for fn, ft in forces] == want
    fn, ft = np.array(forces).T
    assert cone_outside(fn, ft, mu).tolist() == want
