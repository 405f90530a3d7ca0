"""The slopes of the keyed CoM planes, chosen under hard limits (issue 9).

Every explicit keyframe's CoM plane passes through its apex point; what is left is one
slope per step (:mod:`psp_opt.planning.surfaces`). The CoM heights and vertical
accelerations of the whole run, in single support (on the planes) and in dual support (the
quintics joining them, whose boundary values are linear in the slopes), are affine in the
slopes once the timing is fixed; so the legs' range and the friction cones of the total
contact force are linear inequalities ``G sigma <= h``. :func:`constrained_slopes`
minimises the planner's least-squares objective (the dual-support vertical accelerations
and the deviations from the terrain aims) subject to them: a least-squares problem with
linear inequalities, solved exactly as a least-distance problem by non-negative least
squares (Lawson and Hanson, *Solving Least Squares Problems*, ch. 23), so a limit is either
kept at every sample or the problem is reported infeasible, with the conflicting limits.

The dual-support phases are retimed after the design (:func:`retime_dual_support` picks
each phase's stretch by its flywheel moment, which depends on the slopes); the constraints
are built for the timing of the last design, and of every timing met before, until the
retiming gives a timing already constrained.

The cones are inner polygons (:data:`CONE_SIDES` sides, a :data:`CONE_SHARE` of the
coefficient) of the cone of each foot in contact, applied to the total force; legs keep
:data:`LEG_MARGIN_M`. The assembled plan is still checked sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.errors import KeyframeError
from psp_opt.model.frames import heading_frame
from psp_opt.planning.multicontact import quintic_coefficients
from psp_opt.planning.schedule import dual_support_halves, last_duration, retime_dual_support

SS_SAMPLES = 9
"""Samples per single-support phase at which the limits are imposed."""
DS_SAMPLES = 17
"""Samples per dual-support phase at which the limits are imposed."""
LEG_MARGIN_M = 0.002
"""Distance from the leg-length limits the design keeps (m)."""
CONE_SIDES = 8
"""Sides of the polygon inscribed in each friction cone."""
CONE_SHARE = 0.95
"""Share of the inscribed polygon's friction coefficient the total force may use."""
TIMING_ROUNDS = 6
"""Designs (each followed by a retiming) before the last one is taken."""


@dataclass
class _Limits:
    """Linear limits ``G sigma <= h`` on the slopes, each with ``(limit, description)``."""

    n: int
    G: list[np.ndarray] = field(default_factory=list)
    h: list[float] = field(default_factory=list)
    what: list[tuple[str, str]] = field(default_factory=list)

    def add(self, row: np.ndarray, bound: float, limit: str, text: str) -> None:
        scale = float(np.linalg.norm(row))
        if scale < 1e-12:
            if bound >= 0.0:
                return  # holds whatever the slopes
            scale = 1.0
        self.G.append(row / scale)
        self.h.append(bound / scale)
        self.what.append((limit, text))


def _sagittal(arc, e: np.ndarray, t_local: float):
    """``[s, s', s'']`` of ``arc`` along ``e`` relative to its foot, and its horizontal
    position and acceleration (2,), at ``t_local`` (s)."""
    p, v, a = arc.state_at(t_local)
    sag = np.array([float(e @ (p[:2] - arc.foot_W[:2])), float(e @ v[:2]), float(e @ a[:2])])
    return sag, p[:2], a[:2]


