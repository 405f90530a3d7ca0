"""Closed-form transitions, lateral placement and dual-support phases against independent checks."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from psp_opt.errors import InfeasiblePlanError
from psp_opt.model import CoMSurface
from psp_opt.planning.arc import SingleSupportArc, arc_states
from psp_opt.planning.lateral import lateral_foot
from psp_opt.planning.multicontact import (
    cone_components,
    quintic_coefficients,
    quintic_coefficients_batch,
    quintic_eval,
    split_contact_forces,
)
from psp_opt.planning.transition import (
    NextOrbit,
    find_transition,
    find_transition_numerical,
    guard_value,
    time_to_apex,
)

G = 9.81


def _arc(v0=(0.6, 0.0), foot=(0.0, -0.08), h=1.0, p0=(0.0, 0.0)):
    surf = CoMSurface(0.0, 0.0, h)
    f = np.array([foot[0], foot[1], 0.0])
    p = np.array([p0[0], p0[1], h])
    v = np.array([v0[0], v0[1], 0.0])
    return SingleSupportArc(0.0, p, v, f, surf, surf.omega(f))


@pytest.mark.parametrize(("v1", "f1", "w1"), [(0.6, 0.4, 3.13), (0.45, 0.35, 2.9), (0.8, 0.5, 3.4)])
def test_straight_transition_equals_quadratic_closed_form(v1, f1, w1):
    arc = _arc()
    w0, v0, f0 = arc.omega, 0.6, 0.0
    t = find_transition(arc, NextOrbit(0.0, f1, w1, v1**2), 0.0)
    x = arc.state_at(t)[0][0]
    # DESIGN.md: v0^2 + w0^2 (x - f0)^2 = v1^2 + w1^2 (x - f1)^2, root between the feet
    qa = w0**2 - w1**2
    qb = -2 * w0**2 * f0 + 2 * w1**2 * f1
    qc = v0**2 + w0**2 * f0**2 - v1**2 - w1**2 * f1**2
    roots = [-qc / qb] if abs(qa) < 1e-12 else np.roots([qa, qb, qc]).real
    xs = [r for r in roots if f0 < r < f1]
    assert len(xs) == 1
    assert abs(x - xs[0]) < 1e-10


def test_closed_form_agrees_with_numerical_fallback_when_turning():
    arc = _arc(v0=(0.55, 0.05))
    nxt = NextOrbit(math.radians(8.0), 0.42, 3.05, 0.5**2)
    t_cf = find_transition(arc, nxt, 0.0)
    t_num = find_transition_numerical(arc, nxt, 0.0)
    assert abs(t_cf - t_num) < 1e-10
    assert abs(guard_value(arc, nxt, [t_cf])[0]) < 1e-10


def test_unjoinable_orbits_raise_naming_the_step():
    arc = _arc(v0=(0.3, 0.0))
    # the next foot is so far ahead that even at huge speed the orbit meets nothing valid
    with pytest.raises(InfeasiblePlanError, match="orbit_intersection at step 7"):
        find_transition(arc, NextOrbit(0.0, 0.4, 3.13, 3.0**2), 0.0, step=7)


def test_lateral_foot_zeroes_lateral_velocity_at_apex():
    w, l_t, ld_t, T = 3.1, 0.05, 0.21, 0.31
    lf = lateral_foot(l_t, ld_t, w, T)
    sol = solve_ivp(
        lambda t, s: [s[1], w**2 * (s[0] - lf)], (0, T), [l_t, ld_t], rtol=1e-12, atol=1e-12
    )
    assert abs(sol.y[1, -1]) < 1e-9


def test_time_to_apex_by_integration():
    w = 3.13
    for s0, sd0, energy in [
        (-0.2, 0.7, 0.7**2 - (w * 0.2) ** 2),
        (-0.3, 0.5, 0.25 - (w * 0.3) ** 2),
    ]:
        T = time_to_apex(s0, sd0, w, energy)
        sol = solve_ivp(lambda t, s: [s[1], w**2 * s[0]], (0, T), [s0, sd0], rtol=1e-12, atol=1e-12)
        if energy > 0:
            assert abs(sol.y[0, -1]) < 1e-9  # over the foot
        else:
            assert abs(sol.y[1, -1]) < 1e-9  # turned around
    assert math.isinf(time_to_apex(-0.2, w * 0.2, w, 0.0))


def test_quintic_matches_both_ends():
    rng = np.random.default_rng(3)
    x0, v0, a0, x1, v1, a1 = rng.normal(size=(6, 3))
    c = quintic_coefficients(x0, v0, a0, x1, v1, a1, 0.2)
    p, v, a = quintic_eval(c, [0.0, 0.2])
    np.testing.assert_allclose(
        [p[0], v[0], a[0], p[1], v[1], a[1]], [x0, v0, a0, x1, v1, a1], atol=1e-10
    )
    cb = quintic_coefficients_batch(x0, v0, a0, x1, v1, a1, np.array([0.2, 0.3]))
    np.testing.assert_allclose(cb[0], c, atol=1e-12)
    # derivatives by finite differences
    ts = np.linspace(0.01, 0.19, 5)
    h = 1e-6
    pp, vv, aa = quintic_eval(c, ts)
    np.testing.assert_allclose(
        (quintic_eval(c, ts + h)[0] - quintic_eval(c, ts - h)[0]) / (2 * h), vv, atol=1e-6
    )
    np.testing.assert_allclose(
        (quintic_eval(c, ts + h)[1] - quintic_eval(c, ts - h)[1]) / (2 * h), aa, atol=1e-5
    )


def test_force_split_is_newton_euler_consistent_and_internal_force_is_momentless():
    rng = np.random.default_rng(0)
    com = np.array([[0.2, 0.0, 1.0]]) + 0.02 * rng.normal(size=(20, 3))
    acc = rng.normal(scale=1.0, size=(20, 3))
    f1, f2 = np.array([0.0, -0.1, 0.0]), np.array([0.4, 0.1, 0.2])
    n1 = np.array([0.0, 0.0, 1.0])
    n2 = np.array([math.sin(0.17), 0.0, math.cos(0.17)])
    m = 30.0
    forces, fly, lam = split_contact_forces(com, acc, f1, f2, n1, n2, m, G)
    total = m * (acc + np.array([0, 0, G]))
    np.testing.assert_allclose(forces.sum(axis=1), total, atol=1e-9)
    mom = np.cross(f1 - com, forces[:, 0]) + np.cross(f2 - com, forces[:, 1]) + fly
    np.testing.assert_allclose(mom, 0.0, atol=1e-9)
    assert np.all((lam >= 0) & (lam <= 1))
    # lam minimises the residual moment: no other lam in [0, 1] does better
    for i in range(5):
        best = np.linalg.norm(fly[i])
        for lt in np.linspace(0, 1, 101):
            res = np.cross(f1 - com[i], (1 - lt) * total[i]) + np.cross(f2 - com[i], lt * total[i])
            assert np.linalg.norm(res) >= best - 1e-9


def test_cone_components_split_each_force_into_normal_and_tangential_parts():
    """Per foot, f_n n + f_t rebuilds the force with f_t normal to n, |f_t| as returned; one
    normal per foot or one per sample."""
    rng = np.random.default_rng(5)
    forces = rng.normal(scale=200.0, size=(30, 2, 3))
    n1 = np.array([math.sin(0.2), 0.0, math.cos(0.2)])
    n2 = rng.normal(size=(30, 3))
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    parts = cone_components(forces, (n1, n2))
    for j, (n, (fn, ft)) in enumerate(zip((np.broadcast_to(n1, (30, 3)), n2), parts, strict=True)):
        for i in range(30):
            f = forces[i, j]
            tangential = f - float(np.dot(f, n[i])) * n[i]
            assert abs(float(np.dot(tangential, n[i]))) < 1e-9
            assert fn[i] == pytest.approx(float(np.dot(f, n[i])), abs=1e-9)
            assert ft[i] == pytest.approx(math.hypot(*tangential), abs=1e-9)


def test_batched_arcs_and_quintics_give_the_numbers_of_one_at_a_time():
    """The planner samples all arcs / all dual-support quintics at once: same floats."""
    rng = np.random.default_rng(3)
    arcs = []
    for k in range(4):
        surf = CoMSurface(*rng.uniform(-0.2, 0.2, 2), 1.0 + 0.1 * k)
        f = np.array([0.4 * k, rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)])
        p = np.array([0.4 * k - 0.1, 0.05, 0.0])
        p[2] = surf.height(p[0], p[1])
        v = np.array([0.6, rng.uniform(-0.2, 0.2), 0.0])
        v[2] = surf.a * v[0] + surf.b * v[1]
        arcs.append(SingleSupportArc(0.5 * k, p, v, f, surf, surf.omega(f)))
    index = rng.integers(0, 4, 50)
    t = rng.uniform(0.0, 0.6, 50)
    together = arc_states(arcs, index, t)
    for i in range(50):
        alone = arcs[index[i]].state([t[i]])
        for x, y in zip(together, alone, strict=True):
            assert np.array_equal(x[i], y[0])
        # the scalar path (math.cosh, not numpy's) agrees to rounding
        for x, y in zip(alone, arcs[index[i]].state_at(t[i]), strict=True):
            np.testing.assert_allclose(x[0], y, rtol=1e-14, atol=1e-14)
    ends = rng.normal(size=(6, 3, 3))  # (end quantity, phase, axis)
    durations = np.array([0.2, 0.17, 0.31])
    C = quintic_coefficients(*ends, durations)
    assert C.shape == (3, 6, 3)
    for k in range(3):
        assert np.array_equal(C[k], quintic_coefficients(*ends[:, k], durations[k]))
    tk = rng.uniform(0.0, 0.2, 7)
    for got, want in zip(quintic_eval(C[[1] * 7], tk), quintic_eval(C[1], tk), strict=True):
        assert np.array_equal(got, want)
