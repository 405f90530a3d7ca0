"""Tests of the recovery DP (Eq. 13), its policies, Eq. (14) and the closed loop."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from png_checks import check_png
from scipy.integrate import quad, solve_ivp

sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.dp_reference import solve_dp_reference  # noqa: E402
from psp_opt.control import (  # noqa: E402
    BoundaryLayerController,
    DPParameters,
    Policy,
    boundary_layer_control,
    build_policy,
    load_policy,
    scaled_to_robot,
    simulate_closed_loop,
    solve_dp_tables,
    stage_cost,
    stage_transition,
    terminal_cost,
)
from psp_opt.control.steps import StepSpec, build_step_policies  # noqa: E402
from psp_opt.errors import FileFormatError, InvalidParameterError  # noqa: E402
from psp_opt.model import lateral_sigma, sigma_apex  # noqa: E402
from psp_opt.robot import RobotDescription  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def table_one() -> Policy:
    return build_policy(DPParameters())


def lateral_params(**kw) -> DPParameters:
    base = DPParameters(
        axis="lateral",
        foot_m=0.1,
        apex_offset_m=-0.08,
        stage_start_m=0.015,
        stage_stop_m=-0.1,
        stage_step_m=0.005,
        state_min_mps=0.01,
        state_max_mps=0.8,
        tau_range=(-1.0, 1.0),
        epsilon=2e-5,
    )
    return replace(base, **kw)


def _ivp_stage(q0, q1, v0, omega, foot, tau, mass, k):
    """Integrate q'' = w^2 (q - foot) - k w^2/(m g) tau from (q0, v0) until q reaches q1."""

    def f(_t, y):
        return [y[1], omega**2 * (y[0] - foot) - k * omega**2 / (mass * G) * tau]

    def reach(_t, y):
        return y[0] - q1

    reach.terminal = True

    def stop(_t, y):
        return y[1]

    stop.terminal = True
    sol = solve_ivp(f, (0, 10), [q0, v0], events=[reach, stop], rtol=1e-12, atol=1e-13)
    if sol.t_events[0].size:
        return float(sol.y_events[0][0][1])
    return None


def _ivp_stop_position(q0, v0, omega, pivot):
    """Integrate q'' = w^2 (q - pivot) from (q0, v0) until q' = 0; the position there."""

    def stop(_t, y):
        return y[1]

    stop.terminal = True
    sol = solve_ivp(
        lambda _t, y: [y[1], omega**2 * (y[0] - pivot)],
        (0, 10),
        [q0, v0],
        events=[stop],
        rtol=1e-12,
        atol=1e-13,
    )
    return float(sol.y_events[0][0][0])


# --- exact stage transition ------------------------------------------------------------------
@pytest.mark.parametrize(
    "q0,q1,v0,omega,tau",
    [(1.1, 1.11, 0.7, 3.3, 0.3), (1.25, 1.26, 0.62, 2.9, -2.0), (0.9, 0.91, 1.2, 3.13, 3.0)],
)
def test_stage_transition_matches_solve_ivp(q0, q1, v0, omega, tau):
    p = DPParameters()
    v1, ok = stage_transition(q0, q1, v0, omega, p.pivot(tau))
    assert bool(ok)
    ref = _ivp_stage(q0, q1, v0, omega, p.foot_m, tau, p.mass_kg, +1.0)
    assert ref == pytest.approx(float(v1), abs=1e-9)


