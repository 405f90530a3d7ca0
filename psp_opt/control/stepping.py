"""Terrain-aware N-step foot re-placement: the second stage of the robust controller.

When a push takes the state outside the recoverability bundle R, the controller re-plans the
next N footholds *and* their touchdown (switch) times, so that after N steps the walk is back on
the planned gait: the orbital energy about the N-th foot along its heading equals the planned
one (paper Eq. 16 generalised to N steps), and the lateral capture-point offset from that foot
is the planned one. The planned footholds and step durations are the cost's anchors, so an
unpushed state reproduces the plan and a pushed one rejoins it.

The chain model (world frame, horizontal plane; exact, no integration)
----------------------------------------------------------------------
Stance j on foot ``u_j`` (m) with ``w_j = sqrt(g / h_j)``, ``h_j`` the height of step j's planned
CoM surface above the foot (the foot's height from its block's top plane), moves as the linear
inverted pendulum ``P'' = w_j^2 (P - u_j - r_j)`` in closed form, ``r_j`` the flywheel's pivot
shift (a decision, ``|r| <= tau_max / (m g)`` per heading axis) from the end of the dual support
after its switch (for stance 0: from the decision time, or the swing foot's lift-off if that is
later) up to the next dual support's start; before and after that it is the unforced pendulum
(the closed loop's dual supports follow the unforced continuation).
Stance 0 is the current one, from
the state at the decision time ``t0``; stance j >= 1 starts at switch time ``T_j`` (the guard
crossing at the centre of the dual-support phase, whose half duration is ``half_ds_s``).
Decisions: ``T_1 < ... < T_N`` and ``u_1 .. u_N`` (the last one's energy is fixed by the terminal
condition).

Constraints (those of the planner and of the closed loop):

* the swing leg needs ``min_swing_time_s``: foot 1 lifted off at ``swing_liftoff_s`` and lands
  at ``T_1 - half``; later feet lift off at ``T_{j-1} + half`` and land at ``T_j - half``;
* step width ``side_j n_j . (u_j - u_{j-1})`` in ``[step_width_min, step_width_max]`` (no
  crossing), step length ``|u_j - u_{j-1}| <= step_length_max``;
* leg length within the robot's range for the landing foot at ``T_j - half`` and ``T_j``, the
  trailing foot at ``T_j`` and ``T_j + half`` (the dual-support ends: the pendulum's distance
  to a foot is largest at the ends of a stance), CoM heights from the planned CoM surfaces;
* CoM height continuity: a re-placed step's CoM surface keeps the plan's slopes and passes
  through its switch point (the planner's rule); the terminal step's passes through its switch
  point and through the plan's next transition point, with the plan's lateral slope
  (:func:`rejoining_surface`), so that the walk is back on the plan's surfaces at the next
  switch; a final stop's is re-anchored like the others (nothing follows it);
* each foot inside the top face of a terrain block (``margin_m`` from its edges): a foot may go
  to any block, chosen by solving once with free feet and snapping each foot to the block it
  landed on, and once on the planned blocks; the cheaper feasible one is kept;
* the friction cone on each foot's block face (tilted faces too) at the ends of each dual
  support, where the whole force is on one leg and along it (the pivot shift is off there):
  ``(1 + mu^2) (d . n)^2 >= |d|^2 |n|^2`` for the leg ``d`` (foot to CoM) and the face normal
  ``n``, with ``mu`` the robot's coefficient times :data:`FRICTION_SHARE`; and the dual
  support's peak acceleration (``contact_cones.TRANSFER_PEAK`` times the mean), from the one
  stance's surface slope and speed to the next's, inside the cone (``mu (g + a_z) >=
  |a_xy|``);
* the CoM keeps moving along each heading at the switches, forward or, for a step back,
  backward (``approach``; the reduced-order loop switches by position, crossed in that
  direction), and no stance lasts more than ``MAX_STANCE_S``. A push that stalls the CoM
  before its transition cannot be caught by a forward step: when no all-forward horizon is
  feasible, the first switches are made backwards (:func:`approach_patterns`);
* terminal: ``(e_N . V)^2 - w_N^2 (e_N . (P - u_N))^2 = v_N^2`` at ``T_N`` (hard) with the CoM
  behind foot N (for a final stop, ``v_N = 0`` and the orbit comes to rest 3 cm before the
  foot); the lateral offset from foot N at the terminal orbit's sagittal apex near the plan's
  (paper Def. 4; for a stop the lateral capture point on the foot) with the lateral velocity
  there zero (the planned lateral orbit turns at the apex), within 2 cm (and 2 cm times
  omega) and pulled towards both by a heavily weighted cost.

Cost: squared foothold deviations from the planned footholds (weights growing along the
horizon), squared stance-duration deviations, the terminal lateral term. Solved by IPOPT
(CasADi Opti, built once per horizon length, warm-started from the plan). Every solution is
re-checked in numpy (:func:`check_recovery`); ``RecoveryPlan.feasible`` is that check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.control.contact_cones import leg_cone, transfer_cone
from psp_opt.errors import InvalidParameterError
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import time_to_crossing
from psp_opt.robot import RobotDescription

_FAR_M = 1e3
"""Offset of the half-planes of a foot that may go anywhere (m)."""
_LEG_MARGIN_M = 0.01
"""Leg-length margin inside the robot's range (m)."""
_MIN_FORWARD_MPS = 0.05
"""Least CoM speed along the heading at a switch, in its direction (m/s)."""
_BACK_GUESS_M = 0.25
"""A step back's initial guess: this far behind the CoM per step (m)."""
CONSTRAINT_NAMES = {
    "swing": "min_swing_time",
    "width": "step_width",
    "length": "step_length_max",
    "leg": "leg_length",
    "apex": "apex_height",
    "block": "foothold_on_block",
    "forward": "forward_motion",
    "flywheel": "flywheel_torque",
    "friction": "friction_cone",
    "terminal": "terminal_lateral",
    "energy": "terminal_orbit",
    "behind": "terminal_orbit",
    "next_swing": "min_swing_time",
    "order": "switch_order",
    "stance": "max_stance_time",
}
"""Names of the horizon's constraints in :attr:`RecoveryPlan.violations` and in the errors."""
MAX_STANCE_S = 1.0
"""Longest stance of a horizon (s): a walk that stalls on one foot is no recovery."""
_LATERAL_TOL_M = 0.02
"""The terminal lateral offset is within this of the plan's (m) (a hard constraint)."""
_STOP_SHORT_M = 0.03
"""A terminal stop's orbit comes to rest this far before the last foot (m)."""
_ENERGY_TOL_M2PS2 = 2e-3
"""Accepted terminal orbital-energy error ((m/s)^2; 2e-3 is ~2 mm/s of apex speed at 0.6 m/s)."""
FRICTION_SHARE = 0.9
"""The horizon keeps each leg's force within this share of the friction coefficient: the
closed loop's dual-support motion between the pendulum states is smoother than a switch."""


