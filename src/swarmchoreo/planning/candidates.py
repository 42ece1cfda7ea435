"""Candidate trajectories (paper section III-C-1): min-snap per drone, with limits for all t.

The unconstrained min-snap curve has a closed form (``z* = -K d``) and is computed for all drones at
once. Only drones whose certified hull bounds violate a limit get a QP: minimize the cost over the
free control points subject to the lazily generated linear limit rows of
:class:`~swarmchoreo.planning.bounds.LinearBounds` (exact box, inscribed-polytope velocity and
acceleration balls), solved with piqp.

The cost is the snap alone unless the min-snap curves leave the flight box. A primitive's jerk and snap
at a transition's ends (a fast wave's reach 10-1000 m/s^3 and m/s^4) carry a long min-snap curve far out:
snap costs little over seconds, so the curve lets its jerk fade slowly and its acceleration build up (in
the experiment-radii benchmark, 76 % of the transitions' min-snap hulls left the 5 x 5 x 2 m box, one by
65 m). Clipped drone by drone, such curves press the swarm against the walls, where the drones are
squeezed into each other and the resolution fails or takes seconds. There, every drone's cost adds
``tether`` times its acceleration energy (both over normalized time), with the smallest weight of
:data:`TETHER_WEIGHTS` whose curves all keep the box: the same weight for the whole swarm, so that a
motion the drones share stays shared (bench/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray
from swarmchoreo.planning.basis import basis_data, control_points_from, evaluate_tau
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
    tether: float = 0.0  # the weight of the acceleration energy in the cost (0: min snap)
    qp_drones: int = 0
    qp_solves: int = 0


TETHER_WEIGHTS = (1e2, 1e3, 1e4, 1e5)
"""Weights of the acceleration energy tried in turn when the min-snap curves leave the flight box. With
weight w, a curve settles from its boundary state within about w^(-1/4) of the transition (0.32, 0.18,
0.10, 0.056), not over all of it; the last is used when none keeps the box (the QP then clips)."""


def unconstrained_free(d: FloatArray, degree: int, tether: float = 0.0) -> FloatArray:
    """Free control points of least cost (min snap, plus ``tether`` times the acceleration energy) for
    boundary vectors d (N, 3, 10) -> (N, 3, nf)."""
    return np.asarray(-np.einsum("fb,nab->naf", basis_data(degree, tether).K, d))


_BOX_SAMPLES = np.linspace(0.0, 1.0, 65)


def tethered_free(d: FloatArray, degree: int, limits: Limits) -> tuple[float, FloatArray]:
    """(tether, free points) of the unconstrained candidates: min snap (tether 0) when every drone's curve
    keeps the flight box at 65 samples, else the first of :data:`TETHER_WEIGHTS` for which they all do
    (the last when none does). Only a choice of cost: the limits QP still enforces the box for all t."""
    tether = 0.0
    z = unconstrained_free(d, degree)
    for weight in TETHER_WEIGHTS:
        p = evaluate_tau(control_points_from(d, z, degree), _BOX_SAMPLES)
        if np.all(p >= limits.lower) and np.all(p <= limits.upper):
            break
        tether = weight
        z = unconstrained_free(d, degree, tether)
    return tether, z


def candidate_qp_terms(d_n: FloatArray, degree: int, tether: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """Hessian (3nf, 3nf) and gradient (3nf,) of the cost ``sum_a c_a^T H c_a`` in the free points (the
    snap, plus ``tether`` times the acceleration energy)."""
    bd = basis_data(degree, tether)
    hz = bd.Hz
    lin = bd.Nz.T @ bd.H @ bd.M  # (nf, 10)
    hess = np.kron(np.eye(3), 2.0 * hz)
    grad = np.concatenate([2.0 * lin @ d_n[a] for a in range(3)])
    return np.asarray(hess, dtype=float), np.asarray(grad, dtype=float)


def candidates(d: FloatArray, *, duration: float, limits: Limits, degree: int, tether: bool = True) -> CandidateResult:
    """Candidate trajectories for boundary vectors d (N, 3, 10) over a transition of ``duration`` s;
    ``tether=False``: min snap whatever the box (the paper's candidates)."""
    weight, z = tethered_free(d, degree, limits) if tether else (0.0, unconstrained_free(d, degree))
    cp = control_points_from(d, z, degree)
    bad = np.flatnonzero(violations(cp, duration, limits))
    res = CandidateResult(control_points=cp, free=z, tether=weight)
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
        hess, grad = candidate_qp_terms(d[n], degree, weight)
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
