"""The :class:`Plan` type and its JSON format ``psp-plan/1``.

A plan is one run of the phase-space robust hybrid automaton: per-step data
(:class:`PlanStep`) and trajectories sampled on a uniform time grid
(:class:`PlanSamples`). World frame W, z up, SI units. ``forces_W`` are the ground
reaction forces on the robot at the contacts listed in ``contacts`` (step indices);
``flywheel_torque_W`` is the torque the flywheel exerts on the body, so that at every
sample ``sum f = m (p'' + g e_z)`` and ``sum (p_f - p) x f + flywheel_torque = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.files import loads_json, read_text, write_json
from psp_opt.limits import plan_margins
from psp_opt.model.contact import Mode, Stance, parse_mode, parse_stance
from psp_opt.model.pendulum import CoMSurface
from psp_opt.robot import RobotDescription
from psp_opt.terrain.blocks import Terrain

PLAN_FORMAT = "psp-plan/1"


@dataclass(frozen=True)
class PlanStep:
    """One step of a plan.

    Attributes:
        index: step index k.
        stance: the stance foot, :class:`~psp_opt.model.contact.Stance` (a string given
            here is parsed; psp-plan/1 writes ``"left"`` or ``"right"``).
        foot_W: (3,) foothold (m).
        heading_rad: heading (rad).
        surface: the step's CoM surface.
        omega: sqrt(g / h) (1/s).
        apex_velocity_mps: keyed sagittal apex velocity (m/s) (0 for stop/turnaround).
        apex_height_m: achieved CoM height above the foot at apex, h (m).
        orbital_energy: keyed sagittal orbital energy ((m/s)^2).
        lateral_apex_offset_m: lateral CoM offset from the foot at the sagittal apex (m).
        touchdown_time_s: when the foot lands (start of the dual-support phase) (s).
        liftoff_time_s: when it leaves (end of the next dual-support phase) (s).
        transition_time_s: instantaneous-switch time onto the next step (s), ``nan`` for the last.
        transition_com_W: (3,) CoM at that switch (m), ``nan`` for the last.
        transition_com_velocity_W: (3,) CoM velocity there (m/s).
        block_index: terrain block under the foot.
        turnaround: True for a turnaround step.
        binding: limits that were binding when designing this step (e.g. ``"step_width_max"``).
        keyed_apex_height_m, keyed_apex_velocity_mps: the step's keyframe (m, m/s).
        achieved_apex_time_s, achieved_apex_height_m, achieved_apex_velocity_mps: when the
            CoM passes over the foot along the heading (s), its height above the foot (m) and
            its sagittal velocity (m/s) then; ``nan`` when it never does (stop, turnaround).
    """

    index: int
    stance: Stance
    foot_W: np.ndarray
    heading_rad: float
    surface: CoMSurface
    omega: float
    apex_velocity_mps: float
    apex_height_m: float
    orbital_energy: float
    lateral_apex_offset_m: float
    touchdown_time_s: float
    liftoff_time_s: float
    transition_time_s: float
    transition_com_W: np.ndarray
    transition_com_velocity_W: np.ndarray
    block_index: int
    turnaround: bool = False
    binding: tuple[str, ...] = ()
    keyed_apex_height_m: float = math.nan
    keyed_apex_velocity_mps: float = math.nan
    achieved_apex_time_s: float = math.nan
    achieved_apex_height_m: float = math.nan
    achieved_apex_velocity_mps: float = math.nan

    def __post_init__(self) -> None:
        if not isinstance(self.stance, Stance):
            object.__setattr__(self, "stance", parse_stance(self.stance))

    def to_dict(self) -> dict:
        def _f(x):
            return None if x is None or (isinstance(x, float) and math.isnan(x)) else x

        return {
            "index": self.index,
            "stance": self.stance.value,
            "foot": self.foot_W.tolist(),
            "heading": self.heading_rad,
            "surface": self.surface.as_list(),
            "omega": self.omega,
            "apex_velocity": self.apex_velocity_mps,
            "apex_height": self.apex_height_m,
            "orbital_energy": self.orbital_energy,
            "lateral_apex_offset": self.lateral_apex_offset_m,
            "touchdown_time": self.touchdown_time_s,
            "liftoff_time": self.liftoff_time_s,
            "transition_time": _f(self.transition_time_s),
            "transition_com": None
            if np.isnan(self.transition_com_W).any()
            else self.transition_com_W.tolist(),
            "transition_com_velocity": None
            if np.isnan(self.transition_com_velocity_W).any()
            else self.transition_com_velocity_W.tolist(),
            "block": self.block_index,
            "turnaround": self.turnaround,
            "binding": list(self.binding),
            "apex": {
                "keyed": {
                    "height": _f(self.keyed_apex_height_m),
                    "velocity": _f(self.keyed_apex_velocity_mps),
                },
                "achieved": None
                if math.isnan(self.achieved_apex_time_s)
                else {
                    "time": self.achieved_apex_time_s,
                    "height": self.achieved_apex_height_m,
                    "velocity": self.achieved_apex_velocity_mps,
                },
            },
        }

    @staticmethod
    def from_dict(d: dict) -> PlanStep:
        nan3 = np.full(3, np.nan)
        tc = d.get("transition_com")
        tv = d.get("transition_com_velocity")
        tt = d.get("transition_time")
        apex = d.get("apex") or {}
        keyed = apex.get("keyed") or {}
        got = apex.get("achieved") or {}

        def _num(x) -> float:
            return math.nan if x is None else float(x)

        return PlanStep(
            index=int(d["index"]),
            stance=Stance(d["stance"]),
            foot_W=np.asarray(d["foot"], dtype=float),
            heading_rad=float(d["heading"]),
            surface=CoMSurface(*d["surface"]),
            omega=float(d["omega"]),
            apex_velocity_mps=float(d["apex_velocity"]),
            apex_height_m=float(d.get("apex_height", math.nan)),
            orbital_energy=float(d.get("orbital_energy", d["apex_velocity"] ** 2)),
            lateral_apex_offset_m=float(d.get("lateral_apex_offset", 0.0)),
            touchdown_time_s=float(d.get("touchdown_time", math.nan)),
            liftoff_time_s=float(d.get("liftoff_time", math.nan)),
            transition_time_s=math.nan if tt is None else float(tt),
            transition_com_W=nan3 if tc is None else np.asarray(tc, dtype=float),
            transition_com_velocity_W=nan3 if tv is None else np.asarray(tv, dtype=float),
            block_index=int(d.get("block", -1)),
            turnaround=bool(d.get("turnaround", False)),
            binding=tuple(d.get("binding", ())),
            keyed_apex_height_m=_num(keyed.get("height")),
            keyed_apex_velocity_mps=_num(keyed.get("velocity")),
            achieved_apex_time_s=_num(got.get("time")),
            achieved_apex_height_m=_num(got.get("height")),
            achieved_apex_velocity_mps=_num(got.get("velocity")),
        )


@dataclass(frozen=True)
class PlanSamples:
    """Trajectories on a time grid of N samples.

    Attributes:
        t_s: (N,) times (s).
        com_W, com_velocity_W, com_acceleration_W: (N, 3) CoM position (m), velocity (m/s),
            acceleration (m/s^2).
        contacts: N tuples of the step indices in contact.
        forces_W: N arrays (len(contacts[i]), 3) of ground reaction forces on the robot (N).
        flywheel_torque_W: (N, 3) torque of the flywheel on the body (N m).
        lam: (N,) share of the total force on the leading foot (1 in single support), or
            ``None``; psp-plan/1 stores it as ``samples.lam`` (optional).
        external_force_W: (N, 3) external force on the CoM (N), e.g. a push, or ``None``.
            With it, ``sum f + external_force = m (p'' + g e_z)``; it acts at the CoM, so
            the moment balance is unchanged.
    """

    t_s: np.ndarray
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    com_acceleration_W: np.ndarray
    contacts: tuple[tuple[int, ...], ...]
    forces_W: tuple[np.ndarray, ...]
    flywheel_torque_W: np.ndarray
    lam: np.ndarray = field(default=None)  # type: ignore[assignment]
    external_force_W: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_s.size)

    def to_dict(self) -> dict:
        d = {
            "t": self.t_s.tolist(),
            "com": self.com_W.tolist(),
            "com_velocity": self.com_velocity_W.tolist(),
            "com_acceleration": self.com_acceleration_W.tolist(),
            "contacts": [list(c) for c in self.contacts],
            "forces": [f.tolist() for f in self.forces_W],
            "flywheel_torque": self.flywheel_torque_W.tolist(),
        }
        if self.lam is not None:
            d["lam"] = np.asarray(self.lam, dtype=float).tolist()
        if self.external_force_W is not None:
            d["external_force"] = np.asarray(self.external_force_W).tolist()
        return d

    @staticmethod
    def from_dict(d: dict) -> PlanSamples:
        """Read the ``samples`` object of psp-plan/1, checking that every series has N rows."""
        n = len(d["t"])
        for key, width in (
            ("com", 3),
            ("com_velocity", 3),
            ("com_acceleration", 3),
            ("flywheel_torque", 3),
            ("contacts", None),
            ("forces", None),
            ("external_force", 3),
            ("lam", None),
        ):
            if key in ("external_force", "lam") and d.get(key) is None:
                continue
            rows = d[key]
            if key not in ("contacts", "forces") and np.asarray(rows).dtype.kind not in "iuf":
                raise FileFormatError(f"samples.{key} must hold numbers only")
            if len(rows) != n:
                raise FileFormatError(f"samples.{key} has {len(rows)} rows for {n} times")
            if width is not None and np.shape(rows) != (n, width):
                raise FileFormatError(
                    f"samples.{key} must be {n} rows of {width} numbers, got shape {np.shape(rows)}"
                )
        for i, (c, f) in enumerate(zip(d["contacts"], d["forces"], strict=True)):
            if len(c) != len(f):
                raise FileFormatError(f"sample {i}: {len(c)} contacts but {len(f)} forces")
        return PlanSamples(
            t_s=np.asarray(d["t"], dtype=float),
            com_W=np.asarray(d["com"], dtype=float),
            com_velocity_W=np.asarray(d["com_velocity"], dtype=float),
            com_acceleration_W=np.asarray(d["com_acceleration"], dtype=float),
            contacts=tuple(tuple(int(k) for k in c) for c in d["contacts"]),
            forces_W=tuple(np.asarray(f, dtype=float).reshape(-1, 3) for f in d["forces"]),
            flywheel_torque_W=np.asarray(d["flywheel_torque"], dtype=float),
            lam=None if d.get("lam") is None else np.asarray(d["lam"], dtype=float),
            external_force_W=None
            if d.get("external_force") is None
            else np.asarray(d["external_force"], dtype=float),
        )


def _file_mode(value) -> Mode:
    """A psp-plan/1 ``modes[].mode`` as a :class:`Mode` (:class:`FileFormatError` if none)."""
    try:
        return parse_mode(value)
    except InvalidParameterError as exc:
        raise FileFormatError(f"modes: {exc}") from exc


@dataclass(frozen=True)
class Plan:
    """A complete CoM and footstep plan (a run of the hybrid automaton).

    Attributes:
        robot: the robot description the plan was made for.
        terrain: the terrain.
        steps: the steps.
        samples: the sampled trajectories.
        modes: the automaton's mode sequence as ``(mode, t_start_s, t_end_s, steps)`` tuples,
            mode a :class:`~psp_opt.model.contact.Mode` (psp-plan/1 writes ``"left"``,
            ``"right"`` or ``"dual"``; strings given here are parsed).
        warnings: binding limits and other things the planner wants the user to know.
        extra: additional JSON fields (e.g. ``"optimizer"``, ``"disturbances"``).
    """

    robot: RobotDescription
    terrain: Terrain
    steps: tuple[PlanStep, ...]
    samples: PlanSamples
    modes: tuple[tuple[Mode, float, float, tuple[int, ...]], ...] = ()
    warnings: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if not all(isinstance(m[0], Mode) for m in self.modes):
            modes = tuple((parse_mode(m), a, b, k) for m, a, b, k in self.modes)
            object.__setattr__(self, "modes", modes)

    @property
    def duration_s(self) -> float:
        """Time of the last sample (s)."""
        return float(self.samples.t_s[-1])

    def margins(self) -> dict[str, float]:
        """How close the plan comes to the robot's limits.

        Returns ``max_flywheel_torque_nm`` (largest absolute component of the flywheel moment the
        dual-support phases need), ``max_friction_angle_deg`` (largest angle of a contact
        force from its contact normal, :func:`psp_opt.limits.contact_normals`),
        ``leg_length_min_m`` and ``leg_length_max_m``.
        """
        return plan_margins(self)

    def to_dict(self) -> dict:
        """The psp-plan/1 JSON object."""
        d = {
            "format": PLAN_FORMAT,
            "gravity": self.robot.gravity_mps2,
            "mass": self.robot.mass_kg,
            "limits": self.robot.limits_dict(),
            "robot": {k: getattr(self.robot, k) for k in self.robot.__dataclass_fields__},
            "terrain": self.terrain.to_dict(),
            "steps": [s.to_dict() for s in self.steps],
            "modes": [
                {"mode": m, "t_start": a, "t_end": b, "steps": list(k)} for m, a, b, k in self.modes
            ],
            "warnings": list(self.warnings),
            "samples": self.samples.to_dict(),
        }
        d.update(self.extra)
        return d

    def to_json(self, path: str | Path) -> None:
        """Write the plan as psp-plan/1 JSON, atomically (:func:`psp_opt.files.write_json`)."""
        write_json(path, self.to_dict())

    @staticmethod
    def from_dict(d: dict) -> Plan:
        """Read a psp-plan/1 object (raises :class:`FileFormatError` when it is not one)."""
        from psp_opt.plan_validation import check_step_fields

        if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
            raise FileFormatError(
                f"not a {PLAN_FORMAT} document (format = {d.get('format')!r})"
                if isinstance(d, dict)
                else f"not a {PLAN_FORMAT} document"
            )
        try:
            robot_fields = d.get("robot") or {}
            robot = (
                RobotDescription(**robot_fields)
                if robot_fields
                else RobotDescription(
                    mass_kg=d["mass"],
                    gravity_mps2=d["gravity"],
                    leg_length_min_m=d["limits"]["leg_length_min"],
                    leg_length_max_m=d["limits"]["leg_length_max"],
                    friction_coefficient=d["limits"]["friction_coefficient"],
                    flywheel_torque_max_nm=d["limits"]["flywheel_torque_max"],
                )
            )
            terrain = Terrain.from_dict(d["terrain"])
            for k, s in enumerate(d["steps"]):
                check_step_fields(k, s)  # numbers, not strings (one-line FileFormatError)
            steps = tuple(PlanStep.from_dict(s) for s in d["steps"])
            samples = PlanSamples.from_dict(d["samples"])
            modes = tuple(
                (_file_mode(m["mode"]), float(m["t_start"]), float(m["t_end"]), tuple(m["steps"]))
                for m in d.get("modes", [])
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"malformed {PLAN_FORMAT} document: {exc!r}") from exc
        n_steps = len(steps)
        if any(s.index != k for k, s in enumerate(steps)):
            raise FileFormatError("steps must be listed in order, with index 0, 1, 2, ...")
        bad = [c for c in samples.contacts if any(not 0 <= k < n_steps for k in c)]
        if bad:
            raise FileFormatError(f"samples name contacts {bad[0]} outside the {n_steps} steps")
        bad_blocks = [
            s.index for s in steps if not -1 <= s.block_index < len(terrain.blocks)
        ]  # -1: the document does not say (the field is optional)
        if bad_blocks:
            raise FileFormatError(f"step {bad_blocks[0]} names a block the terrain lacks")
        known = {
            "format",
            "gravity",
            "mass",
            "limits",
            "robot",
            "terrain",
            "steps",
            "modes",
            "warnings",
            "samples",
        }
        extra = {k: v for k, v in d.items() if k not in known}
        return Plan(robot, terrain, steps, samples, modes, tuple(d.get("warnings", ())), extra)

    @staticmethod
    def from_json(path: str | Path, validate: bool = True) -> Plan:
        """Read a psp-plan/1 JSON file (strictly: :func:`psp_opt.files.read_text`).

        With ``validate`` (the default) the plan must also pass
        :func:`psp_opt.plan_validation.validate_plan`: finite, consistent, feet on blocks,
        legs within the robot's limits.
        """
        from psp_opt.plan_validation import validate_plan

        plan = Plan.from_dict(loads_json(read_text(path, "plan file"), "plan file", path))
        if validate:
            validate_plan(plan)
        return plan
