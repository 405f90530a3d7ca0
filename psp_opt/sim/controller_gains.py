"""Gains and weights of the whole-body QP (:class:`ControllerGains`), each with the runs that
set it.

The controller itself is :class:`psp_opt.sim.controller.WholeBodyController`.
"""

from __future__ import annotations

from dataclasses import dataclass

from psp_opt.errors import InvalidParameterError

REPLACEMENT_RULES = ("robust", "dcm", "none")
"""Values of :attr:`ControllerGains.replacement`."""


@dataclass(frozen=True)
class ControllerGains:
    """Gains and weights of the whole-body QP (SI units; weights dimensionless).

    Attributes:
        period_s: control period (s).
        com_kp, com_kd: CoM PD gains (1/s^2, 1/s).
        ori_kp, ori_kd: torso orientation PD gains (1/s^2, 1/s).
        swing_kp, swing_kd: swing-foot PD gains (1/s^2, 1/s).
        w_com, w_ori, w_swing, w_wheel: task weights. ``w_com`` is 200 (was 10): at 10 the
            QP's CoM acceleration missed its target by 1.0-1.1 m/s^2 RMS horizontally on the
            5-step convex walk of tests/test_sim_robust.py (the PD terms then held the CoM
            within 3 cm of the plan), at 50 by 0.5 and at 200 by 0.27-0.28 (CoM within 5-9
            mm, wheels under 171 rad/s); a recovery horizon's motion, which has no
            time-indexed plan to fall back on, needs the acceleration realised.
            ``w_ori`` is 0.2 (0.5 at ``w_com`` 10, 1.0 before that): at 0.5 with ``w_com`` 200 the
            QP still missed the horizon's CoM acceleration in pushed runs (a 10 N s backward push
            fell, recovered at 0.2). At ``w_com`` 10: with 1.0 the upright torso is bought with
            wheel momentum, 420-520 rad/s in the pushed test runs; with 0.1 the wheels do more of
            the CoM tracking, long walks drift (500-700 rad/s after 25 steps on convex ground) and
            pushes move the next foothold less. With 0.5 the tests' walks stay under 400 rad/s (the
            100 N lateral push of tests/test_sim_robust.py reaches 396) and 25-step walks under 300,
            the torso within 1 degree of upright.
        w_vdot, w_u, w_f: regularisation weights on vdot, u, f.
        wheel_kd: wheel speed damping (1/s) of the wheel task ``wdot = -wheel_kd w``
            (``wdot`` the wheel's acceleration relative to the torso), weight ``w_wheel``.
        wheel_momentum_gain: momentum management while walking (1/s): the CoM target leans
            so that gravity spins the wheels down at this rate (``_momentum_dump_offset``).
            0.25, with ``w_wheel`` 2e-4 (scaled with ``w_com``): the demo's 25-step circular
            walk (``psp demo``) saturated both wheels at 400 rad/s and fell at step 22
            without either, at step 25 with only one of them, and walked with both (wheels
            under 260 rad/s). With ``w_com`` 10 the lean made some walks fall.
        wheel_momentum_gain_standing: the same in the final double support (1/s), where the
            CoM target is also kept on the line between the feet (``_com_target``): without
            it the QP held the CoM 1-2 cm off that line with the wheels, which then spun up
            without end (the 25-step walks ended at 600-700 rad/s). 0.5: at 1.0 the torso
            tilted up to 0.46 rad while the demo's walk dumped 200 rad/s of wheel speed at
            its end, 0.34 at 0.5.
        wheel_momentum_offset_max_m: bound on that lean (m).
        wheel_limit_time_s: the wheels' speed-limit margin (s): towards its limit a wheel may
            get at most the torque that would bring it there in this time (so the torque that
            spins it further falls linearly to 0 at the limit; ``wheel_torque_bounds``).
        w_ff_force: weight (1/N^2; the tasks' residuals are in m/s^2 and rad/s^2) of the
            feedforward pulling each stance contact force towards that foot's planned force
            plus its share of the CoM feedback (``_planned_stance_forces``; off when the
            reference has no forces). 6e-3, scaled with ``w_com`` (3e-4 at ``w_com`` 10): on
            the tests' convex walk it brings the contact forces 31 % closer to the plan's
            (22.7 vs 32.6 N RMS), the CoM error unchanged (2.4 mm).
        w_ff_wheel: weight (1/(N m)^2) pulling the wheel motor torques towards the ones that
            exert the plan's flywheel torque on the torso (``planned_wheel_torques``). Small
            (2e-2, scaled with ``w_com``): 10x that brings them 24 % closer to the plan's
            (6.5 vs 8.7 N m RMS) on that walk.
        stance_kd: contact velocity damping (1/s) in the stance constraint.
        mu_margin: fraction of the friction coefficient used by the QP's friction pyramid
            (``pyramid_sides`` faces inscribed in the cone of ``mu_margin mu``: the largest
            planned ``|f_t| / f_n`` is ``mu_margin mu / cos(pi / sides)``).
        pyramid_sides: number of faces of that pyramid (4 or 8; 8 loses less of the cone and
            bounds the diagonal ratio, which 4 faces let reach ``sqrt 2 mu_margin mu``).
        f_normal_min_n, f_normal_max_n: normal force bounds of a stance foot (N).
        f_normal_hold_n: in double support the least normal force of each stance foot (N),
            so that a lightly loaded foot does not chatter on its contact; it ramps down to
            ``f_normal_min_n`` over ``liftoff_ramp_s`` before the foot's planned liftoff.
            Off by default (= ``f_normal_min_n``): with the soft landings it is not needed for
            the friction cone, and 15-25 N cost push margin (the demo plan fell at 130 N with
            it, recovered without).
        touchdown_ramp_s: a newly landed foot's friction limit grows from
            ``touchdown_mu_scale`` of the pyramid's to all of it over this time (s) (the QP
            does not ask the fresh contact for tangential force while its load builds up).
        touchdown_force_n: normal force that marks a touchdown (N) ...
        touchdown_height_m: ... or any contact force (> 1 N) with the foot centre less than
            this above its target (m).
        swing_clearance_m: swing apex above the highest obstacle (m).
        min_swing_time_s: shortest swing (s).
        step_adjust_gain: fraction of the predicted capture-point (DCM) error at touchdown
            added to the swing foot's target (0 = land exactly on the planned foothold).
        step_adjust_max_m: bound on that horizontal adjustment (m).
        step_adjust_deadband_m: predicted errors smaller than this are ignored (the QP's CoM
            tracking handles them); larger ones are corrected beyond it (m).
        foothold_margin_m: adjusted footholds stay this far inside the planned block (m).
        robust_dp: apply the first stage of the robust controller (its DP command as a CoM
            acceleration change, :mod:`psp_opt.sim.robust`) in single support, when the
            controller was given a :class:`~psp_opt.sim.robust.RobustLayer`.
        lateral_dp: the robust controller's lateral DP policies (``tau_x``, roll wheel).
        replacement: ``"robust"``: the robust controller's second stage (recovery horizons of
            footholds and switch times, :mod:`psp_opt.control.stepping`; the capture-point rule
            only on a step the controller gave up, logged); ``"dcm"``: the capture-point (DCM)
            rule above on every step; ``"none"``.
        replacement_min_m: re-placements smaller than this do not count as re-placed (m).
        retarget_until: swing progress (0..1) after which the capture-point rule no longer
            moves the swing target, so that the foot does not land moving sideways.
        retime_until: swing progress (0..1) up to which a recovery horizon's touchdown time
            and target are followed by stretching the swing (:func:`~psp_opt.sim.swing.retimed`);
            from then on a new target or time redirects the rest of the swing from the
            commanded foot state (:class:`~psp_opt.sim.swing.RedirectedSwing`: a push at
            mid-stance leaves less than half a swing, and a target frozen late in the swing
            landed the foot where the horizon did not put it, 0.16 s early).
    """

    period_s: float = 0.002
    com_kp: float = 60.0
    com_kd: float = 16.0
    ori_kp: float = 150.0
    ori_kd: float = 25.0
    swing_kp: float = 600.0
    swing_kd: float = 50.0
    w_com: float = 200.0
    w_ori: float = 0.2
    w_swing: float = 5.0
    w_wheel: float = 2e-4
    w_vdot: float = 1e-4
    w_u: float = 1e-6
    w_f: float = 1e-6
    wheel_kd: float = 1.0
    wheel_momentum_gain: float = 0.25
    wheel_momentum_gain_standing: float = 0.5
    wheel_momentum_offset_max_m: float = 0.03
    wheel_limit_time_s: float = 0.02
    w_ff_force: float = 6e-3
    w_ff_wheel: float = 2e-2
    stance_kd: float = 10.0
    mu_margin: float = 0.65
    pyramid_sides: int = 8
    f_normal_min_n: float = 5.0
    f_normal_max_n: float = 1500.0
    f_normal_hold_n: float = 5.0
    liftoff_ramp_s: float = 0.04
    touchdown_ramp_s: float = 0.04
    touchdown_mu_scale: float = 0.3
    touchdown_force_n: float = 15.0
    touchdown_height_m: float = 0.003
    swing_clearance_m: float = 0.06
    min_swing_time_s: float = 0.15
    step_adjust_gain: float = 1.0
    step_adjust_max_m: float = 0.25
    step_adjust_deadband_m: float = 0.08
    foothold_margin_m: float = 0.03
    robust_dp: bool = True
    lateral_dp: bool = True
    replacement: str = "robust"
    replacement_min_m: float = 0.01
    retarget_until: float = 0.7
    retime_until: float = 0.5

    def __post_init__(self) -> None:
        if self.replacement not in REPLACEMENT_RULES:
            raise InvalidParameterError(
                f"replacement must be one of {REPLACEMENT_RULES}, got {self.replacement!r}"
            )
