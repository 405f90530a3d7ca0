"""Recovery horizons of the reduced-order closed loop (issue 10): the dual support after a
horizon's terminal step, steps back only when the CoM may stall."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from psp_opt.control.closed_loop import (
    DEFAULT_OPTIONS,
    Disturbance,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from tests.plan_checks import check_plan_document


def _recorded_problems(monkeypatch) -> list:
    """The list every horizon problem the controller solves is appended to (from now on)."""
    import psp_opt.control.recovery_horizon as horizon

    solve, problems = horizon.solve_recovery, []

    def recording(problem, *args, **kwargs):
        problems.append(problem)
        return solve(problem, *args, **kwargs)

    monkeypatch.setattr(horizon, "solve_recovery", recording)
    return problems


def test_the_dual_support_after_the_horizon_s_terminal_step_keeps_its_friction_cones(
    monkeypatch,
):
    """Circular ground, 1.6 m/s forward at mid-stance of step 2, horizons with 0.1 s dual
    supports: the terminal step's orbit then walks onto the plan's step 6. The horizon models
    that dual support too (legs, friction cones, transfer), so the run passes the independent
    checks (without it the horizon put the terminal foot where the transfer onto foot 6 left
    its friction cone: [-120, -88, 142] N at 2.25 s, a fall)."""
    problems = _recorded_problems(monkeypatch)
    plan = plan_walk(make_terrain("circular", 8, 0), 8)
    opts = replace(DEFAULT_OPTIONS, recovery_half_ds_s=0.05)
    r = simulate_plan_closed_loop(plan, [Disturbance(1.6, "sagittal", step=2)], opts)
    kinds = [e["kind"] for e in r.events]
    assert "recovery" in kinds and "no_recovery" not in kinds and "fallback" not in kinds
    first = next(e for e in r.events if e["kind"] == "recovery")
    assert first["terminal_step"] == 5
    nxt = problems[0].next_stance
    assert nxt is not None and np.allclose(nxt.foot_W, plan.steps[6].foot_W)
    for piece in split_at_disturbances(r.to_dict()):
        check_plan_document(piece, nominal=False)


def test_a_push_still_acting_holds_the_first_touchdown_back_until_it_is_felt_whole(monkeypatch):
    """Convex ground (7 steps, seed 1), a 225 N x 0.1 s pulse towards the swing side (0.75
    m/s) at mid-stance of step 2. The horizons re-solved while the pulse acts see the CoM
    leave their prediction faster than ``push_acceleration_mps2``: their earliest switch is
    ``push_commit_delay_s`` later, so the swing foot lands after the pulse has ended, on a
    foothold solved from the whole push. Recovered, and the run passes the independent plan
    checks. (Without the delay the foot landed 40 ms into the pulse on a foothold solved
    from a third of it; the re-solve at the next stance failed on the flywheel torque and
    the CoM left the leg's range at step 4.)"""
    problems = _recorded_problems(monkeypatch)
    plan = plan_walk(make_terrain("convex", 7, 1), 7)
    pulse = Disturbance(0.0, "lateral", step=2, phase=0.5, force_n=225.0, duration_s=0.1)
    r = simulate_plan_closed_loop(plan, [pulse])
    kinds = [e["kind"] for e in r.events]
    assert "recovery" in kinds and "no_recovery" not in kinds and "fallback" not in kinds
    assert r.max_flywheel_torque_nm <= plan.robot.flywheel_torque_max_nm
    d = r.to_dict()
    (pushes,) = list(_find(d, "disturbances"))
    (push,) = [x for x in pushes if x.get("duration")]
    t_on, t_off = push["t"], push["t"] + push["duration"]
    opt = DEFAULT_OPTIONS
    held = [
        p
        for p in problems
        if p.earliest_switch_s
        >= p.t0_s + p.half_ds_s + 2 * opt.control_period_s + opt.push_commit_delay_s - 1e-9
    ]
    assert held and all(t_on < p.t0_s <= t_off + 0.011 for p in held)
    # the swing foot of step 3 landed after the pulse
    (ds,) = [x for x in _find(d, "dual_support") if isinstance(x, list)]
    t_land = next(x["t_start"] for x in ds if x["steps"] == [2, 3])
    assert t_land > t_off
    for piece in split_at_disturbances(d):
        check_plan_document(piece, nominal=False)


def _find(doc, key):
    """Every value under ``key`` anywhere in the nested dict/list ``doc``."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k == key:
                yield v
            yield from _find(v, key)
    elif isinstance(doc, list):
        for v in doc:
            yield from _find(v, key)


@pytest.mark.parametrize(
    "field, value",
    [
        ("push_acceleration_mps2", -1.0),
        ("push_commit_delay_s", float("nan")),
        ("swing_speed_max_mps", 0.0),
        ("recovery_torque_share_max", 1.5),
    ],
)
def test_bad_recovery_options_are_refused_by_name(field, value):
    from psp_opt.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match=field):
        replace(DEFAULT_OPTIONS, **{field: value})
