"""Fig. 2 of the paper: invariant bundle B(eps) and recoverability bundle R(eps, x_trans).

Headless: uses the Agg backend through :class:`matplotlib.figure.Figure` (no pyplot).
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from psp_opt.control.bundles import BundleResult


def plot_bundles(
    bundles: BundleResult,
    nominal_speed=None,
    *,
    path: str | os.PathLike | None = None,
    title: str = "Phase-space bundles",
) -> Figure:
    """Phase portrait with R(eps, q_N) (blue), B(eps) (red) and the analytic R estimate.

    Args:
        bundles: output of :func:`psp_opt.control.compute_bundles`.
        nominal_speed: optional callable q (m) -> planned speed (m/s), drawn as a line
            (e.g. ``policy.parameters.nominal_speed``).
        path: if given, the figure is saved there (format from the suffix).
        title: axes title.

    Returns:
        The matplotlib Figure.
    """
    fig = Figure(figsize=(6.4, 4.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    q = bundles.stages_m
    v = bundles.states_mps
    qq, vv = np.meshgrid(q, v, indexing="ij")
    est = bundles.estimate
    ax.scatter(qq[est], vv[est], s=2, color="0.85", label=r"estimate $|\sigma|\leq\sigma_0^{max}$")
    rec = bundles.recoverable
    ax.scatter(
        qq[rec], vv[rec], s=4, color="tab:blue", label=r"$\mathcal{R}(\epsilon,\zeta_{trans})$"
    )
    # B(eps) as the analytic band |sigma| <= eps around the plan
    if nominal_speed is not None:
        qf = np.linspace(q.min(), q.max(), 400)
        ax.plot(qf, nominal_speed(qf), color="k", lw=1.0, label="planned orbit")
    inv = bundles.invariant
    ax.scatter(qq[inv], vv[inv], s=6, color="tab:red", label=r"$\mathcal{B}(\epsilon)$ (grid)")
    ax.set_xlabel("CoM position (m)")
    ax.set_ylabel("CoM speed (m/s)")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8, markerscale=3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
