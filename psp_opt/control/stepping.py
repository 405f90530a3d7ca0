"""Terrain-aware N-step foot re-placement: the second stage of the robust controller.

When a push takes the state outside the recoverability bundle R, the controller re-plans the
next N footholds *and* their touchdown (switch) times, so that after N steps the walk is back on
the planned gait: the orbital energy about the N-th foot along its heading equals the planned
one (paper Eq. 16 generalised to N steps), and the lateral capture-point offset from that foot
is the planned one. The planned footholds and step durations are the cost's anchors, so an
unpushed state reproduces the plan and a pushed one rejoins it.

The chain model (world frame, horizontal plane; exact, no integration)
----------------------------------------------------------------------
Stance j on foot ``u_j`` (m) with ``w_j = sqrt(g / h_j)``, ``h_j`` the height of step j's planned
CoM surface above the foot (the foot's height from its block's top plane), moves as the linear
inverted pendulum ``P'' = w_j^2 (P - u_j - r_j)`` in closed form, ``r_j`` the flywheel's pivot
shift (a decision, ``|r| <= tau_max / (m g)`` per heading axis) from the end of the dual support
after its switch (for stance 0: from the decision time, or the swing foot's lift-off if that is
later) up to the next dual support's start; before and after that it is the unforced pendulum
(the closed loop's dual supports follow the unforced continuation).
Stance 0 is the current one, from
the state at the decision time ``t0``; stance j >= 1 starts at switch time ``T_j`` (the guard
crossing at the centre of the dual-support phase, whose half duration is ``half_ds_s``).
Decisions: ``T_1 < ... < T_N`` and ``u_1 .. u_N`` (the last one's energy is fixed by the terminal
condition).

Constraints (those of the planner and of the closed loop):

* the swing leg needs ``min_swing_time_s``: foot 1 lifted off at ``swing_liftoff_s`` and lands
  at ``T_1 - half``; later feet lift off at ``T_{j-1} + half`` and land at ``T_j - half``;
* step width ``side_j n_j . (u_j - u_{j-1})`` in ``[step_width_min, step_width_max]`` (no
  crossing), step length ``|u_j - u_{j-1}| <= step_length_max``;
* leg length within the robot's range for the landing foot at ``T_j - half`` and ``T_j``, the
  trailing foot at ``T_j`` and ``T_j + half`` (the dual-support ends: the pendulum's distance
  to a foot is largest at the ends of a stance), CoM heights from the planned CoM surfaces;
* CoM height continuity: a re-placed step's CoM surface keeps the plan's slopes and passes
  through its switch point (the planner's rule); the terminal step's passes through its switch
  point and through the plan's next transition point, with the plan's lateral slope
  (:func:`rejoining_surface`), so that the walk is back on the plan's surfaces at the next
  switch; a final stop's is re-anchored like the others (nothing follows it);
* each foot inside the top face of a terrain block (``margin_m`` from its edges): a foot may go
  to any block, chosen by solving once with free feet and snapping each foot to the block it
  landed on, and once on the planned blocks; the cheaper feasible one is kept; when neither
  is feasible, other combinations of nearby blocks (fewest changes first, as the viability
  search enumerates them) are solved;
* the friction cone on each foot's block face (tilted faces too) at the ends of each dual
  support, where the whole force is on one leg and along it (the pivot shift is off there):
  ``(1 + mu^2) (d . n)^2 >= |d|^2 |n|^2`` for the leg ``d`` (foot to CoM) and the face normal
  ``n``, with ``mu`` the robot's coefficient times :data:`FRICTION_SHARE`; and the dual
  support's peak acceleration (``contact_cones.TRANSFER_PEAK`` times the mean), from the one
  stance's surface slope and speed to the next's, inside the cone (``mu (g + a_z) >=
  |a_xy|``);
* the CoM keeps moving along each heading at the switches, forward or, for a step back,
  backward (``approach``; the reduced-order loop switches by position, crossed in that
  direction), and no stance lasts more than ``MAX_STANCE_S``. A push that stalls the CoM
  before its transition cannot be caught by a forward step: when no all-forward horizon is
  feasible, the first switches are made backwards (:func:`approach_patterns`);
* terminal: ``(e_N . V)^2 - w_N^2 (e_N . (P - u_N))^2 = v_N^2`` at ``T_N`` (hard) with the CoM
  behind foot N (for a final stop, ``v_N = 0`` and the orbit comes to rest 3 cm before the
  foot); the lateral offset from foot N at the terminal orbit's sagittal apex near the plan's
  (paper Def. 4; for a stop the lateral capture point on the foot) with the lateral velocity
  there zero (the planned lateral orbit turns at the apex), within 2 cm (and 2 cm times
  omega) and pulled towards both by a heavily weighted cost;
* walking on, the dual support from the terminal orbit into the plan's next step (its foot,
  CoM surface and dual support, ``RecoveryProblem.next_stance``), at the plan's transition
  point: legs, the one-leg friction cones at its ends and the transfer's peak acceleration,
  as for the horizon's own dual supports (the loop walks onto that step next).

Cost: squared foothold deviations from the planned footholds (weights growing along the
horizon), squared stance-duration deviations, the terminal lateral term. Solved by IPOPT
(CasADi Opti, built once per horizon length, warm-started from the plan). Every solution is
re-checked in numpy (:func:`psp_opt.control.stepping_chain.violations`);
``RecoveryPlan.feasible`` is that check. The chain's expressions are in
:mod:`psp_opt.control.stepping_chain`, the NLP in :mod:`psp_opt.control.stepping_solver`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from psp_opt.control.stepping_chain import (
    CONSTRAINT_NAMES,
    FRICTION_SHARE,
    MAX_STANCE_S,
    chain,
    parameters,
    rejoining_surface,
    violations,
)
from psp_opt.control.stepping_solver import solver_for
from psp_opt.control.viability_blocks import gap, project
from psp_opt.errors import InvalidParameterError
from psp_opt.model.frames import heading_frame
from psp_opt.model.pendulum import time_to_crossing
from psp_opt.robot import RobotDescription
from psp_opt.validation import positive_or_inf

__all__ = [
    "CONSTRAINT_NAMES",
    "FRICTION_SHARE",
    "MAX_STANCE_S",
    "NextStance",
    "RecoveryPlan",
    "RecoveryProblem",
    "StepTarget",
    "approach_patterns",
    "rejoining_surface",
    "solve_recovery",
]

_BACK_GUESS_M = 0.25
"""A step back's initial guess: this far behind the CoM per step (m)."""
BLOCK_RADIUS_M = 0.5
"""A block is a candidate for a horizon's foot within this distance of its planned foothold
(m), as in the viability search (``ViabilityOptions.block_radius_m``)."""
MAX_BLOCK_COMBINATIONS = 12
"""Most other block combinations one approach pattern of :func:`solve_recovery` solves when
neither the planned blocks nor a free solve's give a feasible horizon."""


