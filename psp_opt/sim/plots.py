"""Matplotlib figure of a simulated run against its plan (no Drake)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_simulation(result, plan=None, path: str | Path | None = None):
    """CoM x, y, z (simulated vs planned), torso roll/pitch and vertical foot forces, and the
    reaction wheels' speeds against their limit (saturated samples shaded) vs time.

    Returns the matplotlib figure; saved to ``path`` if given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    for j, name in enumerate("xyz"):
        ax = axes[min(j, 1)] if j < 2 else axes[1]
        ax = axes[0] if j == 0 else (axes[1] if j == 1 else axes[2])
        ax.plot(result.t_s, result.com_W[:, j], label=f"sim {name}")
        if plan is not None:
            ax.plot(plan.samples.t_s, plan.samples.com_W[:, j], "--", label=f"plan {name}")
        ax.set_ylabel(f"CoM {name} (m)")
        ax.legend(loc="best", fontsize=7)
    for td in result.touchdowns:
        axes[0].axvline(td.t_s, color="0.8", lw=0.8)
    ax = axes[3]
    for foot in ("left", "right"):
        ax.plot(result.t_s, result.contact_forces_W[foot][:, 2], label=f"{foot} f_z")
    ax.plot(result.t_s, np.degrees(result.torso_rpy[:, 1]) * 10, ":", label="pitch x10 (deg)")
    for p in result.pushes:
        ax.axvspan(p.t_s, p.t_s + p.duration_s, color="red", alpha=0.2)
    ax.set_ylabel("force (N)")
    ax.legend(loc="best", fontsize=7)
    _plot_wheels(axes[4], result)
    axes[0].set_title("fell" if result.fell else "psp-sim run")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig


def _plot_wheels(ax, result) -> None:
    """Wheel speeds (rad/s) per log sample, the speed limit, and the saturated samples."""
    w = np.asarray(result.wheel_speed_radps).reshape(-1, 2)
    if len(w) == len(result.t_s):
        ax.plot(result.t_s, w[:, 0], label="pitch wheel")
        ax.plot(result.t_s, w[:, 1], label="roll wheel")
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
    ax.set_xlabel("t (s)")
    ax.legend(loc="best", fontsize=7)


def plot_first_stage(result, path: str | Path | None = None):
    """The robust controller in a run: sigma (Eq. 12), the commanded omega, tau_y and tau_x
    vs time.

    Marks the ticks under a recovery horizon (second stage) and the touchdowns on a
    re-placed foothold. Returns the figure; saved to ``path`` if given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fs = np.asarray(result.first_stage)
    fs = fs.reshape(-1, fs.shape[-1] if fs.ndim == 2 and fs.shape[-1] >= 6 else 6)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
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
    for td in result.touchdowns:
        if getattr(td, "replaced", False):
            for ax in axes:
                ax.axvline(td.t_s, color="orange", lw=0.8)
    for p in result.pushes:
        for ax in axes:
            ax.axvspan(p.t_s, p.t_s + p.duration_s, color="red", alpha=0.2)
    axes[0].legend(loc="best", fontsize=7)
    axes[0].set_title("robust controller (DP + boundary layer, horizons); orange: re-placed feet")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=100)
    return fig
