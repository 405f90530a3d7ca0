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
retiming gives a timing already constrained. When no slopes keep the limits at that
timing, the design tries longer dual-support phases, which let the quintics join planes
that break further apart: every phase stretched (:data:`LONGER_DUAL_SUPPORT`), then
started earlier and ended later (:data:`WIDER_DUAL_SUPPORT`); such a design fixes its
timing (``StepDesign.stretch_s`` and ``half_s``, which the assembly then uses).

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
from psp_opt.planning.schedule import (
    _ds_residuals,
    _phase_ends,
    dual_support_halves,
    last_duration,
    retime_dual_support,
)

SS_SAMPLES = 9
"""Samples per single-support phase at which the limits are imposed."""
DS_SAMPLES = 33
"""Samples per dual-support phase at which the limits are imposed."""
LEG_MARGIN_M = 0.002
"""Distance from the leg-length limits the design keeps (m)."""
CONE_SIDES = 8
"""Sides of the polygon inscribed in each friction cone."""
CONE_SHARE = 0.95
"""Share of the inscribed polygon's friction coefficient the total force may use."""
TIMING_ROUNDS = 6
"""Designs (each followed by a retiming) before the last one is taken."""
LONGER_DUAL_SUPPORT = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
"""Stretches of every dual-support phase (in units of its half duration) tried in turn
when no slopes keep the limits at the retimed timing."""
WIDER_DUAL_SUPPORT = (1.0, 1.5, 2.0)
"""Half durations of the dual-support phases tried in turn, in units of the planner's
``dual_support_half_s`` (each shortened around steps too short for it, as the planner's)."""
FLYWHEEL_SHARE = 0.9
"""Share of the flywheel torque limit a longer dual-support phase may need (its moment is
estimated at 12 points)."""


@dataclass
class _Limits:
    """Linear limits ``G sigma <= h`` on the slopes, each with ``(limit, foot, where)``."""

    n: int
    G: list[np.ndarray] = field(default_factory=list)
    h: list[np.ndarray] = field(default_factory=list)
    blocks: list[tuple[str, np.ndarray, list[str], np.ndarray]] = field(default_factory=list)

    def add(self, rows, bounds, limit: str, feet, where: list[str]) -> None:
        """Add the limits ``rows @ sigma <= bounds`` ((r, n), (r,)), each row scaled to unit
        norm, of ``limit`` at ``feet`` (r,) and ``where`` (r,); those without slopes that
        hold anyway are left out."""
        scale = np.linalg.norm(rows, axis=1)
        keep = np.flatnonzero((scale >= 1e-12) | (bounds < 0.0))
        scale = np.where(scale >= 1e-12, scale, 1.0)
        self.G.append((rows / scale[:, None])[keep])
        self.h.append((bounds / scale)[keep])
        self.blocks.append((limit, np.asarray(feet), where, keep))

    def what(self, i: int) -> tuple[str, int, str]:
        """``(limit, foot, where)`` of limit row ``i``."""
        for limit, feet, where, keep in self.blocks:
            if i < keep.size:
                return limit, int(feet[keep[i]]), where[keep[i]]
            i -= keep.size
        raise IndexError(i)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.G:
            return np.zeros((0, self.n)), np.zeros(0)
        return np.vstack(self.G), np.concatenate(self.h)


@dataclass
class _Samples:
    """The constrained instants of one timing: CoM heights ``Z @ [sigma, 1]`` (m) and
    vertical accelerations ``A @ [sigma, 1]`` (m/s^2), each (S, N + 1); horizontal
    positions and accelerations (S, 2); the steps in contact (S, 2), -1 for none; where."""

    Z: np.ndarray
    A: np.ndarray
    xy: np.ndarray
    a_xy: np.ndarray
    feet: np.ndarray
    where: list[str]


