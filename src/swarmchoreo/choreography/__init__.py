"""The one builder of a whole show (:func:`plan_show`) and its result, the :class:`Choreography`:
per segment the flown span, the desired motion and the command."""

from swarmchoreo.choreography.model import (
    FULL_SYNC_MAX_AMPLIFICATION,
    Choreography,
    CommandedShow,
    PlannedSegment,
    feasible_full_sync,
    plan_show,
    static_primitive,
    with_full_sync,
)

__all__ = [
    "FULL_SYNC_MAX_AMPLIFICATION",
    "Choreography",
    "CommandedShow",
    "PlannedSegment",
    "feasible_full_sync",
    "plan_show",
    "static_primitive",
    "with_full_sync",
]
