"""Layouts of characteristic vectors ``r^n``: where the drones of a primitive sit.

Every function returns a new float array of exactly N points, shape (N, 3), in metres, and is
deterministic (no randomness). Counts are positional; every other parameter is keyword-only.
``center`` is always a 3-tuple ``(x, y, z)`` in metres. Invalid arguments (non-positive counts or
sizes, non-integer counts, non-finite values) raise :class:`swarmchoreo.core.errors.PrimitiveError`,
which is also a ``ValueError``.

- :func:`grid` -- rectangular mesh at constant height (the paper's Fig. 2 wave carrier).
- :func:`radial` -- concentric rings, optionally with a centre point (a radial mesh).
- :func:`ring` -- equally spaced points on one horizontal circle.
- :func:`disc` -- even area coverage of a horizontal disc (Vogel / sunflower spiral).
- :func:`helix_on_cone` -- a helix on the surface of a cone (the paper's Fig. 3 rotation body).
- :func:`helix_on_cylinder` -- a helix on a vertical cylinder.
- :func:`sphere` -- near-uniform points on a sphere (Fibonacci lattice).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmchoreo.core.errors import PrimitiveError
from swarmchoreo.core.types import FloatArray

__all__ = ["disc", "grid", "helix_on_cone", "helix_on_cylinder", "radial", "ring", "sphere"]


GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
"""Angle between successive points of the Vogel spiral and the Fibonacci lattice, rad (~137.5 deg)."""


# -- argument checks ---------------------------------------------------------------------------------
def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise PrimitiveError(f"{name} must be a positive integer, got {value!r}")
    if value < 1:
        raise PrimitiveError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _real(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise PrimitiveError(f"{name} must be a finite number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PrimitiveError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise PrimitiveError(f"{name} must be a finite number, got {value!r}")
    return v


def _positive(value: Any, name: str) -> float:
    v = _real(value, name)
    if v <= 0:
        raise PrimitiveError(f"{name} must be positive, got {value!r}")
    return v


def _vector(value: Any, name: str, length: int) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PrimitiveError(f"{name} must be {length} finite numbers, got {value!r}") from None
    if arr.shape != (length,):
        raise PrimitiveError(f"{name} must be {length} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise PrimitiveError(f"{name} must be finite, got {value!r}")
    return arr


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise PrimitiveError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _points(x: FloatArray, y: FloatArray, z: FloatArray | float) -> FloatArray:
    out = np.empty((np.shape(x)[0], 3), dtype=float)
    out[:, 0] = x
    out[:, 1] = y
    out[:, 2] = z
    return out


# -- layouts -----------------------------------------------------------------------------------------
def grid(
    rows: int,
    cols: int,
    *,
    size: tuple[float, float],
    center: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> FloatArray:
    """Rectangular mesh of ``rows * cols`` points at constant height, shape (rows*cols, 3), metres.

    ``size = (width, depth)``: the mesh spans exactly ``width`` in x (the column direction) and
    ``depth`` in y (the row direction), centred at ``(center[0], center[1])``, all at height
    ``center[2]``. Spacing is ``width / (cols - 1)`` in x and ``depth / (rows - 1)`` in y; a single
    row or column lies on the centre line of that axis. Ordering is row-major: point
    ``i * cols + j`` is row ``i`` (y index, slow) and column ``j`` (x index, fast), both increasing.

    The 49-drone carrier of the paper's Fig. 2 wave (a 4 m x 4 m surface 1.2 m up):

    >>> R = grid(7, 7, size=(4, 4), center=(0, 0, 1.2))
    >>> R.shape
    (49, 3)
    >>> R[0].tolist(), R[-1].tolist()
    ([-2.0, -2.0, 1.2], [2.0, 2.0, 1.2])
    """
    n_rows = _count(rows, "rows")
    n_cols = _count(cols, "cols")
    width, depth = _vector(size, "size", 2)
    if width <= 0 or depth <= 0:
        raise PrimitiveError(f"size must be positive, got {size!r}")
    c = _vector(center, "center", 3)
    xs = np.linspace(-width / 2, width / 2, n_cols) if n_cols > 1 else np.zeros(1)
    ys = np.linspace(-depth / 2, depth / 2, n_rows) if n_rows > 1 else np.zeros(1)
    yy, xx = np.meshgrid(ys, xs, indexing="ij")
    return _points(c[0] + xx.ravel(), c[1] + yy.ravel(), c[2])


def radial(
    rings: int,
    per_ring: int,
    *,
    radius: float,
    center: tuple[float, float, float] = (0.0, 0.0, 1.0),
    with_center: bool = True,
    twist: float = 0.0,
) -> FloatArray:
    """Concentric horizontal rings, shape (rings*per_ring + with_center, 3), metres.

    Ring ``k = 1..rings`` has radius ``radius * k / rings`` and ``per_ring`` points at the equally
    spaced angles ``twist * k + 2 pi j / per_ring`` (rad, ``j = 0..per_ring-1``, counter-clockwise
    from +x). With ``with_center`` the centre point comes first; then ring 1, ring 2, ... outwards.
    All points are at height ``center[2]``.

    A radial mesh for a (1, 1)-mode wave, with a spiralling twist:

    >>> R = radial(3, 8, radius=2.0, center=(0, 0, 1.5), twist=0.2)
    >>> R.shape
    (25, 3)
    >>> float(abs(R[-1, :2]).max()) <= 2.0
    True
    """
    n_rings = _count(rings, "rings")
    n_per = _count(per_ring, "per_ring")
    rad = _positive(radius, "radius")
    c = _vector(center, "center", 3)
    first = _flag(with_center, "with_center")
    tw = _real(twist, "twist")
    k = np.repeat(np.arange(1, n_rings + 1, dtype=float), n_per)
    j = np.tile(np.arange(n_per, dtype=float), n_rings)
    r = rad * k / n_rings
    angle = tw * k + 2.0 * math.pi * j / n_per
    x, y = r * np.cos(angle), r * np.sin(angle)
    if first:
        x = np.concatenate([[0.0], x])
        y = np.concatenate([[0.0], y])
    return _points(c[0] + x, c[1] + y, c[2])


def ring(
    n: int,
    *,
    radius: float,
    center: tuple[float, float, float] = (0.0, 0.0, 1.0),
    phase: float = 0.0,
) -> FloatArray:
    """``n`` points on a horizontal circle, shape (n, 3), metres.

    Point ``k`` is at angle ``phase + 2 pi k / n`` (rad, counter-clockwise from +x) on the circle of
    ``radius`` about ``center``; neighbours are a chord ``2 radius sin(pi / n)`` apart.

    Twelve drones on a 1.5 m circle, ready for a ``rigid_rotation`` carousel:

    >>> R = ring(12, radius=1.5, center=(0, 0, 1.0))
    >>> R.shape
    (12, 3)
    >>> [round(float(v), 6) + 0.0 for v in R[3]]
    [0.0, 1.5, 1.0]
    """
    count = _count(n, "n")
    rad = _positive(radius, "radius")
    c = _vector(center, "center", 3)
    ph = _real(phase, "phase")
    angle = ph + 2.0 * math.pi * np.arange(count) / count
    return _points(c[0] + rad * np.cos(angle), c[1] + rad * np.sin(angle), c[2])


def disc(
    n: int,
    *,
    radius: float,
    center: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> FloatArray:
    """``n`` points covering a horizontal disc evenly, shape (n, 3), metres.

    Vogel's sunflower spiral: point ``k`` is at radius ``radius * sqrt((k + 0.5) / n)`` and angle
    ``k`` times the golden angle ``pi (3 - sqrt 5)``, so every annulus holds a share of the points
    proportional to its area and neighbours are about ``sqrt(pi radius^2 / n)`` apart.

    A 60-drone sunflower, 2 m across:

    >>> R = disc(60, radius=1.0, center=(0, 0, 1.2))
    >>> R.shape
    (60, 3)
    >>> bool((abs(R[:, :2]) <= 1.0).all())
    True
    """
    count = _count(n, "n")
    rad = _positive(radius, "radius")
    c = _vector(center, "center", 3)
    k = np.arange(count, dtype=float)
    r = rad * np.sqrt((k + 0.5) / count)
    angle = GOLDEN_ANGLE * k
    return _points(c[0] + r * np.cos(angle), c[1] + r * np.sin(angle), c[2])


def helix_on_cone(
    n: int,
    *,
    base_radius: float,
    height: float,
    turns: float,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    apex_up: bool = True,
) -> FloatArray:
    """``n`` points on a helix lying on a cone with vertical axis, shape (n, 3), metres.

    The cone's axis passes through ``(center[0], center[1])``; its base circle (``base_radius``) is
    at ``z = center[2]`` and its apex at ``z = center[2] + height``. With ``apex_up=False`` the cone
    is flipped within the same height range: base circle on top at ``center[2] + height``, apex at
    ``center[2]``. Point ``k = 0..n-1`` is ``height * k / n`` from the base towards the apex (the
    apex itself is excluded), at radius ``base_radius * (1 - k / n)`` and angle
    ``2 pi turns k / n`` (rad, counter-clockwise from +x). ``turns`` may be any finite number.

    Meant as body-frame points for :func:`swarmchoreo.rigid_rotation` (centre at the origin, tilt
    through its ``orientation``). The paper's Fig. 3 body, 25 drones on a 2.5-turn helix:

    >>> R = helix_on_cone(25, base_radius=1.2, height=1.5, turns=2.5)
    >>> R.shape
    (25, 3)
    >>> R[0].tolist()
    [1.2, 0.0, 0.0]
    """
    count = _count(n, "n")
    r0 = _positive(base_radius, "base_radius")
    h = _positive(height, "height")
    nt = _real(turns, "turns")
    c = _vector(center, "center", 3)
    up = _flag(apex_up, "apex_up")
    frac = np.arange(count, dtype=float) / count
    r = r0 * (1.0 - frac)
    angle = 2.0 * math.pi * nt * frac
    z = c[2] + (h * frac if up else h * (1.0 - frac))
    return _points(c[0] + r * np.cos(angle), c[1] + r * np.sin(angle), z)


def helix_on_cylinder(
    n: int,
    *,
    radius: float,
    height: float,
    turns: float,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> FloatArray:
    """``n`` points on a helix on a vertical cylinder, shape (n, 3), metres.

    The cylinder (``radius``) has its axis through ``(center[0], center[1])`` and spans ``z`` from
    ``center[2]`` to ``center[2] + height``; both ends are included when ``n > 1``. Point
    ``k = 0..n-1`` is at height ``center[2] + height * k / (n - 1)`` and angle
    ``2 pi turns k / (n - 1)`` (rad); a single point sits at angle 0 on the bottom circle.

    A two-turn spiral staircase of 20 drones, 1.8 m tall:

    >>> R = helix_on_cylinder(20, radius=1.0, height=1.8, turns=2, center=(0, 0, 0.2))
    >>> R.shape
    (20, 3)
    >>> [round(float(v), 6) + 0.0 for v in R[-1]]
    [1.0, 0.0, 2.0]
    """
    count = _count(n, "n")
    rad = _positive(radius, "radius")
    h = _positive(height, "height")
    nt = _real(turns, "turns")
    c = _vector(center, "center", 3)
    frac = np.arange(count, dtype=float) / (count - 1) if count > 1 else np.zeros(1)
    angle = 2.0 * math.pi * nt * frac
    return _points(c[0] + rad * np.cos(angle), c[1] + rad * np.sin(angle), c[2] + h * frac)


def sphere(
    n: int,
    *,
    radius: float,
    center: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> FloatArray:
    """``n`` near-uniform points on a sphere, shape (n, 3), metres (Fibonacci lattice).

    Point ``k`` has ``z = center[2] + radius * (1 - (2k + 1) / n)`` (equal-area latitude bands, from
    the top down) and longitude ``k`` times the golden angle ``pi (3 - sqrt 5)``. Neighbours are
    about ``sqrt(4 pi radius^2 / n)`` apart.

    A 64-drone globe of radius 1 m centred 1.5 m up, e.g. for a spinning ``rigid_rotation``:

    >>> R = sphere(64, radius=1.0, center=(0, 0, 1.5))
    >>> R.shape
    (64, 3)
    >>> bool(abs(((R - (0, 0, 1.5)) ** 2).sum(axis=1) - 1.0).max() < 1e-12)
    True
    """
    count = _count(n, "n")
    rad = _positive(radius, "radius")
    c = _vector(center, "center", 3)
    k = np.arange(count, dtype=float)
    u = 1.0 - (2.0 * k + 1.0) / count
    rho = np.sqrt(np.clip(1.0 - u * u, 0.0, None))
    angle = GOLDEN_ANGLE * k
    return _points(c[0] + rad * rho * np.cos(angle), c[1] + rad * rho * np.sin(angle), c[2] + rad * u)
