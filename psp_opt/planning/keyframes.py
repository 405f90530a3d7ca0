"""Keyframes (paper Def. 4) and the heuristic rules that design them with the footholds.

A keyframe fixes, per step, the sagittal apex velocity (signed: > 0 forward,
< 0 backward, 0 to stop), the apex height of the CoM above the stance foot and the
heading. A *turnaround* step (Remark 3) has no apex: the CoM stops short of the
foot by ``turnaround_offset_m`` and comes back.

A keyframe's apex is the instant the CoM passes over the stance foot along the step's
heading; its apex height is the CoM height above the foot then, its apex velocity the
CoM's sagittal velocity then. Explicit keyframes are met exactly (within 1 mm and 1 mm/s
at every step but the last, :mod:`psp_opt.planning.surfaces`); the heuristic keyframes
are targets that the terrain-following surfaces approach, and every plan reports the
keyed and the achieved apex of each step.

A :class:`FootholdHint` gives where a step's foot should land along the path (one hint
per step, in step order):

* ``x_m, y_m``: only the coordinate along the step's heading counts (the keyframe's
  heading): the foot's sagittal position is the hint's. Its lateral position is designed
  by the lateral foot-placement rule (:mod:`psp_opt.planning.lateral`), except at step 0,
  where the hint is the CoM's starting point (its apex) and the foot sits half the
  nominal step width to the side.
* ``heading_rad``: used only to make heuristic keyframes (:func:`heuristic_keyframes`
  copies it); with explicit keyframes the keyframe's heading counts.
* ``block_index``: the block the foot must land on, at least ``foot_margin_m`` inside its
  edges; the foot's height is that block's top face at the designed foot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from psp_opt.errors import FileFormatError, InvalidParameterError, TerrainError
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain
from psp_opt.validation import finite, positive


@dataclass(frozen=True)
class Keyframe:
    """Desired apex state of one step (Def. 4).

    Attributes:
        apex_velocity_mps: sagittal CoM velocity at apex along the heading (m/s);
            negative walks backward, 0 brings the robot to a stop over the foot.
        apex_height_m: CoM height above the stance foot at apex (m): when the CoM passes
            over the foot along the heading. It sets ``omega = sqrt(g / h)``.
        heading_rad: walking direction (rad, about +z from +x).
        turnaround_offset_m: if set (> 0), the step turns the motion around: the CoM
            stops this far (m) before reaching the foot and reverses.
    """

    apex_velocity_mps: float
    apex_height_m: float
    heading_rad: float
    turnaround_offset_m: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "apex_velocity_mps", finite("apex_velocity_mps", self.apex_velocity_mps)
        )
        object.__setattr__(self, "apex_height_m", positive("apex_height_m", self.apex_height_m))
        object.__setattr__(self, "heading_rad", finite("heading_rad", self.heading_rad))
        if self.turnaround_offset_m is not None:
            object.__setattr__(
                self,
                "turnaround_offset_m",
                positive("turnaround_offset_m", self.turnaround_offset_m),
            )

    @property
    def is_stop(self) -> bool:
        """True for a stopping keyframe (apex velocity 0, no turnaround)."""
        return self.turnaround_offset_m is None and self.apex_velocity_mps == 0.0

    def orbital_energy(self, omega: float) -> float:
        """Sagittal orbital energy ``x'^2 - w^2 (x - x_f)^2`` of the keyed orbit ((m/s)^2)."""
        if self.turnaround_offset_m is not None:
            return -((omega * self.turnaround_offset_m) ** 2)
        return self.apex_velocity_mps**2


@dataclass(frozen=True)
class FootholdHint:
    """Nominal foothold of a step: a point on the path (m) and the block it must land on.

    Only the point's coordinate along the step's heading counts (module docstring)."""

    x_m: float
    y_m: float
    heading_rad: float
    block_index: int


def footholds_from_terrain(
    terrain: Terrain, n_steps: int, sequence: list[int] | None = None
) -> list[FootholdHint]:
    """One foothold hint per step, at the path point of each block.

    ``sequence`` lists the block index of every step (default ``0, 1, ..., n-1``; a
    terrain with a single block, like ``flat``, uses its path points instead).
    """
    path = terrain.path_W
    if path is None:
        path = np.array([(*np.mean(b.corners_W[:, :2], axis=0), 0.0) for b in terrain.blocks])
    if sequence is None:
        if len(path) < n_steps:
            raise TerrainError(
                f"the terrain has {len(path)} foothold places but {n_steps} steps were asked"
            )
        sequence = list(range(n_steps))
    hints = []
    for k, i in enumerate(sequence):
        if not 0 <= i < len(path):
            raise TerrainError(f"step {k}: path point {i} does not exist")
        x, y, th = (float(v) for v in path[i])
        bi = terrain.block_index_at(x, y) if terrain.path_W is None else terrain.path_block_index(i)
        if bi is None:
            raise TerrainError(f"step {k}: foothold ({x:.3f}, {y:.3f}) m is on no block")
        hints.append(FootholdHint(x, y, th, bi))
    return hints


