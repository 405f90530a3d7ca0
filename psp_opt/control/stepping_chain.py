"""The recovery horizon's chain model: its constraints and cost, in closed form (no solver).

:func:`chain` evaluates, for switch times ``T``, footholds ``U`` and flywheel pivot shifts
``R``, every constraint of the horizon as expressions ``>= 0`` and its cost (the model and
the constraints are described in :mod:`psp_opt.control.stepping`). It works with numpy (the
re-check, :func:`violations`) and with CasADi symbols (the NLP,
:mod:`psp_opt.control.stepping_solver`); :func:`parameters` gives its numbers for one
:class:`~psp_opt.control.stepping.RecoveryProblem`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from psp_opt.control.contact_cones import leg_cone, transfer_cone
from psp_opt.model.frames import heading_frame
from psp_opt.robot import RobotDescription

if TYPE_CHECKING:
    from psp_opt.control.stepping import RecoveryProblem

_FAR_M = 1e3
"""Offset of the half-planes of a foot that may go anywhere (m)."""
_LEG_MARGIN_M = 0.01
"""Leg-length margin inside the robot's range (m)."""
_MIN_FORWARD_MPS = 0.05
"""Least CoM speed along the heading at a switch, in its direction (m/s)."""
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
    "reach": "swing_reach",
    "stance": "max_stance_time",
}
"""Names of the horizon's constraints in ``RecoveryPlan.violations`` and in the errors."""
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
_KEYS = (
    "swing",
    "reach",
    "width",
    "length",
    "leg",
    "apex",
    "block",
    "forward",
    "flywheel",
    "friction",
)
"""The constraint groups of every step, in the order the NLP states them."""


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


def _stance(lib, prm, j, prev, T_j, R_j, c):
    """Stance ``j - 1`` (state ``prev``) up to the dual support's start (Pa, Va) and the switch
    (Pb, Vb): unforced first (the dual support after its switch, or for the current stance up
    to the swing's lift-off), then about the foot shifted by the flywheel (``R_j``), unforced
    again in the dual support (the switch is the guard of the unforced continuation)."""
    half = prm["half"]
    u_prev, t_prev, w_prev = prev["u"], prev["t"], prev["w"]
    e_prev = prm["e0"] if j == 0 else prm["steps"][j - 1]["e"]
    n_prev = [-e_prev[1], e_prev[0]]
    piv = [u_prev[i] + R_j[0] * e_prev[i] + R_j[1] * n_prev[i] for i in range(2)]
    c["flywheel"] += [prm["rmax"] - R_j[0], prm["rmax"] + R_j[0]]
    c["flywheel"] += [prm["rmax"] - R_j[1], prm["rmax"] + R_j[1]]
    cost = prm["wfly"] * (R_j[0] ** 2 + R_j[1] ** 2)
    d_free = prm["t_free0"] - t_prev if j == 0 else half
    P1, V1 = _pendulum(lib, prev["P"], prev["V"], u_prev, w_prev, d_free)
    Pa, Va = _pendulum(lib, P1, V1, piv, w_prev, T_j - half - t_prev - d_free)
    Pb, Vb = _pendulum(lib, Pa, Va, u_prev, w_prev, half)
    return Pa, Va, Pb, Vb, cost, e_prev


def _step_limits(prm, j, st, u, prev, T_j, e_prev, Va, Vb, c) -> None:
    """Swing time, step width and length, foothold on its block, motion along the heading."""
    u_prev, half = prev["u"], prm["half"]
    lift = prm["t_lo"] if j == 0 else prev["t"] + prm["ds_after"]
    c["swing"].append(T_j - half - lift - prm["t_swing"])
    if j == 0:
        c["swing"].append(T_j - prm["t_first"])
        # a swing foot of finite speed: the first foothold within reach of the target the
        # swing is heading to by the touchdown (half a dual support before the switch)
        dx, dy = u[0] - prm["sw_x"][0], u[1] - prm["sw_x"][1]
        left = T_j - half - prm["t0"]
        c["reach"].append(prm["sw_on"] * ((prm["sw_v"] * left) ** 2 - dx * dx - dy * dy))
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