def _samples(designs, apex_z, half, stretch, opt):
    """Every constrained instant: ``(zr, zc, ar, ac, xy, a_xy, feet, text)``, the CoM height
    ``zr . sigma + zc`` (m) and vertical acceleration ``ar . sigma + ac`` (m/s^2), the
    horizontal position and acceleration, the steps in contact and where it is."""
    n = len(designs)
    out = []
    for k, d in enumerate(designs):
        e = heading_frame(d.keyframe.heading_rad)[0]
        t_lo = 0.0 if k == 0 else float(half[k - 1])
        t_hi = d.switch_local_s - half[k] if k + 1 < n else last_duration(d, opt)
        for t in np.linspace(t_lo, max(t_hi, t_lo), SS_SAMPLES):
            sag, xy, axy = _sagittal(d.arc, e, float(t))
            zr, ar = np.zeros(n), np.zeros(n)
            zr[k], ar[k] = sag[0], sag[2]
            text = f"single support of step {k}, {t - t_lo:.3f} s after it starts"
            out.append((zr, apex_z[k], ar, 0.0, xy, axy, (k,), text))
        if k + 1 == n:
            break
        d1 = designs[k + 1]
        ta, T = d.switch_local_s - half[k], 2.0 * half[k] + stretch[k]
        sa, pa, aa = _sagittal(d.arc, e, ta)
        sb, pb, ab = _sagittal(d1.arc, heading_frame(d1.keyframe.heading_rad)[0], half[k])
        va, vb = d.arc.state_at(ta)[1][:2], d1.arc.state_at(float(half[k]))[1][:2]
        C = quintic_coefficients(*np.eye(6), T)
        B = np.zeros((6, 2))
        B[:3, 0], B[3:, 1] = sa, sb
        c = np.array([apex_z[k], 0.0, 0.0, apex_z[k + 1], 0.0, 0.0])
        H = np.vstack([pa, va, aa, pb, vb, ab])
        for tau in np.linspace(0.0, T, DS_SAMPLES):
            pos = tau ** np.arange(6.0) @ C
            acc = np.array([0.0, 0.0, 2.0, 6 * tau, 12 * tau**2, 20 * tau**3]) @ C
            zr, ar = np.zeros(n), np.zeros(n)
            zr[k : k + 2], ar[k : k + 2] = pos @ B, acc @ B
            text = f"dual support of steps {k} and {k + 1}, {tau:.3f} s of {T:.3f} s"
            out.append((zr, pos @ c, ar, acc @ c, pos @ H, acc @ H, (k, k + 1), text))
    return out


