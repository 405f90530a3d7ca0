"""Keyframe NLP: closed forms vs the planner's, solved plans pass the checker, clear errors."""

import json
import math

import numpy as np
import pytest
from plan_checks import check_plan_document

from psp_opt.cli import main
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model import time_to_position
from psp_opt.model.frames import heading_frame
from psp_opt.optim.collocation import solve_collocation
from psp_opt.optim.keyframe_nlp import (
    KeyframeNlp,
    apex_orbit_state,
    design_from_plan,
    get_nlp,
    optimize_plan,
    optimize_plan_details,
    orbit_time,
)
from psp_opt.planning import footholds_from_terrain, plan_walk
from psp_opt.planning.transition import NextOrbit, find_transition
from psp_opt.robot import RobotDescription
from psp_opt.terrain.generators import make_terrain

EXACT = ("orbit_intersection", "com_height_continuity")


@pytest.mark.parametrize("kind", ["convex", "inclined", "circular"])
def test_nlp_transitions_agree_with_find_transition(kind):
    terrain = make_terrain(kind, 10, 3)
    hints = footholds_from_terrain(terrain, 10)
    plan = plan_walk(terrain, 10)
    design = design_from_plan(plan, hints)
    nlp = get_nlp(10)
    _, violations, _ = nlp.evaluate(design, nlp.problem_data(terrain, hints))
    assert not [c for c in violations if c.name in EXACT]
    g = plan.robot.gravity_mps2
    for k in range(9):
        st, nx = plan.steps[k], plan.steps[k + 1]
        e, n = heading_frame(st.heading_rad)
        # the NLP's closed-form state at the transition position s+
        w = math.sqrt(g / design.apex_height_m[k])
        P, V = apex_orbit_state(
            st.foot_W[:2],
            e,
            n,
            design.apex_velocity_mps[k],
            w,
            design.lateral_offset_m[k],
            design.transition_after_m[k],
        )
        # the planner's closed-form guard on the same design, from step k's apex state
        e1, _ = heading_frame(nx.heading_rad)
        orbit = NextOrbit(nx.heading_rad, float(e1 @ nx.foot_W[:2]), nx.omega, nx.orbital_energy)
        arc = _apex_arc(plan, k)
        t = find_transition(arc, orbit, st.heading_rad)
        Pf, Vf, _ = arc.state_at(t)
        np.testing.assert_allclose(P, Pf[:2], atol=1e-9)
        np.testing.assert_allclose(V, Vf[:2], atol=1e-9)
        np.testing.assert_allclose(Pf, st.transition_com_W, atol=1e-9)


def _apex_arc(plan, k):
    """Step k's single-support arc restarted at its apex (CoM over the foot sagittally)."""
    from psp_opt.planning.arc import SingleSupportArc

    st = plan.steps[k]
    e, n = heading_frame(st.heading_rad)
    p = np.array([*(st.foot_W[:2] + st.lateral_apex_offset_m * n), 0.0])
    p[2] = st.surface.height(p[0], p[1])
    v = np.array([*(st.apex_velocity_mps * e), 0.0])
    v[2] = st.surface.a * v[0] + st.surface.b * v[1]
    return SingleSupportArc(0.0, p, v, st.foot_W, st.surface, st.omega)


def test_orbit_time_matches_time_to_position():
    rng = np.random.default_rng(0)
    for _ in range(200):
        v, w = rng.uniform(0.1, 1.5), rng.uniform(2.5, 4.0)
        s0, s1 = np.sort(rng.uniform(-0.4, 0.4, 2))
        sd0 = math.sqrt(v * v + (w * s0) ** 2)
        expected = time_to_position(s0, sd0, s1, 0.0, w)
        assert abs(float(orbit_time(v, w, s0, s1)) - expected) < 1e-12


@pytest.mark.parametrize("kind,seed", [("convex", 2), ("inclined", 7), ("circular", 2)])
def test_optimised_plan_passes_the_checker_and_beats_the_warm_start(kind, seed):
    terrain = make_terrain(kind, 12, seed)
    res = optimize_plan_details(terrain, 12)
    doc = json.loads(json.dumps(res.plan.to_dict()))
    check_plan_document(doc)
    opt = doc["optimizer"]
    assert opt["status"] == "Solve_Succeeded" and opt["iterations"] > 0
    assert opt["solve_seconds"] > 0 and math.isfinite(opt["objective"])
    # the warm start (heuristic plan) is feasible for the NLP, so the optimum is no worse
    nlp = get_nlp(12)
    data = nlp.problem_data(terrain, footholds_from_terrain(terrain, 12))
    _, warm_violations, _ = nlp.evaluate(res.warm_start, data)
    assert not warm_violations
    assert res.solution.objective <= res.warm_start_objective + 1e-9
    assert not res.solution.violations
    # the plan realises the NLP's design exactly (closed forms on both sides)
    hints = footholds_from_terrain(terrain, 12)
    back = design_from_plan(res.plan, hints)
    d = res.solution.design
    np.testing.assert_allclose(back.transition_after_m, d.transition_after_m, atol=1e-7)
    np.testing.assert_allclose(back.apex_height_m, d.apex_height_m, atol=1e-7)
    np.testing.assert_allclose(back.foot_shift_m, d.foot_shift_m, atol=1e-7)


