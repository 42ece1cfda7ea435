"""Certified extrema of sampled signals: continuous-time guarantees from samples and Lipschitz bounds.

Every safety figure swarmchoreo reports (minimum separation, peak speed, box margin, ...) is a
minimum over a time window of some scalar signal ``f_p(t)`` per item ``p`` (a drone pair, a drone and
axis, ...). Sampling alone proves nothing between samples; with a bound ``L_p >= |f_p'(t)|`` it does:
on an interval ``[a, b]`` of width ``h`` with samples ``f(a)``, ``f(b)``,

    min_{t in [a, b]} f(t) >= (f(a) + f(b)) / 2 - L h / 2,

and with a curvature bound ``M_p >= |f_p''(t)|`` also (the linear interpolant minus its error)

    min_{t in [a, b]} f(t) >= min(f(a), f(b)) - M h^2 / 8.

The first converges linearly as intervals shrink, the second quadratically, so flat minima (a
rotation's constant speed) are proven in a few bisections.

:func:`certified_minimum` starts from a uniform grid and bisects only the intervals whose bound could
still hide a smaller value than the best sample (branch and bound), so the returned ``lower_bound``
is a proof, and it is within ``tolerance`` of the sampled minimum unless ``max_rounds`` ran out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.neighbours import BRUTE_FORCE_MAX_DRONES, pairs_within

Signal = Callable[[NDArray[np.intp], NDArray[np.float64]], NDArray[np.float64]]

EVALUATION_CHUNK = 262_144
"""Signal evaluations per call of the signal at most (a signal's temporaries are a few hundred
bytes per evaluation: a B-spline's basis and coefficients, a primitive's modes)."""

GRID_BUDGET = 1_000_000
"""Grid intervals (items x initial samples) refined together at most by :func:`certified_minimum`:
about 40 MB of interval arrays, whatever the number of items."""


@dataclass(frozen=True)
class CertifiedMinimum:
    """Result of :func:`certified_minimum`.

    ``lower_bound`` is proven: ``f_p(t) >= lower_bound`` for every item and every t in the window.
    ``value`` is the smallest sampled value (so the true minimum lies in ``[lower_bound, value]``),
    reached by item ``item`` at time ``time``. ``item_minimum`` (P,) is the smallest sampled value
    per item and ``item_lower_bound`` (P,) the proven lower bound per item. ``evaluations`` counts
    signal evaluations. ``exhausted`` is true when the refinement budget (``max_rounds`` or
    ``max_intervals``) ran out before the bound reached its target: ``lower_bound`` is then still a
    proof, but possibly a loose one (it must be reported as a bound, never as a measured value).
    """

    lower_bound: float
    value: float
    item: int
    time: float
    item_minimum: NDArray[np.float64]
    evaluations: int
    item_lower_bound: NDArray[np.float64]
    exhausted: bool = False

    def proves_at_least(self, threshold: float) -> bool:
        """True when the minimum is proven to be at least ``threshold``."""
        return self.lower_bound >= threshold


def certified_minimum(
    func: Signal,
    lipschitz: ArrayLike,
    *,
    curvature: ArrayLike | None = None,
    start: float,
    end: float,
    initial_samples: int = 64,
    tolerance: float = 1e-4,
    threshold: float | None = None,
    require: float | None = None,
    max_rounds: int = 60,
    max_intervals: int = 4_000_000,
    chunk: int = EVALUATION_CHUNK,
    grid_budget: int = GRID_BUDGET,
    floor: ArrayLike | None = None,
) -> CertifiedMinimum:
    """Certified minimum over ``[start, end]`` of the signals ``f_p``, ``p = 0..P-1``.

    ``func(items, t)`` evaluates ``f_items[k](t[k])`` for paired (K,) arrays. ``lipschitz`` (P,)
    bounds ``|f_p'|`` on the window and the optional ``curvature`` (P,) bounds ``|f_p''|``.
    Intervals are refined while their bound is below
    ``min(best sample, threshold) - tolerance``; when ``threshold`` is given, intervals already
    proven above it are left alone (cheaper when only "is it at least threshold?" matters).
    ``require`` is a value the minimum must be proven to reach: when the best sample is at least
    ``require``, intervals are refined until their bound reaches it even if that is tighter than
    ``tolerance`` (a figure within ``tolerance`` of a limit is then still proven on the right side
    of it); when a sample is below it, the ordinary tolerance applies.

    Memory: items are taken in blocks of at most ``grid_budget // initial_samples`` items (one
    block when they fit), each refined on its own with the smallest sample of the blocks before it
    as the common target, so at most ``grid_budget`` grid intervals and ``max_intervals`` live
    intervals are held at once, plus O(P) per-item figures: never items x samples. Every block's
    bound is a proof, so the combined ``lower_bound`` (their minimum) is one; it is within
    ``tolerance`` of the smallest sample as before. ``floor`` (P,), an a-priori lower bound of each
    item over the window, orders the blocks (lowest floor first), and once the items left all have
    a floor at or above the refinement target they are not sampled at all: they count at their
    floor (``item_lower_bound``) with no sample (``item_minimum`` inf), like an interval proven
    above the target. With one block ``floor`` is not used.
    """
    lip = np.asarray(lipschitz, dtype=float).ravel()
    n_items = lip.size
    if n_items == 0:
        return CertifiedMinimum(np.inf, np.inf, -1, float(start), np.zeros(0), 0, np.zeros(0))
    curv = None if curvature is None else np.broadcast_to(np.asarray(curvature, dtype=float).ravel(), lip.shape)
    if not np.all(np.isfinite(lip)) or np.any(lip < 0):
        raise ValueError("Lipschitz bounds must be finite and non-negative")
    if curv is not None and (not np.all(np.isfinite(curv)) or np.any(curv < 0)):
        raise ValueError("curvature bounds must be finite and non-negative")
    if not end > start:
        raise ValueError(f"empty window [{start}, {end}]")
    s = max(int(initial_samples), 2)
    per = max(1, int(grid_budget) // s)
    if n_items <= per:
        return _certified_block(func, lip, curv, start, end, s, tolerance, threshold, require, max_rounds,
                                max_intervals, chunk, np.inf)
    low = None if floor is None else np.broadcast_to(np.asarray(floor, dtype=float).ravel(), lip.shape)
    order = np.arange(n_items, dtype=np.intp) if low is None else np.argsort(low, kind="stable").astype(np.intp)
    item_min = np.full(n_items, np.inf)
    item_lower = np.full(n_items, np.inf) if low is None else low.copy()
    lower, best, best_item, best_time, evaluations, exhausted = np.inf, np.inf, -1, float(start), 0, False
    for lo in range(0, n_items, per):
        block = order[lo:lo + per]
        if low is not None:
            target = best - tolerance if threshold is None else min(best - tolerance, threshold)
            if require is not None and best >= require:
                target = max(target, require)
            if float(low[block[0]]) >= target:
                # every item left is proven at its floor: none can be the minimum within tolerance
                lower = min(lower, float(low[block[0]]))
                break

        def sub(items: NDArray[np.intp], t: NDArray[np.float64], block: NDArray[np.intp] = block
                ) -> NDArray[np.float64]:
            return func(block[items], t)

        part = _certified_block(sub, lip[block], None if curv is None else curv[block], start, end, s, tolerance,
                                threshold, require, max_rounds, max_intervals, chunk, best)
        item_min[block] = part.item_minimum
        item_lower[block] = part.item_lower_bound
        lower = min(lower, part.lower_bound)
        evaluations += part.evaluations
        exhausted = exhausted or part.exhausted
        if part.value < best:
            best, best_item, best_time = part.value, int(block[part.item]), part.time
    return CertifiedMinimum(float(lower), float(best), best_item, best_time, item_min, int(evaluations), item_lower,
                            exhausted)


def _certified_block(
    func: Signal, lip: NDArray[np.float64], curv: NDArray[np.float64] | None, start: float, end: float, s: int,
    tolerance: float, threshold: float | None, require: float | None, max_rounds: int, max_intervals: int,
    chunk: int, outside_best: float,
) -> CertifiedMinimum:
    """:func:`certified_minimum` of one block of items; ``outside_best`` is the smallest sample of
    other items (``inf`` when none), which lowers the refinement target like a sample of its own."""
    n_items = lip.size
    grid = np.linspace(start, end, s)

    # Initial grid, evaluated in chunks of items to bound memory.
    values = np.empty((n_items, s))
    per = max(1, chunk // s)
    for lo in range(0, n_items, per):
        hi = min(n_items, lo + per)
        items = np.repeat(np.arange(lo, hi, dtype=np.intp), s)
        values[lo:hi] = func(items, np.tile(grid, hi - lo)).reshape(hi - lo, s)
    evaluations = n_items * s
    item_min = values.min(axis=1)
    best_item = int(np.argmin(item_min))
    best_k = int(np.argmin(values[best_item]))
    best_value = float(values[best_item, best_k])
    best_time = float(grid[best_k])

    # Intervals: (item, a, b, fa, fb).
    it = np.repeat(np.arange(n_items, dtype=np.intp), s - 1)
    a = np.tile(grid[:-1], n_items)
    b = np.tile(grid[1:], n_items)
    fa = values[:, :-1].ravel()
    fb = values[:, 1:].ravel()
    del values
    proven = np.inf  # lower bound over intervals dropped from refinement
    item_lower = np.full(n_items, np.inf)
    exhausted = False
    for _ in range(max_rounds + 1):
        h = b - a
        bound = 0.5 * (fa + fb) - lip[it] * 0.5 * h
        if curv is not None:
            bound = np.maximum(bound, np.minimum(fa, fb) - curv[it] * (h * h / 8.0))
        best_known = min(best_value, outside_best)
        target = best_known - tolerance if threshold is None else min(best_known - tolerance, threshold)
        if require is not None and best_known >= require:
            target = max(target, require)
        live = bound < target
        if np.any(~live):
            proven = min(proven, float(bound[~live].min()))
            np.minimum.at(item_lower, it[~live], bound[~live])
        if not np.any(live) or _ == max_rounds or 2 * int(np.count_nonzero(live)) > max_intervals:
            if np.any(live):
                proven = min(proven, float(bound[live].min()))
                np.minimum.at(item_lower, it[live], bound[live])
                exhausted = True
            break
        it, a, b, fa, fb = it[live], a[live], b[live], fa[live], fb[live]
        mid = 0.5 * (a + b)
        fm = np.concatenate([func(it[c:c + chunk], mid[c:c + chunk]) for c in range(0, it.size, chunk)])
        evaluations += it.size
        np.minimum.at(item_min, it, fm)
        k = int(np.argmin(fm))
        if fm[k] < best_value:
            best_value, best_time, best_item = float(fm[k]), float(mid[k]), int(it[k])
        it = np.concatenate([it, it])
        a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
        fa, fb = np.concatenate([fa, fm]), np.concatenate([fm, fb])
    lower = min(proven, best_value)
    item_lower = np.minimum(item_lower, item_min)
    return CertifiedMinimum(
        float(lower), best_value, best_item, best_time, item_min, int(evaluations), item_lower, exhausted
    )


def overlapping_pairs(lo: ArrayLike, hi: ArrayLike, margin: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """All pairs ``i < j`` whose boxes ``[lo, hi]`` (N, 3), each grown by ``margin / 2`` (3,) on
    every side, overlap: the pairs that might come within ``margin`` of each other on every axis.
    Lexicographic order (by ``i``, then ``j``).

    Boxes are scaled by ``1 / margin`` so the test becomes unit-margin. Up to
    ``BRUTE_FORCE_MAX_DRONES`` boxes every pair is tested; beyond, a KD-tree on box centres with
    radius ``1 + 2 * max half-diagonal`` finds the candidates when the boxes are small against the
    layout, and a sort-and-sweep along the widest axis otherwise (a few large swept boxes would
    make that radius cover everything): O(N log N + pairs overlapping on that axis), never N^2.
    The exact box test then filters.
    """
    lo_a = np.asarray(lo, dtype=float)
    hi_a = np.asarray(hi, dtype=float)
    m = np.asarray(margin, dtype=float)
    n = lo_a.shape[0]
    if n < 2:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    lo_s, hi_s = lo_a / m, hi_a / m
    centre = 0.5 * (lo_s + hi_s)
    half = 0.5 * (hi_s - lo_s)
    reach = 1.0 + 2.0 * float(np.max(half))
    spread = np.ptp(centre, axis=0)
    if n <= BRUTE_FORCE_MAX_DRONES:
        i, j = np.triu_indices(n, k=1)
    elif reach * 4 > float(np.max(spread)):
        i, j = _sweep_pairs(lo_s, hi_s, int(np.argmax(spread)))
    else:
        pairs = pairs_within(centre, reach * np.sqrt(3.0), method="tree")
        i, j = pairs[:, 0], pairs[:, 1]
    gap = np.abs(centre[i] - centre[j]) - half[i] - half[j]
    keep = np.all(gap < 1.0, axis=1)
    return i[keep].astype(np.intp), j[keep].astype(np.intp)


def _sweep_pairs(
    lo: NDArray[np.float64], hi: NDArray[np.float64], axis: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pairs ``i < j`` (lexicographic) whose unit-margin intervals overlap on ``axis``
    (``lo_j < hi_i + 1`` and ``lo_i < hi_j + 1``): sort by the lower ends, and for each box take the
    boxes sorted after it that start before its upper end plus the margin."""
    order = np.argsort(lo[:, axis], kind="stable")
    lo_k, hi_k = lo[order, axis], hi[order, axis]
    n = order.size
    end = np.searchsorted(lo_k, hi_k + 1.0, side="left")
    first = np.arange(1, n + 1)
    count = np.maximum(end - first, 0)
    total = int(count.sum())
    p = np.repeat(np.arange(n), count)
    q = np.repeat(first - np.cumsum(count) + count, count) + np.arange(total)
    a, b = order[p], order[q]
    i, j = np.minimum(a, b), np.maximum(a, b)
    sort = np.lexsort((j, i))
    return i[sort].astype(np.intp), j[sort].astype(np.intp)
