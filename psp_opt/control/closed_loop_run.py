"""The state of one reduced-order closed-loop run (:mod:`.closed_loop`) and its bookkeeping.

:class:`ClosedLoopRun` holds what the phases of the run share: the executed plan, the
simulated world (:class:`~psp_opt.control.world.WorldState`), the robust controller and its
live steps, the disturbances (which were applied, the force pulses acting) and the logs the
result is assembled from (samples, controls, disturbances, dual-support phases, warnings,
transition sigmas). The single-support integration
(:mod:`.closed_loop_single_support`), the dual-support phase (:mod:`.closed_loop_dual_support`)
and the result (:mod:`.closed_loop_result`) are functions of it.
"""

from __future__ import annotations

import math

import numpy as np

from psp_opt.control.closed_loop_types import ClosedLoopOptions, Disturbance
from psp_opt.control.robust_controller import RobustController
from psp_opt.control.world import WorldErrors, WorldState
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.limits import leg_outside, step_normal
from psp_opt.model.contact import Mode
from psp_opt.model.frames import heading_frame
from psp_opt.plan import Plan


def _check_forward_walk(plan: Plan) -> None:
    """:class:`InvalidParameterError` unless ``plan`` is a forward walk of >= 2 steps."""
    n = len(plan.steps)
    if n < 2:
        raise InvalidParameterError("the closed loop needs a plan of at least 2 steps")
    for st in plan.steps:
        if st.turnaround:
            raise InvalidParameterError(
                f"step {st.index} is a turnaround: the closed loop handles forward walks only"
            )
        if st.index < n - 1 and st.apex_velocity_mps <= 0.0:
            raise InvalidParameterError(
                f"step {st.index} has apex velocity {st.apex_velocity_mps}: the closed "
                f"loop handles forward walks only"
            )


