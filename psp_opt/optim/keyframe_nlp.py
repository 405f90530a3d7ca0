"""Keyframe and CoM-surface optimisation with CasADi + IPOPT (issue 4).

The heuristics of :func:`~psp_opt.planning.planner.plan_walk` (apex velocities scaled by
height changes, nominal apex heights, surfaces aimed at the next apex targets, footholds at
the block centres) are replaced by one small nonlinear programme over all steps. Its
solution becomes a list of :class:`~psp_opt.planning.planner.StepSpec` and goes through
:func:`~psp_opt.planning.planner.plan_from_steps`, so the result is the same
:class:`~psp_opt.plan.Plan` as the planner's, checked by the same code.

Model (exact, closed form; each step in its own heading frame ``e_k``, ``n_k``)
----------------------------------------------------------------------------------
The PIPM's horizontal dynamics ``p'' = w^2 (p - f)`` are isotropic, so in step ``k``'s
frame the sagittal and lateral offsets from the foot both follow ``x'' = w^2 x``. With the
lateral rule of the planner (the lateral velocity vanishes at the sagittal apex) a regular
step (apex velocity ``v > 0``) is, with ``tau`` the time from its apex::

    s(tau) = (v / w) sinh(w tau),        l(tau) = D cosh(w tau)

(``D``: lateral CoM offset from the foot at apex). Written with the sagittal offset ``s`` as
the independent variable (``q = w s / v``, ``c = sqrt(1 + q^2)``)::

    P = F + s e + D c n,     V = v c e + D w q n,     tau(s) = asinh(q) / w

A stopping last step (apex velocity 0, the lateral capture rule) moves on
``(s, l) = (S, L) e^{-w t}`` from its transition offsets ``(S, L)``.

Decision variables per step ``k``: apex velocity ``v_k``, apex height ``h_k`` (so
``w_k = sqrt(g/h_k)``), the CoM surface's slope along the heading ``slope_k`` (no lateral
slope, like the planner; its offset follows from the foot and ``h_k``), the foothold's
sagittal and lateral shift from the path point ``(u_k, lat_k)``, the lateral apex offset
``D_k``, and per transition ``k -> k+1`` its sagittal position in both frames
(``s+_k`` after apex ``k``, ``s-_k`` before apex ``k+1``). The initial CoM is over foot 0
sagittally and on the path centre line laterally.

Constraints (names as reported by :class:`~psp_opt.errors.InfeasiblePlanError`):

* ``orbit_intersection``: at each transition both orbits give the same CoM position and
  velocity (4 equations; with the energies keyed by the apex velocities this is the
  phase-space intersection of the planner, including the lateral rule and heading changes);
* ``com_height_continuity``: both CoM surfaces have the same height there;
* ``foothold_on_block``: the foot lies inside its block's top face by ``foot_margin_m``
  (4 linear edge constraints), and within ``foothold_shift_max_m`` of its path point;
* ``leg_length``: the dual-support phase is approximated by the transition and the states
  ``dual_support_half_s`` before it on the current arc and after it on the next one; both
  legs must be inside the leg range (with ``leg_margin_m``) at these three points; over a
  single-support arc the shortest leg is ``h / sqrt(1 + slope^2)`` (ignoring the lateral
  offset), bounded below;
* ``friction_cone``: the pendulum force (along the leg) at both ends of each
  single-support arc lies in the block's cone of ``mu (1 - friction_margin)``;
* ``vertical_velocity_jump``: the CoM's vertical velocity changes by
  ``(slope_{k+1} - slope_k) s'`` at a transition; the dual-support quintic makes that change
  within ``2 half`` s, so it is bounded (too large a jump drives the quintic towards free
  fall, unloading the feet and tilting their forces out of the cones);
* ``step_length_max``, ``step_width``: horizontal foot distances (the width across the new
  heading, as the planner measures it, so that its clamp never acts);
* ``min_swing_time``: ``tau(s+_k) - tau(s-_{k-1}) - 2 half - stretch_k`` (closed-form,
  smooth ``asinh``) at least ``min_swing_time_s`` plus a margin; ``stretch_k`` is the
  dual-support retiming the planner applies, taken from the warm start;
* ``swing_clearance``: the swing foot of step ``k`` (from foot ``k-1`` to ``k+1``) must clear
  the highest top-face point it passes over (block ``k`` and the edges it shares with blocks
  ``k-1`` and ``k+1``, and both footholds) by ``clearance_m``. Expressed on the CoM: at apex
  ``k``, a swing leg retracted to ``leg_length_min_m`` hanging below the CoM clears that
  height, ``z_f,k + h_k - l_min - clearance >= z_edge``. (Conservative: the real swing leg
  is inclined and reaches the edges away from the apex.)

Objective (each term normalised to O(1) per step): mean apex speed at ``speed_mps`` and
each apex speed near it; smooth apex velocities and heights (squared differences); CoM
surfaces that follow the terrain (Remark 1: apex heights near the nominal one and slopes
near the terrain's central-difference slope at each foothold); footholds near the path
points; and, with ``robustness_weight``, the recoverability margin of the paper's Theorem
before each transition, for a disturbance at apex (``x0`` = foot)::

    sigma_0^max_k = eps + (sqrt2/2) mu (x_trans - x0) |tau_min|,  mu = 2 sqrt2 v_k^2 / (m g)
                  = eps + 2 v_k^2 s+_k tau_max / (m g)

which is ``(v^2/w^2)`` times the exact largest orbital-energy change the flywheel can make
between apex and transition, ``2 w^2 tau_max s+ / (m g)``. Because sigma's scale grows with
``v^2``, maximising ``sigma_0^max`` itself would reward walking faster although a faster
walk absorbs *smaller* velocity pushes; the objective therefore uses the same bundle radius
expressed as the largest apex-speed push it absorbs, :func:`recoverable_push`
``dv_k = sqrt(v_k^2 + 2 s+_k tau_max / (m h_k)) - v_k`` (m/s), and rewards the smallest one
(epigraph variable) and the mean, both over ``dv_ref`` (the value at ``speed_mps``,
the nominal apex height and ``s+ = 0.2 m``). ``sigma_0^max`` is still reported.

The NLP is built once per (number of steps, robot, options) and cached; terrain, path,
stance sides, speed goal, robustness weight and tightening margins are parameters. Every
solve is warm-started from the heuristic plan (:func:`plan_walk`). After the solve the
CoM-surface offsets are re-derived by the planner's exact closed forms (a fixed point that
moves them by about the solver tolerance), then :func:`plan_from_steps` builds and checks
the plan. If that check fails on a constraint the NLP approximates (dual-support legs,
swing time with the actual retiming), the margins at the failing step are tightened and
the NLP is re-solved (at most ``max_tightenings`` times).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.pendulum import CoMSurface
from psp_opt.plan import Plan
from psp_opt.planning.arc import SingleSupportArc
from psp_opt.planning.keyframes import (
    FootholdHint,
    Keyframe,
    footholds_from_terrain,
    heading_unit,
)
from psp_opt.planning.lateral import clamp_step_width, lateral_foot
from psp_opt.planning.planner import (
    PlannerOptions,
    StepSpec,
    plan_from_steps,
    plan_walk,
)
from psp_opt.planning.transition import NextOrbit, find_transition, time_to_apex
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain
from psp_opt.validation import finite, non_negative, positive

DEFAULT_ROBUSTNESS_WEIGHT = 5.0
"""Default weight of the recoverable-push margin. Measured on convex, inclined and circular
25-step terrains: 0 lets the smallest margin fall below the heuristic plan's, 5 lifts it by
30-40 % above the heuristic's at a 3 % lower mean apex speed, 20 slows the walk by 20 %."""

