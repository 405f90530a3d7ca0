"""An independent check that a psp-plan/1 document meets its keyframes (paper Def. 4).

It reads the JSON dict only (numpy, none of psp_opt's code): for every step but the last it
finds, in the samples where that step's foot alone is in contact, the instant the CoM passes
over the foot along the step's heading (cubic Hermite interpolation of the sagittal offset
with its velocity), and the CoM height above the foot and the sagittal velocity then.
"""

from __future__ import annotations

import numpy as np


def _hermite(t0, t1, x0, x1, v0, v1, t):
    """Cubic Hermite interpolant on [t0, t1] with values x and slopes v, at t."""
    h = t1 - t0
    u = (t - t0) / h
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    return h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1


def measured_apexes(doc: dict) -> list[tuple[float, float, float] | None]:
    """Per step: ``(time, height above the foot, sagittal velocity)`` when the CoM passes
    over the foot in single support on it, or None when it never does there."""
    smp = doc["samples"]
    t = np.asarray(smp["t"], dtype=float)
    p = np.asarray(smp["com"], dtype=float)
    v = np.asarray(smp["com_velocity"], dtype=float)
    a = np.asarray(smp["com_acceleration"], dtype=float)
    out = []
    for k, st in enumerate(doc["steps"]):
        foot = np.asarray(st["foot"], dtype=float)
        e = np.array([np.cos(st["heading"]), np.sin(st["heading"])])
        idx = [i for i, c in enumerate(smp["contacts"]) if list(c) == [k]]
        s = (p[idx, :2] - foot[:2]) @ e
        sd = v[idx, :2] @ e
        found = None
        if idx and abs(s[0]) < 1e-12:
            i = idx[0]
            found = (t[i], p[i, 2] - foot[2], sd[0])
        for j in range(len(idx) - 1):
            i0, i1 = idx[j], idx[j + 1]
            if found or i1 != i0 + 1 or s[j] * s[j + 1] > 0:
                continue
            lo, hi = t[i0], t[i1]
            for _ in range(60):  # bisection on the Hermite interpolant of s(t)
                mid = 0.5 * (lo + hi)
                sm = _hermite(t[i0], t[i1], s[j], s[j + 1], sd[j], sd[j + 1], mid)
                if sm * s[j] > 0:
                    lo = mid
                else:
                    hi = mid
            tc = 0.5 * (lo + hi)
            z = _hermite(t[i0], t[i1], p[i0, 2], p[i1, 2], v[i0, 2], v[i1, 2], tc)
            sdd = a[[i0, i1], :2] @ e
            vel = _hermite(t[i0], t[i1], sd[j], sd[j + 1], sdd[0], sdd[1], tc)
            found = (tc, z - foot[2], vel)
        out.append(found)
    return out


def check_keyframes_met(
    doc: dict, keyframes: list[dict], tol_m: float = 1e-3, tol_mps: float = 1e-3
) -> float:
    """Assert that every step but the last meets ``keyframes`` (dicts with ``apex_height``
    and ``apex_velocity``), measured from the samples and as the document reports it.

    Returns the largest error found (m or m/s).
    """
    apexes = measured_apexes(doc)
    worst = 0.0
    for k, (kf, got, st) in enumerate(zip(keyframes, apexes, doc["steps"], strict=False)):
        if k == len(doc["steps"]) - 1 or kf.get("turnaround_offset") is not None:
            continue
        assert got is not None, f"step {k}: the CoM never passes over the foot"
        dh = got[1] - kf["apex_height"]
        dv = got[2] - kf["apex_velocity"]
        assert abs(dh) < tol_m, f"step {k}: apex height off by {dh * 1e3:.2f} mm"
        assert abs(dv) < tol_mps, f"step {k}: apex velocity off by {dv * 1e3:.2f} mm/s"
        rep = st["apex"]
        assert abs(rep["keyed"]["height"] - kf["apex_height"]) < 1e-12
        assert abs(rep["keyed"]["velocity"] - kf["apex_velocity"]) < 1e-12
        assert abs(rep["achieved"]["height"] - got[1]) < tol_m / 10
        assert abs(rep["achieved"]["velocity"] - got[2]) < tol_mps / 10
        worst = max(worst, abs(dh), abs(dv))
    return worst
