"""Size estimates made before allocating, and the limits the command line enforces.

Each estimate is computed from the arguments alone, before any array is allocated, and
:func:`check_size` refuses a job above its limit with a one-line
:class:`~psp_opt.errors.SizeLimitError` naming the quantity, the estimate and the limit.
``--allow-large`` lifts the limits of a command (a large job then announces its size).

A job accepted as large also shows progress on stderr (:func:`progress_bar`, a tqdm bar):
the DP's stages when a policy is built, and the stages of the command otherwise
(:class:`StageProgress`). A job within the limits shows none, so its output is unchanged.

| quantity | estimate | limit |
|---|---|---|
| plan samples | ``n_steps * 2 s / dt`` (2 s: the longest step, at 0.05 m/s) | 1 000 000 |
| DP table entries | ``(stages + 1) * states`` | 10 000 000 |
| DP work | ``stages * states * controls`` (about 9 ns each) | 2 000 000 000 |
| NLP variables | ``8 n_steps - 3`` (the keyframe NLP) | 1 600 |
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence

from psp_opt.errors import SizeLimitError

MAX_PLAN_SAMPLES = 1_000_000
"""Largest estimated number of plan samples (a 25-step plan at 5 ms has about 3000)."""

SECONDS_PER_STEP_BOUND = 2.0
"""Upper bound of a planned step's duration (s): 1.97 s at the slowest speed, 0.05 m/s."""

MAX_DP_TABLE_ENTRIES = 10_000_000
"""Largest DP table, (stages + 1) x states entries (33 bytes each: 330 MB); Table I: 8940."""

MAX_DP_WORK = 2_000_000_000
"""Largest DP work, stages x states x controls (about 18 s here); Table I: 3.9e6."""

MAX_NLP_VARIABLES = 1600
"""Largest keyframe NLP (200 steps); 25 steps have 197 variables."""


def check_size(
    quantity: str,
    estimate: float,
    limit: float,
    allow_large: bool = False,
    announce: Callable[[str], None] | None = None,
) -> float:
    """Refuse ``estimate`` above ``limit`` unless ``allow_large``; return the estimate.

    A large job that is allowed is announced through ``announce`` (one line), if given.

    Raises:
        SizeLimitError: ``estimate > limit`` (or not finite) and not ``allow_large``.
    """
    try:
        est = float(estimate)
    except OverflowError:  # an integer beyond floats
        est = math.inf
    if not (math.isfinite(est) and est <= limit):
        if not allow_large:
            raise SizeLimitError(quantity, est, limit)
        if announce is not None:
            announce(f"large job: {quantity} {est:.3g} (limit {limit:.3g} lifted by --allow-large)")
    return est


def is_large(estimate: float, limit: float) -> bool:
    """Whether ``estimate`` exceeds ``limit`` (or is not finite): the test of :func:`check_size`."""
    try:
        est = float(estimate)
    except OverflowError:
        return True
    return not (math.isfinite(est) and est <= limit)


PROGRESS_INTERVAL_S = 0.5
"""Shortest time between two redraws of a progress bar on a terminal (s)."""

PROGRESS_LOG_INTERVAL_S = 30.0
"""Shortest time between two progress lines when stderr is not a terminal (a log file)."""

PROGRESS_DELAY_S = 1.0
"""A progress bar appears only once its job has run this long (s): a large job refused
for another reason within that time still prints one error line."""


class _NoBar:
    """The progress bar of a job within the limits: does nothing (tqdm is not imported)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass


def on_terminal() -> bool:
    """Whether standard error is a terminal (where a progress bar redraws in place)."""
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def show_progress(large: bool) -> bool:
    """Whether a command shows its stages' progress bar: on a terminal always (the bar
    appears only once the command has run :data:`PROGRESS_DELAY_S`, so quick commands print
    nothing), and into a log for a large job (``--allow-large``)."""
    return large or on_terminal()


def progress_bar(
    total: float, desc: str, enabled: bool, unit: str = "it", bar_format: str | None = None
):
    """A tqdm progress bar on stderr of ``total`` units, if ``enabled`` (a job accepted as
    large); otherwise a bar that prints nothing. On a terminal it redraws at most every
    :data:`PROGRESS_INTERVAL_S`; into a file or pipe at most every
    :data:`PROGRESS_LOG_INTERVAL_S`; on neither before :data:`PROGRESS_DELAY_S`.
    ``bar_format`` is tqdm's (None: its default)."""
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    tty = on_terminal()
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        mininterval=PROGRESS_INTERVAL_S if tty else PROGRESS_LOG_INTERVAL_S,
        delay=PROGRESS_DELAY_S,
        dynamic_ncols=tty,
        ascii=not tty,
        bar_format=bar_format,
    )


