"""The one robot description used by default everywhere.

The planner, the robust controller, the optimiser and the Drake model
(``models/psp_biped/psp_biped.urdf``, generated from these numbers by
``psp_opt.sim.biped_model``) all read this description, so a plan made with the
defaults is executable by the default simulated robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from psp_opt.errors import InvalidParameterError
from psp_opt.validation import finite, positive

GRAVITY_MPS2 = 9.81
"""Gravitational acceleration used throughout (m/s^2), along -z of the world frame."""


@dataclass(frozen=True)
class RobotDescription:
    """Physical limits of the point-foot biped with a flywheel.

    Attributes:
        mass_kg: total mass (kg), lumped at the CoM by the pendulum model.
        apex_height_m: nominal CoM height above the stance foot at apex (m); sets
            the nominal phase-space asymptotic slope omega = sqrt(g / h).
        leg_length_min_m, leg_length_max_m: range of the distance from a foot in
            contact to the CoM (m).
        friction_coefficient: Coulomb friction mu of every contact (1 = 45 degree cone).
        flywheel_torque_max_nm: bound on each component of the flywheel moment (N m).
        flywheel_inertia_kgm2: rotor inertia of each reaction wheel about its spin axis
            (kg m^2). The default, 0.0625, is the Drake model's wheel: a 1 kg thin ring of
            radius 0.25 m (``m r^2``, :class:`psp_opt.sim.biped_model.BipedMassBudget`).
        flywheel_speed_max_radps: largest spin speed of each wheel relative to the torso
            (rad/s): the joint velocity limit of the Drake model, where the whole-body QP
            makes the wheels saturate (:mod:`psp_opt.sim.controller`); the reduced-order
            planner and DP controller do not model it. The default, 400 rad/s (3800 rpm; a
            rim speed of 100 m/s, hoop stress ~80 MPa in a steel ring; 25 N m s and 5 kJ per
            wheel with the default inertia; 12 kW at full torque and speed), is above what
            the QP needs in the tests' walks (up to 396 rad/s, for the 100 N lateral push of
            tests/test_sim_robust.py) and in 25-step walks on every terrain kind (up to
            260). 60 rad/s (3.75 N m s, 0.125 s of full torque) makes every one of them
            fall: the QP's CoM tracking stores more momentum than that in the wheels.
        step_length_max_m: largest horizontal distance between consecutive footholds (m).
        step_width_min_m, step_width_max_m: range of the lateral distance between
            consecutive footholds, measured across the heading (m).
        hip_width_m: lateral distance between the two hip joints (m).
        min_swing_time_s: shortest time a swing foot may be in the air (s).
        gravity_mps2: gravitational acceleration (m/s^2).
    """

    mass_kg: float = 30.0
    apex_height_m: float = 1.0
    leg_length_min_m: float = 0.55
    leg_length_max_m: float = 1.3
    friction_coefficient: float = 1.0
    flywheel_torque_max_nm: float = 30.0
    flywheel_inertia_kgm2: float = 0.0625
    flywheel_speed_max_radps: float = 400.0
    step_length_max_m: float = 0.7
    step_width_min_m: float = 0.05
    step_width_max_m: float = 0.5
    hip_width_m: float = 0.2
    min_swing_time_s: float = 0.2
    gravity_mps2: float = GRAVITY_MPS2

    def __post_init__(self) -> None:
        for name in (
            "mass_kg",
            "apex_height_m",
            "leg_length_min_m",
            "leg_length_max_m",
            "friction_coefficient",
            "flywheel_torque_max_nm",
            "flywheel_inertia_kgm2",
            "flywheel_speed_max_radps",
            "step_length_max_m",
            "step_width_max_m",
            "hip_width_m",
            "min_swing_time_s",
            "gravity_mps2",
        ):
            positive(name, getattr(self, name))
        finite("step_width_min_m", self.step_width_min_m)
        if self.leg_length_min_m >= self.leg_length_max_m:
            raise InvalidParameterError(
                f"leg_length_min_m ({self.leg_length_min_m}) must be < "
                f"leg_length_max_m ({self.leg_length_max_m})"
            )
        if not self.leg_length_min_m < self.apex_height_m < self.leg_length_max_m:
            raise InvalidParameterError(
                f"apex_height_m ({self.apex_height_m}) must lie inside the leg-length range "
                f"({self.leg_length_min_m}, {self.leg_length_max_m})"
            )
        if not 0.0 <= self.step_width_min_m < self.step_width_max_m:
            raise InvalidParameterError(
                f"need 0 <= step_width_min_m ({self.step_width_min_m}) < "
                f"step_width_max_m ({self.step_width_max_m})"
            )

    @property
    def omega_nominal(self) -> float:
        """Nominal phase-space asymptotic slope sqrt(g / apex_height) (1/s)."""
        return math.sqrt(self.gravity_mps2 / self.apex_height_m)

    @property
    def weight_n(self) -> float:
        """m g (N)."""
        return self.mass_kg * self.gravity_mps2

    def limits_dict(self) -> dict[str, float]:
        """The ``limits`` block of the psp-plan/1 format."""
        return {
            "leg_length_min": self.leg_length_min_m,
            "leg_length_max": self.leg_length_max_m,
            "friction_coefficient": self.friction_coefficient,
            "flywheel_torque_max": self.flywheel_torque_max_nm,
            "step_length_max": self.step_length_max_m,
            "step_width_min": self.step_width_min_m,
            "step_width_max": self.step_width_max_m,
        }


DEFAULT_ROBOT = RobotDescription()
"""The description used when none is given."""


ROBOT_FIELDS = tuple(RobotDescription.__dataclass_fields__)
"""The keys of a robot file: the field names of :class:`RobotDescription`."""


def robot_from_dict(data, where: str = "robot") -> RobotDescription:
    """A :class:`RobotDescription` from a dict of its field names; the others keep their
    defaults. Every value must be a number (not a boolean or a string).

    Raises:
        FileFormatError: not a table, an unknown key (named) or a value that is not a number.
        InvalidParameterError: a value out of range (:class:`RobotDescription`'s checks).
    """
    from psp_opt.errors import FileFormatError
    from psp_opt.files import check_keys

    if not isinstance(data, dict):
        raise FileFormatError(f"{where} must be a table/object of robot fields")
    check_keys(data, ROBOT_FIELDS, where)
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise FileFormatError(f"{where}: {key} must be a number, got {value!r:.80}")
    try:
        return RobotDescription(**{k: float(v) for k, v in data.items()})
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"{where}: {exc}") from exc


def load_robot(path) -> RobotDescription:
    """Read a robot file: TOML (``.toml``) or JSON (``.json``) with the field names of
    :class:`RobotDescription` at the top level (or in a ``robot`` table); fields left out
    keep the built-in robot's values (:data:`DEFAULT_ROBOT`). For example::

        leg_length_max_m = 1.6
        step_length_max_m = 1.0
        step_width_max_m = 0.8

    Raises:
        FileFormatError: another suffix, an unreadable file, an unknown key or a non-number.
        InvalidParameterError: a value out of range.
    """
    import os

    from psp_opt.files import read_input

    data = read_input(path, "robot file")
    if isinstance(data, dict) and isinstance(data.get("robot"), dict):
        if len(data) > 1:
            from psp_opt.files import check_keys

            check_keys(data, ("robot",), f"robot file {os.fspath(path)!r}")
        data = data["robot"]
    return robot_from_dict(data, f"robot file {os.fspath(path)!r}")
