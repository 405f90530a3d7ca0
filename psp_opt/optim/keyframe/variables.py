"""The keyframe NLP's decision variables and parameters, and the expressions built on them.

:func:`declare` creates the CasADi ``Opti`` variables (per step: apex velocity ``v``, apex
height ``h``, surface slope, sagittal foot shift ``u``, lateral foot ``lat``, lateral apex
offset ``D``; per transition: ``sp`` = ``s+``, ``sm`` = ``s-``; the epigraph ``rmin``) and
parameters (terrain, path, stance sides, goals, tightening margins), and :class:`Symbols`
the per-step expressions shared by the constraints and the objective (omega, heading frames,
footholds and their heights). :func:`problem_data` fills the parameters for a terrain.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from psp_opt.errors import InvalidParameterError
from psp_opt.model.contact import Stance, parse_stance
from psp_opt.model.frames import heading_frame
from psp_opt.optim.keyframe.options import KeyframeNlpOptions, ProblemData
from psp_opt.optim.keyframe.room import edge_room_parameters
from psp_opt.planning.keyframes import FootholdHint
from psp_opt.terrain.blocks import Terrain
from psp_opt.validation import finite, non_negative

VAR_NAMES = ("v", "h", "slope", "u", "lat", "D", "sp", "sm", "rmin")
"""Names of the decision variables, in the order of :meth:`KeyframeNlp._x_args`."""

PAR_NAMES = (
    "hint",
    "e",
    "plane",
    "edge_n",
    "edge_o",
    "normal",
    "clear_z",
    "slope_ref",
    "stretch",
    "left",
    "leg_extra",
    "mu_scale",
    "jump_max",
    "com0_lat",
    "v_ref",
    "w_rob",
    "room_a",
    "room_far",
)
"""Names of the parameters (see :func:`problem_data` for their meaning and shapes)."""


@dataclass
class Symbols:
    """The NLP's symbols and the per-step expressions built on them (lists over steps).

    Attributes:
        n_steps: N; n_free: steps with a free apex velocity (N - 1 for a stopping walk).
        stop: the last step stops; half_s: the dual-support half duration (s).
        X, P: decision variables and parameters by name.
        v, h, slope, w: apex velocities (0 for a stopping last step), apex heights, slopes,
            omegas; e, n: heading frames (2-lists); F: footholds (2-lists), zf: foot
            heights; D: lateral apex offsets; sp, sm: transition offsets.
    """

    n_steps: int
    n_free: int
    stop: bool
    half_s: float
    X: dict
    P: dict
    v: list
    h: list
    slope: list
    w: list
    e: list
    n: list
    F: list
    zf: list
    D: list
    sp: list
    sm: list


def declare(opti: ca.Opti, n_steps: int, stop: bool, gravity: float, half_s: float) -> Symbols:
    """Declare the variables and parameters of an ``n_steps`` problem on ``opti``."""
    N = n_steps
    nv = N - 1 if stop else N  # steps with a free apex velocity
    X = {
        "v": opti.variable(nv),
        "h": opti.variable(N),
        "slope": opti.variable(N),
        "u": opti.variable(N),
        "lat": opti.variable(N - 1),
        "D": opti.variable(N),
        "sp": opti.variable(N - 1),
        "sm": opti.variable(N - 1),
        "rmin": opti.variable(),
    }
    P = {
        "hint": opti.parameter(N, 2),
        "e": opti.parameter(N, 2),
        "plane": opti.parameter(N, 3),
        "edge_n": opti.parameter(N, 8),
        "edge_o": opti.parameter(N, 4),
        "normal": opti.parameter(N, 3),
        "clear_z": opti.parameter(N),
        "slope_ref": opti.parameter(N),
        "stretch": opti.parameter(N),
        "left": opti.parameter(N),
        "leg_extra": opti.parameter(N - 1),
        "mu_scale": opti.parameter(N - 1),
        "jump_max": opti.parameter(N - 1),
        "com0_lat": opti.parameter(),
        "v_ref": opti.parameter(),
        "w_rob": opti.parameter(),
        "room_a": opti.parameter(N, 16),
        "room_far": opti.parameter(N, 16),
    }
    v = [X["v"][k] for k in range(nv)] + ([0.0] if stop else [])
    h = [X["h"][k] for k in range(N)]
    e = [[P["e"][k, 0], P["e"][k, 1]] for k in range(N)]
    nn = [[-P["e"][k, 1], P["e"][k, 0]] for k in range(N)]
    # foot 0 lateral: the CoM starts on the path (its lateral offset com0_lat from it)
    lat = [P["com0_lat"] - X["D"][0]] + [X["lat"][k] for k in range(N - 1)]
    F = [
        [P["hint"][k, i] + X["u"][k] * e[k][i] + lat[k] * nn[k][i] for i in range(2)]
        for k in range(N)
    ]
    zf = [
        P["plane"][k, 0] * F[k][0] + P["plane"][k, 1] * F[k][1] + P["plane"][k, 2] for k in range(N)
    ]
    return Symbols(
        n_steps=N,
        n_free=nv,
        stop=stop,
        half_s=half_s,
        X=X,
        P=P,
        v=v,
        h=h,
        slope=[X["slope"][k] for k in range(N)],
        w=[ca.sqrt(gravity / h[k]) for k in range(N)],
        e=e,
        n=nn,
        F=F,
        zf=zf,
        D=[X["D"][k] for k in range(N)],
        sp=[X["sp"][k] for k in range(N - 1)],
        sm=[X["sm"][k] for k in range(N - 1)],
    )


def inward_edges(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals (4, 2) and offsets (4,) of a CCW quadrilateral's edges:
    ``normal_i . p - offset_i`` is the distance (m) of ``p`` inside edge ``i``."""
    edges = np.roll(xy, -1, axis=0) - xy
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    inward /= np.linalg.norm(inward, axis=1)[:, None]
    return inward, np.einsum("ij,ij->i", inward, xy)


