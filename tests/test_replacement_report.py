"""What ``psp push`` and ``psp simulate`` print about re-placed footholds, the closing
touchdown and warnings agrees with what their JSON files list (psp_opt.sim.replacements)."""

from __future__ import annotations

import json
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from fuzz_support import run_cli

from psp_opt.cli.sim import print_sim_replacements, touchdown_summary
from psp_opt.sim.replacements import (
    MOVE_TOLERANCE_M,
    along_across_heading,
    binding_warnings,
    format_moves,
    moves_from_feet,
    moves_from_touchdowns,
)
from psp_opt.sim.result import SimulationResult


def test_along_across_heading_splits_a_move_along_and_across_the_heading():
    assert along_across_heading((1.0, 0.0, 0.0), 0.0) == pytest.approx((1.0, 0.0))
    # heading +90 degrees: +y is forward, -x is to the left
    assert along_across_heading((0.0, 1.0), math.pi / 2) == pytest.approx((1.0, 0.0))
    assert along_across_heading((-1.0, 0.0), math.pi / 2) == pytest.approx((0.0, 1.0))


def _event(step, kind, before, after, binding=()):
    return {
        "t": 0.0,
        "step": step,
        "kind": kind,
        "foot_before": list(before),
        "foot_after": list(after),
        "binding": list(binding),
    }


def test_lateral_rule_moves_are_re_placements_too():
    # the issue: "re-placed steps: none" while the JSON listed lateral re-placements
    nominal = [(0.0, 0.0, 0.0), (0.4, 0.2, 0.0), (0.8, 0.0, 0.0), (1.2, 0.2, 0.0)]
    feet = [(0.0, 0.0, 0.0), (0.4, 0.2, 0.0), (0.8, -0.13, 0.0), (1.2, 0.45, 0.0)]
    events = [
        _event(2, "lateral_rule", nominal[2], feet[2], ["step_width_min"]),
        _event(3, "lateral_rule", nominal[3], feet[3]),
        {"t": 0.0, "step": 2, "kind": "outside_R", "sigma": 0.1},
    ]
    moves = moves_from_feet(feet, nominal, [0.0] * 4, events)
    assert [m.step for m in moves] == [2, 3]
    assert [round(m.across_m, 3) for m in moves] == [-0.13, 0.25]
    assert all(m.causes == ("lateral rule",) for m in moves)
    text = format_moves(moves)
    assert text.startswith("2 (sagittal +0.000 m, lateral -0.130 m; lateral rule)")
    assert binding_warnings(moves) == [
        "step 2: limit step_width_min was binding for the re-placed foot"
    ]
    # a warning the plan already lists is not printed twice
    known = ["step 2: limit step_width_min was binding for the re-placed foot"]
    assert binding_warnings(moves, known) == []


def test_a_foot_moved_without_an_event_is_still_listed_and_tiny_moves_are_not():
    nominal = [(0.0, 0.0), (0.4, 0.0), (0.8, 0.0)]
    feet = [(0.0, 0.0), (0.4 + 0.5 * MOVE_TOLERANCE_M, 0.0), (0.8, 0.02)]
    moves = moves_from_feet(feet, nominal, [0.0] * 3)
    assert [(m.step, m.causes) for m in moves] == [(2, ())]
    assert format_moves([]) == "none"


def _td(step, planned, plan, replaced, foot="left"):
    return SimpleNamespace(
        step=step,
        foot=foot,
        t_s=float(step),
        planned_W=np.array(planned, float),
        actual_W=np.array(planned, float) + [0.003, 0.0, 0.0],
        plan_W=None if plan is None else np.array(plan, float),
        replaced=replaced,
    )


def _result(touchdowns, plan_steps, events=()):
    z = np.zeros((1, 3))
    return SimulationResult(
        mass_kg=30.0,
        t_s=np.zeros(1),
        com_W=z,
        com_velocity_W=z,
        torso_rpy=z,
        contact_forces_W={"left": z, "right": z},
        touchdowns=tuple(touchdowns),
        pushes=(),
        fell=False,
        sim_seconds=1.0,
        wall_seconds=1.0,
        recovery_events=tuple(events),
        plan_steps=plan_steps,
    )


