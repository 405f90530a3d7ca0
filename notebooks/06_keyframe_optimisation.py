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
# # 06 Keyframe optimisation vs the heuristic planner
#
# The paper picks the keyframes (apex velocities and heights), the CoM surfaces and the
# footholds by hand-tuned rules, as `plan_walk` does. `psp_opt.optim.keyframe_nlp` replaces
# these rules with one small nonlinear programme over all steps (CasADi + IPOPT), written
# with the pendulum's closed forms: the orbits of consecutive steps must intersect
# (position and velocity) at each transition, on the same CoM height; feet stay on their
# blocks; legs, friction cones, step length and width, swing time, swing clearance and the
# vertical-velocity jump at each switch are constrained. The objective asks for the mean
# apex speed goal, smooth apex velocities and heights, CoM surfaces that follow the
# terrain (Remark 1), footholds near the path, and, with `robustness_weight` (default 5), a
# large push-recovery margin by foot re-placement: for a push at mid-stance of each step
# `k = 1..N-2`, forward, backward, inward or outward (in the next foot's frame), the largest
# velocity push (m/s) that moving the next foothold absorbs, in the linear inverted
# pendulum's capture-point model, `dv = w (rho e^{-w tau} + r (1 - e^{-w tau}))`: `rho` is the
# room the next foot has in the push direction (to the edges of its block facing the push,
# beyond the foot margin, and to the step-length and step-width limits), `tau` the time from
# the push to the switch onto the re-placed foot (its earliest landing after the minimum
# swing time, so swing-time slack counts) and `r` the flywheel's pivot shift at 0.6 of
# `tau_max / (m g)`. The objective rewards the smallest of these margins over all steps and
# directions and their mean (`psp_opt.optim.keyframe.robustness`; leg lengths, friction
# cones and the later recovery steps are left out of this surrogate). It replaced the
# Theorem's flywheel-only bundle radius `sigma_0^max` (the push the flywheel alone absorbs,
# 0-0.06 m/s), which rewarded only the DP's share of a recovery while re-placement does most
# of the work; the NLP still reports `sigma_0^max` per transition.
#
# The NLP is warm-started from the heuristic plan, and its solution goes through the same
# `plan_from_steps` and checks as the planner's. At the end, a direct-collocation baseline
# (the whole sagittal trajectory as decision variables, TOWR-like) solves the same problem
# on the same terrain for a solve-time comparison.

# %%
# %matplotlib inline
import time

import matplotlib.pyplot as plt
import numpy as np

from psp_opt import make_terrain, plan_walk
from psp_opt.optim.collocation import solve_collocation
from psp_opt.optim.keyframe.room import PUSH_DIRECTIONS
from psp_opt.optim.keyframe_nlp import (
    DEFAULT_NLP_OPTIONS,
    design_from_plan,
    get_nlp,
    optimize_plan,
    optimize_plan_details,
    recoverability_sigma,
)
from psp_opt.planning import check_plan_limits, footholds_from_terrain
from psp_opt.viz.plan_plots import plot_plan_summary

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks

# %% [markdown]
# ## Heuristic plan and optimised plan on a rough terrain
#
# A convex terrain of 10 blocks (seed 1). `optimize_plan_details` returns the plan and what
# the optimiser did: the warm-start (heuristic) design and its objective, the last IPOPT
# solve and the number of re-solves with tightened margins. The first call also builds the
# NLP (cached per number of steps, robot and options; terrain, path and weights are
# parameters).

