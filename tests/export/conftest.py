"""Small stand-ins for swarmchoreo.choreography.Choreography used by the export tests.

Each fake has ``n_drones``, ``start``, ``end``, ``segments``, ``name``, ``evaluate(t, derivative)``
((T,) -> (T, N, 3)) and ``sample(t, drones, derivative)`` ((K,), (K,) -> (K, 3)).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
import pytest

import swarmchoreo as sc


class Segment(NamedTuple):
    name: str
    kind: str
    start: float
    end: float


class PrimitiveChoreo:
    """A MotionPrimitive flown over ``[start, end]``, labelled with the given segments."""

    def __init__(self, mp: sc.MotionPrimitive, segments: tuple[Segment, ...], name: str = "fake") -> None:
        self.mp = mp
        self.n_drones = mp.n_drones
        self.segments = segments
        self.start = segments[0].start
        self.end = segments[-1].end
        self.name = name

    def evaluate(self, t, derivative=0):
        t = np.asarray(t, dtype=float)
        assert np.all(t >= self.start - 1e-12) and np.all(t <= self.end + 1e-12), "evaluated outside the show"
        return self.mp.evaluate(t, derivative)

    def sample(self, t, drones, derivative=0):
        t = np.asarray(t, dtype=float)
        assert np.all(t >= self.start - 1e-12) and np.all(t <= self.end + 1e-12), "evaluated outside the show"
        return self.mp.sample(t, drones, derivative)


class PolyChoreo:
    """Drone n follows the polynomial ``sum_j coeffs[n, j] t^j`` (coeffs (N, J, 3), absolute time)."""

    def __init__(self, coeffs, segments: tuple[Segment, ...], name: str = "poly") -> None:
        self.coeffs = np.asarray(coeffs, dtype=float)
        self.n_drones = self.coeffs.shape[0]
        self.segments = segments
        self.start = segments[0].start
        self.end = segments[-1].end
        self.name = name

    def _eval(self, t, c, derivative):
        # c: (..., J, 3); t broadcast against the leading axes
        out = np.zeros((*np.broadcast_shapes(t.shape, c.shape[:-2]), 3))
        for j in range(derivative, c.shape[-2]):
            fac = math.factorial(j) / math.factorial(j - derivative)
            out = out + fac * c[..., j, :] * (t[..., None] ** (j - derivative))
        return out

    def evaluate(self, t, derivative=0):
        t = np.asarray(t, dtype=float)
        return self._eval(t[:, None], self.coeffs[None], derivative)

    def sample(self, t, drones, derivative=0):
        t = np.asarray(t, dtype=float)
        return self._eval(t, self.coeffs[np.asarray(drones)], derivative)


def wave_show(
    n_side: int = 5, duration: float = 60.0, *, speed: float = 1.0, amplitude: float = 0.3
) -> PrimitiveChoreo:
    """An ``n_side x n_side`` grid carrying a two-mode standing wave, with takeoff/landing labels."""
    pts = sc.layouts.grid(rows=n_side, cols=n_side, size=(4.0, 4.0), center=(0.0, 0.0, 1.0))
    modes = [
        sc.WaveMode(mu=(1, 1), sin_amplitude=(0.0, 0.0, amplitude)),
        sc.WaveMode(mu=(2, 1), cos_amplitude=(0.1 * amplitude, 0.0, 0.5 * amplitude)),
    ]
    mp = sc.surface_wave(pts, size=(4.0, 4.0), origin=(-2.0, -2.0), modes=modes, speed=speed, start=0.0, end=duration)
    segs = (
        Segment("takeoff", "takeoff", 0.0, 3.0),
        Segment("wave", "primitive", 3.0, duration - 3.0),
        Segment("landing", "landing", duration - 3.0, duration),
    )
    return PrimitiveChoreo(mp, segs, name="wave show")


def rotation_show(n: int = 4, duration: float = 180.0, *, rate: float = 3.0) -> PrimitiveChoreo:
    """``n`` drones on a ring spinning fast (``rate`` rad/s): many pieces per drone."""
    ang = 2 * np.pi * np.arange(n) / n
    body = np.stack([1.2 * np.cos(ang), 1.2 * np.sin(ang), 0.2 * np.arange(n)], axis=1)
    mp = sc.rigid_rotation(body, origin=(0.0, 0.0, 1.0), angular_rate=rate, start=0.0, end=duration)
    segs = (
        Segment("takeoff", "takeoff", 0.0, 2.5),
        Segment("spin", "primitive", 2.5, duration - 2.5),
        Segment("landing", "landing", duration - 2.5, duration),
    )
    return PrimitiveChoreo(mp, segs, name="spin show")


@pytest.fixture(scope="session")
def fakes() -> SimpleNamespace:
    """The stand-in choreographies above, for the exporter tests (``fakes.wave_show(...)``)."""
    return SimpleNamespace(
        Segment=Segment, PrimitiveChoreo=PrimitiveChoreo, PolyChoreo=PolyChoreo, wave_show=wave_show,
        rotation_show=rotation_show,
    )
