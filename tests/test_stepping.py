"""The recovery horizon (psp_opt.control.stepping) against independent computations.

* the chain's closed-form pendulum against numerical integration (solve_ivp);
* the NLP's optimum against a brute-force grid over the decisions of a one-step horizon;
* every returned horizon re-checked here, with numpy written in this file, against the
  constraints it claims (swing time, step width and length, leg length, feet on blocks,
  terminal orbital energy).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from psp_opt.control.stepping import RecoveryProblem, StepTarget, may_stall, solve_recovery
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain

K = 2  # the pushed step


def _plan(kind="flat"):
    return plan_walk(make_terrain(kind, 8, 0), 8)


def _problem(plan, dv_W, n_steps, flywheel=0.0):
    """Recovery problem at mid single support of step K after a velocity change dv_W (2,)."""
    st = plan.steps[K]
    ta, tb = next((a, b) for m, a, b, ks in plan.modes if m != "dual" and tuple(ks) == (K,))
    t0 = 0.5 * (ta + tb)
    S = plan.samples
    i = int(np.searchsorted(S.t_s, t0))
    p, v = S.com_W[i].copy(), S.com_velocity_W[i].copy()
    v[:2] += dv_W
    targets = []
    for j in range(K + 1, K + 1 + n_steps):
        s = plan.steps[j]
        dur = s.transition_time_s - plan.steps[j - 1].transition_time_s
        targets.append(
            StepTarget(
                1.0 if s.stance == "left" else -1.0,
                s.heading_rad,
                s.foot_W,
                (s.surface.a, s.surface.b, s.surface.c),
                float(dur) if math.isfinite(dur) else math.nan,
                s.block_index,
            )
        )
    last = plan.steps[K + n_steps]
    half = st.transition_time_s - tb
    return RecoveryProblem(
        S.t_s[i],
        p,
        v,
        st.foot_W,
        (st.surface.a, st.surface.b, st.surface.c),
        st.heading_rad,
        plan.steps[K - 1].liftoff_time_s,
        tuple(targets),
        last.apex_velocity_mps,
        last.lateral_apex_offset_m,
        half,
        S.t_s[i] + half + 0.004,
        flywheel,
        terminal_transition_W=last.transition_com_W,
    )


def _lip(P, V, piv, w, d):
    """Numerically integrated LIP, both horizontal axes."""
    sol = solve_ivp(
        lambda t, y: [y[2], y[3], w * w * (y[0] - piv[0]), w * w * (y[1] - piv[1])],
        (0.0, d),
        [P[0], P[1], V[0], V[1]],
        rtol=1e-11,
        atol=1e-12,
    )
    return sol.y[:2, -1], sol.y[2:, -1]


def _replay(problem, plan_, robot):
    """Switch states (P, V) (N, 2) of a horizon by numerical integration (independent): each
    stance is the pendulum about its foot, about the foot shifted by the horizon's pivot shift
    from the end of the dual support after its switch to the start of the next one."""
    g = robot.gravity_mps2
    u = problem.stance_foot_W
    h0 = problem.stance_surface[0] * u[0] + problem.stance_surface[1] * u[1]
    w = math.sqrt(g / (h0 + problem.stance_surface[2] - u[2]))
    th = problem.stance_heading_rad
    e, n = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    P, V, t = problem.com_W[:2], problem.com_velocity_W[:2], problem.t0_s
    out, surfaces = [], []
    R = plan_.pivot_shifts_m
    surf = problem.stance_surface
    n_steps = len(problem.steps)
    for j, T in enumerate(plan_.switch_times_s):
        piv = u[:2] + R[j, 0] * e + R[j, 1] * n
        # unforced first: the dual support after a switch, or up to the swing's lift-off
        free = max(problem.swing_liftoff_s - t, 0.0) if j == 0 else problem.half_ds_s
        P, V = _lip(P, V, u[:2], w, free)
        P, V = _lip(P, V, piv, w, T - problem.half_ds_s - t - free)
        P, V = _lip(P, V, u[:2], w, problem.half_ds_s)
        out.append((P.copy(), V.copy()))
        st = problem.steps[j]
        z_sw = surf[0] * P[0] + surf[1] * P[1] + surf[2]
        a, b, c = st.surface
        Q = problem.terminal_transition_W
        if j == n_steps - 1 and np.all(np.isfinite(Q)) and problem.terminal_apex_velocity_mps > 0:
            # the terminal surface: through the switch point and the plan's next transition
            # point, with the planned slope across the heading (a 3 x 3 linear system)
            A = np.array([[P[0], P[1], 1.0], [Q[0], Q[1], 1.0], [st.n[0], st.n[1], 0.0]])
            a, b, c = np.linalg.solve(A, [z_sw, Q[2], st.n @ (a, b)])
        else:  # a re-placed step's surface passes through its switch point
            c = z_sw - a * P[0] - b * P[1]
        surf = (a, b, c)
        surfaces.append((surf, z_sw))
        u = plan_.footholds_W[j]
        w = math.sqrt(g / (a * u[0] + b * u[1] + c - u[2]))
        e, n, t = st.e, st.n, T
    return out, w, surfaces


def _check(problem, sol, robot, terrain):
    """Independent check of a horizon's constraints; returns the list of violations."""
    bad = []
    states, w_last, surfaces = _replay(problem, sol, robot)
    (a, b, c), z_sw = surfaces[-1]
    Q = problem.terminal_transition_W
    if np.all(np.isfinite(Q)) and abs(a * Q[0] + b * Q[1] + c - Q[2]) > 1e-9:
        bad.append(("rejoin", len(problem.steps)))  # back on the plan's surfaces at Q
    feet = [problem.stance_foot_W, *sol.footholds_W]
    T = [problem.t0_s, *sol.switch_times_s]
    half = problem.half_ds_s
    for j, st in enumerate(problem.steps):
        u0, u1 = feet[j], feet[j + 1]
        lift = problem.swing_liftoff_s if j == 0 else T[j] + problem.ds_after_s
        if T[j + 1] - half - lift < robot.min_swing_time_s - 1e-6:
            bad.append(("swing", j))
        width = st.side * float(st.n @ (u1[:2] - u0[:2]))
        if not robot.step_width_min_m - 1e-6 <= width <= robot.step_width_max_m + 1e-6:
            bad.append(("width", j))
        if np.linalg.norm(u1[:2] - u0[:2]) > robot.step_length_max_m + 1e-6:
            bad.append(("length", j))
        blk = terrain.blocks[sol.blocks[j]]
        if not blk.contains(u1[0], u1[1]) or abs(blk.height_at(u1[0], u1[1]) - u1[2]) > 1e-9:
            bad.append(("block", j))
        P = states[j][0]
        z = surfaces[j][1]
        for u in (u0, u1):
            leg = math.sqrt(float(np.sum((P - u[:2]) ** 2)) + (z - u[2]) ** 2)
            if not robot.leg_length_min_m <= leg <= robot.leg_length_max_m:
                bad.append(("leg", j))
    P, V = states[-1]
    e = problem.steps[-1].e
    q, qd = float(e @ (P - feet[-1][:2])), float(e @ V)
    v_term = problem.terminal_apex_velocity_mps
    if abs(qd * qd - w_last**2 * q * q - v_term**2) > 3e-3:
        bad.append(("energy", len(problem.steps)))
    return bad


