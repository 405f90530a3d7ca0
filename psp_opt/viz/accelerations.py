"""Sagittal and lateral CoM accelerations over time (paper Fig. 7d-e)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.patches import Patch

from psp_opt.model.frames import heading_frames
from psp_opt.plan import Plan
from psp_opt.viz.plan_data import _shade_dual, local_heading_series
from psp_opt.viz.plan_style import COMPONENT_COLORS, DUAL_COLOR, plan_title, target_figure


def draw_accelerations(plan: Plan, target):
    axes = target.subplots(2, 1, sharex=True)
    smp = plan.samples
    t = smp.t_s
    th = local_heading_series(plan)
    a = smp.com_acceleration_W
    e, n = heading_frames(th)
    a_s = a[:, 0] * e[:, 0] + a[:, 1] * e[:, 1]
    a_l = a[:, 0] * n[:, 0] + a[:, 1] * n[:, 1]
    for ax, y, name, col in (
        (axes[0], a_s, "sagittal", COMPONENT_COLORS["sagittal"]),
        (axes[1], a_l, "lateral", COMPONENT_COLORS["lateral"]),
    ):
        _shade_dual(ax, plan)
        (ln,) = ax.plot(t, y, color=col, lw=1.2, label=f"{name} CoM acceleration")
        ln.set_gid(f"acc-{name}")
        lo, hi = float(np.nanmin(y)), float(np.nanmax(y))
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.22 * (hi - lo))
        ax.axhline(0.0, color="0.3", lw=0.5)
        ax.set_ylabel(r"acceleration (m/s$^2$)")
        ax.set_title(f"{name.capitalize()} CoM acceleration (heading frame)")
        handles = [ln, Patch(color=DUAL_COLOR, label="dual support")]
        ax.legend(handles=handles, loc="upper right", ncol=2, fontsize="small", framealpha=0.85)
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[1].set_xlabel("time (s)")
    axes[1].set_xlim(t[0], t[-1])
    axes[0].set_title(f"{axes[0].get_title()}\n{plan_title(plan)}")
    return list(axes)


def plot_com_accelerations(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Sagittal and lateral CoM accelerations over time (paper Fig. 7d-e), two axes.

    Projected on the heading (blended over dual support, see the module docstring);
    dual-support phases shaded.
    """
    root, target = target_figure(fig, (11.0, 5.5))
    draw_accelerations(plan, target)
    return root
