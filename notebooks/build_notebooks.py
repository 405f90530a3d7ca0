"""Write the example notebooks of psp-opt (nbformat v4 JSON, outputs empty).

Each notebook is a list of ``(kind, source)`` cells, ``kind`` being ``"md"`` or ``"code"``.
The notebooks are thin: they import :mod:`psp_opt` and draw its figures; the method lives
in the package. Regenerate them after editing this file::

    .venv/bin/python notebooks/build_notebooks.py [output_dir]

Only the standard library is used (``json``), so neither nbformat nor Jupyter is needed;
``tests/test_notebooks.py`` executes every code cell and checks that the committed
notebooks equal what this script writes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

SETUP = """\
%matplotlib inline
import matplotlib.pyplot as plt
import numpy as np
"""

# --------------------------------------------------------------------------------------
# 01: the pendulum and its manifolds
# --------------------------------------------------------------------------------------

NB01 = [
    (
        "md",
        """\
# 01 The prismatic inverted pendulum and its phase-space manifolds

Paper: Zhao, Fernandez and Sentis, *Robust Phase-Space Planning for Agile Legged
Locomotion over Various Terrain Topologies*, Section II and Section III-D.

This notebook checks the closed-form solution of the prismatic inverted pendulum (PIPM,
Eqs. 8-10) against a numerical integration of the full dynamics of Eq. (4), draws the
orbital energy and the manifold sigma of Eq. (12) as isolines of the sagittal phase plane,
explains the sign of sigma (faster or slower than planned), and shows that a constant
flywheel moment `tau_y` acts as a shifted pivot.""",
    ),
    (
        "code",
        SETUP
        + """\
from scipy.integrate import solve_ivp

from psp_opt.model import (
    CoMSurface,
    orbital_energy,
    pendulum_acceleration,
    propagate_1d,
    sigma_apex,
    sigma_general,
)
from psp_opt.robot import DEFAULT_ROBOT
""",
    ),
    (
        "md",
        """\
## Eq. (4) on a sloped CoM surface, closed form vs `solve_ivp`

The CoM moves on the plane `z = a x + b y + c` (Eq. 1, here rising 10 % along x) above a
point foot at the origin. With `h = a x_f + b y_f + c - z_f` the phase-space asymptotic
slope is `omega = sqrt(g / h)` (Eq. 5), and with no flywheel moment each horizontal axis
obeys `x'' = omega^2 (x - x_f)`, whose solution is Eqs. (9)-(10):
`x - x_f = (x_0 - x_f) cosh(omega t) + x_0' sinh(omega t) / omega`.

`pendulum_acceleration` evaluates the right-hand side of Eq. (4) from the moment balance
(Eq. 3); `propagate_1d` is the closed form. We integrate the former with a tight
tolerance and compare.""",
    ),
    (
        "code",
        """\
robot = DEFAULT_ROBOT
m, g = robot.mass_kg, robot.gravity_mps2
surface = CoMSurface(a=0.1, b=0.0, c=1.0)
foot = np.zeros(3)
omega = surface.omega(foot, g)
x0, xd0, y0, yd0 = -0.2, 0.75, 0.1, -0.2  # sagittal and lateral initial state (m, m/s)
t = np.linspace(0.0, 0.6, 121)


def eq4(t, s, tau=(0.0, 0.0, 0.0)):
    x, y, xd, yd = s
    acc = pendulum_acceleration([x, y, surface.height(x, y)], foot, surface, tau, m, g)
    return [xd, yd, acc[0], acc[1]]


num = solve_ivp(
    eq4, (t[0], t[-1]), [x0, y0, xd0, yd0], t_eval=t, method="DOP853", rtol=1e-12, atol=1e-12
)
sag = propagate_1d(x0, xd0, foot[0], omega, t)
lat = propagate_1d(y0, yd0, foot[1], omega, t)
closed = np.vstack([sag.position, lat.position, sag.velocity, lat.velocity])
max_error = float(np.max(np.abs(num.y - closed)))
print(f"h = {surface.apex_height(foot):.3f} m, omega = {omega:.4f} 1/s")
print(f"max |closed form - solve_ivp| over x, y, x', y' = {max_error:.2e}")
""",
    ),
    (
        "code",
        """\
fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
ax_a.plot(sag.position, sag.velocity, "C0-", label="sagittal, closed form (Eqs. 9-10)")
ax_a.plot(num.y[0, ::8], num.y[2, ::8], "C0o", mfc="none", label="sagittal, solve_ivp")
ax_a.plot(lat.position, lat.velocity, "C1-", label="lateral, closed form")
ax_a.plot(num.y[1, ::8], num.y[3, ::8], "C1s", mfc="none", label="lateral, solve_ivp")
ax_a.set(
    xlabel="position relative to the foot (m)",
    ylabel="velocity (m/s)",
    title="PIPM phase portraits",
)
ax_a.legend(fontsize=8)
ax_b.semilogy(t[1:], np.abs(num.y - closed).max(axis=0)[1:])
ax_b.set(xlabel="t (s)", ylabel="max abs difference", title="closed form vs integration")
fig
""",
    ),
    (
        "md",
        """\