def _sagittal(arc, e: np.ndarray, t_local: float):
    """``[s, s', s'']`` of ``arc`` along ``e`` relative to its foot, and its horizontal
    position, velocity and acceleration (each (2,)), at ``t_local`` (s)."""
    p, v, a = arc.state_at(t_local)
    sag = np.array([float(e @ (p[:2] - arc.foot_W[:2])), float(e @ v[:2]), float(e @ a[:2])])
    return sag, p[:2], v[:2], a[:2]


def _samples(designs, apex_z, half, stretch, opt) -> _Samples:
    """:data:`SS_SAMPLES` instants of every single support, :data:`DS_SAMPLES` of every
    dual support (phase k joins arc k at ``switch - half`` to arc k+1 at ``half``, lasting
    ``2 half + stretch``)."""
    n = len(designs)
    Z, A, xy, axy, feet, where = [], [], [], [], [], []
    for k, d in enumerate(designs):
        e = heading_frame(d.keyframe.heading_rad)[0]
        t_lo = 0.0 if k == 0 else float(half[k - 1])
        t_hi = d.switch_local_s - half[k] if k + 1 < n else last_duration(d, opt)
        for t in np.linspace(t_lo, max(t_hi, t_lo), SS_SAMPLES).tolist():
            sag, p, _, a = _sagittal(d.arc, e, t)
            z, acc = np.zeros(n + 1), np.zeros(n + 1)
            z[k], z[n], acc[k] = sag[0], apex_z[k], sag[2]
            Z.append(z)
            A.append(acc)
            xy.append(p)
            axy.append(a)
            feet.append((k, -1))
            where.append(f"single support of step {k}, {t - t_lo:.3f} s after it starts")
        if k + 1 == n:
            break
        d1 = designs[k + 1]
        ta, T = d.switch_local_s - half[k], 2.0 * half[k] + stretch[k]
        ends = [_sagittal(d.arc, e, ta), _sagittal(d1.arc, _heading(d1), float(half[k]))]
        C = quintic_coefficients(*np.eye(6), T)
        B = np.zeros((6, n + 1))
        B[:3, k], B[3:, k + 1], B[0, n], B[3, n] = ends[0][0], ends[1][0], apex_z[k], apex_z[k + 1]
        H = np.vstack([x for end in ends for x in end[1:]])
        tau = np.linspace(0.0, T, DS_SAMPLES)[:, None]
        pos = (tau ** np.arange(6.0)) @ C
        acc = np.hstack([0 * tau, 0 * tau, 2 + 0 * tau, 6 * tau, 12 * tau**2, 20 * tau**3]) @ C
        Z += list(pos @ B)
        A += list(acc @ B)
        xy += list(pos @ H)
        axy += list(acc @ H)
        feet += [(k, k + 1)] * DS_SAMPLES
        where += [
            f"dual support of steps {k} and {k + 1}, {x:.3f} s of {T:.3f} s" for x in tau[:, 0]
        ]
    return _Samples(np.array(Z), np.array(A), np.array(xy), np.array(axy), np.array(feet), where)


