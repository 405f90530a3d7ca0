"""Plans over every terrain kind satisfy the dynamics they claim, checked on the JSON alone."""

import json

import pytest
from plan_checks import check_plan_document

from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import TERRAIN_KINDS, make_terrain


@pytest.mark.parametrize("kind", TERRAIN_KINDS)
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_25_step_plan_satisfies_dynamics(kind, seed, tmp_path):
    plan = plan_walk(make_terrain(kind, 25, seed), 25)
    path = tmp_path / "plan.json"
    plan.to_json(path)
    doc = json.loads(path.read_text())
    assert len(doc["steps"]) == 25
    worst = check_plan_document(doc)
    assert worst["cone_ratio"] <= 1.0


def test_checker_catches_a_broken_plan(tmp_path):
    plan = plan_walk(make_terrain("flat", 6, 0), 6)
    doc = plan.to_dict()
    doc = json.loads(json.dumps(doc))
    doc["samples"]["com_acceleration"][40][0] += 0.5
    with pytest.raises(AssertionError):
        check_plan_document(doc)
    doc2 = json.loads(json.dumps(plan.to_dict()))
    doc2["steps"][3]["foot"][2] += 0.01
    with pytest.raises(AssertionError, match="block top"):
        check_plan_document(doc2)
