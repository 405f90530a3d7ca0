"""One page with every plan figure: 3D view and top view, phase portraits, leg forces and
friction-cone angles, CoM accelerations."""

from __future__ import annotations

from matplotlib.figure import Figure

from psp_opt.plan import Plan
from psp_opt.viz.accelerations import draw_accelerations
from psp_opt.viz.forces import draw_forces
from psp_opt.viz.phase_portraits import draw_phase_portraits
from psp_opt.viz.plan_style import is_elongated, plan_title
from psp_opt.viz.terrain_3d import draw_terrain_3d
from psp_opt.viz.top_view import draw_top_view


def plot_plan_summary(plan: Plan, *, title: str | None = None) -> Figure:
    """One page with all of the plan figures, titled with how the plan was made (heuristic,
    explicit keyframes or optimised), the terrain, its seed, the number of steps and the
    duration (or ``title``); the number of warnings is appended."""
    fig = Figure(figsize=(18.0, 21.0), layout="constrained")
    if is_elongated(plan):
        # a strip of terrain: 3D view and top view each take the full width
        rows = fig.subfigures(4, 1, height_ratios=[1.0, 0.62, 0.95, 1.2], hspace=0.02)
        draw_terrain_3d(plan, rows[0], 25.0, -72.0, zoom=1.6)
        draw_top_view(plan, rows[1])
        rows = [None, *rows[2:]]
    else:
        rows = fig.subfigures(3, 1, height_ratios=[1.25, 0.95, 1.2], hspace=0.02)
        top = rows[0].subfigures(1, 2, width_ratios=[1.0, 1.0], wspace=0.02)
        draw_terrain_3d(plan, top[0], 32.0, -60.0)
        draw_top_view(plan, top[1])
    draw_phase_portraits(plan, rows[1], None)
    bottom = rows[2].subfigures(1, 2, width_ratios=[1.0, 1.0], wspace=0.02)
    draw_forces(plan, bottom[0])
    draw_accelerations(plan, bottom[1])
    for ax in fig.axes:  # the page title says what the plan is; each panel says what it shows
        ax.set_title(ax.get_title().split("\n")[0])
    if title is None:
        title = plan_title(plan)
        if plan.warnings:
            title += f"  ({len(plan.warnings)} warning{'s' if len(plan.warnings) > 1 else ''})"
    fig.suptitle(title, fontsize=16, fontweight="bold")
    return fig
