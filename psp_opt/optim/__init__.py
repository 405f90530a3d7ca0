"""Optimisation of keyframes, CoM surfaces and footholds (CasADi + IPOPT), and a
direct-collocation baseline for comparison."""

from psp_opt.optim.keyframe_nlp import (
    KeyframeDesign,
    KeyframeNlp,
    KeyframeNlpOptions,
    OptimizationResult,
    optimize_plan,
    optimize_plan_details,
)

__all__ = [
    "KeyframeDesign",
    "KeyframeNlp",
    "KeyframeNlpOptions",
    "OptimizationResult",
    "optimize_plan",
    "optimize_plan_details",
]
