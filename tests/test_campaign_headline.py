"""bench/campaign_headline.py: the README's campaign figures, counted independently."""

import numpy as np

from bench.campaign_headline import headline
from psp_opt.campaign.report import wilson_interval


def _rows(n=120, seed=0):
    rng = np.random.default_rng(seed)
    outcomes = rng.choice(["walked", "fell", "infeasible"], n, p=[0.5, 0.45, 0.05])
    return [
        {
            "trial": i,
            "outcome": str(outcomes[i]),
            "push_delta_v_mps": float(rng.uniform(0.0, 1.0)) if i else 1.0,  # 1.0: last bin
            "push_direction": str(rng.choice(["forward", "inward"])),
            "terrain_height_noise_m": float(rng.uniform(0.0, 0.02)),
            "friction_coefficient": float(rng.uniform(0.5, 1.0)),
            "fall_stage": "last_step" if outcomes[i] == "fell" and i % 2 else None,
            "wall_s": float(i + 1),
        }
        for i in range(n)
    ]


META = {"config": {"push": {"directions": ["forward", "inward"], "delta_v_mps": [0.0, 1.0]}}}


def test_headline_counts_walked_among_attempted_per_selection():
    rows = _rows()
    got = dict(headline(rows, META))
    att = [r for r in rows if r["outcome"] != "infeasible"]
    k = sum(r["outcome"] == "walked" for r in att)
    lo, hi = wilson_interval(k, len(att))
    assert got["walked, all trials"] == (
        f"{100 * k / len(att):.0f} % ({k}/{len(att)}, CI {100 * lo:.0f}-{100 * hi:.0f} %)"
    )
    sizes = got["walked by push size 0.00-0.25 / 0.25-0.50 / 0.50-0.75 / 0.75-1.00 m/s"]
    counts = [
        tuple(int(x) for x in part.split("(")[1].split(",")[0].split("/"))
        for part in sizes.split(" / ")
    ]
    edges = np.searchsorted([0.25, 0.5, 0.75], [r["push_delta_v_mps"] for r in att], side="right")
    for b, (kb, nb) in enumerate(counts):
        sel = [r for r, e in zip(att, edges, strict=True) if e == b]
        assert (kb, nb) == (sum(r["outcome"] == "walked" for r in sel), len(sel))
    assert sum(nb for _, nb in counts) == len(att)  # dv = 1.0 is in the last bin
    noisy = [r for r in att if r["terrain_height_noise_m"] >= 0.01]
    kn = sum(r["outcome"] == "walked" for r in noisy)
    assert f"({kn}/{len(noisy)}," in got["walked, perception noise 1-2 cm"]
    fell = [r for r in rows if r["outcome"] == "fell"]
    staged = sum(r["fall_stage"] == "last_step" for r in fell)
    assert got["falls by stage"] == f"last_step {staged}, not recorded {len(fell) - staged}"
    assert got["wall time per trial"].startswith(f"median {np.median(np.arange(1, 121)):.0f} s")
