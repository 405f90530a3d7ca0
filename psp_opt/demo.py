"""The whole pipeline of ``psp demo``: plan, optimise, push, simulate, on 25 steps of rough ground.

:func:`run_demo` runs four stages and reports one line per stage through ``report``:

1. :func:`psp_opt.planning.plan_walk` on ``make_terrain("circular", 25, seed)`` with the
   heuristic keyframes, written as ``plan.json`` with its figures;
2. :func:`psp_opt.optim.keyframe_nlp.optimize_plan` (CasADi/IPOPT) on the same terrain,
   ``plan_optimized.json`` and ``summary_optimized.png``;
3. the reduced-order closed loop pushed sagittally (0.5 m/s) and laterally (0.25 m/s) at
   step 2 of an 8-step flat walk (paper Examples 4 and 5), as figures;
4. when Drake is installed, :func:`psp_opt.sim.demo.run_sim_demo` executes the optimised plan
   on the Drake biped with one sagittal push (``sim.json``, ``sim.html``, ``sim.png``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

DEMO_STEPS = 25
"""Steps of the demo walk."""


def _plan_stage(out: Path, seed: int, report: Callable[[str], None]):
    from psp_opt import viz
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    terrain = make_terrain("circular", DEMO_STEPS, seed)
    t0 = time.perf_counter()
    plan = plan_walk(terrain, DEMO_STEPS)
    ms = (time.perf_counter() - t0) * 1e3
    plan.to_json(out / "plan.json")
    report(
        f"1/4 planned {DEMO_STEPS} steps over random rough circular terrain (seed {seed}) in "
        f"{ms:.1f} ms -> {out / 'plan.json'}"
    )
    figures = {
        "summary": viz.plot_plan_summary,
        "terrain_3d": viz.plot_terrain_3d,
        "top_view": viz.plot_top_view,
        "phase_portraits": viz.plot_phase_portraits,
        "forces": viz.plot_forces,
        "com_accelerations": viz.plot_com_accelerations,
    }
    for name, figure in figures.items():
        viz.save_figure(figure(plan), out / f"{name}.png")
    return terrain, plan


def _optimise_stage(out: Path, terrain, robustness_weight, report: Callable[[str], None]):
    from psp_opt.optim.keyframe_nlp import optimize_plan
    from psp_opt.viz import plot_plan_summary, save_figure

    weights = {} if robustness_weight is None else {"robustness_weight": robustness_weight}
    opt = optimize_plan(terrain, DEMO_STEPS, **weights)
    info = opt.extra["optimizer"]
    opt.to_json(out / "plan_optimized.json")
    save_figure(plot_plan_summary(opt), out / "summary_optimized.png")
    report(
        f"2/4 optimised keyframes and CoM surfaces (robustness weight "
        f"{info['robustness_weight']:g}): {info['status']}, "
        f"{info['iterations']} iterations, {info['solve_seconds'] * 1e3:.0f} ms -> "
        f"{out / 'plan_optimized.json'}"
    )
    return opt


def _push_stage(out: Path, report: Callable[[str], None]):
    from psp_opt.control.closed_loop import Disturbance, simulate_plan_closed_loop
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain
    from psp_opt.viz.push import plot_lateral_push, plot_sagittal_push

    flat = plan_walk(make_terrain("flat", 8, 0), 8)
    sag = simulate_plan_closed_loop(flat, [Disturbance(0.5, "sagittal", step=2)])
    plot_sagittal_push(sag, path=out / "example4_sagittal_push.png")
    lat = simulate_plan_closed_loop(flat, [Disturbance(0.25, "lateral", step=2)])
    plot_lateral_push(lat, path=out / "example5_lateral_push.png")
    report(
        f"3/4 pushes on the reduced-order closed loop: sagittal 0.5 m/s re-placed steps "
        f"{list(sag.replaced_steps)}, lateral 0.25 m/s re-placed steps "
        f"{list(lat.replaced_steps)}"
    )
    return sag, lat


def _drake_stage(out: Path, seed: int, plan, report: Callable[[str], None]) -> dict | None:
    try:
        import pydrake  # noqa: F401
    except ImportError:
        report(
            "4/4 skipped the Drake simulation: install the 'sim' extra (pip install -e '.[sim]')"
        )
        return None
    from psp_opt.sim.demo import run_sim_demo

    summary = run_sim_demo(out, seed, plan=plan)
    push_n = math.hypot(*summary["push"]["force"])
    state = "FELL" if summary["fell"] else f"walked all {DEMO_STEPS} steps"
    report(
        f"4/4 Drake biped {state} with a {push_n:.0f} N push "
        f"(re-placed steps {summary['replaced_steps']}), max touchdown error "
        f"{summary['max_touchdown_error_m'] * 100:.1f} cm, real-time factor "
        f"{summary['real_time_factor']:.2f} -> {out / 'sim.html'} (meshcat replay)"
    )
    return summary


def run_demo(
    out_dir: str | Path,
    seed: int = 0,
    robustness_weight: float | None = None,
    report: Callable[[str], None] = print,
) -> dict:
    """Run the four stages of the demo, writing every file into ``out_dir``.

    Args:
        out_dir: output folder (created if missing).
        seed: seed of the circular rough terrain.
        robustness_weight: the optimiser's weight of the recoverable-push margin (default:
            :data:`psp_opt.optim.keyframe_nlp.DEFAULT_ROBUSTNESS_WEIGHT`).
        report: called with one line of text per stage.

    Returns:
        A dict: ``plan`` and ``optimized`` (the two plans), ``pushes`` (the sagittal and
        lateral closed-loop results) and ``sim`` (the summary of
        :func:`psp_opt.sim.demo.run_sim_demo`, or None without Drake).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    terrain, plan = _plan_stage(out, seed, report)
    opt = _optimise_stage(out, terrain, robustness_weight, report)
    pushes = _push_stage(out, report)
    sim = _drake_stage(out, seed, opt, report)
    if sim is not None:
        report(f"wrote plans, figures, sim.json and sim.html in {out}/")
    return {"plan": plan, "optimized": opt, "pushes": pushes, "sim": sim}
