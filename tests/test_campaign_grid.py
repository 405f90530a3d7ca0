"""Grid campaigns: bench_sim_pushes' per-cell table, the report's bins of a grid."""

import math

import numpy as np
import pytest

from bench.bench_sim_pushes import cell_summary, same_campaign_rows, table
from bench.bench_sim_pushes import main as bench_main
from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.report import fragility_curves, logistic_p50, summary_markdown
from psp_opt.campaign.results import ResultStore, read_trials
from psp_opt.campaign.trials import draw_trials
from psp_opt.errors import InvalidParameterError

GRID = {
    "campaign": {"simulator": "drake", "design": "grid", "trials": 12, "seed": 5, "steps": 7},
    "terrain": {"kinds": ["convex"], "seed": 1},
    "push": {
        "step": 2,
        "directions": ["forward", "inward"],
        "phase_grid": [0.2, 0.8],
        "delta_v_grid_mps": [0.25, 0.5, 0.75],
        "duration_s": 0.1,
    },
}


def _rows(walked_sizes: dict, grid: dict = GRID) -> list[dict]:
    """Rows of the grid's trials, walked where ``walked_sizes[(direction, phase)]`` holds
    the size (the simulator is not run)."""
    config = config_from_dict(grid)
    rows = []
    for s in draw_trials(config):
        ok = s.push_delta_v_mps in walked_sizes[(s.push_direction, s.push_phase)]
        rows.append(s.columns() | {"outcome": "walked" if ok else "fell", "constraint": None})
    return rows


WALKED = {
    ("forward", 0.2): {0.25, 0.5},
    ("forward", 0.8): {0.25, 0.75},  # not monotonic: 0.5 fell, 0.75 walked
    ("inward", 0.2): set(),
    ("inward", 0.8): {0.25, 0.5, 0.75},
}


def test_cell_summary_reads_the_largest_walked_and_smallest_fallen_size():
    rows = _rows(WALKED)
    for (direction, phase), ok_sizes in WALKED.items():
        rs = [r for r in rows if (r["push_direction"], r["push_phase"]) == (direction, phase)]
        s = cell_summary(rs)
        fell = sorted({0.25, 0.5, 0.75} - ok_sizes)
        assert s["pattern"] == "".join("+" if v in ok_sizes else "-" for v in (0.25, 0.5, 0.75))
        if ok_sizes:
            assert s["walked"] == max(ok_sizes)
        else:
            assert math.isnan(s["walked"])
        if fell:
            assert s["fell"] == fell[0]
        else:
            assert math.isnan(s["fell"])
        assert s["monotonic"] == (not fell or not ok_sizes or fell[0] > max(ok_sizes))
        x = np.array([0.25, 0.5, 0.75])
        p50, note = logistic_p50(x, np.array([v in ok_sizes for v in x]))
        assert s["note"] == note and (s["p50"] == p50 or math.isnan(p50))


def test_the_bench_table_has_one_line_per_cell_with_the_pulse_in_newtons():
    rows = _rows(WALKED)
    config = config_from_dict(GRID)
    lines = table(rows, config).splitlines()
    assert len(lines) == 1 + 4
    fwd = lines[1].split()
    assert fwd[:4] == ["convex", "forward", "0.20", "++-"]
    # the largest walked size, 0.5 m/s, as a 0.1 s pulse on the 30 kg robot: 150 N
    m = config.robot_description().mass_kg
    assert float(fwd[4]) == 0.5 and float(fwd[5]) == pytest.approx(m * 0.5 / 0.1, abs=0.5)
    assert "(not monotonic)" in lines[2] and "(not monotonic)" not in lines[1]
    assert "below 50 % from 0.25" in lines[3]


def test_the_report_bins_a_grid_by_its_phases_and_sizes():
    rows = _rows(WALKED)
    meta = {"config": config_from_dict(GRID).to_dict(), "versions": {}}
    curves = fragility_curves(rows, meta, dv_bins=3, phase_bins=2)
    assert [(c.direction, c.phase_lo, c.phase_hi) for c in curves] == [
        ("forward", 0.2, 0.5),
        ("forward", 0.5, 0.8),
        ("inward", 0.2, 0.5),
        ("inward", 0.5, 0.8),
    ]
    for c in curves:  # one trial of each size in each bin
        assert [b.n for b in c.bins] == [1, 1, 1]
        assert [b.k for b in c.bins] == [
            int(v in WALKED[(c.direction, c.phase_lo if c.phase_lo == 0.2 else 0.8)])
            for v in (0.25, 0.5, 0.75)
        ]
    md = summary_markdown(rows, meta, curves, {}, [])
    assert "| forward | 0.20-0.50 | 3 |" in md


def _store(path, grid: dict, walked_sizes: dict):
    config = config_from_dict(grid)
    store = ResultStore(path, config)
    store.append(_rows(walked_sizes, grid))
    store.gather()
    return config


def test_also_folds_the_sizes_of_another_campaign_of_the_same_plan_into_its_cells(tmp_path):
    config = _store(tmp_path / "grid", GRID, WALKED)
    extra = {**GRID, "push": {**GRID["push"], "delta_v_grid_mps": [0.375, 0.625]}}
    extra["campaign"] = {**GRID["campaign"], "trials": 8}
    walked_extra = {
        ("forward", 0.2): {0.375},
        ("forward", 0.8): set(),
        ("inward", 0.2): set(),
        ("inward", 0.8): {0.375, 0.625},
    }
    _store(tmp_path / "extra", extra, walked_extra)
    rows, _ = read_trials(tmp_path / "grid")
    rows += same_campaign_rows(str(tmp_path / "extra"), config)
    lines = table(rows, config).splitlines()
    assert len(lines) == 1 + 4  # the same four cells, each with five sizes
    assert lines[1].split()[3] == "+++--"  # forward early: 0.25, 0.375, 0.5 walked
    assert lines[3].split()[3] == "-----"
    # the largest walked size is still the grid's 0.75 in inward late, the edge of
    # forward early is read between the two campaigns' sizes: 0.5 walked, 0.625 fell
    assert float(lines[4].split()[4]) == 0.75
    fwd_early = cell_summary(
        [r for r in rows if (r["push_direction"], r["push_phase"]) == ("forward", 0.2)]
    )
    assert (fwd_early["walked"], fwd_early["fell"]) == (0.5, 0.625)


def test_also_refuses_a_campaign_of_another_plan_naming_the_trial(tmp_path):
    config = config_from_dict(GRID)
    other = {**GRID, "terrain": {"kinds": ["convex"], "seed": 2}}
    _store(tmp_path / "other", other, WALKED)
    with pytest.raises(
        InvalidParameterError, match=r"trial 0 .*\(2, 7, 2, 0\.1\).*\(1, 7, 2, 0\.1\)"
    ):
        same_campaign_rows(str(tmp_path / "other"), config)


def test_a_bad_also_stops_the_bench_before_its_campaign_runs(tmp_path, capsys):
    other = {**GRID, "terrain": {"kinds": ["convex"], "seed": 2}}
    _store(tmp_path / "other", other, WALKED)
    argv = ["--out", str(tmp_path / "new"), "--phases", "0.5", "--also", str(tmp_path / "other")]
    with pytest.raises(SystemExit) as info:
        bench_main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--also" in err and "trial 0" in err and "Traceback" not in err
    assert not (tmp_path / "new").exists()  # no campaign was started
    with pytest.raises(SystemExit) as info:
        bench_main(["--out", str(tmp_path / "new"), "--also", str(tmp_path / "missing")])
    assert info.value.code == 2 and "missing" in capsys.readouterr().err
