"""Reduced-order closed loop of one step: the policy (with Eq. 14) on the exact pendulum.

From an initial state ``(q0, q0')`` the controller is evaluated at the start of
every stage and its ``(omega, tau)`` held constant until the next stage position;
each stage is propagated exactly by :func:`psp_opt.control.dp.stage_transition`.
If ``q0`` lies between two stage positions, the first segment runs from ``q0`` to
the next stage position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psp_opt.control.boundary_layer import BoundaryLayerController
from psp_opt.control.dp import stage_cost, stage_transition, terminal_cost
from psp_opt.control.policy import Policy
from psp_opt.errors import InvalidParameterError
from psp_opt.validation import finite

_SNAP_M = 1e-9

RECOVERY_FORMAT = "psp-recovery/1"
"""Format tag of :func:`recovery_document`."""


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """One closed-loop step of the reduced-order model.

    Attributes:
        x_m: (M+1,) positions at the segment boundaries (m): the initial position, then
            the stage positions up to the transition (fewer if the CoM turned back).
        xdot_mps: (M+1,) signed velocities there (m/s).
        omega: (M,) omega held over each segment (1/s).
        tau_nm: (M,) flywheel moment held over each segment (N m).
        sigma: (M+1,) manifold value at each boundary (m^4/s^2).
        cost: J of Eq. (13) on this trajectory: ``sum_i eta^i L_i + alpha (v_M - v_des)^2``
            (``inf`` if not completed).
        recovered: the trajectory reached the transition with ``|sigma| <= epsilon``.
        completed: False if the CoM turned back before the transition.
        entry_index: first boundary index with ``|sigma| <= epsilon`` from which it stays
            inside up to the end, or None.
        epsilon: bundle half-width used (m^4/s^2).
    """

    x_m: np.ndarray
    xdot_mps: np.ndarray
    omega: np.ndarray
    tau_nm: np.ndarray
    sigma: np.ndarray
    cost: float
    recovered: bool
    completed: bool
    entry_index: int | None
    epsilon: float

    def to_dict(self) -> dict:
        """The ``trajectory`` block of psp-recovery/1 (lists)."""
        return {
            "x": self.x_m.tolist(),
            "xdot": self.xdot_mps.tolist(),
            "omega": self.omega.tolist(),
            "tau_y": self.tau_nm.tolist(),
            "sigma": self.sigma.tolist(),
        }


def recovery_document(policy: Policy, result: ClosedLoopResult, initial, build_s: float) -> dict:
    """The psp-recovery/1 JSON document of one closed-loop step.

    Keys: ``format``, ``mass`` (kg), ``gravity`` (m/s^2), ``parameters`` (the policy's DP
    parameters; ``stages`` = [start, stop, step] in m, ``weights`` alpha, beta, gamma1,
    gamma2), ``initial`` ([x m, xdot m/s]), ``trajectory`` (:meth:`ClosedLoopResult.to_dict`),
    ``cost`` (None if infinite), ``recovered`` and ``build_seconds`` (the policy's build, s).
    """
    p = policy.parameters
    return {
        "format": RECOVERY_FORMAT,
        "mass": p.mass_kg,
        "gravity": p.gravity_mps2,
        "parameters": {
            "axis": p.axis,
            "foot": p.foot_m,
            "omega_ref": p.omega_ref,
            "apex_velocity": p.apex_velocity_mps,
            "omega_range": list(p.omega_range),
            "tau_range": list(p.tau_range),
            "stages": [p.stage_start_m, p.stage_stop_m, p.stage_step_m],
            "epsilon": p.epsilon,
            "discount": p.discount,
            "weights": {"alpha": p.alpha, "beta": p.beta, "gamma1": p.gamma1, "gamma2": p.gamma2},
        },
        "initial": [float(initial[0]), float(initial[1])],
        "trajectory": result.to_dict(),
        "cost": result.cost if math.isfinite(result.cost) else None,
        "recovered": result.recovered,
        "build_seconds": build_s,
    }


def segment_positions(policy: Policy, q0: float) -> np.ndarray:
    """``[q0, stage positions strictly after q0 ...]`` (m), validating q0 against the stages."""
    q0 = finite("initial position", q0)
    d = policy.direction
    stages = policy.stages_m
    first, last = float(stages[0]), float(stages[-1])
    if not (d * first - _SNAP_M <= d * q0 < d * last - _SNAP_M):
        raise InvalidParameterError(
            f"initial position {q0} m lies outside the stage range [{first}, {last}) of the policy"
        )
    after = stages[d * stages > d * q0 + _SNAP_M]
    return np.concatenate(([q0], after))


def check_initial_speed(policy: Policy, qdot0: float) -> float:
    """Validate the initial velocity against the state grid; return the speed (m/s)."""
    qdot0 = finite("initial velocity", qdot0)
    speed = policy.direction * qdot0
    v = policy.states_mps
    if not v[0] <= speed <= v[-1]:
        raise InvalidParameterError(
            f"initial velocity {qdot0} m/s (speed {speed} along the direction of travel) lies "
            f"outside the state grid [{v[0]}, {v[-1]}] m/s"
        )
    return speed


def simulate_closed_loop(
    policy: Policy,
    x0: float,
    xdot0: float,
    *,
    boundary_layer: bool = True,
    epsilon: float | None = None,
) -> ClosedLoopResult:
    """Run the policy from (x0 (m), xdot0 (m/s)) to the step transition.

    Args:
        policy: DP policy of the step (either axis).
        x0, xdot0: initial state; must lie in the policy's stage range and state grid.
        boundary_layer: apply Eq. (14) inside ``|sigma| <= epsilon`` (else the raw policy).
        epsilon: bundle half-width (m^4/s^2); default the policy's parameter.

    Raises:
        InvalidParameterError: NaN, or an initial state outside the policy's grid.
    """
    p = policy.parameters
    eps = p.epsilon if epsilon is None else float(epsilon)
    xs = segment_positions(policy, x0)
    speed = check_initial_speed(policy, xdot0)
    d = policy.direction
    ctrl = BoundaryLayerController(policy, eps) if boundary_layer and eps > 0 else None

    speeds = [speed]
    omegas: list[float] = []
    taus: list[float] = []
    cost = 0.0
    completed = True
    for i in range(len(xs) - 1):
        xi, v = float(xs[i]), speeds[-1]
        w, t = ctrl(xi, d * v) if ctrl is not None else policy(xi, d * v)
        v1, ok = stage_transition(xi, xs[i + 1], v, w, p.pivot(t))
        if not bool(ok):
            completed = False
            break
        cost += p.discount**i * float(stage_cost(p, xi, xs[i + 1], v, w, t))
        omegas.append(float(w))
        taus.append(float(t))
        speeds.append(float(v1))
    m = len(speeds)
    x_m = np.asarray(xs[:m], dtype=float)
    xdot = d * np.asarray(speeds)
    sigma = np.asarray(p.sigma(x_m, xdot), dtype=float)
    if completed:
        cost += float(terminal_cost(p, speeds[-1]))
    else:
        cost = float("inf")
    inside = np.abs(sigma) <= eps
    entry = None
    if completed and inside[-1]:
        outside = np.flatnonzero(~inside)
        entry = int(outside[-1] + 1) if outside.size else 0
    return ClosedLoopResult(
        x_m=x_m,
        xdot_mps=xdot,
        omega=np.asarray(omegas),
        tau_nm=np.asarray(taus),
        sigma=sigma,
        cost=cost,
        recovered=bool(completed and inside[-1]),
        completed=completed,
        entry_index=entry,
        epsilon=eps,
    )


def final_speeds_from_stage(
    policy: Policy,
    start_stage: int,
    speeds,
    *,
    boundary_layer: bool = True,
    epsilon: float | None = None,
) -> np.ndarray:
    """Vectorised closed loop from stage node ``start_stage`` for many initial speeds.

    Same rules as :func:`simulate_closed_loop` (Eq. 14 with per-trajectory entry
    control). Returns the speeds (m/s) at the transition, NaN where the CoM turned back.
    """
    p = policy.parameters
    eps = p.epsilon if epsilon is None else float(epsilon)
    q = policy.stages_m
    d = policy.direction
    v = np.array(speeds, dtype=float)
    alive = np.isfinite(v)
    entry_w = np.full_like(v, np.nan)
    entry_t = np.full_like(v, np.nan)
    for n in range(start_stage, len(q) - 1):
        w, t = policy.lookup_many(np.full_like(v, q[n]), d * np.where(alive, v, 1.0))
        if boundary_layer and eps > 0:
            a = np.abs(p.sigma(q[n], v))
            inside = alive & (a <= eps)
            new = inside & np.isnan(entry_w)
            entry_w = np.where(new, w, entry_w)
            entry_t = np.where(new, t, entry_t)
            entry_w = np.where(inside, entry_w, np.nan)
            entry_t = np.where(inside, entry_t, np.nan)
            lam = np.where(inside, a / eps, 1.0)
            w = np.where(inside, lam * entry_w + (1 - lam) * p.omega_ref, w)
            t = np.where(inside, lam * entry_t + (1 - lam) * p.tau_ref, t)
        v1, ok = stage_transition(q[n], q[n + 1], np.where(alive, v, 1.0), w, p.pivot(t))
        alive &= ok
        v = np.where(alive, v1, np.nan)
    return v
