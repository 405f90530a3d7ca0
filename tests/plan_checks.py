"""An independent checker of psp-plan/1 documents: reads the JSON dict only.

It re-derives everything from the JSON (block planes from corners, the pendulum
acceleration from the moment balance) with numpy, using none of psp_opt's code, so
that a bug in the planner cannot hide in a shared helper.
"""

from __future__ import annotations

import numpy as np


def _plane(corners: np.ndarray) -> tuple[np.ndarray, float]:
    n = np.cross(corners[2] - corners[0], corners[3] - corners[1])
    n = n / np.linalg.norm(n)
    if n[2] < 0:
        n = -n
    return n, float(n @ corners[0])


def _inside(corners: np.ndarray, xy: np.ndarray) -> bool:
    c = corners[:, :2]
    signs = []
    for i in range(4):
        e = c[(i + 1) % 4] - c[i]
        signs.append(e[0] * (xy[1] - c[i][1]) - e[1] * (xy[0] - c[i][0]))
    return all(s >= -1e-9 for s in signs) or all(s <= 1e-9 for s in signs)


def check_plan_document(d: dict, nominal: bool = True, tol_force_n: float = 1e-6) -> dict:
    """Check a psp-plan/1 dict; raise AssertionError naming the first violation.

    Returns a summary with the largest residuals found.
    """
    assert d["format"] == "psp-plan/1"
    g, m = float(d["gravity"]), float(d["mass"])
    lim = d["limits"]
    mu = float(lim["friction_coefficient"])
    blocks = [np.asarray(b["corners"], dtype=float) for b in d["terrain"]["blocks"]]
    planes = [_plane(c) for c in blocks]
    steps = d["steps"]
    feet = np.array([s["foot"] for s in steps], dtype=float)
    # feet on block tops
    foot_normals = []
    for k, f in enumerate(feet):
        on = [i for i, c in enumerate(blocks) if _inside(c, f[:2])]
        assert on, f"step {k}: foot {f.tolist()} is on no block"
        zs = [(planes[i][1] - planes[i][0][:2] @ f[:2]) / planes[i][0][2] for i in on]
        top = int(np.argmax(zs))
        assert abs(zs[top] - f[2]) < 1e-6, f"step {k}: foot z {f[2]} != block top {zs[top]}"
        foot_normals.append(planes[on[top]][0])
    smp = d["samples"]
    t = np.asarray(smp["t"], dtype=float)
    p = np.asarray(smp["com"], dtype=float)
    v = np.asarray(smp["com_velocity"], dtype=float)
    a = np.asarray(smp["com_acceleration"], dtype=float)
    fly = np.asarray(smp["flywheel_torque"], dtype=float)
    # an external force on the CoM (a push), when the document lists one per sample
    ext = np.asarray(smp.get("external_force") or np.zeros((len(smp["t"]), 3)), dtype=float)
    contacts = smp["contacts"]
    forces = smp["forces"]
    n = t.size
    assert p.shape == v.shape == a.shape == fly.shape == ext.shape == (n, 3)
    assert len(contacts) == len(forces) == n
    gz = np.array([0.0, 0.0, g])
    worst = {
        "force": 0.0,
        "moment": 0.0,
        "pipm": 0.0,
        "surface": 0.0,
        "position_jump": 0.0,
        "velocity_jump": 0.0,
        "cone_ratio": 0.0,
        "leg_min": np.inf,
        "leg_max": 0.0,
    }
    for i in range(n):
        c = contacts[i]
        f = np.asarray(forces[i], dtype=float).reshape(-1, 3)
        assert len(c) in (1, 2) and f.shape[0] == len(c), f"sample {i}: contacts/forces mismatch"
        total = m * (a[i] + gz) - ext[i]
        err_f = float(np.max(np.abs(f.sum(axis=0) - total)))
        worst["force"] = max(worst["force"], err_f)
        assert err_f < tol_force_n * max(1.0, m * g), f"sample {i}: sum of forces off by {err_f} N"
        mom = sum(np.cross(feet[k] - p[i], fk) for k, fk in zip(c, f, strict=True)) + fly[i]
        err_m = float(np.max(np.abs(mom)))
        worst["moment"] = max(worst["moment"], err_m)
        assert err_m < 1e-6 * m * g, f"sample {i}: moment balance off by {err_m} N m"
        for k, fk in zip(c, f, strict=True):
            nrm = foot_normals[k]
            fn = float(fk @ nrm)
            ft = float(np.linalg.norm(fk - fn * nrm))
            assert fn >= -1e-9, f"sample {i}: foot {k} pulls on the ground ({fn} N)"
            if fn > 1e-9:
                worst["cone_ratio"] = max(worst["cone_ratio"], ft / fn)
            assert ft <= mu * fn + 1e-6, f"sample {i}: foot {k} force outside the friction cone"
            leg = float(np.linalg.norm(p[i] - feet[k]))
            worst["leg_min"] = min(worst["leg_min"], leg)
            worst["leg_max"] = max(worst["leg_max"], leg)
            assert lim["leg_length_min"] - 1e-9 <= leg <= lim["leg_length_max"] + 1e-9, (
                f"sample {i}: leg {k} length {leg} m outside the limits"
            )
        if len(c) == 1 and nominal:
            k = c[0]
            st = steps[k]
            aa, bb, cc = st["surface"]
            dz = p[i, 2] - (aa * p[i, 0] + bb * p[i, 1] + cc)
            worst["surface"] = max(worst["surface"], abs(dz))
            assert abs(dz) < 1e-9, f"sample {i}: CoM {dz} m off the surface of step {k}"
            assert np.max(np.abs(fly[i])) < 1e-9, f"sample {i}: flywheel torque in single support"
            h = aa * feet[k, 0] + bb * feet[k, 1] + cc - feet[k, 2]
            w2 = g / h
            assert abs(np.sqrt(w2) - st["omega"]) < 1e-9, f"step {k}: omega != sqrt(g/h)"
            # the PIPM derived from the moment balance with tau = 0
            xdd = w2 * (p[i, 0] - feet[k, 0])
            ydd = w2 * (p[i, 1] - feet[k, 1])
            pipm = np.array([xdd, ydd, aa * xdd + bb * ydd])
            err = float(np.max(np.abs(pipm - a[i])))
            worst["pipm"] = max(worst["pipm"], err)
            assert err < 1e-8, f"sample {i}: acceleration off the PIPM by {err} m/s^2"
    # continuity of position and velocity: trapezoid rule between samples
    dt = np.diff(t)
    assert np.all(dt > 0), "time must increase"
    res_p = np.abs(np.diff(p, axis=0) - 0.5 * dt[:, None] * (v[1:] + v[:-1])).max(axis=1)
    res_v = np.abs(np.diff(v, axis=0) - 0.5 * dt[:, None] * (a[1:] + a[:-1])).max(axis=1)
    # a velocity impulse listed in "disturbances" is a real velocity jump: the interval that
    # contains it may jump by the listed delta-v (and the position by that times the interval)
    for dist in d.get("disturbances", []):
        dv = np.asarray(dist.get("delta_velocity", [0.0, 0.0, 0.0]), dtype=float)
        if not np.any(dv):
            continue
        j = int(np.searchsorted(t, float(dist["t"]), side="right")) - 1
        for i in (j - 1, j):
            if 0 <= i < res_v.size:
                res_v[i] = max(0.0, res_v[i] - float(np.max(np.abs(dv))))
                res_p[i] = max(0.0, res_p[i] - float(np.max(np.abs(dv))) * float(dt[i]))
    jump_p, jump_v = float(res_p.max()), float(res_v.max())
    worst["position_jump"], worst["velocity_jump"] = float(jump_p), float(jump_v)
    # a smooth trajectory sampled at dt leaves trapezoid residuals of order jerk * dt^2 / 8;
    # a real jump (an impulse) leaves one of its own size
    assert jump_p < 1e-5, f"CoM position is not continuous ({jump_p} m)"
    assert jump_v < 2e-3, f"CoM velocity is not continuous ({jump_v} m/s)"
    return worst
