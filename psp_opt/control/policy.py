"""DP policy tables for one step: build, online lookup, and the ``.npz`` file format.

A :class:`Policy` holds the parameters it was built with and the optimal control
tables ``omega[n, j]``, ``tau[n, j]`` for stage ``n`` (from ``q_n`` to ``q_{n+1}``) and
grid speed ``v_j``.

Online lookup ``policy(q, qdot) -> (omega, tau)``:

* the stage is the one containing ``q`` (zero-order hold in position, as the DP holds
  the control over a stage); positions before the first / after the last stage use
  the first / last stage;
* in speed the two neighbouring grid controls are interpolated linearly; speeds
  outside the grid are clamped to it;
* grid points without an admissible control take, at build time, the control of the
  nearest admissible grid point of the same stage (or the reference control if the
  stage has none), so the interpolation never mixes in a meaningless value.

The lookup is plain index arithmetic on cached Python lists (about a microsecond
per query); :meth:`Policy.lookup_many` is the vectorised variant.

File format ``psp-policy/1`` (``numpy.savez``): ``format`` (str), ``parameters``
(JSON of :meth:`DPParameters.to_dict`), ``stages_m`` (N+1,), ``states_mps`` (S,),
``value`` (N+1, S), ``omega`` (N, S), ``tau`` (N, S), ``admissible`` (N, S) bool,
``build_seconds`` (scalar).
"""

from __future__ import annotations

import bisect
import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from psp_opt.control.dp import DPParameters, DPTables, solve_dp_tables
from psp_opt.errors import FileFormatError, InvalidParameterError
from psp_opt.files import atomic_path
from psp_opt.sizes import (
    MAX_DP_TABLE_ENTRIES,
    check_dp_size,
    dp_estimates,
    dp_is_large,
    progress_bar,
)

POLICY_FORMAT = "psp-policy/1"


def _fill_inadmissible(table: np.ndarray, admissible: np.ndarray, ref: float) -> np.ndarray:
    """Copy of ``table`` (N, S) whose inadmissible entries take the nearest admissible value."""
    out = table.copy()
    idx = np.arange(table.shape[1])
    for n in range(table.shape[0]):
        ok = admissible[n]
        if ok.all():
            continue
        if not ok.any():
            out[n] = ref
            continue
        good = idx[ok]
        pos = np.searchsorted(good, idx).clip(0, len(good) - 1)
        prev = (pos - 1).clip(0, len(good) - 1)
        pick = np.where(np.abs(good[prev] - idx) < np.abs(good[pos] - idx), good[prev], good[pos])
        out[n] = table[n, pick]
    return out


