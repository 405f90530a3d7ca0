"""Explicit keyframes are met (paper Def. 4): checked from the psp-plan/1 JSON alone."""

import json
import tomllib

import numpy as np
import pytest
from apex_checks import check_keyframes_met, measured_apexes
from plan_checks import check_plan_document

from psp_opt.cli import main
from psp_opt.errors import InfeasiblePlanError, KeyframeError
from psp_opt.plan import Plan
from psp_opt.planning import (
    Keyframe,
    footholds_from_terrain,
    heuristic_keyframes,
    load_keyframes,
    plan_walk,
)
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import load_terrain
from psp_opt.terrain.generators import make_terrain

STAIR_ROBOT = RobotDescription(leg_length_max_m=1.6, step_length_max_m=1.0, step_width_max_m=0.8)
"""The limits the 12-step stair problem needs (issue 9)."""


def _write_stairs(tmp_path, tread_m: float, rise_m: float, heights, speeds):
    """A 12-step stair problem as files: 2 level blocks, 10 stairs; keyframes in TOML."""
    zs = [0.0, 0.0] + [rise_m * (i + 1) for i in range(10)]
    blocks = []
    for k, z in enumerate(zs):
        x0, x1 = k * tread_m - tread_m / 2, k * tread_m + tread_m / 2
        blocks.append({"corners": [[x0, -0.5, z], [x1, -0.5, z], [x1, 0.5, z], [x0, 0.5, z]]})
    path = [[k * tread_m, 0.0, 0.0] for k in range(12)]
    terrain = tmp_path / "stairs.json"
    terrain.write_text(json.dumps({"blocks": blocks, "path": path}))
    keyframes = tmp_path / "stairs_keyframes.toml"
    keyframes.write_text(
        "".join(
            f"[[keyframes]]\napex_velocity = {v}\napex_height = {h}\nheading = 0.0\n\n"
            for v, h in zip(speeds, heights, strict=True)
        )
    )
    return terrain, keyframes


def _read_keyframes(path) -> list[dict]:
    return tomllib.loads(path.read_text())["keyframes"]


def _roundtrip(plan) -> dict:
    return json.loads(json.dumps(plan.to_dict()))


def test_stair_problem_meets_its_keyframes(tmp_path):
    heights = [1.1, 1.15, 1.2, 1.25, 1.2, 1.25, 1.2, 1.15, 1.2, 1.25, 1.2, 1.1]
    speeds = [0.6, 0.7, 0.65, 0.6, 0.55, 0.6, 0.65, 0.7, 0.65, 0.6, 0.55, 0.0]
    tf, kf = _write_stairs(tmp_path, 0.7, 0.2, heights, speeds)
    terrain, kfs = load_terrain(tf), load_keyframes(kf)
    plan = plan_walk(terrain, keyframes=kfs, robot=STAIR_ROBOT)
    doc = _roundtrip(plan)
    assert check_keyframes_met(doc, _read_keyframes(kf)) < 1e-6
    check_plan_document(doc)
    # the default robot cannot take these steps: the error names the step and the limit
    with pytest.raises(KeyframeError) as err:
        plan_walk(terrain, keyframes=kfs)
    assert err.value.step == 1 and err.value.limit == "step_length_max_m"
    assert "keyframe 1 cannot be met" in str(err.value)


