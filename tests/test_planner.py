"""Planner scenarios: forward, backward, turnaround, stop, steering, explicit keyframes, errors."""

import json
import math

import numpy as np
import pytest
from plan_checks import check_plan_document

from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model import orbital_energy
from psp_opt.model.frames import heading_frame, heading_frame_3d
from psp_opt.plan import Plan
from psp_opt.planning import (
    Keyframe,
    footholds_from_terrain,
    load_keyframes,
    plan_walk,
    turnaround_scenario,
)
from psp_opt.planning.automaton import Guard, reset_map
from psp_opt.planning.transition import NextOrbit
from psp_opt.terrain.generators import make_terrain


def _sagittal_state(plan, k, i):
    st = plan.steps[k]
    e, _ = heading_frame(st.heading_rad)
    p, v = plan.samples.com_W[i], plan.samples.com_velocity_W[i]
    return float(e @ (p[:2] - st.foot_W[:2])), float(e @ v[:2])


def test_single_support_keeps_the_keyed_orbital_energy():
    plan = plan_walk(make_terrain("convex", 12, 4), 12)
    for i, c in enumerate(plan.samples.contacts):
        if len(c) == 1 and c[0] > 0:
            st = plan.steps[c[0]]
            s, sd = _sagittal_state(plan, c[0], i)
            assert abs(orbital_energy(s, sd, 0.0, st.omega) - st.orbital_energy) < 1e-9


def test_lateral_velocity_vanishes_at_each_sagittal_apex_on_straight_walking():
    plan = plan_walk(make_terrain("stairs", 10, 0), 10, stop_at_end=False)
    t = plan.samples.t_s
    for st in plan.steps[1:-1]:
        # apex: sagittal position over the foot
        s = plan.samples.com_W[:, 0] - st.foot_W[0]
        sel = [i for i, c in enumerate(plan.samples.contacts) if c == (st.index,)]
        i = sel[int(np.argmin(np.abs(s[sel])))]
        assert abs(s[i]) < 0.01
        # |y'| at apex is at most what a 5 ms sampling offset explains
        assert abs(plan.samples.com_velocity_W[i, 1]) < 0.01, (st.index, t[i])


def test_backward_walking():
    t = make_terrain("flat", 8, 0)
    hints = footholds_from_terrain(t, 8, list(range(7, -1, -1)))
    plan = plan_walk(t, hints=hints, backward=True)
    assert np.all(np.diff([s.foot_W[0] for s in plan.steps]) < 0)
    mid = plan.samples.com_velocity_W[len(plan.samples) // 2, 0]
    assert mid < -0.3
    check_plan_document(json.loads(json.dumps(plan.to_dict())))


def test_backward_walking_retraces_the_path_by_default():
    plan = plan_walk(make_terrain("convex", 10, 1), 10, backward=True)
    xs = [s.foot_W[0] for s in plan.steps]
    assert xs[0] > xs[-1] and np.all(np.diff(xs) < 0)
    assert all(s.apex_velocity_mps <= 0 for s in plan.steps)
    check_plan_document(json.loads(json.dumps(plan.to_dict())))


def test_forward_to_backward_turnaround():
    t = make_terrain("flat", 8, 0)
    hints, kfs = turnaround_scenario(t, 4, 4)
    plan = plan_walk(t, hints=hints, keyframes=kfs)
    vx = plan.samples.com_velocity_W[:, 0]
    assert vx.max() > 0.4 and vx.min() < -0.4
    turn = plan.steps[4]
    assert turn.turnaround
    # during the turnaround step the CoM never passes over its foot
    sel = [i for i, c in enumerate(plan.samples.contacts) if c == (4,)]
    assert np.all(plan.samples.com_W[sel, 0] < turn.foot_W[0])
    check_plan_document(json.loads(json.dumps(plan.to_dict())))


def test_stop_at_end_brings_the_com_to_rest_over_the_foot():
    plan = plan_walk(make_terrain("flat", 6, 0), 6)
    v_end = np.linalg.norm(plan.samples.com_velocity_W[-1])
    assert v_end < 0.1
    last = plan.steps[-1]
    assert np.linalg.norm(plan.samples.com_W[-1, :2] - last.foot_W[:2]) < 0.03


def test_circular_walking_turns_and_is_consistent():
    plan = plan_walk(make_terrain("circular", 25, 2), 25)
    headings = [s.heading_rad for s in plan.steps]
    assert headings[-1] - headings[0] > math.radians(150)
    check_plan_document(json.loads(json.dumps(plan.to_dict())))


def test_explicit_keyframes_file(tmp_path):
    t = make_terrain("flat", 5, 0)
    f = tmp_path / "k.toml"
    rows = "".join(
        f"[[keyframes]]\napex_velocity = {v}\napex_height = 1.0\nheading = 0.0\n\n"
        for v in (0.5, 0.6, 0.7, 0.6, 0.0)
    )
    f.write_text(rows)
    kfs = load_keyframes(f)
    plan = plan_walk(t, keyframes=kfs)
    crossings = [_sampled_apex_velocities(plan, step) for step in plan.steps]
    # step 0 starts at its apex; steps 1-3 pass over their feet at the keyed velocity; the
    # last one is a stop: its CoM never passes over the foot
    assert crossings[0] == []
    v0 = float(plan.samples.com_velocity_W[0] @ heading_frame_3d(plan.steps[0].heading_rad)[0])
    assert v0 == pytest.approx(0.5, abs=1e-3)
    for got, keyed in zip(crossings[1:4], (0.6, 0.7, 0.6), strict=True):
        assert got == [pytest.approx(keyed, abs=1e-3)]
    assert crossings[4] == []


def _sampled_apex_velocities(plan, step) -> list[float]:
    """Sagittal CoM velocities (m/s) where the samples in contact with ``step`` cross the line
    over its foot forwards (linear interpolation between samples)."""
    samples = plan.samples
    e = heading_frame_3d(step.heading_rad)[0]
    rows = np.array([i for i, c in enumerate(samples.contacts) if step.index in c])
    s = (samples.com_W[rows] - step.foot_W) @ e
    v = samples.com_velocity_W[rows] @ e
    out = []
    for j in np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]:
        a = -s[j] / (s[j + 1] - s[j])
        out.append(float(v[j] + a * (v[j + 1] - v[j])))
    return out


