"""Viability limit (psp_opt.control.viability) against independent computations.

The checker below re-derives the reduced model from the module docstring's definition without
using the module: the push state is interpolated from the plan's samples, each stance is
propagated through its capture point ``xi = c + c'/w`` and convergent component ``zeta = c -
c'/w`` (``xi(t) = p + (xi0 - p) e^{w t}``, ``zeta(t) = p + (zeta0 - p) e^{-w t}``), the terminal
apex time is solved in closed form, and every constraint is evaluated on broadcast arrays, so a
brute-force grid over touchdown times, footholds and pivot shifts can use it too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline

from psp_opt.control.viability import (
    DIRECTIONS,
    ViabilityOptions,
    lip_propagate,
    viability_limit,
    viability_table,
)
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain

TOL = 1e-6


@pytest.fixture(scope="module")
def flat():
    return plan_walk(make_terrain("flat", 8, 0), 8)


# ---------------------------------------------------------------- independent checker ----------
def _frame(step):
    th = step.heading_rad
    return np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])


def push_state(plan, k, direction, phase):
    """Push time, CoM (2,), velocity before the push (2,) and push direction (2,)."""
    ((t0, t1),) = [(a, b) for m, a, b, s in plan.modes if m != "dual" and tuple(s) == (k,)]
    tp = t0 + phase * (t1 - t0)
    s = plan.samples  # cubic Hermite interpolation of the 5 ms samples (error ~1e-9 m)
    c = CubicHermiteSpline(s.t_s, s.com_W[:, :2], s.com_velocity_W[:, :2])(tp)
    v = CubicHermiteSpline(s.t_s, s.com_velocity_W[:, :2], s.com_acceleration_W[:, :2])(tp)
    e, n = _frame(plan.steps[k])
    stance_side = n if plan.steps[k].stance == "left" else -n
    d = {"forward": e, "backward": -e, "outward": stance_side, "inward": -stance_side}[direction]
    return tp, c, v, d


def violations(plan, k, direction, phase, dv, T, U, R, opt):
    """Largest violation (>0: violated) per constraint for recoveries broadcast over leading
    axes: ``T`` (..., N), ``U`` (..., N, 2), ``R`` (..., N, 2) (pivot shifts, stance frames)."""
    rob, steps, n = plan.robot, plan.steps, opt.n_steps
    last = len(steps) - 1
    tp, c, v, d = push_state(plan, k, direction, phase)
    c, v = np.broadcast_to(c, U.shape[:-2] + (2,)), v + dv * d
    stp = [steps[min(k + j, last)] for j in range(n + 1)]
    r_max = rob.flywheel_torque_max_nm / (rob.mass_kg * rob.gravity_mps2) if opt.flywheel else 0.0
    r_max *= opt.flywheel_share
    h = 0.5 * opt.dual_support_s  # half dual support around each switch (s)
    ((t_ss, _),) = [(a, b) for m, a, b, s in plan.modes if m != "dual" and tuple(s) == (k,)]
    liftoff = steps[k - 1].liftoff_time_s if k > 0 else t_ss
    bad = {}

    def worst(name, x):
        bad[name] = np.maximum(bad.get(name, -np.inf), x)

    t_first = max(tp + opt.reaction_time_s, liftoff + rob.min_swing_time_s)
    worst("first_touchdown", t_first - (T[..., 0] - h))
    if math.isfinite(opt.swing_speed_max_mps):  # the swing heads to the planned foothold
        reach = opt.swing_speed_max_mps * (T[..., 0] - h - tp)
        worst(
            "swing_reach", np.linalg.norm(U[..., 0, :] - steps[k + 1].foot_W[:2], axis=-1) - reach
        )
    starts = np.concatenate([np.broadcast_to(tp, T[..., :1].shape), T[..., :-1]], -1)
    worst("stance_time", np.max(T - starts, axis=-1) - opt.max_stance_s)
    if n > 1:
        swing = rob.min_swing_time_s + opt.dual_support_s
        worst("swing_time", swing - np.min(np.diff(T, axis=-1), -1))
    worst("pivot_shift", np.max(np.abs(R), axis=(-1, -2)) - r_max)
    foot, z_foot, t_prev = np.broadcast_to(steps[k].foot_W[:2], c.shape), steps[k].foot_W[2], tp
    face = plan.terrain.blocks[steps[k].block_index].plane
    v_before = v
    side = 1.0 if steps[k].stance == "left" else -1.0

    def lip(c, v, p, w, dt):  # through the capture point and the convergent component
        xi, zeta = c + v / w, c - v / w
        xi, zeta = p + (xi - p) * np.exp(w * dt), p + (zeta - p) * np.exp(-w * dt)
        return (xi + zeta) / 2, w * (xi - zeta) / 2

    mu = opt.friction_share * rob.friction_coefficient

    def legs(c, s, z_st, fz, feet, carrying=()):  # CoM on stance surface s, moved with its
        z_com = s.a * c[..., 0] + s.b * c[..., 1] + s.c + (z_st - fz)  # foot's height
        for i, (f, zf, face) in enumerate(feet):
            d = np.concatenate([c - f, (z_com - zf)[..., None]], -1)
            leg = np.linalg.norm(d, axis=-1)
            worst("leg_length", np.maximum(rob.leg_length_min_m - leg, leg - rob.leg_length_max_m))
            if i in carrying:  # the whole force along this leg: its angle to the face normal
                nrm = np.stack([-face[0], -face[1], np.ones_like(face[0])], -1)
                nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
                cos = np.sum(d * nrm, -1) / leg
                worst("friction_cone", np.arccos(np.clip(cos, -1, 1)) - math.atan(mu))

    def transfer(v0, s0, v1, s1):  # the assumed peak, 1.875 x the mean, over the dual support
        acc = 1.875 * (v1 - v0) / (2 * h)
        az = 1.875 * ((v1 @ [s1.a, s1.b]) - (v0 @ [s0.a, s0.b])) / (2 * h)
        worst("friction_cone", np.linalg.norm(acc, axis=-1) - mu * (rob.gravity_mps2 + az))
        worst("transfer_support", -(rob.gravity_mps2 + az))

    after = []  # (state at T_j + h, stance surface, foot height, feet) of the last switch
    for j in range(n):
        e, nn = _frame(stp[j])
        w = stp[j].omega
        p = foot + R[..., j, :1] * e + R[..., j, 1:] * nn
        a = h if j > 0 else 0.0  # the previous dual support's second half: unforced
        c, v = lip(c, v, foot, w, a)
        if after:
            legs(c, stp[j].surface, z_foot, stp[j].foot_W[2], after.pop(), (0,))
            transfer(v_before, stp[j - 1].surface, v, stp[j].surface)
        dt = (T[..., j] - t_prev - a - h)[..., None]
        c, v = lip(c, v, p, w, dt)
        c_before, v_before = c, v
        c, v = lip(c, v, foot, w, h)  # the first half of the next dual support
        u = U[..., j, :]
        side = -side
        width = side * ((u - foot) @ _frame(stp[j + 1])[1])
        worst("step_width", np.maximum(rob.step_width_min_m - width, width - rob.step_width_max_m))
        worst("step_length", np.linalg.norm(u - foot, axis=-1) - rob.step_length_max_m)
        blk = plan.terrain.blocks[stp[j + 1].block_index] if opt.blocks == "planned" else None
        z_u, face_u = _height(plan, u, blk, opt.foot_margin_m, worst)
        feet = ((u, z_u, face_u), (foot, z_foot, face))
        legs(c, stp[j].surface, z_foot, stp[j].foot_W[2], feet, () if h > 0.0 else (0, 1))
        if h > 0.0:
            legs(c_before, stp[j].surface, z_foot, stp[j].foot_W[2], feet, (1,))
            after.append(feet)
        foot, z_foot, face, t_prev = u, z_u, face_u, T[..., j]
    if after:
        c_after, v_after = lip(c, v, foot, stp[n].omega, h)
        legs(c_after, stp[n].surface, z_foot, stp[n].foot_W[2], after.pop(), (0,))
        transfer(v_before, stp[n - 1].surface, v_after, stp[n].surface)
    _terminal(plan, k, n, c, v, foot, r_max, opt, worst)
    return bad


def _height(plan, u, blk, margin, worst):
    """Height of the feet on the block containing them (margin m inside), flagging the rest,
    and the slopes (a, b) of that block's face."""
    blocks = [blk] if blk is not None else plan.terrain.blocks
    z, inside = np.full(u.shape[:-1], np.nan), np.zeros(u.shape[:-1], bool)
    sa, sb = np.zeros(u.shape[:-1]), np.zeros(u.shape[:-1])
    for b in blocks:
        inward, off = b.half_planes
        ok = np.all(u @ inward.T - off >= margin - 1e-9, axis=-1) & ~inside
        a, bb, cc = b.plane
        z = np.where(ok, a * u[..., 0] + bb * u[..., 1] + cc, z)
        sa, sb = np.where(ok, a, sa), np.where(ok, bb, sb)
        inside |= ok
    worst("foothold_on_block", np.where(inside, -1.0, 1.0))
    return np.nan_to_num(z), (sa, sb)


