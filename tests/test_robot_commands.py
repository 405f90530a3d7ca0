"""``--robot FILE`` on the commands that plan or build a controller: demo, sweep (and a
campaign config's own robot), policy and recover; the one helper of ``psp_opt.cli.args``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fuzz_support import assert_refused, prepare_outputs, run_cli

from psp_opt.campaign.config import config_from_dict, load_config
from psp_opt.campaign.runner import make_plan
from psp_opt.campaign.trials import draw_trial
from psp_opt.cli.app import build_parser
from psp_opt.robot import DEFAULT_ROBOT
from psp_opt.terrain.generators import make_terrain

ROBOT_TOML = "mass_kg = 45.0\nflywheel_torque_max_nm = 40.0\nleg_length_max_m = 1.4\n"

CAMPAIGN = {
    "campaign": {"simulator": "reduced", "trials": 4, "seed": 3, "steps": 4},
    "terrain": {"kinds": ["flat"]},
}


@pytest.fixture
def work(tmp_path):
    prepare_outputs(tmp_path)
    (tmp_path / "robot.toml").write_text(ROBOT_TOML)
    return tmp_path


def test_every_command_that_plans_or_builds_a_controller_takes_robot():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = ("plan", "optimize", "push", "simulate", "playback")
    for name in (*names, "demo", "sweep", "policy", "recover"):
        action = next(a for a in sub.choices[name]._actions if "--robot" in a.option_strings)
        assert action.metavar == "FILE" and "RobotDescription" in action.help, name


# --- psp policy / psp recover --------------------------------------------------------------


def test_policy_is_built_for_the_robot(work):
    out = work / "policy.npz"
    rc, stdout, err, _ = run_cli(["policy", "--robot", work / "robot.toml", "--out", out])
    assert rc == 0, err
    from psp_opt.control.policy import load_policy

    p = load_policy(out).parameters
    # Table I's 1 kg, +-3 N m pendulum moved to 45 kg: +-135 N m, clipped to the robot's 40
    assert p.mass_kg == 45.0 and tuple(p.tau_range) == (-40.0, 40.0)
    rc, _, err, _ = run_cli(["policy", "--out", work / "table1.npz"])
    assert rc == 0, err
    assert load_policy(work / "table1.npz").parameters.mass_kg == 1.0  # default unchanged


def test_recover_builds_its_policy_for_the_robot(work):
    out = work / "rec.json"
    argv = ["recover", "--initial", "1.0", "0.5", "--robot", work / "robot.toml", "--out", out]
    rc, _, err, _ = run_cli(argv)
    assert rc == 0, err
    doc = json.loads(out.read_text())
    assert doc["mass"] == 45.0 and doc["parameters"]["tau_range"] == [-40.0, 40.0]


def test_recover_refuses_a_policy_built_for_another_robot(work):
    policy = work / "table1.npz"
    assert run_cli(["policy", "--out", policy])[0] == 0
    argv = ["recover", "--initial", "1.0", "0.5", "--policy", policy]
    argv += ["--robot", work / "robot.toml", "--out", work / "keep.json"]
    err = assert_refused(argv, work, "was built for another robot: its mass_kg is 1.0")
    assert "robot.toml" in err


def test_a_bad_robot_file_is_one_line_for_every_new_command(work):
    bad = work / "bad.toml"
    bad.write_text("mass_kgg = 45.0\n")
    config = work / "c.toml"
    config.write_text('[campaign]\nsimulator = "reduced"\ntrials = 1\nseed = 0\nsteps = 4\n')
    config.write_text(config.read_text() + '[terrain]\nkinds = ["flat"]\n')
    for argv in (
        ["policy", "--robot", bad, "--out", work / "keep.npz"],
        ["recover", "--initial", "1", "0.5", "--robot", bad, "--out", work / "keep.json"],
        ["demo", "--robot", bad, "--out-dir", work / "demo"],
        ["sweep", config, "--robot", bad, "--out", work / "sweep"],
    ):
        assert_refused(argv, work, "unknown key 'mass_kgg' (did you mean 'mass_kg'?)")
    assert not (work / "demo").exists() and not (work / "sweep").exists()


# --- psp demo ------------------------------------------------------------------------------


def test_demo_hands_the_robot_to_every_stage(work, monkeypatch):
    import psp_opt.demo as demo

    seen = {}

    def fake_run_demo(out_dir, seed, weight, report, *, robot, progress):
        seen.update(robot=robot, progress=progress)
        return {}

    monkeypatch.setattr(demo, "run_demo", fake_run_demo)
    argv = ["demo", "--robot", work / "robot.toml", "--out-dir", work / "d"]
    rc, _, err, _ = run_cli(argv)
    assert rc == 0, err
    assert seen["robot"].mass_kg == 45.0 and seen["robot"].leg_length_max_m == 1.4
    assert seen["progress"] is True


# --- psp sweep and the campaign config's robot ---------------------------------------------


def test_a_campaign_config_names_a_robot_file_relative_to_itself(work):
    (work / "sub").mkdir()
    (work / "sub" / "robot.toml").write_text(ROBOT_TOML)
    cfg = work / "sub" / "c.json"
    cfg.write_text(
        json.dumps({**CAMPAIGN, "campaign": {**CAMPAIGN["campaign"], "robot": "robot.toml"}})
    )
    config = load_config(cfg)
    robot = config.robot_description()
    assert (robot.mass_kg, robot.flywheel_torque_max_nm, robot.leg_length_max_m) == (
        45.0,
        40.0,
        1.4,
    )
    assert robot.apex_height_m == DEFAULT_ROBOT.apex_height_m
    # the canonical form holds the robot itself, and reads back as the same campaign
    doc = config.to_dict()
    assert doc["robot"] == {
        "mass_kg": 45.0,
        "flywheel_torque_max_nm": 40.0,
        "leg_length_max_m": 1.4,
    }
    assert config_from_dict(doc) == config
    plain = config_from_dict(CAMPAIGN)
    assert "robot" not in plain.to_dict() and plain.robot_description() is DEFAULT_ROBOT
    assert plain.campaign_key() != config.campaign_key()  # rows of two robots never mix


def test_every_trial_plans_for_the_campaign_robot():
    config = config_from_dict({**CAMPAIGN, "robot": {"mass_kg": 45.0}})
    spec = draw_trial(config, 0)
    assert "robot" not in spec.columns()  # not a Parquet column: it is in the metadata
    plan = make_plan(spec, make_terrain(spec.terrain_kind, spec.steps, spec.terrain_seed))
    assert plan.robot.mass_kg == 45.0
    # the draws do not depend on the robot
    same = draw_trial(config_from_dict(CAMPAIGN), 0)
    assert same.columns() == spec.columns()


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"robot": {"mass_kgg": 1.0}}, "unknown key 'mass_kgg'"),
        ({"robot": {"mass_kg": "heavy"}}, "mass_kg must be a number"),
        ({"robot": {"leg_length_max_m": 0.9}}, "apex_height_m (1.0) must lie inside"),
        ({"campaign_robot": "missing.toml"}, "missing.toml"),
        ({"campaign_robot": "robot.yaml"}, ".yaml"),
        ({"campaign_robot": 3}, "campaign.robot must be a file name"),
        ({"campaign_robot": "robot.toml", "robot": {"mass_kg": 40.0}}, "give the robot once"),
    ],
)
def test_bad_campaign_robots_are_one_line(work, change, needle):
    doc = json.loads(json.dumps(CAMPAIGN))
    if "campaign_robot" in change:
        doc["campaign"]["robot"] = change["campaign_robot"]
    if "robot" in change:
        doc["robot"] = change["robot"]
    cfg = work / "c.json"
    cfg.write_text(json.dumps(doc))
    assert_refused(["sweep", cfg, "--out", work / "sweep"], work, needle)


def test_sweep_robot_replaces_the_configs(work, monkeypatch):
    pytest.importorskip("dask.distributed")
    pytest.importorskip("pyarrow")
    import psp_opt.campaign.sweep as sweep

    seen = {}

    def fake_run_campaign(config, out, **kwargs):
        seen["robot"] = config.robot_description()
        raise KeyboardInterrupt  # stop before any work: exit 130

    monkeypatch.setattr(sweep, "run_campaign", fake_run_campaign)
    cfg = work / "c.json"
    cfg.write_text(json.dumps({**CAMPAIGN, "robot": {"mass_kg": 35.0}}))
    rc, _, _, _ = run_cli(["sweep", cfg, "--robot", work / "robot.toml", "--out", work / "s"])
    assert rc == 130 and seen["robot"].mass_kg == 45.0
    rc, _, _, _ = run_cli(["sweep", cfg, "--out", work / "s2"])
    assert rc == 130 and seen["robot"].mass_kg == 35.0
    assert np.isclose(seen["robot"].leg_length_max_m, DEFAULT_ROBOT.leg_length_max_m)
