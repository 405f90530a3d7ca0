"""The phase-space robust hybrid automaton (paper Def. 3, Fig. 3).

Discrete modes are left contact, right contact and dual contact. In a single-contact
mode the continuous state follows the PIPM vector field of its step; the guard
``G(q_k, q_k+1)`` is the set of states on the next step's orbit (:class:`Guard`,
the level set of the next orbital energy, moving away from the current foot and
towards the next); the reset map ``Delta`` keeps the CoM position and horizontal
velocity and projects the vertical velocity onto the next CoM surface
(:func:`reset_map`). With a multi-contact phase the switch is replaced by a dual mode
of fixed duration centred on the guard crossing, whose CoM is a quintic (see
:mod:`psp_opt.planning.multicontact`). A plan is one run of this automaton:
the sequence of modes need not be periodic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psp_opt.model.contact import Mode, Stance
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import CoMSurface
from psp_opt.planning.transition import NextOrbit

__all__ = ["Guard", "Mode", "Stance", "reset_map"]


@dataclass(frozen=True)
class Guard:
    """Guard G(q_k, q_k+1) of the edge from step k to step k+1.

    Attributes:
        current_foot_W: (3,) foot of step k (m).
        current_heading_rad: heading of step k (rad).
        next_orbit: the keyed orbit of step k+1.
    """

    current_foot_W: np.ndarray
    current_heading_rad: float
    next_orbit: NextOrbit

    def value(self, p_W: np.ndarray, v_W: np.ndarray) -> float:
        """Signed distance in orbital energy ((m/s)^2) from the guard; zero on it."""
        e = self.next_orbit.axis
        s = float(p_W[:2] @ e) - self.next_orbit.foot_sagittal_m
        sd = float(v_W[:2] @ e)
        return sd * sd - self.next_orbit.omega**2 * s * s - self.next_orbit.energy

    def branch_ok(self, p_W: np.ndarray, v_W: np.ndarray) -> bool:
        """Moving away from the current foot and towards the next one."""
        ek, _ = heading_frame(self.current_heading_rad)
        away = float((p_W[:2] - self.current_foot_W[:2]) @ ek) * float(v_W[:2] @ ek) > 0.0
        e = self.next_orbit.axis
        toward = (float(p_W[:2] @ e) - self.next_orbit.foot_sagittal_m) * float(v_W[:2] @ e) < 0.0
        return away and toward

    def contains(self, p_W: np.ndarray, v_W: np.ndarray, tol: float = 1e-8) -> bool:
        """True if the state is on the guard (within ``tol`` (m/s)^2) on the valid branch."""
        return abs(self.value(p_W, v_W)) <= tol and self.branch_ok(p_W, v_W)


def reset_map(p_W: np.ndarray, v_W: np.ndarray, next_surface: CoMSurface):
    """Delta(q_k -> q_k+1) of the instantaneous switch: (p, v) -> (p, v on the next surface)."""
    v = np.array(v_W, dtype=float)
    v[2] = next_surface.a * v[0] + next_surface.b * v[1]
    return np.array(p_W, dtype=float), v