def test_keyframes_file_through_the_cli(tmp_path):
    heights = [1.0, 1.02, 1.05, 1.08, 1.05, 1.1, 1.05, 1.0, 1.08, 1.1, 1.05, 1.0]
    speeds = [0.5, 0.6, 0.55, 0.5, 0.45, 0.5, 0.55, 0.6, 0.55, 0.5, 0.45, 0.0]
    tf, kf = _write_stairs(tmp_path, 0.5, 0.15, heights, speeds)
    out = tmp_path / "plan.json"
    args = ["plan", "--terrain-file", str(tf), "--keyframes-file", str(kf), "--steps", "12"]
    assert main([*args, "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert check_keyframes_met(doc, _read_keyframes(kf)) < 1e-6
    check_plan_document(doc)


def _rough_keyframes(terrain, n: int) -> list[Keyframe]:
    """Apex heights alternating 1.05 / 0.97 m, speeds cycling 0.5-0.65 m/s, a stop."""
    hints = footholds_from_terrain(terrain, n)
    return [
        Keyframe(
            0.0 if k == n - 1 else 0.5 + 0.05 * (k % 4), 0.97 if k % 2 else 1.05, h.heading_rad
        )
        for k, h in enumerate(hints)
    ]


@pytest.mark.parametrize(("kind", "seed"), [("circular", 2), ("concave", 1), ("flat", 0)])
def test_rough_ground_with_varying_speeds_and_heights(kind, seed):
    terrain = make_terrain(kind, 12, seed)
    kfs = _rough_keyframes(terrain, 12)
    doc = _roundtrip(plan_walk(terrain, keyframes=kfs))
    rows = [{"apex_height": k.apex_height_m, "apex_velocity": k.apex_velocity_mps} for k in kfs]
    assert check_keyframes_met(doc, rows) < 1e-6
    worst = check_plan_document(doc)
    assert worst["cone_ratio"] <= 1.0


def test_heuristic_plans_report_keyed_and_achieved_apexes():
    plan = plan_walk(make_terrain("convex", 12, 4), 12)
    doc = _roundtrip(plan)
    got = measured_apexes(doc)
    misses = []
    for st, m in zip(doc["steps"][:-1], got, strict=False):
        assert st["apex"]["keyed"]["height"] == plan.robot.apex_height_m
        assert abs(st["apex"]["achieved"]["height"] - m[1]) < 1e-4
        assert abs(st["apex"]["achieved"]["velocity"] - st["apex_velocity"]) < 1e-9
        misses.append(st["apex"]["achieved"]["height"] - st["apex"]["keyed"]["height"])
    # the heuristic keeps its terrain-following surfaces: its apexes are not exact
    assert max(np.abs(misses)) > 0.01
    assert doc["steps"][-1]["apex"]["achieved"] is None  # the stop never reaches its apex
    again = Plan.from_dict(doc)
    assert again.steps[3].achieved_apex_height_m == plan.steps[3].achieved_apex_height_m


def test_unreachable_apex_height_names_the_step_and_the_limit():
    terrain = make_terrain("flat", 5, 0)
    kfs = [Keyframe(0.6, 1.0, 0.0)] * 2 + [Keyframe(0.6, 1.35, 0.0)] + [Keyframe(0.6, 1.0, 0.0)]
    with pytest.raises(InfeasiblePlanError, match="apex_height at step 2") as err:
        plan_walk(terrain, keyframes=[*kfs, Keyframe(0.0, 1.0, 0.0)])
    assert isinstance(err.value, KeyframeError) and err.value.limit == "leg_length_max_m"


def _alternating_keyframes(terrain, n: int, high: float, low: float) -> list[Keyframe]:
    """Apex heights alternating ``high`` / ``low`` (m), speeds cycling 0.5-0.65 m/s, a stop."""
    hints = footholds_from_terrain(terrain, n)
    return [
        Keyframe(0.0 if k == n - 1 else 0.5 + 0.05 * (k % 4), low if k % 2 else high, h.heading_rad)
        for k, h in enumerate(hints)
    ]


@pytest.mark.parametrize(
    ("kind", "seed", "high", "low"),
    [
        ("convex", 0, 1.0, 0.96),
        ("convex", 3, 1.0, 0.96),
        ("convex", 2, 1.02, 0.98),
        ("inclined", 0, 1.0, 0.96),
        ("inclined", 1, 1.02, 0.98),
        ("inclined", 7, 0.98, 0.94),
        ("convex", 3, 1.05, 0.97),  # the audit's keyframes: longer dual-support phases
        ("inclined", 2, 1.05, 0.97),
    ],
)
def test_rough_convex_and_inclined_ground_meets_alternating_keyframes(kind, seed, high, low):
    # issue 9: the slopes are chosen under hard limits (psp_opt.planning.keyed_slopes); the
    # penalty rows they replace left a leg or a cone on its bound on all of these
    terrain = make_terrain(kind, 12, seed)
    kfs = _alternating_keyframes(terrain, 12, high, low)
    doc = _roundtrip(plan_walk(terrain, keyframes=kfs))
    rows = [{"apex_height": k.apex_height_m, "apex_velocity": k.apex_velocity_mps} for k in kfs]
    assert check_keyframes_met(doc, rows) < 1e-6
    worst = check_plan_document(doc)  # Newton-Euler at every sample, legs, cones, feet
    assert worst["cone_ratio"] <= 1.0
    assert worst["leg_max"] <= doc["limits"]["leg_length_max"] + 1e-9


@pytest.mark.parametrize(("kind", "seed"), [("convex", 0), ("convex", 1), ("inclined", 3)])
def test_the_planners_own_keyframes_given_explicitly_are_met(kind, seed):
    # the heuristic plans these walks; its keyframes given explicitly were refused before
    terrain = make_terrain(kind, 12, seed)
    hints = footholds_from_terrain(terrain, 12)
    heuristic = plan_walk(terrain, 12)
    kfs = heuristic_keyframes(terrain, hints, 0.6)
    plan = plan_walk(terrain, keyframes=kfs, hints=hints)
    doc = _roundtrip(plan)
    rows = [{"apex_height": k.apex_height_m, "apex_velocity": k.apex_velocity_mps} for k in kfs]
    assert check_keyframes_met(doc, rows) < 1e-6
    check_plan_document(doc)
    # the same footholds along the heading (the lateral rule places both plans' feet)
    for a, b in zip(plan.steps, heuristic.steps, strict=True):
        assert a.block_index == b.block_index


def test_a_keyframe_no_plane_through_its_apex_can_carry_names_the_step_and_the_limit():
    # convex seed 0: step 6 stands on the hill top, its neighbours 0.22 and 0.28 m lower; a
    # 1.05 m apex there puts the CoM out of reach of foot 5 as step 6 starts or of foot 7 as
    # it ends, whatever the slope of step 6's plane (the best slope still misses by 41 mm)
    terrain = make_terrain("convex", 12, 0)
    kfs = _alternating_keyframes(terrain, 12, 1.05, 0.97)
    with pytest.raises(KeyframeError, match="keyframe 6 cannot be met") as err:
        plan_walk(terrain, keyframes=kfs)
    assert err.value.step == 6 and err.value.limit == "leg_length_max_m"
    assert "the leg to foot 5" in str(err.value) and "the leg to foot 7" in str(err.value)


def test_the_heuristic_walk_that_lowers_an_apex_is_met_exactly_when_given_explicitly():
    # convex seed 9 steps 0.3 m down onto the final stop: the heuristic lowers its apex
    # there, but planes through the exact 1.0 m apex points exist (the final leg stays
    # within 1.3 m), so the explicit keyframes are met unchanged
    terrain = make_terrain("convex", 25, 9)
    hints = footholds_from_terrain(terrain, 25)
    kfs = heuristic_keyframes(terrain, hints)
    doc = _roundtrip(plan_walk(terrain, keyframes=kfs))
    rows = [{"apex_height": k.apex_height_m, "apex_velocity": k.apex_velocity_mps} for k in kfs]
    assert check_keyframes_met(doc, rows) < 1e-6
    worst = check_plan_document(doc)
    assert worst["leg_max"] <= 1.3 + 1e-9 and worst["cone_ratio"] <= 1.0
