"""One check per example notebook on the numbers it computes, run inside its kernel.

``tests/test_notebooks.py`` runs each notebook in a Jupyter kernel and then one more cell,
``notebook_checks.check(name, globals())``, so that a failed check shows its traceback
as that cell's error. Only numpy and psp_opt are imported here (no pytest).
"""

from __future__ import annotations

import numpy as np


def _check_01(ns: dict) -> None:
    assert ns["max_error"] < 1e-8
    assert ns["pivot_error"] < 1e-8


def _check_02(ns: dict) -> None:
    dh = np.abs(ns["dh_100"])
    assert dh.size == 99 and dh.min() >= 0.1 and dh.max() <= 0.3
    assert all(len(p.steps) == 25 for p in ns["plans"].values())


def _check_03(ns: dict) -> None:
    assert ns["max_friction_angle_deg"] < 45.0
    v = ns["v_sagittal"]
    assert v.max() > 0.3 and v.min() < -0.3


def _check_04(ns: dict) -> None:
    assert [r.recovered for r in ns["recoveries"]] == [True, True]
    assert ns["recoveries"][0].sigma[0] > 0 > ns["recoveries"][1].sigma[0]
    assert ns["sigma0_max_mismatch"] < 1e-12
    assert not ns["big"].recovered


def _check_05(ns: dict) -> None:
    small, big = ns["small"], ns["big"]
    # the DP alone: no second stage, no foot moved along the heading, sigma back in B(eps)
    assert small.replaced_steps == ()
    assert not [e for e in small.events if e["kind"] in ("outside_R", "replaced")]
    assert np.abs(ns["small_sag"]).max() < 1e-9
    assert abs(ns["small_sigma"]) <= small.epsilon
    # the horizon: the next foot re-placed, sooner (0.05 s or more) and not behind the plan,
    # and the run stops nearly at rest
    k = ns["PUSH_STEP"]
    sooner = ns["plan"].steps[k].transition_time_s - big.plan.steps[k].transition_time_s
    assert k + 1 in big.replaced_steps and sooner > 0.05 and ns["big_sag"][k + 1] > 0.0
    assert ns["big_final_speed"] < 0.15 and ns["big_final_distance"] < 0.05
    # the lateral push moves feet across the heading
    assert np.abs(ns["lateral_lat"]).max() > 0.05
    assert all(r.dv_replacement >= r.dv_first_stage for r in ns["rows"])
    assert len(ns["pieces"]) == 2


def _check_06(ns: dict) -> None:
    from psp_opt.planning import check_plan_limits

    summary = ns["summary"]
    assert summary["objective"] <= summary["warm_start_objective"]
    check_plan_limits(ns["optimised"])
    assert len(ns["sigma_optimised"]) == ns["N_STEPS"] - 1
    # the robustness term lifts the smallest re-placement margin above the heuristic plan's
    assert len(ns["margin_optimised"]) == ns["N_STEPS"] - 2
    assert ns["margin_optimised"].min() > ns["margin_heuristic"].min()
    assert ns["margin_optimised"].min() > ns["margin_no_robustness"].min()
    assert ns["collocation"].success
    # with the robustness weight 0 both pose the same objective: the same optimum
    assert abs(ns["collocation"].objective - ns["summary_0"]["objective"]) < 1e-3
    assert ns["dv"] < 0.01


CHECKS = {
    "01": _check_01,
    "02": _check_02,
    "03": _check_03,
    "04": _check_04,
    "05": _check_05,
    "06": _check_06,
}


def check(name: str, ns: dict) -> str:
    """Run the check of notebook ``name`` (``NN_...``) on its namespace ``ns``."""
    CHECKS[name[:2]](ns)
    return f"{name}: checked"
