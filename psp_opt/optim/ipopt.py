"""The one IPOPT solve of the optimisers: set parameters and initial values, solve, fall back.

Both :mod:`psp_opt.optim.keyframe_nlp` and :mod:`psp_opt.optim.collocation` solve a CasADi
``Opti`` problem that was built once, from a warm start, and inspect the last iterate when
IPOPT gives up.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import casadi as ca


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
