"""Tests of foot re-placement (Eq. 16) and the capturability limit."""

from __future__ import annotations

import math

import pytest
from scipy.integrate import solve_ivp

from psp_opt.control.replacement import (
    capturability_limit_infinite,
    capturability_limits,
    capture_point,
    foot_replacement,
    n_step_replacement,
)
from psp_opt.errors import InfeasiblePlanError
from psp_opt.model import sigma_apex


def test_eq16_puts_the_state_on_the_next_planned_orbit():
    x_t, xd, v, w = 1.5, 1.3, 0.6, 3.13
    foot = foot_replacement(x_t, xd, v, w)
    assert foot > x_t
    assert sigma_apex(x_t, xd, foot, w, v) == pytest.approx(0.0, abs=1e-13)


def test_zero_apex_velocity_is_the_capture_point():
    assert foot_replacement(1.5, 1.1, 0.0, 3.0) == pytest.approx(capture_point(1.5, 1.1, 3.0))
    assert capture_point(1.5, 1.1, 3.0) == pytest.approx(1.5 + 1.1 / 3.0)


def test_step_length_limit_is_named():
    with pytest.raises(InfeasiblePlanError, match="step_length_max") as err:
        foot_replacement(1.5, 2.5, 0.6, 3.13, previous_foot_m=1.2, step_length_max_m=0.7)
    assert err.value.constraint == "step_length_max"
    with pytest.raises(InfeasiblePlanError) as err:
        foot_replacement(1.5, 0.5, 0.6, 3.13)
    assert err.value.constraint == "apex_velocity"


def test_n_step_replacement_uses_more_steps_only_when_needed():
    kw = dict(previous_foot_m=1.2, step_length_max_m=0.7)
    one = n_step_replacement(1.5, 1.0, 0.0, 3.13, max_steps=3, **kw)
    assert len(one) == 1 and one[0] == pytest.approx(1.5 + 1.0 / 3.13)
    feet = n_step_replacement(1.5, 1.8, 0.0, 3.13, max_steps=6, **kw)
    # (1.8^2 - (0.4 w)^2) / (0.07 w^2) = 2.4: three clamped steps, then Eq. 16
    assert len(feet) == 4
    steps = [b - a for a, b in zip([1.2, *feet[:-1]], feet, strict=True)]
    assert all(s <= 0.7 + 1e-12 for s in steps) and steps[0] == pytest.approx(0.7)
    with pytest.raises(InfeasiblePlanError, match="step_length_max"):
        n_step_replacement(1.5, 1.8, 0.0, 3.13, max_steps=2, **kw)


def _captured(v0, w, step_m, swing_s, n_steps, r_m):
    """Integrate the LIPM from speed v0 over its foot, taking n_steps steps of step_m every
    swing_s with the pivot r_m ahead of each foot; is the capture point then within r_m?"""
    x, xd = 0.0, v0
    for _ in range(n_steps):
        sol = solve_ivp(
            lambda _t, y: [y[1], w * w * (y[0] - r_m)],
            (0.0, swing_s),
            [x, xd],
            rtol=1e-12,
            atol=1e-14,
        )
        x, xd = sol.y[0, -1] - step_m, sol.y[1, -1]
    return x + xd / w <= r_m


@pytest.mark.parametrize("n,r_m", [(1, 0.0), (3, 0.0), (2, 0.05)])
def test_capturability_limits_match_integrated_stepping(n, r_m):
    w = math.sqrt(9.81 / 1.1)
    v_n = capturability_limits(w, 0.6, 0.4, n, r_max_m=r_m)[n]
    assert _captured(v_n * (1 - 1e-6), w, 0.6, 0.4, n, r_m)
    assert not _captured(v_n * (1 + 1e-6), w, 0.6, 0.4, n, r_m)


def test_capturability_limit_reproduces_design_numbers():
    w = math.sqrt(9.81 / 1.1)
    v = capturability_limits(w, 0.6, 0.4, 30)
    assert v[0] == 0.0
    assert v[1] == pytest.approx(0.54, abs=5e-3)
    assert capturability_limit_infinite(w, 0.6, 0.4) == pytest.approx(0.78, abs=5e-3)
    assert v[-1] == pytest.approx(capturability_limit_infinite(w, 0.6, 0.4), rel=1e-9)
    assert all(b > a for a, b in zip(v, v[1:], strict=False))
    # a flywheel's extra capture radius raises every limit
    assert capturability_limits(w, 0.6, 0.4, 1, r_max_m=0.05)[1] > v[1]