def test_unjoinable_keyframes_name_the_step():
    t = make_terrain("flat", 5, 0)
    kfs = [
        Keyframe(0.6, 1.0, 0.0),
        Keyframe(0.6, 1.0, 0.0),
        Keyframe(3.5, 1.0, 0.0),
        Keyframe(0.6, 1.0, 0.0),
        Keyframe(0.0, 1.0, 0.0),
    ]
    with pytest.raises(InfeasiblePlanError, match="step 2"):
        plan_walk(t, keyframes=kfs)


def test_infeasible_limits_are_reported():
    from psp_opt.robot import RobotDescription

    weak = RobotDescription(flywheel_torque_max_nm=0.5)
    with pytest.raises(InfeasiblePlanError, match="flywheel_torque"):
        plan_walk(make_terrain("convex", 10, 0), 10, robot=weak)
    short = RobotDescription(leg_length_max_m=1.05)
    with pytest.raises(InfeasiblePlanError, match="leg_length"):
        plan_walk(make_terrain("convex", 10, 0), 10, robot=short)


def test_bad_arguments():
    t = make_terrain("flat", 5, 0)
    with pytest.raises(InvalidParameterError, match="n_steps"):
        plan_walk(t, -1)
    with pytest.raises(InvalidParameterError, match="speed_mps"):
        plan_walk(t, 5, speed_mps=float("nan"))
    with pytest.raises(InvalidParameterError, match="keyframe 0"):
        plan_walk(t, keyframes=[Keyframe(0.0, 1.0, 0.0)] * 5)


def test_guard_and_reset_map_of_the_automaton():
    plan = plan_walk(make_terrain("inclined", 6, 1), 6)
    for k in range(5):
        st, nx = plan.steps[k], plan.steps[k + 1]
        e, _ = heading_frame(nx.heading_rad)
        g = Guard(
            st.foot_W,
            st.heading_rad,
            NextOrbit(nx.heading_rad, float(e @ nx.foot_W[:2]), nx.omega, nx.orbital_energy),
        )
        p, v = st.transition_com_W, st.transition_com_velocity_W
        assert g.contains(p, v, tol=1e-8)
        p2, v2 = reset_map(p, v, nx.surface)
        assert abs(p2[2] - nx.surface.height(p2[0], p2[1])) < 1e-9
        assert abs(v2[2] - (nx.surface.a * v2[0] + nx.surface.b * v2[1])) < 1e-12


def test_plan_json_roundtrip(tmp_path):
    plan = plan_walk(make_terrain("stairs", 4, 0), 4)
    path = tmp_path / "p.json"
    plan.to_json(path)
    back = Plan.from_json(path)
    assert len(back.steps) == 4
    np.testing.assert_allclose(back.samples.com_W, plan.samples.com_W)
    assert back.steps[2].stance == plan.steps[2].stance


