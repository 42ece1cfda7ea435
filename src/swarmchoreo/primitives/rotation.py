"""Rigid-body rotation at constant rate about a body axis (paper eq. 5-6).

A body point ``r`` (body frame) moves as
``T(r, t) = rho_o + e3 r3 + (e2 r1 - e1 r2) sin(w t) + (e1 r1 + e2 r2) cos(w t)``, where
``[e1 e2 e3] = orientation`` is the rotation from the body frame at ``t = 0`` to the world frame.
This equals ``rho_o + orientation @ R_Z(w t) @ r``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import PrimitiveError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.primitives.motion import MotionPrimitive


def rotation_matrix(axis: ArrayLike, angle: float) -> FloatArray:
    """Right-handed rotation of ``angle`` radians about ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(k)
    if k.shape != (3,) or not np.isfinite(norm) or norm == 0:
        raise PrimitiveError(f"rotation axis must be a non-zero 3-vector, got {axis!r}")
    k = k / norm
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx)


def rigid_rotation(
    body_points: ArrayLike,
    *,
    origin: ArrayLike,
    angular_rate: float,
    orientation: ArrayLike | None = None,
    start: float,
    end: float,
    name: str = "rotation",
) -> MotionPrimitive:
    """Drones at ``body_points`` (N, 3, body frame) rotating about the body z axis at
    ``angular_rate`` (rad/s, positive counter-clockwise about ``e3``) around ``origin`` (world)."""
    r = np.asarray(body_points, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3:
        raise PrimitiveError(f"body_points must have shape (N, 3), got {r.shape}")
    rho = np.asarray(origin, dtype=float)
    if rho.shape != (3,) or not np.all(np.isfinite(rho)):
        raise PrimitiveError(f"origin must be 3 finite numbers, got {origin!r}")
    w = float(angular_rate)
    if not math.isfinite(w):
        raise PrimitiveError(f"angular_rate must be finite, got {angular_rate!r}")
    rot = np.eye(3) if orientation is None else np.asarray(orientation, dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise PrimitiveError("orientation must be a proper rotation matrix (3x3, orthonormal, det +1)")
    e1, e2, e3 = rot[:, 0], rot[:, 1], rot[:, 2]
    r1, r2, r3 = r[:, 0:1], r[:, 1:2], r[:, 2:3]
    center = rho + r3 * e3
    sin_amp = (r1 * e2 - r2 * e1)[None]
    cos_amp = (r1 * e1 + r2 * e2)[None]
    return MotionPrimitive(
        r,
        center=center,
        sin_amplitudes=sin_amp,
        cos_amplitudes=cos_amp,
        frequencies=[w],
        start=start,
        end=end,
        name=name,
    )