def test_stage_transition_turnaround_is_inadmissible():
    # pivot inside the stage and too slow: the CoM stops before q1 (solve_ivp agrees)
    p = DPParameters()
    tau = (1.205 - p.foot_m) * p.mass_kg * G  # pivot at 1.205
    v1, ok = stage_transition(1.2, 1.21, 0.01, 3.13, p.pivot(tau))
    assert not bool(ok) and np.isnan(v1)
    assert _ivp_stage(1.2, 1.21, 0.01, 3.13, p.foot_m, tau, p.mass_kg, 1.0) is None
    # where the integrated CoM stops is the closed-form turning point
    # s - sqrt((q0 - s)^2 - v0^2 / w^2), inside the stage
    x_stop = 1.205 - np.sqrt(0.005**2 - (0.01 / 3.13) ** 2)
    assert _ivp_stop_position(1.2, 0.01, 3.13, 1.205) == pytest.approx(x_stop, abs=1e-10)
    assert 1.2 < x_stop < 1.21
    # the admissibility boundary is that turning point: a stage ending just short of it is
    # admissible with the integrated end speed, one ending just past it is not
    v_short, ok_short = stage_transition(1.2, x_stop - 1e-6, 0.01, 3.13, p.pivot(tau))
    ref = _ivp_stage(1.2, x_stop - 1e-6, 0.01, 3.13, p.foot_m, tau, p.mass_kg, 1.0)
    assert bool(ok_short) and ref == pytest.approx(float(v_short), abs=1e-9)
    assert not bool(stage_transition(1.2, x_stop + 1e-6, 0.01, 3.13, p.pivot(tau))[1])


def test_lateral_stage_transition_sign_matches_solve_ivp():
    p = lateral_params()
    q0, q1, v0, omega, tau = 0.0, -0.005, 0.3, 3.3, 0.8  # travelling towards -y
    v1, ok = stage_transition(q0, q1, v0, omega, p.pivot(tau))
    ref = _ivp_stage(q0, q1, -v0, omega, p.foot_m, tau, p.mass_kg, -1.0)
    assert bool(ok) and ref == pytest.approx(-float(v1), abs=1e-9)


# --- manifold and stage cost -----------------------------------------------------------------
def test_sigma_matches_model_manifolds():
    p = DPParameters()
    x, xd = np.linspace(0.9, 1.5, 7), np.linspace(0.5, 1.2, 7)
    np.testing.assert_allclose(p.sigma(x, xd), sigma_apex(x, xd, 1.2, 3.13, 0.6), rtol=1e-13)
    lp = lateral_params()
    y, yd = np.linspace(-0.1, 0.0, 5), np.linspace(-0.6, -0.1, 5)
    np.testing.assert_allclose(lp.sigma(y, yd), lateral_sigma(y, yd, 0.1, 3.13, -0.08), rtol=1e-12)
    assert p.sigma(1.1, 0.7) == pytest.approx(1.177e-3, rel=1e-3)


@pytest.mark.parametrize(
    "q0,q1,v0,omega,tau", [(1.1, 1.11, 0.7, 3.4, 0.6), (1.3, 1.5, 0.8, 2.9, -3)]
)
def test_stage_cost_gauss_legendre_matches_fine_quadrature(q0, q1, v0, omega, tau):
    p = DPParameters()
    s = p.pivot(tau)

    def integrand(x):
        xd = np.sqrt(v0**2 + omega**2 * ((x - s) ** 2 - (q0 - s) ** 2))
        sig = sigma_apex(x, xd, p.foot_m, p.omega_ref, p.apex_velocity_mps)
        return p.beta * sig**2 + p.gamma1 * tau**2 + p.gamma2 * (omega - p.omega_ref) ** 2

    ref, _ = quad(integrand, q0, q1, epsabs=0, epsrel=1e-13)
    assert float(stage_cost(p, q0, q1, v0, omega, tau)) == pytest.approx(ref, rel=1e-11)
    # two points are not exact for the quartic sigma^2 on a long stage: the test can tell
    if q1 - q0 > 0.1:
        two = float(stage_cost(replace(p, quadrature_points=2), q0, q1, v0, omega, tau))
        assert abs(two - ref) > 1e-9 * ref


# --- DP optimality ---------------------------------------------------------------------------
def coarse_params(**kw) -> DPParameters:
    base = DPParameters(
        stage_start_m=1.1,
        stage_stop_m=1.4,
        stage_step_m=0.1,
        state_min_mps=0.3,
        state_max_mps=1.5,
        state_step_mps=0.1,
        control_resolution=(2, 2),
        discount=0.9,
        tau_range=(-0.5, 0.5),
    )
    return replace(base, **kw)


