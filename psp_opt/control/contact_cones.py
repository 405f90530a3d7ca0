"""Friction cones of the reduced model's contacts, shared by the recovery horizon
(:mod:`psp_opt.control.stepping`) and the viability limit (:mod:`psp_opt.control.viability`).

Two conditions, both smooth and written for numbers and CasADi symbols alike:

* :func:`leg_cone`: a force along a leg (point foot, no flywheel moment: the prismatic
  pendulum's) inside the friction cone of the foot's block face;
* :func:`transfer_cone`: the peak acceleration of a dual-support transfer, from the velocity and
  CoM-surface slope at its start to those at its end, needs a total force inside a
  horizontal-face cone. The closed loop moves the CoM along a quintic there, whose peak
  acceleration for a velocity change with zero end accelerations is :data:`QUINTIC_PEAK` times
  the mean (:data:`TRANSFER_PEAK` is assumed, as the loop's ends accelerate too). A fast CoM
  between steep surfaces turns its vertical velocity in that time and can lose its contact.
"""

from __future__ import annotations

QUINTIC_PEAK = 1.5
"""Peak over mean acceleration of a quintic velocity change with zero end accelerations
(position quintic, velocity ``3 s^2 - 2 s^3``, acceleration ``6 s (1 - s)``, 1.5 at ``s = 1/2``)."""
TRANSFER_PEAK = 1.875
"""Peak over mean acceleration :func:`transfer_cone` assumes. Above :data:`QUINTIC_PEAK`: the
closed loop's quintic starts and ends at the two pendulums' accelerations, and on the convex
terrain's fast forward pushes (``tests/test_closed_loop.py``) 1.5 still let a dual support
leave the cone, 1.875 did not."""


def leg_cone(d, face, mu: float):
    """``>= 0`` (m^2) when a force along ``d`` (3 scalars, foot to CoM, m) is inside the
    friction cone ``mu`` of the face ``z = a x + b y + c`` (``face = (a, b, c)``):
    ``(1 + mu^2) (d . n)^2 - |d|^2 |n|^2`` with ``n = (-a, -b, 1)``."""
    n = (-face[0], -face[1], 1.0)
    dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
    nn = n[0] * n[0] + n[1] * n[1] + 1.0
    return (1.0 + mu * mu) * dn * dn - (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * nn


def transfer_cone(Va, surf_a, Vc, surf_c, dur, g, mu: float):
    """``(cone, support)``, both ``>= 0`` (dimensionless) when a transfer of ``dur`` seconds
    from horizontal velocity ``Va`` (2 scalars, m/s) on the CoM surface ``surf_a`` (slopes
    ``a, b`` first) to ``Vc`` on ``surf_c`` keeps its peak acceleration's total force (``g`` in
    m/s^2) in the cone ``mu``: ``cone = (mu^2 (g + a_z)^2 - a_x^2 - a_y^2) / g^2`` and
    ``support = (g + a_z) / g`` (the feet push, never pull)."""
    dur = dur / TRANSFER_PEAK
    ax, ay = (Vc[0] - Va[0]) / dur, (Vc[1] - Va[1]) / dur
    vza = surf_a[0] * Va[0] + surf_a[1] * Va[1]
    vzc = surf_c[0] * Vc[0] + surf_c[1] * Vc[1]
    fz = g + (vzc - vza) / dur
    return (mu * mu * fz * fz - ax * ax - ay * ay) / (g * g), fz / g