# %%
N_STEPS = 10
terrain = make_terrain("convex", N_STEPS, seed=1)
t0 = time.perf_counter()
heuristic = plan_walk(terrain, N_STEPS, speed_mps=0.6)
heuristic_seconds = time.perf_counter() - t0
t0 = time.perf_counter()
result = optimize_plan_details(terrain, N_STEPS, speed_mps=0.6)
optimise_seconds = time.perf_counter() - t0
optimised = result.plan
summary = optimised.extra["optimizer"]
print(f"heuristic plan_walk: {heuristic_seconds * 1e3:.0f} ms")
print(
    f"keyframe NLP: {summary['n_variables']} variables, {summary['n_constraints']} constraints, "
    f"built in {summary['build_seconds'] * 1e3:.0f} ms"
)
print(
    f"IPOPT {summary['status']} in {summary['iterations']} iterations, "
    f"{summary['solve_seconds'] * 1e3:.0f} ms (whole call {optimise_seconds * 1e3:.0f} ms, "
    f"{summary['tightenings']} tightenings)"
)
print(
    f"objective {summary['objective']:.4f}, warm start ({summary['warm_start']}) "
    f"{summary['warm_start_objective']:.4f}"
)
check_plan_limits(heuristic)
check_plan_limits(optimised)
print("both plans pass check_plan_limits (legs, friction cones, flywheel moment)")
for name, p in (("heuristic", heuristic), ("optimised", optimised)):
    m = p.margins()
    print(
        f"{name:9s}: {p.duration_s:.2f} s, flywheel <= {m['max_flywheel_torque_nm']:.2f} N m, "
        f"friction angle <= {m['max_friction_angle_deg']:.1f} deg, legs "
        f"{m['leg_length_min_m']:.3f}..{m['leg_length_max_m']:.3f} m"
    )

# %% [markdown]
# ## Keyframes and re-placement margins per step
#
# Apex velocities and apex heights (CoM surface height above each foot) of both plans, and
# the robustness term the optimiser maximises: the push (m/s) that re-placing foot `k+1`
# absorbs for a push at mid-stance of step `k`, per direction, as the NLP computes it
# (`KeyframeNlp.robustness_margins(design, data)`, the smooth minimum over each direction's
# limits), evaluated on each plan's design with the same problem data. The table and the
# third panel show the smallest over the four directions per step; the summary lines give
# each direction's smallest over the steps. The speed goal is on the *mean* apex speed; the
# robustness term (default weight 5) lifts the smallest margin above the heuristic plan's,
# which `robustness_weight=0` does not. Objective values with different weights are not
# comparable (the term is a reward). The Theorem's `sigma_0^max` before each transition is
# printed last as a diagnostic only: the optimiser no longer maximises it.

# %%
warm = result.warm_start
no_robustness = optimize_plan(terrain, N_STEPS, speed_mps=0.6, robustness_weight=0.0)
hints = list(footholds_from_terrain(terrain, N_STEPS))
nlp = get_nlp(N_STEPS)
data = nlp.problem_data(terrain, hints, speed_mps=0.6)


def replacement_margins(plan):
    # (N-2, 4) push (m/s) re-placing foot k+1 absorbs, steps k = 1..N-2, per direction
    return nlp.robustness_margins(design_from_plan(plan, hints), data)


plans = {
    "heuristic": heuristic,
    "optimised": optimised,
    "optimised, robustness_weight=0": no_robustness,
}
margins = {name: replacement_margins(p) for name, p in plans.items()}
margin_heuristic = margins["heuristic"].min(axis=1)
margin_optimised = margins["optimised"].min(axis=1)
margin_no_robustness = margins["optimised, robustness_weight=0"].min(axis=1)
v_h = np.array([st.apex_velocity_mps for st in heuristic.steps])
v_o = np.array([st.apex_velocity_mps for st in optimised.steps])
h_h = np.array([st.apex_height_m for st in heuristic.steps])
h_o = np.array([st.apex_height_m for st in optimised.steps])
print("step  v_apex heur/opt (m/s)  h_apex heur/opt (m)  re-placement margin heur/opt/w=0 (m/s)")
for k in range(N_STEPS):
    if 1 <= k <= N_STEPS - 2:
        i = k - 1
        weakest = PUSH_DIRECTIONS[int(np.argmin(margins["optimised"][i]))]
        mar = (
            f"{margin_heuristic[i]:.3f} / {margin_optimised[i]:.3f} / "
            f"{margin_no_robustness[i]:.3f}  (opt: {weakest})"
        )
    else:
        mar = "(no re-placed next foot)" if k == 0 else "(stop)"
    print(f"{k:4d}  {v_h[k]:8.3f} / {v_o[k]:.3f}     {h_h[k]:7.3f} / {h_o[k]:.3f}      {mar}")
print(f"{'re-placement margin (m/s)':30s}    min   mean  " + "  ".join(PUSH_DIRECTIONS))
for name, m in margins.items():
    smallest = m.min(axis=0)  # per direction, over the steps
    per_direction = "  ".join(
        f"{x:>{len(d)}.3f}" for d, x in zip(PUSH_DIRECTIONS, smallest, strict=True)
    )
    print(f"{name:30s}: {m.min():.3f}  {m.min(axis=1).mean():.3f}  {per_direction}")