## Orbital energy and the manifold sigma (Eqs. 7 and 12)

Along an unforced step the orbital energy `E = x'^2 - omega^2 (x - x_f)^2` is conserved,
so the orbits are the hyperbolas `E = const`. The planned orbit of a step with apex
velocity `v_apex` (here 0.6 m/s, Table I) is `E = v_apex^2`, and Eq. (12) measures the
distance to it: `sigma = (v_apex^2 / omega^2)(E - v_apex^2)`. Eq. (7), through a general
reference state, reduces to Eq. (12) when the reference is the apex `(x_f, v_apex)`.

Sign (Section IV-A): for forward walking `sigma > 0` lies above the planned orbit, the
CoM is **faster** than planned and needs `tau_y > 0` to slow down; `sigma < 0` is
**slower** than planned.""",
    ),
    (
        "code",
        """\
v_apex = 0.6
X, V = np.meshgrid(np.linspace(-0.5, 0.5, 201), np.linspace(0.0, 1.6, 161))
S = sigma_apex(X, V, 0.0, omega, v_apex)
eq7_minus_eq12 = float(np.max(np.abs(sigma_general(X, V, 0.0, v_apex, 0.0, omega) - S)))
energy_drift = float(np.ptp(orbital_energy(sag.position, sag.velocity, foot[0], omega)))
print(f"max |Eq. 7 (apex reference) - Eq. 12| = {eq7_minus_eq12:.1e}")
print(f"orbital energy drift along the closed-form orbit = {energy_drift:.1e} (m/s)^2")

fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
levels = np.linspace(-0.03, 0.03, 13)
cs = ax.contour(X, V, S, levels=levels, cmap="coolwarm", linewidths=0.8)
ax.clabel(cs, fmt="%.3f", fontsize=7)
ax.contour(X, V, S, levels=[0.0], colors="k", linewidths=2.0)
ax.contourf(X, V, np.sign(S), levels=[-1.5, 0.0, 1.5], colors=["tab:blue", "tab:red"], alpha=0.08)
ax.plot(sag.position, sag.velocity, "C2-", lw=2, label="orbit of the first cell")
ax.text(0.0, 1.35, "sigma > 0: faster than planned", ha="center", color="tab:red")
ax.text(0.0, 0.25, "sigma < 0: slower than planned", ha="center", color="tab:blue")
ax.set(
    xlabel="x - x_foot (m)",
    ylabel="x' (m/s)",
    title=f"isolines of sigma (Eq. 12, m^4/s^2), v_apex = {v_apex} m/s; black: sigma = 0",
)
ax.legend(loc="lower right", fontsize=8)
fig
""",
    ),
    (
        "md",
        """\
## A constant flywheel moment is a shifted pivot

With a flywheel moment `tau_y` the sagittal row of Eq. (4) reads
`x'' = omega^2 (x - x_f) - omega^2 tau_y / (m g) = omega^2 (x - (x_f + tau_y / (m g)))`:
a constant moment moves the pivot by `tau_y / (m g)` (10 cm for the 30 kg robot at its
30 N m limit), so the closed form holds with the shifted pivot. Along such an orbit the
manifold of the unforced plan changes at the rate used in the proof of the Theorem,
`d sigma / dx = -2 v_apex^2 tau_y / (m g)`: a positive `tau_y` lowers sigma (slows the
CoM down; at +30 N m the CoM stops short of the shifted pivot), a negative one raises it.""",
    ),
    (
        "code",
        """\
xs0 = -0.3
xds0 = float(np.sqrt(v_apex**2 + (omega * xs0) ** 2))  # start on the planned orbit
fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
pivot_error, slope_error = 0.0, 0.0
for tau_y, color in ((-30.0, "C3"), (0.0, "k"), (30.0, "C0")):
    sol = solve_ivp(
        eq4,
        (0.0, 0.45),
        [xs0, 0.0, xds0, 0.0],
        t_eval=np.linspace(0, 0.45, 91),
        args=((0.0, tau_y, 0.0),),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    )
    pivot = foot[0] + tau_y / (m * g)
    cf = propagate_1d(xs0, xds0, pivot, omega, sol.t)
    pivot_error = max(pivot_error, float(np.max(np.abs(sol.y[0] - cf.position))))
    sig = sigma_apex(cf.position, cf.velocity, foot[0], omega, v_apex)
    slope = -2.0 * v_apex**2 * tau_y / (m * g)
    slope_error = max(slope_error, float(np.max(np.abs(sig - slope * (cf.position - xs0)))))
    label = f"tau_y = {tau_y:+.0f} N m, pivot at {pivot:+.3f} m"
    ax_a.plot(cf.position, cf.velocity, color=color, label=label)
    ax_a.plot(sol.y[0, ::10], sol.y[2, ::10], "o", color=color, mfc="none")
    ax_b.plot(cf.position, sig, color=color, label=label)
