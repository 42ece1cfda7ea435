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

A show's primitives are checked with ``show.limits.with_thrust_ceiling()``
(:meth:`~swarmchoreo.core.limits.Limits.with_thrust_ceiling`): the show's ``max_thrust``, else the
vehicle's thrust of the command envelope, the ceiling the planner keeps and the command is proven
against, so ``check`` passes what ``plan`` flies. A primitive that needs more thrust (or speed,
acceleration, tilt) than that gets :func:`fit_primitive`: the amplitude or the frequency at which
it would fit, computed from its own coefficients and verified by the certified check.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits
from swarmchoreo.core.proof import (
    MIN_THRUST,
    SEPARATION_REPORT_CAP,
    TrajectoryCheck,
    ViolationKind,
    check_trajectory,
)
from swarmchoreo.core.types import FloatArray
from swarmchoreo.primitives.motion import MotionPrimitive

__all__ = ["BOUNDARY_LEAD", "SEPARATION_REPORT_CAP", "PrimitiveCheck", "PrimitiveFit", "check_primitive",
           "check_primitives", "fit_primitive"]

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


BOUNDARY_LEAD = 0.1
"""Seconds beyond a primitive's window, on each side a planned segment meets it, that its check
covers: a transition meets a primitive with derivatives 0..4 equal, so its last (first) instants
follow the primitive's own motion, and a pair that motion brings together just outside the window
dooms every transition into (out of) it."""


def check_primitives(
    primitives: Sequence[MotionPrimitive], *, limits: Limits, collision: Ellipsoid,
    leads: Sequence[tuple[float, float]] | None = None,
) -> list[TrajectoryCheck]:
    """:func:`check_primitive` of a show's primitives against its ``limits`` held to the thrust ceiling
    (``limits.with_thrust_ceiling()``: the show's ``max_thrust``, else the vehicle's), the limits the
    planner plans them by and the command is proven against; each over its window grown by its
    ``leads`` (s before, s after: :data:`BOUNDARY_LEAD` where a planned segment meets it)."""
    lim = limits.with_thrust_ceiling()
    grown = [mp.over(mp.start - before, mp.end + after)
             for mp, (before, after) in zip(primitives, leads or [(0.0, 0.0)] * len(primitives), strict=True)]
    return [dataclasses.replace(check_primitive(mp, limits=lim, collision=collision), name=own.name)
            for mp, own in zip(grown, primitives, strict=True)]


# -- what would fit ------------------------------------------------------------------------------------
DYNAMIC_KINDS = frozenset({ViolationKind.SPEED, ViolationKind.ACCELERATION, ViolationKind.TILT, ViolationKind.THRUST})
"""The requirements a primitive meets by flying smaller or slower (:func:`fit_primitive`)."""

FIT_ATTEMPTS = 6
"""Scales :func:`fit_primitive` verifies before it gives up on one of its two options (each 3 % below the last)."""

_FLOOR = 2.0 * MIN_THRUST  # m/s^2 per kg the fit keeps g + a_z above (the proof bounds the tilt above MIN_THRUST)
_SAMPLE_BUDGET = 1 << 20  # (drone, time) samples per block of the fit's scan


@dataclass(frozen=True)
class PrimitiveFit:
    """What would make a primitive fit its dynamic limits: all its amplitudes times ``amplitude_scale``
    (the motion about its centres ``C``, frequencies kept), or all its frequencies times
    ``frequency_scale`` (the same path, flown slower), each verified: the scaled primitive passes the
    certified check (:func:`check_primitive`) against the limits it was fitted to. A scale is None when
    none was found that passes (e.g. drones that collide at any amplitude).

    ``needed_thrust`` is the primitive's certified peak collective thrust (N), ``thrust_ceiling`` the
    ceiling it was held to (N; :attr:`~swarmchoreo.core.limits.Limits.thrust_ceiling`) and
    ``ceiling_named`` whether the show named it (``max_thrust``) or it is the vehicle's (the weakest drone
    of the command envelope); ``mass`` kg. ``amplitudes`` (m) and ``frequencies_hz`` are the primitive's per
    mode (the largest displacement of any drone ``max_t |A sin + B cos|``: a wave mode's amplitude at its
    antinode, a rotation's largest radius; the frequency ``|w| / 2 pi``), ``fitted_*``
    the same after scaling (rounded down to what :attr:`message` prints: that is the primitive verified).
    ``violations`` the dynamic requirements it failed (:data:`DYNAMIC_KINDS`)."""

    name: str
    needed_thrust: float
    thrust_ceiling: float
    ceiling_named: bool
    mass: float
    amplitudes: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    amplitude_scale: float | None
    frequency_scale: float | None
    violations: tuple[ViolationKind, ...]

    @property
    def needed_g(self) -> float:
        """The peak collective thrust over the weight ``mass * g``."""
        return self.needed_thrust / (self.mass * GRAVITY)

    @property
    def ceiling_g(self) -> float:
        """The thrust ceiling over the weight."""
        return self.thrust_ceiling / (self.mass * GRAVITY)

    @property
    def fitted_amplitudes(self) -> tuple[float, ...] | None:
        s = self.amplitude_scale
        return None if s is None else tuple(a * s for a in self.amplitudes)

    @property
    def fitted_frequencies_hz(self) -> tuple[float, ...] | None:
        k = self.frequency_scale
        return None if k is None else tuple(f * k for f in self.frequencies_hz)

    @property
    def message(self) -> str:
        """E.g. ``wave-3 needs 1.43 g; the weakest drone has 1.25 g: amplitude <= 0.31 m at 0.45 Hz, or
        frequency <= 0.34 Hz``."""
        if ViolationKind.THRUST in self.violations:
            has = ("the show's max_thrust is" if self.ceiling_named else "the weakest drone has")
            head = f"{self.name} needs {self.needed_g:.2f} g; {has} {self.ceiling_g:.2f} g"
            if self.ceiling_named:
                head += f" ({self.thrust_ceiling:.3g} N)"
        else:
            head = f"{self.name} needs more {', '.join(k.value for k in self.violations)} than the limits allow"
        options = []
        amps, freqs = self.fitted_amplitudes, self.fitted_frequencies_hz
        if amps is not None and self.amplitude_scale is not None:
            at = _hz(self.frequencies_hz, down=False)
            if len(amps) == 1:
                options.append(f"amplitude <= {_down(amps[0])} m{' at ' + at if at else ''}")
            else:
                options.append(f"amplitudes x{_down(self.amplitude_scale)} (<= {', '.join(_down(a) for a in amps)} m)"
                               + (f" at {at}" if at else ""))
        if freqs is not None:
            word = "frequency" if len(freqs) == 1 else "frequencies"
            options.append(f"{word} <= {_hz(freqs, down=True)}")
        if not options:
            return f"{head}: no smaller amplitude or lower frequency passes the check"
        return f"{head}: {', or '.join(options)}"


