"""Figures of a :class:`~psp_opt.plan.Plan` (paper Figs. 4, 6 and 7), headless matplotlib.

Every ``plot_*`` function takes a plan and returns a :class:`matplotlib.figure.Figure`
built without :mod:`matplotlib.pyplot` (so nothing is shown and no global figure
state is kept; saving uses the Agg renderer). Pass ``fig=`` (a Figure or a SubFigure)
to draw into an existing figure; :func:`plot_plan_summary` does that to lay all of
them out on one page.

Frames: the *local (heading) frame* of step ``k`` has the sagittal axis
``e_k = (cos th_k, sin th_k, 0)``, the lateral (left) axis ``n_k = (-sin th_k, cos th_k, 0)``
and ``z`` up. Phase portraits and leg forces use the frame of the step the state or
force belongs to; the CoM accelerations use a heading that is the current step's in
single support and blends linearly in time from one step's to the next's over each
dual-support phase (so the curves stay continuous when the heading turns).

Artists the tests (and other code) look for carry a ``gid``:

* ``footholds-left`` / ``footholds-right``: foothold scatters (3D and top view);
* ``com-path``: CoM path; ``transitions``: instantaneous-switch CoM points;
* ``sagittal-step-{k}`` / ``lateral-step-{k}``: phase-portrait curve of step ``k``
  (all samples with step ``k`` in contact, in step ``k``'s frame);
* ``sagittal-transitions`` / ``lateral-transitions``: switch states in both steps' frames;
* ``force-{side}-{sagittal|lateral|vertical}``: leg force components;
* ``friction-angle-{side}``: ``atan(|f_t| / f_n)`` (deg), ``friction-limit``: ``atan(mu)``;
* ``acc-sagittal`` / ``acc-lateral``: CoM accelerations.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from matplotlib.tri import Triangulation
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from psp_opt.model.manifold import lateral_sigma, sigma_apex
from psp_opt.plan import Plan

SIDE_COLORS = {"left": "tab:blue", "right": "tab:red"}
"""Colours of the left and right feet / legs."""
COMPONENT_COLORS = {"sagittal": "tab:orange", "lateral": "tab:green", "vertical": "0.15"}
TRANSITION_COLOR = "tab:purple"
DUAL_COLOR = "0.88"
TERRAIN_CMAP = "gist_earth"
STEP_CMAP = "viridis"
DEFAULT_DPI = 150

__all__ = [
    "DEFAULT_DPI",
    "SIDE_COLORS",
    "friction_cone_angles_deg",
    "leg_forces_local",
    "local_heading_series",
    "plot_com_accelerations",
    "plot_forces",
    "plot_phase_portraits",
    "plot_plan_summary",
    "plot_terrain_3d",
    "plot_top_view",
    "save_figure",
    "step_phase_states",
]


# --------------------------------------------------------------------------------------
# data helpers
# --------------------------------------------------------------------------------------


def _axes_of(heading: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(heading), math.sin(heading)
    return np.array([c, s]), np.array([-s, c])


def _contact_mask(plan: Plan, k: int) -> np.ndarray:
    return np.array([k in c for c in plan.samples.contacts], dtype=bool)


def step_phase_states(plan: Plan, k: int) -> dict[str, np.ndarray]:
    """Phase-space states of step ``k`` in its heading frame, over the samples it is in contact.

    Returns a dict with ``idx`` (sample indices), ``s`` and ``l`` (sagittal and lateral
    CoM position relative to the foot, m), ``sd`` and ``ld`` (velocities, m/s) and
    ``dual`` (True where both feet are in contact).
    """
    st = plan.steps[k]
    e, n = _axes_of(st.heading_rad)
    smp = plan.samples
    idx = np.nonzero(_contact_mask(plan, k))[0]
    rel = smp.com_W[idx, :2] - st.foot_W[:2]
    vel = smp.com_velocity_W[idx, :2]
    dual = np.array([len(smp.contacts[i]) > 1 for i in idx], dtype=bool)
    return {"idx": idx, "s": rel @ e, "sd": vel @ e, "l": rel @ n, "ld": vel @ n, "dual": dual}


def _transition_states(plan: Plan) -> list[tuple[int, np.ndarray, np.ndarray]]:
    out = []
    for st in plan.steps[:-1]:
        p, v = st.transition_com_W, st.transition_com_velocity_W
        if np.all(np.isfinite(p)) and np.all(np.isfinite(v)):
            out.append((st.index, p, v))
    return out


def _block_normals(plan: Plan) -> list[np.ndarray]:
    out = []
    for st in plan.steps:
        if 0 <= st.block_index < len(plan.terrain.blocks):
            out.append(plan.terrain.blocks[st.block_index].normal_W)
        else:
            out.append(np.array([0.0, 0.0, 1.0]))
    return out


def leg_forces_local(plan: Plan) -> dict[str, np.ndarray]:
    """Ground reaction force of each leg in its step's heading frame, (N, 3), NaN in swing.

    Columns: sagittal, lateral, vertical (N). Keys ``"left"`` and ``"right"``.
    """
    smp = plan.samples
    n = len(smp)
    out = {side: np.full((n, 3), np.nan) for side in ("left", "right")}
    frames = [_axes_of(st.heading_rad) for st in plan.steps]
    for i in range(n):
        for k, f in zip(smp.contacts[i], smp.forces_W[i], strict=True):
            e, nn = frames[k]
            out[plan.steps[k].stance][i] = (f[:2] @ e, f[:2] @ nn, f[2])
    return out


def friction_cone_angles_deg(plan: Plan) -> dict[str, np.ndarray]:
    """Angle of each leg's force from its contact normal, ``atan(|f_t| / f_n)`` (deg), NaN in swing.

    The normal is that of the terrain block under the foot.
    """
    smp = plan.samples
    n = len(smp)
    normals = _block_normals(plan)
    out = {side: np.full(n, np.nan) for side in ("left", "right")}
    for i in range(n):
        for k, f in zip(smp.contacts[i], smp.forces_W[i], strict=True):
            nrm = normals[k]
            fn = float(f @ nrm)
            ft = float(np.linalg.norm(f - fn * nrm))
            out[plan.steps[k].stance][i] = math.degrees(math.atan2(ft, fn))
    return out


def local_heading_series(plan: Plan) -> np.ndarray:
    """Heading (rad) per sample: the step's in single support, blended over dual support."""
    smp = plan.samples
    t = smp.t_s
    heads = np.array([st.heading_rad for st in plan.steps])
    out = np.empty(len(smp))
    last = heads[0]
    for i, c in enumerate(smp.contacts):
        if c:
            last = heads[max(c)]
        out[i] = last
    for mode, ta, tb, ks in plan.modes:
        if mode != "dual" or len(ks) != 2 or tb <= ta:
            continue
        h0, h1 = heads[ks[0]], heads[ks[1]]
        d = (h1 - h0 + math.pi) % (2 * math.pi) - math.pi
        sel = np.array([tuple(c) == tuple(ks) for c in smp.contacts], dtype=bool)
        sel &= (t >= ta - 1e-9) & (t <= tb + 1e-9)
        out[sel] = h0 + d * np.clip((t[sel] - ta) / (tb - ta), 0.0, 1.0)
    return out