def brute_force_costs(p: DPParameters, n: int, v: float) -> np.ndarray:
    """Costs of ALL control assignments of the branching tree from speed v at stage n.

    The continuation from an off-grid speed is the linear interpolation between the two
    neighbouring grid speeds, each continuing with its own control sequence: every
    combination is enumerated and no minimum is taken before the end.
    """
    q = p.stage_grid()
    grid = p.state_grid()
    eta = p.discount
    if n == len(q) - 1:
        return np.array([float(terminal_cost(p, v)) / eta**n])
    w_axis, t_axis = p.control_grid()
    out = []
    for w in w_axis:
        for t in t_axis:
            v1, ok = stage_transition(q[n], q[n + 1], v, w, p.pivot(t))
            if not bool(ok) or not grid[0] <= v1 <= grid[-1]:
                continue
            L = float(stage_cost(p, q[n], q[n + 1], v, w, t))
            j = min(int(np.searchsorted(grid, v1, side="right")) - 1, len(grid) - 2)
            f = (v1 - grid[j]) / (grid[j + 1] - grid[j])
            a = brute_force_costs(p, n + 1, grid[j])
            if f == 0.0:
                out.append(L + eta * a)
                continue
            b = brute_force_costs(p, n + 1, grid[j + 1])
            if a.size == 0 or b.size == 0:
                continue
            out.append(L + eta * ((1 - f) * a[:, None] + f * b[None, :]).ravel())
    return np.concatenate(out) if out else np.array([])


def test_dp_equals_brute_force_over_all_control_sequences():
    p = coarse_params()
    tables = solve_dp_tables(p)
    checked = 0
    for j, v in enumerate(p.state_grid()):
        costs = brute_force_costs(p, 0, v)
        if costs.size == 0:
            assert not np.isfinite(tables.value[0, j])
            continue
        assert tables.value[0, j] == pytest.approx(costs.min(), rel=1e-12, abs=1e-15)
        checked += costs.size > 1000  # really a search over many sequences
    assert checked >= 8


