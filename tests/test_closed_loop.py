"""Closed-loop run of the robust hybrid controller along a plan (issue 3, second stage)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from psp_opt.cli import main
from psp_opt.control.closed_loop import (
    ClosedLoopOptions,
    Disturbance,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.control.stepping import CONSTRAINT_NAMES
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.frames import heading_frame_3d
from psp_opt.plan import Plan
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import TERRAIN_KINDS, make_terrain
from tests.plan_checks import check_plan_document
from tests.png_checks import check_png


@pytest.fixture(scope="module")
def flat_plan():
    return plan_walk(make_terrain("flat", 8, 0), 8)


@pytest.fixture(scope="module")
def rough_plan():
    return plan_walk(make_terrain("convex", 8, 0), 8)


_PLANS: dict = {}


def _plan(kind, seed=0, n=8):
    key = (kind, seed, n)
    if key not in _PLANS:
        _PLANS[key] = plan_walk(make_terrain(kind, n, seed), n)
    return _PLANS[key]


def _modes(plan, kind):
    return [(a, b) for m, a, b, _ in plan.modes if (m == "dual") == (kind == "dual")]


@pytest.mark.parametrize("kind", TERRAIN_KINDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_push_reproduces_the_nominal_plan(kind, seed):
    """Dual support included, the unpushed closed loop is the plan (CoM within 1 mm)."""
    plan = _plan(kind, seed)
    r = simulate_plan_closed_loop(plan)
    assert r.events == ()
    for a, b in zip(plan.steps, r.plan.steps, strict=True):
        np.testing.assert_allclose(b.foot_W, a.foot_W, atol=1e-12)
        if not math.isnan(a.transition_time_s):
            np.testing.assert_allclose(b.transition_com_W, a.transition_com_W, atol=1e-6)
            assert b.transition_time_s == pytest.approx(a.transition_time_s, abs=1e-6)
    # the same dual-support phases at the same times
    np.testing.assert_allclose(_modes(r.plan, "dual"), _modes(plan, "dual"), atol=1e-6)
    cl, ps = r.plan.samples, plan.samples
    keep = ps.t_s <= cl.t_s[-1]
    for ax in range(3):
        x = np.interp(ps.t_s[keep], cl.t_s, cl.com_W[:, ax])
        np.testing.assert_allclose(x, ps.com_W[keep, ax], atol=1e-3)
    assert abs(cl.t_s[-1] - ps.t_s[-1]) < plan.samples.t_s[1]
    worst = check_plan_document(r.to_dict(), nominal=False)
    assert worst["leg_max"] <= plan.robot.leg_length_max_m
    assert r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm
    assert r.max_flywheel_torque_nm == pytest.approx(
        plan.margins()["max_flywheel_torque_nm"], abs=0.05
    )


def test_small_push_is_absorbed_by_the_first_stage(flat_plan):
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.03, "sagittal", step=2)])
    assert not any(e["kind"] in ("outside_R", "replaced") for e in r.events)
    # sagittal footholds unchanged; the next foot unchanged too
    for a, b in zip(flat_plan.steps, r.plan.steps, strict=True):
        e = np.array([math.cos(a.heading_rad), math.sin(a.heading_rad)])
        assert float(e @ (b.foot_W[:2] - a.foot_W[:2])) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(r.plan.steps[3].foot_W, flat_plan.steps[3].foot_W, atol=1e-12)
    # the push moved sigma out of B(eps); by the transition it is back inside
    assert abs(r.sigma_at_transitions[2]) <= r.epsilon
    # the samples jump by the push, 0.03 m/s along the heading, once, in step 2's single support
    smp = r.plan.samples
    jumps = np.diff(smp.com_velocity_W, axis=0)
    gaps = np.diff(smp.t_s)
    (j,) = np.nonzero((gaps < 1e-6) & (np.linalg.norm(jumps, axis=1) > 1e-6))[0]
    assert smp.contacts[j] == smp.contacts[j + 1] == (2,)
    e3 = heading_frame_3d(flat_plan.steps[2].heading_rad)[0]
    np.testing.assert_allclose(jumps[j], 0.03 * e3, atol=1e-9)
    d = r.to_dict()
    for piece in split_at_disturbances(d):
        check_plan_document(piece, nominal=False)


@pytest.mark.parametrize("kind", ["flat", "convex", "inclined", "circular"])
def test_larger_push_replaces_the_foot_and_keeps_walking(kind):
    plan = _plan(kind)
    r = simulate_plan_closed_loop(plan, [Disturbance(0.4, "sagittal", step=2)])
    assert 3 in r.replaced_steps
    # the second stage planned a horizon that steps sooner and/or further forward ...
    rec = [e for e in r.events if e["kind"] == "recovery"]
    assert rec and rec[0]["step"] == 3
    e = np.array([math.cos(plan.steps[3].heading_rad), math.sin(plan.steps[3].heading_rad)])
    moved = float(e @ (r.plan.steps[3].foot_W[:2] - plan.steps[3].foot_W[:2]))
    sooner = plan.steps[2].transition_time_s - r.plan.steps[2].transition_time_s
    assert moved > 0.0 and sooner > 0.05
    # ... and its terminal step (2 + 3) is back on the planned orbit: apex speed from the
    # run's own transition state and foot
    end = rec[0]["terminal_step"]
    st, prev = r.plan.steps[end], r.plan.steps[end - 1]
    e = np.array([math.cos(st.heading_rad), math.sin(st.heading_rad)])
    q = float(e @ (prev.transition_com_W[:2] - st.foot_W[:2]))
    qd = float(e @ prev.transition_com_velocity_W[:2])
    v_apex = math.sqrt(max(qd * qd - st.omega**2 * q * q, 0.0))
    assert abs(v_apex - plan.steps[end].apex_velocity_mps) < 0.03
    d = r.to_dict()
    pieces = split_at_disturbances(d)
    assert len(pieces) == 2
    for piece in pieces:
        check_plan_document(piece, nominal=False)
    # the whole run passes too: the checker allows exactly the listed impulse's jump
    check_plan_document(d, nominal=False)
    d_hidden = dict(d, disturbances=[])
    with pytest.raises(AssertionError, match="velocity is not continuous"):
        check_plan_document(d_hidden, nominal=False)
    assert len(r.plan.steps) == len(plan.steps)
    assert r.plan.samples.com_velocity_W[-1, 0] < 0.2  # it stops at the end as planned


def test_lateral_push_replaces_the_lateral_foot(flat_plan):
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.2, "lateral", step=2)])
    dy = r.plan.steps[3].foot_W[1] - flat_plan.steps[3].foot_W[1]
    assert dy > 0.05  # pushed left, the next (left) foot goes further left
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_impossible_push_is_reported(flat_plan, monkeypatch):
    import psp_opt.control.stepping as stepping

    parameters, approaches = stepping.parameters, set()

    def recording(*args, **kwargs):
        approaches.add(tuple(args[5]) if len(args) > 5 and args[5] is not None else None)
        return parameters(*args, **kwargs)

    monkeypatch.setattr(stepping, "parameters", recording)
    with pytest.raises(InfeasiblePlanError) as exc:
        simulate_plan_closed_loop(flat_plan, [Disturbance(3.0, "sagittal", step=2)])
    # beyond the model's limits: the horizon names the limit it cannot meet
    assert exc.value.constraint in CONSTRAINT_NAMES.values() and exc.value.step == 3
    # the CoM passes its foot whatever the flywheel does: no step back is tried (they cost
    # most of a failing search)
    assert approaches and all(a is None or min(a) > 0.0 for a in approaches)
    assert "no recovery" in str(exc.value)
    with pytest.raises(InfeasiblePlanError):
        simulate_plan_closed_loop(flat_plan, [Disturbance(2.5, "lateral", step=2)])
    with pytest.raises(InvalidParameterError):
        simulate_plan_closed_loop(flat_plan, [Disturbance(0.1, "sagittal", step=7)])
    with pytest.raises(InvalidParameterError):
        Disturbance(float("nan"), "sagittal", step=1)


def _ds_start(plan, k):
    return next(a for m, a, _, ks in plan.modes if m == "dual" and ks[0] == k)


def _reintegrate(r, k, t0, extra_force=None):
    """Re-integrate step k's controlled stance from t0 to its dual-support start with the
    logged piecewise-constant controls (and an external force) by solve_ivp; flat ground."""
    d = r.to_dict()
    c = d["controls"]
    st = r.plan.steps[k]
    m, g = r.plan.robot.mass_kg, r.plan.robot.gravity_mps2
    tc = np.array(c["t"])
    sel = np.nonzero((np.array(c["step"]) == k) & (tc >= t0))[0]
    t_end = _ds_start(r.plan, k)
    s = r.plan.samples
    i0 = int(np.searchsorted(s.t_s, tc[sel[0]] - 1e-12))
    y0 = [s.com_W[i0, 0], s.com_velocity_W[i0, 0]]
    x_f = st.foot_W[0]

    def f(t, y):
        j = sel[min(np.searchsorted(tc[sel], t, side="right") - 1, len(sel) - 1)]
        w, tau = c["omega"][j], c["tau_sagittal"][j]
        fx = extra_force(t) if extra_force is not None else 0.0
        return [y[1], w * w * (y[0] - x_f - tau / (m * g)) + fx / m]

    breaks = sorted(set(tc[sel].tolist()) | {t_end})
    if extra_force is not None:
        breaks = sorted(set(breaks) | set(extra_force.breaks))
    breaks = [b for b in breaks if tc[sel[0]] <= b <= t_end]
    y = np.array(y0, dtype=float)
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        if b - a <= 1e-12:
            continue
        sol = solve_ivp(
            f,
            (a, b),
            y,
            method="RK45",
            rtol=1e-11,
            atol=1e-12,
            first_step=min(1e-5, b - a),
            max_step=1e-3,
        )
        y = sol.y[:, -1]
    j = int(np.nonzero(np.abs(s.t_s - t_end) < 1e-12)[0][0])
    return y, np.array([s.com_W[j, 0], s.com_velocity_W[j, 0]])


def test_integration_matches_solve_ivp_with_the_same_controls(flat_plan):
    """Re-integrate one pushed step with the logged piecewise-constant controls."""
    r = simulate_plan_closed_loop(flat_plan, [Disturbance(0.3, "sagittal", step=2)])
    t_push = r.to_dict()["disturbances"][0]["t"]
    y, ref = _reintegrate(r, 2, t_push + 1e-9)
    np.testing.assert_allclose(y, ref, atol=1e-7)


def _measured_lateral_apex_offsets(r):
    """Lateral CoM offset from the foot when the CoM passes over it sagittally (samples)."""
    s = r.plan.samples
    out = []
    for st in r.plan.steps[:-1]:
        e = np.array([math.cos(st.heading_rad), math.sin(st.heading_rad)])
        n = np.array([-e[1], e[0]])
        m = np.array([c == (st.index,) for c in s.contacts])
        ds = (s.com_W[m, :2] - st.foot_W[:2]) @ e
        dl = (s.com_W[m, :2] - st.foot_W[:2]) @ n
        out.append(float(np.interp(0.0, ds, dl)) if ds[0] <= 1e-9 and ds[-1] > 0 else math.nan)
    return np.array(out)


@pytest.mark.parametrize("kind", ["flat", "circular"])
def test_lateral_push_restores_the_nominal_limit_cycle(kind):
    plan = _plan(kind, 0, 10)
    nominal = _measured_lateral_apex_offsets(simulate_plan_closed_loop(plan))
    np.testing.assert_allclose(
        nominal, [s.lateral_apex_offset_m for s in plan.steps[:-1]], atol=1e-4
    )
    r = simulate_plan_closed_loop(plan, [Disturbance(0.25, "lateral", step=2)])
    got = _measured_lateral_apex_offsets(r)
    nom_feet = np.array([s.foot_W for s in plan.steps])
    run_feet = np.array([s.foot_W for s in r.plan.steps])
    assert np.abs(run_feet[3] - nom_feet[3]).max() > 0.03  # the push is felt: foot 3 moves
    # three steps after the push the lateral apex offsets are back within 20 % ...
    np.testing.assert_array_less(np.abs(got[5:] - nominal[5:]), 0.2 * np.abs(nominal[5:]))
    # ... and so are the feet: back on the planned lateral path
    assert np.abs(run_feet[6:-1] - nom_feet[6:-1]).max() < 0.02
    if kind == "flat":  # the one-step rule keeps a cycle that is too large
        old = simulate_plan_closed_loop(
            plan,
            [Disturbance(0.25, "lateral", step=2)],
            ClosedLoopOptions(lateral_targeting=False, replacement=False),
        )
        ratio = np.abs(_measured_lateral_apex_offsets(old)[5:]) / np.abs(nominal[5:])
        assert ratio.max() > 1.5
    check_plan_document(r.to_dict(), nominal=False)


class _Pulse:
    def __init__(self, t0, dur, f):
        self.t0, self.t1, self.f = t0, t0 + dur, f
        self.breaks = [t0, t0 + dur]

    def __call__(self, t):
        return self.f if self.t0 <= t < self.t1 else 0.0


def _check_external_force_rule(doc):
    """sum(contact forces) + external_force = m (p'' + g e_z); moment balance unchanged."""
    s = doc["samples"]
    m, g = doc["mass"], doc["gravity"]
    feet = np.array([st["foot"] for st in doc["steps"]])
    ext = np.array(s["external_force"])
    p = np.array(s["com"])
    a = np.array(s["com_acceleration"])
    fly = np.array(s["flywheel_torque"])
    for i, (c, f) in enumerate(zip(s["contacts"], s["forces"], strict=True)):
        f = np.array(f).reshape(-1, 3)
        np.testing.assert_allclose(f.sum(axis=0) + ext[i], m * (a[i] + [0, 0, g]), atol=1e-6)
        mom = sum(np.cross(feet[k] - p[i], fk) for k, fk in zip(c, f, strict=True)) + fly[i]
        assert np.abs(mom).max() < 1e-6


def _check_pulse_momentum(r, t0, t1, impulse_Ns):
    s = r.plan.samples
    m, g = r.plan.robot.mass_kg, r.plan.robot.gravity_mps2
    a, b = int(np.searchsorted(s.t_s, t0)), int(np.searchsorted(s.t_s, t1, side="right")) - 1
    net = [np.asarray(f).reshape(-1, 3).sum(axis=0) - [0.0, 0.0, m * g] for f in s.forces_W]
    contact = np.trapezoid(np.array(net[a : b + 1]), s.t_s[a : b + 1], axis=0)
    gained = m * (s.com_velocity_W[b] - s.com_velocity_W[a]) - contact
    np.testing.assert_allclose(gained, impulse_Ns, atol=1e-3)


def _pieces_outside(doc, t0, t1):
    t = np.asarray(doc["samples"]["t"])
    out = []
    for m in (t < t0, t > t1):
        piece = dict(doc)
        piece["samples"] = {
            k: [v for v, keep in zip(vals, m, strict=True) if keep]
            for k, vals in doc["samples"].items()
            if k != "external_force"
        }
        out.append(piece)
    return out


def test_force_pulse_is_integrated_exactly_and_logged(flat_plan):
    dist = Disturbance.force_pulse(120.0, 0.1, "sagittal", step=2)
    r = simulate_plan_closed_loop(flat_plan, [dist])
    d = r.to_dict()
    (log,) = d["disturbances"]
    assert "delta_velocity" not in log
    # the momentum the pulse adds over its window: m dv minus the contact forces' and
    # gravity's impulse (trapezoid over the samples) is F T = 12 N s along the heading
    _check_pulse_momentum(r, log["t"], log["t"] + 0.1, [120.0 * 0.1, 0.0, 0.0])
    ext = np.array(d["samples"]["external_force"])
    t = np.array(d["samples"]["t"])
    on = (t > log["t"]) & (t < log["t"] + 0.1)
    assert np.all(ext[on, 0] == 120.0) and np.all(ext[~on & (t > log["t"] + 0.1)] == 0.0)
    _check_external_force_rule(d)
    for piece in _pieces_outside(d, log["t"], log["t"] + 0.1):
        check_plan_document(piece, nominal=False)
    # the whole run, pulse included, with the external force in the force balance
    check_plan_document(json.loads(json.dumps(d)), nominal=False)
    without = json.loads(json.dumps(d))
    del without["samples"]["external_force"]
    with pytest.raises(AssertionError, match="sum of forces"):
        check_plan_document(without, nominal=False)
    back = Plan.from_dict(json.loads(json.dumps(d)))
    np.testing.assert_allclose(back.samples.external_force_W, ext)
    # the velocity is continuous across the pulse; it gains about F T / m
    s = r.plan.samples
    assert np.abs(np.diff(s.com_velocity_W[:, 0])).max() < 0.01
    y, ref = _reintegrate(r, 2, log["t"] - 1e-3, _Pulse(log["t"], 0.1, 120.0))
    np.testing.assert_allclose(y, ref, atol=1e-7)
    # recovered like the equivalent impulse: the next foot steps further forward
    assert 3 in r.replaced_steps
    assert r.plan.steps[3].foot_W[0] > flat_plan.steps[3].foot_W[0] + 0.02
    with pytest.raises(InvalidParameterError):
        Disturbance(0.1, force_n=10.0, duration_s=0.1, step=1)
    with pytest.raises(InvalidParameterError):
        Disturbance.force_pulse(10.0, 0.0, step=1)


def test_force_pulse_into_dual_support_and_on_slopes():
    plan = _plan("inclined")
    t_ds = _ds_start(plan, 2)
    for dist in (
        Disturbance.force_pulse(60.0, 0.2, "sagittal", t_s=t_ds - 0.1),
        Disturbance.force_pulse(50.0, 0.15, "lateral", step=2),
    ):
        r = simulate_plan_closed_loop(plan, [dist])
        d = r.to_dict()
        _check_external_force_rule(d)
        check_plan_document(json.loads(json.dumps(d)), nominal=False)
        log = d["disturbances"][0]
        for piece in _pieces_outside(d, log["t"], log["t"] + log["duration"]):
            check_plan_document(piece, nominal=False)
        assert r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm


def test_cli_push(tmp_path, capsys):
    out = tmp_path / "push.json"
    png = tmp_path / "push.png"
    rc = main(
        [
            "push",
            "--terrain",
            "flat",
            "--steps",
            "6",
            "--push-step",
            "2",
            "--delta-v",
            "0.4",
            "--direction",
            "sagittal",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0
    # the figure: phase portrait (C0), omega (tab:green), the re-placed foot (tab:red)
    check_png(png, None, colors=("tab:blue", "tab:green", "tab:red"))

    doc = json.loads(out.read_text())
    assert doc["format"] == "psp-plan/1" and len(doc["disturbances"]) == 1
    for bad in (["--push-step", "9"], ["--delta-v", "nan"], ["--steps", "-3"]):
        args = {"--push-step": "2", "--delta-v": "0.4", "--steps": "6"}
        args[bad[0]] = bad[1]
        argv = ["push", "--terrain", "flat", "--out", str(out)]
        for k, v in args.items():
            argv += [k, v]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err
    # a force pulse instead of an impulse
    rc = main(
        ["push", "--terrain", "flat", "--steps", "6", "--push-step", "2", "--force", "120"]
        + ["--duration", "0.1", "--out", str(out)]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["disturbances"][0]["force"][0] == pytest.approx(120.0)
    assert len(doc["samples"]["external_force"]) == len(doc["samples"]["t"])
    capsys.readouterr()
    for bad in (["--force", "120"], ["--delta-v", "0.2", "--force", "1", "--duration", "1"]):
        argv = ["push", "--terrain", "flat", "--steps", "6", "--push-step", "2", "--out", str(out)]
        assert main(argv + bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err


@pytest.mark.parametrize("direction", ["forward", "backward", "outward", "inward"])
def test_pushes_in_every_direction_and_phase_pass_the_independent_checks(direction):
    """0.2 m/s at the start, middle and end of the push step's single support on convex steps:
    the robust controller plans a recovery horizon and the whole pushed run passes the
    checker (Newton-Euler at every sample, legs, friction cones, feet on block tops)."""
    from psp_opt.control.robustness import signed_push

    plan = _plan("convex")
    axis, sign = signed_push(plan, 2, direction)
    ta, tb = next((a, b) for m, a, b, ks in plan.modes if m != "dual" and tuple(ks) == (2,))
    for phase in (0.2, 0.5, 0.8):
        r = simulate_plan_closed_loop(plan, [Disturbance(0.2 * sign, axis, step=2, phase=phase)])
        assert any(e["kind"] == "recovery" for e in r.events)
        push = r.plan.extra["disturbances"][0]
        assert push["step"] == 2
        # the push comes at its phase of the planned single support (state-triggered: the
        # CoM reaches the plan's position of that time; before the push the run is the plan)
        assert push["t"] == pytest.approx(ta + phase * (tb - ta), abs=2e-3)
        for piece in split_at_disturbances(r.to_dict()):
            check_plan_document(piece, nominal=False)


def test_fast_forward_push_down_steps_keeps_every_contact_in_its_friction_cone():
    """1.36 m/s forward at mid-stance on descending convex steps (0.26 m per step): the CoM
    reaches the dual supports fast between steep CoM surfaces. The horizon bounds the
    transfer's peak acceleration (contact_cones.transfer_cone), so the whole run passes the
    independent checks, friction cones included (without that bound this push failed with
    a contact force of [-58.9, -5.2, 58.2] N on foot 4)."""
    plan = plan_walk(make_terrain("convex", 8, 0), 8)
    r = simulate_plan_closed_loop(plan, [Disturbance(1.36, "sagittal", step=2, phase=0.5)])
    assert any(e["kind"] == "recovery" for e in r.events)
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_a_failed_re_solve_keeps_the_horizon_it_had(monkeypatch):
    """When a re-solve within the recovery stance finds nothing admissible (here: the solver's
    answer to the first re-solve is marked infeasible), the controller logs ``replan_failed``
    and keeps following the horizon it had, instead of giving up on it for Eq. (16), until it
    tries again."""
    from dataclasses import replace

    import psp_opt.control.recovery_horizon as horizon
    import psp_opt.control.robust_controller as rc

    solve, feet, failed_at = horizon.solve_recovery, [], []

    def failing_first_re_solve(problem, *args, **kwargs):
        sol = solve(problem, *args, **kwargs)
        same_stance = bool(feet) and np.allclose(feet[-1], problem.stance_foot_W)
        feet.append(problem.stance_foot_W)
        if same_stance and not failed_at:  # the first re-solve within a stance ...
            failed_at.append(problem.t0_s)
        if failed_at and problem.t0_s == failed_at[0]:  # ... and its longer/shorter retries
            return replace(sol, feasible=False, violations={"flywheel_torque": 0.01})
        return sol

    monkeypatch.setattr(horizon, "solve_recovery", failing_first_re_solve)
    plan = _plan("flat")
    # a second, small push moves the state off the horizon within its stance: a re-solve
    pushes = [Disturbance(0.4, "sagittal", step=2), Disturbance(0.025, "sagittal", t_s=1.5)]
    r = simulate_plan_closed_loop(plan, pushes)
    kinds = [e["kind"] for e in r.events]
    assert kinds.index("recovery") < kinds.index("replan_failed")
    assert "fallback" not in kinds and "no_recovery" not in kinds
    failed = next(e for e in r.events if e["kind"] == "replan_failed")
    assert failed["constraint"] == "flywheel_torque" and failed["t"] == failed_at[0]
    # ... and tries again RETRY_S later in the same stance (the real solver then succeeds)
    retry = [
        e
        for e in r.events
        if e["kind"] == "replanned" and e["step"] == failed["step"] and e["t"] > failed["t"]
    ]
    assert retry and retry[0]["t"] >= failed["t"] + rc.RETRY_S - 1e-9
    assert {3, 4, 5} <= set(r.replaced_steps)
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_a_failed_re_solve_at_a_touchdown_keeps_the_horizon_s_remainder(monkeypatch):
    """At the touchdown of a re-placed foot the horizon is re-solved from the new stance. If
    that finds nothing (here the solver's answers are marked infeasible), the controller keeps
    what is left of the horizon it had (its next switches and footholds: ``replan_failed``
    with ``kept = "remainder"``), not the Eq. (16) fallback, and tries again RETRY_S later."""
    from dataclasses import replace

    import psp_opt.control.recovery_horizon as horizon
    import psp_opt.control.robust_controller as rc

    solve, stances, failed_at = horizon.solve_recovery, [], []

    def failing_first_touchdown_re_solve(problem, *args, **kwargs):
        sol = solve(problem, *args, **kwargs)
        new_stance = bool(stances) and not np.allclose(stances[0], problem.stance_foot_W)
        stances.append(problem.stance_foot_W)
        if new_stance and not failed_at:
            failed_at.append(problem.t0_s)
        if failed_at and problem.t0_s == failed_at[0]:
            return replace(sol, feasible=False, violations={"terminal_orbit": 0.02})
        return sol

    monkeypatch.setattr(horizon, "solve_recovery", failing_first_touchdown_re_solve)
    plan = _plan("flat")
    r = simulate_plan_closed_loop(plan, [Disturbance(0.6, "sagittal", step=2)])
    kinds = [e["kind"] for e in r.events]
    assert "fallback" not in kinds and "no_recovery" not in kinds
    first = next(e for e in r.events if e["kind"] == "recovery")
    failed = next(e for e in r.events if e["kind"] == "replan_failed")
    assert failed["kept"] == "remainder" and failed["t"] == failed_at[0]
    assert failed["constraint"] == "terminal_orbit"
    # the first re-placed foot landed where the first horizon put it; then the remainder
    landed = next(e for e in r.events if e["kind"] == "replaced" and e["t"] <= failed["t"])
    assert np.allclose(landed["foot_after"], first["footholds"][0])
    retry = [e for e in r.events if e["kind"] == "replanned" and e["t"] > failed["t"]]
    assert retry and retry[0]["t"] >= failed["t"] + rc.RETRY_S - 1e-9
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_a_backward_push_that_stalls_the_com_is_caught_by_a_step_back():
    """1.6 m/s backward at mid-stance on flat ground turns the CoM back before its transition
    (0.6 m/s forward becomes 1.0 m/s backward): no forward step can catch it. The horizon's
    first switch is then made backwards: the swing foot lands behind the stance foot, the CoM
    turns over it and the walk goes on forward. The run passes the independent checks and ends
    on the plan's last foothold."""
    plan = _plan("flat")
    r = simulate_plan_closed_loop(plan, [Disturbance(-1.6, "sagittal", step=2)])
    rec = next(e for e in r.events if e["kind"] == "recovery")
    assert rec["approach"][0] == -1.0 and rec["approach"][-1] == 1.0
    e = np.array([math.cos(plan.steps[2].heading_rad), math.sin(plan.steps[2].heading_rad)])
    step_back = np.asarray(rec["footholds"][0])[:2]
    assert float(e @ (step_back - plan.steps[2].foot_W[:2])) < -0.2  # behind the stance foot
    assert 3 in r.replaced_steps
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)
    last = r.plan.steps[-1].foot_W
    assert np.linalg.norm(last[:2] - plan.steps[-1].foot_W[:2]) < 0.05


def test_a_fast_forward_push_is_caught_on_blocks_the_plan_does_not_use():
    """Convex terrain, 1.5 m/s forward at mid-stance of step 2: neither the planned blocks nor
    a free solve's snapped ones give a feasible horizon (this push fell with ``no_recovery``,
    ``min_swing_time``); the horizon's other block combinations do (a foot on the block after
    the planned one), and the run passes the independent checks within the flywheel limit."""
    plan = _plan("convex")
    r = simulate_plan_closed_loop(plan, [Disturbance(1.5, "sagittal", step=2, phase=0.5)])
    kinds = [e["kind"] for e in r.events]
    assert "recovery" in kinds and "no_recovery" not in kinds and "fallback" not in kinds
    first = next(e for e in r.events if e["kind"] == "recovery")
    planned = [plan.steps[first["step"] + j].block_index for j in range(len(first["blocks"]))]
    assert list(first["blocks"]) != planned
    assert r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)