def _dual_intervals(plan: Plan) -> list[tuple[float, float]]:
    iv = [(a, b) for m, a, b, _ in plan.modes if m == "dual"]
    if iv:
        return iv
    smp = plan.samples
    dual = np.array([len(c) > 1 for c in smp.contacts], dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], dual.astype(int), [0]])))
    return [(smp.t_s[a], smp.t_s[b - 1]) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _shade_dual(ax, plan: Plan) -> None:
    for a, b in _dual_intervals(plan):
        ax.axvspan(a, b, color=DUAL_COLOR, lw=0, zorder=0)


def _masked(mask: np.ndarray, *arrays: np.ndarray) -> list[np.ndarray]:
    """``arrays`` with NaN where ``mask`` is False (plotted as one line with gaps)."""
    return [np.where(mask, a, np.nan) for a in arrays]


# --------------------------------------------------------------------------------------
# figure plumbing
# --------------------------------------------------------------------------------------


def _target(fig, figsize) -> tuple[Figure, Figure | SubFigure]:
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


def _terrain_norm(plan: Plan) -> Normalize:
    z = np.concatenate([b.corners_W[:, 2] for b in plan.terrain.blocks])
    lo, hi = float(z.min()), float(z.max())
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.1)
    # gist_earth is dark blue at the bottom and white at the top: pad the range a little
    return Normalize(mid - 1.3 * half, mid + 1.1 * half)


