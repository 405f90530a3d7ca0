"""Dynamic-programming recovery controller of paper Section IV-A (Eq. 13).

One horizontal axis ``q`` (sagittal ``x`` or lateral ``y``) of the pendulum with a
flywheel, with the controls ``(omega, tau)`` held constant over each *stage*::

    q'' = w^2 (q - q_f) - k w^2 / (m g) tau        k = +1 sagittal (tau = tau_y)
                                                   k = -1 lateral  (tau = tau_x)

(sign conventions of :mod:`psp_opt.model.pendulum`, flat CoM surface, ``tau_z = 0``).

Discretisation
--------------
* **Stages** are CoM positions ``q_0 .. q_N`` (m), strictly monotone in the
  direction of travel (the paper's phase progression ``zeta``). Stage ``n`` runs
  from ``q_n`` to ``q_{n+1}``; its length ``|q_{n+1} - q_n|`` is ``d zeta``.
* **States** are CoM *speeds along the direction of travel* ``v = d q' > 0``
  (m/s), ``d = sign(q_N - q_0)``, on a uniform grid ``v_min .. v_max``.
* **Controls** are the tensor grid of ``omega`` (1/s) and ``tau`` (N m) values,
  ``control_resolution = (n_omega, n_tau)`` points spanning the ranges.

Stage transitions are exact (no integration). With ``(w, tau)`` constant the pivot
moves to ``s = q_f + k tau / (m g)`` and ``q'' = w^2 (q - s)``, whose orbital energy
about ``s`` is conserved::

    v1^2 = v0^2 + w^2 ((q1 - s)^2 - (q0 - s)^2).

``v^2(q)`` is a parabola in ``q`` with its minimum at ``q = s``; a control for which
``v^2`` reaches zero anywhere on ``[q0, q1]`` turns the CoM back inside the stage and
is **inadmissible** there (its cost is ``+inf``; NaN never reaches ``argmin``).

Cost-to-go between grid points: the next speed ``v1`` generally falls between two
grid speeds; the cost-to-go there is the **linear interpolation in v** of the two
neighbouring grid values. A next speed outside ``[v_min, v_max]`` is
**inadmissible** (no extrapolation, no penalty term), as is one whose
interpolation involves an infinite neighbour value.

Stage cost (Eq. 13)::

    L_n = int_{stage n} [beta sigma^2 + Gamma1 tau^2 + Gamma2 (omega - omega_ref)^2] d zeta

with ``sigma`` the manifold of the *planned* orbit (foot, ``omega_ref`` and apex
velocity for the sagittal axis, Eq. 12; foot, ``omega_ref`` and apex offset for the
lateral axis, :func:`psp_opt.model.lateral_sigma`), evaluated along the exact stage
trajectory. Both manifolds are ``sigma = c (v^2 - w_ref^2 (q - q_f)^2 - E0)`` and
``v^2`` is quadratic in ``q`` along a stage, so ``sigma^2`` is a quartic in ``q``: the
default 3-point Gauss-Legendre rule integrates it **exactly** (degree 5).

Terminal cost ``alpha (v_N - v_des)^2`` with ``v_des`` the nominal speed at the last
stage ``q_N`` (the step transition). Total cost
``J = V_N + sum_n eta^n L_n`` (terminal undiscounted, as printed in Eq. 13). The
tables store the cost-to-go ``C_n = L_n + eta C_{n+1}``, ``C_N = eta^{-N} V_N``, whose
minimiser is the minimiser of the remaining part of ``J`` from stage ``n``.

Choices the paper leaves open (documented defaults of :class:`DPParameters`):
mass 1 kg for the Table I reproduction (the flywheel's effect on the motion is the
pivot shift ``tau / (m g)``, so it scales with ``1/m``; see :func:`scaled_to_robot`),
discount ``eta = 1`` (a finite horizon needs none), boundary-layer width
``epsilon = 2e-4 m^4/s^2``: half the sigma width of one 0.01 m/s state cell at the apex
speed (``c 2 v_apex dv = 4.4e-4``), i.e. what the state grid resolves, and 17 % of the
Table I disturbance ``sigma(1.1, 0.7) = 1.18e-3``. With Table I's weights the optimum
leaves ``|sigma|`` of order 1e-4 at the transition (driving it further costs more
``Gamma1 tau^2`` than ``beta sigma^2`` saves), so a much smaller epsilon would call
optimal trajectories "not recovered".
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from psp_opt.control.dp_parameters import (
    Axis,
    DPParameters,
    scaled_to_robot,
    table_one_parameters,
)

__all__ = [
    "Axis",
    "DPParameters",
    "DPTables",
    "gauss_legendre",
    "scaled_to_robot",
    "solve_dp_tables",
    "control_pairs",
    "stage_cost",
    "stage_transition",
    "table_one_parameters",
    "terminal_cost",
]

_BIG = 1e250
"""Stand-in for +inf inside the vectorised interpolation (see solve_dp_tables)."""
_INADMISSIBLE = 1e200
"""Totals at or above this count as inadmissible."""
_BLOCK_ELEMENTS = 32768
"""Size of the (states x controls) work block of the vectorised DP (cache-sized)."""


# --- exact stage transition and stage cost --------------------------------------------------
def stage_transition(q0, q1, speed0, omega, pivot):
    """Exact speed at the end of a stage with constant (omega, pivot); broadcasts.

    Args:
        q0, q1: stage start and end positions (m).
        speed0: speed along the direction of travel at q0 (m/s), > 0.
        omega: phase-space slope (1/s).
        pivot: shifted pivot ``q_f + k tau/(m g)`` (m).

    Returns:
        ``(speed1, admissible)``: end speed (m/s; NaN where inadmissible) and a boolean
        array, False where ``q'^2`` reaches zero anywhere on ``[q0, q1]`` (the CoM turns
        back inside the stage).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    s = np.asarray(pivot, dtype=float)
    w2 = np.asarray(omega, dtype=float) ** 2
    v02 = np.asarray(speed0, dtype=float) ** 2
    lo = np.minimum(q0, q1)
    hi = np.maximum(q0, q1)
    qmin = np.clip(s, lo, hi)
    vmin2 = v02 + w2 * ((qmin - s) ** 2 - (q0 - s) ** 2)
    v12 = v02 + w2 * ((q1 - s) ** 2 - (q0 - s) ** 2)
    ok = (vmin2 > 0.0) & (v12 > 0.0)
    with np.errstate(invalid="ignore"):
        v1 = np.where(ok, np.sqrt(np.where(ok, v12, 1.0)), np.nan)
    return v1, ok


def gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes on [0, 1] and weights summing to 1 of the ``points``-point Gauss-Legendre rule."""
    x, w = np.polynomial.legendre.leggauss(int(points))
    return 0.5 * (x + 1.0), 0.5 * w


def stage_cost(params: DPParameters, q0, q1, speed0, omega, tau):
    """Stage cost L_n of Eq. (13) along the exact stage trajectory; broadcasts.

    Gauss-Legendre with ``params.quadrature_points`` nodes in ``zeta`` over
    ``[q0, q1]`` (exact for 3 or more points). Inadmissible stages give ``+inf``.
    Units: cost units (the weights absorb them).
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    tau = np.asarray(tau, dtype=float)
    omega = np.asarray(omega, dtype=float)
    s = params.pivot(tau)
    _, ok = stage_transition(q0, q1, speed0, omega, s)
    nodes, weights = gauss_legendre(params.quadrature_points)
    v02 = np.asarray(speed0, dtype=float) ** 2
    acc = 0.0
    for t, wt in zip(nodes, weights, strict=True):
        qk = q0 + t * (q1 - q0)
        vk2 = v02 + omega**2 * ((qk - s) ** 2 - (q0 - s) ** 2)
        with np.errstate(invalid="ignore"):
            sig = params.sigma(qk, np.sqrt(np.maximum(vk2, 0.0)))
        acc = acc + wt * sig**2
    h = np.abs(q1 - q0)
    cost = h * (
        params.beta * acc + params.gamma1 * tau**2 + params.gamma2 * (omega - params.omega_ref) ** 2
    )
    return np.where(ok, cost, np.inf)


