"""Push-recovery figures: Examples 4 and 5 (paper Figs. 8 and 9) and a robustness chart.

Headless (Agg canvas, no pyplot); ``psp push --plot`` and ``psp demo`` draw them.

* :func:`plot_push` / :func:`plot_sagittal_push` (Fig. 8): sagittal phase portrait of the
  nominal plan (dashed) and of the closed-loop run with the re-placed foot (solid), the
  footholds (hollow planned, filled re-placed) and sigma over time.
* :func:`plot_lateral_push` (Fig. 9): lateral CoM position and velocity over time, nominal
  (dashed) and closed loop (solid), with the push's velocity jump, and the footholds.
* :func:`plot_robustness`: largest recovered mid-stance push, first stage only and with
  re-placement, next to the N-step capturability limit, with the ratio.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from psp_opt.control.closed_loop import PlanClosedLoopResult
from psp_opt.control.robustness import RobustnessRow
from psp_opt.model.frames import heading_frame, heading_frames
from psp_opt.plan import Plan


def _frame(plan: Plan):
    """Heading-frame coordinates (s, s', l, l') of every sample, in its contact step's frame,
    plus the step index per sample."""
    s = plan.samples
    k = np.array([c[0] for c in s.contacts])
    th = np.array([plan.steps[i].heading_rad for i in k])
    e, n = heading_frames(th)
    p, v = s.com_W[:, :2], s.com_velocity_W[:, :2]
    return (
        np.einsum("ij,ij->i", p, e),
        np.einsum("ij,ij->i", v, e),
        np.einsum("ij,ij->i", p, n),
        np.einsum("ij,ij->i", v, n),
        k,
    )


def _save(fig: Figure, path) -> None:
    if path is not None:
        fig.savefig(os.fspath(path), dpi=120, bbox_inches="tight")


def _feet(ax, result: PlanClosedLoopResult, coords: str = "xy") -> None:
    nom = np.array(result.plan.extra["nominal_footholds"])
    run = np.array([st.foot_W for st in result.plan.steps])
    ax.plot(nom[:, 0], nom[:, 1], "o", mfc="none", mec="0.4", ms=8, label="planned feet")
    moved = np.abs(run - nom[: len(run)]).max(axis=1) > 1e-9
    ax.plot(run[~moved, 0], run[~moved, 1], "o", color="0.4", ms=4)
    if moved.any():
        ax.plot(run[moved, 0], run[moved, 1], "o", color="tab:red", ms=7, label="re-placed feet")


def push_caption(result: PlanClosedLoopResult, context: str | None = None) -> str:
    """What was pushed, for a title: the first disturbance's size, direction and step (e.g.
    ``0.5 m/s sagittal impulse at step 3`` or ``-60 N lateral pulse for 0.1 s at step 3``),
    then ``context`` (the terrain and seed, say), if given."""
    dist = result.plan.extra.get("disturbances", [])
    parts = []
    if dist:
        d = dist[0]
        if "force_n" in d:
            what = f"{d['force_n']:g} N {d['direction']} pulse for {d['duration']:g} s"
        else:
            what = f"{d['delta_v']:g} m/s {d['direction']} impulse"
        parts.append(f"{what} at step {d['step']}")
        if len(dist) > 1:
            parts.append(f"and {len(dist) - 1} more")
    if context:
        parts.append(context)
    return ", ".join(parts)


def plot_sagittal_push(
    result: PlanClosedLoopResult, *, context: str | None = None, path=None
) -> Figure:
    """Fig. 8: dashed original vs solid re-planned sagittal phase portrait (and footholds).
    The title names the push and ``context`` (e.g. ``"convex terrain, seed 1"``)."""
    fig = Figure(figsize=(12, 3.8))
    FigureCanvasAgg(fig)
    ax_a, ax_b, ax_c = (fig.add_subplot(1, 3, i) for i in (1, 2, 3))
    for plan, style, lab in (
        (result.nominal, "--", "nominal plan"),
        (result.plan, "-", "closed loop"),
    ):
        s, sd, _, _, k = _frame(plan)
        for j in np.unique(k):
            m = k == j
            ax_a.plot(s[m], sd[m], style, color=f"C{j % 10}", lw=1.2, label=lab if j == 0 else None)
    for d in result.plan.extra["disturbances"]:
        ax_a.axvline(np.nan)
        ax_c.axvline(d["t"], color="k", lw=0.8, ls=":")
    run = result.plan.steps
    nom = np.array(result.plan.extra["nominal_footholds"])
    for i, st in enumerate(run):
        e, _ = heading_frame(st.heading_rad)
        ax_a.plot(float(e @ nom[i, :2]), 0.0, "^", mfc="none", mec="0.3")
        if np.abs(st.foot_W - nom[i]).max() > 1e-9:
            ax_a.plot(float(e @ st.foot_W[:2]), 0.0, "^", color="tab:red")
    ax_a.set_xlabel("sagittal CoM position s (m)")
    ax_a.set_ylabel("s' (m/s)")
    ax_a.set_title("(a) phase portrait; triangles: feet")
    ax_a.legend(fontsize=8)
    s, _, l_, _, _ = _frame(result.nominal)
    ax_b.plot(result.nominal.samples.com_W[:, 0], result.nominal.samples.com_W[:, 1], "--", c="0.5")
    ax_b.plot(result.plan.samples.com_W[:, 0], result.plan.samples.com_W[:, 1], "-", c="k", lw=1)
    _feet(ax_b, result)
    ax_b.set_ylim(-0.4, 0.4)
    ax_b.set_xlabel("x (m)")
    ax_b.set_ylabel("y (m)")
    ax_b.set_title("(b) CoM path and footholds")
    ax_b.legend(fontsize=8)
    c = result.plan.extra["controls"]
    ax_c.step(c["t"], c["tau_sagittal"], where="post", lw=1, label=r"commanded $\tau_y$ (N m)")
    tq = result.plan.samples.flywheel_torque_W
    ax_c.plot(result.plan.samples.t_s, np.abs(tq).max(axis=1), lw=0.8, label="|realised moment|")
    ax_c2 = ax_c.twinx()
    ax_c2.step(c["t"], c["omega"], where="post", color="tab:green", lw=1)
    ax_c2.set_ylabel(r"$\omega$ (1/s)", color="tab:green")
    ax_c.set_xlabel("t (s)")
    ax_c.set_title("(c) controls (dotted: push)")
    ax_c.legend(fontsize=7, loc="upper right")
    fig.suptitle(
        f"Example 4: sagittal push ({push_caption(result, context)}): "
        "DP first stage and foot re-placement"
    )
    fig.tight_layout()
    _save(fig, path)
    return fig


def _lateral_apex_offsets(result_plan: Plan) -> np.ndarray:
    """Measured lateral CoM offset from each foot as the CoM passes over it sagittally."""
    s = result_plan.samples
    out = []
    for st in result_plan.steps[:-1]:
        e, n = heading_frame(st.heading_rad)
        m = np.array([c == (st.index,) for c in s.contacts])
        ds = (s.com_W[m, :2] - st.foot_W[:2]) @ e
        dl = (s.com_W[m, :2] - st.foot_W[:2]) @ n
        ok = ds.size > 1 and ds[0] <= 1e-9 and ds[-1] > 0
        out.append(float(np.interp(0.0, ds, dl)) if ok else np.nan)
    return np.array(out)


def plot_lateral_push(
    result: PlanClosedLoopResult,
    *,
    reference: PlanClosedLoopResult | None = None,
    context: str | None = None,
    path=None,
) -> Figure:
    """Fig. 9: lateral drift and recovery of the lateral quasi-limit cycle; the title names
    the push and ``context`` (e.g. ``"convex terrain, seed 1"``).

    (a) lateral CoM vs sagittal position: nominal (dashed) inside its band (shaded), the
    closed loop with lateral apex targeting (solid) and, if ``reference`` is given (the same
    push with the one-step rule), that run (dotted); (b) measured lateral apex offsets per
    step; (c) footholds.
    """
    fig = Figure(figsize=(13, 3.9))
    FigureCanvasAgg(fig)
    ax_a, ax_b, ax_c = (fig.add_subplot(1, 3, i) for i in (1, 2, 3))
    nom = result.nominal.samples.com_W
    ax_a.fill_between(
        [nom[:, 0].min(), nom[:, 0].max()],
        nom[:, 1].min(),
        nom[:, 1].max(),
        color="0.9",
        label="nominal band",
    )
    ax_a.plot(nom[:, 0], nom[:, 1], "--", c="0.4", lw=1.2, label="nominal")
    if reference is not None:
        q = reference.plan.samples.com_W
        ax_a.plot(q[:, 0], q[:, 1], ":", c="tab:orange", lw=1.4, label="one-step lateral rule")
    q = result.plan.samples.com_W
    ax_a.plot(q[:, 0], q[:, 1], "-", c="tab:blue", lw=1.4, label="apex targeting")
    for d in result.plan.extra["disturbances"]:
        j = int(np.searchsorted(result.plan.samples.t_s, d["t"]))
        ax_a.plot(q[j, 0], q[j, 1], "k>", ms=7)
    ax_a.set_xlabel("x (m)")
    ax_a.set_ylabel("lateral CoM y (m)")
    ax_a.set_title("(a) lateral CoM (triangle: push)")
    ax_a.legend(fontsize=7, loc="upper right")
    k = np.arange(len(result.nominal.steps) - 1)
    off_nom = _lateral_apex_offsets(result.nominal)
    ax_b.fill_between(
        k, 0.8 * np.abs(off_nom), 1.2 * np.abs(off_nom), color="0.88", label="nominal ±20 %"
    )
    ax_b.plot(k, np.abs(off_nom), "o--", c="0.4", label="nominal")
    if reference is not None:
        ax_b.plot(
            k,
            np.abs(_lateral_apex_offsets(reference.plan)),
            "s:",
            c="tab:orange",
            label="one-step lateral rule",
        )
    ax_b.plot(
        k, np.abs(_lateral_apex_offsets(result.plan)), "o-", c="tab:blue", label="apex targeting"
    )
    for d in result.plan.extra["disturbances"]:
        ax_b.axvline(d["step"], color="k", lw=0.8, ls=":")
    ax_b.set_xlabel("step")
    ax_b.set_ylabel("|lateral apex offset| (m)")
    ax_b.set_title("(b) lateral quasi-limit cycle per step (dotted: push)")
    ax_b.legend(fontsize=7)
    ax_c.plot(nom[:, 0], nom[:, 1], "--", c="0.5")
    ax_c.plot(q[:, 0], q[:, 1], "-", c="k", lw=1)
    _feet(ax_c, result)
    ax_c.set_xlabel("x (m)")
    ax_c.set_ylabel("y (m)")
    ax_c.set_title("(c) footholds: re-placed, then back on the plan")
    ax_c.legend(fontsize=7)
    fig.suptitle(
        f"Example 5: lateral push ({push_caption(result, context)}): "
        "foot re-placement restores the nominal cycle"
    )
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_push(result: PlanClosedLoopResult, *, context: str | None = None, path=None) -> Figure:
    """Fig. 8 or Fig. 9 layout depending on the direction of the (first) push; ``context``
    joins the title (the terrain and seed, say)."""
    dist = result.plan.extra.get("disturbances", [])
    if dist and dist[0].get("direction") == "lateral":
        return plot_lateral_push(result, context=context, path=path)
    return plot_sagittal_push(result, context=context, path=path)


def plot_robustness(rows: Sequence[RobustnessRow], *, path=None) -> Figure:
    """Bars: largest recovered push (first stage, with re-placement) vs capturability."""
    fig = Figure(figsize=(max(9, 1.3 * len(rows)), 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(rows))
    w = 0.27
    ax.bar(x - w, [r.dv_first_stage for r in rows], w, label="first stage (DP) only")
    ax.bar(x, [r.dv_replacement for r in rows], w, label="with foot re-placement")
    ax.bar(
        x + w,
        [r.capturability - r.speed_offset for r in rows],
        w,
        label="N-step capturability limit (as a push)",
    )
    for i, r in enumerate(rows):
        ax.text(i, r.dv_replacement + 0.02, f"ratio {r.ratio:.2f}", ha="center", fontsize=8)
    ax.set_xticks(x, [f"{r.terrain}\n{r.direction}" for r in rows])
    ax.set_ylabel("largest mid-stance velocity change (m/s)")
    ax.set_title("Recoverable pushes vs capturability (same step-length / width limits)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    return fig