def _plan_extent(plan: Plan, pad: float = 0.3) -> tuple[float, float, float, float]:
    pts = [plan.samples.com_W[:, :2]] + [np.array([st.foot_W[:2] for st in plan.steps])]
    pts = np.vstack(pts)
    return (
        float(pts[:, 0].min() - pad),
        float(pts[:, 0].max() + pad),
        float(pts[:, 1].min() - pad),
        float(pts[:, 1].max() + pad),
    )


def _is_elongated(plan: Plan, ratio: float = 2.5) -> bool:
    """True when the plan's horizontal extent is much longer in one direction (a strip)."""
    x0, x1, y0, y1 = _plan_extent(plan, pad=0.45)
    a, b = x1 - x0, y1 - y0
    return max(a, b) > ratio * min(a, b)


def _footholds(plan: Plan, side: str) -> np.ndarray:
    pts = [st.foot_W for st in plan.steps if st.stance == side]
    return np.array(pts).reshape(-1, 3)


# --------------------------------------------------------------------------------------
# (1) terrain in 3D
# --------------------------------------------------------------------------------------


def _draw_terrain_3d(plan: Plan, target, elev: float, azim: float, zoom: float = 1.1):
    ax = target.add_subplot(projection="3d")
    ax.computed_zorder = False
    cmap = colormaps[TERRAIN_CMAP]
    norm = _terrain_norm(plan)
    blocks = sorted(plan.terrain.blocks, key=lambda b: float(b.corners_W[:, 2].mean()))
    z_tops = np.concatenate([b.corners_W[:, 2] for b in blocks])
    floor = float(z_tops.min()) - 0.15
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
    com = plan.samples.com_W
    ax.plot(com[:, 0], com[:, 1], com[:, 2], color="k", lw=1.6, label="CoM", zorder=5)
    ax.plot(com[:, 0], com[:, 1], np.full(len(com), floor), color="0.5", lw=0.6, ls=":", zorder=1)
    for side in ("left", "right"):
        f = _footholds(plan, side)
        sc = ax.scatter(
            f[:, 0],
            f[:, 1],
            f[:, 2],
            color=SIDE_COLORS[side],
            s=28,
            edgecolors="k",
            linewidths=0.5,
            depthshade=False,
            label=f"{side} foot",
            zorder=6,
        )
        sc.set_gid(f"footholds-{side}")
    # legs at the transitions: CoM to both feet
    tr = _transition_states(plan)
    if tr:
        P = np.array([p for _, p, _ in tr])
        sc = ax.scatter(
            P[:, 0],
            P[:, 1],
            P[:, 2],
            marker="D",
            s=14,
            color=TRANSITION_COLOR,
            depthshade=False,
            label="step transition",
            zorder=7,
        )
        sc.set_gid("transitions")
        for k, p, _ in tr:
            for j in (k, k + 1):
                f = plan.steps[j].foot_W
                ax.plot(
                    [p[0], f[0]],
                    [p[1], f[1]],
                    [p[2], f[2]],
                    color=SIDE_COLORS[plan.steps[j].stance],
                    lw=0.5,
                    alpha=0.6,
                    zorder=4,
                )
    ax.lines[0].set_gid("com-path")
    # the 2D box of a 3D axes is square; with zoom > 1 on a strip of terrain the data reach
    # past it, so do not clip them to it
    for art in [*ax.lines, *ax.collections]:
        art.set_clip_on(False)
        art.set_in_layout(False)
    allp = np.vstack([com] + [b.corners_W for b in blocks])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    lo[2] = floor
    span = np.maximum(hi - lo, 1e-3)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    # true proportions, except that no axis is drawn shorter than a fifth of the longest
    box = np.maximum(span / span.max(), 0.2)
    ax.set_box_aspect(tuple(box), zoom=zoom)
    for axis, b in zip((ax.xaxis, ax.yaxis, ax.zaxis), box, strict=True):
        axis.set_major_locator(MaxNLocator(nbins=max(3, int(round(7 * b)))))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("Terrain, CoM path and footholds")
    ax.legend(loc="upper left", fontsize="small", framealpha=0.85)
    return [ax]


