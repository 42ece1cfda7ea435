"""Safety and feasibility checks of a motion primitive over its window, in continuous time.

Every figure is certified (see :mod:`swarmchoreo.core.proof`): the minimum separation is a proven lower
bound of ``min_t min_{i<j} ||E^-1 (x_i(t) - x_j(t))||`` over ``[start, end]`` (capped at
``SEPARATION_REPORT_CAP``), the peaks of speed, acceleration, tilt and thrust are proven upper
bounds, the box margin a proven lower bound: the guarantee holds between samples, not just at them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.proof import SEPARATION_REPORT_CAP, Violation, check_trajectory
from swarmchoreo.primitives.motion import MotionPrimitive

__all__ = ["SEPARATION_REPORT_CAP", "PrimitiveCheck", "check_primitive"]


@dataclass(frozen=True)
class PrimitiveCheck:
    """The checks of one primitive; ``violations`` are messages, ``details`` the structured form."""

    name: str
    n_drones: int
    frequencies_hz: tuple[float, ...]
    start: float
    end: float
    min_separation: float
    min_separation_sampled: float
    closest_pair: tuple[int, int] | None
    closest_time: float | None
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    peak_thrust: float
    box_margin: float
    violations: tuple[str, ...]
    details: tuple[Violation, ...] = ()

    @property
    def safe(self) -> bool:
        """True when no limit is violated and the separation is proven (>= 1)."""
        return not self.violations


def check_primitive(mp: MotionPrimitive, *, limits: Limits, collision: Ellipsoid) -> PrimitiveCheck:
    """Check ``mp`` against the flight box, the dynamic limits and the collision ellipsoid over
    ``[mp.start, mp.end]`` with continuous-time guarantees."""
    r = check_trajectory(mp, limits=limits, collision=collision)
    return PrimitiveCheck(
        name=mp.name,
        n_drones=mp.n_drones,
        frequencies_hz=tuple(float(w) / (2 * math.pi) for w in mp.frequencies),
        start=mp.start,
        end=mp.end,
        min_separation=r.min_separation,
        min_separation_sampled=r.min_separation_sampled,
        closest_pair=r.closest_pair,
        closest_time=r.closest_time,
        peak_speed=r.peak_speed,
        peak_acceleration=r.peak_acceleration,
        peak_tilt_deg=r.peak_tilt_deg,
        peak_thrust=r.peak_thrust,
        box_margin=r.box_margin,
        violations=tuple(v.message for v in r.violations),
        details=r.violations,
    )