def _terminal(plan, k, n, c, v, foot, r_max, opt, worst):
    steps, last = plan.steps, len(plan.steps) - 1
    tgt = steps[min(k + n, last)]
    e, nn = _frame(tgt)
    w = tgt.omega
    d = c - foot
    dq, dl, vq, vl = d @ e, d @ nn, v @ e, v @ nn
    if k + n >= last:  # stop: capture point over the last foot
        lim = r_max if opt.flywheel else opt.lateral_tol_m
        worst("terminal", np.maximum(np.abs(dq + vq / w), np.abs(dl + vl / w)) - lim)
        return
    va = tgt.apex_velocity_mps
    energy = vq**2 - w**2 * dq**2
    lo, hi = (va - opt.energy_tol_mps) ** 2, (va + opt.energy_tol_mps) ** 2
    worst("terminal_energy", np.maximum(lo - energy, energy - hi))
    worst("terminal_direction", -vq)
    with np.errstate(all="ignore"):
        q_switch = (tgt.transition_com_W[:2] - tgt.foot_W[:2]) @ e
        left = (np.arcsinh(w * q_switch / va) - np.arcsinh(w * dq / va)) / w
        worst("terminal_phase", np.nan_to_num(plan.robot.min_swing_time_s - left, nan=1.0))
        tau = np.log(-(dq - vq / w) / (dq + vq / w)) / (2 * w)  # q(tau) = 0
        lat = (dl + vl / w) * np.exp(w * tau)
        worst(
            "terminal_lateral",
            np.nan_to_num(np.abs(lat - tgt.lateral_apex_offset_m) - opt.lateral_tol_m, nan=1.0),
        )
        worst("terminal_tau", np.nan_to_num(np.abs(tau) - opt.max_stance_s, nan=1.0))


