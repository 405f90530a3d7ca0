"""What goes into and comes out of a reduced-order closed-loop run (:mod:`.closed_loop`).

* :class:`Disturbance`: a velocity impulse or a force pulse on the CoM.
* :data:`ClosedLoopOptions`: the options of the run, the robust controller's own.
* :class:`PlanClosedLoopResult`: the run as a :class:`~psp_opt.plan.Plan` with its extra
  fields, the executed plan, the recovery events and the transition sigmas.

Disturbances
------------
Velocity impulses or force pulses (a constant horizontal force on the CoM for a duration),
in the stance step's heading frame (sagittal ``e_k`` or lateral ``n_k``; a pulse keeps its
world direction), at a given time or at a given phase of a given step's single support (0.5:
mid-stance, the CoM passing over the foot). An impulse keeps the CoM velocity tangent to the
surface; during a dual-support phase it restarts the phase's quintic from the new state. A
pulse during dual support is resisted by the two contacts (the CoM keeps its quintic). The
samples hold the left and right limits of every jump (:data:`EVENT_GAP_S` apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psp_opt.control.robust_controller import ControllerOptions
from psp_opt.errors import InvalidParameterError
from psp_opt.plan import Plan
from psp_opt.validation import finite, positive

ClosedLoopOptions = ControllerOptions
"""The options of :func:`~psp_opt.control.closed_loop.simulate_plan_closed_loop` are the
controller's."""
DIRECTIONS = ("sagittal", "lateral")
"""Axes of a disturbance in the stance step's heading frame (``e_k``, ``n_k``)."""
EVENT_GAP_S = 1e-9
"""Time between the left- and right-limit samples of an event (s)."""


@dataclass(frozen=True)
class Disturbance:
    """A velocity impulse or a force pulse on the CoM.

    Attributes:
        delta_v_mps: size of the velocity change (m/s) of an impulse, signed (forward / left
            positive); 0 for a force pulse.
        direction: ``"sagittal"`` (along the stance step's heading) or ``"lateral"`` (its
            left normal).
        step: apply during the single support of this step, at ``phase``, or
        t_s: apply (start the pulse) at this time (s). Exactly one of ``step`` and ``t_s``.
        force_n: force of a pulse (N), signed like ``delta_v_mps``; None for an impulse.
        duration_s: duration of the pulse (s), > 0; only with ``force_n``.
        phase: with ``step``, the fraction (0..1) of the step's planned single support at
            which the push starts: the run applies it when the CoM reaches the sagittal
            position the plan has at that time (0.5, the default, is mid-stance).
    """

    delta_v_mps: float = 0.0
    direction: str = "sagittal"
    step: int | None = None
    t_s: float | None = None
    force_n: float | None = None
    duration_s: float | None = None
    phase: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "delta_v_mps", finite("delta_v_mps", self.delta_v_mps))
        if not 0.0 <= finite("phase", self.phase) <= 1.0:
            raise InvalidParameterError(f"phase must be in [0, 1], got {self.phase}")
        if self.direction not in DIRECTIONS:
            raise InvalidParameterError(
                f"direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        if (self.step is None) == (self.t_s is None):
            raise InvalidParameterError("give exactly one of step and t_s for a disturbance")
        if self.step is not None and (
            isinstance(self.step, bool) or int(self.step) != self.step or self.step < 0
        ):
            raise InvalidParameterError(
                f"disturbance step must be an integer >= 0, got {self.step}"
            )
        if self.t_s is not None and finite("t_s", self.t_s) < 0.0:
            raise InvalidParameterError(f"disturbance time must be >= 0, got {self.t_s}")
        if self.force_n is not None:
            object.__setattr__(self, "force_n", finite("force_n", self.force_n))
            if self.duration_s is None:
                raise InvalidParameterError("a force pulse needs duration_s")
            object.__setattr__(self, "duration_s", positive("duration_s", self.duration_s))
            if self.delta_v_mps != 0.0:
                raise InvalidParameterError(
                    "give either delta_v_mps (impulse) or force_n (pulse), not both"
                )
        elif self.duration_s is not None:
            raise InvalidParameterError("duration_s is only for force pulses (give force_n)")

    @property
    def is_force_pulse(self) -> bool:
        """True for a force pulse, False for a velocity impulse."""
        return self.force_n is not None

    @classmethod
    def force_pulse(
        cls,
        force_n: float,
        duration_s: float,
        direction: str = "sagittal",
        *,
        step: int | None = None,
        t_s: float | None = None,
        phase: float = 0.5,
    ) -> Disturbance:
        """A force pulse of ``force_n`` N for ``duration_s`` s (see the class docstring)."""
        return cls(0.0, direction, step, t_s, force_n, duration_s, phase)


@dataclass(frozen=True, eq=False)
class PlanClosedLoopResult:
    """A closed-loop run along a plan.

    Attributes:
        plan: the run as a :class:`Plan` (re-placed footholds, closed-loop samples, dual
            and single support modes); its ``extra`` holds ``disturbances``, ``controls``,
            ``recovery``, ``nominal_footholds`` and ``closed_loop`` (options and summary,
            with the ``dual_support`` phases).
        nominal: the plan that was executed.
        events: recovery events (dicts: ``t``, ``step``, ``kind``, ...).
        sigma_at_transitions: (n-1,) sagittal sigma of each step at its transition (the
            guard crossing of the virtual unforced continuation), w.r.t. the orbit the
            step was executing (m^4/s^2).
        epsilon: sagittal bundle half-width (m^4/s^2).
        replaced_steps: indices of steps whose foot the second stage moved.
        max_flywheel_torque_nm: largest |component| of the realised flywheel moment.
    """

    plan: Plan
    nominal: Plan
    events: tuple[dict, ...]
    sigma_at_transitions: np.ndarray
    epsilon: float
    replaced_steps: tuple[int, ...]
    max_flywheel_torque_nm: float

    def to_dict(self) -> dict:
        """The psp-plan/1 document with the extra fields."""
        return self.plan.to_dict()
