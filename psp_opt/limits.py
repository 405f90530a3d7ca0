"""The robot-limit quantities of a plan's contacts, computed in one place.

Every limit check of a :class:`~psp_opt.plan.Plan` (the planner's
:func:`psp_opt.planning.checks.check_plan_limits`, :meth:`Plan.margins` and the figures)
reads them from :func:`contact_samples`: per loaded contact (sample, step) the force, the
contact normal, its normal and tangential parts and the leg length. The closed loop, whose
run is not yet a plan, makes the same rows with :func:`contact_rows`, and every check
applies the same limits: :func:`leg_outside` and :func:`cone_outside`.

The contact normal of a step is that of its block. A step whose ``block_index`` is -1 (a
psp-plan/1 file without ``"block"``) or out of range takes the normal of the highest block
under its foot, and the vertical if there is none.

This module sits beside :mod:`psp_opt.plan` (it imports only the terrain and numpy), so
that ``Plan`` and everything above it can use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from psp_opt.plan import Plan

VERTICAL = np.array([0.0, 0.0, 1.0])
"""The normal used for a foot on no block."""

LEG_TOLERANCE_M = 1e-9
"""A leg counts as in range up to this far (m) outside ``[leg_length_min, leg_length_max]``."""
PULL_TOLERANCE_N = 1e-9
"""A contact counts as pushing down to this normal force (N) below 0."""
CONE_TOLERANCE_N = 1e-6
"""A contact force counts as inside its friction cone up to this tangential excess (N)."""


def leg_outside(leg_m, robot):
    """True where a leg length (m; a number or an array) leaves the robot's leg range (NaN
    counts as outside)."""
    lo, hi = robot.leg_length_min_m - LEG_TOLERANCE_M, robot.leg_length_max_m + LEG_TOLERANCE_M
    return np.logical_not((leg_m >= lo) & (leg_m <= hi))


def cone_outside(normal_force_n, tangential_force_n, mu: float):
    """True where a contact force (its normal and tangential parts, N) pulls or leaves the
    friction cone of coefficient ``mu``."""
    return (normal_force_n < -PULL_TOLERANCE_N) | (
        tangential_force_n > mu * normal_force_n + CONE_TOLERANCE_N
    )


def step_normal(terrain, block_index: int, foot_W) -> np.ndarray:
    """Upward unit contact normal (3,) of a foot at ``foot_W`` on block ``block_index``."""
    blocks = terrain.blocks
    if not 0 <= block_index < len(blocks):
        found = terrain.block_index_at(float(foot_W[0]), float(foot_W[1]), 1e-6)
        if found is None:
            return VERTICAL.copy()
        block_index = found
    return np.asarray(blocks[block_index].normal_W, dtype=float)


def contact_normals(plan: Plan) -> np.ndarray:
    """Contact normal of every step, (N, 3) (see the module docstring for ``block_index -1``)."""
    return np.array([step_normal(plan.terrain, st.block_index, st.foot_W) for st in plan.steps])


@dataclass(frozen=True, eq=False)
class ContactSamples:
    """One row per (sample, contact) of a plan, in sample order.

    Attributes:
        sample: (M,) sample index; step: (M,) step index of the contact.
        force_W: (M, 3) contact force (N); normal_W: (M, 3) contact normal.
        normal_force_n: (M,) force along the normal (N); tangential_force_n: (M,) norm of
            the rest (N).
        leg_length_m: (M,) CoM-to-foot distance (m).
    """

    sample: np.ndarray
    step: np.ndarray
    force_W: np.ndarray
    normal_W: np.ndarray
    normal_force_n: np.ndarray
    tangential_force_n: np.ndarray
    leg_length_m: np.ndarray

    def friction_angle_deg(self) -> np.ndarray:
        """Angle of each force from its normal, ``atan2(f_t, f_n)`` (deg), (M,)."""
        return np.degrees(np.arctan2(self.tangential_force_n, self.normal_force_n))


def contact_samples(plan: Plan, normals=None) -> ContactSamples:
    """The contact rows of ``plan`` (``normals``: per-step normals, default
    :func:`contact_normals`)."""
    s = plan.samples
    nrm = contact_normals(plan) if normals is None else np.asarray(normals, dtype=float)
    feet = np.array([st.foot_W for st in plan.steps])
    return contact_rows(s.com_W, feet, nrm, *_contact_rows(s))


def contact_rows(com_W, feet_W, normals, sample, step, force_W) -> ContactSamples:
    """The :class:`ContactSamples` of contact rows ``sample``, ``step`` (M,) and ``force_W``
    (M, 3) N (:func:`join_contact_rows`), with the CoM ``com_W`` (N, 3) m per sample and the
    feet ``feet_W`` (K, 3) m and ``normals`` (K, 3) per step."""
    n_k = normals[step]
    fn = np.einsum("ij,ij->i", force_W, n_k)
    ft = np.linalg.norm(force_W - fn[:, None] * n_k, axis=1)
    legs = np.linalg.norm(com_W[sample] - feet_W[step], axis=1)
    return ContactSamples(sample, step, force_W, n_k, fn, ft, legs)


def join_contact_rows(contacts, forces_W) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sample, step, force_W)`` rows, every (sample, contact) in sample order, of the
    steps in contact per sample (``contacts``) and their forces (``forces_W``: per sample
    (n_contacts, 3), N)."""
    n_contacts = np.fromiter(map(len, contacts), dtype=int, count=len(contacts))
    si = np.repeat(np.arange(len(contacts)), n_contacts)
    ki = np.fromiter(chain.from_iterable(contacts), dtype=int, count=int(n_contacts.sum()))
    return si, ki, np.concatenate(forces_W, axis=0)


