"""Sagittal and lateral phase portraits (paper Figs. 4 and 6d), one curve per step in its
heading frame, with the sigma isolines of one step."""

from __future__ import annotations

import math

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D

from psp_opt.model.frames import heading_frame
from psp_opt.model.manifold import lateral_sigma, sigma_apex
from psp_opt.plan import Plan
from psp_opt.viz.plan_data import _masked, step_phase_states
from psp_opt.viz.plan_style import (
    STEP_CMAP,
    TRANSITION_COLOR,
    legend_below,
    plan_title,
    target_figure,
    transition_states,
)


def _isolines(ax, X, Y, Z, levels) -> str:
    """Grey sigma isolines labelled in units of a power of ten, sigma = 0 dashed black.

    Returns the unit string of the labels.
    """
    levels = np.unique(np.asarray(levels, dtype=float))
    big = float(np.max(np.abs(levels))) if levels.size else 1.0
    p = int(math.floor(math.log10(big))) if big > 0 else 0
    scale = 10.0**p
    nonzero = levels[levels != 0.0]
    cs = ax.contour(
        X, Y, Z, levels=nonzero, colors="0.6", linewidths=0.6, linestyles="solid", zorder=1
    )
    ax.clabel(cs, fontsize=6.5, fmt=lambda v: f"{v / scale:.2g}", inline_spacing=2)
    ax.contour(X, Y, Z, levels=[0.0], colors="k", linewidths=1.1, linestyles="--", zorder=1)
    return rf"$\times 10^{{{p}}}$ m$^4$/s$^2$" if p else r"m$^4$/s$^2$"


