"""psp-opt: robust phase-space planning for agile bipedal locomotion over rough terrain.

Implements Zhao, Fernandez and Sentis, *Robust Phase-Space Planning for Agile
Legged Locomotion over Various Terrain Topologies*: the prismatic inverted
pendulum with a flywheel, keyframe planning over rough terrain, the robust
dynamic-programming controller, a CasADi keyframe optimiser and a Drake biped.
"""

from psp_opt.errors import (
    FileFormatError,
    InfeasiblePlanError,
    InvalidParameterError,
    PspError,
    TerrainError,
)
from psp_opt.plan import Plan
from psp_opt.planning import Keyframe, PlannerOptions, plan_walk
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain, load_terrain
from psp_opt.terrain.generators import TERRAIN_KINDS, make_terrain

__version__ = "0.1.0"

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
