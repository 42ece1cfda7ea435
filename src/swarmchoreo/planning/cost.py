"""Closed-form minimum-snap boundary cost (paper eq. 8-10) and the N x N assignment cost matrix.

With only the boundary conditions (derivatives 0..4 matched at both ends), the optimal single-piece
degree-P polynomial has snap cost ``J = int_{t_s}^{t_e} ||x''''(t)||^2 dt = T^-7 sum_axes d^T Q d``, where
``d = [s; e]`` are the ``tau``-derivatives (``s_k = T^k x^(k)(t_s)``) and ``Q`` is the reduced Hessian of
:func:`swarmchoreo.planning.basis.basis_data` (computed once per degree). Splitting ``Q`` into blocks
gives every (alpha, beta) pair's cost with one matrix product.
"""

from __future__ import annotations

import numpy as np

from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import N_BOUNDARY, basis_data


def _tau_derivs(derivs: FloatArray, duration: float) -> FloatArray:
    """(5, N, 3) time derivatives -> (N, 15) tau-derivatives flattened axis-major (axis, k)."""
    scale = duration ** np.arange(N_BOUNDARY)
    x = derivs * scale[:, None, None]  # (5, N, 3)
    return np.ascontiguousarray(np.transpose(x, (1, 2, 0)).reshape(x.shape[1], 3 * N_BOUNDARY))


def min_snap_cost(start_derivs: FloatArray, end_derivs: FloatArray, *, duration: float, degree: int = 14) -> FloatArray:
    """Min-snap cost (m^2/s^7) of paired boundary conditions: start/end derivatives (5, N, 3) -> (N,)."""
    q = basis_data(degree).Q
    s = _tau_derivs(start_derivs, duration).reshape(-1, 3, N_BOUNDARY)
    e = _tau_derivs(end_derivs, duration).reshape(-1, 3, N_BOUNDARY)
    d = np.concatenate([s, e], axis=-1)
    return np.asarray(np.einsum("nai,ij,naj->n", d, q, d) / duration**7)


def min_snap_cost_matrix(
    start_derivs: FloatArray, end_derivs: FloatArray, *, duration: float, degree: int = 14
) -> FloatArray:
    """Cost matrix ``C[alpha, beta]`` (N, N), m^2/s^7: snap cost of flying from mp1's drone alpha
    (derivatives 0..4 at t_s, ``start_derivs`` (5, N, 3)) to mp2's point beta (``end_derivs`` (5, N, 3) at t_e).

    ``C = a 1^T + 1 b^T + 2 S Q12 E^T`` with per-axis block-diagonal ``Q12``: one (N, 15) x (15, N) product.
    """
    q = basis_data(degree).Q
    nb = N_BOUNDARY
    q11, q12, q22 = q[:nb, :nb], q[:nb, nb:], q[nb:, nb:]
    s = _tau_derivs(start_derivs, duration)  # (N, 15)
    e = _tau_derivs(end_derivs, duration)
    eye3 = np.eye(3)
    b11, b12, b22 = np.kron(eye3, q11), np.kron(eye3, q12), np.kron(eye3, q22)
    scale = 1.0 / duration**7
    a = np.sum((s @ b11) * s, axis=1) * scale
    b = np.sum((e @ b22) * e, axis=1) * scale
    c = (s @ (b12 * (2.0 * scale))) @ e.T  # one (N, N) array, updated in place
    c += a[:, None]
    c += b[None, :]
    # The cost is a PSD quadratic form; cancellation may leave tiny negatives.
    return np.asarray(np.maximum(c, 0.0, out=c))
