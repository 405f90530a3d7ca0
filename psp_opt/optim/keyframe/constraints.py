"""The keyframe NLP's constraints, in named groups (the names InfeasiblePlanError reports).

:class:`ConstraintSet` adds ``lb <= expr <= ub`` rows to the ``Opti`` problem and remembers,
for each row, its group name and step, so that a violated row can be reported as "leg_length
at step 3". The ``add_*`` functions add the groups of the module docstring of
:mod:`psp_opt.optim.keyframe_nlp` in a fixed order (the order IPOPT sees them in).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from psp_opt.optim.keyframe.closed_forms import (
    apex_orbit_state,
    orbit_time,
    recoverability_sigma,
    recoverable_push,
)
from psp_opt.optim.keyframe.options import ConstraintViolation, KeyframeNlpOptions
from psp_opt.optim.keyframe.variables import Symbols
from psp_opt.planning.options import PlannerOptions
from psp_opt.robot import RobotDescription


class ConstraintSet:
    """Named groups of constraint rows on one ``Opti`` problem."""

    def __init__(self, opti: ca.Opti) -> None:
        self.opti = opti
        self.groups: list[tuple[str, list[int], ca.MX, np.ndarray, np.ndarray]] = []

    def add(self, name: str, steps, expr, lb, ub) -> None:
        """Add ``lb <= expr <= ub`` (``expr`` an MX column or a list of scalars), row i
        belonging to ``steps[i]``."""
        expr = ca.vertcat(*expr) if isinstance(expr, list) else expr
        m = expr.shape[0]
        lb = np.broadcast_to(np.asarray(lb, float), (m,)).copy()
        ub = np.broadcast_to(np.asarray(ub, float), (m,)).copy()
        self.groups.append((name, list(steps), expr, lb, ub))
        self.opti.subject_to(self.opti.bounded(lb, expr, ub))

    def expression(self) -> ca.MX:
        """All rows, stacked in the order they were added."""
        return ca.vertcat(*[grp[2] for grp in self.groups])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` of all rows."""
        return (
            np.concatenate([grp[3] for grp in self.groups]),
            np.concatenate([grp[4] for grp in self.groups]),
        )

    def row_names(self) -> list[tuple[str, int]]:
        """``(group name, step)`` of every row (step -1 where the group gave none)."""
        out = []
        for name, steps, expr, _lb, _ub in self.groups:
            for i in range(expr.shape[0]):
                out.append((name, steps[i] if i < len(steps) else -1))
        return out


def violations(
    g: np.ndarray, lb: np.ndarray, ub: np.ndarray, names: list[tuple[str, int]], tol: float
) -> tuple[ConstraintViolation, ...]:
    """The rows of ``g`` outside ``[lb, ub]`` by more than ``tol``, largest first."""
    amount = np.maximum(lb - g, g - ub)
    bad = np.nonzero(amount > tol)[0]
    out = [ConstraintViolation(names[i][0], names[i][1], float(amount[i])) for i in bad]
    return tuple(sorted(out, key=lambda c: -c.amount))


def add_variable_bounds(
    cs: ConstraintSet,
    S: Symbols,
    r: RobotDescription,
    o: KeyframeNlpOptions,
    po: PlannerOptions,
) -> None:
    """Bounds of the decision variables (reported as the constraints they stand for)."""
    N, nv, X = S.n_steps, S.n_free, S.X
    cs.add("apex_velocity_bounds", range(nv), X["v"], o.velocity_min_mps, o.velocity_max_mps)
    cs.add(
        "apex_height",
        range(N),
        X["h"],
        r.leg_length_min_m + o.leg_margin_m,
        r.leg_length_max_m - o.leg_margin_m,
    )
    cs.add("slope_bounds", range(N), X["slope"], -o.slope_max, o.slope_max)
    cs.add("foothold_shift", range(N), X["u"], -o.foothold_shift_max_m, o.foothold_shift_max_m)
    cs.add("foothold_shift", range(1, N), X["lat"], -0.5, 0.5)
    cs.add("transition_branch", range(N - 1), X["sp"], 0.01, 0.6)
    s_last_max = -(po.stop_distance_m + 0.01) if S.stop else -0.01
    ub_sm = np.full(N - 1, -0.01)
    ub_sm[-1] = s_last_max
    cs.add("transition_branch", range(1, N), X["sm"], -0.6, ub_sm)
    side_d = [-S.P["left"][k] * S.D[k] for k in range(N)]
    cs.add("lateral_side", range(N), side_d, 0.0, 0.4)


def add_footholds_on_blocks(cs: ConstraintSet, S: Symbols, po: PlannerOptions) -> None:
    """Each foot inside its block's top face by ``foot_margin_m`` (4 edge rows per step)."""
    P, F = S.P, S.F
    rows, steps = [], []
    for k in range(S.n_steps):
        for j in range(4):
            rows.append(
                P["edge_n"][k, 2 * j] * F[k][0]
                + P["edge_n"][k, 2 * j + 1] * F[k][1]
                - P["edge_o"][k, j]
            )
            steps.append(k)
    cs.add("foothold_on_block", steps, rows, po.foot_margin_m, np.inf)