def plot_terrain_3d(
    plan: Plan, *, fig: Figure | SubFigure | None = None, elev: float = 32.0, azim: float = -60.0
) -> Figure:
    """3D view: terrain blocks as prisms coloured by height, CoM path, footholds, transitions.

    The CoM at each instantaneous switch is marked, with thin "legs" to both feet.
    """
    root, target = _target(fig, (9.0, 7.0))
    _draw_terrain_3d(plan, target, elev, azim)
    return root


# --------------------------------------------------------------------------------------
# (2) top view (Fig. 7a)
# --------------------------------------------------------------------------------------


def _draw_top_view(plan: Plan, target, colorbar: bool = True):
    ax = target.add_subplot()
    cmap = colormaps[TERRAIN_CMAP]
    norm = _terrain_norm(plan)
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
    mappable = ax.tripcolor(tri, np.array(zs), shading="gouraud", cmap=cmap, norm=norm)
    ax.add_collection(
        PolyCollection(
            [b.corners_W[:, :2] for b in blocks],
            facecolors="none",
            edgecolors="0.25",
            linewidths=0.5,
        )
    )
    com = plan.samples.com_W
    (ln,) = ax.plot(com[:, 0], com[:, 1], color="k", lw=1.5, label="CoM", zorder=4)
    ln.set_gid("com-path")
    for side in ("left", "right"):
        f = _footholds(plan, side)
        sc = ax.scatter(
            f[:, 0],
            f[:, 1],
            color=SIDE_COLORS[side],
            s=30,
            edgecolors="k",
            linewidths=0.5,
            label=f"{side} foot",
            zorder=5,
        )
        sc.set_gid(f"footholds-{side}")
    tr = _transition_states(plan)
    if tr:
        P = np.array([p for _, p, _ in tr])
        sc = ax.scatter(
            P[:, 0],
            P[:, 1],
            marker="D",
            s=14,
            color=TRANSITION_COLOR,
            label="step transition",
            zorder=6,
        )
        sc.set_gid("transitions")
    n = len(plan.steps)
    every = max(1, int(math.ceil(n / 12)))
    for st in plan.steps:
        if st.index % every == 0 or st.index == n - 1:
            _, nn = _axes_of(st.heading_rad)
            side = 1.0 if st.stance == "left" else -1.0
            p = st.foot_W[:2] + side * 0.12 * nn
            ax.annotate(
                str(st.index),
                p,
                ha="center",
                va="center",
                fontsize=7,
                color=SIDE_COLORS[st.stance],
                fontweight="bold",
                zorder=7,
            )
    # start arrow
    e0, _ = _axes_of(plan.steps[0].heading_rad)
    ax.annotate(
        "start",
        xy=com[0, :2],
        xytext=com[0, :2] - 0.35 * e0,
        arrowprops={"arrowstyle": "->", "color": "k"},
        ha="center",
        va="center",
        fontsize=8,
    )
    x0, x1, y0, y1 = _plan_extent(plan, pad=0.45)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Top view: CoM path and footholds over terrain height")
    if _is_elongated(plan):
        ax.legend(
            loc="upper center",
            bbox_to_anchor=(0.5, -0.22),
            ncol=4,
            fontsize="small",
            framealpha=0.85,
        )
    else:
        ax.legend(loc="best", fontsize="small", framealpha=0.85)
    axes = [ax]
    if colorbar:
        cb = target.colorbar(
            mappable, ax=ax, shrink=0.85 if not _is_elongated(plan) else 1.0, pad=0.01
        )
        cb.set_label("terrain height (m)")
        axes.append(cb.ax)
    return axes