@pytest.mark.parametrize("dv", [(0.0, 0.0), (0.4, 0.0), (0.0, 0.4), (0.0, -0.3)])
def test_horizon_is_feasible_and_its_dynamics_match_integration(dv):
    plan = _plan("convex")
    problem = _problem(plan, np.array(dv), 3, flywheel=0.06)
    sol = solve_recovery(problem, plan.robot, plan.terrain)
    assert sol.feasible, sol.violations
    assert _check(problem, sol, plan.robot, plan.terrain) == []
    if dv == (0.0, 0.0):  # nothing to recover: the plan's own footholds
        planned = np.array([plan.steps[j].foot_W for j in range(K + 1, K + 4)])
        assert np.abs(sol.footholds_W - planned).max() < 2e-3


def test_larger_pushes_need_more_than_the_plan_and_huge_ones_are_refused():
    plan = _plan("flat")
    sol = solve_recovery(_problem(plan, np.array([0.0, 3.0]), 3), plan.robot, plan.terrain)
    assert not sol.feasible and sol.worst_constraint
    moved = solve_recovery(_problem(plan, np.array([0.0, 0.6]), 3), plan.robot, plan.terrain)
    assert moved.feasible
    assert moved.footholds_W[0, 1] - plan.steps[K + 1].foot_W[1] > 0.1  # a wider step


