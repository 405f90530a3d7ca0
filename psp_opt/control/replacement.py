"""Second-stage recovery: foot re-placement (paper Eq. 16) and the capturability limit.

Eq. (16): keeping the next step's planned apex velocity ``v`` and slope ``w``, a CoM
at the transition ``(x_t, x_t')`` reaches that apex over the foot
``x_foot = x_t + sqrt(x_t'^2 - v^2) / w`` (forward walking: positive root); with
``v = 0`` this is the capture point ``x_t + x_t' / w``.

Capturability (Koolen et al. 2012, point foot plus an optional flywheel ``r_max``):
``d_0 = r_max``, ``d_N = (l_max + d_{N-1} - r_max) e^{-w dt_s} + r_max``, and the largest
CoM speed over the stance foot recoverable in N steps is ``v_N = w d_N``.
"""

from __future__ import annotations

import math

from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.validation import finite, non_negative, positive


def foot_replacement(
    x_trans_m: float,
    xdot_trans_mps: float,
    apex_velocity_next_mps: float,
    omega: float,
    *,
    previous_foot_m: float | None = None,
    step_length_max_m: float | None = None,
) -> float:
    """Eq. (16): the new foot position (m) for the disturbed transition state.

    Args:
        x_trans_m, xdot_trans_mps: transition state (m, m/s), forward (xdot > 0).
        apex_velocity_next_mps: planned apex velocity of the next step (m/s), >= 0.
        omega: next step's phase-space slope (1/s).
        previous_foot_m, step_length_max_m: if both given, the step length
            ``|x_foot - previous_foot|`` must not exceed the limit.

    Raises:
        InfeasiblePlanError: ``constraint="apex_velocity"`` if ``xdot_trans < v`` (the
            CoM is too slow to reach that apex anywhere ahead), ``"step_length_max"`` if
            the foot would exceed the step-length limit.
    """
    x_t = finite("x_trans_m", x_trans_m)
    xd = finite("xdot_trans_mps", xdot_trans_mps)
    v = non_negative("apex_velocity_next_mps", apex_velocity_next_mps)
    w = positive("omega", omega)
    if xd <= 0.0:
        raise InvalidParameterError(f"xdot_trans_mps must be > 0 (forward), got {xdot_trans_mps}")
    if xd < v:
        raise InfeasiblePlanError(
            f"transition speed {xd:.4g} m/s is below the next apex velocity {v:.4g} m/s",
            constraint="apex_velocity",
        )
    foot = x_t + math.sqrt(xd * xd - v * v) / w
    if previous_foot_m is not None and step_length_max_m is not None:
        length = abs(foot - finite("previous_foot_m", previous_foot_m))
        limit = positive("step_length_max_m", step_length_max_m)
        if length > limit:
            raise InfeasiblePlanError(
                f"re-placed foot at {foot:.4g} m needs a step of {length:.4g} m > "
                f"step_length_max {limit:.4g} m",
                constraint="step_length_max",
            )
    return foot


def capture_point(x_m: float, xdot_mps: float, omega: float) -> float:
    """Instantaneous capture point ``x + x'/w`` (m): Eq. (16) with zero next apex velocity."""
    return finite("x_m", x_m) + finite("xdot_mps", xdot_mps) / positive("omega", omega)


def n_step_replacement(
    x_trans_m: float,
    xdot_trans_mps: float,
    apex_velocity_next_mps: float,
    omega: float,
    previous_foot_m: float,
    step_length_max_m: float,
    max_steps: int,
) -> list[float]:
    """Footholds (m) that reach the next apex velocity within ``max_steps`` steps.

    Each step takes the Eq. (16) foot if within the step-length limit, else the foot
    at the limit. Model of the following transitions (the paper's assumption for
    Eq. 16): each happens at the same distance past the stance foot as the first,
    ``x_trans - previous_foot``, on the orbit of that stance foot (energy conserved).

    Raises:
        InfeasiblePlanError: ``constraint="step_length_max"`` if ``max_steps`` steps
            within the limit do not suffice.
    """
    if int(max_steps) != max_steps or max_steps < 1:
        raise InvalidParameterError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    w = positive("omega", omega)
    limit = positive("step_length_max_m", step_length_max_m)
    prev = finite("previous_foot_m", previous_foot_m)
    x_t = finite("x_trans_m", x_trans_m)
    xd = finite("xdot_trans_mps", xdot_trans_mps)
    past = x_t - prev
    feet: list[float] = []
    for _ in range(int(max_steps)):
        try:
            feet.append(
                foot_replacement(
                    x_t,
                    xd,
                    apex_velocity_next_mps,
                    w,
                    previous_foot_m=prev,
                    step_length_max_m=limit,
                )
            )
            return feet
        except InfeasiblePlanError as exc:
            if exc.constraint != "step_length_max":
                raise
        foot = prev + limit
        feet.append(foot)
        energy = xd * xd - w * w * (x_t - foot) ** 2
        x_t = foot + past
        xd2 = energy + w * w * past * past
        if xd2 <= 0.0:
            raise InfeasiblePlanError(
                "the CoM stops before the next transition", constraint="orbit"
            )
        xd = math.sqrt(xd2)
        prev = foot
    raise InfeasiblePlanError(
        f"not capturable in {max_steps} step(s) with step_length_max {limit:.4g} m "
        f"(transition speed still {xd:.4g} m/s)",
        constraint="step_length_max",
    )


def capturability_limits(
    omega: float, step_length_max_m: float, swing_time_s: float, n_steps: int, r_max_m: float = 0.0
) -> list[float]:
    """``[v_0, v_1, ..., v_N]``: largest recoverable CoM speed (m/s) over the foot in N steps.

    ``r_max_m`` is the capture-region radius of zero steps (0 for a point foot; a flywheel
    adds about ``tau_max / (m g)`` while it lasts).
    """
    w = positive("omega", omega)
    l_max = positive("step_length_max_m", step_length_max_m)
    dt = positive("swing_time_s", swing_time_s)
    r = non_negative("r_max_m", r_max_m)
    if int(n_steps) != n_steps or n_steps < 0:
        raise InvalidParameterError(f"n_steps must be an integer >= 0, got {n_steps!r}")
    d = r
    out = [w * d]
    decay = math.exp(-w * dt)
    for _ in range(int(n_steps)):
        d = (l_max + d - r) * decay + r
        out.append(w * d)
    return out


def capturability_limit_infinite(
    omega: float, step_length_max_m: float, swing_time_s: float, r_max_m: float = 0.0
) -> float:
    """``v_inf = w d_inf`` (m/s), ``d_inf = r + l_max e^{-w dt} / (1 - e^{-w dt})``."""
    w = positive("omega", omega)
    decay = math.exp(-w * positive("swing_time_s", swing_time_s))
    l_max = positive("step_length_max_m", step_length_max_m)
    return w * (non_negative("r_max_m", r_max_m) + l_max * decay / (1.0 - decay))