def plot_top_view(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Top view (paper Fig. 7a): CoM path and footholds over the terrain height in colour.

    Two axes: the map and its height colour bar (m).
    """
    x0, x1, y0, y1 = _plan_extent(plan, pad=0.45)
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    w = 9.0
    root, target = _target(fig, (w, float(np.clip(w * aspect * 0.9 + 1.2, 3.0, 10.0))))
    _draw_top_view(plan, target)
    return root


# --------------------------------------------------------------------------------------
# (3) phase portraits (Figs. 4 and 6d)
# --------------------------------------------------------------------------------------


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


def _draw_phase_portraits(plan: Plan, target, isoline_step: int | None):
    ax_s, ax_l = target.subplots(1, 2)
    n = len(plan.steps)
    cmap = colormaps[STEP_CMAP]
    norm = Normalize(0, max(n - 1, 1))
    states = [step_phase_states(plan, k) for k in range(n)]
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
    # transitions: switch state in the frames of the step it leaves and the step it enters
    ts, tl = [], []
    for k, p, v in _transition_states(plan):
        for j in (k, k + 1):
            st = plan.steps[j]
            e, nn = _axes_of(st.heading_rad)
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

    # axis ranges from the data
    def _lims(xs, ys, pad=0.12):
        x = np.concatenate(xs)
        y = np.concatenate(ys)
        dx = max(float(np.ptp(x)), 1e-3) * pad
        dy = max(float(np.ptp(y)), 1e-3) * pad
        return x.min() - dx, x.max() + dx, y.min() - dy, y.max() + dy

    sx0, sx1, sy0, sy1 = _lims([d["s"] for d in states], [d["sd"] for d in states])
    sy0 = min(sy0, -0.05 * (sy1 - sy0))
    lx0, lx1, ly0, ly1 = _lims([d["l"] for d in states], [d["ld"] for d in states])
    lxm = max(abs(lx0), abs(lx1))
    lym = max(abs(ly0), abs(ly1))
    lx0, lx1, ly0, ly1 = -lxm, lxm, -lym, lym
    # sigma isolines of one step (Fig. 4)
    iso_handles = []
    lat_unit = ""
    k_iso = _default_isoline_step(plan) if isoline_step is None else int(isoline_step)
    if k_iso is not None and 0 <= k_iso < n:
        st = plan.steps[k_iso]
        w, v = st.omega, st.apex_velocity_mps
        X, Y = np.meshgrid(np.linspace(sx0, sx1, 241), np.linspace(sy0, sy1, 241))
        if v != 0.0:
            Z = sigma_apex(X, Y, 0.0, w, v)
            # levels: orbits whose orbital energy is f * v^2
            fr = np.array([-0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.25, 1.5, 2.0, 2.5])
            levels = v**2 / w**2 * (fr * v**2 - v**2)
            unit = _isolines(ax_s, X, Y, Z, levels)
            iso_handles.append(
                Line2D(
                    [], [], color="0.55", lw=0.6, label=rf"$\sigma$ isolines, step {k_iso} ({unit})"
                )
            )
            iso_handles.append(
                Line2D([], [], color="k", lw=1.0, ls="--", label=rf"$\sigma = 0$, step {k_iso}")
            )
        off = st.lateral_apex_offset_m
        if off != 0.0:
            X, Y = np.meshgrid(np.linspace(lx0, lx1, 241), np.linspace(ly0, ly1, 241))
            Z = lateral_sigma(X, Y, 0.0, w, off)
            fr = np.array([0.0, 0.25, 0.5, 0.75, 1.5, 2.0, 3.0, 4.0])
            levels = off**2 * w**2 * (fr * off**2 - off**2)
            lat_unit = _isolines(ax_l, X, Y, Z, levels)
    ax_s.set_xlim(sx0, sx1)
    ax_s.set_ylim(sy0, sy1)
    ax_l.set_xlim(lx0, lx1)
    ax_l.set_ylim(ly0, ly1)
    for ax in (ax_s, ax_l):
        ax.axhline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.axvline(0.0, color="0.3", lw=0.5, zorder=0)
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_s.set_xlabel(r"$s - s_\mathrm{foot}$ (m)  [sagittal, step heading frame]")
    ax_s.set_ylabel(r"$\dot s$ (m/s)")
    ax_s.set_title("Sagittal phase portrait (per step)")
    ax_l.set_xlabel(r"$l - l_\mathrm{foot}$ (m)  [lateral, step heading frame]")
    ax_l.set_ylabel(r"$\dot l$ (m/s)")
    ax_l.set_title("Lateral phase portrait (per step)")
    common = [
        Line2D([], [], color=cmap(0.5), lw=1.1, label="plan (per step)"),
        Line2D([], [], color=cmap(0.5), lw=4.0, alpha=0.3, label="dual support"),
        Line2D(
            [], [], color=TRANSITION_COLOR, marker="D", ls="none", ms=4, label="step transition"
        ),
    ]
    ax_s.legend(handles=common + iso_handles, loc="lower right", fontsize="small", framealpha=0.85)
    lat_iso = []
    if k_iso is not None and 0 <= k_iso < n and plan.steps[k_iso].lateral_apex_offset_m != 0.0:
        lat_iso = [
            Line2D(
                [],
                [],
                color="0.55",
                lw=0.6,
                label=rf"lateral $\sigma$ isolines, step {k_iso} ({lat_unit})",
            ),
            Line2D([], [], color="k", lw=1.0, ls="--", label=rf"$\sigma = 0$, step {k_iso}"),
        ]
    ax_l.legend(handles=common + lat_iso, loc="upper center", fontsize="small", framealpha=0.85)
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
    root, target = _target(fig, (13.0, 5.5))
    _draw_phase_portraits(plan, target, isoline_step)
    return root


# --------------------------------------------------------------------------------------
# (4) forces and friction cone (Fig. 7b-c)
# --------------------------------------------------------------------------------------


def _draw_forces(plan: Plan, target):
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
    return list(axes)


def plot_forces(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Leg ground reaction forces and friction-cone angle over time (paper Fig. 7b-c).

    Three axes: the left and the right leg's force (sagittal, lateral, vertical in the
    heading frame of the step the foot belongs to, N; gaps while the leg swings), and
    ``atan(|f_t| / f_n)`` (deg, about the terrain-block normal) of both legs with the
    ``atan(mu)`` limit (45 deg for mu = 1). Dual-support phases are shaded.
    """
    root, target = _target(fig, (11.0, 8.0))
    _draw_forces(plan, target)
    return root


# --------------------------------------------------------------------------------------
# (5) CoM accelerations (Fig. 7d-e)
# --------------------------------------------------------------------------------------


def _draw_accelerations(plan: Plan, target):
    axes = target.subplots(2, 1, sharex=True)
    smp = plan.samples
    t = smp.t_s
    th = local_heading_series(plan)
    a = smp.com_acceleration_W
    a_s = a[:, 0] * np.cos(th) + a[:, 1] * np.sin(th)
    a_l = -a[:, 0] * np.sin(th) + a[:, 1] * np.cos(th)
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
    return list(axes)


def plot_com_accelerations(plan: Plan, *, fig: Figure | SubFigure | None = None) -> Figure:
    """Sagittal and lateral CoM accelerations over time (paper Fig. 7d-e), two axes.

    Projected on the heading (blended over dual support, see the module docstring);
    dual-support phases shaded.
    """
    root, target = _target(fig, (11.0, 5.5))
    _draw_accelerations(plan, target)
    return root


# --------------------------------------------------------------------------------------
# (6) summary
# --------------------------------------------------------------------------------------


def plot_plan_summary(plan: Plan, *, title: str | None = None) -> Figure:
    """One page with all of the above: 3D terrain and top view; phase portraits; leg forces
    and friction-cone angle next to the CoM accelerations. Titled with the terrain kind,
    number of steps and duration (or ``title``).
    """
    fig = Figure(figsize=(18.0, 21.0), layout="constrained")
    if _is_elongated(plan):
        # a strip of terrain: 3D view and top view each take the full width
        rows = fig.subfigures(4, 1, height_ratios=[1.0, 0.42, 0.95, 1.2], hspace=0.02)
        _draw_terrain_3d(plan, rows[0], 25.0, -72.0, zoom=1.6)
        _draw_top_view(plan, rows[1])
        rows = [None, *rows[2:]]
    else:
        rows = fig.subfigures(3, 1, height_ratios=[1.25, 0.95, 1.2], hspace=0.02)
        top = rows[0].subfigures(1, 2, width_ratios=[1.0, 1.0], wspace=0.02)
        _draw_terrain_3d(plan, top[0], 32.0, -60.0)
        _draw_top_view(plan, top[1])
    _draw_phase_portraits(plan, rows[1], None)
    bottom = rows[2].subfigures(1, 2, width_ratios=[1.0, 1.0], wspace=0.02)
    _draw_forces(plan, bottom[0])
    _draw_accelerations(plan, bottom[1])
    if title is None:
        kind = plan.terrain.kind
        seed = "" if plan.terrain.seed is None else f", seed {plan.terrain.seed}"
        title = (
            f"Phase-space plan on {kind} terrain{seed}: {len(plan.steps)} steps, "
            f"{plan.duration_s:.2f} s"
        )
        if plan.warnings:
            title += f"  ({len(plan.warnings)} warning{'s' if len(plan.warnings) > 1 else ''})"
    fig.suptitle(title, fontsize=16, fontweight="bold")
    return fig
