"""Single-piece Bernstein polynomial trajectories of a swarm on ``[start, end]``."""

from __future__ import annotations

from math import comb

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.errors import PlanningError
from swarmchoreo.planning.basis import FloatArray, derivative_control_points


class BernsteinTrajectory:
    """N drones, each a degree-P polynomial per axis in Bernstein form on normalized time.

    ``control_points`` (N, P+1, 3), metres, on ``tau = (t - start) / (end - start) in [0, 1]``; drone n's
    position is ``sum_i b_{i,P}(tau) control_points[n, i]``. Immutable. Derivatives are analytic from the
    control points; ``derivative_control_points(k)`` gives the control points of the k-th *time*
    derivative (N, P+1-k, 3), in m/s^k (the curve lies in their convex hull).
    """

    __slots__ = ("_cp", "end", "start")

    def __init__(self, control_points: ArrayLike, *, start: float, end: float) -> None:
        cp = np.array(control_points, dtype=float)
        if cp.ndim != 3 or cp.shape[2] != 3 or cp.shape[1] < 1:
            raise PlanningError(f"control_points must have shape (N, P+1, 3), got {cp.shape}")
        if not np.all(np.isfinite(cp)):
            raise PlanningError("control_points contain non-finite values")
        if not float(end) > float(start):
            raise PlanningError(f"end ({end}) must be after start ({start})")
        cp.setflags(write=False)
        self._cp = cp
        self.start = float(start)
        self.end = float(end)

    def __repr__(self) -> str:
        return (
            f"BernsteinTrajectory(drones={self.n_drones}, degree={self.degree}, "
            f"start={self.start:g}, end={self.end:g})"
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
        if k > self.degree:
            return np.zeros((self.n_drones, 1, 3))
        return np.asarray(derivative_control_points(self._cp, k) / self.duration**k)

    def _basis(self, t: FloatArray, k: int) -> FloatArray:
        tau = (t - self.start) / self.duration
        m = self.degree - k
        i = np.arange(m + 1)
        binom = np.array([comb(m, j) for j in i], dtype=float)
        return np.asarray(binom * np.power.outer(tau, i) * np.power.outer(1.0 - tau, m - i))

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
        return np.asarray(np.einsum("kp,kpd->kd", self._basis(tt, k), cp))


def _check_k(k: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise PlanningError(f"derivative must be a non-negative integer, got {k!r}")
    return int(k)