@dataclass(frozen=True, eq=False)
class Policy:
    """Optimal recovery policy of one step and one axis (output of :func:`build_policy`).

    Attributes:
        parameters: the :class:`DPParameters` it was built with.
        stages_m: (N+1,) stage positions q_n (m), the last one the transition.
        states_mps: (S,) uniform grid of speeds along the direction of travel (m/s).
        value: (N+1, S) cost-to-go (cost units), ``inf`` where unrecoverable.
        omega: (N, S) optimal omega (1/s).
        tau: (N, S) optimal flywheel moment tau_y or tau_x (N m), paper convention.
        admissible: (N, S) bool, False where no admissible control exists.
        build_seconds: DP wall time (s).
    """

    parameters: DPParameters
    stages_m: np.ndarray
    states_mps: np.ndarray
    value: np.ndarray
    omega: np.ndarray
    tau: np.ndarray
    admissible: np.ndarray
    build_seconds: float = 0.0

    def __post_init__(self) -> None:
        _check_consistent(self, InvalidParameterError)

    @classmethod
    def from_tables(cls, params: DPParameters, tables: DPTables) -> Policy:
        """Wrap raw :class:`DPTables`."""
        return cls(
            params,
            tables.stages_m,
            tables.states_mps,
            tables.value,
            tables.omega,
            tables.tau,
            tables.admissible,
            tables.build_seconds,
        )

    # --- geometry ---------------------------------------------------------------------
    @property
    def n_stages(self) -> int:
        """N, the number of stages."""
        return len(self.stages_m) - 1

    @property
    def direction(self) -> float:
        """+1 if the stages increase, -1 otherwise."""
        return self.parameters.direction

    @property
    def transition_m(self) -> float:
        """Position of the step transition, the last stage q_N (m)."""
        return float(self.stages_m[-1])

    @property
    def table_size(self) -> int:
        """Number of (stage, state) entries of the control tables."""
        return int(self.omega.size)

    def stage_index(self, q: float) -> int:
        """Index n of the stage containing position q (m), clamped to [0, N-1]."""
        n = bisect.bisect_right(self._keys, self.direction * q) - 1
        return min(max(n, 0), self.n_stages - 1)

    def sigma(self, q, qdot):
        """Manifold value (m^4/s^2) relative to the planned orbit; broadcasts."""
        return self.parameters.sigma(q, qdot)

    # --- cached lookup data -----------------------------------------------------------
    @cached_property
    def _keys(self) -> list[float]:
        return (self.direction * self.stages_m).tolist()

    @cached_property
    def _filled(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.parameters
        return (
            _fill_inadmissible(self.omega, self.admissible, p.omega_ref),
            _fill_inadmissible(self.tau, self.admissible, p.tau_ref),
        )

    @cached_property
    def _lists(self) -> tuple[list[list[float]], list[list[float]]]:
        w, t = self._filled
        return w.tolist(), t.tolist()

    @cached_property
    def _grid_info(self) -> tuple[float, float, int]:
        v = self.states_mps
        dv = float(v[1] - v[0]) if len(v) > 1 else 1.0
        return float(v[0]), dv, len(v)

    # --- lookup -------------------------------------------------------------------------
    def __call__(self, q: float, qdot: float) -> tuple[float, float]:
        """Optimal ``(omega (1/s), tau (N m))`` at state (q (m), q' (m/s)), interpolated."""
        n = bisect.bisect_right(self._keys, self.direction * q) - 1
        if n < 0:
            n = 0
        elif n >= len(self._keys) - 1:
            n = len(self._keys) - 2
        v0, dv, ns = self._grid_info
        pos = (self.direction * qdot - v0) / dv
        wl, tl = self._lists
        if pos <= 0.0 or ns == 1:
            return wl[n][0], tl[n][0]
        if pos >= ns - 1:
            return wl[n][ns - 1], tl[n][ns - 1]
        j = int(pos)
        f = pos - j
        wr = wl[n]
        tr = tl[n]
        return wr[j] + f * (wr[j + 1] - wr[j]), tr[j] + f * (tr[j + 1] - tr[j])

    def lookup_many(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`__call__`: arrays q (m), q' (m/s) of one shape -> (omega, tau)."""
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        keys = self.direction * self.stages_m
        n = np.clip(
            np.searchsorted(keys, self.direction * q, side="right") - 1, 0, self.n_stages - 1
        )
        v0, dv, ns = self._grid_info
        pos = np.clip((self.direction * qdot - v0) / dv, 0.0, ns - 1)
        j = np.minimum(pos.astype(np.intp), max(ns - 2, 0))
        f = pos - j
        w, t = self._filled
        j1 = np.minimum(j + 1, ns - 1)
        om = w[n, j] + f * (w[n, j1] - w[n, j])
        ta = t[n, j] + f * (t[n, j1] - t[n, j])
        return om, ta

    def value_at(self, q: float, qdot: float) -> float:
        """Cost-to-go interpolated in speed at the stage node at or before q (cost units)."""
        n = self.stage_index(q)
        return float(np.interp(self.direction * qdot, self.states_mps, self.value[n]))

    # --- files ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the ``psp-policy/1`` .npz file (see module docstring), atomically
        (:func:`psp_opt.files.atomic_path`)."""
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh,
                format=np.array(POLICY_FORMAT),
                parameters=np.array(json.dumps(self.parameters.to_dict())),
                stages_m=self.stages_m,
                states_mps=self.states_mps,
                value=self.value,
                omega=self.omega,
                tau=self.tau,
                admissible=self.admissible,
                build_seconds=np.array(float(self.build_seconds)),
            )

    @classmethod
    def load(cls, path: str | os.PathLike) -> Policy:
        """Read and validate a ``psp-policy/1`` file; FileFormatError names any mismatch."""
        return load_policy(path)


def _check_consistent(p: Policy, err: type[Exception]) -> None:
    """Shapes, grids and finiteness of a policy's arrays against its parameters."""
    params = p.parameters
    q = params.stage_grid()
    v = params.state_grid()
    n, s = len(q) - 1, len(v)
    expect = {
        "stages_m": (n + 1,),
        "states_mps": (s,),
        "value": (n + 1, s),
        "omega": (n, s),
        "tau": (n, s),
        "admissible": (n, s),
    }
    for name, shape in expect.items():
        arr = getattr(p, name)
        if not isinstance(arr, np.ndarray) or arr.shape != shape:
            got = getattr(arr, "shape", type(arr).__name__)
            raise err(f"policy array {name!r} has shape {got}, parameters imply {shape}")
    if not np.allclose(p.stages_m, q, rtol=0, atol=1e-9):
        raise err("policy array 'stages_m' does not match the stage grid of its parameters")
    if not np.allclose(p.states_mps, v, rtol=0, atol=1e-9):
        raise err("policy array 'states_mps' does not match the state grid of its parameters")
    for name in ("omega", "tau"):
        if not np.all(np.isfinite(getattr(p, name))):
            raise err(f"policy array {name!r} contains NaN or infinite values")
    if np.any(np.isnan(p.value)):
        raise err("policy array 'value' contains NaN")
    if p.admissible.dtype != bool:
        raise err(f"policy array 'admissible' must be boolean, got {p.admissible.dtype}")
    if not math.isfinite(float(p.build_seconds)):
        raise err("policy field 'build_seconds' is not finite")


_POLICY_FIELDS = (
    "format",
    "parameters",
    "stages_m",
    "states_mps",
    "value",
    "omega",
    "tau",
    "admissible",
    "build_seconds",
)


def _read_policy_fields(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """The arrays of a ``psp-policy/1`` file; any unreadable file is a FileFormatError."""
    name = os.fspath(path)
    if os.path.isdir(name):
        raise FileFormatError(f"policy file {name!r} is a folder, not a file")
    if not os.path.isfile(name):
        raise FileFormatError(f"policy file {name!r} does not exist")
    try:
        with np.load(name, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise FileFormatError(f"policy file {name!r} is a .npy array, not a .npz file")
            missing = sorted(set(_POLICY_FIELDS) - set(data.files))
            if missing:
                raise FileFormatError(f"policy file {name!r} lacks field(s) {missing}")
            return {k: np.array(data[k]) for k in _POLICY_FIELDS}
    except FileFormatError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        detail = " ".join(str(exc).split())[:200]
        raise FileFormatError(f"policy file {name!r} is not a valid .npz file: {detail}") from exc


def load_policy(path: str | os.PathLike) -> Policy:
    """Read a ``psp-policy/1`` .npz file, validating every field against the parameters.

    Raises:
        FileFormatError: the file is missing, a folder, not a readable ``.npz`` (truncated,
            object arrays), or its fields disagree with its parameters.
    """
    arrays = _read_policy_fields(path)
    fmt = str(arrays.pop("format"))
    if fmt != POLICY_FORMAT:
        raise FileFormatError(f"policy file format is {fmt!r}, expected {POLICY_FORMAT!r}")
    try:
        params = DPParameters.from_dict(json.loads(str(arrays.pop("parameters"))))
    except (json.JSONDecodeError, TypeError, ValueError, InvalidParameterError) as exc:
        raise FileFormatError(f"policy field 'parameters' is invalid: {exc}") from exc
    entries = dp_estimates(params)["table entries"]
    if not entries <= max(MAX_DP_TABLE_ENTRIES, 2 * arrays["value"].size):
        raise FileFormatError(
            f"policy parameters imply {entries:.3g} table entries, but the file holds "
            f"{arrays['value'].size}"
        )
    try:
        build_seconds = float(arrays["build_seconds"])
    except (TypeError, ValueError) as exc:
        raise FileFormatError("policy field 'build_seconds' is not a number") from exc
    policy = Policy.__new__(Policy)
    for k, val in (("parameters", params), *arrays.items()):
        object.__setattr__(policy, k, val)
    object.__setattr__(policy, "build_seconds", build_seconds)
    _check_consistent(policy, FileFormatError)
    return policy


def build_policy(
    params: DPParameters | None = None,
    *,
    allow_large: bool = False,
    announce=None,
    progress: bool = False,
) -> Policy:
    """Solve the DP of Eq. (13) for ``params`` (Table I defaults) and wrap it as a Policy.

    The table size and the work are estimated first (:func:`psp_opt.sizes.check_dp_size`):
    above the limits it raises :class:`~psp_opt.errors.SizeLimitError` unless
    ``allow_large`` (then ``announce``, if given, is called with one line, and with
    ``progress`` a bar of the DP's stages is shown on stderr,
    :func:`psp_opt.sizes.progress_bar`). A DP within the limits shows no bar.
    """
    params = params if params is not None else DPParameters()
    est = check_dp_size(params, allow_large, announce)
    if not (progress and dp_is_large(est)):
        return Policy.from_tables(params, solve_dp_tables(params))
    n_stages = len(params.stage_grid()) - 1
    with progress_bar(n_stages, "DP stages", True, unit="stage") as bar:
        tables = solve_dp_tables(params, progress=bar.update)
    return Policy.from_tables(params, tables)