def test_one_step_optimum_against_brute_force():
    """N = 1, no flywheel: the decisions are T_1 and the foot (x, y); the terminal energy
    fixes one of them. A grid over (T_1, y) with x solved from the energy condition (closed
    form) finds the cheapest admissible point (terminal lateral offset and velocity at the
    apex within 2 cm and 2 cm x omega); the NLP must be at least as cheap, and close."""
    plan = _plan("flat")
    problem = _problem(plan, np.array([0.25, 0.15]), 1)
    sol = solve_recovery(problem, plan.robot, plan.terrain)
    assert sol.feasible
    st = problem.steps[0]
    robot = plan.robot
    u0 = problem.stance_foot_W
    w0 = math.sqrt(robot.gravity_mps2 / (problem.stance_surface[2] - u0[2]))
    w1 = math.sqrt(robot.gravity_mps2 / st.surface[2])
    e = st.e
    best = math.inf
    for T1 in np.linspace(problem.earliest_switch_s, problem.t0_s + 0.8, 161):
        d = T1 - problem.t0_s
        ch, sh = math.cosh(w0 * d), math.sinh(w0 * d)
        x = problem.com_W[:2] - u0[:2]
        P = u0[:2] + x * ch + problem.com_velocity_W[:2] / w0 * sh
        V = x * w0 * sh + problem.com_velocity_W[:2] * ch
        qd = float(e @ V)
        rad = qd * qd - problem.terminal_apex_velocity_mps**2
        if rad < 0 or qd <= 0:
            continue
        xf = float(e @ P) + math.sqrt(rad) / w1  # Eq. (16): energy met exactly
        for yf in np.linspace(-0.6, 0.6, 241):
            u = np.array([xf, yf, 0.0])
            lat = float(st.n @ (P - u[:2]))
            latd = float(st.n @ V)
            q = float(e @ (P - u[:2]))
            tau = math.atanh(min(max(-q * w1 / qd, 0.0), 0.99)) / w1
            zeta = lat * math.cosh(w1 * tau) + latd / w1 * math.sinh(w1 * tau)
            vel = lat * w1 * math.sinh(w1 * tau) + latd * math.cosh(w1 * tau)
            err = zeta - problem.terminal_lateral_m
            if abs(err) > 0.02 or abs(vel) > 0.02 * w1:  # the terminal lateral condition
                continue
            # ... and every other constraint (checked last: it is the slow one)
            fake = type(sol)(np.array([T1]), u[None, :], (0,), 0.0, True, {}, "", np.zeros((1, 2)))
            if _check(problem, fake, robot, plan.terrain):
                continue
            cost = 100.0 * float(np.sum((u[:2] - st.planned_foot_W[:2]) ** 2))
            cost += 200.0 * (err**2 + (vel / w1) ** 2)
            best = min(best, cost)
    assert math.isfinite(best)
    assert sol.cost <= best + 1e-6
    assert sol.cost >= 0.5 * best  # the grid is fine enough to get close


