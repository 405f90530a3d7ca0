"""Grid campaigns: bench_sim_pushes' per-cell table, the report's bins of a grid."""

import math

import numpy as np
import pytest

from bench.bench_sim_pushes import cell_summary, table
from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.report import fragility_curves, logistic_p50, summary_markdown
from psp_opt.campaign.trials import draw_trials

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


def _rows(walked_sizes: dict) -> list[dict]:
    """Rows of the grid's trials, walked where ``walked_sizes[(direction, phase)]`` holds
    the size (the simulator is not run)."""
    config = config_from_dict(GRID)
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