ax_a.set(
    xlabel="x - x_foot (m)",
    ylabel="x' (m/s)",
    title="lines: shifted-pivot closed form; circles: Eq. (4) integrated",
)
ax_b.set(
    xlabel="x - x_foot (m)", ylabel="sigma (m^4/s^2)", title="sigma of the unforced plan (Eq. 12)"
)
ax_a.legend(fontsize=8)
ax_b.legend(fontsize=8)
print(f"max |shifted-pivot closed form - solve_ivp| = {pivot_error:.2e} m")
print(f"max |sigma - linear law of the Theorem| = {slope_error:.2e} m^4/s^2")
fig
""",
    ),
]

# --------------------------------------------------------------------------------------
# 02: rough terrain walking (Example 2, Fig. 6)
# --------------------------------------------------------------------------------------

NB02 = [
    (
        "md",
        """\
# 02 Dynamic walking over rough terrain (Example 2, Fig. 6)

Three terrains with random but known height changes (paper Fig. 6a-c): convex steps (a
hill), concave steps (a valley) and inclined steps (every block tilted by 10 degrees).
The height change between consecutive blocks is drawn from
`Delta h ~ Uniform{(-0.3, -0.1) U (0.1, 0.3)} m` (Example 2); the exact generator rules
are documented in `psp_opt.terrain.generators`. For each terrain the planner runs the
hybrid automaton (Def. 3) for 25 steps: heuristic keyframes (Def. 4) with an average apex
velocity of 0.6 m/s, piecewise linear CoM surfaces that follow the terrain (Remark 1),
closed-form step transitions (Def. 5) and quintic multi-contact phases (Remark 2).""",
    ),
    (
        "code",
        SETUP
        + """
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from psp_opt.viz import plot_phase_portraits, plot_terrain_3d
""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
## 3D views (Fig. 6a-c)

Terrain blocks coloured by height, the CoM path, the footholds and the CoM at every
instantaneous switch (with thin legs to both feet).""",
    ),
    ("code", 'plot_terrain_3d(plans["convex"])\n'),
    ("code", 'plot_terrain_3d(plans["concave"])\n'),
    ("code", 'plot_terrain_3d(plans["inclined"])\n'),
    (
        "md",
        """\
## Phase portraits (Fig. 6d)

Each figure shows the sagittal portrait (left) and the lateral one (right, the paper's
Fig. 6d), one curve per step in its heading frame, relative to its foot; grey lines are
isolines of the sagittal manifold of Eq. (12) and of the lateral manifold (Eq. 7 through
the lateral apex), thick parts are the multi-contact phases. The lateral curves stay on
one quasi-limit cycle over the 25 steps although the terrain is not periodic.""",
    ),
    ("code", 'plot_phase_portraits(plans["convex"])\n'),
    ("code", 'plot_phase_portraits(plans["concave"])\n'),
    ("code", 'plot_phase_portraits(plans["inclined"])\n'),
    (
        "md",
        """\
## Height changes over 100 steps (Fig. 6e)

The distribution of the randomly generated height changes `Delta h_k` between consecutive
blocks of a 100-step inclined terrain: two uniform bands `0.1 <= |Delta h| <= 0.3` m.""",
    ),
    (
        "code",
        """\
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
fig
""",
    ),
]

# --------------------------------------------------------------------------------------
# 03: circular walking (Example 3, Fig. 7), backward walking, turnaround (Remark 3)
# --------------------------------------------------------------------------------------

NB03 = [
    (
        "md",
        """\
# 03 Circular walking over random rough ground (Example 3, Fig. 7)

Steering: 25 steps along a circle of radius 3 m over level blocks whose heights are a
random walk kept inside [-0.24, 0.3] m (Fig. 7). The heading `theta` of each keyframe
(Def. 4) follows the circle; every step is planned in its heading frame and mapped to the
world frame. Then backward walking and a forward-to-backward turnaround, obtained only by
planning the proper sequence of apex states (Remark 3).""",
    ),
    (
        "code",
        SETUP
        + """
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
""",
    ),
    (
        "code",
        """\
