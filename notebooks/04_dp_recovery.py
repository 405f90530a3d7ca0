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
# # 04 Robust recovery by dynamic programming (Section IV, Table I, Figs. 5 and 2)
#
# The first-stage controller of Section IV-A minimises the finite-phase cost of Eq. (13)
# over the continuous controls `u = (omega, tau_y)`: the stage cost integrates
# `beta sigma^2 + Gamma_1 tau_y^2 + Gamma_2 (omega - omega_ref)^2` over each stage of the
# phase progression `zeta` (here the CoM position x) and the terminal cost is
# `alpha (x'(zeta_trans) - x'_des)^2`. The policy is solved once, offline, on the grid of
# Table I; the boundary layer of Eq. (14) blends it with the nominal controls inside the
# invariant bundle `B(epsilon)` to avoid chattering.

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np

from psp_opt.control import (
    build_policy,
    capturability_limits,
    compute_bundles,
    foot_replacement,
    sigma0_max,
    simulate_closed_loop,
    table_one_parameters,
)
from psp_opt.viz.bundles import plot_bundles
from psp_opt.viz.recovery import plot_recoveries

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks

# %% [markdown]
# ## Table I and the policy
#
# `table_one_parameters()` holds Table I; the mass (1 kg), the discount `eta = 1`, the
# half-width `epsilon` of `B(epsilon)` and the control grid are the package's documented
# choices, since the paper does not list them.

# %%
params = table_one_parameters()
for name in (
    "tau_ref",
    "tau_range",
    "omega_ref",
    "omega_range",
    "foot_m",
    "stage_start_m",
    "stage_stop_m",
    "stage_step_m",
    "state_min_mps",
    "state_max_mps",
    "state_step_mps",
    "apex_velocity_mps",
    "gamma1",
    "gamma2",
    "beta",
    "alpha",
    "mass_kg",
    "discount",
    "epsilon",
    "control_resolution",
):
    print(f"{name:20s} {getattr(params, name)}")
policy = build_policy(params)
print(
    f"policy: {policy.n_stages} stages x {len(policy.states_mps)} speeds, "
    f"solved in {policy.build_seconds:.3f} s"
)

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
for ax, table, name in (
    (axes[0], policy.tau, "tau_y* (N m)"),
    (axes[1], policy.omega, "omega* (1/s)"),
):
    mesh = ax.pcolormesh(
        policy.stages_m[:-1],
        policy.states_mps,
        np.where(policy.admissible, table, np.nan).T,
        shading="nearest",
        cmap="coolwarm",
    )
    ax.plot(
        policy.stages_m, params.nominal_speed(policy.stages_m), "k-", lw=1, label="planned orbit"
    )
    fig.colorbar(mesh, ax=ax, label=name)
    ax.set(xlabel="x (m)", ylabel="x' (m/s)", title=f"optimal {name.split()[0]}")
    ax.legend(loc="upper left", fontsize=8)
plt.show()

# %% [markdown]
# ## Recoveries from positive and negative impulses (Fig. 5)
#
# The disturbed initial state of Table I, `(1.1 m, 0.7 m/s)`, lies above the planned orbit
# (a positive impulse, `sigma > 0`); its mirror about the planned speed at 1.1 m is a
# negative impulse (`sigma < 0`). The closed loop evaluates the policy at the start of each
# stage and holds the controls over the stage (piecewise constant, panel c), propagating the
# pendulum exactly. Both runs end inside `B(epsilon)` at the transition. The sign rule of
# the Theorem is visible in the tables above: `tau_y* > 0` above the planned orbit (too
# fast), `tau_y* < 0` below it. For these small impulses the optimal policy applies the
# flywheel moment only over the first stages and then corrects with `omega`, i.e. with the
# ground reaction force.

# %%
x_dist, xd_dist = 1.1, 0.7
nominal = float(params.nominal_speed(x_dist))
dv = abs(xd_dist - nominal)
recoveries = [simulate_closed_loop(policy, x_dist, nominal + s * dv) for s in (1.0, -1.0)]
labels = [f"{s} impulse ({r.xdot_mps[0]:.3f} m/s)" for s, r in zip("+-", recoveries, strict=True)]
for lab, r in zip(labels, recoveries, strict=True):
    print(
        f"{lab}: sigma {r.sigma[0]:+.2e} -> {r.sigma[-1]:+.2e} (epsilon {r.epsilon:.0e}), "
        f"recovered {r.recovered}, enters B(eps) at x = {r.x_m[r.entry_index]:.2f} m"
    )
plot_recoveries(policy, recoveries, labels)

# %% [markdown]
# ### Chattering and the boundary layer (Eq. 14)
#
# Near the manifold the raw policy switches between neighbouring grid controls from stage
# to stage. Inside `|sigma| <= epsilon`, Eq. (14) instead blends the control at the instant
# of entry with the nominal one, `u = (|sigma| / epsilon) u_eps + (1 - |sigma| / epsilon)
# u_ref`. Compare the positive-impulse run with and without it: the total variation of the
# controls inside the bundle measures the chattering.

