"""Certified safety figures of any swarm trajectory that can bound itself.

A trajectory qualifies (:class:`BoundedTrajectory`) when, besides paired evaluation ``sample``, it
gives bounds valid over its whole window ``[start, end]``: a position box per drone, per-axis and
norm bounds of its derivatives, and a bound on the norm of the relative derivative of two drones.
Motion primitives bound themselves analytically (sum over modes of ``w^k sqrt(|A|^2 + |B|^2)``),
Bernstein polynomials by the convex hull of their control points.

From those bounds :func:`check_trajectory` proves, with :func:`swarmchoreo.core.certify.certified_minimum`:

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

from swarmchoreo.core.certify import certified_minimum, overlapping_pairs
from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits

FloatArray = NDArray[np.float64]

SEPARATION_REPORT_CAP = 3.0
"""Pairs whose position boxes stay this many ellipsoid radii apart on some axis are not examined:
the reported minimum separation is exact below this value and means "at least this" at it."""


TILT_TOLERANCE_DEG = 0.05
"""Accuracy of the certified peak tilt: the bound is at most about this far above the true peak."""

BOX_TOLERANCE = 1e-6
"""Metres a proven box margin may fall below zero and still pass: a drone resting exactly on the
floor of the box (a home position at z = box_min) touches the wall, which bisection can only prove
up to a tolerance."""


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


def _squared_peak(traj: BoundedTrajectory, k: int, offset: FloatArray | None = None) -> tuple[float, float, int, float]:
    """Certified ``max_n max_t ||x_n^(k)(t) + offset||`` via ``f = -||.||^2``, whose derivative is at most
    ``2 X Y`` and second derivative at most ``2 (Y^2 + X Z)`` with ``X, Y, Z`` the norm bounds of the
    k-th, (k+1)-th and (k+2)-th derivatives (``offset`` adds its norm to ``X``).

    Returns (upper bound, sampled maximum, drone, time)."""
    drones = np.arange(traj.n_drones, dtype=np.intp)
    shift = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    x = traj.norm_bound(k) + float(np.linalg.norm(shift))
    y, z = traj.norm_bound(k + 1), traj.norm_bound(k + 2)

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        v = traj.sample(t, drones[items], k) + shift
        return -np.einsum("ij,ij->i", v, v)

    res = certified_minimum(
        f,
        2 * x * y,
        curvature=2 * (y * y + x * z),
        start=traj.start,
        end=traj.end,
        initial_samples=traj.suggested_samples(),
        tolerance=1e-6 * max(1.0, float(np.max(x)) ** 2),
    )
    return math.sqrt(max(0.0, -res.lower_bound)), math.sqrt(max(0.0, -res.value)), res.item, res.time


def separation_check(traj: BoundedTrajectory, collision: Ellipsoid, *, tolerance: float = 1e-4):  # type: ignore[no-untyped-def]
    """Certified minimum of ``||E^-1 (x_i - x_j)||^2`` over candidate pairs: ``(CertifiedMinimum | None, i, j)``.

    Per pair, with ``D``, ``V``, ``A`` bounds of the scaled relative position, velocity and
    acceleration norms: ``|f'| <= 2 D V`` and ``|f''| <= 2 (V^2 + D A)``."""
    inv = collision.inverse
    lo, hi = traj.position_bounds()
    i, j = overlapping_pairs(lo, hi, SEPARATION_REPORT_CAP * np.asarray(collision.radii))
    if i.size == 0:
        return None, i, j
    reach = np.maximum(hi[i] - lo[j], hi[j] - lo[i])
    dist = np.linalg.norm(reach * inv, axis=1)
    vel = traj.relative_norm_bound(1, i, j, scale=inv)
    acc = traj.relative_norm_bound(2, i, j, scale=inv)

    def f(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        d = (traj.sample(t, i[items]) - traj.sample(t, j[items])) * inv
        return np.einsum("ij,ij->i", d, d)

    res = certified_minimum(
        f,
        2 * dist * vel,
        curvature=2 * (vel * vel + dist * acc),
        start=traj.start,
        end=traj.end,
        initial_samples=traj.suggested_samples(),
        tolerance=tolerance,
    )
    return res, i, j


def check_trajectory(traj: BoundedTrajectory, *, limits: Limits, collision: Ellipsoid | None) -> TrajectoryCheck:
    """Prove (or refute) that ``traj`` respects ``limits`` and ``collision`` on its whole window
    (``collision=None`` checks the limits only; the separation figures are then ``nan``)."""
    out: list[Violation] = []
    n = traj.n_drones

    sep, pi, pj = (None, None, None) if collision is None else separation_check(traj, collision)
    min_sep = min_sep_sampled = SEPARATION_REPORT_CAP if collision is not None else math.nan
    closest: tuple[int, int] | None = None
    closest_time: float | None = None
    if sep is not None and pi is not None and pj is not None:
        lower, sampled = math.sqrt(max(sep.lower_bound, 0.0)), math.sqrt(sep.value)
        min_sep, min_sep_sampled = min(lower, SEPARATION_REPORT_CAP), min(sampled, SEPARATION_REPORT_CAP)
        closest, closest_time = (int(pi[sep.item]), int(pj[sep.item])), sep.time
        if sampled < 1.0:
            bad = np.flatnonzero(sep.item_minimum < 1.0)
            out.append(
                Violation(
                    "separation",
                    closest,
                    sep.time,
                    sampled,
                    1.0,
                    f"{bad.size} drone pair(s) closer than the collision ellipsoid; worst: drones {closest[0]} and "
                    f"{closest[1]} at t={sep.time:.3f} s (separation {sampled:.3f} < 1)",
                )
            )
        elif lower < 1.0:
            out.append(
                Violation(
                    "unproven-separation",
                    closest,
                    sep.time,
                    lower,
                    1.0,
                    f"separation not proven: sampled minimum {sampled:.4f}, certified bound {lower:.4f} < 1",
                )
            )

    peak_v, v_sampled, v_drone, v_time = _squared_peak(traj, 1)
    peak_a, a_sampled, a_drone, a_time = _squared_peak(traj, 2)
    if peak_v > limits.max_velocity:
        out.append(
            Violation(
                "speed",
                (v_drone,),
                v_time,
                peak_v,
                limits.max_velocity,
                f"drone {v_drone} reaches {v_sampled:.3f} m/s at t={v_time:.3f} s "
                f"(max_velocity {limits.max_velocity:g} m/s)",
            )
        )
    if peak_a > limits.max_acceleration:
        out.append(
            Violation(
                "acceleration",
                (a_drone,),
                a_time,
                peak_a,
                limits.max_acceleration,
                f"drone {a_drone} reaches {a_sampled:.3f} m/s^2 at t={a_time:.3f} s "
                f"(max_acceleration {limits.max_acceleration:g} m/s^2)",
            )
        )

    # Thrust and tilt from w = a + g e_z (its derivatives are the jerk and the snap).
    gvec = np.array([0.0, 0.0, GRAVITY])
    w_max, w_sampled, w_drone, w_time = _squared_peak(traj, 2, offset=gvec)
    peak_thrust = limits.mass * w_max
    if limits.max_thrust is not None and peak_thrust > limits.max_thrust:
        out.append(
            Violation(
                "thrust",
                (w_drone,),
                w_time,
                peak_thrust,
                limits.max_thrust,
                f"drone {w_drone} needs {limits.mass * w_sampled:.3f} N at t={w_time:.3f} s "
                f"(max_thrust {limits.max_thrust:g} N)",
            )
        )

    # Tilt: sin^2(theta) = |a_h|^2 / |w|^2 with a_h the horizontal acceleration and w = a + g e_z.
    # With per-drone bounds H, Jh, Sh of |a_h| and its two derivatives, J, S of |jerk|, |snap|,
    # W >= |w| and F <= |w| (F = g - peak |a| > 0), the quotient rule bounds f' and f''; flights
    # without horizontal acceleration (H = Jh = 0) then need no refinement at all.
    floor = GRAVITY - peak_a
    drones = np.arange(n, dtype=np.intp)
    if floor > 0.05 * GRAVITY:
        ax2, ax3, ax4 = traj.axis_bounds(2), traj.axis_bounds(3), traj.axis_bounds(4)
        big_h, jh, sh = (np.hypot(b[:, 0], b[:, 1]) for b in (ax2, ax3, ax4))
        jerk, snap = traj.norm_bound(3), traj.norm_bound(4)
        big_w, f2 = GRAVITY + traj.norm_bound(2), floor * floor
        dp, ddp = 2 * big_h * jh, 2 * jh * jh + 2 * big_h * sh
        dq, ddq = 2 * big_w * jerk, 2 * jerk * jerk + 2 * big_w * snap
        p_max = big_h * big_h
        lip = dp / f2 + p_max * dq / f2**2
        curv = ddp / f2 + 2 * dp * dq / f2**2 + p_max * ddq / f2**2 + 2 * p_max * dq * dq / f2**3

        def neg_sin2(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
            w = traj.sample(t, drones[items], 2) + gvec
            return -(w[:, 0] ** 2 + w[:, 1] ** 2) / np.einsum("ij,ij->i", w, w)

        # Tolerance set in angle: TILT_TOLERANCE_DEG above the largest tilt seen on a coarse grid.
        grid = np.linspace(traj.start, traj.end, traj.suggested_samples())
        coarse = float(-neg_sin2(np.repeat(drones, grid.size), np.tile(grid, n)).min())
        theta0 = math.asin(math.sqrt(min(1.0, max(0.0, coarse))))
        tol = math.sin(min(math.pi / 2, theta0 + math.radians(TILT_TOLERANCE_DEG))) ** 2 - coarse
        tilt = certified_minimum(
            neg_sin2,
            lip,
            curvature=curv,
            start=traj.start,
            end=traj.end,
            initial_samples=traj.suggested_samples(),
            tolerance=max(tol, 1e-12),
        )
        peak_tilt = math.degrees(math.asin(math.sqrt(min(1.0, max(0.0, -tilt.lower_bound)))))
        tilt_drone, tilt_time = tilt.item, tilt.time
    else:
        t = np.linspace(traj.start, traj.end, 20 * traj.suggested_samples())
        w = traj.sample(np.repeat(t, n), np.tile(drones, t.size), 2).reshape(t.size, n, 3) + gvec
        tilts = np.arctan2(np.hypot(w[..., 0], w[..., 1]), w[..., 2])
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

    # Box: items (drone, axis, side); f = distance to that wall, |f'| <= axis speed, |f''| <= axis acc.
    item_drone = np.repeat(drones, 6)
    item_axis = np.tile(np.repeat(np.arange(3), 2), n)
    item_upper = np.tile(np.array([False, True] * 3), n)
    lo, hi = limits.lower, limits.upper

    def wall(items: NDArray[np.intp], t: FloatArray) -> FloatArray:
        ax = item_axis[items]
        x = traj.sample(t, item_drone[items])[np.arange(items.size), ax]
        return np.where(item_upper[items], hi[ax] - x, x - lo[ax])

    box = certified_minimum(
        wall,
        traj.axis_bounds(1)[item_drone, item_axis],
        curvature=traj.axis_bounds(2)[item_drone, item_axis],
        start=traj.start,
        end=traj.end,
        initial_samples=traj.suggested_samples(),
        tolerance=BOX_TOLERANCE / 10,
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
    elif box.lower_bound < -BOX_TOLERANCE:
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
