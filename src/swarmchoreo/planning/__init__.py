"""Transition planning (paper section III): assignment, candidates, collision resolution, verification.

``plan_transition(mp1, mp2, start=, end=, limits=, collision=)`` returns a :class:`TransitionPlan` whose
trajectories are single-piece Bernstein polynomials (:class:`BernsteinTrajectory`) on normalized time.
"""

from swarmchoreo.planning.cost import min_snap_cost, min_snap_cost_matrix
from swarmchoreo.planning.plan import TransitionPlan, TransitionReport, plan_transition
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.planning.verify import verify_transition

__all__ = [
    "BernsteinTrajectory",
    "TransitionPlan",
    "TransitionReport",
    "min_snap_cost",
    "min_snap_cost_matrix",
    "plan_transition",
    "verify_transition",
]
