"""Iterative collision resolution (paper section III-C-2, eq. 11), backends ``scp`` and ``ipopt``.

The directed collision graph has an edge ``n -> m`` (``n > m``) when the current trajectories of n and m
violate the ellipsoid at some sample; drone n avoids. Drones are processed in decreasing order of
outbound edges; drone n's problem is

    min  sum_k e_k^T W e_k  (+ a tiny snap regularization)      e_k = p_n(t_k) - p_n^cand(t_k)
    s.t. boundary conditions (eliminated: only the interior control points are free),
         limits for all t (Bernstein hull, see :mod:`~swarmchoreo.planning.bounds`),
         ||E^-1 (p_n(t_k) - p_m(t_k))|| >= r_s  against every other drone's *current* trajectory,

at interior samples ``t_k = t_s + k T / K``, ``k = 1..K-1`` (the ends are fixed by the primitives),
with ``r_s = SAMPLE_MARGIN`` slightly above 1 so that the continuous-time check usually passes (lowered
to a pair's end separation when the primitives themselves hold the pair closer than that).

The cost uses the paper's K samples; the collision constraints live on a grid ``CHECK_FACTOR`` times finer
(activated lazily, only where a pair comes close), so that the continuous-time verification rarely needs
the paper's K doubling.

* ``scp``: the ellipsoid constraint is replaced by the tangent half-space at a point of the ellipsoid's
  surface (``y*^T E^-1 (p - p_m) >= r_s`` with unit ``y*``); the half-space lies outside the ellipsoid, so
  every QP-feasible iterate is collision-free at the samples. Outside the ellipsoid ``y*`` is the radial
  direction of the current iterate. For samples inside one or more ellipsoids, one smooth sequence of
  targets outside all of them is chosen jointly over time (:meth:`DroneSolver._targets`: Viterbi over a
  lattice of displacements, W-weighted move + smoothness + flight box), and the planes are taken at the
  targets' projections, so larger weights on x, y move the avoidance into z, and a head-on pass escapes
  sideways instead of asking for "ahead" at one sample and "behind" at the next. If those planes are
  still jointly infeasible, an exact-penalty phase (one slack on all collision rows) finds a collision-free
  iterate first. Iterates never get worse (the previous iterate stays feasible after relinearization);
  the loop stops when the cost stalls.
* ``ipopt``: the same problem with the exact nonconvex constraints (and exact norm limits on the hull
  points), in casadi/IPOPT, as the paper.
* ``auto``: scp, then ipopt for the drones scp could not fix.

A drone whose problem is infeasible is skipped and retried in the next pass; when a pass makes no
progress, the edges of stuck drones are flipped (their partner avoids instead). With ``raise_to`` (the
planner's repairs), a stuck drone is first solved again at a higher degree, which it keeps. Only pairs
that can matter get constraints: the neighbours within ``NEAR`` ellipsoid units of the current iterate;
after each solve the result is checked against all drones and any new violation is added.
"""

from __future__ import annotations

import hashlib
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarmchoreo.core.certify import overlapping_pairs
from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import basis_data, elevate_free, evaluation_matrix
from swarmchoreo.planning.bounds import LinearBounds
from swarmchoreo.planning.qp import solve_with_bounds

SAMPLE_MARGIN = 1.05
NEAR = 1.6
MAX_IPOPT_TRIES = 2
"""IPOPT solves per drone and resolution call (each costs 0.1-1 s; later passes rarely change the outcome)."""
IPOPT_MAX_ITER = 50
"""IPOPT iterations per solve. In the experiment-radii benchmark (cases 0-149), 12 of IPOPT's 27 avoidance
solves ran out at the former limit of 150 (over 2 s each at 25 drones) and 4 were infeasible, and the
resolution cleared each of those pairs another way (the partner avoids); at 50 such a stall costs a third
(bench/README.md)."""
MAX_FAILURES = 3
"""Failed solves after which a drone stops being the avoider in a resolution call."""
PENALTY_STALL = 4
"""Rounds without a new least slack after which the exact-penalty phase gives up. In the experiment-radii
benchmark, 314 of its 504 failures ran all 12 rounds, their slack wandering; of its 1229 successes, 23
had gone 4 rounds without a new least slack first (bench/README.md)."""
_REG = 1e-6


@dataclass
class SampleGrid:
    """Sample data for K partitions.

    The cost uses the paper's interior samples ``tau_k = k / K``, k = 1..K-1 (``cost_map`` (K-1, nf)).
    Collision constraints live on a finer grid of ``CHECK_FACTOR * K`` partitions (interior points only)
    and are activated lazily, only where a pair comes close; ``base_map``/``free_map`` map the boundary
    vector (10,) and the free points (nf,) to positions on that grid."""

    samples: int
    tau: FloatArray  # (F-1,) constraint grid
    base_map: FloatArray  # (F-1, 10)
    free_map: FloatArray  # (F-1, nf)
    cost_map: FloatArray  # (K-1, nf)


CHECK_FACTOR = 16


def sample_grid(degree: int, samples: int) -> SampleGrid:
    bd = basis_data(degree)
    fine = CHECK_FACTOR * samples
    tau = np.arange(1, fine) / fine
    ev = evaluation_matrix(degree, 0, tuple(tau.tolist()))
    tau_c = np.arange(1, samples) / samples
    ev_c = evaluation_matrix(degree, 0, tuple(tau_c.tolist()))
    return SampleGrid(samples, tau, ev @ bd.M, ev @ bd.Nz, ev_c @ bd.Nz)


@dataclass
class ResolveStats:
    iterations: int = 0
    drone_solves: int = 0
    qp_solves: int = 0
    ipopt_solves: int = 0
    skipped: int = 0
    scp_failed: set[int] = field(default_factory=set)
    seconds: float = 0.0
    raised: int = 0  # drones raised to ``raise_to`` where they got stuck


@dataclass
class ResolveProblem:
    """State of the resolution: boundary vectors, candidate and current free points."""

    d: FloatArray  # (N, 3, 10)
    z_cand: FloatArray  # (N, 3, nf)
    z: FloatArray  # (N, 3, nf) current
    duration: float
    limits: Limits
    radii: FloatArray  # (3,)
    weights: FloatArray  # (3,)
    degree: int

    def margins(self, n: Any, m: Any) -> FloatArray:
        """Target sampled separation of pairs (n, m): ``SAMPLE_MARGIN``, lowered to the pair's smaller
        separation at the two (fixed) ends when that is below it (tight formations stay feasible)."""
        inv = 1.0 / self.radii
        s0 = np.linalg.norm((self.d[n, :, 0] - self.d[m, :, 0]) * inv, axis=-1)
        s1 = np.linalg.norm((self.d[n, :, 5] - self.d[m, :, 5]) * inv, axis=-1)
        return np.asarray(np.clip(np.minimum(s0, s1), 1.0, SAMPLE_MARGIN))

    def raise_degree(self, degree: int) -> None:
        """The same curves (current and candidate) at ``degree`` (degree elevation: exact, every hull bound
        still holds), in place."""
        self.z = elevate_free(self.d, self.z, self.degree, degree)
        self.z_cand = elevate_free(self.d, self.z_cand, self.degree, degree)
        self.degree = degree

    def positions(self, grid: SampleGrid, drones: Any = slice(None)) -> FloatArray:
        """Sample positions (n, K-1, 3) of the current trajectories."""
        d = self.d[drones]
        z = self.z[drones]
        return np.asarray(np.einsum("kb,nab->nka", grid.base_map, d) + np.einsum("kf,naf->nka", grid.free_map, z))