@dataclass(frozen=True, eq=False)
class StepTarget:
    """What the plan asks of one step of the horizon.

    Attributes:
        side: +1 for a left foot, -1 for a right one.
        heading_rad: the step's heading (rad); ``e = (cos, sin)``, ``n = z x e``.
        planned_foot_W: (3,) the plan's foothold (m).
        surface: (a, b, c) of the step's CoM surface ``z = a x + b y + c``.
        planned_duration_s: planned time from this step's switch to the next one (s); for the
            terminal step unused.
        block_index: the plan's block of this foothold.
    """

    side: float
    heading_rad: float
    planned_foot_W: np.ndarray
    surface: tuple[float, float, float]
    planned_duration_s: float
    block_index: int

    @property
    def e(self) -> np.ndarray:
        return heading_frame(self.heading_rad)[0]

    @property
    def n(self) -> np.ndarray:
        return heading_frame(self.heading_rad)[1]


@dataclass(frozen=True, eq=False)
class RecoveryProblem:
    """The state at decision time and the horizon of planned steps (see module docstring).

    Attributes:
        t0_s: decision time (s).
        com_W, com_velocity_W: (3,) CoM position and velocity at ``t0_s`` (m, m/s).
        stance_foot_W: (3,) current stance foot (m); ``stance_surface`` its CoM surface.
        stance_heading_rad: heading of the current step (rad).
        swing_liftoff_s: time the swinging foot (the horizon's first) lifted off (s).
        steps: the horizon, N :class:`StepTarget` (N >= 1), the last is the terminal step.
        terminal_apex_velocity_mps: planned apex velocity of the terminal step (0: a stop).
        terminal_lateral_m: the terminal step's planned lateral apex offset from its foot (m,
            along its ``n``); for a final stop, the lateral capture-point offset (0).
        half_ds_s: half duration of a dual-support phase (s).
        earliest_switch_s: no switch before this time (s) (the dual support must start after
            the decision).
        pivot_shift_max_m: largest flywheel pivot shift per axis (m), ``tau / (m g)``.
        ds_after_s: latest end of a dual-support phase after its switch (s) (default
            ``half_ds_s``): the next swing starts then.
        stance_face: ``(a, b, c)`` of the stance foot's block top ``z = a x + b y + c``
            (default: horizontal through the foot), for its friction cone.
        terminal_transition_W: (3,) the plan's transition CoM point from the terminal step to
            the next one (m): the plan's next swing must fit between ``T_N`` and the terminal
            orbit's arrival there, and the terminal CoM surface rejoins the plan's there.
            None (default): no next step.
    """

    t0_s: float
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    stance_foot_W: np.ndarray
    stance_surface: tuple[float, float, float]
    stance_heading_rad: float
    swing_liftoff_s: float
    steps: tuple[StepTarget, ...]
    terminal_apex_velocity_mps: float
    terminal_lateral_m: float
    half_ds_s: float
    earliest_switch_s: float
    pivot_shift_max_m: float = 0.0
    ds_after_s: float | None = None
    stance_face: tuple[float, float, float] | None = None
    terminal_transition_W: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.terminal_transition_W is None:
            object.__setattr__(self, "terminal_transition_W", np.full(3, np.nan))
        if self.stance_face is None:
            object.__setattr__(self, "stance_face", (0.0, 0.0, float(self.stance_foot_W[2])))
        if not self.steps:
            raise InvalidParameterError("a recovery problem needs at least one step")
        if self.ds_after_s is None:
            object.__setattr__(self, "ds_after_s", self.half_ds_s)
        for name in ("com_W", "com_velocity_W", "stance_foot_W"):
            a = np.asarray(getattr(self, name), float)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise InvalidParameterError(f"{name} must be 3 finite numbers, got {a}")


