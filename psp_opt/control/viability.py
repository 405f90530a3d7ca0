"""Viability limit of the reduced model: the largest push after which *some* N-step recovery
returns the linear inverted pendulum to the planned gait (DESIGN.md section 7).

Model. Horizontal CoM ``c`` (m, world frame); per stance ``c'' = w^2 (c - p)``, ``w`` the plan
step's omega, pivot ``p = foot + r``, ``r`` the flywheel's pivot shift in the stance's heading
frame (sagittal e, lateral n = z x e): a decision per stance and axis held all stance, ``|r_axis|
<= r_max = flywheel_torque_max_nm / (m g)`` (0.10 m by default; 0 with ``flywheel=False``); the
wheel's momentum limit is ignored (flywheel limits are upper bounds). The closed form ``c(t) = p
+ (c0 - p) cosh(w t) + c0'/w sinh(w t)`` (capture point ``p + (xi0 - p) e^{w t}``) is exact in
any frame. Transfers are instantaneous, the swing foot's speed is free (or, with
``swing_speed_max_mps``, bounded). The LIP's force is along
the leg (foot to CoM) where the pivot shift is off; it stays in the friction cone of the foot's
block face at the ends of each dual support (at the switch for instantaneous transfers): the rear
leg as it starts, the landing leg as it ends.

Push: a velocity impulse ``dv`` (m/s) on the nominal state at ``t_p = t_s + phi (t_e - t_s)`` of
step k's planned single support (``plan.modes``), along (step k's heading frame) forward ``+e``,
backward ``-e``, outward (the stance foot's side, ``+n`` for a left stance) or inward. Recovery:
N steps alternating legs, the first with the swing leg; decisions: touchdown times
``T_1 < ... < T_N``, footholds ``u_j`` (heights from their blocks), pivot shifts of stances 0..N-1
(stance 0 on step k's foot; stance j uses plan step ``k+j``, past the end its last). Constraints:
``T_1 >= max(t_p + reaction_time_s, liftoff(k-1) + min_swing_time_s)`` (the swing foot's planned
lift-off; step 0: its single support's start); with a finite ``swing_speed_max_mps`` the first
foothold within that speed times ``T_1 - d/2 - t_p`` of the planned one, which the swing foot is
heading to when the push comes (a swing foot of finite speed; the closed loop's horizons bound
it from the foothold each re-solve finds the swing heading to, so successive re-solves add
up); ``T_{j+1} - T_j >= min_swing_time_s``, stances
``<= max_stance_s``; step width ``side_j n_j . (u_j - u_{j-1})`` in ``[step_width_min,
step_width_max]`` (``n_j``: the landing step's heading; feet never cross), ``|u_j - u_{j-1}| <=
step_length_max``; landing and trailing leg lengths at each touchdown in the leg range, with
the CoM height of the stance step's planned CoM surface (its apex height over the planned foot)
shifted by the stance foot's height change (an approximation: the pendulum keeps its surface);
feet ``foot_margin_m`` inside a block, for every combination of blocks within
``block_radius_m`` of the planned footholds (``blocks="reachable"``) or the planned ones.

Terminal ("returns to walking") at ``T_N`` relative to ``u_N``, step ``k+N``'s frame: orbital
energy ``q'^2 - w^2 q^2`` in the band of apex speeds ``|v_plan| +- energy_tol_mps``, moving the
planned way, landing early enough to leave ``min_swing_time_s`` before the plan's switch onto
step k+N+1; the lateral capture-point offset at the sagittal apex, ``(l + l'/w) e^{w tau}`` with
``q(tau) = 0`` (``|tau| <= max_stance_s``), = the plan's lateral apex offset +- ``lateral_tol_m``
(the convergent part decays by itself). If step k+N is the last (a stop), a turnaround or past
the end: a stop, the capture point within ``r_max`` of foot N per axis (``lateral_tol_m``
without the flywheel). The limit, the largest ``dv`` in ``[0, dv_max]`` with a recovery: a
CasADi Opti NLP (IPOPT) maximising ``dv`` per block combination from several starts; answers
are re-evaluated in NumPy and kept only if they meet every constraint to 1e-6.

The table of limits is printed by ``bench/bench_viability.py``. Sagittal limits are large (often
``dv_max``): the swing foot's speed is free. The NLP is local (several starts per block
combination); the brute-force grids of ``tests/test_viability.py`` bound it on small cases.
"""