terrain = make_terrain("circular", 25, seed=0)
plan = plan_walk(terrain, 25, speed_mps=0.6)
z = np.array([b.corners_W[:, 2].mean() for b in terrain.blocks])
turned = np.degrees(plan.steps[-1].heading_rad - plan.steps[0].heading_rad)
print(
    f"{len(plan.steps)} steps in {plan.duration_s:.2f} s, heading turned by {turned:.0f} deg, "
    f"terrain heights in [{z.min():+.2f}, {z.max():+.2f}] m"
)
plot_terrain_3d(plan)
""",
    ),
    (
        "md",
        """\
## Top view (Fig. 7a)

The CoM trajectory and the footholds over the terrain heights.""",
    ),
    ("code", "plot_top_view(plan)\n"),
    (
        "md",
        """\
## Leg forces and the friction cone (Fig. 7b-c)

Each leg's ground reaction force in the local (heading) frame of its step: sagittal,
lateral and vertical. Thanks to the multi-contact phases (shaded) the forces change
smoothly at step transitions. The bottom panel is the angle of each force from the
contact normal, which stays inside the 45 degree friction cone (mu = 1).""",
    ),
    (
        "code",
        """\
angles = friction_cone_angles_deg(plan)
max_friction_angle_deg = float(max(np.nanmax(a) for a in angles.values()))
cone_deg = float(np.degrees(np.arctan(plan.robot.friction_coefficient)))
print(f"largest force angle {max_friction_angle_deg:.1f} deg < friction cone {cone_deg:.0f} deg")
plot_forces(plan)
""",
    ),
    (
        "md",
        """\
## CoM accelerations (Fig. 7d-e)

Sagittal and lateral CoM accelerations in the heading frame: continuous across the
transitions, since each quintic multi-contact phase matches position, velocity and
acceleration at both ends (Remark 2).""",
    ),
    (
        "code",
        """\
acc = plan.samples.com_acceleration_W
dt = float(np.median(np.diff(plan.samples.t_s)))
print(
    f"largest change of the CoM acceleration between {dt * 1e3:.0f} ms samples: "
    f"{np.max(np.abs(np.diff(acc, axis=0))):.3f} m/s^2"
)
plot_com_accelerations(plan)
""",
    ),
    (
        "md",
        """\
## Backward walking (Remark 3)

The same circular terrain walked backwards: the footholds revisit the blocks in reverse
order (`footholds_from_terrain` with a block sequence) and the keyframes have negative
apex velocities (`backward=True`). The heading stays the forward direction of the path,
so the sagittal velocities of the phase portrait are negative.""",
    ),
    (
        "code",
        """\
n_back = 12
back_hints = footholds_from_terrain(terrain, n_back, list(range(n_back - 1, -1, -1)))
backward_plan = plan_walk(terrain, hints=back_hints, backward=True, speed_mps=0.5)
print(
    f"backward: {len(backward_plan.steps)} steps in {backward_plan.duration_s:.2f} s, "
    f"apex velocities {[round(s.apex_velocity_mps, 2) for s in backward_plan.steps[:4]]} ..."
)
plot_phase_portraits(backward_plan)
""",
    ),
    (
        "md",
        """\
## Forward-to-backward turnaround (Remark 3)

Six steps forward, one turnaround step whose keyframe has no apex (the CoM stops short of
its foot and comes back, negative orbital energy), then five steps backward over the
blocks just visited (`turnaround_scenario`). The sagittal velocity along the heading
changes sign during the turnaround step.""",
    ),
    (
        "code",
        """\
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
fig
""",
    ),
    ("code", "plot_phase_portraits(turn_plan)\n"),
]

# --------------------------------------------------------------------------------------
# 04: DP recovery (Table I, Fig. 5, Fig. 2)
# --------------------------------------------------------------------------------------

NB04 = [
    (
        "md",
        """\
# 04 Robust recovery by dynamic programming (Section IV, Table I, Figs. 5 and 2)

The first-stage controller of Section IV-A minimises the finite-phase cost of Eq. (13)
over the continuous controls `u = (omega, tau_y)`: the stage cost integrates
`beta sigma^2 + Gamma_1 tau_y^2 + Gamma_2 (omega - omega_ref)^2` over each stage of the
phase progression `zeta` (here the CoM position x) and the terminal cost is
`alpha (x'(zeta_trans) - x'_des)^2`. The policy is solved once, offline, on the grid of
Table I; the boundary layer of Eq. (14) blends it with the nominal controls inside the
invariant bundle `B(epsilon)` to avoid chattering.""",
    ),
    (
        "code",
        SETUP
        + """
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
""",
    ),
    (
        "md",
        """\
## Table I and the policy

