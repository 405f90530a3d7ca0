"""The figures of a simulated run (psp_opt.sim.plots), on a made-up run of a real plan (no
Drake): simulated vs planned CoM and foot forces, wheel speeds and torques, the whole run."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from png_checks import read_png

from psp_opt.planning import plan_walk
from psp_opt.sim.plots import planned_foot_forces, plot_first_stage, plot_simulation
from psp_opt.sim.result import Push, SimulationResult
from psp_opt.terrain.generators import make_terrain
from psp_opt.viz.plan_style import plan_title

SETTLE_S = 1.5  # the run goes on after the plan's end (closing touchdown, settling)


@pytest.fixture(scope="module")
def plan():
    return plan_walk(make_terrain("stairs", 4, seed=0), 4)


@pytest.fixture(scope="module")
def run(plan):
    """A run that follows the plan 1 cm off in x, then stands still for SETTLE_S."""
    t = np.arange(0.0, plan.duration_s + SETTLE_S, 0.01)
    s = plan.samples
    com = np.column_stack([np.interp(t, s.t_s, s.com_W[:, j]) for j in range(3)])
    com[:, 0] += 0.01
    planned = planned_foot_forces(plan)
    forces = {
        foot: np.column_stack([np.interp(t, s.t_s, planned[foot][:, j]) for j in range(3)])
        for foot in ("left", "right")
    }
    ticks_t = np.arange(0.0, t[-1], 0.002)
    wheel_ticks = np.column_stack(
        [
            ticks_t,
            20 * np.sin(ticks_t),
            -10 * np.sin(ticks_t),
            5 * np.cos(3 * ticks_t),  # pitch motor torque (N m)
            -2 * np.cos(ticks_t),  # roll
            np.zeros_like(ticks_t),
            np.zeros_like(ticks_t),
        ]
    )
    first_stage = np.column_stack([ticks_t, np.zeros_like(ticks_t), *[ticks_t * 0] * 5])
    touchdowns = tuple(
        SimpleNamespace(t_s=st.touchdown_time_s, replaced=k == 2) for k, st in enumerate(plan.steps)
    )
    return SimulationResult(
        mass_kg=plan.robot.mass_kg,
        t_s=t,
        com_W=com,
        com_velocity_W=np.gradient(com, t, axis=0),
        torso_rpy=np.column_stack([0.01 * np.sin(t), 0.02 * np.cos(t), 0 * t]),
        contact_forces_W=forces,
        touchdowns=touchdowns,
        pushes=(Push(1.0, np.array([60.0, 0, 0]), 0.1, 1, 0.5, "sagittal", 60.0),),
        fell=False,
        sim_seconds=float(t[-1]),
        wall_seconds=1.0,
        first_stage=first_stage,
        wheel_speed_radps=np.column_stack([20 * np.sin(t), -10 * np.sin(t)]),
        wheel_ticks=wheel_ticks,
        wheel_speed_max_radps=400.0,
    )


def _axes(fig) -> dict:
    return {ax.get_ylabel(): ax for ax in fig.axes}


def test_planned_foot_forces_split_the_plans_forces_by_stance(plan):
    forces = planned_foot_forces(plan)
    total = np.array([np.asarray(f).reshape(-1, 3).sum(axis=0) for f in plan.samples.forces_W])
    np.testing.assert_allclose(forces["left"] + forces["right"], total, atol=1e-9)
    for i, steps in enumerate(plan.samples.contacts):
        feet = {str(plan.steps[k].stance) for k in steps}
        for foot in {"left", "right"} - feet:
            assert not forces[foot][i].any()  # a foot in the air carries nothing
    # the weight is carried: the vertical forces sum to m (g + z'')
    m, g = plan.robot.mass_kg, plan.robot.gravity_mps2
    fz = forces["left"][:, 2] + forces["right"][:, 2]
    ext = plan.samples.external_force_W
    ext_z = 0.0 if ext is None else ext[:, 2]
    np.testing.assert_allclose(
        fz + ext_z, m * (g + plan.samples.com_acceleration_W[:, 2]), rtol=1e-6
    )


def test_sim_figure_compares_com_and_forces_with_the_plan_over_the_whole_run(run, plan, tmp_path):
    fig = plot_simulation(run, plan, tmp_path / "sim.png")
    axes = _axes(fig)
    assert set(axes) == {
        "CoM x (m)",
        "CoM y (m)",
        "CoM z (m)",
        "torso attitude (deg)",
        "left foot force (N)",
        "right foot force (N)",
        "wheel speed (rad/s)",
        "wheel torque (N m)",
    }
    assert fig.axes[4] is axes["wheel speed (rad/s)"]
    labels = [line.get_label() for ax in fig.axes for line in ax.lines]
    assert not any("x10" in label for label in labels)  # no attitude on the force axis
    end = run.t_s[-1]
    for ax in fig.axes:
        assert ax.get_xlim()[0] == 0.0 and ax.get_xlim()[1] >= end
    # CoM: simulated and planned, the plan held to the end of the run
    x_lines = {line.get_label(): line for line in axes["CoM x (m)"].lines}
    np.testing.assert_allclose(x_lines["simulated"].get_ydata(), run.com_W[:, 0])
    np.testing.assert_allclose(x_lines["plan"].get_ydata(), plan.samples.com_W[:, 0])
    held = x_lines["plan, held after its end"]
    assert held.get_xdata()[-1] == pytest.approx(end)
    assert held.get_ydata()[-1] == pytest.approx(plan.samples.com_W[-1, 0])
    # forces: simulated and planned vertical force of each foot
    planned = planned_foot_forces(plan)
    for foot in ("left", "right"):
        lines = {line.get_label(): line for line in axes[f"{foot} foot force (N)"].lines}
        np.testing.assert_allclose(lines["plan f_z"].get_ydata(), planned[foot][:, 2])
        sim_fz = run.contact_forces_W[foot][:, 2]
        np.testing.assert_allclose(lines["simulated f_z"].get_ydata(), sim_fz)
        assert {"simulated |f_xy|", "plan |f_xy|"} <= set(lines)
    # wheels: torques at every control tick against the limit, speeds against theirs
    torque = {line.get_label(): line for line in axes["wheel torque (N m)"].lines}
    np.testing.assert_allclose(torque["pitch"].get_ydata(), run.wheel_ticks[:, 3])
    np.testing.assert_allclose(torque["roll"].get_ydata(), run.wheel_ticks[:, 4])
    limits = sorted(
        line.get_ydata()[0]
        for line in axes["wheel torque (N m)"].lines
        if line.get_label()[0] == "_"
    )
    assert limits[0] == -plan.robot.flywheel_torque_max_nm
    assert limits[-1] == plan.robot.flywheel_torque_max_nm
    # the title says what was run; the PNG is written
    title = fig.get_suptitle()
    first = plan_title(plan)
    assert title.startswith(f"Drake run of the {first[0].lower()}{first[1:]}\nwalked: 4 touchdowns")
    assert "60 N sagittal push at step 1" in title
    img = read_png(tmp_path / "sim.png")
    assert img.shape[:2] == (1000, 1400)


def test_sim_figure_without_a_plan(run):
    axes = _axes(plot_simulation(run))
    assert "CoM x (m)" in axes and not [
        line for line in axes["CoM x (m)"].lines if line.get_label().startswith("plan")
    ]


def test_first_stage_figure_spans_the_whole_run(run, tmp_path):
    fig = plot_first_stage(run, tmp_path / "fs.png")
    for ax in fig.axes:
        assert ax.get_xlim()[0] == 0.0 and ax.get_xlim()[1] >= run.t_s[-1]
    assert read_png(tmp_path / "fs.png").shape[:2] == (700, 900)
