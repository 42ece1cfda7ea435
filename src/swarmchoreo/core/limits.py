"""Flight limits and the collision ellipsoid.

Conventions (used everywhere in swarmchoreo): SI units; the collision model is the axis-aligned
ellipsoid of Preiss et al. (2017): with ``E = diag(rx, ry, rz)`` two drones at ``p_i`` and ``p_j`` are
separated iff ``||E^-1 (p_i - p_j)||_2 >= 1``. The radii are therefore minimum centre distances along
each axis, and a separation of ``s`` "ellipsoid units" means ``||E^-1 (p_i - p_j)|| = s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import LimitsError

GRAVITY = 9.81
"""Standard gravity used for tilt and thrust figures, m/s^2."""

THRUST_TO_WEIGHT = 1.25
"""Collective thrust over weight of the command envelope: the weakest drone of a fleet whose mass and
thrust vary by up to 10 % (the flown verification's fleet). The simulated Crazyflie 2.x
(``cf2x_L250``: four rotors of at most 0.12 N lifting 31.9 g) has 1.53; with 10 % less thrust and 10 %
more mass, 1.53 * 0.9 / 1.1 = 1.25. A command that asks for more makes that drone sink behind it."""


def _vec3(value: ArrayLike, name: str, *, positive: bool = False) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise LimitsError(f"{name} must have 3 components, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise LimitsError(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise LimitsError(f"{name} must be positive, got {arr.tolist()}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _positive(value: float | None, name: str) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise LimitsError(f"{name} must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class Ellipsoid:
    """Collision ellipsoid ``E = diag(radii)`` (metres): minimum centre distance along x, y, z."""

    radii: tuple[float, float, float]

    def __init__(self, radii: ArrayLike) -> None:
        object.__setattr__(self, "radii", _vec3(radii, "Ellipsoid radii", positive=True))

    @property
    def inverse(self) -> NDArray[np.float64]:
        """``E^-1`` as a (3,) scale vector."""
        return 1.0 / np.asarray(self.radii)

    def separation(self, delta: ArrayLike) -> NDArray[np.float64]:
        """``||E^-1 delta||`` over the last axis of ``delta`` (..., 3) in ellipsoid units."""
        d = np.asarray(delta, dtype=float)
        return np.linalg.norm(d * self.inverse, axis=-1)


@dataclass(frozen=True)
class Limits:
    """Flight space box and dynamic limits.

    ``box_min``/``box_max`` bound every drone's position (m); ``max_velocity`` (m/s) and
    ``max_acceleration`` (m/s^2) bound the norms of velocity and acceleration. ``max_tilt_deg``
    optionally bounds the angle between ``a + g e_z`` and vertical that a quadrotor needs to follow
    the trajectory. ``mass`` (kg) and ``max_thrust`` (N, the whole vehicle) optionally bound the
    collective thrust ``m ||a + g e_z||``; by default they describe a Crazyflie 2.x class vehicle.
    Without ``max_thrust`` these limits bound no thrust (what :func:`~swarmchoreo.core.proof.check_trajectory`
    is given is what it certifies), but the vehicle still has one: a show's motion is planned and its
    primitives checked within :attr:`thrust_ceiling`, through :meth:`with_thrust_ceiling`.
    """

    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    max_velocity: float
    max_acceleration: float
    max_tilt_deg: float | None = None
    mass: float = 0.034
    max_thrust: float | None = None

    def __init__(
        self,
        box_min: ArrayLike,
        box_max: ArrayLike,
        max_velocity: float,
        max_acceleration: float,
        max_tilt_deg: float | None = None,
        mass: float = 0.034,
        max_thrust: float | None = None,
    ) -> None:
        lo = _vec3(box_min, "box_min")
        hi = _vec3(box_max, "box_max")
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise LimitsError(f"box_min {list(lo)} must be below box_max {list(hi)} on every axis")
        vmax = _positive(max_velocity, "max_velocity")
        amax = _positive(max_acceleration, "max_acceleration")
        tilt = _positive(max_tilt_deg, "max_tilt_deg")
        if tilt is not None and tilt >= 90:
            raise LimitsError(f"max_tilt_deg must be below 90 degrees, got {tilt}")
        m = _positive(mass, "mass")
        thrust = _positive(max_thrust, "max_thrust")
        if thrust is not None and m is not None and thrust <= m * GRAVITY:
            raise LimitsError(
                f"max_thrust {thrust} N cannot hover a {m} kg vehicle (needs more than {m * GRAVITY:.3f} N)"
            )
        object.__setattr__(self, "box_min", lo)
        object.__setattr__(self, "box_max", hi)
        object.__setattr__(self, "max_velocity", vmax)
        object.__setattr__(self, "max_acceleration", amax)
        object.__setattr__(self, "max_tilt_deg", tilt)
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "max_thrust", thrust)

    def to_dict(self) -> dict[str, Any]:
        """The constructor arguments as a JSON-ready dict (``Limits(**d)`` rebuilds it)."""
        return {
            "box_min": list(self.box_min),
            "box_max": list(self.box_max),
            "max_velocity": self.max_velocity,
            "max_acceleration": self.max_acceleration,
            "max_tilt_deg": self.max_tilt_deg,
            "mass": self.mass,
            "max_thrust": self.max_thrust,
        }

    def vehicle_thrust(self, thrust_to_weight: float = THRUST_TO_WEIGHT) -> float:
        """The vehicle's collective thrust (N): ``thrust_to_weight`` times the weight ``mass * g``
        (default :data:`THRUST_TO_WEIGHT`, the weakest drone of the fleet). The thrust of
        :meth:`command_envelope` when the show names no higher ``max_thrust``."""
        ratio = float(thrust_to_weight)
        if not math.isfinite(ratio) or ratio <= 1:
            raise LimitsError(f"thrust_to_weight must be above 1 (the vehicle must hover), got {thrust_to_weight!r}")
        return ratio * self.mass * GRAVITY

    @property
    def thrust_ceiling(self) -> float:
        """The collective thrust (N) a motion planned or checked against these limits may ask for: the
        show's ``max_thrust`` where it names one, else the vehicle's (:meth:`vehicle_thrust`, the thrust
        of :meth:`command_envelope`: near the floor the command is the desired motion, so a motion
        beyond it can never be flown). The one definition: the planner, the primitive check and the
        proof all see it as ``max_thrust`` of :meth:`with_thrust_ceiling`."""
        return self.max_thrust if self.max_thrust is not None else self.vehicle_thrust()

    def with_thrust_ceiling(self) -> Limits:
        """These limits with ``max_thrust`` set to :attr:`thrust_ceiling` (``self`` when it is set
        already): the limits a show's motion is planned and its primitives checked by, so that what
        the planner keeps, what ``check`` passes and what the proof certifies cannot disagree.
        (``Limits`` itself keeps ``max_thrust=None`` meaning "no thrust bound", e.g. for the
        benchmark's paper limits.)"""
        if self.max_thrust is not None:
            return self
        return Limits(self.box_min, self.box_max, self.max_velocity, self.max_acceleration, self.max_tilt_deg,
                      self.mass, self.thrust_ceiling)

    @property
    def thrust_per_kg(self) -> float | None:
        """``max_thrust / mass`` (m/s^2): the bound on ``||a + g e_z||``, or None without ``max_thrust``."""
        return None if self.max_thrust is None else self.max_thrust / self.mass

    def command_envelope(
        self,
        *,
        max_velocity: float = 4.0,
        max_acceleration: float = 15.0,
        max_tilt_deg: float = 60.0,
        thrust_to_weight: float = THRUST_TO_WEIGHT,
        margin: float = 0.1,
    ) -> Limits:
        """The envelope a *command* must stay in (a compensated reference, not the motion the audience sees).

        A lag-compensated command leads and overshoots the desired motion, so it is held to the
        vehicle's limits rather than the show's, and both are proven (the desired motion against
        ``self``):

        * the box grown by ``margin`` m on the sides and the top, but never below the floor
          (``box_min`` z): near the floor the correction fades out, so the controller never has to
          reach below it;
        * speed up to ``max_velocity`` m/s and acceleration up to ``max_acceleration`` m/s^2 (never
          below the show's own limits): what a Crazyflie 2.x class vehicle tracks;
        * tilt up to ``max_tilt_deg`` (never below the show's) and collective thrust up to
          ``thrust_to_weight`` times the weight ``mass * g`` (never below the show's ``max_thrust``;
          default :data:`THRUST_TO_WEIGHT`, all rotors at full speed). With full feed-forward the
          firmware turns the commanded acceleration into attitude and thrust, so those are the
          actuator limits the command must respect (60 degrees: far beyond where a Crazyflie's
          attitude loop is tuned, well below where a thrust-limited vehicle cannot turn back).
        """
        pad = float(margin)
        if not math.isfinite(pad) or pad < 0:
            raise LimitsError(f"margin must be >= 0 m, got {margin!r}")
        lo = np.asarray(self.box_min) - pad
        lo[2] = self.box_min[2]
        tilt = max(float(max_tilt_deg), self.max_tilt_deg or 0.0)
        thrust = max(self.vehicle_thrust(thrust_to_weight), self.max_thrust or 0.0)
        return Limits(
            lo,
            np.asarray(self.box_max) + pad,
            max(float(max_velocity), self.max_velocity),
            max(float(max_acceleration), self.max_acceleration),
            min(tilt, 89.0),
            self.mass,
            thrust,
        )

    @property
    def lower(self) -> NDArray[np.float64]:
        return np.asarray(self.box_min)

    @property
    def upper(self) -> NDArray[np.float64]:
        return np.asarray(self.box_max)
