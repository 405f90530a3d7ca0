"""What every plan figure shares: colours, figure plumbing, titles, legends, and the one
drawing of footholds, step numbers and transitions used by the 3D and the top view.

Every ``plot_*`` function takes a plan and returns a :class:`matplotlib.figure.Figure`
built without :mod:`matplotlib.pyplot` (so nothing is shown and no global figure state is
kept; saving uses the Agg renderer). Pass ``fig=`` (a Figure or a SubFigure) to draw into
an existing figure; :func:`~psp_opt.viz.summary.plot_plan_summary` does that to lay all of
them out on one page.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import patheffects
from matplotlib.colors import Normalize
from matplotlib.figure import Figure, SubFigure

from psp_opt.model.frames import heading_frame
from psp_opt.plan import Plan

SIDE_COLORS = {"left": "tab:blue", "right": "tab:red"}
"""Colours of the left and right feet / legs."""
COMPONENT_COLORS = {"sagittal": "tab:orange", "lateral": "tab:green", "vertical": "0.15"}
TRANSITION_COLOR = "tab:purple"
DUAL_COLOR = "0.88"
TERRAIN_CMAP = "gist_earth"
STEP_CMAP = "viridis"
DEFAULT_DPI = 150
"""Saved figures are at least 1200 px wide at this resolution (every default size >= 8 in)."""
LABEL_HALO = [patheffects.withStroke(linewidth=2.5, foreground="white")]
"""A white outline that keeps text readable on dark terrain."""


def target_figure(fig, figsize) -> tuple[Figure, Figure | SubFigure]:
    """``(root figure, where to draw)``: a new constrained-layout figure, or ``fig``."""
    if fig is None:
        f = Figure(figsize=figsize, layout="constrained")
        return f, f
    root = fig.get_figure(root=True) if isinstance(fig, SubFigure) else fig
    return root, fig


def save_figure(fig: Figure, path: str | Path, dpi: int = DEFAULT_DPI) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, PNG by default); returns the path."""
    p = Path(path)
    if p.parent and not p.parent.exists():
        p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi, format=p.suffix.lstrip(".").lower() or "png")
    return p


def plan_kind(plan: Plan) -> str:
    """``"optimised"``, ``"explicit keyframes"`` or ``"heuristic"``: how the plan was made.

    Optimised plans carry ``extra["optimizer"]``; explicit keyframes are met within 1 mm
    at every apex, the heuristic's terrain-following surfaces miss theirs.
    """
    if "optimizer" in plan.extra:
        return "optimised"
    miss = [
        abs(st.achieved_apex_height_m - st.keyed_apex_height_m)
        for st in plan.steps[:-1]
        if math.isfinite(st.achieved_apex_height_m) and math.isfinite(st.keyed_apex_height_m)
    ]
    if miss and max(miss) <= 1e-3:
        return "explicit keyframes"
    return "heuristic"


def plan_title(plan: Plan) -> str:
    """``"heuristic plan, convex terrain (seed 3), 25 steps, 14.2 s"`` and the like."""
    seed = "" if plan.terrain.seed is None else f" (seed {plan.terrain.seed})"
    return (
        f"{plan_kind(plan).capitalize()} plan, {plan.terrain.kind} terrain{seed}, "
        f"{len(plan.steps)} steps, {plan.duration_s:.2f} s"
    )


def legend_below(ax, handles=None, ncol: int = 4, offset: float = -0.14) -> None:
    """A legend under the axes (below its x label), so it covers neither data nor labels."""
    kw = {} if handles is None else {"handles": handles}
    ax.legend(
        **kw,
        loc="upper center",
        bbox_to_anchor=(0.5, offset),
        ncol=ncol,
        fontsize="small",
        frameon=False,
    )


