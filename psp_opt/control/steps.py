"""DP policies for a sequence of planned steps (one sagittal policy per step)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from tqdm import tqdm

from psp_opt.control.dp import DPParameters
from psp_opt.control.policy import Policy, build_policy
from psp_opt.validation import finite, positive


@dataclass(frozen=True)
class StepSpec:
    """The planned orbit of one step, as the DP needs it.

    Attributes:
        foot_m: sagittal foot position x_f (m).
        omega_ref: planned phase-space slope (1/s).
        apex_velocity_mps: planned apex velocity (m/s), > 0.
        stage_start_m: first stage position (m), e.g. the previous transition.
        transition_m: this step's transition position, the last stage (m).
    """

    foot_m: float
    omega_ref: float
    apex_velocity_mps: float
    stage_start_m: float
    transition_m: float

    def __post_init__(self) -> None:
        for name in ("foot_m", "stage_start_m", "transition_m"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))
        for name in ("omega_ref", "apex_velocity_mps"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))


def step_parameters(step: StepSpec, base: DPParameters | None = None) -> DPParameters:
    """``base`` (Table I defaults) moved to ``step``.

    The omega range keeps its offsets from ``omega_ref`` (Table I: -0.30 / +0.30 1/s);
    grids, weights, mass and torque range are those of ``base``.
    """
    base = base if base is not None else DPParameters()
    lo = step.omega_ref + (base.omega_range[0] - base.omega_ref)
    hi = step.omega_ref + (base.omega_range[1] - base.omega_ref)
    return replace(
        base,
        axis="sagittal",
        foot_m=step.foot_m,
        omega_ref=step.omega_ref,
        omega_range=(max(lo, 1e-6), hi),
        apex_velocity_mps=step.apex_velocity_mps,
        stage_start_m=step.stage_start_m,
        stage_stop_m=step.transition_m,
    )


def build_step_policies(
    steps: Sequence[StepSpec],
    base: DPParameters | None = None,
    *,
    progress: bool = False,
) -> list[Policy]:
    """One policy per step (see :func:`step_parameters`); a tqdm bar if ``progress``.

    With the Table I grid (21 x 21 controls, 0.01 m stages) a step takes a few tens of
    milliseconds, so 25 steps take about a second.
    """
    out = []
    for step in tqdm(steps, desc="DP policies", unit="step", disable=not progress):
        out.append(build_policy(step_parameters(step, base)))
    return out
