"""Phase-space bundles of Section III-A / IV-A: B(eps), R(eps, zeta_trans), sigma_0^max.

* Invariant bundle ``B(eps) = {(q, q') : |sigma(q, q')| <= eps}`` around the planned
  orbit, evaluated on the policy's grid.
* Recoverability bundle ``R(eps, q_trans)``: the grid states ``(q_n, v_j)`` from which
  the closed loop (policy with the Eq. 14 boundary layer, exact stage propagation)
  reaches the transition ``q_N`` with ``|sigma| <= eps``.
* The Theorem's analytic estimate: along the planned ``omega_ref``,
  ``d sigma / d zeta = -2 c k w_ref^2 tau / (m g)`` (c the manifold scale), so with at least
  ``|tau_min|`` of correcting torque all the way,
  ``sigma_0 < eps + 2 |c| w_ref^2 |tau_min| (zeta_trans - zeta_0) / (m g) = sigma_0^max``.
  For the sagittal manifold ``2 |c| w_ref^2 = 2 v_apex^2`` and this is the paper's
  ``eps + (sqrt2/2) mu (x_trans - x_0) |tau_min|``, ``mu = 2 sqrt2 v_apex^2 / (m g)``.

The estimate ignores omega modulation (which the DP also uses, so it can recover
from farther than the estimate), the cost weights (the DP need not use full torque)
and the state grid's bounds; :func:`compute_bundles` returns both so they can be
compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psp_opt.control.closed_loop_1d import final_speeds_from_stage
from psp_opt.control.policy import Policy
from psp_opt.validation import non_negative


def sigma0_max(
    zeta_m,
    zeta_trans_m: float,
    epsilon: float,
    apex_velocity_mps: float,
    tau_min_nm: float,
    mass_kg: float,
    gravity_mps2: float = 9.81,
):
    """The paper's maximum tube radius ``eps + (sqrt2/2) mu (zeta_trans - zeta) |tau_min|``.

    ``mu = 2 sqrt2 v_apex^2 / (m g)``. Units: m^4/s^2; broadcasts over ``zeta_m`` (m).
    """
    mu = 2.0 * np.sqrt(2.0) * apex_velocity_mps**2 / (mass_kg * gravity_mps2)
    dist = np.abs(zeta_trans_m - np.asarray(zeta_m, dtype=float))
    return epsilon + np.sqrt(2.0) / 2.0 * mu * dist * abs(tau_min_nm)


@dataclass(frozen=True, eq=False)
class BundleResult:
    """Bundles of one policy on its grid.

    Attributes:
        stages_m: (N+1,) stage positions (m).
        states_mps: (S,) speed grid (m/s).
        sigma: (N+1, S) manifold value of every grid state (m^4/s^2).
        invariant: (N+1, S) bool, ``|sigma| <= eps`` (B(eps)).
        recoverable: (N+1, S) bool, closed loop from the state ends in B(eps) at q_N.
        sigma0_max: (N+1,) analytic tube radius at each stage position (m^4/s^2).
        estimate: (N+1, S) bool, ``|sigma| <= sigma0_max`` (the Theorem's R estimate).
        epsilon: bundle half-width (m^4/s^2).
        tau_min_nm: torque magnitude used in the estimate (N m).
        final_sigma: (N+1, S) sigma at the transition reached from each grid state
            (NaN if the CoM turned back).
    """

    stages_m: np.ndarray
    states_mps: np.ndarray
    sigma: np.ndarray
    invariant: np.ndarray
    recoverable: np.ndarray
    sigma0_max: np.ndarray
    estimate: np.ndarray
    epsilon: float
    tau_min_nm: float
    final_sigma: np.ndarray

    def speed_band(self, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per stage, ``(min, max)`` speed (m/s) of the grid states in ``mask`` (NaN if none)."""
        v = np.where(mask, self.states_mps[None, :], np.nan)
        with np.errstate(all="ignore"):
            all_nan = ~mask.any(axis=1)
            lo = np.where(all_nan, np.nan, np.nanmin(np.where(all_nan[:, None], 0, v), axis=1))
            hi = np.where(all_nan, np.nan, np.nanmax(np.where(all_nan[:, None], 0, v), axis=1))
        return lo, hi


def compute_bundles(
    policy: Policy,
    *,
    epsilon: float | None = None,
    tau_min_nm: float | None = None,
    boundary_layer: bool = True,
) -> BundleResult:
    """B(eps), the closed-loop R(eps, q_N) and the analytic estimate for ``policy``.

    Args:
        policy: a DP policy.
        epsilon: bundle half-width (m^4/s^2); default the policy's.
        tau_min_nm: ``|tau_min|`` of the estimate (N m); default the smaller magnitude of
            the torque bounds (the largest torque the controller can always apply).
        boundary_layer: use Eq. (14) in the closed loop.
    """
    p = policy.parameters
    eps = non_negative("epsilon", p.epsilon if epsilon is None else epsilon)
    if tau_min_nm is None:
        tau_min_nm = min(abs(p.tau_range[0]), abs(p.tau_range[1]))
    q = policy.stages_m
    v = policy.states_mps
    d = policy.direction
    sigma = np.asarray(p.sigma(q[:, None], d * v[None, :]))
    invariant = np.abs(sigma) <= eps
    final = np.full(sigma.shape, np.nan)
    final[-1] = sigma[-1]
    for n in range(len(q) - 1):
        vf = final_speeds_from_stage(policy, n, v, boundary_layer=boundary_layer, epsilon=eps)
        final[n] = p.sigma(q[-1], d * vf)
    recoverable = np.isfinite(final) & (np.abs(np.nan_to_num(final, nan=np.inf)) <= eps)
    slope = 2.0 * abs(p.manifold_scale) * p.omega_ref**2 / (p.mass_kg * p.gravity_mps2)
    s0max = eps + slope * abs(tau_min_nm) * np.abs(q[-1] - q)
    estimate = np.abs(sigma) <= s0max[:, None]
    return BundleResult(
        stages_m=q,
        states_mps=v,
        sigma=sigma,
        invariant=invariant,
        recoverable=recoverable,
        sigma0_max=s0max,
        estimate=estimate,
        epsilon=eps,
        tau_min_nm=float(abs(tau_min_nm)),
        final_sigma=final,
    )
