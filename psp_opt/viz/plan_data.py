"""Plan data as the figures show it: heading frames, phase states, leg forces, friction angles.

Frames: the *local (heading) frame* of step ``k`` has the sagittal axis
``e_k = (cos th_k, sin th_k, 0)``, the lateral (left) axis ``n_k = (-sin th_k, cos th_k, 0)``
and ``z`` up. Phase portraits and leg forces use the frame of the step the state or
force belongs to; the CoM accelerations use a heading that is the current step's in
single support and blends linearly in time from one step's to the next's over each
dual-support phase (so the curves stay continuous when the heading turns).
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.limits import contact_samples
from psp_opt.model.contact import Mode
from psp_opt.model.frames import heading_frame
from psp_opt.plan import Plan
from psp_opt.viz.plan_style import DUAL_COLOR


def _contact_mask(plan: Plan, k: int) -> np.ndarray:
    return np.array([k in c for c in plan.samples.contacts], dtype=bool)


def step_phase_states(plan: Plan, k: int) -> dict[str, np.ndarray]:
    """Phase-space states of step ``k`` in its heading frame, over the samples it is in contact.

    Returns a dict with ``idx`` (sample indices), ``s`` and ``l`` (sagittal and lateral
    CoM position relative to the foot, m), ``sd`` and ``ld`` (velocities, m/s) and
    ``dual`` (True where both feet are in contact).
    """
    st = plan.steps[k]
    e, n = heading_frame(st.heading_rad)
    smp = plan.samples
    idx = np.nonzero(_contact_mask(plan, k))[0]
    rel = smp.com_W[idx, :2] - st.foot_W[:2]
    vel = smp.com_velocity_W[idx, :2]
    dual = np.array([len(smp.contacts[i]) > 1 for i in idx], dtype=bool)
    return {"idx": idx, "s": rel @ e, "sd": vel @ e, "l": rel @ n, "ld": vel @ n, "dual": dual}


def leg_forces_local(plan: Plan) -> dict[str, np.ndarray]:
    """Ground reaction force of each leg in its step's heading frame, (N, 3), NaN in swing.

    Columns: sagittal, lateral, vertical (N). Keys ``"left"`` and ``"right"``.
    """
    smp = plan.samples
    n = len(smp)
    out = {side: np.full((n, 3), np.nan) for side in ("left", "right")}
    frames = [heading_frame(st.heading_rad) for st in plan.steps]
    for i in range(n):
        for k, f in zip(smp.contacts[i], smp.forces_W[i], strict=True):
            e, nn = frames[k]
            out[plan.steps[k].stance][i] = (f[:2] @ e, f[:2] @ nn, f[2])
    return out


def friction_cone_angles_deg(plan: Plan) -> dict[str, np.ndarray]:
    """Angle of each leg's force from its contact normal, ``atan(|f_t| / f_n)`` (deg), NaN in swing.

    The normals and the force split are the limit checks' (:func:`psp_opt.limits.contact_samples`,
    as :meth:`Plan.margins`): a step's block, the block under the foot for ``block_index`` -1.
    """
    c = contact_samples(plan)
    angles = c.friction_angle_deg()
    stance = np.array([st.stance.value for st in plan.steps])[c.step]
    out = {}
    for side in ("left", "right"):
        out[side] = np.full(len(plan.samples), np.nan)
        on = stance == side
        out[side][c.sample[on]] = angles[on]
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
        if mode != Mode.DUAL or len(ks) != 2 or tb <= ta:
            continue
        h0, h1 = heads[ks[0]], heads[ks[1]]
        d = (h1 - h0 + math.pi) % (2 * math.pi) - math.pi
        sel = np.array([tuple(c) == tuple(ks) for c in smp.contacts], dtype=bool)
        sel &= (t >= ta - 1e-9) & (t <= tb + 1e-9)
        out[sel] = h0 + d * np.clip((t[sel] - ta) / (tb - ta), 0.0, 1.0)
    return out


def _dual_intervals(plan: Plan) -> list[tuple[float, float]]:
    iv = [(a, b) for m, a, b, _ in plan.modes if m == Mode.DUAL]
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
