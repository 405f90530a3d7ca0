"""The record of a Drake run, :class:`SimulationResult`, and its psp-sim/1 JSON format.

No Drake here: a result (and the :class:`Push` pulses it lists) can be built, written and read
without pydrake. The run itself is :func:`psp_opt.sim.simulate.simulate`.

psp-sim/1 (JSON)::

    {"format": "psp-sim/1", "mass": kg,
     "samples": {"t": [s], "com": [[x,y,z]], "com_velocity": [[..]], "torso_rpy": [[r,p,y]],
                 "contact_forces": {"left": [[fx,fy,fz]], "right": [..]},
                 "friction_ratio": [r], "friction_ratio_loaded": [r],
                 "wheel_speed": [[w_pitch, w_roll]], "wheel_saturated": [bool]},
     "wheels": {"speed_max": rad/s, "max_abs_speed": [p, r], "saturated_fraction": [p, r],
                "saturated": bool},
     "plan_steps": N or null,
     "touchdowns": [{"step", "foot", "t", "planned": [x,y,z], "actual": [x,y,z],
                     "plan_foothold": [x,y,z], "replaced": bool, "closing": bool or null}],
     "pushes": [{"t", "force": [fx,fy,fz], "duration", "step", "phase", "direction",
                 "force_n"}],
     "first_stage": {"t", "step", "sigma", "omega", "tau_y", "tracking", "tau_x"}
                    (lists, 100 Hz),
     "recovery_events": [{"t", "step", "kind", ...}]  (the robust controller's decisions),
     "fell": bool, "sim_seconds": s, "wall_seconds": s,
     "stance_slip": m, "world": {...} or null}

``contact_forces`` are the net forces of the ground on each foot, world frame (N).
``friction_ratio`` is, per sample, the largest ``|f_t| / f_n`` over the feet's point contacts
in Drake's ``ContactResults`` (normal and tangential parts along each contact's own normal;
contacts with ``f_n`` below :data:`FRICTION_RATIO_MIN_NORMAL_N` ignored; 0 if none);
``friction_ratio_loaded`` the same over loaded contacts (``f_n`` above
:data:`LOADED_CONTACT_FRACTION` of the weight).
``wheel_speed`` is each reaction wheel's speed relative to the torso (rad/s) at the sample;
``wheel_saturated`` is true when a wheel was saturated at any control tick since the previous
sample (its speed limit ``speed_max`` held its torque at the bound, see
:meth:`~psp_opt.sim.controller.WholeBodyController.wheel_torque_bounds`); ``max_abs_speed`` and
``saturated_fraction`` are over all control ticks.
``planned`` of a touchdown is the foothold in force when the foot landed: the plan's, or the
re-placed one after a step adjustment (see :mod:`psp_opt.sim.controller`).
A touchdown's ``step`` is the index of the plan step whose stance it begins (the robot
starts on step 0's foot, so an N-step plan's touchdowns are steps 1..N-1), except the
**closing touchdown**: after the plan's end the simulator lands the free foot beside the last
foothold, with index ``N = plan_steps`` (one past the plan's last step, no plan step) and
``"closing": true``. ``closing`` is null when ``plan_steps`` is not known (a result made
without it); :meth:`SimulationResult.is_closing` tells the same in Python.
``stance_slip`` is the largest horizontal distance a stance foot moved (in the simulated
world) from where it was at the first log sample of its stance (m). ``world`` is the
:meth:`~psp_opt.control.world.WorldErrors.to_dict` of the world's errors (null: none given).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from psp_opt.files import write_json
from psp_opt.sim.biped_model import SIDES

SIM_FORMAT = "psp-sim/1"

FRICTION_RATIO_MIN_NORMAL_N = 5.0
"""Contacts with a smaller normal force are left out of the friction ratio (N)."""

LOADED_CONTACT_FRACTION = 0.05
"""A contact counts as loaded above this fraction of the weight (``friction_ratio_loaded``)."""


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


def _plain(x):
    """JSON fallback for numpy values in event details."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


