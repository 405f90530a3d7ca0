"""The closed-form transitions and lateral feet against the demo's numerical method.

Checks both ways: the planner's closed forms (psp_opt.planning.transition / lateral) and
the Euler + polynomial-fit + secant baseline (bench/numerical_baseline.py) must agree on
the same plan inputs, and the baseline's residual must shrink with its time step (so the
residual is its discretisation, not a closed-form error).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.numerical_baseline import (  # noqa: E402
    LATERAL_TOL_MPS,
    axes,
    cases_from_plan,
    closed_form_transition,
    integrate,
    numerical_transition,
)
from psp_opt.planning.keyframes import turnaround_scenario  # noqa: E402
from psp_opt.planning.planner import plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

STRAIGHT_KINDS = ("flat", "stairs", "convex", "concave", "inclined")


@pytest.fixture(scope="module")
def straight_cases():
    cases = []
    for kind in STRAIGHT_KINDS:
        plan = plan_walk(make_terrain(kind, 10, 1), 10)
        cases += cases_from_plan(plan)
    assert all(c.straight for c in cases)
    return cases


def test_loop_and_vectorised_integrators_agree():
    for h in (1e-4, -1e-4):
        x1, v1 = integrate(0.1, -0.4, 0.25, 3.1, h, 5000, "loop")
        x2, v2 = integrate(0.1, -0.4, 0.25, 3.1, h, 5000, "vectorised")
        np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-10)
        np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-10)


def test_integrator_matches_the_pendulum_closed_form():
    w, x0, v0, foot, n, h = 3.0, 0.1, 0.5, 0.3, 8000, 1e-4
    x, v = integrate(x0, v0, foot, w, h, n, "loop")
    t = n * h
    xe = foot + (x0 - foot) * math.cosh(w * t) + v0 / w * math.sinh(w * t)
    assert abs(x[-1] - xe) < 3e-3 * abs(xe - foot)  # first order in w dt


def test_cases_rebuild_the_planned_transitions(straight_cases):
    for c in straight_cases:
        cf = closed_form_transition(c)
        e, nrm = axes(c.nxt.heading_rad)
        assert abs(cf.s_m - float(e @ c.planned_transition_W[:2])) < 1e-9
        if not c.next_binding:  # a step-width clamp would move the planned foot
            assert abs(cf.lateral_foot_m - float(nrm @ c.planned_foot_W[:2])) < 1e-9


@pytest.mark.parametrize("method", ["vectorised", "loop"])
def test_numerical_baseline_agrees_with_closed_form(straight_cases, method):
    cases = straight_cases if method == "vectorised" else straight_cases[::7]
    n_lateral = 0
    for c in cases:
        cf = closed_form_transition(c)
        nb = numerical_transition(c, method)
        assert abs(nb.s_m - cf.s_m) < 1e-3, (c.terrain_kind, c.step)
        assert abs(nb.sd_mps - cf.sd_mps) < 5e-3, (c.terrain_kind, c.step)
        assert abs(nb.t_s - cf.t_s) < 2e-3, (c.terrain_kind, c.step)
        if math.isfinite(cf.time_to_apex_s):
            assert abs(nb.time_to_apex_s - cf.time_to_apex_s) < 2e-3
            assert nb.converged and nb.iterations <= 20
            assert abs(nb.lateral_foot_m - cf.lateral_foot_m) < 3e-3, (c.terrain_kind, c.step)
            n_lateral += 1
        else:  # stop: no apex, no lateral search
            assert math.isnan(nb.lateral_foot_m)
    assert n_lateral >= len(cases) // 2


def test_baseline_residual_is_first_order_in_its_step(straight_cases):
    c = next(c for c in straight_cases if c.step == 3)
    cf = closed_form_transition(c)
    errs = []
    for dt in (2e-4, 1e-4, 5e-5):
        nb = numerical_transition(c, "vectorised", dt)
        errs.append(
            (
                abs(nb.s_m - cf.s_m),
                abs(nb.time_to_apex_s - cf.time_to_apex_s),
                abs(nb.lateral_foot_m - cf.lateral_foot_m),
            )
        )
    errs = np.array(errs)
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 1.6) & (ratios < 2.5)), ratios


def test_lateral_search_meets_its_tolerance(straight_cases):
    c = next(c for c in straight_cases if c.step == 2)
    nb = numerical_transition(c, "loop")
    # replay the found foot with the closed form from the baseline's own transition state
    w, T = c.nxt.omega, nb.time_to_apex_s
    d0 = nb.l_m - nb.lateral_foot_m
    v_apex = w * d0 * math.sinh(w * T) + nb.ld_mps * math.cosh(w * T)
    assert abs(v_apex) < LATERAL_TOL_MPS


def test_turnaround_transition_agrees():
    terrain = make_terrain("flat", 6, 0)
    hints, kfs = turnaround_scenario(terrain, 3, 2)
    plan = plan_walk(terrain, hints=hints, keyframes=kfs)
    cases = [c for c in cases_from_plan(plan) if c.straight]
    assert any(c.nxt.energy < 0.0 for c in cases)
    for c in cases:
        cf = closed_form_transition(c)
        nb = numerical_transition(c, "vectorised")
        # near a turning point x'(x) has a square-root tip that a quintic fits poorly:
        # the baseline is ~1 mm off there, against ~0.03 mm on ordinary steps
        assert abs(nb.s_m - cf.s_m) < 2e-3, c.step
        assert abs(nb.sd_mps - cf.sd_mps) < 5e-3, c.step
        if math.isfinite(cf.time_to_apex_s):
            assert abs(nb.lateral_foot_m - cf.lateral_foot_m) < 3e-3, c.step


def test_heading_change_is_rejected():
    plan = plan_walk(make_terrain("circular", 4, 0), 4)
    curved = [c for c in cases_from_plan(plan) if not c.straight]
    assert curved
    with pytest.raises(ValueError):
        numerical_transition(curved[0])
