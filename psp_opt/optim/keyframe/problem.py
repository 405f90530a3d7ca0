"""The keyframe / CoM-surface NLP for ``n_steps`` steps, built once (CasADi Opti).

:class:`KeyframeNlp` assembles the variables and parameters (:mod:`.variables`), the
constraint groups (:mod:`.constraints`) and the objective (:mod:`.objective`), and solves
from a warm start with :func:`psp_opt.optim.ipopt.solve_opti`.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.model.contact import Stance
from psp_opt.optim.ipopt import solve_opti
from psp_opt.optim.keyframe import constraints as C
from psp_opt.optim.keyframe.objective import objective
from psp_opt.optim.keyframe.options import (
    DEFAULT_NLP_OPTIONS,
    DEFAULT_PLANNER_OPTIONS,
    DEFAULT_ROBUSTNESS_WEIGHT,
    ConstraintViolation,
    KeyframeDesign,
    KeyframeNlpOptions,
    KeyframeSolution,
    ProblemData,
)
from psp_opt.optim.keyframe.robustness import replacement_margins
from psp_opt.optim.keyframe.variables import PAR_NAMES, VAR_NAMES, declare, problem_data
from psp_opt.planning.keyframes import FootholdHint
from psp_opt.planning.options import PlannerOptions
from psp_opt.robot import DEFAULT_ROBOT, RobotDescription
from psp_opt.terrain.blocks import Terrain

_IPOPT_PLUGIN = {
    "expand": True,
    "print_time": False,
    "error_on_fail": False,
    "detect_simple_bounds": True,
}


class KeyframeNlp:
    """The keyframe / CoM-surface NLP for ``n_steps`` steps, built once (CasADi Opti).

    Use :meth:`problem_data` to turn a terrain into parameters, :meth:`solve` to solve,
    :meth:`evaluate` to get the objective and constraint residuals of any design.
    """

    _var_names = VAR_NAMES
    _par_names = PAR_NAMES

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

    def _build(self) -> None:
        r, o, po = self.robot, self.options, self.planner_options
        opti = ca.Opti()
        self.opti = opti
        S = declare(opti, self.n_steps, o.stop_at_end, r.gravity_mps2, po.dual_support_half_s)
        self.X, self.P = S.X, S.P
        self._exprs = {"F": S.F, "zf": S.zf, "w": S.w}
        cs = C.ConstraintSet(opti)
        C.add_variable_bounds(cs, S, r, o, po)
        C.add_footholds_on_blocks(cs, S, po)
        sig, dvs = C.add_transitions(cs, S, r, o)
        C.add_step_geometry(cs, S, r, o)
        C.add_timing(cs, S, r, o)
        C.add_swing_clearance(cs, S, r, o)
        rows, per = replacement_margins(S, r, po.dual_support_half_s, po.foot_margin_m)
        if rows is None:  # two steps: no step with a re-placed next foot; rmin is free
            rows, per = ca.MX(0.0), None
        steps = np.repeat(np.arange(1, self.n_steps - 1), rows.numel() // max(self.n_steps - 2, 1))
        cs.add("robustness_epigraph", steps, rows - S.X["rmin"], 0.0, np.inf)
        J = objective(S, per, r, o)
        opti.minimize(J)
        self._J, self._sigma, self._push = J, sig, dvs
        opti.solver(
            "ipopt",
            _IPOPT_PLUGIN,
            {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(o.max_iterations),
                "tol": o.tolerance,
                "constr_viol_tol": 1e-9,
                "mu_strategy": "adaptive",
            },
        )
        xs = [S.X[k] for k in VAR_NAMES]
        ps = [S.P[k] for k in PAR_NAMES]
        self._eval = ca.Function("evaluate", xs + ps, [J, cs.expression(), sig]).expand()
        margins = per if per is not None else ca.MX(1, 4)
        self._margins = ca.Function("margins", xs[:-1] + ps, [ca.mmin(rows), margins]).expand()
        self._lb, self._ub = cs.bounds()
        self._group_index = cs.row_names()
        self._lb_param_dependent = ("leg_length",)

    @property
    def n_variables(self) -> int:
        """Number of scalar decision variables."""
        return int(self.opti.nx)

    @property
    def n_constraints(self) -> int:
        """Number of scalar constraint rows."""
        return int(self.opti.ng)

    def problem_data(
        self,
        terrain: Terrain,
        hints: list[FootholdHint],
        *,
        speed_mps: float = 0.6,
        robustness_weight: float = DEFAULT_ROBUSTNESS_WEIGHT,
        first_stance: Stance | str = Stance.RIGHT,
        stretch_s: np.ndarray | None = None,
        leg_extra_m: np.ndarray | None = None,
        mu_scale: np.ndarray | None = None,
    ) -> ProblemData:
        """Parameters of the NLP for ``terrain`` along ``hints`` (one per step).

        Args:
            speed_mps: mean apex speed goal (m/s, > 0: forward walking only).
            robustness_weight: weight of the recoverability term (>= 0).
            first_stance: stance foot of step 0 (a ``Stance`` or ``"right"`` / ``"left"``).
            stretch_s: (N,) dual-support retiming before each step (s) (default 0.005).
            leg_extra_m: (N-1,) extra leg margins per transition (m) (default 0).
            mu_scale: (N-1,) friction-cone scale per transition (default 1).
        """
        if len(hints) != self.n_steps:
            raise InvalidParameterError(
                f"{len(hints)} foothold hints for a {self.n_steps}-step problem"
            )
        return problem_data(
            self.options,
            terrain,
            hints,
            speed_mps=speed_mps,
            robustness_weight=robustness_weight,
            first_stance=first_stance,
            stretch_s=stretch_s,
            leg_extra_m=leg_extra_m,
            mu_scale=mu_scale,
        )

    def _x_args(self, d: KeyframeDesign, data: ProblemData, rmin: float | None = None) -> list:
        nv = self.n_steps - 1 if self.options.stop_at_end else self.n_steps
        x = [
            d.apex_velocity_mps[:nv],
            d.apex_height_m,
            d.slope,
            d.foot_shift_m[:, 0],
            d.foot_shift_m[1:, 1],
            d.lateral_offset_m,
            d.transition_after_m,
            d.transition_before_m,
        ]
        if rmin is None:  # the smallest row: the epigraph holds with equality
            rmin = float(self._margins(*x, *[data.params[k] for k in PAR_NAMES])[0])
        return [*x, rmin]

    def robustness_margins(self, design: KeyframeDesign, data: ProblemData) -> np.ndarray:
        """(N-2, 4) soft-minimum push (m/s) re-placing the next foot absorbs, per step
        k = 1..N-2 and direction (forward, backward, inward, outward; :mod:`.robustness`)."""
        x = self._x_args(design, data, 0.0)[:-1]
        out = self._margins(*x, *[data.params[k] for k in PAR_NAMES])[1]
        return np.asarray(out, float).reshape(-1, 4)

    def _evaluate(self, design: KeyframeDesign, data: ProblemData, rmin: float | None = None):
        args = self._x_args(design, data, rmin) + [data.params[k] for k in PAR_NAMES]
        J, g, sig = self._eval(*args)
        return float(J), self._violations(np.asarray(g).ravel(), 1e-6), np.asarray(sig).ravel()

    def evaluate(self, design: KeyframeDesign, data: ProblemData):
        """Objective, constraint residuals and sigma_0^max of ``design``.

        Returns ``(objective, violations, sigma)`` with the violated constraints (> 1e-6)
        sorted by amount, and sigma (N-1,) the Theorem's estimate per transition.
        """
        return self._evaluate(design, data)

    def _violations(self, g: np.ndarray, tol: float) -> tuple[ConstraintViolation, ...]:
        return C.violations(g, self._lb, self._ub, self._group_index, tol)

    def solve(self, data: ProblemData, warm_start: KeyframeDesign) -> KeyframeSolution:
        """Solve from ``warm_start`` with the parameters ``data`` (no rebuild)."""
        run = solve_opti(
            self.opti,
            [(self.P[name], data.params[name]) for name in PAR_NAMES],
            zip([self.X[name] for name in VAR_NAMES], self._x_args(warm_start, data), strict=True),
        )
        vals = {
            name: np.atleast_1d(np.asarray(run.value(self.X[name]), float)).ravel()
            for name in VAR_NAMES
        }
        v = vals["v"] if not self.options.stop_at_end else np.append(vals["v"], 0.0)
        lat = np.column_stack([vals["u"], np.append(0.0, vals["lat"])])
        lat[0, 1] = data.params["com0_lat"] - vals["D"][0]
        design = KeyframeDesign(
            apex_velocity_mps=v,
            apex_height_m=vals["h"],
            slope=vals["slope"],
            foot_shift_m=lat,
            lateral_offset_m=vals["D"],
            transition_after_m=vals["sp"],
            transition_before_m=vals["sm"],
        )
        J, viol, sig = self._evaluate(design, data, float(vals["rmin"][0]))
        return KeyframeSolution(
            design=design,
            status=run.status,
            success=run.success,
            solve_seconds=run.seconds,
            iterations=run.iterations,
            objective=J,
            violations=viol,
            recoverability=sig,
        )


__all__ = ["KeyframeNlp"]
