"""Phase-space manifolds sigma (paper Eqs. 7 and 12) and orbital energy.

For one horizontal axis with foot ``x_f`` and slope ``w``, the orbital energy
``E = x'^2 - w^2 (x - x_f)^2`` is conserved along an unforced step. The manifold
through a reference state with energy ``E0`` is ``sigma = (E0 / w^2) (E - E0)``
(Eq. 7, which this module also implements literally); with the apex as reference,
``E0 = v_apex^2`` and ``sigma = (v_apex^2 / w^2)(x'^2 - v_apex^2 - w^2 (x - x_f)^2)``
(Eq. 12). For a forward orbit with an apex (``E0 > 0``), ``sigma > 0`` means the
CoM is faster than planned and ``sigma < 0`` slower. Units of sigma: m^2 (m/s)^2 / (1/s)^2
= m^4/s^2.
"""

from __future__ import annotations

import numpy as np


def orbital_energy(x, xd, foot: float, omega: float):
    """``x'^2 - w^2 (x - x_f)^2`` ((m/s)^2); broadcasts."""
    x = np.asarray(x, dtype=float)
    xd = np.asarray(xd, dtype=float)
    return xd**2 - omega**2 * (x - foot) ** 2


def sigma_apex(x, xd, foot: float, omega: float, apex_velocity: float):
    """Eq. (12): the manifold of the orbit whose apex speed is ``apex_velocity`` (m/s)."""
    v2 = apex_velocity**2
    return v2 / omega**2 * (orbital_energy(x, xd, foot, omega) - v2)


def sigma_general(x, xd, x0: float, xd0: float, foot: float, omega: float):
    """Eq. (7) as printed: the manifold of the orbit through the reference state (x0, xd0)."""
    x = np.asarray(x, dtype=float)
    xd = np.asarray(xd, dtype=float)
    x0t = x0 - foot
    return (
        x0t**2 * (2.0 * xd0**2 - xd**2 + omega**2 * (x - x0) * (x + x0 - 2.0 * foot))
        - xd0**2 * (x - foot) ** 2
        + xd0**2 * (xd**2 - xd0**2) / omega**2
    )


def lateral_sigma(y, yd, foot: float, omega: float, apex_offset: float):
    """Lateral manifold: Eq. (7) through the lateral apex state ``(foot + apex_offset, 0)``.

    ``apex_offset`` (m) is the lateral distance of the CoM from the stance foot at
    the sagittal apex, where the lateral velocity is zero on the quasi-limit cycle.
    """
    return sigma_general(y, yd, foot + apex_offset, 0.0, foot, omega)
