"""Numerical step transitions and lateral foot placement, as in the paper and its MATLAB demo.

A reimplementation, for comparison with the closed forms of
:mod:`psp_opt.planning.transition` and :mod:`psp_opt.planning.lateral`, of what the
official demo (YeZhao/phase-space-planner-locomotion, ``one_step_integration_multi.m``,
``find_speed_match_xz_func.m``, ``NR_searching_method_multi_test.m``) does:

1. **Sagittal transition.** Integrate the current orbit forward from its start state
   until the CoM reaches the next foot, and the next orbit backward in time from its
   apex until the CoM reaches the current foot, both with the demo's explicit scheme
   at ``dt = 0.1 ms``::

       a = w^2 (x_{n-1} - x_f);  v_n = v_{n-1} + a h;  x_n = x_{n-1} + v_n h + a h^2 / 2

   (``h = dt`` forward, ``-dt`` backward). Fit degree-5 polynomials of ``x'(x)`` to both
   sampled orbits over their overlapping ``x`` range and take the first root of their
   difference in that range. The transition velocity is the backward fit at the root,
   the transition time comes from the forward samples, and the time left to the next
   apex from the backward samples. The paper fits NURBS; the demo fits polynomials
   (it fits ``x(t)`` first and then ``x'(x)`` through those fits; here ``x'(x)`` is
   fitted to the Euler samples directly, with the abscissa scaled to [-1, 1]).
2. **Lateral foot.** Run the current step's lateral pendulum forward alongside (sample
   taken at the first time step at or after the transition, as the demo does), then
   search the next lateral foot ``l_f``: simulate ``l'' = w'^2 (l - l_f)`` from the
   transition state for the number of 0.1 ms steps that the backward orbit took from
   the apex to the transition, and update ``l_f`` by the demo's secant rule (first
   slope guess ``-0.001``, then secants) until ``|l'| < 5e-3 m/s`` at the apex, at most
   20 iterations, ``l_f`` clamped to ``+-0.4 m`` of the path centre line (the demo
   clamps the absolute ``y``; its path runs along ``y = 0``). First guess: ``+-0.15 m``
   on the side of the stance foot, as in the demo.

Sagittal coordinates are along the heading of the two steps, which must agree: the
method is one-dimensional and does not apply to a heading change. A stopping next step
(orbital energy 0) has no apex; its orbit is integrated backward from 1 mm short of the
foot on the converging branch, and no lateral search is made (the apex time is
infinite). A turnaround (energy < 0) is integrated backward from its turning point.

Two implementations of the same recurrence are given: ``method="loop"`` steps it in
Python, one sample at a time, like the demo's MATLAB loops; ``method="vectorised"``
evaluates the identical linear recurrence in closed matrix-power form with NumPy
(``z_n = M^n z_0``), which equals the loop to rounding and shows the cost of the
method without the interpreter's per-step overhead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.plan import Plan
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.lateral import lateral_foot
from psp_opt.planning.transition import NextOrbit, find_transition, time_to_apex

DT_S = 1e-4
"""Integration step of the demo (s)."""
POLY_DEGREE = 5
"""Degree of the ``x'(x)`` fits (the demo's ``pol_degree``)."""
LATERAL_TOL_MPS = 5e-3
"""Lateral velocity at the next apex that ends the foot search (m/s)."""
LATERAL_MAX_ITER = 20
"""Iteration cap of the lateral foot search."""
LATERAL_CLAMP_M = 0.4
"""Bound on the lateral foot offset from the path centre line (m)."""
LATERAL_FIRST_GUESS_M = 0.15
"""First lateral foot guess, on the stance side of the centre line (m)."""
LATERAL_FIRST_SLOPE = -0.001
"""The demo's first guess of d l'(apex) / d l_f (1/s)."""
STOP_START_M = 1e-3
"""Distance short of the foot where a stopping orbit's backward integration starts (m)."""
MAX_TIME_S = 5.0
"""Integration horizon cap (s)."""