def test_nlp_cache_keeps_the_most_recently_used_problems():
    from dataclasses import replace

    from psp_opt.optim import keyframe_nlp
    from psp_opt.optim.keyframe_nlp import KeyframeNlpOptions

    size = keyframe_nlp.NLP_CACHE_SIZE
    keys = [replace(KeyframeNlpOptions(), max_iterations=1000 + i) for i in range(size + 3)]
    built = [get_nlp(2, options=o) for o in keys[:size]]
    assert get_nlp(2, options=keys[0]) is built[0]  # keys[0] is now the most recent
    for o in keys[size:]:
        get_nlp(2, options=o)
    cached = keyframe_nlp._NLP_CACHE
    assert len(cached) == size
    # the three least recently used went: keys[1..3], not keys[0]
    assert get_nlp(2, options=keys[0]) is built[0]
    assert get_nlp(2, options=keys[4]) is built[4]
    fresh = get_nlp(2, options=keys[1])
    assert fresh is not built[1] and fresh.options == keys[1]
    assert len(cached) == size


def test_nlp_is_built_once_and_reused():
    a = get_nlp(8)
    t1, t2 = make_terrain("concave", 8, 1), make_terrain("inclined", 8, 2)
    p1 = optimize_plan(t1, 8)
    p2 = optimize_plan(t2, 8, robustness_weight=3.0)
    assert get_nlp(8) is a
    assert p1.extra["optimizer"]["build_seconds"] == p2.extra["optimizer"]["build_seconds"]
    # a larger robustness weight buys a larger smallest recoverability margin
    p3 = optimize_plan(t2, 8, robustness_weight=0.0)
    assert min(p2.extra["optimizer"]["recoverability_sigma_max"]) > min(
        p3.extra["optimizer"]["recoverability_sigma_max"]
    )


def test_tiny_leg_range_is_reported_as_leg_length():
    robot = RobotDescription(leg_length_min_m=0.97, leg_length_max_m=1.03, apex_height_m=1.0)
    with pytest.raises(InfeasiblePlanError) as err:
        optimize_plan(make_terrain("convex", 6, 0), 6, robot=robot)
    assert "leg_length" in err.value.constraint
    assert err.value.step is not None
    assert "violated" in str(err.value)


def test_step_longer_than_the_limit_is_reported():
    robot = RobotDescription(step_length_max_m=0.25)
    with pytest.raises(InfeasiblePlanError) as err:
        optimize_plan(make_terrain("stairs", 6, 0), 6, robot=robot)
    assert "step_length_max" in err.value.constraint


def test_collocation_baseline_solves_the_same_problem():
    terrain = make_terrain("convex", 6, 1)
    hints = footholds_from_terrain(terrain, 6)
    # without the robustness terms: the keyframe NLP's (re-placement room) is not the
    # baseline's (the flywheel-only push)
    res = optimize_plan_details(terrain, 6, robustness_weight=0.0)
    col = solve_collocation(terrain, hints, res.warm_start, robustness_weight=0.0)
    assert col.success and col.max_defect < 1e-6
    assert np.all(col.durations_s > 0)
    # same model: the apex velocities agree within the trapezoidal discretisation error
    assert np.max(np.abs(col.apex_velocity_mps - res.solution.design.apex_velocity_mps)) < 0.05


def test_cli_optimize(tmp_path, capsys):
    out = tmp_path / "p.json"
    rc = main(
        ["optimize", "--terrain", "circular", "--steps", "6", "--seed", "1", "--out", str(out)]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    check_plan_document(doc)
    assert set(doc["optimizer"]) >= {"status", "solve_seconds", "iterations", "objective"}
    assert "optimised 6 steps" in capsys.readouterr().out
    bad = main(["optimize", "--terrain", "convex", "--steps", "5", "--speed", "nan", "--out", "x"])
    assert bad == 2
    bad = main(
        [
            "optimize",
            "--terrain",
            "convex",
            "--steps",
            "5",
            "--robustness-weight",
            "-1",
            "--out",
            "x",
        ]
    )
    assert bad == 2
    assert "robustness-weight" in capsys.readouterr().err


def test_bad_sizes_are_rejected():
    with pytest.raises(InvalidParameterError, match="at least 2 steps"):
        KeyframeNlp(1)


def test_recoverable_push_is_exactly_what_the_flywheel_absorbs():
    """A push of dv at apex, braked by tau_max up to the transition, lands on the nominal orbit."""
    from psp_opt.model import orbital_energy, propagate_1d, time_to_position
    from psp_opt.optim.keyframe_nlp import recoverable_push
    from psp_opt.robot import DEFAULT_ROBOT as R

    v, h, s_after = 0.55, 0.97, 0.21
    w = np.sqrt(R.gravity_mps2 / h)
    dv = float(recoverable_push(v, h, s_after, R))
    pivot = R.flywheel_torque_max_nm / R.weight_n  # tau_y = tau_max shifts the pivot forward
    t = time_to_position(0.0, v + dv, s_after, pivot, w)
    st = propagate_1d(0.0, v + dv, pivot, w, [t])
    e_end = float(orbital_energy(st.position[0], st.velocity[0], 0.0, w))
    assert abs(e_end - v * v) < 1e-10
    # and it shrinks with speed: faster walking absorbs smaller velocity pushes
    assert recoverable_push(0.8, h, s_after, R) < dv < recoverable_push(0.3, h, s_after, R)
