"""The simulation part of ``psp demo``: 25 steps on rough circular terrain with one push.

:func:`run_sim_demo` plans the walk (:func:`psp_opt.planning.plan_walk` on
``make_terrain("circular", 25, seed)``), executes it in Drake under the whole-body QP with the
robust controller (:func:`psp_opt.sim.plan_adapter.simulate_plan`), with one sagittal push
(:data:`DEMO_PUSH`), and writes into ``out_dir``:

* ``sim.json``: the psp-sim/1 record;
* ``sim.html``: a self-contained meshcat replay whose camera follows the robot
  (:func:`psp_opt.sim.meshcat_scene.write_replay`; no live meshcat URL is printed);
* ``sim.png``: simulated vs planned CoM and foot forces, torso attitude, wheel speeds and
  torques over the whole run (:func:`psp_opt.sim.plots.plot_simulation`);
  ``sim_first_stage.png``: sigma, omega, tau_y of the first stage and the re-placed
  touchdowns.

Errors of the planner (``InfeasiblePlanError``, a ``PspError``) propagate to the caller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DEMO_STEPS = 25
DEMO_PUSH = "step=8,force=120,direction=sagittal,duration=0.1"
"""The demo's push: 12 N s along the heading at mid-stance of step 8."""

SIM_PARTS = ("simulate", "sim.html", "sim.json", "sim.png", "sim_first_stage.png")
"""The parts of :func:`run_sim_demo`, in order (what its ``progress`` is told)."""


class _NoProgress:
    def part(self, name: str) -> None:
        pass

    def done(self) -> None:
        pass

    def simulated(self, t_s: float, duration_s: float) -> None:
        pass


def run_sim_demo(out_dir: Path, seed: int, plan=None, progress=None) -> dict:
    """Plan, simulate with one sagittal push, write the record, replay and plots.

    Args:
        out_dir: output directory (created if missing).
        seed: terrain seed.
        plan: the :class:`~psp_opt.plan.Plan` to execute (default: ``plan_walk`` on
            ``make_terrain("circular", 25, seed)``); the Drake biped is its robot's.
        progress: told of each of :data:`SIM_PARTS`: ``progress.part(name)`` as it begins,
            ``progress.done()`` when it ends (the demo's stage bar), and of the Drake run's
            simulated time: ``progress.simulated(t_s, duration_s)``; None: nobody.

    Returns:
        ``{"fell": bool, "touchdowns": int, "touchdown_errors_m": [..],
        "max_touchdown_error_m": float, "replaced_steps": [..], "replacements": str,
        "closing_touchdown": bool, "recovery_events": [(kind, step), ..],
        "max_friction_ratio": float, "real_time_factor": float, "sim_seconds": float,
        "wall_seconds": float, "push": {...}, "files": {name: path}}``. ``touchdowns`` and
        ``touchdown_errors_m`` cover the plan's steps, not the closing touchdown after the
        plan's end (``closing_touchdown`` says whether it happened); ``replaced_steps`` are
        the plan indices of the re-placed footholds and ``replacements`` their line
        (:func:`psp_opt.sim.replacements.format_steps`).
    """
    from psp_opt.planning import plan_walk
    from psp_opt.sim.meshcat_scene import recording_meshcat, start_camera, write_replay
    from psp_opt.sim.plan_adapter import parse_push, simulate_plan
    from psp_opt.sim.plots import plot_first_stage, plot_simulation
    from psp_opt.terrain.generators import make_terrain

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if plan is None:
        plan = plan_walk(make_terrain("circular", DEMO_STEPS, seed), DEMO_STEPS)
    push = parse_push(DEMO_PUSH, plan)
    files = {
        "sim_json": out / "sim.json",
        "replay_html": out / "sim.html",
        "plot": out / "sim.png",
        "first_stage_plot": out / "sim_first_stage.png",
    }
    progress = _NoProgress() if progress is None else progress
    meshcat = recording_meshcat()  # no live URL: the server ends with the process
    progress.part("simulate")
    result = simulate_plan(plan, [push], meshcat=meshcat, progress=progress.simulated)
    progress.done()
    progress.part("sim.html")
    if result.com_W.size:
        start_camera(meshcat, result.com_W[0])
    write_replay(meshcat, files["replay_html"])
    progress.done()
    progress.part("sim.json")
    result.write_json(files["sim_json"])
    progress.done()
    import matplotlib.pyplot as plt

    progress.part("sim.png")
    plt.close(plot_simulation(result, plan, files["plot"]))
    progress.done()
    progress.part("sim_first_stage.png")
    plt.close(plot_first_stage(result, files["first_stage_plot"]))
    progress.done()
    return _summary(result, plan, push, files)


def _summary(result, plan, push, files: dict) -> dict:
    """The dict :func:`run_sim_demo` returns (see there)."""
    from psp_opt.sim.replacements import format_steps, moves_from_touchdowns

    tds = result.plan_touchdowns
    errors = [float(np.linalg.norm(td.actual_W - td.planned_W)) for td in tds]
    moves = moves_from_touchdowns(
        result.touchdowns, [s.heading_rad for s in plan.steps], result.recovery_events
    )
    return {
        "fell": bool(result.fell),
        "touchdowns": len(tds),
        "closing_touchdown": result.closing_touchdown is not None,
        "touchdown_errors_m": errors,
        "max_touchdown_error_m": max(errors) if errors else float("nan"),
        "replaced_steps": [m.step for m in moves],
        "replacements": format_steps(moves),
        "recovery_events": [(e["kind"], int(e["step"])) for e in result.recovery_events],
        "max_friction_ratio": float(result.friction_ratio.max())
        if result.friction_ratio.size
        else 0.0,
        "real_time_factor": float(result.real_time_factor),
        "sim_seconds": float(result.sim_seconds),
        "wall_seconds": float(result.wall_seconds),
        "push": push.to_dict(),
        "files": {k: str(v) for k, v in files.items()},
    }
