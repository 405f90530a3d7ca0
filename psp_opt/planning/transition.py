"""Step transitions by phase-space intersection (paper Def. 5), in closed form.

The current step's horizontal motion is ``p - f = A e^{wt} + B e^{-wt}`` (vectors).
The next step's orbit, in its own sagittal axis ``e'`` with foot coordinate ``s_f'``
and slope ``w'``, is the level set ``s'^2 - w'^2 (s - s_f')^2 = E'`` of its orbital
energy (``E' = v_apex'^2``, ``0`` for a stop, ``-(w' d)^2`` for a turnaround). With
``u = e^{wt}`` the guard becomes the quartic polynomial

    w^2 (alpha u^2 - beta)^2 - w'^2 (alpha u^2 + delta u + beta)^2 - E' u^2 = 0,

``alpha = e'.A``, ``beta = e'.B``, ``delta = e'.f - s_f'``, whose positive roots are
the candidate transition times ``t = ln(u) / w``. When both steps share the heading
and ``w = w'`` it degenerates to the quadratic in ``x`` of DESIGN.md. The guard also
requires the CoM to move away from the current foot and towards the next one
(this selects the right branch for forward, backward and turnaround steps). Roots
are polished by Newton steps on the exact guard; a bracketing fallback
(:func:`find_transition_numerical`) covers the cases where the polynomial is
ill-conditioned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.errors import InfeasiblePlanError
from psp_opt.model.frames import heading_components, heading_frame
from psp_opt.planning.arc import SingleSupportArc

MAX_STEP_TIME_S = 5.0
"""Transitions later than this after the arc's start are rejected (s)."""


@dataclass(frozen=True)
class NextOrbit:
    """The orbit of the next step, seen in its own sagittal axis.

    Attributes:
        heading_rad: heading of the next step (rad).
        foot_sagittal_m: ``e' . foot'`` (m), the next foot's sagittal coordinate.
        omega: the next step's slope (1/s).
        energy: the keyed orbital energy ``E'`` ((m/s)^2).
    """

    heading_rad: float
    foot_sagittal_m: float
    omega: float
    energy: float

    @property
    def axis(self) -> np.ndarray:
        """The next step's sagittal unit vector ``e'`` (2,)."""
        return heading_frame(self.heading_rad)[0]


def guard_value(arc: SingleSupportArc, nxt: NextOrbit, t_local) -> np.ndarray:
    """Guard ``s'^2 - w'^2 (s - s_f')^2 - E'`` along the arc at local times (s); 0 on it."""
    p, v, _ = arc.state(t_local)
    e = nxt.axis
    s = p[:, :2] @ e - nxt.foot_sagittal_m
    sd = v[:, :2] @ e
    return sd**2 - nxt.omega**2 * s**2 - nxt.energy


def _branch_ok(arc: SingleSupportArc, nxt: NextOrbit, heading_rad: float, t: float) -> bool:
    """Moving away from the current foot along ``heading_rad`` and towards the next foot."""
    rx, ry, vx, vy = arc.horizontal_state_at(t)
    fx, fy = arc.start_floats[4:]
    x, y = rx + fx, ry + fy
    # the dot products as sums from 0.0: the numbers of numpy's dot of 2-vectors
    c, s = heading_components(heading_rad)
    away = (0.0 + (x - fx) * c + (y - fy) * s) * (0.0 + vx * c + vy * s) > 0.0
    c, s = heading_components(nxt.heading_rad)
    toward = ((0.0 + x * c + y * s) - nxt.foot_sagittal_m) * (0.0 + vx * c + vy * s) < 0.0
    return away and toward


def guard_terms(
    arc: SingleSupportArc, heading_rad: float, foot_sagittal_m: float
) -> tuple[float, float, float]:
    """``(alpha, beta, delta)`` of the guard quartic (module docstring) from ``arc`` onto an
    orbit of heading ``heading_rad`` (rad) whose foot is at ``foot_sagittal_m`` along it
    (m), as floats: what every omega and energy of that orbit share."""
    # A, B of arc.coefficients() and their dot products with e' (sums from 0.0 as numpy's)
    dx, dy, vx0, vy0, fx, fy = arc.start_floats
    vwx, vwy = vx0 / arc.omega, vy0 / arc.omega
    c, s = heading_components(heading_rad)
    al = 0.0 + 0.5 * (dx + vwx) * c + 0.5 * (dy + vwy) * s
    be = 0.0 + 0.5 * (dx - vwx) * c + 0.5 * (dy - vwy) * s
    return al, be, (0.0 + fx * c + fy * s) - foot_sagittal_m


