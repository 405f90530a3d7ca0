"""Keyframe planning over rough terrain (paper Section III)."""

from psp_opt.planning.keyframes import (
    FootholdHint,
    Keyframe,
    footholds_from_terrain,
    heuristic_keyframes,
    load_keyframes,
    turnaround_scenario,
)
from psp_opt.planning.planner import (
    PlannerOptions,
    StepSpec,
    check_plan_limits,
    plan_from_steps,
    plan_to_specs,
    plan_walk,
)

__all__ = [
    "FootholdHint",
    "Keyframe",
    "PlannerOptions",
    "StepSpec",
    "check_plan_limits",
    "plan_from_steps",
    "plan_to_specs",
    "footholds_from_terrain",
    "heuristic_keyframes",
    "load_keyframes",
    "plan_walk",
    "turnaround_scenario",
]