def _next_orbit_state(S: Symbols, k: int, last_stop: bool):
    """Position and velocity of step k+1's orbit at its offset ``s-_k``."""
    j = k + 1
    F, e, nn, sm = S.F, S.e, S.n, S.sm
    if last_stop:
        L = S.D[j]
        Pn = [F[j][i] + sm[k] * e[j][i] + L * nn[j][i] for i in range(2)]
        Vn = [-S.w[j] * (sm[k] * e[j][i] + L * nn[j][i]) for i in range(2)]
        return Pn, Vn
    return apex_orbit_state(F[j], e[j], nn[j], S.v[j], S.w[j], S.D[j], sm[k])


def _dual_support_points(S: Symbols, k: int, last_stop: bool):
    """The touchdown point a on arc k, the transition, and the liftoff point b on arc k+1
    (3D CoM positions), and ``c_k = sqrt(1 + q^2)`` at the transition."""
    j = k + 1
    F, e, nn, w, v, D, h, sl, zf = S.F, S.e, S.n, S.w, S.v, S.D, S.h, S.slope, S.zf
    sp, sm, H = S.sp, S.sm, S.half_s
    chk, shk = ca.cosh(w[k] * H), ca.sinh(w[k] * H)
    qk = w[k] * sp[k] / v[k]
    ck = ca.sqrt(1.0 + qk * qk)
    s_a = sp[k] * chk - v[k] / w[k] * ck * shk
    l_a = D[k] * (ck * chk - qk * shk)
    if last_stop:
        dec = ca.exp(-w[j] * H)
        s_b, l_b = sm[k] * dec, D[j] * dec
    else:
        chj, shj = ca.cosh(w[j] * H), ca.sinh(w[j] * H)
        qj = w[j] * sm[k] / v[j]
        cj = ca.sqrt(1.0 + qj * qj)
        s_b = sm[k] * chj + v[j] / w[j] * cj * shj
        l_b = D[j] * (cj * chj + qj * shj)
    pa = [F[k][i] + s_a * e[k][i] + l_a * nn[k][i] for i in range(2)]
    pa.append(zf[k] + h[k] + sl[k] * s_a)
    pb = [F[j][i] + s_b * e[j][i] + l_b * nn[j][i] for i in range(2)]
    pb.append(zf[j] + h[j] + sl[j] * s_b)
    return pa, pb, ck


