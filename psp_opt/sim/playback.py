"""Kinematic playback of a plan: the biped posed from the CoM and the feet at each sample.

No dynamics: at each plan sample the torso is placed (upright, yaw = heading) so that the whole
robot's CoM is at the plan's CoM, and each leg is solved in closed form
(:func:`~psp_opt.sim.simulate.leg_ik`) to put its foot on its foothold (stance) or on its swing
trajectory (swing). The poses are recorded in meshcat and can be saved as a StaticHtml page.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.swing import SwingTrajectory, swing_apex_z

SWING_CLEARANCE_M = 0.06


def foot_centers_at(reference: SampledReference, t_s: float, terrain=None) -> dict:
    """Foot-sphere centre (3,) of each foot at ``t_s`` (m) from the contact schedule."""
    out = {}
    for foot in SIDES:
        ivs = reference.intervals_of(foot)
        prev = reference.initial_foot_W(foot) + np.array([0.0, 0.0, FOOT_RADIUS_M])
        t_prev = 0.0
        pos = None
        for iv in ivs:
            center = np.asarray(iv.foothold_W) + FOOT_RADIUS_M * np.asarray(iv.normal_W)
            if iv.touchdown_time_s <= t_s < iv.liftoff_time_s:
                pos = center
                break
            if t_s < iv.touchdown_time_s:
                if iv.touchdown_time_s > t_prev:
                    apex = swing_apex_z(terrain, prev, center, SWING_CLEARANCE_M, FOOT_RADIUS_M)
                    traj = SwingTrajectory(prev, center, t_prev, iv.touchdown_time_s, apex, 0.0)
                    pos = traj.evaluate(t_s)[0]
                else:
                    pos = center
                break
            prev, t_prev = center, iv.liftoff_time_s
        out[foot] = prev if pos is None else pos
    return out


def playback(plan, record_html: str | Path | None = None, meshcat=None, frame_period_s=0.02):
    """Pose the biped along ``plan`` and record it; returns the CoM error (m) of the poses.

    Args:
        plan: a :class:`psp_opt.plan.Plan`.
        record_html: write a StaticHtml replay here (a meshcat on a free port is created).
        meshcat: draw into this meshcat instead.
        frame_period_s: time between recorded frames (s).

    Returns:
        (N,) distance between the posed robot's CoM and the plan's CoM at each frame (m).
    """
    from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from psp_opt.sim.plan_adapter import reference_from_plan
    from psp_opt.sim.simulate import add_biped, draw_reference, pose_biped
    from psp_opt.sim.terrain_geometry import register_terrain

    reference = reference_from_plan(plan)
    if meshcat is None and record_html is not None:
        params = MeshcatParams()
        params.port = 0
        meshcat = Meshcat(params)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3), builder)
    add_biped(plant, plan.robot)
    register_terrain(plant, plan.terrain, plan.robot)
    plant.Finalize()
    viz = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat) if meshcat else None
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(context)
    if viz is not None:
        draw_reference(meshcat, reference)
        viz.StartRecording(False)
    errors = []
    for t in np.arange(0.0, plan.duration_s + 1e-9, frame_period_s):
        ref = reference.sample(t)
        feet = foot_centers_at(reference, t, plan.terrain)
        pose_biped(plant, plant_ctx, ref.com_W, ref.heading_rad, feet, plan.robot)
        errors.append(np.linalg.norm(plant.CalcCenterOfMassPositionInWorld(plant_ctx) - ref.com_W))
        context.SetTime(t)
        diagram.ForcedPublish(context)
    if viz is not None:
        viz.StopRecording()
        viz.PublishRecording()
        if record_html is not None:
            Path(record_html).write_text(meshcat.StaticHtml())
    return np.array(errors)
