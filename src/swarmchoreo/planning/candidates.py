"""Candidate trajectories (paper section III-C-1): min-snap per drone, with limits for all t.

The unconstrained min-snap curve has a closed form (``z* = -K d``) and is computed for all drones at
once. Only drones whose certified hull bounds violate a limit get a QP: minimize the snap cost over the
free control points subject to the lazily generated linear limit rows of
:class:`~swarmchoreo.planning.bounds.LinearBounds` (exact box, inscribed-polytope velocity and
acceleration balls), solved with piqp.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import basis_data, control_points_from
from swarmchoreo.planning.bounds import LinearBounds, violations
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.planning.qp import solve_with_bounds


@dataclass
class CandidateResult:
    """Candidate control points (N, P+1, 3), which drones failed and why: ``failed[n]`` is the typed
    reason and a text for display."""

    control_points: FloatArray
    free: FloatArray  # (N, 3, nf) free control points
    failed: dict[int, tuple[FailureReason, str]] = field(default_factory=dict)
    qp_drones: int = 0
    qp_solves: int = 0


def unconstrained_free(d: FloatArray, degree: int) -> FloatArray:
    """Min-snap free control points for boundary vectors d (N, 3, 10) -> (N, 3, nf)."""
    return np.asarray(-np.einsum("fb,nab->naf", basis_data(degree).K, d))


def snap_qp_terms(d_n: FloatArray, degree: int) -> tuple[FloatArray, FloatArray]:
    """Hessian (3nf, 3nf) and gradient (3nf,) of the snap cost ``sum_a c_a^T H c_a`` in the free points."""
    bd = basis_data(degree)
    hz = bd.Hz
    lin = bd.Nz.T @ bd.H @ bd.M  # (nf, 10)
    hess = np.kron(np.eye(3), 2.0 * hz)
    grad = np.concatenate([2.0 * lin @ d_n[a] for a in range(3)])
    return np.asarray(hess, dtype=float), np.asarray(grad, dtype=float)


def candidates(d: FloatArray, *, duration: float, limits: Limits, degree: int) -> CandidateResult:
    """Candidate trajectories for boundary vectors d (N, 3, 10) over a transition of ``duration`` s."""
    z = unconstrained_free(d, degree)
    cp = control_points_from(d, z, degree)
    bad = np.flatnonzero(violations(cp, duration, limits))
    res = CandidateResult(control_points=cp, free=z)
    # Necessary condition, exact: the straight line needs average speed ||p_e - p_s|| / T <= max_velocity.
    avg = np.linalg.norm(d[:, :, 5] - d[:, :, 0], axis=1) / duration
    for n in bad.tolist():
        if avg[n] > limits.max_velocity:
            res.failed[n] = (FailureReason.AVERAGE_SPEED, f"the move needs an average speed above max_velocity "
                             f"(worst {float(avg[bad].max()):.2f} > {limits.max_velocity:g} m/s)")
            continue
        lb = LinearBounds(d[n], duration, limits, degree)
        reason = lb.fixed_violation()
        if reason is not None:
            res.failed[n] = (FailureReason.BOUNDARY_LIMITS, reason)
            continue
        hess, grad = snap_qp_terms(d[n], degree)
        out = solve_with_bounds(hess, grad, lb, z[n].reshape(-1))
        res.qp_drones += 1
        res.qp_solves += out.solves
        if not out.ok:
            res.failed[n] = (FailureReason.LIMITS_INFEASIBLE,
                             f"limits infeasible for this transition time (QP status {out.status})")
            continue
        z[n] = out.x.reshape(3, -1)
    res.control_points = control_points_from(d, z, degree)
    res.free = z
    return res
