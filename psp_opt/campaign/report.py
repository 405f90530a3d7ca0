"""``psp sweep-report DIR``: fragility curves, a heatmap, model-error success, a summary.

Success is ``outcome == "walked"`` among the trials that walked or fell; ``infeasible``
(no plan on the perceived terrain) and ``error`` trials are counted apart, not in the
rates. Every rate comes with its 95 % Wilson score interval
(:func:`wilson_interval`, ``z = 1.959964``).

* **Fragility curves** (``fragility.png``): success against the push's delta-v, one panel
  per direction, one curve per phase bin (the config's phase range cut in
  ``phase_bins`` equal parts), delta-v in ``dv_bins`` equal bins. The 50 % point of each
  curve is that of a logistic fit ``P(walked) = 1 / (1 + exp(-(a + b dv)))`` (maximum
  likelihood on the trials themselves, not the bins): ``-a / b`` when the fit crosses 50 %
  inside the tested range, else the curve is reported as above or below 50 % throughout.
* **Heatmap** (``heatmap.png``): success rate over delta-v x phase bins, one panel per
  direction, the count of trials in each cell.
* **Model errors** (``model_errors.png``): success against each model error that varies
  across the trials, in ``error_bins`` equal bins of its range.
* ``summary.md``: outcome counts, overall success, the 50 % points, the model-error
  tables, the most frequent failure constraints, and the figures.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from psp_opt.campaign.config import MODEL_ERRORS
from psp_opt.campaign.results import read_trials
from psp_opt.campaign.runner import FALL_STAGES
from psp_opt.files import atomic_path, write_text

FIGURE_DPI = 130
"""Resolution of the report's figures (dots per inch; the fragility figure is 1300 px wide)."""

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile."""
ATTEMPTED = ("walked", "fell")


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % (by default) Wilson score interval of a success proportion ``k / n``.

    ``(nan, nan)`` when ``n == 0``.
    """
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Rate:
    """``k`` successes of ``n`` trials in a bin ``[lo, hi)`` and the Wilson interval."""

    lo: float
    hi: float
    k: int
    n: int

    @property
    def rate(self) -> float:
        """Success fraction (NaN for an empty bin)."""
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson interval."""
        return wilson_interval(self.k, self.n)


@dataclass(frozen=True)
class Curve:
    """A fragility curve: a direction, a phase bin, delta-v bins and the 50 % point (m/s).

    ``p50_mps`` is NaN when the fit does not cross 50 % in the range; ``p50_note`` then
    says ``"above 50 % up to X"`` or ``"below 50 % from X"`` (or ``"no trials"``).
    """

    direction: str
    phase_lo: float
    phase_hi: float
    bins: tuple[Rate, ...]
    p50_mps: float
    p50_note: str


def _edges(values: np.ndarray, n_bins: int) -> np.ndarray:
    lo, hi = (float(np.min(values)), float(np.max(values))) if values.size else (0.0, 1.0)
    if hi <= lo:
        hi = lo + 1e-9
    return np.linspace(lo, hi, n_bins + 1)


def binned_rates(x: np.ndarray, ok: np.ndarray, edges: np.ndarray) -> tuple[Rate, ...]:
    """Success in each bin ``[e_i, e_{i+1})`` (the last bin closed)."""
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    return tuple(
        Rate(float(edges[i]), float(edges[i + 1]), int(ok[idx == i].sum()), int((idx == i).sum()))
        for i in range(len(edges) - 1)
    )


def logistic_p50(x: np.ndarray, ok: np.ndarray) -> tuple[float, str]:
    """50 % point (m/s) of a maximum-likelihood logistic fit of ``ok`` against ``x``."""
    from scipy.optimize import minimize

    if x.size == 0:
        return math.nan, "no trials"
    lo, hi = float(np.min(x)), float(np.max(x))
    if ok.all():
        return math.nan, f"above 50 % up to {hi:.2f}"
    if not ok.any():
        return math.nan, f"below 50 % from {lo:.2f}"
    scale = max(hi - lo, 1e-6)
    u = (x - lo) / scale
    y = ok.astype(float)

    def nll(th):
        z = th[0] + th[1] * u
        return float(np.sum(np.logaddexp(0.0, z) - y * z) + 1e-3 * th @ th)

    th = minimize(nll, np.zeros(2), method="BFGS").x
    if abs(th[1]) < 1e-9:
        p = 1.0 / (1.0 + math.exp(-th[0]))
        return math.nan, f"{'above' if p > 0.5 else 'below'} 50 % throughout"
    u50 = -th[0] / th[1]
    if 0.0 <= u50 <= 1.0:
        return lo + u50 * scale, ""
    p_hi = 1.0 / (1.0 + math.exp(-(th[0] + th[1])))
    return math.nan, (f"above 50 % up to {hi:.2f}" if p_hi > 0.5 else f"below 50 % from {lo:.2f}")


def _columns(rows: list[dict]) -> dict[str, np.ndarray]:
    keys = rows[0].keys() if rows else ()
    return {k: np.array([r[k] for r in rows]) for k in keys}


def push_range(push: dict, key: str, default: list[float]) -> list[float]:
    """``[lo, hi]`` of the canonical push section's random range ``key`` (``phase``,
    ``delta_v_mps``), or of its grid (``phase_grid``, ``delta_v_grid_mps``: first and last
    values), or ``default``."""
    grid = push.get({"phase": "phase_grid", "delta_v_mps": "delta_v_grid_mps"}[key])
    return list(push[key]) if key in push else ([grid[0], grid[-1]] if grid else default)


def _phase_edges(meta: dict, n_bins: int) -> np.ndarray:
    lo, hi = push_range(meta["config"].get("push", {}), "phase", [0.5, 0.5])
    return np.array([lo, hi]) if hi <= lo else np.linspace(lo, hi, n_bins + 1)


def fragility_curves(
    rows: list[dict], meta: dict, *, dv_bins: int = 6, phase_bins: int = 3
) -> list[Curve]:
    """One :class:`Curve` per pushed direction and phase bin (attempted trials only)."""
    rows = [r for r in rows if r["outcome"] in ATTEMPTED and r["push_direction"] != "none"]
    if not rows:
        return []
    c = _columns(rows)
    push = meta["config"].get("push", {})
    lo, hi = push_range(push, "delta_v_mps", [0.0, 1.0])
    dv_edges = _edges(np.array([lo, hi]), dv_bins)
    ph_edges = _phase_edges(meta, phase_bins)
    ok = c["outcome"] == "walked"
    out = []
    for d in push.get("directions", sorted(set(c["push_direction"]))):
        for i in range(len(ph_edges) - 1):
            top = (
                c["push_phase"] <= ph_edges[i + 1]
                if i == len(ph_edges) - 2
                else (c["push_phase"] < ph_edges[i + 1])
            )
            sel = (c["push_direction"] == d) & (c["push_phase"] >= ph_edges[i]) & top
            x = c["push_delta_v_mps"][sel]
            p50, note = logistic_p50(x, ok[sel])
            bins = binned_rates(x, ok[sel], dv_edges)
            out.append(Curve(d, float(ph_edges[i]), float(ph_edges[i + 1]), bins, p50, note))
    return out


def model_error_rates(
    rows: list[dict], meta: dict | None = None, *, error_bins: int = 4
) -> dict[str, tuple[Rate, ...]]:
    """Success per bin of every model error that varies across the attempted trials (bins
    of the configured range, else of the values' range)."""
    ranges = (meta or {}).get("config", {}).get("model_error", {})
    rows = [r for r in rows if r["outcome"] in ATTEMPTED]
    if not rows:
        return {}
    c = _columns(rows)
    ok = c["outcome"] == "walked"
    out = {}
    for name in MODEL_ERRORS:
        if name not in c:  # a file of an earlier campaign, before that error existed
            continue
        x = c[name].astype(float)
        if np.all(np.isnan(x)) or np.nanmax(x) <= np.nanmin(x):
            continue
        span = np.array(ranges[name]) if name in ranges else x[~np.isnan(x)]
        out[name] = binned_rates(x, ok, _edges(span, error_bins))
    return out


def _errorbar(ax, bins: tuple[Rate, ...], label: str, dodge: float = 0.0, **kw) -> None:
    xs = [0.5 * (b.lo + b.hi) + dodge * (b.hi - b.lo) for b in bins if b.n]
    ys = [b.rate for b in bins if b.n]
    ci = np.array([b.interval for b in bins if b.n]).reshape(-1, 2)
    if not xs:
        return
    yerr = np.clip(np.vstack([np.array(ys) - ci[:, 0], ci[:, 1] - np.array(ys)]), 0.0, None)
    ax.errorbar(xs, ys, yerr=yerr, marker="o", capsize=3, label=label, **kw)


def campaign_caption(meta: dict, n_trials: int) -> str:
    """What a campaign ran, for a figure title: its simulator (``drake`` for the Drake
    biped, ``reduced`` for the reduced-order loop), trials, steps, terrain kinds and seed."""
    cfg = meta["config"]
    camp = cfg["campaign"]
    kinds = cfg.get("terrain", {}).get("kinds")
    terrain = f", {'/'.join(kinds)} terrain" if kinds else ""
    sim = {"drake": "Drake biped", "reduced": "reduced-order loop"}.get(
        camp["simulator"], camp["simulator"]
    )
    return f"{sim}, {n_trials} trials of {camp['steps']} steps{terrain}, seed {camp['seed']}"


def plot_fragility(curves: list[Curve], path: Path, caption: str = "") -> Path:
    """The fragility curves, one panel per direction (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = list(dict.fromkeys(c.direction for c in curves)) or ["none"]
    ncol = min(len(dirs), 2)
    nrow = math.ceil(len(dirs) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.0 * ncol, 3.4 * nrow), squeeze=False)
    flat = axes.ravel()
    for ax in flat[len(dirs) :]:
        ax.set_visible(False)
    for ax, d in zip(flat, dirs, strict=False):
        cs = [c for c in curves if c.direction == d]
        for j, c in enumerate(cs):
            color = f"C{j}"
            label = f"phase {c.phase_lo:.2f}-{c.phase_hi:.2f}"
            _errorbar(ax, c.bins, label, 0.08 * (j - (len(cs) - 1) / 2), color=color)
            if math.isfinite(c.p50_mps):
                ax.axvline(c.p50_mps, color=color, ls="--", lw=1)
        ax.axhline(0.5, color="0.6", lw=0.8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"{d} push")
        ax.set_xlabel("push delta-v (m/s)")
        ax.set_ylabel("P(walked), 95 % Wilson")
        ax.grid(alpha=0.3)
    flat[0].legend(fontsize=8, loc="lower left")
    title = "Fragility: success against push magnitude (dashed: logistic 50 % point)"
    fig.suptitle(f"{title}\n{caption}" if caption else title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


def plot_heatmap(curves: list[Curve], path: Path, caption: str = "") -> Path:
    """Success over delta-v x phase bins, one panel per direction (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs = list(dict.fromkeys(c.direction for c in curves)) or ["none"]
    fig, axes = plt.subplots(
        1, len(dirs), figsize=(3.6 * len(dirs) + 1.0, 3.4), squeeze=False, layout="constrained"
    )
    im = None
    for ax, d in zip(axes[0], dirs, strict=True):
        cs = [c for c in curves if c.direction == d]
        if not cs:
            continue
        grid = np.array([[b.rate for b in c.bins] for c in cs])
        counts = np.array([[b.n for b in c.bins] for c in cs])
        dv = [cs[0].bins[0].lo, cs[0].bins[-1].hi]
        ph = [cs[0].phase_lo, cs[-1].phase_hi]
        im = ax.imshow(
            grid, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn",
            extent=[dv[0], dv[1], ph[0], ph[1]],
        )  # fmt: skip
        nb, nph = grid.shape[1], grid.shape[0]
        for i in range(nph):
            for j in range(nb):
                x = dv[0] + (j + 0.5) * (dv[1] - dv[0]) / nb
                y = ph[0] + (i + 0.5) * (ph[1] - ph[0]) / nph
                ax.text(x, y, str(counts[i, j]), ha="center", va="center", fontsize=7)
        ax.set_title(f"{d} push")
        ax.set_xlabel("push delta-v (m/s)")
    axes[0][0].set_ylabel("phase of single support")
    if caption:
        fig.suptitle(f"Success by push size and phase: {caption}")
    if im is not None:
        fig.colorbar(im, ax=axes[0].tolist(), label="P(walked)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


def plot_model_errors(rates: dict[str, tuple[Rate, ...]], path: Path) -> Path | None:
    """Success against each varying model error (PNG at ``path``), or None if none."""
    if not rates:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rates), figsize=(3.6 * len(rates), 3.2), squeeze=False)
    for ax, (name, bins) in zip(axes[0], rates.items(), strict=True):
        _errorbar(ax, bins, name, color="C0")
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(name)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("P(walked), 95 % Wilson")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


def _pct(k: int, n: int) -> str:
    if not n:
        return "n/a"
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.0f} % ({k}/{n}; 95 % CI {100 * lo:.0f}-{100 * hi:.0f} %)"


