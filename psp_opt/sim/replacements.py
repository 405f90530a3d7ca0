"""Re-placed footholds as the commands report them, from what their JSON files list.

The robust controller (:mod:`psp_opt.control.robust_controller`, shared by the reduced-order
loop of ``psp push`` and the Drake loop of ``psp simulate``) logs every foothold it moves as
an event with ``foot_before`` and ``foot_after``: kind ``replaced`` (the recovery horizon or
Eq. 16 moved the next foot) or ``lateral_rule`` (only the lateral coordinate, by the
planner's lateral rule, after a disturbance). Both are re-placements and both are reported,
with the plan step's index and the move split along and across that step's heading
(sagittal and lateral, m).

* ``psp push`` (psp-plan/1): the move of step ``k`` is its foot in ``steps`` minus
  ``nominal_footholds[k]`` (:func:`moves_from_feet`).
* ``psp simulate`` (psp-sim/1): the move of step ``k`` is its touchdown's ``planned`` (the
  foothold in force) minus ``plan_foothold`` (:func:`moves_from_touchdowns`). The closing
  touchdown, which the simulator adds beside the last foothold after the plan's end, has index
  ``len(plan.steps)`` and is reported as the closing touchdown
  (:meth:`psp_opt.sim.result.SimulationResult.is_closing`), never as a plan step.

No Drake; scalar arithmetic (the heading's components from :mod:`psp_opt.model.frames`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from psp_opt.model.frames import heading_components

MOVE_TOLERANCE_M = 1e-3
"""A foothold counts as moved when it is this far (m) from the plan's, horizontally."""

REPLACEMENT_KINDS = {"replaced": "recovery", "lateral_rule": "lateral rule"}
"""Event kinds that move a foothold -> how the report names them."""


@dataclass(frozen=True)
class FootholdMove:
    """One re-placed foothold.

    Attributes:
        step: the plan step's index (0-based, as in psp-plan/1 ``steps``).
        along_m: the move along the step's heading (sagittal, m; > 0 forward).
        across_m: the move across it (lateral, m; > 0 to the left of the heading).
        causes: how the controller moved it (:data:`REPLACEMENT_KINDS` names), in order.
        binding: limits that were binding when it was placed (e.g. ``step_width_min``).
    """

    step: int
    along_m: float
    across_m: float
    causes: tuple[str, ...] = ()
    binding: tuple[str, ...] = ()

    def describe(self) -> str:
        """``3 (sagittal -0.032 m, lateral +0.063 m; recovery)``."""
        why = f"; {', '.join(self.causes)}" if self.causes else ""
        return f"{self.step} (sagittal {self.along_m:+.3f} m, lateral {self.across_m:+.3f} m{why})"


def along_across_heading(delta_W: Sequence[float], heading_rad: float) -> tuple[float, float]:
    """``(along, across)`` (m): the horizontal part of ``delta_W`` in the heading frame
    (``e . d``, ``n . d``; :mod:`psp_opt.model.frames`) of a heading (rad)."""
    c, s = heading_components(heading_rad)
    dx, dy = float(delta_W[0]), float(delta_W[1])
    return c * dx + s * dy, -s * dx + c * dy


def _by_step(events: Iterable[dict]) -> dict[int, list[dict]]:
    out: dict[int, list[dict]] = {}
    for e in events:
        if e.get("kind") in REPLACEMENT_KINDS and "foot_after" in e:
            out.setdefault(int(e["step"]), []).append(e)
    return out


def _move(step: int, delta, heading: float, events: list[dict]) -> FootholdMove:
    along, across = along_across_heading(delta, heading)
    causes = tuple(dict.fromkeys(REPLACEMENT_KINDS[e["kind"]] for e in events))
    binding = tuple(dict.fromkeys(b for e in events for b in e.get("binding", ())))
    return FootholdMove(step, along, across, causes, binding)


def _heading(headings: Sequence[float], step: int) -> float:
    return float(headings[min(step, len(headings) - 1)]) if len(headings) else 0.0


def moves_from_feet(
    feet: Sequence[Sequence[float]],
    nominal: Sequence[Sequence[float]],
    headings: Sequence[float],
    events: Iterable[dict] = (),
) -> list[FootholdMove]:
    """The re-placed footholds of a closed-loop run: every step whose foot (m, world) is
    :data:`MOVE_TOLERANCE_M` or more from its nominal one, and every step a re-placement
    event names, by step index; ``headings`` (rad) per step."""
    logged = _by_step(events)
    out = []
    for k, (foot, nom) in enumerate(zip(feet, nominal, strict=False)):
        delta = (float(foot[0]) - float(nom[0]), float(foot[1]) - float(nom[1]))
        if k in logged or math.hypot(*delta) >= MOVE_TOLERANCE_M:
            out.append(_move(k, delta, _heading(headings, k), logged.get(k, [])))
    return out


def moves_from_touchdowns(
    touchdowns: Iterable, headings: Sequence[float], events: Iterable[dict] = ()
) -> list[FootholdMove]:
    """The re-placed footholds of a Drake run: every touchdown of a plan step (not the closing
    touchdown: ``step >= len(headings)``) flagged ``replaced`` or named by a re-placement
    event, moved by ``planned_W - plan_W``; a step an event names that never landed (a fall)
    is moved by its events' ``foot_after - foot_before``."""
    logged = _by_step(events)
    n = len(headings)
    out: dict[int, FootholdMove] = {}
    for td in touchdowns:
        k = int(td.step)
        if k >= n or td.plan_W is None or not (td.replaced or k in logged):
            continue
        delta = [float(a) - float(b) for a, b in zip(td.planned_W, td.plan_W, strict=True)]
        out[k] = _move(k, delta, _heading(headings, k), logged.get(k, []))
    for k, evs in logged.items():
        if k not in out and k < n:
            delta = [
                float(a) - float(b)
                for a, b in zip(evs[-1]["foot_after"], evs[0]["foot_before"], strict=True)
            ]
            out[k] = _move(k, delta, _heading(headings, k), evs)
    return [out[k] for k in sorted(out)]


def format_moves(moves: Sequence[FootholdMove]) -> str:
    """The moves on one line, by step (``none`` without any)."""
    return ", ".join(m.describe() for m in moves) or "none"


def format_steps(moves: Sequence[FootholdMove]) -> str:
    """The moved steps' indices on one line, grouped by cause: ``3, 4, 5 (recovery), 6, 7
    (lateral rule)`` (``none`` without any); the demo's short form of :func:`format_moves`."""
    groups: list[tuple[tuple[str, ...], list[int]]] = []
    for m in moves:
        if groups and groups[-1][0] == m.causes:
            groups[-1][1].append(m.step)
        else:
            groups.append((m.causes, [m.step]))
    parts = []
    for causes, steps in groups:
        why = f" ({', '.join(causes)})" if causes else ""
        parts.append(", ".join(map(str, steps)) + why)
    return ", ".join(parts) or "none"


def binding_warnings(moves: Sequence[FootholdMove], known: Iterable[str] = ()) -> list[str]:
    """``step K: limit X was binding for the re-placed foot`` for every binding limit of
    ``moves``, leaving out the lines already in ``known`` (e.g. the plan's warnings)."""
    seen = set(known)
    out = []
    for m in moves:
        for b in m.binding:
            line = f"step {m.step}: limit {b} was binding for the re-placed foot"
            if line not in seen:
                seen.add(line)
                out.append(line)
    return out
