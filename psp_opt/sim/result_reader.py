"""Reading psp-sim/1 back (no Drake): the fields of a
:class:`~psp_opt.sim.result.SimulationResult` from a document, for
:meth:`~psp_opt.sim.result.SimulationResult.from_dict`, and the format's joint units and
first-stage columns. The format is described in :mod:`psp_opt.sim.result`.

Every function here raises ``KeyError``, ``TypeError`` or ``ValueError`` on a malformed
document; :meth:`~psp_opt.sim.result.SimulationResult.from_dict` turns them into one
:class:`~psp_opt.errors.FileFormatError`.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.sim.biped_model import FOOT_RADIUS_M, SIDES
from psp_opt.sim.controller_memory import TouchdownRecord
from psp_opt.sim.push import Push

JOINT_UNITS = {"revolute": ("rad", "rad/s", "N m"), "prismatic": ("m", "m/s", "N")}
"""Units of a joint's position, velocity and torque (or force) by joint type."""

FIRST_STAGE_COLUMNS = ("t", "step", "sigma", "omega", "tau_y", "tracking", "tau_x")
"""The columns of :attr:`~psp_opt.sim.result.SimulationResult.first_stage` (psp-sim/1
``first_stage`` keys)."""


def rows(value, width: int, n: int | None, name: str) -> np.ndarray:
    """``value`` as an (n, width) float array (null -> NaN); an empty list gives (0, width)
    (not logged). ``n`` None: any number of rows."""
    a = np.array(value, dtype=float)
    if a.size == 0:
        return np.zeros((0, width))
    if a.ndim != 2 or a.shape[1] != width or (n is not None and a.shape[0] != n):
        want = f"({'M' if n is None else n}, {width})"
        raise ValueError(f"{name} has shape {a.shape}, not {want}")
    return a


def _column(value, n: int, name: str) -> np.ndarray:
    a = np.array(value, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} has {a.size} entries, not {n}")
    return a


def _optional_float(x) -> float | None:
    return None if x is None else float(x)


def result_fields(d: dict) -> dict:
    """The keyword arguments of :class:`~psp_opt.sim.result.SimulationResult` for the
    psp-sim/1 document ``d`` (its ``format`` already checked)."""
    s = d["samples"]
    t = np.array(s["t"], dtype=float).reshape(-1)
    n = t.size
    touchdowns = _touchdowns(d)
    plan_steps = d.get("plan_steps")
    return {
        "mass_kg": float(d["mass"]),
        "t_s": t,
        "com_W": rows(s["com"], 3, n, "com").reshape(n, 3),
        "com_velocity_W": rows(s["com_velocity"], 3, n, "com_velocity").reshape(n, 3),
        "torso_rpy": rows(s["torso_rpy"], 3, n, "torso_rpy").reshape(n, 3),
        "contact_forces_W": {
            f: rows(s["contact_forces"][f], 3, n, f"contact_forces.{f}").reshape(n, 3)
            for f in SIDES
        },
        "touchdowns": touchdowns,
        "pushes": _pushes(d),
        "fell": bool(d["fell"]),
        "sim_seconds": float(d["sim_seconds"]),
        "wall_seconds": float(d["wall_seconds"]),
        "friction_ratio": np.array(s.get("friction_ratio", []), dtype=float).reshape(-1),
        "friction_ratio_loaded": np.array(s.get("friction_ratio_loaded", []), float).reshape(-1),
        "replacements": sum(td.replaced for td in touchdowns),
        "first_stage": _first_stage(d),
        "wheel_speed_radps": rows(s.get("wheel_speed", []), 2, n, "wheel_speed"),
        "wheel_torque_nm": rows(s.get("wheel_torque", []), 2, n, "wheel_torque"),
        "recovery_events": tuple(dict(e) for e in d.get("recovery_events", [])),
        "stance_slip_m": float(d.get("stance_slip", 0.0)),
        "world": d.get("world"),
        "plan_steps": None if plan_steps is None else int(plan_steps),
        "foot_radius_m": float(d.get("foot_radius", FOOT_RADIUS_M)),
        "first_stage_stride": 1,
        **_wheels(d, n),
        **_joints(d, n),
        **_feet(d, n),
    }