def worst_violation(plan, res, opt):
    rec = (res.touchdown_times_s, res.footholds_W[:, :2], res.pivot_shifts_m)
    bad = violations(plan, res.step, res.direction, res.phase, res.dv_mps, *rec, opt)
    return max(bad.items(), key=lambda kv: float(kv[1]))


# ---------------------------------------------------------------- brute force -----------------
def brute_force_limit(plan, k, direction, phase, opt, dt=0.01, du=0.0025, bisections=11):
    """N = 1 limit on flat ground: a grid over T_1, u_1 and the pivot shift, bisection on dv.

    Exact necessary conditions prune the grid before the full check: the sagittal terminal
    conditions (energy band, direction, latest landing) depend on u_1's sagittal coordinate
    only, and for those survivors the lateral one bounds u_1's lateral coordinate to a window.
    """
    assert opt.n_steps == 1
    rob, st0, st1 = plan.robot, plan.steps[k], plan.steps[k + 1]
    e, n = _frame(st0)
    w, r = st0.omega, rob.flywheel_torque_max_nm / rob.weight_n if opt.flywheel else 0.0
    r *= opt.flywheel_share
    h = 0.5 * opt.dual_support_s  # the switch T is h after the touchdown
    tp, c0, v0, d = push_state(plan, k, direction, phase)
    t_lo = max(tp + opt.reaction_time_s, plan.steps[k - 1].liftoff_time_s + rob.min_swing_time_s)
    t_lo += h
    T = np.unique(np.r_[np.arange(t_lo, tp + opt.max_stance_s, dt), tp + opt.max_stance_s])
    levels = np.unique([-r, -r / 2, 0.0, r / 2, r])
    shifts = np.array([(a, b) for a in levels for b in levels])
    f, va, tol = st0.foot_W[:2], st1.apex_velocity_mps, opt.energy_tol_mps
    side = 1.0 if st1.stance == "left" else -1.0
    uq = (f @ e) + np.arange(-rob.step_length_max_m, rob.step_length_max_m + 1e-9, du)
    ul = (f @ n) + side * np.arange(rob.step_width_min_m, rob.step_width_max_m + 1e-9, du)
    q_sw = (plan.steps[k + 1].transition_com_W[:2] - st1.foot_W[:2]) @ e

    def feasible(dv):
        p = f + shifts[:, :1] * e + shifts[:, 1:] * n  # (S, 2)
        ex = np.exp(w * (T - h - tp))[:, None, None]  # (T, 1, 1): shifted until touchdown
        xi, zeta = p + (c0 + (v0 + dv * d) / w - p) * ex, p + (c0 - (v0 + dv * d) / w - p) / ex
        xi, zeta = f + (xi - f) * math.exp(w * h), f + (zeta - f) * math.exp(-w * h)
        c, vel = (xi + zeta) / 2, w * (xi - zeta) / 2  # (T, S, 2)
        dq, vq = (c @ e)[..., None] - uq, (vel @ e)[..., None]  # (T, S, Q)
        en = vq**2 - w**2 * dq**2
        with np.errstate(all="ignore"):
            left = (np.arcsinh(w * q_sw / va) - np.arcsinh(w * dq / va)) / w
            ok = (en >= (va - tol) ** 2 - 1e-9) & (en <= (va + tol) ** 2 + 1e-9) & (vq >= 0)
            ok &= left >= rob.min_swing_time_s - 1e-9
        it, iS, iq = np.nonzero(ok)
        with np.errstate(all="ignore"):  # lateral window from the terminal lateral condition
            g = np.exp(w * np.log(-(dq - vq / w) / (dq + vq / w))[it, iS, iq] / (2 * w))
        xl = (c[it, iS] @ n) + (vel[it, iS] @ n) / w
        lat = st1.lateral_apex_offset_m
        hi, lo = xl - (lat - opt.lateral_tol_m) / g, xl - (lat + opt.lateral_tol_m) / g
        m, jl = np.nonzero((ul >= lo[:, None] - du) & (ul <= hi[:, None] + du))
        if m.size == 0:
            return False
        U = (uq[iq[m], None] * e + ul[jl, None] * n)[:, None, :]  # (M, 1, 2)
        bad = violations(plan, k, direction, phase, dv, T[it[m], None], U, shifts[iS[m], None], opt)
        return bool(np.any(np.max(np.stack(list(bad.values())), axis=0) <= TOL))

    lo_dv, hi_dv = 0.0, opt.dv_max_mps
    assert feasible(lo_dv)
    for _ in range(bisections):
        mid = 0.5 * (lo_dv + hi_dv)
        lo_dv, hi_dv = (mid, hi_dv) if feasible(mid) else (lo_dv, mid)
    return lo_dv


