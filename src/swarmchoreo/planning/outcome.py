"""Why a transition plan failed: a typed reason that drives the planner's repairs."""

from __future__ import annotations

from enum import StrEnum


class FailureReason(StrEnum):
    """The cause of a failed :class:`~swarmchoreo.planning.plan.TransitionPlan` (its value is the
    spelling in plan files and benchmark tables).

    ``BOUNDARY_COLLISION``: drones already collide at the start or the end (no transition helps).
    ``AVERAGE_SPEED``: a drone's straight line alone needs more than ``max_velocity`` on average
    (no trajectory helps with this assignment and duration). ``BOUNDARY_LIMITS``: a boundary state
    itself violates a limit near an end. ``LIMITS_INFEASIBLE``: the limits QP of a candidate has no
    solution. ``COLLISION_UNRESOLVED``: collision resolution did not converge. ``VERIFICATION_FAILED``:
    the certified proof of the resolved transition failed (the violations say which requirement)."""

    BOUNDARY_COLLISION = "boundary collision"
    AVERAGE_SPEED = "average speed"
    BOUNDARY_LIMITS = "boundary limits"
    LIMITS_INFEASIBLE = "limits infeasible"
    COLLISION_UNRESOLVED = "collision unresolved"
    VERIFICATION_FAILED = "verification failed"

    @property
    def is_limits(self) -> bool:
        """True for failures of the candidates' limits (repaired by limits-aware re-assignment and degree)."""
        return self in (FailureReason.AVERAGE_SPEED, FailureReason.BOUNDARY_LIMITS, FailureReason.LIMITS_INFEASIBLE)


__all__ = ["FailureReason"]
