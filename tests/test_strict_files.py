"""A robot of the user's own (``--robot FILE``) and strict input files (issue 9).

Every input file (terrain, keyframes, robot, DP config, campaign config) is read by its
suffix (``.toml`` or ``.json``; any other is refused), and an unknown or misspelt key is a
one-line error naming it, exit code 2 (``fuzz_support.assert_refused``).
"""

from __future__ import annotations

import importlib.util
import json
import tomllib

import pytest
from apex_checks import check_keyframes_met
from fuzz_support import assert_refused, prepare_outputs, run_cli
from plan_checks import check_plan_document

from psp_opt.cli.app import build_parser
from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription, load_robot

STAIR_ROBOT_TOML = "leg_length_max_m = 1.6\nstep_length_max_m = 1.0\nstep_width_max_m = 0.8\n"
"""The robot file of issue 9's stair problem."""

HEIGHTS = [1.1, 1.15, 1.2, 1.25, 1.2, 1.25, 1.2, 1.15, 1.2, 1.25, 1.2, 1.1]
SPEEDS = [0.6, 0.7, 0.65, 0.6, 0.55, 0.6, 0.65, 0.7, 0.65, 0.6, 0.55, 0.0]


def _stairs(folder, tread_m: float = 0.7, rise_m: float = 0.2):
    """The 12-step stair problem of tests/test_keyframes_met.py as files."""
    zs = [0.0, 0.0] + [rise_m * (i + 1) for i in range(10)]
    blocks = []
    for k, z in enumerate(zs):
        x0, x1 = k * tread_m - tread_m / 2, k * tread_m + tread_m / 2
        blocks.append({"corners": [[x0, -0.5, z], [x1, -0.5, z], [x1, 0.5, z], [x0, 0.5, z]]})
    path = [[k * tread_m, 0.0, 0.0] for k in range(12)]
    terrain = folder / "stairs.json"
    terrain.write_text(json.dumps({"blocks": blocks, "path": path}))
    keyframes = folder / "stairs_keyframes.toml"
    keyframes.write_text(
        "".join(
            f"[[keyframes]]\napex_velocity = {v}\napex_height = {h}\nheading = 0.0\n\n"
            for v, h in zip(SPEEDS, HEIGHTS, strict=True)
        )
    )
    return terrain, keyframes


@pytest.fixture
def work(tmp_path):
    prepare_outputs(tmp_path)
    return tmp_path


def _plan_argv(work, *extra):
    return ["plan", "--terrain", "flat", "--steps", "3", *extra, "--out", work / "keep.json"]


# --- --robot ------------------------------------------------------------------------------


def test_stair_problem_plans_with_a_robot_file(tmp_path):
    tf, kf = _stairs(tmp_path)
    robot = tmp_path / "robot.toml"
    robot.write_text(STAIR_ROBOT_TOML)
    out = tmp_path / "plan.json"
    argv = ["plan", "--terrain-file", tf, "--keyframes-file", kf, "--steps", "12"]
    rc, stdout, err, _ = run_cli([*argv, "--robot", robot, "--out", out])
    assert rc == 0, err
    doc = json.loads(out.read_text())
    assert doc["robot"]["leg_length_max_m"] == 1.6
    assert doc["robot"]["step_length_max_m"] == 1.0
    assert doc["robot"]["step_width_max_m"] == 0.8
    assert doc["robot"]["mass_kg"] == DEFAULT_ROBOT.mass_kg  # the others: the built-in robot
    assert doc["limits"]["leg_length_max"] == 1.6
    rows = tomllib.loads(kf.read_text())["keyframes"]
    assert check_keyframes_met(doc, rows) < 1e-6
    check_plan_document(doc)
    # the built-in robot cannot take these steps: one line, exit 2
    rc, _, err, _ = run_cli([*argv, "--out", tmp_path / "default.json"])
    assert rc == 2 and err.count("\n") == 1 and "keyframe 1 cannot be met" in err
    assert not (tmp_path / "default.json").exists()