@dataclass(frozen=True, eq=False)
class StepTarget:
    """What the plan asks of one step of the horizon.

    Attributes:
        side: +1 for a left foot, -1 for a right one.
        heading_rad: the step's heading (rad); ``e = (cos, sin)``, ``n = z x e``.
        planned_foot_W: (3,) the plan's foothold (m).
        surface: (a, b, c) of the step's CoM surface ``z = a x + b y + c``.
        planned_duration_s: planned time from this step's switch to the next one (s); for the
            terminal step unused.
        block_index: the plan's block of this foothold.
    """

    side: float
    heading_rad: float
    planned_foot_W: np.ndarray
    surface: tuple[float, float, float]
    planned_duration_s: float
    block_index: int

    @property
    def e(self) -> np.ndarray:
        return heading_frame(self.heading_rad)[0]

    @property
    def n(self) -> np.ndarray:
        return heading_frame(self.heading_rad)[1]


@dataclass(frozen=True, eq=False)
class NextStance:
    """The plan's step after a horizon's terminal one, which the closed loop then walks onto
    (at the plan's transition point, ``RecoveryProblem.terminal_transition_W``).

    Attributes:
        foot_W: (3,) its foothold (m); ``surface`` its CoM surface ``(a, b, c)``; ``face``
            its block's top ``(a, b, c)``; ``half_ds_s`` the half duration of the dual support
            into it (s).
    """

    foot_W: np.ndarray
    surface: tuple[float, float, float]
    face: tuple[float, float, float]
    half_ds_s: float


