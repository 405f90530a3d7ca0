"""Drawing the trials of a campaign: one :class:`TrialSpec` per trial index.

Trial ``i`` draws everything from its own generator,
``numpy.random.default_rng(SeedSequence(campaign_seed, spawn_key=(i,)))``, in a fixed
order (terrain kind, terrain seed, push direction, delta-v, phase, then the model errors in
:data:`~psp_opt.campaign.config.MODEL_ERRORS` order but the CoM offset, then the perceived
block heights, then the CoM offset's size and direction if one is configured: a config
without it draws what it drew before the offset existed).
A grid campaign (``design = "grid"``) draws the same way and then runs its cell's terrain
kind and push (:meth:`~psp_opt.campaign.config.CampaignConfig.grid_cells`, cell
``i mod N``); a fixed ``terrain.seed`` replaces the drawn terrain seed (still drawn, so the
later draws do not move).
A trial is therefore the same whichever trials run, in whichever order, on whichever
cluster. Its ``seed`` (an unsigned 32-bit integer from the same sequence) seeds the
estimation noise of the run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from psp_opt.campaign.config import CampaignConfig, Range


@dataclass(frozen=True)
class TrialSpec:
    """What one trial runs (units in the names; ``push_direction`` ``"none"`` = no push).

    Attributes:
        trial: trial index (0-based).
        seed: the trial's derived seed (noise of the state estimate).
        simulator: ``"reduced"`` or ``"drake"``.
        planner: ``"heuristic"`` or ``"optimized"``.
        steps: steps of the walk.
        speed_mps: average apex speed of the plan (m/s).
        terrain_kind, terrain_seed: the true terrain (:func:`make_terrain`).
        push_step: step pushed (-1 without a push).
        push_direction: forward, backward, outward, inward or none.
        push_delta_v_mps: velocity change of the push (m/s, >= 0).
        push_phase: fraction of the push step's single support at which it starts.
        push_duration_s: Drake pulse duration (s).
        mass_fraction: true mass = planned mass x (1 + mass_fraction).
        friction_coefficient: true ground friction (NaN: the robot's own).
        terrain_height_noise_m: std of the perceived block heights (m).
        com_position_noise_m, com_velocity_noise_mps: std of the controller's CoM estimate.
        latency_s: age of the state the controller is told (s).
        com_offset_m: distance of the world's CoM from the model's (m, Drake) ...
        com_offset_direction_rad: ... towards this angle from the torso's x axis, about z.
        height_offsets_m: perceived minus true height of every block (m).
        robot: the campaign's robot, as ``(field, value)`` overrides of the built-in robot
            (:attr:`~psp_opt.campaign.config.CampaignConfig.robot`; not a column: the robot
            is in the results' metadata).
    """

    trial: int
    seed: int
    simulator: str
    planner: str
    steps: int
    speed_mps: float
    terrain_kind: str
    terrain_seed: int
    push_step: int
    push_direction: str
    push_delta_v_mps: float
    push_phase: float
    push_duration_s: float
    mass_fraction: float = 0.0
    friction_coefficient: float = float("nan")
    terrain_height_noise_m: float = 0.0
    com_position_noise_m: float = 0.0
    com_velocity_noise_mps: float = 0.0
    latency_s: float = 0.0
    com_offset_m: float = 0.0
    com_offset_direction_rad: float = 0.0
    height_offsets_m: tuple[float, ...] = ()
    robot: tuple[tuple[str, float], ...] = ()

    def columns(self) -> dict:
        """The spec's columns of a result row (without ``height_offsets_m`` and ``robot``)."""
        d = asdict(self)
        del d["height_offsets_m"], d["robot"]
        return d


def trial_rng(campaign_seed: int, trial: int) -> tuple[np.random.Generator, int]:
    """``(generator, seed)`` of trial ``trial``: both from ``SeedSequence(campaign_seed,
    spawn_key=(trial,))``."""
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(trial),))
    seed = int(ss.generate_state(1, dtype=np.uint32)[0])
    return np.random.default_rng(ss), seed


def _draw(rng: np.random.Generator, r: Range) -> float:
    return float(r.lo) if r.fixed else float(rng.uniform(r.lo, r.hi))


def _n_blocks(kind: str, steps: int, seed: int) -> int:
    """Number of blocks of the generated terrain."""
    from psp_opt.terrain.generators import make_terrain

    return len(make_terrain(kind, steps, seed).blocks)


def draw_trial(config: CampaignConfig, trial: int) -> TrialSpec:
    """The :class:`TrialSpec` of trial ``trial`` (0 <= trial < config.trials)."""
    rng, seed = trial_rng(config.seed, trial)
    kinds = config.terrain_kinds
    kind = kinds[int(rng.integers(len(kinds)))]
    terrain_seed = int(rng.integers(0, 2**31 - 1))
    if config.terrain_seed is not None:
        terrain_seed = config.terrain_seed
    p = config.push
    if p is None:
        push = (-1, "none", 0.0, 0.5, 0.1)
    else:
        direction = p.directions[int(rng.integers(len(p.directions)))]
        push = (p.step, direction, _draw(rng, p.delta_v_mps), _draw(rng, p.phase), p.duration_s)
    cells = config.grid_cells()
    if cells:
        kind, direction, phase, dv = cells[trial % len(cells)]
        if p is not None:
            push = (p.step, direction, dv, phase, p.duration_s)
    late = dict(config.model_error).get("com_offset_m")  # drawn last: earlier draws unchanged
    errors = {name: _draw(rng, r) for name, r in config.model_error if name != "com_offset_m"}
    noise = errors.get("terrain_height_noise_m", 0.0)
    offsets: tuple[float, ...] = ()
    if noise > 0.0:
        n_blocks = _n_blocks(kind, config.steps, terrain_seed)
        offsets = tuple(float(x) for x in rng.normal(0.0, noise, n_blocks))
    if late is not None:
        errors["com_offset_m"] = _draw(rng, late)
        errors["com_offset_direction_rad"] = float(rng.uniform(-np.pi, np.pi))
    return TrialSpec(
        trial,
        seed,
        config.simulator,
        config.planner,
        config.steps,
        config.speed_mps,
        kind,
        terrain_seed,
        *push,
        **errors,
        height_offsets_m=offsets,
        robot=config.robot,
    )


def draw_trials(config: CampaignConfig, skip: set[int] | frozenset[int] = frozenset()):
    """The specs of every trial index not in ``skip``, in index order."""
    return [draw_trial(config, i) for i in range(config.trials) if i not in skip]
