"""The planner's fast paths compute the very numbers of the general code they stand for.

Each fast path (batched per dual-support phase, component by component, or calling a
library routine without its wrapper) is compared bit for bit with the general routine on
random input; bench/bench_plan_speed.py compares whole plans with an earlier commit.
"""

from __future__ import annotations

import numpy as np
import pytest

from psp_opt.planning.multicontact import (
    dual_support_moments,
    split_contact_forces,
    split_dual_support,
)


def _phases(seed: int, K: int = 5, S: int = 17):
    """Random feet, normals (K + 1, 3) and CoM states (K, S, 3) of K dual-support phases."""
    rng = np.random.default_rng(seed)
    feet = rng.normal(size=(K + 1, 3)) * [0.4, 0.3, 0.1]
    normals = rng.normal(size=(K + 1, 3)) * 0.2 + [0.0, 0.0, 1.0]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    com = feet[:-1, None, :] + rng.normal(size=(K, S, 3)) * 0.2 + [0.0, 0.0, 0.9]
    return feet, normals, com, rng.normal(size=(K, S, 3)) * 3.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_batched_splits_are_split_contact_forces(seed):
    """The batched splits give split_contact_forces' forces, torques and shares bit for bit,
    and the retiming's moments (A + lam B) its torques to rounding."""
    feet, normals, com, acc = _phases(seed)
    K, S = com.shape[:2]
    rows = np.repeat(np.arange(K), S)
    forces, torque, lam = split_contact_forces(
        com.reshape(-1, 3),
        acc.reshape(-1, 3),
        feet[rows],
        feet[rows + 1],
        normals[rows],
        normals[rows + 1],
        31.0,
        9.81,
    )
    moment = dual_support_moments(
        np.moveaxis(com, -1, 0), np.moveaxis(acc, -1, 0), feet, 31.0, 9.81
    )
    got = np.stack([m.reshape(-1) for m in moment], axis=1)
    # A + lam B (the internal force along the feet's line has no moment): equal to rounding
    np.testing.assert_allclose(got, -torque, rtol=0.0, atol=1e-12 * np.abs(torque).max())
    assert np.abs(torque).max() > 0.0
    f2, tq2, lam2 = split_dual_support(
        com.reshape(-1, 3), acc.reshape(-1, 3), rows, feet, normals, 31.0, 9.81
    )
    assert np.array_equal(f2, forces) and np.array_equal(tq2, torque)
    assert np.array_equal(lam2, lam) and 0.0 < lam.mean() < 1.0


def test_polynomial_roots_are_numpy_eigvals_of_the_companion_matrix():
    from psp_opt.planning.transition import _polynomial_roots

    rng = np.random.default_rng(3)
    for trial in range(200):
        c = rng.normal(size=5) * 10.0 ** rng.integers(-3, 4, size=5)
        if trial % 7 == 0:
            c[-1] = 0.0  # a root at 0, dropped
        p = np.trim_zeros(c, "b")
        A = np.zeros((p.size - 1, p.size - 1))
        A[np.arange(1, p.size - 1), np.arange(p.size - 2)] = 1.0
        A[0, :] = -p[1:] / p[0]
        want = np.linalg.eigvals(A).astype(complex).tolist()
        assert _polynomial_roots(c.tolist()) == want
    assert _polynomial_roots([2.0, 0.0]) == []


@pytest.mark.parametrize("kind", ["stairs", "circular", "convex"])
def test_block_index_at_is_the_highest_block_containing_the_point(kind):
    from psp_opt.terrain.blocks import BOUNDS_FILTER_MIN_BLOCKS
    from psp_opt.terrain.generators import make_terrain

    terrain = make_terrain(kind, 25, 1)
    assert len(terrain.blocks) > BOUNDS_FILTER_MIN_BLOCKS  # the filtered path
    corners = np.concatenate([b.corners_W[:, :2] for b in terrain.blocks])
    rng = np.random.default_rng(4)
    pts = np.concatenate(
        [
            rng.uniform(corners.min(axis=0) - 0.2, corners.max(axis=0) + 0.2, size=(300, 2)),
            corners + rng.normal(size=corners.shape) * 1e-9,  # on the edges
        ]
    )
    hits = 0
    for x, y in pts.tolist():
        inside = [i for i, b in enumerate(terrain.blocks) if b.contains(x, y)]
        heights = [terrain.blocks[i].height_at(x, y) for i in inside]
        want = inside[int(np.argmax(heights))] if inside else None
        assert terrain.block_index_at(x, y) == want
        hits += want is not None
    assert hits > 100