_ROWS = "_contact_rows"
"""The attribute of a ``PlanSamples`` under which :func:`store_contact_rows` keeps its rows."""


def store_contact_rows(samples, sample: np.ndarray, step: np.ndarray, force_W: np.ndarray) -> None:
    """Keep with ``samples`` (a ``PlanSamples``) the rows :func:`contact_samples` would join:
    ``sample``, ``step`` (M,) and ``force_W`` (M, 3), every (sample, contact) in sample order,
    ``samples.forces_W`` being views of ``force_W`` (so that a change to them is a change to
    the rows). For the planner, which makes them in one piece; they are used while
    ``samples.contacts`` and ``samples.forces_W`` are the objects they were made with and
    the forces still views of them (not in a pickled or deep copy)."""
    object.__setattr__(samples, _ROWS, (samples.contacts, samples.forces_W, sample, step, force_W))


def _contact_rows(s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sample, step, force_W)`` of every (sample, contact) of ``s`` in sample order:
    copies of the stored rows (:func:`store_contact_rows`) or joined from the samples."""
    stored = getattr(s, _ROWS, None)
    if (
        stored is not None
        and stored[0] is s.contacts
        and stored[1] is s.forces_W
        and (not s.forces_W or s.forces_W[0].base is stored[4])  # not a pickled/deep copy
    ):
        return tuple(x.copy() for x in stored[2:])
    return join_contact_rows(s.contacts, s.forces_W)


def plan_margins(plan: Plan) -> dict[str, float]:
    """How close ``plan`` comes to the robot's limits (the dict of :meth:`Plan.margins`)."""
    c = contact_samples(plan)
    loaded = c.normal_force_n > 1e-6 * plan.robot.weight_n
    angles = np.arctan2(c.tangential_force_n[loaded], c.normal_force_n[loaded])
    return {
        "max_flywheel_torque_nm": float(np.max(np.abs(plan.samples.flywheel_torque_W))),
        "max_friction_angle_deg": float(np.degrees(np.max(angles))),
        "leg_length_min_m": float(c.leg_length_m.min()),
        "leg_length_max_m": float(c.leg_length_m.max()),
    }
