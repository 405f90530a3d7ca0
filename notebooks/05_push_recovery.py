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
# # 05 Push recovery along a plan: Examples 4 and 5 (Figs. 8 and 9)
#
# Paper: Section IV and Examples 4 and 5. The robust hybrid automaton runs in closed loop
# along a whole plan on the reduced-order model (the 3D prismatic pendulum with a flywheel,
# one stance foot at a time):
#
# * **first stage**: every step gets a sagittal DP policy (and a lateral one after the
#   lateral turnaround) with the boundary layer of Eq. (14), looked up every 2 ms;
# * **second stage**: when the policy's exact prediction says the state will not be inside
#   `B(epsilon)` at the transition (it left the recoverability bundle `R`), a recovery
#   horizon re-plans the next three footholds *and* their touchdown times on the terrain's
#   blocks, within the robot's limits (leg lengths, step length and width, swing time,
#   friction cones), so that the walk is back on the planned orbit three steps later
#   (`psp_opt.control.stepping`; Eq. (16) of the paper is its one-step special case and the
#   fallback when no horizon is admissible).
#
# `simulate_plan_closed_loop(plan, [Disturbance(...)])` applies velocity impulses (here
# at mid-stance of step 2, the third step, as in Example 5) and returns the run as a `Plan`
# next to the nominal one. Three pushes on the same plan: a small one the DP absorbs, a
# large sagittal one that needs a re-placed foot (Fig. 8), and a lateral one (Fig. 9). A
# bisection over the push size ends with a small robustness table.

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

