"""The recovery horizon's NLP: the chain of :mod:`psp_opt.control.stepping_chain` in CasADi.

One :class:`HorizonSolver` per horizon length N is built (CasADi Opti, IPOPT) and kept
(:func:`solver_for`); a problem's numbers enter as Opti parameters, so a solve is a warm start
of the same NLP.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.control.stepping_chain import MAX_STANCE_S, chain


def _mirror(opti, value):
    """The structure of ``value`` (dicts, sequences, arrays of numbers) as Opti parameters."""
    if isinstance(value, dict):
        return {k: _mirror(opti, v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_mirror(opti, v) for v in value]
    return opti.parameter()


def _assign(opti, sym, value) -> None:
    if isinstance(sym, dict):
        for k, v in sym.items():
            _assign(opti, v, value[k])
    elif isinstance(sym, list):
        for a, b in zip(sym, value, strict=True):
            _assign(opti, a, b)
    else:
        opti.set_value(sym, float(value))


class HorizonSolver:
    """The Opti problem of one horizon length, built once; numbers enter as parameters."""

    def __init__(self, n: int, template: dict):
        import casadi as ca

        self.n = n
        opti = ca.Opti()
        self.opti = opti
        self.T = opti.variable(n)
        self.U = opti.variable(n, 2)
        self.R = opti.variable(n, 2)
        self.prm = _mirror(opti, template)
        Ts = [self.T[j] for j in range(n)]
        Us = [[self.U[j, 0], self.U[j, 1]] for j in range(n)]
        Rs = [[self.R[j, 0], self.R[j, 1]] for j in range(n)]
        c, out, cost = chain(ca, Ts, Us, Rs, self.prm)
        for exprs in c.values():
            for x in exprs:
                opti.subject_to(x >= 0)
        opti.subject_to(out["energy"] == 0)
        opti.subject_to(out["behind"] >= 0)
        opti.subject_to(out["next_swing"] >= 0)
        t0 = self.prm["t0"]
        opti.subject_to(opti.bounded(t0, self.T[0], t0 + MAX_STANCE_S))
        for j in range(1, n):
            opti.subject_to(opti.bounded(0.05, self.T[j] - self.T[j - 1], MAX_STANCE_S))
        self.cost = cost
        opti.minimize(cost)
        opti.solver(
            "ipopt",
            {"expand": True, "print_time": False},
            {"print_level": 0, "sb": "yes", "max_iter": 600, "tol": 1e-8},
        )

    def solve(self, prm: dict, T0: np.ndarray, U0: np.ndarray):
        """IPOPT from switch times ``T0`` (N,) and footholds ``U0`` (N, 2) (pivot shifts from 0):
        ``(T, U, R, cost, status)``; a failed solve gives its last iterate and cost inf."""
        opti = self.opti
        _assign(opti, self.prm, prm)
        opti.set_initial(self.T, T0)
        opti.set_initial(self.U, U0)
        opti.set_initial(self.R, 0.0)
        opti.set_initial(opti.lam_g, 0.0)  # no duals carried over from an earlier solve
        from psp_opt.optim.ipopt import interruptible

        try:
            with interruptible(opti):
                sol = opti.solve()
            status, val, cv = "Solve_Succeeded", sol.value, float(sol.value(self.cost))
        except RuntimeError:
            status = str(opti.stats().get("return_status", "failed"))
            val, cv = opti.debug.value, math.inf
        return (
            np.atleast_1d(np.asarray(val(self.T), float)),
            np.asarray(val(self.U), float).reshape(self.n, 2),
            np.asarray(val(self.R), float).reshape(self.n, 2),
            cv,
            status,
        )


_SOLVERS: dict[int, HorizonSolver] = {}


def solver_for(n: int, template: dict) -> HorizonSolver:
    """The solver of horizon length ``n`` (built on first use from ``template``, a
    :func:`~psp_opt.control.stepping_chain.parameters` dict)."""
    if n not in _SOLVERS:
        _SOLVERS[n] = HorizonSolver(n, template)
    return _SOLVERS[n]
