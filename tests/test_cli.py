"""The psp command line: outputs, and bad input as one line with exit code 2."""

import base64
import json
import re

import pytest
from plan_checks import check_plan_document
from png_checks import check_png

from psp_opt.cli import main


def test_plan_writes_a_valid_plan_and_plot(tmp_path, capsys):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    rc = main(
        [
            "plan",
            "--terrain",
            "concave",
            "--steps",
            "10",
            "--seed",
            "5",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["terrain"]["kind"] == "concave" and doc["terrain"]["seed"] == 5
    check_plan_document(doc)
    # the summary page (18 x 21 in at 150 dpi) with both legs' footholds (blue, red), the
    # transitions (purple) and the sagittal and lateral force components (orange, green)
    colors = ("tab:blue", "tab:red", "tab:purple", "tab:orange", "tab:green")
    check_png(png, (2700, 3150), colors=colors)
    assert "planned 10 steps" in capsys.readouterr().out


def test_plan_from_terrain_and_keyframes_files(tmp_path):
    terrain = tmp_path / "t.json"
    blocks = [
        {
            "corners": [
                [x - 0.2, -0.5, 0.1 * i],
                [x + 0.2, -0.5, 0.1 * i],
                [x + 0.2, 0.5, 0.1 * i],
                [x - 0.2, 0.5, 0.1 * i],
            ]
        }
        for i, x in enumerate([0.0, 0.4, 0.8, 1.2])
    ]
    terrain.write_text(json.dumps({"blocks": blocks}))
    kf = tmp_path / "k.json"
    kf.write_text(
        json.dumps(
            {
                "keyframes": [
                    {"apex_velocity": v, "apex_height": 1.0, "heading": 0.0}
                    for v in (0.5, 0.5, 0.4, 0.0)
                ]
            }
        )
    )
    out = tmp_path / "p.json"
    assert (
        main(
            [
                "plan",
                "--terrain-file",
                str(terrain),
                "--keyframes-file",
                str(kf),
                "--steps",
                "4",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    doc = json.loads(out.read_text())
    assert [s["apex_velocity"] for s in doc["steps"]] == [0.5, 0.5, 0.4, 0.0]
    check_plan_document(doc)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "--terrain", "moon", "--steps", "3", "--out", "x.json"], "invalid choice"),
        (["plan", "--terrain", "flat", "--steps", "0", "--out", "x.json"], "positive integer"),
        (
            ["plan", "--terrain", "flat", "--steps", "3", "--speed", "nan", "--out", "x.json"],
            "finite",
        ),
        (["plan", "--terrain", "flat", "--steps", "3", "--dt", "inf", "--out", "x.json"], "finite"),
        (
            ["plan", "--terrain-file", "/no/such.toml", "--steps", "3", "--out", "x.json"],
            "not found",
        ),
        (["plan", "--terrain", "flat", "--steps", "30", "--out", "x.json"], "foothold places"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if "30" in argv:
        # a terrain file with too few places for the steps asked
        f = tmp_path / "t.toml"
        f.write_text(
            "[[blocks]]\ncorners = [[-0.2,-0.5,0],[0.2,-0.5,0],[0.2,0.5,0],[-0.2,0.5,0]]\n"
        )
        argv = ["plan", "--terrain-file", str(f), "--steps", "30", "--out", "x.json"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_malformed_and_unjoinable_files(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[blocks]\n")
    assert main(["plan", "--terrain-file", str(bad), "--steps", "2", "--out", "x.json"]) == 2
    assert "malformed" in capsys.readouterr().err
    kf = tmp_path / "k.json"
    kf.write_text(json.dumps({"keyframes": [{"apex_velocity": v} for v in (0.6, 4.0, 0.6)]}))
    out = tmp_path / "p.json"
    rc = main(
        [
            "plan",
            "--terrain",
            "flat",
            "--steps",
            "3",
            "--keyframes-file",
            str(kf),
            "--out",
            str(out),
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "orbit_intersection at step 1" in err and err.count("\n") == 1


def test_plan_backward_flag(tmp_path):
    out = tmp_path / "b.json"
    assert (
        main(["plan", "--terrain", "circular", "--steps", "12", "--backward", "--out", str(out)])
        == 0
    )
    doc = json.loads(out.read_text())
    assert all(s["apex_velocity"] <= 0 for s in doc["steps"])
    check_plan_document(doc)


def test_demo_runs_the_whole_pipeline(tmp_path, capsys):
    pytest.importorskip("pydrake")
    out = tmp_path / "demo"
    assert main(["demo", "--out-dir", str(out)]) == 0
    text = capsys.readouterr().out
    assert "4/4 Drake biped walked all 25 steps" in text
    plan = json.loads((out / "plan.json").read_text())
    opt = json.loads((out / "plan_optimized.json").read_text())
    check_plan_document(plan)
    check_plan_document(opt)
    assert len(plan["steps"]) == len(opt["steps"]) == 25
    assert plan["terrain"] == opt["terrain"]  # the optimiser planned the same ground
    colors = ("tab:blue", "tab:red", "tab:purple", "tab:orange", "tab:green")
    check_png(out / "summary.png", (2700, 3150), colors=colors)
    check_png(out / "example4_sagittal_push.png", None, colors=("tab:blue",))
    sim = json.loads((out / "sim.json").read_text())
    assert sim["format"] == "psp-sim/1" and not sim["fell"] and len(sim["pushes"]) == 1
    # the Drake walk executed the optimised plan: its planned footholds are that plan's
    planned = {
        td["step"]: td["plan_foothold"]
        for td in sim["touchdowns"]
        if td["step"] < 25 and not td["replaced"]  # not the settling step after the plan
    }
    assert len(planned) >= 20
    for k, foot in planned.items():
        assert foot == pytest.approx(opt["steps"][k]["foot"], abs=1e-9), k
    # and the replay page holds the recorded animation of the biped
    html = (out / "sim.html").read_text()
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    anims = [b for b in map(base64.b64decode, blobs) if b"set_animation" in b]
    assert len(anims) == 1 and b"psp_biped/torso" in anims[0]