def _step_surface(lib, prm, last: bool, st, Pb, prev):
    """Step j's CoM surface: its planned slopes through the switch point (height continuity);
    the terminal one's through it and the plan's next transition point (walking on), or
    re-anchored like the others (a final stop: nothing follows it)."""
    sp = prev["surf"]
    z_sw = sp[0] * Pb[0] + sp[1] * Pb[1] + sp[2]
    a_j, b_j = st["surf"][0], st["surf"][1]
    anchored = (a_j, b_j, z_sw - a_j * Pb[0] - b_j * Pb[1])
    if not last:
        return anchored
    nx = prm["next"]
    rej = rejoining_surface(lib, Pb, z_sw, prm["q_point"], st["e"], st["surf"])
    return tuple(nx * r + (1.0 - nx) * q for r, q in zip(rej, anchored, strict=True))


def _contacts(lib, prm, st, u, zu, surf, prev, Pa, Va, Pb, Vb, c):
    """Apex height, legs at the dual support's ends, friction cones; returns step j's omega."""
    g, half = prm["g"], prm["half"]
    lmin2, lmax2 = prm["lmin"] ** 2, prm["lmax"] ** 2
    u_prev, z_prev, surf_prev = prev["u"], prev["z"], prev["surf"]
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
    c["friction"].append(_friction(Pa, surf_prev, u_prev, z_prev, prev["plane"], prm["mu"]))
    c["friction"].append(_friction(Pc, surf, u, zu, st["plane"], prm["mu"]))
    # ... and the dual-support transfer, which turns the CoM from one surface's slope to the
    # next (a fast CoM between steep surfaces can lose its contact)
    c["friction"] += list(
        transfer_cone(Va, surf_prev, Vc, surf, half + prm["ds_after"], g, prm["mu"])
    )
    return w


def _terminal(lib, prm, st, u, w, Pb, Vb, out, c):
    """The terminal orbit's energy, the plan's next swing, the lateral offset at the apex;
    returns the lateral cost."""
    half = prm["half"]
    e, n = st["e"], st["n"]
    q = e[0] * (Pb[0] - u[0]) + e[1] * (Pb[1] - u[1])
    qd = e[0] * Vb[0] + e[1] * Vb[1]
    out["energy"] = qd * qd - w * w * (q * q - prm["d_stop"] ** 2) - prm["v_term"] ** 2
    out["behind"] = -q
    # the plan's next swing (lift-off half a dual support after T_N, landing half one before
    # the terminal orbit reaches the plan's transition) gets its minimum time
    vt = prm["v_term"] + (1.0 - prm["next"])
    reach = (lib.asinh(w * prm["q_trans"] / vt) - lib.asinh(w * q / vt)) / w
    out["next_swing"] = prm["next"] * (reach - 2.0 * half - prm["t_swing"])
    lat = n[0] * (Pb[0] - u[0]) + n[1] * (Pb[1] - u[1])
    latd = n[0] * Vb[0] + n[1] * Vb[1]
    # walking: the lateral offset from the foot at the sagittal apex (q = 0) of the terminal
    # orbit; a stop (walk = 0): the lateral capture point on the foot
    ratio = lib.fmin(lib.fmax(-q * w / lib.fmax(qd, 1e-3), 0.0), 0.99)
    tau = lib.atanh(ratio) / w
    at_apex = lat * lib.cosh(w * tau) + latd / w * lib.sinh(w * tau)
    # ... where the planned lateral orbit turns (zero lateral velocity)
    vel_apex = prm["walk"] * (lat * w * lib.sinh(w * tau) + latd * lib.cosh(w * tau))
    zeta = prm["walk"] * at_apex + (1.0 - prm["walk"]) * (lat + latd / w)
    c["terminal"] = [_LATERAL_TOL_M - (zeta - prm["zeta_term"])]
    c["terminal"].append(_LATERAL_TOL_M + (zeta - prm["zeta_term"]))
    c["terminal"] += [_LATERAL_TOL_M * w - vel_apex, _LATERAL_TOL_M * w + vel_apex]
    return prm["wlat"] * ((zeta - prm["zeta_term"]) ** 2 + (vel_apex / w) ** 2)


