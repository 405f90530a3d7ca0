"""Swing-foot paths (no Drake): the redirected rest of a swing is continuous with the swing it
replaces, clears the terrain on its way and lands on its target at its time; a lagging re-placed
foot is held above a riser short of its target."""

from dataclasses import replace

import numpy as np
import pytest

from psp_opt.errors import InvalidParameterError
from psp_opt.sim.swing import (
    REDIRECT_MIN_S,
    RISER_CLEARANCE_M,
    RISER_REACH_M,
    RedirectedSwing,
    SwingTrajectory,
    above_riser,
    clear_of_terrain,
    collides,
    earliest_apex,
    follow_horizon,
    redirected,
    swing_apex_z,
)
from psp_opt.terrain.generators import make_terrain

RADIUS_M, CLEARANCE_M = 0.025, 0.06


def _swing_up_the_stairs(terrain):
    """A swing from block 1 (z 0.20) onto block 3 (z 0.62) of convex seed 1."""
    start = np.array([0.4, 0.11, 0.202 + RADIUS_M])
    target = np.array([1.2, 0.115, 0.621 + RADIUS_M])
    apex = swing_apex_z(terrain, start, target, CLEARANCE_M, RADIUS_M)
    return SwingTrajectory(start, target, 0.93, 1.57, apex)


def _numeric_rates(path, t, h=1e-5):
    p_m, p_p = path.evaluate(t - h)[0], path.evaluate(t + h)[0]
    return (p_p - p_m) / (2 * h)


@pytest.mark.parametrize("at", [0.55, 0.75, 0.9])
def test_redirect_back_over_the_riser_is_continuous_and_clears_it(at):
    terrain = make_terrain("convex", 7, 1)
    sw = _swing_up_the_stairs(terrain)
    t_r = sw.t0_s + at * (sw.t1_s - sw.t0_s)
    # the horizon moves the foot back onto block 2 (z 0.49), behind block 3's riser at x = 1.0
    target = np.array([0.94, 0.0, 0.492 + RADIUS_M])
    red = redirected(sw, t_r, target, 1.75, terrain, CLEARANCE_M, RADIUS_M)
    assert isinstance(red, RedirectedSwing) and red.t0_s == sw.t0_s
    p_old, v_old, _ = sw.evaluate(t_r)
    p_new, v_new, _ = red.evaluate(t_r)
    np.testing.assert_allclose(p_new, p_old, atol=1e-12)
    np.testing.assert_allclose(v_new, v_old, atol=1e-9)
    # velocity and acceleration are the derivatives of the path (finite differences)
    for t in np.linspace(t_r + 0.003, 1.8, 23):
        p, v, a = red.evaluate(t)
        np.testing.assert_allclose(v, _numeric_rates(red, t), atol=2e-5)
        dv = (red.evaluate(t + 1e-5)[1] - red.evaluate(t - 1e-5)[1]) / 2e-5
        np.testing.assert_allclose(a, dv, atol=2e-3)
    # the foot sphere stays above the ground under it until it comes down on the target
    for t in np.linspace(t_r, 1.75 - 0.04, 200):
        p = red.evaluate(t)[0]
        ground = terrain.height_profile(np.array([p[0]]), np.array([p[1]]))[0]
        assert p[2] - RADIUS_M > ground, (t, p, ground)
    # it arrives above the target, coming down at late_descent_mps, and keeps descending
    p1, v1, a1 = red.evaluate(1.75)
    np.testing.assert_allclose(p1, target - [0, 0, red.sink_m], atol=1e-9)
    np.testing.assert_allclose(v1, [0, 0, -red.late_descent_mps], atol=1e-9)
    p2 = red.evaluate(1.8)[0]
    assert p2[2] == pytest.approx(p1[2] - 0.05 * red.late_descent_mps)
    # the horizontal motion is over before the descent starts
    t_h = t_r + red.horizontal_until * (1.75 - t_r)
    np.testing.assert_allclose(red.evaluate(t_h)[0][:2], target[:2], atol=1e-12)
    assert red.evaluate(t_h)[0][2] == pytest.approx(red.hover_z_m)
    # the hover height clears block 3 (the riser's top) by half the clearance
    assert red.hover_z_m == pytest.approx(0.6212889867491652 + RADIUS_M + 0.5 * CLEARANCE_M)


