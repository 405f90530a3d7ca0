"""Figures of plans, bundles and recoveries (matplotlib, headless).

Importing this package does not import matplotlib: the plotting functions are loaded
from their submodules on first attribute access (``from psp_opt.viz import
plot_plan_summary`` works, and so does ``import psp_opt.viz.plan_plots``).
"""

from __future__ import annotations

from psp_opt.lazy import lazy_attributes

_LAZY = {
    # psp_opt.viz.plan_plots
    "plot_terrain_3d": "psp_opt.viz.plan_plots",
    "plot_top_view": "psp_opt.viz.plan_plots",
    "plot_phase_portraits": "psp_opt.viz.plan_plots",
    "plot_forces": "psp_opt.viz.plan_plots",
    "plot_com_accelerations": "psp_opt.viz.plan_plots",
    "plot_plan_summary": "psp_opt.viz.plan_plots",
    "save_figure": "psp_opt.viz.plan_plots",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)


__all__ = sorted(_LAZY)