def terminal_cost(params: DPParameters, speed_final):
    """V_N = alpha (v_N - v_des)^2 (cost units); broadcasts."""
    return (
        params.alpha * (np.asarray(speed_final, dtype=float) - params.desired_terminal_speed) ** 2
    )


# --- the DP ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DPTables:
    """Raw DP result on the grid.

    Attributes:
        stages_m: (N+1,) stage positions q_n (m).
        states_mps: (S,) speed grid (m/s).
        value: (N+1, S) cost-to-go C_n (cost units); ``inf`` where no admissible
            control sequence exists.
        omega: (N, S) optimal omega (1/s) per stage and grid state.
        tau: (N, S) optimal tau (N m).
        admissible: (N, S) False where no admissible control exists (then omega/tau
            hold the reference controls).
        build_seconds: wall time of the solve (s).
    """

    stages_m: np.ndarray
    states_mps: np.ndarray
    value: np.ndarray
    omega: np.ndarray
    tau: np.ndarray
    admissible: np.ndarray
    build_seconds: float


def control_pairs(params: DPParameters) -> tuple[np.ndarray, np.ndarray]:
    w_axis, t_axis = params.control_grid()
    w, t = np.meshgrid(w_axis, t_axis, indexing="ij")
    return w.ravel(), t.ravel()


class _Work:
    """Work arrays (block, C) of the vectorised DP, reused across stages."""

    def __init__(self, block: int, n_ctrl: int) -> None:
        self.block = block
        self.nxt = np.empty((block, n_ctrl))
        self.frac = np.empty_like(self.nxt)
        self.idx = np.empty(self.nxt.shape, dtype=np.intp)
        self.lo = np.empty_like(self.nxt)
        self.tot = np.empty_like(self.nxt)


def _best_controls(v2, padded, dnext, b_c, e_c, inner, dmin, inv_dv, v_lo, work: _Work):
    """Per grid state: the index of the cheapest control and its total (one stage).

    ``total = interp(padded cost-to-go at the next speed) + b_c v^2 + e_c``, with the
    controls that turn the CoM back inside the stage set to ``inf``.
    """
    n_state = v2.size
    best = np.empty(n_state, dtype=np.intp)
    best_val = np.empty(n_state)
    block = work.block
    nxt_w, frac_w, idx_w, lo_w, tot_w = work.nxt, work.frac, work.idx, work.lo, work.tot
    for r0 in range(0, n_state, block):
        r1 = min(r0 + block, n_state)
        m = r1 - r0
        nxt, frac, idx = nxt_w[:m], frac_w[:m], idx_w[:m]
        lo_v, total = lo_w[:m], tot_w[:m]
        v2b = v2[r0:r1, None]
        np.add(v2b, dnext[None, :], out=nxt)  # next squared speed
        np.maximum(nxt, 0.0, out=nxt)
        np.sqrt(nxt, out=nxt)
        nxt *= inv_dv
        nxt += 1.0 - v_lo * inv_dv  # padded fractional index
        np.clip(nxt, 0.0, n_state + 1.0, out=nxt)
        idx[...] = nxt  # truncation = floor (nxt >= 0)
        np.minimum(idx, n_state, out=idx)
        np.subtract(nxt, idx, out=frac)
        np.take(padded, idx, out=lo_v)
        idx += 1
        np.take(padded, idx, out=total)
        total -= lo_v
        total *= frac
        total += lo_v
        np.multiply(b_c[None, :], v2b, out=nxt)
        total += nxt
        total += e_c[None, :]
        if inner.size:
            turns = v2b + dmin[None, :] <= 0.0
            sub = total[:, inner]
            sub[turns] = np.inf
            total[:, inner] = sub
        bb = np.argmin(total, axis=1)
        best[r0:r1] = bb
        best_val[r0:r1] = total[np.arange(m), bb]
    return best, best_val