`table_one_parameters()` holds Table I; the mass (1 kg), the discount `eta = 1`, the
half-width `epsilon` of `B(epsilon)` and the control grid are the package's documented
choices, since the paper does not list them.""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "code",
        """\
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
fig
""",
    ),
    (
        "md",
        """\
## Recoveries from positive and negative impulses (Fig. 5)

The disturbed initial state of Table I, `(1.1 m, 0.7 m/s)`, lies above the planned orbit
(a positive impulse, `sigma > 0`); its mirror about the planned speed at 1.1 m is a
negative impulse (`sigma < 0`). The closed loop evaluates the policy at the start of each
stage and holds the controls over the stage (piecewise constant, panel c), propagating the
pendulum exactly. Both runs end inside `B(epsilon)` at the transition. The sign rule of
the Theorem is visible in the tables above: `tau_y* > 0` above the planned orbit (too
fast), `tau_y* < 0` below it. For these small impulses the optimal policy applies the
flywheel moment only over the first stages and then corrects with `omega`, i.e. with the
ground reaction force.""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
### Chattering and the boundary layer (Eq. 14)

Near the manifold the raw policy switches between neighbouring grid controls from stage
to stage. Inside `|sigma| <= epsilon`, Eq. (14) instead blends the control at the instant
of entry with the nominal one, `u = (|sigma| / epsilon) u_eps + (1 - |sigma| / epsilon)
u_ref`. Compare the positive-impulse run with and without it: the total variation of the
controls inside the bundle measures the chattering.""",
    ),
    (
        "code",
        """\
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
fig
""",
    ),
    (
        "md",
        """\
## Bundles and the Theorem's tube radius (Fig. 2)

`compute_bundles` evaluates, on the policy grid, the invariant bundle `B(epsilon)` (red)
and the closed-loop recoverability bundle `R(epsilon, zeta_trans)` (blue): the states from
which the controller reaches the transition inside `B(epsilon)`. The Theorem estimates `R`
by a maximum tube radius: with at least `|tau_y^min|` of correcting moment all the way,
`sigma_0 < sigma_0^max = epsilon + (sqrt(2)/2) mu (x_trans - x_0) |tau_y^min|`,
`mu = 2 sqrt(2) v_apex^2 / (m g)` (light grey).""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "code",
        """\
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
fig
""",
    ),
    (
        "md",
        """\
## Beyond the bundle: foot re-placement (Section IV-B, Eq. 16)

A late and larger push, here to 1.4 m/s at 1.4 m (Example 4), leaves
`R(epsilon, zeta_trans)`: the policy cannot bring sigma back into `B(epsilon)` before the
transition at 1.5 m. The second
stage keeps the next apex velocity and moves the next foot instead (Eq. 16),
`x_foot = x_trans + sqrt(x'_trans^2 - v_apex^2) / omega`, compared here with the foot the
undisturbed plan reaches. The capturability limits bound what stepping can absorb.""",
    ),
    (
        "code",
        """\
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
""",
    ),
]

# --------------------------------------------------------------------------------------
# 05: push recovery along a plan (Examples 4 and 5)
# --------------------------------------------------------------------------------------

NB05 = [
    (
        "md",
        """\
# 05 Push recovery along a plan: Examples 4 and 5 (Figs. 8 and 9)

Paper: Section IV and Examples 4 and 5. The robust hybrid automaton runs in closed loop
along a whole plan on the reduced-order model (the 3D prismatic pendulum with a flywheel,
one stance foot at a time):

* **first stage**: every step gets a sagittal DP policy (and a lateral one after the
  lateral turnaround) with the boundary layer of Eq. (14), looked up every 2 ms;
* **second stage**: when the policy's exact prediction says the state will not be inside
  `B(epsilon)` at the transition (it left the recoverability bundle `R`), the next foot
  is re-placed by Eq. (16) from the transition state, within the robot's limits, and the
  lateral foot by the lateral rule.

`simulate_plan_closed_loop(plan, [Disturbance(...)])` applies velocity impulses (here
at mid-stance of step 2, the third step, as in Example 5) and returns the run as a `Plan`
next to the nominal one. Three pushes on the same plan: a small one the DP absorbs, a
large sagittal one that needs a re-placed foot (Fig. 8), and a lateral one (Fig. 9). A
bisection over the push size ends with a small robustness table.""",
    ),
    (
        "code",
        SETUP
        + """\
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

PUSH_STEP = 2  # mid-stance of the third step
plan = plan_walk(make_terrain("flat", 8, seed=0), 8, speed_mps=0.6)
nominal_feet = np.array([st.foot_W for st in plan.steps])
print(
    f"{len(plan.steps)} steps over {plan.duration_s:.2f} s, apex velocity at the pushed step "
    f"{plan.steps[PUSH_STEP].apex_velocity_mps:.2f} m/s"
)


def foot_changes(result):
    \"\"\"(sagittal, lateral) foot moves of a run w.r.t. the plan, per step (m).\"\"\"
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
""",
    ),
    (
        "md",
        """\
## A small push: the DP alone

A forward push of 0.03 m/s at mid-stance makes `sigma > 0` (faster than planned). It is
inside `R`, so the first stage brings sigma back into `B(epsilon)` before the transition
with the flywheel moment and omega; the second stage is never asked for and no foot moves
along the heading. (The lateral rule may still trim a later foot by a few centimetres:
the push shifts the timing and so the lateral drift; that is normal walking, not a
re-placement.)""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
## Example 4: a large sagittal push and Eq. (16) (Fig. 8)

A push of 0.5 m/s is too large: the prediction leaves `B(epsilon)` at the transition
(event `outside_R`), so the next foot is re-placed by Eq. (16),
`x_foot = x_trans + sqrt(x'_trans^2 - v_apex^2) / omega`, evaluated at the actual
transition state; the re-placed step then runs at the planned apex velocity again. In
panel (a) the dashed curves are the original phase portrait and the solid ones the
re-planned one (hollow triangles: planned feet, red: re-placed). The run ends at the
final stop with the CoM almost over the last foot and almost at rest.""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
### The run as continuous pieces

The samples hold both sides of the velocity jump (1e-9 s apart). `split_at_disturbances`
cuts the psp-plan/1 document there, so that each piece is a continuous run a checker of
smooth motion can take.""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
## Example 5: a lateral push (Fig. 9)

A lateral push of 0.25 m/s at the same instant makes the CoM drift sideways with a
velocity jump. The lateral rule re-plans the lateral foot placements: the feet move
across the heading, within the step-width limits, while the sagittal footholds stay.
The walk goes on along a path shifted sideways (the re-planned gait does not steer back
to the original line); the lateral velocity swings are larger than planned over the next
steps and shrink towards the final stop.""",
    ),
    (
        "code",
        """\
lateral = simulate_plan_closed_loop(plan, [Disturbance(0.25, "lateral", step=PUSH_STEP)])
lateral_sag, lateral_lat = foot_changes(lateral)
print("lateral foot moves (m): ", np.round(lateral_lat, 3))
print("sagittal foot moves (m):", np.round(lateral_sag, 3))
print_events(lateral)
plot_lateral_push(lateral)
""",
    ),
    (
        "md",
        """\
## How large a push? (robustness table)

`largest_recoverable_push` bisects the push size over the closed loop: *first stage only*
(no re-placement asked for, sigma inside `B(epsilon)` at the pushed step's transition and
the next foot unchanged) and *with re-placement* (the run finishes within the limits).
`capturability_reference` gives the N-step capturability limit (Koolen et al., N = 3,
same step-length / width limits) and the planned speed it is compared with. Four
bisection iterations keep this fast, so the values are lower bounds with resolution
`dv_max / 16` (0.01 m/s for the first stage, 0.125 m/s with re-placement). Laterally the
DP alone absorbs only about 0.01 m/s: beyond that the lateral rule moves the next foot.

The capturability limit is the speed from which the robot can *stop* within N steps; the
sagittal closed loop keeps walking and re-places its feet, so the sagittal ratio (above 1)
is not a like-for-like comparison; the lateral one is.""",
    ),
    (
        "code",
        """\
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
""",
    ),
]

# --------------------------------------------------------------------------------------
# 06: keyframe optimisation
# --------------------------------------------------------------------------------------

NB06 = [
    (
        "md",
        """\
# 06 Keyframe optimisation vs the heuristic planner

The paper picks the keyframes (apex velocities and heights), the CoM surfaces and the
footholds by hand-tuned rules, as `plan_walk` does. `psp_opt.optim.keyframe_nlp` replaces
these rules with one small nonlinear programme over all steps (CasADi + IPOPT), written
with the pendulum's closed forms: the orbits of consecutive steps must intersect
(position and velocity) at each transition, on the same CoM height; feet stay on their
blocks; legs, friction cones, step length and width, swing time, swing clearance and the
vertical-velocity jump at each switch are constrained. The objective asks for the mean
apex speed goal, smooth apex velocities and heights, CoM surfaces that follow the
terrain (Remark 1), footholds near the path, and, with `robustness_weight`, a large
recoverability margin before each transition: the Theorem's tube radius for a disturbance
at apex, `sigma_0^max = eps + 2 v_apex^2 s_trans tau_max / (m g)`, expressed as the largest
apex-speed push the flywheel alone absorbs,
`dv = sqrt(v_apex^2 + 2 s_trans tau_max / (m h)) - v_apex` (m/s). (Maximising `sigma_0^max`
itself would reward walking faster, since sigma's scale grows with `v_apex^2`, although a
faster walk absorbs smaller velocity pushes.)

The NLP is warm-started from the heuristic plan, and its solution goes through the same
`plan_from_steps` and checks as the planner's. At the end, a direct-collocation baseline
(the whole sagittal trajectory as decision variables, TOWR-like) solves the same problem
on the same terrain for a solve-time comparison.""",
    ),
    (
        "code",
        SETUP
        + """\
import time

from psp_opt import make_terrain, plan_walk
from psp_opt.optim.collocation import solve_collocation
from psp_opt.optim.keyframe_nlp import (
    DEFAULT_NLP_OPTIONS,
    optimize_plan,
    optimize_plan_details,
    recoverability_sigma,
    recoverable_push,
)
from psp_opt.planning import check_plan_limits, footholds_from_terrain
from psp_opt.viz.plan_plots import plot_plan_summary
""",
    ),
    (
        "md",
        """\
## Heuristic plan and optimised plan on a rough terrain

A convex terrain of 10 blocks (seed 1). `optimize_plan_details` returns the plan and what
the optimiser did: the warm-start (heuristic) design and its objective, the last IPOPT
solve and the number of re-solves with tightened margins. The first call also builds the
NLP (cached per number of steps, robot and options; terrain, path and weights are
parameters).""",
    ),
    (
        "code",
        """\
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
""",
    ),
    (
        "md",
        """\
## Keyframes and recoverability per step

Apex velocities and apex heights (CoM surface height above each foot) of both plans, the
Theorem's `sigma_0^max` before each transition (for the optimised plan
`plan.extra["optimizer"]["recoverability_sigma_max"]`; for the heuristic plan the same
formula on the warm-start design), and the recoverable apex-speed push `dv` that the
optimiser maximises. The speed goal is on the *mean* apex speed; the robustness term
(default weight 5) lifts the smallest push margin above the heuristic plan's, which
`robustness_weight=0` does not. Objective values with different weights are not
comparable (the term is a reward).""",
    ),
    (
        "code",
        """\
