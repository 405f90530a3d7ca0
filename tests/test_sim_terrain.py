"""Terrain blocks become Drake geometry whose surface is where the Block says it is."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.sim.terrain_geometry import is_rectangle, register_terrain  # noqa: E402
from psp_opt.terrain.blocks import Block, Terrain, box_block  # noqa: E402


def _distance_queries(terrain, points):
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    ids = register_terrain(plant, terrain)
    plant.Finalize()
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(ctx))
    out = []
    for p in points:
        d = {r.id_G: r.distance for r in query.ComputeSignedDistanceToPoint(p, 10.0)}
        out.append([d[i] for i in ids])
    return np.array(out)


def test_tilted_box_and_convex_quad_surfaces():
    tilted = box_block((0.0, 0.0), 1.0, 0.6, 0.2, yaw_rad=0.3, pitch_slope=0.2)
    quad = Block(
        np.array([[2.0, -0.3, 0.1], [2.6, -0.4, 0.1], [2.5, 0.5, 0.1], [2.1, 0.3, 0.1]]),
        bottom_z_m=-0.5,
    )
    assert is_rectangle(tilted) and not is_rectangle(quad)
    terrain = Terrain((tilted, quad))
    pts = [np.array([0.1, 0.05, 0.0]), np.array([2.3, 0.0, 0.0])]
    for p in pts:
        p[2] = terrain.height_at(p[0], p[1]) + 0.05
    d = _distance_queries(terrain, pts)
    # 5 cm above each block, measured along the normal for the tilted face.
    assert d[0, 0] == pytest.approx(0.05 * tilted.normal_W[2], abs=1e-6)
    assert d[1, 1] == pytest.approx(0.05, abs=1e-6)
    # Inside the convex prism near its bottom: negative distance.
    d_in = _distance_queries(terrain, [np.array([2.3, 0.0, -0.45])])
    assert d_in[0, 1] == pytest.approx(-0.05, abs=1e-6)
