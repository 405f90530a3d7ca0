"""Dynamic-programming recovery controller of paper Section IV-A (Eq. 13).

One horizontal axis ``q`` (sagittal ``x`` or lateral ``y``) of the pendulum with a
flywheel, with the controls ``(omega, tau)`` held constant over each *stage*::

    q'' = w^2 (q - q_f) - k w^2 / (m g) tau        k = +1 sagittal (tau = tau_y)
                                                   k = -1 lateral  (tau = tau_x)

(sign conventions of :mod:`psp_opt.model.pendulum`, flat CoM surface, ``tau_z = 0``).

Discretisation
--------------
* **Stages** are CoM positions ``q_0 .. q_N`` (m), strictly monotone in the
  direction of travel (the paper's phase progression ``zeta``). Stage ``n`` runs
  from ``q_n`` to ``q_{n+1}``; its length ``|q_{n+1} - q_n|`` is ``d zeta``.
* **States** are CoM *speeds along the direction of travel* ``v = d q' > 0``
  (m/s), ``d = sign(q_N - q_0)``, on a uniform grid ``v_min .. v_max``.
* **Controls** are the tensor grid of ``omega`` (1/s) and ``tau`` (N m) values,
  ``control_resolution = (n_omega, n_tau)`` points spanning the ranges.

Stage transitions are exact (no integration). With ``(w, tau)`` constant the pivot
moves to ``s = q_f + k tau / (m g)`` and ``q'' = w^2 (q - s)``, whose orbital energy
about ``s`` is conserved::

    v1^2 = v0^2 + w^2 ((q1 - s)^2 - (q0 - s)^2).

``v^2(q)`` is a parabola in ``q`` with its minimum at ``q = s``; a control for which
``v^2`` reaches zero anywhere on ``[q0, q1]`` turns the CoM back inside the stage and
is **inadmissible** there (its cost is ``+inf``; NaN never reaches ``argmin``).

Cost-to-go between grid points: the next speed ``v1`` generally falls between two
grid speeds; the cost-to-go there is the **linear interpolation in v** of the two
neighbouring grid values. A next speed outside ``[v_min, v_max]`` is
**inadmissible** (no extrapolation, no penalty term), as is one whose
interpolation involves an infinite neighbour value.

Stage cost (Eq. 13)::

    L_n = int_{stage n} [beta sigma^2 + Gamma1 tau^2 + Gamma2 (omega - omega_ref)^2] d zeta

with ``sigma`` the manifold of the *planned* orbit (foot, ``omega_ref`` and apex
velocity for the sagittal axis, Eq. 12; foot, ``omega_ref`` and apex offset for the
lateral axis, :func:`psp_opt.model.lateral_sigma`), evaluated along the exact stage
trajectory. Both manifolds are ``sigma = c (v^2 - w_ref^2 (q - q_f)^2 - E0)`` and
``v^2`` is quadratic in ``q`` along a stage, so ``sigma^2`` is a quartic in ``q``: the
default 3-point Gauss-Legendre rule integrates it **exactly** (degree 5).

Terminal cost ``alpha (v_N - v_des)^2`` with ``v_des`` the nominal speed at the last
stage ``q_N`` (the step transition). Total cost
``J = V_N + sum_n eta^n L_n`` (terminal undiscounted, as printed in Eq. 13). The
tables store the cost-to-go ``C_n = L_n + eta C_{n+1}``, ``C_N = eta^{-N} V_N``, whose
minimiser is the minimiser of the remaining part of ``J`` from stage ``n``.

Choices the paper leaves open (documented defaults of :class:`DPParameters`):
mass 1 kg for the Table I reproduction (the flywheel's effect on the motion is the
pivot shift ``tau / (m g)``, so it scales with ``1/m``; see :func:`scaled_to_robot`),
discount ``eta = 1`` (a finite horizon needs none), boundary-layer width
``epsilon = 2e-4 m^4/s^2``: half the sigma width of one 0.01 m/s state cell at the apex
speed (``c 2 v_apex dv = 4.4e-4``), i.e. what the state grid resolves, and 17 % of the
Table I disturbance ``sigma(1.1, 0.7) = 1.18e-3``. With Table I's weights the optimum
leaves ``|sigma|`` of order 1e-4 at the transition (driving it further costs more
``Gamma1 tau^2`` than ``beta sigma^2`` saves), so a much smaller epsilon would call
optimal trajectories "not recovered".
"""

from __future__ import annotations

import math
import os
import time
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from typing import Literal

import numpy as np

from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.robot import DEFAULT_ROBOT, GRAVITY_MPS2, RobotDescription
from psp_opt.validation import finite, non_negative, positive

Axis = Literal["sagittal", "lateral"]