def test_robot_file_in_json_and_in_a_robot_table(tmp_path):
    j = tmp_path / "robot.json"
    j.write_text(json.dumps({"leg_length_max_m": 1.6, "mass_kg": 40}))
    assert load_robot(j) == RobotDescription(leg_length_max_m=1.6, mass_kg=40.0)
    t = tmp_path / "robot.toml"
    t.write_text("[robot]\nleg_length_max_m = 1.6\n")
    assert load_robot(t) == RobotDescription(leg_length_max_m=1.6)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert load_robot(empty) == DEFAULT_ROBOT


def test_robot_file_reaches_the_plan_for_generated_terrain(tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_text("mass_kg = 45.0\nflywheel_torque_max_nm = 40.0\n")
    out = tmp_path / "p.json"
    rc, stdout, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--steps", "4", "--robot", robot, "--out", out]
    )
    assert rc == 0, err
    doc = json.loads(out.read_text())
    assert doc["robot"]["mass_kg"] == 45.0 and doc["mass"] == 45.0
    assert "(limit 40.0)" in stdout


def test_every_planning_command_takes_robot():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in ("plan", "optimize", "push", "simulate", "playback"):
        flags = {f for a in sub.choices[name]._actions for f in a.option_strings}
        assert "--robot" in flags, name


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("leg_length_max_m = -1.0\n", "leg_length_max_m"),
        ('mass_kg = "heavy"\n', "mass_kg must be a number"),
        ("mass_kg = true\n", "mass_kg must be a number"),
        ("apex_height_m = 1.5\n", "apex_height_m (1.5) must lie inside"),
        ("step_width_min_m = 0.9\n", "step_width_min_m"),
        ("gravity_mps2 = nan\n", "gravity_mps2"),
        ("apex_heigth_m = 1.0\n", "'apex_heigth_m' (did you mean 'apex_height_m'?)"),
        ("[robot]\nmass_kg = 30.0\n[extra]\nx = 1\n", "unknown key 'extra'"),
        ("mass_kg = [30.0]\n", "mass_kg must be a number"),
        ("leg_length_max_m = \n", "not valid TOML"),
    ],
)
def test_bad_robot_values_are_one_line(work, text, needle):
    f = work / "robot.toml"
    f.write_text(text)
    err = assert_refused(_plan_argv(work, "--robot", f), work, needle)
    assert "robot file" in err


def test_robot_file_errors_in_the_library(tmp_path):
    f = tmp_path / "robot.json"
    f.write_text("[1, 2]")
    with pytest.raises(FileFormatError, match="table/object"):
        load_robot(f)
    f.write_text('{"leg_length_min_m": 1.4}')
    with pytest.raises(InvalidParameterError, match="leg_length_min_m"):
        load_robot(f)


@pytest.mark.skipif(importlib.util.find_spec("pydrake") is None, reason="needs Drake")
@pytest.mark.parametrize("command", ["simulate", "playback"])
def test_a_plan_for_another_robot_is_refused(work, command):
    rc, _, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--steps", "3", "--out", work / "plan.json"]
    )
    assert rc == 0, err
    robot = work / "robot.toml"
    robot.write_text("leg_length_max_m = 1.6\n")
    if command == "simulate":
        argv = ["simulate", "--plan", work / "plan.json", "--out", work / "keep.json"]
    else:
        argv = ["playback", work / "plan.json", "--record", work / "keep.html"]
    assert_refused([*argv, "--robot", robot], work, "leg_length_max_m is 1.3")


# --- strict files: misspelt keys ------------------------------------------------------------

BLOCK = {"corners": [[-0.5, -0.5, 0], [3, -0.5, 0], [3, 0.5, 0], [-0.5, 0.5, 0]]}


@pytest.mark.parametrize(
    ("name", "doc", "needle"),
    [
        ("t.json", {"blocks": [BLOCK], "pathh": []}, "unknown key 'pathh' (did you mean 'path'?)"),
        ("t.json", {"blokcs": [BLOCK]}, "unknown key 'blokcs' (did you mean 'blocks'?)"),
        (
            "t.json",
            {"blocks": [{**BLOCK, "bottom": -1.0}]},
            "block 0: unknown key 'bottom' (did you mean 'bottom_z'?)",
        ),
        ("t.json", {"terrain": {"blocks": [BLOCK]}, "seeed": 1}, "unknown key 'seeed'"),
        (
            "t.toml",
            "[[blocks]]\ncorners = [[-0.5, -0.5, 0], [3, -0.5, 0], [3, 0.5, 0], [-0.5, 0.5, 0]]\n"
            "bottom_zz = -1.0\n",
            "unknown key 'bottom_zz' (did you mean 'bottom_z'?)",
        ),
    ],
)
def test_misspelt_terrain_keys(work, name, doc, needle):
    f = work / name
    f.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    argv = ["plan", "--terrain-file", f, "--steps", "2", "--out", work / "keep.json"]
    assert_refused(argv, work, needle)


