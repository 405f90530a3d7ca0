"""Recovery horizons of the reduced-order closed loop (issue 10): the dual support after a
horizon's terminal step, steps back only when the CoM may stall."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from psp_opt.control.closed_loop import (
    DEFAULT_OPTIONS,
    Disturbance,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.planning import plan_walk
from psp_opt.terrain.generators import make_terrain
from tests.plan_checks import check_plan_document


def test_the_dual_support_after_the_horizon_s_terminal_step_keeps_its_friction_cones(
    monkeypatch,
):
    """Circular ground, 1.6 m/s forward at mid-stance of step 2, horizons with 0.1 s dual
    supports: the terminal step's orbit then walks onto the plan's step 6. The horizon models
    that dual support too (legs, friction cones, transfer), so the run passes the independent
    checks (without it the horizon put the terminal foot where the transfer onto foot 6 left
    its friction cone: [-120, -88, 142] N at 2.25 s, a fall)."""
    import psp_opt.control.recovery_horizon as horizon

    solve, problems = horizon.solve_recovery, []

    def recording(problem, *args, **kwargs):
        problems.append(problem)
        return solve(problem, *args, **kwargs)

    monkeypatch.setattr(horizon, "solve_recovery", recording)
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