def _tangents(nrm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(nrm, t1)


def _add_limits(lim: _Limits, designs, apex_z, half, stretch, normals, robot, opt) -> None:
    """The legs' range and the friction cones at every sample of one timing."""
    feet = np.array([d.foot_W for d in designs])
    lo, hi = robot.leg_length_min_m + LEG_MARGIN_M, robot.leg_length_max_m - LEG_MARGIN_M
    g = robot.gravity_mps2
    mu = robot.friction_coefficient * math.cos(math.pi / CONE_SIDES) * CONE_SHARE
    sides = []
    for nrm in normals:
        t1, t2 = _tangents(np.asarray(nrm, dtype=float))
        angles = 2 * math.pi * np.arange(CONE_SIDES) / CONE_SIDES
        sides.append([math.cos(q) * t1 + math.sin(q) * t2 - mu * nrm for q in angles])
    for zr, zc, ar, ac, xy, axy, steps, text in _samples(designs, apex_z, half, stretch, opt):
        for j in steps:
            d2 = float(np.sum((xy - feet[j, :2]) ** 2))
            top = feet[j, 2] + math.sqrt(max(hi * hi - d2, 0.0))
            lim.add(zr, top - zc, "leg_length_max_m", f"the leg to foot {j} in the {text}")
            if d2 < lo * lo:
                bottom = feet[j, 2] + math.sqrt(lo * lo - d2)
                lim.add(-zr, zc - bottom, "leg_length_min_m", f"the leg to foot {j} in the {text}")
            # (w . (a_x, a_y, a_z + g) <= 0 for every side w of foot j's cone
            base = np.array([axy[0], axy[1], g + ac])
            for w in sides[j]:
                lim.add(
                    w[2] * ar,
                    -float(w @ base),
                    "friction_coefficient",
                    f"the contact force in the friction cone of foot {j} in the {text}",
                )


def nnls(C: np.ndarray, d: np.ndarray, max_iter: int | None = None) -> np.ndarray:
    """``argmin ||C y - d||`` over ``y >= 0`` (Lawson-Hanson active set); ``C`` (p, q)."""
    q = C.shape[1]
    y, passive = np.zeros(q), np.zeros(q, dtype=bool)
    tol = 1e-12 * max(1.0, float(np.abs(C).max(initial=0.0)))
    for _ in range(max_iter or 3 * q + 10):
        w = C.T @ (d - C @ y)
        w[passive] = -np.inf
        j = int(np.argmax(w))
        if w[j] <= tol:
            break
        passive[j] = True
        while True:
            z = np.zeros(q)
            z[passive] = np.linalg.lstsq(C[:, passive], d, rcond=None)[0]
            if np.all(z[passive] > tol):
                y = z
                break
            neg = passive & (z <= tol)
            alpha = float(np.min(y[neg] / (y[neg] - z[neg])))
            y = y + alpha * (z - y)
            passive &= y > tol
            y[~passive] = 0.0
    return y


def least_squares_with_limits(lhs, rhs, G, h):
    """``argmin ||lhs x - rhs||`` subject to ``G x <= h`` (``lhs`` of full column rank).

    Returns ``(x, None)``, or ``(None, y)`` when no ``x`` meets the limits: ``y >= 0`` with
    ``y @ G = 0`` and ``y @ h < 0`` (the limits with ``y > 0`` contradict each other)."""
    Q, R = np.linalg.qr(lhs)
    x0 = np.linalg.solve(R, Q.T @ rhs)
    if G.shape[0] == 0 or np.all(G @ x0 <= h):
        return x0, None
    # x = x0 + R^-1 u: min |u| subject to E u >= f (a least-distance problem)
    E = -np.linalg.solve(R.T, G.T).T
    f = G @ x0 - h
    n = lhs.shape[1]
    C = np.vstack([E.T, f[None, :]])
    d = np.zeros(n + 1)
    d[n] = 1.0
    y = nnls(C, d)
    r = C @ y - d
    if float(np.linalg.norm(r)) < 1e-9 or r[n] > -1e-12:
        return None, y
    return x0 + np.linalg.solve(R, -r[:n] / r[n]), None


def _infeasible(lim: _Limits, y: np.ndarray, robot) -> KeyframeError:
    """The error naming the step whose slope the contradicting limits involve most, and
    the limit that carries most of the contradiction."""
    G = np.array(lim.G)
    k = int(np.argmax(y @ np.abs(G)))
    weight: dict[str, float] = {}
    for yi, (limit, _) in zip(y, lim.what, strict=True):
        weight[limit] = weight.get(limit, 0.0) + float(yi)
    limit = max(weight, key=weight.get)
    top = [lim.what[i][1] for i in np.argsort(-y)[:3] if y[i] > 1e-9 * y.max()]
    value = getattr(robot, limit)
    return KeyframeError(
        f"keyframe {k} cannot be met: no slope of one CoM plane per step through the apex "
        f"points keeps {'; '.join(top)} within {limit} = {value} (with the other "
        "limits there)",
        step=k,
        limit=limit,
        constraint="friction_cone" if limit == "friction_coefficient" else "leg_length",
    )


def constrained_slopes(designs, apex_z, lhs, rhs, normals, robot, opt, place) -> np.ndarray:
    """Slopes (N,) minimising ``|lhs sigma - rhs|`` within the limits (module docstring).

    ``designs``: the steps on level planes (their horizontal motion and switch times);
    ``place(slopes)``: the steps on the planes of ``slopes``, for the retiming."""
    m, g = robot.mass_kg, robot.gravity_mps2
    half = dual_support_halves(designs, opt.dual_support_half_s, robot.min_swing_time_s)
    lim = _Limits(len(designs))
    seen: list[np.ndarray] = []
    stretch = np.zeros(len(designs) - 1)
    slopes = None
    for _ in range(TIMING_ROUNDS):
        _add_limits(lim, designs, apex_z, half, stretch, normals, robot, opt)
        seen.append(stretch)
        slopes, y = least_squares_with_limits(lhs, rhs, np.array(lim.G), np.array(lim.h))
        if slopes is None:
            raise _infeasible(lim, y, robot)
        placed = retime_dual_support(place(slopes), half, m, g)
        stretch = np.array(
            [
                placed[k + 1].arc.t0_s - placed[k].arc.t0_s - placed[k].switch_local_s
                for k in range(len(placed) - 1)
            ]
        )
        if any(np.allclose(stretch, s, rtol=0.0, atol=1e-12) for s in seen):
            break
    return slopes
