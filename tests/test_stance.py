"""Stance and Mode are StrEnums: equal to the strings of psp-plan/1, and typed in code and plans."""

import json
from dataclasses import replace

import pytest

from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.model.contact import Mode, Stance
from psp_opt.plan import Plan
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain


def test_stance_equals_its_string_and_round_trips_through_json():
    assert Stance.LEFT == "left" and Stance.RIGHT == "right"
    assert json.dumps({"stance": Stance.RIGHT}) == '{"stance": "right"}'
    assert Stance(json.loads('"left"')) is Stance.LEFT
    with pytest.raises(ValueError):
        Stance("dual")


def test_the_other_foot_and_the_mode():
    assert Stance.LEFT.other is Stance.RIGHT and Stance.RIGHT.other is Stance.LEFT
    assert {s.mode for s in Stance} == {Mode.LEFT, Mode.RIGHT}
    assert Mode.DUAL not in {s.mode for s in Stance}


def test_plan_steps_carry_a_stance_and_keep_it_through_json():
    plan = plan_walk(make_terrain("flat", 4, 0), 4, first_stance="left")
    assert [s.stance for s in plan.steps] == [Stance.LEFT, Stance.RIGHT] * 2
    assert all(type(s.stance) is Stance for s in plan.steps)
    doc = json.loads(json.dumps(plan.to_dict()))
    assert [s["stance"] for s in doc["steps"]] == ["left", "right", "left", "right"]
    again = Plan.from_dict(doc)
    assert all(type(s.stance) is Stance for s in again.steps)
    assert json.dumps(again.to_dict()) == json.dumps(plan.to_dict())


def test_a_step_given_a_string_parses_it_and_refuses_other_feet():
    step = plan_walk(make_terrain("flat", 3, 0), 3).steps[1]
    assert replace(step, stance="right").stance is Stance.RIGHT
    with pytest.raises(InvalidParameterError, match="stance must be 'left' or 'right'"):
        replace(step, stance="dual")


def test_a_plan_file_with_an_unknown_stance_is_refused_in_one_line():
    doc = plan_walk(make_terrain("flat", 3, 0), 3).to_dict()
    doc["steps"][2]["stance"] = "Left"
    with pytest.raises(FileFormatError, match="plan step 2 stance must be 'left' or 'right'"):
        Plan.from_dict(doc)


def test_plan_modes_are_modes_in_code_and_their_strings_in_json():
    from psp_opt.control.closed_loop import simulate_plan_closed_loop

    plan = plan_walk(make_terrain("flat", 4, 0), 4)
    doc = json.loads(json.dumps(plan.to_dict()))
    # single support on each step's stance foot, then dual support onto the next step
    stances = [s["stance"] for s in doc["steps"]]
    expected = [x for st in stances for x in (st, "dual")][:-1]
    assert [m["mode"] for m in doc["modes"]] == expected
    again = Plan.from_dict(doc)
    run = simulate_plan_closed_loop(plan).plan
    for p in (plan, again, run):
        assert all(type(m) is Mode for m, *_ in p.modes)
        assert [m for m, *_ in p.modes] == expected
    assert json.dumps(again.to_dict()) == json.dumps(plan.to_dict())
    # a plan built with the strings holds Modes; anything else is refused
    strings = tuple((str(m), a, b, k) for m, a, b, k in plan.modes)
    assert replace(plan, modes=strings).modes == plan.modes
    with pytest.raises(InvalidParameterError, match="mode must be 'left', 'right' or 'dual'"):
        replace(plan, modes=(("double", 0.0, 1.0, (0, 1)),))


def test_a_plan_file_with_an_unknown_mode_is_refused_in_one_line():
    doc = plan_walk(make_terrain("flat", 3, 0), 3).to_dict()
    doc["modes"][1]["mode"] = "double"
    with pytest.raises(FileFormatError, match="modes: mode must be 'left', 'right' or 'dual'"):
        Plan.from_dict(doc)


@pytest.mark.parametrize("bad", ["Left", "dual", "", 1, None])
def test_first_stance_is_parsed_where_the_api_takes_it(bad):
    from psp_opt.planning import plan_from_steps

    t = make_terrain("flat", 4, 0)
    typed = plan_walk(t, 4, first_stance=Stance.LEFT)
    assert json.dumps(typed.to_dict()) == json.dumps(plan_walk(t, 4, first_stance="left").to_dict())
    assert typed.steps[0].stance is Stance.LEFT
    with pytest.raises(InvalidParameterError, match="first_stance must be 'left' or 'right'"):
        plan_walk(t, 4, first_stance=bad)
    with pytest.raises(InvalidParameterError, match="first_stance must be 'left' or 'right'"):
        plan_from_steps(t, [], first_stance=bad)
    pytest.importorskip("casadi")
    from psp_opt.optim.keyframe_nlp import optimize_plan_details

    with pytest.raises(InvalidParameterError, match="first_stance must be 'left' or 'right'"):
        optimize_plan_details(t, 4, first_stance=bad)
