"""The whole pipeline of ``psp demo``: plan, optimise, push, simulate, on 25 steps of rough ground.

:func:`run_demo` runs four stages and reports one line per stage through ``report``, each
ending with the stage's wall time (``time.perf_counter`` around the whole stage: planning or
solving, the pushes, figures and files written):

1. :func:`psp_opt.planning.plan_walk` on ``make_terrain("circular", 25, seed)`` with the
   heuristic keyframes, written as ``plan.json`` with its figures;
2. :func:`psp_opt.optim.keyframe_nlp.optimize_plan` (CasADi/IPOPT) on the same terrain,
   ``plan_optimized.json`` and ``summary_optimized.png``;
3. the reduced-order closed loop pushed sagittally (0.5 m/s) and laterally (0.25 m/s) at
   step 2 of an 8-step flat walk (:data:`PUSH_WALK_STEPS`; paper Examples 4 and 5), as
   figures;
4. when Drake is installed, :func:`psp_opt.sim.demo.run_sim_demo` executes the optimised plan
   on the Drake biped with one sagittal push (``sim.json``, ``sim.html``, ``sim.png``).

With ``progress``, each stage shows a tqdm bar of its parts on stderr once it has run for
:data:`psp_opt.sizes.PROGRESS_DELAY_S` (so only the longer stages show one). Every stage plans
for ``robot`` (default: the built-in :data:`psp_opt.robot.DEFAULT_ROBOT`); the Drake biped is
built from the plan's robot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

from psp_opt.sim.demo import SIM_PARTS

DEMO_STEPS = 25
"""Steps of the demo walk."""

STAGES = 4
"""Stages of the demo."""

PUSH_WALK_STEPS = 8
"""Steps of the flat walk pushed at step 2 in stage 3."""

PLAN_FIGURES = {
    "summary": "plot_plan_summary",
    "terrain_3d": "plot_terrain_3d",
    "top_view": "plot_top_view",
    "phase_portraits": "plot_phase_portraits",
    "forces": "plot_forces",
    "com_accelerations": "plot_com_accelerations",
}
"""The figures of stage 1: ``NAME.png`` -> the :mod:`psp_opt.viz` function drawing it."""


class _Stage:
    """One stage: its wall time (s) from ``with`` to the end, and a bar of ``parts`` parts."""

    def __init__(self, index: int, title: str, parts: int, progress: bool) -> None:
        self.index, self.title, self.parts, self.progress = index, title, parts, progress
        self.seconds = math.nan

    def __enter__(self) -> _Stage:
        from psp_opt.sizes import SimulatedTimeBar, progress_bar

        self._t0 = time.perf_counter()
        desc = f"{self.index}/{STAGES} {self.title}"
        self.bar = progress_bar(self.parts, desc, self.progress, unit="part")
        self.sim_bar = SimulatedTimeBar(f"{desc} run", self.progress)
        return self

    def part(self, name: str) -> None:
        """Name the part that begins (shown beside the bar)."""
        self.bar.set_postfix_str(name)

    def done(self) -> None:
        """One part finished (ends the simulated-time bar of a Drake run, if any)."""
        self.sim_bar.close()
        self.bar.update(1)

    def simulated(self, t_s: float, duration_s: float) -> None:
        """A Drake run of this stage reached ``t_s`` of ``duration_s`` simulated seconds: a
        second bar, in simulated seconds (:class:`psp_opt.sizes.SimulatedTimeBar`)."""
        self.sim_bar(t_s, duration_s)

    def __exit__(self, *exc) -> None:
        self.sim_bar.close()
        self.bar.close()
        self.seconds = time.perf_counter() - self._t0

    def line(self, text: str) -> str:
        """``"I/4 text (wall T s)"``."""
        return f"{self.index}/{STAGES} {text} (wall {self.seconds:.1f} s)"


def _plan_stage(out: Path, seed: int, robot, stage: _Stage):
    from psp_opt import viz
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    stage.part("plan")
    terrain = make_terrain("circular", DEMO_STEPS, seed)
    plan = plan_walk(terrain, DEMO_STEPS, robot=robot)
    plan.to_json(out / "plan.json")
    stage.done()
    for name, function in PLAN_FIGURES.items():
        stage.part(f"{name}.png")
        viz.save_figure(getattr(viz, function)(plan), out / f"{name}.png")
        stage.done()
    text = (
        f"planned {DEMO_STEPS} steps over random rough circular terrain (seed {seed}) "
        f"-> {out / 'plan.json'} and {len(PLAN_FIGURES)} figures"
    )
    return terrain, plan, text


def _optimise_stage(out: Path, terrain, robustness_weight, robot, stage: _Stage):
    from psp_opt.optim.keyframe_nlp import optimize_plan
    from psp_opt.viz import plot_plan_summary, save_figure

    stage.part("IPOPT")
    weights = {} if robustness_weight is None else {"robustness_weight": robustness_weight}
    opt = optimize_plan(terrain, DEMO_STEPS, robot=robot, **weights)
    info = opt.extra["optimizer"]
    opt.to_json(out / "plan_optimized.json")
    stage.done()
    stage.part("summary_optimized.png")
    save_figure(plot_plan_summary(opt), out / "summary_optimized.png")
    stage.done()
    text = (
        f"optimised keyframes and CoM surfaces (robustness weight "
        f"{info['robustness_weight']:g}): {info['status']}, {info['iterations']} iterations "
        f"-> {out / 'plan_optimized.json'}"
    )
    return opt, text


def _push_stage(out: Path, robot, stage: _Stage):
    from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
    from psp_opt.planning import plan_walk
    from psp_opt.sim.replacements import format_steps, moves_from_feet
    from psp_opt.terrain.generators import make_terrain
    from psp_opt.viz.push import plot_lateral_push, plot_sagittal_push

    n = PUSH_WALK_STEPS
    flat = plan_walk(make_terrain("flat", n, 0), n, robot=robot)
    runs = []
    for dv, axis, plot, name in (
        (0.5, "sagittal", plot_sagittal_push, "example4_sagittal_push.png"),
        (0.25, "lateral", plot_lateral_push, "example5_lateral_push.png"),
    ):
        stage.part(f"{axis} push")
        res = simulate_plan_closed_loop(flat, [Disturbance(dv, axis, step=2)])
        stage.done()
        stage.part(name)
        plot(res, context=f"flat terrain, {n} steps", path=out / name)
        stage.done()
        moves = moves_from_feet(
            [s.foot_W for s in res.plan.steps],
            [s.foot_W for s in flat.steps],
            [s.heading_rad for s in flat.steps],
            res.events,
        )
        runs.append((res, f"{axis} {dv:g} m/s re-placed steps {format_steps(moves)}"))
    text = "pushes on the reduced-order closed loop: " + "; ".join(t for _, t in runs)
    return (runs[0][0], runs[1][0]), text


def _drake_stage(out: Path, seed: int, plan, stage: _Stage) -> tuple[dict | None, str]:
    try:
        import pydrake  # noqa: F401
    except ImportError:
        return (
            None,
            "skipped the Drake simulation: install the 'sim' extra (pip install -e '.[sim]')",
        )
    from psp_opt.sim.demo import run_sim_demo

    summary = run_sim_demo(out, seed, plan=plan, progress=stage)
    push_n = math.hypot(*summary["push"]["force"])
    state = "FELL" if summary["fell"] else f"walked all {DEMO_STEPS} steps"
    text = (
        f"Drake biped {state} with a {push_n:.0f} N push "
        f"(re-placed steps {summary['replacements']}), max touchdown error "
        f"{summary['max_touchdown_error_m'] * 100:.1f} cm, real-time factor "
        f"{summary['real_time_factor']:.2f} -> {out / 'sim.html'} (meshcat replay)"
    )
    return summary, text


def run_demo(
    out_dir: str | Path,
    seed: int = 0,
    robustness_weight: float | None = None,
    report: Callable[[str], None] = print,
    *,
    robot=None,
    progress: bool = False,
) -> dict:
    """Run the four stages of the demo, writing every file into ``out_dir``.

    Args:
        out_dir: output folder (created if missing).
        seed: seed of the circular rough terrain.
        robustness_weight: the optimiser's weight of the re-placement robustness margin (default:
            :data:`psp_opt.optim.keyframe_nlp.DEFAULT_ROBUSTNESS_WEIGHT`).
        report: called with one line of text per stage, ending with its wall time (s).
        robot: the :class:`~psp_opt.robot.RobotDescription` every stage plans for (default:
            the built-in robot).
        progress: show a tqdm bar of each stage's parts on stderr (only once a stage has run
            for :data:`psp_opt.sizes.PROGRESS_DELAY_S`).

    Returns:
        A dict: ``plan`` and ``optimized`` (the two plans), ``pushes`` (the sagittal and
        lateral closed-loop results), ``sim`` (the summary of
        :func:`psp_opt.sim.demo.run_sim_demo`, or None without Drake) and ``wall_s`` (the
        wall time of each stage, s).
    """
    from psp_opt.robot import DEFAULT_ROBOT

    robot = DEFAULT_ROBOT if robot is None else robot
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    walls = []
    with _Stage(1, "plan", 1 + len(PLAN_FIGURES), progress) as stage:
        terrain, plan, text = _plan_stage(out, seed, robot, stage)
    report(stage.line(text))
    walls.append(stage.seconds)
    with _Stage(2, "optimise", 2, progress) as stage:
        opt, text = _optimise_stage(out, terrain, robustness_weight, robot, stage)
    report(stage.line(text))
    walls.append(stage.seconds)
    with _Stage(3, "pushes", 4, progress) as stage:
        pushes, text = _push_stage(out, robot, stage)
    report(stage.line(text))
    walls.append(stage.seconds)
    with _Stage(4, "Drake", len(SIM_PARTS), progress) as stage:
        sim, text = _drake_stage(out, seed, opt, stage)
    report(stage.line(text))
    walls.append(stage.seconds)
    if sim is not None:
        report(f"wrote plans, figures, sim.json and sim.html in {out}/ (wall {sum(walls):.1f} s)")
    return {"plan": plan, "optimized": opt, "pushes": pushes, "sim": sim, "wall_s": walls}
