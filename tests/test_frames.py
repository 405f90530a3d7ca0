"""The heading frame: an orthonormal, right-handed frame whose rotation is the z rotation."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from psp_opt.model.frames import (
    heading_components,
    heading_frame,
    heading_frame_3d,
    heading_frames,
    rotation_2d,
    rotation_z,
)


@pytest.mark.parametrize("theta", [0.0, 0.3, -2.1, math.pi, 5.0])
def test_heading_frame_is_the_z_rotation(theta):
    e, n = heading_frame(theta)
    R = Rotation.from_euler("z", theta).as_matrix()
    np.testing.assert_allclose(rotation_z(theta), R, atol=1e-15)
    np.testing.assert_allclose(e, R[:2, 0], atol=1e-15)
    np.testing.assert_allclose(n, R[:2, 1], atol=1e-15)
    # e points along the heading, n to its left (right-handed), both unit
    assert math.atan2(e[1], e[0]) == pytest.approx(math.remainder(theta, 2 * math.pi))
    assert e[0] * n[1] - e[1] * n[0] == pytest.approx(1.0)
    # R_WH maps heading coordinates (s, l) to world and its transpose back
    s_l = np.array([0.7, -0.2])
    xy = rotation_2d(theta) @ s_l
    np.testing.assert_allclose(xy, s_l[0] * e + s_l[1] * n, atol=1e-15)
    np.testing.assert_allclose(rotation_2d(theta).T @ xy, s_l, atol=1e-15)


def test_heading_frames_vectorises_heading_frame():
    th = np.array([0.0, 0.4, -1.3, 3.0])
    e, n = heading_frames(th)
    assert e.shape == n.shape == (4, 2)
    for k, t in enumerate(th):
        ek, nk = heading_frame(t)
        np.testing.assert_allclose(e[k], ek, atol=1e-15)
        np.testing.assert_allclose(n[k], nk, atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 0.3, -2.1, math.pi, 5.0])
def test_heading_frame_3d_is_the_z_rotations_first_two_columns(theta):
    e3, n3 = heading_frame_3d(theta)
    R = Rotation.from_euler("z", theta).as_matrix()
    np.testing.assert_allclose(e3, R[:, 0], atol=1e-15)
    np.testing.assert_allclose(n3, R[:, 1], atol=1e-15)
    assert e3[2] == n3[2] == 0.0


def test_heading_components_are_the_frames_numbers():
    for theta in np.linspace(-7.0, 7.0, 101):
        c, s = heading_components(theta)
        e, n = heading_frame(theta)
        assert (c, s) == (e[0], e[1]) and (-s, c) == (n[0], n[1])
        assert isinstance(c, float) and isinstance(s, float)