def test_fast_dp_equals_reference_implementation():
    p = DPParameters(stage_stop_m=1.1, control_resolution=(7, 9), state_max_mps=1.0)
    fast = solve_dp_tables(p)
    ref = solve_dp_reference(p)
    fin = np.isfinite(ref.value)
    np.testing.assert_array_equal(np.isfinite(fast.value), fin)
    np.testing.assert_allclose(fast.value[fin], ref.value[fin], rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(fast.admissible, ref.admissible)
    assert (fast.omega == ref.omega).mean() > 0.99  # ties aside
    assert (fast.tau == ref.tau).mean() > 0.99


def test_no_nan_and_slow_states_that_turn_back_are_inadmissible():
    # with |tau| <= 0.3 N m the pivot stays in [1.1694, 1.2306] m: a CoM at 0.9 m is
    # decelerated by at least w_min^2 (1.1694 - x) until it passes 1.1694 m, so it needs
    # v0 > w_min (1.1694 - 0.9) = 0.762 m/s to reach the transition
    p = DPParameters(tau_range=(-0.3, 0.3))
    pol = build_policy(p)
    assert not np.isnan(pol.value).any()
    v = pol.states_mps
    v_crit = 2.83 * (p.pivot(-0.3) - 0.9)
    assert v_crit == pytest.approx(0.762, abs=1e-3)
    assert not pol.admissible[0, v < v_crit].any()
    assert np.isinf(pol.value[0, v < v_crit]).all()
    # the conservative interpolation rule (an infinite neighbour makes the interpolated
    # continuation inadmissible) erodes the set near its edge by a few grid cells
    first = v[pol.admissible[0]][0]
    assert v_crit < first < v_crit + 0.07
    assert pol.admissible[0, (v >= first) & (v < 1.2)].all()
    fine = build_policy(replace(p, state_step_mps=0.0025))
    assert v_crit < fine.states_mps[fine.admissible[0]][0] < first


def test_closed_loop_cost_converges_to_dp_value():
    # the linear interpolation of a convex cost-to-go biases the DP value upwards; with a
    # finer state grid the closed-loop J approaches it
    gaps = []
    for step in (0.01, 0.0025):
        pol = build_policy(DPParameters(state_step_mps=step))
        r = simulate_closed_loop(pol, 1.1, 0.7, boundary_layer=False)
        gaps.append(abs(pol.value_at(1.1, 0.7) - r.cost) / r.cost)
    assert gaps[1] < 0.2
    assert gaps[1] < gaps[0]


# --- Table I closed loop ---------------------------------------------------------------------
def test_table_one_recovers_into_bundle_before_transition(table_one):
    r = simulate_closed_loop(table_one, 1.1, 0.7)
    eps = table_one.parameters.epsilon
    assert abs(r.sigma[0]) > 5 * eps
    assert r.completed and r.recovered
    assert r.entry_index is not None and r.entry_index < len(r.x_m) - 1
    assert np.all(np.abs(r.sigma[r.entry_index :]) <= eps)
    assert r.x_m[-1] == pytest.approx(1.5)
    assert len(r.omega) == len(r.x_m) - 1 == 40
    ctrl = table_one.parameters
    assert np.all((r.omega >= ctrl.omega_range[0]) & (r.omega <= ctrl.omega_range[1]))
    assert np.all(np.abs(r.tau_nm) <= 3.0)
    # without control the state keeps its sigma (energy conserved): far outside B(eps)
    assert abs(ctrl.sigma(1.5, np.sqrt(0.7**2 + 3.13**2 * (0.3**2 - 0.1**2)))) > 1e-3


def test_closed_loop_matches_solve_ivp(table_one):
    r = simulate_closed_loop(table_one, 1.103, 0.69)
    p = table_one.parameters
    assert r.x_m[0] == 1.103 and r.x_m[1] == pytest.approx(1.11)
    v = r.xdot_mps[0]
    for i in range(len(r.omega)):
        v = _ivp_stage(r.x_m[i], r.x_m[i + 1], v, r.omega[i], p.foot_m, r.tau_nm[i], 1.0, 1.0)
        assert v == pytest.approx(r.xdot_mps[i + 1], abs=1e-8)


def test_closed_loop_cost_is_eq13_on_the_trajectory(table_one):
    r = simulate_closed_loop(table_one, 1.1, 0.7)
    p = table_one.parameters
    total = p.alpha * (r.xdot_mps[-1] - p.desired_terminal_speed) ** 2
    for i in range(len(r.omega)):
        total += float(
            stage_cost(p, r.x_m[i], r.x_m[i + 1], r.xdot_mps[i], r.omega[i], r.tau_nm[i])
        )
    assert r.cost == pytest.approx(total, rel=1e-12)


def test_lateral_dp_recovers_and_uses_the_lateral_sign():
    p = lateral_params()
    pol = build_policy(p)
    nominal = float(p.nominal_speed(0.015))
    r = simulate_closed_loop(pol, 0.015, -(nominal + 0.1))  # faster than planned
    assert r.completed and r.recovered
    assert abs(r.sigma[0]) > 5 * p.epsilon
    # faster away from the foot: the decelerating lateral moment is tau_x > 0
    assert r.tau_nm[0] > 0
    # mirrored check on the sagittal sign: too fast forward needs tau_y > 0 too, but the
    # same tau_x on the sagittal axis would speed it up
    v_lat, _ = stage_transition(0.015, 0.01, nominal + 0.1, 3.13, p.pivot(0.5))
    v_free, _ = stage_transition(0.015, 0.01, nominal + 0.1, 3.13, p.pivot(0.0))
    assert v_lat < v_free


# --- policy lookup and files ----------------------------------------------------------------
def test_lookup_interpolates_tables(table_one):
    pol = table_one
    n, j = 25, 60
    x, v = pol.stages_m[n], pol.states_mps[j]
    assert pol(x + 0.004, v) == pytest.approx((pol.omega[n, j], pol.tau[n, j]))
    w, t = pol(x, v + 0.25 * (pol.states_mps[j + 1] - v))
    assert w == pytest.approx(0.75 * pol.omega[n, j] + 0.25 * pol.omega[n, j + 1])
    assert t == pytest.approx(0.75 * pol.tau[n, j] + 0.25 * pol.tau[n, j + 1])
    xs = np.array([0.93, 1.17, 1.42, 1.49])
    vs = np.array([0.8, 0.62, 0.9, 1.05])
    wm, tm = pol.lookup_many(xs, vs)
    for k in range(4):
        assert (wm[k], tm[k]) == pytest.approx(pol(xs[k], vs[k]))


def test_save_load_roundtrip(table_one, tmp_path):
    path = tmp_path / "p.npz"
    table_one.save(path)
    back = load_policy(path)
    assert back.parameters == table_one.parameters
    for k in ("stages_m", "states_mps", "value", "omega", "tau", "admissible"):
        np.testing.assert_array_equal(getattr(back, k), getattr(table_one, k))
    assert back(1.13, 0.71) == table_one(1.13, 0.71)


def test_load_rejects_bad_files(table_one, tmp_path):
    good = tmp_path / "good.npz"
    table_one.save(good)
    data = dict(np.load(good))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**data, "omega": data["omega"][:, :-1]})
    with pytest.raises(FileFormatError, match="omega"):
        load_policy(bad)
    np.savez(bad, **{k: v for k, v in data.items() if k != "tau"})
    with pytest.raises(FileFormatError, match="tau"):
        load_policy(bad)
    np.savez(bad, **{**data, "format": np.array("psp-policy/0")})
    with pytest.raises(FileFormatError, match="psp-policy/0"):
        load_policy(bad)
    np.savez(bad, **{**data, "parameters": np.array('{"mass_kg": -1}')})
    with pytest.raises(FileFormatError, match="mass_kg"):
        load_policy(bad)
    nanv = data["value"].copy()
    nanv[3, 3] = np.nan
    np.savez(bad, **{**data, "value": nanv})
    with pytest.raises(FileFormatError, match="value"):
        load_policy(bad)
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(FileFormatError, match="junk"):
        load_policy(tmp_path / "junk.npz")
    with pytest.raises(FileFormatError, match="missing.npz"):
        load_policy(tmp_path / "missing.npz")