SIMULATED_TIME_FORMAT = (
    "{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]"
)
"""The line of a :class:`SimulatedTimeBar`."""


class SimulatedTimeBar:
    """A progress bar in simulated seconds on stderr (:func:`progress_bar`), the ``progress``
    of :func:`psp_opt.sim.simulate.simulate`: call it with ``(t_s, duration_s)`` (s); its
    total is the first call's ``duration_s``. :meth:`close` ends it; disabled, it prints
    nothing."""

    def __init__(self, desc: str = "simulate", enabled: bool = True) -> None:
        self.desc, self.enabled = desc, enabled
        self._bar = None

    def __call__(self, t_s: float, duration_s: float) -> None:
        if self._bar is None:
            self._total = float(duration_s)
            self._bar = progress_bar(
                self._total, self.desc, self.enabled, unit="s", bar_format=SIMULATED_TIME_FORMAT
            )
            self._bar.n = 0.0
        target = min(float(t_s), self._total)  # set, not summed: ends exactly at the total
        if target > self._bar.n:
            self._bar.n = target
            self._bar.update(0)  # redraws when tqdm's interval has passed

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> SimulatedTimeBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class StageProgress:
    """A progress bar over the named stages of a command (:func:`progress_bar`).

    ``start(name)`` completes the stage before (if any) and names the one that begins;
    leaving the ``with`` block normally completes the last one. Disabled, it prints nothing.
    """

    def __init__(self, stages: Sequence[str], desc: str, enabled: bool) -> None:
        self._bar = progress_bar(len(stages), desc, enabled, unit="stage")
        self._started = False

    def start(self, name: str) -> None:
        if self._started:
            self._bar.update(1)
        self._started = True
        self._bar.set_postfix_str(name)

    def __enter__(self) -> StageProgress:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None and self._started:
            self._bar.update(1)
        self._bar.close()


def plan_samples_estimate(n_steps: int, dt_s: float) -> float:
    """Upper estimate of the samples of an ``n_steps`` plan sampled every ``dt_s`` s."""
    if not dt_s > 0.0:
        return math.inf
    try:
        return float(n_steps) * SECONDS_PER_STEP_BOUND / dt_s
    except OverflowError:
        return math.inf


def nlp_variables_estimate(n_steps: int) -> int:
    """Variables of the keyframe NLP of ``n_steps`` steps (``KeyframeNlp.n_variables``)."""
    return 8 * int(n_steps) - 3


def grid_points(start: float, stop: float, step: float) -> float:
    """Points of the DP grid from ``start`` to ``stop`` every ``step`` (as
    :func:`psp_opt.control.dp_parameters` builds it; ``inf`` when astronomically many)."""
    with_step = abs(float(stop) - float(start)) / float(step) if step > 0 else math.inf
    return math.floor(with_step + 1e-9) + 2.0 if math.isfinite(with_step) else math.inf


def dp_estimates(params) -> dict[str, float]:
    """``{"table entries", "work"}`` of a DP of
    :class:`~psp_opt.control.dp_parameters.DPParameters` ``params``, without building grids."""
    stages = grid_points(params.stage_start_m, params.stage_stop_m, params.stage_step_m) - 1
    states = grid_points(params.state_min_mps, params.state_max_mps, params.state_step_mps)
    controls = float(params.control_resolution[0]) * float(params.control_resolution[1])
    return {"table entries": (stages + 1) * states, "work": stages * states * controls}


def dp_is_large(est: dict[str, float]) -> bool:
    """Whether either DP estimate (:func:`dp_estimates`) exceeds its limit."""
    return is_large(est["table entries"], MAX_DP_TABLE_ENTRIES) or is_large(
        est["work"], MAX_DP_WORK
    )


def check_dp_size(params, allow_large: bool = False, announce=None) -> dict[str, float]:
    """:func:`check_size` of both DP estimates (:func:`dp_estimates`)."""
    est = dp_estimates(params)
    check_size(
        "DP table entries", est["table entries"], MAX_DP_TABLE_ENTRIES, allow_large, announce
    )
    check_size(
        "DP work (stages x states x controls)", est["work"], MAX_DP_WORK, allow_large, announce
    )
    return est
