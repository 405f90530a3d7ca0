"""Register a :class:`~psp_opt.terrain.blocks.Terrain` as collision + visual geometry in a plant.

A block whose top face is a rectangle becomes a (possibly tilted) ``Box`` whose top face is
exactly the block's top face and which reaches down to ``bottom_z_m``. Any other convex
quadrilateral becomes a ``Convex`` prism (top face + its vertical projection onto
``bottom_z_m``) from generated OBJ text, passed in memory (``InMemoryMesh``) so that no temporary
file has to outlive the call. Every block gets the robot's Coulomb friction coefficient.
"""

from __future__ import annotations

import numpy as np

from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Block, Terrain

RECTANGLE_TOL_M = 1e-6
"""Tolerance (m) on the diagonals and edge orthogonality for a face to count as a rectangle."""

TERRAIN_RGBA = (0.55, 0.5, 0.45, 1.0)


def is_rectangle(block: Block) -> bool:
    """True if the block's top face is a rectangle (in 3D, possibly tilted)."""
    c = block.corners_W
    e0, e1, e2, e3 = c[1] - c[0], c[2] - c[1], c[3] - c[2], c[0] - c[3]
    parallelogram = np.linalg.norm(e0 + e2) < RECTANGLE_TOL_M and np.linalg.norm(e1 + e3) < (
        RECTANGLE_TOL_M
    )
    return bool(parallelogram and abs(e0 @ e1) < RECTANGLE_TOL_M * max(1.0, np.linalg.norm(e0)))


def block_box_pose(block: Block) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Box for a rectangular block: ``(R_WB (3,3), p_WBo (3,), size (3,))`` in m.

    Box x runs along the first edge, z along the top face's upward normal; the box's top face
    coincides with the block's top face and its depth reaches the block's lowest bottom point.
    """
    c = block.corners_W
    ex = c[1] - c[0]
    length = float(np.linalg.norm(ex))
    ex = ex / length
    ez = block.normal_W
    ey = np.cross(ez, ex)
    width = float(np.linalg.norm(c[2] - c[1]))
    top_center = c.mean(axis=0)
    # Depth such that the box reaches bottom_z_m below its lowest top corner.
    depth = float(c[:, 2].min() - block.bottom_z_m) / max(ez[2], 1e-6)
    depth = max(depth, 1e-3)
    R_WB = np.column_stack([ex, ey, ez])
    p_WBo = top_center - 0.5 * depth * ez
    return R_WB, p_WBo, np.array([length, width, depth])


def block_prism_obj(block: Block) -> str:
    """OBJ text of the block as a prism: top face, vertical sides, flat bottom at ``bottom_z_m``."""
    top = block.corners_W
    bottom = top.copy()
    bottom[:, 2] = block.bottom_z_m
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.vstack([top, bottom])]
    lines += ["f 1 2 3 4", "f 8 7 6 5"]
    for i in range(4):
        j = (i + 1) % 4
        lines.append(f"f {i + 1} {i + 5} {j + 5} {j + 1}")
    return "\n".join(lines) + "\n"


def register_terrain(plant, terrain: Terrain, robot: RobotDescription = DEFAULT_ROBOT) -> list:
    """Weld every block of ``terrain`` to the world of ``plant`` (before ``Finalize``).

    Args:
        plant: a ``MultibodyPlant`` registered with a ``SceneGraph``.
        terrain: the blocks.
        robot: gives ``friction_coefficient`` (static = dynamic).

    Returns:
        The collision ``GeometryId`` of each block, in block order.
    """
    from pydrake.common import MemoryFile
    from pydrake.geometry import Box, Convex, InMemoryMesh
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import CoulombFriction

    mu = robot.friction_coefficient
    friction = CoulombFriction(mu, mu)
    world = plant.world_body()
    ids = []
    for i, block in enumerate(terrain.blocks):
        name = f"terrain_block_{i}"
        if is_rectangle(block):
            R_WB, p_WBo, size = block_box_pose(block)
            X_WG = RigidTransform(RotationMatrix(R_WB), p_WBo)
            shape = Box(*size)
        else:
            X_WG = RigidTransform()
            mesh = InMemoryMesh(mesh_file=MemoryFile(block_prism_obj(block), ".obj", name))
            shape = Convex(mesh)
        ids.append(plant.RegisterCollisionGeometry(world, X_WG, shape, name, friction))
        rgba = np.array(TERRAIN_RGBA)
        rgba[:3] *= 0.85 + 0.15 * (i % 2)
        plant.RegisterVisualGeometry(world, X_WG, shape, name + "_visual", rgba)
    return ids
