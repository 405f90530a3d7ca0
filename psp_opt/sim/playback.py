"""Kinematic playback of a plan: the biped posed from the CoM and the feet at each sample.

No dynamics: at each plan sample the torso is placed (upright, yaw = heading) so that the whole
robot's CoM is at the plan's CoM, and each leg is solved in closed form
(:func:`~psp_opt.sim.initial_state.leg_ik`) to put its foot on its foothold (stance) or on its
swing trajectory (swing). The poses are recorded in meshcat and either saved as a
self-contained replay page whose camera follows the robot (:func:`playback` with
``record_html``) or served live on localhost until Ctrl-C (:func:`serve_playback`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.reference import SampledReference
from psp_opt.sim.swing import SwingTrajectory, swing_apex_z

SWING_CLEARANCE_M = 0.06
LIVE_REPETITIONS = 1_000_000
"""How often a live viewer's animation repeats (for as long as anyone watches)."""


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


def playback(
    plan,
    record_html: str | Path | None = None,
    meshcat=None,
    frame_period_s: float = 0.02,
    *,
    follow: bool = True,
    loop: bool = False,
):
    """Pose the biped along ``plan`` and record it; returns the CoM error (m) of the poses.

    Args:
        plan: a :class:`psp_opt.plan.Plan`.
        record_html: write a self-contained replay page here
            (:func:`~psp_opt.sim.meshcat_scene.write_replay`; a meshcat on a free port, which
            announces no URL, is created if ``meshcat`` is None).
        meshcat: draw into this meshcat instead (e.g. a live one,
            :func:`~psp_opt.sim.meshcat_scene.live_meshcat`). With neither, the robot is
            only posed (no drawing).
        frame_period_s: time between recorded frames (s).
        follow: the replay page's camera starts close to the robot and follows its torso
            (:func:`~psp_opt.sim.meshcat_scene.replay_html`); else it frames the whole walk.
        loop: the animation repeats (for a live viewer) instead of playing once.

    Returns:
        (N,) distance between the posed robot's CoM and the plan's CoM at each frame (m).
    """
    from pydrake.geometry import MeshcatAnimation, MeshcatVisualizer
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from psp_opt.sim.diagram import add_biped
    from psp_opt.sim.initial_state import pose_biped
    from psp_opt.sim.meshcat_scene import (
        FOLLOW_PATH,
        draw_reference,
        recording_meshcat,
        start_camera,
        write_replay,
    )
    from psp_opt.sim.plan_adapter import reference_from_plan
    from psp_opt.sim.terrain_geometry import register_terrain

    reference = reference_from_plan(plan)
    if meshcat is None and record_html is not None:
        meshcat = recording_meshcat()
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
        if loop:
            recording = meshcat.get_mutable_recording()
            recording.set_loop_mode(MeshcatAnimation.LoopMode.kLoopRepeat)
            recording.set_repetitions(LIVE_REPETITIONS)
        viz.PublishRecording()
        if record_html is not None:
            if follow:
                start_camera(meshcat, reference.sample(0.0).com_W)
            write_replay(meshcat, record_html, FOLLOW_PATH if follow else "")
    return np.array(errors)


def serve_playback(plan, port: int | None = None, frame_period_s: float = 0.02, out=None):
    """Replay ``plan`` in a live meshcat on localhost until Ctrl-C; returns the CoM errors.

    Prints one line with the viewer's URL (``http://localhost:PORT``) as soon as the replay
    is published, then serves it, the animation repeating, until the process gets SIGINT
    (Ctrl-C), which ends the serving normally.

    Args:
        plan: a :class:`psp_opt.plan.Plan`.
        port: the server's port (default: the first free one from 7000).
        frame_period_s: time between recorded frames (s).
        out: where the URL line goes (default: ``sys.stdout``).

    Returns:
        As :func:`playback`.
    """
    from psp_opt.sim.meshcat_scene import live_meshcat

    meshcat = live_meshcat(port)
    errors = playback(plan, meshcat=meshcat, frame_period_s=frame_period_s, loop=True)
    print(
        f"Meshcat replay of {errors.size} frames at {meshcat.web_url()} "
        "(open it in a browser; Ctrl-C stops the server)",
        file=out or sys.stdout,
        flush=True,
    )
    try:
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    return errors