V_SCALE_MPS = 0.1
"""Velocity scale of the objective's squared terms (m/s)."""
H_SCALE_M = 0.05
"""Height scale of the objective's squared terms (m)."""
SLOPE_SCALE = 0.2
"""Slope scale of the objective's squared terms."""
FOOT_SCALE_M = 0.1
"""Foothold-shift scale of the objective's squared terms (m)."""


@dataclass(frozen=True)
class KeyframeNlpOptions:
    """Weights, margins and solver settings of the keyframe NLP.

    Attributes:
        speed_weight: weight of the mean-apex-speed goal (each apex speed is also pulled
            towards the goal with a fifth of it).
        velocity_smoothness_weight: weight of squared consecutive apex-velocity changes.
        height_smoothness_weight: weight of squared consecutive apex-height changes.
        height_tracking_weight: weight of apex heights off the robot's nominal one.
        slope_weight: weight of surface slopes off the terrain slope (Remark 1).
        foothold_weight: weight of footholds off their path points.
        slope_smoothness_weight: weight of squared consecutive slope changes.
        velocity_min_mps, velocity_max_mps: bounds of the apex velocities (m/s).
        slope_max: bound of |slope|.
        foothold_shift_max_m: largest shift of a foothold from its path point, each axis (m).
        leg_margin_m: margin inside the leg-length range (m).
        step_length_margin_m: margin below ``step_length_max_m`` and inside the width range (m).
        swing_time_margin_s: margin above ``min_swing_time_s`` (s).
        friction_margin: the cone used is ``mu (1 - friction_margin)``.
        clearance_m: swing-foot clearance over block edges (m).
        vertical_velocity_jump_max_mps: largest change of the CoM's vertical velocity
            between the two surfaces at a transition, ``|slope_{k+1} - slope_k| s'`` (m/s);
            the dual-support quintic must make it within ``2 half`` seconds, and too large a
            jump drives its vertical acceleration towards free fall (unloaded, slipping feet).
        sigma_epsilon: ``eps`` of the Theorem's estimate ((m/s)^4 scaled, as sigma).
        stop_at_end: the last step stops over its foot (apex velocity 0).
        max_iterations: IPOPT iteration cap.
        tolerance: IPOPT ``tol``.
        max_tightenings: re-solves with tightened margins when the plan check fails.
    """

    speed_weight: float = 1.0
    velocity_smoothness_weight: float = 1.0
    height_smoothness_weight: float = 1.0
    height_tracking_weight: float = 1.0
    slope_weight: float = 0.2
    slope_smoothness_weight: float = 1.0
    foothold_weight: float = 0.1
    velocity_min_mps: float = 0.1
    velocity_max_mps: float = 1.5
    slope_max: float = 1.0
    foothold_shift_max_m: float = 0.15
    leg_margin_m: float = 0.01
    step_length_margin_m: float = 0.01
    swing_time_margin_s: float = 0.01
    friction_margin: float = 0.1
    clearance_m: float = 0.05
    vertical_velocity_jump_max_mps: float = 0.5
    sigma_epsilon: float = 2e-4
    stop_at_end: bool = True
    max_iterations: int = 500
    tolerance: float = 1e-9
    max_tightenings: int = 3

    def __post_init__(self) -> None:
        for name in (
            "speed_weight",
            "velocity_smoothness_weight",
            "height_smoothness_weight",
            "height_tracking_weight",
            "slope_weight",
            "foothold_weight",
            "leg_margin_m",
            "step_length_margin_m",
            "swing_time_margin_s",
            "clearance_m",
            "sigma_epsilon",
            "slope_smoothness_weight",
        ):
            non_negative(name, getattr(self, name))
        for name in ("velocity_min_mps", "velocity_max_mps", "slope_max", "tolerance"):
            positive(name, getattr(self, name))
        positive("foothold_shift_max_m", self.foothold_shift_max_m)
        if not 0.0 <= self.friction_margin < 1.0:
            raise InvalidParameterError(
                f"friction_margin must be in [0, 1), got {self.friction_margin}"
            )
        if self.velocity_min_mps >= self.velocity_max_mps:
            raise InvalidParameterError(
                f"velocity_min_mps ({self.velocity_min_mps}) must be < velocity_max_mps "
                f"({self.velocity_max_mps})"
            )
        if isinstance(self.max_iterations, bool) or int(self.max_iterations) < 1:
            raise InvalidParameterError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if int(self.max_tightenings) < 0:
            raise InvalidParameterError(f"max_tightenings must be >= 0, got {self.max_tightenings}")


DEFAULT_NLP_OPTIONS = KeyframeNlpOptions()
"""The default weights, margins and solver settings."""
DEFAULT_PLANNER_OPTIONS = PlannerOptions()
"""The planner's default options."""


@dataclass(frozen=True)
class KeyframeDesign:
    """Numeric values of the NLP's decision variables (N steps, N - 1 transitions).

    Attributes:
        apex_velocity_mps: (N,) apex velocities (m/s); 0 for a stopping last step.
        apex_height_m: (N,) CoM-surface height above each foot (m).
        slope: (N,) CoM-surface slopes along each heading.
        foot_shift_m: (N, 2) foot shift from its path point along (e_k, n_k) (m).
        lateral_offset_m: (N,) lateral CoM offset from the foot at apex, ``D_k`` (m); for a
            stopping last step its lateral offset at the transition, ``L`` (m).
        transition_after_m: (N-1,) sagittal offset ``s+_k`` of transition k from foot k (m).
        transition_before_m: (N-1,) sagittal offset ``s-_k`` of transition k from foot k+1
            in step k+1's frame (m) (``S`` for a stopping last step).
    """

    apex_velocity_mps: np.ndarray
    apex_height_m: np.ndarray
    slope: np.ndarray
    foot_shift_m: np.ndarray
    lateral_offset_m: np.ndarray
    transition_after_m: np.ndarray
    transition_before_m: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.apex_velocity_mps.size)


@dataclass(frozen=True)
class ProblemData:
    """The numeric parameters of one NLP instance (a terrain and a path).

    Attributes:
        hints: the foothold hints (path points, headings, blocks), one per step.
        stance_left: (N,) +1 where the step's stance foot is the left one, else -1.
        params: parameter name -> array, in the shapes the NLP declares.
    """

    hints: tuple[FootholdHint, ...]
    stance_left: np.ndarray
    params: dict = field(repr=False)


@dataclass(frozen=True)
class ConstraintViolation:
    """One violated constraint at a point: name, step, amount (in the constraint's units)."""

    name: str
    step: int
    amount: float


