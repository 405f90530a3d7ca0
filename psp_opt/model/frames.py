"""Heading frames: the sagittal and lateral directions of a walking heading, and its rotation.

A step walks along the heading ``theta`` (rad, from the world x axis, counter-clockwise). Its
heading frame H has the sagittal unit vector ``e = (cos theta, sin theta)`` and the lateral
(leftward) unit vector ``n = (-sin theta, cos theta)``; ``R_WH = [e n]`` maps heading-frame
coordinates ``(s, l)`` to world ``(x, y)``, and its transpose maps back.
"""

from __future__ import annotations

import math

import numpy as np


def heading_components(heading_rad: float) -> tuple[float, float]:
    """``(cos, sin)`` of a heading (rad): the components of ``e``; ``n`` is ``(-sin, cos)``.

    For scalar code in hot loops; :func:`heading_frame` gives the same numbers as arrays.
    """
    return math.cos(heading_rad), math.sin(heading_rad)


def heading_frame(heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e, n)``: sagittal and lateral (left) unit vectors (2,) of a heading (rad)."""
    c, s = heading_components(heading_rad)
    return np.array([c, s]), np.array([-s, c])


def heading_frame_3d(heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`heading_frame` in 3D: ``(e, n)`` (3,) each, horizontal (z component 0)."""
    e, n = heading_frame(heading_rad)
    return np.array([e[0], e[1], 0.0]), np.array([n[0], n[1], 0.0])


def heading_frames(headings_rad) -> tuple[np.ndarray, np.ndarray]:
    """:func:`heading_frame` of N headings (rad): ``e`` and ``n``, each (N, 2)."""
    th = np.asarray(headings_rad, dtype=float)
    c, s = np.cos(th), np.sin(th)
    return np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)


def rotation_2d(heading_rad: float) -> np.ndarray:
    """``R_WH`` (2, 2), columns ``e`` and ``n``: heading-frame ``(s, l)`` to world ``(x, y)``."""
    e, n = heading_frame(heading_rad)
    return np.column_stack([e, n])


def rotation_z(heading_rad: float) -> np.ndarray:
    """``R_WH`` (3, 3): the rotation about the world z axis by the heading (rad)."""
    R = np.eye(3)
    R[:2, :2] = rotation_2d(heading_rad)
    return R