warm = result.warm_start
sigma_heuristic = recoverability_sigma(
    warm.apex_velocity_mps[:-1],
    warm.transition_after_m,
    heuristic.robot,
    DEFAULT_NLP_OPTIONS.sigma_epsilon,
)
sigma_optimised = np.array(summary["recoverability_sigma_max"])
no_robustness = optimize_plan(terrain, N_STEPS, speed_mps=0.6, robustness_weight=0.0)
sigma_no_robustness = np.array(no_robustness.extra["optimizer"]["recoverability_sigma_max"])


def push_margin(plan):
    # largest apex-speed push (m/s) the flywheel absorbs before each transition
    v = np.array([st.apex_velocity_mps for st in plan.steps[:-1]])
    h = np.array([st.apex_height_m for st in plan.steps[:-1]])
    e = [np.array([np.cos(st.heading_rad), np.sin(st.heading_rad)]) for st in plan.steps]
    s_after = np.array(
        [e[k] @ (st.transition_com_W[:2] - st.foot_W[:2]) for k, st in enumerate(plan.steps[:-1])]
    )
    return recoverable_push(v, h, s_after, plan.robot)


dv_heuristic = push_margin(heuristic)
dv_optimised = push_margin(optimised)
dv_no_robustness = push_margin(no_robustness)
v_h = np.array([st.apex_velocity_mps for st in heuristic.steps])
v_o = np.array([st.apex_velocity_mps for st in optimised.steps])
h_h = np.array([st.apex_height_m for st in heuristic.steps])
h_o = np.array([st.apex_height_m for st in optimised.steps])
print("step  v_apex heur/opt (m/s)  h_apex heur/opt (m)  sigma_0^max heur/opt (m^4/s^2)")
for k in range(N_STEPS):
    sig = (
        f"{sigma_heuristic[k]:.4f} / {sigma_optimised[k]:.4f}" if k < N_STEPS - 1 else "(stop)"
    )
    print(f"{k:4d}  {v_h[k]:8.3f} / {v_o[k]:.3f}     {h_h[k]:7.3f} / {h_o[k]:.3f}      {sig}")