SAMPLE_CHUNK = 16
"""Consecutive samples per box of the sampled-collision broad phase: per-chunk boxes of a long move stay
small, so only pairs that are close at the same time become candidates."""


def sample_collisions(
    pos: FloatArray, radii: FloatArray, threshold: float, prob: ResolveProblem | None = None
) -> tuple[FloatArray, FloatArray]:
    """Pairs (i > j) whose sampled separation drops below ``threshold`` (ellipsoid units) at some sample,
    or below the pair's target :meth:`ResolveProblem.margins` (times ``1 - 1e-6``) when ``prob`` is given.

    ``pos`` (N, K, 3). Broad phase: per chunk of :data:`SAMPLE_CHUNK` samples, the pairs whose boxes of
    those samples come within ``threshold`` radii (:func:`~swarmchoreo.core.certify.overlapping_pairs`,
    O(N log N + close pairs)); each candidate is measured on its chunk's samples only. Returns
    (pairs (E, 2) as (higher index, lower index), min sep (E,))."""
    n = pos.shape[0]
    if n < 2 or pos.shape[1] == 0:
        return np.zeros((0, 2), dtype=np.intp), np.zeros(0)
    inv = 1.0 / radii
    found_i, found_j, found_s = [], [], []
    for c0 in range(0, pos.shape[1], SAMPLE_CHUNK):
        seg = pos[:, c0 : c0 + SAMPLE_CHUNK]
        i, j = overlapping_pairs(seg.min(axis=1), seg.max(axis=1), radii * threshold)
        if i.size == 0:
            continue
        sep = np.empty(i.size)
        step = max(1, 2_000_000 // max(1, seg.shape[1]))
        for a in range(0, i.size, step):
            b = min(i.size, a + step)
            sep[a:b] = np.linalg.norm((seg[i[a:b]] - seg[j[a:b]]) * inv, axis=-1).min(axis=1)
        found_i.append(i)
        found_j.append(j)
        found_s.append(sep)
    if not found_i:
        return np.zeros((0, 2), dtype=np.intp), np.zeros(0)
    i, j, sep = np.concatenate(found_i), np.concatenate(found_j), np.concatenate(found_s)
    order = np.lexsort((j, i))  # per pair, the smallest separation over its chunks
    i, j, sep = i[order], j[order], sep[order]
    first = np.flatnonzero(np.r_[True, (np.diff(i) != 0) | (np.diff(j) != 0)])
    sep = np.minimum.reduceat(sep, first)
    i, j = i[first], j[first]
    bad = sep < threshold if prob is None else sep < prob.margins(i, j) * (1 - 1e-6)
    pairs = np.stack([np.maximum(i[bad], j[bad]), np.minimum(i[bad], j[bad])], axis=1)
    return pairs, sep[bad]


@dataclass
class SampleBoxes:
    """Boxes of each drone's sample positions ``pos`` (N, F, 3): per chunk of :data:`SAMPLE_CHUNK`
    consecutive samples (``lo``, ``hi``: (N, ceil(F / SAMPLE_CHUNK), 3)) and over all samples (``lo_all``,
    ``hi_all``: (N, 3)). Kept with the positions (:meth:`update` after a drone's samples change)."""

    lo: FloatArray
    hi: FloatArray
    lo_all: FloatArray
    hi_all: FloatArray

    @classmethod
    def of(cls, pos: FloatArray) -> SampleBoxes:
        starts = np.arange(0, pos.shape[1], SAMPLE_CHUNK)
        lo, hi = np.minimum.reduceat(pos, starts, axis=1), np.maximum.reduceat(pos, starts, axis=1)
        return cls(lo, hi, lo.min(axis=1), hi.max(axis=1))

    def update(self, n: int, pos_n: FloatArray) -> None:
        one = SampleBoxes.of(pos_n[None])
        self.lo[n], self.hi[n], self.lo_all[n], self.hi_all[n] = one.lo[0], one.hi[0], one.lo_all[0], one.hi_all[0]


def near_samples(
    pn: FloatArray, others: FloatArray, boxes: SampleBoxes, radius: float | FloatArray, radii: FloatArray,
    exclude: int = -1,
) -> NDArray[np.intp]:
    """(m, k) index pairs, in increasing (m, k) order, where a drone at sample positions ``pn`` (F, 3) comes
    within ``radius`` (ellipsoid units: a scalar, or one per drone (N,)) of drone m at sample k; ``others``
    (N, F, 3) with its ``boxes``; drone ``exclude`` is left out. Only the drones whose boxes come that close,
    and of them the chunks of samples whose boxes do, are measured (exact: a pair farther apart than that on
    one axis is farther apart in the norm), so the cost is that of the close drones at the times they are close."""
    n_all = others.shape[0]
    rad = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=float), (n_all,)))
    reach = float(rad.max()) * radii
    mine = SampleBoxes.of(pn[None])
    return _close_samples(np.ascontiguousarray(pn), others, boxes.lo, boxes.hi, boxes.lo_all, boxes.hi_all,
                          mine.lo[0], mine.hi[0], mine.lo_all[0], mine.hi_all[0], reach, rad, 1.0 / radii, exclude,
                          SAMPLE_CHUNK)


@njit(cache=True)
def _close_samples(
    pn: FloatArray, others: FloatArray, lo: FloatArray, hi: FloatArray, lo_all: FloatArray, hi_all: FloatArray,
    my_lo: FloatArray, my_hi: FloatArray, my_lo_all: FloatArray, my_hi_all: FloatArray, reach: FloatArray,
    rad: FloatArray, inv: FloatArray, exclude: int, chunk: int,
) -> NDArray[np.intp]:
    """The loop of :func:`near_samples`: drones, then chunks of ``chunk`` samples, then samples, in increasing
    order; run twice, to count and then to fill."""
    n_all, f = others.shape[0], pn.shape[0]
    out = np.empty((0, 2), dtype=np.intp)
    count = 0
    for fill in (False, True):
        if fill:
            out = np.empty((count, 2), dtype=np.intp)
        count = 0
        for m in range(n_all):
            if m == exclude:
                continue
            near = True
            for a in range(3):
                if lo_all[m, a] > my_hi_all[a] + reach[a] or hi_all[m, a] < my_lo_all[a] - reach[a]:
                    near = False
            if not near:
                continue
            for c in range(lo.shape[1]):
                hit = True
                for a in range(3):
                    if lo[m, c, a] > my_hi[c, a] + reach[a] or hi[m, c, a] < my_lo[c, a] - reach[a]:
                        hit = False
                if not hit:
                    continue
                for k in range(c * chunk, min((c + 1) * chunk, f)):
                    d0 = (pn[k, 0] - others[m, k, 0]) * inv[0]
                    d1 = (pn[k, 1] - others[m, k, 1]) * inv[1]
                    d2 = (pn[k, 2] - others[m, k, 2]) * inv[2]
                    if np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) < rad[m]:
                        if fill:
                            out[count, 0] = m
                            out[count, 1] = k
                        count += 1
    return out


