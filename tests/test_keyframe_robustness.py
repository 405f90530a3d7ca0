"""The keyframe NLP's robustness term (psp_opt.optim.keyframe.robustness) against independent
computations: finite differences, the linear inverted pendulum propagated in closed form, the
viability limit of the reduced model, and the plans' foothold-to-edge margins."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from psp_opt.control.viability import ViabilityOptions, lip_propagate, viability_limit
from psp_opt.errors import InfeasiblePlanError
from psp_opt.optim.keyframe.robustness import (
    FLYWHEEL_SHARE,
    absorbed_push,
    softmin,
    switch_delay,
)
from psp_opt.optim.keyframe_nlp import design_from_plan, get_nlp, optimize_plan
from psp_opt.planning import footholds_from_terrain, plan_walk
from psp_opt.robot import DEFAULT_ROBOT as R
from psp_opt.terrain.generators import make_terrain

CASES = (("convex", 41), ("inclined", 42), ("circular", 43))


def _surrogate(terrain, plan, n):
    """(N-2, 4) per step and direction (forward, backward, inward, outward), m/s."""
    hints = list(footholds_from_terrain(terrain, n))
    nlp = get_nlp(n)
    return nlp.robustness_margins(design_from_plan(plan, hints), nlp.problem_data(terrain, hints))


def test_surrogate_gradient_matches_finite_differences():
    x = ca.SX.sym("x", 6)  # v, h, s-_{k-1}, s+_k, room, a fourth row
    w = ca.sqrt(R.gravity_mps2 / x[1])
    tau = switch_delay(x[0], w, x[2], x[3], 0.1, R.min_swing_time_s)
    rows = [absorbed_push(w, x[4], tau, R), absorbed_push(w, x[5], tau, R), 0.4 + 0 * x[0]]
    f = ca.Function("f", [x], [softmin(rows, 0.02)])
    jac = ca.Function("j", [x], [ca.jacobian(f(x), x)])
    rng = np.random.default_rng(0)
    for _ in range(20):
        x0 = np.array([0.3, 0.9, -0.3, 0.2, 0.05, 0.05]) + rng.uniform(0, 1, 6) * [
            0.6,
            0.2,
            0.25,
            0.25,
            0.2,
            0.2,
        ]
        g = np.asarray(jac(x0)).ravel()
        fd = np.array(
            [
                (float(f(x0 + 1e-6 * np.eye(6)[i])) - float(f(x0 - 1e-6 * np.eye(6)[i]))) / 2e-6
                for i in range(6)
            ]
        )
        assert np.allclose(g, fd, rtol=1e-5, atol=1e-7)
        # a smooth minimum: at most the smallest row, within scale * log(rows) of it
        vals = [float(ca.Function("r", [x], [r])(x0)) for r in rows]
        assert min(vals) - 0.02 * np.log(3) - 1e-12 <= float(f(x0)) <= min(vals) + 1e-12


@pytest.mark.parametrize("tau", [0.1, 0.25, 0.5])
def test_absorbed_push_keeps_the_capture_point_on_the_re_placed_foot(tau):
    """Pushed and unpushed pendulums from the same state, the pushed one on a pivot shifted by
    the flywheel's share: after tau their capture points differ by exactly the room."""
    w, dv = 3.13, 0.4
    r = FLYWHEEL_SHARE * R.flywheel_torque_max_nm / R.weight_n
    c0, v0 = 0.05, 0.1
    c_a, v_a = lip_propagate(c0, v0, 0.0, w, tau)
    c_b, v_b = lip_propagate(c0, v0 + dv, r, w, tau)  # the pivot shifted along the push
    room = (c_b + v_b / w) - (c_a + v_a / w)
    assert float(absorbed_push(w, room, tau, R)) == pytest.approx(dv, rel=1e-9)


def test_swing_slack_buys_robustness():
    """Landing right after the push (a long stance before it) beats a late earliest landing."""
    w = np.sqrt(R.gravity_mps2 / 1.0)
    late = float(switch_delay(0.6, w, -0.05, 0.3, 0.1, R.min_swing_time_s))
    early = float(switch_delay(0.6, w, -0.35, 0.3, 0.1, R.min_swing_time_s))
    assert early == pytest.approx(0.1, abs=1e-3) and late > early + 0.05
    assert float(absorbed_push(w, 0.1, early, R)) > float(absorbed_push(w, 0.1, late, R))


@pytest.fixture(scope="module")
def plans():
    out = {}
    for kind, seed in CASES:
        t = make_terrain(kind, 5, seed)
        out[kind] = (
            t,
            plan_walk(t, 5),
            optimize_plan(t, 5),
            optimize_plan(t, 5, robustness_weight=0),
        )
    return out


def _edge_margins(plan):
    """(N-2,) distances (m) of feet 2..N-1 from their block's edges."""
    blocks = plan.terrain.blocks
    return np.array([blocks[s.block_index].signed_margin(*s.foot_W[:2]) for s in plan.steps[2:]])


def test_the_term_keeps_feet_away_from_block_edges(plans):
    for t, _heuristic, robust, plain in plans.values():
        assert _surrogate(t, robust, 5).min() > _surrogate(t, plain, 5).min() + 0.05
        assert _edge_margins(robust).mean() > _edge_margins(plain).mean()


def test_surrogate_ranks_plans_like_the_viability_limit_for_outward_pushes(plans):
    """Outward (towards the stance foot's side), the first recovery step is bounded by the
    step width to ``w_min`` in both models: of the pairs of plans (heuristic, optimised,
    weight 0 per terrain) that both tell apart, the one with the larger surrogate mostly has
    the larger viability limit (planned blocks, the loop's dual supports and flywheel share;
    5 of 7 pairs measured). Inward and forward pushes are not ranked so: their viability
    limits are bound by the dual support's friction, ``max_stance`` and later steps, which
    the surrogate leaves out (9 of 16 pairs agreed over both lateral directions)."""
    opt = ViabilityOptions(blocks="planned", dual_support_s=0.1, flywheel_share=0.6)
    agree = total = 0
    for t, heuristic, robust, plain in plans.values():
        sur, via = [], []
        for p in (heuristic, robust, plain):
            sur.append(_surrogate(t, p, 5)[1, 3])
            try:
                via.append(viability_limit(p, 2, "outward", 0.5, opt).dv_mps)
            except InfeasiblePlanError:  # no verified recovery: no ranking
                via.append(np.nan)
        for i in range(3):
            for j in range(i + 1, 3):
                if abs(sur[i] - sur[j]) > 0.05 and abs(via[i] - via[j]) > 0.02:
                    total += 1
                    agree += (sur[i] - sur[j]) * (via[i] - via[j]) > 0
    assert total >= 4 and agree > 0.5 * total
