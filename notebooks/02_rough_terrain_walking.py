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
# # 02 Dynamic walking over rough terrain (Example 2, Fig. 6)
#
# Three terrains with random but known height changes (paper Fig. 6a-c): convex steps (a
# hill), concave steps (a valley) and inclined steps (every block tilted by 10 degrees).
# The height change between consecutive blocks is drawn from
# `Delta h ~ Uniform{(-0.3, -0.1) U (0.1, 0.3)} m` (Example 2); the exact generator rules
# are documented in `psp_opt.terrain.generators`. For each terrain the planner runs the
# hybrid automaton (Def. 3) for 25 steps: heuristic keyframes (Def. 4) with an average apex
# velocity of 0.6 m/s, piecewise linear CoM surfaces that follow the terrain (Remark 1),
# closed-form step transitions (Def. 5) and quintic multi-contact phases (Remark 2).

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from psp_opt.viz import plot_phase_portraits, plot_terrain_3d

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks

# %%
N_STEPS, SEED = 25, 0
plans = {
    kind: plan_walk(make_terrain(kind, N_STEPS, seed=SEED), N_STEPS, speed_mps=0.6)
    for kind in ("convex", "concave", "inclined")
}
for kind, plan in plans.items():
    mg = plan.margins()
    print(
        f"{kind:9s} {len(plan.steps)} steps, {plan.duration_s:5.2f} s, "
        f"max friction angle {mg['max_friction_angle_deg']:4.1f} deg, "
        f"max flywheel moment {mg['max_flywheel_torque_nm']:4.1f} N m, "
        f"legs {mg['leg_length_min_m']:.2f}-{mg['leg_length_max_m']:.2f} m"
    )

# %% [markdown]
# ## 3D views (Fig. 6a-c)
#
# Terrain blocks coloured by height, the CoM path, the footholds and the CoM at every
# instantaneous switch (with thin legs to both feet).

# %%
plot_terrain_3d(plans["convex"])

# %%
plot_terrain_3d(plans["concave"])

# %%
plot_terrain_3d(plans["inclined"])

# %% [markdown]
# ## Phase portraits (Fig. 6d)
#
# Each figure shows the sagittal portrait (left) and the lateral one (right, the paper's
# Fig. 6d), one curve per step in its heading frame, relative to its foot; grey lines are
# isolines of the sagittal manifold of Eq. (12) and of the lateral manifold (Eq. 7 through
# the lateral apex), thick parts are the multi-contact phases. The lateral curves stay on
# one quasi-limit cycle over the 25 steps although the terrain is not periodic.

# %%
plot_phase_portraits(plans["convex"])

# %%
plot_phase_portraits(plans["concave"])

# %%
plot_phase_portraits(plans["inclined"])

# %% [markdown]
# ## Height changes over 100 steps (Fig. 6e)
#
# The distribution of the randomly generated height changes `Delta h_k` between consecutive
# blocks of a 100-step inclined terrain: two uniform bands `0.1 <= |Delta h| <= 0.3` m.

# %%
terrain_100 = make_terrain("inclined", 100, seed=SEED)
heights_100 = np.array([terrain_100.height_at(x, y) for x, y, _ in terrain_100.path_W])
dh_100 = np.diff(heights_100)
print(
    f"{dh_100.size} height changes, |dh| in [{np.abs(dh_100).min():.3f}, "
    f"{np.abs(dh_100).max():.3f}] m, {np.mean(dh_100 > 0):.0%} upward"
)
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
ax.hist(dh_100, bins=np.arange(-0.3, 0.3001, 0.025), color="tab:brown", edgecolor="k")
ax.axvspan(-0.1, 0.1, color="0.9", zorder=0, label="excluded band |dh| < 0.1 m")
ax.set(
    xlabel="height change between consecutive steps (m)",
    ylabel="number of steps",
    title="Fig. 6e: height changes over 100 steps of random terrain",
)
ax.legend(fontsize=8)
plt.show()
