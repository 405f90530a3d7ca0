"""Seeded terrain generators: flat, stairs, and the paper's Fig. 6 and Fig. 7 terrains.

Every generator lays one block per planned step along a path and returns a
:class:`~psp_opt.terrain.blocks.Terrain` whose ``path_W`` holds, for each block,
the nominal foothold hint ``(x, y, heading)`` at the block's centre on the path
centre line. Same ``(kind, n_steps, seed)``, same terrain.

Interpretations of the paper (Example 2, Fig. 6), documented here because the
paper does not define them further:

* ``convex``: a hill; consecutive height changes ``dh ~ U(0.1, 0.3)`` m upward for
  the first half of the steps, downward for the rest.
* ``concave``: a valley; downward first, then upward.
* ``inclined``: every block tilted by 10 degrees along the path (direction drawn at
  random), heights changing by ``dh ~ U{(-0.3,-0.1) U (0.1,0.3)}`` m with a random sign.
* ``circular``: level blocks (annular sectors) along a circle of radius 3 m, with
  heights a random walk of steps ``U(-0.12, 0.12)`` m kept inside [-0.24, 0.3] m (Fig. 7).
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.terrain.blocks import Block, Terrain, box_block
from psp_opt.terrain.kinds import TERRAIN_KINDS as TERRAIN_KINDS  # re-exported

STEP_LENGTH_M = 0.4
"""Block length along the path, one foothold per block (m)."""
BLOCK_WIDTH_M = 1.0
"""Block width across the path (m)."""
DH_MIN_M, DH_MAX_M = 0.1, 0.3
"""Range of consecutive height changes on the Fig. 6 terrains (m)."""
INCLINE_DEG = 10.0
"""Tilt of the inclined blocks (degrees)."""
CIRCLE_RADIUS_M = 3.0
CIRCLE_HEIGHT_RANGE_M = (-0.24, 0.3)
STAIR_RISE_M = 0.1


def _height_changes(rng: np.random.Generator, n: int, signs: np.ndarray) -> np.ndarray:
    return signs * rng.uniform(DH_MIN_M, DH_MAX_M, size=n)


def _straight(
    heights: np.ndarray, slopes: np.ndarray, kind: str, seed: int | None, step_length_m: float
) -> Terrain:
    blocks = []
    path = []
    for k, (h, s) in enumerate(zip(heights, slopes, strict=True)):
        x = k * step_length_m
        blocks.append(
            box_block(
                (x, 0.0),
                step_length_m,
                BLOCK_WIDTH_M,
                float(h),
                0.0,
                float(s),
                bottom_z_m=float(np.min(heights)) - 1.0,
            )
        )
        path.append((x, 0.0, 0.0))
    return Terrain(tuple(blocks), kind, seed, np.array(path))


def make_terrain(
    kind: str, n_steps: int, seed: int | None = 0, step_length_m: float = STEP_LENGTH_M
) -> Terrain:
    """Build a terrain of ``kind`` (one of :data:`TERRAIN_KINDS`) with ``n_steps`` blocks.

    Args:
        kind: terrain kind.
        n_steps: number of footholds (blocks) along the path (>= 1).
        seed: random seed (ignored by ``flat`` and ``stairs``).
        step_length_m: block length along the path (m).
    """
    if kind not in TERRAIN_KINDS:
        raise InvalidParameterError(
            f"unknown terrain kind {kind!r}; choose one of {', '.join(TERRAIN_KINDS)}"
        )
    if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 1:
        raise InvalidParameterError(f"n_steps must be a positive integer, got {n_steps!r}")
    if not (math.isfinite(step_length_m) and 0.1 <= step_length_m <= 1.0):
        raise InvalidParameterError(f"step_length_m must be in [0.1, 1.0] m, got {step_length_m!r}")
    n = int(n_steps)
    rng = np.random.default_rng(seed)
    zeros = np.zeros(n)
    if kind == "flat":
        length = (n + 2) * step_length_m
        block = box_block(((n - 1) * step_length_m / 2, 0.0), length, BLOCK_WIDTH_M * 2, 0.0)
        path = np.array([(k * step_length_m, 0.0, 0.0) for k in range(n)])
        return Terrain((block,), "flat", None, path)
    if kind == "stairs":
        return _straight(STAIR_RISE_M * np.arange(n), zeros, "stairs", None, step_length_m)
    if kind in ("convex", "concave"):
        half = n // 2
        signs = np.where(np.arange(1, n) <= half, 1.0, -1.0)
        if kind == "concave":
            signs = -signs
        dh = _height_changes(rng, n - 1, signs)
        heights = np.concatenate([[0.0], np.cumsum(dh)])
        return _straight(heights, zeros, kind, seed, step_length_m)
    if kind == "inclined":
        signs = rng.choice([-1.0, 1.0], size=n - 1)
        dh = _height_changes(rng, n - 1, signs)
        heights = np.concatenate([[0.0], np.cumsum(dh)])
        slopes = math.tan(math.radians(INCLINE_DEG)) * rng.choice([-1.0, 1.0], size=n)
        slopes[0] = 0.0
        return _straight(heights, slopes, "inclined", seed, step_length_m)
    # circular
    lo, hi = CIRCLE_HEIGHT_RANGE_M
    heights = np.zeros(n)
    for k in range(1, n):
        heights[k] = np.clip(heights[k - 1] + rng.uniform(-0.12, 0.12), lo, hi)
    r = CIRCLE_RADIUS_M
    dth = step_length_m / r
    blocks, path = [], []
    r_in, r_out = r - BLOCK_WIDTH_M / 2, r + BLOCK_WIDTH_M / 2
    for k in range(n):
        th0, th1 = (k - 0.5) * dth, (k + 0.5) * dth
        h = float(heights[k])
        pts = [
            (r_in * math.sin(th0), r - r_in * math.cos(th0)),
            (r_out * math.sin(th0), r - r_out * math.cos(th0)),
            (r_out * math.sin(th1), r - r_out * math.cos(th1)),
            (r_in * math.sin(th1), r - r_in * math.cos(th1)),
        ]
        # the circle is centred at (0, r): walking counter-clockwise, heading = k dth
        corners = np.array([[x, y, h] for x, y in pts])
        # order counter-clockwise seen from above
        if _signed_area(corners[:, :2]) < 0:
            corners = corners[::-1]
        blocks.append(Block(corners, lo - 1.0))
        th = k * dth
        path.append((r * math.sin(th), r - r * math.cos(th), th))
    return Terrain(tuple(blocks), "circular", seed, np.array(path))


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