@dataclass(frozen=True)
class KeyframeSolution:
    """Result of one NLP solve.

    Attributes:
        design: the decision variables at the returned point.
        status: IPOPT's return status.
        success: IPOPT converged.
        solve_seconds: wall time of the solve (perf_counter) (s).
        iterations: IPOPT iterations.
        objective: objective at the returned point.
        violations: constraints violated at the returned point (empty when feasible).
        recoverability: (N-1,) the Theorem's sigma_0^max before each transition.
    """

    design: KeyframeDesign
    status: str
    success: bool
    solve_seconds: float
    iterations: int
    objective: float
    violations: tuple[ConstraintViolation, ...]
    recoverability: np.ndarray


# ---------------------------------------------------------------------------------------
# closed forms shared by the NLP and the tests (work on floats and CasADi symbols alike)
# ---------------------------------------------------------------------------------------


def apex_orbit_state(foot_xy, e, n, v, w, lateral_offset, s):
    """Horizontal CoM state of a regular step at sagittal offset ``s`` from its foot.

    Args:
        foot_xy: (2,) foot (m); e, n: (2,) sagittal / lateral unit vectors of the heading.
        v: apex velocity (> 0, m/s); w: omega (1/s); lateral_offset: ``D`` (m).
        s: sagittal offset from the foot (m).

    Returns:
        ``(P, V)``: lists of two coordinates each, position (m) and velocity (m/s).
    """
    q = w * s / v
    c = ca.sqrt(1.0 + q * q)
    lat = lateral_offset * c
    ld = lateral_offset * w * q
    sd = v * c
    P = [foot_xy[i] + s * e[i] + lat * n[i] for i in range(2)]
    V = [sd * e[i] + ld * n[i] for i in range(2)]
    return P, V


def orbit_time(v, w, s0, s1):
    """Time (s) from sagittal offset ``s0`` to ``s1`` on the orbit of apex velocity ``v > 0``.

    ``s = (v / w) sinh(w tau)`` gives ``tau = asinh(w s / v) / w`` (smooth; equal to
    ``ln(q + sqrt(1 + q^2)) / w``).
    """
    return (ca.asinh(w * s1 / v) - ca.asinh(w * s0 / v)) / w


def recoverability_sigma(v, s_after, robot: RobotDescription, epsilon: float):
    """The Theorem's sigma_0^max = eps + 2 v^2 (x_trans - x0) tau_max / (m g), x0 at apex."""
    return epsilon + 2.0 * v * v * s_after * robot.flywheel_torque_max_nm / robot.weight_n


def recoverable_push(v, h, s_after, robot: RobotDescription):
    """Largest apex-speed push (m/s) the flywheel alone absorbs before the transition.

    The flywheel at ``tau_max`` changes the orbital energy between apex and transition by at
    most ``2 w^2 s+ tau_max / (m g) = 2 s+ tau_max / (m h)``; a push from ``v`` to ``v + dv``
    at apex adds ``(v + dv)^2 - v^2`` to it, so ``dv = sqrt(v^2 + 2 s+ tau_max/(m h)) - v``.
    This is the Theorem's bundle radius expressed as a velocity: unlike ``sigma_0^max``, whose
    scale grows with ``v^2``, it does not reward walking faster (it shrinks with ``v``).
    Works on floats, numpy arrays and CasADi expressions.
    """
    gain = 2.0 * s_after * robot.flywheel_torque_max_nm / (robot.mass_kg * h)
    sqrt = ca.sqrt if isinstance(v, ca.MX | ca.SX | ca.DM) else np.sqrt
    return sqrt(v * v + gain) - v


# ---------------------------------------------------------------------------------------
# the NLP
# ---------------------------------------------------------------------------------------


