"""Transition-planning benchmark: random primitive pairs as in the paper (section V-B), planned in a pool.

The paper evaluates its planner on 1800 random primitive pairs for 25 drones in a 5 m x 5 m x 2 m
volume (85 % success with radii (0.14, 0.14, 0.35) m). This module re-creates that experiment:

**Generator.** :func:`random_pair` draws two motion primitives and a transition window:

* primitive kinds (:data:`KINDS`), drawn uniformly: standing surface waves carried by a rectangular
  grid (``"wave-grid"``) or a radial mesh (``"wave-radial"``) with 1-3 modes ``mu = (mu1, mu2)``,
  frequencies from the dispersion relation (the lowest mode at 0.2-0.8 Hz) and sin/cos amplitude
  vectors in uniformly random 3D directions; rigid rotations (one angular rate about the body z axis) of
  concentric rings (``"rotation-rings"``), a sunflower disc (``"rotation-disc"``) and a helix on a
  tilted cone (``"rotation-cone"``, the paper's Fig. 3), tilted by a random angle about a random
  horizontal axis, spun to a random initial yaw, in a random direction;
* layout sizes fit the density of the paper's experiment: for 25 drones a 5 x 5 grid spanning 3-4 m
  per side, rings, discs and cones of radius 1-2 m; every horizontal length scales with the flight
  space (see :func:`default_space`: ``x, y`` scale with ``sqrt(N / 25)``, height stays 2 m), so 100
  drones fly in 10 m x 10 m x 2 m and 1000 in about 31.6 m x 31.6 m x 2 m;
* amplitudes and angular rates are drawn, then scaled down (never up) so that the analytic bounds
  on speed and acceleration stay below a random 40-95 % of the limits and the swept envelope stays
  0.15 m inside the box. The acceleration target is capped at 0.9 g as well: the primitive check
  refuses any primitive whose acceleration bound could reach free fall (tilt is then unbounded);
* timing: mp1 flies a 4-8 s window ending at ``t_s``, drawn uniformly in 10-40 s of show time (so
  the phase of every mode at the boundary is random); the transition lasts 2-8 s (uniform); mp2
  flies a 4-8 s window starting at ``t_e``; a window too short for the straight-line bound
  (:func:`required_duration`: the longest move of the min-total-distance assignment at half
  ``max_velocity`` on average and at half ``max_acceleration`` rest to rest) is lengthened to 1.1 times
  that bound and counted as a ``"window"`` rejection (at 25 drones this almost never happens; at 1000
  drones in 31.6 m x 31.6 m it is the rule, so the benchmark measures the planner, not infeasible draws);
* every primitive is valid by rejection: it must pass
  :func:`swarmchoreo.primitives.checks.check_primitive` (certified separation >= 1 under the radii
  it is generated for, inside the box, within the limits) over its window and the
  :data:`BOUNDARY_LEAD` (0.1 s) beyond it on the transition's side, whose motion a C^4 transition
  inherits at its ends (a pair closing in there dooms any transition). The kind is drawn first and kept; its
  parameters are redrawn until the check passes (at most ``max_attempts`` times). Rejections are
  counted by reason in :class:`GeneratorStats` and in every :class:`BenchCase`.

Generation limits (:func:`generation_limits`): the flight space as box, ``max_velocity`` 3 m/s,
``max_acceleration`` 12 m/s^2, no tilt or thrust limit. Two radius sets (:data:`RADII`): the paper's
simulation radii ``"sim"`` (0.14, 0.14, 0.35) m and its experiment radii ``"exp"`` (0.28, 0.28, 0.85) m.

**Reproducibility.** Case ``k`` of seed ``s`` is drawn from
``numpy.random.default_rng(SeedSequence(s, spawn_key=(k,)))``, i.e. the k-th child that
``SeedSequence(s).spawn`` would give, so :func:`case` re-creates any case of :func:`cases` alone,
byte for byte (the radii and drone count are part of the case definition). Case ``k`` under both radii
sets starts from the same stream: the cases agree until a draw is rejected under one set only.

**Runner.** :func:`run_benchmark` plans every case with every (backend, assignment) combination in a
``concurrent.futures.ProcessPoolExecutor`` (one BLAS/OpenMP thread per worker; ``workers=1`` runs in
process) and times :func:`swarmchoreo.plan_transition` alone with ``time.perf_counter``.
:meth:`BenchResult.table` summarizes success rate, median and 95th-percentile planning time, the
smallest separation of the successful plans and the failures by reason.

**Cost matrix.** :func:`cost_matrix_benchmark` times the closed-form N x N min-snap assignment cost
matrix and compares it, at a smaller N, with solving every pair's equality-constrained QP on its own
(one KKT solve per pair).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.distance import pdist

from swarmchoreo.core.errors import ChoreoError, PlanningError, PrimitiveError
from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits
from swarmchoreo.core.proof import Violation, ViolationKind
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning import plan_transition
from swarmchoreo.planning.basis import evaluation_matrix, snap_hessian
from swarmchoreo.planning.cost import min_snap_cost_matrix
from swarmchoreo.primitives import layouts
from swarmchoreo.primitives.checks import check_primitive
from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.primitives.rotation import rigid_rotation, rotation_matrix
from swarmchoreo.primitives.waves import WaveMode, surface_wave

RADII: dict[str, tuple[float, float, float]] = {
    "sim": (0.14, 0.14, 0.35),
    "exp": (0.28, 0.28, 0.85),
}
"""Collision ellipsoid radii (m) of the paper: simulation study (``"sim"``) and flight experiments (``"exp"``)."""

KINDS: tuple[str, ...] = ("wave-grid", "wave-radial", "rotation-rings", "rotation-disc", "rotation-cone")
"""Primitive kinds the generator draws from (uniformly)."""

REFERENCE_DRONES = 25
REFERENCE_SPACE = ((-2.5, -2.5, 0.0), (2.5, 2.5, 2.0))
"""The paper's flight space for 25 drones, m; other drone counts keep the density (x, y scale with sqrt(N/25))."""

MAX_VELOCITY = 3.0
"""Generation speed limit, m/s."""
MAX_ACCELERATION = 12.0
"""Generation acceleration limit, m/s^2."""
ACCELERATION_TARGET_CAP = 0.9 * GRAVITY
"""Primitives aim below this acceleration bound (m/s^2): the primitive check refuses a bound that could
reach free fall (0.95 g), where the tilt cannot be bounded."""

WALL_MARGIN = 0.15
"""Designed clearance (m) between the swept envelope of a primitive and the walls of the flight space."""

LAYOUT_SEPARATION = 1.3
"""Minimum static separation (ellipsoid units) a layout must have before it is set in motion."""

TRANSITION_DURATION = (2.0, 8.0)
"""Transition durations ``t_e - t_s`` are drawn uniformly in this range, s."""
WINDOW_DURATION = (4.0, 8.0)
"""Each primitive flies a window of this many seconds (uniform) before / after the transition."""
BOUNDARY_TIME = (10.0, 40.0)
"""``t_s`` is drawn uniformly in this range of show time, s (random phases at the boundary)."""

BOUNDARY_LEAD = 0.1
"""Seconds beyond its window, on the transition's side, over which a primitive is checked too: a
transition meets it with derivatives 0..4 equal, so its last instants follow the primitive's own
motion, and a pair that the primitive brings within the ellipsoid just before its window (drones
1.01 apart at ``t_e`` and 0.99 a tenth of a second earlier) dooms every transition into it."""

MAX_ATTEMPTS = 200
"""Draws of one primitive's parameters before the generator gives up on it."""

