"""The one IPOPT solve of the optimisers: set parameters and initial values, solve, fall back.

Both :mod:`psp_opt.optim.keyframe_nlp` and :mod:`psp_opt.optim.collocation` solve a CasADi
``Opti`` problem that was built once, from a warm start, and inspect the last iterate when
IPOPT gives up.

**Ctrl-C.** CasADi turns a SIGINT that arrives during a solve into a failed solve (status
``NonIpopt_Exception_Thrown``), which a caller that falls back on the last iterate would
take for an ordinary failure and go on. Every IPOPT solve of the package (these, the
viability NLP and the recovery horizon) runs inside :func:`interruptible`, which raises
:class:`KeyboardInterrupt` after such a solve, so that Ctrl-C stops a command.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import casadi as ca


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Context manager around an IPOPT solve: a SIGINT (Ctrl-C) during it raises
    :class:`KeyboardInterrupt` once the solve has returned or raised (whatever CasADi made of
    it). In the main thread only (signal handlers live there); elsewhere it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hits: list[int] = []

    def on_sigint(signum, frame) -> None:
        hits.append(signum)
        raise KeyboardInterrupt  # what CasADi's interrupt check sees and turns into a failure

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    except RuntimeError:
        if hits:
            raise KeyboardInterrupt from None
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
    if hits:
        raise KeyboardInterrupt


@dataclass(frozen=True)
class IpoptRun:
    """What one :func:`solve_opti` returned.

    Attributes:
        value: evaluates any expression of the problem at the returned point.
        status: IPOPT's return status; success: it converged.
        iterations: IPOPT iterations (-1 if unknown).
        seconds: wall time of the solve (perf_counter) (s).
    """

    value: Callable
    status: str
    success: bool
    iterations: int
    seconds: float


def solve_opti(
    opti: ca.Opti,
    parameters: Iterable[tuple[ca.MX, object]],
    initial: Iterable[tuple[ca.MX, object]],
) -> IpoptRun:
    """Solve ``opti`` with the given parameter values, from the given initial values.

    ``parameters`` and ``initial`` are ``(symbol, value)`` pairs, set in their order.

    The constraint multipliers start at 0. If IPOPT raises (e.g. an infeasible problem) the
    last iterate (``opti.debug``) is returned with IPOPT's status.
    """
    for symbol, val in parameters:
        opti.set_value(symbol, val)
    for symbol, val in initial:
        opti.set_initial(symbol, val)
    opti.set_initial(opti.lam_g, 0)
    t0 = time.perf_counter()
    try:
        with interruptible():
            value = opti.solve_limited().value
    except RuntimeError:  # IPOPT gave up (e.g. infeasible): inspect the last iterate
        value = opti.debug.value
    seconds = time.perf_counter() - t0
    stats = opti.stats()
    return IpoptRun(
        value=value,
        status=str(stats.get("return_status", "unknown")),
        success=bool(stats.get("success", False)),
        iterations=int(stats.get("iter_count", -1)),
        seconds=seconds,
    )
