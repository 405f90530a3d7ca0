"""Matplotlib figures of a simulated run against its plan (no Drake).

:func:`plot_simulation`: simulated vs planned CoM and contact forces per foot, torso
attitude, wheel speeds and motor torques; :func:`plot_first_stage`: the robust controller's
first stage. Both span the whole run, which goes on after the plan's end (the closing
touchdown and the settling): planned values are held at their last sample there, drawn
dotted. The figures are built without :mod:`matplotlib.pyplot` (no global state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

SIM_COLOR, PLAN_COLOR = "tab:blue", "tab:orange"
WHEEL_COLORS = {"pitch": "tab:purple", "roll": "tab:green"}
DPI = 100


def run_end_s(result, plan=None) -> float:
    """The last time of the run (s): log samples, control ticks, or the plan's end."""
    ends = [float(result.t_s[-1])] if len(result.t_s) else [0.0]
    ticks = np.asarray(result.wheel_ticks).reshape(-1, 7)
    if len(ticks):
        ends.append(float(ticks[-1, 0]))
    if plan is not None:
        ends.append(float(plan.duration_s))
    return max(ends)


def planned_foot_forces(plan) -> dict[str, np.ndarray]:
    """``{"left": (N, 3), "right": (N, 3)}``: the plan's ground reaction force on each foot at
    its samples (N; zero while the foot is in the air), from the stance of each step."""
    n = len(plan.samples.t_s)
    out = {"left": np.zeros((n, 3)), "right": np.zeros((n, 3))}
    samples = zip(plan.samples.contacts, plan.samples.forces_W, strict=True)
    for i, (steps, forces) in enumerate(samples):
        for k, f in zip(steps, np.asarray(forces).reshape(-1, 3), strict=True):
            out[str(plan.steps[k].stance)][i] += f
    return out


def _held(t_s: np.ndarray, values: np.ndarray, end_s: float):
    """``(t, v)`` and, if the run goes on after ``t_s[-1]``, the last value held to ``end_s``."""
    if not len(t_s) or end_s <= t_s[-1]:
        return (t_s, values), None
    return (t_s, values), (np.array([t_s[-1], end_s]), np.array([values[-1], values[-1]]))


HELD_LABEL = "plan, held after its end"


def _plot_planned(ax, t_s, values, end_s, label="plan", color=PLAN_COLOR, **kw) -> None:
    (t, v), tail = _held(np.asarray(t_s), np.asarray(values), end_s)
    ax.plot(t, v, "--", color=color, label=label, **kw)
    if tail is not None:
        ax.plot(*tail, ":", color=color, label=HELD_LABEL, **kw)


def _mark_events(ax, result, plan) -> None:
    """Pushes (red spans), touchdowns (grey lines) and the plan's end (black dotted line)."""
    for p in result.pushes:
        ax.axvspan(p.t_s, p.t_s + p.duration_s, color="red", alpha=0.2, lw=0)
    for td in result.touchdowns:
        ax.axvline(td.t_s, color="0.85", lw=0.7, zorder=0)
    if plan is not None:
        ax.axvline(plan.duration_s, color="k", ls=":", lw=0.9)


def _push_text(push) -> str:
    size = push.force_n if push.force_n is not None else float(np.linalg.norm(push.force_W))
    where = "" if push.step is None else f" at step {push.step}"
    return f"{size:.0f} N {push.direction or ''} push{where}".replace("  ", " ")


def _title(result, plan) -> str:
    what = "Drake run"
    if plan is not None:
        from psp_opt.viz.plan_style import plan_title

        title = plan_title(plan)
        what = f"Drake run of the {title[0].lower()}{title[1:]}"
    outcome = "FELL" if result.fell else "walked"
    end = float(result.t_s[-1]) if len(result.t_s) else 0.0
    closing = " + the closing touchdown" if result.closing_touchdown is not None else ""
    details = [f"{outcome}: {len(result.plan_touchdowns)} touchdowns{closing} in {end:.2f} s"]
    details += [_push_text(p) for p in result.pushes]
    details.append("black dotted line: end of the plan; grey: touchdowns; red: pushes")
    return f"{what}\n" + "; ".join(details)


