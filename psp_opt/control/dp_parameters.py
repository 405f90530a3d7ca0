"""Parameters of the DP recovery controller (Section IV-A, Table I), with their units.

:class:`DPParameters` holds the axis, the planned orbit, the stage, state and control grids
and the cost weights of Eq. (13); :func:`table_one_parameters` is Table I and
:func:`scaled_to_robot` moves the flywheel side to a robot's mass and torque limit. The DP
itself is :mod:`psp_opt.control.dp`.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, fields, replace
from typing import Literal

import numpy as np

from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.files import check_keys, read_input
from psp_opt.robot import DEFAULT_ROBOT, GRAVITY_MPS2, RobotDescription
from psp_opt.validation import finite, non_negative, positive

Axis = Literal["sagittal", "lateral"]


def _grid(name: str, start: float, stop: float, step: float) -> np.ndarray:
    """Points ``start, start ± step, ...`` up to and including ``stop`` (a shorter last gap)."""
    length = abs(stop - start)
    if length <= 0.0:
        raise InvalidParameterError(f"{name} range is empty: start {start} == stop {stop}")
    count = int(math.floor(length / step + 1e-9))
    direction = 1.0 if stop > start else -1.0
    pts = start + direction * step * np.arange(count + 1)
    if length - count * step > 1e-9 * max(1.0, length):
        pts = np.append(pts, stop)
    else:
        pts[-1] = stop
    return pts


def _is_number(v) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _check_field_type(name: str, value) -> None:
    """A field read from a file: a number, a pair of numbers or (``axis``) a string."""
    if name == "axis":
        ok, need = isinstance(value, str), "a string"
    elif name in ("omega_range", "tau_range", "control_resolution"):
        ok = isinstance(value, list | tuple) and len(value) == 2 and all(map(_is_number, value))
        need = "a pair of numbers"
    else:
        ok, need = _is_number(value), "a number"
    if not ok:
        raise InvalidParameterError(f"DP parameter {name} must be {need}, got {value!r}")


@dataclass(frozen=True)
class DPParameters:
    """Parameters of the recovery DP of Eq. (13) for one axis of one step.

    Defaults are Table I of the paper (sagittal axis), plus the documented choices of
    the module docstring (mass, discount, epsilon).

    The cost J of Eq. (13) is a pure number: ``alpha (v_N - v_des)^2`` plus, for each stage of
    length ``h`` (m), ``h`` times the stage mean of ``beta sigma^2 + gamma1 tau^2 +
    gamma2 (omega - omega_ref)^2`` (:func:`psp_opt.control.dp.stage_cost`). The weights carry
    the units that make each term a pure number.

    Attributes:
        axis: ``"sagittal"`` (controls ``(omega, tau_y)``, Eq. 12 manifold) or
            ``"lateral"`` (controls ``(omega, tau_x)``, lateral manifold).
        mass_kg: total mass m (kg).
        gravity_mps2: g (m/s^2).
        foot_m: stance-foot position along the axis, ``x_f`` or ``y_f`` (m).
        omega_ref: reference/planned phase-space slope omega_ref (1/s).
        omega_range: ``(omega_min, omega_max)`` (1/s).
        tau_ref: reference flywheel moment (N m), used inside the boundary layer.
        tau_range: ``(tau_min, tau_max)`` (N m), paper sign convention.
        apex_velocity_mps: planned sagittal apex velocity (m/s) (sagittal axis only).
        apex_offset_m: lateral CoM offset from the foot at the lateral turnaround
            ``y_apex - y_f`` (m) (lateral axis only; nonzero).
        stage_start_m, stage_stop_m: first and last stage position (m); the last one
            is the step transition ``zeta_trans``. ``stop < start`` means travel
            towards ``-q``.
        stage_step_m: stage resolution (m), > 0 (the last gap may be shorter).
        state_min_mps, state_max_mps, state_step_mps: grid of speeds along the
            direction of travel (m/s), ``0 < min < max``.
        control_resolution: ``(n_omega, n_tau)`` grid points over the control ranges
            (counts, each >= 1; 1 means the midpoint of the range).
        alpha: terminal weight (s^2/m^2, per (m/s)^2 of terminal speed error).
        beta: weight of sigma^2 (s^4/m^9: per (m^4/s^2)^2 of sigma and per m of stage).
        gamma1: weight of tau^2 (1/(N^2 m^3): per (N m)^2 of flywheel moment and per m).
        gamma2: weight of (omega - omega_ref)^2 (s^2/m: per (1/s)^2 and per m).
        discount: eta in (0, 1] (dimensionless, per stage).
        epsilon: half-width of the invariant bundle / boundary layer (m^4/s^2, as sigma).
        quadrature_points: Gauss-Legendre points per stage (a count; 3 is exact).
    """

    axis: Axis = "sagittal"
    mass_kg: float = 1.0
    gravity_mps2: float = GRAVITY_MPS2
    foot_m: float = 1.2
    omega_ref: float = 3.13
    omega_range: tuple[float, float] = (2.83, 3.43)
    tau_ref: float = 0.0
    tau_range: tuple[float, float] = (-3.0, 3.0)
    apex_velocity_mps: float = 0.6
    apex_offset_m: float = 0.0
    stage_start_m: float = 0.9
    stage_stop_m: float = 1.5
    stage_step_m: float = 0.01
    state_min_mps: float = 0.03
    state_max_mps: float = 1.5
    state_step_mps: float = 0.01
    control_resolution: tuple[int, int] = (21, 21)
    alpha: float = 100.0
    beta: float = 4.0e4
    gamma1: float = 5.0
    gamma2: float = 5.0
    discount: float = 1.0
    epsilon: float = 2.0e-4
    quadrature_points: int = 3

    def __post_init__(self) -> None:
        if self.axis not in ("sagittal", "lateral"):
            raise InvalidParameterError(f"axis must be 'sagittal' or 'lateral', got {self.axis!r}")
        for name in ("mass_kg", "gravity_mps2", "omega_ref", "stage_step_m", "state_step_mps"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("foot_m", "tau_ref", "apex_offset_m", "stage_start_m", "stage_stop_m"):
            object.__setattr__(self, name, finite(name, getattr(self, name)))
        for name in ("alpha", "beta", "gamma1", "gamma2", "epsilon"):
            object.__setattr__(self, name, non_negative(name, getattr(self, name)))
        object.__setattr__(self, "state_min_mps", positive("state_min_mps", self.state_min_mps))
        object.__setattr__(self, "state_max_mps", positive("state_max_mps", self.state_max_mps))
        for name in ("omega_range", "tau_range"):
            rng = getattr(self, name)
            try:
                lo, hi = (float(v) for v in rng)
            except (TypeError, ValueError) as exc:
                raise InvalidParameterError(
                    f"{name} must be a pair (min, max), got {rng!r}"
                ) from exc
            finite(f"{name}[0]", lo)
            finite(f"{name}[1]", hi)
            if lo > hi:
                raise InvalidParameterError(f"{name} is empty: min {lo} > max {hi}")
            object.__setattr__(self, name, (lo, hi))
        if self.omega_range[0] <= 0.0:
            raise InvalidParameterError(f"omega_range must be > 0, got {self.omega_range}")
        if self.state_min_mps >= self.state_max_mps:
            raise InvalidParameterError(
                f"state range is empty: state_min_mps {self.state_min_mps} >= "
                f"state_max_mps {self.state_max_mps}"
            )
        if self.stage_start_m == self.stage_stop_m:
            raise InvalidParameterError(
                f"stage range is empty: stage_start_m == stage_stop_m == {self.stage_start_m}"
            )
        try:
            res = tuple(int(r) for r in self.control_resolution)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(
                f"control_resolution must be two integers, got {self.control_resolution!r}"
            ) from exc
        if len(res) != 2 or any(r < 1 for r in res) or res != tuple(self.control_resolution):
            raise InvalidParameterError(
                f"control_resolution must be two integers >= 1, got {self.control_resolution!r}"
            )
        object.__setattr__(self, "control_resolution", res)
        d = finite("discount", self.discount)
        if not 0.0 < d <= 1.0:
            raise InvalidParameterError(f"discount must lie in (0, 1], got {self.discount!r}")
        if int(self.quadrature_points) != self.quadrature_points or self.quadrature_points < 1:
            raise InvalidParameterError(
                f"quadrature_points must be an integer >= 1, got {self.quadrature_points!r}"
            )
        if self.axis == "sagittal":
            object.__setattr__(
                self, "apex_velocity_mps", positive("apex_velocity_mps", self.apex_velocity_mps)
            )
        elif self.apex_offset_m == 0.0:
            raise InvalidParameterError("apex_offset_m must be nonzero for the lateral axis, got 0")
        v_des2 = self.nominal_speed_squared(self.stage_stop_m)
        if not v_des2 > 0.0:
            raise InvalidParameterError(
                f"the planned orbit has no forward speed at the transition stage_stop_m = "
                f"{self.stage_stop_m} (v_des^2 = {v_des2:.4g})"
            )

    # --- derived quantities -------------------------------------------------------------
    @property
    def torque_sign(self) -> float:
        """k: +1 for the sagittal axis (tau_y), -1 for the lateral one (tau_x)."""
        return 1.0 if self.axis == "sagittal" else -1.0

    @property
    def direction(self) -> float:
        """d: +1 if the stages increase in q, -1 otherwise."""
        return 1.0 if self.stage_stop_m > self.stage_start_m else -1.0

    @property
    def manifold_scale(self) -> float:
        """c in ``sigma = c (q'^2 - w_ref^2 (q - q_f)^2 - E0)`` (m^2 for lateral, m^2 s^0...)."""
        if self.axis == "sagittal":
            return self.apex_velocity_mps**2 / self.omega_ref**2
        return -(self.apex_offset_m**2)

    @property
    def manifold_energy(self) -> float:
        """E0: orbital energy of the planned orbit ((m/s)^2)."""
        if self.axis == "sagittal":
            return self.apex_velocity_mps**2
        return -((self.omega_ref * self.apex_offset_m) ** 2)

    def nominal_speed_squared(self, q):
        """Squared speed (m/s)^2 of the planned orbit at position q (m); broadcasts."""
        q = np.asarray(q, dtype=float)
        return self.manifold_energy + self.omega_ref**2 * (q - self.foot_m) ** 2

    def nominal_speed(self, q):
        """Speed (m/s) of the planned orbit at position q (m) (NaN where it has none)."""
        v2 = self.nominal_speed_squared(q)
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.where(v2 >= 0.0, v2, np.nan))

    @property
    def desired_terminal_speed(self) -> float:
        """v_des: nominal speed at the transition stage q_N (m/s)."""
        return float(np.sqrt(self.nominal_speed_squared(self.stage_stop_m)))

    def sigma(self, q, qdot):
        """Manifold value (m^4/s^2) of state (q (m), q' (m/s)) w.r.t. the planned orbit.

        Equals :func:`psp_opt.model.sigma_apex` (sagittal) or
        :func:`psp_opt.model.lateral_sigma` (lateral); broadcasts.
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        e = qdot**2 - self.omega_ref**2 * (q - self.foot_m) ** 2
        return self.manifold_scale * (e - self.manifold_energy)

    def pivot(self, tau):
        """Shifted pivot ``s = q_f + k tau / (m g)`` (m) for flywheel moment tau (N m)."""
        return self.foot_m + self.torque_sign * np.asarray(tau, dtype=float) / (
            self.mass_kg * self.gravity_mps2
        )

    def stage_grid(self) -> np.ndarray:
        """Stage positions q_0..q_N (m), shape (N+1,)."""
        return _grid("stage", self.stage_start_m, self.stage_stop_m, self.stage_step_m)

    def state_grid(self) -> np.ndarray:
        """Uniform speed grid (m/s), shape (S,)."""
        g = _grid("state", self.state_min_mps, self.state_max_mps, self.state_step_mps)
        if len(g) >= 2 and abs((g[-1] - g[-2]) - self.state_step_mps) > 1e-9:
            raise InvalidParameterError(
                f"state range [{self.state_min_mps}, {self.state_max_mps}] is not a multiple of "
                f"state_step_mps {self.state_step_mps}: the state grid must be uniform"
            )
        return g

    def control_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """``(omega values (n_omega,), tau values (n_tau,))``: the control grid axes."""

        def axis(rng: tuple[float, float], n: int) -> np.ndarray:
            return np.linspace(rng[0], rng[1], n) if n > 1 else np.array([0.5 * sum(rng)])

        return (
            axis(self.omega_range, self.control_resolution[0]),
            axis(self.tau_range, self.control_resolution[1]),
        )

    def to_dict(self) -> dict:
        """JSON-friendly dict of all fields (tuples become lists)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> DPParameters:
        """Inverse of :meth:`to_dict`; unknown keys raise InvalidParameterError naming them."""
        known = {f.name for f in fields(cls)}
        unknown = [k for k in data if k not in known]
        if unknown:
            import difflib

            near = difflib.get_close_matches(str(unknown[0]), sorted(known), n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise InvalidParameterError(
                f"unknown DP parameter(s): {', '.join(map(str, unknown))}{hint}"
            )
        kw = dict(data)
        for k, v in kw.items():
            _check_field_type(k, v)
        for k in ("omega_range", "tau_range", "control_resolution"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> DPParameters:
        """Parameters from a TOML (``.toml``) or JSON (``.json``) file, by its suffix (any
        other is an error): its top-level keys, or those of a ``dp`` table (then alone),
        override the defaults by field name; an unknown key is an error naming it.

        Raises:
            FileFormatError: another suffix, a missing or malformed file.
            InvalidParameterError: unknown or invalid fields (the message names the file).
        """
        data = read_input(path, "config file")
        where = f"config file {os.fspath(path)!r}"
        if not isinstance(data, dict):
            raise FileFormatError(f"{where} must hold a table/object of DP parameters")
        if "dp" in data and isinstance(data["dp"], dict):
            check_keys(data, ("dp",), where)
            data = data["dp"]
        try:
            return cls.from_dict(data)
        except (TypeError, InvalidParameterError) as exc:
            raise InvalidParameterError(f"{where}: {exc}") from exc

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> DPParameters:
        """:meth:`from_file` (the name of old: a ``.json`` file is read as JSON)."""
        return cls.from_file(path)


def table_one_parameters(**overrides) -> DPParameters:
    """Table I of the paper (sagittal, m = 1 kg, eta = 1, epsilon = 2e-4), with overrides."""
    return replace(DPParameters(), **overrides)


def scaled_to_robot(params: DPParameters, robot: RobotDescription = DEFAULT_ROBOT) -> DPParameters:
    """Rescale the flywheel side of ``params`` to the mass and torque limit of ``robot``.

    The flywheel enters the motion only through the pivot shift ``tau / (m g)``. The
    torque range is multiplied by ``m_robot / m`` (same pivot shifts) and then clipped to
    ``[-flywheel_torque_max, flywheel_torque_max]``; ``tau_ref`` is scaled the same way and
    ``gamma1`` by ``(m / m_robot)^2`` so that a given pivot shift costs the same. Gravity is
    taken from the robot too.
    """
    ratio = robot.mass_kg / params.mass_kg
    lim = robot.flywheel_torque_max_nm
    lo, hi = (min(max(t * ratio, -lim), lim) for t in params.tau_range)
    return replace(
        params,
        mass_kg=robot.mass_kg,
        gravity_mps2=robot.gravity_mps2,
        tau_range=(lo, hi),
        tau_ref=min(max(params.tau_ref * ratio, -lim), lim),
        gamma1=params.gamma1 / ratio**2,
    )
