"""Stance and Mode are StrEnums: equal to the strings of psp-plan/1, and typed in code."""

import json

import pytest

from psp_opt.planning.automaton import Mode, Stance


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
