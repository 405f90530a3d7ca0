"""The two-stage robust layer in Drake: DP first stage, Eq. (16) re-placement, log physics."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.plan_adapter import parse_push, simulate_plan  # noqa: E402
from psp_opt.sim.robust import build_recovery  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def convex_plan():
    return plan_walk(make_terrain("convex", 5, 1), 5)


@pytest.fixture(scope="module")
def push_plan():
    """Seven steps: the push at step 2 is absorbed before the stop (see psp_opt.sim.robust)."""
    return plan_walk(make_terrain("convex", 7, 1), 7)


def _heading(plan, k):
    h = plan.steps[k].heading_rad
    return np.array([math.cos(h), math.sin(h)])


def test_recovery_is_neutral_on_the_planned_orbit(convex_plan):
    """Mid single support the plan is on its orbit: recoverable, no correction, no shift."""
    plan = convex_plan
    rec = build_recovery(plan)
    S = plan.samples
    assert set(rec) == set(range(len(plan.steps) - 1))
    for k, r in rec.items():
        st = plan.steps[k]
        t_ss = plan.steps[k - 1].liftoff_time_s if k > 0 else 0.0
        t_mid = 0.5 * (t_ss + st.transition_time_s - 0.1)
        i = int(np.searchsorted(S.t_s, t_mid))
        q, qd = r.state(S.com_W[i], S.com_velocity_W[i])
        assert abs(r.sigma(q, qd)) < 1e-5
        assert r.is_recoverable(q, qd)
        da, om, tau, _ = r.acceleration_correction_W(q, qd, plan.robot.mass_kg, G)
        assert np.abs(da).max() < 1e-6 and om == pytest.approx(st.omega) and tau == 0.0
        assert abs(r.sagittal_replacement(q, qd, 0.7)) < 0.01
        # Faster than planned (a forward push): out of the bundle, a longer next step
        # (except before the stopping step, which keeps its foot).
        assert not r.is_recoverable(q, qd + 0.4)
        if plan.steps[k + 1].apex_velocity_mps > 0:
            assert r.sagittal_replacement(q, qd + 0.4, 0.7) > 0.015


def _window_force_balance(res, push=None, window=10):
    """Per window: mean measured ground force + push vs m (dv/dt + g) (N), shape (W, 3)."""
    f = res.contact_forces_W["left"] + res.contact_forces_W["right"]
    t = res.t_s
    out = []
    for i in range(window, len(t) - window, window):  # the first 0.1 s settles the contacts
        j = i + window
        applied = np.zeros(3)
        if push is not None:
            on = (t[i:j] >= push.t_s) & (t[i:j] < push.t_s + push.duration_s)
            applied = np.asarray(push.force_W) * on.mean()
        lhs = f[i:j].mean(axis=0) + applied
        rhs = res.mass_kg * ((res.com_velocity_W[j] - res.com_velocity_W[i]) / (t[j] - t[i]))
        rhs[2] += res.mass_kg * G
        out.append(lhs - rhs)
    return np.array(out)


def _check_log_physics(res, push=None):
    weight = res.mass_kg * G
    err = _window_force_balance(res, push)
    # Newton on the whole robot over 0.1 s windows (left Riemann sums of 10 ms samples).
    assert np.abs(err).max() < 0.08 * weight
    assert np.sqrt((err**2).mean()) < 0.03 * weight
    # Coulomb cone of mu = 1 at every loaded contact, and (almost) never at its edge (sliding).
    assert res.friction_ratio.max() <= 1.0 + 1e-6
    assert (res.friction_ratio > 0.99).mean() < 0.02
    # Loaded contacts (> 5 % of m g) never slide, at any control tick (soft landings).
    assert res.friction_ratio_ticks.size > 100
    assert res.friction_ratio_ticks.max() < 0.95
    for td in res.touchdowns:
        assert np.linalg.norm(td.actual_W - td.planned_W) < 0.03


def test_walks_rough_terrain_with_robust_layer_and_consistent_log(convex_plan):
    plan = convex_plan
    res = simulate_plan(plan)
    assert not res.fell
    assert [td.step for td in res.touchdowns] == list(range(1, len(plan.steps) + 1))
    _check_log_physics(res)
    # The first stage ran in single support and kept the state near the orbit.
    fs = res.first_stage
    assert len(fs) > 100 and set(fs[:, 1].astype(int)) >= {1, 2, 3}
    assert np.median(np.abs(fs[:, 2])) < 2e-3
    assert np.all(np.abs(fs[:, 4]) <= plan.robot.flywheel_torque_max_nm + 1e-9)


def test_sagittal_push_on_rough_terrain_replaces_next_foot_eq16(push_plan):
    """Example 4 in Drake: pushed out of the bundle, the next foot moves forward (Eq. 16)."""
    plan = push_plan
    push = parse_push("step=2,force=180,direction=sagittal,duration=0.1", plan)
    res = simulate_plan(plan, [push])
    assert not res.fell
    _check_log_physics(res, push)
    fs = res.first_stage
    pushed = fs[(fs[:, 0] > push.t_s + push.duration_s) & (fs[:, 1] == 2)]
    assert (pushed[:, 5] < 0.5).any() and pushed[:, 2].max() > 5e-3  # left R(eps), faster
    td = next(td for td in res.touchdowns if td.step == 3)
    e = _heading(plan, 2)
    assert td.replaced and float(e @ (td.planned_W - td.plan_W)[:2]) > 0.03
    # psp-sim/1 records the re-placed foothold as `planned`, the plan's as `plan_foothold`.
    d = res.to_dict()["touchdowns"]
    rec = next(r for r in d if r["step"] == 3)
    assert rec["planned"] == pytest.approx(td.planned_W.tolist())
    assert rec["plan_foothold"] == pytest.approx(plan.steps[3].foot_W.tolist())
    assert rec["replaced"] is True


def test_lateral_push_on_rough_terrain_replaces_next_foot_sideways(push_plan):
    """Example 5 in Drake: a 10 N s lateral push; the next foot steps out the push's way."""
    plan = push_plan
    push = parse_push("step=2,force=100,direction=lateral,duration=0.1", plan)
    res = simulate_plan(plan, [push])
    assert not res.fell
    _check_log_physics(res, push)
    td = next(td for td in res.touchdowns if td.step == 3)
    n = np.array([-_heading(plan, 2)[1], _heading(plan, 2)[0]])
    assert td.replaced and float(n @ (td.planned_W - td.plan_W)[:2]) > 0.05
    # The lateral DP acted on the pushed step (tau_x on the roll wheel, within its limit).
    fs = res.first_stage
    tau_x = fs[fs[:, 1] == 2, 6]
    assert np.abs(tau_x).max() > 1.0
    assert np.abs(fs[:, 6]).max() <= plan.robot.flywheel_torque_max_nm + 1e-9


def test_lateral_dp_policies_follow_the_planned_lateral_orbit(convex_plan):
    """Each step's lateral DP starts after the lateral turnaround and is neutral on the plan."""
    plan = convex_plan
    rec = build_recovery(plan)
    S = plan.samples
    assert all(r.lateral is not None for r in rec.values())
    for k, r in rec.items():
        lat, st = r.lateral, plan.steps[k]
        off = st.lateral_apex_offset_m
        assert lat.policy.parameters.axis == "lateral"
        assert np.sign(lat.stop_m - lat.start_m) == np.sign(off)
        # On the plan's single-support samples inside the stage range: no correction.
        t_ss = plan.steps[k - 1].liftoff_time_s if k > 0 else 0.0
        on = (S.t_s > t_ss) & (S.t_s < st.transition_time_s - 0.05)
        hits = 0
        for i in np.nonzero(on)[0]:
            ll = float(r.n_W @ S.com_W[i, :2])
            lld = float(r.n_W @ S.com_velocity_W[i, :2])
            if lat.active(ll, lld):
                assert abs(lat.sigma(ll, lld)) < lat.policy.parameters.epsilon
                hits += 1
        assert hits > 0
