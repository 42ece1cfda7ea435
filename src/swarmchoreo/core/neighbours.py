"""The one nearest-neighbour engine: closest pairs and nearest neighbours among points.

Every separation in the project (the proof's per-drone table, the simulator's measured minimum, the
report's separation series, the show builder's overlap check, the certifier's broad phase) is a
Euclidean distance between points already scaled by the inverse collision-ellipsoid radii, so that
separation ``< 1`` means the ellipsoids overlap. This module answers those questions once, exactly,
by brute force for small fleets and by a :class:`scipy.spatial.cKDTree` per sample beyond.

Ties are broken towards the smaller index by brute force; a tree returns one of the tied points.
Coincident points are handled: a drone is never reported as its own neighbour.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.types import FloatArray, IntArray

Method = Literal["auto", "pairs", "tree"]

#: Fleets up to this many drones are compared pair by pair (vectorised over samples); larger fleets
#: use a KD-tree per sample (O(N log N) each).
BRUTE_FORCE_MAX_DRONES = 64

_BLOCK_ELEMENTS = 200_000


def _scaled(points: ArrayLike) -> FloatArray:
    q = np.asarray(points, dtype=float)
    if q.ndim != 3 or q.shape[2] != 3:
        raise ValueError(f"scaled positions must be (T, N, 3), got {q.shape}")
    return q


def _use_tree(n: int, method: Method) -> bool:
    if method not in ("auto", "pairs", "tree"):
        raise ValueError(f"method must be 'auto', 'pairs' or 'tree', got {method!r}")
    return method == "tree" or (method == "auto" and n > BRUTE_FORCE_MAX_DRONES)


def _tree_query(pts: FloatArray) -> tuple[FloatArray, IntArray]:
    """Each point's nearest other point (N,) distance and (N,) index, by one KD-tree."""
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(pts).query(pts, k=2)
    other = np.asarray(idx[:, 1], dtype=np.intp)
    own = other == np.arange(pts.shape[0])  # coincident points: the query may list the twin first
    other[own] = idx[own, 0]
    return np.asarray(dist[:, 1], dtype=float), other


def closest_pairs(scaled: ArrayLike, *, method: Method = "auto") -> tuple[FloatArray, IntArray]:
    """The closest pair at each sample of ``scaled`` positions (T, N, 3).

    Returns (T,) distances and (T, 2) pairs ``(i, j)`` with ``i < j``; with fewer than two points
    the distances are ``inf`` and the pairs ``-1``. ``method``: ``"pairs"`` compares all N(N-1)/2
    pairs, ``"tree"`` queries a KD-tree per sample, ``"auto"`` uses pairs up to
    :data:`BRUTE_FORCE_MAX_DRONES` points.
    """
    q = _scaled(scaled)
    n_t, n = q.shape[0], q.shape[1]
    use_tree = _use_tree(n, method)
    dist = np.full(n_t, np.inf)
    pairs = np.full((n_t, 2), -1, dtype=np.intp)
    if n < 2 or n_t == 0:
        return dist, pairs
    if use_tree:
        for k in range(n_t):
            d, other = _tree_query(q[k])
            i = int(np.argmin(d))
            j = int(other[i])
            dist[k] = d[i]
            pairs[k] = (min(i, j), max(i, j))
        return dist, pairs
    iu, ju = np.triu_indices(n, 1)
    block = max(1, _BLOCK_ELEMENTS // iu.size)
    for k0 in range(0, n_t, block):
        d = np.linalg.norm(q[k0 : k0 + block, iu] - q[k0 : k0 + block, ju], axis=-1)  # (B, P)
        best = np.argmin(d, axis=1)
        dist[k0 : k0 + block] = d[np.arange(d.shape[0]), best]
        pairs[k0 : k0 + block, 0] = iu[best]
        pairs[k0 : k0 + block, 1] = ju[best]
    return dist, pairs


def nearest_neighbours(scaled: ArrayLike, *, method: Method = "auto") -> tuple[FloatArray, IntArray]:
    """Each point's nearest other point at each sample of ``scaled`` positions (T, N, 3).

    Returns (T, N) distances and (T, N) indices of the neighbour; with fewer than two points the
    distances are ``inf`` and the indices ``-1``. ``method`` as in :func:`closest_pairs`.
    """
    q = _scaled(scaled)
    n_t, n = q.shape[0], q.shape[1]
    use_tree = _use_tree(n, method)
    dist = np.full((n_t, n), np.inf)
    other = np.full((n_t, n), -1, dtype=np.intp)
    if n < 2 or n_t == 0:
        return dist, other
    if use_tree:
        for k in range(n_t):
            dist[k], other[k] = _tree_query(q[k])
        return dist, other
    block = max(1, _BLOCK_ELEMENTS // (n * n))
    own = np.eye(n, dtype=bool)
    for k0 in range(0, n_t, block):
        qb = q[k0 : k0 + block]
        d = np.linalg.norm(qb[:, :, None, :] - qb[:, None, :, :], axis=-1)  # (B, N, N)
        d[:, own] = np.inf
        nearest = np.argmin(d, axis=2)
        dist[k0 : k0 + block] = np.take_along_axis(d, nearest[..., None], axis=2)[..., 0]
        other[k0 : k0 + block] = nearest
    return dist, other


def pairs_within(points: ArrayLike, radius: float, *, method: Method = "auto") -> IntArray:
    """All pairs ``(i, j)``, ``i < j``, of ``points`` (N, 3) at most ``radius`` apart, as a (P, 2)
    array in lexicographic order. ``method`` as in :func:`closest_pairs`."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {pts.shape}")
    n = pts.shape[0]
    if n < 2:
        return np.zeros((0, 2), dtype=np.intp)
    if _use_tree(n, method):
        from scipy.spatial import cKDTree

        found = np.asarray(cKDTree(pts).query_pairs(r=float(radius), p=2.0, output_type="ndarray"), dtype=np.intp)
        found = found.reshape(-1, 2)
        return found[np.lexsort((found[:, 1], found[:, 0]))]
    iu, ju = np.triu_indices(n, 1)
    close = np.linalg.norm(pts[iu] - pts[ju], axis=-1) <= radius
    return np.stack([iu[close], ju[close]], axis=1).astype(np.intp)
