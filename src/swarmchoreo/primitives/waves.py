"""Standing waves on a bounded rectangular elastic surface (paper eq. 3-4).

A drone whose characteristic point ``r`` lies on the surface ``[x0, x0 + a] x [y0, y0 + b]`` gets
``C(r) = r`` and, per mode ``m = (mu1, mu2)``,
``A_m(r) = a_m sin(mu1 pi s1 / a) sin(mu2 pi s2 / b)`` and likewise ``B_m`` with ``b_m``, where
``s = (r1 - x0, r2 - y0)``. Unless given, ``w_m`` follows the dispersion relation
``w_m^2 = c^2 pi^2 (mu1^2 / a^2 + mu2^2 / b^2)`` for wave speed ``c``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import PrimitiveError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.primitives.motion import MotionPrimitive


@dataclass(frozen=True)
class WaveMode:
    """One standing-wave mode: integer indices ``mu = (mu1, mu2) >= 1`` and the 3D amplitude
    vectors of its sin and cos terms (metres)."""

    mu: tuple[int, int]
    sin_amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cos_amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        mu = tuple(self.mu)
        if len(mu) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in mu):
            raise PrimitiveError(f"WaveMode.mu must be two integers, got {self.mu!r}")
        if min(mu) < 1:
            raise PrimitiveError(f"WaveMode.mu indices must be >= 1, got {list(mu)}")
        object.__setattr__(self, "mu", (int(mu[0]), int(mu[1])))
        for name in ("sin_amplitude", "cos_amplitude"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise PrimitiveError(f"WaveMode.{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, (float(v[0]), float(v[1]), float(v[2])))

    def shape_function(self, s: FloatArray, size: tuple[float, float]) -> FloatArray:
        """``sin(mu1 pi s1 / a) sin(mu2 pi s2 / b)`` for surface coordinates ``s`` (..., 2)."""
        a, b = size
        return np.asarray(np.sin(self.mu[0] * math.pi * s[..., 0] / a) * np.sin(self.mu[1] * math.pi * s[..., 1] / b))

    def dispersion_frequency(self, speed: float, size: tuple[float, float]) -> float:
        """``w = c pi sqrt(mu1^2 / a^2 + mu2^2 / b^2)`` in rad/s."""
        a, b = size
        return float(speed * math.pi * math.hypot(self.mu[0] / a, self.mu[1] / b))


def surface_wave(
    points: ArrayLike,
    *,
    size: tuple[float, float],
    origin: tuple[float, float] = (0.0, 0.0),
    modes: Sequence[WaveMode],
    speed: float | None = None,
    frequencies: ArrayLike | None = None,
    start: float,
    end: float,
    name: str = "wave",
    tolerance: float = 1e-9,
) -> MotionPrimitive:
    """A standing surface wave carried by drones at ``points`` (N, 3).

    ``size = (a, b)`` and ``origin = (x0, y0)`` place the surface; every point's (x, y) must lie on
    it (within ``tolerance``). Give either the wave ``speed`` c (m/s; frequencies from the
    dispersion relation) or explicit ``frequencies`` (rad/s, one per mode).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PrimitiveError(f"points must have shape (N, 3), got {pts.shape}")
    a, b = (float(v) for v in size)
    if not (math.isfinite(a) and math.isfinite(b)) or a <= 0 or b <= 0:
        raise PrimitiveError(f"surface size must be positive, got {size!r}")
    x0, y0 = (float(v) for v in origin)
    if not list(modes):
        raise PrimitiveError("a surface wave needs at least one mode")
    s = pts[:, :2] - np.array([x0, y0])
    outside = np.flatnonzero(
        (s[:, 0] < -tolerance) | (s[:, 0] > a + tolerance) | (s[:, 1] < -tolerance) | (s[:, 1] > b + tolerance)
    )
    if outside.size:
        k = int(outside[0])
        raise PrimitiveError(
            f"{outside.size} point(s) lie outside the surface [{x0:g}, {x0 + a:g}] x [{y0:g}, {y0 + b:g}], "
            f"e.g. point {k} at ({pts[k, 0]:g}, {pts[k, 1]:g})"
        )
    if (speed is None) == (frequencies is None):
        raise PrimitiveError("give exactly one of speed (dispersion relation) or frequencies")
    if frequencies is None:
        c = float(speed)  # type: ignore[arg-type]
        if not math.isfinite(c) or c <= 0:
            raise PrimitiveError(f"wave speed must be positive, got {speed!r}")
        w = np.array([m.dispersion_frequency(c, (a, b)) for m in modes])
    else:
        w = np.atleast_1d(np.asarray(frequencies, dtype=float))
        if w.shape != (len(modes),):
            raise PrimitiveError(f"frequencies must have one value per mode ({len(modes)}), got shape {w.shape}")
    shapes = np.stack([m.shape_function(s, (a, b)) for m in modes])  # (M, N)
    sin_amp = shapes[:, :, None] * np.array([m.sin_amplitude for m in modes])[:, None, :]
    cos_amp = shapes[:, :, None] * np.array([m.cos_amplitude for m in modes])[:, None, :]
    return MotionPrimitive(
        pts, center=pts, sin_amplitudes=sin_amp, cos_amplitudes=cos_amp, frequencies=w, start=start, end=end, name=name
    )