for name, s in (
    ("heuristic", sigma_heuristic),
    ("optimised", sigma_optimised),
    ("optimised, robustness_weight=0", sigma_no_robustness),
):
    print(f"sigma_0^max {name:30s}: min {s.min():.4f}, mean {s.mean():.4f}")
for name, s in (
    ("heuristic", dv_heuristic),
    ("optimised", dv_optimised),
    ("optimised, robustness_weight=0", dv_no_robustness),
):
    print(f"recoverable push {name:25s}: min {s.min():.3f} m/s, mean {s.mean():.3f} m/s")

steps = np.arange(N_STEPS)
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained")
axes[0].plot(steps, v_h, "o--", label="heuristic (plan_walk)")
axes[0].plot(steps, v_o, "s-", label="optimised")
axes[0].axhline(0.6, color="0.6", lw=0.8, ls=":", label="speed goal")
axes[0].set(xlabel="step", ylabel="apex velocity (m/s)", title="apex velocities")
axes[1].plot(steps, h_h, "o--", label="heuristic")
axes[1].plot(steps, h_o, "s-", label="optimised")
axes[1].set(xlabel="step", ylabel="apex height above the foot (m)", title="apex heights")
axes[2].plot(steps[:-1], dv_heuristic, "o--", label="heuristic")
axes[2].plot(steps[:-1], dv_optimised, "s-", label="optimised")
axes[2].plot(steps[:-1], dv_no_robustness, "^:", label="optimised, robustness_weight=0")
axes[2].set(
    xlabel="transition after step", ylabel="recoverable apex push (m/s)", title="robustness"
)
for ax in axes:
    ax.legend(fontsize=8)