@dataclass(frozen=True, eq=False)
class RecoveryProblem:
    """The state at decision time and the horizon of planned steps (see module docstring).

    Attributes:
        t0_s: decision time (s).
        com_W, com_velocity_W: (3,) CoM position and velocity at ``t0_s`` (m, m/s).
        stance_foot_W: (3,) current stance foot (m); ``stance_surface`` its CoM surface.
        stance_heading_rad: heading of the current step (rad).
        swing_liftoff_s: time the swinging foot (the horizon's first) lifted off (s).
        steps: the horizon, N :class:`StepTarget` (N >= 1), the last is the terminal step.
        terminal_apex_velocity_mps: planned apex velocity of the terminal step (0: a stop).
        terminal_lateral_m: the terminal step's planned lateral apex offset from its foot (m,
            along its ``n``); for a final stop, the lateral capture-point offset (0).
        half_ds_s: half duration of a dual-support phase (s).
        earliest_switch_s: no switch before this time (s) (the dual support must start after
            the decision).
        pivot_shift_max_m: largest flywheel pivot shift per axis (m), ``tau / (m g)``.
        ds_after_s: latest end of a dual-support phase after its switch (s) (default
            ``half_ds_s``): the next swing starts then.
        stance_face: ``(a, b, c)`` of the stance foot's block top ``z = a x + b y + c``
            (default: horizontal through the foot), for its friction cone.
        terminal_transition_W: (3,) the plan's transition CoM point from the terminal step to
            the next one (m): the plan's next swing must fit between ``T_N`` and the terminal
            orbit's arrival there, and the terminal CoM surface rejoins the plan's there.
            None (default): no next step.
        next_stance: the plan's step after the terminal one (:class:`NextStance`), whose dual
            support from the terminal orbit is checked too (legs, friction cones, transfer);
            None (default): not checked.
        swing_target_W: (3,) the foothold the first swing is heading to (m), or None.
        swing_speed_max_mps: with a ``swing_target_W``, the first foothold is at most this
            speed times the time left to its touchdown (``T_1 - half_ds_s - t0_s``) from it
            (m/s): a swing foot of finite speed. inf (default): feet that reach any foothold
            within the minimum swing time, as in the reduced model.
    """

    t0_s: float
    com_W: np.ndarray
    com_velocity_W: np.ndarray
    stance_foot_W: np.ndarray
    stance_surface: tuple[float, float, float]
    stance_heading_rad: float
    swing_liftoff_s: float
    steps: tuple[StepTarget, ...]
    terminal_apex_velocity_mps: float
    terminal_lateral_m: float
    half_ds_s: float
    earliest_switch_s: float
    pivot_shift_max_m: float = 0.0
    ds_after_s: float | None = None
    stance_face: tuple[float, float, float] | None = None
    terminal_transition_W: np.ndarray | None = None
    next_stance: NextStance | None = None
    swing_target_W: np.ndarray | None = None
    swing_speed_max_mps: float = math.inf

    def __post_init__(self) -> None:
        positive_or_inf("swing_speed_max_mps", self.swing_speed_max_mps)
        if self.terminal_transition_W is None:
            object.__setattr__(self, "terminal_transition_W", np.full(3, np.nan))
        if self.stance_face is None:
            object.__setattr__(self, "stance_face", (0.0, 0.0, float(self.stance_foot_W[2])))
        if not self.steps:
            raise InvalidParameterError("a recovery problem needs at least one step")
        if self.ds_after_s is None:
            object.__setattr__(self, "ds_after_s", self.half_ds_s)
        for name in ("com_W", "com_velocity_W", "stance_foot_W"):
            a = np.asarray(getattr(self, name), float)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise InvalidParameterError(f"{name} must be 3 finite numbers, got {a}")

    @property
    def shift_start_s(self) -> float:
        """Time (s) the first stance's pivot shift starts: the decision, or the swing's
        lift-off if later (the dual support before it runs unforced in both loops)."""
        return max(self.t0_s, self.swing_liftoff_s)