# %%
raw = simulate_closed_loop(policy, x_dist, nominal + dv, boundary_layer=False)
smooth = recoveries[0]
for name, r in (("with Eq. 14", smooth), ("raw policy", raw)):
    e = r.entry_index if r.entry_index is not None else len(r.omega)
    tv = np.abs(np.diff(r.omega[e:])).sum() + np.abs(np.diff(r.tau_nm[e:])).sum()
    print(f"{name:12s}: final sigma {r.sigma[-1]:+.2e}, control variation inside B(eps) {tv:.4f}")
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
for r, lab in ((smooth, "with the boundary layer (Eq. 14)"), (raw, "raw policy")):
    ax.step(r.x_m, np.append(r.omega, r.omega[-1]), where="post", label=lab)
ax.axvline(smooth.x_m[smooth.entry_index], color="tab:red", ls=":", label="enters B(eps)")
ax.set(
    xlim=(1.3, 1.5),
    xlabel="x (m)",
    ylabel="omega held over the stage (1/s)",
    title="positive impulse: controls near the transition",
)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## Bundles and the Theorem's tube radius (Fig. 2)
#
# `compute_bundles` evaluates, on the policy grid, the invariant bundle `B(epsilon)` (red)
# and the closed-loop recoverability bundle `R(epsilon, zeta_trans)` (blue): the states from
# which the controller reaches the transition inside `B(epsilon)`. The Theorem estimates `R`
# by a maximum tube radius: with at least `|tau_y^min|` of correcting moment all the way,
# `sigma_0 < sigma_0^max = epsilon + (sqrt(2)/2) mu (x_trans - x_0) |tau_y^min|`,
# `mu = 2 sqrt(2) v_apex^2 / (m g)` (light grey).

# %%
bundles = compute_bundles(policy)
tau_min = min(abs(t) for t in params.tau_range)
s0max = sigma0_max(
    bundles.stages_m,
    params.stage_stop_m,
    params.epsilon,
    params.apex_velocity_mps,
    tau_min,
    params.mass_kg,
    params.gravity_mps2,
)
sigma0_max_mismatch = float(np.max(np.abs(s0max - bundles.sigma0_max)))
outside = int((bundles.recoverable & ~bundles.estimate).sum())
print(
    f"sigma_0^max at x = {bundles.stages_m[0]} m: {s0max[0]:.4f} m^4/s^2 "
    f"(|Eq. - compute_bundles| = {sigma0_max_mismatch:.1e})"
)
print(
    f"{bundles.recoverable.sum()} recoverable grid states, {outside} of them outside the "
    f"Theorem's tube; {bundles.invariant.sum()} grid states in B(eps)"
)
plot_bundles(bundles, params.nominal_speed, title="Fig. 2: B(eps) and R(eps, x_trans)")

# %%
rec_sigma = np.where(bundles.recoverable, np.abs(bundles.sigma), 0.0).max(axis=1)
fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
ax.semilogy(bundles.stages_m, s0max, "k-", label="Theorem: sigma_0^max(x_0)")
ax.semilogy(
    bundles.stages_m,
    np.maximum(rec_sigma, params.epsilon),
    "C0.-",
    label="largest |sigma| recovered by the DP closed loop",
)
ax.axhline(params.epsilon, color="tab:red", ls=":", label="epsilon")
ax.set(
    xlabel="initial position x_0 (m)",
    ylabel="tube radius (m^4/s^2)",
    title="recoverability tube radius along the step",
)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## Beyond the bundle: foot re-placement (Section IV-B, Eq. 16)
#
# A late and larger push, here to 1.4 m/s at 1.4 m (Example 4), leaves
# `R(epsilon, zeta_trans)`: the policy cannot bring sigma back into `B(epsilon)` before the
# transition at 1.5 m. The second
# stage keeps the next apex velocity and moves the next foot instead (Eq. 16),
# `x_foot = x_trans + sqrt(x'_trans^2 - v_apex^2) / omega`, compared here with the foot the
# undisturbed plan reaches. The capturability limits bound what stepping can absorb.

# %%
big = simulate_closed_loop(policy, 1.4, 1.4)
x_t, xd_t = float(big.x_m[-1]), float(big.xdot_mps[-1])
planned_foot = foot_replacement(x_t, params.desired_terminal_speed, 0.6, params.omega_ref)
new_foot = foot_replacement(x_t, xd_t, 0.6, params.omega_ref)
print(f"recovered by the DP alone: {big.recovered} (final sigma {big.sigma[-1]:.2e})")
print(
    f"transition ({x_t:.2f} m, {xd_t:.3f} m/s): next foot {planned_foot:.3f} m -> "
    f"{new_foot:.3f} m (Eq. 16)"
)
v_cap = capturability_limits(params.omega_ref, 0.7, 0.4, 3)
print(
    "largest CoM speed over the foot capturable in 0..3 steps (m/s):", [round(v, 3) for v in v_cap]
)
