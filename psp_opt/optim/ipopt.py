"""The one IPOPT solve of the optimisers: set parameters and initial values, solve, fall back.

Both :mod:`psp_opt.optim.keyframe_nlp` and :mod:`psp_opt.optim.collocation` solve a CasADi
``Opti`` problem that was built once, from a warm start, and inspect the last iterate when
IPOPT gives up.

**Ctrl-C.** CasADi turns a SIGINT that arrives during a solve into a failed solve (status
:data:`INTERRUPTED_STATUS`), which a caller that falls back on the last iterate would take
for an ordinary failure and go on. Every IPOPT solve of the package (these, the
viability NLP and the recovery horizon) runs inside :func:`interruptible`, which raises
:class:`KeyboardInterrupt` after such a solve, so that Ctrl-C stops a command.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import casadi as ca

INTERRUPTED_STATUS = "NonIpopt_Exception_Thrown"
"""IPOPT's return status after CasADi stopped a solve on Ctrl-C: CasADi takes the SIGINT
itself during a solve (Python's handler does not run) and ends it by an exception of its own
(``KeyboardInterruptException``). The package's problems call back no Python code, so no
other exception ends their solves."""


@contextlib.contextmanager
def interruptible(opti: ca.Opti) -> Iterator[None]:
    """Context manager around a solve of ``opti``: when CasADi stopped it on Ctrl-C
    (:data:`INTERRUPTED_STATUS`), raise :class:`KeyboardInterrupt` once it has returned or
    raised, instead of letting the caller take it for an ordinary failure."""
    try:
        yield
    except RuntimeError:
        if _interrupted(opti):
            raise KeyboardInterrupt from None
        raise
    if _interrupted(opti):
        raise KeyboardInterrupt


def _interrupted(opti: ca.Opti) -> bool:
    try:
        return opti.stats().get("return_status") == INTERRUPTED_STATUS
    except RuntimeError:  # no solve has run
        return False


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
        with interruptible(opti):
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