@dataclass(frozen=True, eq=False)
class RecoveryPlan:
    """A solved horizon.

    Attributes:
        switch_times_s: (N,) switch (guard) times ``T_1..T_N`` (s).
        footholds_W: (N, 3) footholds (m), on ``blocks``.
        blocks: (N,) block index of each foothold.
        cost: the optimum's cost.
        feasible: every constraint holds (numpy re-check, tolerance 1e-5).
        violations: ``{constraint name: largest violation}`` of the re-check.
        status: the solver's return status.
        pivot_shifts_m: (N, 2) flywheel pivot shift of the stance before each switch (m),
            along its heading and its left normal: ``tau_y = m g r_s``, ``tau_x = -m g r_l``.
        surfaces: (N, 3) CoM surfaces ``(a, b, c)`` of the horizon's steps.
        approach: (N,) direction of the CoM along the stance's heading at each switch (+1
            forward, -1 backward: a step back).
        shift_start_s: time (s) the first stance's pivot shift starts
            (:attr:`RecoveryProblem.shift_start_s`); it acts until that stance's dual support.
    """

    switch_times_s: np.ndarray
    footholds_W: np.ndarray
    blocks: tuple[int, ...]
    cost: float
    feasible: bool
    violations: dict = field(default_factory=dict)
    status: str = ""
    pivot_shifts_m: np.ndarray | None = None
    surfaces: np.ndarray | None = None
    approach: tuple[float, ...] | None = None
    shift_start_s: float = -math.inf

    @property
    def worst_constraint(self) -> str:
        """Name of the most violated constraint ("" if feasible)."""
        if not self.violations:
            return ""
        return max(self.violations, key=self.violations.get)


def _initial_guess(problem: RecoveryProblem, approach=None, g: float = 9.81, midway=True):
    """Switch times and footholds to start from: the plan's feet, or for switches the CoM makes
    backwards (``approach`` -1), feet behind the CoM on the plan's lateral lines. The first
    switch is soon after the decision (``midway`` False) or, if later, where the unforced
    stance passes the middle between its foot and the next planned one."""
    T0 = np.empty(len(problem.steps))
    t = max(problem.earliest_switch_s, problem.swing_liftoff_s + 0.3, problem.t0_s + 0.15)
    if midway and (approach is None or approach[0] > 0.0):
        # where the unforced stance reaches the middle between its foot and the next planned
        e0 = heading_frame(problem.stance_heading_rad)[0]
        u0, u1 = problem.stance_foot_W, problem.steps[0].planned_foot_W
        h0 = float(np.dot(problem.stance_surface[:2], u0[:2]) + problem.stance_surface[2] - u0[2])
        tau = time_to_crossing(
            float(e0 @ problem.com_W[:2]),
            float(e0 @ problem.com_velocity_W[:2]),
            float(e0 @ (0.5 * (u0[:2] + u1[:2]))),
            float(e0 @ u0[:2]),
            math.sqrt(g / max(h0, 0.1)),
            1.0,
        )
        if math.isfinite(tau):
            t = max(t, problem.t0_s + tau)
    for j, st in enumerate(problem.steps):
        T0[j] = t
        t += max(st.planned_duration_s, 0.45) if math.isfinite(st.planned_duration_s) else 0.5
    U0 = np.array([st.planned_foot_W[:2] for st in problem.steps])
    if approach is not None:
        e0 = heading_frame(problem.stance_heading_rad)[0]
        for j, a in enumerate(approach):
            if a < 0.0:
                back = float(e0 @ (U0[j] - problem.com_W[:2])) + _BACK_GUESS_M * (j + 1)
                U0[j] = U0[j] - back * e0
    return T0, U0


def _block_of(terrain, xy, planned: int) -> int:
    i = terrain.block_index_at(float(xy[0]), float(xy[1]))
    if i is not None:
        return int(i)
    margins = [b.signed_margin(float(xy[0]), float(xy[1])) for b in terrain.blocks]
    best = int(np.argmax(margins))
    return best if margins[best] > -0.3 else planned


