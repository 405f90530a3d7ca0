"""Direct-collocation baseline: the whole sagittal CoM trajectory as decision variables.

The same model and terrain as :mod:`psp_opt.optim.keyframe_nlp`, solved the way a full
trajectory optimiser (TOWR-like) would: per step ``k`` a PIPM ``x'' = w_k^2 (x - f_k)`` on
the step's CoM surface, ``M`` trapezoidal collocation intervals of a free duration ``T_k``,
states ``(x, x')`` at every node, continuity at the step switches. ``x`` is the arc length
along the terrain path ("unrolled" sagittal coordinate: exact on straight terrains, the
lateral motion and the heading changes of the circular terrain are ignored, which makes the
baseline a smaller problem than the closed-form NLP).

Variables: node states, durations ``T_k``, foot shifts ``u_k`` along the path, apex heights
``h_k`` (so ``w_k``), surface slopes, apex velocities ``v_k`` (``v_k^2`` equals the orbital
energy at the step's first node; the last step stops: zero energy). Constraints: the
dynamics (trapezoidal), CoM-height continuity at the switches, leg lengths at every node
(and to the next foot at each switch), friction cones along the leg at every node, the
vertical-velocity jump at the switches,
footholds on their blocks, step length, minimum swing time ``T_k >= 2 half + stretch +
min_swing``. Objective: the keyframe NLP's terms (speed goal, smoothness, terrain following,
foothold shifts, the Theorem's recoverability with ``s+`` = the switch position).

Only the solve time and outcome are compared (:func:`solve_collocation`); the result is
not turned into a :class:`~psp_opt.plan.Plan`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.model.frames import heading_frames
from psp_opt.optim.ipopt import solve_opti
from psp_opt.optim.keyframe.closed_forms import orbit_time, recoverable_push
from psp_opt.optim.keyframe.options import (
    DEFAULT_NLP_OPTIONS,
    DEFAULT_PLANNER_OPTIONS,
    DEFAULT_ROBUSTNESS_WEIGHT,
    FOOT_SCALE_M,
    H_SCALE_M,
    SLOPE_SCALE,
    V_SCALE_MPS,
    KeyframeDesign,
    KeyframeNlpOptions,
)
from psp_opt.optim.keyframe.variables import inward_edges
from psp_opt.planning.keyframes import FootholdHint
from psp_opt.planning.planner import PlannerOptions
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain


@dataclass(frozen=True)
class CollocationResult:
    """Outcome of one collocation solve.

    Attributes:
        status: IPOPT's return status; success: converged.
        solve_seconds: wall time of the solve (s); iterations: IPOPT iterations.
        objective: objective value.
        durations_s: (N,) step durations (s).
        apex_velocity_mps: (N,) apex velocities (m/s).
        foot_path_m: (N,) foot positions along the path (m).
        max_defect: largest dynamics/continuity residual at the returned point.
    """

    status: str
    success: bool
    solve_seconds: float
    iterations: int
    objective: float
    durations_s: np.ndarray
    apex_velocity_mps: np.ndarray
    foot_path_m: np.ndarray
    max_defect: float


class CollocationNlp:
    """Trapezoidal direct collocation over ``n_steps`` steps of ``intervals`` each (built once).

    The last step stops (apex velocity 0), as the keyframe NLP's default.
    """

    def __init__(
        self,
        n_steps: int,
        intervals: int = 10,
        robot: RobotDescription = DEFAULT_ROBOT,
        planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
        options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    ) -> None:
        if n_steps < 2 or intervals < 2:
            raise InvalidParameterError(
                f"collocation needs >= 2 steps and >= 2 intervals, got {n_steps}, {intervals}"
            )
        self.n_steps, self.intervals = int(n_steps), int(intervals)
        self.robot, self.planner_options, self.options = robot, planner_options, options
        t0 = time.perf_counter()
        self._build()
        self.build_seconds = time.perf_counter() - t0

    def _build(self) -> None:
        N, M = self.n_steps, self.intervals
        r, o = self.robot, self.options
        opti = ca.Opti()
        self.opti = opti
        X, P = self._declare(opti)
        x, xd, T, u, h, sl, v, rmin = (
            X[k] for k in ("x", "xd", "T", "u", "h", "slope", "v", "rmin")
        )
        w = [ca.sqrt(r.gravity_mps2 / h[k]) for k in range(N)]
        f = [P["s_hint"][k] + u[k] for k in range(N)]
        terms = self._trajectory_terms(X, P, w, f)
        self._constrain(X, P, terms)
        # boundary conditions and apex velocities (orbital energy at each step's first node)
        opti.subject_to(x[0] == f[0])
        opti.subject_to(xd[0] == v[0])
        for k in range(1, N):
            i = k * M
            energy = xd[i] ** 2 - w[k] ** 2 * (x[i] - f[k]) ** 2
            opti.subject_to(energy == (v[k] ** 2 if k < N - 1 else 0.0))
            opti.subject_to(x[i] <= f[k] - 0.01)
        opti.subject_to(x[N * M] <= f[N - 1])
        opti.subject_to(xd >= 0)
        dvs = ca.vertcat(
            *[recoverable_push(v[k], h[k], x[(k + 1) * M] - f[k], r) for k in range(N - 1)]
        )
        opti.subject_to(dvs - rmin >= 0)
        J = self._objective(X, P, dvs)
        opti.minimize(J)
        self._J = J
        self._defects = ca.vertcat(*terms["defects"], *terms["heights"])
        opti.solver(
            "ipopt",
            {"expand": True, "print_time": False, "error_on_fail": False},
            {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(o.max_iterations),
                "tol": 1e-8,
                "mu_strategy": "adaptive",
            },
        )

    def _declare(self, opti) -> tuple[dict, dict]:
        """The decision variables ``X`` and parameters ``P`` (kept as ``self.X``, ``self.P``)."""
        N, M = self.n_steps, self.intervals
        x = opti.variable(N * M + 1)
        xd = opti.variable(N * M + 1)
        T = opti.variable(N)
        u = opti.variable(N)
        h = opti.variable(N)
        sl = opti.variable(N)
        v = opti.variable(N - 1)
        rmin = opti.variable()
        self.X = {"x": x, "xd": xd, "T": T, "u": u, "h": h, "slope": sl, "v": v, "rmin": rmin}
        P = {
            "s_hint": opti.parameter(N),  # path coordinate of each hint (m)
            "hint": opti.parameter(N, 2),
            "e": opti.parameter(N, 2),
            "z_hint": opti.parameter(N),
            "dz_du": opti.parameter(N),
            "edge_n": opti.parameter(N, 8),
            "edge_o": opti.parameter(N, 4),
            "normal_se": opti.parameter(N, 2),  # block normal in (e, z)
            "slope_ref": opti.parameter(N),
            "stretch": opti.parameter(N),
            "v_ref": opti.parameter(),
            "w_rob": opti.parameter(),
        }
        self.P = P
        return self.X, P

    def _trajectory_terms(self, X, P, w, f) -> dict[str, list]:
        """Trapezoidal defects, squared legs, cone rows, and per-switch heights, step lengths,
        vertical-velocity jumps and swing times (lists of expressions)."""
        N, M = self.n_steps, self.intervals
        r, o, po = self.robot, self.options, self.planner_options
        x, xd, T, h, sl = X["x"], X["xd"], X["T"], X["h"], X["slope"]
        zf = [P["z_hint"][k] + P["dz_du"][k] * X["u"][k] for k in range(N)]
        mu = r.friction_coefficient * (1.0 - o.friction_margin)
        defects = []
        legs, cones = [], []
        for k in range(N):
            dt = T[k] / M
            for j in range(M):
                i = k * M + j
                defects.append(x[i + 1] - x[i] - 0.5 * dt * (xd[i] + xd[i + 1]))
                defects.append(
                    xd[i + 1] - xd[i] - 0.5 * dt * w[k] ** 2 * (x[i] + x[i + 1] - 2 * f[k])
                )
            for j in range(M + 1):
                d = x[k * M + j] - f[k]
                dz = h[k] + sl[k] * d
                legs.append(d * d + dz * dz)
                dn = d * P["normal_se"][k, 0] + dz * P["normal_se"][k, 1]
                cones.append((1 + mu * mu) * dn * dn - d * d - dz * dz)
        sw, heights, lengths, jumps = [], [], [], []
        for k in range(N - 1):
            ib = (k + 1) * M
            zb = zf[k] + h[k] + sl[k] * (x[ib] - f[k])
            heights.append(zb - zf[k + 1] - h[k + 1] - sl[k + 1] * (x[ib] - f[k + 1]))
            d = x[ib] - f[k + 1]
            legs.append(d * d + (zb - zf[k + 1]) ** 2)
            lengths.append(f[k + 1] - f[k])
            jumps.append((sl[k + 1] - sl[k]) * xd[ib])
        for k in range(1, N - 1):
            sw.append(T[k] - 2 * po.dual_support_half_s - P["stretch"][k])
        return {
            "defects": defects,
            "legs": legs,
            "cones": cones,
            "heights": heights,
            "lengths": lengths,
            "jumps": jumps,
            "swing": sw,
        }

    def _constrain(self, X, P, terms) -> None:
        """Dynamics, continuity, robot limits, footholds on their blocks, variable bounds."""
        N = self.n_steps
        r, o, po = self.robot, self.options, self.planner_options
        opti, T, u, h, sl, v = self.opti, X["T"], X["u"], X["h"], X["slope"], X["v"]
        H = po.dual_support_half_s
        lmin = r.leg_length_min_m + o.leg_margin_m
        lmax = r.leg_length_max_m - o.leg_margin_m
        opti.subject_to(ca.vertcat(*terms["defects"]) == 0)
        opti.subject_to(ca.vertcat(*terms["heights"]) == 0)
        jmax = o.vertical_velocity_jump_max_mps
        opti.subject_to(opti.bounded(-jmax, ca.vertcat(*terms["jumps"]), jmax))
        L = ca.vertcat(*terms["legs"])
        opti.subject_to(opti.bounded(lmin**2, L, lmax**2))
        opti.subject_to(
            ca.vertcat(*[h[k] ** 2 - lmin**2 * (1 + sl[k] ** 2) for k in range(N)]) >= 0
        )
        opti.subject_to(ca.vertcat(*terms["cones"]) >= 0)
        smax = r.step_length_max_m - o.step_length_margin_m
        opti.subject_to(opti.bounded(0.05, ca.vertcat(*terms["lengths"]), smax))
        opti.subject_to(ca.vertcat(*terms["swing"]) >= r.min_swing_time_s + o.swing_time_margin_s)
        opti.subject_to(T[0] >= H + 0.01)
        opti.subject_to(opti.bounded(0.05, T, 3.0))
        for k in range(N):
            for j in range(4):
                fx = P["hint"][k, 0] + u[k] * P["e"][k, 0]
                fy = P["hint"][k, 1] + u[k] * P["e"][k, 1]
                row = P["edge_n"][k, 2 * j] * fx + P["edge_n"][k, 2 * j + 1] * fy
                opti.subject_to(row - P["edge_o"][k, j] >= po.foot_margin_m)
        opti.subject_to(opti.bounded(-o.foothold_shift_max_m, u, o.foothold_shift_max_m))
        opti.subject_to(opti.bounded(r.leg_length_min_m, h, r.leg_length_max_m))
        opti.subject_to(opti.bounded(-o.slope_max, sl, o.slope_max))
        opti.subject_to(opti.bounded(o.velocity_min_mps, v, o.velocity_max_mps))

    def _objective(self, X, P, dvs):
        """The keyframe NLP's objective on the collocation variables."""
        N, r, o = self.n_steps, self.robot, self.options
        v, h, sl, u, rmin = X["v"], X["h"], X["slope"], X["u"], X["rmin"]
        vref = P["v_ref"]
        vfull = ca.vertcat(v, 0.0)
        J = o.speed_weight * ((ca.sum1(v) / (N - 1) - vref) / V_SCALE_MPS) ** 2
        J += 0.2 * o.speed_weight * ca.sumsqr((v - vref) / V_SCALE_MPS) / (N - 1)
        J += o.velocity_smoothness_weight * ca.sumsqr(ca.diff(vfull) / V_SCALE_MPS) / (N - 1)
        J += o.height_smoothness_weight * ca.sumsqr(ca.diff(h) / H_SCALE_M) / (N - 1)
        J += o.height_tracking_weight * ca.sumsqr((h - r.apex_height_m) / H_SCALE_M) / N
        J += o.slope_weight * ca.sumsqr((sl - P["slope_ref"]) / SLOPE_SCALE) / N
        J += o.foothold_weight * ca.sumsqr(u / FOOT_SCALE_M) / N
        J += o.slope_smoothness_weight * ca.sumsqr(ca.diff(sl) / SLOPE_SCALE) / (N - 1)
        dv_ref = recoverable_push(vref, r.apex_height_m, 0.2, r)
        J -= P["w_rob"] * (0.5 * rmin + 0.5 * ca.sum1(dvs) / (N - 1)) / dv_ref
        return J

    def solve(
        self,
        terrain: Terrain,
        hints: list[FootholdHint],
        warm_start: KeyframeDesign,
        *,
        speed_mps: float = 0.6,
        robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
        stretch_s: np.ndarray | None = None,
        slope_ref: np.ndarray | None = None,
    ) -> CollocationResult:
        """Solve over ``terrain`` along ``hints``, warm-started from a keyframe design
        (its orbits sampled at the nodes)."""
        N = self.n_steps
        if len(hints) != N:
            raise InvalidParameterError(f"{len(hints)} hints for a {N}-step collocation problem")
        opti, P, X = self.opti, self.P, self.X
        values = self._parameter_values(terrain, hints, stretch_s, slope_ref)
        values.update(v_ref=float(speed_mps), w_rob=float(robustness_weight))
        s_hint = values["s_hint"]
        init = self._sampled_orbits(warm_start, s_hint)
        run = solve_opti(
            opti, [(P[k], val) for k, val in values.items()], [(X[k], v) for k, v in init.items()]
        )
        value = run.value
        return CollocationResult(
            status=run.status,
            success=run.success,
            solve_seconds=run.seconds,
            iterations=run.iterations,
            objective=float(value(self._J)),
            durations_s=np.asarray(value(X["T"]), float).ravel(),
            apex_velocity_mps=np.append(np.asarray(value(X["v"]), float).ravel(), 0.0),
            foot_path_m=s_hint + np.asarray(value(X["u"]), float).ravel(),
            max_defect=float(np.max(np.abs(np.asarray(value(self._defects), float)))),
        )

    def _parameter_values(self, terrain, hints, stretch_s, slope_ref) -> dict:
        """Values of the parameters that depend on the terrain and the path (not the goals)."""
        N = self.n_steps
        hint = np.array([[hh.x_m, hh.y_m] for hh in hints])
        e, _ = heading_frames([hh.heading_rad for hh in hints])
        s_hint = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(hint, axis=0), axis=1))])
        blocks = [terrain.blocks[hh.block_index] for hh in hints]
        z_hint = np.array([b.height_at(*hint[k]) for k, b in enumerate(blocks)])
        dz_du = np.array(
            [b.plane[0] * e[k, 0] + b.plane[1] * e[k, 1] for k, b in enumerate(blocks)]
        )
        edges = [inward_edges(b.corners_W[:, :2]) for b in blocks]
        nse = []
        for k, b in enumerate(blocks):
            n = b.normal_W
            nse.append((n[0] * e[k, 0] + n[1] * e[k, 1], n[2]))
        if slope_ref is None:
            slope_ref = np.zeros(N)
            for k in range(N):
                a, c = max(k - 1, 0), min(k + 1, N - 1)
                ds = s_hint[c] - s_hint[a]
                slope_ref[k] = (z_hint[c] - z_hint[a]) / ds if ds > 1e-9 else 0.0
        return {
            "s_hint": s_hint,
            "hint": hint,
            "e": e,
            "z_hint": z_hint,
            "dz_du": dz_du,
            "edge_n": np.array([en.reshape(-1) for en, _ in edges]),
            "edge_o": np.array([eo for _, eo in edges]),
            "normal_se": np.array(nse),
            "slope_ref": slope_ref,
            "stretch": np.full(N, 0.005) if stretch_s is None else np.asarray(stretch_s, float),
        }

    def _sampled_orbits(self, d: KeyframeDesign, s_hint: np.ndarray) -> dict:
        """Initial values: the closed-form orbits of the design ``d`` sampled at the nodes."""
        N, M = self.n_steps, self.intervals
        g = self.robot.gravity_mps2
        xs, xds, Ts = np.empty(N * M + 1), np.empty(N * M + 1), np.empty(N)
        f = s_hint + d.foot_shift_m[:, 0]
        for k in range(N):
            w = np.sqrt(g / d.apex_height_m[k])
            vk = d.apex_velocity_mps[k]
            s0 = 0.0 if k == 0 else d.transition_before_m[k - 1]
            if k < N - 1:
                s1 = d.transition_after_m[k]
                tau0 = float(orbit_time(vk, w, 0.0, s0))
                Ts[k] = float(orbit_time(vk, w, s0, s1))
                tau = tau0 + np.linspace(0.0, Ts[k], M + 1)
                sk, sdk = vk / w * np.sinh(w * tau), vk * np.cosh(w * tau)
            else:
                Ts[k] = np.log(abs(s0) / 0.02) / w
                tau = np.linspace(0.0, Ts[k], M + 1)
                sk, sdk = s0 * np.exp(-w * tau), -w * s0 * np.exp(-w * tau)
            xs[k * M : (k + 1) * M + 1] = f[k] + sk
            xds[k * M : (k + 1) * M + 1] = sdk
        return {
            "x": xs,
            "xd": xds,
            "T": Ts,
            "u": d.foot_shift_m[:, 0],
            "h": d.apex_height_m,
            "slope": d.slope,
            "v": d.apex_velocity_mps[:-1],
            "rmin": 0.0,
        }


