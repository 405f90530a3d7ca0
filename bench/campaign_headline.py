"""The README's headline figures of a campaign directory (success rates with 95 % Wilson
intervals), for all its trials or a range of trial indices.

    .venv/bin/python bench/campaign_headline.py out/sweep_drake [--trials 163-199]

Printed: walked / attempted (walked + fell) overall, by push size (quarters of the
configured delta-v range), by direction, by terrain perception noise (below 0.5 cm and
1-2 cm), for pushes below half the range by noise and by floor friction (below / above
0.7), Drake falls by stage (``fall_stage``, where the rows have it), and the median wall
time per trial. ``psp sweep-report DIR`` draws the same rows (fragility curves, 50 %
points).
"""

from __future__ import annotations

import argparse
import statistics
from collections import Counter

from psp_opt.campaign.report import push_range, wilson_interval
from psp_opt.campaign.results import read_trials


def rate(rows: list[dict], keep=lambda r: True) -> str:
    """``walked / attempted`` among the rows ``keep`` selects, with its Wilson interval."""
    att = [r for r in rows if r["outcome"] in ("walked", "fell") and keep(r)]
    k, n = sum(r["outcome"] == "walked" for r in att), len(att)
    if n == 0:
        return "no trials"
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.0f} % ({k}/{n}, CI {100 * lo:.0f}-{100 * hi:.0f} %)"


def _size_bin(a: float, b: float, last: bool):
    """Rows pushed by ``a <= dv < b`` (``<= b`` for the last bin)."""
    return lambda r: a <= r["push_delta_v_mps"] < b or (last and r["push_delta_v_mps"] == b)


def headline(rows: list[dict], meta: dict) -> list[tuple[str, str]]:
    """``(what, figure)`` lines of the headline table."""
    push = meta["config"].get("push", {})
    lo, hi = push_range(push, "delta_v_mps", [0.0, 1.0])
    q = [lo + (hi - lo) * i / 4 for i in range(5)]
    bins = list(zip(q[:-1], q[1:], strict=True))
    sizes = " / ".join(f"{a:.2f}-{b:.2f}" for a, b in bins)
    by_size = [rate(rows, _size_bin(a, b, i == 3)) for i, (a, b) in enumerate(bins)]
    out = [
        ("walked, all trials", rate(rows)),
        (f"walked by push size {sizes} m/s", " / ".join(by_size)),
    ]
    for d in push.get("directions", ()):
        out.append((f"walked, {d}", rate(rows, lambda r, d=d: r["push_direction"] == d)))
    small = _size_bin(lo, q[2], False)  # the lower half of the range
    noise = {
        "perception noise below 0.5 cm": lambda r: r["terrain_height_noise_m"] < 0.005,
        "perception noise 1-2 cm": lambda r: 0.01 <= r["terrain_height_noise_m"] <= 0.02,
    }
    friction = {
        "friction below 0.7": lambda r: r["friction_coefficient"] < 0.7,
        "friction 0.7 or above": lambda r: r["friction_coefficient"] >= 0.7,
    }
    for name, sel in noise.items():
        out.append((f"walked, {name}", rate(rows, sel)))
    for name, sel in (noise | friction).items():
        both = rate(rows, lambda r, s=sel: s(r) and small(r))
        out.append((f"walked, pushes below {q[2]:.2f} m/s, {name}", both))
    stages = Counter(r.get("fall_stage") or "not recorded" for r in rows if r["outcome"] == "fell")
    out.append(("falls by stage", ", ".join(f"{k} {v}" for k, v in sorted(stages.items()))))
    walls = [r["wall_s"] for r in rows if r["wall_s"] is not None]
    if walls:
        span = f"{min(walls):.0f}-{max(walls):.0f} s"
        out.append(("wall time per trial", f"median {statistics.median(walls):.0f} s ({span})"))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--trials", help="a range of trial indices, e.g. 163-199")
    args = ap.parse_args(argv)
    rows, meta = read_trials(args.out)
    if args.trials:
        a, b = (int(x) for x in args.trials.split("-"))
        rows = [r for r in rows if a <= r["trial"] <= b]
    print(f"{len(rows)} trials of {args.out}")
    for what, figure in headline(rows, meta):
        print(f"| {what} | {figure} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