_BIG = 1e250
"""Stand-in for +inf inside the vectorised interpolation (see solve_dp_tables)."""
_INADMISSIBLE = 1e200
_BLOCK_ELEMENTS = 32768
"""Size of the (states x controls) work block of the vectorised DP (cache-sized)."""
"""Totals at or above this count as inadmissible."""


def _grid(name: str, start: float, stop: float, step: float) -> np.ndarray:
    """Points ``start, start +- step, ...`` up to and including ``stop`` (a shorter last gap)."""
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


@dataclass(frozen=True)
class DPParameters:
    """Parameters of the recovery DP of Eq. (13) for one axis of one step.

    Defaults are Table I of the paper (sagittal axis), plus the documented choices of
    the module docstring (mass, discount, epsilon).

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
            (each >= 1; 1 means the midpoint of the range).
        alpha: terminal weight ((m/s)^-2 cost units).
        beta: weight of sigma^2.
        gamma1: weight of tau^2.
        gamma2: weight of (omega - omega_ref)^2.
        discount: eta in (0, 1].
        epsilon: half-width of the invariant bundle / boundary layer (m^4/s^2).
        quadrature_points: Gauss-Legendre points per stage (3 is exact).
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
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidParameterError(f"unknown DP parameter(s): {', '.join(unknown)}")
        kw = dict(data)
        for k in ("omega_range", "tau_range", "control_resolution"):
            if k in kw:
                kw[k] = tuple(kw[k])
        return cls(**kw)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> DPParameters:
        """Parameters from a TOML file: its top-level keys, or those of a ``[dp]`` table,
        override the defaults by field name.

        Raises:
            FileFormatError: the file is missing or not valid TOML.
            InvalidParameterError: unknown or invalid fields.
        """
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError as exc:
            raise FileFormatError(f"config file {str(path)!r} does not exist") from exc
        except tomllib.TOMLDecodeError as exc:
            raise FileFormatError(f"config file {str(path)!r} is not valid TOML: {exc}") from exc
        if "dp" in data and isinstance(data["dp"], dict):
            data = data["dp"]
        try:
            return cls.from_dict(data)
        except TypeError as exc:
            raise InvalidParameterError(f"config file {str(path)!r}: {exc}") from exc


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


# --- exact stage transition and stage cost --------------------------------------------------
def stage_transition(q0, q1, speed0, omega, pivot):
    """Exact speed at the end of a stage with constant (omega, pivot); broadcasts.

    Args:
        q0, q1: stage start and end positions (m).
        speed0: speed along the direction of travel at q0 (m/s), > 0.
        omega: phase-space slope (1/s).
        pivot: shifted pivot ``q_f + k tau/(m g)`` (m).

    Returns:
        ``(speed1, admissible)``: end speed (m/s; NaN where inadmissible) and a boolean
        array, False where ``q'^2`` reaches zero anywhere on ``[q0, q1]`` (the CoM turns
        back inside the stage).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    s = np.asarray(pivot, dtype=float)
    w2 = np.asarray(omega, dtype=float) ** 2
    v02 = np.asarray(speed0, dtype=float) ** 2
    lo = np.minimum(q0, q1)
    hi = np.maximum(q0, q1)
    qmin = np.clip(s, lo, hi)
    vmin2 = v02 + w2 * ((qmin - s) ** 2 - (q0 - s) ** 2)
    v12 = v02 + w2 * ((q1 - s) ** 2 - (q0 - s) ** 2)
    ok = (vmin2 > 0.0) & (v12 > 0.0)
    with np.errstate(invalid="ignore"):
        v1 = np.where(ok, np.sqrt(np.where(ok, v12, 1.0)), np.nan)
    return v1, ok


def gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes on [0, 1] and weights summing to 1 of the ``points``-point Gauss-Legendre rule."""
    x, w = np.polynomial.legendre.leggauss(int(points))
    return 0.5 * (x + 1.0), 0.5 * w


def stage_cost(params: DPParameters, q0, q1, speed0, omega, tau):
    """Stage cost L_n of Eq. (13) along the exact stage trajectory; broadcasts.

    Gauss-Legendre with ``params.quadrature_points`` nodes in ``zeta`` over
    ``[q0, q1]`` (exact for 3 or more points). Inadmissible stages give ``+inf``.
    Units: cost units (the weights absorb them).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    tau = np.asarray(tau, dtype=float)
    omega = np.asarray(omega, dtype=float)
    s = params.pivot(tau)
    _, ok = stage_transition(q0, q1, speed0, omega, s)
    nodes, weights = gauss_legendre(params.quadrature_points)
    v02 = np.asarray(speed0, dtype=float) ** 2
    acc = 0.0
    for t, wt in zip(nodes, weights, strict=True):
        qk = q0 + t * (q1 - q0)
        vk2 = v02 + omega**2 * ((qk - s) ** 2 - (q0 - s) ** 2)
        with np.errstate(invalid="ignore"):
            sig = params.sigma(qk, np.sqrt(np.maximum(vk2, 0.0)))
        acc = acc + wt * sig**2
    h = np.abs(q1 - q0)
    cost = h * (
        params.beta * acc + params.gamma1 * tau**2 + params.gamma2 * (omega - params.omega_ref) ** 2
    )
    return np.where(ok, cost, np.inf)