from __future__ import annotations

import itertools
import math
import time
from types import SimpleNamespace

import numpy as np

from psp_opt.control.contact_cones import leg_cone, transfer_cone
from psp_opt.control.viability_blocks import combinations, project
from psp_opt.control.viability_push import DIRECTIONS, check_push, lip_propagate, push_state
from psp_opt.control.viability_types import ViabilityOptions, ViabilityResult
from psp_opt.errors import InfeasiblePlanError, InvalidParameterError
from psp_opt.model.contact import Mode
from psp_opt.model.frames import heading_frames
from psp_opt.plan import Plan

FEASIBILITY_TOL = 1e-6
"""Largest constraint violation (native units) of an accepted solution."""
BINDING_TOL = 1e-5
"""A constraint whose margin is below this (native units) is reported as binding."""
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_NOT_REPORTED = ("dv:min", "terminal_tau:min", "terminal_tau:max")


def _setup(plan: Plan, k: int, opt: ViabilityOptions) -> SimpleNamespace:
    """Everything about (plan, push step, options) but the push itself."""
    steps, rob, n = plan.steps, plan.robot, opt.n_steps
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k < len(steps):
        raise InvalidParameterError(f"step must be an index in [0, {len(steps)}), got {k!r}")
    ss = [(a, b) for m, a, b, s in plan.modes if m != Mode.DUAL and tuple(s) == (k,)]
    if not ss:
        raise InvalidParameterError(f"step {k} has no single-support phase in plan.modes")
    last, tol = len(steps) - 1, opt.energy_tol_mps
    st = [steps[min(k + j, last)] for j in range(n + 1)]
    tgt = steps[k + n] if k + n < last else None
    t_nom, u_nom, (e, nl) = [], [], heading_frames([s.heading_rad for s in st])
    for j in range(1, n + 1):
        t = steps[k + j - 1].transition_time_s if k + j - 1 < last else math.nan
        t_nom.append(t if math.isfinite(t) else (t_nom[-1] if t_nom else ss[0][1]) + 0.6)
        back = u_nom[-2] if len(u_nom) >= 2 else steps[last - 1].foot_W[:2]  # past the end
        u_nom.append(steps[k + j].foot_W[:2] if k + j <= last else back)
    out = SimpleNamespace(
        k=int(k),
        n=n,
        opt=opt,
        walk=tgt is not None and not tgt.turnaround and tgt.orbital_energy > (2 * tol) ** 2,
        w=np.array([s.omega for s in st]),
        e=e,
        nl=nl,
        surf=np.array([[s.surface.a, s.surface.b, s.surface.c, s.foot_W[2]] for s in st]),
        foot0=steps[k].foot_W.copy(),
        face0=plan.terrain.blocks[steps[k].block_index].plane,
        mu=opt.friction_share * rob.friction_coefficient,
        side=(1.0 if steps[k].stance == "left" else -1.0) * (-1.0) ** np.arange(n + 1),
        t_ss=(float(ss[0][0]), float(ss[0][1])),
        liftoff_s=float(steps[k - 1].liftoff_time_s) if k > 0 else float(ss[0][0]),
        r_eff=opt.flywheel_share * rob.flywheel_torque_max_nm / rob.weight_n if opt.flywheel else 0,
        u_nom=np.array(u_nom, float),
        t_nom=np.array(t_nom),
        planned_blocks=tuple(s.block_index for s in st[1:]),
    )
    if out.walk:  # energy band, lateral apex offset, walking sense, latest landing offset
        v, sgn = math.sqrt(tgt.orbital_energy), math.copysign(1.0, tgt.apex_velocity_mps)
        q_end = sgn * float(out.e[n] @ (tgt.transition_com_W[:2] - tgt.foot_W[:2]))
        w = out.w[n]
        q_end = v / w * math.sinh(math.asinh(w * q_end / v) - w * rob.min_swing_time_s)
        out.target = ((v - tol) ** 2, (v + tol) ** 2, tgt.lateral_apex_offset_m, sgn, q_end)
    out.combos = combinations(plan, out, opt)
    out.nx = 1 + 3 * n + (2 * n if opt.flywheel else 0) + (1 if out.walk else 0)
    return out