def heuristic_keyframes(
    terrain: Terrain,
    hints: list[FootholdHint],
    speed_mps: float = 0.6,
    robot: RobotDescription = DEFAULT_ROBOT,
    stop_at_end: bool = True,
    backward: bool = False,
    height_gain_per_m: float = 0.8,
) -> list[Keyframe]:
    """Keyframes by the paper's heuristic (Example 2).

    The average apex speed is ``speed_mps``; each step's apex speed is scaled by
    ``1 - height_gain_per_m * dh`` (clipped to [0.6, 1.4]) where ``dh`` (m) is the
    height change onto that step's foothold, so the robot slows down stepping up
    and speeds up stepping down. Apex heights are the robot's nominal height; the
    heading follows the path. The last keyframe stops (apex velocity 0) when
    ``stop_at_end``.
    """
    speed = finite("speed_mps", speed_mps)
    if not 0.05 <= abs(speed) <= 2.0:
        raise InvalidParameterError(
            f"speed_mps must be within 0.05..2 m/s in magnitude, got {speed}"
        )
    sign = -1.0 if backward else 1.0
    z = [terrain.blocks[h.block_index].height_at(h.x_m, h.y_m) for h in hints]
    kfs = []
    for k, h in enumerate(hints):
        dh = 0.0 if k == 0 else z[k] - z[k - 1]
        scale = float(min(max(1.0 - height_gain_per_m * dh, 0.6), 1.4))  # np.clip's number
        v = sign * abs(speed) * scale
        if stop_at_end and k == len(hints) - 1 and k > 0:
            v = 0.0
        kfs.append(Keyframe(v, robot.apex_height_m, h.heading_rad))
    return kfs


def turnaround_scenario(
    terrain: Terrain,
    n_forward: int,
    n_backward: int,
    speed_mps: float = 0.5,
    robot: RobotDescription = DEFAULT_ROBOT,
    turn_offset_m: float = 0.12,
) -> tuple[list[FootholdHint], list[Keyframe]]:
    """Forward steps, a turnaround step (Remark 3), then backward steps retracing the path."""
    if n_forward < 1 or n_backward < 1:
        raise InvalidParameterError("a turnaround needs at least one forward and one backward step")
    seq = list(range(n_forward + 1)) + list(range(n_forward - 1, n_forward - 1 - n_backward, -1))
    if min(seq) < 0:
        raise InvalidParameterError("more backward steps than blocks behind the turnaround")
    hints = footholds_from_terrain(terrain, len(seq), seq)
    kfs = []
    for k, h in enumerate(hints):
        if k < n_forward:
            kfs.append(Keyframe(speed_mps, robot.apex_height_m, h.heading_rad))
        elif k == n_forward:
            kfs.append(Keyframe(0.0, robot.apex_height_m, h.heading_rad, turn_offset_m))
        else:
            v = -speed_mps if k < len(hints) - 1 else 0.0
            kfs.append(Keyframe(v, robot.apex_height_m, h.heading_rad))
    return hints, kfs


KEYFRAME_KEYS = ("apex_velocity", "apex_height", "heading", "turnaround_offset")
"""The keys of a keyframe in a keyframes file (any other is an error)."""


def keyframe_rows(path: str | Path) -> list[dict]:
    """The keyframe tables of a keyframes file, checked for unknown keys.

    The file is TOML (``.toml``: ``[[keyframes]]`` tables) or JSON (``.json``:
    ``{"keyframes": [...]}`` or a bare list), by its suffix; any other suffix, a top-level
    key other than ``keyframes`` or a keyframe key outside :data:`KEYFRAME_KEYS` is an
    error naming it.

    Raises:
        FileFormatError: one line naming the file and the problem.
    """
    from psp_opt.files import check_keys, read_input

    data = read_input(path, "keyframes file")
    if isinstance(data, dict):
        check_keys(data, ("keyframes",), f"keyframes file {str(path)!r}")
    rows = data.get("keyframes") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not rows:
        raise FileFormatError(f"keyframes file {str(path)!r} needs a non-empty 'keyframes' list")
    for i, r in enumerate(rows):
        if not isinstance(r, dict):
            raise FileFormatError(f"keyframe {i} must be a table/object, got {r!r:.80}")
        check_keys(r, KEYFRAME_KEYS, f"keyframes file {str(path)!r}, keyframe {i}")
    return rows


def load_keyframes(path: str | Path) -> list[Keyframe]:
    """Read keyframes from TOML (``[[keyframes]]`` tables) or JSON (``{"keyframes": [...]}``),
    strictly (:func:`keyframe_rows`: by suffix, unknown keys refused).

    Each entry: ``apex_velocity`` (m/s), ``apex_height`` (m), ``heading`` (rad), and
    optionally ``turnaround_offset`` (m).
    """
    rows = keyframe_rows(path)
    out = []
    for i, r in enumerate(rows):
        try:
            out.append(
                Keyframe(
                    r["apex_velocity"],
                    r.get("apex_height", DEFAULT_ROBOT.apex_height_m),
                    r.get("heading", 0.0),
                    r.get("turnaround_offset"),
                )
            )
        except KeyError as exc:
            raise FileFormatError(f"keyframe {i} lacks {exc.args[0]!r}") from exc
        except InvalidParameterError as exc:
            raise FileFormatError(f"keyframe {i}: {exc}") from exc
    return out
