"""The biped executes real plans from psp_opt.planning in Drake, with contact."""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.sim.plan_adapter import parse_push, reference_from_plan  # noqa: E402
from psp_opt.sim.simulate import simulate  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402


def _run(kind, n_steps=6, pushes=()):
    terrain = make_terrain(kind, n_steps, 0)
    plan = plan_walk(terrain, n_steps)
    return plan, simulate(reference_from_plan(plan), terrain, pushes)


@pytest.mark.parametrize("kind", ["flat", "stairs"])
def test_follows_plan_footholds_and_com(kind):
    plan, res = _run(kind)
    assert not res.fell
    # Every planned step lands, in order, within 3 cm of its foothold (plus the final support).
    assert [td.step for td in res.touchdowns] == list(range(1, len(plan.steps) + 1))
    for td in res.touchdowns[:-1]:
        assert np.linalg.norm(td.actual_W - td.planned_W) < 0.03
        assert abs(td.t_s - plan.steps[td.step].touchdown_time_s) < 0.1
    # CoM follows the plan's CoM while the plan runs.
    S = plan.samples
    inside = res.t_s <= S.t_s[-1]
    com_plan = np.column_stack([np.interp(res.t_s[inside], S.t_s, S.com_W[:, j]) for j in range(3)])
    assert np.abs(res.com_W[inside] - com_plan).max() < 0.08
    # Ends standing at the height the plan keeps above the last foothold.
    last = plan.steps[-1].foot_W
    assert res.com_W[-1, 2] - last[2] == pytest.approx(S.com_W[-1, 2] - last[2], abs=0.03)
    assert np.abs(res.torso_rpy[:, :2]).max() < 0.1


def test_recovers_from_sagittal_push_by_stepping_further():
    terrain = make_terrain("flat", 6, 0)
    plan = plan_walk(terrain, 6)
    push = parse_push("step=2,force=120,direction=sagittal,duration=0.1", plan)
    res = simulate(reference_from_plan(plan), terrain, [push])
    _, res0 = _run("flat")
    assert not res.fell
    # The push (12 N s on 30 kg: +0.4 m/s) makes the next footholds move forward, not the
    # unpushed run's.
    after = [td for td in res.touchdowns if td.t_s > push.t_s]
    # `planned` is the foothold in force (re-placed); `plan_W` the plan's.
    shift = after[0].planned_W[0] - after[0].plan_W[0]
    shift0 = next(td for td in res0.touchdowns if td.step == after[0].step)
    # (2.2 cm with the QP's CoM weight 200, 3.5 at 10: the stiffer CoM task takes more of
    # the push before the capture point moves)
    assert shift > 0.015 and abs(shift0.planned_W[0] - shift0.plan_W[0]) < 0.25 * shift
    assert after[0].replaced and not shift0.replaced
    # The DCM rule (no DP policies here) moves the target late in the swing: the foot lands
    # 3.3 cm short of it (the Eq. 16 path, tests/test_sim_robust.py, lands within 3 cm).
    assert np.linalg.norm(after[0].actual_W - after[0].planned_W) < 0.04
    i = np.searchsorted(res.t_s, push.t_s + push.duration_s)
    j = np.searchsorted(res0.t_s, push.t_s + push.duration_s)
    assert res.com_velocity_W[i, 0] - res0.com_velocity_W[j, 0] > 0.2
