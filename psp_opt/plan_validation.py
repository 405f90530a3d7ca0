"""Validation of a plan read from a file: :func:`validate_plan`.

:meth:`psp_opt.plan.Plan.from_dict` checks the structure of a psp-plan/1 document (fields,
row counts, indices). A plan read back for execution (``psp playback``, ``psp simulate
--plan``) must also be physically meaningful, so :meth:`~psp_opt.plan.Plan.from_json`
calls :func:`validate_plan`, which checks:

- every number is finite (samples, footholds, headings, surfaces, omegas, times) and
  within :data:`MAX_COORDINATE_M` (positions) / :data:`MAX_VALUE` (everything else);
- the sample times increase strictly, and there are at most :data:`MAX_PLAN_SAMPLES`;
- each step's touchdown comes before its liftoff;
- each foothold lies on a block of the terrain (within :data:`FOOT_TOLERANCE_M`
  horizontally and vertically);
- at every sample, the distance from the CoM to each foot in contact lies within the
  robot's leg-length limits widened by :data:`LEG_TOLERANCE_M`.

Any failure is a :class:`~psp_opt.errors.FileFormatError` naming the first offending
value (one line).

Before that, :meth:`~psp_opt.plan.Plan.from_dict` calls :func:`check_step_fields` on each
step object: its numbers must be JSON numbers (not strings such as ``"0.1"``, nor
booleans), as the sample series must be (:meth:`~psp_opt.plan.PlanSamples.from_dict`).
"""

from __future__ import annotations

import numbers

import numpy as np

from psp_opt.errors import FileFormatError
from psp_opt.model.contact import Stance
from psp_opt.terrain.blocks import MAX_COORDINATE_M

MAX_PLAN_SAMPLES = 2_000_000
"""Largest number of samples in a plan (a 25-step plan at 5 ms has about 3000)."""

MAX_VALUE = 1.0e6
"""Largest absolute value of any number in a plan that is not a position (SI units): a
thousand times the largest force of a 30 kg robot's plan."""

FOOT_TOLERANCE_M = 0.02
"""How far (m) a foothold may lie off its block's top face, horizontally or vertically."""

LEG_TOLERANCE_M = 0.05
"""How far (m) a CoM-to-foot distance may exceed the robot's leg-length limits: the
reduced-order closed loop's re-placed footholds stay inside them, with round-off."""


_STEP_INTEGERS = ("index", "block")
"""Integer fields of a step (``block`` is optional)."""

_STEP_NUMBERS = (
    "heading",
    "omega",
    "apex_velocity",
    "apex_height",
    "orbital_energy",
    "lateral_apex_offset",
    "touchdown_time",
    "liftoff_time",
)
"""Number fields of a step (all but the first three are optional)."""

_STEP_VECTORS = (
    ("foot", False),
    ("surface", False),
    ("transition_com", True),
    ("transition_com_velocity", True),
)
"""``(field, nullable)`` of a step's lists of 3 numbers (the transition fields are
``null`` for the last step)."""


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)


def _bad_step_field(k: int, name: str, what: str, x) -> FileFormatError:
    return FileFormatError(f"plan step {k} {name} must be {what}, got {x!r:.60}")


def check_step_fields(k: int, d) -> None:
    """Check that the step object ``d`` (the ``k``-th of ``steps``) holds numbers where
    psp-plan/1 has numbers: ``index`` and ``block`` integers, the scalars numbers, ``foot``
    and ``surface`` lists of 3 numbers, the transition fields and the apex entries numbers
    or ``null`` (how a plan writes a missing value); and a ``stance`` of ``"left"`` or
    ``"right"``. Fields that are absent are left to
    :meth:`~psp_opt.plan.PlanStep.from_dict`. Raises a one-line
    :class:`~psp_opt.errors.FileFormatError` naming the step and the field."""
    if not isinstance(d, dict):
        raise FileFormatError(f"plan step {k} must be an object, got {d!r:.60}")
    if "stance" in d and d["stance"] not in tuple(Stance):
        raise _bad_step_field(k, "stance", "'left' or 'right'", d["stance"])
    for name in _STEP_INTEGERS:
        x = d.get(name)
        if name in d and not (isinstance(x, numbers.Integral) and _is_number(x)):
            raise _bad_step_field(k, name, "an integer", x)
    for name in _STEP_NUMBERS:
        if name in d and not _is_number(d[name]):
            raise _bad_step_field(k, name, "a number", d[name])
    if d.get("transition_time") is not None and not _is_number(d["transition_time"]):
        raise _bad_step_field(k, "transition_time", "a number or null", d["transition_time"])
    for name, nullable in _STEP_VECTORS:
        if name not in d or (nullable and d[name] is None):
            continue
        x = d[name]
        if not (isinstance(x, list) and len(x) == 3 and all(_is_number(v) for v in x)):
            raise _bad_step_field(k, name, "a list of 3 numbers" + (" or null" * nullable), x)
    apex = d.get("apex")
    if apex is None:
        return
    if not isinstance(apex, dict):
        raise _bad_step_field(k, "apex", "an object", apex)
    parts = (("keyed", ("height", "velocity")), ("achieved", ("time", "height", "velocity")))
    for part, keys in parts:
        entry = apex.get(part)
        if entry is None:
            continue
        if not isinstance(entry, dict):
            raise _bad_step_field(k, f"apex.{part}", "an object or null", entry)
        for key in keys:
            x = entry.get(key)
            if x is not None and not _is_number(x):
                raise _bad_step_field(k, f"apex.{part}.{key}", "a number or null", x)