def _guard_coefficients(
    arc: SingleSupportArc, nxt: NextOrbit, terms: tuple[float, float, float] | None = None
) -> tuple[float, float, float, float, float]:
    """The guard quartic's coefficients in ``u = e^{w t}``, highest first, as floats
    (``terms``: :func:`guard_terms` of ``nxt``'s heading and foot, if known)."""
    if terms is None:
        terms = guard_terms(arc, nxt.heading_rad, nxt.foot_sagittal_m)
    al, be, de = terms
    w2, v2 = arc.omega**2, nxt.omega**2
    return (
        (w2 - v2) * al * al,
        -2.0 * v2 * al * de,
        -2.0 * w2 * al * be - v2 * (de * de + 2.0 * al * be) - nxt.energy,
        -2.0 * v2 * de * be,
        (w2 - v2) * be * be,
    )


def guard_polynomial(arc: SingleSupportArc, nxt: NextOrbit) -> np.ndarray:
    """Coefficients (highest first, (5,)) of the guard quartic in ``u = e^{w t}``."""
    return np.array(_guard_coefficients(arc, nxt))


def find_transition(
    arc: SingleSupportArc,
    nxt: NextOrbit,
    heading_rad: float,
    step: int | None = None,
    guess_s: float | None = None,
    terms: tuple[float, float, float] | None = None,
) -> float:
    """Local time (s) of the first valid transition from ``arc`` onto ``nxt`` (closed form).

    Args:
        arc: the current step's single-support arc.
        nxt: the next step's orbit.
        heading_rad: the current step's heading (rad), to test "moving away from the foot".
        step: index of the next step, for error messages.
        guess_s: a nearby root from a previous solve (e.g. inside a fixed-point iteration):
            Newton steps on the quartic from it replace the eigenvalue solve when they
            converge onto a valid branch. The caller must confirm the final root without a
            guess, since Newton could land on a later root.
        terms: :func:`guard_terms` of ``nxt``'s heading and foot, if the caller has them
            (a fixed-point iteration over the next step's omega).

    Raises:
        InfeasiblePlanError: the two orbits never meet on a valid branch.
    """
    cf = _guard_coefficients(arc, nxt, terms)
    if guess_s is not None:
        t = _newton_from_guess(arc, nxt, heading_rad, cf, guess_s)
        if t is not None:
            return t
    scale = max(map(abs, cf))
    if scale == 0.0:
        raise InfeasiblePlanError("degenerate orbits", constraint="orbit_intersection", step=step)
    c = [x / scale for x in cf]
    # drop numerically-zero leading coefficients
    while len(c) > 1 and abs(c[0]) < 1e-13:
        c = c[1:]
    candidates = []
    if len(c) > 1:
        for r in _polynomial_roots(c):
            if abs(r.imag) <= 1e-7 * max(1.0, abs(r.real)) and r.real > 0.0:
                u = _polish_root(cf, float(r.real))
                t = math.log(u) / arc.omega
                if 0.0 < t <= MAX_STEP_TIME_S:
                    candidates.append(t)
    for t in sorted(candidates):
        if _branch_ok(arc, nxt, heading_rad, t):
            return t
    return find_transition_numerical(arc, nxt, heading_rad, step)


def _newton_from_guess(
    arc: SingleSupportArc, nxt: NextOrbit, heading_rad: float, cf, guess_s: float
) -> float | None:
    """The root (local time, s) that Newton steps on the quartic ``cf`` reach from a guess
    (s), if it is a root within 0.05 s of the guess on a valid branch; else ``None``."""
    u = _polish_root(cf, math.exp(arc.omega * guess_s), iterations=8)
    c4, c3, c2, c1, c0 = cf
    res = (((c4 * u + c3) * u + c2) * u + c1) * u + c0
    scale_u = max(abs(c4) * u**4, abs(c2) * u * u, abs(c0), 1e-300)
    if u > 1.0 and abs(res) <= 1e-12 * scale_u:
        t = math.log(u) / arc.omega
        if abs(t - guess_s) < 0.05 and _branch_ok(arc, nxt, heading_rad, t):
            return t
    return None