def terrain_norm(plan: Plan) -> Normalize:
    """Colour scale of the terrain heights (m), padded so neither end is too dark or white."""
    z = np.concatenate([b.corners_W[:, 2] for b in plan.terrain.blocks])
    lo, hi = float(z.min()), float(z.max())
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.1)
    # gist_earth is dark blue at the bottom and white at the top: pad the range a little
    return Normalize(mid - 1.3 * half, mid + 1.1 * half)


def plan_extent(plan: Plan, pad: float = 0.3) -> tuple[float, float, float, float]:
    """``(x0, x1, y0, y1)`` (m) around the CoM path and the footholds."""
    pts = np.vstack([plan.samples.com_W[:, :2], np.array([st.foot_W[:2] for st in plan.steps])])
    return (
        float(pts[:, 0].min() - pad),
        float(pts[:, 0].max() + pad),
        float(pts[:, 1].min() - pad),
        float(pts[:, 1].max() + pad),
    )


def is_elongated(plan: Plan, ratio: float = 2.5) -> bool:
    """True when the plan's horizontal extent is much longer in one direction (a strip)."""
    x0, x1, y0, y1 = plan_extent(plan, pad=0.45)
    a, b = x1 - x0, y1 - y0
    return max(a, b) > ratio * min(a, b)


def transition_states(plan: Plan) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``(k, CoM, CoM velocity)`` at every instantaneous switch from step k to k+1."""
    out = []
    for st in plan.steps[:-1]:
        p, v = st.transition_com_W, st.transition_com_velocity_W
        if np.all(np.isfinite(p)) and np.all(np.isfinite(v)):
            out.append((st.index, p, v))
    return out


def draw_footholds(ax, plan: Plan, three_d: bool) -> None:
    """Footholds (by side), step numbers, transition CoMs and, in 3D, the legs at each
    switch, on a 2D (x, y) or a 3D axes. The artists carry the module's ``gid``s."""
    dims = 3 if three_d else 2
    extra = {"depthshade": False} if three_d else {}
    for side in ("left", "right"):
        f = np.array([st.foot_W for st in plan.steps if st.stance == side]).reshape(-1, 3)
        sc = ax.scatter(
            *f[:, :dims].T,
            color=SIDE_COLORS[side],
            s=30,
            edgecolors="k",
            linewidths=0.5,
            label=f"{side} foot",
            zorder=6,
            **extra,
        )
        sc.set_gid(f"footholds-{side}")
    tr = transition_states(plan)
    if tr:
        P = np.array([p for _, p, _ in tr])
        sc = ax.scatter(
            *P[:, :dims].T,
            marker="D",
            s=14,
            color=TRANSITION_COLOR,
            label="step transition",
            zorder=7,
            **extra,
        )
        sc.set_gid("transitions")
    if three_d:
        for k, p, _ in tr:
            for j in (k, k + 1):
                f = plan.steps[j].foot_W
                col = SIDE_COLORS[plan.steps[j].stance]
                ax.plot(*np.array([p, f]).T, color=col, lw=0.5, alpha=0.6, zorder=4)
    _step_numbers(ax, plan, three_d)


def _step_numbers(ax, plan: Plan, three_d: bool) -> None:
    """Every step's number (at most about 12 of them) beside its foot, outlined in white."""
    n = len(plan.steps)
    every = max(1, int(math.ceil(n / 12)))
    for st in plan.steps:
        if st.index % every and st.index != n - 1:
            continue
        _, lateral = heading_frame(st.heading_rad)
        side = 1.0 if st.stance == "left" else -1.0
        p = st.foot_W[:2] + side * 0.12 * lateral
        style = {
            "ha": "center",
            "va": "center",
            "fontsize": 7,
            "color": SIDE_COLORS[st.stance],
            "fontweight": "bold",
            "zorder": 8,
            "path_effects": LABEL_HALO,
        }
        if three_d:
            ax.text(p[0], p[1], st.foot_W[2] + 0.03, str(st.index), **style)
        else:
            ax.annotate(str(st.index), p, **style)