@pytest.mark.parametrize(
    ("name", "text", "needle"),
    [
        (
            "k.toml",
            "[[keyframes]]\napex_velocity = 0.5\n\n[[keyframes]]\napex_velocity = 0.5\n"
            "apex_heigth = 1.1\n\n[[keyframes]]\napex_velocity = 0.0\n",
            "keyframe 1: unknown key 'apex_heigth' (did you mean 'apex_height'?)",
        ),
        (
            "k.json",
            json.dumps({"keyframes": [{"apex_velocity": 0.5, "headng": 0.0}] * 3}),
            "keyframe 0: unknown key 'headng' (did you mean 'heading'?)",
        ),
        (
            "k.json",
            json.dumps({"keyframe": [{"apex_velocity": 0.5}] * 3}),
            "unknown key 'keyframe' (did you mean 'keyframes'?)",
        ),
        (
            "k.json",
            json.dumps([{"apex_velocity": 0.5, "turnaround": 0.1}] * 3),
            "unknown key 'turnaround' (did you mean 'turnaround_offset'?)",
        ),
    ],
)
def test_misspelt_keyframe_keys(work, name, text, needle):
    f = work / name
    f.write_text(text)
    assert_refused(_plan_argv(work, "--keyframes-file", f), work, needle)


def test_load_keyframes_refuses_misspelt_keys(tmp_path):
    from psp_opt.planning import load_keyframes

    f = tmp_path / "k.toml"
    f.write_text("[[keyframes]]\napex_velocity = 0.5\napex_heigth = 1.1\n")
    with pytest.raises(FileFormatError, match="unknown key 'apex_heigth'"):
        load_keyframes(f)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[dp]\nalpah = 1.0\n", "unknown DP parameter(s): alpah (did you mean 'alpha'?)"),
        ("alpah = 1.0\n", "unknown DP parameter(s): alpah"),
        ("[dp]\nalpha = 1.0\n[other]\nx = 1\n", "unknown key 'other'"),
    ],
)
def test_misspelt_dp_config_keys(work, text, needle):
    f = work / "dp.toml"
    f.write_text(text)
    err = assert_refused(["policy", "--config", f, "--out", work / "keep.npz"], work, needle)
    assert "config file" in err


def test_dp_config_in_json(tmp_path):
    from psp_opt.control.dp import DPParameters

    f = tmp_path / "dp.json"
    f.write_text(json.dumps({"dp": {"control_resolution": [11, 11]}}))
    assert DPParameters.from_file(f).control_resolution == (11, 11)
    assert DPParameters.from_toml(f) == DPParameters.from_file(f)


CAMPAIGN = (
    '[campaign]\nsimulator = "reduced"\ntrials = 1\nseed = 0\nsteps = 4\n'
    '[terrain]\nkinds = ["flat"]\n'
)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (
            "[push]\nstep = 1\ndirections = ['forward']\ndelta_v_mps = 0.1\nphas = 0.5\n",
            "push.phas",
        ),
        ("[model_error]\nlatency = 0.01\n", "model_error.latency"),
        ("[robots]\nmass_kg = 30\n", "unknown section [robots]"),
    ],
)
def test_misspelt_campaign_and_push_keys(work, extra, needle):
    f = work / "c.toml"
    f.write_text(CAMPAIGN + extra)
    assert_refused(["sweep", f, "--out", work / "runs", "--no-progress"], work, needle)


@pytest.mark.skipif(importlib.util.find_spec("pydrake") is None, reason="needs Drake")
def test_misspelt_push_spec_key(work):
    argv = ["simulate", "--terrain", "flat", "--steps", "3", "--push", "step=1,forse=10"]
    assert_refused([*argv, "--out", work / "keep.json"], work, "unknown push key 'forse'")


