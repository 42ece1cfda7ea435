"""The one certified engine: every safety figure of any swarm trajectory that can bound itself.

A trajectory qualifies (:class:`BoundedTrajectory`) when, besides paired evaluation ``sample``, it
gives bounds valid over its whole window ``[start, end]``: a position box per drone, per-axis and
norm bounds of its derivatives, and a bound on the norm of the relative derivative of two drones.
Motion primitives bound themselves analytically (sum over modes of ``w^k sqrt(|A|^2 + |B|^2)``),
Bernstein polynomials by the convex hull of their control points.

From those bounds :func:`check_trajectory` proves, with :func:`swarmchoreo.core.certify.certified_minimum`,
one small function per figure:

- minimum pairwise separation ``||E^-1 (x_i - x_j)||`` (:func:`separation_figures`; the squared
  distance is refined with Lipschitz and curvature bounds), over candidate pairs whose position boxes
  come within ``SEPARATION_REPORT_CAP`` radii (others are farther than that: the figure is capped
  there); the per-pair proven bound and sampled minimum are kept (:class:`PairSeparations`), which is
  what the planner's collision resolution works from;
- peak speed and acceleration (upper bounds; Lipschitz = acceleration and jerk bounds);
- peak collective thrust ``m ||a + g e_z||`` and tilt (angle of ``a + g e_z`` from vertical; its rate
  is at most ``|jerk| / |a + g e_z|``, bounded while the acceleration stays below g);
- the margin to the walls of the flight box (lower bound; Lipschitz = per-axis speed bound);
- and, at the joint of two trajectories, the continuity of derivatives 0..4 (:func:`continuity_check`,
  one metric and one tolerance, ``CONTINUITY_TOLERANCE``).

Every failed requirement is a :class:`Violation` record. Its ``value`` is either *measured* (a sampled
value that the trajectory really attains: the requirement is refuted) or only a certified *bound* that
could not be tightened below the limit (the requirement is not proven); messages say which.

Periodic trajectories (:class:`PeriodicTrajectory`, e.g. motion primitives whose frequencies have
rational ratios) are proven over one period when their window is longer: every phase of the motion
occurs within one period, so the figures over one period are the figures over the whole window.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.certify import CertifiedMinimum, certified_minimum, overlapping_pairs
from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits
from swarmchoreo.core.neighbours import pairs_within
from swarmchoreo.core.types import FloatArray, IntArray, drone_name

SEPARATION_REPORT_CAP = 3.0
"""Pairs whose position boxes stay this many ellipsoid radii apart on some axis are not examined:
the reported minimum separation is exact below this value and means "at least this" at it."""

SEPARATION_TOLERANCE = 1e-4
"""Accuracy of the certified minimum of the squared separation (ellipsoid units squared)."""

TILT_TOLERANCE_DEG = 0.05
"""Accuracy of the certified peak tilt: the bound is at most about this far above the true peak."""

MIN_THRUST = 0.05 * GRAVITY
"""Thrust per kg (m/s^2) below which the thrust direction, hence the tilt, cannot be bounded: a
trajectory whose ``a_z + g`` may fall this low fails the tilt check, with or without a tilt limit."""

BOX_TOLERANCE = 1e-6
"""Metres a proven box margin may fall below zero and still pass: a drone resting exactly on the
floor of the box (a home position at z = box_min) touches the wall, which bisection can only prove
up to a tolerance."""

LIMIT_RTOL = 1e-9
"""Relative slack of the speed, acceleration, tilt and thrust limits: a figure passes when it is at
most ``limit * (1 + LIMIT_RTOL)`` (a primitive flown exactly at its limit is proven, not refuted by
rounding)."""

CONTINUITY_TOLERANCE = 1e-9
"""Largest relative jump of derivatives 0..4 accepted where two trajectories meet (the metric is
:func:`continuity_error`)."""


class ViolationKind(StrEnum):
    """The requirement a :class:`Violation` is about (its value is the JSON spelling)."""

    SEPARATION = "separation"
    BOX = "box"
    SPEED = "speed"
    ACCELERATION = "acceleration"
    TILT = "tilt"
    THRUST = "thrust"
    CONTINUITY = "continuity"
    SPAN = "span"
    """A trajectory is flown over a span on which it is not defined (a polynomial outside its window)."""


_LOWER_IS_WORSE = frozenset({ViolationKind.SEPARATION, ViolationKind.BOX})
_FIGURE: dict[ViolationKind, tuple[str, str, int]] = {
    ViolationKind.SEPARATION: ("separation", "", 4),
    ViolationKind.BOX: ("box margin", " m", 4),
    ViolationKind.SPEED: ("speed", " m/s", 3),
    ViolationKind.ACCELERATION: ("acceleration", " m/s^2", 3),
    ViolationKind.TILT: ("tilt", " deg", 1),
    ViolationKind.THRUST: ("thrust", " N", 3),
    ViolationKind.CONTINUITY: ("relative jump", "", -1),
    ViolationKind.SPAN: ("span end", " s", 3),
}
AXES = "xyz"


@dataclass(frozen=True)
class Violation:
    """One failed requirement, as a typed record.

    ``kind``: which requirement; ``drones``: 0-based drone indices in the checked trajectory's order
    (named ``cf01``.. in ``message``); ``axis``: 0, 1, 2 for x, y, z when the requirement is per axis
    (the box), else None; ``time``: show time of the worst case (s); ``value`` and ``limit`` in the
    figure's unit (separation in ellipsoid units, box margin in m with limit 0, speed m/s,
    acceleration m/s^2, tilt deg, thrust N, continuity relative jump); ``measured``: True when
    ``value`` is attained by the trajectory (a sampled extremum: the requirement is refuted), False
    when it is only a certified bound that could not be tightened (the requirement is not proven).
    ``n_drones`` sets the width of drone names, ``context`` (e.g. a segment name) and ``note``
    only add to the message. ``message`` is derived from the fields, for display only.
    """

    kind: ViolationKind
    drones: tuple[int, ...]
    time: float | None
    value: float
    limit: float
    measured: bool
    axis: int | None = None
    n_drones: int = 0
    context: str = ""
    note: str = ""
    message: str = field(init=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "message", self._message())

    def _message(self) -> str:
        name, unit, digits = _FIGURE[self.kind]
        who = " and ".join(drone_name(d, self.n_drones) for d in self.drones) or "swarm"
        if self.axis is not None:
            name = f"{AXES[self.axis]} {name}"
        fmt = (lambda x: f"{x:.2e}") if digits < 0 else (lambda x: f"{x:.{digits}f}")
        op = ">=" if self.kind in _LOWER_IS_WORSE else "<="
        how = "measured" if self.measured else "bound, not proven within the limit"
        at = "" if self.time is None else f" at t={self.time:.3f} s"
        text = f"{who}: {name} {fmt(self.value)}{unit} ({how}){at}; required {op} {self.limit:g}{unit}"
        if self.note:
            text += f" ({self.note})"
        return f"{self.context}: {text}" if self.context else text

    def to_dict(self) -> dict[str, Any]:
        """The typed fields as JSON data: ``drones`` as names (``cf01``..), ``drone_indices`` the
        0-based array indices, ``axis`` as ``"x"``/``"y"``/``"z"`` or ``None``."""
        return {
            "kind": self.kind.value,
            "axis": None if self.axis is None else AXES[self.axis],
            "drones": [drone_name(d, self.n_drones) for d in self.drones],
            "drone_indices": [int(d) for d in self.drones],
            "time": self.time,
            "value": self.value,
            "limit": self.limit,
            "measured": self.measured,
            "context": self.context,
            "message": self.message,
        }

    @property
    def lower_is_worse(self) -> bool:
        return self.kind in _LOWER_IS_WORSE

    def worse_than(self, other: Violation) -> bool:
        """True when this violation of the same kind is the worse one (measured beats bound)."""
        if self.measured != other.measured:
            return self.measured
        return self.value < other.value if self.lower_is_worse else self.value > other.value


class BoundedTrajectory(Protocol):
    """What :func:`check_trajectory` needs of a trajectory of N drones on ``[start, end]``."""

    @property
    def start(self) -> float: ...

    @property
    def end(self) -> float: ...

    @property
    def n_drones(self) -> int: ...

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray: ...

    def sample_difference(self, t: ArrayLike, i: ArrayLike, j: ArrayLike, derivative: int = 0) -> FloatArray: ...

    def position_bounds(self) -> tuple[FloatArray, FloatArray]: ...

    def axis_bounds(self, derivative: int) -> FloatArray: ...

    def norm_bound(
        self, derivative: int, drones: ArrayLike | None = None, scale: ArrayLike | None = None
    ) -> FloatArray: ...

    def relative_norm_bound(
        self, derivative: int, i: ArrayLike, j: ArrayLike, scale: ArrayLike | None = None
    ) -> FloatArray: ...

    def suggested_samples(self) -> int: ...


@runtime_checkable
class PeriodicTrajectory(Protocol):
    """A trajectory that may repeat: ``period`` (s) is a common period of its motion, or None when it
    has none (then it is proven over its whole window); ``over(start, end)`` is the same motion on
    another window."""

    @property
    def period(self) -> float | None: ...

    def over(self, start: float, end: float) -> BoundedTrajectory: ...


@dataclass(frozen=True)
class PairSeparations:
    """Per candidate pair ``(pairs[p, 0], pairs[p, 1])`` (0-based drone indices, (P, 2)): the proven
    lower bound ``lower[p]`` and the smallest sampled value ``sampled[p]`` of the separation
    (ellipsoid units). Pairs not listed are at least ``SEPARATION_REPORT_CAP`` apart."""

    pairs: IntArray
    lower: FloatArray
    sampled: FloatArray

    @property
    def colliding(self) -> IntArray:
        """(C, 2) pairs whose sampled separation is below 1: they really collide."""
        return self.pairs[self.sampled < 1.0]

    @property
    def unproven(self) -> IntArray:
        """(U, 2) pairs not proven separated (colliding ones included)."""
        return self.pairs[self.lower < 1.0]


_NO_PAIRS = PairSeparations(np.zeros((0, 2), dtype=np.intp), np.zeros(0), np.zeros(0))


@dataclass(frozen=True)
class TrajectoryCheck:
    """Certified figures of one trajectory over ``[start, end]`` (see the module docstring): a motion
    primitive, a transition candidate, a resolved transition or a flown segment.

    ``min_separation`` proven lower bound (ellipsoid units, capped at ``SEPARATION_REPORT_CAP``; nan
    when collisions were not checked), ``min_separation_sampled`` the smallest sample;
    ``peak_*`` proven upper bounds; ``box_margin`` (m) proven lower bound; ``continuity_error`` the
    largest relative jump at the trajectory's joints (nan when no joint was checked);
    ``pair_separations`` the per-pair figures; ``budget_exhausted`` the figures whose refinement
    budget ran out (their bounds are proofs but may be loose); ``proven_window`` the window actually
    refined (one period of a periodic motion). ``name`` and ``frequencies_hz`` describe a primitive.
    """

    start: float
    end: float
    n_drones: int
    min_separation: float
    min_separation_sampled: float
    closest_pair: tuple[int, int] | None
    closest_time: float | None
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    peak_thrust: float
    box_margin: float
    violations: tuple[Violation, ...]
    continuity_error: float = math.nan
    pair_separations: PairSeparations = _NO_PAIRS
    budget_exhausted: tuple[ViolationKind, ...] = ()
    proven_window: tuple[float, float] | None = None
    name: str = ""
    frequencies_hz: tuple[float, ...] = ()

    @property
    def safe(self) -> bool:
        return not self.violations

    def failed(self) -> frozenset[ViolationKind]:
        """The kinds of the violations."""
        return frozenset(v.kind for v in self.violations)

    def violators(self) -> tuple[int, ...]:
        """Sorted 0-based indices of the drones named by any violation."""
        return tuple(sorted({d for v in self.violations for d in v.drones}))


# -- figures -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Figure:
    """One certified figure: the proven bound, the sampled extremum, where, and the violation."""

    bound: float
    sampled: float
    drone: int
    time: float
    exhausted: bool
    violation: Violation | None = None


_NO_FIGURE = _Figure(math.nan, math.nan, -1, math.nan, False)


def _certify(
    func: Callable[[NDArray[np.intp], FloatArray], FloatArray],
    lipschitz: FloatArray,
    curvature: FloatArray,
    traj: BoundedTrajectory,
    *,
    tolerance: float,
    require: float | None = None,
    threshold: float | None = None,
    floor: FloatArray | None = None,
) -> CertifiedMinimum:
    """:func:`~swarmchoreo.core.certify.certified_minimum` of the items ``p`` over ``traj``'s window.

    With ``floor`` (an a-priori lower bound per item, e.g. from the trajectory's bounds) and
    ``threshold``, items whose floor already reaches the threshold are proven without a sample (they
    count at their floor, with no sampled value: ``item_minimum`` inf); the others are refined.
    Without a threshold the floor orders the certifier's blocks of items, so that items whose floor
    is above the swarm's worst sample are not sampled when there are more than one block."""
    lip = np.asarray(lipschitz, dtype=float)
    curv = np.broadcast_to(np.asarray(curvature, dtype=float), lip.shape)
    active = np.arange(lip.size, dtype=np.intp)
    if floor is not None and threshold is not None:
        active = np.flatnonzero(floor < threshold).astype(np.intp)
    if active.size == lip.size:
        return certified_minimum(func, lip, curvature=curv, start=traj.start, end=traj.end,
                                 initial_samples=traj.suggested_samples(), tolerance=tolerance, require=require,
                                 threshold=threshold, floor=floor)
    assert floor is not None
    item_lower = np.asarray(floor, dtype=float).copy()
    item_min = np.full(lip.size, np.inf)
    if active.size == 0:
        return CertifiedMinimum(float(item_lower.min(initial=np.inf)), np.inf, -1, traj.start, item_min, 0,
                                item_lower)

    def sub(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        return func(active[items], t)

    res = certified_minimum(sub, lip[active], curvature=curv[active], start=traj.start, end=traj.end,
                            initial_samples=traj.suggested_samples(), tolerance=tolerance, require=require,
                            threshold=threshold)
    item_lower[active] = res.item_lower_bound
    item_min[active] = res.item_minimum
    return CertifiedMinimum(min(res.lower_bound, float(item_lower.min())), res.value, int(active[res.item]), res.time,
                            item_min, res.evaluations, item_lower, res.exhausted)


def _limit_violation(
    kind: ViolationKind, bound: float, sampled: float, limit: float | None, drones: tuple[int, ...], time: float,
    n: int, *, axis: int | None = None, note: str = "",
) -> Violation | None:
    """The violation of an upper limit by a figure with proven ``bound`` and attained ``sampled``."""
    if limit is None or bound <= limit * (1 + LIMIT_RTOL):
        return None
    measured = sampled > limit * (1 + LIMIT_RTOL)
    return Violation(kind, drones, time, sampled if measured else bound, limit, measured, axis, n, note=note)


def _squared_peak(
    traj: BoundedTrajectory, k: int, limit: float | None, offset: FloatArray | None = None, *, tight: bool = True
) -> _Figure:
    """Certified ``max_n max_t ||x_n^(k)(t) + offset||`` via ``f = -||.||^2``, whose derivative is at most
    ``2 X Y`` and second derivative at most ``2 (Y^2 + X Z)`` with ``X, Y, Z`` the norm bounds of the
    k-th, (k+1)-th and (k+2)-th derivatives (``offset`` adds its norm to ``X``). ``limit``, when given,
    is proven (or refuted) even when it lies within the tolerance of the peak. ``tight=False`` only
    proves the limit: drones whose bound ``X`` is within it are not sampled, and the figure is then a
    valid but possibly loose bound."""
    drones = np.arange(traj.n_drones, dtype=np.intp)
    shift = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    x = traj.norm_bound(k) + float(np.linalg.norm(shift))
    require = None if limit is None else -((limit * (1 + LIMIT_RTOL)) ** 2)
    if not tight and (require is None or float(np.max(x, initial=0.0)) ** 2 <= -require):
        # The trajectory's own bounds prove the limit: nothing to sample.
        return _Figure(float(np.max(x, initial=0.0)), 0.0, int(np.argmax(x)) if x.size else -1, traj.start, False)
    y, z = traj.norm_bound(k + 1), traj.norm_bound(k + 2)

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        v = traj.sample(t, drones[items], k) + shift
        return -np.einsum("ij,ij->i", v, v)

    res = _certify(
        f, 2 * x * y, 2 * (y * y + x * z), traj,
        tolerance=1e-6 * max(1.0, float(np.max(x)) ** 2),
        require=require,
        threshold=None if tight else (-np.inf if require is None else require),
        floor=-(x * x),
    )
    return _Figure(math.sqrt(max(0.0, -res.lower_bound)), math.sqrt(max(0.0, -res.value)), res.item, res.time,
                   res.exhausted)


def speed_figure(traj: BoundedTrajectory, limits: Limits, *, tight: bool = True) -> _Figure:
    """Peak speed (m/s) and its violation of ``max_velocity``."""
    f = _squared_peak(traj, 1, limits.max_velocity, tight=tight)
    v = _limit_violation(ViolationKind.SPEED, f.bound, f.sampled, limits.max_velocity, (f.drone,), f.time,
                         traj.n_drones)
    return _Figure(f.bound, f.sampled, f.drone, f.time, f.exhausted, v)


def acceleration_figure(traj: BoundedTrajectory, limits: Limits, *, tight: bool = True) -> _Figure:
    """Peak acceleration (m/s^2) and its violation of ``max_acceleration``."""
    f = _squared_peak(traj, 2, limits.max_acceleration, tight=tight)
    v = _limit_violation(ViolationKind.ACCELERATION, f.bound, f.sampled, limits.max_acceleration, (f.drone,),
                         f.time, traj.n_drones)
    return _Figure(f.bound, f.sampled, f.drone, f.time, f.exhausted, v)


_GVEC = np.array([0.0, 0.0, GRAVITY])


def thrust_figure(traj: BoundedTrajectory, limits: Limits, *, tight: bool = True) -> _Figure:
    """Peak collective thrust ``m ||a + g e_z||`` (N) and its violation of ``max_thrust``."""
    lim = None if limits.max_thrust is None else limits.max_thrust / limits.mass
    f = _squared_peak(traj, 2, lim, offset=_GVEC, tight=tight)
    bound, sampled = limits.mass * f.bound, limits.mass * f.sampled
    v = _limit_violation(ViolationKind.THRUST, bound, sampled, limits.max_thrust, (f.drone,), f.time, traj.n_drones)
    return _Figure(bound, sampled, f.drone, f.time, f.exhausted, v)


def tilt_figure(traj: BoundedTrajectory, limits: Limits, peak_acceleration: float, *, tight: bool = True) -> _Figure:
    """Peak tilt (deg) of the thrust direction ``w = a + g e_z`` and its violation of ``max_tilt_deg``.

    ``sin^2(theta) = |a_h|^2 / |w|^2`` with ``a_h`` the horizontal acceleration. With per-drone bounds
    H, Jh, Sh of ``|a_h|`` and its two derivatives, J, S of ``|jerk|``, ``|snap|``, W >= ``|w|`` and
    F <= ``|w|`` (the larger of the certified minimum of ``a_z + g`` and ``g - max |a|``), the
    quotient rule bounds f' and f''; flights without horizontal acceleration (H = Jh = 0) then need
    no refinement at all. When F may fall below 5 % of g the thrust direction cannot be bounded:
    the figure is then the bound 90 deg (a violation that is not measured, unless a sample already
    exceeds ``max_tilt_deg``). ``tight=False`` only proves the limit (drones with ``H / F`` within it
    are not sampled; without a limit the figure is the a-priori bound ``asin(H / F)``)."""
    n = traj.n_drones
    drones = np.arange(n, dtype=np.intp)
    limit = limits.max_tilt_deg
    ax2, ax3, ax4 = traj.axis_bounds(2), traj.axis_bounds(3), traj.axis_bounds(4)
    big_h, jh, sh = (np.hypot(b[:, 0], b[:, 1]) for b in (ax2, ax3, ax4))

    # F <= |w|: |w| >= w_z = a_z + g (certified per drone) and |w| >= g - |a|.
    def w_z(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        return traj.sample(t, drones[items], 2)[:, 2] + GRAVITY

    prior = np.maximum(GRAVITY - ax2[:, 2], GRAVITY - traj.norm_bound(2))
    if not tight and float(prior.min(initial=GRAVITY)) >= 0.2 * GRAVITY:
        floor_n = prior
    else:
        vertical = _certify(
            w_z, ax3[:, 2], ax4[:, 2], traj, tolerance=0.01 * GRAVITY,
            threshold=None if tight else 0.2 * GRAVITY, floor=prior,
        )
        floor_n = np.maximum(vertical.item_lower_bound, prior)
    floor = float(floor_n.min())
    if floor <= MIN_THRUST:
        t = np.linspace(traj.start, traj.end, 20 * traj.suggested_samples())
        w = traj.sample(np.repeat(t, n), np.tile(drones, t.size), 2).reshape(t.size, n, 3) + _GVEC
        tilts = np.arctan2(np.hypot(w[..., 0], w[..., 1]), w[..., 2])
        k = np.unravel_index(int(np.argmax(tilts)), tilts.shape)
        sampled, drone, time = math.degrees(float(tilts[k])), int(k[1]), float(t[k[0]])
        measured = limit is not None and sampled > limit * (1 + LIMIT_RTOL)
        v = Violation(
            ViolationKind.TILT, (drone,), time, sampled if measured else 90.0, 90.0 if limit is None else limit,
            measured, None, n,
            note=f"the thrust magnitude may fall to {max(floor, 0.0):.2f} m/s^2 per kg (acceleration bound "
            f"{peak_acceleration:.2f} m/s^2): its direction cannot be bounded",
        )
        return _Figure(90.0, sampled, drone, time, False, v)
    prior_sin2 = np.minimum(1.0, (big_h / floor_n) ** 2)
    if not tight and (limit is None or float(prior_sin2.max(initial=0.0)) <= math.sin(
            min(math.pi / 2, math.radians(limit * (1 + LIMIT_RTOL)))) ** 2):
        deg = math.degrees(math.asin(math.sqrt(float(prior_sin2.max(initial=0.0)))))
        return _Figure(deg, 0.0, int(np.argmax(prior_sin2)) if n else 0, traj.start, False)
    jerk, snap = traj.norm_bound(3), traj.norm_bound(4)
    big_w, f2 = GRAVITY + traj.norm_bound(2), floor_n * floor_n
    dp, ddp = 2 * big_h * jh, 2 * jh * jh + 2 * big_h * sh
    dq, ddq = 2 * big_w * jerk, 2 * jerk * jerk + 2 * big_w * snap
    p_max = big_h * big_h
    lip = dp / f2 + p_max * dq / f2**2
    curv = ddp / f2 + 2 * dp * dq / f2**2 + p_max * ddq / f2**2 + 2 * p_max * dq * dq / f2**3

    def neg_sin2(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        w = traj.sample(t, drones[items], 2) + _GVEC
        return -(w[:, 0] ** 2 + w[:, 1] ** 2) / np.einsum("ij,ij->i", w, w)

    require = None
    if limit is not None:
        require = -math.sin(min(math.pi / 2, math.radians(limit * (1 + LIMIT_RTOL)))) ** 2
    if tight:
        # Tolerance set in angle: TILT_TOLERANCE_DEG above the largest tilt seen on a coarse grid.
        grid = np.linspace(traj.start, traj.end, traj.suggested_samples())
        coarse = float(-neg_sin2(np.repeat(drones, grid.size), np.tile(grid, n)).min())
        theta0 = math.asin(math.sqrt(min(1.0, max(0.0, coarse))))
        tol = math.sin(min(math.pi / 2, theta0 + math.radians(TILT_TOLERANCE_DEG))) ** 2 - coarse
    else:
        tol = math.sin(math.radians(TILT_TOLERANCE_DEG)) ** 2
    res = _certify(
        neg_sin2, lip, curv, traj, tolerance=max(tol, 1e-12), require=require,
        threshold=None if tight else require, floor=-prior_sin2,
    )

    def deg_of(neg: float) -> float:
        return math.degrees(math.asin(math.sqrt(min(1.0, max(0.0, -neg)))))

    bound, sampled = deg_of(res.lower_bound), deg_of(res.value)
    found = _limit_violation(ViolationKind.TILT, bound, sampled, limit, (res.item,), res.time, n)
    return _Figure(bound, sampled, res.item, res.time, res.exhausted, found)


def box_figure(traj: BoundedTrajectory, limits: Limits, *, tight: bool = True) -> _Figure:
    """Smallest margin (m) to the walls of the flight box (negative: outside) and its violation.

    Items are (drone, axis, side); f = distance to that wall, ``|f'|`` <= axis speed,
    ``|f''|`` <= axis acceleration. The violation names the axis. ``tight=False`` only proves the box:
    items whose position bounds are inside are not sampled."""
    n = traj.n_drones
    drones = np.arange(n, dtype=np.intp)
    item_drone = np.repeat(drones, 6)
    item_axis = np.tile(np.repeat(np.arange(3), 2), n)
    item_upper = np.tile(np.array([False, True] * 3), n)
    lo, hi = limits.lower, limits.upper

    def wall(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        ax = item_axis[items]
        x = traj.sample(t, item_drone[items])[np.arange(items.size), ax]
        return np.where(item_upper[items], hi[ax] - x, x - lo[ax])

    plo, phi = traj.position_bounds()
    prior = np.where(
        item_upper, hi[item_axis] - phi[item_drone, item_axis], plo[item_drone, item_axis] - lo[item_axis]
    )
    if not tight:
        if float(prior.min(initial=0.0)) >= -BOX_TOLERANCE:
            return _Figure(float(prior.min(initial=np.inf)), math.inf, int(item_drone[int(np.argmin(prior))]),
                           traj.start, False)
    res = _certify(
        wall, traj.axis_bounds(1)[item_drone, item_axis], traj.axis_bounds(2)[item_drone, item_axis], traj,
        tolerance=BOX_TOLERANCE / 10, require=-BOX_TOLERANCE,
        threshold=None if tight else -BOX_TOLERANCE, floor=prior,
    )
    v = None
    if res.lower_bound < -BOX_TOLERANCE:
        # The worst item by its proven bound (the sampled worst when a sample is outside).
        p = res.item if res.value < -BOX_TOLERANCE else int(np.argmin(res.item_lower_bound))
        measured = res.value < -BOX_TOLERANCE
        side = "above the upper" if item_upper[p] else "below the lower"
        v = Violation(
            ViolationKind.BOX, (int(item_drone[p]),), res.time if measured else None,
            res.value if measured else res.lower_bound, 0.0, measured, int(item_axis[p]), n,
            note=f"{side} {AXES[int(item_axis[p])]} wall",
        )
    return _Figure(res.lower_bound, res.value, int(item_drone[max(res.item, 0)]), res.time, res.exhausted, v)


RIGID_RTOL = 1e-9
"""A single-mode motion counts as a rigid rotation (:func:`rigid_frame`) when it departs from one by
at most this fraction of its size (the departure is then subtracted from the proven bounds)."""


@runtime_checkable
class ModalTrajectory(Protocol):
    """A motion ``center + sum_m sin_amplitudes[m] sin(w_m t) + cos_amplitudes[m] cos(w_m t)``
    (``center`` (N, 3), amplitudes (M, N, 3), ``frequencies`` (M,) rad/s): a motion primitive."""

    @property
    def center(self) -> FloatArray: ...

    @property
    def sin_amplitudes(self) -> FloatArray: ...

    @property
    def cos_amplitudes(self) -> FloatArray: ...

    @property
    def frequencies(self) -> FloatArray: ...


@dataclass(frozen=True)
class RigidFrame:
    """A rigid rotation about a fixed axis at a constant rate: with ``theta = w t``,
    ``x_i(t) - x_j(t) = R_axis(theta) (points[i] - points[j])`` up to ``residual[i] + residual[j]``
    metres, for every t. ``points`` (N, 3) are the drones at ``theta = 0`` (m), ``axis`` (3,) a unit
    vector, ``residual`` (N,) per drone how far (m) the motion may be from that rigid model."""

    points: FloatArray
    axis: FloatArray
    residual: FloatArray


def rigid_frame(traj: object) -> RigidFrame | None:
    """The :class:`RigidFrame` of a single-mode motion ``C + A sin(w t) + B cos(w t)`` (attributes
    ``center`` (N, 3), ``sin_amplitudes``/``cos_amplitudes`` (1, N, 3), ``frequencies`` (1,), as a
    :class:`~swarmchoreo.MotionPrimitive` has) that rotates its drones rigidly about one axis, else
    None. Such a motion is ``C + R_u(w t) B`` with ``A = u x B``, ``B`` perpendicular to ``u`` and the
    centres ``C`` on one line along ``u``; the departure from that model is measured per drone and
    kept as ``residual`` (a motion departing by more than ``RIGID_RTOL`` of its size is not rigid)."""
    if not isinstance(traj, ModalTrajectory):
        return None
    centre = np.asarray(traj.center, dtype=float)
    sin_a = np.asarray(traj.sin_amplitudes, dtype=float)
    cos_a = np.asarray(traj.cos_amplitudes, dtype=float)
    freq = np.asarray(traj.frequencies, dtype=float)
    if freq.shape != (1,) or freq[0] == 0 or sin_a.shape != (1, *centre.shape) or centre.ndim != 2:
        return None
    a, b = sin_a[0], cos_a[0]
    size = float(np.max(np.linalg.norm(b, axis=1), initial=0.0))
    if centre.shape[0] < 2 or size == 0.0:
        return None
    k = int(np.argmax(np.linalg.norm(b, axis=1)))
    u = np.cross(b[k], a[k])
    if not np.linalg.norm(u) > 0:
        return None
    u = u / np.linalg.norm(u)
    b_model = b - np.outer(b @ u, u)
    a_model = np.cross(u, b_model)
    c_model = centre[k] + np.outer((centre - centre[k]) @ u, u)
    residual = np.linalg.norm(centre - c_model, axis=1) + np.sqrt(
        np.sum((a - a_model) ** 2, axis=1) + np.sum((b - b_model) ** 2, axis=1))
    scale = size + float(np.max(np.linalg.norm(centre - centre[k], axis=1)))
    if float(residual.max()) > RIGID_RTOL * scale:
        return None
    return RigidFrame(c_model + b_model, u, residual)


def _rotation_drift(axis: FloatArray, inv: FloatArray) -> float:
    """``c`` such that ``|E^-1 R v|^2 >= |E^-1 v|^2 - c |v|^2`` for every rotation ``R`` about ``axis``:
    ``R^T G R - G`` (``G = E^-2``) is a sum of terms with the commutator ``[G, K]`` (``K`` the cross
    product with ``axis``), at most ``6 ||[G, K]||_F`` in norm; 0 when the ellipsoid metric is
    invariant under the rotation (a vertical axis with equal x and y radii, or a sphere)."""
    g = np.diag(inv**2)
    kx = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return 6.0 * float(np.linalg.norm(g @ kx - kx @ g))


def separation_figures(
    traj: BoundedTrajectory, collision: Ellipsoid, *, tight: bool = True
) -> tuple[CertifiedMinimum | None, PairSeparations, Violation | None]:
    """Certified minimum of ``||E^-1 (x_i - x_j)||`` over the candidate pairs (boxes within
    ``SEPARATION_REPORT_CAP`` radii), per pair and overall, with the violation of ``>= 1``.

    Per pair, with ``D``, ``V``, ``A`` bounds of the scaled relative position, velocity and
    acceleration norms, ``f = ||.||^2`` has ``|f'| <= 2 D V`` and ``|f''| <= 2 (V^2 + D A)``.
    ``tight=False`` only proves ``>= 1`` (what the planner needs): candidate pairs are those whose
    boxes come within one radius, and intervals already proven above 1 are not refined, so the
    figures above 1 are valid but loose bounds.

    A rigid rotation (:func:`rigid_frame`) is proven in its body frame: a pair's difference only
    rotates, ``R (p_i - p_j)``, so its length is constant and ``||E^-1 R v|| >= |v| / max(radii)``.
    The candidate pairs are those of the layout within ``cap * max(radii)`` (a KD-tree on the
    drones at ``theta = 0``), never every pair of the swept body. When the ellipsoid metric is
    invariant under the rotation (vertical axis and equal x, y radii) each candidate's separation
    is the constant ``||E^-1 v||`` (less the bound of :func:`_rotation_drift` and the model
    residual): one evaluation of the layout, no refinement over time. Otherwise (a tilted axis)
    the candidates are refined over the window like any other pair."""
    inv = collision.inverse
    cap = SEPARATION_REPORT_CAP if tight else 1.0
    rigid = rigid_frame(traj)
    drift = math.inf
    if rigid is not None:
        slack = 2.0 * float(rigid.residual.max()) * float(inv.max())
        drift = _rotation_drift(rigid.axis, inv)
        if drift <= 1e-12 * float(np.max(inv**2)):
            pts = rigid.points * inv
            found = pairs_within(pts, cap + slack + 1e-9)
        else:
            found = pairs_within(rigid.points, (cap + slack) * float(np.max(collision.radii)))
        i, j = found[:, 0], found[:, 1]
    else:
        lo, hi = traj.position_bounds()
        i, j = overlapping_pairs(lo, hi, cap * np.asarray(collision.radii))
    if i.size == 0:
        return None, _NO_PAIRS, None

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        d = traj.sample_difference(t, i[items], j[items]) * inv
        return np.einsum("ij,ij->i", d, d)

    if rigid is not None and drift <= 1e-12 * float(np.max(inv**2)):
        gap = rigid.points[i] - rigid.points[j]
        scaled = gap * inv
        sq = np.einsum("ij,ij->i", scaled, scaled) - drift * np.einsum("ij,ij->i", gap, gap)
        const = np.sqrt(np.maximum(sq, 0.0))
        lower_p = np.maximum(const - (rigid.residual[i] + rigid.residual[j]) * float(inv.max()), 0.0) ** 2
        items = np.arange(i.size, dtype=np.intp)
        seen = f(items, np.full(i.size, traj.start))
        lower_p = np.minimum(lower_p, seen)
        best = int(np.argmin(seen))
        res = CertifiedMinimum(float(lower_p.min()), float(seen[best]), best, traj.start, seen, int(i.size), lower_p)
    else:
        lo, hi = traj.position_bounds()
        reach = np.maximum(hi[i] - lo[j], hi[j] - lo[i])
        dist = np.linalg.norm(reach * inv, axis=1)
        vel = traj.relative_norm_bound(1, i, j, scale=inv)
        acc = traj.relative_norm_bound(2, i, j, scale=inv)
        # a-priori floor (tight figures only): the squared scaled gap between the two position boxes
        gap = np.maximum(0.0, np.maximum(lo[j] - hi[i], lo[i] - hi[j])) * inv
        res = _certify(
            f, 2 * dist * vel, 2 * (vel * vel + dist * acc), traj,
            tolerance=SEPARATION_TOLERANCE, threshold=None if tight else 1.0, require=1.0,
            floor=np.einsum("ij,ij->i", gap, gap) if tight else None,
        )
    pairs = PairSeparations(
        np.stack([i, j], axis=1), np.sqrt(np.maximum(res.item_lower_bound, 0.0)), np.sqrt(res.item_minimum)
    )
    lower, sampled = math.sqrt(max(res.lower_bound, 0.0)), math.sqrt(res.value)
    v = None
    if lower < 1.0:
        measured = sampled < 1.0
        p = res.item if measured else int(np.argmin(pairs.lower))
        count = int(np.count_nonzero(pairs.sampled < 1.0 if measured else pairs.lower < 1.0))
        v = Violation(
            ViolationKind.SEPARATION, (int(i[p]), int(j[p])), res.time if measured else None,
            sampled if measured else float(pairs.lower[p]), 1.0, measured, None, traj.n_drones,
            note=f"{count} pair(s) {'closer than the collision ellipsoid' if measured else 'not proven separated'}",
        )
    return res, pairs, v


def one_period(traj: BoundedTrajectory) -> BoundedTrajectory:
    """``traj`` restricted to its first period when it is periodic and its window is longer than
    one period (the figures are the same: every phase occurs within one period), else ``traj``."""
    if isinstance(traj, PeriodicTrajectory):
        period = traj.period
        if period is not None and math.isfinite(period) and 0 < period < traj.end - traj.start:
            return traj.over(traj.start, traj.start + period)
    return traj


def check_trajectory(
    traj: BoundedTrajectory, *, limits: Limits | None, collision: Ellipsoid | None, tight: bool = True
) -> TrajectoryCheck:
    """Prove (or refute) that ``traj`` respects ``limits`` and ``collision`` on its whole window
    (``collision=None`` checks the limits only, ``limits=None`` the separation only; the figures not
    checked are ``nan``).

    A periodic trajectory is proven over one period (:func:`one_period`); times in the result and its
    violations then lie in that first period. ``tight=True`` (reports) refines every figure to its
    tolerance; ``tight=False`` (the planner's inner loop) proves or refutes the same requirements
    with the same engine but leaves alone what the trajectory's own bounds already prove, so its
    figures are valid bounds that may be loose (a separation above 1 may read as about 1, with no
    pair examined it reads 1)."""
    full = (traj.start, traj.end)
    traj = one_period(traj)
    n = traj.n_drones
    out: list[Violation] = []
    exhausted: list[ViolationKind] = []

    cap = SEPARATION_REPORT_CAP if tight else 1.0
    min_sep = min_sep_sampled = cap if collision is not None else math.nan
    closest: tuple[int, int] | None = None
    closest_time: float | None = None
    pairs = _NO_PAIRS
    if collision is not None:
        sep, pairs, v = separation_figures(traj, collision, tight=tight)
        if sep is not None:
            lower = math.sqrt(max(sep.lower_bound, 0.0))
            min_sep = min(lower, cap)
            if sep.item >= 0:
                min_sep_sampled = min(math.sqrt(sep.value), SEPARATION_REPORT_CAP)
                closest, closest_time = (int(pairs.pairs[sep.item, 0]), int(pairs.pairs[sep.item, 1])), sep.time
            if sep.exhausted:
                exhausted.append(ViolationKind.SEPARATION)
        if v is not None:
            out.append(v)

    if limits is None:
        speed = acc = thrust = tilt = box = _NO_FIGURE
    else:
        speed = speed_figure(traj, limits, tight=tight)
        acc = acceleration_figure(traj, limits, tight=tight)
        thrust = thrust_figure(traj, limits, tight=tight)
        tilt = tilt_figure(traj, limits, acc.bound, tight=tight)
        box = box_figure(traj, limits, tight=tight)
    for kind, fig in (
        (ViolationKind.SPEED, speed), (ViolationKind.ACCELERATION, acc), (ViolationKind.THRUST, thrust),
        (ViolationKind.TILT, tilt), (ViolationKind.BOX, box),
    ):
        if fig.violation is not None:
            out.append(fig.violation)
        if fig.exhausted:
            exhausted.append(kind)

    return TrajectoryCheck(
        start=full[0],
        end=full[1],
        n_drones=n,
        min_separation=float(min_sep),
        min_separation_sampled=float(min_sep_sampled),
        closest_pair=closest,
        closest_time=closest_time,
        peak_speed=float(speed.bound),
        peak_acceleration=float(acc.bound),
        peak_tilt_deg=float(tilt.bound),
        peak_thrust=float(thrust.bound),
        box_margin=float(box.bound),
        violations=tuple(out),
        pair_separations=pairs,
        budget_exhausted=tuple(exhausted),
        proven_window=(traj.start, traj.end),
    )


def worst_per_kind(violations: Iterable[Violation]) -> tuple[Violation, ...]:
    """One violation per kind, the worst one (pieces of one trajectory report the same problem)."""
    worst: dict[ViolationKind, Violation] = {}
    for v in violations:
        old = worst.get(v.kind)
        if old is None or v.worse_than(old):
            worst[v.kind] = v
    return tuple(worst.values())


def _merge_pairs(parts: Sequence[PairSeparations], n: int) -> PairSeparations:
    if all(p.pairs.shape[0] == 0 for p in parts):
        return _NO_PAIRS
    pairs = np.concatenate([p.pairs for p in parts])
    key = pairs[:, 0].astype(np.int64) * max(n, 1) + pairs[:, 1]
    order = np.argsort(key, kind="stable")
    key, pairs = key[order], pairs[order]
    first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    lower = np.minimum.reduceat(np.concatenate([p.lower for p in parts])[order], first)
    sampled = np.minimum.reduceat(np.concatenate([p.sampled for p in parts])[order], first)
    return PairSeparations(pairs[first], lower, sampled)


def merge_checks(parts: Sequence[TrajectoryCheck], *, extra: Iterable[Violation] = ()) -> TrajectoryCheck:
    """One check of a trajectory from checks of pieces of it (plus ``extra`` violations, e.g. of
    continuity): minima of lower bounds, maxima of upper bounds (figures a part did not check, nan,
    are left out), the worst violation per kind."""
    if not parts:
        raise ValueError("no checks to merge")
    extra = tuple(extra)
    if len(parts) == 1 and not extra:
        return parts[0]
    checked = [r for r in parts if not math.isnan(r.min_separation)]
    closest = min(checked, key=lambda r: r.min_separation_sampled) if checked else parts[0]
    exhausted = tuple(dict.fromkeys(k for r in parts for k in r.budget_exhausted))

    def lowest(name: str) -> float:
        values = [getattr(r, name) for r in parts if not math.isnan(getattr(r, name))]
        return min(values) if values else math.nan

    def highest(name: str) -> float:
        values = [getattr(r, name) for r in parts if not math.isnan(getattr(r, name))]
        return max(values) if values else math.nan

    return TrajectoryCheck(
        start=min(r.start for r in parts),
        end=max(r.end for r in parts),
        n_drones=parts[0].n_drones,
        min_separation=lowest("min_separation"),
        min_separation_sampled=closest.min_separation_sampled,
        closest_pair=closest.closest_pair,
        closest_time=closest.closest_time,
        peak_speed=highest("peak_speed"),
        peak_acceleration=highest("peak_acceleration"),
        peak_tilt_deg=highest("peak_tilt_deg"),
        peak_thrust=highest("peak_thrust"),
        box_margin=lowest("box_margin"),
        violations=worst_per_kind(v for r in parts for v in r.violations) + extra,
        continuity_error=highest("continuity_error"),
        pair_separations=_merge_pairs([r.pair_separations for r in parts], parts[0].n_drones),
        budget_exhausted=exhausted,
        name=parts[0].name,
        frequencies_hz=parts[0].frequencies_hz,
    )


# -- continuity --------------------------------------------------------------------------------------
def continuity_error(left: ArrayLike, right: ArrayLike) -> tuple[float, int, int]:
    """The metric of continuity where two trajectories meet: with ``left`` and ``right`` the
    derivatives 0..4 of both sides at the joint, (5, N, 3), the largest over k and drones of
    ``||left_k - right_k|| / max(1, ||left_k||, ||right_k||)`` (per drone, Euclidean over the axes).
    Returns (error, drone, derivative k) of the worst case."""
    a = np.asarray(left, dtype=float)
    b = np.asarray(right, dtype=float)
    scale = np.maximum(1.0, np.maximum(np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)))
    err = np.linalg.norm(a - b, axis=-1) / scale  # (5, N)
    if err.size == 0:
        return 0.0, -1, 0
    k, d = np.unravel_index(int(np.argmax(err)), err.shape)
    return float(err[k, d]), int(d), int(k)


def continuity_check(
    left: ArrayLike, right: ArrayLike, *, time: float, context: str = "", drones: IntArray | None = None
) -> tuple[float, Violation | None]:
    """:func:`continuity_error` against ``CONTINUITY_TOLERANCE``: (error, violation or None).
    ``drones`` maps the rows to the drone indices to report (default: row index)."""
    err, d, k = continuity_error(left, right)
    if err <= CONTINUITY_TOLERANCE:
        return err, None
    n = np.asarray(left).shape[1]
    drone = int(d if drones is None else drones[d])
    return err, Violation(
        ViolationKind.CONTINUITY, (drone,), time, err, CONTINUITY_TOLERANCE, True, None, n, context,
        note=f"derivative {k} jumps",
    )


__all__ = [
    "BOX_TOLERANCE",
    "CONTINUITY_TOLERANCE",
    "LIMIT_RTOL",
    "MIN_THRUST",
    "SEPARATION_REPORT_CAP",
    "BoundedTrajectory",
    "PairSeparations",
    "PeriodicTrajectory",
    "RigidFrame",
    "TrajectoryCheck",
    "Violation",
    "ViolationKind",
    "check_trajectory",
    "continuity_check",
    "continuity_error",
    "merge_checks",
    "one_period",
    "rigid_frame",
    "separation_figures",
    "worst_per_kind",
]
