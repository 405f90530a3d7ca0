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
# # 01 The prismatic inverted pendulum and its phase-space manifolds
#
# Paper: Zhao, Fernandez and Sentis, *Robust Phase-Space Planning for Agile Legged
# Locomotion over Various Terrain Topologies*, Section II and Section III-D.
#
# This notebook checks the closed-form solution of the prismatic inverted pendulum (PIPM,
# Eqs. 8-10) against a numerical integration of the full dynamics of Eq. (4), draws the
# orbital energy and the manifold sigma of Eq. (12) as isolines of the sagittal phase plane,
# explains the sign of sigma (faster or slower than planned), and shows that a constant
# flywheel moment `tau_y` acts as a shifted pivot.

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np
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

plt.rcParams["figure.dpi"] = 72  # modest PNGs in the committed notebooks

# %% [markdown]
# ## Eq. (4) on a sloped CoM surface, closed form vs `solve_ivp`
#
# The CoM moves on the plane `z = a x + b y + c` (Eq. 1, here rising 10 % along x) above a
# point foot at the origin. With `h = a x_f + b y_f + c - z_f` the phase-space asymptotic
# slope is `omega = sqrt(g / h)` (Eq. 5), and with no flywheel moment each horizontal axis
# obeys `x'' = omega^2 (x - x_f)`, whose solution is Eqs. (9)-(10):
# `x - x_f = (x_0 - x_f) cosh(omega t) + x_0' sinh(omega t) / omega`.
#
# `pendulum_acceleration` evaluates the right-hand side of Eq. (4) from the moment balance
# (Eq. 3); `propagate_1d` is the closed form. We integrate the former with a tight
# tolerance and compare.

# %%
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

# %%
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
plt.show()

# %% [markdown]
# ## Orbital energy and the manifold sigma (Eqs. 7 and 12)
#
# Along an unforced step the orbital energy `E = x'^2 - omega^2 (x - x_f)^2` is conserved,
# so the orbits are the hyperbolas `E = const`. The planned orbit of a step with apex
# velocity `v_apex` (here 0.6 m/s, Table I) is `E = v_apex^2`, and Eq. (12) measures the
# distance to it: `sigma = (v_apex^2 / omega^2)(E - v_apex^2)`. Eq. (7), through a general
# reference state, reduces to Eq. (12) when the reference is the apex `(x_f, v_apex)`.
#
# Sign (Section IV-A): for forward walking `sigma > 0` lies above the planned orbit, the
# CoM is **faster** than planned and needs `tau_y > 0` to slow down; `sigma < 0` is
# **slower** than planned.

# %%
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
plt.show()

# %% [markdown]
# ## A constant flywheel moment is a shifted pivot
#
# With a flywheel moment `tau_y` the sagittal row of Eq. (4) reads
# `x'' = omega^2 (x - x_f) - omega^2 tau_y / (m g) = omega^2 (x - (x_f + tau_y / (m g)))`:
# a constant moment moves the pivot by `tau_y / (m g)` (10 cm for the 30 kg robot at its
# 30 N m limit), so the closed form holds with the shifted pivot. Along such an orbit the
# manifold of the unforced plan changes at the rate used in the proof of the Theorem,
# `d sigma / dx = -2 v_apex^2 tau_y / (m g)`: a positive `tau_y` lowers sigma (slows the
# CoM down; at +30 N m the CoM stops short of the shifted pivot), a negative one raises it.

# %%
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
plt.show()
