"""Goal assignment (paper section III-B): linear assignment on a closed-form min-snap cost matrix."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.types import FloatArray, IntArray
from swarmchoreo.planning.cost import min_snap_cost_matrix


def cost_matrix(
    method: str, start_derivs: FloatArray, end_derivs: FloatArray, *, duration: float, degree: int
) -> FloatArray:
    """Assignment cost matrix (N, N) for ``method`` ``"min-snap"`` (m^2/s^7) or ``"euclidean"`` (m)."""
    if method == "min-snap":
        return min_snap_cost_matrix(start_derivs, end_derivs, duration=duration, degree=degree)
    if method == "euclidean":
        p, q = start_derivs[0], end_derivs[0]
        d2 = np.sum(p**2, axis=1)[:, None] + np.sum(q**2, axis=1)[None, :] - 2.0 * p @ q.T
        return np.asarray(np.sqrt(np.maximum(d2, 0.0)))
    raise PlanningError(f"unknown assignment method {method!r}; use 'min-snap', 'euclidean' or an (N,) integer array")


def solve_assignment(cost: FloatArray) -> IntArray:
    """Optimal assignment ``a`` with ``a[i] = j`` minimizing ``sum_i cost[i, a[i]]`` (Hungarian / LAPJV)."""
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(cost.shape[0], dtype=np.intp)
    out[rows] = cols
    return out


def check_assignment(value: Any, n: int) -> IntArray:
    """Validate a designer's assignment: an (N,) integer permutation of 0..N-1."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - numpy accepts nearly everything
        raise PlanningError(f"assignment must be an array of integers: {exc}") from None
    if arr.shape != (n,):
        raise PlanningError(f"assignment must have shape ({n},), got {arr.shape}")
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.intp)
        else:
            raise PlanningError(f"assignment must contain integers, got dtype {arr.dtype}")
    arr = arr.astype(np.intp)
    if np.any(arr < 0) or np.any(arr >= n) or np.unique(arr).size != n:
        raise PlanningError(f"assignment must be a permutation of 0..{n - 1} (each point of mp2 used exactly once)")
    return arr
