"""Block geometry of the viability search (:mod:`psp_opt.control.viability`): which terrain
blocks a recovery's footholds may use and moving a foothold inside a block."""

from __future__ import annotations

import itertools

import numpy as np

MAX_COMBINATIONS = 27
"""Most block combinations solved per push (the planned one first)."""


def gap(block, pts: np.ndarray) -> float:
    """Lower bound (m) of the distance from a block's face to the hull of ``pts`` (k, 2)."""
    inward, off = block.half_planes
    return max(0.0, float(np.max(np.min(off[:, None] - inward @ pts.T, axis=1))))


def combinations(plan, st, opt) -> list[tuple[int, ...]]:
    """Block combinations for the footholds of ``st`` (the viability set-up of ``plan`` with
    ``opt``, its :class:`~psp_opt.control.viability.ViabilityOptions`), the planned one
    first, pruned by the step length."""
    blocks, reach = plan.terrain.blocks, plan.robot.step_length_max_m
    if opt.blocks == "planned":
        return [st.planned_blocks]
    cands = []
    for j, (p, u) in enumerate(zip(st.planned_blocks, st.u_nom, strict=True)):
        near = [i for i, b in enumerate(blocks) if gap(b, u[None]) <= opt.block_radius_m]
        near = {i for i in near if gap(blocks[i], st.foot0[None, :2]) <= (j + 1) * reach}
        cands.append(sorted(near | {p}, key=lambda i, p=p: (i != p, abs(i - p))))

    def ok(combo):
        pts = [st.foot0[None, :2]] + [blocks[b].corners_W[:, :2] for b in combo]
        return all(gap(blocks[b], pts[j]) <= reach for j, b in enumerate(combo))

    combos = [c for c in itertools.product(*cands) if ok(c)]
    combos.sort(key=lambda c: sum(a != b for a, b in zip(c, st.planned_blocks, strict=True)))
    return combos[:MAX_COMBINATIONS] or [st.planned_blocks]


def project(u: np.ndarray, block, margin: float) -> np.ndarray:
    """``u`` moved towards the block face's centre until ``margin`` (m) inside its edges."""
    (inward, off), centre = block.half_planes, block.corners_W[:, :2].mean(axis=0)
    pts = [u + s * (centre - u) for s in np.linspace(0.0, 1.0, 11)]
    return next((q for q in pts if np.all(inward @ q - off >= margin + 1e-3)), centre)
