"""Keyframe planning over rough terrain (paper Section III)."""

from psp_opt.planning.keyframes import (
    FootholdHint,
    Keyframe,
    footholds_from_terrain,
    heuristic_keyframes,
    load_keyframes,
    turnaround_scenario,
)
from psp_opt.planning.planner import PlannerOptions, check_plan_limits, plan_walk

__all__ = [
    "FootholdHint",
    "Keyframe",
    "PlannerOptions",
    "check_plan_limits",
    "footholds_from_terrain",
    "heuristic_keyframes",
    "load_keyframes",
    "plan_walk",
    "turnaround_scenario",
]
