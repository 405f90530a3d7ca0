"""Leg ground reaction forces and friction-cone angles over time (paper Fig. 7b-c)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.patches import Patch

from psp_opt.plan import Plan
from psp_opt.viz.plan_data import _shade_dual, friction_cone_angles_deg, leg_forces_local
from psp_opt.viz.plan_style import (
    COMPONENT_COLORS,
    DUAL_COLOR,
    SIDE_COLORS,
    plan_title,
    target_figure,
)


def draw_forces(plan: Plan, target):
    axes = target.subplots(3, 1, sharex=True, height_ratios=[1.0, 1.0, 0.8])
    t = plan.samples.t_s
    F = leg_forces_local(plan)
    ang = friction_cone_angles_deg(plan)
    for ax, side in zip(axes[:2], ("left", "right"), strict=True):
        _shade_dual(ax, plan)
        for j, comp in enumerate(("sagittal", "lateral", "vertical")):
            (ln,) = ax.plot(t, F[side][:, j], color=COMPONENT_COLORS[comp], lw=1.1, label=comp)
            ln.set_gid(f"force-{side}-{comp}")
        ax.axhline(0.0, color="0.3", lw=0.5)
        fin = F[side][np.isfinite(F[side])]
        if fin.size:
            lo, hi = float(min(fin.min(), 0.0)), float(fin.max())
            ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.28 * (hi - lo))
        ax.set_ylabel("force (N)")
        ax.set_title(f"{side.capitalize()} leg ground reaction force (step heading frame)")
        handles = ax.get_legend_handles_labels()[0] + [
            Patch(color=DUAL_COLOR, label="dual support")
        ]
        ax.legend(handles=handles, loc="upper right", ncol=4, fontsize="small", framealpha=0.85)
        ax.grid(True, lw=0.3, alpha=0.5)
    ax = axes[2]
    _shade_dual(ax, plan)
    for side in ("left", "right"):
        (ln,) = ax.plot(t, ang[side], color=SIDE_COLORS[side], lw=1.1, label=f"{side} leg")
        ln.set_gid(f"friction-angle-{side}")
    lim = math.degrees(math.atan(plan.robot.friction_coefficient))
    ln = ax.axhline(lim, color="k", ls="--", lw=1.0, label=f"friction-cone limit ({lim:.0f}°)")
    ln.set_gid("friction-limit")
    finite = np.concatenate([a[np.isfinite(a)] for a in ang.values()])
    top = max(lim, float(finite.max()) if finite.size else 0.0)
    ax.set_ylim(0.0, top * 1.18 + 1.0)
    ax.set_ylabel(r"$\arctan(|f_t|/f_n)$ (deg)")
    ax.set_xlabel("time (s)")
    ax.set_title("Reaction-force angle from the contact normal")
    ax.legend(loc="upper right", ncol=3, fontsize="small", framealpha=0.85)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_xlim(t[0], t[-1])
    axes[0].set_title(f"{axes[0].get_title()}\n{plan_title(plan)}")
    return list(axes)


def plot_forces(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Leg ground reaction forces and friction-cone angle over time (paper Fig. 7b-c).

    Three axes: the left and the right leg's force (sagittal, lateral, vertical in the
    heading frame of the step the foot belongs to, N; gaps while the leg swings), and
    ``atan(|f_t| / f_n)`` (deg, about the terrain-block normal) of both legs with the
    ``atan(mu)`` limit (45 deg for mu = 1). Dual-support phases are shaded.
    """
    root, target = target_figure(fig, (11.0, 8.0))
    draw_forces(plan, target)
    return root