COLLOCATION_CACHE_SIZE = 8
"""Most :class:`CollocationNlp` instances :func:`get_collocation_nlp` keeps (least recently
used go first)."""


@lru_cache(maxsize=COLLOCATION_CACHE_SIZE)
def get_collocation_nlp(
    n_steps: int,
    intervals: int = 10,
    robot: RobotDescription = DEFAULT_ROBOT,
    planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
) -> CollocationNlp:
    """The cached :class:`CollocationNlp` of this size (built on first use; the
    :data:`COLLOCATION_CACHE_SIZE` most recently used are kept)."""
    return CollocationNlp(n_steps, intervals, robot, planner_options, options)


def solve_collocation(
    terrain: Terrain,
    hints: list[FootholdHint],
    warm_start: KeyframeDesign,
    *,
    intervals: int = 10,
    speed_mps: float = 0.6,
    robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
    robot: RobotDescription = DEFAULT_ROBOT,
    planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    stretch_s: np.ndarray | None = None,
) -> CollocationResult:
    """Solve the direct-collocation baseline (problem cached per size)."""
    nlp = get_collocation_nlp(len(hints), intervals, robot, planner_options, options)
    return nlp.solve(
        terrain,
        hints,
        warm_start,
        speed_mps=speed_mps,
        robustness_weight=robustness_weight,
        stretch_s=stretch_s,
    )
