"""Piecewise degree-7 polynomial fits of a choreography, shared by the trajectory exporters.

Each piece is the unique degree-7 polynomial that matches the choreography's derivatives 0..3 at
both ends (Hermite interpolation). Adjacent pieces therefore agree in position, velocity,
acceleration and jerk at every break (C3) by construction. Piece breaks are chosen adaptively per
drone: the initial breaks (segment boundaries, ...) are kept, and every piece whose densely sampled
position error exceeds the tolerance is split into equal parts until all pieces pass.

Pieces are stored as monomial coefficients in normalized time ``tau = (t - t0) / h`` on
``[0, 1]``, shape (P, 3, 8), lowest power first; exporters convert them to their own format.
Time is absolute show time in seconds; positions are metres.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.types import FloatArray, IntArray, drone_name

DEGREE = 7
N_COEFFS = DEGREE + 1
MS_GRID = 1e-3
"""Keyframe time resolution of the Bezier formats (Skybrush, the Crazyflie's compressed trajectories), s."""
MILLIMETRE = 1e-3
"""Coordinate grid of the Bezier formats' encoders (whole millimetres), m."""


class ChoreographyLike(Protocol):
    """What the exporters need from a choreography (see swarmchoreo.choreography.Choreography)."""

    n_drones: int
    start: float
    end: float
    segments: Sequence[Any]
    name: str

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray: ...

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray: ...


def _hermite_inverse(order: int) -> FloatArray:
    """(2r, 2r) matrix mapping the tau-derivatives 0..r-1 at tau = 0, then at tau = 1, to the monomial
    coefficients ``a_0..a_{2r-1}`` of the degree ``2r - 1`` polynomial in tau."""
    size = 2 * order
    m = np.zeros((size, size))
    for k in range(order):
        m[k, k] = math.factorial(k)
        for j in range(k, size):
            m[order + k, j] = math.factorial(j) / math.factorial(j - k)
    return np.asarray(np.linalg.inv(m))


_HERMITE_INV = {order: _hermite_inverse(order) for order in (2, 4)}


def hermite_coefficients(d0: FloatArray, d1: FloatArray, h: FloatArray) -> FloatArray:
    """Tau-monomial coefficients (K, 3, 2r) of the degree ``2r - 1`` pieces with time derivatives
    0..r-1 ``d0`` (K, r, 3) at the start and ``d1`` (K, r, 3) at the end of pieces lasting ``h`` (K,)
    seconds (r = 4: degree 7, C3 joins; r = 2: cubic, C1 joins)."""
    order = d0.shape[1]
    scale = h[:, None] ** np.arange(order)[None, :]  # (K, r): d^k/dtau^k = h^k d^k/dt^k
    rhs = np.concatenate([d0 * scale[:, :, None], d1 * scale[:, :, None]], axis=1)  # (K, 2r, 3)
    coeffs = np.einsum("jr,krd->kdj", _HERMITE_INV[order], rhs)
    # Round-off dust (e.g. 1e-17 on an exactly linear motion) carries no information: drop it.
    coeffs[np.abs(coeffs) < 1e-13] = 0.0
    return np.asarray(coeffs)


def quadratic_coefficients(d0: FloatArray, d1: FloatArray, h: FloatArray) -> FloatArray:
    """Tau-monomial coefficients (K, 3, 3) of quadratic pieces through the positions ``d0[:, 0]`` and
    ``d1[:, 0]`` whose middle Bezier point is the mean of the two end tangents' points
    ``p0 + v0 h / 2`` and ``p1 - v1 h / 2`` (``d0``, ``d1`` (K, 2, 3): position, velocity). Joins
    are C0; the velocity mismatch at a join shrinks as ``h^2``."""
    p0, v0 = d0[:, 0], d0[:, 1]
    p1, v1 = d1[:, 0], d1[:, 1]
    hh = h[:, None]
    b1 = 0.5 * ((p0 + 0.5 * hh * v0) + (p1 - 0.5 * hh * v1))
    coeffs = np.stack([p0, 2.0 * (b1 - p0), p0 - 2.0 * b1 + p1], axis=-1)  # (K, 3, 3)
    return np.asarray(coeffs)


def quantize_bezier(coeffs: FloatArray, quantum: float) -> FloatArray:
    """Tau-monomial pieces (K, 3, n + 1) whose Bezier control points are those of ``coeffs`` rounded
    to the nearest multiple of ``quantum`` (m): what a format that stores control points on that
    grid flies. The end points of adjacent pieces round alike, so joins stay C0."""
    ctrl = tau_to_bezier(coeffs)  # (K, n + 1, 3)
    return bezier_to_tau(np.round(ctrl / quantum) * quantum)


def eval_tau_poly(coeffs: FloatArray, tau: FloatArray, derivative: int = 0) -> FloatArray:
    """Evaluate tau-monomial pieces ``coeffs`` (K, 3, 8) at paired ``tau`` (K,); returns the
    ``derivative``-th tau-derivative, (K, 3)."""
    c = coeffs
    for _ in range(derivative):
        c = c[..., 1:] * np.arange(1, c.shape[-1])
    out = np.zeros(c.shape[:2])
    for j in range(c.shape[-1] - 1, -1, -1):
        out = out * tau[:, None] + c[..., j]
    return out


@dataclass(frozen=True)
class DroneFit:
    """Pieces of one drone: ``breaks`` (P + 1,) absolute times (s), ``coeffs`` (P, 3, 8) tau-monomial
    coefficients (m), ``errors`` (P,) maximum sampled position error per piece (m)."""

    breaks: FloatArray
    coeffs: FloatArray
    errors: FloatArray

    @property
    def n_pieces(self) -> int:
        return int(self.coeffs.shape[0])

    @property
    def max_error(self) -> float:
        return float(self.errors.max()) if self.errors.size else 0.0

    @property
    def durations(self) -> FloatArray:
        return np.asarray(np.diff(self.breaks))


def _clamp(choreo: ChoreographyLike, t: FloatArray) -> FloatArray:
    return np.clip(t, float(choreo.start), float(choreo.end))


def endpoint_derivatives(choreo: ChoreographyLike, t: FloatArray, drones: IntArray, order: int = 4) -> FloatArray:
    """Derivatives 0..order-1 of drone ``drones[k]`` at time ``t[k]`` (clamped to the show), (K, order, 3)."""
    tc = _clamp(choreo, t)
    return np.stack(
        [np.asarray(choreo.sample(tc, drones, derivative=k), dtype=float) for k in range(order)], axis=1
    )


BLOCK_SAMPLES = 2**20
"""Most samples :func:`piece_errors` evaluates at once (about 200 MB of temporaries)."""


def piece_errors(
    choreo: ChoreographyLike,
    drones: IntArray,
    t0: FloatArray,
    t1: FloatArray,
    coeffs: FloatArray,
    *,
    sample_step: float,
    min_samples: int = 33,
) -> FloatArray:
    """Maximum position error (m) of each piece against ``choreo``, (K,).

    Piece k is sampled at ``c_k = max(ceil(h_k / sample_step) + 1, min_samples)`` equally spaced
    times including both ends. Pieces with the same sample count share one tau grid, so the
    polynomials are evaluated as one batched matrix product per count; the choreography is
    sampled once for all pieces of a block: pieces are taken in blocks of at most
    ``BLOCK_SAMPLES`` samples, so memory stays bounded however long the show (a 24 h show of 25
    drones sampled at once held about 24 GB)."""
    if drones.size == 0:
        return np.zeros(0)
    counts = np.maximum(np.ceil((t1 - t0) / sample_step - 1e-9).astype(np.intp) + 1, min_samples)
    ends = np.cumsum(counts)
    err = np.empty(drones.size)
    lo = 0
    while lo < drones.size:
        hi = max(int(np.searchsorted(ends, (ends[lo - 1] if lo else 0) + BLOCK_SAMPLES, side="right")), lo + 1)
        err[lo:hi] = _block_errors(choreo, drones[lo:hi], t0[lo:hi], t1[lo:hi], coeffs[lo:hi], counts[lo:hi])
        lo = hi
    return err


def _block_errors(
    choreo: ChoreographyLike, drones: IntArray, t0: FloatArray, t1: FloatArray, coeffs: FloatArray, counts: IntArray
) -> FloatArray:
    """:func:`piece_errors` of one block of pieces, ``counts`` samples each."""
    k_pieces = drones.size
    h = t1 - t0
    order = np.argsort(counts, kind="stable")
    sorted_counts = counts[order]
    uniq, first = np.unique(sorted_counts, return_index=True)
    bounds = [*first.tolist(), k_pieces]
    times: list[FloatArray] = []
    who: list[IntArray] = []
    grids: list[FloatArray] = []
    for g, c in enumerate(uniq.tolist()):
        ks = order[bounds[g]:bounds[g + 1]]
        tau = np.linspace(0.0, 1.0, c)
        grids.append(tau)
        times.append((t0[ks, None] + tau[None, :] * h[ks, None]).ravel())
        who.append(np.repeat(drones[ks], c))
    ref_all = np.asarray(
        choreo.sample(_clamp(choreo, np.concatenate(times)), np.concatenate(who), derivative=0), dtype=float
    )
    err = np.empty(k_pieces)
    offset = 0
    for g, c in enumerate(uniq.tolist()):
        ks = order[bounds[g]:bounds[g + 1]]
        powers = grids[g][:, None] ** np.arange(coeffs.shape[-1])  # (c, J)
        got = np.matmul(coeffs[ks], powers.T)  # (G, 3, c)
        ref = ref_all[offset:offset + ks.size * c].reshape(ks.size, c, 3)
        offset += ks.size * c
        diff = got.transpose(0, 2, 1) - ref
        err[ks] = np.sqrt(np.max(np.sum(diff * diff, axis=-1), axis=1))
    return err


def _snap(t: FloatArray, grid: float | None, origin: float) -> FloatArray:
    if grid is None:
        return t
    # Round half up (not half to even): times at least one grid step apart stay strictly increasing.
    return np.asarray(origin + np.floor((t - origin) / grid + 0.5) * grid)


def initial_breaks(choreo: ChoreographyLike, *, grid: float | None = None) -> FloatArray:
    """Show start, segment boundaries and show end (snapped to ``grid`` seconds from the start), sorted."""
    start, end = float(choreo.start), float(choreo.end)
    times = [start, end]
    for seg in choreo.segments:
        times.extend([float(seg.start), float(seg.end)])
    t = np.asarray(times, dtype=float)
    t = t[(t >= start) & (t <= end)]
    t = _snap(t, grid, start)
    t = np.unique(t)
    # Snapping can create near-duplicates that differ by round-off only.
    keep = np.concatenate([[True], np.diff(t) > (1e-9 if grid is None else grid / 2)])
    return np.asarray(t[keep])


def _uniform_cuts(a: FloatArray, b: FloatArray, m: IntArray, grid: float | None, origin: float) -> tuple[
    IntArray, FloatArray, FloatArray
]:
    """Split each interval ``[a_k, b_k]`` into ``m_k`` equal pieces (inner cuts snapped to ``grid``).

    Returns (owner task index, piece start, piece end) flat arrays, pieces in time order per task."""
    owner = np.repeat(np.arange(a.size), m)
    first = np.cumsum(m) - m
    j = np.arange(owner.size) - first[owner]
    h = (b - a)[owner] / m[owner]
    t0 = a[owner] + j * h
    t1 = a[owner] + (j + 1) * h
    inner0 = j > 0
    inner1 = j < m[owner] - 1
    t0 = np.where(inner0, _snap(t0, grid, origin), a[owner])
    t1 = np.where(inner1, _snap(t1, grid, origin), b[owner])
    return owner, t0, t1


def fit_pieces(
    choreo: ChoreographyLike,
    breaks: Sequence[FloatArray] | FloatArray,
    *,
    max_error: float,
    sample_step: float = 0.01,
    grid: float | None = None,
    accept_fraction: float = 0.98,
    max_rounds: int = 40,
    drone_names: Sequence[str] | None = None,
    degree: int = DEGREE,
    cache: dict[tuple[int, float, float], tuple[FloatArray, FloatArray, FloatArray, FloatArray]] | None = None,
    quantum: float | None = None,
) -> list[DroneFit]:
    """Hermite fit of every drone between the mandatory ``breaks`` (one array for all drones or one
    per drone; absolute times, including show start and end).

    Every interval between two mandatory breaks (a segment of the show, say) is cut into the
    smallest number ``m`` of equal pieces for which every piece's densely sampled position error
    (spacing <= ``sample_step`` s, >= 33 samples per piece) is <= ``accept_fraction * max_error``
    (the margin covers the error between samples). ``m`` is searched per drone and interval:
    guesses from the error's ``h^(degree + 1)`` scaling, then bisection between the largest failing
    and the smallest passing count. With ``grid`` (seconds) every cut lies on that grid counted
    from ``choreo.start``. ``degree`` is 7 (derivatives 0..3 matched at both ends, C3 joins), 3
    (derivatives 0..1, C1 joins) or 2 (:func:`quadratic_coefficients`, C0 joins). With ``quantum``
    (m) the pieces' Bezier control points are rounded to that grid (:func:`quantize_bezier`) before
    their errors are measured, so the bound holds for the rounded pieces. All drones are processed
    together: every round evaluates all open intervals of all drones in one batch of paired
    ``choreo.sample`` calls. ``cache`` (a dict, filled on return) reuses the pieces of intervals
    fitted by an earlier call with the same choreography and settings.
    """
    if degree not in (2, 3, 7):
        raise ExportError(f"piece degree must be 2, 3 or 7, got {degree}")
    order = max((degree + 1) // 2, 2)
    n = int(choreo.n_drones)
    if isinstance(breaks, np.ndarray) and breaks.ndim == 1:
        per_drone = [breaks] * n
    else:
        per_drone = [np.asarray(b, dtype=float) for b in breaks]
    if len(per_drone) != n:
        raise ExportError(f"need one break array per drone ({n}), got {len(per_drone)}")
    tol = float(max_error) * accept_fraction
    origin = float(choreo.start)
    min_piece = grid if grid is not None else 1e-3
    power = 1.0 / (degree + 1)

    drones = np.concatenate([np.full(b.size - 1, d, dtype=np.intp) for d, b in enumerate(per_drone)])
    a = np.concatenate([b[:-1] for b in per_drone])
    b = np.concatenate([b[1:] for b in per_drone])
    k_tasks = drones.size
    lo = np.zeros(k_tasks, dtype=np.intp)  # largest piece count known to fail
    hi = np.zeros(k_tasks, dtype=np.intp)  # smallest piece count known to pass (0: none yet)
    cand = np.ones(k_tasks, dtype=np.intp)
    max_m = np.maximum(np.floor((b - a) / min_piece).astype(np.intp), 1)
    best: dict[int, tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = {}
    keys = [(int(drones[k]), float(a[k]), float(b[k])) for k in range(k_tasks)]
    if cache is not None:
        for k, key in enumerate(keys):
            if key in cache:
                best[k] = cache[key]
                lo[k], hi[k] = 0, 1  # closed: nothing left to search

    for _ in range(max_rounds):
        open_ = np.flatnonzero((hi == 0) | (hi - lo > 1))
        if open_.size == 0:
            break
        m = cand[open_]
        owner, t0, t1 = _uniform_cuts(a[open_], b[open_], m, grid, origin)
        dr = drones[open_][owner]
        d0 = endpoint_derivatives(choreo, t0, dr, order)
        d1 = endpoint_derivatives(choreo, t1, dr, order)
        coeffs = quadratic_coefficients(d0, d1, t1 - t0) if degree == 2 else hermite_coefficients(d0, d1, t1 - t0)
        if quantum is not None:
            coeffs = quantize_bezier(coeffs, quantum)
        err = piece_errors(choreo, dr, t0, t1, coeffs, sample_step=sample_step)
        firsts = np.cumsum(m) - m
        task_err = np.maximum.reduceat(err, firsts)
        for i, k in enumerate(open_.tolist()):
            e = float(task_err[i])
            mk = int(m[i])
            ratio = e / tol if np.isfinite(e) else 1e6
            if e <= tol:
                hi[k] = mk
                sl = slice(int(firsts[i]), int(firsts[i]) + mk)
                best[int(k)] = (t0[sl], t1[sl], coeffs[sl], err[sl])
                guess = math.floor(mk * ratio**power)
            else:
                lo[k] = mk
                if mk >= max_m[k]:
                    who = drone_names[drones[k]] if drone_names is not None else drone_name(int(drones[k]), n)
                    raise ExportError(
                        f"{who}: cannot fit the motion on [{a[k]:.3f}, {b[k]:.3f}] s within "
                        f"{max_error * 1e3:.3g} mm (error {e * 1e3:.3g} mm with {mk} pieces) at the time "
                        "resolution of the format; the motion is too fast or not smooth there"
                    )
                guess = math.ceil(mk * ratio**power * 1.02)
            upper = int(hi[k]) if hi[k] else int(max_m[k]) + 1
            if hi[k] and hi[k] - lo[k] <= 1:
                continue
            if not lo[k] < guess < upper:
                guess = (int(lo[k]) + upper) // 2 if hi[k] else min(max(2 * int(lo[k]), int(lo[k]) + 1), int(max_m[k]))
            cand[k] = min(max(guess, int(lo[k]) + 1), int(max_m[k]))
    else:
        raise ExportError(f"piecewise fit did not converge within {max_rounds} refinement rounds")

    if cache is not None:
        for k, key in enumerate(keys):
            cache[key] = best[k]
    fits: list[DroneFit] = []
    for d in range(n):
        ks = np.flatnonzero(drones == d)
        ks = ks[np.argsort(a[ks], kind="stable")]
        t0s = np.concatenate([best[int(k)][0] for k in ks])
        t1s = np.concatenate([best[int(k)][1] for k in ks])
        fits.append(
            DroneFit(
                breaks=np.concatenate([t0s, t1s[-1:]]),
                coeffs=np.concatenate([best[int(k)][2] for k in ks]),
                errors=np.concatenate([best[int(k)][3] for k in ks]),
            )
        )
    return fits


def tau_to_local_time(coeffs: FloatArray, h: FloatArray) -> FloatArray:
    """Convert tau-monomial coefficients (P, 3, 8) of pieces lasting ``h`` (P,) s to monomial
    coefficients in local time ``s = t - t0`` in seconds (same shape): ``c_j = a_j / h^j``."""
    return np.asarray(coeffs / h[:, None, None] ** np.arange(coeffs.shape[-1]))


def tau_to_bezier(coeffs: FloatArray) -> FloatArray:
    """Bernstein (Bezier) control points (P, n + 1, 3) of tau-monomial pieces (P, 3, n + 1):
    ``b_i = sum_{j <= i} C(i, j) / C(n, j) a_j``."""
    deg = coeffs.shape[-1] - 1
    conv = np.zeros((deg + 1, deg + 1))
    for i in range(deg + 1):
        for j in range(i + 1):
            conv[i, j] = math.comb(i, j) / math.comb(deg, j)
    return np.asarray(np.einsum("ij,pdj->pid", conv, coeffs))


def bezier_to_tau(ctrl: FloatArray) -> FloatArray:
    """Tau-monomial coefficients (P, 3, n + 1) of Bezier pieces with control points (P, n + 1, 3):
    ``a_j = C(n, j) sum_{i <= j} (-1)^(j - i) C(j, i) b_i`` (the inverse of :func:`tau_to_bezier`)."""
    deg = ctrl.shape[1] - 1
    conv = np.zeros((deg + 1, deg + 1))
    for j in range(deg + 1):
        for i in range(j + 1):
            conv[j, i] = math.comb(deg, j) * math.comb(j, i) * (-1) ** (j - i)
    return np.asarray(np.einsum("ji,pid->pdj", conv, ctrl))


# -- shared by the exporters: uploads split where the swarm is slow, the millimetre grid -----------


def max_speed(choreo: ChoreographyLike, t: np.ndarray, chunk: int = 256) -> np.ndarray:
    """The fastest drone's planned speed at each time ``t`` (K,), m/s (evaluated ``chunk`` times at once)."""
    out = [np.linalg.norm(np.asarray(choreo.evaluate(t[i:i + chunk], derivative=1)), axis=-1).max(axis=1)
           for i in range(0, t.size, chunk)]
    return np.concatenate(out) if out else np.zeros(0)


def velocity_change(choreo: ChoreographyLike, a: float, b: float, chunk: int = 256) -> float:
    """max over drones and t in [a, b] (every 10 ms) of ``|v(t) - v(a)|`` (m/s)."""
    t = np.append(np.arange(a, b, 0.01), b)
    v0 = np.asarray(choreo.evaluate(np.array([a]), derivative=1))[0]
    return max(float(np.linalg.norm(np.asarray(choreo.evaluate(t[i:i + chunk], derivative=1)) - v0, axis=-1).max())
               for i in range(0, t.size, chunk))


def choose_part_bounds(choreo: ChoreographyLike, fits: Sequence[DroneFit], budget: int) -> list[float]:
    """Common upload boundaries (start, ..., end) so that no drone has more than ``budget`` pieces of
    ``fits`` (counting a piece cut by a boundary in both parts) in any part. Each boundary is where
    the fastest drone is slowest, searched on a 10 ms grid over the last three quarters of the
    window the budget allows (the latest time within 0.02 m/s of that minimum: fewer parts)."""
    start, end = float(choreo.start), float(choreo.end)
    breaks = [f.breaks[1:-1] for f in fits]
    bounds = [start]
    t_lo = start
    while True:
        t_max = end
        for br in breaks:
            after = br[br > t_lo + 1e-9]
            if after.size >= budget:
                t_max = min(t_max, float(after[budget - 1]))
        if t_max >= end:
            bounds.append(end)
            return bounds
        window_lo = t_lo + 0.25 * (t_max - t_lo)
        cands = np.unique(np.concatenate([start + 0.01 * np.arange(math.ceil((window_lo - start) / 0.01),
                                                                   math.floor((t_max - start) / 0.01) + 1),
                                          [t_max]]))
        cands = cands[(cands > t_lo + 1e-6) & (cands <= t_max)]
        speed = max_speed(choreo, cands)
        t_b = round(float(cands[np.flatnonzero(speed <= float(speed.min()) + 0.02)[-1]]), 9)
        bounds.append(t_b)
        t_lo = t_b


def pieces_per_part(fit: DroneFit, bounds: Sequence[float]) -> list[int]:
    mids = 0.5 * (fit.breaks[:-1] + fit.breaks[1:])
    return [int(np.count_nonzero((mids > a) & (mids < b))) for a, b in itertools.pairwise(bounds)]


def grid_values(mm: np.ndarray) -> np.ndarray:
    """Doubles for whole millimetres ``mm`` (int array), each nudged by at most a few ulps so that
    both ``int(x * 1000)`` (skybrush-server ``SegmentEncoder._scale_point``) and ``round(x * 1000)``
    (the Crazyflie encoder) give back ``mm``."""
    x = mm / 1000.0
    for _ in range(4):
        bad = np.trunc(x * 1000.0) != mm
        if not bad.any():
            return np.asarray(x)
        x = np.where(bad, np.nextafter(x, np.where(mm >= 0, np.inf, -np.inf)), x)
    raise ExportError("internal: cannot represent a millimetre coordinate exactly")  # pragma: no cover


def grid_breaks(choreo: ChoreographyLike, max_seconds: float) -> np.ndarray:
    """Initial keyframes: show start and end and segment boundaries on the 1 ms grid, every interval
    longer than ``max_seconds`` cut into equal parts (on the grid, none longer)."""
    breaks = initial_breaks(choreo, grid=MS_GRID)
    start = float(choreo.start)
    out = [breaks[:1]]
    for a, b in itertools.pairwise(breaks):
        m = max(math.ceil((b - a) / max_seconds - 1e-9), 1)
        inner = a + (b - a) * np.arange(1, m + 1) / m
        inner[:-1] = start + np.floor((inner[:-1] - start) / MS_GRID + 0.5) * MS_GRID
        inner[-1] = b
        out.append(inner)
    return np.asarray(np.unique(np.concatenate(out)))


LAND_CLEARANCE = 0.05
"""Land command target above each drone's final planned height, m (upstream examples: 0.03-0.06 m)."""


def landing(choreo: ChoreographyLike, home_end: np.ndarray) -> tuple[float, np.ndarray]:
    """(time the land command takes over, per-drone land heights): the earliest time after which
    every drone of the final landing segment stays within ``LAND_CLEARANCE`` of its final height
    (the show end if the show does not end with a landing); heights final + ``LAND_CLEARANCE``."""
    end = float(choreo.end)
    heights = home_end[:, 2] + LAND_CLEARANCE
    segs = list(getattr(choreo, "segments", ()))
    if not segs or getattr(segs[-1], "kind", None) != "landing":
        return end, heights
    lo = float(segs[-1].start)
    t = np.linspace(lo, end, max(round((end - lo) / 1e-3) + 1, 2))
    above = np.concatenate([np.any(np.asarray(choreo.evaluate(t[i:i + 256]))[:, :, 2] > heights[None, :], axis=1)
                            for i in range(0, t.size, 256)])
    idx = np.flatnonzero(above)
    land_at = float(t[min(int(idx[-1]) + 1, t.size - 1)]) if idx.size else lo
    return land_at, heights