def summary_markdown(rows, meta, curves, rates, figures: list[Path]) -> str:
    """The Markdown summary of a campaign."""
    cfg = meta["config"]["campaign"]
    counts = Counter(r["outcome"] for r in rows)
    n_att = counts["walked"] + counts["fell"]
    lines = [
        f"# Campaign: {len(rows)} trials ({cfg['simulator']} simulator, {cfg['steps']} steps, "
        f"seed {cfg['seed']})",
        "",
        "Outcomes: "
        + ", ".join(f"{k} {counts[k]}" for k in ("walked", "fell", "infeasible"))
        + (f", error {counts['error']}" if counts["error"] else ""),
        "",
        f"Success (walked among walked + fell): {_pct(counts['walked'], n_att)}",
        "",
    ]
    if curves:
        lines += [
            "| direction | phase | trials | success | 50 % point (m/s) |",
            "|---|---|---|---|---|",
        ]
        for c in curves:
            k, n = sum(b.k for b in c.bins), sum(b.n for b in c.bins)
            p50 = f"{c.p50_mps:.2f}" if math.isfinite(c.p50_mps) else c.p50_note
            phase = f"{c.phase_lo:.2f}-{c.phase_hi:.2f}"
            lines.append(f"| {c.direction} | {phase} | {n} | {_pct(k, n)} | {p50} |")
        lines.append("")
    for name, bins in rates.items():
        lines += [f"Success against `{name}`:", "", "| range | success |", "|---|---|"]
        lines += [f"| {b.lo:.4g} - {b.hi:.4g} | {_pct(b.k, b.n)} |" for b in bins]
        lines.append("")
    cons = Counter(r["constraint"] for r in rows if r["outcome"] in ("fell", "infeasible"))
    if cons:
        top = ", ".join(f"{k or 'fall detected'} {v}" for k, v in cons.most_common(6))
        lines += [f"Failure constraints: {top}", ""]
    stages = Counter(r.get("fall_stage") for r in rows if r["outcome"] == "fell")
    if any(stages):
        order = (*FALL_STAGES, None)
        text = ", ".join(f"{k or 'not recorded'} {stages[k]}" for k in order if stages[k])
        lines += [f"Falls by stage (Drake): {text}", ""]
    versions = ", ".join(f"{k} {v}" for k, v in meta.get("versions", {}).items() if v)
    lines += [f"Versions: {versions}", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    return "\n".join(lines) + "\n"


def write_report(out: str | Path, report_dir: str | Path | None = None, **bins) -> list[Path]:
    """Read ``out``'s trials and write the figures and ``summary.md`` (to ``out/report``
    by default); returns the paths written."""
    rows, meta = read_trials(out)
    dest = Path(report_dir) if report_dir is not None else Path(out) / "report"
    dest.mkdir(parents=True, exist_ok=True)
    curve_kw = {k: v for k, v in bins.items() if k in ("dv_bins", "phase_bins")}
    curves = fragility_curves(rows, meta, **curve_kw)
    err_kw = {k: v for k, v in bins.items() if k == "error_bins"}
    rates = model_error_rates(rows, meta, **err_kw)
    figures = []
    if curves:
        caption = campaign_caption(meta, len(rows))
        figures += [plot_fragility(curves, dest / "fragility.png", caption)]
        figures += [plot_heatmap(curves, dest / "heatmap.png", caption)]
    me = plot_model_errors(rates, dest / "model_errors.png")
    if me is not None:
        figures.append(me)
    md = dest / "summary.md"
    write_text(md, summary_markdown(rows, meta, curves, rates, figures))
    return [*figures, md]