try:  # numpy.linalg.eigvals' own routine: the same LAPACK call without the wrapper's checks
    from numpy.linalg._umath_linalg import eigvals as _eigvals_gufunc
except ImportError:  # pragma: no cover - another numpy layout
    _eigvals_gufunc = None


def _polynomial_roots(c) -> list[complex]:
    """``numpy.roots(c)`` for coefficients ``c`` (a sequence of floats, highest first) whose
    leading entry is non-zero: the eigenvalues of the same companion matrix, without the
    wrapper's overhead (``numpy.linalg.eigvals`` itself for non-finite entries)."""
    c = [float(x) for x in c]
    while c and c[-1] == 0.0:  # trailing zeros are roots at 0, which no caller wants
        c.pop()
    n = len(c)
    if n < 2:
        return []
    # the companion matrix: the first row -c[1:] / c[0], the ones below the diagonal
    m = n - 1
    below = _SUBDIAGONAL_ROWS.get(m) or [float(j == i) for i in range(m - 1) for j in range(m)]
    A = np.array([-x / c[0] for x in c[1:]] + below).reshape(m, m)
    if _eigvals_gufunc is not None and math.isfinite(sum(c)):  # sum: inf or nan if any is
        roots = _eigvals_gufunc(A).tolist()  # float64 in: its "d->D" loop
        z = sum(roots)
        if math.isfinite(z.real) and math.isfinite(z.imag):
            return roots
    return [complex(z) for z in np.linalg.eigvals(A).tolist()]


_SUBDIAGONAL_ROWS = {
    m: [1.0 if j == i else 0.0 for i in range(m - 1) for j in range(m)] for m in range(1, 5)
}
"""Rows 2.. of the companion matrix of a polynomial of degree m <= 4, one after the other
(m -> (m - 1) m entries)."""


def _polish_root(coeffs, u: float, iterations: int = 3) -> float:
    """Newton steps on the guard quartic (exactly the guard times u^2) from root ``u``;
    ``coeffs``: its 5 coefficients, highest first."""
    c4, c3, c2, c1, c0 = coeffs
    for _ in range(iterations):
        f = (((c4 * u + c3) * u + c2) * u + c1) * u + c0
        df = ((4.0 * c4 * u + 3.0 * c3) * u + 2.0 * c2) * u + c1
        if df == 0.0:
            break
        step = f / df
        if not math.isfinite(step) or abs(step) > 0.5 * u:
            break
        u -= step
        if abs(step) < 1e-15 * u:
            break
    return u


def find_transition_numerical(
    arc: SingleSupportArc,
    nxt: NextOrbit,
    heading_rad: float,
    step: int | None = None,
    n_scan: int = 2000,
) -> float:
    """Fallback: scan the exact guard on a grid and bracket its first valid root (brentq)."""
    from scipy.optimize import brentq  # only here: importing scipy.optimize costs ~1 s

    ts = np.linspace(1e-6, MAX_STEP_TIME_S, n_scan)
    g = guard_value(arc, nxt, ts)
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0.0)[0]:
        t = brentq(lambda tt: float(guard_value(arc, nxt, [tt])[0]), ts[i], ts[i + 1], xtol=1e-14)
        if _branch_ok(arc, nxt, heading_rad, t):
            return t
    raise InfeasiblePlanError(
        "the current orbit never meets the next step's orbit (apex velocities and footholds "
        "cannot be joined)",
        constraint="orbit_intersection",
        step=step,
    )


def time_to_apex(s0: float, sd0: float, omega: float, energy: float) -> float:
    """Time (s) from sagittal state (s0 relative to the foot, sd0) to the orbit's apex.

    For ``energy > 0`` the apex is where the CoM passes over the foot; for a
    turnaround (``energy < 0``) it is where the velocity vanishes; for a stop
    (``energy == 0``) it is never reached (``inf``).
    """
    a = 0.5 * (s0 + sd0 / omega)
    b = 0.5 * (s0 - sd0 / omega)
    if energy > 1e-12:
        # a u^2 + b = 0
        if a == 0.0 or -b / a <= 0.0:
            return math.inf
        return max(0.0, 0.5 * math.log(-b / a) / omega)
    if energy < -1e-12:
        # a u - b / u = 0 -> u^2 = b / a
        if a == 0.0 or b / a <= 0.0:
            return math.inf
        return max(0.0, 0.5 * math.log(b / a) / omega)
    return math.inf
