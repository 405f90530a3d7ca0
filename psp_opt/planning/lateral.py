"""Lateral foot placement for a lateral quasi-limit cycle.

The lateral axis of a step is its heading's left normal. After the transition at
lateral state ``(l_t, l_t')`` the lateral motion is ``l'' = w^2 (l - l_f)``. Placing
the foot at

    l_f = l_t + l_t' coth(w T) / w

makes the lateral velocity vanish ``T`` seconds later, at the next sagittal apex
(DESIGN.md; the official demo reaches the same foot with a secant search). For a
stop (``T = inf``) it is the lateral capture point ``l_t + l_t' / w``.
"""

from __future__ import annotations

import math


def lateral_foot(l_t: float, ld_t: float, omega: float, time_to_apex_s: float) -> float:
    """Lateral foot coordinate (m) that zeroes the lateral velocity ``time_to_apex_s`` later."""
    wt = omega * time_to_apex_s
    coth = 1.0 if not math.isfinite(wt) or wt > 30.0 else math.cosh(wt) / math.sinh(wt)
    return l_t + ld_t * coth / omega


def lateral_apex_offset(
    l_t: float, ld_t: float, foot_l: float, omega: float, time_s: float
) -> tuple[float, float]:
    """Lateral offset of the CoM from the foot (m) and lateral velocity (m/s) ``time_s`` later."""
    if not math.isfinite(time_s):
        return 0.0, 0.0
    d0 = l_t - foot_l
    ch, sh = math.cosh(omega * time_s), math.sinh(omega * time_s)
    return d0 * ch + ld_t / omega * sh, omega * d0 * sh + ld_t * ch


def clamp_step_width(
    foot_l: float, prev_foot_l: float, stance: str, width_min_m: float, width_max_m: float
) -> tuple[float, tuple[str, ...]]:
    """Keep the lateral distance to the previous foot within ``[width_min_m, width_max_m]``.

    ``stance`` is the side of the new foot: a ``"left"`` foot must lie to the left
    (+lateral) of the previous one. Returns the lateral foot coordinate (m) and the
    names of the limits that were binding (``"step_width_min"``, ``"step_width_max"``).
    """
    sign = 1.0 if stance == "left" else -1.0
    width = sign * (foot_l - prev_foot_l)
    if width < width_min_m:
        return prev_foot_l + sign * width_min_m, ("step_width_min",)
    if width > width_max_m:
        return prev_foot_l + sign * width_max_m, ("step_width_max",)
    return foot_l, ()