class ClosedLoopRun:
    """The shared state of a closed-loop run along ``plan``.

    Attributes:
        nominal: the executed plan; ``robot``, ``terrain``: its robot and terrain.
        options: the :data:`~.closed_loop_types.ClosedLoopOptions`.
        world: the simulated world (true mass, friction, terrain, sensed state).
        mass_kg, gravity_mps2, mu: the world's mass, gravity and friction coefficient.
        disturbances: the :class:`Disturbance` items, timed ones first by time.
        applied: (per disturbance) whether it has been applied.
        push_positions_m: (per disturbance) the sagittal position (frame of its step) where
            a step-phase push starts, NaN for a timed one.
        pulses: the force pulses started so far, ``(t0_s, t1_s, force_W (3,) N)``.
        controller: the :class:`RobustController`; ``steps`` and ``events`` are its live
            steps and recovery events; ``epsilon`` (m^4/s^2), ``half_ds_s`` (per step, s)
            and ``ds_plan_s`` (per step, s or None) its bundle half-width and the half and
            planned durations of the dual-support phases.
        samples: rows ``(t, p, v, a, contacts, external force, forces or None, flywheel or
            None, lam)`` (s, m, m/s, m/s^2, step indices, N, (n, 3) N, (3,) N m, -).
        controls: rows ``(t, step, omega, tau_sagittal, tau_lateral)`` (s, -, 1/s, N m, N m).
        disturbance_log, dual_support_log: the documents' ``disturbances`` and
            ``closed_loop.dual_support`` entries; ``warnings``; ``sigma_at_transitions``.
    """

    def __init__(
        self,
        plan: Plan,
        disturbances: list[Disturbance],
        options: ClosedLoopOptions,
        world: WorldErrors | None = None,
    ):
        self.nominal, self.options = plan, options
        self.robot, self.terrain = plan.robot, plan.terrain
        self.world = WorldState(world, plan)  # the simulated world (mass, mu, terrain, sensor)
        self.mass_kg, self.gravity_mps2 = self.world.mass_kg, plan.robot.gravity_mps2
        self.mu = self.world.friction_coefficient
        _check_forward_walk(plan)
        n = len(plan.steps)
        self.disturbances = sorted(disturbances, key=lambda d: d.t_s if d.t_s is not None else -1.0)
        for d in self.disturbances:
            if d.step is not None and d.step > n - 2:
                raise InvalidParameterError(
                    f"push step {d.step} out of range: this plan has steps 0..{n - 2} "
                    f"before its final stop"
                )
        self.applied = [False] * len(self.disturbances)
        self.push_positions_m = [self._push_position_m(d) for d in self.disturbances]
        self.pulses: list[tuple[float, float, np.ndarray]] = []  # (t0, t1, F_W)
        self.controller = RobustController(plan, options)
        ctl = self.controller
        self.epsilon, self.half_ds_s, self.ds_plan_s = ctl.eps, ctl.half, ctl.ds_plan
        self.steps, self.events = ctl.steps, ctl.events
        self.samples: list[tuple] = []
        self.controls: list[tuple[float, int, float, float, float]] = []
        self.disturbance_log: list[dict] = []
        self.dual_support_log: list[dict] = []
        self.warnings: list[str] = []
        self.sigma_at_transitions: list[float] = []

    def normal(self, k: int) -> np.ndarray:
        """Contact normal (3,) of step k's foot on its block (the one limit computation's rule
        for a block index of -1: the block under the foot)."""
        st = self.steps[k]
        terrain = self.world.terrain if self.world.terrain is not None else self.nominal.terrain
        return step_normal(terrain, st.block, st.foot)

    def _push_position_m(self, d: Disturbance) -> float:
        """Sagittal position (frame of ``d.step``) of the plan at the push's phase (m)."""
        if d.step is None:
            return math.nan
        nom = self.nominal
        ss = [(a, b) for m, a, b, ks in nom.modes if m != Mode.DUAL and tuple(ks) == (d.step,)]
        st = nom.steps[d.step]
        e = heading_frame(st.heading_rad)[0]
        if not ss:
            return float(e @ st.foot_W[:2])
        ta, tb = ss[0]
        tp = ta + d.phase * (tb - ta)
        S = nom.samples
        xy = [np.interp(tp, S.t_s, S.com_W[:, i]) for i in (0, 1)]
        return float(e @ np.array(xy))

    def external_force_W(self, t: float) -> np.ndarray:
        """Sum (3,) of the force pulses active at time t (N, world frame)."""
        f = np.zeros(3)
        for t0, t1, fw in self.pulses:
            if t0 <= t < t1:
                f += fw
        return f

    def next_pulse_end_s(self, t: float) -> float:
        """End (s) of the first force pulse that ends after t; inf when none does."""
        ends = [t1 for _, t1, _ in self.pulses if t1 > t]
        return min(ends) if ends else math.inf

    def record(self, t, p, v, a, contacts, f_ext, forces=None, fly=None, lam=1.0) -> None:
        """Log a sample (see :attr:`samples`) and tell the world's sensor the true state."""
        self.samples.append(
            (float(t), p.copy(), v.copy(), a.copy(), contacts, f_ext.copy(), forces, fly, lam)
        )
        self.world.log(t, p, v)

    def check_leg(self, p, foot_W, k: int, t: float) -> None:
        """:class:`InfeasiblePlanError` when the leg of step ``k`` from its foot ``foot_W``
        to the CoM ``p`` ((3,) m, world frame) leaves the robot's range at ``t`` s."""
        leg = float(np.linalg.norm(p - foot_W))
        if leg_outside(leg, self.robot):
            raise self.leg_error(leg, k, t)

    def leg_error(self, leg_m: float, k: int, t: float) -> InfeasiblePlanError:
        """The error of step ``k``'s leg of ``leg_m`` m, outside the robot's range at ``t`` s."""
        r = self.robot
        return InfeasiblePlanError(
            f"leg length {leg_m:.3f} m at t = {t:.3f} s is outside "
            f"[{r.leg_length_min_m}, {r.leg_length_max_m}] m",
            constraint="leg_length",
            step=k,
        )

    def trigger(self, i: int, t: float, k: int, p, v) -> np.ndarray:
        """Apply disturbance i at time t during step k; returns the new velocity (3,) m/s
        (a force pulse starts and leaves it as it is)."""
        dd = self.disturbances[i]
        self.applied[i] = True
        st = self.steps[k]
        axis = st.e if dd.direction == "sagittal" else st.n
        if dd.is_force_pulse:
            fw = np.zeros(3)
            fw[:2] = dd.force_n * axis
            self.pulses.append((t, t + dd.duration_s, fw))
            self.disturbance_log.append(
                {
                    "t": float(t),
                    "force": fw.tolist(),
                    "duration": dd.duration_s,
                    "step": k,
                    "direction": dd.direction,
                    "force_n": dd.force_n,
                }
            )
            return v
        a_z = st.surface
        dv = np.zeros(3)
        # the impulse m_plan dv, on the world's mass
        dv[:2] = dd.delta_v_mps * self.robot.mass_kg / self.mass_kg * axis
        dv[2] = a_z.a * dv[0] + a_z.b * dv[1]
        self.disturbance_log.append(
            {
                "t": float(t),
                "delta_velocity": dv.tolist(),
                "step": k,
                "direction": dd.direction,
                "delta_v": dd.delta_v_mps,
            }
        )
        return v + dv