def fit_primitive(
    mp: MotionPrimitive, *, limits: Limits, collision: Ellipsoid, check: TrajectoryCheck | None = None
) -> PrimitiveFit | None:
    """The amplitude or frequency at which ``mp`` would meet its dynamic limits (speed, acceleration, tilt,
    thrust), or None when it meets them already.

    ``limits`` are the show's: the fit holds the thrust to ``limits.with_thrust_ceiling()``, as the
    check of a show's primitives does. ``check``: the certified check of ``mp`` against those limits, if
    already made.

    From the coefficients: scaling the amplitudes by ``s`` scales velocity and acceleration by ``s``,
    scaling the frequencies by ``k`` scales them by ``k`` and ``k^2`` (the acceleration values ``a`` of one
    period are the same set either way). At every sample of ``a`` (and ``v``) over one period (the window
    when there is none) the largest ``s`` with ``||s a + g e_z|| <= T / m`` solves a quadratic (it holds for
    every smaller ``s``: the norm is convex in ``s`` and ``g < T / m`` at 0), the tilt
    ``|s a_xy| <= tan(theta) (g + s a_z)`` and ``g + s a_z`` above twice the proof's free-fall floor are
    linear in ``s``, speed and acceleration proportional; the smallest over samples and limits is the
    scale, ``k = sqrt`` of its acceleration part. Samples can miss the peak between them, so each
    suggestion (rounded down to two decimals) is verified with the certified check and lowered by 3 %
    until it passes (at most :data:`FIT_ATTEMPTS` tries); frequency scaling keeps the box and separations
    of a periodic primitive (the same configurations, visited slower), amplitude scaling may not, and
    the check decides both."""
    lim = limits.with_thrust_ceiling()
    if check is None:
        check = check_primitive(mp, limits=lim, collision=collision)
    kinds = tuple(dict.fromkeys(v.kind for v in check.violations if v.kind in DYNAMIC_KINDS))
    if not kinds or mp.n_modes == 0:
        return None
    s_speed, s_acc = _dynamic_scales(mp, lim)
    amps = tuple(float(a) for a in _mode_amplitudes(mp))
    freqs = tuple(abs(float(w)) / (2 * math.pi) for w in mp.frequencies)

    def settle(raw: float, reference: float, scaled: Callable[[float], MotionPrimitive]) -> float | None:
        # Round the suggestion down to what is printed (the largest mode's value), verify it, lower it
        # while it fails.
        value = raw
        if not reference > 0:
            return None
        for _ in range(FIT_ATTEMPTS):
            shown = _floor_nice(value * reference) / reference
            if not shown > 0:
                return None
            if check_primitive(scaled(shown), limits=lim, collision=collision).safe:
                return shown
            value = shown * 0.97
        return None

    amp_scale = settle(min(s_speed, s_acc, 1.0), max(amps), lambda s: mp.replace(
        sin_amplitudes=mp.sin_amplitudes * s, cos_amplitudes=mp.cos_amplitudes * s))
    freq_scale = settle(min(s_speed, math.sqrt(s_acc), 1.0), max(freqs),
                        lambda k: mp.replace(frequencies=mp.frequencies * k))
    return PrimitiveFit(
        name=mp.name, needed_thrust=float(check.peak_thrust), thrust_ceiling=lim.thrust_ceiling,
        ceiling_named=limits.max_thrust is not None, mass=lim.mass, amplitudes=amps, frequencies_hz=freqs,
        amplitude_scale=amp_scale, frequency_scale=freq_scale, violations=kinds,
    )


