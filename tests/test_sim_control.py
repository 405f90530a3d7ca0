"""Whole-body QP in Drake: the biped stands and walks on flat ground with real contact."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.sim.reference import dcm_walk_reference, standing_reference  # noqa: E402
from psp_opt.sim.simulate import SimulationConfig, simulate  # noqa: E402


def test_stands_balanced_for_two_seconds():
    res = simulate(standing_reference(2.0), config=SimulationConfig(settle_s=0.0))
    assert not res.fell
    assert res.sim_seconds == pytest.approx(2.0)
    assert np.ptp(res.com_W[:, 2]) < 0.02
    assert np.abs(res.torso_rpy[:, :2]).max() < 0.02
    # Weight carried by the feet once settled (contact forces are forces on the robot).
    fz = res.contact_forces_W["left"][-50:, 2] + res.contact_forces_W["right"][-50:, 2]
    assert np.mean(fz) == pytest.approx(res.mass_kg * 9.81, rel=0.02)


def test_walks_four_steps_onto_planned_footholds():
    ref = dcm_walk_reference(n_steps=4, step_length_m=0.25)
    res = simulate(ref, config=SimulationConfig(settle_s=0.5))
    assert not res.fell
    assert [td.step for td in res.touchdowns] == [1, 2, 3, 4]
    for td in res.touchdowns:
        assert np.linalg.norm(td.actual_W - td.planned_W) < 0.03
        # Touchdown detected from contact, near (not necessarily at) the planned time.
        planned_t = next(iv.touchdown_time_s for iv in ref.intervals if iv.step == td.step)
        assert abs(td.t_s - planned_t) < 0.15
    assert res.com_W[-1, 0] == pytest.approx(0.75, abs=0.05)
    assert abs(res.com_W[-1, 1]) < 0.03
    # Single support: one foot carries the whole weight, the other none.
    i = np.searchsorted(res.t_s, 1.75)
    assert res.contact_forces_W["left"][i, 2] < 1.0
    assert res.contact_forces_W["right"][i, 2] > 0.8 * res.mass_kg * 9.81
