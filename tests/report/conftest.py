"""A small stand-in for a planned Choreography, built from motion primitives (tests of viz only).

Two segments: a standing surface wave on [0, 6] s, then a rigid rotation of the same grid on [6, 12] s
(longer with ``seg_seconds``). The wave frequency and rotation rate are chosen so that both are at the
rest grid at the switch.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

import swarmchoreo as sc
from swarmchoreo.primitives.layouts import grid


class Segment(NamedTuple):
    name: str
    kind: str
    start: float
    end: float


class FakeChoreography:
    """Piecewise choreography: primitive k is flown on its own [start, end] window."""

    def __init__(
        self,
        primitives: list[sc.MotionPrimitive],
        *,
        limits: sc.Limits,
        collision: sc.Ellipsoid,
        name: str = "fake-show",
    ) -> None:
        self.primitives = primitives
        self.n_drones = primitives[0].n_drones
        self.start = primitives[0].start
        self.end = primitives[-1].end
        self.segments = tuple(Segment(p.name, "primitive", p.start, p.end) for p in primitives)
        self.limits = limits
        self.collision = collision
        self.name = name

    def _index(self, t: NDArray[np.float64]) -> NDArray[np.intp]:
        starts = np.array([p.start for p in self.primitives[1:]])
        return np.searchsorted(starts, t, side="right")

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        tt = np.asarray(t, dtype=float)
        out = np.empty((tt.size, self.n_drones, 3))
        idx = self._index(tt)
        for k, p in enumerate(self.primitives):
            mask = idx == k
            if mask.any():
                out[mask] = p.evaluate(tt[mask], derivative=derivative)
        return out

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        tt = np.asarray(t, dtype=float)
        dd = np.asarray(drones, dtype=np.intp)
        out = np.empty((tt.size, 3))
        idx = self._index(tt)
        for k, p in enumerate(self.primitives):
            mask = idx == k
            if mask.any():
                out[mask] = p.sample(tt[mask], dd[mask], derivative=derivative)
        return out

    def segment_at(self, t: float) -> Segment:
        return self.segments[int(self._index(np.array([t]))[0])]


def make_choreo(rows: int = 4, cols: int = 4, *, size: float = 3.0, radii: tuple[float, float, float] = (0.3, 0.3, 0.6),
                z_amplitude: float = 0.5, seg_seconds: float = 6.0) -> FakeChoreography:
    """A wave on [0, T] then a rotation on [T, 2T] (``T = seg_seconds``, a multiple of 6 s) of a
    ``rows x cols`` grid of side ``size`` m centred at (0, 0, 1.2)."""
    center = (0.0, 0.0, 1.2)
    points = grid(rows, cols, size=(size, size), center=center)
    wave = sc.surface_wave(
        points,
        size=(size, size),
        origin=(-size / 2, -size / 2),
        modes=[sc.WaveMode((1, 1), sin_amplitude=(0.0, 0.0, z_amplitude))],
        frequencies=[2 * math.pi / 3.0],
        start=0.0,
        end=seg_seconds,
        name="wave-1",
    )
    rotation = sc.rigid_rotation(points - np.array(center), origin=center, angular_rate=2 * math.pi / 6.0,
                                 start=seg_seconds, end=2 * seg_seconds, name="spin-2")
    half = size / 2 + 1.0
    limits = sc.Limits(box_min=(-half, -half, 0.0), box_max=(half, half, 2.5), max_velocity=3.0,
                       max_acceleration=8.0, max_tilt_deg=35.0)
    return FakeChoreography([wave, rotation], limits=limits, collision=sc.Ellipsoid(radii))


@pytest.fixture(scope="session")
def fakes() -> SimpleNamespace:
    """The stand-in choreography above, for the figure and viewer tests (``fakes.make_choreo(...)``)."""
    return SimpleNamespace(Segment=Segment, FakeChoreography=FakeChoreography, make_choreo=make_choreo)