@dataclass(frozen=True)
class TransitionCase:
    """Inputs of one step transition, rebuilt from a plan.

    Attributes:
        step: index of the current step k (the transition is onto step k + 1).
        arc: the current step's single-support arc (local time 0 at its start state).
        nxt: the next step's orbit.
        heading_rad: the current step's heading (rad).
        next_stance: ``"left"`` or ``"right"``, stance foot of step k + 1.
        next_centre_lateral_m: lateral coordinate of step k + 1's path hint (m).
        next_apex_velocity_mps: keyed apex velocity of step k + 1 (m/s), signed.
        planned_transition_W: (3,) transition CoM recorded in the plan (m).
        planned_foot_W: (3,) foothold of step k + 1 in the plan (m).
        terrain_kind: the terrain's kind.
        next_binding: limits the planner found binding for step k + 1 (e.g. a step width
            clamp, which moves the planned foot off the raw lateral placement).
    """

    step: int
    arc: SingleSupportArc
    nxt: NextOrbit
    heading_rad: float
    next_stance: str
    next_centre_lateral_m: float
    next_apex_velocity_mps: float
    planned_transition_W: np.ndarray
    planned_foot_W: np.ndarray
    terrain_kind: str = ""
    next_binding: tuple[str, ...] = ()

    @property
    def straight(self) -> bool:
        """Both steps share the heading: the 1D numerical method applies."""
        return abs(self.heading_rad - self.nxt.heading_rad) < 1e-12


@dataclass(frozen=True)
class TransitionResult:
    """A transition and the lateral foot placed after it.

    Attributes:
        t_s: local arc time of the transition (s).
        s_m, sd_mps: sagittal CoM position (m) and velocity (m/s) there, along the heading.
        time_to_apex_s: time from the transition to the next apex (s), ``inf`` for a stop.
        l_m, ld_mps: lateral CoM position (m) and velocity (m/s) at the transition.
        lateral_foot_m: lateral coordinate of the next foot (m), ``nan`` if not computed.
        iterations: lateral search iterations (0 for the closed form).
        converged: the lateral search met its tolerance (True for the closed form).
    """

    t_s: float
    s_m: float
    sd_mps: float
    time_to_apex_s: float
    l_m: float
    ld_mps: float
    lateral_foot_m: float
    iterations: int = 0
    converged: bool = True


