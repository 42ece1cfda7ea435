"""Bernstein polynomial basis on normalized time ``tau in [0, 1]``.

A single polynomial piece of degree ``P`` on ``[t_s, t_e]`` is stored by its Bernstein control points
``c`` (P+1,) per axis, with ``tau = (t - t_s) / T`` and ``T = t_e - t_s``. Everything here works in
``tau``; the k-th time derivative is the k-th ``tau`` derivative times ``T^-k``.

Facts used throughout the planner:

* the k-th ``tau`` derivative of a degree-P Bernstein polynomial is a degree-(P-k) Bernstein polynomial
  whose control points are ``P!/(P-k)! * Delta^k c`` (forward differences), see :func:`derivative_matrix`;
* convex hull property: the curve lies in the convex hull of its control points, so bounds on control
  points (box, norm) hold for every ``tau in [0, 1]``;
* derivatives 0..4 at ``tau = 0`` depend only on ``c_0..c_4`` (lower triangular), and at ``tau = 1`` only
  on ``c_{P-4}..c_P``; the boundary conditions therefore eliminate those 10 control points and leave the
  ``P - 9`` interior ones free, see :class:`BasisData`.

All matrices are cached per (degree, samples).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.types import FloatArray

N_BOUNDARY = 5
"""Derivatives 0..4 are matched at each end of a transition."""


def _frozen(a: NDArray[Any]) -> FloatArray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def bernstein_matrix(degree: int, tau: ArrayLike) -> FloatArray:
    """Bernstein basis values ``b_{i,degree}(tau)``: (T,) -> (T, degree+1)."""
    t = np.atleast_1d(np.asarray(tau, dtype=float))
    i = np.arange(degree + 1)
    binom = np.array([comb(degree, k) for k in i], dtype=float)
    # tau^i (1 - tau)^(P - i); 0^0 = 1 is what numpy's power gives.
    return np.asarray(binom * np.power.outer(t, i) * np.power.outer(1.0 - t, degree - i))


@lru_cache(maxsize=64)
def derivative_matrix(degree: int, k: int) -> FloatArray:
    """Map control points of a degree-P curve to those of its k-th ``tau`` derivative, (P-k+1, P+1)."""
    d = np.eye(degree + 1)
    for j in range(k):
        m = degree - j
        d = m * (d[1:] - d[:-1])
    return _frozen(d)


@lru_cache(maxsize=64)
def evaluation_matrix(degree: int, k: int, samples: tuple[float, ...]) -> FloatArray:
    """Values of the k-th ``tau`` derivative at ``samples`` from the control points, (T, P+1)."""
    if k > degree:
        return _frozen(np.zeros((len(samples), degree + 1)))
    return _frozen(bernstein_matrix(degree - k, np.asarray(samples)) @ derivative_matrix(degree, k))


def evaluate_tau(control_points: FloatArray, tau: ArrayLike, k: int = 0) -> FloatArray:
    """k-th ``tau`` derivative of curves with control points (N, P+1, 3) at ``tau`` (T,) -> (T, N, 3)."""
    degree = control_points.shape[-2] - 1
    t = np.atleast_1d(np.asarray(tau, dtype=float))
    if k > degree:
        return np.zeros((t.shape[0], control_points.shape[0], 3))
    cp = derivative_control_points(control_points, k)
    b = bernstein_matrix(degree - k, t)
    return np.asarray(np.einsum("tp,npd->tnd", b, cp))


def derivative_control_points(control_points: FloatArray, k: int) -> FloatArray:
    """Control points of the k-th ``tau`` derivative: (..., P+1, 3) -> (..., P+1-k, 3)."""
    degree = control_points.shape[-2] - 1
    return np.asarray(np.matmul(derivative_matrix(degree, k), control_points))


@lru_cache(maxsize=64)
def gram_matrix(degree: int) -> FloatArray:
    """``G_ij = int_0^1 b_i b_j dtau`` for the degree-m Bernstein basis (exact formula), (m+1, m+1)."""
    m = degree
    g = np.empty((m + 1, m + 1))
    for i in range(m + 1):
        for j in range(m + 1):
            g[i, j] = comb(m, i) * comb(m, j) / (comb(2 * m, i + j) * (2 * m + 1))
    return _frozen(g)


@lru_cache(maxsize=64)
def snap_hessian(degree: int) -> FloatArray:
    """``H`` with ``int_0^1 (d^4 x / dtau^4)^2 dtau = c^T H c`` for control points c, (P+1, P+1)."""
    d4 = derivative_matrix(degree, 4)
    return _frozen(d4.T @ gram_matrix(degree - 4) @ d4)


@lru_cache(maxsize=64)
def acceleration_hessian(degree: int) -> FloatArray:
    """``A`` with ``int_0^1 (d^2 x / dtau^2)^2 dtau = c^T A c`` for control points c, (P+1, P+1)."""
    d2 = derivative_matrix(degree, 2)
    return _frozen(d2.T @ gram_matrix(degree - 2) @ d2)


@lru_cache(maxsize=32)
def subdivision_matrices(degree: int, pieces: int | tuple[float, ...]) -> FloatArray:
    """Control points of sub-curves (de Casteljau), (S, P+1, P+1).

    ``pieces`` is a count of equal sub-curves or a tuple of increasing breakpoints ``0 = b_0 < ... < b_S = 1``.
    The sub-curve on ``[b_s, b_{s+1}]`` has control points ``M[s] @ c``; its convex hull is tighter than
    the whole curve's, which sharpens every convex-hull bound. Short end pieces matter most: there the
    control points are fixed by the boundary conditions and approach the boundary state as the piece
    shrinks."""
    breaks = np.linspace(0.0, 1.0, pieces + 1) if isinstance(pieces, int) else np.asarray(pieces, dtype=float)
    if breaks[0] != 0.0 or breaks[-1] != 1.0 or np.any(np.diff(breaks) <= 0):
        raise ValueError(f"breakpoints must increase from 0 to 1, got {pieces!r}")
    out = np.empty((breaks.size - 1, degree + 1, degree + 1))
    for s in range(breaks.size - 1):
        a, b = float(breaks[s]), float(breaks[s + 1])
        _, right = _split(np.eye(degree + 1), a)
        left, _ = _split(right, (b - a) / (1.0 - a))
        out[s] = left
    return _frozen(out)


def _split(c: FloatArray, a: float) -> tuple[FloatArray, FloatArray]:
    """de Casteljau split of control points (rows of ``c``) at ``a``: (left, right) sub-curve control points."""
    n = c.shape[0]
    left = np.empty_like(c)
    right = np.empty_like(c)
    cur = c.copy()
    for i in range(n):
        left[i] = cur[0]
        right[n - 1 - i] = cur[-1]
        cur = (1.0 - a) * cur[:-1] + a * cur[1:]
    return left, right


@dataclass(frozen=True)
class BasisData:
    """Precomputed matrices for degree ``P`` with the 10 boundary conditions eliminated.

    Per axis, ``d = [s; e]`` (10,) holds the ``tau``-derivatives 0..4 at ``tau = 0`` (``s``) and
    ``tau = 1`` (``e``); then every curve that matches them is ``c = M d + Nz z`` with free interior
    control points ``z`` (P-9,). ``H`` is the cost Hessian in control points: snap, plus
    :func:`basis_data`'s ``tether`` times the acceleration energy (:func:`acceleration_hessian`);
    ``Q`` (10, 10) is the reduced Hessian (Schur complement) so that ``min_z c^T H c = d^T Q d`` and
    ``K`` (P-9, 10) gives the minimizer ``z* = -K d``.
    """

    degree: int
    M: FloatArray
    Nz: FloatArray
    H: FloatArray
    Hz: FloatArray
    K: FloatArray
    Q: FloatArray

    @property
    def n_free(self) -> int:
        return self.degree + 1 - 2 * N_BOUNDARY


@lru_cache(maxsize=64)
def basis_data(degree: int, tether: float = 0.0) -> BasisData:
    """Cached :class:`BasisData` for ``degree >= 9``, of the snap cost plus ``tether`` (>= 0) times the
    acceleration energy, both over normalized time."""
    p = degree
    nb = N_BOUNDARY
    # Derivative k at tau=0: P!/(P-k)! sum_j (-1)^(k-j) C(k,j) c_j.  At tau=1: P!/(P-k)! sum_j (-1)^j C(k,j) c_{P-j}.
    lo = np.zeros((nb, nb))
    hi = np.zeros((nb, nb))
    for k in range(nb):
        f = factorial(p) / factorial(p - k)
        for j in range(k + 1):
            lo[k, j] = f * (-1) ** (k - j) * comb(k, j)
            hi[k, nb - 1 - j] = f * (-1) ** j * comb(k, j)  # acts on c_{P-4..P}
    m = np.zeros((p + 1, 2 * nb))
    m[:nb, :nb] = np.linalg.inv(lo)
    m[p + 1 - nb :, nb:] = np.linalg.inv(hi)
    nz = np.zeros((p + 1, p + 1 - 2 * nb))
    nz[nb : p + 1 - nb] = np.eye(p + 1 - 2 * nb)
    h = snap_hessian(p) if tether == 0.0 else _frozen(snap_hessian(p) + tether * acceleration_hessian(p))
    hz = nz.T @ h @ nz
    kmat = np.linalg.solve(hz, nz.T @ h @ m)
    q = m.T @ h @ m - (m.T @ h @ nz) @ kmat
    q = 0.5 * (q + q.T)
    return BasisData(
        degree=p, M=_frozen(m), Nz=_frozen(nz), H=h, Hz=_frozen(hz), K=_frozen(kmat),
        Q=_frozen(np.asarray(q, dtype=float)),
    )


def boundary_vector(start_derivs: FloatArray, end_derivs: FloatArray, duration: float) -> FloatArray:
    """Stack time-derivatives 0..4 (5, N, 3) at both ends into ``tau``-derivatives d (N, 3, 10)."""
    scale = duration ** np.arange(N_BOUNDARY)
    s = np.moveaxis(start_derivs * scale[:, None, None], 0, -1)  # (N, 3, 5)
    e = np.moveaxis(end_derivs * scale[:, None, None], 0, -1)
    return np.asarray(np.concatenate([s, e], axis=-1))


def elevate(control_points: FloatArray, degree: int) -> FloatArray:
    """The same curves as control points (..., P+1, 3) of degree ``degree >= P`` (degree elevation: each
    step's points are convex combinations of the previous ones, so the hull bounds never get looser)."""
    c = np.asarray(control_points, dtype=float)
    for p in range(c.shape[-2] - 1, degree):
        a = (np.arange(1, p + 1) / (p + 1))[:, None]
        inner = a * c[..., :-1, :] + (1 - a) * c[..., 1:, :]
        c = np.concatenate([c[..., :1, :], inner, c[..., -1:, :]], axis=-2)
    return c


def free_points(control_points: FloatArray) -> FloatArray:
    """The free (interior) points z (N, 3, P-9) of control points (N, P+1, 3): the inverse of
    :func:`control_points_from` for the boundary vectors the curves match."""
    p = control_points.shape[-2] - 1
    return np.ascontiguousarray(np.moveaxis(control_points[:, N_BOUNDARY : p + 1 - N_BOUNDARY], 1, 2))


def elevate_free(d: FloatArray, z: FloatArray, degree: int, new_degree: int) -> FloatArray:
    """Free points (N, 3, new_degree - 9) of the curves with boundary vectors d (N, 3, 10) and free points
    z (N, 3, degree - 9), raised to ``new_degree >= degree``: the same curves (:func:`elevate`)."""
    return free_points(elevate(control_points_from(d, z, degree), new_degree))


def control_points_from(d: FloatArray, z: FloatArray, degree: int) -> FloatArray:
    """Control points (N, P+1, 3) from boundary vectors d (N, 3, 10) and free points z (N, 3, P-9)."""
    bd = basis_data(degree)
    c = np.einsum("pb,nab->npa", bd.M, d) + np.einsum("pf,naf->npa", bd.Nz, z)
    return np.asarray(c)
