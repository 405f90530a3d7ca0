"""Robust recovery control of paper Section IV: DP policies, boundary layer, bundles.

Modules: :mod:`~psp_opt.control.dp` (Eq. 13 on a grid, exact stage transitions),
:mod:`~psp_opt.control.policy` (tables, lookup, ``.npz`` files),
:mod:`~psp_opt.control.boundary_layer` (Eq. 14), :mod:`~psp_opt.control.closed_loop_1d`
(reduced-order closed loop of one step), :mod:`~psp_opt.control.bundles` (B, R and the
Theorem's estimate), :mod:`~psp_opt.control.steps` (policies for a list of steps),
:mod:`~psp_opt.control.replacement` (Eq. 16 foot re-placement, capturability limit),
:mod:`~psp_opt.control.closed_loop` (closed-loop run of both stages along a Plan, pushes),
:mod:`~psp_opt.control.robustness` (largest recoverable push vs capturability).
"""

from psp_opt.control.boundary_layer import BoundaryLayerController, boundary_layer_control
from psp_opt.control.bundles import BundleResult, compute_bundles, sigma0_max
from psp_opt.control.closed_loop import (
    ClosedLoopOptions,
    Disturbance,
    PlanClosedLoopResult,
    simulate_plan_closed_loop,
    split_at_disturbances,
)
from psp_opt.control.closed_loop_1d import ClosedLoopResult, simulate_closed_loop
from psp_opt.control.dp import (
    DPParameters,
    DPTables,
    scaled_to_robot,
    solve_dp_tables,
    stage_cost,
    stage_transition,
    table_one_parameters,
    terminal_cost,
)
from psp_opt.control.policy import POLICY_FORMAT, Policy, build_policy, load_policy
from psp_opt.control.replacement import (
    capturability_limit_infinite,
    capturability_limits,
    capture_point,
    foot_replacement,
    n_step_replacement,
)
from psp_opt.control.robustness import (
    RobustnessRow,
    capturability_reference,
    largest_recoverable_push,
    push_recovered,
    robustness_table,
)
from psp_opt.control.steps import StepSpec, build_step_policies, step_parameters

__all__ = [
    "ClosedLoopOptions",
    "Disturbance",
    "PlanClosedLoopResult",
    "RobustnessRow",
    "capturability_reference",
    "largest_recoverable_push",
    "push_recovered",
    "robustness_table",
    "simulate_plan_closed_loop",
    "split_at_disturbances",
    "POLICY_FORMAT",
    "StepSpec",
    "build_step_policies",
    "capturability_limit_infinite",
    "capturability_limits",
    "capture_point",
    "foot_replacement",
    "n_step_replacement",
    "step_parameters",
    "BoundaryLayerController",
    "BundleResult",
    "ClosedLoopResult",
    "DPParameters",
    "DPTables",
    "Policy",
    "boundary_layer_control",
    "build_policy",
    "compute_bundles",
    "load_policy",
    "scaled_to_robot",
    "sigma0_max",
    "simulate_closed_loop",
    "solve_dp_tables",
    "stage_cost",
    "stage_transition",
    "table_one_parameters",
    "terminal_cost",
]
