"""The top view (paper Fig. 7a): CoM path and footholds over the terrain height in colour."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure, SubFigure
from matplotlib.tri import Triangulation

from psp_opt.model.frames import heading_frame
from psp_opt.plan import Plan
from psp_opt.viz.plan_style import (
    TERRAIN_CMAP,
    draw_footholds,
    is_elongated,
    legend_below,
    plan_extent,
    plan_title,
    target_figure,
    terrain_norm,
)


def _height_map(ax, plan: Plan):
    """The blocks' heights, Gouraud-shaded, with their outlines; returns the mappable."""
    blocks = sorted(plan.terrain.blocks, key=lambda b: float(b.corners_W[:, 2].mean()))
    xs, ys, zs, tris = [], [], [], []
    for j, b in enumerate(blocks):
        c = b.corners_W
        xs.extend(c[:, 0])
        ys.extend(c[:, 1])
        zs.extend(c[:, 2])
        o = 4 * j
        tris += [(o, o + 1, o + 2), (o, o + 2, o + 3)]
    tri = Triangulation(np.array(xs), np.array(ys), np.array(tris))
    cmap, norm = colormaps[TERRAIN_CMAP], terrain_norm(plan)
    mappable = ax.tripcolor(tri, np.array(zs), shading="gouraud", cmap=cmap, norm=norm)
    outlines = [b.corners_W[:, :2] for b in blocks]
    ax.add_collection(
        PolyCollection(outlines, facecolors="none", edgecolors="0.25", linewidths=0.5)
    )
    return mappable


def draw_top_view(plan: Plan, target, colorbar: bool = True):
    """Draw the top view into ``target``; returns the map's axes (and the colour bar's)."""
    ax = target.add_subplot()
    mappable = _height_map(ax, plan)
    com = plan.samples.com_W
    (ln,) = ax.plot(com[:, 0], com[:, 1], color="k", lw=1.5, label="CoM", zorder=4)
    ln.set_gid("com-path")
    draw_footholds(ax, plan, three_d=False)
    sagittal, _ = heading_frame(plan.steps[0].heading_rad)
    ax.annotate(
        "start",
        xy=com[0, :2],
        xytext=com[0, :2] - 0.35 * sagittal,
        arrowprops={"arrowstyle": "->", "color": "k"},
        ha="center",
        va="center",
        fontsize=8,
    )
    x0, x1, y0, y1 = plan_extent(plan, pad=0.45)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Top view over the terrain height\n{plan_title(plan)}")
    legend_below(ax, offset=-0.3 if is_elongated(plan) else -0.12)
    axes = [ax]
    if colorbar:
        shrink = 1.0 if is_elongated(plan) else 0.85
        cb = target.colorbar(mappable, ax=ax, shrink=shrink, pad=0.01)
        cb.set_label("terrain height (m)")
        axes.append(cb.ax)
    return axes


def plot_top_view(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Top view (paper Fig. 7a): CoM path and footholds over the terrain height in colour.

    Two axes: the map and its height colour bar (m).
    """
    x0, x1, y0, y1 = plan_extent(plan, pad=0.45)
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    w = 9.0
    root, target = target_figure(fig, (w, float(np.clip(w * aspect * 0.9 + 1.8, 3.6, 10.0))))
    draw_top_view(plan, target)
    return root
