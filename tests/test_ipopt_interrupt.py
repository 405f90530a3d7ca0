"""Ctrl-C during an IPOPT solve stops the command (psp_opt.optim.ipopt.interruptible).

CasADi turns a SIGINT that arrives during a solve into a failed solve; without
:func:`interruptible` the callers would take it for an ordinary failure and go on (the
recovery horizon retries, the viability search tries its next start). A real SIGINT is sent
to this process while a long solve runs.
"""

from __future__ import annotations

import os
import signal
import threading

import casadi as ca
import pytest

from psp_opt.optim.ipopt import interruptible, solve_opti


def _slow_problem() -> tuple[ca.Opti, ca.MX]:
    """An NLP that IPOPT works on for many seconds (a tolerance it cannot reach)."""
    opti = ca.Opti()
    x = opti.variable(3000)
    opti.minimize(ca.sum1(ca.cos(3 * x)) + 100 * ca.sumsqr(x[1:] - x[:-1] ** 2))
    opti.subject_to(x >= -10)
    opts = {"print_level": 0, "max_iter": 100000, "tol": 1e-30, "acceptable_iter": 0}
    opti.solver("ipopt", {"print_time": False}, opts)
    return opti, x


def _sigint_after(seconds: float) -> threading.Timer:
    timer = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    return timer


def test_without_the_guard_casadi_swallows_ctrl_c():
    """The behaviour the guard exists for: the solve only fails, no KeyboardInterrupt (CasADi
    takes the signal without running Python's handler)."""
    opti, x = _slow_problem()
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = _sigint_after(0.5)
    try:
        with pytest.raises(RuntimeError):
            opti.solve()
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert opti.stats()["return_status"] == "NonIpopt_Exception_Thrown"


def test_ctrl_c_during_solve_opti_raises_keyboard_interrupt():
    opti, x = _slow_problem()
    timer = _sigint_after(0.5)
    try:  # unguarded, solve_opti would return the failed solve's last iterate instead
        with pytest.raises(KeyboardInterrupt):
            solve_opti(opti, [], [(x, 0.0)])  # from 0, as above: many seconds of IPOPT
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_solve_without_ctrl_c_is_unchanged():
    """No SIGINT: the guard returns the solve's own result and restores the handler."""
    opti = ca.Opti()
    y = opti.variable()
    opti.minimize((y - 2.0) ** 2)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0})
    with interruptible(opti):
        sol = opti.solve()
    assert abs(float(sol.value(y)) - 2.0) < 1e-8
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
