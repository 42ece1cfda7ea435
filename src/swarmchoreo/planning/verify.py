"""Verification of a transition, independent of the optimizer that produced it.

* separation in continuous time: pairs are pruned with the boxes of their control points (convex hull:
  a pair whose boxes are at least one radius apart on some axis can never collide), then
  :func:`swarmchoreo.core.certify.certified_minimum` proves ``||E^-1 (x_i - x_j)(t)|| >= 1`` with the per-pair
  Lipschitz bound ``max_k ||E^-1 (v_i - v_j)_k||`` over the control points of the relative velocity;
* box, speed, acceleration and tilt from the hull of the sub-curves' control points (certified bounds;
  the tilt cone ``||a_xy|| <= tan(theta) (g + a_z)`` is convex, so it holds where its hull points lie);
* continuity of derivatives 0..4 with mp1 at t_s and mp2 at t_e (relative error ``<= 1e-9``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarmchoreo.core.certify import certified_minimum, overlapping_pairs
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.planning.assignment import IntArray
from swarmchoreo.planning.basis import FloatArray, bernstein_matrix
from swarmchoreo.planning.bounds import BOUND_PIECES, hull_bounds, tilt_excess
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.primitives.motion import MotionPrimitive

CONTINUITY_TOLERANCE = 1e-9


@dataclass
class Verification:
    """Outcome of :func:`verify_transition`; every figure is a certified bound unless noted."""

    separation_ok: bool
    min_separation: float  # proven lower bound, ellipsoid units (inf when no pair can come close)
    sampled_min_separation: float  # smallest sampled value (>= true minimum)
    colliding_pairs: IntArray  # (C, 2) pairs with a sampled value below 1 (drone indices, mp1 order)
    unproven_pairs: IntArray  # (U, 2) pairs not proven separated (includes colliding ones)
    box_ok: bool
    box_violators: IntArray
    peak_speed: float  # certified upper bound, m/s
    peak_acceleration: float  # certified upper bound, m/s^2
    speed_ok: bool
    acceleration_ok: bool
    tilt_ok: bool
    continuity_error: float  # max relative error of derivatives 0..4 at both ends
    continuity_ok: bool
    pairs_checked: int
    details: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return (self.separation_ok and self.box_ok and self.speed_ok and self.acceleration_ok and self.tilt_ok
                and self.continuity_ok)


def separation_check(
    traj: BernsteinTrajectory, radii: FloatArray, *, tolerance: float = 1e-3
) -> tuple[float, float, IntArray, IntArray, int]:
    """Certified minimum separation of all pairs.

    Returns (proven lower bound, sampled minimum, colliding pairs (C, 2), unproven pairs (U, 2), pairs checked)."""
    cp = traj.control_points
    inv = 1.0 / np.asarray(radii, dtype=float)
    empty = np.zeros((0, 2), dtype=np.intp)
    i, j = overlapping_pairs(cp.min(axis=1), cp.max(axis=1), radii)
    if i.size == 0:
        return np.inf, np.inf, empty, empty, 0
    rel = (cp[i] - cp[j]) * inv  # (Pp, P+1, 3) scaled relative control points
    vel = (traj.derivative_control_points(1)[i] - traj.derivative_control_points(1)[j]) * inv
    lip = np.linalg.norm(vel, axis=-1).max(axis=1)  # |d/dt ||E^-1 dx||| <= ||E^-1 dv|| <= max over hull
    degree = traj.degree
    start, dur = traj.start, traj.duration

    def func(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        out = np.empty(items.size)
        step = 100_000
        for a in range(0, items.size, step):
            b = min(items.size, a + step)
            basis = bernstein_matrix(degree, (t[a:b] - start) / dur)
            out[a:b] = np.linalg.norm(np.einsum("kp,kpd->kd", basis, rel[items[a:b]]), axis=1)
        return out

    res = certified_minimum(func, lip, start=start, end=traj.end, initial_samples=32, tolerance=tolerance,
                            threshold=1.0, chunk=400_000)
    pairs = np.stack([i, j], axis=1)
    colliding = pairs[res.item_minimum < 1.0]
    if res.lower_bound >= 1.0:
        unproven = empty
    elif colliding.shape[0]:
        unproven = colliding
    else:
        # Which items are unproven is not reported; re-run per suspicious items (those sampled closest).
        suspicious = np.flatnonzero(res.item_minimum < 1.0 + tolerance + lip * dur / 32)
        unproven_list = []
        for p in suspicious.tolist():
            def single(it: np.ndarray, tt: np.ndarray, p: int = p) -> np.ndarray:
                return func(np.full(it.shape, p, dtype=np.intp), tt)

            r = certified_minimum(single, lip[p : p + 1], start=start, end=traj.end, initial_samples=32,
                                  tolerance=tolerance, threshold=1.0)
            if r.lower_bound < 1.0:
                unproven_list.append(pairs[p])
        unproven = np.array(unproven_list, dtype=np.intp).reshape(-1, 2)
    return float(res.lower_bound), float(res.value), colliding, unproven, int(i.size)


def boundary_derivatives(mp: MotionPrimitive, t: float, order: FloatArray | None = None) -> FloatArray:
    """Derivatives 0..4 of a primitive at time t, (5, N, 3), optionally reordered by ``order``."""
    out = np.stack([mp.evaluate(np.array([t]), derivative=k)[0] for k in range(5)])
    return out if order is None else out[:, order]


def continuity_error(traj: BernsteinTrajectory, start_derivs: FloatArray, end_derivs: FloatArray) -> float:
    """Max over drones, ends and k = 0..4 of ``||x^(k) - ref|| / max(1, ||ref||)``."""
    err = 0.0
    for t, ref in ((traj.start, start_derivs), (traj.end, end_derivs)):
        for k in range(5):
            got = traj.evaluate(np.array([t]), derivative=k)[0]
            e = np.linalg.norm(got - ref[k], axis=1) / np.maximum(1.0, np.linalg.norm(ref[k], axis=1))
            err = max(err, float(e.max()))
    return err


def verify_transition(
    traj: BernsteinTrajectory,
    *,
    start_derivs: FloatArray,
    end_derivs: FloatArray,
    limits: Limits,
    collision: Ellipsoid,
) -> Verification:
    """Check a swarm transition against the limits, the ellipsoid and the boundary states (5, N, 3)."""
    radii = np.asarray(collision.radii)
    lb, sampled, colliding, unproven, checked = separation_check(traj, radii)
    hb = hull_bounds(traj.control_points, traj.duration, BOUND_PIECES)
    tol = 1e-9 * (1.0 + np.abs(limits.upper - limits.lower))
    outside = np.any(hb.lower < limits.lower - tol, axis=1) | np.any(hb.upper > limits.upper + tol, axis=1)
    box_bad = np.flatnonzero(outside).astype(np.intp)
    peak_v = float(hb.speed.max())
    peak_a = float(hb.acceleration.max())
    cont = continuity_error(traj, start_derivs, end_derivs)
    return Verification(
        separation_ok=lb >= 1.0,
        min_separation=lb,
        sampled_min_separation=sampled,
        colliding_pairs=colliding,
        unproven_pairs=unproven,
        box_ok=box_bad.size == 0,
        box_violators=box_bad,
        peak_speed=peak_v,
        peak_acceleration=peak_a,
        speed_ok=peak_v <= limits.max_velocity * (1 + 1e-9),
        acceleration_ok=peak_a <= limits.max_acceleration * (1 + 1e-9),
        tilt_ok=bool(np.all(tilt_excess(hb.acceleration_points, limits) <= 1e-9)),
        continuity_error=cont,
        continuity_ok=cont <= CONTINUITY_TOLERANCE,
        pairs_checked=checked,
    )