def _unpack(x, st) -> dict:
    """Decision vector -> dv, T (N,), U (N pairs), R (N pairs or None), tau (or None)."""
    n, i = st.n, 1 + 3 * st.n
    pairs = [(x[1 + n + 2 * j], x[2 + n + 2 * j]) for j in range(n)]
    shifts = [(x[i + 2 * j], x[i + 2 * j + 1]) for j in range(n)] if st.r_eff else None
    tau = x[st.nx - 1] if st.walk else None
    return {"dv": x[0], "T": [x[1 + j] for j in range(n)], "U": pairs, "R": shifts, "tau": tau}


def _params(p, st) -> dict:
    """Parameter vector (8 + 15 N) -> push state and times, per-foot block faces."""
    faces = [(p[8 + 15 * j :], p[16 + 15 * j :], p[20 + 15 * j :]) for j in range(st.n)]
    return {"c0": p[0:2], "v0": p[2:4], "d": p[4:6], "tp": p[6], "t1": p[7], "faces": faces}


def _chain(dec: dict, prm: dict, st) -> tuple[list[tuple], list[tuple]]:
    """States ``(c, v)`` (pairs of scalars) at the switches T_1..T_N, and at the two ends
    ``T_j -+ d/2`` of each dual support (``[(before, after)]``)."""
    h = 0.5 * st.opt.dual_support_s
    c, v = prm["c0"], [prm["v0"][i] + dec["dv"] * prm["d"][i] for i in range(2)]
    foot, t_prev, out, ends = st.foot0, prm["tp"], [], []

    def go(c, v, piv, w, tau):
        new = [lip_propagate(c[i], v[i], piv[i], w, tau) for i in range(2)]
        return (new[0][0], new[1][0]), (new[0][1], new[1][1])

    for j in range(st.n):
        r = dec["R"][j] if dec["R"] is not None else (0.0, 0.0)
        piv = [foot[i] + r[0] * st.e[j][i] + r[1] * st.nl[j][i] for i in range(2)]
        a = h if j > 0 else 0.0  # the rest of the previous dual support, unforced
        c, v = go(c, v, foot, st.w[j], a)
        if j > 0:
            ends[-1] = (ends[-1][0], (c, v))
        c, v = go(c, v, piv, st.w[j], dec["T"][j] - t_prev - a - h)
        before = (c, v)
        c, v = go(c, v, foot, st.w[j], h)
        out.append((c, v))
        ends.append((before, None))
        foot, t_prev = dec["U"][j], dec["T"][j]
    ends[-1] = (ends[-1][0], go(c, v, foot, st.w[st.n], h))
    return out, ends


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1]


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _rows(lib, x, p, st, rob) -> list[tuple]:
    """Every constraint as ``(name, g, lb, ub)``: the NLP's and the NumPy re-evaluation's."""
    opt, inf, dec, prm = st.opt, math.inf, _unpack(x, st), _params(p, st)
    (states, ends), h = _chain(dec, prm, st), 0.5 * opt.dual_support_s
    T, U, stance = dec["T"], dec["U"], opt.max_stance_s
    rows = [("dv", dec["dv"], 0.0, opt.dv_max_mps)]
    rows.append(("first_touchdown", T[0] - h - prm["t1"], 0, inf))
    if math.isfinite(opt.swing_speed_max_mps):  # from the planned foothold, at finite speed
        reach = opt.swing_speed_max_mps * (T[0] - h - prm["tp"])
        du = (U[0][0] - st.u_nom[0][0], U[0][1] - st.u_nom[0][1])
        rows.append(("swing_reach", reach * reach - _dot(du, du), 0.0, inf))
    rows.append(("max_stance[1]", T[0] - prm["tp"], -inf, stance))
    legs, g0 = (rob.leg_length_min_m**2, rob.leg_length_max_m**2), rob.gravity_mps2
    z_prev, u_prev, face_prev = st.foot0[2], st.foot0, st.face0
    for j in range(1, st.n + 1):
        u, (inward, off, plane), c = U[j - 1], prm["faces"][j - 1], states[j - 1][0]
        if j > 1:
            swing = rob.min_swing_time_s + opt.dual_support_s
            rows.append((f"swing_time[{j}]", T[j - 1] - T[j - 2], swing, inf))
            rows.append((f"max_stance[{j}]", T[j - 1] - T[j - 2], -inf, stance))
        du = (u[0] - u_prev[0], u[1] - u_prev[1])
        width = st.side[j] * _dot(st.nl[j], du)
        rows.append((f"step_width[{j}]", width, rob.step_width_min_m, rob.step_width_max_m))
        rows.append((f"step_length[{j}]", _dot(du, du), -inf, rob.step_length_max_m**2))
        for i in range(4):
            g = inward[2 * i] * u[0] + inward[2 * i + 1] * u[1] - off[i]
            rows.append((f"foothold_on_block[{j}]", g, opt.foot_margin_m, inf))
        z = plane[0] * u[0] + plane[1] * u[1] + plane[2]
        points = [(c, j - 1, z_prev)]  # (CoM, stance whose surface it is on, its foot height)
        if h > 0.0:
            points += [(ends[j - 1][0][0], j - 1, z_prev), (ends[j - 1][1][0], j, z)]
        # the leg carrying the whole force: at the switch both (instantaneous), else the rear
        # one as the dual support starts and the landing one as it ends
        carry = [("landing", "trailing")] if h == 0.0 else [(), ("trailing",), ("landing",)]
        for (cc, i_s, z_st), carried in zip(points, carry, strict=True):
            a, b, c0, fz = st.surf[i_s]
            z_com = a * cc[0] + b * cc[1] + c0 + z_st - fz
            feet = {"landing": (u, z, plane), "trailing": (u_prev, z_prev, face_prev)}
            for name, (f, zf, face) in feet.items():
                d = (cc[0] - f[0], cc[1] - f[1], z_com - zf)
                rows.append((f"leg_length_{name}[{j}]", _dot3(d, d), *legs))
                if name in carried:
                    rows.append((f"friction_cone_{name}[{j}]", leg_cone(d, face, st.mu), 0.0, inf))
        if h > 0.0:  # the transfer from the one stance's surface to the next
            (_, va), (_, vc) = ends[j - 1]
            cone, support = transfer_cone(va, st.surf[j - 1], vc, st.surf[j], 2 * h, g0, st.mu)
            rows.append((f"friction_cone_transfer[{j}]", cone, 0.0, inf))
            rows.append((f"transfer_support[{j}]", support, 0.0, inf))
        z_prev, u_prev, face_prev = z, u, plane
        shift = dec["R"][j - 1] if st.r_eff else ()
        for ax, r in zip(("sagittal", "lateral"), shift, strict=False):
            rows.append((f"pivot_shift_{ax}[{j - 1}]", r, -st.r_eff, st.r_eff))
    return rows + _terminal_rows(lib, dec, states[-1], st)