@pytest.mark.parametrize("kind", ["inclined", "circular"])
def test_plan_from_designed_steps_reproduces_the_plan(kind):
    from psp_opt.planning import plan_from_steps, plan_to_specs

    t = make_terrain(kind, 25, 1)
    plan = plan_walk(t, 25)
    again = plan_from_steps(t, plan_to_specs(plan), start_com_W=plan.samples.com_W[0])
    np.testing.assert_allclose(again.samples.com_W, plan.samples.com_W, atol=1e-9)


def test_designed_steps_with_a_height_gap_are_rejected():
    from dataclasses import replace

    from psp_opt.model import CoMSurface
    from psp_opt.planning import plan_from_steps, plan_to_specs

    t = make_terrain("convex", 6, 0)
    specs = plan_to_specs(plan_walk(t, 6))
    s = specs[3].surface
    specs[3] = replace(specs[3], surface=CoMSurface(s.a, s.b, s.c + 0.01))
    with pytest.raises(InfeasiblePlanError, match="com_height_continuity at step 3"):
        plan_from_steps(t, specs)


def test_binding_step_width_limit_is_reported():
    from psp_opt.robot import RobotDescription

    narrow = RobotDescription(step_width_max_m=0.24)
    plan = plan_walk(make_terrain("convex", 12, 0), 12, robot=narrow)
    bound = [s for s in plan.steps if "step_width_max" in s.binding]
    assert bound, "expected the 0.24 m width limit to bind somewhere on convex steps"
    assert any("step_width_max" in w for w in plan.warnings)
    for s in bound:
        prev = plan.steps[s.index - 1]
        _, nrm = heading_frame(s.heading_rad)
        assert abs(abs(nrm @ (s.foot_W[:2] - prev.foot_W[:2])) - 0.24) < 1e-9


def test_contact_forces_are_smooth_across_dual_support():
    plan = plan_walk(make_terrain("inclined", 10, 2), 10)
    s = plan.samples
    per_foot = {}
    for i, (c, f) in enumerate(zip(s.contacts, s.forces_W, strict=True)):
        for k, fk in zip(c, f, strict=True):
            per_foot.setdefault(k, []).append((i, fk))
    weight = plan.robot.weight_n
    for k, rows in per_foot.items():
        idx = np.array([i for i, _ in rows])
        f = np.array([fk for _, fk in rows])
        assert np.all(np.diff(idx) == 1), f"foot {k} contact is not one interval"
        # no jumps: 5 ms apart the force changes by a few percent of the weight at most
        assert np.abs(np.diff(f, axis=0)).max() < 0.1 * weight, k


def test_malformed_plan_documents_are_rejected_with_a_clear_error(tmp_path):
    from psp_opt.errors import FileFormatError

    doc = plan_walk(make_terrain("flat", 4, 0), 4).to_dict()
    short = json.loads(json.dumps(doc))
    short["samples"]["com"] = short["samples"]["com"][:5]
    with pytest.raises(FileFormatError, match="samples.com has 5 rows"):
        Plan.from_dict(short)
    wrong = json.loads(json.dumps(doc))
    wrong["samples"]["contacts"][10] = [7]
    with pytest.raises(FileFormatError, match="outside the 4 steps"):
        Plan.from_dict(wrong)
    with pytest.raises(FileFormatError, match="not a psp-plan/1"):
        Plan.from_dict({"format": "psp-sim/1"})


def test_heuristic_apex_is_lowered_when_a_leg_would_overstretch():
    t = make_terrain("convex", 25, 9)  # a 0.3 m step down onto the final stop
    plan = plan_walk(t, 25)
    assert any("apex height lowered" in w for w in plan.warnings)
    check_plan_document(json.loads(json.dumps(plan.to_dict())))
    # explicit keyframes are never changed: the same walk given explicitly is planned with
    # CoM surfaces through every apex (the keyed slopes keep the legs in range), no apex lowered
    from psp_opt.planning import footholds_from_terrain, heuristic_keyframes

    kfs = heuristic_keyframes(t, footholds_from_terrain(t, 25))
    keyed = plan_walk(t, keyframes=kfs)
    assert not any("apex height lowered" in w for w in keyed.warnings)
    assert [s.keyed_apex_height_m for s in keyed.steps] == [k.apex_height_m for k in kfs]
    for s in keyed.steps[:-1]:
        assert abs(s.achieved_apex_height_m - s.keyed_apex_height_m) < 1e-3, s.index
    assert keyed.margins()["leg_length_max_m"] <= keyed.robot.leg_length_max_m