# --- boundary layer --------------------------------------------------------------------------
def test_boundary_layer_pure_function_is_continuous_at_epsilon():
    eps, u_ref, u_entry = 1e-4, (3.13, 0.0), (3.3, 0.7)
    outside = boundary_layer_control(eps * (1 + 1e-9), eps, u_entry, None, u_ref)
    at = boundary_layer_control(eps, eps, (9.0, 9.0), u_entry, u_ref)
    inside = boundary_layer_control(-eps * (1 - 1e-9), eps, (9.0, 9.0), u_entry, u_ref)
    assert at == pytest.approx(u_entry) and inside == pytest.approx(outside, abs=1e-8)
    assert boundary_layer_control(0.0, eps, (9.0, 9.0), u_entry, u_ref) == pytest.approx(u_ref)
    half = boundary_layer_control(eps / 2, eps, (9.0, 9.0), u_entry, u_ref)
    assert half == pytest.approx((0.5 * (3.3 + 3.13), 0.35))


def test_boundary_layer_controller_has_no_jump_at_entry(table_one):
    pol = table_one
    p = pol.parameters
    ctrl = BoundaryLayerController(pol)
    x = 1.3

    def speed(sig):  # speed at x with manifold value sig
        return np.sqrt(sig / p.manifold_scale + p.manifold_energy + p.omega_ref**2 * (x - 1.2) ** 2)

    u_out = ctrl(x, speed(p.epsilon * (1 + 1e-7)))
    assert not ctrl.inside
    u_in = ctrl(x, speed(p.epsilon * (1 - 1e-7)))
    assert ctrl.inside
    assert u_in == pytest.approx(u_out, abs=1e-5)
    deep = ctrl(x, speed(0.0))
    assert deep == pytest.approx((p.omega_ref, p.tau_ref), abs=1e-6)
    ctrl(x, speed(10 * p.epsilon))
    assert not ctrl.inside and ctrl.entry_control is None


