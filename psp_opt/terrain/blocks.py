"""Terrain made of blocks with planar (level or tilted) top faces.

A :class:`Block` is described by the four corners of its top face in the world
frame (counter-clockwise seen from above); the face is a convex planar
quadrilateral. The solid block extends from its top face down to ``bottom_z_m``.
A :class:`Terrain` is a list of blocks with height and normal queries.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from psp_opt.errors import FileFormatError, TerrainError
from psp_opt.files import check_keys, read_input
from psp_opt.model.frames import heading_frame
from psp_opt.validation import finite_array

PLANARITY_TOL_M = 1e-6

MAX_COORDINATE_M = 1.0e5
"""Largest absolute block coordinate read from a file (m): 100 km keeps every geometric
test of the planner far from floating-point overflow."""


def _cross2(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


@dataclass(frozen=True)
class Block:
    """One block. ``corners_W``: (4, 3) top-face corners (m), counter-clockwise from above."""

    corners_W: np.ndarray
    bottom_z_m: float = -1.0

    def __post_init__(self) -> None:
        c = finite_array("block corners", self.corners_W, (4, 3)).copy()
        c.setflags(write=False)
        object.__setattr__(self, "corners_W", c)
        xy = c[:, :2]
        cross = [
            _cross2(xy[(i + 1) % 4] - xy[i], xy[(i + 2) % 4] - xy[(i + 1) % 4]) for i in range(4)
        ]
        if not all(z > 1e-12 for z in cross):
            raise TerrainError(
                f"block top face must be convex and counter-clockwise seen from above, "
                f"got corners {c.tolist()}"
            )
        n = self._plane_normal(c)
        d = float(n @ c[0])
        off = np.abs(c @ n - d)
        if off.max() > PLANARITY_TOL_M:
            raise TerrainError(
                f"block top face is not planar (off by {off.max():.3g} m): {c.tolist()}"
            )
        if self.bottom_z_m >= c[:, 2].min():
            raise TerrainError(
                f"block bottom {self.bottom_z_m} m is not below its top face {c[:, 2].min()} m"
            )
        # cached geometry: plane, inward edge normals (for CCW faces) and offsets
        edges = np.roll(xy, -1, axis=0) - xy
        inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        inward /= np.linalg.norm(inward, axis=1)[:, None]
        object.__setattr__(self, "_normal", n)
        a, b = -n[0] / n[2], -n[1] / n[2]
        object.__setattr__(
            self, "_plane", (float(a), float(b), float(c[0, 2] - a * c[0, 0] - b * c[0, 1]))
        )
        object.__setattr__(self, "_inward", inward)
        object.__setattr__(self, "_offset", np.einsum("ij,ij->i", inward, xy))
        edges = np.column_stack([inward, self._offset]).tolist()
        object.__setattr__(self, "_edges", tuple(map(tuple, edges)))  # (in x, in y, offset)
        object.__setattr__(self, "_bbox", (xy.min(axis=0), xy.max(axis=0)))

    @staticmethod
    def _plane_normal(c: np.ndarray) -> np.ndarray:
        n = np.cross(c[2] - c[0], c[3] - c[1])
        return n / np.linalg.norm(n)

    @property
    def half_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """``(inward (4, 2), offsets (4,))``: a point xy is on the face iff
        ``inward @ xy >= offsets`` (inward unit edge normals, m)."""
        return self._inward.copy(), self._offset.copy()

    @property
    def normal_W(self) -> np.ndarray:
        """Unit upward normal of the top face (3,)."""
        return self._normal.copy()

    @property
    def plane(self) -> tuple[float, float, float]:
        """Top-face plane as ``(a, b, c)`` with ``z = a x + b y + c``."""
        return self._plane

    def height_at(self, x: float, y: float) -> float:
        """Top-face height (m) at horizontal position (x, y) (on the face's plane)."""
        a, b, c = self._plane
        return a * x + b * y + c

    def signed_margin(self, x: float, y: float) -> float:
        """Horizontal distance (m) from (x, y) to the face's boundary: > 0 inside, < 0 outside."""
        return min([ix * x + iy * y - o for ix, iy, o in self._edges])

    def contains(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        """True if (x, y) lies on the top face at least ``margin_m`` (m) from its edges."""
        lo, hi = self._bbox
        if x < lo[0] - 1e-9 or x > hi[0] + 1e-9 or y < lo[1] - 1e-9 or y > hi[1] + 1e-9:
            return False
        return self.signed_margin(x, y) >= margin_m - 1e-12

    def to_dict(self) -> dict:
        """``{"corners": [[x, y, z] x 4], "bottom_z": z}``."""
        return {"corners": self.corners_W.tolist(), "bottom_z": self.bottom_z_m}

    @staticmethod
    def from_dict(d: dict) -> Block:
        """Inverse of :meth:`to_dict` (``bottom_z`` optional)."""
        if not isinstance(d, dict) or "corners" not in d:
            raise FileFormatError(f"a block needs a 'corners' list, got {d!r}")
        corners = _coordinates(d["corners"])
        if corners is None or corners.shape != (4, 3):
            raise FileFormatError(
                f"block 'corners' must be 4 [x, y, z] triples of numbers, got "
                f"{_short(d['corners'])}"
            )
        bad = ~np.isfinite(corners) | (np.abs(corners) > MAX_COORDINATE_M)
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            raise FileFormatError(
                f"block corner {i} coordinate {j} is {float(corners[i, j])!r}: corners must "
                f"be finite and within ±{MAX_COORDINATE_M:g} m"
            )
        bottom = d.get("bottom_z", float(np.min(corners[:, 2])) - 1.0)
        if not _is_number(bottom) or not abs(float(bottom)) <= MAX_COORDINATE_M:
            raise FileFormatError(
                f"block 'bottom_z' must be a finite number within ±{MAX_COORDINATE_M:g} m, "
                f"got {_short(bottom)}"
            )
        return Block(corners, float(bottom))


def _is_number(value) -> bool:
    """A real number as JSON or TOML gives one (not a string, not a boolean)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _coordinates(value) -> np.ndarray | None:
    """``value`` as a float array if it is a (nested) list of numbers, else ``None``."""
    if isinstance(value, np.ndarray):
        return value.astype(float) if value.dtype.kind in "iuf" else None
    if not isinstance(value, list | tuple):
        return None
    if not all(isinstance(r, list | tuple) and all(_is_number(x) for x in r) for r in value):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _short(value, limit: int = 120) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def box_block(
    center_xy,
    length_m: float,
    width_m: float,
    height_m: float,
    yaw_rad: float = 0.0,
    pitch_slope: float = 0.0,
    bottom_z_m: float | None = None,
) -> Block:
    """A rectangular block centred at ``center_xy`` (m), long axis along ``yaw_rad``.

    ``height_m`` is the top-face height at the centre; ``pitch_slope`` tilts the face
    so that it rises by ``pitch_slope`` metres per metre along the long axis.
    """
    cx, cy = (float(v) for v in center_xy)
    e, n = heading_frame(yaw_rad)
    corners = []
    for s, l in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        xy = np.array([cx, cy]) + s * 0.5 * length_m * e + l * 0.5 * width_m * n
        corners.append([xy[0], xy[1], height_m + pitch_slope * s * 0.5 * length_m])
    corners = np.array(corners)
    if bottom_z_m is None:
        bottom_z_m = float(corners[:, 2].min()) - 1.0
    return Block(corners, bottom_z_m)


BOUNDS_FILTER_MIN_BLOCKS = 8
"""A terrain of more blocks finds the blocks under a point from their bounding boxes first."""


@dataclass(frozen=True)
class Terrain:
    """A set of blocks.

    Attributes:
        blocks: the blocks.
        kind: generator name (``"flat"``, ``"stairs"``, ...) or ``"file"``.
        seed: generator seed, or ``None``.
        path_W: (K, 3) optional nominal path hints ``(x, y, heading)`` for each block, used by
            the heuristic foothold rules (one foothold per block along the path).
    """

    blocks: tuple[Block, ...]
    kind: str = "custom"
    seed: int | None = None
    path_W: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if len(self.blocks) == 0:
            raise TerrainError("a terrain needs at least one block")

    @cached_property
    def _bounds_W(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every block's bounding box with :meth:`Block.contains`' tolerance: the arrays
        ``x_lo, x_hi, y_lo, y_hi`` (m), (B,) each."""
        lo = np.array([b._bbox[0] for b in self.blocks])
        hi = np.array([b._bbox[1] for b in self.blocks])
        return lo[:, 0] - 1e-9, hi[:, 0] + 1e-9, lo[:, 1] - 1e-9, hi[:, 1] + 1e-9

    @cached_property
    def _path_blocks(self) -> dict[int, int | None]:
        """Path point index -> :meth:`path_block_index`, filled as they are asked for."""
        return {}

    def path_block_index(self, i: int) -> int | None:
        """:meth:`block_index_at` of path point ``i``'s ``(x, y)`` (``path_W[i]``),
        remembered per terrain (its blocks and path are not changed once it is made)."""
        known = self._path_blocks
        if i not in known:
            x, y = (float(v) for v in self.path_W[i][:2])
            known[i] = self.block_index_at(x, y)
        return known[i]

    def block_index_at(self, x: float, y: float, margin_m: float = 0.0) -> int | None:
        """Index of the highest block whose top face contains (x, y), or ``None``."""
        best, best_z = None, -np.inf
        candidates = range(len(self.blocks))
        if len(self.blocks) > BOUNDS_FILTER_MIN_BLOCKS:  # the blocks whose box may hold it
            x_lo, x_hi, y_lo, y_hi = self._bounds_W
            out = (x < x_lo) | (x > x_hi) | (y < y_lo) | (y > y_hi)  # contains' first test
            candidates = np.flatnonzero(~out).tolist()
        for i in candidates:
            b = self.blocks[i]
            if b.contains(x, y, margin_m):
                z = b.height_at(x, y)
                if z > best_z:
                    best, best_z = i, z
        return best

    def block_at(self, x: float, y: float) -> Block:
        """The block under (x, y); raises :class:`TerrainError` if there is none."""
        i = self.block_index_at(x, y)
        if i is None:
            raise TerrainError(f"no block under the point ({x:.4f}, {y:.4f}) m")
        return self.blocks[i]

    def height_at(self, x: float, y: float) -> float:
        """Terrain height (m) at (x, y); raises :class:`TerrainError` off the terrain."""
        return self.block_at(x, y).height_at(x, y)

    def normal_at(self, x: float, y: float) -> np.ndarray:
        """Upward unit surface normal (3,) at (x, y)."""
        return self.block_at(x, y).normal_W

    def height_profile(self, x, y) -> np.ndarray:
        """Heights (m) along arrays of points, NaN where there is no block."""
        out = np.full(np.shape(x), np.nan)
        for idx in np.ndindex(np.shape(x)):
            i = self.block_index_at(float(np.asarray(x)[idx]), float(np.asarray(y)[idx]))
            if i is not None:
                out[idx] = self.blocks[i].height_at(
                    float(np.asarray(x)[idx]), float(np.asarray(y)[idx])
                )
        return out

    def to_dict(self) -> dict:
        """The ``terrain`` block of psp-plan/1."""
        d = {"kind": self.kind, "seed": self.seed, "blocks": [b.to_dict() for b in self.blocks]}
        if self.path_W is not None:
            d["path"] = np.asarray(self.path_W).tolist()
        return d

    @staticmethod
    def from_dict(d: dict, kind: str | None = None) -> Terrain:
        """Build a terrain from a dict with a ``blocks`` list (and optional ``path``)."""
        if not isinstance(d, dict) or not isinstance(d.get("blocks"), list):
            raise FileFormatError("a terrain needs a 'blocks' list")
        blocks = tuple(Block.from_dict(b) for b in d["blocks"])
        path = d.get("path")
        if path is not None:
            rows = _coordinates(path)
            if rows is None or rows.ndim != 2 or rows.shape[1] != 3:
                raise FileFormatError(
                    f"terrain 'path' must be rows of [x, y, heading] numbers, got {_short(path)}"
                )
            if not np.all(np.isfinite(rows)) or np.abs(rows).max() > MAX_COORDINATE_M:
                raise FileFormatError(
                    f"terrain 'path' values must be finite and within ±{MAX_COORDINATE_M:g}"
                )
            path = rows
        seed = d.get("seed")
        return Terrain(
            blocks,
            kind or str(d.get("kind", "file")),
            seed if isinstance(seed, int) else None,
            path,
        )


TERRAIN_KEYS = ("blocks", "path", "kind", "seed")
"""The top-level keys of a terrain file."""

BLOCK_KEYS = ("corners", "bottom_z")
"""The keys of a block in a terrain file."""


def load_terrain(path: str | Path) -> Terrain:
    """Read a terrain from a TOML or JSON file holding a list of blocks.

    TOML::

        [[blocks]]
        corners = [[0, -0.5, 0], [0.4, -0.5, 0], [0.4, 0.5, 0], [0, 0.5, 0]]

    JSON: ``{"blocks": [{"corners": [...]}, ...]}``. An optional ``path`` gives
    ``[x, y, heading]`` per block for the foothold rules (default: block centres).

    The file is read by its suffix (``.toml`` or ``.json``; any other is an error); a key
    outside :data:`TERRAIN_KEYS` (top level) or :data:`BLOCK_KEYS` (a block) is an error
    naming it. A psp-plan/1 file's ``terrain`` block is read too.
    """
    data = read_input(path, "terrain file")
    where = f"terrain file {str(path)!r}"
    if isinstance(data, dict) and isinstance(data.get("terrain"), dict):
        if not str(data.get("format", "")).startswith("psp-plan/"):  # a plan's terrain
            check_keys(data, ("terrain",), where)
        data = data["terrain"]
    if isinstance(data, dict):
        check_keys(data, TERRAIN_KEYS, where)
        if isinstance(data.get("blocks"), list):
            for i, b in enumerate(data["blocks"]):
                if isinstance(b, dict):
                    check_keys(b, BLOCK_KEYS, f"{where}, block {i}")
    return Terrain.from_dict(data, kind="file")