from psp_opt import make_terrain, plan_walk
from psp_opt.control.closed_loop import (
    Disturbance,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.control.robustness import (
    RobustnessRow,
    capturability_reference,
    largest_recoverable_push,
)
from psp_opt.viz.push import plot_lateral_push, plot_push, plot_robustness, plot_sagittal_push

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks
PUSH_STEP = 2  # mid-stance of the third step
plan = plan_walk(make_terrain("flat", 8, seed=0), 8, speed_mps=0.6)
nominal_feet = np.array([st.foot_W for st in plan.steps])
print(
    f"{len(plan.steps)} steps over {plan.duration_s:.2f} s, apex velocity at the pushed step "
    f"{plan.steps[PUSH_STEP].apex_velocity_mps:.2f} m/s"
)


def foot_changes(result):
    """(sagittal, lateral) foot moves of a run w.r.t. the plan, per step (m)."""
    d = np.array([st.foot_W for st in result.plan.steps]) - nominal_feet[: len(result.plan.steps)]
    th = np.array([st.heading_rad for st in result.plan.steps])
    sag = d[:, 0] * np.cos(th) + d[:, 1] * np.sin(th)
    lat = -d[:, 0] * np.sin(th) + d[:, 1] * np.cos(th)
    return sag, lat


def print_events(result):
    for ev in result.events:
        extra = ""
        if ev["kind"] == "outside_R":
            extra = f"sigma {ev['sigma']:+.4f}"
        elif ev["kind"] in ("recovery", "replanned"):
            feet = np.round(np.array(ev["footholds"])[:, :2], 3).tolist()
            extra = f"footholds {feet}, switches at {np.round(ev['switch_times'], 3).tolist()} s"
        elif "foot_before" not in ev:
            extra = ", ".join(f"{k} {v}" for k, v in ev.items() if k not in ("t", "step", "kind"))
        else:
            before, after = np.array(ev["foot_before"]), np.array(ev["foot_after"])
            extra = f"foot {np.round(before[:2], 3)} -> {np.round(after[:2], 3)} m"
            if ev["binding"]:
                extra += f" (binding: {', '.join(ev['binding'])})"
        print(f"  t = {ev['t']:.3f} s, step {ev['step']}: {ev['kind']:12s} {extra}")


# %% [markdown]
# ## A small push: the DP alone
#
# A forward push of 0.03 m/s at mid-stance makes `sigma > 0` (faster than planned). It is
# inside `R`, so the first stage brings sigma back into `B(epsilon)` before the transition
# with the flywheel moment and omega; the second stage is never asked for and no foot moves
# along the heading. (The lateral rule may still trim a later foot by a few centimetres:
# the push shifts the timing and so the lateral drift; that is normal walking, not a
# re-placement.)

# %%
small = simulate_plan_closed_loop(plan, [Disturbance(0.03, "sagittal", step=PUSH_STEP)])
small_sag, small_lat = foot_changes(small)
small_sigma = float(small.sigma_at_transitions[PUSH_STEP])
print(
    f"sigma at the pushed step's transition {small_sigma:+.2e} (epsilon {small.epsilon:.0e}); "
    f"re-placed steps {small.replaced_steps}"
)
print(
    f"largest foot move along the heading {np.abs(small_sag).max():.1e} m, "
    f"across it {np.abs(small_lat).max():.3f} m"
)
print_events(small)
plot_push(small)

# %% [markdown]
# ## Example 4: a large sagittal push and a recovery horizon (Fig. 8)
#
# A push of 0.5 m/s is too large: the prediction leaves `B(epsilon)` at the transition
# (event `outside_R`), so the horizon re-plans the next steps (event `recovery`, re-solved
# at each touchdown: `replanned`). The faster CoM is caught by stepping sooner than planned
# and a little further; Eq. (16) would only move the foot, at the planned time. Three steps
# later the walk is back on the planned orbit. In
# panel (a) the dashed curves are the original phase portrait and the solid ones the
# re-planned one (hollow triangles: planned feet, red: re-placed). The run ends at the
# final stop with the CoM almost over the last foot and almost at rest.

# %%
big = simulate_plan_closed_loop(plan, [Disturbance(0.5, "sagittal", step=PUSH_STEP)])
big_sag, big_lat = foot_changes(big)
end_p = big.plan.samples.com_W[-1]
end_v = big.plan.samples.com_velocity_W[-1]
big_final_speed = float(np.linalg.norm(end_v[:2]))
big_final_distance = float(np.linalg.norm(end_p[:2] - big.plan.steps[-1].foot_W[:2]))
print(f"re-placed steps {big.replaced_steps}; events:")
print_events(big)
print("sagittal foot moves (m):", np.round(big_sag, 3))
print(
    f"final stop: CoM {big_final_distance:.3f} m from the last foot at {big_final_speed:.3f} m/s "
    f"(walking at {plan.steps[PUSH_STEP].apex_velocity_mps:.2f} m/s); "
    f"largest flywheel moment {big.max_flywheel_torque_nm:.1f} N m"
)
for w in big.plan.warnings:
    print("warning:", w)
plot_sagittal_push(big)

# %% [markdown]
# ### The run as continuous pieces
#
# The samples hold both sides of the velocity jump (1e-9 s apart). `split_at_disturbances`
# cuts the psp-plan/1 document there, so that each piece is a continuous run a checker of
# smooth motion can take.

# %%
pieces = split_at_disturbances(big.to_dict())
for i, piece in enumerate(pieces):
    t = np.asarray(piece["samples"]["t"])
    v = np.asarray(piece["samples"]["com_velocity"])
    print(
        f"piece {i}: t = {t[0]:.3f} .. {t[-1]:.3f} s, {t.size} samples, largest velocity change "
        f"between samples {np.abs(np.diff(v, axis=0)).max():.4f} m/s"
    )
v_before = np.asarray(pieces[0]["samples"]["com_velocity"][-1])
jump = np.asarray(pieces[1]["samples"]["com_velocity"][0]) - v_before
print("velocity jump across the cut (m/s):", np.round(jump, 3))

# %% [markdown]
# ## Example 5: a lateral push (Fig. 9)
#
# A lateral push of 0.25 m/s at the same instant makes the CoM drift sideways with a
# velocity jump. The lateral rule re-plans the lateral foot placements: the feet move
# across the heading, within the step-width limits, while the sagittal footholds stay.
# The walk goes on along a path shifted sideways (the re-planned gait does not steer back
# to the original line); the lateral velocity swings are larger than planned over the next
# steps and shrink towards the final stop.

# %%
lateral = simulate_plan_closed_loop(plan, [Disturbance(0.25, "lateral", step=PUSH_STEP)])
lateral_sag, lateral_lat = foot_changes(lateral)
print("lateral foot moves (m): ", np.round(lateral_lat, 3))
print("sagittal foot moves (m):", np.round(lateral_sag, 3))
print_events(lateral)
plot_lateral_push(lateral)

# %% [markdown]
# ## How large a push? (robustness table)
#
# `largest_recoverable_push` bisects the push size over the closed loop: *first stage only*
# (no re-placement asked for, sigma inside `B(epsilon)` at the pushed step's transition and
# the next foot unchanged) and *with re-placement* (the run finishes within the limits).
# `capturability_reference` gives the N-step capturability limit (Koolen et al., N = 3,
# same step-length / width limits) and the planned speed it is compared with. Four
# bisection iterations keep this fast, so the values are lower bounds with resolution
# `dv_max / 16` (0.01 m/s for the first stage, 0.125 m/s with re-placement). Laterally the
# DP alone absorbs only about 0.01 m/s: beyond that the lateral rule moves the next foot.
#
# The capturability limit is the speed from which the robot can *stop* within N steps; the
# sagittal closed loop keeps walking and re-places its feet, so the sagittal ratio (above 1)
# is not a like-for-like comparison; the lateral one is.

# %%
rows = []
for direction in ("sagittal", "lateral"):
    first = largest_recoverable_push(
        plan, direction, PUSH_STEP, replacement=False, dv_max=0.16, iterations=4
    )
    replaced = largest_recoverable_push(
        plan, direction, PUSH_STEP, replacement=True, dv_max=2.0, iterations=4
    )
    v_cap, offset = capturability_reference(plan, direction, PUSH_STEP)
    rows.append(RobustnessRow("flat", direction, first, replaced, v_cap, offset))
print(f"{'direction':10s} {'DP only':>8s} {'re-place':>9s} {'capture':>8s} {'ratio':>6s}  (m/s)")
for r in rows:
    print(
        f"{r.direction:10s} {r.dv_first_stage:8.3f} {r.dv_replacement:9.3f} "
        f"{r.capturability - r.speed_offset:8.3f} {r.ratio:6.2f}"
    )
plot_robustness(rows)
