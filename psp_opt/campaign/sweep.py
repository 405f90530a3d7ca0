"""Run a campaign on Dask: one task per trial, results streamed into Parquet, resumable.

:func:`run_campaign` draws every trial not yet in ``out`` (:mod:`psp_opt.campaign.trials`),
submits each as one task (:func:`psp_opt.campaign.runner.run_trial`) to a Dask cluster
(:mod:`psp_opt.campaign.cluster`), writes the finished rows in batches
(:class:`~psp_opt.campaign.results.ResultStore`) while a progress bar (tqdm) counts them,
and gathers ``out/trials.parquet`` at the end. A trial that raises is an ``error`` row; a
task lost with its worker is one too. Neither stops the campaign.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from psp_opt.campaign.config import CampaignConfig
from psp_opt.campaign.results import ResultStore
from psp_opt.campaign.runner import TrialResult, run_trial
from psp_opt.campaign.trials import draw_trials
from psp_opt.errors import InvalidParameterError, PspError

FLUSH_ROWS = 20
"""A batch of finished rows is written when it holds this many ..."""
FLUSH_S = 5.0
"""... or this many seconds after the previous batch (s)."""
WAIT_FOR_WORKERS_S = 60.0
"""How long a remote scheduler may take to offer its first worker (s)."""


@dataclass(frozen=True)
class CampaignRun:
    """What one invocation did.

    Attributes:
        path: the ``trials.parquet`` written.
        total: trials in the campaign.
        skipped: trials already in the directory.
        ran: trials run now.
        outcomes: ``outcome -> count`` over every row in the file.
        wall_s: wall time of the trials' execution, from the first submission (s).
        workers: Dask workers when the trials were submitted.
    """

    path: Path
    total: int
    skipped: int
    ran: int
    outcomes: tuple[tuple[str, int], ...]
    wall_s: float
    workers: int

    @property
    def trials_per_minute(self) -> float:
        """Throughput of this invocation (trials / min)."""
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else float("nan")


def _lost(spec, exc: BaseException) -> dict:
    """The row of a task whose worker was lost or whose result could not come back."""
    return TrialResult(spec, "error", message=f"task failed: {type(exc).__name__}: {exc}").row()


def run_on_client(
    client,
    config: CampaignConfig,
    out: str | Path,
    *,
    limit: int | None = None,
    progress: bool = True,
) -> CampaignRun:
    """Run the trials of ``config`` missing from ``out`` on a ``distributed.Client``.

    Args:
        client: the Dask client.
        config: the campaign.
        out: results directory (created).
        limit: run at most this many of the missing trials now (the rest stays for a
            later run), or None for all.
        progress: show a tqdm progress bar on stderr.
    """
    from distributed import as_completed
    from tqdm import tqdm

    if limit is not None and limit < 0:
        raise InvalidParameterError(f"limit must be >= 0, got {limit}")
    store = ResultStore(out, config)
    done = {int(r["trial"]) for r in store.existing_rows()}
    todo = draw_trials(config, skip=done)
    if limit is not None:
        todo = todo[:limit]
    n_workers = len(client.scheduler_info().get("workers", {}))
    tag = hashlib.sha1(json.dumps(config.campaign_key(), sort_keys=True).encode()).hexdigest()
    t0 = time.perf_counter()
    futures = {
        client.submit(run_trial, spec, key=f"psp-trial-{tag[:12]}-{spec.trial}", pure=False): spec
        for spec in todo
    }
    batch: list[dict] = []
    last = time.monotonic()
    bar = tqdm(total=len(todo), unit="trial", disable=not progress, desc="psp sweep")
    try:
        for fut in as_completed(futures):
            spec = futures[fut]
            try:
                batch.append(fut.result().row())
            except Exception as exc:  # noqa: BLE001 - a lost task is a row, not an abort
                batch.append(_lost(spec, exc))
            fut.release()
            bar.update(1)
            if len(batch) >= FLUSH_ROWS or time.monotonic() - last >= FLUSH_S:
                store.append(batch)
                batch, last = [], time.monotonic()
    finally:
        store.append(batch)
        bar.close()
    wall = time.perf_counter() - t0
    path = store.gather()
    rows = store.existing_rows()
    counts = Counter(r["outcome"] for r in rows)
    return CampaignRun(
        path,
        config.trials,
        len(done & set(range(config.trials))),
        len(todo),
        tuple(sorted(counts.items())),
        wall,
        n_workers,
    )


def run_campaign(
    config: CampaignConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    limit: int | None = None,
    progress: bool = True,
) -> CampaignRun:
    """Run a campaign on a new LocalCluster of ``workers`` processes (default: the cores)
    or on the scheduler at ``scheduler``; see :func:`run_on_client`."""
    from psp_opt.campaign.cluster import dask_client

    if scheduler is not None and workers is not None:
        raise InvalidParameterError(
            "--workers sets the size of the local cluster; with --scheduler the "
            "cluster's own workers run the trials"
        )
    store = ResultStore(out, config)
    done = {int(r["trial"]) for r in store.existing_rows()}  # refuses another campaign
    if limit == 0 or done >= set(range(config.trials)):
        return _nothing_to_do(store, config, done)
    with dask_client(workers, scheduler) as client:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=WAIT_FOR_WORKERS_S)
            except TimeoutError as exc:
                raise PspError(
                    f"the Dask scheduler {scheduler!r} has no workers after "
                    f"{WAIT_FOR_WORKERS_S:.0f} s"
                ) from exc
        return run_on_client(client, config, out, limit=limit, progress=progress)


def _nothing_to_do(store: ResultStore, config: CampaignConfig, done: set[int]) -> CampaignRun:
    """Every trial is in the directory: gather it, start no cluster."""
    path = store.gather()
    counts = Counter(r["outcome"] for r in store.existing_rows())
    n = len(done & set(range(config.trials)))
    return CampaignRun(path, config.trials, n, 0, tuple(sorted(counts.items())), 0.0, 0)


def without_wall_times(rows: list[dict]) -> list[dict]:
    """Rows without ``wall_s`` and with NaN as None, for comparing two runs of a campaign."""

    def same(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    return [{k: same(v) for k, v in r.items() if k != "wall_s"} for r in rows]