@dataclass(frozen=True, eq=False)
class RecoveryPlan:
    """A solved horizon.

    Attributes:
        switch_times_s: (N,) switch (guard) times ``T_1..T_N`` (s).
        footholds_W: (N, 3) footholds (m), on ``blocks``.
        blocks: (N,) block index of each foothold.
        cost: the optimum's cost.
        feasible: every constraint holds (numpy re-check, tolerance 1e-5).
        violations: ``{constraint name: largest violation}`` of the re-check.
        status: the solver's return status.
        pivot_shifts_m: (N, 2) flywheel pivot shift of the stance before each switch (m),
            along its heading and its left normal: ``tau_y = m g r_s``, ``tau_x = -m g r_l``.
        surfaces: (N, 3) CoM surfaces ``(a, b, c)`` of the horizon's steps.
        approach: (N,) direction of the CoM along the stance's heading at each switch (+1
            forward, -1 backward: a step back).
    """

    switch_times_s: np.ndarray
    footholds_W: np.ndarray
    blocks: tuple[int, ...]
    cost: float
    feasible: bool
    violations: dict = field(default_factory=dict)
    status: str = ""
    pivot_shifts_m: np.ndarray | None = None
    surfaces: np.ndarray | None = None
    approach: tuple[float, ...] | None = None

    @property
    def worst_constraint(self) -> str:
        """Name of the most violated constraint ("" if feasible)."""
        if not self.violations:
            return ""
        return max(self.violations, key=self.violations.get)


def _pendulum(lib, P, V, u, w, d):
    """Closed-form LIP about u for d seconds: (P, V) (2-vectors as lists of scalars).

    ``w d`` is clipped to [-10, 10] so that the solver's trial points cannot overflow (an
    admissible horizon has ``0 <= d <= MAX_STANCE_S``, ``w d`` below 4)."""
    wd = lib.fmin(lib.fmax(w * d, -10.0), 10.0)
    ch, sh = lib.cosh(wd), lib.sinh(wd)
    Pn = [u[i] + (P[i] - u[i]) * ch + V[i] / w * sh for i in range(2)]
    Vn = [(P[i] - u[i]) * w * sh + V[i] * ch for i in range(2)]
    return Pn, Vn


def _leg_sq(P, surf, u, zu):
    z = surf[0] * P[0] + surf[1] * P[1] + surf[2]
    return (P[0] - u[0]) ** 2 + (P[1] - u[1]) ** 2 + (z - zu) ** 2


def _friction(P, surf, u, zu, plane, mu):
    """``>= 0`` (m^2) when a force along the leg from foot ``u`` (height ``zu``, on the block
    face ``plane``) to the CoM at ``P`` on ``surf`` is inside the friction cone ``mu``."""
    leg = (P[0] - u[0], P[1] - u[1], surf[0] * P[0] + surf[1] * P[1] + surf[2] - zu)
    return leg_cone(leg, plane, mu)