def _terminal_rows(lib, dec: dict, state, st) -> list[tuple]:
    (c, v), n, u = state, st.n, dec["U"][-1]
    w, d = st.w[n], (c[0] - u[0], c[1] - u[1])
    dq, dl, vq, vl = _dot(st.e[n], d), _dot(st.nl[n], d), _dot(st.e[n], v), _dot(st.nl[n], v)
    if not st.walk:
        r = st.r_eff if st.r_eff else st.opt.lateral_tol_m
        return [("terminal_capture", dq + vq / w, -r, r), ("terminal_capture", dl + vl / w, -r, r)]
    (e_lo, e_hi, lat, sgn, q_end), tau, tol = st.target, dec["tau"], st.opt.lateral_tol_m
    return [
        ("terminal_energy", vq * vq - w * w * dq * dq, e_lo, e_hi),
        ("terminal_direction", sgn * vq, 0.0, math.inf),
        ("terminal_phase", sgn * dq, -math.inf, q_end),
        ("terminal_apex_phase", dq + vq / w * lib.tanh(w * tau), 0.0, 0.0),
        ("terminal_tau", tau, -st.opt.max_stance_s, st.opt.max_stance_s),
        ("terminal_lateral", (dl + vl / w) * lib.exp(w * tau), lat - tol, lat + tol),
    ]


