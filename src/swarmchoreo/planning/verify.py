"""Verification of a transition, independent of the optimizer that produced it.

Nothing here proves anything by itself: every figure comes from the one certified engine,
:func:`swarmchoreo.core.proof.check_trajectory`, run over :data:`HULL_PIECES` sub-curves of the
Bernstein polynomial (their control points hug the curve much more tightly than the whole curve's,
which sharpens every Lipschitz and curvature bound), and the continuity of derivatives 0..4 with the
boundary states comes from :func:`swarmchoreo.core.proof.continuity_check`. The result is the one
record of a trajectory's figures, :class:`~swarmchoreo.core.proof.TrajectoryCheck`, whose
``pair_separations`` give the colliding and unproven pairs the planner's repairs work from.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.proof import TrajectoryCheck, check_trajectory, continuity_check, merge_checks
from swarmchoreo.core.types import FloatArray, IntArray
from swarmchoreo.planning.bounds import BOUND_PIECES
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.primitives.motion import MotionPrimitive

HULL_PIECES = 8
"""Polynomial trajectories are proven as this many sub-curves (de Casteljau subdivision)."""

PLANNER_SEPARATION_PIECES = 4
"""Sub-curves of the planner's separation proof (only ">= 1" is proven there; 4 measured fastest)."""


def check_polynomial(
    traj: BernsteinTrajectory, *, limits: Limits, collision: Ellipsoid | None, tight: bool = True
) -> TrajectoryCheck:
    """:func:`~swarmchoreo.core.proof.check_trajectory` of ``traj``, merged into one check of its window.

    ``tight=True``: every figure over the :data:`HULL_PIECES` sub-curves. ``tight=False`` (the
    planner): the limits over the sub-curves between the breakpoints ``BOUND_PIECES`` of the
    candidates' QP constraints (so what those constraints enforce is already proven by the hull and
    needs no sample), the separation over :data:`PLANNER_SEPARATION_PIECES` sub-curves."""
    if tight:
        parts = [check_trajectory(p, limits=limits, collision=collision) for p in traj.pieces(HULL_PIECES)]
        return merge_checks(parts)
    breaks = BOUND_PIECES if isinstance(BOUND_PIECES, int) else tuple(BOUND_PIECES)
    parts = [check_trajectory(p, limits=limits, collision=None, tight=False) for p in traj.pieces(breaks)]
    if collision is not None:
        parts += [
            check_trajectory(p, limits=None, collision=collision, tight=False)
            for p in traj.pieces(PLANNER_SEPARATION_PIECES)
        ]
    return merge_checks(parts)


def boundary_derivatives(mp: MotionPrimitive, t: float, order: IntArray | None = None) -> FloatArray:
    """Derivatives 0..4 of a primitive at time t, (5, N, 3), optionally reordered by ``order``."""
    out = np.stack([mp.evaluate(np.array([t]), derivative=k)[0] for k in range(5)])
    return out if order is None else out[:, order]


def end_derivatives(traj: BernsteinTrajectory, t: float) -> FloatArray:
    """Derivatives 0..4 of ``traj`` at time t, (5, N, 3)."""
    return np.stack([traj.evaluate(np.array([t]), derivative=k)[0] for k in range(5)])


def verify_transition(
    traj: BernsteinTrajectory,
    *,
    start_derivs: FloatArray,
    end_derivs: FloatArray,
    limits: Limits,
    collision: Ellipsoid,
    tight: bool = False,
) -> TrajectoryCheck:
    """Check a swarm transition against the limits, the ellipsoid and the boundary states (5, N, 3).

    ``tight=False`` (the planner's default) proves or refutes every requirement but leaves alone what
    the trajectory's hull bounds already prove, so the figures are valid but possibly loose bounds
    (see :func:`~swarmchoreo.core.proof.check_trajectory`); ``tight=True`` refines every figure."""
    body = check_polynomial(traj, limits=limits, collision=collision, tight=tight)
    err0, v0 = continuity_check(end_derivatives(traj, traj.start), start_derivs, time=traj.start)
    err1, v1 = continuity_check(end_derivatives(traj, traj.end), end_derivs, time=traj.end)
    extra = tuple(v for v in (v0, v1) if v is not None)
    out = merge_checks([body], extra=extra) if extra else body
    return dataclasses.replace(out, continuity_error=max(err0, err1, 0.0 if math.isnan(out.continuity_error)
                                                          else out.continuity_error))


__all__ = ["HULL_PIECES", "boundary_derivatives", "check_polynomial", "end_derivatives", "verify_transition"]