def rejoining_surface(lib, P, z_sw, Q, e, planned):
    """``(a, b, c)`` of the terminal step's CoM surface: through the switch point ``(P, z_sw)``
    and the plan's next transition point ``Q`` (3,), with ``planned``'s slope across the
    heading ``e``; its slope along ``e`` is what joins the two (numbers or CasADi)."""
    n = (-e[1], e[0])
    s_lat = planned[0] * n[0] + planned[1] * n[1]
    de = lib.fmax(e[0] * (Q[0] - P[0]) + e[1] * (Q[1] - P[1]), 0.05)
    dn = n[0] * (Q[0] - P[0]) + n[1] * (Q[1] - P[1])
    s_sag = (Q[2] - z_sw - s_lat * dn) / de
    a, b = s_sag * e[0] + s_lat * n[0], s_sag * e[1] + s_lat * n[1]
    return a, b, z_sw - a * P[0] - b * P[1]


def _chain(lib, T, U, R, prm):
    """Constraint expressions of the chain: ``{name: list of (expr >= 0)}``, terminal, cost.

    ``T`` (N,) switch times, ``U`` (N, 2) footholds, ``R`` (N, 2) flywheel pivot shifts of the
    stances before each switch (along their heading and its left normal) (sequences of
    scalars); ``prm`` a dict of numbers (see :func:`_parameters`). Works with numpy and with
    CasADi symbols.
    """
    N = len(T)
    g = prm["g"]
    half = prm["half"]
    P, V = list(prm["p0"]), list(prm["v0"])
    u_prev, z_prev = list(prm["u0"]), prm["z0"]
    surf_prev, w_prev = prm["surf0"], prm["w0"]
    t_prev = prm["t0"]
    lmin2, lmax2 = prm["lmin"] ** 2, prm["lmax"] ** 2
    c: dict[str, list] = {
        k: []
        for k in (
            "swing",
            "width",
            "length",
            "leg",
            "apex",
            "block",
            "forward",
            "flywheel",
            "friction",
        )
    }
    plane_prev = prm["plane0"]
    cost = 0.0
    out = {}
    for j in range(N):
        st = prm["steps"][j]
        u = [U[j][0], U[j][1]]
        zu = st["plane"][0] * u[0] + st["plane"][1] * u[1] + st["plane"][2]
        # stance j-1 (pivot shifted by the flywheel) up to the dual support's start and the switch
        e_prev = prm["e0"] if j == 0 else prm["steps"][j - 1]["e"]
        n_prev = [-e_prev[1], e_prev[0]]
        piv = [u_prev[i] + R[j][0] * e_prev[i] + R[j][1] * n_prev[i] for i in range(2)]
        c["flywheel"] += [prm["rmax"] - R[j][0], prm["rmax"] + R[j][0]]
        c["flywheel"] += [prm["rmax"] - R[j][1], prm["rmax"] + R[j][1]]
        cost = cost + prm["wfly"] * (R[j][0] ** 2 + R[j][1] ** 2)
        # the stance starts unforced: the dual support after the switch (or, for the current
        # one, up to the swing foot's lift-off)
        d_free = prm["t_free0"] - t_prev if j == 0 else half
        P1, V1 = _pendulum(lib, P, V, u_prev, w_prev, d_free)
        Pa, Va = _pendulum(lib, P1, V1, piv, w_prev, T[j] - half - t_prev - d_free)
        # in the dual support the switch is the guard of the stance's unforced continuation
        Pb, Vb = _pendulum(lib, Pa, Va, u_prev, w_prev, half)
        lift = prm["t_lo"] if j == 0 else t_prev + prm["ds_after"]
        c["swing"].append(T[j] - half - lift - prm["t_swing"])
        if j == 0:
            c["swing"].append(T[0] - prm["t_first"])
        du = [u[0] - u_prev[0], u[1] - u_prev[1]]
        wdt = st["side"] * (st["n"][0] * du[0] + st["n"][1] * du[1])
        c["width"] += [wdt - prm["wmin"], prm["wmax"] - wdt]
        c["length"].append(prm["lstep"] ** 2 - du[0] ** 2 - du[1] ** 2)
        for i in range(4):
            a = st["inward"][i]
            c["block"].append(a[0] * u[0] + a[1] * u[1] - st["offset"][i])
        for Pv in (Va, Vb):
            along = e_prev[0] * Pv[0] + e_prev[1] * Pv[1]
            c["forward"].append(st["approach"] * along - _MIN_FORWARD_MPS)
        # step j's CoM surface: its planned slopes through the switch point (height
        # continuity), the terminal one's through it and the plan's next transition point
        z_sw = surf_prev[0] * Pb[0] + surf_prev[1] * Pb[1] + surf_prev[2]
        a_j, b_j = st["surf"][0], st["surf"][1]
        if j < N - 1:
            surf = (a_j, b_j, z_sw - a_j * Pb[0] - b_j * Pb[1])
        else:
            # walking on: rejoin the plan's surfaces at the next transition; a final stop:
            # re-anchored like the others (nothing follows it)
            nx = prm["next"]
            rej = rejoining_surface(lib, Pb, z_sw, prm["q_point"], st["e"], st["surf"])
            anchored = (a_j, b_j, z_sw - a_j * Pb[0] - b_j * Pb[1])
            surf = tuple(nx * r + (1.0 - nx) * q for r, q in zip(rej, anchored, strict=True))
        out.setdefault("surfaces", []).append(surf)
        h = (surf[0] * u[0] + surf[1] * u[1] + surf[2]) - zu
        c["apex"] += [h - prm["lmin"], prm["lmax"] - h]
        w = lib.sqrt(g / lib.fmax(h, 0.1))
        Pc, Vc = _pendulum(lib, Pb, Vb, u, w, prm["ds_after"])
        for leg in (
            _leg_sq(Pa, surf_prev, u, zu),
            _leg_sq(Pb, surf_prev, u, zu),
            _leg_sq(Pb, surf_prev, u_prev, z_prev),
            _leg_sq(Pc, surf, u_prev, z_prev),
        ):
            c["leg"] += [lmax2 - leg, leg - lmin2]
        # the whole force on one leg, along it: the rear one as the dual support starts, the
        # landing one as it ends
        c["friction"].append(_friction(Pa, surf_prev, u_prev, z_prev, plane_prev, prm["mu"]))
        c["friction"].append(_friction(Pc, surf, u, zu, st["plane"], prm["mu"]))
        # ... and the dual-support transfer, which turns the CoM from one surface's
        # slope to the next (a fast CoM between steep surfaces can lose its contact)
        c["friction"] += list(
            transfer_cone(Va, surf_prev, Vc, surf, half + prm["ds_after"], g, prm["mu"])
        )
        cost = cost + st["wfoot"] * ((u[0] - st["u_plan"][0]) ** 2 + (u[1] - st["u_plan"][1]) ** 2)
        if j > 0:
            d_prev = prm["steps"][j - 1]["dur"]
            cost = cost + prm["wdur"] * (T[j] - t_prev - d_prev) ** 2
        if j == N - 1:
            e, n = st["e"], st["n"]
            q = e[0] * (Pb[0] - u[0]) + e[1] * (Pb[1] - u[1])
            qd = e[0] * Vb[0] + e[1] * Vb[1]
            out["energy"] = qd * qd - w * w * (q * q - prm["d_stop"] ** 2) - prm["v_term"] ** 2
            out["behind"] = -q
            # the plan's next swing (lift-off half a dual support after T_N, landing half one
            # before the terminal orbit reaches the plan's transition) gets its minimum time
            vt = prm["v_term"] + (1.0 - prm["next"])
            reach = (lib.asinh(w * prm["q_trans"] / vt) - lib.asinh(w * q / vt)) / w
            out["next_swing"] = prm["next"] * (reach - 2.0 * half - prm["t_swing"])
            lat = n[0] * (Pb[0] - u[0]) + n[1] * (Pb[1] - u[1])
            latd = n[0] * Vb[0] + n[1] * Vb[1]
            # walking: the lateral offset from the foot at the sagittal apex (q = 0) of the
            # terminal orbit; a stop (walk = 0): the lateral capture point on the foot
            ratio = lib.fmin(lib.fmax(-q * w / lib.fmax(qd, 1e-3), 0.0), 0.99)
            tau = lib.atanh(ratio) / w
            at_apex = lat * lib.cosh(w * tau) + latd / w * lib.sinh(w * tau)
            # ... where the planned lateral orbit turns (zero lateral velocity)
            vel_apex = prm["walk"] * (lat * w * lib.sinh(w * tau) + latd * lib.cosh(w * tau))
            zeta = prm["walk"] * at_apex + (1.0 - prm["walk"]) * (lat + latd / w)
            cost = cost + prm["wlat"] * ((zeta - prm["zeta_term"]) ** 2 + (vel_apex / w) ** 2)
            c["terminal"] = [_LATERAL_TOL_M - (zeta - prm["zeta_term"])]
            c["terminal"].append(_LATERAL_TOL_M + (zeta - prm["zeta_term"]))
            c["terminal"] += [_LATERAL_TOL_M * w - vel_apex, _LATERAL_TOL_M * w + vel_apex]
        P, V, u_prev, z_prev, surf_prev, w_prev, t_prev = Pb, Vb, u, zu, surf, w, T[j]
        plane_prev = st["plane"]
    return c, out, cost