# --- strict files: suffixes -------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".txt", ".yaml", ""])
def test_other_suffixes_are_refused(work, suffix):
    data = json.dumps({"blocks": [BLOCK]})
    for kind, argv_of in [
        ("terrain", lambda f: ["plan", "--terrain-file", f, "--steps", "2"]),
        (
            "keyframes",
            lambda f: ["plan", "--terrain", "flat", "--keyframes-file", f, "--steps", "3"],
        ),
        ("robot", lambda f: ["plan", "--terrain", "flat", "--robot", f, "--steps", "3"]),
        ("config", lambda f: ["policy", "--config", f]),
    ]:
        f = work / f"{kind}{suffix}"
        f.write_text(data)
        out = work / ("keep.npz" if kind == "config" else "keep.json")
        err = assert_refused([*argv_of(f), "--out", out], work, ".toml")
        assert (f"suffix {suffix!r}" if suffix else "no suffix") in err
    f = work / f"campaign{suffix or '_cfg'}"
    f.write_text(CAMPAIGN)
    assert_refused(["sweep", f, "--out", work / "runs"], work, ".json")


# --- keyframes beyond --steps --------------------------------------------------------------------


def test_keyframes_beyond_steps_are_reported(tmp_path):
    f = tmp_path / "k.json"
    f.write_text(json.dumps({"keyframes": [{"apex_velocity": v} for v in (0.5, 0.6, 0.5, 0.0)]}))
    out = tmp_path / "p.json"
    rc, _, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--keyframes-file", f, "--steps", "3", "--out", out]
    )
    assert rc == 0
    assert err == (
        "warning: the keyframes file has 4 keyframes; --steps 3 plans with the first 3 and "
        "ignores the other 1\n"
    )
    assert len(json.loads(out.read_text())["steps"]) == 3
    rc, _, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--keyframes-file", f, "--steps", "4", "--out", out]
    )
    assert rc == 0 and err == ""


@pytest.mark.skipif(importlib.util.find_spec("pydrake") is None, reason="needs Drake")
def test_robot_file_reaches_the_drake_model(tmp_path):
    """``psp simulate`` builds its biped from the plan's robot (``reference_from_plan`` ->
    ``build_diagram`` -> ``add_biped``): a plan made with ``--robot`` carries it there."""
    from pydrake.multibody.plant import MultibodyPlant

    from psp_opt.plan import Plan
    from psp_opt.sim.diagram import add_biped
    from psp_opt.sim.plan_adapter import reference_from_plan

    robot = tmp_path / "robot.toml"
    robot.write_text("mass_kg = 45.0\nflywheel_speed_max_radps = 300.0\n")
    out = tmp_path / "p.json"
    rc, _, err, _ = run_cli(
        ["plan", "--terrain", "flat", "--steps", "4", "--robot", robot, "--out", out]
    )
    assert rc == 0, err
    reference = reference_from_plan(Plan.from_json(out))
    assert reference.robot == load_robot(robot)
    plant = MultibodyPlant(0.0)
    instance = add_biped(plant, reference.robot)
    plant.Finalize()
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [instance]) == pytest.approx(45.0)
    limits = plant.GetVelocityUpperLimits()
    assert 300.0 in limits.tolist()


def test_push_takes_the_robot_file(tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_text("mass_kg = 40.0\n")
    out = tmp_path / "push.json"
    argv = ["push", "--terrain", "flat", "--steps", "4", "--push-step", "1"]
    argv += ["--delta-v", "0.1", "--robot", robot, "--out", out]
    rc, _, err, _ = run_cli(argv)
    assert rc == 0, err
    assert json.loads(out.read_text())["robot"]["mass_kg"] == 40.0


@pytest.mark.skipif(importlib.util.find_spec("casadi") is None, reason="needs CasADi")
def test_optimize_takes_the_robot_file(tmp_path):
    robot = tmp_path / "robot.json"
    robot.write_text(json.dumps({"mass_kg": 40.0}))
    out = tmp_path / "opt.json"
    argv = ["optimize", "--terrain", "flat", "--steps", "3", "--robot", robot, "--out", out]
    rc, _, err, _ = run_cli(argv)
    assert rc == 0, err
    assert json.loads(out.read_text())["robot"]["mass_kg"] == 40.0
