"""psp sweep-report: Wilson intervals, fragility 50 % points, figures and summary."""

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.report import (
    binned_rates,
    fragility_curves,
    logistic_p50,
    model_error_rates,
    wilson_interval,
)
from psp_opt.campaign.results import ResultStore, read_trials
from psp_opt.campaign.runner import run_trial
from psp_opt.campaign.trials import draw_trials
from psp_opt.cli import main


@pytest.mark.parametrize("k, n", [(0, 1), (1, 1), (3, 10), (7, 9), (50, 100), (0, 25), (199, 200)])
def test_wilson_interval_matches_scipy(k, n):
    lo, hi = wilson_interval(k, n)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)


def test_wilson_interval_closed_form_and_empty():
    # k = 5 of n = 10: centre 0.5, half-width z sqrt(1/40 + z^2/400) / (1 + z^2/10)
    z = 1.959963984540054
    half = z * math.sqrt(0.25 / 10 + z * z / 400) / (1 + z * z / 10)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half))
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_logistic_50_percent_point_recovers_a_known_threshold():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 2.0, 4000)
    p = 1.0 / (1.0 + np.exp(8.0 * (x - 1.3)))  # 50 % at 1.3 m/s
    ok = rng.uniform(size=x.size) < p
    p50, note = logistic_p50(x, ok)
    assert p50 == pytest.approx(1.3, abs=0.03) and note == ""
    assert math.isnan(logistic_p50(x, np.ones_like(ok))[0])
    assert "above 50 %" in logistic_p50(x, np.ones_like(ok))[1]
    assert "below 50 %" in logistic_p50(x, np.zeros_like(ok))[1]


def test_binned_rates_count_every_value_once():
    x = np.array([0.0, 0.1, 0.5, 0.99, 1.0])
    ok = np.array([True, False, True, True, False])
    bins = binned_rates(x, ok, np.array([0.0, 0.5, 1.0]))
    assert [(b.k, b.n) for b in bins] == [(1, 2), (2, 3)]


CONFIG = {
    "campaign": {"simulator": "reduced", "trials": 6, "seed": 3, "steps": 4},
    "terrain": {"kinds": ["flat"]},
    "push": {
        "step": 1,
        "directions": ["forward", "outward"],
        "delta_v_mps": [0.2, 1.6],
        "phase": [0.4, 0.6],
    },
    "model_error": {"mass_fraction": [-0.1, 0.1]},
}


def test_report_of_a_small_campaign(tmp_path, capsys):
    config = config_from_dict(CONFIG)
    store = ResultStore(tmp_path, config)
    store.append([run_trial(s).row() for s in draw_trials(config)])
    store.gather()
    rows, meta = read_trials(tmp_path)
    assert len(rows) == 6
    rc = main(["sweep-report", str(tmp_path), "--phase-bins", "1", "--dv-bins", "3"])
    assert rc == 0, capsys.readouterr().err
    report = tmp_path / "report"
    for name in ("fragility.png", "heatmap.png", "model_errors.png", "summary.md"):
        assert (report / name).stat().st_size > 0
    md = (report / "summary.md").read_text()
    walked = sum(r["outcome"] == "walked" for r in rows)
    attempted = sum(r["outcome"] in ("walked", "fell") for r in rows)
    assert f"({walked}/{attempted};" in md
    assert "| forward |" in md and "| outward |" in md and "`mass_fraction`" in md
    curves = fragility_curves(rows, meta, dv_bins=3, phase_bins=1)
    assert [c.direction for c in curves] == ["forward", "outward"]
    assert sum(b.n for c in curves for b in c.bins) == attempted
    rates = model_error_rates(rows, meta, error_bins=2)
    assert list(rates) == ["mass_fraction"]
    assert rates["mass_fraction"][0].lo == pytest.approx(-0.1)
    assert sum(b.n for b in rates["mass_fraction"]) == attempted
