"""The plain reference DP of Eq. (13), for the tests and ``bench_dp.py``.

An independent, slow implementation of :func:`psp_opt.control.dp.solve_dp_tables`: per stage
and grid state it evaluates every control directly, with the library's exact transition and
stage cost but none of its factorisation and index arithmetic.
"""

from __future__ import annotations

import time

import numpy as np

from psp_opt.control.dp import (
    DPParameters,
    DPTables,
    control_pairs,
    stage_cost,
    stage_transition,
    terminal_cost,
)


def solve_dp_reference(params: DPParameters) -> DPTables:
    """Plain reference DP: a loop over states per stage.

    For every stage and grid state it evaluates all controls directly: exact
    transition by :func:`stage_transition`, stage cost by :func:`stage_cost`
    (Gauss-Legendre along the trajectory, sigma from the manifold formula) and the
    cost-to-go by ``np.interp`` — the same rules as :func:`solve_dp_tables` without its
    factorisation and index arithmetic.
    """
    t0 = time.perf_counter()
    q = params.stage_grid()
    v = params.state_grid()
    n_stage = len(q) - 1
    w_c, tau_c = control_pairs(params)
    s_c = params.pivot(tau_c)
    eta = params.discount
    value = np.empty((n_stage + 1, len(v)))
    omega_tab = np.empty((n_stage, len(v)))
    tau_tab = np.empty((n_stage, len(v)))
    adm_tab = np.empty((n_stage, len(v)), dtype=bool)
    value[n_stage] = terminal_cost(params, v) / eta**n_stage
    for n in range(n_stage - 1, -1, -1):
        vn = value[n + 1]
        inf_ind = (~np.isfinite(vn)).astype(float)
        vn_f = np.where(np.isfinite(vn), vn, 0.0)
        for i, v0 in enumerate(v):
            v1, ok = stage_transition(q[n], q[n + 1], v0, w_c, s_c)
            inside = ok & (v1 >= v[0]) & (v1 <= v[-1])
            v1c = np.clip(np.where(inside, v1, v[0]), v[0], v[-1])
            cost = stage_cost(params, q[n], q[n + 1], v0, w_c, tau_c)
            cont = np.interp(v1c, v, vn_f)
            hits_inf = np.interp(v1c, v, inf_ind) > 0.0
            total = np.where(inside & ~hits_inf, cost + eta * cont, np.inf)
            k = int(np.argmin(total))
            value[n, i] = total[k]
            adm = bool(np.isfinite(total[k]))
            adm_tab[n, i] = adm
            omega_tab[n, i] = w_c[k] if adm else params.omega_ref
            tau_tab[n, i] = tau_c[k] if adm else params.tau_ref
    return DPTables(q, v, value, omega_tab, tau_tab, adm_tab, time.perf_counter() - t0)