class KeyframeNlp:
    """The keyframe / CoM-surface NLP for ``n_steps`` steps, built once (CasADi Opti).

    Use :meth:`problem_data` to turn a terrain into parameters, :meth:`solve` to solve,
    :meth:`evaluate` to get the objective and constraint residuals of any design.
    """

    def __init__(
        self,
        n_steps: int,
        robot: RobotDescription = DEFAULT_ROBOT,
        planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
        options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    ) -> None:
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 2:
            raise InvalidParameterError(f"the optimiser needs at least 2 steps, got {n_steps!r}")
        self.n_steps = n_steps
        self.robot = robot
        self.planner_options = planner_options
        self.options = options
        t0 = time.perf_counter()
        self._build()
        self.build_seconds = time.perf_counter() - t0

    # ---- construction --------------------------------------------------------------------
    def _build(self) -> None:
        N = self.n_steps
        r, o, po = self.robot, self.options, self.planner_options
        g = r.gravity_mps2
        H = po.dual_support_half_s
        stop = o.stop_at_end
        nv = N - 1 if stop else N  # steps with a free apex velocity
        opti = ca.Opti()
        self.opti = opti
        X = {
            "v": opti.variable(nv),
            "h": opti.variable(N),
            "slope": opti.variable(N),
            "u": opti.variable(N),
            "lat": opti.variable(N - 1),
            "D": opti.variable(N),
            "sp": opti.variable(N - 1),
            "sm": opti.variable(N - 1),
            "rmin": opti.variable(),
        }
        P = {
            "hint": opti.parameter(N, 2),
            "e": opti.parameter(N, 2),
            "plane": opti.parameter(N, 3),
            "edge_n": opti.parameter(N, 8),
            "edge_o": opti.parameter(N, 4),
            "normal": opti.parameter(N, 3),
            "clear_z": opti.parameter(N),
            "slope_ref": opti.parameter(N),
            "stretch": opti.parameter(N),
            "left": opti.parameter(N),
            "leg_extra": opti.parameter(N - 1),
            "mu_scale": opti.parameter(N - 1),
            "jump_max": opti.parameter(N - 1),
            "com0_lat": opti.parameter(),
            "v_ref": opti.parameter(),
            "w_rob": opti.parameter(),
        }
        self.X, self.P = X, P
        self._groups: list[tuple[str, list[int], ca.MX, np.ndarray, np.ndarray]] = []

        def add(name, steps, expr, lb, ub):
            expr = ca.vertcat(*expr) if isinstance(expr, list) else expr
            m = expr.shape[0]
            lb = np.broadcast_to(np.asarray(lb, float), (m,)).copy()
            ub = np.broadcast_to(np.asarray(ub, float), (m,)).copy()
            self._groups.append((name, list(steps), expr, lb, ub))
            opti.subject_to(opti.bounded(lb, expr, ub))

        v = [X["v"][k] for k in range(nv)] + ([0.0] if stop else [])
        h = [X["h"][k] for k in range(N)]
        sl = [X["slope"][k] for k in range(N)]
        w = [ca.sqrt(g / h[k]) for k in range(N)]
        e = [[P["e"][k, 0], P["e"][k, 1]] for k in range(N)]
        nn = [[-P["e"][k, 1], P["e"][k, 0]] for k in range(N)]
        # foot 0 lateral: the CoM starts on the path (its lateral offset com0_lat from it)
        lat = [P["com0_lat"] - X["D"][0]] + [X["lat"][k] for k in range(N - 1)]
        F = [
            [P["hint"][k, i] + X["u"][k] * e[k][i] + lat[k] * nn[k][i] for i in range(2)]
            for k in range(N)
        ]
        zf = [
            P["plane"][k, 0] * F[k][0] + P["plane"][k, 1] * F[k][1] + P["plane"][k, 2]
            for k in range(N)
        ]
        D = [X["D"][k] for k in range(N)]
        sp = [X["sp"][k] for k in range(N - 1)]
        sm = [X["sm"][k] for k in range(N - 1)]
        self._exprs = {"F": F, "zf": zf, "w": w}

        # ---- variable bounds (reported as the constraints they stand for) ----------------
        add("apex_velocity_bounds", range(nv), X["v"], o.velocity_min_mps, o.velocity_max_mps)
        add(
            "apex_height",
            range(N),
            X["h"],
            r.leg_length_min_m + o.leg_margin_m,
            r.leg_length_max_m - o.leg_margin_m,
        )
        add("slope_bounds", range(N), X["slope"], -o.slope_max, o.slope_max)
        add("foothold_shift", range(N), X["u"], -o.foothold_shift_max_m, o.foothold_shift_max_m)
        add("foothold_shift", range(1, N), X["lat"], -0.5, 0.5)
        add("transition_branch", range(N - 1), X["sp"], 0.01, 0.6)
        s_last_max = -(po.stop_distance_m + 0.01) if stop else -0.01
        ub_sm = np.full(N - 1, -0.01)
        ub_sm[-1] = s_last_max
        add("transition_branch", range(1, N), X["sm"], -0.6, ub_sm)
        side_d = [-P["left"][k] * D[k] for k in range(N)]
        add("lateral_side", range(N), side_d, 0.0, 0.4)

        # ---- footholds on their blocks ----------------------------------------------------
        rows, steps = [], []
        for k in range(N):
            for j in range(4):
                rows.append(
                    P["edge_n"][k, 2 * j] * F[k][0]
                    + P["edge_n"][k, 2 * j + 1] * F[k][1]
                    - P["edge_o"][k, j]
                )
                steps.append(k)
        add("foothold_on_block", steps, rows, po.foot_margin_m, np.inf)

        # ---- transitions --------------------------------------------------------------------
        eq_rows, eq_steps, z_rows = [], [], []
        leg_rows, leg_steps, leg_hi = [], [], []
        fr_rows, fr_steps, pos_rows = [], [], []
        sigma, push, jump_rows = [], [], []
        lmin = r.leg_length_min_m + o.leg_margin_m
        lmax = r.leg_length_max_m - o.leg_margin_m
        mu = r.friction_coefficient * (1.0 - o.friction_margin)
        for k in range(N - 1):
            j = k + 1
            last_stop = stop and j == N - 1
            Pk, Vk = apex_orbit_state(F[k], e[k], nn[k], v[k], w[k], D[k], sp[k])
            if last_stop:
                S, L = sm[k], D[j]
                Pn = [F[j][i] + S * e[j][i] + L * nn[j][i] for i in range(2)]
                Vn = [-w[j] * (S * e[j][i] + L * nn[j][i]) for i in range(2)]
            else:
                Pn, Vn = apex_orbit_state(F[j], e[j], nn[j], v[j], w[j], D[j], sm[k])
            for i in range(2):
                eq_rows += [Pk[i] - Pn[i], Vk[i] - Vn[i]]
                eq_steps += [j, j]
            zk = zf[k] + h[k] + sl[k] * sp[k]
            zn = zf[j] + h[j] + sl[j] * sm[k]
            z_rows.append(zk - zn)
            # dual-support points: a (touchdown) on arc k, b (liftoff) on arc k+1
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
            pt = [Pk[0], Pk[1], zk]
            pb = [F[j][i] + s_b * e[j][i] + l_b * nn[j][i] for i in range(2)]
            pb.append(zf[j] + h[j] + sl[j] * s_b)
            feet3 = {k: [F[k][0], F[k][1], zf[k]], j: [F[j][0], F[j][1], zf[j]]}
            for pnt in (pa, pt, pb):
                for f in (k, j):
                    d = [pnt[i] - feet3[f][i] for i in range(3)]
                    leg_rows.append(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
                    leg_hi.append(P["leg_extra"][k])
                    leg_steps.append(f)
            for pnt, f in ((pa, k), (pb, j)):
                d = [pnt[i] - feet3[f][i] for i in range(3)]
                dn = sum(d[i] * P["normal"][f, i] for i in range(3))
                dd = d[0] ** 2 + d[1] ** 2 + d[2] ** 2
                ms = mu * P["mu_scale"][k]
                fr_rows.append((1.0 + ms * ms) * dn * dn - dd)
                pos_rows.append(dn)
                fr_steps.append(f)
            sigma.append(recoverability_sigma(v[k], sp[k], r, o.sigma_epsilon))
            push.append(recoverable_push(v[k], h[k], sp[k], r))
            jump_rows.append((sl[j] - sl[k]) * v[k] * ck / P["jump_max"][k])
        add("orbit_intersection", eq_steps, eq_rows, 0.0, 0.0)
        add("com_height_continuity", range(1, N), z_rows, 0.0, 0.0)
        add("vertical_velocity_jump", range(1, N), jump_rows, -1.0, 1.0)
        # leg lengths, with a per-transition extra margin (tightening) on both bounds
        legs = ca.vertcat(*leg_rows)
        extra = ca.vertcat(*leg_hi)
        add("leg_length", leg_steps, legs - (lmin + extra) ** 2, 0.0, np.inf)
        add("leg_length", leg_steps, (lmax - extra) ** 2 - legs, 0.0, np.inf)
        apex_rows = [h[k] ** 2 - lmin**2 * (1.0 + sl[k] ** 2) for k in range(N)]
        add("leg_length", range(N), apex_rows, 0.0, np.inf)
        add("friction_cone", fr_steps, fr_rows, 0.0, np.inf)
        add("friction_cone", fr_steps, pos_rows, 0.0, np.inf)

        # ---- footstep geometry ---------------------------------------------------------------
        smax = r.step_length_max_m - o.step_length_margin_m
        len_rows = [
            (F[k + 1][0] - F[k][0]) ** 2 + (F[k + 1][1] - F[k][1]) ** 2 for k in range(N - 1)
        ]
        add("step_length_max", range(1, N), len_rows, 0.0, smax**2)
        wid = [
            P["left"][k + 1] * sum(nn[k + 1][i] * (F[k + 1][i] - F[k][i]) for i in range(2))
            for k in range(N - 1)
        ]
        add(
            "step_width",
            range(1, N),
            wid,
            r.step_width_min_m + o.step_length_margin_m,
            r.step_width_max_m - o.step_length_margin_m,
        )

        # ---- timing ----------------------------------------------------------------------------
        t_rows, t_steps = [], []
        t_rows.append(orbit_time(v[0], w[0], 0.0, sp[0]) - H)
        t_steps.append(0)
        t_lb = [0.01]
        for k in range(1, N - 1):
            dur = orbit_time(v[k], w[k], sm[k - 1], sp[k])
            t_rows.append(dur - 2 * H - P["stretch"][k])
            t_steps.append(k + 1)  # the planner names the step whose foot swings in
            t_lb.append(r.min_swing_time_s + o.swing_time_margin_s)
        if not stop:
            dur = orbit_time(v[N - 1], w[N - 1], sm[N - 2], 0.0)
            t_rows.append(dur - H - P["stretch"][N - 1])
            t_steps.append(N - 1)
            t_lb.append(0.01)
        add("min_swing_time", t_steps, t_rows, np.array(t_lb), np.inf)

        # ---- swing clearance -------------------------------------------------------------------
        cl_rows, cl_steps = [], []
        for k in range(1, N - 1):
            top = zf[k] + h[k] - r.leg_length_min_m - o.clearance_m
            cl_rows += [top - P["clear_z"][k], top - zf[k - 1], top - zf[k + 1]]
            cl_steps += [k + 1] * 3
        if cl_rows:
            add("swing_clearance", cl_steps, cl_rows, 0.0, np.inf)

        # ---- robustness epigraph ---------------------------------------------------------------
        sig = ca.vertcat(*sigma)
        dvs = ca.vertcat(*push)
        add("recoverability_epigraph", range(N - 1), dvs - X["rmin"], 0.0, np.inf)

        # ---- objective -----------------------------------------------------------------------
        vref = P["v_ref"]
        vv = X["v"]
        J = o.speed_weight * ((ca.sum1(vv) / nv - vref) / V_SCALE_MPS) ** 2
        J += 0.2 * o.speed_weight * ca.sumsqr((vv - vref) / V_SCALE_MPS) / nv
        vfull = ca.vertcat(*v)
        J += o.velocity_smoothness_weight * ca.sumsqr(ca.diff(vfull) / V_SCALE_MPS) / (N - 1)
        J += o.height_smoothness_weight * ca.sumsqr(ca.diff(X["h"]) / H_SCALE_M) / (N - 1)
        J += o.height_tracking_weight * ca.sumsqr((X["h"] - r.apex_height_m) / H_SCALE_M) / N
        J += o.slope_weight * ca.sumsqr((X["slope"] - P["slope_ref"]) / SLOPE_SCALE) / N
        J += o.foothold_weight * ca.sumsqr(X["u"] / FOOT_SCALE_M) / N
        J += o.slope_smoothness_weight * ca.sumsqr(ca.diff(X["slope"]) / SLOPE_SCALE) / (N - 1)
        dv_ref = recoverable_push(vref, r.apex_height_m, 0.2, r)
        J -= P["w_rob"] * (0.5 * X["rmin"] + 0.5 * ca.sum1(dvs) / (N - 1)) / dv_ref
        opti.minimize(J)
        self._J = J
        self._sigma = sig
        self._push = dvs
        opti.solver(
            "ipopt",
            {
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "detect_simple_bounds": True,
            },
            {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(o.max_iterations),
                "tol": o.tolerance,
                "constr_viol_tol": 1e-9,
                "mu_strategy": "adaptive",
            },
        )
        xs = [X[k] for k in self._var_names]
        ps = [P[k] for k in self._par_names]
        g_all = ca.vertcat(*[grp[2] for grp in self._groups])
        self._eval = ca.Function("evaluate", xs + ps, [J, g_all, sig]).expand()
        self._lb = np.concatenate([grp[3] for grp in self._groups])
        self._ub = np.concatenate([grp[4] for grp in self._groups])
        self._group_index = []
        for name, steps, expr, _lb, _ub in self._groups:
            for i in range(expr.shape[0]):
                self._group_index.append((name, steps[i] if i < len(steps) else -1))
        self._lb_param_dependent = ("leg_length",)

    _var_names = ("v", "h", "slope", "u", "lat", "D", "sp", "sm", "rmin")
    _par_names = (
        "hint",
        "e",
        "plane",
        "edge_n",
        "edge_o",
        "normal",
        "clear_z",
        "slope_ref",
        "stretch",
        "left",
        "leg_extra",
        "mu_scale",
        "jump_max",
        "com0_lat",
        "v_ref",
        "w_rob",
    )

    @property
    def n_variables(self) -> int:
        return int(self.opti.nx)

    @property
    def n_constraints(self) -> int:
        return int(self.opti.ng)

    # ---- data -----------------------------------------------------------------------------
    def problem_data(
        self,
        terrain: Terrain,
        hints: list[FootholdHint],
        *,
        speed_mps: float = 0.6,
        robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
        first_stance: str = "right",
        stretch_s: np.ndarray | None = None,
        leg_extra_m: np.ndarray | None = None,
        mu_scale: np.ndarray | None = None,
    ) -> ProblemData:
        """Parameters of the NLP for ``terrain`` along ``hints`` (one per step).

        Args:
            speed_mps: mean apex speed goal (m/s, > 0: forward walking only).
            robustness_weight: weight of the recoverability term (>= 0).
            first_stance: stance foot of step 0.
            stretch_s: (N,) dual-support retiming before each step (s) (default 0.005).
            leg_extra_m: (N-1,) extra leg margins per transition (m) (default 0).
            mu_scale: (N-1,) friction-cone scale per transition (default 1).
        """
        N = self.n_steps
        if len(hints) != N:
            raise InvalidParameterError(f"{len(hints)} foothold hints for a {N}-step problem")
        v_ref = finite("speed_mps", speed_mps)
        if not 0.05 <= v_ref <= 2.0:
            raise InvalidParameterError(
                f"speed_mps must be in 0.05..2 m/s (forward walking), got {speed_mps}"
            )
        w_rob = non_negative("robustness_weight", robustness_weight)
        if first_stance not in ("left", "right"):
            raise InvalidParameterError(
                f"first_stance must be 'left' or 'right', got {first_stance!r}"
            )
        left0 = 1.0 if first_stance == "left" else -1.0
        left = np.array([left0 * (1.0 if k % 2 == 0 else -1.0) for k in range(N)])
        blocks = [terrain.blocks[hh.block_index] for hh in hints]
        hint = np.array([[hh.x_m, hh.y_m] for hh in hints])
        head = np.array([[math.cos(hh.heading_rad), math.sin(hh.heading_rad)] for hh in hints])
        plane = np.array([b.plane for b in blocks])
        edges = [_inward_edges(b.corners_W[:, :2]) for b in blocks]
        edge_n = np.array([en.reshape(-1) for en, _ in edges])
        edge_o = np.array([eo for _, eo in edges])
        normal = np.array([b.normal_W for b in blocks])
        zh = np.array([b.height_at(*hint[k]) for k, b in enumerate(blocks)])
        clear_z = np.array([_clearance_height(terrain, hints, k) for k in range(N)])
        slope_ref = np.zeros(N)
        for k in range(N):
            a, b = max(k - 1, 0), min(k + 1, N - 1)
            ds = float(np.linalg.norm(hint[b] - hint[a]))
            slope_ref[k] = (zh[b] - zh[a]) / ds if ds > 1e-9 else 0.0
        stretch = np.full(N, 0.005) if stretch_s is None else np.asarray(stretch_s, float)
        leg_extra = np.zeros(N - 1) if leg_extra_m is None else np.asarray(leg_extra_m, float)
        mus = np.ones(N - 1) if mu_scale is None else np.asarray(mu_scale, float)
        jump = np.full(N - 1, self.options.vertical_velocity_jump_max_mps)
        params = {
            "hint": hint,
            "e": head,
            "plane": plane,
            "edge_n": edge_n,
            "edge_o": edge_o,
            "normal": normal,
            "clear_z": clear_z,
            "slope_ref": slope_ref,
            "stretch": stretch,
            "left": left,
            "leg_extra": leg_extra,
            "mu_scale": mus,
            "jump_max": jump,
            "com0_lat": 0.0,
            "v_ref": v_ref,
            "w_rob": w_rob,
        }
        return ProblemData(tuple(hints), left, params)

    def _x_args(self, d: KeyframeDesign, rmin: float | None = None) -> list:
        nv = self.n_steps - 1 if self.options.stop_at_end else self.n_steps
        if rmin is None:
            dv = recoverable_push(
                d.apex_velocity_mps[:-1],
                d.apex_height_m[:-1],
                d.transition_after_m,
                self.robot,
            )
            rmin = float(np.min(dv))
        return [
            d.apex_velocity_mps[:nv],
            d.apex_height_m,
            d.slope,
            d.foot_shift_m[:, 0],
            d.foot_shift_m[1:, 1],
            d.lateral_offset_m,
            d.transition_after_m,
            d.transition_before_m,
            rmin,
        ]

    def evaluate(self, design: KeyframeDesign, data: ProblemData):
        """Objective, constraint residuals and sigma_0^max of ``design``.

        Returns ``(objective, violations, sigma)`` with the violated constraints (> 1e-6)
        sorted by amount, and sigma (N-1,) the Theorem's estimate per transition.
        """
        args = self._x_args(design) + [data.params[k] for k in self._par_names]
        J, g, sig = self._eval(*args)
        return float(J), self._violations(np.asarray(g).ravel(), 1e-6), np.asarray(sig).ravel()

    def _violations(self, g: np.ndarray, tol: float) -> tuple[ConstraintViolation, ...]:
        amount = np.maximum(self._lb - g, g - self._ub)
        bad = np.nonzero(amount > tol)[0]
        out = [
            ConstraintViolation(self._group_index[i][0], self._group_index[i][1], float(amount[i]))
            for i in bad
        ]
        return tuple(sorted(out, key=lambda c: -c.amount))

    def solve(self, data: ProblemData, warm_start: KeyframeDesign) -> KeyframeSolution:
        """Solve from ``warm_start`` with the parameters ``data`` (no rebuild)."""
        opti = self.opti
        for name in self._par_names:
            opti.set_value(self.P[name], data.params[name])
        for name, val in zip(self._var_names, self._x_args(warm_start), strict=True):
            opti.set_initial(self.X[name], val)
        opti.set_initial(opti.lam_g, 0)
        t0 = time.perf_counter()
        try:
            value = opti.solve_limited().value
        except RuntimeError:  # IPOPT gave up (e.g. infeasible): inspect the last iterate
            value = opti.debug.value
        seconds = time.perf_counter() - t0
        stats = opti.stats()
        vals = {
            name: np.atleast_1d(np.asarray(value(self.X[name]), float)).ravel()
            for name in self._var_names
        }
        N = self.n_steps
        v = vals["v"] if not self.options.stop_at_end else np.append(vals["v"], 0.0)
        design = KeyframeDesign(
            apex_velocity_mps=v,
            apex_height_m=vals["h"],
            slope=vals["slope"],
            foot_shift_m=np.column_stack([vals["u"], np.append(0.0, vals["lat"])]),
            lateral_offset_m=vals["D"],
            transition_after_m=vals["sp"],
            transition_before_m=vals["sm"],
        )
        lat = design.foot_shift_m.copy()
        lat[0, 1] = data.params["com0_lat"] - design.lateral_offset_m[0]
        design = replace(design, foot_shift_m=lat)
        args = self._x_args(design, float(vals["rmin"][0])) + [
            data.params[k] for k in self._par_names
        ]
        J, g, sig = self._eval(*args)
        viol = self._violations(np.asarray(g).ravel(), 1e-6)
        assert design.n_steps == N
        return KeyframeSolution(
            design=design,
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            solve_seconds=seconds,
            iterations=int(stats.get("iter_count", -1)),
            objective=float(J),
            violations=viol,
            recoverability=np.asarray(sig).ravel(),
        )


def _inward_edges(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals (4, 2) and offsets (4,) of a CCW quadrilateral's edges:
    ``normal_i . p - offset_i`` is the distance (m) of ``p`` inside edge ``i``."""
    edges = np.roll(xy, -1, axis=0) - xy
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    return inward, np.einsum("ij,ij->i", inward, xy)


def _clearance_height(terrain: Terrain, hints, k: int) -> float:
    """Highest top-face point the swing foot of step ``k`` passes over (m).

    Block ``k`` (all corners) and, of blocks ``k-1`` and ``k+1``, the corners on the edges
    they share with block ``k`` (all their corners if they share none).
    """
    bk = terrain.blocks[hints[k].block_index]
    zs = [float(bk.corners_W[:, 2].max())]
    for j in (k - 1, k + 1):
        if not 0 <= j < len(hints) or hints[j].block_index == hints[k].block_index:
            continue
        bj = terrain.blocks[hints[j].block_index]
        shared = [c[2] for c in bj.corners_W if bk.signed_margin(c[0], c[1]) >= -1e-6]
        zs.append(float(max(shared)) if shared else float(bj.corners_W[:, 2].max()))
    return max(zs)


# ---------------------------------------------------------------------------------------
# warm starts and conversion to the planner's types
# ---------------------------------------------------------------------------------------


def design_from_plan(
    plan: Plan, hints: list[FootholdHint], stop_at_end: bool = True
) -> KeyframeDesign:
    """The NLP variables of an existing plan (e.g. the heuristic one), as a warm start."""
    st = plan.steps
    N = len(st)
    v = np.array([s.apex_velocity_mps for s in st])
    h = np.array([s.apex_height_m for s in st])
    slope = np.empty(N)
    shift = np.empty((N, 2))
    D = np.array([s.lateral_apex_offset_m for s in st])
    sp = np.empty(N - 1)
    sm = np.empty(N - 1)
    for k, s in enumerate(st):
        e, n = heading_unit(s.heading_rad)
        slope[k] = s.surface.a * e[0] + s.surface.b * e[1]
        d = s.foot_W[:2] - np.array([hints[k].x_m, hints[k].y_m])
        shift[k] = (float(e @ d), float(n @ d))
    for k in range(N - 1):
        P = st[k].transition_com_W[:2]
        e0, _ = heading_unit(st[k].heading_rad)
        e1, n1 = heading_unit(st[k + 1].heading_rad)
        sp[k] = float(e0 @ (P - st[k].foot_W[:2]))
        sm[k] = float(e1 @ (P - st[k + 1].foot_W[:2]))
        if stop_at_end and k == N - 2:
            D[N - 1] = float(n1 @ (P - st[k + 1].foot_W[:2]))
    if stop_at_end:
        v[-1] = 0.0
    return KeyframeDesign(v, h, slope, shift, D, sp, sm)


def _plan_stretches(plan: Plan) -> np.ndarray:
    """Dual-support retiming (s) the planner applied before each step, (N,).

    Phase k spans ``[t_switch_k - half_k, t_switch_k + stretch_{k+1} + half_k]``, so
    ``stretch_{k+1} = liftoff_k + touchdown_{k+1} - 2 t_switch_k``.
    """
    st = plan.steps
    out = np.full(len(st), 0.005)
    for k in range(1, len(st)):
        t = st[k - 1].transition_time_s
        out[k] = st[k - 1].liftoff_time_s + st[k].touchdown_time_s - 2.0 * t
    return out


def analytic_warm_start(nlp: KeyframeNlp, data: ProblemData, speed_mps: float) -> KeyframeDesign:
    """A warm start without the planner: nominal keyframes, feet on the path points."""
    N = nlp.n_steps
    r = nlp.robot
    w = r.omega_nominal
    half_w = 0.5 * nlp.planner_options.step_width_m
    v = np.full(N, speed_mps)
    if nlp.options.stop_at_end:
        v[-1] = 0.0
    left = data.stance_left
    D = -left * 0.5 * half_w
    shift = np.column_stack([np.zeros(N), left * half_w])
    shift[0, 1] = -D[0]
    sp = np.full(N - 1, 0.2)
    sm = np.full(N - 1, -0.2)
    del w
    return KeyframeDesign(
        v, np.full(N, r.apex_height_m), data.params["slope_ref"].copy(), shift, D, sp, sm
    )


def specs_from_design(
    terrain: Terrain, hints, design: KeyframeDesign, robot: RobotDescription
) -> tuple[list[StepSpec], np.ndarray]:
    """StepSpecs (feet on their blocks, surfaces, keyframes) and the start CoM (3,) of a design."""
    specs = []
    for k, hh in enumerate(hints):
        e, n = heading_unit(hh.heading_rad)
        xy = (
            np.array([hh.x_m, hh.y_m])
            + design.foot_shift_m[k, 0] * e
            + design.foot_shift_m[k, 1] * n
        )
        block = terrain.blocks[hh.block_index]
        foot = np.array([xy[0], xy[1], block.height_at(*xy)])
        s = float(design.slope[k])
        c = foot[2] + design.apex_height_m[k] - s * float(e @ xy)
        surf = CoMSurface(s * e[0], s * e[1], c)
        kf = Keyframe(
            float(design.apex_velocity_mps[k]), float(design.apex_height_m[k]), hh.heading_rad
        )
        specs.append(StepSpec(foot, hh.block_index, surf, kf))
    e0, n0 = heading_unit(hints[0].heading_rad)
    f0 = specs[0].foot_W
    com0 = np.array([*(f0[:2] + design.lateral_offset_m[0] * n0), 0.0])
    com0[2] = specs[0].surface.height(com0[0], com0[1])
    del robot
    return specs, com0


def make_exact(
    specs: list[StepSpec],
    start_com_W: np.ndarray,
    robot: RobotDescription,
    first_stance: str,
    max_iterations: int = 50,
) -> list[StepSpec]:
    """Re-derive each surface's offset so it passes exactly through the actual transition.

    Runs the planner's forward recursion (closed-form transitions by
    :func:`find_transition`, the lateral rule) keeping each step's slope, apex velocity and
    sagittal foot, and moves the surface offset ``c`` (a fixed point with omega): the NLP
    meets height continuity to its tolerance, :func:`plan_from_steps` wants 1e-6 m.
    """
    g = robot.gravity_mps2
    out = [specs[0]]
    sp0 = specs[0]
    e0, _ = heading_unit(sp0.keyframe.heading_rad)
    w0 = sp0.surface.omega(sp0.foot_W, g)
    v0 = np.array(
        [sp0.keyframe.apex_velocity_mps * e0[0], sp0.keyframe.apex_velocity_mps * e0[1], 0.0]
    )
    v0[2] = sp0.surface.a * v0[0] + sp0.surface.b * v0[1]
    arc = SingleSupportArc(0.0, np.asarray(start_com_W, float), v0, sp0.foot_W, sp0.surface, w0)
    prev_heading = sp0.keyframe.heading_rad
    prev_foot = sp0.foot_W
    for k in range(1, len(specs)):
        sp = specs[k]
        kf = sp.keyframe
        e, n = heading_unit(kf.heading_rad)
        slope = sp.surface.a * e[0] + sp.surface.b * e[1]
        surf, foot = sp.surface, np.asarray(sp.foot_W, float).copy()
        stance = first_stance if k % 2 == 0 else ("left" if first_stance == "right" else "right")
        for _ in range(max_iterations):
            w = surf.omega(foot, g)
            nxt = NextOrbit(kf.heading_rad, float(e @ foot[:2]), w, kf.orbital_energy(w))
            t = find_transition(arc, nxt, prev_heading, step=k)
            P, V, _ = arc.state_at(t)
            T = time_to_apex(float(e @ (P[:2] - foot[:2])), float(e @ V[:2]), w, nxt.energy)
            l_f = lateral_foot(float(n @ P[:2]), float(n @ V[:2]), w, T)
            l_f, _ = clamp_step_width(
                l_f,
                float(n @ prev_foot[:2]),
                stance,
                robot.step_width_min_m,
                robot.step_width_max_m,
            )
            foot_xy = foot[:2] + (l_f - float(n @ foot[:2])) * n
            c_new = float(P[2] - slope * float(e @ P[:2]))
            moved = abs(c_new - surf.c) + float(np.max(np.abs(foot_xy - foot[:2])))
            surf = CoMSurface(slope * e[0], slope * e[1], c_new)
            foot = np.array([foot_xy[0], foot_xy[1], foot[2]])
            if moved < 1e-14:
                break
        w = surf.omega(foot, g)
        v_new = V.copy()
        v_new[2] = surf.a * V[0] + surf.b * V[1]
        arc = SingleSupportArc(0.0, P.copy(), v_new, foot, surf, w)
        kf_new = Keyframe(kf.apex_velocity_mps, surf.apex_height(foot), kf.heading_rad)
        out.append(StepSpec(np.asarray(sp.foot_W, float), sp.block_index, surf, kf_new))
        prev_heading, prev_foot = kf.heading_rad, foot
    return out


# ---------------------------------------------------------------------------------------
# top level
# ---------------------------------------------------------------------------------------

_NLP_CACHE: dict[tuple, KeyframeNlp] = {}


def get_nlp(
    n_steps: int,
    robot: RobotDescription = DEFAULT_ROBOT,
    planner_options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
) -> KeyframeNlp:
    """The cached :class:`KeyframeNlp` of this size, robot and options (built on first use)."""
    key = (n_steps, robot, planner_options, options)
    nlp = _NLP_CACHE.get(key)
    if nlp is None:
        nlp = KeyframeNlp(n_steps, robot, planner_options, options)
        _NLP_CACHE[key] = nlp
    return nlp


@dataclass(frozen=True)
class OptimizationResult:
    """An optimised plan with what the optimiser did.

    Attributes:
        plan: the plan (``plan.extra["optimizer"]`` holds the summary).
        specs: the steps given to :func:`plan_from_steps`.
        solution: the last NLP solve.
        warm_start: the warm-start design, and ``warm_start_objective`` its objective.
        heuristic_plan: the heuristic plan used as warm start (``None`` if it failed).
        tightenings: how many re-solves with tightened margins were needed.
    """

    plan: Plan
    specs: list[StepSpec]
    solution: KeyframeSolution
    warm_start: KeyframeDesign
    warm_start_objective: float
    heuristic_plan: Plan | None
    tightenings: int


def _raise_infeasible(sol: KeyframeSolution) -> None:
    v = sol.violations
    names = []
    for c in v:
        if c.name not in names:
            names.append(c.name)
    detail = "; ".join(f"{c.name} at step {c.step} by {c.amount:.3g}" for c in v[:6])
    more = f" (+{len(v) - 6} more)" if len(v) > 6 else ""
    raise InfeasiblePlanError(
        f"the keyframe NLP found no feasible point (IPOPT: {sol.status}); violated at the "
        f"returned point: {detail}{more}",
        constraint=",".join(names) if names else "nlp_not_converged",
        step=v[0].step if v else None,
    )


def optimize_plan_details(
    terrain: Terrain,
    n_steps: int | None = None,
    *,
    speed_mps: float = 0.6,
    robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
    robot: RobotDescription = DEFAULT_ROBOT,
    options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    nlp_options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    first_stance: str = "right",
    hints: list[FootholdHint] | None = None,
) -> OptimizationResult:
    """Optimise keyframes, surfaces and footholds over ``terrain``; see :func:`optimize_plan`."""
    if hints is None:
        if n_steps is None:
            raise InvalidParameterError("give n_steps or hints")
        hints = footholds_from_terrain(terrain, n_steps)
    elif n_steps is not None:
        hints = hints[:n_steps]
    N = len(hints)
    nlp = get_nlp(N, robot, options, nlp_options)
    heuristic = None
    try:
        heuristic = plan_walk(
            terrain,
            N,
            hints=list(hints),
            speed_mps=speed_mps,
            robot=robot,
            options=replace(options, check=False),
            first_stance=first_stance,
            stop_at_end=nlp_options.stop_at_end,
        )
    except InfeasiblePlanError:
        heuristic = None
    stretch = _plan_stretches(heuristic) if heuristic is not None else None
    data = nlp.problem_data(
        terrain,
        list(hints),
        speed_mps=speed_mps,
        robustness_weight=robustness_weight,
        first_stance=first_stance,
        stretch_s=stretch,
    )
    if heuristic is not None:
        warm = design_from_plan(heuristic, list(hints), nlp_options.stop_at_end)
    else:
        warm = analytic_warm_start(nlp, data, speed_mps)
    warm_obj, _, _ = nlp.evaluate(warm, data)
    leg_extra = np.zeros(N - 1)
    mu_scale = np.ones(N - 1)
    jump_max = data.params["jump_max"].copy()
    stretch_arr = data.params["stretch"].copy()
    last_error: InfeasiblePlanError | None = None
    total_seconds = 0.0
    total_iters = 0
    start = warm
    for attempt in range(int(nlp_options.max_tightenings) + 1):
        sol = nlp.solve(data, start)
        total_seconds += sol.solve_seconds
        total_iters += sol.iterations
        if not sol.success and sol.violations:
            _raise_infeasible(sol)
        specs, com0 = specs_from_design(terrain, hints, sol.design, robot)
        try:
            specs = make_exact(specs, com0, robot, first_stance)
            plan = plan_from_steps(
                terrain,
                specs,
                robot=robot,
                options=options,
                first_stance=first_stance,
                start_com_W=com0,
            )
        except InfeasiblePlanError as exc:
            last_error = exc
            k = exc.step if exc.step is not None else 0
            if exc.constraint in ("leg_length", "friction_cone", "flywheel_torque"):
                for j in (k - 1, k):
                    if 0 <= j < N - 1:
                        leg_extra[j] += 0.02
                        mu_scale[j] *= 0.85
                        jump_max[j] *= 0.6
            elif exc.constraint in ("min_swing_time", "phase_timing"):
                for j in (k - 1, k):
                    if 0 <= j < N:
                        stretch_arr[j] += 0.02
            else:
                raise
            params = dict(data.params)
            params.update(
                leg_extra=leg_extra.copy(),
                mu_scale=mu_scale.copy(),
                stretch=stretch_arr.copy(),
                jump_max=jump_max.copy(),
            )
            data = replace(data, params=params)
            start = sol.design
            continue
        summary = {
            "status": sol.status,
            "solve_seconds": total_seconds,
            "iterations": total_iters,
            "objective": sol.objective,
            "warm_start_objective": warm_obj,
            "warm_start": "plan_walk" if heuristic is not None else "analytic",
            "tightenings": attempt,
            "robustness_weight": float(robustness_weight),
            "speed_goal": float(speed_mps),
            "recoverability_sigma_max": sol.recoverability.tolist(),
            "n_variables": nlp.n_variables,
            "n_constraints": nlp.n_constraints,
            "build_seconds": nlp.build_seconds,
        }
        plan = replace(plan, extra={**plan.extra, "optimizer": summary})
        return OptimizationResult(plan, specs, sol, warm, warm_obj, heuristic, attempt)
    assert last_error is not None
    raise InfeasiblePlanError(
        f"the optimised design still fails the plan check after {nlp_options.max_tightenings} "
        f"tightenings: {last_error}",
        constraint=last_error.constraint,
        step=last_error.step,
    )


def optimize_plan(
    terrain: Terrain,
    n_steps: int | None = None,
    *,
    speed_mps: float = 0.6,
    robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
    robot: RobotDescription = DEFAULT_ROBOT,
    options: PlannerOptions = DEFAULT_PLANNER_OPTIONS,
    nlp_options: KeyframeNlpOptions = DEFAULT_NLP_OPTIONS,
    first_stance: str = "right",
    hints: list[FootholdHint] | None = None,
) -> Plan:
    """Plan a forward walk over ``terrain`` with optimised keyframes, surfaces and feet.

    Args:
        terrain: the terrain; its path gives the foothold hints (one block per step).
        n_steps: number of steps (>= 2).
        speed_mps: mean apex speed goal (m/s).
        robustness_weight: weight of the recoverability term (0 switches it off).
        robot: robot description (limits).
        options: planner options (dual-support half duration, foot margin, sampling).
        nlp_options: weights, margins and solver settings.
        first_stance: stance foot of step 0.
        hints: explicit foothold hints (default: the terrain's path).

    Returns:
        The :class:`Plan` from :func:`plan_from_steps`, with ``plan.extra["optimizer"]``
        = ``{"status", "solve_seconds", "iterations", "objective", ...}``.

    Raises:
        InfeasiblePlanError: the NLP has no feasible point (names the violated constraints
            and steps), or the plan check still fails after the tightenings.
        InvalidParameterError: bad arguments.
    """
    return optimize_plan_details(
        terrain,
        n_steps,
        speed_mps=speed_mps,
        robustness_weight=robustness_weight,
        robot=robot,
        options=options,
        nlp_options=nlp_options,
        first_stance=first_stance,
        hints=hints,
    ).plan


def swing_clearance_margins(plan: Plan, clearance_m: float = DEFAULT_NLP_OPTIONS.clearance_m):
    """The NLP's swing-clearance constraint evaluated on any plan, (N-2,) (m, >= 0 when met).

    For each step ``0 < k < N-1``: ``z_apex,k - l_min - clearance_m - max(edge height, foot
    heights k-1 and k+1)``, ``z_apex,k`` the CoM height at apex (surface over foot ``k``).
    """
    st = plan.steps
    hints = [
        FootholdHint(float(s.foot_W[0]), float(s.foot_W[1]), s.heading_rad, s.block_index)
        for s in st
    ]
    lmin = plan.robot.leg_length_min_m
    out = []
    for k in range(1, len(st) - 1):
        top = st[k].foot_W[2] + st[k].apex_height_m - lmin - clearance_m
        obstacle = max(
            _clearance_height(plan.terrain, hints, k), st[k - 1].foot_W[2], st[k + 1].foot_W[2]
        )
        out.append(top - obstacle)
    return np.array(out)
