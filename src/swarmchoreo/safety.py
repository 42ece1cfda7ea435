"""Certified safety figures of any swarm trajectory that can bound itself.

A trajectory qualifies (:class:`BoundedTrajectory`) when, besides paired evaluation ``sample``, it
gives bounds valid over its whole window ``[start, end]``: a position box per drone, per-axis and
norm bounds of its derivatives, and a bound on the norm of the relative derivative of two drones.
Motion primitives bound themselves analytically (sum over modes of ``w^k sqrt(|A|^2 + |B|^2)``),
Bernstein polynomials by the convex hull of their control points.

From those bounds :func:`check_trajectory` proves, with :func:`swarmchoreo.certify.certified_minimum`:

- minimum pairwise separation ``||E^-1 (x_i - x_j)||`` (lower bound; Lipschitz constant = bound on
  ``||E^-1 (v_i - v_j)||``), over candidate pairs whose position boxes come within
  ``SEPARATION_REPORT_CAP`` radii (others are farther than that: the figure is capped there);
- peak speed and acceleration (upper bounds; Lipschitz = acceleration and jerk bounds);
- peak collective thrust ``m ||a + g e_z||`` and tilt (angle of ``a + g e_z`` from vertical; its rate
  is at most ``|jerk| / |a + g e_z|``, bounded while the acceleration stays below g);
- the margin to the walls of the flight box (lower bound; Lipschitz = per-axis speed bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.certify import certified_minimum, overlapping_pairs
from swarmchoreo.limits import GRAVITY, Ellipsoid, Limits

FloatArray = NDArray[np.float64]

SEPARATION_REPORT_CAP = 3.0
"""Pairs whose position boxes stay this many ellipsoid radii apart on some axis are not examined:
the reported minimum separation is exact below this value and means "at least this" at it."""


class BoundedTrajectory(Protocol):
    """What :func:`check_trajectory` needs of a trajectory of N drones on ``[start, end]``."""

    @property
    def start(self) -> float: ...

    @property
    def end(self) -> float: ...

    @property
    def n_drones(self) -> int: ...

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray: ...

    def position_bounds(self) -> tuple[FloatArray, FloatArray]: ...

    def axis_bounds(self, derivative: int) -> FloatArray: ...

    def norm_bound(
        self, derivative: int, drones: ArrayLike | None = None, scale: ArrayLike | None = None
    ) -> FloatArray: ...

    def relative_norm_bound(
        self, derivative: int, i: ArrayLike, j: ArrayLike, scale: ArrayLike | None = None
    ) -> FloatArray: ...

    def suggested_samples(self) -> int: ...


@dataclass(frozen=True)
class Violation:
    """One violated requirement: ``kind`` is one of separation, unproven-separation, box,
    unproven-box, speed, acceleration, tilt, unbounded-tilt, thrust, continuity; ``drones`` are
    drone indices (in the checked trajectory's order), ``time`` the show time of the worst case."""

    kind: str
    drones: tuple[int, ...]
    time: float | None
    value: float
    limit: float
    message: str


@dataclass(frozen=True)
class TrajectoryCheck:
    """Certified figures of one trajectory over ``[start, end]`` (see the module docstring)."""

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

    @property
    def safe(self) -> bool:
        return not self.violations


def _peak(traj: BoundedTrajectory, signal_deriv: int, lipschitz: FloatArray, transform, tolerance: float):  # type: ignore[no-untyped-def]
    drones = np.arange(traj.n_drones, dtype=np.intp)

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        return -np.asarray(transform(traj.sample(t, drones[items], signal_deriv)))

    return certified_minimum(
        f, lipschitz, start=traj.start, end=traj.end, initial_samples=traj.suggested_samples(), tolerance=tolerance
    )


def _norm(x: FloatArray) -> FloatArray:
    return np.asarray(np.linalg.norm(x, axis=1))


def separation_check(traj: BoundedTrajectory, collision: Ellipsoid, *, tolerance: float = 1e-4):  # type: ignore[no-untyped-def]
    """Certified minimum separation over candidate pairs: ``(CertifiedMinimum | None, i, j)``."""
    inv = collision.inverse
    lo, hi = traj.position_bounds()
    i, j = overlapping_pairs(lo, hi, SEPARATION_REPORT_CAP * np.asarray(collision.radii))
    if i.size == 0:
        return None, i, j
    lip = traj.relative_norm_bound(1, i, j, scale=inv)

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        d = traj.sample(t, i[items]) - traj.sample(t, j[items])
        return np.asarray(np.linalg.norm(d * inv, axis=1))

    res = certified_minimum(
        f, lip, start=traj.start, end=traj.end, initial_samples=traj.suggested_samples(), tolerance=tolerance
    )
    return res, i, j


def check_trajectory(traj: BoundedTrajectory, *, limits: Limits, collision: Ellipsoid) -> TrajectoryCheck:
    """Prove (or refute) that ``traj`` respects ``limits`` and ``collision`` on its whole window."""
    out: list[Violation] = []
    n = traj.n_drones

    sep, pi, pj = separation_check(traj, collision)
    min_sep = min_sep_sampled = SEPARATION_REPORT_CAP
    closest: tuple[int, int] | None = None
    closest_time: float | None = None
    if sep is not None:
        min_sep, min_sep_sampled = min(sep.lower_bound, SEPARATION_REPORT_CAP), min(sep.value, SEPARATION_REPORT_CAP)
        closest, closest_time = (int(pi[sep.item]), int(pj[sep.item])), sep.time
        if sep.value < 1.0:
            bad = np.flatnonzero(sep.item_minimum < 1.0)
            out.append(
                Violation(
                    "separation",
                    closest,
                    sep.time,
                    sep.value,
                    1.0,
                    f"{bad.size} drone pair(s) closer than the collision ellipsoid; worst: drones {closest[0]} and "
                    f"{closest[1]} at t={sep.time:.3f} s (separation {sep.value:.3f} < 1)",
                )
            )
        elif sep.lower_bound < 1.0:
            out.append(
                Violation(
                    "unproven-separation",
                    closest,
                    sep.time,
                    sep.lower_bound,
                    1.0,
                    f"separation not proven: sampled minimum {sep.value:.4f}, "
                    f"certified bound {sep.lower_bound:.4f} < 1",
                )
            )

    speed = _peak(traj, 1, traj.norm_bound(2), _norm, 1e-4)
    acc = _peak(traj, 2, traj.norm_bound(3), _norm, 1e-4)
    peak_v, peak_a = -speed.lower_bound, -acc.lower_bound
    if peak_v > limits.max_velocity:
        out.append(
            Violation(
                "speed",
                (speed.item,),
                speed.time,
                peak_v,
                limits.max_velocity,
                f"drone {speed.item} reaches {-speed.value:.3f} m/s at t={speed.time:.3f} s "
                f"(max_velocity {limits.max_velocity:g} m/s)",
            )
        )
    if peak_a > limits.max_acceleration:
        out.append(
            Violation(
                "acceleration",
                (acc.item,),
                acc.time,
                peak_a,
                limits.max_acceleration,
                f"drone {acc.item} reaches {-acc.value:.3f} m/s^2 at t={acc.time:.3f} s "
                f"(max_acceleration {limits.max_acceleration:g} m/s^2)",
            )
        )

    # Thrust and tilt from w = a + g e_z, whose derivative is the jerk.
    gvec = np.array([0.0, 0.0, GRAVITY])
    jerk = traj.norm_bound(3)
    thrust = _peak(traj, 2, jerk, lambda a: _norm(a + gvec), 1e-4)
    peak_thrust = limits.mass * -thrust.lower_bound
    if limits.max_thrust is not None and peak_thrust > limits.max_thrust:
        out.append(
            Violation(
                "thrust",
                (thrust.item,),
                thrust.time,
                peak_thrust,
                limits.max_thrust,
                f"drone {thrust.item} needs {limits.mass * -thrust.value:.3f} N at t={thrust.time:.3f} s "
                f"(max_thrust {limits.max_thrust:g} N)",
            )
        )

    def tilt_of(a: FloatArray) -> FloatArray:
        w = a + gvec
        return np.asarray(np.arctan2(np.hypot(w[:, 0], w[:, 1]), w[:, 2]))

    floor = GRAVITY - peak_a
    if floor > 0.05 * GRAVITY:
        tilt = _peak(traj, 2, jerk / floor, tilt_of, 1e-6)
        peak_tilt = math.degrees(-tilt.lower_bound)
        tilt_drone, tilt_time = tilt.item, tilt.time
    else:
        t = np.linspace(traj.start, traj.end, 20 * traj.suggested_samples())
        drones = np.arange(n, dtype=np.intp)
        tilts = np.stack([tilt_of(traj.sample(np.full(n, tv), drones, 2)) for tv in t])
        k = np.unravel_index(int(np.argmax(tilts)), tilts.shape)
        peak_tilt, tilt_drone, tilt_time = math.degrees(float(tilts[k])), int(k[1]), float(t[k[0]])
        out.append(
            Violation(
                "unbounded-tilt",
                (tilt_drone,),
                tilt_time,
                peak_a,
                GRAVITY,
                f"acceleration may reach {peak_a:.2f} m/s^2 >= g: thrust direction (tilt) cannot be bounded",
            )
        )
    if limits.max_tilt_deg is not None and peak_tilt > limits.max_tilt_deg:
        out.append(
            Violation(
                "tilt",
                (tilt_drone,),
                tilt_time,
                peak_tilt,
                limits.max_tilt_deg,
                f"drone {tilt_drone} tilts {peak_tilt:.1f} deg at t={tilt_time:.3f} s "
                f"(max_tilt_deg {limits.max_tilt_deg:g})",
            )
        )

    # Box: items (drone, axis, side); f = distance to that wall.
    drones = np.arange(n, dtype=np.intp)
    item_drone = np.repeat(drones, 6)
    item_axis = np.tile(np.repeat(np.arange(3), 2), n)
    item_upper = np.tile(np.array([False, True] * 3), n)
    lo, hi = limits.lower, limits.upper

    def wall(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        ax = item_axis[items]
        x = traj.sample(t, item_drone[items])[np.arange(items.size), ax]
        return np.where(item_upper[items], hi[ax] - x, x - lo[ax])

    speed_axis = traj.axis_bounds(1)
    box = certified_minimum(
        wall,
        speed_axis[item_drone, item_axis],
        start=traj.start,
        end=traj.end,
        initial_samples=traj.suggested_samples(),
        tolerance=1e-5,
    )
    if box.value < 0:
        d, ax = int(item_drone[box.item]), "xyz"[int(item_axis[box.item])]
        side = "above" if item_upper[box.item] else "below"
        out.append(
            Violation(
                "box",
                (d,),
                box.time,
                box.value,
                0.0,
                f"drone {d} leaves the flight space {side} the {ax} limit by {-box.value:.3f} m at t={box.time:.3f} s",
            )
        )
    elif box.lower_bound < 0:
        out.append(
            Violation(
                "unproven-box",
                (int(item_drone[box.item]),),
                box.time,
                box.lower_bound,
                0.0,
                f"staying inside the flight space is not proven (bound {box.lower_bound:.5f} m)",
            )
        )

    return TrajectoryCheck(
        start=traj.start,
        end=traj.end,
        n_drones=n,
        min_separation=float(min_sep),
        min_separation_sampled=float(min_sep_sampled),
        closest_pair=closest,
        closest_time=closest_time,
        peak_speed=float(peak_v),
        peak_acceleration=float(peak_a),
        peak_tilt_deg=float(peak_tilt),
        peak_thrust=float(peak_thrust),
        box_margin=float(box.lower_bound),
        violations=tuple(out),
    )
