"""Tests of the invariant / recoverability bundles and the Theorem's estimate."""

from __future__ import annotations

import numpy as np
import pytest
from png_checks import check_png

from psp_opt.control import DPParameters, build_policy, compute_bundles, sigma0_max
from psp_opt.control.closed_loop_1d import simulate_closed_loop
from psp_opt.viz.bundles import plot_bundles


@pytest.fixture(scope="module")
def policy():
    return build_policy(DPParameters())


@pytest.fixture(scope="module")
def bundles(policy):
    return compute_bundles(policy)


def test_sigma0_max_is_the_papers_formula(bundles, policy):
    p = policy.parameters
    ref = sigma0_max(bundles.stages_m, 1.5, p.epsilon, 0.6, 3.0, 1.0)
    np.testing.assert_allclose(bundles.sigma0_max, ref, rtol=1e-12)
    # by hand at x0 = 1.1: eps + 2 v^2 |tau| (x_T - x0) / (m g)
    assert ref[20] == pytest.approx(2e-4 + 2 * 0.36 * 3.0 * 0.4 / 9.81, rel=1e-12)


def test_recoverable_states_agree_with_scalar_closed_loop(policy, bundles):
    rng = np.random.default_rng(0)
    n_idx = rng.integers(0, bundles.recoverable.shape[0] - 1, 40)
    # half of the probes inside R, half outside
    picks = []
    for n in n_idx:
        rec = np.flatnonzero(bundles.recoverable[n])
        non = np.flatnonzero(~bundles.recoverable[n])
        if rec.size:
            picks.append((n, rng.choice(rec)))
        if non.size:
            picks.append((n, rng.choice(non)))
    for n, j in picks:
        r = simulate_closed_loop(policy, bundles.stages_m[n], bundles.states_mps[j])
        assert r.recovered == bundles.recoverable[n, j]


def test_table_one_start_is_recoverable(bundles, policy):
    n = int(np.argmin(np.abs(bundles.stages_m - 1.1)))
    j = int(np.argmin(np.abs(bundles.states_mps - 0.7)))
    assert bundles.recoverable[n, j] and not bundles.invariant[n, j]


def test_recoverability_bundle_vs_estimate(bundles):
    # What holds for Table I (m = 1 kg): the closed-loop R lies inside the analytic tube
    # |sigma| <= sigma_0^max (the estimate is a necessary condition: torque is the main lever,
    # omega modulation adds little), but the estimate is far from tight: the DP trades
    # tracking against Gamma1 tau^2 and does not use full torque, and the state grid clips it.
    rec, est = bundles.recoverable, bundles.estimate
    assert not (rec & ~est).any()
    assert est.sum() > 3 * rec.sum()
    # R is a tube around the plan that narrows towards the transition
    widths = np.abs(np.where(rec, bundles.sigma, 0.0)).max(axis=1)
    assert widths[0] > 10 * widths[-10]
    # non-empty at every stage up to 0.1 m before the transition (closer, the 0.01 m/s grid
    # may have no speed that can still be steered into B(eps))
    assert widths[:-10].min() > 0.0
    # at the transition itself R is exactly B(eps)
    np.testing.assert_array_equal(rec[-1], bundles.invariant[-1])


def test_bundle_contains_plan_neighbourhood(bundles, policy):
    # grid states next to the planned orbit are recoverable from every stage before 1.45 m
    p = policy.parameters
    for n, q in enumerate(bundles.stages_m[:-5]):
        j = int(np.argmin(np.abs(bundles.states_mps - p.nominal_speed(q))))
        assert bundles.recoverable[n, j], q


def test_plot_bundles_writes_png(bundles, policy, tmp_path):
    path = tmp_path / "b.png"
    fig = plot_bundles(bundles, policy.parameters.nominal_speed, path=path)
    ax = fig.axes[0]
    assert len(ax.collections) == 3 and ax.get_xlabel().startswith("CoM position")
    # the scatters are exactly the estimate, R and B(eps) grid states
    qq, vv = np.meshgrid(bundles.stages_m, bundles.states_mps, indexing="ij")
    for coll, mask in zip(
        ax.collections, (bundles.estimate, bundles.recoverable, bundles.invariant), strict=True
    ):
        np.testing.assert_array_equal(coll.get_offsets(), np.column_stack([qq[mask], vv[mask]]))
    # the planned orbit is the nominal speed of Table I
    (orbit,) = ax.get_lines()
    v_nom = np.sqrt(0.36 + 3.13**2 * (orbit.get_xdata() - 1.2) ** 2)
    np.testing.assert_allclose(orbit.get_ydata(), v_nom, rtol=1e-12)
    # the file is the 6.4 x 4.4 in figure at 120 dpi, with R (blue) and B(eps) (red) drawn
    check_png(path, (768, 528), colors=("tab:blue", "tab:red"))