def test_contact_cones_against_the_angle_and_the_force_they_stand_for():
    """leg_cone's sign is that of atan(mu) minus the leg's angle to the face normal;
    transfer_cone's that of mu (g + a_z) - |a_xy| for a quintic's peak acceleration, which
    is 1.5 times the mean for a velocity change with zero end accelerations (the cone assumes
    the larger TRANSFER_PEAK)."""
    from psp_opt.control.contact_cones import (
        QUINTIC_PEAK,
        TRANSFER_PEAK,
        leg_cone,
        transfer_cone,
    )
    from psp_opt.planning.multicontact import quintic_coefficients, quintic_eval

    rng = np.random.default_rng(5)
    for _ in range(200):
        d = np.r_[rng.uniform(-0.9, 0.9, 2), rng.uniform(0.5, 1.2)]
        face = (*rng.uniform(-0.4, 0.4, 2), 0.0)
        mu = rng.uniform(0.3, 1.2)
        nrm = np.array([-face[0], -face[1], 1.0]) / math.hypot(1.0, face[0], face[1])
        angle = math.acos(d @ nrm / np.linalg.norm(d))
        assert (leg_cone(d, face, mu) >= 0) == (angle <= math.atan(mu))
    # the quintic's peak: a velocity change dv over T with zero end accelerations
    c = quintic_coefficients(
        np.zeros(1), np.zeros(1), np.zeros(1), np.array([0.5]), np.ones(1), np.zeros(1), 1.0
    )
    _, _, acc = quintic_eval(c, np.linspace(0.0, 1.0, 2001))
    assert np.max(np.abs(acc)) == pytest.approx(QUINTIC_PEAK, rel=1e-3)
    assert TRANSFER_PEAK >= QUINTIC_PEAK
    g = 9.81
    for _ in range(200):
        va, vc = rng.uniform(-2.5, 2.5, 2), rng.uniform(-2.5, 2.5, 2)
        sa, sc = (*rng.uniform(-0.6, 0.6, 2), 0.0), (*rng.uniform(-0.6, 0.6, 2), 0.0)
        dur, mu = rng.uniform(0.05, 0.4), rng.uniform(0.3, 1.2)
        a_xy = TRANSFER_PEAK * (vc - va) / dur
        a_z = TRANSFER_PEAK * ((vc @ sc[:2]) - (va @ sa[:2])) / dur
        inside = g + a_z >= 0 and np.linalg.norm(a_xy) <= mu * (g + a_z)
        cone, support = transfer_cone(va, sa, vc, sc, dur, g, mu)
        assert (cone >= 0 and support >= 0) == inside


def test_other_block_combinations_are_nearby_reachable_and_not_the_planned_ones():
    """The horizon's fall-back block combinations (stepping.block_combinations): never the
    planned one, each foot's block near its planned foothold, consecutive blocks within a
    step length of each other (corner to face), the free feet's nearest first."""
    from psp_opt.control.stepping import BLOCK_RADIUS_M, MAX_BLOCK_COMBINATIONS, block_combinations
    from psp_opt.control.viability_blocks import gap

    plan = _plan("convex")
    problem = _problem(plan, np.array([1.5, 0.0]), 3)
    planned = tuple(st.block_index for st in problem.steps)
    blocks, reach = plan.terrain.blocks, plan.robot.step_length_max_m
    free = [st.planned_foot_W[:2] + np.array([0.3, 0.0]) for st in problem.steps]
    combos = block_combinations(problem, plan.robot, plan.terrain, free)
    assert 0 < len(combos) <= MAX_BLOCK_COMBINATIONS and planned not in combos
    for c in combos:
        pts = [problem.stance_foot_W[:2][None]] + [blocks[b].corners_W[:, :2] for b in c]
        for j, b in enumerate(c):
            assert gap(blocks[b], problem.steps[j].planned_foot_W[:2][None]) <= BLOCK_RADIUS_M
            assert gap(blocks[b], pts[j]) <= reach
    dist = [sum(gap(blocks[b], free[j][None]) for j, b in enumerate(c)) for c in combos]
    assert dist == sorted(dist) or np.allclose(np.diff(dist).clip(max=0), 0.0, atol=1e-3)