def plot_simulation(result, plan=None, path: str | Path | None = None) -> Figure:
    """A run against its plan, over the whole run.

    Left column: CoM x, y, z, simulated vs planned, and the torso's roll and pitch. Right
    column: each foot's ground reaction force, simulated vs planned (vertical, and the
    horizontal magnitude), the reaction wheels' speeds against their limit (saturated
    samples shaded) and their motor torques against the torque limit. The axes are created
    in that order (``fig.axes[4]`` is the wheel speeds).

    Returns the figure; saved to ``path`` (PNG at :data:`DPI`) if given.
    """
    fig = Figure(figsize=(14, 10), layout="constrained")
    grid = fig.add_gridspec(4, 2)
    first = fig.add_subplot(grid[0, 0])
    cells = [(1, 0), (2, 0), (3, 0), (2, 1), (3, 1), (0, 1), (1, 1)]
    axes = [first] + [fig.add_subplot(grid[c], sharex=first) for c in cells]
    com_axes, attitude, wheel_speed, wheel_torque = axes[:3], axes[3], axes[4], axes[5]
    end = run_end_s(result, plan)
    _plot_com(com_axes, result, plan, end)
    _plot_attitude(attitude, result)
    _plot_foot_forces({"left": axes[6], "right": axes[7]}, result, plan, end)
    _plot_wheels(wheel_speed, result)
    _plot_wheel_torques(wheel_torque, result, plan)
    for ax in axes:
        if ax is not wheel_speed:
            _mark_events(ax, result, plan)
        ax.grid(alpha=0.3)
    first.set_xlim(0.0, end)
    _legend_below(fig, [first, axes[6]])
    for ax in (attitude, wheel_torque):
        ax.set_xlabel("t (s)")
    fig.suptitle(_title(result, plan), fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=DPI)
    return fig


def _legend_below(fig: Figure, axes) -> None:
    """One legend under the figure for the CoM and force curves (each label once)."""
    entries: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    if entries:
        fig.legend(
            list(entries.values()),
            list(entries.keys()),
            loc="outside lower center",
            ncol=len(entries),
            fontsize=8,
        )


def _plot_com(axes, result, plan, end: float) -> None:
    for j, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(result.t_s, result.com_W[:, j], color=SIM_COLOR, label="simulated")
        if plan is not None:
            _plot_planned(ax, plan.samples.t_s, plan.samples.com_W[:, j], end)
        ax.set_ylabel(f"CoM {name} (m)")


def _plot_attitude(ax, result) -> None:
    rpy = np.degrees(np.asarray(result.torso_rpy).reshape(-1, 3))
    ax.plot(result.t_s, rpy[:, 0], color="tab:green", label="roll")
    ax.plot(result.t_s, rpy[:, 1], color="tab:purple", label="pitch")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("torso attitude (deg)")
    ax.legend(loc="best", fontsize=7)


def _plot_foot_forces(axes: dict, result, plan, end: float) -> None:
    planned = planned_foot_forces(plan) if plan is not None else None
    for foot, ax in axes.items():
        f = np.asarray(result.contact_forces_W[foot]).reshape(-1, 3)
        ax.plot(result.t_s, f[:, 2], color=SIM_COLOR, label="simulated f_z")
        ax.plot(
            result.t_s,
            np.linalg.norm(f[:, :2], axis=1),
            color=SIM_COLOR,
            lw=0.8,
            alpha=0.6,
            label="simulated |f_xy|",
        )
        if planned is not None:
            _plot_planned(ax, plan.samples.t_s, planned[foot][:, 2], end, label="plan f_z")
            _plot_planned(
                ax,
                plan.samples.t_s,
                np.linalg.norm(planned[foot][:, :2], axis=1),
                end,
                label="plan |f_xy|",
                lw=0.8,
                alpha=0.6,
            )
        ax.set_ylabel(f"{foot} foot force (N)")