def _block_geometry(terrain, index: int | None, margin_m: float):
    """(plane (3,), inward normals (4, 2), offsets (4,)) of a block; free if index is None."""
    if index is None:
        return (0.0, 0.0, 0.0), np.zeros((4, 2)), np.full(4, -_FAR_M)
    b = terrain.blocks[index]
    inward, offset = b.half_planes
    return b.plane, inward, offset + margin_m


def _parameters(
    problem: RecoveryProblem, robot: RobotDescription, terrain, blocks, margin_m, approach=None
):
    """The numbers of :func:`_chain` for the given block of each step (None: free) and the
    direction of the CoM along the heading at each switch (``approach``, (N,) of +-1; default
    all forward)."""
    p0, v0, u0 = problem.com_W, problem.com_velocity_W, problem.stance_foot_W
    h0 = float(np.dot(problem.stance_surface[:2], u0[:2]) + problem.stance_surface[2] - u0[2])
    N = len(problem.steps)
    weights = np.linspace(1.0, 10.0, N) if N > 1 else np.array([10.0])
    weights[-1] = 100.0  # the terminal foot rejoins the planned path
    steps = []
    for j, st in enumerate(problem.steps):
        plane, inward, offset = _block_geometry(terrain, blocks[j], margin_m)
        steps.append(
            {
                "side": st.side,
                "e": st.e,
                "n": st.n,
                "surf": tuple(st.surface),
                "plane": plane,
                "inward": inward,
                "offset": offset,
                "u_plan": st.planned_foot_W[:2],
                "dur": st.planned_duration_s if math.isfinite(st.planned_duration_s) else 0.0,
                "wfoot": float(weights[j]),
                "approach": 1.0 if approach is None else float(approach[j]),
            }
        )
    th0 = problem.stance_heading_rad
    walk = problem.terminal_apex_velocity_mps > 0.0
    last = problem.steps[-1]
    q_point = np.asarray(problem.terminal_transition_W, float)
    nxt = walk and bool(np.all(np.isfinite(q_point)))
    if not nxt:
        q_point = np.asarray(last.planned_foot_W, float) + np.array([*last.e, 1.0])
    return {
        "g": robot.gravity_mps2,
        "half": problem.half_ds_s,
        "p0": p0[:2],
        "v0": v0[:2],
        "u0": u0[:2],
        "z0": float(u0[2]),
        "surf0": tuple(problem.stance_surface),
        "w0": math.sqrt(robot.gravity_mps2 / h0),
        "e0": heading_frame(th0)[0],
        "t0": problem.t0_s,
        "t_lo": problem.swing_liftoff_s,
        "t_free0": max(problem.t0_s, problem.swing_liftoff_s),
        "t_swing": robot.min_swing_time_s,
        "t_first": problem.earliest_switch_s,
        "lmin": robot.leg_length_min_m + _LEG_MARGIN_M,
        "lmax": robot.leg_length_max_m - _LEG_MARGIN_M,
        "wmin": robot.step_width_min_m,
        "wmax": robot.step_width_max_m,
        "lstep": robot.step_length_max_m,
        "mu": FRICTION_SHARE * robot.friction_coefficient,
        "plane0": tuple(problem.stance_face),
        "wdur": 1.0,
        "wfly": 20.0,
        "rmax": problem.pivot_shift_max_m,
        "ds_after": problem.ds_after_s,
        "wlat": 200.0,
        "v_term": problem.terminal_apex_velocity_mps,
        "d_stop": _STOP_SHORT_M if problem.terminal_apex_velocity_mps <= 0.0 else 0.0,
        "zeta_term": problem.terminal_lateral_m,
        "q_trans": float(np.dot(q_point[:2] - last.planned_foot_W[:2], last.e)) if nxt else 0.0,
        "q_point": q_point,
        "next": 1.0 if nxt else 0.0,
        "walk": 1.0 if walk else 0.0,
        "steps": steps,
    }