def test_redirect_of_a_redirect_keeps_the_lift_off_and_continuity():
    terrain = make_terrain("convex", 7, 1)
    sw = _swing_up_the_stairs(terrain)
    first = redirected(sw, 1.45, np.array([1.25, 0.05, 0.646]), 1.7, terrain, CLEARANCE_M, 0.025)
    second = redirected(first, 1.52, np.array([1.3, 0.0, 0.646]), 1.72, terrain, CLEARANCE_M, 0.025)
    assert second.t0_s == sw.t0_s and second.redirect_s == 1.52
    for k in (0, 1):
        np.testing.assert_allclose(second.evaluate(1.52)[k], first.evaluate(1.52)[k], atol=1e-9)


def test_redirected_swing_rejects_bad_times():
    z = np.zeros(3)
    with pytest.raises(InvalidParameterError, match="t1_s > redirect_s"):
        RedirectedSwing(z, z, z, 1.0, 1.2, 1.1, 0.1)
    with pytest.raises(InvalidParameterError, match="rise_until"):
        RedirectedSwing(z, z, z, 1.0, 1.1, 1.3, 0.1, rise_until=0.8, horizontal_until=0.5)


def test_following_a_past_touchdown_time_lands_instead_of_hovering():
    """A stale horizon's touchdown time in the past: the foot is redirected once to land
    REDIRECT_MIN_S later, and then keeps that time (it must not be pushed ahead each period)."""
    terrain = make_terrain("convex", 7, 1)
    sw = _swing_up_the_stairs(terrain)
    target = np.array([1.15, 0.05, 0.621 + RADIUS_M])
    cur = follow_horizon(sw, 1.40, target, 1.30, terrain, CLEARANCE_M, RADIUS_M)
    assert isinstance(cur, RedirectedSwing)
    assert cur.t1_s == pytest.approx(1.40 + REDIRECT_MIN_S)
    t1 = cur.t1_s
    for t in np.arange(1.402, 1.56, 0.002):
        cur = follow_horizon(cur, t, target, 1.30, terrain, CLEARANCE_M, RADIUS_M)
        assert cur.t1_s == t1
    # the same target at a later time is followed; a target 1 cm away re-plans the path
    later = follow_horizon(cur, 1.45, target, 1.62, terrain, CLEARANCE_M, RADIUS_M)
    assert later.t1_s == pytest.approx(1.62) and later.redirect_s == 1.45
    moved = follow_horizon(later, 1.46, target + [0.02, 0, 0], 1.62, terrain, CLEARANCE_M, RADIUS_M)
    assert moved.redirect_s == 1.46 and np.allclose(moved.target_W, target + [0.02, 0, 0])
    assert follow_horizon(moved, 1.47, moved.target_W, 1.625, terrain, 0.06, RADIUS_M) is moved


def test_a_foot_lifting_off_next_to_a_riser_waits_to_move_until_it_clears_it():
    """From block 2, 3 cm before block 3's 13 cm riser, over blocks 3 and 4 onto block 5: the
    default profile (moving from 15 % of the swing) hits the riser; the cleared one does not,
    and a swing that already cleared is returned unchanged."""
    terrain = make_terrain("convex", 7, 1)
    start = np.array([0.97, 0.17, 0.4925 + RADIUS_M])
    target = np.array([1.85, 0.33, 0.1692 + RADIUS_M])
    apex = swing_apex_z(terrain, start, target, CLEARANCE_M, RADIUS_M)
    sw = earliest_apex(
        SwingTrajectory(start, target, 2.38, 3.12, apex), terrain, CLEARANCE_M, RADIUS_M
    )
    assert collides(sw, terrain, RADIUS_M)
    cleared = clear_of_terrain(sw, terrain, RADIUS_M)
    assert cleared.horizontal_start > sw.horizontal_start
    assert not collides(cleared, terrain, RADIUS_M, n_samples=400)
    np.testing.assert_allclose(cleared.evaluate(3.12)[0], sw.evaluate(3.12)[0], atol=1e-12)
    assert (
        clear_of_terrain(_swing_up_the_stairs(terrain), terrain, RADIUS_M).horizontal_start == 0.15
    )