def _plot_wheels(ax, result) -> None:
    """Wheel speeds (rad/s) per log sample, the speed limit, and the saturated samples."""
    w = np.asarray(result.wheel_speed_radps).reshape(-1, 2)
    if len(w) == len(result.t_s):
        ax.plot(result.t_s, w[:, 0], color=WHEEL_COLORS["pitch"], label="pitch wheel")
        ax.plot(result.t_s, w[:, 1], color=WHEEL_COLORS["roll"], label="roll wheel")
    w_max = float(result.wheel_speed_max_radps)
    if np.isfinite(w_max):
        for sign in (1.0, -1.0):
            ax.axhline(sign * w_max, color="k", ls="--", lw=0.8)
    saturated = np.asarray(result.wheel_saturated, bool)
    if saturated.any():
        ax.fill_between(
            result.t_s,
            0,
            1,
            where=saturated,
            color="orange",
            alpha=0.3,
            transform=ax.get_xaxis_transform(),
            label="saturated",
        )
    ax.set_ylabel("wheel speed (rad/s)")
    ax.legend(loc="best", fontsize=7)


def _plot_wheel_torques(ax, result, plan) -> None:
    """Wheel motor torques (N m) at every control tick and the torque limit."""
    ticks = np.asarray(result.wheel_ticks).reshape(-1, 7)
    if len(ticks):
        for j, name in ((3, "pitch"), (4, "roll")):
            ax.plot(ticks[:, 0], ticks[:, j], color=WHEEL_COLORS[name], lw=0.8, label=name)
    if plan is not None:
        u_max = float(plan.robot.flywheel_torque_max_nm)
        for sign in (1.0, -1.0):
            ax.axhline(sign * u_max, color="k", ls="--", lw=0.8)
    ax.set_ylabel("wheel torque (N m)")
    ax.legend(loc="best", fontsize=7)


def plot_first_stage(result, path: str | Path | None = None) -> Figure:
    """The robust controller in a run: sigma (Eq. 12), the commanded omega, tau_y and tau_x
    vs time, over the whole run.

    Marks the ticks under a recovery horizon (second stage), the touchdowns on a re-placed
    foothold (orange) and the pushes (red). Returns the figure; saved to ``path`` if given.
    """
    fs = np.asarray(result.first_stage)
    fs = fs.reshape(-1, fs.shape[-1] if fs.ndim == 2 and fs.shape[-1] >= 6 else 6)
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = fs[:, 0]
    out = fs[:, 5] < 0.5
    axes[0].plot(t, fs[:, 2], ".", ms=1.5, label="sigma (single support)")
    axes[0].plot(t[out], fs[out, 2], ".", ms=2.5, color="red", label="recovery horizon")
    axes[0].set_ylabel("sigma (m^4/s^2)")
    axes[1].plot(t, fs[:, 3], ".", ms=1.5)
    axes[1].set_ylabel("omega (1/s)")
    axes[2].plot(t, fs[:, 4], ".", ms=1.5, label="tau_y (sagittal)")
    if fs.shape[1] > 6:
        axes[2].plot(t, fs[:, 6], ".", ms=1.5, label="tau_x (lateral)")
        axes[2].legend(loc="best", fontsize=7)
    axes[2].set_ylabel("flywheel moment (N m)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        for td in result.touchdowns:
            if getattr(td, "replaced", False):
                ax.axvline(td.t_s, color="orange", lw=0.8)
        for p in result.pushes:
            ax.axvspan(p.t_s, p.t_s + p.duration_s, color="red", alpha=0.2, lw=0)
        ax.grid(alpha=0.3)
    axes[0].set_xlim(0.0, run_end_s(result))
    axes[0].legend(loc="best", fontsize=7)
    axes[0].set_title(
        "Robust controller's first stage (DP + boundary layer) and recovery horizons; "
        "orange: re-placed feet, red: pushes",
        fontsize=10,
    )
    if path is not None:
        fig.savefig(path, dpi=DPI)
    return fig