WINDOW_SPEED_FRACTION = 0.5
"""A transition window must let the longest move of an assignment (:func:`longest_move`) be flown on a straight line at
this fraction of ``max_velocity`` (average speed) ..."""
WINDOW_ACCELERATION_FRACTION = 0.5
"""... and, from rest to rest, at this fraction of ``max_acceleration`` (bang-bang: ``4 d / T^2``)."""
WINDOW_STRETCH = 1.1
"""A window too short for that bound is lengthened to this factor times the bound (t_e moves later)."""
MAX_WINDOW_STRETCHES = 8
"""Lengthenings of one window before the generator gives up on the case."""

ProgressCallback = Callable[[int, int], None]
"""``progress(done, total)``: called in the calling process after each planned case, counts in plans."""


# --------------------------------------------------------------------------------------------------
# Generator
# --------------------------------------------------------------------------------------------------
@dataclass
class GeneratorStats:
    """Counts of the rejection sampling: accepted primitives per kind and rejected draws per
    ``(kind, reason)``. Reasons are short tags: ``separation``, ``speed``, ``acceleration``, ``box``,
    ``free-fall``, ``tilt``, ``thrust`` (from the primitive check), ``boundary-approach`` (the check
    fails only in the :data:`BOUNDARY_LEAD` beyond the window, on the transition's side), ``layout``
    (static spacing too small before any motion) and ``box-fit`` (the swept envelope cannot be placed
    inside the space). Transition windows too short for the straight-line bound
    (:func:`required_duration`) are counted under kind ``"window"`` with reason ``window-speed`` or
    ``window-acceleration`` (the binding one)."""

    accepted: Counter[str] = field(default_factory=Counter)
    rejected: Counter[tuple[str, str]] = field(default_factory=Counter)

    @property
    def n_accepted(self) -> int:
        return int(sum(self.accepted.values()))

    @property
    def n_rejected(self) -> int:
        return int(sum(self.rejected.values()))

    @property
    def rejection_rate(self) -> float:
        """Rejected draws over all draws (0 when nothing was drawn)."""
        total = self.n_accepted + self.n_rejected
        return self.n_rejected / total if total else 0.0

    def merge(self, other: GeneratorStats) -> None:
        """Add another tally to this one (in place)."""
        self.accepted.update(other.accepted)
        self.rejected.update(other.rejected)

    def by_reason(self) -> dict[str, int]:
        """Rejected draws per reason, over all kinds."""
        out: Counter[str] = Counter()
        for (_, reason), count in self.rejected.items():
            out[reason] += count
        return dict(out.most_common())

    def to_dict(self) -> dict[str, Any]:
        return {
            "accepted": dict(sorted(self.accepted.items())),
            "rejected": {f"{k}/{r}": c for (k, r), c in sorted(self.rejected.items())},
            "rejected_by_reason": self.by_reason(),
            "rejection_rate": self.rejection_rate,
        }


@dataclass(frozen=True)
class BenchCase:
    """One benchmark transition: fly ``mp1`` until ``start`` (``t_s``, = ``mp1.end``), transition, fly
    ``mp2`` from ``end`` (``t_e``, = ``mp2.start``). ``seed``/``index`` re-create it with :func:`case`
    (``seed`` is None when it was drawn from a caller's generator). ``kinds`` are the primitive kinds,
    ``rejections`` the number of rejected draws it took, ``collision`` and ``limits`` what both
    primitives were validated against (and what the planner is asked to respect)."""

    mp1: MotionPrimitive
    mp2: MotionPrimitive
    start: float
    end: float
    seed: int | None
    index: int = 0
    kinds: tuple[str, str] = ("", "")
    rejections: int = 0
    collision: Ellipsoid = field(default_factory=lambda: Ellipsoid(RADII["sim"]))
    limits: Limits | None = None

    @property
    def duration(self) -> float:
        """Transition duration ``t_e - t_s``, s."""
        return self.end - self.start

    @property
    def n_drones(self) -> int:
        return self.mp1.n_drones


class _Reject(Exception):
    """A draw that cannot work, caught before the (expensive) primitive check."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class _Context:
    n: int
    lo: FloatArray
    hi: FloatArray
    scale: float  # horizontal length scale relative to the 5 m reference space
    limits: Limits
    collision: Ellipsoid
    start: float
    end: float

    @property
    def mid(self) -> FloatArray:
        return np.asarray(0.5 * (self.lo + self.hi))

    @property
    def v_cap(self) -> float:
        return float(self.limits.max_velocity)

    @property
    def a_cap(self) -> float:
        return float(min(self.limits.max_acceleration, ACCELERATION_TARGET_CAP))


def default_space(n_drones: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Flight space ``(box_min, box_max)`` (m) with the paper's density: 5 m x 5 m x 2 m for 25 drones,
    ``x`` and ``y`` scaled by ``sqrt(n_drones / 25)``, height 0-2 m (100 drones: 10 m x 10 m)."""
    n = _count(n_drones, "n_drones")
    half = 2.5 * math.sqrt(n / REFERENCE_DRONES)
    return (-half, -half, 0.0), (half, half, 2.0)


def generation_limits(space: tuple[ArrayLike, ArrayLike] | None = None, *, n_drones: int = 25) -> Limits:
    """The limits primitives are generated under: box = ``space`` (default :func:`default_space`),
    ``max_velocity`` 3 m/s, ``max_acceleration`` 12 m/s^2, no tilt or thrust limit."""
    lo, hi = default_space(n_drones) if space is None else space
    return Limits(box_min=lo, box_max=hi, max_velocity=MAX_VELOCITY, max_acceleration=MAX_ACCELERATION)


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise PrimitiveError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _as_ellipsoid(collision: Ellipsoid | str | ArrayLike) -> tuple[str, Ellipsoid]:
    """``"sim"``/``"exp"``, radii or an Ellipsoid -> (label, Ellipsoid)."""
    if isinstance(collision, Ellipsoid):
        ell = collision
    elif isinstance(collision, str):
        if collision not in RADII:
            raise PrimitiveError(f"unknown radii set {collision!r}; use one of {sorted(RADII)} or three radii in m")
        return collision, Ellipsoid(RADII[collision])
    else:
        ell = Ellipsoid(collision)
    for label, radii in RADII.items():
        if np.allclose(ell.radii, radii):
            return label, ell
    return "x".join(f"{r:g}" for r in ell.radii), ell


def _unit_vectors(rng: np.random.Generator, count: int) -> FloatArray:
    v = rng.normal(size=(count, 3))
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    return np.asarray(v / np.where(norm > 0, norm, 1.0))


def _min_separation(points: FloatArray, collision: Ellipsoid) -> float:
    if points.shape[0] < 2:
        return math.inf
    return float(np.min(pdist(points * collision.inverse)))


def _horizontal_spacing_needed(ctx: _Context) -> float:
    """Horizontal distance (m) two drones at equal height need for ``LAYOUT_SEPARATION``."""
    return LAYOUT_SEPARATION * max(ctx.collision.radii[0], ctx.collision.radii[1])


def _concentric_rings(
    rng: np.random.Generator, n: int, radius: float, spacing: float, *, with_center: bool
) -> FloatArray | None:
    """Horizontal concentric rings at radii ``radius k / K`` (k = 1..K) about the origin, point counts
    proportional to the radius so the spacing is even; ``K`` random among the counts whose ring and
    radial spacings both reach ``spacing``. None when no K works."""
    n_rings = n - 1 if with_center else n
    feasible = []
    for k in range(1, max(2, int(math.sqrt(n_rings)) + 2)):
        if radius / k < spacing:
            break
        if math.pi * radius * (k + 1) / max(n_rings, 1) >= spacing and (k > 1 or n_rings <= 64):
            feasible.append(k)
    if not feasible or n_rings < 1:
        return None
    k_rings = int(feasible[rng.integers(len(feasible))])
    weights = np.arange(1, k_rings + 1, dtype=float)
    counts = np.floor(n_rings * weights / weights.sum()).astype(int)
    counts[-1] += n_rings - int(counts.sum())  # the outer ring takes the remainder
    if np.any(counts < 1):
        return None
    parts = [np.zeros((1, 3))] if with_center else []
    for k, count in enumerate(counts, start=1):
        parts.append(layouts.ring(int(count), radius=radius * k / k_rings, center=(0.0, 0.0, 0.0),
                                  phase=float(rng.uniform(0, 2 * math.pi))))
    return np.concatenate(parts)


