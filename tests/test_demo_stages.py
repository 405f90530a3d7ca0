"""``psp demo``'s stages (psp_opt.demo): one line each with its wall time, progress bars on
stderr, every stage planning for the robot given; figures and Drake are left out here
(tests/test_cli.py runs the whole demo)."""

from __future__ import annotations

import re

import pytest

import psp_opt.demo as demo
from psp_opt.robot import RobotDescription


def test_a_stage_line_carries_the_wall_time_of_the_whole_stage(monkeypatch):
    clock = iter([100.0, 107.625])
    monkeypatch.setattr(demo.time, "perf_counter", lambda: next(clock))
    with demo._Stage(2, "optimise", 2, progress=False) as stage:
        stage.part("IPOPT")
        stage.done()
    assert stage.seconds == pytest.approx(7.625)
    assert stage.line("optimised") == "2/4 optimised (wall 7.6 s)"


def test_stages_show_a_tqdm_bar_only_with_progress():
    from tqdm import tqdm

    with demo._Stage(1, "plan", 3, progress=True) as stage:
        assert isinstance(stage.bar, tqdm) and stage.bar.total == 3
        assert stage.bar.desc.startswith("1/4 plan")
    with demo._Stage(1, "plan", 3, progress=False) as stage:
        assert not isinstance(stage.bar, tqdm)


def test_every_stage_plans_for_the_robot_and_reports_its_wall_time(tmp_path, monkeypatch):
    from dataclasses import replace

    import psp_opt.optim.keyframe_nlp as nlp
    import psp_opt.viz as viz
    import psp_opt.viz.push as push_plots
    from psp_opt.planning import plan_walk

    def fake_optimize(terrain, n, robot, **weights):  # the optimiser is tested elsewhere
        info = {"robustness_weight": 5.0, "status": "Solve_Succeeded", "iterations": 1}
        return replace(plan_walk(terrain, n, robot=robot), extra={"optimizer": info})

    monkeypatch.setattr(nlp, "optimize_plan", fake_optimize)
    monkeypatch.setattr(demo, "DEMO_STEPS", 6)
    monkeypatch.setattr(demo, "PUSH_WALK_STEPS", 5)
    monkeypatch.setattr(demo, "PLAN_FIGURES", {})
    monkeypatch.setattr(viz, "save_figure", lambda fig, path: path)
    monkeypatch.setattr(viz, "plot_plan_summary", lambda plan: None)
    for name in ("plot_sagittal_push", "plot_lateral_push"):
        monkeypatch.setattr(push_plots, name, lambda res, path, context=None: path)
    monkeypatch.setattr(demo, "_drake_stage", lambda out, seed, plan, stage: (None, "skipped"))
    robot = RobotDescription(mass_kg=45.0, flywheel_torque_max_nm=40.0)
    lines: list[str] = []
    res = demo.run_demo(tmp_path, 0, None, lines.append, robot=robot)
    assert res["plan"].robot == res["optimized"].robot == robot
    assert all(r.plan.robot == robot for r in res["pushes"])
    assert len(lines) == 4 and len(res["wall_s"]) == 4
    for i, (line, wall) in enumerate(zip(lines, res["wall_s"], strict=True), start=1):
        m = re.fullmatch(rf"{i}/4 .* \(wall (\d+\.\d) s\)", line)
        assert m, line
        assert float(m.group(1)) == pytest.approx(wall, abs=0.05)
    assert "ms" not in lines[0] and "ms" not in lines[1]  # no in-process sub-times
    assert "re-placed steps 3" in lines[2]
