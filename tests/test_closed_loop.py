"""Closed-loop run of the robust hybrid controller along a plan (issue 3, second stage)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from psp_opt.cli import main
from psp_opt.control.closed_loop import (
    Disturbance,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from tests.plan_checks import check_plan_document


@pytest.fixture(scope="module")
def flat_plan():
    return plan_walk(make_terrain("flat", 8, 0), 8)


@pytest.fixture(scope="module")
def rough_plan():
    return plan_walk(make_terrain("convex", 8, 0), 8)


def _arc_starts(plan):
    """Start time of each single-support arc of the plan (step k: liftoff_{k-1} - half)."""
    half = plan.steps[0].liftoff_time_s - plan.steps[0].transition_time_s
    half = plan.steps[1].touchdown_time_s - (plan.steps[0].transition_time_s - 0.1) + 0.1
    return [0.0] + [st.liftoff_time_s - 0.1 for st in plan.steps[:-1]], half


@pytest.mark.parametrize("kind", ["flat", "convex"])
def test_no_push_reproduces_the_nominal_plan(kind, flat_plan, rough_plan):
    plan = flat_plan if kind == "flat" else rough_plan
    r = simulate_plan_closed_loop(plan)
    assert r.events == ()
    for a, b in zip(plan.steps, r.plan.steps, strict=True):
        np.testing.assert_allclose(b.foot_W, a.foot_W, atol=1e-12)
        if not math.isnan(a.transition_time_s):
            np.testing.assert_allclose(b.transition_com_W[:2], a.transition_com_W[:2], atol=1e-4)
            np.testing.assert_allclose(
                b.transition_com_velocity_W[:2], a.transition_com_velocity_W[:2], atol=1e-4
            )
    # single-support CoM at equal local times since each arc's start
    starts, _ = _arc_starts(plan)
    cl = r.plan.samples
    for k in range(len(plan.steps)):
        m = np.array([c == (k,) for c in plan.samples.contacts])
        t_loc = plan.samples.t_s[m] - starts[k]
        mc = np.array([c == (k,) for c in cl.contacts])
        tc = cl.t_s[mc] - r.plan.steps[k].touchdown_time_s
        keep = (t_loc > 0) & (t_loc < tc.max())
        for ax, tol in ((0, 2e-3), (1, 2e-3), (2, 0.06)):  # z: the documented height blend
            x = np.interp(t_loc[keep], tc, cl.com_W[mc, ax])
            np.testing.assert_allclose(x, plan.samples.com_W[m, ax][keep], atol=tol)
    check_plan_document(r.to_dict(), nominal=False)
    assert r.max_flywheel_torque_nm < plan.robot.flywheel_torque_max_nm


def test_small_push_is_absorbed_by_the_first_stage(flat_plan):
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.04, "sagittal", step=2)])
    assert not any(e["kind"] in ("outside_R", "replaced") for e in r.events)
    # sagittal footholds unchanged; the next foot unchanged too
    for a, b in zip(flat_plan.steps, r.plan.steps, strict=True):
        e = np.array([math.cos(a.heading_rad), math.sin(a.heading_rad)])
        assert float(e @ (b.foot_W[:2] - a.foot_W[:2])) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(r.plan.steps[3].foot_W, flat_plan.steps[3].foot_W, atol=1e-12)
    # the push moved sigma out of B(eps); by the transition it is back inside
    assert abs(r.sigma_at_transitions[2]) <= r.epsilon
    d = r.to_dict()
    assert d["disturbances"][0]["delta_velocity"][0] == pytest.approx(0.04)
    for piece in split_at_disturbances(d):
        check_plan_document(piece, nominal=False)


@pytest.mark.parametrize("kind", ["flat", "convex"])
def test_larger_push_replaces_the_foot_and_keeps_walking(kind, flat_plan, rough_plan):
    plan = flat_plan if kind == "flat" else rough_plan
    r = simulate_plan_closed_loop(plan, [Disturbance(0.4, "sagittal", step=2)])
    assert 3 in r.replaced_steps
    moved = float(r.plan.steps[3].foot_W[0] - plan.steps[3].foot_W[0])
    assert moved > 0.02  # the foot steps further forward
    d = r.to_dict()
    pieces = split_at_disturbances(d)
    assert len(pieces) == 2
    for piece in pieces:
        check_plan_document(piece, nominal=False)
    # the whole run passes too: the checker allows exactly the listed impulse's jump
    check_plan_document(d, nominal=False)
    d_hidden = dict(d, disturbances=[])
    with pytest.raises(AssertionError, match="velocity is not continuous"):
        check_plan_document(d_hidden, nominal=False)
    assert len(r.plan.steps) == len(plan.steps)
    assert r.plan.samples.com_velocity_W[-1, 0] < 0.2  # it stops at the end as planned


def test_lateral_push_replaces_the_lateral_foot(flat_plan):
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.2, "lateral", step=2)])
    dy = r.plan.steps[3].foot_W[1] - flat_plan.steps[3].foot_W[1]
    assert dy > 0.05  # pushed left, the next (left) foot goes further left
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_impossible_push_is_reported(flat_plan):
    with pytest.raises(InfeasiblePlanError) as exc:
        simulate_plan_closed_loop(flat_plan, [Disturbance(3.0, "sagittal", step=2)])
    assert exc.value.constraint in ("step_length_max", "leg_length", "final_stop")
    with pytest.raises(InfeasiblePlanError):
        simulate_plan_closed_loop(flat_plan, [Disturbance(1.0, "lateral", step=2)])
    with pytest.raises(InvalidParameterError):
        simulate_plan_closed_loop(flat_plan, [Disturbance(0.1, "sagittal", step=7)])
    with pytest.raises(InvalidParameterError):
        Disturbance(float("nan"), "sagittal", step=1)


def test_integration_matches_solve_ivp_with_the_same_controls(flat_plan):
    """Re-integrate one pushed step with the logged piecewise-constant controls."""
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.3, "sagittal", step=2)])
    d = r.to_dict()
    c = d["controls"]
    st = r.plan.steps[2]
    m, g = flat_plan.robot.mass_kg, flat_plan.robot.gravity_mps2
    t_push = d["disturbances"][0]["t"]
    tc = np.array(c["t"])
    sel = np.nonzero((np.array(c["step"]) == 2) & (tc > t_push))[0]
    t_end = st.transition_time_s
    s = r.plan.samples
    i0 = int(np.searchsorted(s.t_s, tc[sel[0]] - 1e-12))
    y0 = [s.com_W[i0, 0], s.com_velocity_W[i0, 0]]
    x_f, w_plan = st.foot_W[0], st.omega

    def f(t, y):
        j = sel[min(np.searchsorted(tc[sel], t, side="right") - 1, len(sel) - 1)]
        w, tau = c["omega"][j], c["tau_sagittal"][j]
        return [y[1], w * w * (y[0] - x_f - tau / (m * g))]

    breaks = list(tc[sel]) + [t_end]
    y = np.array(y0, dtype=float)
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        if b <= a:
            continue
        sol = solve_ivp(f, (a, b), y, rtol=1e-11, atol=1e-12, first_step=1e-5, max_step=1e-3)
        y = sol.y[:, -1]
    np.testing.assert_allclose(
        y, [st.transition_com_W[0], st.transition_com_velocity_W[0]], atol=1e-7
    )
    assert w_plan > 0


def test_cli_push(tmp_path, capsys):
    out = tmp_path / "push.json"
    png = tmp_path / "push.png"
    rc = main(
        [
            "push",
            "--terrain",
            "flat",
            "--steps",
            "6",
            "--push-step",
            "2",
            "--delta-v",
            "0.4",
            "--direction",
            "sagittal",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0 and out.is_file() and png.is_file()
    import json

    doc = json.loads(out.read_text())
    assert doc["format"] == "psp-plan/1" and len(doc["disturbances"]) == 1
    for bad in (["--push-step", "9"], ["--delta-v", "nan"], ["--steps", "-3"]):
        args = {"--push-step": "2", "--delta-v": "0.4", "--steps": "6"}
        args[bad[0]] = bad[1]
        argv = ["push", "--terrain", "flat", "--out", str(out)]
        for k, v in args.items():
            argv += [k, v]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err
