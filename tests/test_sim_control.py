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


def _plan_tracking(plan, res):
    """RMS over the plan's duration of the CoM error (m), of the feet's force error from the
    plan's forces (N) and of the wheel torques' error from the plan's flywheel torque (N m)."""
    from pydrake.math import RollPitchYaw

    from psp_opt.sim.controller import wheel_motor_torques
    from psp_opt.sim.plan_adapter import plan_foot_forces

    S = plan.samples
    inside = res.t_s <= S.t_s[-1]
    t = res.t_s[inside]

    def at(series):
        return np.column_stack([np.interp(t, S.t_s, series[:, j]) for j in range(3)])

    com = np.linalg.norm(res.com_W[inside] - at(S.com_W), axis=1)
    planned = plan_foot_forces(plan)
    force = np.concatenate(
        [
            np.linalg.norm(res.contact_forces_W[f][inside] - at(planned[f]), axis=1)
            for f in ("left", "right")
        ]
    )
    ticks = res.wheel_ticks
    tick = np.minimum(np.searchsorted(ticks[:, 0], t), len(ticks) - 1)
    tau = at(S.flywheel_torque_W)
    wheel = np.array(
        [
            ticks[i, 3:5]
            - wheel_motor_torques(
                RollPitchYaw(res.torso_rpy[k]).ToRotationMatrix().matrix(), tau[k]
            )
            for k, i in enumerate(tick)
        ]
    )
    return [float(np.sqrt(np.mean(e**2))) for e in (com, force, wheel)]


def test_plan_feedforward_brings_contact_forces_and_wheel_torques_closer_to_the_plan():
    """The plan's contact forces and flywheel torque fed to the QP (unpushed, rough terrain)."""
    from psp_opt.planning import plan_walk
    from psp_opt.sim.controller import ControllerGains
    from psp_opt.sim.plan_adapter import simulate_plan
    from psp_opt.terrain.generators import make_terrain

    plan = plan_walk(make_terrain("convex", 5, 1), 5)
    gains = ControllerGains()
    assert gains.w_ff_force > 0 and gains.w_ff_wheel > 0
    off = ControllerGains(w_ff_force=0.0, w_ff_wheel=0.0)
    wheel_only = ControllerGains(w_ff_force=0.0, w_ff_wheel=10.0 * gains.w_ff_wheel)
    runs = [simulate_plan(plan, config=SimulationConfig(gains=g)) for g in (gains, off, wheel_only)]
    for res in runs:
        assert not res.fell
        assert [td.step for td in res.touchdowns] == list(range(1, len(plan.steps) + 1))
    (com_ff, force_ff, _), (com_0, force_0, wheel_0), (_, _, wheel_w) = (
        _plan_tracking(plan, r) for r in runs
    )
    # Measured: forces 22.7 vs 32.6 N RMS from the plan's, CoM error 2.4 vs 2.4 mm.
    assert force_ff < 0.9 * force_0
    assert com_ff < 1.03 * com_0
    # The wheel term alone (a larger weight than the default) pulls the motor torques to the
    # plan's flywheel torque: 6.5 vs 8.7 N m RMS.
    assert wheel_w < 0.96 * wheel_0


def test_only_the_trailing_foot_lifts_off_whatever_the_clocks_say():
    """Both feet in stance, the foot that just landed (the later step) past its liftoff time
    and the trailing one not yet (a recovery horizon's plan clock was stale once, and the
    foot of step 4 lifted again at once and flew to step 6): the leading foot stays down and
    the trailing one lifts when its own time comes."""
    from pydrake.all import MultibodyPlant, Parser

    from psp_opt.sim.biped_model import biped_urdf
    from psp_opt.sim.controller import WholeBodyController
    from psp_opt.sim.controller_memory import ControllerMemory, FootMode

    ref = dcm_walk_reference(n_steps=4, step_length_m=0.25)
    plant = MultibodyPlant(1e-3)
    Parser(plant).AddModelsFromString(biped_urdf(ref.robot), "urdf")
    plant.Finalize()
    ctrl = WholeBodyController(plant, ref)

    def stance(foot, step):
        idx = next(i for i, iv in enumerate(ref.intervals_of(foot)) if iv.step == step)
        iv = ref.intervals_of(foot)[idx]
        return FootMode(foot, True, idx, np.asarray(iv.foothold_W), np.asarray(iv.normal_W))

    feet = {m.foot: m for m in (stance("left", 2), stance("right", 1))}
    lead, trail = "left", "right"
    t = 2.2
    liftoff = {lead: t - 0.5, trail: t + 0.05}  # the leading foot's clock is stale
    ctrl._liftoff_time = lambda m: liftoff[m.foot]
    mem = ControllerMemory((feet["left"], feet["right"]))
    zero = {s: np.zeros(3) for s in ("left", "right")}
    pos = {s: feet[s].contact_W for s in ("left", "right")}
    after = {m.foot: m for m in ctrl._update_modes(t, mem, zero, pos).feet}
    assert after[lead].in_stance and after[trail].in_stance
    after = {m.foot: m for m in ctrl._update_modes(t + 0.06, mem, zero, pos).feet}
    assert after[lead].in_stance and not after[trail].in_stance
    assert ref.intervals_of(trail)[after[trail].interval_index].step == 3
    assert after[trail].since_s == pytest.approx(t + 0.06)