class _Nlp:
    """The Opti problem of one (plan, step, options); the push and the blocks are parameters."""

    def __init__(self, plan: Plan, st):
        import casadi as ca

        self.opti = o = ca.Opti()
        self.x, self.p = o.variable(st.nx), o.parameter(8 + 15 * st.n)
        for _name, g, lb, ub in _rows(ca, self.x, self.p, st, plan.robot):
            if not isinstance(g, ca.MX) or g.is_constant():
                continue  # e.g. the transfer's support between level surfaces: checked below
            o.subject_to(g == lb if lb == ub else o.bounded(lb, g, ub))
        o.minimize(-self.x[0])
        opts = {"expand": True, "print_time": False, "error_on_fail": False}
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": 300, "tol": 1e-8}
        o.solver("ipopt", opts, ipopt | {"constr_viol_tol": 1e-8})

    def solve(self, p: np.ndarray, x0: np.ndarray) -> tuple[str, np.ndarray]:
        """IPOPT from ``x0``: its return status and last iterate."""
        o = self.opti
        o.set_value(self.p, p)
        o.set_initial(self.x, x0)
        o.set_initial(o.lam_g, 0)
        from psp_opt.optim.ipopt import interruptible

        try:
            with interruptible(o):
                value = o.solve_limited().value
        except RuntimeError:  # IPOPT gave up: inspect the last iterate
            value = o.debug.value
        x = np.atleast_1d(np.asarray(value(self.x), float)).ravel()
        return str(o.stats().get("return_status", "unknown")), x


def _margins(plan: Plan, st, p, x) -> list[tuple[str, float]]:
    """``(name, margin)`` of every constraint at ``x`` (margin >= 0: satisfied)."""
    out = []
    with np.errstate(all="ignore"):
        for name, g, lb, ub in _rows(np, x, p, st, plan.robot):
            two, g = math.isfinite(lb) and math.isfinite(ub), float(g)
            out += [(name + (":min" if two else ""), g - lb)] if math.isfinite(lb) else []
            out += [(name + (":max" if two else ""), ub - g)] if math.isfinite(ub) else []
    return [(nm, -math.inf if math.isnan(m) else m) for nm, m in out]


def _guesses(plan: Plan, st, p: np.ndarray, combo, warm=None) -> list[np.ndarray]:
    """Starts: the plan's continuation (dv = 0) and it shifted along pushes of 0.75, 1.5 and
    2.25 m/s with the shortest swings and the pivot shifted along the push (feet moved onto the
    blocks); with ``warm`` (another combination's best) that, and the shift along its push."""
    n, prm, swing = st.n, _params(p, st), plan.robot.min_swing_time_s + 1e-3
    blocks = [plan.terrain.blocks[b] for b in combo]
    d = st.opt.dual_support_s
    fast = prm["t1"] + 0.5 * d + 1e-3 + (swing + d) * np.arange(n)
    t = np.maximum(st.t_nom, fast)
    out = []
    for dv in (None, float(warm[0])) if warm is not None else (0.0, 0.75, 1.5, 2.25):
        x = warm.copy() if dv is None else np.zeros(st.nx)
        if dv is not None:
            cp = dv / st.w[0] * math.exp(st.w[0] * (fast[0] - prm["tp"])) if dv else 0.0
            x[0], x[1 : 1 + n] = dv, t if dv == 0 else fast
            x[1 + n : 1 + 3 * n] = (st.u_nom + min(cp, 0.4) * prm["d"]).ravel()
            if st.r_eff:
                frame = np.array([st.e[0] @ prm["d"], st.nl[0] @ prm["d"]])  # pivot along the push
                x[1 + 3 * n : 1 + 5 * n] = np.tile(st.r_eff * frame * (dv > 0), n)
        feet = zip(x[1 + n : 1 + 3 * n].reshape(n, 2), blocks, strict=True)
        x[1 + n : 1 + 3 * n] = np.ravel([project(u, b, st.opt.foot_margin_m) for u, b in feet])
        if st.walk and dv is not None:  # time from the last touchdown to the apex
            dec = _unpack(x, st)
            (c, v), u, w = _chain(dec, prm, st)[0][-1], dec["U"][-1], st.w[n]
            ratio = -w * _dot(st.e[n], (c[0] - u[0], c[1] - u[1])) / _dot(st.e[n], v)
            x[-1] = math.atanh(np.clip(ratio, -0.95, 0.95)) / w
        out.append(x)
    return out