def _union(*sets: NDArray[np.intp]) -> NDArray[np.intp]:
    """The distinct (m, k) rows of the (C, 2) integer index arrays ``sets``, in increasing (m, k) order (as
    ``np.unique(..., axis=0)``, which sorts rows as records and costs several times more)."""
    both = np.concatenate(sets)
    if both.shape[0] == 0:
        return both.reshape(0, 2)
    span = int(both[:, 1].max()) + 1
    code = np.unique(both[:, 0].astype(np.int64) * span + both[:, 1])
    return np.stack([code // span, code % span], axis=1).astype(both.dtype)


_DEFAULT_BIAS = np.array([0.31, 0.17, 0.93])
_STEPS = np.array([-2.4, -1.6, -0.8, 0.0, 0.8, 1.6, 2.4])
_LATTICE = np.stack(np.meshgrid(_STEPS, _STEPS, _STEPS, indexing="ij"), axis=-1).reshape(-1, 3)
"""Candidate target displacements in ellipsoid-scaled units (343 points)."""
_M = _STEPS.size


def move_sq(lat: FloatArray, w: FloatArray) -> FloatArray:
    """W-weighted squared length of each lattice displacement (L,)."""
    return np.asarray(np.einsum("la,a->l", lat**2, w))


@njit(cache=True)
def _min_plus_first_axis(c: FloatArray, t: FloatArray, out: FloatArray, back: NDArray[np.int8]) -> None:
    """``out[a, b, q] = min_p c[p, a, b] + t[p, q]`` and its ``back[a, b, q] = argmin_p`` (smallest p of a
    tie, as ``np.argmin``), for (m, m, m) ``c`` and (m, m) ``t``: the reduced axis leaves, the new one comes
    last, so three calls reduce the three axes in turn and restore their order. m is the lattice's
    :data:`_M` (a compile-time constant: the loops unroll)."""
    m = _M
    for a in range(m):
        for b in range(m):
            for q in range(m):
                best = c[0, a, b] + t[0, q]
                arg = 0
                for p in range(1, m):
                    v = c[p, a, b] + t[p, q]
                    if v < best:
                        best = v
                        arg = p
                out[a, b, q] = best
                back[a, b, q] = arg


@njit(cache=True)
def _node_costs(
    y: FloatArray, marg: FloatArray, row_slot: NDArray[np.intp], pos: FloatArray, lower: FloatArray,
    upper: FloatArray, radii: FloatArray, inv: FloatArray, move: FloatArray, big: float, steps: FloatArray,
) -> FloatArray:
    """Viterbi node costs (S, L) of :meth:`DroneSolver._targets`: ``move + big * shortfall`` per run sample
    and lattice point. Row r (a sample inside the ellipsoid of one other drone: scaled offset ``y[r]``,
    margin ``marg[r]``, at run sample ``row_slot[r]``) falls short by ``max(marg - ||y + g||, 0)`` at
    lattice point g; only the points within the margin of ``-y`` on every axis can (with the lattice step
    0.8 and margins <= SAMPLE_MARGIN, at most 3 steps per axis: 27 of the 343). A target outside the
    flight box falls short by its distance to the box per axis (scaled), at run sample s at ``pos[s]`` (m).
    ``steps``: the lattice's per-axis steps (:data:`_STEPS`). Sums in the order of the bincount it replaced."""
    m = steps.shape[0]
    s0 = steps[0]
    step = steps[1] - steps[0]
    n_s = pos.shape[0]
    short = np.zeros((n_s, m * m * m))
    for r in range(y.shape[0]):
        f0 = int(np.ceil((-y[r, 0] - marg[r] - s0) / step - 1e-9))
        f1 = int(np.ceil((-y[r, 1] - marg[r] - s0) / step - 1e-9))
        f2 = int(np.ceil((-y[r, 2] - marg[r] - s0) / step - 1e-9))
        for i0 in range(f0, f0 + 3):
            for i1 in range(f1, f1 + 3):
                for i2 in range(f2, f2 + 3):
                    if i0 < 0 or i0 >= m or i1 < 0 or i1 >= m or i2 < 0 or i2 >= m:
                        continue
                    d0 = y[r, 0] + steps[i0]
                    d1 = y[r, 1] + steps[i1]
                    d2 = y[r, 2] + steps[i2]
                    gap = max(marg[r] - np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 0.0)
                    short[row_slot[r], (i0 * m + i1) * m + i2] += gap
    box = np.empty((3, m))
    node = np.empty((n_s, m * m * m))
    for s in range(n_s):
        for a in range(3):
            for j in range(m):
                q = pos[s, a] + steps[j] * radii[a]
                box[a, j] = (max(lower[a] - q, 0.0) + max(q - upper[a], 0.0)) * inv[a]
        for p0 in range(m):
            for p1 in range(m):
                for p2 in range(m):
                    flat = (p0 * m + p1) * m + p2
                    node[s, flat] = move[flat] + big * (short[s, flat] + ((box[0, p0] + box[1, p1]) + box[2, p2]))
    return node


@njit(cache=True)
def _viterbi(
    inside: NDArray[np.bool_], slot: NDArray[np.intp], node: FloatArray, to_zero: FloatArray, t_axis: FloatArray
) -> NDArray[np.intp]:
    """Per run of ``inside`` samples, the lattice points (index per sample, -1 outside every run) of least
    total cost: ``to_zero`` into the run's first point and out of its last, ``node[slot[k]]`` at each
    sample k, and between consecutive samples the separable transition cost ``sum_a t_axis[a, p_a, q_a]``
    of the lattice's per-axis steps (m = 7 each, L = m^3 points in row-major (axis 0, 1, 2) order).

    The min-plus product with the full (L, L) transition matrix is done one axis at a time (exact,
    3 m^4 instead of m^6 per sample). Ties go to the smallest index, as ``np.argmin``."""
    f = inside.shape[0]
    m = _M
    choice = np.full(f, -1, dtype=np.intp)
    k = 0
    while k < f:
        if not inside[k]:
            k += 1
            continue
        a = k
        while k < f and inside[k]:
            k += 1
        b = k  # run [a, b)
        n_steps = b - a - 1
        # back[s, 0][x1, x2, q0], back[s, 1][x2, q0, q1], back[s, 2][q0, q1, q2]: the minimizing step of
        # each axis for step s (into sample a + s + 1)
        back = np.empty((max(n_steps, 1), 3, m, m, m), dtype=np.int8)
        cost = to_zero + node[slot[a]]
        c0 = np.empty((m, m, m))
        c1 = np.empty((m, m, m))
        c2 = np.empty((m, m, m))
        for s in range(n_steps):
            _min_plus_first_axis(cost.reshape((m, m, m)), t_axis[0], c0, back[s, 0])
            _min_plus_first_axis(c0, t_axis[1], c1, back[s, 1])
            _min_plus_first_axis(c1, t_axis[2], c2, back[s, 2])
            cost = c2.reshape(m * m * m) + node[slot[a + s + 1]]
        cost = cost + to_zero
        idx = int(np.argmin(cost))
        for i in range(b - 1, a - 1, -1):
            choice[i] = idx
            if i == a:
                break
            s = i - a - 1
            q0, q1, q2 = idx // (m * m), (idx // m) % m, idx % m
            p2 = back[s, 2, q0, q1, q2]
            p1 = back[s, 1, p2, q0, q1]
            p0 = back[s, 0, p1, p2, q0]
            idx = (p0 * m + p1) * m + p2
    return choice


class DroneSolver:
    """Builds and solves drone n's avoidance problem against fixed trajectories of the others."""

    def __init__(self, prob: ResolveProblem, grid: SampleGrid, backend: str) -> None:
        self.prob = prob
        self.grid = grid
        self.backend = backend
        nf = basis_data(prob.degree).n_free
        self.nf = nf
        bz = grid.cost_map
        w = prob.weights
        btb = bz.T @ bz
        hz = basis_data(prob.degree).Hz
        reg = _REG * np.trace(btb) / np.trace(hz)
        self.hess = 2.0 * np.kron(np.diag(w), btb) + 2.0 * reg * float(np.min(w)) * np.kron(np.eye(3), hz)
        self.inv = 1.0 / prob.radii
        self.cost_scale = w * prob.radii**2
        self._box = SampleBoxes.of(np.zeros((0, 1, 3)))
        self._self = -1  # the drone being solved: never its own obstacle
        self._margin = np.zeros(0)
        self._viol = np.zeros(0)
        self.last_iterate: tuple[int, FloatArray] | None = None  # last exact-penalty iterate (least violation)
        # The lattice's costs for _targets: W-weighted move (with a tiny bias that breaks ties), the moves
        # from / to the zero displacement, and the separable per-axis transition costs 2 w_a (s_p - s_q)^2.
        w = self.cost_scale
        bias = _DEFAULT_BIAS / np.linalg.norm(_DEFAULT_BIAS)
        self._move = move_sq(_LATTICE, w) - 1e-3 * float(np.max(w)) * (_LATTICE @ bias)
        self._to_zero = 2.0 * move_sq(_LATTICE, w)
        self._t_axis = np.stack([2.0 * w[a] * (_STEPS[:, None] - _STEPS[None, :]) ** 2 for a in range(3)])
        self._last_targets: tuple[bytes, FloatArray] | None = None  # (drone n's samples, their targets)
        self._memo: dict[bytes, tuple[FloatArray | None, tuple[int, FloatArray] | None]] = {}

    def cost(self, x: FloatArray, xc: FloatArray) -> float:
        dx = x - xc
        return float(0.5 * dx @ self.hess @ dx)

    def _rows(
        self, n: int, x: FloatArray, pairs: NDArray[np.intp], others: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Half-space rows for the constraint set ``pairs`` = (m_index_into_others, k) (C, 2)."""
        nf = self.nf
        base = self.grid.base_map @ self.prob.d[n].T  # (K-1, 3)
        z = x.reshape(3, nf)
        pn = base + self.grid.free_map @ z.T  # (K-1, 3)
        m_idx, k_idx = pairs[:, 0], pairs[:, 1]
        pm = others[m_idx, k_idx]  # (C, 3)
        y = (pn[k_idx] - pm) * self.inv
        ystar = y / np.maximum(np.linalg.norm(y, axis=1), 1e-300)[:, None]
        inside = np.linalg.norm(y, axis=1) < self._margin[m_idx]
        if np.any(inside):
            g = self._targets(pn, others)  # (F-1, 3) scaled target displacement per sample
            yt = y[inside] + g[k_idx[inside]]
            ystar[inside] = yt / np.maximum(np.linalg.norm(yt, axis=1), 1e-300)[:, None]
        coef = ystar * self.inv  # (C, 3): row . p_n >= r_s + coef . p_m
        fm = self.grid.free_map[k_idx]  # (C, nf)
        g = np.concatenate([coef[:, a : a + 1] * fm for a in range(3)], axis=1)
        lo = self._margin[m_idx] + np.einsum("ca,ca->c", coef, pm - base[k_idx])
        return g, lo, np.full(lo.shape, np.inf)

    def _targets(self, pn: FloatArray, others: FloatArray) -> FloatArray:
        """Target displacements (F-1, 3), in ellipsoid-scaled units, that take drone n out of every other drone
        at each constraint sample, chosen jointly over time (Viterbi over a lattice of displacements).

        Tangent planes picked pair by pair can contradict each other (escape left of one drone, right of its
        neighbour) or jump between samples ("ahead" then "behind"). Here, per run of samples where n is inside
        some ellipsoid, one smooth sequence of targets ``q_k = p_n(t_k) + E g_k`` outside all of them is
        chosen, minimizing the W-weighted move plus a smoothness term, with ``g = 0`` just before and after
        the run; the tangent planes are then taken at the projections of ``q_k``, so at every sample the
        target satisfies all of them together. Within one solve (the others fixed) the answer for the last
        iterate is kept: its rows are built again when more constraint samples are activated."""
        key = pn.tobytes()
        if self._last_targets is not None and self._last_targets[0] == key:
            return self._last_targets[1]
        out = self._targets_of(pn, others)
        self._last_targets = (key, out)
        return out

    def _targets_of(self, pn: FloatArray, others: FloatArray) -> FloatArray:
        near = self._near(pn, others, 4.0)  # (m, k): others that a displacement of <= 2.4 radii may reach
        f = pn.shape[0]
        out = np.zeros((f, 3))
        if near.shape[0] == 0:
            return out
        m_i, k_i = near[:, 0].astype(np.intp), near[:, 1].astype(np.intp)
        y = (pn[k_i] - others[m_i, k_i]) * self.inv  # (C, 3)
        marg = self._margin[m_i]
        inside_k = np.zeros(f, dtype=bool)
        inside_k[k_i[np.linalg.norm(y, axis=1) < marg]] = True
        if not np.any(inside_k):
            return out
        # Node costs are needed at the samples inside some ellipsoid only (the runs): the feasibility
        # penalty per (sample, lattice point) is the total shortfall below the margin, plus the same for
        # targets outside the flight box.
        samples = np.flatnonzero(inside_k)
        slot = np.full(f, -1, dtype=np.intp)
        slot[samples] = np.arange(samples.size)
        rows = np.flatnonzero(inside_k[k_i])
        lim = self.prob.limits
        node = _node_costs(y[rows], marg[rows], slot[k_i[rows]], pn[samples], lim.lower, lim.upper, self.prob.radii,
                           self.inv, self._move, 1e3 * float(np.max(self.cost_scale)), _STEPS)
        choice = _viterbi(inside_k, slot, node, self._to_zero, self._t_axis)
        out[inside_k] = _LATTICE[choice[inside_k]]
        return out

    def _near(self, pn: FloatArray, others: FloatArray, radius: float | FloatArray) -> NDArray[np.intp]:
        """(m, k) index pairs where drone n at ``pn`` (F-1, 3) is within ``radius`` (scalar or per drone
        (N,)) of drone m (``others[m]``, m != n) at sample k (:func:`near_samples`)."""
        return near_samples(pn, others, self._box, radius, self.prob.radii, self._self)

    def solve(
        self, n: int, others: FloatArray, stats: ResolveStats, *, boxes: SampleBoxes | None = None,
        stamp: NDArray[np.int64] | None = None, max_scp: int = 4, start: FloatArray | None = None,
    ) -> FloatArray | None:
        """New free points (3 nf,) for drone n collision-free at the samples against every other drone, or None.

        ``others`` (N, F-1, 3): the current sample positions of all drones (row n, drone n's own, is not an
        obstacle). ``boxes``: their :class:`SampleBoxes`, when the caller keeps them.
        Memoized on everything the answer depends on (drone, its current iterate, the others' samples, the
        IPOPT start): a drone retried in a later pass while nothing around it changed gets the answer of
        its earlier solve (typically the same failure) without solving again. ``stamp`` (N,), a counter per
        drone that the caller bumps whenever it changes that drone's samples, stands for the samples in the
        memo's key (hashing them costs as much as a solve on large swarms)."""
        key = hashlib.blake2b(digest_size=16)
        state = others if stamp is None else np.delete(stamp, n)
        for part in (np.array([n, max_scp, stamp is None]), self.prob.z[n], state,
                     np.zeros(0) if start is None else start):
            key.update(np.ascontiguousarray(part).tobytes())
        digest = key.digest()
        if digest in self._memo:
            x, last = self._memo[digest]
            if last is not None:
                self.last_iterate = last
            return None if x is None else x.copy()
        before = self.last_iterate
        self._box = SampleBoxes.of(others) if boxes is None else boxes
        x = self._solve(n, others, stats, max_scp, start)
        last = self.last_iterate if self.last_iterate is not before else None
        self._memo[digest] = (None if x is None else x.copy(), last)
        return x

    def _solve(
        self, n: int, others: FloatArray, stats: ResolveStats, max_scp: int, start: FloatArray | None,
    ) -> FloatArray | None:
        prob = self.prob
        self._self = n
        self._last_targets = None
        self._margin = prob.margins(n, np.arange(others.shape[0]))  # (N,) target separation per other drone
        self._viol = self._margin * (1 - 1e-7)
        xc = prob.z_cand[n].reshape(-1)
        x = prob.z[n].reshape(-1).copy()
        bounds = LinearBounds(prob.d[n], prob.duration, prob.limits, prob.degree)
        if bounds.fixed_violation() is not None:
            return None
        if self.backend == "ipopt":
            return self._solve_ipopt(n, x if start is None else start, xc, others, bounds, stats)
        grad = -self.hess @ xc
        pn = self._pn(n, x)
        cset = self._near(pn, others, NEAR)
        best: FloatArray | None = None
        best_cost = np.inf
        penalized = False
        for _ in range(max_scp):
            for _extra in range(6):
                rows = self._rows(n, x, cset, others)
                # An infeasible QP here has its own way on (the exact-penalty phase, or the best iterate so far).
                out = solve_with_bounds(self.hess, grad, bounds, x, extra=rows, confirm_infeasible=False)
                stats.qp_solves += out.solves
                if not out.ok and best is None and not penalized:
                    # The tangent planes chosen around a colliding iterate can be jointly infeasible:
                    # find a collision-free start with the exact-penalty (slack) variant, then go on.
                    penalized = True
                    start = self._penalty_phase(n, x, grad, others, bounds, cset, stats)
                    if start is None:
                        return None
                    x = start
                    cset = _union(cset, self._near(self._pn(n, x), others, NEAR))
                    continue
                if not out.ok:
                    return best
                pn_new = self._pn(n, out.x)
                viol = self._near(pn_new, others, self._viol)
                if viol.shape[0] == 0:
                    break
                cset = _union(cset, viol)
            else:
                return best
            x = out.x
            c = self.cost(x, xc)
            improved = c < best_cost * (1 - 1e-3)
            if c < best_cost:
                best, best_cost = x.copy(), c
            if not improved:
                break
            cset = _union(cset, self._near(self._pn(n, x), others, NEAR))
        return best

    def _penalty_phase(
        self, n: int, x: FloatArray, grad: FloatArray, others: FloatArray, bounds: LinearBounds, cset: NDArray[np.intp],
        stats: ResolveStats, rounds: int = 12,
    ) -> FloatArray | None:
        """l-infinity exact-penalty SCP: one slack s >= 0 relaxes every collision row (cost rho s), so each QP is
        feasible whenever the limits are; relinearize at each iterate until no sampled collision is left. Gives
        up (None) after ``rounds``, as soon as the slack has settled above zero (three rounds within 1 %
        of each other: relinearizing at a fixed point does not move it), or when :data:`PENALTY_STALL`
        rounds in a row did not improve on its least slack so far."""
        nx = x.size
        top = float(np.max(np.diag(self.hess)))
        hess = np.zeros((nx + 1, nx + 1))
        hess[:nx, :nx] = self.hess
        hess[nx, nx] = 1e-6 * top
        g_aug = np.concatenate([grad, [1e3 * top]])
        slack: list[float] = []
        for _ in range(rounds):
            g, lo, hi = self._rows(n, x, cset, others)
            ga = np.hstack([g, np.ones((g.shape[0], 1))])
            pos = np.zeros((1, nx + 1))
            pos[0, nx] = 1.0
            extra = (np.vstack([ga, pos]), np.concatenate([lo, [0.0]]), np.concatenate([hi, [np.inf]]))
            out = solve_with_bounds(hess, g_aug, bounds, np.concatenate([x, [0.0]]), extra=extra, n_aux=1)
            stats.qp_solves += out.solves
            if not out.ok:
                return None
            x = out.x[:nx]
            self.last_iterate = (n, x)
            viol = self._near(self._pn(n, x), others, self._viol)
            if viol.shape[0] == 0:
                return x
            slack.append(float(out.x[nx]))
            if len(slack) >= 3 and max(slack[-3:]) - min(slack[-3:]) <= 0.01 * slack[-1]:
                return None  # the slack has settled above zero: a fixed point that stays infeasible
            if len(slack) > PENALTY_STALL and min(slack[-PENALTY_STALL:]) >= min(slack[:-PENALTY_STALL]):
                return None  # no round has improved on the least slack for PENALTY_STALL rounds
            cset = _union(cset, viol, self._near(self._pn(n, x), others, NEAR))
        return None

    def _pn(self, n: int, x: FloatArray) -> FloatArray:
        base = self.grid.base_map @ self.prob.d[n].T
        return np.asarray(base + self.grid.free_map @ x.reshape(3, self.nf).T)

    def _solve_ipopt(
        self, n: int, x0: FloatArray, xc: FloatArray, others: FloatArray, bounds: LinearBounds, stats: ResolveStats
    ) -> FloatArray | None:
        import casadi as ca

        prob = self.prob
        lim = prob.limits
        nf = self.nf
        base = self.grid.base_map @ prob.d[n].T
        cset = self._near(self._pn(n, x0), others, NEAR)
        # A tiny deterministic perturbation breaks exact symmetries (head-on pairs) where the gradient of the
        # ellipsoid constraint has no lateral component.
        x = x0 + 1e-3 * np.random.default_rng(n).standard_normal(x0.shape)
        for _round in range(4):
            # MX (matrix expressions), not SX: building IPOPT's derivatives of SX scalar graphs of these
            # ~1000 rows took 0.6-1.1 s per solve, more than the solve; the iterates are the same.
            xs = ca.MX.sym("x", 3 * nf)
            dx = xs - xc
            f = 0.5 * ca.dot(dx, ca.mtimes(ca.DM(self.hess), dx))
            zs = ca.reshape(xs, nf, 3)  # column a = axis a (column-major reshape of axis-major stacking)
            cons = []
            lbg: list[float] = []
            ubg: list[float] = []
            # Box on position bound points (linear), norms of velocity/acceleration bound points (convex).
            pos = ca.DM(bounds.base[0]) + ca.mtimes(ca.DM(bounds.lin[0]), zs)
            cons.append(ca.vec(pos))
            lo = np.repeat(lim.lower[None], bounds.base[0].shape[0], axis=0) + 1e-7
            hi = np.repeat(lim.upper[None], bounds.base[0].shape[0], axis=0) - 1e-7
            lbg += lo.ravel(order="F").tolist()
            ubg += hi.ravel(order="F").tolist()
            for k, vmax in ((1, lim.max_velocity), (2, lim.max_acceleration)):
                v = ca.DM(bounds.base[k]) + ca.mtimes(ca.DM(bounds.lin[k]), zs)
                cons.append(ca.sum2(v**2))
                lbg += [-np.inf] * bounds.base[k].shape[0]
                ubg += [(vmax * (1 - 1e-7)) ** 2] * bounds.base[k].shape[0]
            if cset.shape[0]:
                m_idx, k_idx = cset[:, 0], cset[:, 1]
                fm = ca.DM(self.grid.free_map[k_idx])
                pn = ca.DM(base[k_idx] - others[m_idx, k_idx]) + ca.mtimes(fm, zs)
                scaled = pn * ca.repmat(ca.DM(self.inv).T, cset.shape[0], 1)
                cons.append(ca.sum2(scaled**2))
                lbg += (self._margin[m_idx] ** 2).tolist()
                ubg += [np.inf] * cset.shape[0]
            g = ca.vertcat(*cons)
            opts: dict[str, Any] = {
                "ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.max_iter": IPOPT_MAX_ITER,
                "ipopt.tol": 1e-8,
            }
            try:
                solver = ca.nlpsol("s", "ipopt", {"x": xs, "f": f, "g": g}, opts)
                sol = solver(x0=x, lbg=lbg, ubg=ubg)
            except RuntimeError:  # casadi reports evaluation/solver errors this way: a failed solve
                return None
            stats.ipopt_solves += 1
            if not solver.stats().get("success", False):
                return None
            x = np.array(sol["x"]).reshape(-1)
            viol = self._near(self._pn(n, x), others, self._viol)
            if viol.shape[0] == 0:
                return x if bounds.satisfied(x) else None
            cset = _union(cset, viol)
        return None


NEIGHBOUR_REACH = 4.0
"""Ellipsoid units around a colliding drone's sampled path within which other drones take part in its
group's resolution (as movable drones when they collide too, else as fixed obstacles); a solve's
constraints and targets only ever look within ``NEAR`` and 4 units of the drone's current path."""
MAX_ROUNDS = 4
"""Rounds of (global broad phase -> per-group resolution): a group's result is re-checked against every
drone, and groups whose solutions came within reach of each other are merged and solved again."""


def collision_groups(
    pos: FloatArray, radii: FloatArray, pairs: NDArray[Any]
) -> list[tuple[NDArray[np.intp], NDArray[np.intp]]]:
    """Independent resolution groups for the sampled collision ``pairs`` (E, 2) of sample positions
    ``pos`` (N, F, 3): the connected components of the collision graph, merged where their drones'
    sampled paths come within :data:`NEIGHBOUR_REACH` of each other. Returns per group (in the order of
    its smallest drone) its colliding drones (sorted) and its neighbours (drones in no collision within
    reach of one of them, sorted; a neighbour may belong to several groups). Drones in no collision and
    near no colliding drone appear in no group. Cost: one box broad phase, O(N log N + close pairs)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = pos.shape[0]
    if pairs.shape[0] == 0:
        return []
    lo, hi = pos.min(axis=1), pos.max(axis=1)
    i, j = overlapping_pairs(lo, hi, radii * NEIGHBOUR_REACH)
    colliding = np.zeros(n, dtype=bool)
    colliding[pairs.ravel()] = True
    both = colliding[i] & colliding[j]
    a = np.concatenate([pairs[:, 0], i[both]])
    b = np.concatenate([pairs[:, 1], j[both]])
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    label = np.where(colliding, label, -1)
    # Fixed neighbours: non-colliding drones near a colliding one, attached to that one's group.
    one = colliding[i] != colliding[j]
    mov = np.where(colliding[i[one]], i[one], j[one])
    fix = np.where(colliding[i[one]], j[one], i[one])
    idx = np.flatnonzero(colliding)  # increasing, so each group's members come out sorted
    order = np.argsort(label[idx], kind="stable")
    members = np.split(idx[order], np.flatnonzero(np.diff(label[idx][order])) + 1)
    by_label: dict[int, NDArray[np.intp]] = {}
    if fix.size:
        lab = label[mov]
        o2 = np.argsort(lab, kind="stable")
        cuts = np.flatnonzero(np.diff(lab[o2])) + 1
        for part_lab, part in zip(lab[o2][np.concatenate([[0], cuts])], np.split(fix[o2], cuts), strict=True):
            by_label[int(part_lab)] = np.unique(part)
    empty = np.zeros(0, dtype=np.intp)
    groups = [(m.astype(np.intp), by_label.get(int(label[m[0]]), empty).astype(np.intp)) for m in members]
    groups.sort(key=lambda g: int(g[0][0]))
    return groups


def _subproblem(prob: ResolveProblem, drones: NDArray[np.intp]) -> ResolveProblem:
    return ResolveProblem(
        d=prob.d[drones], z_cand=prob.z_cand[drones], z=prob.z[drones].copy(), duration=prob.duration,
        limits=prob.limits, radii=prob.radii, weights=prob.weights, degree=prob.degree,
    )


@dataclass(frozen=True)
class _GroupTask:
    prob: ResolveProblem  # the group's drones (colliding ones and neighbours) in increasing global index
    movable: NDArray[np.bool_]
    samples: int
    backend: str
    max_iterations: int
    order_seed: int | None
    raise_to: int | None


def _solve_group(task: _GroupTask) -> tuple[bool, FloatArray, FloatArray, ResolveStats, int]:
    """Executor body: resolve one group; returns (clear, new free points of the group, pairs left (local
    indices), stats, the degree of those free points)."""
    prob = task.prob
    grid = sample_grid(prob.degree, task.samples)
    clear, pairs, stats = _resolve_local(prob, grid, task.movable, backend=task.backend,
                                         max_iterations=task.max_iterations, order_seed=task.order_seed,
                                         raise_to=task.raise_to)
    return clear, prob.z, pairs, stats, prob.degree


def resolve(
    prob: ResolveProblem, *, samples: int, backend: str, max_iterations: int = 20, order_seed: int | None = None,
    executor: Executor | None = None, split: bool = True, focus: NDArray[np.intp] | None = None,
    raise_to: int | None = None,
) -> tuple[bool, FloatArray, ResolveStats]:
    """Resolve sampled collisions in place (``prob.z``); returns (no sampled collisions left, remaining pairs, stats).

    ``backend``: ``"scp"``, ``"ipopt"`` or ``"auto"`` (scp, with flipped edges for stuck drones; once that
    makes no progress, ipopt for the drones scp could not fix).
    ``order_seed``: when given, ties and the order of equal out-degree drones are shuffled with it
    (a repair: a different drone order).

    ``split=True`` (default): the colliding drones are split into independent groups
    (:func:`collision_groups`: components of the collision graph with their fixed neighbours), each
    resolved on its own (on ``executor`` when given, a ``concurrent.futures.Executor``; the result
    does not depend on it: every group starts from the same state), then every drone is checked again
    and what still collides is regrouped, for up to :data:`MAX_ROUNDS` rounds (groups with a drone of a
    group that could not be cleared are not tried again: the same pass loop would fail the same way).
    Drones outside every group are left alone and never looked at pair by pair. ``split=False`` resolves
    all drones as one group.

    ``focus`` (drone indices, with ``split``): only sampled collisions involving one of these drones are
    resolved, by these drones' groups alone (neighbours stay fixed). The planner passes the drones of the
    pairs its verification could not prove after a K doubling: on the finer grid, every pair that the
    coarser solve held exactly at ``SAMPLE_MARGIN`` dips slightly below it between the old samples, and
    re-solving all of those costs minutes on large swarms while proving nothing more (the verification
    still checks every pair).

    ``raise_to`` (a degree above ``prob.degree``): a drone whose solve fails is solved again at that
    degree, and from then on (its curve raised exactly: :meth:`ResolveProblem.raise_degree`); the other
    drones keep their degree while they are solved. Degree 14 leaves 5 free control points per axis, 18
    leaves 9: a drone stuck at the lower degree usually gets clear at the higher one at once, where
    retrying it and its partners at the lower degree took most of a slow plan's time (bench/README.md).
    A group with a raised drone returns all its curves at the higher degree, and ``prob`` then takes it
    too (every curve raised; ``stats.raised`` counts the raised drones): later rounds solve all their
    drones at it."""
    t0 = time.perf_counter()
    stats = ResolveStats()
    grid = sample_grid(prob.degree, samples)
    pos = prob.positions(grid)
    pairs, _ = sample_collisions(pos, prob.radii, SAMPLE_MARGIN, prob)
    n_all = prob.d.shape[0]
    if not split:
        clear, pairs, stats = _resolve_local(prob, grid, np.ones(n_all, dtype=bool), backend=backend,
                                             max_iterations=max_iterations, order_seed=order_seed,
                                             raise_to=raise_to)
        stats.seconds = time.perf_counter() - t0
        return clear, pairs, stats
    stuck = np.zeros(n_all, dtype=bool)  # drones of groups that could not be cleared: not retried
    in_focus = None
    if focus is not None:
        in_focus = np.zeros(n_all, dtype=bool)
        in_focus[np.asarray(focus, dtype=np.intp)] = True

    def focused(found: FloatArray) -> FloatArray:
        if in_focus is None or found.shape[0] == 0:
            return found
        i, j = found[:, 0].astype(np.intp), found[:, 1].astype(np.intp)  # pair indices (typed as the pairs are)
        return found[in_focus[i] | in_focus[j]]

    pairs = focused(pairs)
    for _round in range(MAX_ROUNDS):
        if pairs.shape[0] == 0:
            break
        tasks: list[tuple[NDArray[np.intp], _GroupTask]] = []
        groups = collision_groups(pos, prob.radii, pairs)
        # A neighbour of one group may avoid within it; one shared by several groups stays fixed in all of
        # them, so that no drone is changed by two groups at once.
        shared = np.bincount(np.concatenate([near for _, near in groups]).astype(np.intp), minlength=n_all) > 1
        for members, near in groups:
            if np.any(stuck[members]):
                continue
            drones = np.union1d(members, near).astype(np.intp)
            seed = None if order_seed is None else int(np.random.SeedSequence([order_seed, int(members[0])])
                                                       .generate_state(1)[0])
            may_move = ~shared[drones] if in_focus is None else np.isin(drones, members)
            tasks.append((drones, _GroupTask(_subproblem(prob, drones), may_move, samples,
                                             backend, max_iterations, seed, raise_to)))
        if not tasks:
            break
        if executor is not None and len(tasks) > 1:
            results = list(executor.map(_solve_group, [t for _, t in tasks]))
        else:
            results = [_solve_group(t) for _, t in tasks]
        passes = 0
        top = max(r[4] for r in results)
        if top > prob.degree:
            prob.raise_degree(top)
            grid = sample_grid(top, samples)
        for (drones, task), (clear, z, _left, st, deg) in zip(tasks, results, strict=True):
            movable = drones[task.movable]
            if deg < prob.degree:
                z = elevate_free(task.prob.d, z, deg, prob.degree)
            prob.z[movable] = z[task.movable]
            if not clear:
                stuck[drones] = True
            passes = max(passes, st.iterations)
            stats.drone_solves += st.drone_solves
            stats.qp_solves += st.qp_solves
            stats.ipopt_solves += st.ipopt_solves
            stats.skipped += st.skipped
            stats.raised += st.raised
            stats.scp_failed |= {int(drones[k]) for k in st.scp_failed}
        stats.iterations += passes
        pos = prob.positions(grid)
        pairs = focused(sample_collisions(pos, prob.radii, SAMPLE_MARGIN, prob)[0])
    stats.seconds = time.perf_counter() - t0
    return pairs.shape[0] == 0, pairs, stats


def _resolve_local(
    prob: ResolveProblem, grid: SampleGrid, movable: NDArray[np.bool_], *, backend: str, max_iterations: int,
    order_seed: int | None, raise_to: int | None = None,
) -> tuple[bool, FloatArray, ResolveStats]:
    """The paper's pass loop over the drones of ``prob`` (in place); only ``movable`` drones avoid (the
    others are fixed obstacles). ``raise_to``: a drone's first failed solve is tried again at that degree,
    which the drone keeps (:func:`resolve`); ``prob`` is then returned at it. Returns (no sampled collision
    involving a movable drone left, those pairs, stats)."""
    stats = ResolveStats()

    def collisions(pos: FloatArray) -> FloatArray:
        found, _ = sample_collisions(pos, prob.radii, SAMPLE_MARGIN, prob)
        if not found.shape[0]:
            return found
        return found[movable[found[:, 0].astype(np.intp)] | movable[found[:, 1].astype(np.intp)]]

    pos = prob.positions(grid)
    pairs = collisions(pos)
    if pairs.shape[0] == 0:
        return True, pairs, stats
    boxes = SampleBoxes.of(pos)  # kept with pos
    stamp = np.zeros(pos.shape[0], dtype=np.int64)  # bumped with each change of a drone's samples
    n_all = prob.d.shape[0]
    # Raised drones (raise_to): once one is, ``high`` holds every curve at the higher degree (exactly
    # raised) and solves the raised drones; ``prob`` goes on solving the others at its own degree.
    high: ResolveProblem | None = None
    raised = np.zeros(n_all, dtype=bool)
    grids = {prob.degree: grid}
    solvers: dict[tuple[str, int], DroneSolver] = {}

    def owner(n: int) -> ResolveProblem:
        return high if high is not None and raised[n] else prob

    def solver_for(name: str, n: int) -> DroneSolver:
        p = owner(n)
        if (name, p.degree) not in solvers:
            solvers[(name, p.degree)] = DroneSolver(p, grids[p.degree], name)
        return solvers[(name, p.degree)]

    def position(n: int) -> FloatArray:
        p = owner(n)
        return p.positions(grids[p.degree], [n])[0]

    rng = np.random.default_rng(order_seed) if order_seed is not None else None
    failures: dict[int, int] = {}
    ipopt_tries: dict[int, int] = {}
    flipped: set[tuple[int, int]] = set()
    scp_stuck: set[int] = set()
    ipopt_phase = False  # auto: IPOPT only once scp (with flipped edges) makes no progress

    def solve(n: int) -> FloatArray | None:
        x: FloatArray | None = None
        if backend != "ipopt" and not (ipopt_phase and n in scp_stuck):
            x = solver_for("scp", n).solve(n, pos, stats, boxes=boxes, stamp=stamp)
        if x is None and (backend == "ipopt" or ipopt_phase) and ipopt_tries.get(n, 0) < MAX_IPOPT_TRIES:
            ipopt_tries[n] = ipopt_tries.get(n, 0) + 1
            # Start IPOPT where the exact-penalty SCP got to (closest to feasible), else the current iterate.
            scp = solvers.get(("scp", owner(n).degree))
            last = scp.last_iterate if scp is not None else None
            warm = last[1] if last is not None and last[0] == n else None
            x = solver_for("ipopt", n).solve(n, pos, stats, boxes=boxes, stamp=stamp, start=warm)
        return x

    for it in range(max_iterations):
        stats.iterations = it + 1
        if pairs.shape[0] == 0:
            break
        # Directed edges: avoider -> other (higher index avoids, unless the pair was flipped).
        avoid = np.where([(int(a), int(b)) in flipped for a, b in pairs], pairs[:, 1], pairs[:, 0])
        other = np.where(avoid == pairs[:, 0], pairs[:, 1], pairs[:, 0])
        avoid = np.where(movable[avoid], avoid, other)  # a fixed drone never avoids
        outdeg = np.bincount(avoid, minlength=n_all)
        drones = np.flatnonzero(outdeg)
        key = -outdeg[drones].astype(float)
        if rng is not None:
            key = key + 0.5 * rng.random(drones.size)
        order = drones[np.argsort(key, kind="stable")]
        progress = False
        for n in order.tolist():
            pn = position(n)
            margin = prob.margins(n, np.arange(n_all)) * (1 - 1e-6)
            if near_samples(pn, pos, boxes, margin, prob.radii, n).shape[0] == 0:
                continue
            if failures.get(n, 0) >= MAX_FAILURES:
                continue  # its partners get the edge instead (see the flip below)
            stats.drone_solves += 1
            x = solve(n)
            if x is None and raise_to is not None and prob.degree < raise_to and not raised[n]:
                # Stuck at this degree: this drone goes on at the higher one (its curve, raised) from here.
                if high is None:
                    high = _subproblem(prob, np.arange(n_all))
                    high.raise_degree(raise_to)
                    grids[raise_to] = sample_grid(raise_to, grid.samples)
                raised[n] = True
                stats.raised += 1
                x = solve(n)
            if x is None:
                stats.skipped += 1
                failures[n] = failures.get(n, 0) + 1
                scp_stuck.add(n)
                stats.scp_failed.add(n)
                continue
            owner(n).z[n] = x.reshape(3, -1)
            if high is not None and not raised[n]:
                high.z[n] = elevate_free(prob.d[n : n + 1], prob.z[n : n + 1], prob.degree, high.degree)[0]
            pos[n] = position(n)
            boxes.update(n, pos[n])
            stamp[n] += 1
            progress = True
        pairs = collisions(pos)
        if not progress:
            # Another order: the partner of a stuck avoider avoids instead.
            new_flip = False
            for a, b in pairs.tolist():
                key_ab = (int(a), int(b))
                stuck = int(b) if key_ab in flipped else int(a)
                if failures.get(stuck, 0) and key_ab not in flipped:
                    flipped.add(key_ab)
                    new_flip = True
            if new_flip:
                continue
            if backend == "auto" and not ipopt_phase:
                # scp is stuck: now IPOPT (exact constraints) for the drones it could not fix.
                ipopt_phase = True
                failures.clear()
                continue
            break
    if high is not None:  # the group's curves, all at the higher degree
        prob.z, prob.z_cand, prob.degree = high.z, high.z_cand, high.degree
    return pairs.shape[0] == 0, pairs, stats