def _next_transfer(lib, prm, st, u, zu, w, surf, Pb, Vb, c) -> None:
    """The dual support from the terminal orbit into the plan's next step (``prm["nx_on"]``
    1; else every expression is 0): the terminal orbit from the switch (Pb, Vb) about foot
    ``u`` reaches the plan's transition point, the next stance continues about the plan's
    next foot; legs at the dual support's ends, the friction cones of the one leg at each end
    and the transfer's peak acceleration, as for the horizon's own dual supports."""
    on, nh = prm["nx_on"], prm["nx_half"]
    e = st["e"]
    vt = prm["v_term"] + (1.0 - prm["next"])
    q = e[0] * (Pb[0] - u[0]) + e[1] * (Pb[1] - u[1])
    tq = (lib.asinh(w * prm["q_trans"] / vt) - lib.asinh(w * q / vt)) / w
    Pa, Va = _pendulum(lib, Pb, Vb, u, w, tq - nh)
    Pq, Vq = _pendulum(lib, Pb, Vb, u, w, tq)
    un, zn, sn = prm["nx_u"], prm["nx_z"], prm["nx_surf"]
    Pc, Vc = _pendulum(lib, Pq, Vq, un, prm["nx_w"], nh)
    lmin2, lmax2 = prm["lmin"] ** 2, prm["lmax"] ** 2
    for leg in (_leg_sq(Pa, surf, un, zn), _leg_sq(Pc, sn, u, zu)):
        c["leg"] += [on * (lmax2 - leg), on * (leg - lmin2)]
    c["friction"].append(on * _friction(Pa, surf, u, zu, st["plane"], prm["mu"]))
    c["friction"].append(on * _friction(Pc, sn, un, zn, prm["nx_plane"], prm["mu"]))
    cones = transfer_cone(Va, surf, Vc, sn, 2.0 * nh, prm["g"], prm["mu"])
    c["friction"] += [on * x for x in cones]


def chain(lib, T, U, R, prm):
    """Constraint expressions of the chain: ``{name: list of (expr >= 0)}``, terminal, cost.

    ``T`` (N,) switch times, ``U`` (N, 2) footholds, ``R`` (N, 2) flywheel pivot shifts of the
    stances before each switch (along their heading and its left normal) (sequences of
    scalars); ``prm`` a dict of numbers (see :func:`parameters`). Works with numpy and with
    CasADi symbols.
    """
    N = len(T)
    prev = {
        "P": list(prm["p0"]),
        "V": list(prm["v0"]),
        "u": list(prm["u0"]),
        "z": prm["z0"],
        "surf": prm["surf0"],
        "w": prm["w0"],
        "t": prm["t0"],
        "plane": prm["plane0"],
    }
    c: dict[str, list] = {k: [] for k in _KEYS}
    cost = 0.0
    out: dict = {"surfaces": []}
    for j in range(N):
        st = prm["steps"][j]
        u = [U[j][0], U[j][1]]
        zu = st["plane"][0] * u[0] + st["plane"][1] * u[1] + st["plane"][2]
        Pa, Va, Pb, Vb, fly, e_prev = _stance(lib, prm, j, prev, T[j], R[j], c)
        cost = cost + fly
        _step_limits(prm, j, st, u, prev, T[j], e_prev, Va, Vb, c)
        surf = _step_surface(lib, prm, j == N - 1, st, Pb, prev)
        out["surfaces"].append(surf)
        w = _contacts(lib, prm, st, u, zu, surf, prev, Pa, Va, Pb, Vb, c)
        cost = cost + st["wfoot"] * ((u[0] - st["u_plan"][0]) ** 2 + (u[1] - st["u_plan"][1]) ** 2)
        if j > 0:
            d_prev = prm["steps"][j - 1]["dur"]
            cost = cost + prm["wdur"] * (T[j] - prev["t"] - d_prev) ** 2
        if j == N - 1:
            cost = cost + _terminal(lib, prm, st, u, w, Pb, Vb, out, c)
            _next_transfer(lib, prm, st, u, zu, w, surf, Pb, Vb, c)
        prev = {"P": Pb, "V": Vb, "u": u, "z": zu, "surf": surf, "w": w, "t": T[j]}
        prev["plane"] = st["plane"]
    return c, out, cost


def block_geometry(terrain, index: int | None, margin_m: float):
    """(plane (3,), inward normals (4, 2), offsets (4,)) of a block; free if index is None."""
    if index is None:
        return (0.0, 0.0, 0.0), np.zeros((4, 2)), np.full(4, -_FAR_M)
    b = terrain.blocks[index]
    inward, offset = b.half_planes
    return b.plane, inward, offset + margin_m


