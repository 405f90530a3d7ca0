"""Drake falls in campaign rows: criterion, stage and step of the fall; older files' rows."""

import json
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.results import META_KEY, file_metadata, read_trials, schema
from psp_opt.campaign.runner import FALL_STAGES, TrialResult, drake_fall
from psp_opt.campaign.trials import draw_trial
from psp_opt.sim.diagram import SimulationConfig


def _run(t_end, rpy_end, touchdowns):
    """A run that ends at ``t_end`` (the fall) with the torso at ``rpy_end``; ``touchdowns``
    is ``[(step, t_s)]``."""
    t = np.linspace(0.0, t_end, 11)
    rpy = np.zeros((11, 3))
    rpy[-1] = rpy_end
    tds = tuple(SimpleNamespace(step=k, t_s=ts) for k, ts in touchdowns)
    return SimpleNamespace(t_s=t, torso_rpy=rpy, touchdowns=tds)


PLAN_TDS = [(k, 0.5 * k) for k in range(1, 8)]  # an 8-step plan: steps 1..7 land


@pytest.mark.parametrize(
    "t_end, tds, stage, step",
    [
        (2.1, PLAN_TDS[:4], "walking", 4),  # step 4 landed at 2.0; step 5 not yet
        (0.1, [], "walking", 0),
        (3.7, PLAN_TDS, "last_step", 7),  # the plan's last step landed at 3.5
        (4.6, [*PLAN_TDS, (8, 4.2)], "standing", 7),  # after the closing touchdown (step 8)
    ],
)
def test_a_fall_names_its_stage_and_the_last_landed_step(t_end, tds, stage, step):
    fall = drake_fall(_run(t_end, [0.0, -0.85, 0.3], tds), plan_steps=8)
    assert fall["fall_stage"] == stage and stage in FALL_STAGES
    assert fall["failed_step"] == step and fall["fall_time_s"] == t_end
    assert fall["constraint"] == "torso_tilt"
    assert "0.85 rad > 0.8" in fall["message"] and "\n" not in fall["message"]
    if tds:
        last = max(ts for k, ts in tds if k < 8)
        assert f"{t_end - last:.2f} s after step {step}'s touchdown" in fall["message"]


def test_the_criterion_is_the_detectors_own_threshold():
    run = _run(3.7, [0.5, 0.0, 0.0], PLAN_TDS)  # tilt below 0.8 rad: the CoM dropped
    assert drake_fall(run, 8)["constraint"] == "com_height"
    stricter = SimulationConfig(fall_tilt_rad=0.4)
    assert drake_fall(run, 8, stricter)["constraint"] == "torso_tilt"


def test_rows_of_a_file_written_before_the_fall_columns_read_as_none(tmp_path):
    config = config_from_dict(
        {
            "campaign": {"simulator": "drake", "trials": 2, "seed": 1, "steps": 3},
            "terrain": {"kinds": ["flat"]},
        }
    )
    rows = [TrialResult(draw_trial(config, i), "walked", 3).row() for i in range(2)]
    old = schema()
    old = pa.schema([f for f in old if f.name not in ("fall_time_s", "fall_stage")])
    for r in rows:
        del r["fall_time_s"], r["fall_stage"]
    meta = {META_KEY: json.dumps(file_metadata(config)).encode()}
    pq.write_table(
        pa.Table.from_pylist(rows, schema=old.with_metadata(meta)), tmp_path / "trials.parquet"
    )
    got, _ = read_trials(tmp_path)
    assert [r["trial"] for r in got] == [0, 1]
    assert all(r["fall_stage"] is None and r["fall_time_s"] is None for r in got)
    assert set(got[0]) == set(schema().names)