@dataclass(frozen=True)
class SimulationResult:
    """A run: time samples (N,), (N, 3) arrays, touchdowns, pushes (see module docstring)."""

    mass_kg: float
    t_s: np.ndarray
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    torso_rpy: np.ndarray
    contact_forces_W: dict
    touchdowns: tuple
    pushes: tuple
    fell: bool
    sim_seconds: float
    wall_seconds: float
    qp_tick_wall_s: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    qp_failures: int = 0
    friction_ratio: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    replacements: int = 0
    friction_ratio_loaded: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    """Per log sample, the friction ratio over loaded contacts only (``f_n`` above
    :data:`LOADED_CONTACT_FRACTION` of the weight)."""
    friction_ratio_ticks: np.ndarray = field(compare=False, default_factory=lambda: np.zeros(0))
    """The same at every control tick (the controller's contact results, 500 Hz)."""
    first_stage: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 7)))
    """(M, 7) per single-support tick: t, step, sigma, omega, tau_y, tracking (0/1: 0 while a
    recovery horizon runs), tau_x."""
    wheel_speed_radps: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) per log sample, the (pitch, roll) wheel speeds relative to the torso (rad/s)."""
    wheel_ticks: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 7)))
    """(M, 7) per control tick: t, w_pitch, w_roll (rad/s), u_pitch, u_roll (motor torques,
    N m), saturated_pitch, saturated_roll (0/1)."""
    wheel_speed_max_radps: float = math.inf
    """The wheels' speed limit (rad/s)."""
    recovery_events: tuple = field(compare=False, default=())
    """The robust controller's events (dicts ``{"t", "step", "kind", ...}``: ``outside_R``,
    ``recovery``, ``replanned``, ``replaced``, ``no_recovery``, ``fallback``, ``rejoined``,
    ``tracking``), as :meth:`psp_opt.control.robust_controller.ControllerEvent.to_dict`."""
    stance_slip_m: float = 0.0
    """Largest horizontal slide of a stance foot over its stance, in the world (m)."""
    world: dict | None = field(compare=False, default=None)
    """The world's errors (:meth:`psp_opt.control.world.WorldErrors.to_dict`), or None."""
    plan_steps: int | None = None
    """Number of steps of the executed plan (the closing touchdown's index), or None."""

    def is_closing(self, td) -> bool | None:
        """Whether touchdown ``td`` is the closing touchdown (its ``step`` is
        :attr:`plan_steps`, one past the plan's last step); None if ``plan_steps`` is not
        known."""
        return None if self.plan_steps is None else int(td.step) >= self.plan_steps

    @property
    def plan_touchdowns(self) -> tuple:
        """The touchdowns of plan steps (all but the closing touchdown)."""
        return tuple(td for td in self.touchdowns if not self.is_closing(td))

    @property
    def closing_touchdown(self):
        """The closing touchdown, or None (not reached, or :attr:`plan_steps` not known)."""
        return next((td for td in self.touchdowns if self.is_closing(td)), None)

    @property
    def wheel_saturated_fraction(self) -> np.ndarray:
        """(2,) fraction of the control ticks at which each wheel was saturated."""
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        return w[:, 5:7].mean(axis=0) if len(w) else np.zeros(2)

    @property
    def wheel_saturated(self) -> np.ndarray:
        """(N,) per log sample: a wheel was saturated at a control tick since the last one."""
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        sat = np.concatenate([[0], np.cumsum(w[:, 5:7].max(axis=1))])
        idx = np.searchsorted(w[:, 0], self.t_s, side="right")
        prev = np.concatenate([[0], idx[:-1]])
        return sat[idx] > sat[prev]

    def _wheels_dict(self) -> dict:
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        speed = np.abs(w[:, 1:3]).max(axis=0) if len(w) else np.zeros(2)
        frac = self.wheel_saturated_fraction
        return {
            "speed_max": float(self.wheel_speed_max_radps),
            "max_abs_speed": speed.tolist(),
            "saturated_fraction": frac.tolist(),
            "saturated": bool(frac.max() > 0),
        }

    def to_dict(self) -> dict:
        """The psp-sim/1 document."""
        return {
            "format": SIM_FORMAT,
            "mass": self.mass_kg,
            "samples": {
                "t": self.t_s.tolist(),
                "com": self.com_W.tolist(),
                "com_velocity": self.com_velocity_W.tolist(),
                "torso_rpy": self.torso_rpy.tolist(),
                "contact_forces": {f: self.contact_forces_W[f].tolist() for f in SIDES},
                "friction_ratio": np.asarray(self.friction_ratio).tolist(),
                "friction_ratio_loaded": np.asarray(self.friction_ratio_loaded).tolist(),
                "wheel_speed": np.asarray(self.wheel_speed_radps).tolist(),
                "wheel_saturated": self.wheel_saturated.tolist(),
            },
            "wheels": self._wheels_dict(),
            "plan_steps": self.plan_steps,
            "touchdowns": [
                {
                    "step": int(td.step),
                    "foot": td.foot,
                    "t": float(td.t_s),
                    "planned": np.asarray(td.planned_W).tolist(),
                    "actual": np.asarray(td.actual_W).tolist(),
                    "plan_foothold": None if td.plan_W is None else np.asarray(td.plan_W).tolist(),
                    "replaced": bool(td.replaced),
                    "closing": self.is_closing(td),
                }
                for td in self.touchdowns
            ],
            "pushes": [p.to_dict() for p in self.pushes],
            "first_stage": {
                name: self.first_stage[::5, j].tolist()
                for j, name in enumerate(
                    ("t", "step", "sigma", "omega", "tau_y", "tracking", "tau_x")
                )
            },
            "recovery_events": json.loads(json.dumps(list(self.recovery_events), default=_plain)),
            "fell": bool(self.fell),
            "sim_seconds": float(self.sim_seconds),
            "wall_seconds": float(self.wall_seconds),
            "stance_slip": float(self.stance_slip_m),
            "world": self.world,
        }

    def write_json(self, path) -> Path:
        """Write psp-sim/1 atomically, standard JSON (:func:`psp_opt.files.write_json`)."""
        return write_json(path, self.to_dict())

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_seconds / max(self.wall_seconds, 1e-9)