fig
""",
    ),
    (
        "md",
        """\
## The optimised plan

The package's summary figure: 3D terrain and top view, phase portraits, leg forces with
their friction-cone angles, and CoM accelerations.""",
    ),
    (
        "code",
        """\
plot_plan_summary(optimised, title="optimised keyframes, convex terrain, 10 steps")
""",
    ),
    (
        "md",
        """\
## Direct-collocation baseline

`solve_collocation` poses the same model, terrain, limits and objective as a trapezoidal
direct collocation (10 intervals per step, free step durations), warm-started from the
same heuristic design. Only its outcome and solve time are compared; it is not turned
into a plan. Both are solved in tens to hundreds of milliseconds, so their ratio depends
on the machine and its load (`bench/bench_optim.py` takes medians over many terrains).""",
    ),
    (
        "code",
        """\
hints = footholds_from_terrain(terrain, N_STEPS)
t0 = time.perf_counter()
collocation = solve_collocation(terrain, hints, warm, speed_mps=0.6)
collocation_seconds = time.perf_counter() - t0
print(
    f"collocation: IPOPT {collocation.status} in {collocation.iterations} iterations, "
    f"{collocation.solve_seconds * 1e3:.0f} ms (with the build {collocation_seconds * 1e3:.0f} "
    f"ms), objective {collocation.objective:.4f}, largest defect {collocation.max_defect:.1e}"
)
print(
    f"keyframe NLP: {summary['solve_seconds'] * 1e3:.0f} ms; collocation / keyframe solve time "
    f"= {collocation.solve_seconds / summary['solve_seconds']:.1f}"
)
dv = np.abs(collocation.apex_velocity_mps - result.solution.design.apex_velocity_mps).max()
print(f"largest apex-velocity difference between the two solutions: {dv:.3f} m/s")
""",
    ),
]

NOTEBOOKS = {
    "01_pendulum_and_manifolds.ipynb": NB01,
    "02_rough_terrain_walking.ipynb": NB02,
    "03_circular_walking.ipynb": NB03,
    "04_dp_recovery.ipynb": NB04,
    "05_push_recovery.ipynb": NB05,
    "06_keyframe_optimisation.ipynb": NB06,
}


def _lines(text: str) -> list[str]:
    text = text.rstrip("\n")
    lines = text.split("\n")
    return [line + "\n" for line in lines[:-1]] + [lines[-1]]


def notebook(cells: list[tuple[str, str]]) -> dict:
    """The nbformat v4.5 dict of ``cells`` (code cells unexecuted, no outputs)."""
    out = []
    for i, (kind, source) in enumerate(cells):
        cell = {"cell_type": "markdown" if kind == "md" else "code", "id": f"cell-{i:02d}"}
        cell["metadata"] = {}
        if kind == "code":
            cell["execution_count"] = None
            cell["outputs"] = []
        elif kind != "md":
            raise ValueError(f"unknown cell kind {kind!r}")
        cell["source"] = _lines(source)
        out.append(cell)
    return {
        "cells": out,
        "metadata": {
            "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
            "language_info": {"name": "python", "version": "3.11"},
        },
        "nbformat": 4,
        "nbformat_minor": 5,
    }


def render(cells: list[tuple[str, str]]) -> str:
    """The JSON text written for ``cells`` (stable: same cells, same bytes)."""
    return json.dumps(notebook(cells), indent=1, ensure_ascii=False) + "\n"


def build(out_dir: Path = HERE) -> list[Path]:
    """Write every notebook into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, cells in NOTEBOOKS.items():
        path = out_dir / name
        path.write_text(render(cells), encoding="utf-8")
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in build(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(p)