def test_reference_control_keeps_sigma_constant():
    # inside the layer the blend tends to u_ref, under which sigma is invariant
    p = DPParameters()
    v1, _ = stage_transition(1.1, 1.45, 0.7, p.omega_ref, p.pivot(0.0))
    assert p.sigma(1.45, v1) == pytest.approx(p.sigma(1.1, 0.7), rel=1e-12)


# --- many steps, robot scaling, invalid input -------------------------------------------------
def test_step_policies_are_table_one_moved_along_the_walk(table_one):
    # the DP depends on positions only through q - q_f: a step whose orbit is Table I's
    # moved by 0.6 k m has Table I's tables, and a step with another slope has other ones
    steps = [
        StepSpec(1.2 + 0.6 * k, 3.13 + 0.01 * (k % 3), 0.6, 0.9 + 0.6 * k, 1.5 + 0.6 * k)
        for k in range(7)
    ]
    pols = build_step_policies(steps)
    assert len(pols) == 7
    for k in (3, 6):
        pol = pols[k]
        np.testing.assert_allclose(pol.stages_m - 0.6 * k, table_one.stages_m, atol=1e-12)
        fin = np.isfinite(table_one.value)
        assert (np.isfinite(pol.value) == fin).mean() > 0.995  # grid edges aside
        both = fin & np.isfinite(pol.value)
        np.testing.assert_allclose(pol.value[both], table_one.value[both], rtol=1e-6)
        assert (pol.omega == table_one.omega).mean() > 0.99  # ties aside
        x0 = table_one.stages_m[20] + 0.004  # inside a stage
        assert pol(x0 + 0.6 * k, 0.7) == pytest.approx(table_one(x0, 0.7), abs=1e-9)
    # Table I's omega range (3.13 -+ 0.3) moves with the step's slope, and the values change
    other = pols[1]
    w = other.omega[other.admissible]
    assert w.max() == pytest.approx(3.14 + 0.3) and w.min() == pytest.approx(3.14 - 0.3)
    both = np.isfinite(table_one.value) & np.isfinite(other.value)
    assert (
        np.abs(other.value[both] - table_one.value[both]).max()
        > 1e-3 * np.abs(table_one.value[both]).max()
    )
    r = simulate_closed_loop(pols[6], 0.9 + 0.6 * 6 + 0.2, 0.7)
    assert r.recovered and r.x_m[-1] == pytest.approx(1.5 + 0.6 * 6)


def test_scaled_to_robot_keeps_pivot_shift_and_clips():
    p = DPParameters()
    heavy = scaled_to_robot(p, RobotDescription(mass_kg=5.0, flywheel_torque_max_nm=100.0))
    assert heavy.tau_range == pytest.approx((-15.0, 15.0))
    assert heavy.pivot(15.0) - heavy.foot_m == pytest.approx(p.pivot(3.0) - p.foot_m)
    assert heavy.gamma1 * 15.0**2 == pytest.approx(p.gamma1 * 3.0**2)
    robot = scaled_to_robot(p)  # 30 kg, 30 N m: 90 N m clipped to 30
    assert robot.tau_range == (-30.0, 30.0) and robot.mass_kg == 30.0


@pytest.mark.parametrize(
    "kw,word",
    [
        ({"stage_stop_m": 0.9}, "stage"),
        ({"state_min_mps": 1.5}, "state"),
        ({"control_resolution": (0, 21)}, "control_resolution"),
        ({"control_resolution": (21, -1)}, "control_resolution"),
        ({"stage_step_m": 0.0}, "stage_step_m"),
        ({"state_step_mps": -0.01}, "state_step_mps"),
        ({"foot_m": float("nan")}, "foot_m"),
        ({"tau_range": (3.0, -3.0)}, "tau_range"),
        ({"omega_range": (0.0, 3.0)}, "omega_range"),
        ({"discount": 0.0}, "discount"),
        ({"beta": -1.0}, "beta"),
        ({"state_step_mps": 0.013}, "uniform"),
    ],
)
def test_invalid_parameters_name_the_value(kw, word):
    with pytest.raises(InvalidParameterError, match=word):
        DPParameters(**kw).state_grid()