def terminal_cost(params: DPParameters, speed_final):
    """V_N = alpha (v_N - v_des)^2 (cost units); broadcasts."""
    return (
        params.alpha * (np.asarray(speed_final, dtype=float) - params.desired_terminal_speed) ** 2
    )


# --- the DP ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DPTables:
    """Raw DP result on the grid.

    Attributes:
        stages_m: (N+1,) stage positions q_n (m).
        states_mps: (S,) speed grid (m/s).
        value: (N+1, S) cost-to-go C_n (cost units); ``inf`` where no admissible
            control sequence exists.
        omega: (N, S) optimal omega (1/s) per stage and grid state.
        tau: (N, S) optimal tau (N m).
        admissible: (N, S) False where no admissible control exists (then omega/tau
            hold the reference controls).
        build_seconds: wall time of the solve (s).
    """

    stages_m: np.ndarray
    states_mps: np.ndarray
    value: np.ndarray
    omega: np.ndarray
    tau: np.ndarray
    admissible: np.ndarray
    build_seconds: float


def _control_pairs(params: DPParameters) -> tuple[np.ndarray, np.ndarray]:
    w_axis, t_axis = params.control_grid()
    w, t = np.meshgrid(w_axis, t_axis, indexing="ij")
    return w.ravel(), t.ravel()