def clearance_height(terrain: Terrain, hints, k: int) -> float:
    """Highest top-face point the swing foot of step ``k`` passes over (m).

    Block ``k`` (all corners) and, of blocks ``k-1`` and ``k+1``, the corners on the edges
    they share with block ``k`` (all their corners if they share none).
    """
    bk = terrain.blocks[hints[k].block_index]
    zs = [float(bk.corners_W[:, 2].max())]
    for j in (k - 1, k + 1):
        if not 0 <= j < len(hints) or hints[j].block_index == hints[k].block_index:
            continue
        bj = terrain.blocks[hints[j].block_index]
        shared = [c[2] for c in bj.corners_W if bk.signed_margin(c[0], c[1]) >= -1e-6]
        zs.append(float(max(shared)) if shared else float(bj.corners_W[:, 2].max()))
    return max(zs)


def _terrain_parameters(terrain: Terrain, hints: list[FootholdHint]) -> dict:
    """The parameters that depend on the terrain and the path only."""
    N = len(hints)
    blocks = [terrain.blocks[hh.block_index] for hh in hints]
    hint = np.array([[hh.x_m, hh.y_m] for hh in hints])
    head = np.array([heading_frame(hh.heading_rad)[0] for hh in hints])
    edges = [inward_edges(b.corners_W[:, :2]) for b in blocks]
    zh = np.array([b.height_at(*hint[k]) for k, b in enumerate(blocks)])
    slope_ref = np.zeros(N)
    for k in range(N):
        a, b = max(k - 1, 0), min(k + 1, N - 1)
        ds = float(np.linalg.norm(hint[b] - hint[a]))
        slope_ref[k] = (zh[b] - zh[a]) / ds if ds > 1e-9 else 0.0
    return {
        "hint": hint,
        "e": head,
        "plane": np.array([b.plane for b in blocks]),
        "edge_n": np.array([en.reshape(-1) for en, _ in edges]),
        "edge_o": np.array([eo for _, eo in edges]),
        "normal": np.array([b.normal_W for b in blocks]),
        "clear_z": np.array([clearance_height(terrain, hints, k) for k in range(N)]),
        "slope_ref": slope_ref,
    }


def problem_data(
    options: KeyframeNlpOptions,
    terrain: Terrain,
    hints: list[FootholdHint],
    *,
    speed_mps: float,
    robustness_weight: float,
    first_stance: Stance,
    stretch_s: np.ndarray | None,
    leg_extra_m: np.ndarray | None,
    mu_scale: np.ndarray | None,
) -> ProblemData:
    """Parameters for ``terrain`` along ``hints``; see :meth:`KeyframeNlp.problem_data`."""
    N = len(hints)
    v_ref = finite("speed_mps", speed_mps)
    if not 0.05 <= v_ref <= 2.0:
        raise InvalidParameterError(
            f"speed_mps must be in 0.05..2 m/s (forward walking), got {speed_mps}"
        )
    w_rob = non_negative("robustness_weight", robustness_weight)
    first_stance = parse_stance(first_stance, "first_stance")
    left0 = 1.0 if first_stance == Stance.LEFT else -1.0
    left = np.array([left0 * (1.0 if k % 2 == 0 else -1.0) for k in range(N)])
    params = _terrain_parameters(terrain, hints)
    room_a, room_far = edge_room_parameters(params["e"], left, params["edge_n"])
    params.update(
        room_a=room_a,
        room_far=room_far,
        stretch=np.full(N, 0.005) if stretch_s is None else np.asarray(stretch_s, float),
        left=left,
        leg_extra=np.zeros(N - 1) if leg_extra_m is None else np.asarray(leg_extra_m, float),
        mu_scale=np.ones(N - 1) if mu_scale is None else np.asarray(mu_scale, float),
        jump_max=np.full(N - 1, options.vertical_velocity_jump_max_mps),
        com0_lat=0.0,
        v_ref=v_ref,
        w_rob=w_rob,
    )
    return ProblemData(tuple(hints), left, {k: params[k] for k in PAR_NAMES})