# ---------------------------------------------------------------- tests ------------------------
@pytest.mark.parametrize(
    "direction, flywheel",
    [("inward", True), ("outward", True), ("forward", False), ("backward", True)],
)
def test_nlp_limit_agrees_with_brute_force(flat, direction, flywheel):
    """N = 1 on flat ground: the grid limit is a lower bound of the true one (a subset of the
    decisions), within its resolution (10 ms, 2.5 mm, r_max / 2) of it; the NLP's must lie
    between the grid's and the grid's plus that resolution (~0.015 m/s here)."""
    opt = ViabilityOptions(n_steps=1, flywheel=flywheel)
    res = viability_limit(flat, 2, direction, 0.5, opt)
    grid = brute_force_limit(flat, 2, direction, 0.5, opt)
    assert res.success
    assert grid - 2e-3 <= res.dv_mps <= grid + 0.015, (res.dv_mps, grid)
    assert 0.3 < grid < opt.dv_max_mps  # a non-trivial limit


@pytest.mark.parametrize("direction", ["inward", "outward", "backward"])
def test_the_loops_model_with_dual_supports_agrees_with_brute_force(flat, direction):
    """The limit of the closed loop's own model: 0.2 s dual supports around each switch (the
    pivot shift off in them, legs checked at both ends) and 0.6 of the flywheel torque."""
    opt = ViabilityOptions(n_steps=1, dual_support_s=0.2, flywheel_share=0.6)
    res = viability_limit(flat, 2, direction, 0.5, opt)
    grid = brute_force_limit(flat, 2, direction, 0.5, opt)
    assert res.success
    assert grid - 2e-3 <= res.dv_mps <= grid + 0.015, (res.dv_mps, grid)
    assert 0.1 < grid < opt.dv_max_mps
    # the instantaneous transfers and the whole flywheel bound it from above
    free = viability_limit(flat, 2, direction, 0.5, ViabilityOptions(n_steps=1))
    assert res.dv_mps <= free.dv_mps + 1e-6
    assert worst_violation(flat, res, opt)[1] <= TOL