# diagnostic only (the old robustness term, no longer maximised): the Theorem's sigma_0^max
sigma_heuristic = recoverability_sigma(
    warm.apex_velocity_mps[:-1],
    warm.transition_after_m,
    heuristic.robot,
    DEFAULT_NLP_OPTIONS.sigma_epsilon,
)
sigma_optimised = np.array(summary["recoverability_sigma_max"])
sigma_no_robustness = np.array(no_robustness.extra["optimizer"]["recoverability_sigma_max"])
for name, s in (
    ("heuristic", sigma_heuristic),
    ("optimised", sigma_optimised),
    ("optimised, robustness_weight=0", sigma_no_robustness),
):
    print(f"diagnostic sigma_0^max {name:30s}: min {s.min():.4f}, mean {s.mean():.4f} m^4/s^2")

steps = np.arange(N_STEPS)
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained")
axes[0].plot(steps, v_h, "o--", label="heuristic (plan_walk)")
axes[0].plot(steps, v_o, "s-", label="optimised")
axes[0].axhline(0.6, color="0.6", lw=0.8, ls=":", label="speed goal")
axes[0].set(xlabel="step", ylabel="apex velocity (m/s)", title="apex velocities")
axes[1].plot(steps, h_h, "o--", label="heuristic")
axes[1].plot(steps, h_o, "s-", label="optimised")
axes[1].set(xlabel="step", ylabel="apex height above the foot (m)", title="apex heights")
pushed = steps[1:-1]
axes[2].plot(pushed, margin_heuristic, "o--", label="heuristic")
axes[2].plot(pushed, margin_optimised, "s-", label="optimised")
axes[2].plot(pushed, margin_no_robustness, "^:", label="optimised, robustness_weight=0")
axes[2].set(
    xlabel="push at mid-stance of step",
    ylabel="push absorbed by re-placement (m/s)",
    title="robustness (smallest over directions)",
    ylim=(0.0, 0.56),
)
for ax in axes:
    ax.legend(fontsize=8, loc="upper center" if ax is axes[2] else "best")
plt.show()

# %% [markdown]
# ## The optimised plan
#
# The package's summary figure: 3D terrain and top view, phase portraits, leg forces with
# their friction-cone angles, and CoM accelerations.

# %%
plot_plan_summary(optimised, title="optimised keyframes, convex terrain, 10 steps")

# %% [markdown]
# ## Direct-collocation baseline
#
# `solve_collocation` poses the same model, terrain, limits and objective as a trapezoidal
# direct collocation (10 intervals per step, free step durations), warm-started from the
# same heuristic design, except the robustness term: it keeps the earlier flywheel-only one.
# So both are compared with `robustness_weight=0` (the keyframe NLP's solve above with
# weight 0). Only its outcome and solve time are compared; it is not turned into a plan.
# Both are solved in tens to hundreds of milliseconds, so their ratio depends
# on the machine and its load (`bench/bench_optim.py` takes medians over many terrains).

# %%
hints = footholds_from_terrain(terrain, N_STEPS)
t0 = time.perf_counter()
collocation = solve_collocation(terrain, hints, warm, speed_mps=0.6, robustness_weight=0.0)
collocation_seconds = time.perf_counter() - t0
print(
    f"collocation: IPOPT {collocation.status} in {collocation.iterations} iterations, "
    f"{collocation.solve_seconds * 1e3:.0f} ms (with the build {collocation_seconds * 1e3:.0f} "
    f"ms), objective {collocation.objective:.4f}, largest defect {collocation.max_defect:.1e}"
)
summary_0 = no_robustness.extra["optimizer"]
print(
    f"keyframe NLP (weight 0): {summary_0['solve_seconds'] * 1e3:.0f} ms, objective "
    f"{summary_0['objective']:.4f}; collocation / keyframe solve time "
    f"= {collocation.solve_seconds / summary_0['solve_seconds']:.1f}"
)
v_0 = np.array([st.apex_velocity_mps for st in no_robustness.steps])
dv = np.abs(collocation.apex_velocity_mps - v_0).max()
print(f"largest apex-velocity difference between the two solutions: {dv:.3f} m/s")