def test_invalid_initial_state(table_one):
    with pytest.raises(InvalidParameterError, match="0.5 m"):
        simulate_closed_loop(table_one, 0.5, 0.7)
    with pytest.raises(InvalidParameterError, match="1.5"):
        simulate_closed_loop(table_one, 1.5, 0.7)
    with pytest.raises(InvalidParameterError, match="2.0 m/s"):
        simulate_closed_loop(table_one, 1.1, 2.0)
    with pytest.raises(InvalidParameterError, match="nan"):
        simulate_closed_loop(table_one, 1.1, float("nan"))
    with pytest.raises(InvalidParameterError, match="initial position"):
        simulate_closed_loop(table_one, float("nan"), 0.7)


def test_fig5_both_impulses_end_inside_the_bundle(tmp_path):
    from psp_opt.viz.recovery import fig5_recoveries

    fig, (pos, neg) = fig5_recoveries(tmp_path / "f5.png")
    assert pos.sigma[0] > 0 > neg.sigma[0]
    assert pos.recovered and neg.recovered
    assert abs(pos.sigma[-1]) < 0.1 * pos.sigma[0] and abs(neg.sigma[-1]) < 0.1 * -neg.sigma[0]
    # panel (b) draws each run's sigma, recomputed here from its states (Eq. 12)
    p = DPParameters()
    drawn = [ln for ln in fig.axes[1].get_lines() if len(ln.get_xdata()) == len(pos.x_m)]
    assert len(drawn) == 2
    for line, run in zip(drawn, (pos, neg), strict=True):
        np.testing.assert_allclose(line.get_xdata(), run.x_m)
        np.testing.assert_allclose(line.get_ydata(), p.sigma(run.x_m, run.xdot_mps), atol=1e-12)
    # the file is that 11 x 3.6 in figure at 120 dpi, with both runs' colours drawn
    colors = [ln.get_color() for ln in drawn]
    check_png(tmp_path / "f5.png", (1320, 432), colors=colors)


def test_cli_commands_policy_and_recover(tmp_path, capsys):
    import argparse
    import json

    from psp_opt.cli.control import add_commands

    ap = argparse.ArgumentParser()
    add_commands(ap.add_subparsers(required=True))
    cfg = tmp_path / "dp.toml"
    cfg.write_text("[dp]\ncontrol_resolution = [11, 11]\nstage_stop_m = 1.4\n")
    pol = tmp_path / "p.npz"
    args = ap.parse_args(["policy", "--config", str(cfg), "--out", str(pol)])
    assert args.func(args) == 0
    assert "stages" in capsys.readouterr().out
    out = tmp_path / "rec.json"
    args = ap.parse_args(
        ["recover", "--initial", "1.1", "0.7", "--policy", str(pol), "--out", str(out)]
    )
    assert args.func(args) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "psp-recovery/1" and doc["initial"] == [1.1, 0.7]
    tr = doc["trajectory"]
    assert len(tr["x"]) == len(tr["xdot"]) == len(tr["sigma"]) == len(tr["omega"]) + 1
    assert tr["x"][-1] == pytest.approx(1.4) and doc["parameters"]["stages"] == [0.9, 1.4, 0.01]
    assert set(doc["parameters"]["weights"]) == {"alpha", "beta", "gamma1", "gamma2"}
    cfg.write_text("control_resolution = [0, 11]\n")
    args = ap.parse_args(["policy", "--config", str(cfg), "--out", str(pol)])
    with pytest.raises(InvalidParameterError, match="control_resolution"):
        args.func(args)
