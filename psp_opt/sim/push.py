"""A force pulse on the torso, :class:`Push` (no Drake): listed by a
:class:`~psp_opt.sim.result.SimulationResult` (psp-sim/1 ``pushes``) and applied by
:class:`~psp_opt.sim.diagram.PushSource`. Importable from :mod:`psp_opt.sim.result` and
:mod:`psp_opt.sim.simulate` too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Push:
    """A force pulse on the torso's centre of mass.

    Attributes:
        t_s: start time (s).
        force_W: (3,) constant force in the world frame during the pulse (N).
        duration_s: pulse length (s).
        step, phase, direction, force_n: how it was specified, or None: the plan step whose
            single support it falls in, the fraction of that single support where it starts,
            ``"sagittal"``/``"lateral"`` and the signed magnitude (N)
            (:func:`psp_opt.sim.plan_adapter.parse_push`).
    """

    t_s: float
    force_W: np.ndarray
    duration_s: float
    step: int | None = None
    phase: float | None = None
    direction: str | None = None
    force_n: float | None = None

    def to_dict(self) -> dict:
        return {
            "t": float(self.t_s),
            "force": np.asarray(self.force_W, float).tolist(),
            "duration": float(self.duration_s),
            "step": None if self.step is None else int(self.step),
            "phase": None if self.phase is None else float(self.phase),
            "direction": self.direction,
            "force_n": None if self.force_n is None else float(self.force_n),
        }