TOUCHDOWNS = [
    _td(1, (0.4, 0.2, 0.0), (0.4, 0.2, 0.0), False),
    _td(2, (0.8, -0.1, 0.0), (0.8, 0.0, 0.0), True, "right"),
    _td(3, (1.2, 0.3, 0.0), (1.2, 0.2, 0.0), False),  # the closing touchdown of 3 steps
]


def test_the_closing_touchdown_has_its_own_label_in_the_record():
    res = _result(TOUCHDOWNS, plan_steps=3)
    doc = res.to_dict()
    assert doc["plan_steps"] == 3
    assert [(t["step"], t["closing"]) for t in doc["touchdowns"]] == [
        (1, False),
        (2, False),
        (3, True),
    ]
    assert [td.step for td in res.plan_touchdowns] == [1, 2]
    assert res.closing_touchdown.step == 3
    assert touchdown_summary(res) == "2 touchdowns (plan steps 1-2) and the closing touchdown"
    unknown = _result(TOUCHDOWNS, plan_steps=None)
    assert [t["closing"] for t in unknown.to_dict()["touchdowns"]] == [None] * 3


def test_sim_replacements_are_the_touchdowns_that_the_json_marks(capsys):
    events = [
        _event(2, "replaced", (0.8, 0.0, 0.0), (0.8, -0.1, 0.0), ["step_width_max"]),
        _event(3, "replaced", (1.2, 0.2, 0.0), (1.2, 0.3, 0.0)),  # not a plan step
    ]
    res = _result(TOUCHDOWNS, plan_steps=3, events=events)
    moves = moves_from_touchdowns(res.touchdowns, [0.0, 0.0, 0.0], events)
    assert [m.step for m in moves] == [2]  # the closing touchdown is no plan step
    plan = SimpleNamespace(steps=[SimpleNamespace(heading_rad=0.0)] * 3, warnings=("plan warning",))
    print_sim_replacements(res, plan)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "re-placed steps: 2 (sagittal +0.000 m, lateral -0.100 m; recovery)"
    assert lines[1].startswith("closing touchdown (index 3, the left foot beside step 2's")
    assert lines[1].endswith("0.3 cm from its target")
    assert lines[2:] == [
        "warning: plan warning",
        "warning: step 2: limit step_width_max was binding for the re-placed foot",
    ]
    doc = res.to_dict()
    listed = [t["step"] for t in doc["touchdowns"] if t["replaced"] and not t["closing"]]
    assert listed == [m.step for m in moves]


def test_psp_push_prints_every_re_placement_that_its_json_lists(tmp_path):
    out = tmp_path / "push.json"
    argv = ["push", "--terrain", "flat", "--steps", "6", "--push-step", "1"]
    argv += ["--delta-v", "-0.2", "--direction", "lateral", "--out", out]
    rc, stdout, err, _ = run_cli(argv)
    assert rc == 0, err
    doc = json.loads(out.read_text())
    line = next(x for x in stdout.splitlines() if x.startswith("re-placed steps: "))
    printed = [int(k) for k in re.findall(r"(?:^re-placed steps: |\), )(\d+) \(", line)]
    # independently, from the JSON alone: feet off their nominal footholds, and events
    nominal = np.array(doc["nominal_footholds"])
    feet = np.array([s["foot"] for s in doc["steps"]])
    moved = {
        k for k in range(len(feet)) if np.hypot(*(feet[k, :2] - nominal[k, :2])) >= MOVE_TOLERANCE_M
    }
    logged = {e["step"] for e in doc["recovery"] if "foot_after" in e}
    assert printed and printed == sorted(moved | logged)
    kinds = {e["kind"] for e in doc["recovery"] if "foot_after" in e}
    assert "lateral_rule" in kinds  # the kind the terminal used to leave out
    for w in doc["warnings"]:
        assert f"warning: {w}" in stdout
