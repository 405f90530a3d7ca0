"""simulate / playback sub-commands: argument wiring, psp-sim/1 output, IK playback poses."""

import argparse
import json

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.cli.sim import add_commands  # noqa: E402
from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


def _run(argv):
    parser = argparse.ArgumentParser()
    add_commands(parser.add_subparsers(required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_simulate_writes_psp_sim_with_weight_on_the_feet(tmp_path, capsys):
    plan = plan_walk(make_terrain("flat", 3, 0), 3)
    plan.to_json(tmp_path / "plan.json")
    out = tmp_path / "sim.json"
    assert _run(["simulate", "--plan", str(tmp_path / "plan.json"), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["format"] == "psp-sim/1" and d["fell"] is False
    assert d["mass"] == pytest.approx(plan.robot.mass_kg)
    assert [td["step"] for td in d["touchdowns"]] == [1, 2, 3]
    # the touchdown after the plan's end is the closing touchdown, not step 3 of 3
    assert d["plan_steps"] == 3
    assert [td["closing"] for td in d["touchdowns"]] == [False, False, True]
    text = capsys.readouterr().out
    assert text.startswith("ok: 2 touchdowns (plan steps 1-2) and the closing touchdown, ")
    assert "re-placed steps: none" in text and "closing touchdown (index 3, the " in text
    fz = [a[2] + b[2] for a, b in zip(*d["samples"]["contact_forces"].values(), strict=True)]
    # Averaged over the run, the ground carries the weight (vertical CoM motion is small).
    assert sum(fz) / len(fz) == pytest.approx(d["mass"] * 9.81, rel=0.05)


def test_playback_poses_match_plan_com(tmp_path):
    from psp_opt.sim.playback import playback

    plan = plan_walk(make_terrain("stairs", 3, 0), 3)
    err = playback(plan, frame_period_s=0.05)
    assert err.max() < 1e-4


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    plan = plan_walk(make_terrain("flat", 3, 0), 3)
    path = tmp_path_factory.mktemp("push") / "plan.json"
    plan.to_json(path)
    return plan, path


def _window(plan, k):
    mode, t0, t1, steps = next(m for m in plan.modes if m[3] == (k,) and m[0] != "dual")
    return t0, t1


def test_push_phase_places_the_pulse_in_the_steps_single_support(plan_file):
    from psp_opt.sim.plan_adapter import parse_push

    plan, _ = plan_file
    t0, t1 = _window(plan, 1)
    for phase, expected in ((0.0, t0), (0.25, t0 + 0.25 * (t1 - t0)), (1.0, t1)):
        push = parse_push(f"step=1,force=40,phase={phase}", plan)
        assert push.t_s == pytest.approx(expected)
        assert (push.step, push.phase, push.direction, push.force_n) == (1, phase, "sagittal", 40)
    # Default: mid single support, 0.1 s.
    push = parse_push("step=1,force=40", plan)
    assert push.t_s == pytest.approx(0.5 * (t0 + t1)) and push.duration_s == 0.1
    assert plan.steps[1].touchdown_time_s < t0 < t1 < plan.steps[1].liftoff_time_s


@pytest.mark.parametrize("direction", ["sagittal", "lateral"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_push_force_sign_and_direction_in_the_steps_heading_frame(plan_file, direction, sign):
    from psp_opt.sim.plan_adapter import parse_push

    plan, _ = plan_file
    h = plan.steps[2].heading_rad
    forward = np.array([np.cos(h), np.sin(h), 0.0])
    left = np.array([-np.sin(h), np.cos(h), 0.0])
    push = parse_push(f"step=2,force={sign * 50:g},direction={direction}", plan)
    e = forward if direction == "sagittal" else left
    np.testing.assert_allclose(push.force_W, sign * 50.0 * e, atol=1e-12)
    d = push.to_dict()
    assert d["force_n"] == sign * 50 and d["direction"] == direction and d["step"] == 2


@pytest.mark.parametrize(
    "spec, words",
    [
        ("step=1,force=50,phase=1.5", ["phase", "1.5"]),
        ("step=1,force=50,phase=-0.1", ["phase", "-0.1"]),
        ("step=1,force=50,phase=nan", ["phase", "nan"]),
        ("step=1,force=50,phase=inf", ["phase", "inf"]),
        ("step=1,force=nan", ["force", "nan"]),
        ("step=1,force=-inf", ["force", "inf"]),
        ("step=1,force=50,strength=3", ["unknown push key", "strength"]),
        ("step=1,force=50,phase", ["push spec"]),
        ("step=1", ["force"]),
        ("step=one,force=50", ["step", "one"]),
        ("step=9,force=50", ["step 9"]),
        ("step=1,force=50,direction=up", ["direction", "up"]),
        ("step=1,force=50,duration=0", ["duration", "0"]),
    ],
)
def test_bad_push_specs_are_one_line_errors_with_exit_2(plan_file, tmp_path, capsys, spec, words):
    from psp_opt.cli import main

    _, path = plan_file
    out = tmp_path / "sim.json"
    assert main(["simulate", "--plan", str(path), "--out", str(out), "--push", spec]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err
    assert not out.exists()


def test_negative_pushes_from_the_cli_push_backward_and_to_the_right(tmp_path):
    plan = plan_walk(make_terrain("flat", 6, 0), 6)
    path = tmp_path / "plan.json"
    plan.to_json(path)
    out = tmp_path / "sim.json"
    specs = [
        "step=2,force=-60,direction=sagittal,duration=0.1,phase=0.3",
        "step=4,force=-60,direction=lateral,duration=0.1,phase=0.3",
    ]
    argv = ["simulate", "--plan", str(path), "--out", str(out)]
    assert _run(argv + [a for s in specs for a in ("--push", s)]) == 0
    d = json.loads(out.read_text())
    assert d["fell"] is False
    assert [(p["step"], p["phase"], p["direction"], p["force_n"]) for p in d["pushes"]] == [
        (2, 0.3, "sagittal", -60.0),
        (4, 0.3, "lateral", -60.0),
    ]
    t = np.array(d["samples"]["t"])
    v = np.array(d["samples"]["com_velocity"])
    S = plan.samples
    for push in d["pushes"]:
        k = push["step"]
        t0, t1 = _window(plan, k)
        assert push["t"] == pytest.approx(t0 + push["phase"] * (t1 - t0))
        h = plan.steps[k].heading_rad
        e = np.array([np.cos(h), np.sin(h)]) if k == 2 else np.array([-np.sin(h), np.cos(h)])
        # 6 N s on 30 kg: the CoM velocity along e drops by up to 0.2 m/s against the plan's
        # (the CoM feedback already acts during the pulse: measured 0.19 and 0.16 with the
        # QP's CoM weight 10, 0.12 laterally with 200).
        i0, i1 = np.searchsorted(t, [push["t"] - 0.005, push["t"] + push["duration"] + 0.005])

        def gap(i, e=e):
            plan_v = [np.interp(t[i], S.t_s, S.com_velocity_W[:, j]) for j in range(2)]
            return float(e @ (v[i, :2] - plan_v))

        assert -0.25 < gap(i1) - gap(i0) < -0.09
