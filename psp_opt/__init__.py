"""psp-opt: robust phase-space planning for agile bipedal locomotion over rough terrain.

Implements Zhao, Fernandez and Sentis, *Robust Phase-Space Planning for Agile
Legged Locomotion over Various Terrain Topologies*: the prismatic inverted
pendulum with a flywheel, keyframe planning over rough terrain, the robust
dynamic-programming controller, a CasADi keyframe optimiser and a Drake biped.

The names below are imported on first use (PEP 562), so ``import psp_opt`` (and the
``psp`` command line, which imports it) does not load numpy or scipy until a name that
needs them is asked for; ``from psp_opt import plan_walk`` works as before.
"""

from __future__ import annotations

from psp_opt.errors import (
    FileFormatError,
    InfeasiblePlanError,
    InvalidParameterError,
    PspError,
    TerrainError,
)
from psp_opt.lazy import lazy_attributes

__version__ = "0.1.0"

_LAZY = {
    "DEFAULT_ROBOT": "psp_opt.robot",
    "RobotDescription": "psp_opt.robot",
    "Plan": "psp_opt.plan",
    "Keyframe": "psp_opt.planning",
    "PlannerOptions": "psp_opt.planning",
    "plan_walk": "psp_opt.planning",
    "Terrain": "psp_opt.terrain.blocks",
    "load_terrain": "psp_opt.terrain.blocks",
    "TERRAIN_KINDS": "psp_opt.terrain.kinds",
    "make_terrain": "psp_opt.terrain.generators",
}
"""Re-exported name -> the module it comes from (imported when the name is first read)."""


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)


__all__ = [
    "DEFAULT_ROBOT",
    "Keyframe",
    "Plan",
    "PlannerOptions",
    "TERRAIN_KINDS",
    "Terrain",
    "load_terrain",
    "make_terrain",
    "plan_walk",
    "FileFormatError",
    "InfeasiblePlanError",
    "InvalidParameterError",
    "PspError",
    "RobotDescription",
    "TerrainError",
    "__version__",
]