def test_steps_back_are_tried_only_when_the_com_may_stall():
    """A forward or sideways push leaves the CoM passing its foot whatever the flywheel does
    (no step back can be made); a 1.6 m/s backward one turns it back before the foot."""
    plan = _plan("flat")
    rb = plan.robot
    g, r_max = rb.gravity_mps2, 0.6 * rb.flywheel_torque_max_nm / (rb.mass_kg * rb.gravity_mps2)
    for dv in ((3.0, 0.0), (0.0, 2.5), (0.0, 0.0)):
        assert not may_stall(_problem(plan, np.array(dv), 3, flywheel=r_max), g)
    assert may_stall(_problem(plan, np.array([-1.6, 0.0]), 3, flywheel=r_max), g)


def test_a_failing_search_solves_each_start_once(monkeypatch):
    """A forward push too large to recover: every start and block choice is tried, none twice
    (a fast CoM passes the middle of the step before the earliest switch: the midway start is
    the early one)."""
    import psp_opt.control.stepping_solver as solver

    solve, seen = solver.HorizonSolver.solve, []

    def recording(self, prm, T0, U0):
        blocks = tuple(tuple(np.ravel(st["offset"])) for st in prm["steps"])
        seen.append((blocks, prm["steps"][0]["approach"], T0.tobytes(), U0.tobytes()))
        return solve(self, prm, T0, U0)

    monkeypatch.setattr(solver.HorizonSolver, "solve", recording)
    plan = _plan("flat")
    sol = solve_recovery(_problem(plan, np.array([3.0, 0.0]), 3), plan.robot, plan.terrain)
    assert not sol.feasible
    assert len(seen) >= 2 and len(set(seen)) == len(seen)


def test_a_swing_foot_of_finite_speed_reaches_its_foothold_by_the_touchdown():
    """Flat ground, 0.4 m/s to the swing side at mid-stance: the free horizon moves the first
    foothold 0.23 m from the planned one and lands 0.05 s later (4.4 m/s). With a swing
    foot of 1 m/s heading to the planned foothold, the first foothold lies within 1 m/s
    times the time left to its touchdown (``T_1 - half - t0``) of it, the constraint binds
    (a later, narrower landing), and the horizon passes this file's own checks."""
    from dataclasses import replace

    plan = _plan("flat")
    problem = _problem(plan, np.array([0.0, 0.4]), 3, flywheel=0.06)
    target = plan.steps[K + 1].foot_W.copy()
    free = solve_recovery(problem, plan.robot, plan.terrain)
    assert free.feasible
    left_free = free.switch_times_s[0] - problem.half_ds_s - problem.t0_s
    moved_free = np.linalg.norm(free.footholds_W[0, :2] - target[:2])
    assert moved_free > 1.0 * left_free + 0.1  # out of the slow foot's reach
    slow = replace(problem, swing_target_W=target, swing_speed_max_mps=1.0)
    sol = solve_recovery(slow, plan.robot, plan.terrain)
    assert sol.feasible, sol.violations
    left = sol.switch_times_s[0] - slow.half_ds_s - slow.t0_s
    moved = np.linalg.norm(sol.footholds_W[0, :2] - target[:2])
    assert moved <= 1.0 * left + 1e-6
    assert moved == pytest.approx(1.0 * left, abs=2e-3) and left > left_free + 0.05  # binding
    assert _check(slow, sol, plan.robot, plan.terrain) == []
    with pytest.raises(Exception, match="swing_speed_max_mps"):
        replace(problem, swing_speed_max_mps=0.0)