def _default_isoline_step(plan: Plan) -> int | None:
    n = len(plan.steps)
    order = sorted(range(n), key=lambda k: abs(k - n // 2))
    for k in order:
        st = plan.steps[k]
        if st.apex_velocity_mps != 0.0 and not st.turnaround and math.isfinite(st.omega):
            return k
    return None


def _step_curves(ax_s, ax_l, states, cmap, norm) -> None:
    for k, d in enumerate(states):
        col = cmap(norm(k))
        for ax, x, y, name in (
            (ax_s, d["s"], d["sd"], "sagittal"),
            (ax_l, d["l"], d["ld"], "lateral"),
        ):
            (ln,) = ax.plot(x, y, color=col, lw=1.1, zorder=3)
            ln.set_gid(f"{name}-step-{k}")
            xd, yd = _masked(d["dual"], x, y)
            ax.plot(xd, yd, color=col, lw=4.0, alpha=0.3, solid_capstyle="round", zorder=2)


def _transition_points(ax_s, ax_l, plan: Plan) -> None:
    """Switch states in the frames of the step they leave and the step they enter."""
    ts, tl = [], []
    for k, p, v in transition_states(plan):
        for j in (k, k + 1):
            st = plan.steps[j]
            e, nn = heading_frame(st.heading_rad)
            r = p[:2] - st.foot_W[:2]
            ts.append((r @ e, v[:2] @ e))
            tl.append((r @ nn, v[:2] @ nn))
    for ax, pts, name in ((ax_s, ts, "sagittal"), (ax_l, tl, "lateral")):
        if pts:
            a = np.array(pts)
            sc = ax.scatter(
                a[:, 0],
                a[:, 1],
                marker="D",
                s=16,
                facecolors=TRANSITION_COLOR,
                edgecolors="white",
                linewidths=0.4,
                zorder=5,
            )
            sc.set_gid(f"{name}-transitions")


def _limits(states) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Sagittal ``(x0, x1, y0, y1)`` from the data; lateral ones symmetric about 0."""

    def _lims(xs, ys, pad=0.12):
        x, y = np.concatenate(xs), np.concatenate(ys)
        dx = max(float(np.ptp(x)), 1e-3) * pad
        dy = max(float(np.ptp(y)), 1e-3) * pad
        return x.min() - dx, x.max() + dx, y.min() - dy, y.max() + dy

    sx0, sx1, sy0, sy1 = _lims([d["s"] for d in states], [d["sd"] for d in states])
    sy0 = min(sy0, -0.05 * (sy1 - sy0))
    lx0, lx1, ly0, ly1 = _lims([d["l"] for d in states], [d["ld"] for d in states])
    lxm, lym = max(abs(lx0), abs(lx1)), max(abs(ly0), abs(ly1))
    return (sx0, sx1, sy0, sy1), (-lxm, lxm, -lym, lym)


def _sigma_isolines(ax_s, ax_l, plan: Plan, k: int, sag, lat) -> tuple[list, list]:
    """Isolines of step k's sagittal and lateral manifolds; returns both legends' handles."""
    st = plan.steps[k]
    w, v = st.omega, st.apex_velocity_mps
    sag_h, lat_h = [], []
    if v != 0.0:
        X, Y = np.meshgrid(np.linspace(sag[0], sag[1], 241), np.linspace(sag[2], sag[3], 241))
        # levels: orbits whose orbital energy is f * v^2
        fr = np.array([-0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.25, 1.5, 2.0, 2.5])
        unit = _isolines(ax_s, X, Y, sigma_apex(X, Y, 0.0, w, v), v**2 / w**2 * (fr - 1) * v**2)
        sag_h = [
            Line2D([], [], color="0.55", lw=0.6, label=rf"$\sigma$ isolines, step {k} ({unit})"),
            Line2D([], [], color="k", lw=1.0, ls="--", label=rf"$\sigma = 0$, step {k}"),
        ]
    off = st.lateral_apex_offset_m
    if off != 0.0:
        X, Y = np.meshgrid(np.linspace(lat[0], lat[1], 241), np.linspace(lat[2], lat[3], 241))
        fr = np.array([0.0, 0.25, 0.5, 0.75, 1.5, 2.0, 3.0, 4.0])
        Z = lateral_sigma(X, Y, 0.0, w, off)
        unit = _isolines(ax_l, X, Y, Z, off**2 * w**2 * (fr - 1) * off**2)
        lat_h = [
            Line2D([], [], color="0.55", lw=0.6, label=rf"lateral $\sigma$ isolines ({unit})"),
            Line2D([], [], color="k", lw=1.0, ls="--", label=rf"$\sigma = 0$, step {k}"),
        ]
    return sag_h, lat_h


def _frame_axes(ax_s, ax_l, sag, lat) -> None:
    ax_s.set_xlim(sag[0], sag[1])
    ax_s.set_ylim(sag[2], sag[3])
    ax_l.set_xlim(lat[0], lat[1])
    ax_l.set_ylim(lat[2], lat[3])
    for ax in (ax_s, ax_l):
        ax.axhline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.axvline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_s.set_xlabel(r"$s - s_\mathrm{foot}$ (m)  [sagittal, step heading frame]")
    ax_s.set_ylabel(r"$\dot s$ (m/s)")
    ax_l.set_xlabel(r"$l - l_\mathrm{foot}$ (m)  [lateral, step heading frame]")
    ax_l.set_ylabel(r"$\dot l$ (m/s)")


def draw_phase_portraits(plan: Plan, target, isoline_step: int | None):
    """Draw both portraits and the step-index colour bar into ``target``; returns the axes."""
    ax_s, ax_l = target.subplots(1, 2)
    n = len(plan.steps)
    cmap, norm = colormaps[STEP_CMAP], Normalize(0, max(n - 1, 1))
    states = [step_phase_states(plan, k) for k in range(n)]
    _step_curves(ax_s, ax_l, states, cmap, norm)
    _transition_points(ax_s, ax_l, plan)
    sag, lat = _limits(states)
    k_iso = _default_isoline_step(plan) if isoline_step is None else int(isoline_step)
    sag_h, lat_h = [], []
    if k_iso is not None and 0 <= k_iso < n:
        sag_h, lat_h = _sigma_isolines(ax_s, ax_l, plan, k_iso, sag, lat)
    _frame_axes(ax_s, ax_l, sag, lat)
    title = plan_title(plan)
    ax_s.set_title(f"Sagittal phase portrait per step\n{title}")
    ax_l.set_title(f"Lateral phase portrait per step\n{title}")
    common = [
        Line2D([], [], color=cmap(0.5), lw=1.1, label="plan (per step)"),
        Line2D([], [], color=cmap(0.5), lw=4.0, alpha=0.3, label="dual support"),
        Line2D(
            [], [], color=TRANSITION_COLOR, marker="D", ls="none", ms=4, label="step transition"
        ),
    ]
    legend_below(ax_s, common + sag_h, ncol=3)
    legend_below(ax_l, common + lat_h, ncol=3)
    cb = target.colorbar(
        ScalarMappable(norm=norm, cmap=cmap), ax=[ax_s, ax_l], shrink=0.9, pad=0.01, aspect=30
    )
    cb.set_label("step index")
    return [ax_s, ax_l, cb.ax]


def plot_phase_portraits(
    plan: Plan, *, fig: Figure | SubFigure | None = None, isoline_step: int | None = None
) -> Figure:
    """Sagittal and lateral phase portraits, one curve per step in its heading frame.

    Sagittal: ``s - s_foot`` vs ``s'``; lateral: ``l - l_foot`` vs ``l'`` (m, m/s), over all
    samples with the step in contact (dual-support parts highlighted), coloured by step
    index. Diamonds mark the instantaneous-switch states (in both the leaving and the
    entering step's frame). Grey: isolines of Eq. 12's ``sigma_apex`` (sagittal) and of
    the lateral manifold (lateral) for ``isoline_step`` (default: the middle step), with
    ``sigma = 0`` dashed. Three axes: the two portraits and the step-index colour bar.
    """
    root, target = target_figure(fig, (13.0, 6.0))
    draw_phase_portraits(plan, target, isoline_step)
    return root
