"""The campaign configuration (TOML) of ``psp sweep``: schema, validation, canonical form.

Sections and keys (every other key or section is an error)::

    [campaign]
    simulator = "reduced"          # "reduced" (reduced-order closed loop) or "drake"
    trials = 24                    # number of random trials, >= 1
    seed = 17                      # campaign seed, integer >= 0
    steps = 8                      # steps per walk, >= 2
    planner = "heuristic"          # or "optimized" (CasADi keyframe NLP); default heuristic
    speed_mps = 0.6                # average apex speed of the plan (m/s); default 0.6
    robot = "robot.toml"           # optional: a robot file (psp_opt.robot.load_robot), its
                                   # path relative to this config's folder; default: built-in

    [robot]                        # optional, instead of campaign.robot: the robot's fields
    leg_length_max_m = 1.4         # (RobotDescription's names; the others keep their values)

    design = "random"              # or "grid": see below; default random

    [terrain]
    kinds = ["flat", "convex"]     # drawn uniformly per trial; the terrain seed too
    seed = 1                       # optional: every trial's terrain seed (default: drawn)

    [push]                         # optional: absent = no push
    step = 3                       # the step pushed, 0 .. steps - 2
    directions = ["forward", "backward", "outward", "inward"]   # drawn uniformly
    delta_v_mps = [0.0, 1.2]       # velocity change (m/s, >= 0), uniform in the range
    phase = [0.2, 0.8]             # fraction of the push step's single support, in [0, 1]
    duration_s = 0.1               # Drake: a force pulse m dv / duration_s of this length (s)

    [model_error]                  # each optional; absent = none
    mass_fraction = [-0.1, 0.1]    # true mass = planned mass x (1 + u), u > -1
    friction_coefficient = [0.6, 1.0]   # true ground friction (> 0)
    terrain_height_noise_m = 0.01  # std of the perceived block heights (m, >= 0)
    com_position_noise_m = 0.005   # std of the controller's CoM position estimate (m)
    com_velocity_noise_mps = 0.02  # std of its CoM velocity estimate (m/s)
    latency_s = 0.01               # age of the state the controller is told (s)
    com_offset_m = [0.0, 0.02]     # Drake only: |offset| of the world's CoM from the model's
                                   # (m, >= 0), horizontal in the torso frame, direction uniform

With ``design = "grid"`` the trials enumerate a grid instead of drawing the terrain kind
and the push: trial ``i`` runs cell ``i mod N`` of terrain kinds x push directions x
``push.phase_grid`` x ``push.delta_v_grid_mps`` (in that order, the last varying fastest;
the kinds alone without a ``[push]``), so ``trials`` must be a multiple of N (each repeat
draws its own terrain seed unless ``terrain.seed`` is set, and its own model errors). The
grid's push keys replace the random ranges (either pair is refused in the other design)::

    [push]
    step = 2
    directions = ["forward", "backward"]
    phase_grid = [0.2, 0.5, 0.8]           # increasing, in [0, 1]
    delta_v_grid_mps = [0.25, 0.5, 0.75]   # increasing, >= 0 (m/s)

A *range* is ``[lo, hi]`` with ``lo <= hi`` (uniform draw; ``lo == hi`` is a fixed value)
or a single number (fixed). An empty list, one of another length or ``lo > hi`` is an
error. Both simulators apply every model error (:mod:`psp_opt.campaign.runner`), except
``com_offset_m``, which only ``simulator = "drake"`` accepts (the reduced-order robot is its
CoM).

The robot is the built-in one unless ``campaign.robot`` names a robot file or a ``[robot]``
section gives its fields (not both); ``psp sweep --robot FILE`` replaces either. Every trial
plans for it and the Drake trials build the biped from it. The canonical form (and the
results' metadata) holds it as a ``[robot]`` section of the fields that differ from the
built-in robot, so a campaign with another robot is another campaign (its rows are not
mixed with this one's), and one with the built-in robot has the key it had before robots
could be given.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from psp_opt.control.robustness import PUSH_DIRECTIONS
from psp_opt.errors import InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, ROBOT_FIELDS, RobotDescription

SIMULATORS = ("reduced", "drake")
PLANNERS = ("heuristic", "optimized")
DESIGNS = ("random", "grid")
GRID_KEYS = ("phase_grid", "delta_v_grid_mps")
"""The push keys of ``design = "grid"`` (in place of the random ``phase`` / ``delta_v_mps``)."""
MODEL_ERRORS = (
    "mass_fraction",
    "friction_coefficient",
    "terrain_height_noise_m",
    "com_position_noise_m",
    "com_velocity_noise_mps",
    "latency_s",
    "com_offset_m",
)
"""Model-error keys, in the order they are drawn."""
DRAKE_ONLY_MODEL_ERRORS = ("com_offset_m",)
"""Model errors only the Drake trials apply (the world's MultibodyPlant differs from the
controller's, :mod:`psp_opt.sim.world_model`)."""
_KEYS = {
    "campaign": {"simulator", "trials", "seed", "steps", "planner", "speed_mps", "robot", "design"},
    "robot": set(ROBOT_FIELDS),
    "terrain": {"kinds", "seed"},
    "push": {"step", "directions", "delta_v_mps", "phase", "duration_s", *GRID_KEYS},
    "model_error": set(MODEL_ERRORS),
}
_REQUIRED = {
    "campaign": ("simulator", "trials", "seed", "steps"),
    "terrain": ("kinds",),
    "push": ("step", "directions"),
}


@dataclass(frozen=True)
class Range:
    """A closed interval ``[lo, hi]`` drawn uniformly (``lo == hi``: a fixed value)."""

    lo: float
    hi: float

    @property
    def fixed(self) -> bool:
        """True when the range holds one value."""
        return self.lo == self.hi

    def to_list(self) -> list[float]:
        """``[lo, hi]``."""
        return [self.lo, self.hi]


@dataclass(frozen=True)
class PushConfig:
    """The push of every trial: ``step``, directions, delta-v range (m/s), phase range,
    Drake pulse duration (s); a grid campaign's phases and delta-v values (m/s), whose
    ranges are then the grid's first and last values."""

    step: int
    directions: tuple[str, ...]
    delta_v_mps: Range
    phase: Range
    duration_s: float = 0.1
    phase_grid: tuple[float, ...] = ()
    delta_v_grid_mps: tuple[float, ...] = ()


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign (see the module docstring for the meaning of each field).

    Attributes:
        simulator: ``"reduced"`` or ``"drake"``.
        trials: number of trials (>= 1).
        seed: campaign seed (>= 0); trial ``i``'s seed derives from it and ``i``.
        steps: steps per walk (>= 2).
        planner: ``"heuristic"`` or ``"optimized"``.
        speed_mps: average apex speed of the plans (m/s).
        terrain_kinds: terrain kinds drawn uniformly.
        push: the push, or None.
        model_error: ``name -> Range`` of the configured model errors (units in the names).
        robot: ``(field, value)`` of the robot's fields that differ from the built-in robot
            (:func:`robot_overrides`); empty: the built-in robot.
        design: ``"random"`` (draws) or ``"grid"`` (:meth:`grid_cells`).
        terrain_seed: every trial's terrain seed, or None (drawn per trial).
    """

    simulator: str
    trials: int
    seed: int
    steps: int
    terrain_kinds: tuple[str, ...]
    push: PushConfig | None = None
    model_error: tuple[tuple[str, Range], ...] = ()
    planner: str = "heuristic"
    speed_mps: float = 0.6
    robot: tuple[tuple[str, float], ...] = ()
    design: str = "random"
    terrain_seed: int | None = None

    def grid_cells(self) -> tuple[tuple[str, str, float, float], ...]:
        """A grid campaign's cells ``(terrain kind, push direction, phase, delta-v m/s)``,
        the last varying fastest (direction ``"none"`` without a push); empty if random."""
        if self.design != "grid":
            return ()
        p = self.push
        if p is None:
            return tuple((k, "none", 0.5, 0.0) for k in self.terrain_kinds)
        return tuple(
            itertools.product(self.terrain_kinds, p.directions, p.phase_grid, p.delta_v_grid_mps)
        )

    def model_errors(self) -> dict[str, Range]:
        """The configured model errors as a dict."""
        return dict(self.model_error)

    def robot_description(self) -> RobotDescription:
        """The robot every trial plans for (the built-in one with :attr:`robot` applied)."""
        return robot_with(self.robot)

    def with_robot(self, robot: RobotDescription) -> CampaignConfig:
        """This campaign for ``robot`` (``psp sweep --robot``)."""
        return replace(self, robot=robot_overrides(robot))

    def to_dict(self) -> dict:
        """Canonical nested dict (the TOML's sections, ranges as ``[lo, hi]``)."""
        out: dict = {
            "campaign": {
                "simulator": self.simulator,
                "trials": self.trials,
                "seed": self.seed,
                "steps": self.steps,
                "planner": self.planner,
                "speed_mps": self.speed_mps,
            },
            "terrain": {"kinds": list(self.terrain_kinds)},
        }
        if self.design != "random":  # absent in the default: earlier campaigns' keys hold
            out["campaign"]["design"] = self.design
        if self.terrain_seed is not None:
            out["terrain"]["seed"] = self.terrain_seed
        if self.push is not None:
            p = asdict(self.push)
            p["directions"] = list(self.push.directions)
            for key in ("delta_v_mps", "phase", *GRID_KEYS):
                del p[key]
            if self.design == "grid":
                p["phase_grid"] = list(self.push.phase_grid)
                p["delta_v_grid_mps"] = list(self.push.delta_v_grid_mps)
            else:
                p["delta_v_mps"] = self.push.delta_v_mps.to_list()
                p["phase"] = self.push.phase.to_list()
            out["push"] = p
        if self.model_error:
            out["model_error"] = {k: r.to_list() for k, r in self.model_error}
        if self.robot:
            out["robot"] = dict(self.robot)
        return out

    def campaign_key(self) -> dict:
        """What identifies the campaign's rows: everything but the number of trials."""
        d = self.to_dict()
        del d["campaign"]["trials"]
        return d


def robot_overrides(robot: RobotDescription) -> tuple[tuple[str, float], ...]:
    """``(field, value)`` of every field of ``robot`` that differs from the built-in robot's."""
    return tuple(
        (name, getattr(robot, name))
        for name in ROBOT_FIELDS
        if getattr(robot, name) != getattr(DEFAULT_ROBOT, name)
    )


def robot_with(overrides) -> RobotDescription:
    """The built-in robot with ``overrides`` (``(field, value)`` pairs) applied."""
    if not overrides:
        return DEFAULT_ROBOT
    from psp_opt.robot import robot_from_dict

    return robot_from_dict(dict(overrides), "campaign robot")


def _robot(data: dict, base_dir: Path | None) -> tuple[tuple[str, float], ...]:
    """The campaign's robot overrides from ``campaign.robot`` (a file) or ``[robot]``."""
    from psp_opt.robot import load_robot, robot_from_dict

    name = data["campaign"].get("robot")
    if name is not None and "robot" in data:
        raise InvalidParameterError(
            "give the robot once: campaign.robot names a file and a [robot] section is present"
        )
    if name is not None:
        if not isinstance(name, str) or not name.strip():
            raise InvalidParameterError(f"campaign.robot must be a file name, got {name!r}")
        path = Path(name) if base_dir is None else Path(base_dir) / name
        return robot_overrides(load_robot(path))
    if "robot" in data:
        return robot_overrides(robot_from_dict(data["robot"], "[robot]"))
    return ()


def _int(where: str, value, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise InvalidParameterError(f"{where} must be an integer >= {lo}, got {value!r}")
    return value


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InvalidParameterError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def parse_range(where: str, value, lo: float | None = None, hi: float | None = None) -> Range:
    """A :class:`Range` from ``[lo, hi]`` or a number, within ``[lo, hi]`` bounds if given."""
    if isinstance(value, list):
        if len(value) != 2:
            what = "empty" if not value else f"{len(value)} values"
            raise InvalidParameterError(f"{where} must be a range [lo, hi], got {what}: {value}")
        r = Range(_number(where, value[0]), _number(where, value[1]))
    else:
        v = _number(where, value)
        r = Range(v, v)
    if r.lo > r.hi:
        raise InvalidParameterError(f"{where} is an inverted range: {r.lo} > {r.hi}")
    if lo is not None and r.lo < lo:
        raise InvalidParameterError(f"{where} must be >= {lo}, got {r.to_list()}")
    if hi is not None and r.hi > hi:
        raise InvalidParameterError(f"{where} must be <= {hi}, got {r.to_list()}")
    return r


def _one_of(where: str, value, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise InvalidParameterError(f"{where} must be one of {', '.join(allowed)}, got {value!r}")
    return value


def _choices(where: str, value, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise InvalidParameterError(f"{where} must be a non-empty list, got {value!r}")
    for v in value:
        if v not in allowed:
            raise InvalidParameterError(
                f"{where}: unknown {v!r} (choose from {', '.join(allowed)})"
            )
    return tuple(value)


def _check_keys(data: dict) -> None:
    for section, body in data.items():
        if section not in _KEYS:
            raise InvalidParameterError(
                f"unknown section [{section}] (known: {', '.join(sorted(_KEYS))})"
            )
        if not isinstance(body, dict):
            raise InvalidParameterError(f"[{section}] must be a table")
        if section == "robot":  # its keys are checked by robot_from_dict (did you mean ...?)
            continue
        for key in body:
            if key not in _KEYS[section]:
                known = ", ".join(sorted(_KEYS[section]))
                raise InvalidParameterError(f"unknown key {section}.{key} (known: {known})")
        for key in _REQUIRED.get(section, ()):
            if key not in body:
                raise InvalidParameterError(f"missing key {section}.{key}")
    for section in ("campaign", "terrain"):
        if section not in data:
            raise InvalidParameterError(f"missing section [{section}]")


def _grid(where: str, value, lo: float, hi: float | None = None) -> tuple[float, ...]:
    """An increasing, non-empty list of numbers within ``[lo, hi]``."""
    if not isinstance(value, list) or not value:
        raise InvalidParameterError(f"{where} must be a non-empty list of numbers, got {value!r}")
    out = tuple(_number(where, v) for v in value)
    if any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise InvalidParameterError(f"{where} must be increasing, got {list(out)}")
    if out[0] < lo or (hi is not None and out[-1] > hi):
        bounds = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise InvalidParameterError(f"{where} must be {bounds}, got {list(out)}")
    return out


def _push(body: dict, steps: int, design: str) -> PushConfig:
    step = _int("push.step", body["step"], 0)
    if step > steps - 2:
        raise InvalidParameterError(
            f"push.step {step} out of range: a {steps}-step walk can be pushed at 0..{steps - 2}"
        )
    duration = _number("push.duration_s", body.get("duration_s", 0.1))
    if duration <= 0.0:
        raise InvalidParameterError(f"push.duration_s must be > 0, got {duration}")
    directions = _choices("push.directions", body["directions"], PUSH_DIRECTIONS)
    wanted, refused = (GRID_KEYS, ("phase", "delta_v_mps"))[:: 1 if design == "grid" else -1]
    for key in refused:
        if key in body:
            raise InvalidParameterError(
                f"push.{key} does not apply to design = {design!r} (it takes push."
                f"{wanted[0]} and push.{wanted[1]})"
            )
    for key in wanted:
        if key not in body:
            raise InvalidParameterError(f"missing key push.{key}")
    if design != "grid":
        return PushConfig(
            step,
            directions,
            parse_range("push.delta_v_mps", body["delta_v_mps"], lo=0.0),
            parse_range("push.phase", body["phase"], lo=0.0, hi=1.0),
            duration,
        )
    phases = _grid("push.phase_grid", body["phase_grid"], 0.0, 1.0)
    dvs = _grid("push.delta_v_grid_mps", body["delta_v_grid_mps"], 0.0)
    return PushConfig(
        step,
        directions,
        Range(dvs[0], dvs[-1]),
        Range(phases[0], phases[-1]),
        duration,
        phase_grid=phases,
        delta_v_grid_mps=dvs,
    )


def _model_errors(body: dict, simulator: str) -> tuple[tuple[str, Range], ...]:
    out = []
    for name in MODEL_ERRORS:
        if name not in body:
            continue
        where = f"model_error.{name}"
        if name == "mass_fraction":
            r = parse_range(where, body[name])
            if r.lo <= -1.0:
                raise InvalidParameterError(f"{where} must be > -1, got {r.to_list()}")
        elif name == "friction_coefficient":
            r = parse_range(where, body[name])
            if r.lo <= 0.0:
                raise InvalidParameterError(f"{where} must be > 0, got {r.to_list()}")
        else:
            r = parse_range(where, body[name])
            if r.lo < 0.0:
                raise InvalidParameterError(f"{where} must be >= 0 (a noise), got {r.to_list()}")
        if simulator != "drake" and name in DRAKE_ONLY_MODEL_ERRORS:
            raise InvalidParameterError(
                f"{where} cannot be applied with simulator = {simulator!r}: the reduced-order "
                f"robot is its CoM (use simulator = 'drake')"
            )
        out.append((name, r))
    return tuple(out)


def config_from_dict(data: dict, base_dir: str | Path | None = None) -> CampaignConfig:
    """Validate a parsed TOML document into a :class:`CampaignConfig`; ``campaign.robot``
    is read relative to ``base_dir`` (default: the working directory).

    Raises:
        FileFormatError: the robot file or ``[robot]`` section is unreadable, has an unknown
            key or a value that is not a number (:func:`psp_opt.robot.load_robot`).
        InvalidParameterError: unknown sections or keys, missing keys, wrong types, empty
            or inverted ranges, negative noise, unknown simulators, planners, kinds or
            directions.
    """
    from psp_opt.terrain.generators import TERRAIN_KINDS

    if not isinstance(data, dict):
        raise InvalidParameterError("a campaign config must be a table")
    _check_keys(data)
    c = data["campaign"]
    simulator = _one_of("campaign.simulator", c["simulator"], SIMULATORS)
    planner = _one_of("campaign.planner", c.get("planner", "heuristic"), PLANNERS)
    design = _one_of("campaign.design", c.get("design", "random"), DESIGNS)
    steps = _int("campaign.steps", c["steps"], 2)
    speed = _number("campaign.speed_mps", c.get("speed_mps", 0.6))
    if speed <= 0.0:
        raise InvalidParameterError(f"campaign.speed_mps must be > 0, got {speed}")
    t_seed = data["terrain"].get("seed")
    config = CampaignConfig(
        simulator=simulator,
        trials=_int("campaign.trials", c["trials"], 1),
        seed=_int("campaign.seed", c["seed"], 0),
        steps=steps,
        terrain_kinds=_choices("terrain.kinds", data["terrain"]["kinds"], TERRAIN_KINDS),
        push=_push(data["push"], steps, design) if "push" in data else None,
        model_error=_model_errors(data.get("model_error", {}), simulator),
        planner=planner,
        speed_mps=speed,
        robot=_robot(data, None if base_dir is None else Path(base_dir)),
        design=design,
        terrain_seed=None if t_seed is None else _int("terrain.seed", t_seed, 0),
    )
    n_cells = len(config.grid_cells())
    if n_cells and config.trials % n_cells:
        raise InvalidParameterError(
            f"campaign.trials must be a multiple of the grid's {n_cells} cells (terrain kinds "
            f"x push directions x phases x delta-v values), got {config.trials}"
        )
    return config


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign file: TOML (``.toml``) or JSON (``.json``) by its suffix
    (any other is an error), with the sections and keys of the module docstring.

    Raises:
        FileFormatError: the file is missing or not valid TOML.
        InvalidParameterError: see :func:`config_from_dict` (the message names the file).
    """
    from psp_opt.files import read_input

    data = read_input(path, "campaign config")
    try:
        return config_from_dict(data, Path(path).parent)
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"{path}: {exc}") from exc
