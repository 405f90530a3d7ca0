"""What the meshcat scene shows besides the robot: the reference path, footholds, camera."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from psp_opt.planning.automaton import Stance
from psp_opt.sim.reference import SampledReference


def draw_reference(meshcat, reference: SampledReference, prefix: str = "/reference") -> None:
    """Draw the reference CoM path (line) and the planned footholds (spheres) in meshcat."""
    from pydrake.geometry import Rgba, Sphere

    meshcat.SetLine(f"{prefix}/com", np.asarray(reference.com_W).T, 2.0, Rgba(0.1, 0.7, 0.2, 1))
    for k, iv in enumerate(reference.intervals):
        path = f"{prefix}/footholds/{k}"
        color = Rgba(0.9, 0.2, 0.2, 0.8) if iv.foot == Stance.RIGHT else Rgba(0.2, 0.2, 0.9, 0.8)
        meshcat.SetObject(path, Sphere(0.025), color)
        meshcat.SetTransform(path, RigidTransform(np.asarray(iv.foothold_W, float)))
    frame_camera(meshcat, np.asarray(reference.com_W))


def frame_camera(meshcat, points_W: np.ndarray) -> None:
    """Point meshcat's camera at the middle of ``points_W`` (N, 3) from behind-left, above.

    The camera sits back far enough to see the whole path (the pose is part of the scene, so
    StaticHtml replays open framed too).
    """
    lo, hi = points_W.min(axis=0), points_W.max(axis=0)
    target = 0.5 * (lo + hi)
    target[2] = lo[2] - 0.5
    span = max(float(np.max(hi[:2] - lo[:2])), 2.0)
    camera = target + np.array([-0.35 * span, -0.9 * span, 0.6 * span])
    meshcat.SetCameraPose(camera, target)
