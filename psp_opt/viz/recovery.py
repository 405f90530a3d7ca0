"""Fig. 5 of the paper: recoveries from a positive and a negative impulse (Table I setup).

Headless (Agg canvas, no pyplot). :func:`fig5_recoveries` writes the figure.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from psp_opt.control.closed_loop_1d import ClosedLoopResult, simulate_closed_loop
from psp_opt.control.dp import DPParameters
from psp_opt.control.policy import Policy, build_policy


def plot_recoveries(
    policy: Policy,
    results: Sequence[ClosedLoopResult],
    labels: Sequence[str] | None = None,
    *,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Three panels: (a) phase portrait with the plan and B(eps), (b) sigma, (c) controls.

    Controls are drawn piecewise constant per stage (``drawstyle="steps-post"``).
    """
    p = policy.parameters
    labels = list(labels) if labels is not None else [f"run {i}" for i in range(len(results))]
    fig = Figure(figsize=(11, 3.6))
    FigureCanvasAgg(fig)
    ax_a, ax_b, ax_c = (fig.add_subplot(1, 3, k) for k in (1, 2, 3))
    q = np.linspace(policy.stages_m.min(), policy.stages_m.max(), 300)
    v_nom = p.nominal_speed(q)
    ax_a.plot(q, v_nom, "k-", lw=1, label="planned")
    for sgn in (-1, 1):  # B(eps) edges: sigma = ±eps
        v2 = sgn * p.epsilon / p.manifold_scale + p.nominal_speed_squared(q)
        ax_a.plot(q, np.sqrt(np.maximum(v2, 0)), "r:", lw=0.8)
    ax_c2 = ax_c.twinx()
    for res, lab in zip(results, labels, strict=True):
        (line,) = ax_a.plot(res.x_m, res.xdot_mps, ".-", ms=3, label=lab)
        ax_b.plot(res.x_m, res.sigma, ".-", ms=3, color=line.get_color(), label=lab)
        xs = res.x_m
        ax_c.plot(
            xs,
            np.append(res.tau_nm, res.tau_nm[-1:]),
            drawstyle="steps-post",
            color=line.get_color(),
            label=f"tau ({lab})",
        )
        ax_c2.plot(
            xs,
            np.append(res.omega, res.omega[-1:]),
            drawstyle="steps-post",
            color=line.get_color(),
            ls="--",
            lw=0.8,
        )
    ax_b.axhspan(-p.epsilon, p.epsilon, color="r", alpha=0.15, label=r"$|\sigma|\leq\epsilon$")
    ax_a.set(xlabel="x (m)", ylabel="xdot (m/s)", title="(a) phase portrait")
    ax_b.set(xlabel="x (m)", ylabel=r"$\sigma$ (m$^4$/s$^2$)", title=r"(b) manifold $\sigma$")
    ax_c.set(xlabel="x (m)", ylabel="tau (N m), solid", title="(c) controls per stage")
    ax_c2.set_ylabel("omega (1/s), dashed")
    ax_a.legend(fontsize=7)
    ax_b.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def fig5_recoveries(
    path: str | os.PathLike | None = None,
    params: DPParameters | None = None,
    x0: float = 1.1,
    xdot_disturbed: float = 0.7,
) -> tuple[Figure, list[ClosedLoopResult]]:
    """Reproduce Fig. 5: recoveries after a positive and a negative velocity impulse.

    The positive impulse gives Table I's disturbed state (1.1 m, 0.7 m/s); the negative
    one is its mirror about the planned speed at 1.1 m (0.6766 m/s): 0.6532 m/s.
    """
    params = params if params is not None else DPParameters()
    policy = build_policy(params)
    nominal = float(params.nominal_speed(x0))
    dv = xdot_disturbed - nominal
    runs = [
        simulate_closed_loop(policy, x0, nominal + abs(dv)),
        simulate_closed_loop(policy, x0, nominal - abs(dv)),
    ]
    labels = [f"+impulse ({nominal + abs(dv):.3f} m/s)", f"-impulse ({nominal - abs(dv):.3f} m/s)"]
    fig = plot_recoveries(policy, runs, labels, path=path)
    return fig, runs
