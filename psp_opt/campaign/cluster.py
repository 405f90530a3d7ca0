"""The Dask cluster a campaign runs on: a private LocalCluster or an existing scheduler.

* Without a scheduler address :func:`dask_client` starts a ``distributed.LocalCluster`` of
  ``workers`` single-threaded worker processes (default: the number of cores) whose
  scheduler and workers listen on 127.0.0.1 only (the scheduler's HTTP routes too, on a
  free port). It is closed on exit.
* With an address (``tcp://host:port`` or ``tls://host:port``) it connects to that
  scheduler (e.g. one started with ``dask scheduler`` and ``dask worker`` on other
  machines) and leaves the cluster running on exit.

Security: both use ``distributed.security.Security()``, i.e. Dask's own configuration
(``distributed.comm.tls.*``, ``distributed.comm.require-encryption``; see the Dask
documentation on TLS). When that configuration requires encryption the LocalCluster uses
the ``tls://`` protocol with it. A campaign never listens on a public interface by itself.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from psp_opt.errors import InvalidParameterError, PspError

LOCAL_HOST = "127.0.0.1"
CONNECT_TIMEOUT_S = 20.0
"""How long to wait for a remote scheduler (s)."""


def require_dask():
    """Import ``distributed``; a :class:`PspError` naming the ``sweep`` extra if absent."""
    try:
        import distributed
    except ImportError as exc:  # pragma: no cover - the test environment has the extra
        raise PspError("psp sweep needs Dask and pyarrow: pip install -e '.[sweep]'") from exc
    return distributed


def dask_security():
    """Dask's security settings from its configuration (TLS certificates, encryption)."""
    from distributed.security import Security

    return Security()


def default_workers() -> int:
    """Number of worker processes of the LocalCluster by default (the cores available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def local_cluster(workers: int | None = None) -> Iterator[object]:
    """A ``LocalCluster`` of ``workers`` processes on 127.0.0.1 (closed on exit)."""
    distributed = require_dask()
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise InvalidParameterError(f"workers must be >= 1, got {workers!r}")
    security = dask_security()
    cluster = distributed.LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host=LOCAL_HOST,
        protocol="tls://" if security.require_encryption else "tcp://",
        security=security,
        dashboard_address=f"{LOCAL_HOST}:0",  # the scheduler's HTTP routes: any free port
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    try:
        yield cluster
    finally:
        cluster.close()


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[object]:
    """A ``distributed.Client`` on a new LocalCluster or on ``scheduler`` (see module doc).

    Raises:
        InvalidParameterError: both ``workers`` and ``scheduler`` given, or workers < 1.
        PspError: the scheduler cannot be reached.
    """
    distributed = require_dask()
    if scheduler is not None:
        if workers is not None:
            raise InvalidParameterError(
                "--workers sets the size of the local cluster; with --scheduler the "
                "cluster's own workers run the trials"
            )
        try:
            client = distributed.Client(
                scheduler, security=dask_security(), timeout=CONNECT_TIMEOUT_S
            )
        except (OSError, TimeoutError, ValueError) as exc:
            raise PspError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    with local_cluster(workers) as cluster:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