def _transition_rows(S, k: int, rows: dict, r: RobotDescription, o: KeyframeNlpOptions):
    """Append transition k's rows (intersection, heights, legs, cones, margins) to ``rows``."""
    j = k + 1
    P, F, zf, h, sl = S.P, S.F, S.zf, S.h, S.slope
    last_stop = S.stop and j == S.n_steps - 1
    Pk, Vk = apex_orbit_state(F[k], S.e[k], S.n[k], S.v[k], S.w[k], S.D[k], S.sp[k])
    Pn, Vn = _next_orbit_state(S, k, last_stop)
    for i in range(2):
        rows["eq"] += [Pk[i] - Pn[i], Vk[i] - Vn[i]]
        rows["eq_steps"] += [j, j]
    zk = zf[k] + h[k] + sl[k] * S.sp[k]
    zn = zf[j] + h[j] + sl[j] * S.sm[k]
    rows["z"].append(zk - zn)
    pa, pb, ck = _dual_support_points(S, k, last_stop)
    pt = [Pk[0], Pk[1], zk]
    feet3 = {k: [F[k][0], F[k][1], zf[k]], j: [F[j][0], F[j][1], zf[j]]}
    for pnt in (pa, pt, pb):
        for f in (k, j):
            d = [pnt[i] - feet3[f][i] for i in range(3)]
            rows["leg"].append(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
            rows["leg_extra"].append(P["leg_extra"][k])
            rows["leg_steps"].append(f)
    mu = r.friction_coefficient * (1.0 - o.friction_margin)
    for pnt, f in ((pa, k), (pb, j)):
        d = [pnt[i] - feet3[f][i] for i in range(3)]
        dn = sum(d[i] * P["normal"][f, i] for i in range(3))
        dd = d[0] ** 2 + d[1] ** 2 + d[2] ** 2
        ms = mu * P["mu_scale"][k]
        rows["friction"].append((1.0 + ms * ms) * dn * dn - dd)
        rows["normal"].append(dn)
        rows["friction_steps"].append(f)
    rows["sigma"].append(recoverability_sigma(S.v[k], S.sp[k], r, o.sigma_epsilon))
    rows["push"].append(recoverable_push(S.v[k], h[k], S.sp[k], r))
    rows["jump"].append((sl[j] - sl[k]) * S.v[k] * ck / P["jump_max"][k])


def add_transitions(
    cs: ConstraintSet, S: Symbols, r: RobotDescription, o: KeyframeNlpOptions
) -> tuple[ca.MX, ca.MX]:
    """Orbit intersection, height continuity, vertical-velocity jump, legs and friction
    cones at every transition; returns ``(sigma_0^max, recoverable pushes)``, (N-1,) each."""
    N = S.n_steps
    keys = ("eq", "eq_steps", "z", "leg", "leg_extra", "leg_steps", "friction", "normal")
    rows = {k: [] for k in (*keys, "friction_steps", "sigma", "push", "jump")}
    for k in range(N - 1):
        _transition_rows(S, k, rows, r, o)
    lmin = r.leg_length_min_m + o.leg_margin_m
    lmax = r.leg_length_max_m - o.leg_margin_m
    cs.add("orbit_intersection", rows["eq_steps"], rows["eq"], 0.0, 0.0)
    cs.add("com_height_continuity", range(1, N), rows["z"], 0.0, 0.0)
    cs.add("vertical_velocity_jump", range(1, N), rows["jump"], -1.0, 1.0)
    # leg lengths, with a per-transition extra margin (tightening) on both bounds
    legs = ca.vertcat(*rows["leg"])
    extra = ca.vertcat(*rows["leg_extra"])
    cs.add("leg_length", rows["leg_steps"], legs - (lmin + extra) ** 2, 0.0, np.inf)
    cs.add("leg_length", rows["leg_steps"], (lmax - extra) ** 2 - legs, 0.0, np.inf)
    apex_rows = [S.h[k] ** 2 - lmin**2 * (1.0 + S.slope[k] ** 2) for k in range(N)]
    cs.add("leg_length", range(N), apex_rows, 0.0, np.inf)
    cs.add("friction_cone", rows["friction_steps"], rows["friction"], 0.0, np.inf)
    cs.add("friction_cone", rows["friction_steps"], rows["normal"], 0.0, np.inf)
    return ca.vertcat(*rows["sigma"]), ca.vertcat(*rows["push"])


def add_step_geometry(
    cs: ConstraintSet, S: Symbols, r: RobotDescription, o: KeyframeNlpOptions
) -> None:
    """Step length (horizontal foot distance) and step width across the new heading."""
    N, F, nn = S.n_steps, S.F, S.n
    smax = r.step_length_max_m - o.step_length_margin_m
    len_rows = [(F[k + 1][0] - F[k][0]) ** 2 + (F[k + 1][1] - F[k][1]) ** 2 for k in range(N - 1)]
    cs.add("step_length_max", range(1, N), len_rows, 0.0, smax**2)
    wid = [
        S.P["left"][k + 1] * sum(nn[k + 1][i] * (F[k + 1][i] - F[k][i]) for i in range(2))
        for k in range(N - 1)
    ]
    cs.add(
        "step_width",
        range(1, N),
        wid,
        r.step_width_min_m + o.step_length_margin_m,
        r.step_width_max_m - o.step_length_margin_m,
    )


def add_timing(cs: ConstraintSet, S: Symbols, r: RobotDescription, o: KeyframeNlpOptions) -> None:
    """Closed-form single-support durations, at least the minimum swing time."""
    N, v, w, sp, sm, H = S.n_steps, S.v, S.w, S.sp, S.sm, S.half_s
    t_rows, t_steps = [], []
    t_rows.append(orbit_time(v[0], w[0], 0.0, sp[0]) - H)
    t_steps.append(0)
    t_lb = [0.01]
    for k in range(1, N - 1):
        dur = orbit_time(v[k], w[k], sm[k - 1], sp[k])
        t_rows.append(dur - 2 * H - S.P["stretch"][k])
        t_steps.append(k + 1)  # the planner names the step whose foot swings in
        t_lb.append(r.min_swing_time_s + o.swing_time_margin_s)
    if not S.stop:
        dur = orbit_time(v[N - 1], w[N - 1], sm[N - 2], 0.0)
        t_rows.append(dur - H - S.P["stretch"][N - 1])
        t_steps.append(N - 1)
        t_lb.append(0.01)
    cs.add("min_swing_time", t_steps, t_rows, np.array(t_lb), np.inf)


def add_swing_clearance(
    cs: ConstraintSet, S: Symbols, r: RobotDescription, o: KeyframeNlpOptions
) -> None:
    """A retracted swing leg below the CoM at apex clears the edges and footholds it passes."""
    zf, h = S.zf, S.h
    cl_rows, cl_steps = [], []
    for k in range(1, S.n_steps - 1):
        top = zf[k] + h[k] - r.leg_length_min_m - o.clearance_m
        cl_rows += [top - S.P["clear_z"][k], top - zf[k - 1], top - zf[k + 1]]
        cl_steps += [k + 1] * 3
    if cl_rows:
        cs.add("swing_clearance", cl_steps, cl_rows, 0.0, np.inf)
