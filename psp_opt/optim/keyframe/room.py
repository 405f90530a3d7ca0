"""The room a foothold has to move within its block, per push direction (numpy, no CasADi).

The parameters of the keyframe NLP's robustness term (:mod:`.robustness`) that depend on the
terrain and the path only: which block edges limit a foot's move in each of the four push
directions, and by which factor a distance to the edge becomes a distance along the push.
"""

from __future__ import annotations

import numpy as np

PUSH_DIRECTIONS = ("forward", "backward", "inward", "outward")
"""The four push directions of the term, in the order of its rows."""
EDGE_COS_MIN = 0.25
"""An edge limits a direction when the cosine of its outward normal with it exceeds this."""
FAR_M = 10.0
"""Room (m) given to the rows of edges that do not limit a direction (never the minimum)."""
_N_EDGE_ROWS = 4 * len(PUSH_DIRECTIONS)


def direction_vectors(e: np.ndarray, left: float) -> np.ndarray:
    """(4, 2) unit vectors of :data:`PUSH_DIRECTIONS` for a foot of heading ``e`` (2,) whose
    stance side is ``left`` (+1 left, -1 right)."""
    n = np.array([-e[1], e[0]])
    return np.array([e, -e, left * n, -left * n])


def edge_room_parameters(
    e: np.ndarray, left: np.ndarray, edge_n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(a, far)`` (N, 16): the edge room of foot j, direction d, edge i is
    ``a (n_i . F_j - o_i - margin) + far`` (m), ``a = 1 / cos`` and ``far = 0`` for an edge
    that limits the direction (``cos``, its outward normal . direction, above
    :data:`EDGE_COS_MIN`), ``a = 0`` and ``far = FAR_M`` otherwise (column ``4 d + i``).

    Args:
        e: (N, 2) headings; left: (N,) stance sides (+1 left); edge_n: (N, 8) inward unit
            normals of each foot's block edges (the NLP's parameter ``edge_n``).
    """
    N = e.shape[0]
    a, far = np.zeros((N, _N_EDGE_ROWS)), np.zeros((N, _N_EDGE_ROWS))
    for j in range(N):
        dirs = direction_vectors(e[j], left[j])
        normals = edge_n[j].reshape(4, 2)
        for d in range(4):
            for i in range(4):
                cos = -float(normals[i] @ dirs[d])
                if cos > EDGE_COS_MIN:
                    a[j, 4 * d + i] = 1.0 / cos
                else:
                    far[j, 4 * d + i] = FAR_M
    return a, far
