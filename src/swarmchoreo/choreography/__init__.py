"""The one builder of a whole show (:func:`plan_show`) and its result, the :class:`Choreography`."""

from swarmchoreo.choreography.model import (
    FULL_SYNC_MAX_AMPLIFICATION,
    Choreography,
    CommandedShow,
    Segment,
    attach_full_sync,
    plan_show,
    static_primitive,
)

__all__ = [
    "FULL_SYNC_MAX_AMPLIFICATION",
    "Choreography",
    "CommandedShow",
    "Segment",
    "attach_full_sync",
    "plan_show",
    "static_primitive",
]