def _violations(T, U, R, prm) -> dict[str, float]:
    c, out, _ = _chain(np, list(T), [list(u) for u in U], [list(r) for r in R], prm)
    viol = {k: max(0.0, -min(float(x) for x in v)) for k, v in c.items() if v}
    viol["energy"] = max(0.0, abs(float(out["energy"])) - _ENERGY_TOL_M2PS2)
    viol["behind"] = max(0.0, -float(out["behind"]))
    viol["next_swing"] = max(0.0, -float(out["next_swing"]))
    dT = np.diff(np.concatenate([[prm["t0"]], T]))
    viol["order"] = max(0.0, -float(dT.min()))
    viol["stance"] = max(0.0, float(dT.max()) - MAX_STANCE_S)
    return {CONSTRAINT_NAMES.get(k, k): v for k, v in viol.items() if v > 1e-5}


def _mirror(opti, value):
    """The structure of ``value`` (dicts, sequences, arrays of numbers) as Opti parameters."""
    if isinstance(value, dict):
        return {k: _mirror(opti, v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_mirror(opti, v) for v in value]
    return opti.parameter()


def _assign(opti, sym, value) -> None:
    if isinstance(sym, dict):
        for k, v in sym.items():
            _assign(opti, v, value[k])
    elif isinstance(sym, list):
        for a, b in zip(sym, value, strict=True):
            _assign(opti, a, b)
    else:
        opti.set_value(sym, float(value))


class _Solver:
    """The Opti problem of one horizon length, built once; numbers enter as parameters."""

    def __init__(self, n: int, template: dict):
        import casadi as ca

        self.n = n
        opti = ca.Opti()
        self.opti = opti
        self.T = opti.variable(n)
        self.U = opti.variable(n, 2)
        self.R = opti.variable(n, 2)
        self.prm = _mirror(opti, template)
        Ts = [self.T[j] for j in range(n)]
        Us = [[self.U[j, 0], self.U[j, 1]] for j in range(n)]
        Rs = [[self.R[j, 0], self.R[j, 1]] for j in range(n)]
        c, out, cost = _chain(ca, Ts, Us, Rs, self.prm)
        for exprs in c.values():
            for x in exprs:
                opti.subject_to(x >= 0)
        opti.subject_to(out["energy"] == 0)
        opti.subject_to(out["behind"] >= 0)
        opti.subject_to(out["next_swing"] >= 0)
        t0 = self.prm["t0"]
        opti.subject_to(opti.bounded(t0, self.T[0], t0 + MAX_STANCE_S))
        for j in range(1, n):
            opti.subject_to(opti.bounded(0.05, self.T[j] - self.T[j - 1], MAX_STANCE_S))
        self.cost = cost
        opti.minimize(cost)
        opti.solver(
            "ipopt",
            {"expand": True, "print_time": False},
            {"print_level": 0, "sb": "yes", "max_iter": 600, "tol": 1e-8},
        )

    def solve(self, prm: dict, T0: np.ndarray, U0: np.ndarray):
        opti = self.opti
        _assign(opti, self.prm, prm)
        opti.set_initial(self.T, T0)
        opti.set_initial(self.U, U0)
        opti.set_initial(self.R, 0.0)
        opti.set_initial(opti.lam_g, 0.0)  # no duals carried over from an earlier solve
        try:
            sol = opti.solve()
            status, val, cv = "Solve_Succeeded", sol.value, float(sol.value(self.cost))
        except RuntimeError:
            status = str(opti.stats().get("return_status", "failed"))
            val, cv = opti.debug.value, math.inf
        return (
            np.atleast_1d(np.asarray(val(self.T), float)),
            np.asarray(val(self.U), float).reshape(self.n, 2),
            np.asarray(val(self.R), float).reshape(self.n, 2),
            cv,
            status,
        )


_SOLVERS: dict[int, _Solver] = {}


def _initial_guess(problem: RecoveryProblem, approach=None, g: float = 9.81, midway=True):
    """Switch times and footholds to start from: the plan's feet, or for switches the CoM makes
    backwards (``approach`` -1), feet behind the CoM on the plan's lateral lines. The first
    switch is soon after the decision (``midway`` False) or, if later, where the unforced
    stance passes the middle between its foot and the next planned one."""
    T0 = np.empty(len(problem.steps))
    t = max(problem.earliest_switch_s, problem.swing_liftoff_s + 0.3, problem.t0_s + 0.15)
    if midway and (approach is None or approach[0] > 0.0):
        # where the unforced stance reaches the middle between its foot and the next planned
        e0 = heading_frame(problem.stance_heading_rad)[0]
        u0, u1 = problem.stance_foot_W, problem.steps[0].planned_foot_W
        h0 = float(np.dot(problem.stance_surface[:2], u0[:2]) + problem.stance_surface[2] - u0[2])
        tau = time_to_crossing(
            float(e0 @ problem.com_W[:2]),
            float(e0 @ problem.com_velocity_W[:2]),
            float(e0 @ (0.5 * (u0[:2] + u1[:2]))),
            float(e0 @ u0[:2]),
            math.sqrt(g / max(h0, 0.1)),
            1.0,
        )
        if math.isfinite(tau):
            t = max(t, problem.t0_s + tau)
    for j, st in enumerate(problem.steps):
        T0[j] = t
        t += max(st.planned_duration_s, 0.45) if math.isfinite(st.planned_duration_s) else 0.5
    U0 = np.array([st.planned_foot_W[:2] for st in problem.steps])
    if approach is not None:
        e0 = heading_frame(problem.stance_heading_rad)[0]
        for j, a in enumerate(approach):
            if a < 0.0:
                back = float(e0 @ (U0[j] - problem.com_W[:2])) + _BACK_GUESS_M * (j + 1)
                U0[j] = U0[j] - back * e0
    return T0, U0


def _block_of(terrain, xy, planned: int) -> int:
    i = terrain.block_index_at(float(xy[0]), float(xy[1]))
    if i is not None:
        return int(i)
    margins = [b.signed_margin(float(xy[0]), float(xy[1])) for b in terrain.blocks]
    best = int(np.argmax(margins))
    return best if margins[best] > -0.3 else planned


def _candidates(problem, robot, terrain, margin_m, solver, guess, approach):
    """Solves on the planned blocks and on the blocks a free solve snaps to, from ``guess``."""
    n = len(problem.steps)
    planned = tuple(st.block_index for st in problem.steps)
    prm_free = _parameters(problem, robot, terrain, (None,) * n, margin_m, approach)
    Tf, Uf, _, _, _ = solver.solve(prm_free, *guess)
    snapped = tuple(_block_of(terrain, Uf[j], planned[j]) for j in range(n))
    tries = [(planned, guess)]
    if snapped != planned:
        tries.append((snapped, (Tf, Uf)))
    out = []
    for blocks, g in tries:
        prm = _parameters(problem, robot, terrain, blocks, margin_m, approach)
        T, U, R, cost, status = solver.solve(prm, *g)
        viol = _violations(T, U, R, prm)
        out.append((not viol, cost, T, U, R, blocks, viol, status, approach))
    return out


def approach_patterns(n: int) -> list[tuple[float, ...]]:
    """Directions of the CoM at the N switches that :func:`solve_recovery` tries, in order:
    all forward, then the first 1 .. N-1 switches made backwards (a push that stalls the CoM
    before its transition is caught by stepping back; the last switch is forward again)."""
    return [(-1.0,) * m + (1.0,) * (n - m) for m in range(n)]


def solve_recovery(
    problem: RecoveryProblem,
    robot: RobotDescription,
    terrain,
    margin_m: float = 0.03,
    guess: tuple[np.ndarray, np.ndarray] | None = None,
    backward: bool = True,
) -> RecoveryPlan:
    """Best horizon for ``problem`` (see the module docstring), on any reachable block.

    Returns the feasible plan of least cost among: the feet on the plan's blocks, and the feet
    on the blocks a block-free solve puts them on, each started from ``guess`` ((N,) switch
    times, (N, 2) footholds, e.g. what is left of the previous horizon) and, if that finds
    nothing feasible, from the plan. With every switch forward first; if nothing is feasible
    and ``backward``, with the first switches made backwards (:func:`approach_patterns`: steps
    back). If nothing is feasible, the plan with the smallest violation (of the all-forward
    horizons) is returned with ``feasible = False`` (the caller reports it).
    """
    n = len(problem.steps)
    if n not in _SOLVERS:
        _SOLVERS[n] = _Solver(n, _parameters(problem, robot, terrain, (None,) * n, margin_m))
    solver = _SOLVERS[n]
    candidates = []
    patterns = approach_patterns(n) if backward else approach_patterns(n)[:1]
    for approach in patterns:
        g = robot.gravity_mps2
        starts = [_initial_guess(problem, approach, g), _initial_guess(problem, approach, g, False)]
        if guess is not None and (len(guess) < 3 or tuple(guess[2]) == approach):
            starts.insert(0, (np.asarray(guess[0], float), np.asarray(guess[1], float)[:, :2]))
        found = []
        for start in starts:
            found += _candidates(problem, robot, terrain, margin_m, solver, start, approach)
            if any(c[0] for c in found):
                break
        candidates += found
        if any(c[0] for c in candidates):
            break
    candidates.sort(key=lambda c: (not c[0], c[1] if c[0] else sum(c[6].values())))
    if not candidates[0][0]:  # report the forward horizon's violations
        candidates = [c for c in candidates if c[8] == patterns[0]]
    ok, cost, T, U, R, blocks, viol, status, approach = candidates[0]
    feet = np.array(
        [
            [U[j, 0], U[j, 1], terrain.blocks[blocks[j]].height_at(U[j, 0], U[j, 1])]
            for j in range(n)
        ]
    )
    prm = _parameters(problem, robot, terrain, blocks, margin_m, approach)
    _, out, _ = _chain(np, list(T), [list(u) for u in U], [list(r) for r in R], prm)
    surfaces = np.array([[float(x) for x in sf] for sf in out["surfaces"]])
    return RecoveryPlan(T, feet, blocks, cost, ok, viol, status, R, surfaces, approach)
