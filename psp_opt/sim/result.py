"""The record of a Drake run, :class:`SimulationResult`, and its psp-sim/1 JSON format.

No Drake here: a result (and the :class:`Push` pulses it lists) can be built, written
(:meth:`SimulationResult.write_json`) and read back (:meth:`SimulationResult.from_json`,
:meth:`SimulationResult.from_dict`) without pydrake. The run itself is
:func:`psp_opt.sim.simulate.simulate`.

psp-sim/1 (JSON)::

    {"format": "psp-sim/1", "mass": kg,
     "joints": {"names": [name], "types": ["revolute" | "prismatic"],
                "position_units": ["rad" | "m"], "velocity_units": ["rad/s" | "m/s"],
                "torque_units": ["N m" | "N"]},
     "foot_radius": m,
     "samples": {"t": [s], "com": [[x,y,z]], "com_velocity": [[..]], "torso_rpy": [[r,p,y]],
                 "contact_forces": {"left": [[fx,fy,fz]], "right": [..]},
                 "friction_ratio": [r], "friction_ratio_loaded": [r],
                 "wheel_speed": [[w_pitch, w_roll]], "wheel_torque": [[u_pitch, u_roll]],
                 "wheel_saturated": [bool],
                 "joint_positions": [[q_j]], "joint_velocities": [[v_j]],
                 "joint_torques": [[u_j]],
                 "foot_positions": {"left": [[x,y,z]], "right": [..]},
                 "swing_foot": ["left" | "right" | null],
                 "swing_foot_position": [[x,y,z] or null]},
     "wheels": {"speed_max": rad/s, "max_abs_speed": [p, r], "saturated_fraction": [p, r],
                "saturated": bool,
                "ticks": {"t": [s], "speed": [[p, r]], "torque": [[p, r]],
                          "saturated": [[bool, bool]]}},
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

World frame, z up, SI units; every list in ``samples`` has one entry per sample (``t``, the
log period of the run, 100 Hz by default), values of the simulated (true) robot.
``contact_forces`` are the net forces of the ground on each foot, world frame (N).
``friction_ratio`` is, per sample, the largest ``|f_t| / f_n`` over the feet's point contacts
in Drake's ``ContactResults`` (normal and tangential parts along each contact's own normal;
contacts with ``f_n`` below :data:`FRICTION_RATIO_MIN_NORMAL_N` ignored; 0 if none);
``friction_ratio_loaded`` the same over loaded contacts (``f_n`` above
:data:`LOADED_CONTACT_FRACTION` of the weight).
``wheel_speed`` is each reaction wheel's speed relative to the torso (rad/s) at the sample;
``wheel_torque`` its motor torque (N m, positive spins the wheel up about its axis, the
torso's y axis for the pitch wheel and x for the roll wheel; the torso gets its opposite);
``wheel_saturated`` is true when a wheel was saturated at any control tick since the previous
sample (its speed limit ``speed_max`` held its torque at the bound, see
:meth:`~psp_opt.sim.controller.WholeBodyController.wheel_torque_bounds`); ``max_abs_speed`` and
``saturated_fraction`` are over all control ticks.
``wheels.ticks`` is the controller's wheel log at every control tick (500 Hz by default):
the wheel speeds it read (rad/s), the motor torques it commanded (N m; null at a tick whose
QP failed, when the previous command is held) and the saturation flags.
``joints`` names the actuated joints (the plant's actuation order: ``pitch_wheel``,
``roll_wheel``, ``yaw_wheel`` (the heading's wheel, which ``wheel_*`` leave out: its speed is
its column of ``joint_velocities``), then per leg ``{side}_hip_roll``, ``{side}_hip_pitch``
(revolute, rad) and ``{side}_leg_length`` (prismatic: the hip-to-foot distance, m)) with their
units; they are the columns of ``joint_positions``, ``joint_velocities`` (per sample, of the
simulated plant) and ``joint_torques`` (N m for a revolute joint, N for the prismatic one). A
sample's torques (``joint_torques`` and ``wheel_torque``) are those the plant applied in its
last time step before the sample (its net actuation), the controller's command held since its
last tick before the sample; they are 0 at t = 0, before the first step.
``foot_positions`` is the centre of each foot sphere (the ``{side}_shin`` frame's origin),
world frame (m); a foot touches the ground ``foot_radius`` below its centre (the contact
points of ``touchdowns`` are on the ground). ``swing_foot`` is, per sample, the foot the
controller swings (its contact mode: from detected liftoff to detected touchdown), null in
double support (and if neither or both feet were in swing); ``swing_foot_position`` is that
foot's ``foot_positions`` entry, null where ``swing_foot`` is. Files written before these
were logged have no ``joints``, ``foot_radius``, ``wheel_torque``, ``joint_*``,
``foot_positions``, ``swing_foot*`` or ``wheels.ticks``: :meth:`SimulationResult.from_dict`
reads them with those empty.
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
Non-finite numbers are written as null (:func:`psp_opt.files.json_bytes`) and read back as
NaN (an infinite ``speed_max`` as infinity).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from psp_opt.errors import FileFormatError
from psp_opt.files import loads_json, read_text, write_json
from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.push import Push
from psp_opt.sim.result_reader import FIRST_STAGE_COLUMNS, JOINT_UNITS, result_fields

__all__ = [
    "FIRST_STAGE_COLUMNS",
    "FRICTION_RATIO_MIN_NORMAL_N",
    "JOINT_UNITS",
    "LOADED_CONTACT_FRACTION",
    "Push",
    "SIM_FORMAT",
    "SimulationResult",
]

SIM_FORMAT = "psp-sim/1"

FRICTION_RATIO_MIN_NORMAL_N = 5.0
"""Contacts with a smaller normal force are left out of the friction ratio (N)."""

LOADED_CONTACT_FRACTION = 0.05
"""A contact counts as loaded above this fraction of the weight (``friction_ratio_loaded``)."""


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
    wheel_torque_nm: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) per log sample, the (pitch, roll) wheel motor torques the plant applied in its
    last step before the sample (N m; positive spins the wheel up)."""
    joint_names: tuple = ()
    """Names of the actuated joints: the columns of :attr:`joint_positions`,
    :attr:`joint_velocities` and :attr:`joint_torques` (the plant's actuation order)."""
    joint_types: tuple = ()
    """Per joint, ``"revolute"`` or ``"prismatic"`` (units: :data:`JOINT_UNITS`)."""
    joint_positions: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 0)))
    """(N, J) per log sample, the actuated joints' positions (rad or m)."""
    joint_velocities: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 0)))
    """(N, J) their velocities (rad/s or m/s)."""
    joint_torques: np.ndarray = field(compare=False, default_factory=lambda: np.zeros((0, 0)))
    """(N, J) their torques (N m) or forces (N) the plant applied in its last step before the
    sample (its net actuation; 0 at t = 0)."""
    foot_positions_W: dict = field(compare=False, default_factory=dict)
    """``{"left": (N, 3), "right": (N, 3)}`` the foot-sphere centres, world frame (m)."""
    swing_foot: tuple = field(compare=False, default=())
    """(N,) per log sample, the foot the controller swings, or None (double support)."""
    foot_radius_m: float = FOOT_RADIUS_M
    """Radius of the foot spheres (m): a foot touches the ground this far below its centre."""
    first_stage_stride: int = field(compare=False, default=5)
    """psp-sim/1 holds every ``first_stage_stride``-th row of :attr:`first_stage` (5: the
    500 Hz ticks at 100 Hz; 1 for a result read from a file, already thinned)."""
    wheels_as_read: dict | None = field(compare=False, default=None)
    """For a result read from a file without ``wheels.ticks`` (written before they were):
    ``{"summary": the file's "wheels", "saturated": (N,) the samples' "wheel_saturated"}``,
    which :attr:`wheel_ticks` (then empty) cannot give; None otherwise."""

    @property
    def swing_foot_W(self) -> np.ndarray:
        """(N, 3) per log sample, the centre of the swing foot (:attr:`swing_foot`), world
        frame (m); NaN where no foot swings (or the feet were not logged)."""
        out = np.full((len(self.swing_foot), 3), np.nan)
        for k, foot in enumerate(self.swing_foot):
            feet = self.foot_positions_W.get(foot) if foot is not None else None
            if feet is not None and k < len(feet):
                out[k] = feet[k]
        return out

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
        if not len(w) and self.wheels_as_read is not None:
            return np.asarray(self.wheels_as_read["summary"]["saturated_fraction"], float)
        return w[:, 5:7].mean(axis=0) if len(w) else np.zeros(2)

    @property
    def wheel_saturated(self) -> np.ndarray:
        """(N,) per log sample: a wheel was saturated at a control tick since the last one."""
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        if not len(w) and self.wheels_as_read is not None:
            return np.asarray(self.wheels_as_read["saturated"], bool)
        sat = np.concatenate([[0], np.cumsum(w[:, 5:7].max(axis=1))])
        idx = np.searchsorted(w[:, 0], self.t_s, side="right")
        prev = np.concatenate([[0], idx[:-1]])
        return sat[idx] > sat[prev]

    def _wheels_dict(self) -> dict:
        w = np.asarray(self.wheel_ticks).reshape(-1, 7)
        speed = np.abs(w[:, 1:3]).max(axis=0) if len(w) else np.zeros(2)
        if not len(w) and self.wheels_as_read is not None:
            speed = np.asarray(self.wheels_as_read["summary"]["max_abs_speed"], float)
        frac = self.wheel_saturated_fraction
        out = {
            "speed_max": float(self.wheel_speed_max_radps),
            "max_abs_speed": speed.tolist(),
            "saturated_fraction": frac.tolist(),
            "saturated": bool(frac.max() > 0),
        }
        if len(w) or self.wheels_as_read is None:
            out["ticks"] = {
                "t": w[:, 0].tolist(),
                "speed": w[:, 1:3].tolist(),
                "torque": w[:, 3:5].tolist(),
                "saturated": (w[:, 5:7] > 0.5).tolist(),
            }
        return out

    def _joints_dict(self) -> dict:
        units = [JOINT_UNITS[kind] for kind in self.joint_types]
        return {
            "names": list(self.joint_names),
            "types": list(self.joint_types),
            "position_units": [u[0] for u in units],
            "velocity_units": [u[1] for u in units],
            "torque_units": [u[2] for u in units],
        }

    def to_dict(self) -> dict:
        """The psp-sim/1 document."""
        swing = self.swing_foot_W
        return {
            "format": SIM_FORMAT,
            "mass": self.mass_kg,
            "joints": self._joints_dict(),
            "foot_radius": float(self.foot_radius_m),
            "samples": {
                "t": self.t_s.tolist(),
                "com": self.com_W.tolist(),
                "com_velocity": self.com_velocity_W.tolist(),
                "torso_rpy": self.torso_rpy.tolist(),
                "contact_forces": {f: self.contact_forces_W[f].tolist() for f in SIDES},
                "friction_ratio": np.asarray(self.friction_ratio).tolist(),
                "friction_ratio_loaded": np.asarray(self.friction_ratio_loaded).tolist(),
                "wheel_speed": np.asarray(self.wheel_speed_radps).tolist(),
                "wheel_torque": np.asarray(self.wheel_torque_nm).tolist(),
                "wheel_saturated": self.wheel_saturated.tolist(),
                "joint_positions": np.asarray(self.joint_positions).tolist(),
                "joint_velocities": np.asarray(self.joint_velocities).tolist(),
                "joint_torques": np.asarray(self.joint_torques).tolist(),
                "foot_positions": {
                    f: np.asarray(self.foot_positions_W.get(f, np.zeros((0, 3)))).tolist()
                    for f in SIDES
                },
                "swing_foot": list(self.swing_foot),
                "swing_foot_position": [
                    None if foot is None else swing[k].tolist()
                    for k, foot in enumerate(self.swing_foot)
                ],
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
                name: self.first_stage[:: self.first_stage_stride, j].tolist()
                for j, name in enumerate(FIRST_STAGE_COLUMNS)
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

    @staticmethod
    def from_dict(d: dict) -> SimulationResult:
        """Read a psp-sim/1 document (:meth:`to_dict`'s, or an older one without the joint,
        foot and wheel-tick logs, which are then empty).

        Everything the file holds comes back: ``from_dict(d).to_dict()`` is ``d`` (up to
        NaN written as null). What it does not hold is left at its default: the QP's wall
        times and failures, the friction ratio per tick and the first stage at every tick
        (:attr:`first_stage` holds the file's 100 Hz rows, :attr:`first_stage_stride` 1).

        Raises:
            FileFormatError: not a psp-sim/1 document, or a malformed one (missing keys,
                arrays of the wrong shape).
        """
        if not isinstance(d, dict) or d.get("format") != SIM_FORMAT:
            found = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise FileFormatError(f"not a {SIM_FORMAT} document (format = {found!r})")
        try:
            return SimulationResult(**result_fields(d))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise FileFormatError(f"malformed {SIM_FORMAT} document: {exc!r}") from exc

    @staticmethod
    def from_json(path) -> SimulationResult:
        """Read a psp-sim/1 JSON file (strictly: :func:`psp_opt.files.read_text`)."""
        return SimulationResult.from_dict(
            loads_json(read_text(path, "simulation file"), "simulation file", path)
        )

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_seconds / max(self.wall_seconds, 1e-9)
