"""Figures of a :class:`~psp_opt.plan.Plan` (paper Figs. 4, 6 and 7), one module per figure.

This module gathers them under their old names: :mod:`~psp_opt.viz.terrain_3d`,
:mod:`~psp_opt.viz.top_view`, :mod:`~psp_opt.viz.phase_portraits`,
:mod:`~psp_opt.viz.forces`, :mod:`~psp_opt.viz.accelerations` and
:mod:`~psp_opt.viz.summary`; what they share (colours, titles, legends, the one drawing of
footholds and transitions) is in :mod:`~psp_opt.viz.plan_style`, the data they show in
:mod:`~psp_opt.viz.plan_data`.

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

from matplotlib import colormaps

from psp_opt.viz.accelerations import plot_com_accelerations
from psp_opt.viz.forces import plot_forces
from psp_opt.viz.phase_portraits import plot_phase_portraits
from psp_opt.viz.plan_data import (
    friction_cone_angles_deg,
    leg_forces_local,
    local_heading_series,
    step_phase_states,
)
from psp_opt.viz.plan_style import (
    DEFAULT_DPI,
    SIDE_COLORS,
    TERRAIN_CMAP,
    save_figure,
    terrain_norm,
)
from psp_opt.viz.summary import plot_plan_summary
from psp_opt.viz.terrain_3d import plot_terrain_3d
from psp_opt.viz.top_view import plot_top_view

_terrain_norm = terrain_norm  # the old private name (tests colour-check the 3D view with it)

__all__ = [
    "DEFAULT_DPI",
    "SIDE_COLORS",
    "TERRAIN_CMAP",
    "colormaps",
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