def _radial_mesh(rng: np.random.Generator, n: int, radius: float, spacing: float) -> FloatArray:
    """A radial mesh of ``n`` points about the origin at z = 0: :func:`swarmchoreo.primitives.layouts.radial`
    (constant points per ring) when a combination fits the spacing, else concentric rings with counts
    proportional to the radius."""
    combos = []
    for with_center in (True, False):
        m = n - int(with_center)
        for rings in range(2, m // 4 + 1):
            if m % rings:
                continue
            per_ring = m // rings
            inner = radius / rings
            if inner >= spacing and 2 * inner * math.sin(math.pi / per_ring) >= spacing:
                combos.append((rings, per_ring, with_center))
    if combos:
        rings, per_ring, with_center = combos[int(rng.integers(len(combos)))]
        twist = float(rng.uniform(-0.5, 0.5)) if rng.random() < 0.5 else 0.0
        return layouts.radial(rings, per_ring, radius=radius, center=(0.0, 0.0, 0.0), with_center=with_center,
                              twist=twist)
    pts = _concentric_rings(rng, n, radius, spacing, with_center=True)
    if pts is None:
        raise _Reject("layout")
    return pts


def _grid_shape(n: int) -> tuple[int, int] | None:
    """(rows, cols) with rows * cols = n, rows <= cols as close to square as possible; None if n is prime."""
    for rows in range(math.isqrt(n), 1, -1):
        if n % rows == 0:
            return rows, n // rows
    return None


def _draw_modes(rng: np.random.Generator, mu_max: int) -> list[tuple[int, int]]:
    count = int(rng.integers(1, 4))
    pool = [(a, b) for a in range(1, mu_max + 1) for b in range(1, mu_max + 1)]
    pick = rng.choice(len(pool), size=min(count, len(pool)), replace=False)
    return [pool[int(i)] for i in pick]


def _wave(rng: np.random.Generator, ctx: _Context, kind: str) -> MotionPrimitive:
    s = ctx.scale
    spacing = _horizontal_spacing_needed(ctx)
    height = float(ctx.mid[2] + rng.uniform(-0.2, 0.2) * (ctx.hi[2] - ctx.lo[2]))
    if kind == "wave-grid":
        shape = _grid_shape(ctx.n)
        if shape is None:
            raise _Reject("layout")
        rows, cols = shape
        width, depth = rng.uniform(3.0, 4.0, size=2) * s
        pts = layouts.grid(rows, cols, size=(float(width), float(depth)), center=(0.0, 0.0, 0.0))
        dx, dy = width / max(cols - 1, 1), depth / max(rows - 1, 1)
        margin = rng.uniform(0.0, 1.0, size=2) * np.array([dx, dy])
        extent = np.array([width, depth]) / 2 + margin
        label = f"{rows}x{cols} grid"
    else:
        radius = float(rng.uniform(1.5, 2.0) * s)
        pts = _radial_mesh(rng, ctx.n, radius, spacing)
        margin = np.full(2, rng.uniform(0.05, 0.5) * s)
        extent = radius + margin
        label = "radial mesh"
    if _min_separation(pts, ctx.collision) < LAYOUT_SEPARATION:
        raise _Reject("layout")
    offset = rng.uniform(-0.25, 0.25, size=2) * s
    pts = pts + np.array([ctx.mid[0] + offset[0], ctx.mid[1] + offset[1], height])
    size = (float(2 * extent[0]), float(2 * extent[1]))
    origin = (float(ctx.mid[0] + offset[0] - extent[0]), float(ctx.mid[1] + offset[1] - extent[1]))

    mu_max = min(6, 3 + int(s))
    mus = _draw_modes(rng, mu_max)
    f1 = float(rng.uniform(0.2, 0.8))  # Hz, the first mode's frequency; the others follow the dispersion relation
    speed = 2 * math.pi * f1 / (math.pi * math.hypot(mus[0][0] / size[0], mus[0][1] / size[1]))
    sin_dirs, cos_dirs = _unit_vectors(rng, len(mus)), _unit_vectors(rng, len(mus))
    sin_mag, cos_mag = rng.uniform(0.1, 0.6, size=len(mus)), rng.uniform(0.1, 0.6, size=len(mus))
    raw = [(tuple(sin_dirs[m] * sin_mag[m]), tuple(cos_dirs[m] * cos_mag[m])) for m in range(len(mus))]

    def build(factor: float) -> MotionPrimitive:
        modes = [WaveMode(mu=mu, sin_amplitude=tuple(factor * np.asarray(a)),  # type: ignore[arg-type]
                          cos_amplitude=tuple(factor * np.asarray(b)))  # type: ignore[arg-type]
                 for mu, (a, b) in zip(mus, raw, strict=True)]
        name = f"{kind}: {label}, modes {', '.join(f'({a},{b})' for a, b in mus)}, f1 {f1:.2f} Hz"
        return surface_wave(pts, size=size, origin=origin, modes=modes, speed=speed, start=ctx.start, end=ctx.end,
                            name=name, tolerance=1e-7)

    mp = build(1.0)
    factor = _limit_factor(rng, mp, ctx)
    return build(factor) if factor < 1.0 else mp


def _limit_factor(rng: np.random.Generator, mp: MotionPrimitive, ctx: _Context) -> float:
    """Largest amplitude scale <= 1 that keeps the speed/acceleration bounds under a random 40-95 % of the
    caps and the envelope ``WALL_MARGIN`` inside the box."""
    use = float(rng.uniform(0.4, 0.95))
    v = float(np.max(mp.norm_bound(1)))
    a = float(np.max(mp.norm_bound(2)))
    factor = 1.0
    if v > 0:
        factor = min(factor, use * ctx.v_cap / v)
    if a > 0:
        factor = min(factor, use * ctx.a_cap / a)
    env = mp.amplitude_envelope(0)
    room = np.minimum(mp.center - ctx.lo, ctx.hi - mp.center) - WALL_MARGIN
    if np.any(room <= 0):
        raise _Reject("box-fit")
    moving = env > 0
    if np.any(moving):
        factor = min(factor, float(np.min(room[moving] / env[moving])))
    return factor


def _rotation(rng: np.random.Generator, ctx: _Context, kind: str) -> MotionPrimitive:
    s = ctx.scale
    spacing = _horizontal_spacing_needed(ctx)
    if kind == "rotation-rings":
        radius = float(rng.uniform(1.0, 2.0) * s)
        body = _concentric_rings(rng, ctx.n, radius, spacing, with_center=False)
        if body is None:
            raise _Reject("layout")
        label = f"rings r={radius:.2f} m"
        max_tilt = 25.0
    elif kind == "rotation-disc":
        radius = float(rng.uniform(1.5, 2.0) * s)
        body = layouts.disc(ctx.n, radius=radius, center=(0.0, 0.0, 0.0))
        label = f"disc r={radius:.2f} m"
        max_tilt = 25.0
    else:
        base = float(rng.uniform(1.2, 2.0) * s)
        height = float(rng.uniform(0.6, 1.2))
        inner = float(rng.uniform(0.3, 0.5))  # the helix stops at this fraction of the base radius
        mid = 0.5 * (1.0 + inner) * base
        turns_visible = math.sqrt(ctx.n * (1.0 - inner) * base / (2 * math.pi * mid)) * float(rng.uniform(0.7, 1.1))
        # helix_on_cone spaces n_full points from base to apex; keep the first n (radius >= inner * base).
        n_full = max(ctx.n, math.ceil((ctx.n - 1) / (1.0 - inner)))
        turns = turns_visible * n_full / ctx.n
        body = layouts.helix_on_cone(n_full, base_radius=base, height=height * n_full / ctx.n, turns=turns,
                                     center=(0.0, 0.0, -height / 2), apex_up=bool(rng.random() < 0.5))[: ctx.n]
        body = body - np.array([0.0, 0.0, float(body[:, 2].mean())])  # the kept frustum centred at the origin
        label = f"helix on cone r={base:.2f} m, h={height:.2f} m, {turns_visible:.1f} turns"
        max_tilt = 30.0
    yaw = float(rng.uniform(0, 2 * math.pi))
    body = body @ rotation_matrix((0.0, 0.0, 1.0), yaw).T
    if _min_separation(body, ctx.collision) < LAYOUT_SEPARATION * 0.8:
        raise _Reject("layout")
    # Largest tilt whose swept height (bound: z extent cos + 2 r sin) fits between floor and ceiling.
    room = float(ctx.hi[2] - ctx.lo[2]) - 2 * WALL_MARGIN
    z_extent = float(np.ptp(body[:, 2]))
    r_axis = float(np.max(np.hypot(body[:, 0], body[:, 1])))
    angles = np.radians(np.linspace(0.0, max_tilt, 61))
    fits = angles[z_extent * np.cos(angles) + 2 * r_axis * np.sin(angles) <= room]
    if fits.size == 0:
        raise _Reject("box-fit")
    tilt_max = float(fits[-1])
    tilt_min = min(math.radians(10.0), 0.5 * tilt_max) if kind == "rotation-cone" else 0.0
    tilt = float(rng.uniform(tilt_min, tilt_max))
    axis_angle = float(rng.uniform(0, 2 * math.pi))
    orientation = rotation_matrix((math.cos(axis_angle), math.sin(axis_angle), 0.0), tilt)
    clockwise = bool(rng.random() < 0.5)
    if clockwise:  # spin the other way: the body z axis points down (rates stay positive)
        orientation = orientation @ rotation_matrix((1.0, 0.0, 0.0), math.pi)
    w_cap = min(ctx.v_cap / r_axis, math.sqrt(ctx.a_cap / r_axis))
    rate = float(rng.uniform(0.35, 0.95) * w_cap)
    name = (f"{kind}: {label}, tilt {math.degrees(tilt):.0f} deg, {rate / (2 * math.pi):.2f} Hz "
            f"{'clockwise' if clockwise else 'counter-clockwise'}")
    probe = rigid_rotation(body, origin=(0.0, 0.0, 0.0), angular_rate=rate, orientation=orientation,
                           start=ctx.start, end=ctx.end, name=name)
    env = probe.amplitude_envelope(0)
    low = np.min(probe.center - env, axis=0)
    high = np.max(probe.center + env, axis=0)
    first = ctx.lo + WALL_MARGIN - low
    last = ctx.hi - WALL_MARGIN - high
    if np.any(first > last):
        raise _Reject("box-fit")
    # Centre horizontally within the middle half of the free play; any height that fits.
    centre = 0.5 * (first + last)
    half = 0.5 * (last - first) * np.array([0.5, 0.5, 1.0])
    origin = centre + rng.uniform(-1.0, 1.0, size=3) * half
    return rigid_rotation(body, origin=tuple(origin), angular_rate=rate, orientation=orientation,
                          start=ctx.start, end=ctx.end, name=name)


def _violation_reason(v: Violation, window: tuple[float, float]) -> str:
    """The rejection tag of a primitive's first violation: its kind (``tilt`` not bounded because the
    thrust may vanish counts as ``free-fall``), or ``boundary-approach`` when it lies outside ``window``
    (in the checked lead beyond it)."""
    if v.time is not None and not window[0] <= v.time <= window[1]:
        return "boundary-approach"
    if v.kind is ViolationKind.TILT and not v.measured and v.value >= 90.0:
        return "free-fall"
    return str(v.kind)


def _available_kinds(n: int, kinds: Sequence[str]) -> list[str]:
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise PrimitiveError(f"unknown primitive kind(s) {unknown}; choose from {list(KINDS)}")
    out = [k for k in kinds if not (k == "wave-grid" and _grid_shape(n) is None)]
    if not out:
        raise PrimitiveError(f"no primitive kind of {list(kinds)} can place {n} drones")
    return out


def random_primitive(
    rng: np.random.Generator,
    *,
    n_drones: int,
    space_min: ArrayLike,
    space_max: ArrayLike,
    limits: Limits,
    collision: Ellipsoid,
    start: float,
    end: float,
    kinds: Sequence[str] = KINDS,
    max_attempts: int = MAX_ATTEMPTS,
    stats: GeneratorStats | None = None,
    check: bool = True,
    lead: tuple[float, float] = (0.0, 0.0),
) -> MotionPrimitive:
    """A random valid primitive for ``n_drones`` in the box ``[space_min, space_max]`` (m) over the window
    ``[start, end]`` (s), checked over ``[start - lead[0], end + lead[1]]`` (a violation outside the
    window is counted as ``boundary-approach``).

    The kind is drawn uniformly from ``kinds`` (the grid wave is skipped when ``n_drones`` is prime);
    its parameters are redrawn until :func:`~swarmchoreo.primitives.checks.check_primitive` passes under
    ``limits`` and ``collision`` (see the module docstring for the distributions). Each rejected draw is
    counted in ``stats`` (if given) under ``(kind, reason)``. Raises :class:`PrimitiveError` after
    ``max_attempts`` rejected draws. ``check=False`` skips the primitive check (only the cheap design
    rejections remain): for timing-only uses such as the cost-matrix benchmark, never for planning.
    """
    n = _count(n_drones, "n_drones")
    lo = np.asarray(space_min, dtype=float)
    hi = np.asarray(space_max, dtype=float)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
        raise PrimitiveError(f"space must be two 3-vectors with space_min < space_max, got {lo} and {hi}")
    ref = np.asarray(REFERENCE_SPACE[1]) - np.asarray(REFERENCE_SPACE[0])
    scale = float(min((hi[0] - lo[0]) / ref[0], (hi[1] - lo[1]) / ref[1]))
    ctx = _Context(n=n, lo=lo, hi=hi, scale=scale, limits=limits, collision=collision, start=float(start),
                   end=float(end))
    pool = _available_kinds(n, kinds)
    kind = pool[int(rng.integers(len(pool)))]
    tally = stats if stats is not None else GeneratorStats()
    reasons: Counter[str] = Counter()
    for _ in range(max_attempts):
        try:
            mp = _wave(rng, ctx, kind) if kind.startswith("wave") else _rotation(rng, ctx, kind)
        except _Reject as rej:
            reason = rej.reason
        else:
            checked = mp.over(start - lead[0], end + lead[1]) if any(lead) else mp
            result = check_primitive(checked, limits=limits, collision=collision) if check else None
            if result is None or result.safe:
                tally.accepted[kind] += 1
                return mp
            reason = _violation_reason(result.violations[0], (start, end))
        tally.rejected[(kind, reason)] += 1
        reasons[reason] += 1
    raise PrimitiveError(
        f"no valid {kind} primitive for {n} drones in {max_attempts} draws (rejections: "
        + ", ".join(f"{r} {c}" for r, c in reasons.most_common()) + ")"
    )


def random_pair(
    rng: np.random.Generator,
    *,
    n_drones: int = 25,
    space: tuple[ArrayLike, ArrayLike] | None = None,
    collision: Ellipsoid | str = "sim",
    limits: Limits | None = None,
    kinds: Sequence[str] = KINDS,
    max_attempts: int = MAX_ATTEMPTS,
    stats: GeneratorStats | None = None,
    seed: int | None = None,
    index: int = 0,
    check: bool = True,
) -> BenchCase:
    """A random transition problem: two valid primitives and the window ``[t_s, t_e]``.

    ``space`` defaults to :func:`default_space` of ``n_drones`` (the paper's 5 m x 5 m x 2 m for 25);
    ``limits`` to :func:`generation_limits` of that space; ``collision`` is an Ellipsoid, three radii or
    ``"sim"``/``"exp"`` (:data:`RADII`). ``t_s`` is uniform in 10-40 s, mp1 flies 4-8 s up to it, the
    transition lasts 2-8 s and mp2 flies 4-8 s from ``t_e``; a window shorter than
    :func:`required_duration` is lengthened (``t_e`` moves later, counted as a ``"window"`` rejection)
    until it is feasible by that bound. ``seed``/``index`` are only recorded in the
    returned case. Rejected draws are added to ``stats`` and counted in ``BenchCase.rejections``.
    ``check=False``: see :func:`random_primitive` (timing-only uses).
    """
    n = _count(n_drones, "n_drones")
    if space is None:
        space = default_space(n) if limits is None else (limits.box_min, limits.box_max)
    lo, hi = (np.asarray(v, dtype=float) for v in space)
    lim = limits if limits is not None else generation_limits((lo, hi))
    _, ell = _as_ellipsoid(collision)
    tally = GeneratorStats()
    t_s = float(rng.uniform(*BOUNDARY_TIME))
    t_e = t_s + float(rng.uniform(*TRANSITION_DURATION))
    w1, w2 = (float(v) for v in rng.uniform(*WINDOW_DURATION, size=2))
    common = dict(n_drones=n, space_min=lo, space_max=hi, limits=lim, collision=ell, kinds=kinds,
                  max_attempts=max_attempts, stats=tally, check=check)
    after, before = (0.0, BOUNDARY_LEAD), (BOUNDARY_LEAD, 0.0)  # the lead is on the transition's side
    mp1 = random_primitive(rng, start=t_s - w1, end=t_s, lead=after, **common)  # type: ignore[arg-type]
    mp2 = random_primitive(rng, start=t_e, end=t_e + w2, lead=before, **common)  # type: ignore[arg-type]
    p1 = mp1.evaluate(np.array([t_s]))[0]
    for _ in range(MAX_WINDOW_STRETCHES + 1):
        need, binding = required_duration(p1, mp2.evaluate(np.array([t_e]))[0], lim)
        if t_e - t_s >= need:
            break
        # Too short for the straight-line bound: lengthen the window (t_e later). The same primitive
        # flies the later window when its check covered every phase (periodic within its window);
        # otherwise the shifted window is checked again, and redrawn if it fails.
        tally.rejected[("window", binding)] += 1
        t_e = t_s + WINDOW_STRETCH * need
        shifted = mp2.over(t_e, t_e + w2)
        covered = mp2.period is not None and mp2.period <= mp2.duration
        if covered or not check or check_primitive(mp2.over(t_e - BOUNDARY_LEAD, t_e + w2), limits=lim,
                                                   collision=ell).safe:
            mp2 = shifted
        else:
            mp2 = random_primitive(rng, start=t_e, end=t_e + w2, lead=before, **common)  # type: ignore[arg-type]
    else:
        raise PrimitiveError(f"no transition window within {MAX_WINDOW_STRETCHES} lengthenings meets the "
                             f"straight-line bound (last needed {need:.2f} s)")
    if stats is not None:
        stats.merge(tally)
    return BenchCase(
        mp1=mp1, mp2=mp2, start=t_s, end=t_e, seed=seed, index=index,
        kinds=(mp1.name.split(":")[0], mp2.name.split(":")[0]), rejections=tally.n_rejected,
        collision=ell, limits=lim,
    )


def longest_move(start: ArrayLike, end: ArrayLike) -> float:
    """The longest move (m) of the assignment of ``start`` (N, 3) to ``end`` (N, 3) positions that
    minimizes the total distance (``scipy.optimize.linear_sum_assignment``). It is an actual
    assignment's longest move, so a window that lets it be flown lets that assignment be flown: an upper
    bound on the bottleneck (smallest possible longest move), which it usually equals or nearly equals."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    dist = cdist(np.asarray(start, dtype=float), np.asarray(end, dtype=float))
    if dist.size == 0:
        return 0.0
    rows, cols = linear_sum_assignment(dist)
    return float(dist[rows, cols].max())


def required_duration(start: ArrayLike, end: ArrayLike, limits: Limits) -> tuple[float, str]:
    """The shortest transition window (s) that the straight-line bound allows from positions ``start``
    (N, 3) to ``end`` (N, 3) under ``limits``, and which bound binds (``"window-speed"`` or
    ``"window-acceleration"``): with ``d`` the :func:`longest_move`, ``T >= d / (f_v v_max)`` and
    ``T >= 2 sqrt(d / (f_a a_max))`` (rest to rest), ``f_v`` = :data:`WINDOW_SPEED_FRACTION`,
    ``f_a`` = :data:`WINDOW_ACCELERATION_FRACTION`."""
    d = longest_move(start, end)
    t_v = d / (WINDOW_SPEED_FRACTION * float(limits.max_velocity))
    t_a = 2.0 * math.sqrt(d / (WINDOW_ACCELERATION_FRACTION * float(limits.max_acceleration)))
    return (t_v, "window-speed") if t_v >= t_a else (t_a, "window-acceleration")


def case_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index`` for ``seed``: ``default_rng(SeedSequence(seed, spawn_key=(index,)))``."""
    if index < 0:
        raise PrimitiveError(f"case index must be >= 0, got {index}")
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def case(
    index: int,
    *,
    seed: int,
    n_drones: int = 25,
    collision: Ellipsoid | str = "sim",
    space: tuple[ArrayLike, ArrayLike] | None = None,
    stats: GeneratorStats | None = None,
    check: bool = True,
) -> BenchCase:
    """Case ``index`` of :func:`cases` with the same ``seed``, ``n_drones``, ``collision`` and ``space``,
    drawn on its own (identical arrays). ``check=False``: see :func:`random_primitive`."""
    return random_pair(case_rng(seed, index), n_drones=n_drones, space=space, collision=collision, stats=stats,
                       seed=int(seed), index=int(index), check=check)


def cases(
    n_pairs: int,
    *,
    seed: int,
    n_drones: int = 25,
    collision: Ellipsoid | str = "sim",
    space: tuple[ArrayLike, ArrayLike] | None = None,
    first: int = 0,
    stats: GeneratorStats | None = None,
) -> list[BenchCase]:
    """Cases ``first .. first + n_pairs - 1`` for ``seed`` (each from its own spawned seed sequence)."""
    return [case(first + k, seed=seed, n_drones=n_drones, collision=collision, space=space, stats=stats)
            for k in range(_count(n_pairs, "n_pairs"))]


# --------------------------------------------------------------------------------------------------
# Runner
# --------------------------------------------------------------------------------------------------
BACKENDS: tuple[str, ...] = ("scp", "ipopt", "auto")
ASSIGNMENTS: tuple[str, ...] = ("min-snap", "euclidean")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS",
                    "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class BenchRow:
    """One planned transition. ``time_s`` is the wall time of ``plan_transition`` alone (s);
    ``min_separation`` the plan's reported minimum separation (ellipsoid units, NaN if unknown);
    ``reason`` the plan's :class:`~swarmchoreo.planning.outcome.FailureReason` value (``"ok"`` on success,
    ``"error: ..."`` when it raised, ``"generation: ..."`` when no case
    could be drawn). ``iterations``, ``peak_speed`` (m/s) and ``peak_acceleration`` (m/s^2) come from the
    plan report when it has them."""

    radii: str
    case: int
    backend: str
    assignment: str
    success: bool
    time_s: float
    min_separation: float
    reason: str
    n_drones: int
    duration: float
    kinds: str
    rejections: int
    iterations: int | None = None
    peak_speed: float = math.nan
    peak_acceleration: float = math.nan


@dataclass(frozen=True)
class GroupSummary:
    """Figures of one (radii, backend, assignment) group. Times (s) are over every plan of the group;
    ``min_separation`` is the smallest over the successful plans (NaN if none)."""

    radii: str
    backend: str
    assignment: str
    plans: int
    successes: int
    time_median: float
    time_p95: float
    min_separation: float
    failures: dict[str, int]

    @property
    def success_rate(self) -> float:
        return self.successes / self.plans if self.plans else 0.0


@dataclass(frozen=True)
class CostMatrixBenchmark:
    """Timing of the closed-form min-snap cost matrix (s): ``matrix_time_large`` at ``n_large`` drones and,
    at ``n_small``, ``matrix_time_small`` against ``pairwise_time_small`` (one equality-constrained QP per
    drone pair solved through its own KKT system). ``max_relative_difference`` compares the two at
    ``n_small`` (relative to the largest cost)."""

    n_large: int
    matrix_time_large: float
    n_small: int
    matrix_time_small: float
    pairwise_time_small: float
    max_relative_difference: float
    function: str

    @property
    def speedup(self) -> float:
        """``pairwise_time_small / matrix_time_small``."""
        return self.pairwise_time_small / self.matrix_time_small if self.matrix_time_small > 0 else math.inf


@dataclass(frozen=True)
class BenchResult:
    """All rows of a :func:`run_benchmark` run (sorted by radii, case, backend, assignment), the
    generation tallies per radii label, the run's configuration and, optionally, a cost-matrix benchmark."""

    rows: tuple[BenchRow, ...]
    generation: dict[str, GeneratorStats]
    config: dict[str, Any]
    wall_time_s: float
    cost_matrix: CostMatrixBenchmark | None = None

    def summaries(self) -> list[GroupSummary]:
        """One :class:`GroupSummary` per (radii, backend, assignment), in run order."""
        groups: dict[tuple[str, str, str], list[BenchRow]] = {}
        for row in self.rows:
            groups.setdefault((row.radii, row.backend, row.assignment), []).append(row)
        out = []
        for (radii, backend, assignment), rows in groups.items():
            times = np.array([r.time_s for r in rows if math.isfinite(r.time_s)])
            seps = [r.min_separation for r in rows if r.success and math.isfinite(r.min_separation)]
            fails = Counter(reason_category(r.reason or "unknown") for r in rows if not r.success)
            out.append(GroupSummary(
                radii=radii, backend=backend, assignment=assignment, plans=len(rows),
                successes=sum(r.success for r in rows),
                time_median=float(np.median(times)) if times.size else math.nan,
                time_p95=float(np.percentile(times, 95)) if times.size else math.nan,
                min_separation=float(min(seps)) if seps else math.nan,
                failures=dict(fails.most_common()),
            ))
        return out

    def table(self) -> Any:
        """The summary as a ``rich.table.Table``."""
        from rich.table import Table

        cfg = self.config
        table = Table(title=f"Transition planning: {cfg.get('pairs')} pairs x {cfg.get('drones')} drones, "
                            f"seed {cfg.get('seed')}, {cfg.get('workers')} worker(s)")
        for name, justify in (("radii", "left"), ("backend", "left"), ("assignment", "left"), ("plans", "right"),
                              ("success", "right"), ("median s", "right"), ("p95 s", "right"),
                              ("min sep", "right"), ("failures by reason", "left")):
            table.add_column(name, justify=justify)  # type: ignore[arg-type]
        for g in self.summaries():
            table.add_row(g.radii, g.backend, g.assignment, str(g.plans), f"{100 * g.success_rate:.1f} %",
                          _fmt(g.time_median, 3), _fmt(g.time_p95, 3), _fmt(g.min_separation, 3),
                          _failures_text(g.failures))
        return table

    def generation_table(self) -> Any:
        """Rejection sampling figures per radii set as a ``rich.table.Table``."""
        from rich.table import Table

        table = Table(title="Generation (rejection sampling: check_primitive; windows: straight-line bound)")
        for name in ("radii", "accepted", "rejected", "rejection rate", "rejections by reason", "kinds accepted"):
            table.add_column(name)
        for label, stats in self.generation.items():
            table.add_row(label, str(stats.n_accepted), str(stats.n_rejected), f"{100 * stats.rejection_rate:.1f} %",
                          _failures_text(stats.by_reason()),
                          ", ".join(f"{k} {c}" for k, c in sorted(stats.accepted.items())))
        return table

    def cost_matrix_text(self) -> str:
        """The cost-matrix benchmark in one paragraph ("" when it was not run)."""
        cm = self.cost_matrix
        if cm is None:
            return ""
        return (f"Min-snap cost matrix ({cm.function}): N={cm.n_large}: {cm.matrix_time_large * 1e3:.1f} ms; "
                f"N={cm.n_small}: {cm.matrix_time_small * 1e3:.2f} ms vs {cm.pairwise_time_small:.3f} s for "
                f"{cm.n_small ** 2} per-pair KKT solves -> {cm.speedup:.0f}x faster "
                f"(max relative difference {cm.max_relative_difference:.1e})")

    def text(self) -> str:
        """Plain-text rendering of the tables (for logs)."""
        from rich.console import Console

        console = Console(width=160, record=True, file=open(os.devnull, "w"))
        try:
            self.render(console)
            return console.export_text()
        finally:
            console.file.close()

    def render(self, console: Any) -> None:
        """Print the tables (and the cost-matrix line) on a ``rich.console.Console``."""
        console.print(self.table())
        console.print(self.generation_table())
        if self.cost_matrix is not None:
            console.print(self.cost_matrix_text())
        console.print(f"planning wall time {self.wall_time_s:.1f} s")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary: config, summaries, generation tallies, cost matrix and every row."""
        def clean(value: Any) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                return None
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            if isinstance(value, (list, tuple)):
                return [clean(v) for v in value]
            return value

        summaries = []
        for g in self.summaries():
            d = asdict(g)
            d["success_rate"] = g.success_rate
            summaries.append(d)
        cm = None
        if self.cost_matrix is not None:
            cm = asdict(self.cost_matrix)
            cm["speedup"] = self.cost_matrix.speedup
        return clean({
            "config": self.config,
            "wall_time_s": self.wall_time_s,
            "summaries": summaries,
            "generation": {k: v.to_dict() for k, v in self.generation.items()},
            "cost_matrix": cm,
            "rows": [asdict(r) for r in self.rows],
        })


def reason_category(reason: str) -> str:
    """The category of a row's failure for counting: the plan's :class:`FailureReason` value (the row
    stores it as its ``reason``); a crash counts as ``"error: <exception type>"``, a case that could not
    be drawn as ``"generation failed"``."""
    if reason.startswith("error: "):
        return "error: " + reason[len("error: "):].split(":")[0]
    if reason.startswith("generation: "):
        return "generation failed"
    return reason.strip() or "unknown"


def _fmt(value: float, digits: int) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def _failures_text(failures: Mapping[str, int]) -> str:
    return "; ".join(f"{reason}: {count}" for reason, count in failures.items()) or "-"


@dataclass(frozen=True)
class _Task:
    seed: int
    index: int
    n_drones: int
    radii_label: str
    radii: tuple[float, float, float]
    combos: tuple[tuple[str, str], ...]
    plan_options: tuple[tuple[str, Any], ...]


def _report_value(report: Any, *names: str) -> Any:
    for name in names:
        if report is None:
            return None
        value = report.get(name) if isinstance(report, Mapping) else getattr(report, name, None)
        if value is not None:
            return value
    return None


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _plan_case(task: _Task) -> tuple[list[BenchRow], GeneratorStats]:
    """Worker body: draw case ``task.index`` and plan it with every (backend, assignment) combination."""
    stats = GeneratorStats()
    try:
        bench = case(task.index, seed=task.seed, n_drones=task.n_drones, collision=Ellipsoid(task.radii), stats=stats)
    except ChoreoError as exc:
        rows = [BenchRow(radii=task.radii_label, case=task.index, backend=b, assignment=a, success=False,
                         time_s=math.nan, min_separation=math.nan, reason=f"generation: {exc}",
                         n_drones=task.n_drones, duration=math.nan, kinds="", rejections=stats.n_rejected)
                for b, a in task.combos]
        return rows, stats
    options = dict(task.plan_options)
    limits = bench.limits if bench.limits is not None else generation_limits(n_drones=task.n_drones)
    rows = []
    for backend, assignment in task.combos:
        report: Any = None
        t0 = time.perf_counter()
        try:
            plan = plan_transition(bench.mp1, bench.mp2, start=bench.start, end=bench.end, limits=limits,
                                   collision=bench.collision, backend=backend, assignment=assignment,
                                   seed=task.seed, **options)
        except Exception as exc:  # a crash of one plan is a benchmark result, not the end of the run
            elapsed = time.perf_counter() - t0
            success, reason = False, f"error: {type(exc).__name__}: {exc}"[:200]
        else:
            elapsed = time.perf_counter() - t0
            report = getattr(plan, "report", None)
            success = bool(plan.success)
            failure = _report_value(report, "failure")
            reason = "ok" if success else str(failure) if failure is not None else "unknown"
        iterations = _report_value(report, "iterations")
        rows.append(BenchRow(
            radii=task.radii_label, case=task.index, backend=backend, assignment=assignment, success=success,
            time_s=elapsed, min_separation=_float(_report_value(report, "min_separation")), reason=reason,
            n_drones=bench.n_drones, duration=bench.duration, kinds=" -> ".join(bench.kinds),
            rejections=bench.rejections,
            iterations=int(iterations) if isinstance(iterations, (int, np.integer)) else None,
            peak_speed=_float(_report_value(report, "peak_speed")),
            peak_acceleration=_float(_report_value(report, "peak_acceleration")),
        ))
    return rows, stats


def _single_thread_env() -> None:
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"


@contextmanager
def _thread_limited_environment() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 while worker processes are started (and restore them)."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    _single_thread_env()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _radii_sets(radii: str | Ellipsoid | Sequence[Any]) -> list[tuple[str, tuple[float, float, float]]]:
    if isinstance(radii, str):
        labels: Sequence[Any] = list(RADII) if radii == "both" else [radii]
    elif isinstance(radii, Ellipsoid):
        labels = [radii]
    else:
        items = list(radii)
        labels = [items] if len(items) == 3 and all(isinstance(v, (int, float)) for v in items) else items
    out = []
    for item in labels:
        try:
            label, ell = _as_ellipsoid(item)
        except ChoreoError as exc:
            raise PlanningError(f"bad radii {item!r}: {exc}") from None
        out.append((label, ell.radii))
    return out


def _names(value: str | Sequence[str], allowed: Sequence[str], what: str, expand: Sequence[str]) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else list(value)
    out: list[str] = []
    for item in items:
        for name in (expand if item == "all" else [item]):
            if name not in allowed:
                raise PlanningError(f"unknown {what} {name!r}; use one of {[*allowed, 'all']}")
            if name not in out:
                out.append(name)
    return tuple(out)


def _collect_all(executor: Executor, tasks: list[_Task],
                 collect: Callable[[list[BenchRow], GeneratorStats, str], None]) -> None:
    """Plan every task on ``executor``, collecting each as it finishes."""
    pending: dict[Future[tuple[list[BenchRow], GeneratorStats]], _Task] = {
        executor.submit(_plan_case, task): task for task in tasks
    }
    while pending:
        finished, _ = wait(pending, return_when=FIRST_COMPLETED)
        for fut in finished:
            task = pending.pop(fut)
            collect(*fut.result(), task.radii_label)


def run_benchmark(
    *,
    pairs: int,
    drones: int = 25,
    radii: str | Ellipsoid | Sequence[Any] = "both",
    backends: str | Sequence[str] = ("auto",),
    assignments: str | Sequence[str] = ("min-snap",),
    workers: int = 1,
    seed: int = 0,
    progress: ProgressCallback | None = None,
    first: int = 0,
    plan_options: Mapping[str, Any] | None = None,
    executor: Executor | None = None,
) -> BenchResult:
    """Plan cases ``first .. first + pairs - 1`` of every radii set with every (backend, assignment).

    ``radii``: ``"sim"``, ``"exp"``, ``"both"``, an Ellipsoid, three radii, or a list of those.
    ``backends``/``assignments``: names accepted by :func:`swarmchoreo.plan_transition` (``"all"``
    expands to every one). Each case is drawn in the worker that plans it (:func:`case` with ``seed``).
    ``workers > 1`` uses a ``ProcessPoolExecutor`` whose processes are spawned with one BLAS/OpenMP thread
    each (a calling script needs the ``if __name__ == "__main__":`` guard); ``workers = 1`` plans in this
    process; ``executor`` (a ``concurrent.futures`` executor, such as a Dask client's
    ``get_executor()``) plans the cases on it instead, whatever ``workers`` says. The rows do not
    depend on where a case is planned (each is drawn from its own seed), only their timings.
    Only ``plan_transition`` is timed (``time.perf_counter``).
    ``plan_options`` are passed on to ``plan_transition`` (e.g. ``degree``, ``samples``).
    ``progress(done, total)`` is called here after each case, in plans.
    """
    try:
        n_pairs = _count(pairs, "pairs")
        n_drones = _count(drones, "drones")
        n_workers = _count(workers, "workers")
    except PrimitiveError as exc:
        raise PlanningError(str(exc)) from None
    if first < 0:
        raise PlanningError(f"first case index must be >= 0, got {first}")
    sets = _radii_sets(radii)
    backend_names = _names(backends, BACKENDS, "backend", ("scp", "ipopt"))
    assignment_names = _names(assignments, ASSIGNMENTS, "assignment", ASSIGNMENTS)
    combos = tuple((b, a) for b in backend_names for a in assignment_names)
    options = tuple(sorted((plan_options or {}).items()))
    tasks = [_Task(seed=int(seed), index=first + k, n_drones=n_drones, radii_label=label, radii=r, combos=combos,
                   plan_options=options)
             for label, r in sets for k in range(n_pairs)]
    total = len(tasks) * len(combos)
    generation = {label: GeneratorStats() for label, _ in sets}
    collected: list[BenchRow] = []
    done = 0
    t0 = time.perf_counter()

    def collect(rows: list[BenchRow], stats: GeneratorStats, label: str) -> None:
        nonlocal done
        collected.extend(rows)
        generation[label].merge(stats)
        done += len(rows)
        if progress is not None:
            progress(done, total)

    if progress is not None:
        progress(0, total)
    if executor is not None:
        _collect_all(executor, tasks, collect)
    elif n_workers == 1:
        for task in tasks:
            collect(*_plan_case(task), task.radii_label)
    else:
        # "spawn": a fresh interpreter reads the thread variables before numpy loads its BLAS (a forked
        # child would inherit the parent's BLAS thread pool).
        context = multiprocessing.get_context("spawn")
        with _thread_limited_environment(), ProcessPoolExecutor(max_workers=n_workers, mp_context=context,
                                                               initializer=_single_thread_env) as pool:
            _collect_all(pool, tasks, collect)
    order = {label: k for k, (label, _) in enumerate(sets)}
    bk = {b: k for k, b in enumerate(backend_names)}
    ak = {a: k for k, a in enumerate(assignment_names)}
    collected.sort(key=lambda r: (order[r.radii], r.case, bk[r.backend], ak[r.assignment]))
    config = {
        "pairs": n_pairs, "drones": n_drones, "seed": int(seed), "workers": n_workers, "first": first,
        "radii": {label: list(r) for label, r in sets}, "backends": list(backend_names),
        "assignments": list(assignment_names), "plan_options": dict(options),
        "space": [list(v) for v in default_space(n_drones)],
        "limits": {"max_velocity": MAX_VELOCITY, "max_acceleration": MAX_ACCELERATION},
        "cpu_count": os.cpu_count(), "numpy": np.__version__,
    }
    return BenchResult(rows=tuple(collected), generation=generation, config=config,
                       wall_time_s=time.perf_counter() - t0)


# --------------------------------------------------------------------------------------------------
# Cost matrix
# --------------------------------------------------------------------------------------------------
def _boundary_derivatives(bench: BenchCase) -> tuple[FloatArray, FloatArray]:
    """Derivatives 0..4 of mp1 at ``t_s`` and mp2 at ``t_e``, each (5, N, 3)."""
    start = np.stack([bench.mp1.evaluate(bench.start, k) for k in range(5)])
    end = np.stack([bench.mp2.evaluate(bench.end, k) for k in range(5)])
    return np.asarray(start), np.asarray(end)


def _cost_matrix_function() -> tuple[Callable[..., FloatArray], str]:
    return min_snap_cost_matrix, "swarmchoreo.planning.cost.min_snap_cost_matrix"


def pairwise_min_snap_costs(start_derivs: FloatArray, end_derivs: FloatArray, *, duration: float,
                            degree: int = 14) -> FloatArray:
    """Reference (N, N) min-snap cost matrix (m^2/s^7), one KKT solve per (alpha, beta) pair.

    For every pair, minimizes ``int_0^1 ||c''''(tau)||^2 dtau`` over the Bernstein control points ``c``
    of a degree-``degree`` curve subject to the 10 boundary conditions (tau-derivatives 0..4 of both
    ends, ``s_k = T^k x^(k)``), by solving ``[[2H, A^T], [A, 0]] [c; lambda] = [0; d]`` for the three axes
    at once, and scales the optimum by ``T^-7``. Slow on purpose: the baseline of the closed form."""
    p = degree
    h = np.asarray(snap_hessian(p))
    a = np.vstack([evaluation_matrix(p, k, (0.0,)) for k in range(5)] + [evaluation_matrix(p, k, (1.0,))
                                                                          for k in range(5)])
    nvar, ncon = p + 1, a.shape[0]
    kkt = np.zeros((nvar + ncon, nvar + ncon))
    kkt[:nvar, :nvar] = 2.0 * h
    kkt[:nvar, nvar:] = a.T
    kkt[nvar:, :nvar] = a
    scale = duration ** np.arange(5)
    s = start_derivs * scale[:, None, None]  # (5, N, 3)
    e = end_derivs * scale[:, None, None]
    n = s.shape[1]
    out = np.empty((n, n))
    rhs = np.zeros((nvar + ncon, 3))
    for i in range(n):
        rhs[nvar : nvar + 5] = s[:, i]
        for j in range(n):
            rhs[nvar + 5 :] = e[:, j]
            c = np.linalg.solve(kkt, rhs)[:nvar]
            out[i, j] = float(np.einsum("pa,pq,qa->", c, h, c))
    return out / duration**7


def cost_matrix_benchmark(*, n_large: int = 1000, n_small: int = 100, seed: int = 0, degree: int = 14,
                          repeats: int = 3) -> CostMatrixBenchmark:
    """Time the planner's closed-form cost matrix at ``n_large`` drones (best of ``repeats``), and at
    ``n_small`` both it and :func:`pairwise_min_snap_costs` on the boundary derivatives of case 0 of
    ``seed`` (sim radii, default space for that N). The cases are drawn without the primitive check
    (``check=False``): the cost matrix does not depend on validity, and checking 1000-drone rotations
    takes long."""
    func, name = _cost_matrix_function()

    def best(fn: Callable[[], Any]) -> float:
        times = []
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    large = case(0, seed=seed, n_drones=_count(n_large, "n_large"), check=False)
    s_l, e_l = _boundary_derivatives(large)
    t_large = best(lambda: func(s_l, e_l, duration=large.duration, degree=degree))
    small = case(0, seed=seed, n_drones=_count(n_small, "n_small"), check=False)
    s_s, e_s = _boundary_derivatives(small)
    t_small = best(lambda: func(s_s, e_s, duration=small.duration, degree=degree))
    fast = func(s_s, e_s, duration=small.duration, degree=degree)
    t0 = time.perf_counter()
    slow = pairwise_min_snap_costs(s_s, e_s, duration=small.duration, degree=degree)
    t_pairs = time.perf_counter() - t0
    rel = float(np.max(np.abs(fast - slow)) / max(float(np.max(np.abs(slow))), 1e-300))
    return CostMatrixBenchmark(n_large=n_large, matrix_time_large=t_large, n_small=n_small,
                               matrix_time_small=t_small, pairwise_time_small=t_pairs,
                               max_relative_difference=rel, function=name)


# --------------------------------------------------------------------------------------------------
# Command-line entry
# --------------------------------------------------------------------------------------------------
def _default_progress(stack: ExitStack) -> ProgressCallback:
    """The benchmark's own progress display, kept open on ``stack``: a bar on a terminal (stderr), a line
    per 5 % of the plans when stderr is piped to a log."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if not Console(stderr=True).is_terminal:
        started = time.perf_counter()

        def line(done: int, total: int) -> None:
            if done == total or done % max(1, total // 20) == 0:
                print(f"planning: {done}/{total} plans ({time.perf_counter() - started:.0f} s)", file=sys.stderr,
                      flush=True)

        return line
    bar = stack.enter_context(Progress(TextColumn("planning"), BarColumn(), MofNCompleteColumn(),
                                       TimeElapsedColumn(), console=Console(stderr=True), transient=True))
    task_id = bar.add_task("plans", total=None)

    def update(done: int, total: int) -> None:
        bar.update(task_id, completed=done, total=total)

    return update


def main_cli(
    pairs: int = 50,
    drones: int = 25,
    workers: int = 1,
    *,
    radii: str = "both",
    backend: str | Sequence[str] = "auto",
    assignment: str | Sequence[str] = "min-snap",
    seed: int = 0,
    json_path: str | Path | None = None,
    cost_matrix: bool = True,
    cost_matrix_sizes: tuple[int, int] = (1000, 100),
    progress: ProgressCallback | None = None,
    console: Any = None,
    executor: Executor | None = None,
) -> BenchResult:
    """Run the benchmark, print its tables on ``console`` (a ``rich.console.Console``; default stdout) and
    write the JSON of :meth:`BenchResult.to_dict` to ``json_path`` if given (overwriting it).

    ``radii``: ``sim``/``exp``/``both``; ``backend``: ``scp``/``ipopt``/``auto``/``all`` (scp and ipopt)
    or a list of those; ``assignment``: ``min-snap``/``euclidean``/``all`` or a list. Without a ``progress``
    callback a bar is shown on stderr, or a line per 5 % of the plans when stderr is not a terminal.
    ``cost_matrix`` adds the cost-matrix benchmark at ``cost_matrix_sizes`` (large N, small N for the
    per-pair comparison); ``executor`` as in :func:`run_benchmark`."""
    from rich.console import Console

    out = console if console is not None else Console(width=None if sys.stdout.isatty() else 200)
    with ExitStack() as stack:
        result = run_benchmark(pairs=pairs, drones=drones, radii=radii, backends=backend, assignments=assignment,
                               workers=workers, seed=seed, progress=progress or _default_progress(stack),
                               executor=executor)
    if cost_matrix:
        large, small = cost_matrix_sizes
        result = BenchResult(rows=result.rows, generation=result.generation, config=result.config,
                             wall_time_s=result.wall_time_s,
                             cost_matrix=cost_matrix_benchmark(n_large=large, n_small=small, seed=seed))
    result.render(out)
    if json_path is not None:
        path = Path(json_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        from swarmchoreo.core.files import write_text_atomic
        from swarmchoreo.core.jsonio import dumps

        write_text_atomic(path, dumps(result.to_dict(), indent=1) + "\n", overwrite=True)
        out.print(f"wrote {path}")
    return result