@pytest.mark.parametrize("direction", ["inward", "forward"])
def test_a_swing_foot_of_finite_speed_agrees_with_brute_force_and_lowers_the_limit(flat, direction):
    """The first foothold within 1 m/s times the time from the push to its touchdown of the
    planned one (the whole-body loop's swing): the NLP's limit matches the grid's, the bound
    binds, and it is below the free swing's limit."""
    opt = ViabilityOptions(n_steps=1, swing_speed_max_mps=1.0)
    res = viability_limit(flat, 2, direction, 0.5, opt)
    grid = brute_force_limit(flat, 2, direction, 0.5, opt)
    assert res.success
    assert grid - 2e-3 <= res.dv_mps <= grid + 0.015, (res.dv_mps, grid)
    assert "swing_reach" in res.binding
    free = viability_limit(flat, 2, direction, 0.5, ViabilityOptions(n_steps=1))
    assert res.dv_mps < free.dv_mps - 0.1
    assert worst_violation(flat, res, opt)[1] <= TOL
    tp = res.push_time_s
    reach = np.linalg.norm(res.footholds_W[0, :2] - flat.steps[3].foot_W[:2])
    assert reach == pytest.approx(1.0 * (res.touchdown_times_s[0] - tp), abs=1e-5)


def test_closed_form_matches_numerical_integration():
    rng = np.random.default_rng(3)
    for _ in range(5):
        c0, v0, p = rng.normal(size=3)
        w, t = rng.uniform(2.5, 3.5), rng.uniform(0.05, 1.0)
        rhs = lambda _, y, w=w, p=p: [y[1], w**2 * (y[0] - p)]  # noqa: E731
        sol = solve_ivp(rhs, (0, t), [c0, v0], rtol=1e-11, atol=1e-12)
        c, v = lip_propagate(c0, v0, p, w, t)
        assert c == pytest.approx(sol.y[0, -1], abs=1e-8)
        assert v == pytest.approx(sol.y[1, -1], abs=1e-8)
        xi0 = c0 + v0 / w  # the capture point diverges from the pivot as e^{w t}
        assert c + v / w == pytest.approx(p + (xi0 - p) * math.exp(w * t), abs=1e-9)
    c, v = lip_propagate(np.array([0.1, -0.2]), np.array([0.5, 0.3]), np.zeros(2), 3.0, 0.4)
    assert c.shape == v.shape == (2,)


def _limits(plan, directions, **kw):
    return [viability_limit(plan, 2, d, 0.5, ViabilityOptions(**kw)) for d in directions]


def test_limits_are_monotonic_in_the_robot_capabilities(flat):
    lateral = ("outward", "inward")
    base = _limits(flat, lateral)
    no_wheel = _limits(flat, lateral, flywheel=False)
    slow = _limits(flat, lateral, reaction_time_s=0.15)
    by_n = [_limits(flat, lateral, n_steps=n) for n in (1, 2, 3)]
    for i in range(2):
        assert all(r.success for r in (base[i], no_wheel[i], slow[i]))
        assert no_wheel[i].dv_mps < base[i].dv_mps - 0.05
        assert slow[i].dv_mps < base[i].dv_mps - 0.05
        dvs = [r[i].dv_mps for r in by_n]
        assert dvs[0] <= dvs[1] + 1e-3 and dvs[1] <= dvs[2] + 1e-3, dvs
        assert by_n[2][i].dv_mps == pytest.approx(base[i].dv_mps, abs=1e-6)


def test_a_push_towards_the_swing_side_is_easier_than_towards_the_stance_side(flat):
    for kw in ({}, {"flywheel": False, "reaction_time_s": 0.15}):
        out, inw = _limits(flat, ("outward", "inward"), **kw)
        assert inw.dv_mps > out.dv_mps + 0.1
        # outward: the swing foot may not cross, its first step is the narrowest allowed
        assert "step_width[1]:min" in out.binding
        assert "step_width[1]:max" in inw.binding


