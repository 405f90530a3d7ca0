"""The simulated world of the reduced-order closed loop, when it differs from the model.

:class:`WorldErrors` separates what the controller believes (the plan's robot, terrain and
DP policies, all built from :class:`~psp_opt.plan.Plan`) from what the integrator of
:func:`psp_opt.control.closed_loop.simulate_plan_closed_loop` simulates:

* **mass** (``mass_fraction``): the world's CoM carries ``m (1 + u)`` kg. Flywheel moments
  shift the pendulum's pivot by ``tau / (m_true g)`` and force pulses accelerate the CoM by
  ``F / m_true``; a velocity impulse of ``delta_v_mps`` is the impulse ``m_planned dv`` of
  the planned robot, so the world's CoM changes its velocity by ``m_planned dv / m_true``.
  The contact forces and the realised flywheel moment are those of the true mass.
* **friction** (``friction_coefficient``): the Coulomb coefficient of the ground; every
  contact force of the run is checked against it (the plan and the controller keep the
  robot's ``friction_coefficient``).
* **terrain** (``terrain``): the true blocks, with the layout of the plan's (perceived)
  terrain: block ``i`` of the world is block ``i`` of the plan, only its height may differ.
  A foot the controller places at ``(x, y)`` on block ``i`` touches down at the world
  block's height there; leg lengths, contact forces and flywheel moments use that foot.
* **state estimation** (``com_position_noise_m``, ``com_velocity_noise_mps``): the
  controller is told the CoM position and velocity plus independent zero-mean Gaussian
  noise of these standard deviations (m, m/s; each world axis, every control update and
  the transition state each switch is decided on), drawn from ``seed``.
* **latency** (``latency_s``): the controller is told the state of ``latency_s`` seconds
  ago (linear interpolation between the run's samples; the initial state before that).

* **CoM offset** (``com_offset_m``, Drake only): the world's whole-body CoM lies
  ``com_offset_m`` (torso frame, m) from the model's at every pose. The reduced-order loop's
  robot is its CoM, so it refuses a non-zero offset.

``WorldErrors()`` (all defaults) is the model itself: the run is the same as without it.

The Drake simulator (:func:`psp_opt.sim.plan_adapter.simulate_plan` ``world=``) applies the
same errors to its world MultibodyPlant, the controller keeping a plant of the nominal
robot (:mod:`psp_opt.sim.world_model`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.terrain.blocks import Terrain
from psp_opt.validation import finite


@dataclass(frozen=True)
class WorldErrors:
    """Differences between the controller's model and the simulated world.

    Attributes:
        mass_fraction: true mass = planned mass x (1 + mass_fraction), > -1 (unitless).
        friction_coefficient: true ground friction mu (> 0), or None for the robot's.
        terrain: the true terrain (same block layout as the plan's), or None for the plan's.
        com_position_noise_m: standard deviation of the CoM position estimate (m, >= 0).
        com_velocity_noise_mps: standard deviation of the CoM velocity estimate (m/s, >= 0).
        latency_s: age of the state the controller is told (s, >= 0).
        seed: seed of the estimation noise (an int >= 0).
        com_offset_m: (x, y, z) offset of the world's CoM from the model's, torso frame (m);
            Drake only.
    """

    mass_fraction: float = 0.0
    friction_coefficient: float | None = None
    terrain: Terrain | None = field(default=None, compare=False)
    com_position_noise_m: float = 0.0
    com_velocity_noise_mps: float = 0.0
    latency_s: float = 0.0
    seed: int = 0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        offset = self.com_offset_m
        if isinstance(offset, str) or not hasattr(offset, "__len__") or len(offset) != 3:
            raise InvalidParameterError(f"com_offset_m must be (x, y, z) in m, got {offset!r}")
        object.__setattr__(self, "com_offset_m", tuple(finite("com_offset_m", c) for c in offset))
        if finite("mass_fraction", self.mass_fraction) <= -1.0:
            raise InvalidParameterError(f"mass_fraction must be > -1, got {self.mass_fraction}")
        mu = self.friction_coefficient
        if mu is not None and not finite("friction_coefficient", mu) > 0.0:
            raise InvalidParameterError(f"friction_coefficient must be > 0, got {mu}")
        for name in ("com_position_noise_m", "com_velocity_noise_mps", "latency_s"):
            if finite(name, getattr(self, name)) < 0.0:
                raise InvalidParameterError(f"{name} must be >= 0, got {getattr(self, name)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.terrain is not None and not isinstance(self.terrain, Terrain):
            raise InvalidParameterError(f"terrain must be a Terrain, got {self.terrain!r}")

    def to_dict(self) -> dict:
        """JSON-ready summary (the terrain as its block heights are not repeated)."""
        return {
            "mass_fraction": self.mass_fraction,
            "friction_coefficient": self.friction_coefficient,
            "terrain": self.terrain is not None,
            "com_position_noise_m": self.com_position_noise_m,
            "com_velocity_noise_mps": self.com_velocity_noise_mps,
            "latency_s": self.latency_s,
            "seed": self.seed,
            "com_offset_m": list(self.com_offset_m),
        }

    @property
    def estimation_errors(self) -> bool:
        """True if the controller is told a noisy or delayed state."""
        return (
            self.com_position_noise_m > 0.0
            or self.com_velocity_noise_mps > 0.0
            or self.latency_s > 0.0
        )


class WorldState:
    """The world side of one run: true mass, friction, feet and the controller's sensor."""

    def __init__(self, world: WorldErrors | None, plan) -> None:
        self.given = world is not None
        self.world = world or WorldErrors()
        if any(c != 0.0 for c in self.world.com_offset_m):
            raise InvalidParameterError(
                "com_offset_m applies to the Drake world only: the reduced-order robot is its "
                "CoM (use psp_opt.sim.plan_adapter.simulate_plan)"
            )
        r = plan.robot
        self.mass_kg = r.mass_kg * (1.0 + self.world.mass_fraction)
        mu = self.world.friction_coefficient
        self.friction_coefficient = r.friction_coefficient if mu is None else float(mu)
        self.terrain = self.world.terrain
        if self.terrain is not None and len(self.terrain.blocks) != len(plan.terrain.blocks):
            raise InvalidParameterError(
                f"the world terrain has {len(self.terrain.blocks)} blocks, the plan's "
                f"{len(plan.terrain.blocks)}: they must have the same layout"
            )
        self.rng = np.random.default_rng(self.world.seed)
        self.hist_t: list[float] = []
        self.hist_x: list[np.ndarray] = []

    def foot(self, foot: np.ndarray, block: int) -> np.ndarray:
        """Where a foot the controller puts at ``foot`` on ``block`` touches the world (m)."""
        if self.terrain is None:
            return foot
        out = np.array(foot, dtype=float)
        out[2] = self.terrain.blocks[block].height_at(float(foot[0]), float(foot[1]))
        return out

    def log(self, t: float, p, v) -> None:
        """Record the true state at time ``t`` (s) for the latency (times non-decreasing)."""
        if self.world.latency_s > 0.0 and (not self.hist_t or t >= self.hist_t[-1]):
            self.hist_t.append(float(t))
            self.hist_x.append(np.concatenate([p, v]))

    def sense(self, t: float, p, v, *, delayed: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The controller's estimate ``(p, v)`` of the true state ``(p, v)`` at time t."""
        w = self.world
        p, v = np.asarray(p, float), np.asarray(v, float)
        if delayed and w.latency_s > 0.0:
            self.log(t, p, v)
            x = self._delayed(t - w.latency_s)
            p, v = x[:3], x[3:]
        if w.com_position_noise_m > 0.0:
            p = p + self.rng.normal(0.0, w.com_position_noise_m, 3)
        if w.com_velocity_noise_mps > 0.0:
            v = v + self.rng.normal(0.0, w.com_velocity_noise_mps, 3)
        return p, v

    def _delayed(self, t: float) -> np.ndarray:
        """True state at time t by linear interpolation in the log (the first before it)."""
        ts = self.hist_t
        i = bisect.bisect_right(ts, t)
        if i == 0:
            return self.hist_x[0]
        if i == len(ts):
            return self.hist_x[-1]
        t0, t1 = ts[i - 1], ts[i]
        a = 0.0 if t1 <= t0 or not math.isfinite(t1 - t0) else (t - t0) / (t1 - t0)
        return (1.0 - a) * self.hist_x[i - 1] + a * self.hist_x[i]


WORLD_FILE_KEYS = (
    "mass_fraction",
    "friction_coefficient",
    "com_position_noise_m",
    "com_velocity_noise_mps",
    "latency_s",
    "seed",
    "com_offset_m",
)
"""The keys of a world file (:func:`load_world`): the :class:`WorldErrors` fields but the
terrain."""


def load_world(path) -> WorldErrors:
    """A :class:`WorldErrors` from a TOML (``.toml``) or JSON (``.json``) file of
    :data:`WORLD_FILE_KEYS` (``psp simulate --world``), e.g.::

        mass_fraction = 0.2          # a 20 % payload
        friction_coefficient = 0.5   # the true floor
        com_offset_m = [0.02, 0.0, 0.0]
        latency_s = 0.01

    Raises:
        FileFormatError: the file is missing or malformed.
        InvalidParameterError: an unknown key or a value out of its domain (the message
            names the file).
    """
    from psp_opt.files import read_input

    data = read_input(path, "world file")
    if not isinstance(data, dict):
        raise InvalidParameterError(f"{path}: a world file must be a table of keys")
    unknown = sorted(set(data) - set(WORLD_FILE_KEYS))
    if unknown:
        raise InvalidParameterError(
            f"{path}: unknown key {unknown[0]!r} in the world file "
            f"(known: {', '.join(WORLD_FILE_KEYS)})"
        )
    try:
        return WorldErrors(**data)
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"{path}: {exc}") from exc
