"""Single-piece Bernstein polynomial trajectories of a swarm on ``[start, end]``."""

from __future__ import annotations

from math import comb

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import derivative_control_points, subdivision_matrices


class BernsteinTrajectory:
    """N drones, each a degree-P polynomial per axis in Bernstein form on normalized time.

    ``control_points`` (N, P+1, 3), metres, on ``tau = (t - start) / (end - start) in [0, 1]``; drone n's
    position is ``sum_i b_{i,P}(tau) control_points[n, i]``. Immutable. Derivatives are analytic from the
    control points; ``derivative_control_points(k)`` gives the control points of the k-th *time*
    derivative (N, P+1-k, 3), in m/s^k (the curve lies in their convex hull).
    """

    __slots__ = ("_bounds", "_cp", "_dcp", "_samples", "end", "start")

    def __init__(
        self, control_points: ArrayLike, *, start: float, end: float, samples: int | None = None
    ) -> None:
        cp = np.array(control_points, dtype=float)
        if cp.ndim != 3 or cp.shape[2] != 3 or cp.shape[1] < 1:
            raise PlanningError(f"control_points must have shape (N, P+1, 3), got {cp.shape}")
        if not np.all(np.isfinite(cp)):
            raise PlanningError("control_points contain non-finite values")
        if not float(end) > float(start):
            raise PlanningError(f"end ({end}) must be after start ({start})")
        cp.setflags(write=False)
        self._cp = cp
        self._dcp: dict[int, FloatArray] = {}
        self._bounds: dict[tuple[str, int], FloatArray] = {}
        self._samples = None if samples is None else max(2, int(samples))
        self.start = float(start)
        self.end = float(end)

    def __repr__(self) -> str:
        return (
            f"BernsteinTrajectory(drones={self.n_drones}, degree={self.degree}, start={self.start:g}, end={self.end:g})"
        )

    @property
    def control_points(self) -> FloatArray:
        """(N, P+1, 3) read-only control points on tau in [0, 1], metres."""
        return self._cp

    @property
    def n_drones(self) -> int:
        return int(self._cp.shape[0])

    @property
    def degree(self) -> int:
        return int(self._cp.shape[1] - 1)

    @property
    def duration(self) -> float:
        return self.end - self.start

    def derivative_control_points(self, k: int) -> FloatArray:
        """Control points of the k-th time derivative (N, P+1-k, 3) in m/s^k."""
        k = _check_k(k)
        if k not in self._dcp:  # cached: evaluation and the proofs ask for them again and again
            out = (
                np.zeros((self.n_drones, 1, 3))
                if k > self.degree
                else np.asarray(derivative_control_points(self._cp, k) / self.duration**k)
            )
            out.setflags(write=False)
            self._dcp[k] = out
        return self._dcp[k]

    def _basis(self, t: FloatArray, k: int) -> FloatArray:
        """Bernstein basis of degree P-k at times t, (T, P+1-k); each distinct time computed once."""
        if t.size > 64:
            u, inverse = np.unique(t, return_inverse=True)
            if u.size < t.size // 2:
                return self._basis(u, k)[inverse.ravel()]
        tau = (t - self.start) / self.duration
        m = self.degree - k
        binom = np.array([comb(m, j) for j in range(m + 1)], dtype=float)
        up = np.ones((tau.size, m + 1))
        down = np.ones((tau.size, m + 1))
        if m:
            up[:, 1:] = np.cumprod(np.broadcast_to(tau[:, None], (tau.size, m)), axis=1)
            down[:, 1:] = np.cumprod(np.broadcast_to((1.0 - tau)[:, None], (tau.size, m)), axis=1)
        return np.asarray(binom * up * down[:, ::-1])

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """k-th time derivative at times t: (T,) -> (T, N, 3), scalar -> (N, 3). Meant for t in [start, end]."""
        k = _check_k(derivative)
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        if k > self.degree:
            out = np.zeros((tt.shape[0], self.n_drones, 3))
        else:
            out = np.einsum("tp,npd->tnd", self._basis(tt, k), self.derivative_control_points(k))
        return np.asarray(out[0] if scalar else out)

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Drone ``drones[k]`` at time ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        k = _check_k(derivative)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.atleast_1d(np.asarray(drones, dtype=np.intp))
        if k > self.degree:
            return np.zeros((tt.shape[0], 3))
        cp = self.derivative_control_points(k)[idx]
        return np.asarray(np.matmul(self._basis(tt, k)[:, None, :], cp)[:, 0, :])

    def sample_difference(self, t: ArrayLike, i: ArrayLike, j: ArrayLike, derivative: int = 0) -> FloatArray:
        """``x_i - x_j`` (k-th derivative) for paired (K,) arrays of times and drone indices -> (K, 3)."""
        k = _check_k(derivative)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if k > self.degree:
            return np.zeros((tt.shape[0], 3))
        cp = self.derivative_control_points(k)
        diff = cp[np.asarray(i, dtype=np.intp)] - cp[np.asarray(j, dtype=np.intp)]
        return np.asarray(np.matmul(self._basis(tt, k)[:, None, :], diff)[:, 0, :])

    # -- bounds over [start, end] (the protocol of swarmchoreo.core.proof.BoundedTrajectory) -------------
    # Each derivative's curve lies in the convex hull of its control points.
    def position_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Per drone a box ``(lo, hi)`` (N, 3) containing its position at every t in the window."""
        return self._cp.min(axis=1), self._cp.max(axis=1)

    def axis_bounds(self, derivative: int) -> FloatArray:
        """Per drone and axis a bound (N, 3) on ``|x^(k)_axis(t)|`` over the window."""
        key = ("axis", int(derivative))
        if key not in self._bounds:  # cached: every figure of a proof asks for the same bounds
            out = np.asarray(np.abs(self.derivative_control_points(derivative)).max(axis=1))
            out.setflags(write=False)
            self._bounds[key] = out
        return self._bounds[key]

    def norm_bound(
        self, derivative: int, drones: ArrayLike | None = None, scale: ArrayLike | None = None
    ) -> FloatArray:
        """Per drone a bound on ``||S x^(k)(t)||`` over the window (``S = diag(scale)``)."""
        if drones is None and scale is None:
            key = ("norm", int(derivative))
            if key not in self._bounds:
                out = self.norm_bound(derivative, np.arange(self.n_drones), None)
                out.setflags(write=False)
                self._bounds[key] = out
            return self._bounds[key]
        cp = self.derivative_control_points(derivative)
        if drones is not None:
            cp = cp[np.asarray(drones, dtype=np.intp)]
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        return np.asarray(np.linalg.norm(cp * s, axis=2).max(axis=1))

    def relative_norm_bound(
        self, derivative: int, i: ArrayLike, j: ArrayLike, scale: ArrayLike | None = None
    ) -> FloatArray:
        """For paired drone indices, a bound on ``||S (x_i^(k) - x_j^(k))(t)||`` over the window."""
        cp = self.derivative_control_points(derivative)
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        d = (cp[np.asarray(i, dtype=np.intp)] - cp[np.asarray(j, dtype=np.intp)]) * s
        return np.asarray(np.linalg.norm(d, axis=2).max(axis=1))

    def suggested_samples(self) -> int:
        """Initial uniform samples for certified extrema: 8 per coefficient, at least 64 (a piece of
        :meth:`pieces` takes its share of its parent's)."""
        return self._samples if self._samples is not None else max(64, 8 * (self.degree + 1))

    def pieces(self, count: int | tuple[float, ...]) -> list[BernsteinTrajectory]:
        """The same motion as ``count`` sub-trajectories on equal sub-windows, or on the sub-windows
        between increasing breakpoints ``(0, ..., 1)`` of normalized time (de Casteljau): their
        control points hug the curve much more tightly, which sharpens every hull bound."""
        split = subdivision_matrices(self.degree, count)
        breaks = np.linspace(0.0, 1.0, count + 1) if isinstance(count, int) else np.asarray(count, dtype=float)
        edges = self.start + breaks * self.duration
        edges[-1] = self.end
        share = max(8, -(-self.suggested_samples() // (2 * (breaks.size - 1))))
        return [
            BernsteinTrajectory(
                np.matmul(split[k], self._cp), start=edges[k], end=edges[k + 1], samples=share
            )
            for k in range(breaks.size - 1)
        ]

    def over(self, start: float, end: float) -> BernsteinTrajectory:
        """The same polynomial on the sub-window ``[start, end]`` of its window (de Casteljau).

        The polynomial is only defined on its window: a span reaching outside it (by more than
        ``1e-9`` of the duration, a rounding allowance) raises :class:`PlanningError`."""
        a, b = float(start), float(end)
        slack = 1e-9 * self.duration
        if not (b > a and a >= self.start - slack and b <= self.end + slack):
            raise PlanningError(
                f"span [{a:g}, {b:g}] s is not within the trajectory's window [{self.start:g}, {self.end:g}] s"
            )
        u0 = min(max((a - self.start) / self.duration, 0.0), 1.0)
        u1 = min(max((b - self.start) / self.duration, 0.0), 1.0)
        if u0 <= 1e-12 and u1 >= 1.0 - 1e-12:
            return self if (a, b) == (self.start, self.end) else BernsteinTrajectory(self._cp, start=a, end=b)
        breaks = tuple(x for x in (0.0, u0, u1, 1.0) if 0.0 < x < 1.0)
        split = subdivision_matrices(self.degree, (0.0, *breaks, 1.0))
        piece = 0 if u0 <= 1e-12 else 1
        return BernsteinTrajectory(np.einsum("pq,nqd->npd", split[piece], self._cp), start=a, end=b)

    def reordered(self, order: ArrayLike) -> BernsteinTrajectory:
        """The same trajectory with drone ``n`` being this one's drone ``order[n]``."""
        return BernsteinTrajectory(self._cp[np.asarray(order, dtype=np.intp)], start=self.start, end=self.end)


def _check_k(k: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise PlanningError(f"derivative must be a non-negative integer, got {k!r}")
    return int(k)