def solve_dp_tables(params: DPParameters) -> DPTables:
    """Backward DP of Eq. (13), vectorised over (states x controls) per stage.

    Uses the factorisation of the module docstring: per stage, the next squared speed
    is ``v^2 + D_c``, the admissibility test is ``v^2 + Dmin_c > 0`` and the
    Gauss-Legendre stage cost is ``a v^4 + b_c v^2 + e_c``, with the control-only
    arrays ``D, Dmin, b, e`` computed once per stage; the cost-to-go is interpolated by
    index arithmetic on the uniform speed grid. Cost: O(N S C) with C = n_omega n_tau.
    """
    t0 = time.perf_counter()
    q = params.stage_grid()
    v = params.state_grid()
    n_stage = len(q) - 1
    n_state = len(v)
    w_c, tau_c = _control_pairs(params)
    s_c = params.pivot(tau_c)
    w2_c = w_c**2
    ctrl_cost = params.gamma1 * tau_c**2 + params.gamma2 * (w_c - params.omega_ref) ** 2
    nodes, weights = gauss_legendre(params.quadrature_points)
    scale2 = params.manifold_scale**2
    wref2 = params.omega_ref**2
    e0 = params.manifold_energy
    v2 = v**2
    v4 = v2**2
    v_lo = float(v[0])
    inv_dv = 1.0 / float(v[1] - v[0]) if n_state > 1 else 0.0
    eta = params.discount

    value = np.empty((n_stage + 1, n_state))
    omega_tab = np.empty((n_stage, n_state))
    tau_tab = np.empty((n_stage, n_state))
    adm_tab = np.empty((n_stage, n_state), dtype=bool)
    value[n_stage] = terminal_cost(params, v) / eta**n_stage
    # work arrays (block, C), reused across stages; state blocks keep them cache-sized
    n_ctrl = len(w_c)
    block = int(max(1, min(n_state, _BLOCK_ELEMENTS // n_ctrl)))
    nxt_w = np.empty((block, n_ctrl))
    frac_w = np.empty_like(nxt_w)
    idx_w = np.empty(nxt_w.shape, dtype=np.intp)
    lo_w = np.empty_like(nxt_w)
    tot_w = np.empty_like(nxt_w)
    padded = np.empty(n_state + 2)
    for n in range(n_stage - 1, -1, -1):
        q0, q1 = q[n], q[n + 1]
        h = abs(q1 - q0)
        d0 = (q0 - s_c) ** 2
        dnext = w2_c * ((q1 - s_c) ** 2 - d0)  # (C,)
        qk = q0 + nodes[:, None] * (q1 - q0)  # (K, 1)
        a_k = w2_c * ((qk - s_c) ** 2 - d0) - wref2 * (qk - params.foot_m) ** 2 - e0  # (K, C)
        p1 = weights @ a_k
        p2 = weights @ (a_k**2)
        b_c = (2.0 * h * params.beta * scale2) * p1  # coefficient of v^2
        e_c = h * (params.beta * scale2 * p2 + ctrl_cost)  # control-only part
        a_s = h * params.beta * scale2 * v4  # (S,) state-only part, added after argmin
        # turnaround inside the stage: only controls whose pivot lies strictly inside it
        inner = np.flatnonzero((s_c > min(q0, q1)) & (s_c < max(q0, q1)))
        dmin = -w2_c[inner] * d0[inner]

        # cost-to-go of stage n+1, scaled by eta, padded with _BIG outside the grid and
        # where infinite: any positive interpolation weight on such a slot marks the
        # control inadmissible (total >= _INADMISSIBLE).
        vn = value[n + 1]
        padded[0] = padded[-1] = _BIG
        padded[1:-1] = np.where(np.isfinite(vn), eta * vn, _BIG)

        best = np.empty(n_state, dtype=np.intp)
        best_val = np.empty(n_state)
        for r0 in range(0, n_state, block):
            r1 = min(r0 + block, n_state)
            m = r1 - r0
            nxt, frac, idx = nxt_w[:m], frac_w[:m], idx_w[:m]
            lo_v, total = lo_w[:m], tot_w[:m]
            v2b = v2[r0:r1, None]
            np.add(v2b, dnext[None, :], out=nxt)  # next squared speed
            np.maximum(nxt, 0.0, out=nxt)
            np.sqrt(nxt, out=nxt)
            nxt *= inv_dv
            nxt += 1.0 - v_lo * inv_dv  # padded fractional index
            np.clip(nxt, 0.0, n_state + 1.0, out=nxt)
            idx[...] = nxt  # truncation = floor (nxt >= 0)
            np.minimum(idx, n_state, out=idx)
            np.subtract(nxt, idx, out=frac)
            np.take(padded, idx, out=lo_v)
            idx += 1
            np.take(padded, idx, out=total)
            total -= lo_v
            total *= frac
            total += lo_v
            np.multiply(b_c[None, :], v2b, out=nxt)
            total += nxt
            total += e_c[None, :]
            if inner.size:
                turns = v2b + dmin[None, :] <= 0.0
                sub = total[:, inner]
                sub[turns] = np.inf
                total[:, inner] = sub
            bb = np.argmin(total, axis=1)
            best[r0:r1] = bb
            best_val[r0:r1] = total[np.arange(m), bb]
        adm = best_val < _INADMISSIBLE
        value[n] = np.where(adm, best_val + a_s, np.inf)
        omega_tab[n] = np.where(adm, w_c[best], params.omega_ref)
        tau_tab[n] = np.where(adm, tau_c[best], params.tau_ref)
        adm_tab[n] = adm
    return DPTables(q, v, value, omega_tab, tau_tab, adm_tab, time.perf_counter() - t0)


def solve_dp_reference(params: DPParameters) -> DPTables:
    """Plain reference DP (for tests and the benchmark): a loop over states per stage.

    For every stage and grid state it evaluates all controls directly: exact
    transition by :func:`stage_transition`, stage cost by :func:`stage_cost`
    (Gauss-Legendre along the trajectory, sigma from the manifold formula) and the
    cost-to-go by ``np.interp`` — the same rules as :func:`solve_dp_tables` without its
    factorisation and index arithmetic.
    """
    t0 = time.perf_counter()
    q = params.stage_grid()
    v = params.state_grid()
    n_stage = len(q) - 1
    w_c, tau_c = _control_pairs(params)
    s_c = params.pivot(tau_c)
    eta = params.discount
    value = np.empty((n_stage + 1, len(v)))
    omega_tab = np.empty((n_stage, len(v)))
    tau_tab = np.empty((n_stage, len(v)))
    adm_tab = np.empty((n_stage, len(v)), dtype=bool)
    value[n_stage] = terminal_cost(params, v) / eta**n_stage
    for n in range(n_stage - 1, -1, -1):
        vn = value[n + 1]
        inf_ind = (~np.isfinite(vn)).astype(float)
        vn_f = np.where(np.isfinite(vn), vn, 0.0)
        for i, v0 in enumerate(v):
            v1, ok = stage_transition(q[n], q[n + 1], v0, w_c, s_c)
            inside = ok & (v1 >= v[0]) & (v1 <= v[-1])
            v1c = np.clip(np.where(inside, v1, v[0]), v[0], v[-1])
            cost = stage_cost(params, q[n], q[n + 1], v0, w_c, tau_c)
            cont = np.interp(v1c, v, vn_f)
            hits_inf = np.interp(v1c, v, inf_ind) > 0.0
            total = np.where(inside & ~hits_inf, cost + eta * cont, np.inf)
            k = int(np.argmin(total))
            value[n, i] = total[k]
            adm = bool(np.isfinite(total[k]))
            adm_tab[n, i] = adm
            omega_tab[n, i] = w_c[k] if adm else params.omega_ref
            tau_tab[n, i] = tau_c[k] if adm else params.tau_ref
    return DPTables(q, v, value, omega_tab, tau_tab, adm_tab, time.perf_counter() - t0)