def _candidates(problem, robot, terrain, margin_m, solver, guess, approach, free_feet):
    """Solves on the planned blocks and on the blocks a free solve snaps to, from ``guess``
    (the free solve's feet are appended to ``free_feet``)."""
    n = len(problem.steps)
    planned = tuple(st.block_index for st in problem.steps)
    prm_free = parameters(problem, robot, terrain, (None,) * n, margin_m, approach)
    Tf, Uf, _, _, _ = solver.solve(prm_free, *guess)
    snapped = tuple(_block_of(terrain, Uf[j], planned[j]) for j in range(n))
    free_feet.append(Uf)
    tries = [(planned, guess)]
    if snapped != planned:
        tries.append((snapped, (Tf, Uf)))
    out = []
    for blocks, g in tries:
        prm = parameters(problem, robot, terrain, blocks, margin_m, approach)
        T, U, R, cost, status = solver.solve(prm, *g)
        viol = violations(T, U, R, prm)
        out.append((not viol, cost, T, U, R, blocks, viol, status, approach))
    return out


def block_combinations(problem, robot, terrain, free_feet=None) -> list[tuple[int, ...]]:
    """Blocks of the horizon's feet other than the planned ones, at most
    :data:`MAX_BLOCK_COMBINATIONS`: each foot on a block within :data:`BLOCK_RADIUS_M` of its
    planned foothold and within ``j + 1`` step lengths of the stance foot (the viability
    search's candidates, :func:`psp_opt.control.viability_blocks.combinations`), consecutive
    blocks within a step length of each other; nearest to ``free_feet`` ((N, 2) m, a solve
    with free feet) first, then fewest changes. A fast push may need a foot on the block
    after the planned one (or the same block twice) that neither the planned blocks nor the
    free solve's snapped ones give."""
    blocks, reach = terrain.blocks, robot.step_length_max_m
    u0 = np.asarray(problem.stance_foot_W[:2], float)[None]
    planned = tuple(st.block_index for st in problem.steps)
    if free_feet is None:
        free_feet = [st.planned_foot_W[:2] for st in problem.steps]
    cands, dist = [], {}
    for j, st in enumerate(problem.steps):
        u = np.asarray(st.planned_foot_W[:2], float)[None]
        near = set()
        for i, b in enumerate(blocks):
            if gap(b, u) <= BLOCK_RADIUS_M and gap(b, u0) <= (j + 1) * reach:
                near.add(i)
                dist[j, i] = gap(b, np.asarray(free_feet[j], float)[:2][None])
        cands.append(sorted(near))

    def reachable(c) -> bool:
        pts = [u0] + [blocks[b].corners_W[:, :2] for b in c]
        return all(gap(blocks[b], pts[j]) <= reach for j, b in enumerate(c))

    combos = [c for c in itertools.product(*cands) if c != planned and reachable(c)]
    combos.sort(
        key=lambda c: (
            round(sum(dist[j, i] for j, i in enumerate(c)), 3),
            sum(a != b for a, b in zip(c, planned, strict=True)),
        )
    )
    return combos[:MAX_BLOCK_COMBINATIONS]


def _other_blocks(problem, robot, terrain, margin_m, solver, approach, free_feet):
    """Solves on :func:`block_combinations` from the plan's guess moved into each block, up
    to the first feasible one."""
    out = []
    T0, U0 = _initial_guess(problem, approach, robot.gravity_mps2)
    for blocks in block_combinations(problem, robot, terrain, free_feet):
        U = np.array([project(U0[j], terrain.blocks[b], margin_m) for j, b in enumerate(blocks)])
        prm = parameters(problem, robot, terrain, blocks, margin_m, approach)
        T, U, R, cost, status = solver.solve(prm, T0, U)
        viol = violations(T, U, R, prm)
        out.append((not viol, cost, T, U, R, blocks, viol, status, approach))
        if not viol:
            break
    return out


def approach_patterns(n: int) -> list[tuple[float, ...]]:
    """Directions of the CoM at the N switches that :func:`solve_recovery` tries, in order:
    all forward, then the first 1 .. N-1 switches made backwards (a push that stalls the CoM
    before its transition is caught by stepping back; the last switch is forward again)."""
    return [(-1.0,) * m + (1.0,) * (n - m) for m in range(n)]


def _distinct(starts):
    """``starts`` without repeats (the midway guess is often the early one: same solves)."""
    out = []
    for T, U in starts:
        if not any(np.array_equal(T, a) and np.array_equal(U, b) for a, b in out):
            out.append((T, U))
    return out


