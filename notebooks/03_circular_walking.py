# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 Circular walking over random rough ground (Example 3, Fig. 7)
#
# Steering: 25 steps along a circle of radius 3 m over level blocks whose heights are a
# random walk kept inside [-0.24, 0.3] m (Fig. 7). The heading `theta` of each keyframe
# (Def. 4) follows the circle; every step is planned in its heading frame and mapped to the
# world frame. Then backward walking and a forward-to-backward turnaround, obtained only by
# planning the proper sequence of apex states (Remark 3).

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

from psp_opt.planning import footholds_from_terrain, plan_walk, turnaround_scenario
from psp_opt.terrain.generators import make_terrain
from psp_opt.viz import (
    plot_com_accelerations,
    plot_forces,
    plot_phase_portraits,
    plot_terrain_3d,
    plot_top_view,
)
from psp_opt.viz.plan_plots import friction_cone_angles_deg, local_heading_series

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks

# %%
terrain = make_terrain("circular", 25, seed=0)
plan = plan_walk(terrain, 25, speed_mps=0.6)
z = np.array([b.corners_W[:, 2].mean() for b in terrain.blocks])
turned = np.degrees(plan.steps[-1].heading_rad - plan.steps[0].heading_rad)
print(
    f"{len(plan.steps)} steps in {plan.duration_s:.2f} s, heading turned by {turned:.0f} deg, "
    f"terrain heights in [{z.min():+.2f}, {z.max():+.2f}] m"
)
plot_terrain_3d(plan)

# %% [markdown]
# ## Top view (Fig. 7a)
#
# The CoM trajectory and the footholds over the terrain heights.

# %%
plot_top_view(plan)

# %% [markdown]
# ## Leg forces and the friction cone (Fig. 7b-c)
#
# Each leg's ground reaction force in the local (heading) frame of its step: sagittal,
# lateral and vertical. Thanks to the multi-contact phases (shaded) the forces change
# smoothly at step transitions. The bottom panel is the angle of each force from the
# contact normal, which stays inside the 45 degree friction cone (mu = 1).

# %%
angles = friction_cone_angles_deg(plan)
max_friction_angle_deg = float(max(np.nanmax(a) for a in angles.values()))
cone_deg = float(np.degrees(np.arctan(plan.robot.friction_coefficient)))
print(f"largest force angle {max_friction_angle_deg:.1f} deg < friction cone {cone_deg:.0f} deg")
plot_forces(plan)

# %% [markdown]
# ## CoM accelerations (Fig. 7d-e)
#
# Sagittal and lateral CoM accelerations in the heading frame: continuous across the
# transitions, since each quintic multi-contact phase matches position, velocity and
# acceleration at both ends (Remark 2).

# %%
acc = plan.samples.com_acceleration_W
dt = float(np.median(np.diff(plan.samples.t_s)))
print(
    f"largest change of the CoM acceleration between {dt * 1e3:.0f} ms samples: "
    f"{np.max(np.abs(np.diff(acc, axis=0))):.3f} m/s^2"
)
plot_com_accelerations(plan)

# %% [markdown]
# ## Backward walking (Remark 3)
#
# The same circular terrain walked backwards: the footholds revisit the blocks in reverse
# order (`footholds_from_terrain` with a block sequence) and the keyframes have negative
# apex velocities (`backward=True`). The heading stays the forward direction of the path,
# so the sagittal velocities of the phase portrait are negative.

# %%
n_back = 12
back_hints = footholds_from_terrain(terrain, n_back, list(range(n_back - 1, -1, -1)))
backward_plan = plan_walk(terrain, hints=back_hints, backward=True, speed_mps=0.5)
print(
    f"backward: {len(backward_plan.steps)} steps in {backward_plan.duration_s:.2f} s, "
    f"apex velocities {[round(s.apex_velocity_mps, 2) for s in backward_plan.steps[:4]]} ..."
)
plot_phase_portraits(backward_plan)

# %% [markdown]
# ## Forward-to-backward turnaround (Remark 3)
#
# Six steps forward, one turnaround step whose keyframe has no apex (the CoM stops short of
# its foot and comes back, negative orbital energy), then five steps backward over the
# blocks just visited (`turnaround_scenario`). The sagittal velocity along the heading
# changes sign during the turnaround step.

# %%
hints, keyframes = turnaround_scenario(terrain, 6, 5)
turn_plan = plan_walk(terrain, hints=hints, keyframes=keyframes)
heading = local_heading_series(turn_plan)
v = turn_plan.samples.com_velocity_W
v_sagittal = v[:, 0] * np.cos(heading) + v[:, 1] * np.sin(heading)
turn = next(s for s in turn_plan.steps if s.turnaround)
print(
    f"turnaround at step {turn.index}; sagittal velocity from {v_sagittal.max():+.2f} "
    f"to {v_sagittal.min():+.2f} m/s"
)
fig, ax = plt.subplots(figsize=(9, 3.2), layout="constrained")
ax.plot(turn_plan.samples.t_s, v_sagittal, "k-")
ax.axvspan(
    turn.touchdown_time_s,
    turn.liftoff_time_s,
    color="tab:orange",
    alpha=0.2,
    label=f"turnaround step {turn.index} in contact",
)
ax.axhline(0.0, color="0.5", lw=0.8)
ax.set(xlabel="t (s)", ylabel="sagittal CoM velocity (m/s)", title="forward-to-backward turnaround")
ax.legend(fontsize=8)
plt.show()

# %%
plot_phase_portraits(turn_plan)