def axes(heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Sagittal and lateral (left) horizontal unit vectors of a heading."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return np.array([c, s]), np.array([-s, c])


def cases_from_plan(plan: Plan) -> list[TransitionCase]:
    """Rebuild every transition's inputs from a plan's steps (and its first sample)."""
    steps = plan.steps
    path = plan.terrain.path_W
    out = []
    for k in range(len(steps) - 1):
        st, sn = steps[k], steps[k + 1]
        if k == 0:
            p0 = np.asarray(plan.samples.com_W[0], dtype=float)
            v0 = np.asarray(plan.samples.com_velocity_W[0], dtype=float)
        else:
            p0 = np.asarray(steps[k - 1].transition_com_W, dtype=float)
            v0 = np.asarray(steps[k - 1].transition_com_velocity_W, dtype=float)
        arc = SingleSupportArc(0.0, p0, v0, np.asarray(st.foot_W), st.surface, st.omega)
        e, nrm = axes(sn.heading_rad)
        nxt = NextOrbit(
            sn.heading_rad, float(e @ np.asarray(sn.foot_W)[:2]), sn.omega, sn.orbital_energy
        )
        centre = float(nrm @ np.asarray(path[sn.block_index])[:2]) if path is not None else 0.0
        out.append(
            TransitionCase(
                step=k,
                arc=arc,
                nxt=nxt,
                heading_rad=st.heading_rad,
                next_stance=sn.stance,
                next_centre_lateral_m=centre,
                next_apex_velocity_mps=sn.apex_velocity_mps,
                planned_transition_W=np.asarray(st.transition_com_W, dtype=float),
                planned_foot_W=np.asarray(sn.foot_W, dtype=float),
                terrain_kind=plan.terrain.kind,
                next_binding=tuple(sn.binding),
            )
        )
    return out


# ---- closed form (the planner's functions) ---------------------------------------------------


def closed_form_transition(case: TransitionCase) -> TransitionResult:
    """The planner's transition and (unclamped) lateral foot for ``case``."""
    nxt = case.nxt
    t = find_transition(case.arc, nxt, case.heading_rad, step=case.step + 1)
    p, v, _ = case.arc.state_at(t)
    e, nrm = axes(nxt.heading_rad)
    s, sd = float(e @ p[:2]), float(e @ v[:2])
    T = time_to_apex(s - nxt.foot_sagittal_m, sd, nxt.omega, nxt.energy)
    l_t, ld_t = float(nrm @ p[:2]), float(nrm @ v[:2])
    return TransitionResult(t, s, sd, T, l_t, ld_t, lateral_foot(l_t, ld_t, nxt.omega, T))


# ---- the demo's integrator -------------------------------------------------------------------


def _step_matrix(omega: float, h: float) -> np.ndarray:
    """``M`` with ``(x_n - x_f, v_n) = M (x_{n-1} - x_f, v_{n-1})`` for the demo's scheme."""
    w2 = omega * omega
    return np.array([[1.0 + 1.5 * w2 * h * h, h], [w2 * h, 1.0]])


def integrate(
    x0: float,
    v0: float,
    foot: float,
    omega: float,
    h: float,
    n_steps: int,
    method: str = "loop",
) -> tuple[np.ndarray, np.ndarray]:
    """Samples (n_steps + 1,) of ``x`` and ``x'`` of ``x'' = w^2 (x - foot)``, step ``h`` (s).

    ``h < 0`` integrates backward in time. See the module docstring for the scheme.
    """
    if method == "loop":
        xs = [x0]
        vs = [v0]
        x, v = x0, v0
        w2 = omega * omega
        hh = 0.5 * h * h
        for _ in range(n_steps):
            a = w2 * (x - foot)
            v = v + a * h
            x = x + v * h + a * hh
            xs.append(x)
            vs.append(v)
        return np.array(xs), np.array(vs)
    if method == "vectorised":
        lam, vec = np.linalg.eig(_step_matrix(omega, h))
        c = np.linalg.solve(vec, np.array([x0 - foot, v0]))
        pw = lam[None, :] ** np.arange(n_steps + 1)[:, None]  # (N + 1, 2)
        z = (pw * c[None, :]) @ vec.T
        return z[:, 0] + foot, z[:, 1]
    raise ValueError(f"unknown method {method!r}")


def _integrate_until(
    x0: float,
    v0: float,
    foot: float,
    omega: float,
    h: float,
    stop: float,
    forward_in_x: bool,
    method: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate until ``x`` passes ``stop`` (increasing if ``forward_in_x``), or the cap.

    The loop tests the stop condition every step, as the demo's ``while`` loops do; the
    vectorised version integrates in chunks and cuts at the first sample past ``stop``.
    """
    cap = int(round(MAX_TIME_S / abs(h)))
    if method == "loop":
        xs, vs = [x0], [v0]
        x, v = x0, v0
        w2 = omega * omega
        hh = 0.5 * h * h
        n = 0
        while (x < stop if forward_in_x else x > stop) and n < cap:
            a = w2 * (x - foot)
            v = v + a * h
            x = x + v * h + a * hh
            xs.append(x)
            vs.append(v)
            n += 1
        return np.array(xs), np.array(vs)
    chunk = 2048
    xs_all, vs_all = [], []
    x, v, n = x0, v0, 0
    while n < cap:
        xs, vs = integrate(x, v, foot, omega, h, chunk, method)
        past = np.nonzero(xs >= stop if forward_in_x else xs <= stop)[0]
        if past.size:
            xs_all.append(xs[: past[0] + 1])
            vs_all.append(vs[: past[0] + 1])
            break
        xs_all.append(xs[:-1])
        vs_all.append(vs[:-1])
        x, v = float(xs[-1]), float(vs[-1])
        n += chunk
    return np.concatenate(xs_all), np.concatenate(vs_all)


def _fit(x: np.ndarray, v: np.ndarray, lo: float, hi: float) -> np.polynomial.Polynomial:
    m = (x >= lo) & (x <= hi)
    return np.polynomial.Polynomial.fit(x[m], v[m], POLY_DEGREE, domain=[lo, hi])


def numerical_transition(
    case: TransitionCase, method: str = "loop", dt: float = DT_S
) -> TransitionResult:
    """The demo's numerical transition and lateral foot search for ``case`` (straight only).

    Raises:
        ValueError: the two steps' headings differ, or the orbits do not intersect.
    """
    if not case.straight:
        raise ValueError("the 1D numerical transition needs both steps on the same heading")
    arc, nxt = case.arc, case.nxt
    e, nrm = axes(nxt.heading_rad)
    v_ref = float(e @ arc.v0_W[:2])
    # direction of motion onto the next step: its apex velocity, or (turnaround, stop) the
    # current velocity
    v_dir = case.next_apex_velocity_mps if case.next_apex_velocity_mps != 0.0 else v_ref
    sgn = 1.0 if v_dir > 0.0 else -1.0
    # work along the direction of motion: x = sgn * s
    x0 = sgn * float(e @ arc.p0_W[:2])
    xd0 = sgn * v_ref
    f0 = sgn * float(e @ arc.foot_W[:2])
    f1 = sgn * nxt.foot_sagittal_m
    w0, w1 = arc.omega, nxt.omega
    # forward orbit, current foot, until the CoM reaches the next foot
    xf, vf = _integrate_until(x0, xd0, f0, w0, dt, f1, True, method)
    # backward orbit from the next apex until the CoM is back at the current foot
    if nxt.energy > 1e-12:
        xa, va = f1, math.sqrt(nxt.energy)
    elif nxt.energy < -1e-12:
        xa, va = f1 - math.sqrt(-nxt.energy) / w1, 0.0
    else:
        xa, va = f1 - STOP_START_M, w1 * STOP_START_M
    xb, vb = _integrate_until(xa, va, f1, w1, -dt, f0, False, method)
    # keep the branches moving towards the next foot (a turnaround step first moves away)
    tf = np.arange(xf.size) * dt
    tb = np.arange(xb.size) * dt
    keep = vf > 0.0
    xf, vf, tf = xf[keep], vf[keep], tf[keep]
    keep = vb > 0.0
    xb, vb, tb = xb[keep], vb[keep], tb[keep]
    if xf.size < 2 * POLY_DEGREE or xb.size < 2 * POLY_DEGREE:
        raise ValueError("an orbit never moves towards the next foot")
    lo = max(float(xf.min()), float(xb.min()))
    hi = min(float(xf.max()), float(xb.max()))
    if not hi > lo:
        raise ValueError("the sampled orbits do not overlap")
    pf, pb = _fit(xf, vf, lo, hi), _fit(xb, vb, lo, hi)
    roots = (pf - pb).roots()
    real = np.sort(roots.real[(np.abs(roots.imag) < 1e-9) & (roots.real > lo) & (roots.real < hi)])
    if real.size == 0:
        raise ValueError("no intersection of the fitted orbits in their common range")
    x_star = float(real[0])
    sd_star = float(pb(x_star))
    # times: forward samples are increasing in x; backward samples decreasing in x
    t_star = float(np.interp(x_star, xf, tf))
    if nxt.energy > 1e-12 or nxt.energy < -1e-12:
        T = float(np.interp(x_star, xb[::-1], tb[::-1]))
    else:
        T = math.inf
    # lateral pendulum of the current step, to the first sample at or after the transition
    n_t = int(math.ceil(t_star / dt - 1e-9))
    l_foot0 = float(nrm @ arc.foot_W[:2])
    ls, lds = integrate(
        float(nrm @ arc.p0_W[:2]), float(nrm @ arc.v0_W[:2]), l_foot0, w0, dt, n_t, method
    )
    l_t, ld_t = float(ls[-1]), float(lds[-1])
    s_star, sd_out = sgn * x_star, sgn * sd_star
    if not math.isfinite(T):
        return TransitionResult(t_star, s_star, sd_out, T, l_t, ld_t, math.nan, 0, False)
    l_f, it, ok = lateral_search(
        l_t,
        ld_t,
        w1,
        int(math.ceil(T / dt - 1e-9)),
        case.next_centre_lateral_m,
        1.0 if case.next_stance == "left" else -1.0,
        method,
        dt,
    )
    return TransitionResult(t_star, s_star, sd_out, T, l_t, ld_t, l_f, it, ok)


def lateral_search(
    l_t: float,
    ld_t: float,
    omega: float,
    n_steps: int,
    centre_m: float,
    side: float,
    method: str = "loop",
    dt: float = DT_S,
) -> tuple[float, int, bool]:
    """The demo's secant search for the lateral foot zeroing ``l'`` after ``n_steps`` steps.

    Returns:
        (foot (m), iterations, converged).
    """

    def apex_velocity(foot: float) -> float:
        if method == "loop":
            _, vs = integrate(l_t, ld_t, foot, omega, dt, n_steps, "loop")
            return float(vs[-1])
        z = np.linalg.matrix_power(_step_matrix(omega, dt), n_steps) @ [l_t - foot, ld_t]
        return float(z[1])

    def clamp(foot: float) -> float:
        return min(max(foot, centre_m - LATERAL_CLAMP_M), centre_m + LATERAL_CLAMP_M)

    foot = centre_m + side * LATERAL_FIRST_GUESS_M
    slope = LATERAL_FIRST_SLOPE
    v = apex_velocity(foot)
    it = 0
    while it < LATERAL_MAX_ITER and abs(v) >= LATERAL_TOL_MPS:
        new = clamp(foot - v / slope)
        if new == foot:
            break
        v_new = apex_velocity(new)
        slope = (v_new - v) / (new - foot)
        foot, v = new, v_new
        it += 1
    return foot, it, abs(v) < LATERAL_TOL_MPS