def _limit(plan: Plan, st, nlp: _Nlp, direction: str, phase: float) -> ViabilityResult:
    """Maximise dv over the block combinations and starts; keep verified points; polish the best."""
    phase = check_push(direction, phase)
    p0, t1_reason = push_state(plan, st, direction, phase)
    best, t_solve, nominal = None, 0.0, None

    def run(p, combo, x0):
        nonlocal best, t_solve
        t0 = time.perf_counter()
        status, x = nlp.solve(p, x0)
        t_solve += time.perf_counter() - t0
        for cand, stat in ((x, status), (x0, "start point")):
            margins, key = _margins(plan, st, p, cand), (round(cand[0], 6), stat in CONVERGED)
            if min(m for _, m in margins) >= -FEASIBILITY_TOL and (not best or key > best[0]):
                best = (key, cand, combo, stat, margins, p)

    for combo in st.combos:
        hp = [(plan.terrain.blocks[b].half_planes, plan.terrain.blocks[b].plane) for b in combo]
        p = np.concatenate([p0] + [np.r_[np.ravel(a), b, c] for (a, b), c in hp])
        starts = _guesses(plan, st, p, combo, None if best is None else best[1])
        nominal = nominal or (p, starts[0])
        for x0 in starts:
            run(p, combo, x0)
    if best is not None and not best[0][1]:
        run(best[5], best[2], best[1])
    if best is None:
        name, m = min(_margins(plan, st, *nominal), key=lambda r: r[1])
        msg = f"no recovery found even for dv = 0 ({direction} push at phase {phase}); the "
        msg += f"plan's own continuation violates {name} by {-m:.3g}"
        raise InfeasiblePlanError(msg, constraint=name.split("[")[0].split(":")[0], step=st.k)
    (dv, converged), x, combo, status, margins, _ = best
    binding = [t1_reason if nm == "first_touchdown" else nm for nm, m in margins if m < BINDING_TOL]
    binding = [b for b in binding if not b.startswith("terminal_apex_phase")]
    dec, blocks = _unpack(x, st), [plan.terrain.blocks[b] for b in combo]
    feet = [(*u, b.height_at(*u)) for u, b in zip(dec["U"], blocks, strict=True)]
    return ViabilityResult(
        dv_mps=dv,
        direction=direction,
        phase=phase,
        step=st.k,
        push_time_s=float(p0[6]),
        footholds_W=np.array(feet, float),
        touchdown_times_s=np.array(dec["T"], float),
        pivot_shifts_m=np.array(dec["R"] if st.r_eff else np.zeros((st.n, 2)), float),
        blocks=tuple(int(b) for b in combo),
        terminal="walk" if st.walk else "stop",
        success=converged,
        status=status if converged else f"not converged; verified lower bound from: {status}",
        binding=tuple(dict.fromkeys(b for b in binding if b not in _NOT_REPORTED)),
        solve_time_s=t_solve,
    )


def _prepare(plan: Plan, step: int, options: ViabilityOptions | None):
    options = ViabilityOptions() if options is None else options
    if not isinstance(plan, Plan):
        raise InvalidParameterError(f"plan must be a Plan, got {type(plan).__name__}")
    if not isinstance(options, ViabilityOptions):
        raise InvalidParameterError(f"options must be ViabilityOptions, got {options!r}")
    st = _setup(plan, step, options)
    return st, _Nlp(plan, st)


def viability_limit(plan: Plan, step: int, direction: str, phase=0.5, options=None):
    """:class:`ViabilityResult`: the largest push (m/s) at ``phase`` of step ``step``'s single
    support along ``direction`` (one of :data:`DIRECTIONS`) after which an N-step recovery
    returns to the planned gait; ``options`` a :class:`ViabilityOptions` (default if None).

    Raises:
        InvalidParameterError: a bad step, direction, phase or options (naming the value).
        InfeasiblePlanError: no recovery even for ``dv = 0`` (naming the constraint).
    """
    check_push(direction, phase)
    st, nlp = _prepare(plan, step, options)
    return _limit(plan, st, nlp, direction, phase)


def viability_table(
    plan: Plan, step: int, phases=(0.2, 0.5, 0.8), directions=DIRECTIONS, options=None
) -> list[ViabilityResult]:
    """:func:`viability_limit` for every (direction, phase), direction-major; one NLP build."""
    if isinstance(directions, str) or not np.iterable(phases) or not np.iterable(directions):
        raise InvalidParameterError("phases and directions must be sequences")
    for d, ph in itertools.product(directions, phases):
        check_push(d, ph)
    st, nlp = _prepare(plan, step, options)
    return [_limit(plan, st, nlp, d, ph) for d in directions for ph in phases]
