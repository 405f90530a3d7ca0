"""The least-squares solver with linear limits behind the keyed CoM planes (issue 9)."""

import numpy as np
import pytest

from psp_opt.planning.keyed_slopes import least_squares_with_limits, nnls


def _random_problem(seed: int, n: int = 4, rows: int = 12, limits: int = 10):
    rng = np.random.default_rng(seed)
    lhs = rng.normal(size=(rows, n))
    rhs = rng.normal(size=rows) * 3.0
    G = rng.normal(size=(limits, n))
    h = rng.uniform(0.1, 1.0, size=limits)  # x = 0 is inside: a feasible problem
    return lhs, rhs, G, h


@pytest.mark.parametrize("seed", range(6))
def test_the_solution_is_the_constrained_minimum(seed):
    lhs, rhs, G, h = _random_problem(seed)
    x, cert = least_squares_with_limits(lhs, rhs, G, h)
    assert cert is None
    assert np.all(G @ x <= h + 1e-9)
    # KKT: the gradient is a non-negative combination of the active limits' normals
    grad = lhs.T @ (lhs @ x - rhs)
    active = np.flatnonzero(G @ x > h - 1e-9)
    lam = nnls(G[active].T, -grad) if active.size else np.zeros(0)
    assert np.linalg.norm(grad + G[active].T @ lam) < 1e-8 * max(1.0, np.linalg.norm(grad))
    # and no feasible point nearby does better
    rng = np.random.default_rng(seed + 100)
    cost = np.sum((lhs @ x - rhs) ** 2)
    for _ in range(200):
        y = x + rng.normal(size=x.size) * 0.05
        if np.all(G @ y <= h):
            assert np.sum((lhs @ y - rhs) ** 2) >= cost - 1e-12


def test_contradicting_limits_come_with_a_certificate():
    lhs, rhs = np.eye(2), np.zeros(2)
    # x0 >= 1 and x0 + x1 <= 0 and x1 <= -0.5 ... and x1 >= 0: no x
    G = np.array([[-1.0, 0.0], [1.0, 1.0], [0.0, -1.0], [0.0, 1.0]])
    h = np.array([-1.0, 0.0, 0.0, 5.0])
    x, y = least_squares_with_limits(lhs, rhs, G, h)
    assert x is None
    assert np.all(y >= 0) and np.linalg.norm(y @ G) < 1e-9 * np.abs(y).sum() and y @ h < 0
    assert y[3] < 1e-12  # the limit that plays no part is not named


def test_nnls_matches_the_unconstrained_solution_when_it_is_positive():
    rng = np.random.default_rng(3)
    C = rng.normal(size=(8, 3))
    z = np.array([0.5, 1.0, 2.0])
    assert np.allclose(nnls(C, C @ z), z, atol=1e-10)
