"""Safety and feasibility checks of a motion primitive over its window, in continuous time.

Every figure is certified by the one engine, :func:`swarmchoreo.core.proof.check_trajectory`: the
minimum separation is a proven lower bound of ``min_t min_{i<j} ||E^-1 (x_i(t) - x_j(t))||`` over
``[start, end]`` (capped at ``SEPARATION_REPORT_CAP``), the peaks of speed, acceleration, tilt and
thrust are proven upper bounds, the box margin a proven lower bound: the guarantee holds between
samples, not just at them. A primitive whose frequencies share a common period
(:attr:`~swarmchoreo.primitives.motion.MotionPrimitive.period`) is proven over one period whatever
its duration; an incommensurate one over its whole window. A rigid rotation
(:func:`~swarmchoreo.core.proof.rigid_frame`) has its separations proven in the body frame: only
the layout's neighbours within the report cap are examined, not every pair of the swept body, and
when the ellipsoid metric is invariant under the rotation (a vertical axis with equal x and y radii)
each separation is one constant. Memory stays within the certified minimum's grid budget
(:data:`~swarmchoreo.core.certify.GRID_BUDGET`) whatever the fleet.
"""

from __future__ import annotations

import dataclasses
import math

from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.proof import SEPARATION_REPORT_CAP, TrajectoryCheck, check_trajectory
from swarmchoreo.primitives.motion import MotionPrimitive

__all__ = ["SEPARATION_REPORT_CAP", "PrimitiveCheck", "check_primitive"]

PrimitiveCheck = TrajectoryCheck
"""The check of a primitive is a :class:`~swarmchoreo.core.proof.TrajectoryCheck` with its ``name`` and
``frequencies_hz`` filled in."""


def check_primitive(mp: MotionPrimitive, *, limits: Limits, collision: Ellipsoid) -> TrajectoryCheck:
    """Check ``mp`` against the flight box, the dynamic limits and the collision ellipsoid over
    ``[mp.start, mp.end]`` with continuous-time guarantees."""
    r = check_trajectory(mp, limits=limits, collision=collision)
    return dataclasses.replace(
        r, name=mp.name, frequencies_hz=tuple(float(w) / (2 * math.pi) for w in mp.frequencies)
    )
