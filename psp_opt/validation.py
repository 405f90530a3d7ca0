"""Small checks shared by the constructors of parameter types."""

from __future__ import annotations

import math

import numpy as np

from psp_opt.errors import InvalidParameterError


def finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise if it is NaN or infinite."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value: float) -> float:
    """Return ``float(value)`` or raise if it is not a finite number > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise InvalidParameterError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: float) -> float:
    """Return ``float(value)`` or raise if it is not a finite number >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise InvalidParameterError(f"{name} must be >= 0, got {value!r}")
    return v


def positive_or_inf(name: str, value: float, *, allow_zero: bool = False) -> float:
    """Return ``float(value)`` or raise unless it is > 0 (``allow_zero``: >= 0) or +inf; NaN
    and non-numbers raise too (for limits where inf means none)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be a number, got {value!r}") from exc
    if not (v >= 0.0 if allow_zero else v > 0.0):  # NaN too
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidParameterError(f"{name} must be {bound} (inf: no limit), got {value!r}")
    return v


def finite_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float array, checking finiteness and (optionally) shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be numeric, got {value!r}") from exc
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(f"{name} must have shape {shape}, got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidParameterError(
            f"{name} must be finite, got {float(arr[where])!r} at index {where} "
            f"({int(bad.sum())} of {arr.size} values non-finite)"
        )
    return arr
