"""The 3D figure: terrain blocks as prisms coloured by height, CoM path, footholds, legs at
the transitions; equal aspect on all three axes."""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure, SubFigure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from psp_opt.plan import Plan
from psp_opt.viz.plan_style import (
    TERRAIN_CMAP,
    draw_footholds,
    legend_below,
    plan_title,
    target_figure,
    terrain_norm,
)


def _block_prisms(ax, plan: Plan) -> float:
    """Draw the blocks (tops coloured by height, sides shaded); returns the floor height (m)."""
    cmap = colormaps[TERRAIN_CMAP]
    norm = terrain_norm(plan)
    blocks = sorted(plan.terrain.blocks, key=lambda b: float(b.corners_W[:, 2].mean()))
    floor = float(np.concatenate([b.corners_W[:, 2] for b in blocks]).min()) - 0.15
    tops, top_cols, sides, side_cols = [], [], [], []
    for b in blocks:
        c = b.corners_W
        bottom = max(b.bottom_z_m, floor)
        col = np.array(cmap(norm(float(c[:, 2].mean()))))
        tops.append(c)
        top_cols.append(col)
        for i in range(4):
            a, d = c[i], c[(i + 1) % 4]
            sides.append([a, d, [d[0], d[1], bottom], [a[0], a[1], bottom]])
            shade = col.copy()
            shade[:3] *= 0.7
            side_cols.append(shade)
    side_pc = Poly3DCollection(
        sides, facecolors=side_cols, edgecolors="0.35", linewidths=0.2, zorder=1
    )
    side_pc.set_gid("terrain-sides")
    top_pc = Poly3DCollection(tops, facecolors=top_cols, edgecolors="0.2", linewidths=0.4, zorder=2)
    top_pc.set_gid("terrain-tops")
    ax.add_collection3d(side_pc)
    ax.add_collection3d(top_pc)
    return floor


def _equal_aspect(ax, plan: Plan, floor: float, zoom: float) -> None:
    """Axis limits around the CoM path and the blocks, one metre as long on every axis."""
    pts = np.vstack([plan.samples.com_W] + [b.corners_W for b in plan.terrain.blocks])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[2] = floor
    centre, half = 0.5 * (lo + hi), 0.5 * np.maximum(hi - lo, 1e-3)
    # the box is drawn to the spans' proportions: a metre is equally long on every axis
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
    ax.set_box_aspect(tuple(half / half.max()), zoom=zoom)
    # as many ticks as an axis has room for: a short axis of a long walk gets two or three,
    # so that its labels do not run into each other
    from matplotlib.ticker import MaxNLocator

    for axis, frac in zip((ax.xaxis, ax.yaxis, ax.zaxis), half / half.max(), strict=True):
        axis.set_major_locator(MaxNLocator(nbins=max(2, round(7 * frac)), min_n_ticks=2))


def draw_terrain_3d(plan: Plan, target, elev: float, azim: float, zoom: float = 1.1):
    """Draw the 3D view into ``target`` (Figure or SubFigure); returns its axes."""
    ax = target.add_subplot(projection="3d")
    ax.computed_zorder = False
    floor = _block_prisms(ax, plan)
    com = plan.samples.com_W
    (ln,) = ax.plot(com[:, 0], com[:, 1], com[:, 2], color="k", lw=1.6, label="CoM", zorder=5)
    ln.set_gid("com-path")
    ax.plot(com[:, 0], com[:, 1], np.full(len(com), floor), color="0.5", lw=0.6, ls=":", zorder=1)
    draw_footholds(ax, plan, three_d=True)
    # the 2D box of a 3D axes is square; with zoom > 1 on a strip of terrain the data reach
    # past it, so do not clip them to it
    for art in [*ax.lines, *ax.collections, *ax.texts]:
        art.set_clip_on(False)
        art.set_in_layout(False)
    _equal_aspect(ax, plan, floor, zoom)
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"Terrain, CoM path and footholds in 3D (equal scale)\n{plan_title(plan)}")
    legend_below(ax, offset=0.02)
    return [ax]


def plot_terrain_3d(
    plan: Plan, *, fig: Figure | SubFigure | None = None, elev: float = 32.0, azim: float = -60.0
) -> Figure:
    """3D view: terrain blocks as prisms coloured by height, CoM path, footholds, transitions.

    The CoM at each instantaneous switch is marked, with thin "legs" to both feet; metres
    are equally long on every axis.
    """
    root, target = target_figure(fig, (9.0, 7.0))
    draw_terrain_3d(plan, target, elev, azim)
    return root