def _check_finite(name: str, values, bound: float) -> None:
    arr = np.asarray(values, dtype=float)
    bad = ~np.isfinite(arr) | (np.abs(arr) > bound)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0]) if arr.ndim else ()
        raise FileFormatError(
            f"plan {name}{list(idx) if idx else ''} is {float(arr[idx])!r}: values must be "
            f"finite and within ±{bound:g}"
        )


def validate_plan(plan) -> None:
    """Check that ``plan`` (a :class:`~psp_opt.plan.Plan`) is finite and physically
    consistent (module docstring); raise :class:`~psp_opt.errors.FileFormatError` if not."""
    s = plan.samples
    n = len(s)
    if not plan.steps:
        raise FileFormatError("plan has no steps")
    if n < 2:
        raise FileFormatError(f"plan has {n} samples; it needs at least 2")
    if n > MAX_PLAN_SAMPLES:
        raise FileFormatError(f"plan has {n} samples, above the limit {MAX_PLAN_SAMPLES}")
    _check_finite("samples.t", s.t_s, MAX_VALUE)
    _check_finite("samples.com", s.com_W, MAX_COORDINATE_M)
    _check_finite("samples.com_velocity", s.com_velocity_W, MAX_VALUE)
    _check_finite("samples.com_acceleration", s.com_acceleration_W, MAX_VALUE)
    _check_finite("samples.flywheel_torque", s.flywheel_torque_W, MAX_VALUE)
    for i, f in enumerate(s.forces_W):
        if f.size:
            _check_finite(f"samples.forces[{i}]", f, MAX_VALUE)
    if s.lam is not None:
        _check_finite("samples.lam", s.lam, MAX_VALUE)
    if s.external_force_W is not None:
        _check_finite("samples.external_force", s.external_force_W, MAX_VALUE)
    dt = np.diff(s.t_s)
    if not np.all(dt > 0.0):
        i = int(np.flatnonzero(~(dt > 0.0))[0])
        raise FileFormatError(f"plan sample times must increase: t[{i + 1}] <= t[{i}]")
    feet = np.array([st.foot_W for st in plan.steps], dtype=float)
    if feet.shape != (len(plan.steps), 3):
        raise FileFormatError("plan footholds must be [x, y, z] triples")
    _check_finite("footholds", feet, MAX_COORDINATE_M)
    for st in plan.steps:
        k = st.index
        scalars = {
            "heading": st.heading_rad,
            "omega": st.omega,
            "touchdown_time": st.touchdown_time_s,
            "liftoff_time": st.liftoff_time_s,
        }
        for name, v in scalars.items():
            _check_finite(f"step {k} {name}", v, MAX_VALUE)
        _check_finite(f"step {k} surface", [st.surface.a, st.surface.b, st.surface.c], MAX_VALUE)
        if not st.omega > 0.0:
            raise FileFormatError(f"plan step {k} omega must be > 0, got {st.omega!r}")
        if st.liftoff_time_s < st.touchdown_time_s:
            raise FileFormatError(f"plan step {k} lifts off before it touches down")
        _check_foot_on_terrain(plan.terrain, k, feet[k])
    _check_legs(plan, feet)


def _check_foot_on_terrain(terrain, k: int, foot) -> None:
    x, y, z = (float(v) for v in foot)
    tol = FOOT_TOLERANCE_M
    for b in terrain.blocks:
        if b.contains(x, y, -tol) and abs(b.height_at(x, y) - z) <= tol:
            return
    raise FileFormatError(
        f"plan step {k}: foothold ({x:.3f}, {y:.3f}, {z:.3f}) m is on no block of the terrain"
    )


def _check_legs(plan, feet: np.ndarray) -> None:
    s = plan.samples
    lo = plan.robot.leg_length_min_m - LEG_TOLERANCE_M
    hi = plan.robot.leg_length_max_m + LEG_TOLERANCE_M
    rows = [i for i, c in enumerate(s.contacts) for _ in c]
    if not rows:
        return
    steps = [k for c in s.contacts for k in c]
    d = np.linalg.norm(s.com_W[rows] - feet[steps], axis=1)
    bad = ~((d >= lo) & (d <= hi))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        i, k = rows[j], steps[j]
        raise FileFormatError(
            f"plan sample {i} (t = {s.t_s[i]:.3f} s): the leg to step {k}'s foot is "
            f"{d[j]:.3g} m, outside the robot's {plan.robot.leg_length_min_m:g}.."
            f"{plan.robot.leg_length_max_m:g} m"
        )
