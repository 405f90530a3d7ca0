"""The epsilon boundary layer of Eq. (14): chattering-free switching near the manifold.

Outside the invariant bundle (``|sigma| > epsilon``) the DP policy acts ("outer"
controller). Inside, the control is the blend::

    u = (|sigma| / epsilon) u_entry + ((epsilon - |sigma|) / epsilon) u_ref

with ``u_entry`` the control at the instant the trajectory entered the bundle and
``u_ref = (omega_ref, tau_ref)``. At the entry instant ``|sigma| = epsilon`` and the
blend equals ``u_entry`` = the outer control there: no jump at the bundle boundary.
Leaving the bundle hands control back to the policy; a later entry records a new
``u_entry``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from psp_opt.control.policy import Policy
from psp_opt.errors import InvalidParameterError
from psp_opt.validation import finite, positive


def boundary_layer_control(
    sigma: float,
    epsilon: float,
    u_outer: tuple[float, float],
    u_entry: tuple[float, float] | None,
    u_ref: tuple[float, float],
) -> tuple[float, float]:
    """Eq. (14) as a pure function.

    Args:
        sigma: manifold value at the current state (m^4/s^2).
        epsilon: bundle half-width (m^4/s^2), > 0.
        u_outer: ``(omega, tau)`` of the DP policy at the current state.
        u_entry: ``(omega, tau)`` recorded at bundle entry; ``None`` means "entering
            now" and uses ``u_outer``.
        u_ref: reference ``(omega_ref, tau_ref)``.

    Returns:
        ``(omega (1/s), tau (N m))``.
    """
    sigma = finite("sigma", sigma)
    epsilon = positive("epsilon", epsilon)
    a = abs(sigma)
    if a > epsilon:
        return float(u_outer[0]), float(u_outer[1])
    ue = u_outer if u_entry is None else u_entry
    lam = a / epsilon
    return (
        lam * ue[0] + (1.0 - lam) * u_ref[0],
        lam * ue[1] + (1.0 - lam) * u_ref[1],
    )


@dataclass
class BoundaryLayerController:
    """Stateful Eq. (14) controller around a :class:`Policy` (remembers ``u_entry``).

    Attributes:
        policy: the DP policy (outer controller).
        epsilon: bundle half-width (m^4/s^2); default: the policy's parameter.
    """

    policy: Policy
    epsilon: float | None = None
    _entry: tuple[float, float] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        eps = self.policy.parameters.epsilon if self.epsilon is None else self.epsilon
        if not eps > 0.0:
            raise InvalidParameterError(f"epsilon must be > 0, got {eps!r}")
        self.epsilon = positive("epsilon", eps)

    @property
    def inside(self) -> bool:
        """True while the last state was inside the bundle."""
        return self._entry is not None

    @property
    def entry_control(self) -> tuple[float, float] | None:
        """``u_entry`` of the current stay inside the bundle, or None."""
        return self._entry

    def reset(self) -> None:
        """Forget the entry control (new step or new trajectory)."""
        self._entry = None

    def __call__(self, q: float, qdot: float) -> tuple[float, float]:
        """Control ``(omega (1/s), tau (N m))`` at state (q (m), q' (m/s))."""
        p = self.policy.parameters
        sigma = float(self.policy.sigma(q, qdot))
        u_outer = self.policy(q, qdot)
        if abs(sigma) > self.epsilon:
            self._entry = None
            return u_outer
        if self._entry is None:
            self._entry = u_outer
        return boundary_layer_control(
            sigma, self.epsilon, u_outer, self._entry, (p.omega_ref, p.tau_ref)
        )
