"""The robust controller in Drake: the same RobustController as the reduced-order loop, its
decisions under a push, and the physics of the pushed runs."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop  # noqa: E402
from psp_opt.control.robust_controller import RobustController  # noqa: E402
from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.plan_adapter import parse_push, simulate_plan  # noqa: E402
from psp_opt.sim.robust import DRAKE_OPTIONS, RobustLayer  # noqa: E402
from psp_opt.sim.simulate import SimulationConfig  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

G = 9.81
FINE_LOG = SimulationConfig(log_period_s=0.002)
"""Pushed runs log at the control rate: a landing's impact peak sampled every 10 ms weighs
10 ms in the window sums of the force balance (50-60 N off over 0.1 s), every 2 ms 2 ms."""


@pytest.fixture(scope="module")
def convex_plan():
    return plan_walk(make_terrain("convex", 5, 1), 5)


@pytest.fixture(scope="module")
def push_plan():
    """Seven steps on convex ground: a push at step 2 is recovered before the stop."""
    return plan_walk(make_terrain("convex", 7, 1), 7)


@pytest.fixture(scope="module")
def forward_runs(push_plan):
    """One 180 N, 0.1 s forward push at mid-stance of step 2 in both loops, the controller
    with the same options in both (Drake's: its detection thresholds decide when the horizon
    is planned; with the reduced loop's own, it plans 37 ms earlier, mid-pulse, and takes a
    quick short step onto the stance's block instead)."""
    plan = push_plan
    push = parse_push("step=2,force=180,direction=sagittal,duration=0.1,phase=0.5", plan)
    drake = simulate_plan(plan, [push], FINE_LOG)
    reduced = simulate_plan_closed_loop(
        plan,
        [Disturbance.force_pulse(180.0, 0.1, "sagittal", step=2, phase=0.5)],
        DRAKE_OPTIONS,
    )
    return push, drake, reduced


def _heading(plan, k):
    h = plan.steps[k].heading_rad
    return np.array([math.cos(h), math.sin(h)])


def _window_force_balance(res, push=None, window_s=0.1):
    """Per window: mean measured ground force + push vs m (dv/dt + g) (N), shape (W, 3)."""
    window = int(round(window_s / (res.t_s[1] - res.t_s[0])))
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


def _check_log_physics(res, push=None, landing_m=0.03):
    weight = res.mass_kg * G
    err = _window_force_balance(res, push)
    # Newton on the whole robot over 0.1 s windows (left Riemann sums of 10 ms samples).
    assert np.abs(err).max() < 0.08 * weight
    assert np.sqrt((err**2).mean()) < 0.03 * weight
    # Coulomb cone of mu = 1 at every loaded contact, and (almost) never at its edge (sliding).
    assert res.friction_ratio.max() <= 1.0 + 1e-6
    assert (res.friction_ratio > 0.99).mean() < 0.02
    # Loaded contacts (> 5 % of m g) do not slide at any control tick, except in the impact
    # of a landing (a re-placed foot retargeted late in its swing lands moving sideways).
    r = res.friction_ratio_ticks
    assert r.size > 100
    t_tick = res.wheel_ticks[: r.size, 0]
    landings = np.array([td.t_s for td in res.touchdowns])
    for t in t_tick[r >= 0.95]:
        assert np.min(np.abs(t - landings)) <= 0.0045, f"a loaded contact slides at t = {t} s"
    assert (r >= 0.95).sum() <= 2 * max(1, sum(td.replaced for td in res.touchdowns))
    # Every foot lands where the controller sent it.
    for td in res.touchdowns:
        assert np.linalg.norm(td.actual_W - td.planned_W) < landing_m


def test_the_drake_layer_drives_the_reduced_loops_controller(convex_plan):
    """The Drake layer holds the one RobustController; on the planned orbit its first stage
    changes nothing, and it asks for no recovery."""
    plan = convex_plan
    layer = RobustLayer(plan)
    assert type(layer.controller) is RobustController
    S = plan.samples
    for k in range(1, len(plan.steps) - 1):
        t_ss = plan.steps[k - 1].liftoff_time_s
        t_mid = 0.5 * (t_ss + plan.steps[k].transition_time_s - 0.1)
        i = int(np.searchsorted(S.t_s, t_mid))
        out = layer.tick(S.t_s[i], [k], S.com_W[i], S.com_velocity_W[i], t_ss)
        assert out.target is None and np.abs(out.delta_acceleration_W).max() < 1e-6
        assert out.command.omega == pytest.approx(plan.steps[k].omega, abs=1e-9)
        assert not out.command.recovering
    assert not [e for e in layer.events if e["kind"] in ("outside_R", "recovery")]


def test_unpushed_rough_walk_tracks_the_plan_without_recoveries(convex_plan):
    plan = convex_plan
    res = simulate_plan(plan)
    assert not res.fell
    assert [td.step for td in res.touchdowns] == list(range(1, len(plan.steps) + 1))
    _check_log_physics(res, landing_m=0.01)
    assert not [e for e in res.recovery_events if e["kind"] in ("recovery", "tracking")]
    # The first stage ran in single support and kept the state near the orbit.
    fs = res.first_stage
    assert len(fs) > 100 and set(fs[:, 1].astype(int)) >= {1, 2, 3}
    assert np.all(fs[:, 5] == 1.0)  # plan tracking throughout
    assert np.median(np.abs(fs[:, 2])) < 2e-3


def test_one_push_takes_the_same_recovery_decisions_in_both_loops(push_plan, forward_runs):
    """The same push plans the same horizon: same blocks, footholds within 5 cm, switch
    times within 0.1 s; both loops recover, and Drake lands where its horizon said."""
    plan = push_plan
    push, drake, reduced = forward_runs
    assert not drake.fell
    first_d = next(e for e in drake.recovery_events if e["kind"] == "recovery")
    first_r = next(e for e in reduced.events if e["kind"] == "recovery")
    assert first_d["step"] == first_r["step"] == 3
    assert first_d["blocks"] == first_r["blocks"]
    fd, fr = np.array(first_d["footholds"]), np.array(first_r["footholds"])
    assert fd.shape == fr.shape
    assert np.abs(fd - fr).max() < 0.05
    assert np.abs(np.array(first_d["switch_times"]) - first_r["switch_times"]).max() < 0.1
    # the horizon steps forward of the plan (the push sped the CoM up)
    e = _heading(plan, 2)
    assert float(e @ (fd[0, :2] - plan.steps[3].foot_W[:2])) > 0.0
    # Drake's re-placed feet land within 3 cm of the controller's footholds, on their blocks
    replaced = [td for td in drake.touchdowns if td.replaced]
    assert replaced and replaced[0].step == 3
    for td in replaced:
        block = plan.terrain.block_index_at(td.actual_W[0], td.actual_W[1])
        assert block is not None
    _check_log_physics(drake, push)
    # after the horizon the plan resumes (shifted in time) and the walk ends standing
    assert any(ev["kind"] == "rejoined" for ev in drake.recovery_events)
    assert [td.step for td in drake.touchdowns][-1] == len(plan.steps)


def test_recovery_events_are_in_the_psp_sim_document(forward_runs):
    _, drake, _ = forward_runs
    doc = drake.to_dict()
    kinds = [e["kind"] for e in doc["recovery_events"]]
    assert "outside_R" in kinds and "recovery" in kinds and "replaced" in kinds
    rec = next(e for e in doc["recovery_events"] if e["kind"] == "recovery")
    assert len(rec["footholds"]) == len(rec["switch_times"]) == len(rec["blocks"])
    td = next(r for r in doc["touchdowns"] if r["step"] == 3)
    assert td["replaced"] is True


def test_lateral_push_steps_out_of_its_way(push_plan):
    """A 12 N s push to the left of step 2 (stance side right or left) moves a later foot
    left of the plan's, and the walk recovers."""
    plan = push_plan
    push = parse_push("step=2,force=120,direction=lateral,duration=0.1", plan)
    res = simulate_plan(plan, [push], FINE_LOG)
    assert not res.fell
    _check_log_physics(res, push)
    n = np.array([-_heading(plan, 2)[1], _heading(plan, 2)[0]])
    moved = [float(n @ (td.actual_W - td.plan_W)[:2]) for td in res.touchdowns if td.replaced]
    assert moved and max(moved) > 0.03
    assert any(e["kind"] == "recovery" for e in res.recovery_events)


def test_a_push_beyond_the_controller_is_reported_not_raised(convex_plan):
    """500 N backward for 0.1 s (1.7 m/s): the controller reports what failed; the run ends
    with a fall or the capture-point rule, never an exception (5 steps: the robot that
    stumbles on over the 7-step plan takes 4x as long to simulate)."""
    plan = convex_plan
    push = parse_push("step=2,force=-500,direction=sagittal,duration=0.1", plan)
    res = simulate_plan(plan, [push])
    kinds = [e["kind"] for e in res.recovery_events]
    assert "no_recovery" in kinds or "tracking" in kinds or res.fell
    for e in res.recovery_events:
        if e["kind"] == "no_recovery":
            assert e["constraint"]