def _joints(d: dict, n: int) -> dict:
    """``joint_names``, ``joint_types`` and the (n, J) joint logs (empty: not logged)."""
    joints = d.get("joints") or {}
    names = tuple(str(x) for x in joints.get("names", ()))
    types = tuple(str(x) for x in joints.get("types", ()))
    if len(types) != len(names) or any(k not in JOINT_UNITS for k in types):
        raise ValueError(f"joints: types {list(types)} do not match names {list(names)}")
    s = d["samples"]
    out = {"joint_names": names, "joint_types": types}
    for key in ("joint_positions", "joint_velocities", "joint_torques"):
        a = rows(s.get(key, []), len(names), n, key)
        out[key] = a if len(a) else np.zeros((0, len(names)))
    return out


def _feet(d: dict, n: int) -> dict:
    """``foot_positions_W`` (the logged feet) and ``swing_foot``."""
    s = d["samples"]
    feet = s.get("foot_positions") or {}
    positions = {
        f: rows(feet[f], 3, n, f"foot_positions.{f}") for f in SIDES if len(feet.get(f, []))
    }
    swing = tuple(None if f is None else str(f) for f in s.get("swing_foot", []))
    if swing and (len(swing) != n or any(f not in (None, *SIDES) for f in swing)):
        raise ValueError(f"swing_foot must hold {n} foot names or nulls")
    return {"foot_positions_W": positions, "swing_foot": swing}


def _wheels(d: dict, n: int) -> dict:
    """``wheel_ticks`` from ``wheels.ticks`` (or, in an older file without them, empty and
    ``wheels_as_read``), and ``wheel_speed_max_radps`` (null: infinite)."""
    wheels = d.get("wheels") or {}
    speed_max = wheels.get("speed_max")
    out = {"wheel_speed_max_radps": math.inf if speed_max is None else float(speed_max)}
    ticks = wheels.get("ticks")
    if ticks is None:
        saturated = d["samples"].get("wheel_saturated", [False] * n)
        out["wheel_ticks"] = np.zeros((0, 7))
        out["wheels_as_read"] = {
            "summary": {
                "max_abs_speed": list(wheels.get("max_abs_speed", [0.0, 0.0])),
                "saturated_fraction": list(wheels.get("saturated_fraction", [0.0, 0.0])),
            },
            "saturated": _column(saturated, n, "wheel_saturated").astype(bool),
        }
        return out
    m = len(ticks["t"])
    out["wheel_ticks"] = np.column_stack(
        [
            _column(ticks["t"], m, "wheels.ticks.t"),
            rows(ticks["speed"], 2, m, "wheels.ticks.speed").reshape(m, 2),
            rows(ticks["torque"], 2, m, "wheels.ticks.torque").reshape(m, 2),
            rows(ticks["saturated"], 2, m, "wheels.ticks.saturated").reshape(m, 2),
        ]
    )
    return out


def _first_stage(d: dict) -> np.ndarray:
    """(M, 7) the file's first-stage rows (a missing column: NaN)."""
    first = d.get("first_stage") or {}
    m = len(first.get("t", []))
    cols = [_column(first.get(c, [None] * m), m, f"first_stage.{c}") for c in FIRST_STAGE_COLUMNS]
    return np.column_stack(cols).reshape(-1, len(FIRST_STAGE_COLUMNS))


def _touchdowns(d: dict) -> tuple[TouchdownRecord, ...]:
    def point(x):
        return np.array(x, dtype=float).reshape(3)

    return tuple(
        TouchdownRecord(
            int(td["step"]),
            str(td["foot"]),
            float(td["t"]),
            point(td["planned"]),
            point(td["actual"]),
            None if td.get("plan_foothold") is None else point(td["plan_foothold"]),
            bool(td.get("replaced", False)),
        )
        for td in d.get("touchdowns", [])
    )


def _pushes(d: dict) -> tuple[Push, ...]:
    return tuple(
        Push(
            float(p["t"]),
            np.array(p["force"], dtype=float).reshape(3),
            float(p["duration"]),
            None if p.get("step") is None else int(p["step"]),
            _optional_float(p.get("phase")),
            p.get("direction"),
            _optional_float(p.get("force_n")),
        )
        for p in d.get("pushes", [])
    )
