"""Terrain blocks, generators and files."""

import json
import math

import numpy as np
import pytest

from psp_opt.errors import FileFormatError, InvalidParameterError, TerrainError
from psp_opt.terrain.blocks import Block, box_block, load_terrain
from psp_opt.terrain.generators import TERRAIN_KINDS, make_terrain


def test_tilted_box_plane_and_normal():
    b = box_block((1.0, 2.0), 0.4, 1.0, 0.3, yaw_rad=0.5, pitch_slope=math.tan(math.radians(10)))
    a, bb, c = b.plane
    for corner in b.corners_W:
        assert abs(a * corner[0] + bb * corner[1] + c - corner[2]) < 1e-12
    n = b.normal_W
    assert abs(np.linalg.norm(n) - 1) < 1e-12 and n[2] > 0
    assert abs(math.degrees(math.acos(n[2])) - 10.0) < 1e-9
    assert b.contains(1.0, 2.0, margin_m=0.19) and not b.contains(1.0, 2.0, margin_m=0.21)


def test_nonconvex_or_clockwise_face_rejected():
    c = np.array([[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], dtype=float)  # clockwise
    with pytest.raises(TerrainError, match="counter-clockwise"):
        Block(c)


@pytest.mark.parametrize("kind", TERRAIN_KINDS)
def test_generators_are_seeded_and_have_a_block_under_every_hint(kind):
    a = make_terrain(kind, 25, 7)
    b = make_terrain(kind, 25, 7)
    assert a.to_dict() == b.to_dict()
    for x, y, _ in a.path_W:
        assert a.block_index_at(x, y) is not None


@pytest.mark.parametrize("kind", ["convex", "concave", "inclined"])
def test_fig6_height_changes(kind):
    for seed in range(10):
        t = make_terrain(kind, 25, seed)
        z = np.array([t.height_at(x, y) for x, y, _ in t.path_W])
        dh = np.abs(np.diff(z))
        assert np.all((dh >= 0.1 - 1e-12) & (dh <= 0.3 + 1e-12))
        if kind == "convex":
            assert np.all(np.diff(z)[:12] > 0) and np.all(np.diff(z)[12:] < 0)
        if kind == "inclined":
            tilts = [math.degrees(math.acos(b.normal_W[2])) for b in t.blocks[1:]]
            np.testing.assert_allclose(tilts, 10.0, atol=1e-9)


def test_circular_heights_within_fig7_range():
    for seed in range(10):
        t = make_terrain("circular", 25, seed)
        z = np.array([t.height_at(x, y) for x, y, _ in t.path_W])
        assert z.min() >= -0.24 - 1e-12 and z.max() <= 0.3 + 1e-12
        assert np.ptp(t.path_W[:, 2]) > math.radians(90)  # it really turns


def test_terrain_files_roundtrip(tmp_path):
    t = make_terrain("inclined", 5, 3)
    pj = tmp_path / "t.json"
    pj.write_text(json.dumps(t.to_dict()))
    t2 = load_terrain(pj)
    for b1, b2 in zip(t.blocks, t2.blocks, strict=True):
        np.testing.assert_allclose(b1.corners_W, b2.corners_W)
    pt = tmp_path / "t.toml"
    pt.write_text(
        "[[blocks]]\ncorners = [[0, -0.5, 0], [0.4, -0.5, 0], [0.4, 0.5, 0], [0, 0.5, 0]]\n"
    )
    t3 = load_terrain(pt)
    assert t3.height_at(0.2, 0.0) == 0.0
    with pytest.raises(TerrainError, match="no block"):
        t3.height_at(2.0, 0.0)


def test_bad_terrain_input():
    with pytest.raises(InvalidParameterError, match="unknown terrain kind 'moon'"):
        make_terrain("moon", 5, 0)
    with pytest.raises(InvalidParameterError, match="positive integer"):
        make_terrain("flat", 0, 0)
    with pytest.raises(FileFormatError, match="not found"):
        load_terrain("/nonexistent/terrain.toml")


def test_malformed_terrain_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"blocks": [{"corners": [[0, 0, 0]]}]}')
    with pytest.raises(FileFormatError, match="4 \\[x, y, z\\] triples"):
        load_terrain(p)
    p.write_text("{not json")
    with pytest.raises(FileFormatError, match="malformed"):
        load_terrain(p)


def test_path_block_index_is_block_index_at_of_the_path_points():
    for kind in TERRAIN_KINDS:
        terrain = make_terrain(kind, 12, 1)
        got = [terrain.path_block_index(i) for i in range(len(terrain.path_W))]
        want = [terrain.block_index_at(float(x), float(y)) for x, y, _ in terrain.path_W]
        assert got == want, kind
        assert [terrain.path_block_index(i) for i in range(len(got))] == want, kind  # remembered
        assert any(i is not None for i in got), kind
