"""The live, re-planned walk the robust controller works on: one :class:`LiveStep` per plan step.

A :class:`LiveStep` starts as a copy of its :class:`~psp_opt.plan.PlanStep` (foothold, block,
CoM surface, omega, heading frame, transition position) and is changed by the second stage
(re-placed footholds, recovery orbits, switch times). :class:`ActiveRecovery` is the recovery
horizon being executed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.control.stepping import RecoveryPlan
from psp_opt.model.pendulum import CoMSurface
from psp_opt.plan import PlanStep


@dataclass
class ActiveRecovery:
    """The horizon being executed: from stance ``stance`` to the terminal step ``end``."""

    stance: int
    end: int
    t_solved: float
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    plan: RecoveryPlan
    stale: bool = False  # a re-solve failed: followed from the state then, retried regularly


RETRY_S = 0.05
"""A horizon kept after a failed re-solve is re-solved again after this long (s)."""


@dataclass
class LiveStep:
    """Mutable working copy of one step during the run."""

    plan: PlanStep
    foot: np.ndarray
    block: int
    surface: CoMSurface
    omega: float
    e: np.ndarray
    n: np.ndarray
    s_trans: float | None  # sagittal transition position (None: final step)
    s_ds: float | None = None  # sagittal position where the next dual support starts
    start_s: float = math.nan
    binding: list[str] = field(default_factory=list)
    replaced: bool = False
    moved: bool = False
    t_start: float = math.nan
    t_end: float = math.nan
    t_guard: float = math.nan
    trans_p: np.ndarray | None = None
    trans_v: np.ndarray | None = None
    lateral_offset: float = 0.0
    target_apex_mps: float | None = None  # recovery orbit's apex velocity (None: the plan's)
    recovery_foot: np.ndarray | None = None  # foothold decided by the second stage
    recovery_block: int | None = None
    recovery_dp: bool = True  # the DP first stage may act (off on non-terminal recovery steps)
    recovery_timing: bool = False  # the dual support after this step keeps the horizon's timing
    approach: float = 1.0  # direction of the CoM along e at the next switch (-1: a step back)

    @property
    def apex_velocity_mps(self) -> float:
        """Apex velocity the first stage steers to (m/s)."""
        return self.plan.apex_velocity_mps if self.target_apex_mps is None else self.target_apex_mps

    @property
    def s_f(self) -> float:
        return float(self.e @ self.foot[:2])

    @property
    def l_f(self) -> float:
        return float(self.n @ self.foot[:2])