def solve_dp_tables(params: DPParameters, progress=None) -> DPTables:
    """Backward DP of Eq. (13), vectorised over (states x controls) per stage.

    ``progress``, if given, is called with no argument after each of the stages
    (``len(params.stage_grid()) - 1`` calls; :func:`psp_opt.control.policy.build_policy`
    shows them as a progress bar for a large DP).

    Uses the factorisation of the module docstring: per stage, the next squared speed
    is ``v^2 + D_c``, the admissibility test is ``v^2 + Dmin_c > 0`` and the
    Gauss-Legendre stage cost is ``a v^4 + b_c v^2 + e_c``, with the control-only
    arrays ``D, Dmin, b, e`` computed once per stage; the cost-to-go is interpolated by
    index arithmetic on the uniform speed grid. Cost: O(N S C) with C = n_omega n_tau.
    """
    t0 = time.perf_counter()
    q = params.stage_grid()
    v = params.state_grid()
    n_stage = len(q) - 1
    n_state = len(v)
    w_c, tau_c = control_pairs(params)
    s_c = params.pivot(tau_c)
    w2_c = w_c**2
    ctrl_cost = params.gamma1 * tau_c**2 + params.gamma2 * (w_c - params.omega_ref) ** 2
    nodes, weights = gauss_legendre(params.quadrature_points)
    scale2 = params.manifold_scale**2
    wref2 = params.omega_ref**2
    e0 = params.manifold_energy
    v2 = v**2
    v4 = v2**2
    v_lo = float(v[0])
    inv_dv = 1.0 / float(v[1] - v[0]) if n_state > 1 else 0.0
    eta = params.discount

    value = np.empty((n_stage + 1, n_state))
    omega_tab = np.empty((n_stage, n_state))
    tau_tab = np.empty((n_stage, n_state))
    adm_tab = np.empty((n_stage, n_state), dtype=bool)
    value[n_stage] = terminal_cost(params, v) / eta**n_stage
    # work arrays (block, C), reused across stages; state blocks keep them cache-sized
    n_ctrl = len(w_c)
    block = int(max(1, min(n_state, _BLOCK_ELEMENTS // n_ctrl)))
    work = _Work(block, n_ctrl)
    padded = np.empty(n_state + 2)
    for n in range(n_stage - 1, -1, -1):
        q0, q1 = q[n], q[n + 1]
        h = abs(q1 - q0)
        d0 = (q0 - s_c) ** 2
        dnext = w2_c * ((q1 - s_c) ** 2 - d0)  # (C,)
        qk = q0 + nodes[:, None] * (q1 - q0)  # (K, 1)
        a_k = w2_c * ((qk - s_c) ** 2 - d0) - wref2 * (qk - params.foot_m) ** 2 - e0  # (K, C)
        p1 = weights @ a_k
        p2 = weights @ (a_k**2)
        b_c = (2.0 * h * params.beta * scale2) * p1  # coefficient of v^2
        e_c = h * (params.beta * scale2 * p2 + ctrl_cost)  # control-only part
        a_s = h * params.beta * scale2 * v4  # (S,) state-only part, added after argmin
        # turnaround inside the stage: only controls whose pivot lies strictly inside it
        inner = np.flatnonzero((s_c > min(q0, q1)) & (s_c < max(q0, q1)))
        dmin = -w2_c[inner] * d0[inner]

        # cost-to-go of stage n+1, scaled by eta, padded with _BIG outside the grid and
        # where infinite: any positive interpolation weight on such a slot marks the
        # control inadmissible (total >= _INADMISSIBLE).
        vn = value[n + 1]
        padded[0] = padded[-1] = _BIG
        padded[1:-1] = np.where(np.isfinite(vn), eta * vn, _BIG)

        best, best_val = _best_controls(
            v2, padded, dnext, b_c, e_c, inner, dmin, inv_dv, v_lo, work
        )
        adm = best_val < _INADMISSIBLE
        value[n] = np.where(adm, best_val + a_s, np.inf)
        omega_tab[n] = np.where(adm, w_c[best], params.omega_ref)
        tau_tab[n] = np.where(adm, tau_c[best], params.tau_ref)
        adm_tab[n] = adm
        if progress is not None:
            progress()
    return DPTables(q, v, value, omega_tab, tau_tab, adm_tab, time.perf_counter() - t0)