def _mode_amplitudes(mp: MotionPrimitive) -> FloatArray:
    """Per mode (M,), the largest displacement ``max_t |A sin(w t) + B cos(w t)|`` of any drone (m): the
    semi-major axis of the mode's ellipse (``|A|`` for a straight oscillation, the radius of a circle)."""
    a, b = mp.sin_amplitudes, mp.cos_amplitudes
    aa, bb, ab = (np.einsum("mnd,mnd->mn", x, y) for x, y in ((a, a), (b, b), (a, b)))
    peak2 = 0.5 * (aa + bb) + np.sqrt(0.25 * (aa - bb) ** 2 + ab**2)
    return np.asarray(np.sqrt(peak2).max(axis=1, initial=0.0))


def _fit_times(mp: MotionPrimitive) -> FloatArray:
    """Sample times of one period (the window when there is none, or it is shorter): 64 per period of the
    fastest mode, 256..8192."""
    period = mp.period
    span = mp.duration if period is None or not math.isfinite(period) else min(period, mp.duration)
    fmax = float(np.max(np.abs(mp.frequencies))) / (2 * math.pi)
    count = int(np.clip(math.ceil(span * fmax * 64) + 1, 256, 8192))
    return np.linspace(mp.start, mp.start + span, count)


def _scan(mp: MotionPrimitive, derivative: int) -> list[FloatArray]:
    """``mp``'s derivative at :func:`_fit_times`, in blocks of drones, each (T * n, 3)."""
    t = _fit_times(mp)
    per = max(1, _SAMPLE_BUDGET // t.size)
    out = []
    for lo in range(0, mp.n_drones, per):
        block = slice(lo, lo + per)
        sub = mp.replace(points=mp.points[block], center=mp.center[block],
                         sin_amplitudes=mp.sin_amplitudes[:, block], cos_amplitudes=mp.cos_amplitudes[:, block])
        out.append(sub.evaluate(t, derivative).reshape(-1, 3))
    return out


def _dynamic_scales(mp: MotionPrimitive, limits: Limits) -> tuple[float, float]:
    """``(s_velocity, s_acceleration)``: the largest scales of the velocity and of the acceleration that
    keep every sample within ``max_velocity``, resp. within the acceleration, tilt, free-fall floor and
    thrust limits. An amplitude scale scales both (at most the smaller), a frequency scale ``k`` the
    velocity by ``k`` and the acceleration by ``k^2``."""
    peak_v = max((float(np.linalg.norm(v, axis=1).max(initial=0.0)) for v in _scan(mp, 1)), default=0.0)
    s_v = math.inf if peak_v <= 0 else limits.max_velocity / peak_v
    g = GRAVITY
    ceiling = limits.thrust_per_kg
    tan = None if limits.max_tilt_deg is None else math.tan(math.radians(limits.max_tilt_deg))
    s = math.inf
    for a in _scan(mp, 2):
        norm2 = np.einsum("ij,ij->i", a, a)
        moving = norm2 > 1e-24
        a, norm2 = a[moving], norm2[moving]
        if not a.shape[0]:
            continue
        az = a[:, 2]
        s = min(s, limits.max_acceleration / float(np.sqrt(norm2.max())))
        if ceiling is not None:  # ||s a + g e_z||^2 = T^2: the positive root
            root = (-g * az + np.sqrt(g * g * az * az + norm2 * (ceiling * ceiling - g * g))) / norm2
            s = min(s, float(root.min()))
        falling = az < 0
        if np.any(falling):
            s = min(s, float(((g - _FLOOR) / -az[falling]).min()))
        if tan is not None:
            d = np.hypot(a[:, 0], a[:, 1]) - tan * az
            tilting = d > 0
            if np.any(tilting):
                s = min(s, float((tan * g / d[tilting]).min()))
    return s_v, s


def _floor_nice(x: float) -> float:
    """``x`` rounded down to two decimals (two significant digits below 0.1)."""
    if not (x > 0 and math.isfinite(x)):
        return 0.0
    digits = 2 if x >= 0.1 else 1 - math.floor(math.log10(x))
    scale = 10.0**digits
    return math.floor(x * scale * (1 + 1e-12)) / scale


def _down(x: float) -> str:
    """``x`` as :func:`_floor_nice` rounds it (a bound stated with ``<=`` is never rounded up)."""
    v = _floor_nice(x)
    return f"{v:.2f}" if v >= 0.1 else f"{v:.2g}"


def _hz(freqs: tuple[float, ...], *, down: bool) -> str:
    moving = [f for f in freqs if f > 0]
    text = [_down(f) if down else (f"{f:.2f}" if f >= 0.1 else f"{f:.2g}") for f in moving]
    return "" if not moving else ", ".join(text) + " Hz"
