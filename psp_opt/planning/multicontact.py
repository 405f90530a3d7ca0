"""Multi-contact (dual-support) phases around step transitions (paper Remark 2).

The CoM follows a fifth-order polynomial that matches position, velocity and
acceleration of the single-support arcs at both ends, so the CoM acceleration —
and with it the total contact force — is continuous. The total force
``F = m (p'' + g e_z)`` is split between the trailing foot ``p1`` and the leading
foot ``p2`` as

    f1 = (1 - lam) F + s d,    f2 = lam F - s d,    d = (p2 - p1) / |p2 - p1|

``lam`` moves the effective centre of pressure along the segment between the feet;
it minimises the moment about the CoM that the feet leave unbalanced (0 at the start,
1 at the end of the phase, where ``F`` points at one foot). ``s`` is the internal
force along ``d``, which adds no moment; it vanishes at both ends of the phase and
minimises the load-normalised tangential forces so that both feet stay deep inside
their friction cones. Any remaining
moment is assigned to the flywheel and reported.
"""

from __future__ import annotations

import numpy as np


def quintic_coefficients(x0, v0, a0, x1, v1, a1, duration_s) -> np.ndarray:
    """Coefficients ``c`` (6, D) of ``x(t) = sum_k c_k t^k`` on ``[0, T]`` matching both ends.

    ``x0, v0, a0, x1, v1, a1``: (D,) boundary positions, velocities, accelerations, and
    ``duration_s`` T (s); or K phases at once: (K, D) ends and (K,) durations, giving
    coefficients (K, 6, D) (each the same numbers as its phase alone).
    """
    if np.ndim(duration_s) == 0:
        ends = (np.atleast_1d(np.asarray(q, dtype=float))[None] for q in (x0, v0, a0, x1, v1, a1))
        return quintic_coefficients(*ends, [duration_s])[0]
    x0, v0, a0, x1, v1, a1 = (np.asarray(q, dtype=float) for q in (x0, v0, a0, x1, v1, a1))
    Ts = [float(T) for T in duration_s]
    c0, c1, c2 = x0, v0, 0.5 * a0
    # remaining three from the end conditions (the matrix entries in Python floats)
    M = np.array(
        [
            [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
            for T in Ts
        ]
    )
    T, T2 = np.array(Ts)[:, None], np.array([T**2 for T in Ts])[:, None]
    rhs = np.stack([x1 - (c0 + c1 * T + c2 * T2), v1 - (c1 + 2 * c2 * T), a1 - 2 * c2], axis=1)
    c345 = np.linalg.solve(M, rhs)
    return np.concatenate([np.stack([c0, c1, c2], axis=1), c345], axis=1)


def quintic_coefficients_batch(x0, v0, a0, x1, v1, a1, durations_s) -> np.ndarray:
    """Batched :func:`quintic_coefficients`: (M,) durations -> coefficients (M, 6, D)."""
    T = np.asarray(durations_s, dtype=float)[:, None, None]
    x0, v0, a0, x1, v1, a1 = (np.asarray(q, dtype=float)[None, :] for q in (x0, v0, a0, x1, v1, a1))
    Tm = T[:, 0, 0]
    M = np.empty((Tm.size, 3, 3))
    M[:, 0] = np.stack([Tm**3, Tm**4, Tm**5], axis=1)
    M[:, 1] = np.stack([3 * Tm**2, 4 * Tm**3, 5 * Tm**4], axis=1)
    M[:, 2] = np.stack([6 * Tm, 12 * Tm**2, 20 * Tm**3], axis=1)
    Tc = Tm[:, None]
    rhs = np.stack(
        [
            x1 - (x0 + v0 * Tc + 0.5 * a0 * Tc**2),
            v1 - (v0 + a0 * Tc),
            np.broadcast_to(a1 - a0, (Tm.size, x0.shape[1])),
        ],
        axis=1,
    )  # (M, 3, D)
    c345 = np.linalg.solve(M, rhs)
    head = np.broadcast_to(np.stack([x0[0], v0[0], 0.5 * a0[0]])[None], (Tm.size, 3, x0.shape[1]))
    return np.concatenate([head, c345], axis=1)


def cross3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (or (3,) broadcast), without np.cross overhead."""
    u = np.asarray(u)
    v = np.asarray(v)
    return np.stack(
        [
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ],
        axis=-1,
    )


def quintic_eval(coeffs: np.ndarray, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration (each (N, D)) of a quintic at times ``t`` (N,) (s).

    ``coeffs``: (6, D) from :func:`quintic_coefficients`, or (N, 6, D): one quintic per time.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
    c = coeffs if np.ndim(coeffs) == 2 else np.moveaxis(coeffs, 1, 0)
    p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
    a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
    return p, v, a


def quintic_eval_rows(coeffs: np.ndarray, t: np.ndarray):
    """:func:`quintic_eval` of one quintic per time: ``coeffs`` (N, 6, D), ``t`` (N,) (s);
    the same numbers, one component at a time (no broadcasting over rows of D)."""
    t = np.asarray(t, dtype=float)
    out = [np.empty((t.size, coeffs.shape[2])) for _ in range(3)]
    for j in range(coeffs.shape[2]):
        c0, c1, c2, c3, c4, c5 = (coeffs[:, i, j] for i in range(6))
        out[0][:, j] = c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))
        out[1][:, j] = c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))
        out[2][:, j] = 2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))
    return tuple(out)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def split_contact_forces(
    com_W: np.ndarray,
    com_acc_W: np.ndarray,
    foot1_W: np.ndarray,
    foot2_W: np.ndarray,
    normal1_W: np.ndarray,
    normal2_W: np.ndarray,
    mass_kg: float,
    gravity_mps2: float,
    friction_coefficient: float | None = None,
):
    """Split the total contact force between two point feet.

    Args:
        com_W, com_acc_W: (N, 3) CoM positions (m) and accelerations (m/s^2).
        foot1_W, foot2_W: (3,) or (N, 3) trailing and leading foot positions (m).
        normal1_W, normal2_W: (3,) or (N, 3) unit surface normals under the feet.
        mass_kg, gravity_mps2: m (kg), g (m/s^2).
        friction_coefficient: if given, samples whose split leaves a friction cone are split
            again: among shares ``lam`` in 0, 0.05, .., 1 (each with its best internal force)
            the one inside both cones with the least flywheel moment is taken (none inside:
            the first split is kept, and the caller's check reports it).

    Returns:
        forces_W: (N, 2, 3) forces on the robot at foot 1 and foot 2 (N).
        flywheel_torque_W: (N, 3) torque the flywheel exerts on the body (N m), such that
            sum_i (p_i - p) x f_i + flywheel_torque = 0.
        lam: (N,) share of the total force carried by the leading foot.
    """
    F = mass_kg * (com_acc_W + np.array([0.0, 0.0, gravity_mps2]))
    n1 = np.broadcast_to(normal1_W, F.shape)
    n2 = np.broadcast_to(normal2_W, F.shape)
    A = cross3(foot1_W - com_W, F)
    B = cross3(foot2_W - foot1_W, F)
    lam = np.clip(-_dot(A, B) / _dot(B, B), 0.0, 1.0)
    forces, torque = _split_at(F, lam, com_W, foot1_W, foot2_W, n1, n2)
    if friction_coefficient is not None:
        bad = ~_inside_cones(forces, n1, n2, friction_coefficient)
        if bad.any():
            idx = np.nonzero(bad)[0]
            best = np.full(idx.size, np.inf)
            for cand in np.linspace(0.0, 1.0, 21):
                lam_c = np.full(idx.size, cand)
                f_c, tq_c = _split_at(
                    F[idx],
                    lam_c,
                    _rows(com_W, idx),
                    _rows(foot1_W, idx),
                    _rows(foot2_W, idx),
                    n1[idx],
                    n2[idx],
                )
                size = np.linalg.norm(tq_c, axis=1)
                take = _inside_cones(f_c, n1[idx], n2[idx], friction_coefficient) & (size < best)
                best[take] = size[take]
                forces[idx[take]], torque[idx[take]], lam[idx[take]] = f_c[take], tq_c[take], cand
    return forces, torque, lam


def _dot_xyz(u, v):
    """Component-wise dot product of two vectors given as ``(x, y, z)`` arrays: the
    numbers of :func:`_dot` (numpy's einsum over 3 adds the x and z products first)."""
    return (u[0] * v[0] + u[2] * v[2]) + u[1] * v[1]


def _cross_xyz(u, v):
    """:func:`cross3` of two vectors given as ``(x, y, z)`` arrays."""
    return (
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )


def _phase_terms(feet_W: np.ndarray, normals_W: np.ndarray):
    """What the feet of each of K dual-support phases share in :func:`_split_at`, from the
    (K + 1, 3) feet and normals: ``(foot1, foot2, n1, n2, sep, d, t1d, t2d)``, each (K, 3),
    and ``(q1, q2)``, each (K,): the numbers :func:`_split_at` computes on every row."""
    foot1, foot2 = feet_W[:-1], feet_W[1:]
    n1, n2 = normals_W[:-1], normals_W[1:]
    sep = foot2 - foot1
    d = sep / np.sqrt(_dot(sep, sep))[:, None]
    t1d = d - _dot(d, n1)[:, None] * n1
    t2d = d - _dot(d, n2)[:, None] * n2
    return (foot1, foot2, n1, n2, sep, d, t1d, t2d), (_dot(t1d, t1d), _dot(t2d, t2d))


def _split_xyz(com_W, com_acc_W, vectors, scalars, mass_kg: float, gravity_mps2: float):
    """:func:`split_contact_forces`' first split with every vector's components along a
    leading axis: ``com_W``, ``com_acc_W`` (3, ...); ``vectors``, ``scalars`` as
    :func:`_phase_terms` gives them, (3, ...) and (...), broadcast to the samples. Returns
    ``(f1, f2, moment, lam)``: the forces at both feet (3, ...), the moment of the feet
    (minus the flywheel torque; its ``(x, y, z)``) and the share ``lam``."""
    foot1, foot2, n1, n2, sep, d, t1d, t2d = vectors
    q1, q2 = scalars
    gravity = np.array([0.0, 0.0, gravity_mps2]).reshape((3,) + (1,) * (np.ndim(com_acc_W) - 1))
    F = mass_kg * (com_acc_W + gravity)
    r1 = foot1 - com_W
    A, B = _cross_xyz(r1, F), _cross_xyz(sep, F)
    lam = np.clip(-_dot_xyz(A, B) / _dot_xyz(B, B), 0.0, 1.0)
    t1F = F - _dot_xyz(F, n1) * n1
    t2F = F - _dot_xyz(F, n2) * n2
    one_lam = 1.0 - lam
    num = one_lam * _dot_xyz(t2F, t2d) - lam * _dot_xyz(t1F, t1d)
    den = lam**2 * q1 + one_lam**2 * q2 + 1e-12
    sd = (lam * one_lam * num / den) * d
    f1 = one_lam * F + sd
    f2 = lam * F - sd
    m1, m2 = _cross_xyz(r1, f1), _cross_xyz(foot2 - com_W, f2)
    return f1, f2, tuple(x + y for x, y in zip(m1, m2, strict=True)), lam


def dual_support_moments(com_W, com_acc_W, feet_W, mass_kg, gravity_mps2):
    """The moment ``sum_i (p_i - p) x f_i`` (N m) of the first split of
    :func:`split_contact_forces` at the samples of K dual-support phases at once.

    ``com_W``, ``com_acc_W``: (3, K, S), components first: the CoM positions (m) and
    accelerations (m/s^2) of S samples of each phase; phase k joins step k (foot
    ``feet_W[k]``) to step k + 1; ``feet_W``: (K + 1, 3). Returns the moment's ``(x, y, z)``,
    each (K, S): minus the flywheel torque of :func:`split_contact_forces` on the same rows,
    to rounding.

    With ``F`` the total force, ``r1`` the trailing foot from the CoM and ``sep`` the
    leading foot from the trailing one, the split's forces are ``f1 = (1 - lam) F + s d`` and
    ``f2 = lam F - s d`` with ``d = sep / |sep|``, so their moment is
    ``r1 x F + lam (sep x F) - s (sep x d) = A + lam B``: the internal force along the line of
    the feet has none, and the moment needs only ``A``, ``B`` and the share ``lam`` (the
    contact normals do not enter it).
    """
    gravity = np.array([0.0, 0.0, gravity_mps2]).reshape((3,) + (1,) * (np.ndim(com_acc_W) - 1))
    F = mass_kg * (com_acc_W + gravity)
    foot1 = feet_W[:-1].T[:, :, None]
    sep = (feet_W[1:] - feet_W[:-1]).T[:, :, None]
    A, B = _cross_xyz(foot1 - com_W, F), _cross_xyz(sep, F)
    lam = np.clip(-_dot_xyz(A, B) / _dot_xyz(B, B), 0.0, 1.0)
    return tuple(x + lam * y for x, y in zip(A, B, strict=True))


def split_dual_support(com_W, com_acc_W, phase_k, feet_W, normals_W, mass_kg, gravity_mps2):
    """:func:`split_contact_forces` (first split) of N dual-support samples, sample i in the
    phase ``phase_k[i]`` that joins step k to step k + 1 (``feet_W``, ``normals_W``:
    (K + 1, 3)): the same numbers, computed per component with what the feet of a phase
    share computed once per phase.

    Returns:
        forces_W (N, 2, 3) (N), flywheel_torque_W (N, 3) (N m), lam (N,).
    """
    vectors, scalars = _phase_terms(feet_W, normals_W)
    ks = np.asarray(phase_k)
    vectors = tuple(x.T[:, ks] for x in vectors)
    scalars = tuple(q[ks] for q in scalars)
    com, acc = np.ascontiguousarray(com_W.T), np.ascontiguousarray(com_acc_W.T)
    f1, f2, moment, lam = _split_xyz(com, acc, vectors, scalars, mass_kg, gravity_mps2)
    forces = np.empty((ks.size, 2, 3))
    forces[:, 0], forces[:, 1] = f1.T, f2.T
    torque = np.empty((ks.size, 3))
    for j in range(3):
        torque[:, j] = -moment[j]
    return forces, torque, lam


def _rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a[idx] if a.ndim == 2 else a


def cone_components(forces: np.ndarray, normals) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normal and tangential parts of the forces on two feet, per foot.

    Args:
        forces: (N, 2, 3) forces on the robot at foot 1 and foot 2 (N).
        normals: the feet's unit surface normals, each (3,) or (N, 3).

    Returns:
        ``[(f_n, |f_t|), ...]`` per foot: the force along its normal (N,) and the norm of
        the rest (N,) (N).
    """
    out = []
    for j, n in enumerate(normals):
        n = np.asarray(n, float)
        fn = forces[:, j] @ n if n.ndim == 1 else _dot(forces[:, j], n)
        out.append((fn, np.linalg.norm(forces[:, j] - fn[:, None] * n, axis=1)))
    return out


def _inside_cones(forces: np.ndarray, n1: np.ndarray, n2: np.ndarray, mu: float) -> np.ndarray:
    """(N,) True where both feet's forces (N, 2, 3) are inside their friction cones."""
    ok = np.ones(forces.shape[0], bool)
    for fn, ft in cone_components(forces, (n1, n2)):
        ok &= (fn >= 0.0) & (ft <= mu * fn + 1e-9)
    return ok


def _split_at(F, lam, com_W, foot1_W, foot2_W, n1, n2):
    """Forces (N, 2, 3) and flywheel torque (N, 3) for leading-foot shares ``lam`` (N,)."""
    sep = np.broadcast_to(foot2_W - foot1_W, F.shape)
    d = sep / np.sqrt(_dot(sep, sep))[:, None]
    t1F = F - _dot(F, n1)[:, None] * n1
    t2F = F - _dot(F, n2)[:, None] * n2
    t1d = d - _dot(d, n1)[:, None] * n1
    t2d = d - _dot(d, n2)[:, None] * n2
    # internal force s = lam (1 - lam) sigma: zero when one foot carries everything; sigma
    # minimises the load-normalised tangential forces |t1F + lam sigma t1d|^2 +
    # |t2F - (1 - lam) sigma t2d|^2 (closed form).
    num = (1.0 - lam) * _dot(t2F, t2d) - lam * _dot(t1F, t1d)
    den = lam**2 * _dot(t1d, t1d) + (1.0 - lam) ** 2 * _dot(t2d, t2d) + 1e-12
    s = lam * (1.0 - lam) * num / den
    f1 = (1.0 - lam)[:, None] * F + s[:, None] * d
    f2 = lam[:, None] * F - s[:, None] * d
    forces = np.stack([f1, f2], axis=1)
    moment = cross3(foot1_W - com_W, f1) + cross3(foot2_W - com_W, f2)
    return forces, -moment