def test_a_redirected_foot_low_beside_a_riser_lifts_before_it_moves():
    """The foot has just lifted off block 2 at the riser of block 3 (13 cm higher) when the
    horizon sends it over blocks 3 and 4: moving at once would push it into the riser."""
    terrain = make_terrain("convex", 7, 1)
    start = np.array([0.975, 0.17, 0.4925 + RADIUS_M])
    target = np.array([1.85, 0.33, 0.1692 + RADIUS_M])
    sw = SwingTrajectory(start, start + [0.01, 0, 0], 2.50, 2.60, start[2] + 0.03)
    red = redirected(sw, 2.52, target, 2.90, terrain, CLEARANCE_M, RADIUS_M)
    assert red.lift_first
    assert not collides(red, terrain, RADIUS_M, n_samples=400)
    straight = replace(red, lift_first=False)
    assert collides(straight, terrain, RADIUS_M, n_samples=400)
    for k in (0, 1):
        np.testing.assert_allclose(red.evaluate(2.52)[k], sw.evaluate(2.52)[k], atol=1e-9)


def test_a_foot_sunk_a_few_mm_into_the_ground_at_lift_off_is_no_collision():
    """The simulated contact sinks the foot 2-3 mm: a swing lifting off from there is judged
    by the riser it meets, not by its start (the Drake run that stuck at block 3's riser)."""
    terrain = make_terrain("convex", 7, 1)
    start = np.array([0.98, 0.173, 0.4925 + RADIUS_M - 0.0025])
    target = np.array([2.0014, 0.1447, 0.1692 + RADIUS_M])
    apex = swing_apex_z(terrain, start, target, CLEARANCE_M, RADIUS_M)
    sw = SwingTrajectory(start, target, 2.50, 2.805, apex)
    assert collides(sw, terrain, RADIUS_M)
    cleared = clear_of_terrain(sw, terrain, RADIUS_M)
    assert cleared.horizontal_start > 0.15
    assert not collides(cleared, terrain, RADIUS_M, n_samples=400)
    back = start - [0.3, 0, 0]  # a step back on block 2, from the sunk foot
    assert not collides(SwingTrajectory(start, back, 2.5, 2.9, start[2] + 0.06), terrain, RADIUS_M)


def test_a_lagging_swing_foot_is_held_above_the_riser_until_it_is_over_its_target():
    """Convex seed 1: block 2's top (0.49 m) ends at x = 1.0 under block 3's (0.62 m). A foot
    5 cm short of a target 3 cm inside block 3, on a path already descending to it, is held
    above the riser's top; within RISER_REACH_M of the target, or on a path above that height,
    or heading down to a lower block, the path is left as it is."""
    terrain = make_terrain("convex", 7, 1)
    top = float(terrain.height_profile(np.array([1.03]), np.array([0.436]))[0])
    assert float(terrain.height_profile(np.array([0.98]), np.array([0.39]))[0]) < top - 0.1
    target = np.array([1.03, 0.436, top + RADIUS_M])
    p_des, v_des, a_des = np.array([1.03, 0.436, top]), np.array([0.0, 0.0, -0.3]), np.ones(3)
    foot = np.array([0.98, 0.39, top - 0.02])
    p, v, a = above_riser(terrain, target, foot, p_des, v_des, a_des, RADIUS_M)
    assert p[2] == pytest.approx(top + RADIUS_M + RISER_CLEARANCE_M)
    assert v[2] == 0.0 and a[2] == 0.0
    np.testing.assert_array_equal(p[:2], p_des[:2])  # the horizontal path is unchanged
    np.testing.assert_array_equal(a[:2], a_des[:2])
    assert p_des[2] == top  # the caller's arrays are not modified
    # over the target (within the reach), the path goes down as it was
    near = target - np.array([0.5 * RISER_REACH_M, 0.0, 0.0])
    assert above_riser(terrain, target, near, p_des, v_des, a_des, RADIUS_M)[0] is p_des
    # a path already above the riser's top
    high = p_des + np.array([0.0, 0.0, 0.1])
    assert above_riser(terrain, target, foot, high, v_des, a_des, RADIUS_M)[0] is high
    # down from block 3 to block 4 (0.33 m): no riser between
    down = np.array([1.6, -0.1, 0.3316 + RADIUS_M])
    from_top = np.array([1.1, 0.1, top + RADIUS_M])
    low = np.array([1.6, -0.1, 0.3])
    assert above_riser(terrain, down, from_top, low, v_des, a_des, RADIUS_M)[0] is low