@pytest.mark.parametrize(
    "kind, step, direction, kw",
    [
        ("flat", 2, "inward", {}),
        ("flat", 2, "outward", {"flywheel": False, "reaction_time_s": 0.15}),
        ("flat", 3, "forward", {"n_steps": 2}),
        ("flat", 5, "outward", {}),  # k + N past the end: the terminal is a stop
        ("convex", 2, "inward", {"blocks": "planned"}),
    ],
)
def test_the_sequence_at_the_limit_satisfies_every_constraint(kind, step, direction, kw):
    plan = plan_walk(make_terrain(kind, 8, 0), 8)
    opt = ViabilityOptions(**kw)
    res = viability_limit(plan, step, direction, 0.5, opt)
    assert res.success and res.dv_mps > 0.1
    assert res.terminal == ("stop" if step + opt.n_steps >= len(plan.steps) - 1 else "walk")
    name, worst = worst_violation(plan, res, opt)
    assert worst <= 1e-4, (name, worst)  # push-state interpolation error ~1e-6
    assert res.footholds_W.shape == (opt.n_steps, 3) and res.touchdown_times_s.shape == (
        opt.n_steps,
    )
    for u, b in zip(res.footholds_W, res.blocks, strict=True):
        block = plan.terrain.blocks[b]
        assert block.contains(u[0], u[1], opt.foot_margin_m - 1e-6)
        assert u[2] == pytest.approx(block.height_at(u[0], u[1]))
    assert res.binding  # at a maximum something binds
    # a much larger push is infeasible for the same recovery
    rec = res.touchdown_times_s, res.footholds_W[:, :2], res.pivot_shifts_m
    bigger = violations(plan, step, direction, 0.5, res.dv_mps + 0.2, *rec, opt)
    assert max(float(v) for v in bigger.values()) > 1e-3


def test_table_covers_every_push_and_matches_single_calls(flat):
    opt = ViabilityOptions(n_steps=1)
    table = viability_table(
        flat, 2, phases=(0.2, 0.8), directions=("inward", "forward"), options=opt
    )
    pushes = [("inward", 0.2), ("inward", 0.8), ("forward", 0.2), ("forward", 0.8)]
    assert [(r.direction, r.phase) for r in table] == pushes
    single = viability_limit(flat, 2, "forward", 0.8, opt)
    assert table[3].dv_mps == pytest.approx(single.dv_mps, abs=1e-6)
    assert DIRECTIONS == ("forward", "backward", "outward", "inward")


def test_bad_inputs_raise_typed_errors(flat):
    for kw, word in (
        ({"n_steps": 0}, "n_steps"),
        ({"blocks": "all"}, "all"),
        ({"energy_tol_mps": -1.0}, "energy_tol_mps"),
        ({"dv_max_mps": 0.0}, "dv_max_mps"),
        ({"reaction_time_s": math.nan}, "reaction_time_s"),
        ({"swing_speed_max_mps": 0.0}, "swing_speed_max_mps"),
        ({"swing_speed_max_mps": "fast"}, "swing_speed_max_mps"),
    ):
        with pytest.raises(InvalidParameterError, match=word):
            ViabilityOptions(**kw)
    with pytest.raises(InvalidParameterError, match="sideways"):
        viability_limit(flat, 2, "sideways")
    with pytest.raises(InvalidParameterError, match="1.5"):
        viability_limit(flat, 2, "forward", phase=1.5)
    with pytest.raises(InvalidParameterError, match="99"):
        viability_limit(flat, 99, "forward")
    with pytest.raises(InvalidParameterError, match="options"):
        viability_limit(flat, 2, "forward", options={"n_steps": 2})
    with pytest.raises(InvalidParameterError, match="sequences"):
        viability_table(flat, 2, directions="forward")
    # a stance cap shorter than the swing time: not even the unpushed walk is recoverable
    with pytest.raises(InfeasiblePlanError, match="dv = 0") as info:
        viability_limit(flat, 2, "forward", 0.2, ViabilityOptions(max_stance_s=0.1))
    assert info.value.constraint == "max_stance"