def may_stall(problem: RecoveryProblem, g: float = 9.81) -> bool:
    """False when the CoM passes its stance foot moving forward whatever the first stance's
    pivot shift: its sagittal orbit about the foot shifted forward by the largest shift
    (the most it can be slowed) passes it. Its velocity along the heading then stays
    positive, so no first switch can be made backwards (a step back is pointless)."""
    e0 = heading_frame(problem.stance_heading_rad)[0]
    u0 = problem.stance_foot_W
    h0 = float(np.dot(problem.stance_surface[:2], u0[:2]) + problem.stance_surface[2] - u0[2])
    w = math.sqrt(g / max(h0, 0.1))
    q = float(e0 @ (problem.com_W[:2] - u0[:2])) - problem.pivot_shift_max_m
    qd = float(e0 @ problem.com_velocity_W[:2])
    return not (qd > 0.0 and (q >= 0.0 or qd * qd - w * w * q * q > 0.0))


def solve_recovery(
    problem: RecoveryProblem,
    robot: RobotDescription,
    terrain,
    margin_m: float = 0.03,
    guess: tuple[np.ndarray, np.ndarray] | None = None,
    backward: bool = True,
    other_blocks: bool = True,
) -> RecoveryPlan:
    """Best horizon for ``problem`` (see the module docstring), on any reachable block.

    Returns the feasible plan of least cost among: the feet on the plan's blocks, and the feet
    on the blocks a block-free solve puts them on, each started from ``guess`` ((N,) switch
    times, (N, 2) footholds, e.g. what is left of the previous horizon) and, if that finds
    nothing feasible, from the plan; if neither is feasible and every switch is forward, on
    other blocks (:func:`block_combinations`, from the plan's feet moved into them, up to the
    first feasible). With every switch forward first; if nothing is feasible and
    ``backward`` (and the CoM may stall, :func:`may_stall`), with the first switches made
    backwards (:func:`approach_patterns`: steps back). If nothing is feasible, the plan with
    the smallest violation (of the all-forward horizons) is returned with ``feasible = False``
    (the caller reports it). ``other_blocks`` False skips the other combinations (up to 12
    more solves when nothing fits).
    """
    n = len(problem.steps)
    solver = solver_for(n, parameters(problem, robot, terrain, (None,) * n, margin_m))
    candidates = []
    backward = backward and may_stall(problem, robot.gravity_mps2)
    patterns = approach_patterns(n) if backward else approach_patterns(n)[:1]
    for approach in patterns:
        g = robot.gravity_mps2
        starts = [_initial_guess(problem, approach, g), _initial_guess(problem, approach, g, False)]
        if guess is not None and (len(guess) < 3 or tuple(guess[2]) == approach):
            starts.insert(0, (np.asarray(guess[0], float), np.asarray(guess[1], float)[:, :2]))
        starts = _distinct(starts)
        found, free = [], []
        for start in starts:
            found += _candidates(problem, robot, terrain, margin_m, solver, start, approach, free)
            if any(c[0] for c in found):
                break
        if other_blocks and not any(c[0] for c in found) and approach == patterns[0]:
            # all forward: other blocks before stepping back (the last free solve's feet first)
            found += _other_blocks(problem, robot, terrain, margin_m, solver, approach, free[-1])
        candidates += found
        if any(c[0] for c in candidates):
            break
    candidates.sort(key=lambda c: (not c[0], c[1] if c[0] else sum(c[6].values())))
    if not candidates[0][0]:  # report the forward horizon's violations
        candidates = [c for c in candidates if c[8] == patterns[0]]
    ok, cost, T, U, R, blocks, viol, status, approach = candidates[0]
    feet = np.array(
        [
            [U[j, 0], U[j, 1], terrain.blocks[blocks[j]].height_at(U[j, 0], U[j, 1])]
            for j in range(n)
        ]
    )
    prm = parameters(problem, robot, terrain, blocks, margin_m, approach)
    _, out, _ = chain(np, list(T), [list(u) for u in U], [list(r) for r in R], prm)
    surfaces = np.array([[float(x) for x in sf] for sf in out["surfaces"]])
    return RecoveryPlan(
        T, feet, blocks, cost, ok, viol, status, R, surfaces, approach, problem.shift_start_s
    )
