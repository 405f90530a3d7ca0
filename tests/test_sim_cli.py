"""simulate / playback sub-commands: argument wiring, psp-sim/1 output, IK playback poses."""

import argparse
import json

import pytest

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.cli_commands import add_commands  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


def _run(argv):
    parser = argparse.ArgumentParser()
    add_commands(parser.add_subparsers(required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_simulate_writes_psp_sim_with_weight_on_the_feet(tmp_path):
    plan = plan_walk(make_terrain("flat", 3, 0), 3)
    plan.to_json(tmp_path / "plan.json")
    out = tmp_path / "sim.json"
    assert _run(["simulate", "--plan", str(tmp_path / "plan.json"), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "psp-sim/1" and d["fell"] is False
    assert d["mass"] == pytest.approx(plan.robot.mass_kg)
    assert [td["step"] for td in d["touchdowns"]] == [1, 2, 3]
    fz = [a[2] + b[2] for a, b in zip(*d["samples"]["contact_forces"].values(), strict=True)]
    # Averaged over the run, the ground carries the weight (vertical CoM motion is small).
    assert sum(fz) / len(fz) == pytest.approx(d["mass"] * 9.81, rel=0.05)


def test_playback_poses_match_plan_com(tmp_path):
    from psp_opt.sim.playback import playback

    plan = plan_walk(make_terrain("stairs", 3, 0), 3)
    err = playback(plan, frame_period_s=0.05)
    assert err.max() < 1e-4