def test_quintic_eval_rows_is_quintic_eval_bit_for_bit():
    from psp_opt.planning.multicontact import quintic_eval, quintic_eval_rows

    rng = np.random.default_rng(5)
    coeffs = rng.normal(size=(40, 6, 3)) * 10.0 ** rng.integers(-2, 3, size=(40, 6, 1))
    t = rng.uniform(0.0, 0.3, size=40)
    for got, want in zip(quintic_eval_rows(coeffs, t), quintic_eval(coeffs, t), strict=True):
        assert got.shape == (40, 3) and np.array_equal(got, want)


def _ds_residuals_by_solve(ends, normals, half, stretches, m, g, n_pts=12):
    """The dual-support phases' largest flywheel moments with the quintic solved by
    ``np.linalg.solve`` (what :func:`psp_opt.planning.schedule._ds_residuals` writes in
    closed form) and evaluated by :func:`split_contact_forces`, row by row."""
    from psp_opt.planning.multicontact import quintic_coefficients, quintic_eval

    E = ends.states
    K, M = E.shape[0], stretches.shape[1]
    out = np.empty((K, M))
    for k in range(K):
        for i in range(M):
            T = 2 * half[k] + stretches[k, i]
            coeffs = quintic_coefficients(*E[k], T)
            tau = np.linspace(0.0, 1.0, n_pts) * T
            p, _, a = quintic_eval(coeffs, tau)
            f1, f2 = ends.feet_W[k], ends.feet_W[k + 1]
            n1, n2 = normals[k], normals[k + 1]
            _, torque, _ = split_contact_forces(p, a, f1, f2, n1, n2, m, g)
            out[k, i] = np.abs(torque).max()
    return out


@pytest.mark.parametrize("kind", ["convex", "inclined", "circular"])
def test_the_retiming_costs_are_the_solved_quintics_moments(kind):
    """The retiming's batch of candidate dual supports (closed-form quintics) gives the
    largest flywheel moment of each candidate as a quintic solved by LU and split sample by
    sample does, to 1e-9 relative."""
    from psp_opt.model.contact import Stance
    from psp_opt.planning.heuristic_steps import design_heuristic_steps
    from psp_opt.planning.keyframes import footholds_from_terrain, heuristic_keyframes
    from psp_opt.planning.options import PlannerOptions
    from psp_opt.planning.schedule import DS_STRETCH_CANDIDATES, _ds_residuals, _phase_ends
    from psp_opt.robot import RobotDescription
    from psp_opt.terrain.generators import make_terrain

    robot, opt = RobotDescription(), PlannerOptions()
    terrain = make_terrain(kind, 6, 3)
    hints = footholds_from_terrain(terrain, 6)
    kfs = heuristic_keyframes(terrain, hints)
    designs = design_heuristic_steps(terrain, hints, kfs, robot, opt, Stance.RIGHT)
    normals = [terrain.blocks[d.hint.block_index].normal_W for d in designs]
    half = np.full(len(designs) - 1, opt.dual_support_half_s)
    ends = _phase_ends(designs, half)
    stretches = DS_STRETCH_CANDIDATES[None, :] * half[:, None]
    fast = _ds_residuals(ends, half, stretches, robot.mass_kg, robot.gravity_mps2)
    ref = _ds_residuals_by_solve(ends, normals, half, stretches, robot.mass_kg, robot.gravity_mps2)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kind", ["convex", "concave", "inclined", "circular"])
def test_every_step_s_omega_is_the_fixed_point_of_its_surface(kind):
    """The secant-accelerated fixed point: each designed step's omega is sqrt(g / h) with h
    the height of its own CoM surface above its foot, to 1e-11 1/s."""
    from psp_opt.planning import plan_walk
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain(kind, 12, 5), 12)
    g = plan.robot.gravity_mps2
    for s in plan.steps[1:]:
        x, y, z = s.foot_W.tolist()
        h = s.surface.a * x + s.surface.b * y + s.surface.c - z
        assert abs(s.omega - np.sqrt(g / h)) < 1e-11, (s.index, s.omega, np.sqrt(g / h))
