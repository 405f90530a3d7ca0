"""Figures of plans, bundles and recoveries (matplotlib, headless).

Importing this package does not import matplotlib: the plotting functions are loaded
from their submodules on first attribute access (``from psp_opt.viz import
plot_plan_summary`` works, and so does ``import psp_opt.viz.plan_plots``).
"""

from __future__ import annotations

import importlib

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


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = sorted(_LAZY)