def _heading(d) -> np.ndarray:
    return heading_frame(d.keyframe.heading_rad)[0]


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
    angles = 2 * math.pi * np.arange(CONE_SIDES) / CONE_SIDES
    sides = []
    for nrm in normals:
        t1, t2 = _tangents(np.asarray(nrm, dtype=float))
        sides.append([math.cos(q) * t1 + math.sin(q) * t2 - mu * nrm for q in angles])
    sides = np.array(sides)  # (N, CONE_SIDES, 3)
    sm = _samples(designs, apex_z, half, stretch, opt)
    n = len(designs)
    for col in (0, 1):
        i = np.flatnonzero(sm.feet[:, col] >= 0)
        j = sm.feet[i, col]
        where = [sm.where[x] for x in i]
        d2 = np.sum((sm.xy[i] - feet[j, :2]) ** 2, axis=1)
        Zs = sm.Z[i]
        top = feet[j, 2] + np.sqrt(np.maximum(hi * hi - d2, 0.0))
        lim.add(Zs[:, :n], top - Zs[:, n], "leg_length_max_m", j, where)
        short = np.flatnonzero(d2 < lo * lo)
        bottom = feet[j[short], 2] + np.sqrt(lo * lo - d2[short])
        lim.add(
            -Zs[short, :n],
            Zs[short, n] - bottom,
            "leg_length_min_m",
            j[short],
            [where[x] for x in short],
        )
        # w . (a_x, a_y, a_z + g) <= 0 for every side w of foot j's cone
        W = sides[j]  # (m, CONE_SIDES, 3)
        As = sm.A[i]
        force = np.column_stack([sm.a_xy[i], g + As[:, n]])  # (m, 3) without the slopes
        rows = (W[:, :, 2:3] * As[:, None, :n]).reshape(-1, n)
        bounds = -np.einsum("msk,mk->ms", W, force).reshape(-1)
        lim.add(
            rows,
            bounds,
            "friction_coefficient",
            np.repeat(j, CONE_SIDES),
            [w for w in where for _ in range(CONE_SIDES)],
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
    ``y @ G = 0`` and ``y @ h < 0`` (the limits with ``y > 0`` contradict each other).
    Only the limits some iterate breaks enter the least-distance problem: those broken by
    the unconstrained minimum, then those broken by each constrained one, until none is
    (its minimum is then the whole problem's; a subset that contradicts itself is a
    certificate for the whole set)."""
    Q, R = np.linalg.qr(lhs)
    x0 = np.linalg.solve(R, Q.T @ rhs)
    n = lhs.shape[1]
    if G.shape[0] == 0:
        return x0, None
    E = -np.linalg.solve(R.T, G.T).T  # x = x0 + R^-1 u: min |u| subject to E u >= f
    f = G @ x0 - h
    subset = f > 0.0
    x = x0
    while subset.any():
        idx = np.flatnonzero(subset)
        C = np.vstack([E[idx].T, f[None, idx]])
        d = np.zeros(n + 1)
        d[n] = 1.0
        y = nnls(C, d)
        r = C @ y - d
        if float(np.linalg.norm(r)) < 1e-9 or r[n] > -1e-12:
            full = np.zeros(G.shape[0])
            full[idx] = y
            return None, full
        x = x0 + np.linalg.solve(R, -r[:n] / r[n])
        broken = (G @ x > h + 1e-12) & ~subset
        if not broken.any():
            break
        subset |= broken
    return x, None


def _infeasible(lim: _Limits, y: np.ndarray, robot) -> KeyframeError:
    """The error naming the step whose slope the contradicting limits involve most, and
    the limit that carries most of the contradiction."""
    G = lim.arrays()[0]
    k = int(np.argmax(y @ np.abs(G)))
    weight: dict[str, float] = {}
    at = 0
    for limit, _, _, keep in lim.blocks:
        weight[limit] = weight.get(limit, 0.0) + float(np.sum(y[at : at + keep.size]))
        at += keep.size
    limit = max(weight, key=weight.get)
    top = []
    for i in np.argsort(-y)[:3]:
        kind, j, where = lim.what(int(i))
        if y[i] > 1e-9 * y.max():
            top.append(
                f"the leg to foot {j} in the {where} ({kind} = {getattr(robot, kind)} m)"
                if kind.startswith("leg")
                else f"the force on foot {j} in the {where} (its friction cone)"
            )
    value = getattr(robot, limit)
    return KeyframeError(
        f"keyframe {k} cannot be met: no slopes of one CoM plane per step through the apex "
        f"points keep {'; '.join(top)} within the robot's limits (the contradiction is "
        f"mostly in {limit} = {value}; dual-support phases lengthened up to "
        f"{max(LONGER_DUAL_SUPPORT)} of their half duration, or widened up to "
        f"{max(WIDER_DUAL_SUPPORT)} times, do not help)",
        step=k,
        limit=limit,
        constraint="friction_cone" if limit == "friction_coefficient" else "leg_length",
    )


def _design_at(designs, apex_z, half, stretch, lhs, rhs, normals, robot, opt, lim=None):
    """The slopes within the limits at one timing (added to ``lim``), or ``(None, y)``."""
    lim = lim or _Limits(len(designs))
    _add_limits(lim, designs, apex_z, half, stretch, normals, robot, opt)
    return (*least_squares_with_limits(lhs, rhs, *lim.arrays()), lim)


def _stretches(placed) -> np.ndarray:
    return np.array(
        [
            placed[k + 1].arc.t0_s - placed[k].arc.t0_s - placed[k].switch_local_s
            for k in range(len(placed) - 1)
        ]
    )


def constrained_slopes(designs, apex_z, lhs, rhs, normals, robot, opt, place):
    """Slopes (N,) minimising ``|lhs sigma - rhs|`` within the limits (module docstring),
    each with the dual-support stretches (s) the design fixes (None: the retiming's) and
    the half durations (s) of the phases (None: the planner's), best first: a generator,
    for the caller to take the first whose plan passes its checks.

    ``designs``: the steps on level planes (their horizontal motion and switch times);
    ``place(slopes)``: the steps on the planes of ``slopes``, for the retiming. After the
    design at the retimed timing, longer dual-support phases are tried: stretched
    (:data:`LONGER_DUAL_SUPPORT`, the same for every phase, within the retiming's range;
    those whose flywheel moments stay within the robot's limit), then started earlier and
    ended later (:data:`WIDER_DUAL_SUPPORT`). None within the limits: a
    :class:`~psp_opt.errors.KeyframeError` naming the step and the limits."""
    first_error = None
    found_any = False
    for i, scale in enumerate(WIDER_DUAL_SUPPORT):
        half_s = opt.dual_support_half_s * scale
        half = dual_support_halves(designs, half_s, robot.min_swing_time_s)
        timings = _timings(designs, apex_z, half, lhs, rhs, normals, robot, opt, place)
        try:
            for slopes, stretch in timings:
                found_any = True
                yield slopes, stretch, (None if i == 0 else half)
        except KeyframeError as exc:
            first_error = first_error or exc
    if not found_any:
        raise first_error


def _timings(designs, apex_z, half, lhs, rhs, normals, robot, opt, place):
    """:func:`constrained_slopes` with dual-support halves ``half`` (s): the slopes at the
    retimed timing, then with every phase stretched (:data:`LONGER_DUAL_SUPPORT`)."""
    m, g = robot.mass_kg, robot.gravity_mps2
    lim = _Limits(len(designs))
    seen: list[np.ndarray] = []
    stretch = np.zeros(len(designs) - 1)
    found_any = False
    for _ in range(TIMING_ROUNDS):
        seen.append(stretch)
        slopes, y, lim = _design_at(
            designs, apex_z, half, stretch, lhs, rhs, normals, robot, opt, lim
        )
        if slopes is None:
            break
        stretch = _stretches(retime_dual_support(place(slopes), half, m, g))
        if any(np.allclose(stretch, s, rtol=0.0, atol=1e-12) for s in seen):
            break
    if slopes is not None:
        found_any = True
        yield slopes, None
    for share in LONGER_DUAL_SUPPORT:
        fixed = share * half
        found = _design_at(designs, apex_z, half, fixed, lhs, rhs, normals, robot, opt)[0]
        if found is not None and _flywheel_ok(place(found), half, fixed, robot):
            found_any = True
            yield found, fixed
    if not found_any:
        raise _infeasible(lim, y, robot)


def _flywheel_ok(placed, half, stretch, robot) -> bool:
    """The dual-support phases of ``stretch`` (s) need flywheel moments within the limit."""
    ends = _phase_ends(placed, half)
    moments = _ds_residuals(ends, half, stretch[:, None], robot.mass_kg, robot.gravity_mps2)
    return bool(np.max(moments, initial=0.0) <= robot.flywheel_torque_max_nm * FLYWHEEL_SHARE)