def _step_numbers(problem: RecoveryProblem, terrain, blocks, margin_m, approach) -> list[dict]:
    """Per step of the horizon: its frame, surface, block, anchors and cost weights."""
    N = len(problem.steps)
    weights = np.linspace(1.0, 10.0, N) if N > 1 else np.array([10.0])
    weights[-1] = 100.0  # the terminal foot rejoins the planned path
    steps = []
    for j, st in enumerate(problem.steps):
        plane, inward, offset = block_geometry(terrain, blocks[j], margin_m)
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
    return steps


def parameters(
    problem: RecoveryProblem, robot: RobotDescription, terrain, blocks, margin_m, approach=None
) -> dict:
    """The numbers of :func:`chain` for the given block of each step (None: free) and the
    direction of the CoM along the heading at each switch (``approach``, (N,) of +-1; default
    all forward)."""
    p0, v0, u0 = problem.com_W, problem.com_velocity_W, problem.stance_foot_W
    h0 = float(np.dot(problem.stance_surface[:2], u0[:2]) + problem.stance_surface[2] - u0[2])
    walk = problem.terminal_apex_velocity_mps > 0.0
    last = problem.steps[-1]
    q_point = np.asarray(problem.terminal_transition_W, float)
    nxt = walk and bool(np.all(np.isfinite(q_point)))
    if not nxt:
        q_point = np.asarray(last.planned_foot_W, float) + np.array([*last.e, 1.0])
    ns = problem.next_stance if nxt else None
    reach = problem.swing_target_W is not None and math.isfinite(problem.swing_speed_max_mps)
    if ns is not None:
        un = np.asarray(ns.foot_W, float)
        sn, fn, nh = tuple(ns.surface), tuple(ns.face), float(ns.half_ds_s)
        hn = float(sn[0] * un[0] + sn[1] * un[1] + sn[2] - un[2])
    else:  # placeholders of the same structure (the expressions are multiplied by 0)
        un, sn, fn, nh, hn = np.asarray(last.planned_foot_W, float), (0, 0, 1), (0, 0, 0), 0.1, 1
    return {
        "g": robot.gravity_mps2,
        "half": problem.half_ds_s,
        "p0": p0[:2],
        "v0": v0[:2],
        "u0": u0[:2],
        "z0": float(u0[2]),
        "surf0": tuple(problem.stance_surface),
        "w0": math.sqrt(robot.gravity_mps2 / h0),
        "e0": heading_frame(problem.stance_heading_rad)[0],
        "t0": problem.t0_s,
        "t_lo": problem.swing_liftoff_s,
        "t_free0": problem.shift_start_s,
        "t_swing": robot.min_swing_time_s,
        "t_first": problem.earliest_switch_s,
        "sw_on": 1.0 if reach else 0.0,
        "sw_v": float(problem.swing_speed_max_mps) if reach else 1.0,
        "sw_x": np.asarray(problem.swing_target_W, float)[:2] if reach else (0.0, 0.0),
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
        "nx_on": 1.0 if ns is not None else 0.0,
        "nx_u": un[:2],
        "nx_z": float(un[2]),
        "nx_surf": sn,
        "nx_plane": fn,
        "nx_half": nh,
        "nx_w": math.sqrt(robot.gravity_mps2 / max(hn, 0.1)),
        "steps": _step_numbers(problem, terrain, blocks, margin_m, approach),
    }


def violations(T, U, R, prm) -> dict[str, float]:
    """``{constraint name: largest violation}`` of a horizon (numpy; above 1e-5 only)."""
    c, out, _ = chain(np, list(T), [list(u) for u in U], [list(r) for r in R], prm)
    viol = {k: max(0.0, -min(float(x) for x in v)) for k, v in c.items() if v}
    viol["energy"] = max(0.0, abs(float(out["energy"])) - _ENERGY_TOL_M2PS2)
    viol["behind"] = max(0.0, -float(out["behind"]))
    viol["next_swing"] = max(0.0, -float(out["next_swing"]))
    dT = np.diff(np.concatenate([[prm["t0"]], T]))
    viol["order"] = max(0.0, -float(dT.min()))
    viol["stance"] = max(0.0, float(dT.max()) - MAX_STANCE_S)
    return {CONSTRAINT_NAMES.get(k, k): v for k, v in viol.items() if v > 1e-5}
