"""The pendulum model's closed forms against numerical integration of the moment balance."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from psp_opt.errors import InvalidParameterError
from psp_opt.model import (
    CoMSurface,
    moment_balance_residual,
    orbital_energy,
    pendulum_acceleration,
    point_foot_yaw_torque,
    propagate_1d,
    sigma_apex,
    sigma_general,
    time_to_crossing,
    time_to_position,
)

G = 9.81


def _acc_from_moment_balance(p, foot, surf, tau, m):
    """Solve (p - p_f) x m (p'' + g e_z) + tau = 0 with z'' = a x'' + b y'' for (x'', y'')."""

    def res(u):
        pdd = np.array([u[0], u[1], surf.a * u[0] + surf.b * u[1]])
        return moment_balance_residual(p, pdd, foot, tau, m, G)

    sol = least_squares(res, np.zeros(2), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert np.max(np.abs(sol.fun)) < 1e-9, "moment balance must be solvable"
    return np.array([sol.x[0], sol.x[1], surf.a * sol.x[0] + surf.b * sol.x[1]])


@pytest.mark.parametrize("tau_xy", [(0.0, 0.0), (2.0, -3.0), (-1.5, 4.0)])
def test_acceleration_equals_moment_balance(tau_xy):
    surf = CoMSurface(0.15, -0.08, 1.02)
    foot = np.array([0.3, -0.1, 0.05])
    p = np.array([0.42, 0.02, 0.0])
    p[2] = surf.height(p[0], p[1])
    m = 30.0
    tz = point_foot_yaw_torque(p - foot, *tau_xy)
    tau = (tau_xy[0], tau_xy[1], tz)
    acc = pendulum_acceleration(p, foot, surf, tau, m, G)
    np.testing.assert_allclose(acc, _acc_from_moment_balance(p, foot, surf, tau, m), atol=1e-9)
    np.testing.assert_allclose(moment_balance_residual(p, acc, foot, tau, m, G), 0.0, atol=1e-9)


def test_positive_pitch_torque_decelerates_forward_motion():
    surf = CoMSurface(0.0, 0.0, 1.0)
    foot = np.zeros(3)
    p = np.array([0.1, 0.0, 1.0])
    a0 = pendulum_acceleration(p, foot, surf, (0, 0, 0), 30.0)
    a1 = pendulum_acceleration(p, foot, surf, (0, 5.0, 0), 30.0)
    assert a1[0] < a0[0]


def _integrate_3d(p0, v0, foot, surf, tau_fn, m, t_end):
    def rhs(t, s):
        p, v = s[:3], s[3:]
        return np.concatenate([v, pendulum_acceleration(p, foot, surf, tau_fn(t, p), m, G)])

    return solve_ivp(
        rhs, (0, t_end), np.concatenate([p0, v0]), rtol=1e-11, atol=1e-12, dense_output=True
    )


def test_closed_form_matches_integration_without_torque():
    surf = CoMSurface(0.2, 0.05, 1.1)
    foot = np.array([0.0, 0.05, 0.12])
    p0 = np.array([-0.15, 0.12, 0.0])
    p0[2] = surf.height(p0[0], p0[1])
    v0 = np.array([0.7, -0.1, 0.0])
    v0[2] = surf.a * v0[0] + surf.b * v0[1]
    w = surf.omega(foot)
    sol = _integrate_3d(p0, v0, foot, surf, lambda t, p: (0, 0, 0), 1.0, 0.8)
    ts = np.linspace(0, 0.8, 9)
    for axis in (0, 1):
        st = propagate_1d(p0[axis], v0[axis], foot[axis], w, ts)
        np.testing.assert_allclose(st.position, sol.sol(ts)[axis], atol=1e-8)
        np.testing.assert_allclose(st.velocity, sol.sol(ts)[3 + axis], atol=1e-8)
    # the CoM stays on its surface
    z = sol.sol(ts)[2]
    np.testing.assert_allclose(z, surf.height(sol.sol(ts)[0], sol.sol(ts)[1]), atol=1e-8)


def test_constant_torque_is_a_shifted_pivot():
    m, tau_y = 2.0, 1.5
    surf = CoMSurface(0.0, 0.0, 1.0)
    foot = np.zeros(3)
    p0 = np.array([-0.2, 0.0, 1.0])
    v0 = np.array([0.8, 0.0, 0.0])
    w = surf.omega(foot)
    sol = _integrate_3d(p0, v0, foot, surf, lambda t, p: (0, tau_y, 0), m, 0.6)
    ts = np.linspace(0, 0.6, 7)
    st = propagate_1d(p0[0], v0[0], tau_y / (m * G), w, ts)
    np.testing.assert_allclose(st.position, sol.sol(ts)[0], atol=1e-8)
    np.testing.assert_allclose(st.velocity, sol.sol(ts)[3], atol=1e-8)


def test_sigma_is_invariant_on_the_nominal_orbit_and_signed():
    w, foot, v_apex = 3.13, 1.2, 0.6
    ts = np.linspace(-0.5, 0.5, 21)
    st = propagate_1d(foot, v_apex, foot, w, ts)
    np.testing.assert_allclose(
        sigma_apex(st.position, st.velocity, foot, w, v_apex), 0.0, atol=1e-12
    )
    # Eq. 7 through any point of the orbit gives the same manifold up to scale and sign
    s7 = sigma_general(st.position, st.velocity, st.position[3], st.velocity[3], foot, w)
    np.testing.assert_allclose(s7, 0.0, atol=1e-12)
    # Eq. 7 == (E0 / w^2)(E - E0) everywhere
    x, xd = np.meshgrid(np.linspace(0.9, 1.5, 7), np.linspace(0.1, 1.4, 7))
    e = orbital_energy(x, xd, foot, w)
    e0 = orbital_energy(1.0, 0.8, foot, w)
    np.testing.assert_allclose(
        sigma_general(x, xd, 1.0, 0.8, foot, w), e0 / w**2 * (e - e0), rtol=1e-10, atol=1e-12
    )
    # faster than planned -> sigma > 0, slower -> sigma < 0
    assert sigma_apex(1.1, 0.9, foot, w, v_apex) > 0 > sigma_apex(1.1, 0.5, foot, w, v_apex)
    # unforced disturbed motion keeps its sigma (energy conservation)
    st2 = propagate_1d(1.0, 0.75, foot, w, np.linspace(0, 0.4, 5))
    s = sigma_apex(st2.position, st2.velocity, foot, w, v_apex)
    np.testing.assert_allclose(s, s[0], rtol=1e-10)


@pytest.mark.parametrize(
    ("x0", "xd0", "x1"), [(0.9, 1.0, 1.4), (1.0, 0.2, 1.005), (1.5, -1.0, 1.0)]
)
def test_time_to_position_matches_integration(x0, xd0, x1):
    w, foot = 3.0, 1.2
    t = time_to_position(x0, xd0, x1, foot, w)
    assert math.isfinite(t)
    # the first time the integrated x'' = w^2 (x - x_f) reaches x1
    t_ivp = _ivp_first_time(x0, xd0, x1, foot, w)
    assert t_ivp is not None and t == pytest.approx(t_ivp, abs=1e-9)


@pytest.mark.parametrize(
    ("x0", "xd0", "x1", "direction"),
    [(1.5, -0.8, 1.45, -1.0), (1.5, -0.8, 1.45, 1.0), (1.5, -0.8, 1.6, 1.0), (1.0, 0.8, 1.3, 1.0)],
)
def test_time_to_crossing_counts_only_its_direction(x0, xd0, x1, direction):
    """An orbit that turns back (1.5 m, -0.8 m/s about a foot at 1.2 m turns at 1.34 m) passes
    1.45 m twice: the crossing time in each direction is the integrated one, and the velocity
    there has the asked sign."""
    w, foot = 3.0, 1.2
    t = time_to_crossing(x0, xd0, x1, foot, w, direction)
    assert math.isfinite(t)

    def crossing(_t, y):
        return y[0] - x1

    crossing.direction = direction
    crossing.terminal = True
    sol = solve_ivp(
        lambda _t, y: [y[1], w * w * (y[0] - foot)],
        (0.0, 5.0),
        [x0, xd0],
        events=[crossing],
        rtol=1e-12,
        atol=1e-14,
    )
    assert t == pytest.approx(float(sol.t_events[0][0]), abs=1e-9)
    assert direction * float(propagate_1d(x0, xd0, foot, w, t).velocity) > 0.0


def test_time_to_crossing_of_a_point_the_orbit_never_passes_that_way_is_inf():
    # the orbit turns back at 1.34 m: it never passes 1.3 m, nor 1.6 m moving backwards
    assert math.isinf(time_to_crossing(1.5, -0.8, 1.3, 1.2, 3.0, -1.0))
    assert math.isinf(time_to_crossing(1.5, -0.8, 1.6, 1.2, 3.0, -1.0))


def test_time_to_unreachable_position_is_inf():
    # turns back before reaching the foot: the integration never gets there either
    assert math.isinf(time_to_position(0.9, 0.3, 1.2, 1.2, 3.0))
    assert _ivp_first_time(0.9, 0.3, 1.2, 1.2, 3.0) is None


def _ivp_first_time(x0, xd0, x1, foot, w, t_max=5.0):
    """First time (s) at which the integrated 1-D pendulum reaches x1, None if never."""

    def reach(_t, y):
        return y[0] - x1

    reach.terminal = True
    sol = solve_ivp(
        lambda _t, y: [y[1], w * w * (y[0] - foot)],
        (0.0, t_max),
        [x0, xd0],
        events=[reach],
        rtol=1e-12,
        atol=1e-14,
    )
    return float(sol.t_events[0][0]) if sol.t_events[0].size else None


def test_surface_below_foot_is_rejected():
    with pytest.raises(InvalidParameterError, match="not above the foot"):
        CoMSurface(0.0, 0.0, 0.5).omega(np.array([0.0, 0.0, 0.6]))
    with pytest.raises(InvalidParameterError, match="finite"):
        CoMSurface(float("nan"), 0.0, 1.0)
