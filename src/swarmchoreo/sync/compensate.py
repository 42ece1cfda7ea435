"""Amplitude/phase compensation of desired trajectories (paper eq. 7, and beyond).

:func:`compensate` is the paper's method for a motion primitive: each mode ``m`` and axis ``i`` is
scaled by ``kappa = 1 / |H_i(j w_m)|`` and shifted by ``phi = -arg H_i(j w_m)``. In closed form on the
amplitudes, ``kappa (A sin(w t + phi) + B cos(w t + phi)) = A'' sin(w t) + B'' cos(w t)`` with

    A'' = kappa (A cos(phi) - B sin(phi)),   B'' = kappa (A sin(phi) + B cos(phi)),

so the result is again a :class:`~swarmchoreo.primitives.MotionPrimitive` (same centres).

:func:`compensate_reference` goes beyond the paper and compensates a whole reference, transitions
included, by band-limited inversion of the measured response over the known future reference: the show is
known in advance, so the inversion may be non-causal. The reference is sampled on a uniform grid
over ``[t_start - pad, t_end + pad]`` (outside ``[t_start, t_end]`` it is evaluated itself, or held at
its end values), closed into a smooth periodic signal by a blend segment, transformed by FFT, divided
by the response ``H(j w)`` (by default the measured table, interpolated) up to ``bandwidth_hz``
with a raised-cosine roll-off to zero over
``rolloff_hz`` above it, and transformed back. The result is represented by a degree-7 interpolating
B-spline (``scipy.interpolate.make_interp_spline``, C^6) through the compensated samples, so
derivatives 0..6 are continuous (0..4 are what the simulators and exporters use).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.fft import irfft, next_fast_len, rfft, rfftfreq
from scipy.interpolate import BSpline, make_interp_spline

from swarmchoreo.core.errors import ChoreoError, CompensationError
from swarmchoreo.core.limits import GRAVITY, Limits
from swarmchoreo.core.proof import ViolationKind, check_trajectory
from swarmchoreo.core.types import MEMORY_BUDGET, FloatArray, drone_name, drone_names
from swarmchoreo.primitives import MotionPrimitive
from swarmchoreo.sync.response import AXES, FrequencyResponse, ResponseModel, TableModel, parse_axes
from swarmchoreo.sync.response_set import ResponseSet

_TOL = 1e-9
COMMAND_BOX_TOLERANCE = 1e-3
"""Metres a fully compensated reference may pass a box wall: the band-limited inversion rings by
micrometres around drones at rest on the floor, which is not a flight outside the space."""
SPLINE_DEGREE = 7
REFERENCE_MEMORY_BUDGET = MEMORY_BUDGET
"""Bytes the whole-show compensation may hold (:data:`~swarmchoreo.core.types.MEMORY_BUDGET`)."""
EVALUATE_VALUES = 2**22
"""Values (8 bytes each) of one block of the whole reference evaluated for its figures (32 MiB)."""
GRID_TABLE_VALUES = 2**24
"""Values (8 bytes each) a :class:`ReferenceWindow` may hold per derivative for its grid table:
every drone on its suggested grid (128 MiB; a 1000-drone window on the 4096-sample cap needs 94 MiB)."""
"""Bytes a whole-reference compensation may hold (its samples and spline are (T, N, 3) arrays)."""
FLOOR_FADE = (0.02, 0.30)
"""Heights (m) above the floor between which a whole-reference correction fades in: none below the
first (a drone on its pad or just lifting off is commanded its desired motion, so the command never
reaches below the floor), all of it above the second, a C-infinity blend of the desired height in
between (the faded command stays as smooth as the reference)."""


class Reference(Protocol):
    """Anything with ``evaluate(t (T,), derivative=k) -> (T, N, 3)`` (SI units, absolute show time)."""

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> Any: ...


def _error(message: str, **attrs: Any) -> CompensationError:
    err = CompensationError(message)
    for key, value in attrs.items():
        setattr(err, key, value)
    return err


# --------------------------------------------------------------------------------------------------
# Paper eq. 7 on a motion primitive
# --------------------------------------------------------------------------------------------------
def compensation_factors(
    primitive: MotionPrimitive, response: FrequencyResponse, *, model: bool = False
) -> tuple[FloatArray, FloatArray]:
    """``kappa = 1 / |H_i(j w_m)|`` and ``phi = -arg H_i(j w_m)`` (rad) per mode and axis, each (M, 3).

    ``H`` comes from ``response.at`` (linear interpolation of the look-up table, or the fitted model
    with ``model=True``) at ``|w_m| / 2 pi`` Hz, below the lowest measured frequency from the table's
    interpolation towards ``H(0) = 1`` (:class:`~swarmchoreo.sync.response.TableModel`, what the
    whole-show inversion uses); for a negative ``w_m`` the phase changes sign (``H`` of
    a real system is conjugate-symmetric). A mode/axis with zero amplitude for every drone, and a
    mode with ``w_m = 0`` (a constant offset; a position controller has unit DC gain), keep
    ``kappa = 1, phi = 0``. Raises :class:`CompensationError` naming the primitive, the frequency and
    the axis when the response cannot be evaluated there (above the measured range, axis not
    measured, zero gain).
    """
    m_count = primitive.n_modes
    kappa = np.ones((m_count, 3))
    phi = np.zeros((m_count, 3))
    mag = np.sqrt(primitive.sin_amplitudes**2 + primitive.cos_amplitudes**2)  # (M, N, 3)
    for m in range(m_count):
        w = float(primitive.frequencies[m])
        if w == 0:
            continue
        f_hz = abs(w) / (2 * math.pi)
        for i in range(3):
            if not np.any(mag[m, :, i] > 0):
                continue
            try:
                if not model and i in response.measured_axes and f_hz < response.frequency_range(axis=i)[0]:
                    # below the lowest measurement: the table towards H(0) = 1, as the whole-show inversion
                    h = complex(TableModel(response).response(np.array([f_hz]), axis=i)[0])
                    gain, phase = abs(h), math.atan2(h.imag, h.real)
                else:
                    gain, phase = response.gain_phase(f_hz, axis=i, model=model)
            except CompensationError as exc:
                raise _error(
                    f"cannot compensate primitive {primitive.name!r}: mode {m} at {f_hz:.4g} Hz "
                    f"on axis {AXES[i]}: {exc}",
                    primitive=primitive.name, frequency_hz=f_hz, axis=AXES[i],
                ) from None
            gain = float(gain)
            if not math.isfinite(gain) or gain <= 1e-9:
                raise _error(
                    f"cannot compensate primitive {primitive.name!r}: the response gain at {f_hz:.4g} Hz on axis "
                    f"{AXES[i]} is {gain:g}, so the amplification 1/|H| is unbounded",
                    primitive=primitive.name, frequency_hz=f_hz, axis=AXES[i],
                )
            kappa[m, i] = 1.0 / gain
            phi[m, i] = -math.copysign(1.0, w) * float(phase)
    return kappa, phi


def compensate(
    primitive: MotionPrimitive,
    response: FrequencyResponse | Sequence[FrequencyResponse],
    *,
    limits: Limits | None = None,
    model: bool = False,
) -> MotionPrimitive:
    """The paper's synchronized reference (eq. 7) for ``primitive`` as a new MotionPrimitive.

    ``response`` is one response for every point, or one per point (the response of the drone
    that flies it: each point is compensated through its own).

    ``kappa``/``phi`` from :func:`compensation_factors`; amplitudes are rewritten in closed form
    (module docstring); centres, points, frequencies, times and name are kept. With ``limits`` the
    compensated primitive must stay feasible by its analytic bounds (``amplitude_envelope`` for the
    box, ``norm_bound`` for speed and acceleration, and tilt / thrust when ``limits`` sets them);
    otherwise :class:`CompensationError` names the primitive, the limit, the drone and the mode
    frequency and axis whose amplification contributes most (attributes ``primitive``,
    ``frequency_hz``, ``axis``, ``drone``, ``limit``).
    """
    if not isinstance(primitive, MotionPrimitive):
        raise CompensationError(f"compensate needs a MotionPrimitive, got {type(primitive).__name__}")
    per_point = [response] * primitive.n_drones if isinstance(response, FrequencyResponse) else list(response)
    if len(per_point) != primitive.n_drones or not all(isinstance(r, FrequencyResponse) for r in per_point):
        raise CompensationError(f"compensate needs a FrequencyResponse, or one per point ({primitive.n_drones}), "
                                f"got {type(response).__name__}")
    a = primitive.sin_amplitudes
    b = primitive.cos_amplitudes
    new_a, new_b = np.empty_like(a), np.empty_like(b)
    kappa = np.ones((primitive.n_modes, 3))
    for resp in {id(r): r for r in per_point}.values():  # each distinct response on its points
        pts = np.array([p for p, r in enumerate(per_point) if r is resp], dtype=np.intp)
        kap, phi = compensation_factors(primitive, resp, model=model)
        k = kap[:, None, :]
        c, s = np.cos(phi)[:, None, :], np.sin(phi)[:, None, :]
        new_a[:, pts] = (k * (a[:, pts] * c - b[:, pts] * s))
        new_b[:, pts] = (k * (a[:, pts] * s + b[:, pts] * c))
        kappa = np.maximum(kappa, kap)  # the largest amplification, for the feasibility message
    try:
        out = primitive.replace(sin_amplitudes=new_a, cos_amplitudes=new_b)
    except ChoreoError as exc:  # pragma: no cover - shapes are preserved
        raise CompensationError(f"cannot build the compensated primitive {primitive.name!r}: {exc}") from None
    if limits is not None:
        _check_primitive(primitive, out, kappa, limits)
    return out


KEPT_LEVELS = (1.0, 0.75, 0.5, 0.25, 0.0)
"""The fractions of the correction a command may keep where all of it cannot be proven, tried in turn
(at 0 the command is the desired motion itself)."""


def blend_primitive(primitive: MotionPrimitive, compensated: MotionPrimitive, kept: float) -> MotionPrimitive:
    """``primitive + kept (compensated - primitive)``: the part ``kept`` of the correction (a primitive
    again: the amplitudes are linear, centres and frequencies shared)."""
    k = float(kept)
    return compensated.replace(
        sin_amplitudes=primitive.sin_amplitudes + k * (compensated.sin_amplitudes - primitive.sin_amplitudes),
        cos_amplitudes=primitive.cos_amplitudes + k * (compensated.cos_amplitudes - primitive.cos_amplitudes),
    )


def feasible_compensation(
    primitive: MotionPrimitive,
    response: FrequencyResponse | Sequence[FrequencyResponse],
    *,
    limits: Limits,
    model: bool = False,
    at_most: float = 1.0,
    bound_by: tuple[str, ...] = (),
) -> tuple[MotionPrimitive, float, tuple[str, ...]]:
    """:func:`compensate` keeping the largest fraction of :data:`KEPT_LEVELS`, at most ``at_most``, of
    the correction whose primitive the certified engine proves within ``limits``: (command, fraction
    kept, the violation kinds that bound it, with ``bound_by`` when a caller capped it). Never raises
    for feasibility: at 0 the command is ``primitive`` itself (whose own figures the show's proof
    judges)."""
    full = compensate(primitive, response, model=model)
    bound: set[str] = set(bound_by)
    for kept in (v for v in KEPT_LEVELS if v <= at_most):
        command = full if kept == 1.0 else blend_primitive(primitive, full, kept)
        if kept == 0.0:
            return command, kept, tuple(sorted(bound))
        found = check_trajectory(command, limits=limits, collision=None).violations
        if not found:
            return command, kept, tuple(sorted(bound))
        bound |= {v.kind.value for v in found}
    raise AssertionError("KEPT_LEVELS ends at 0")  # pragma: no cover


def _blame(
    primitive: MotionPrimitive, kappa: FloatArray, drone: int, order: int, axes: tuple[int, ...]
) -> tuple[int, int]:
    """(mode, axis) whose amplification adds most to the ``order``-th derivative bound of ``drone``."""
    mag = np.sqrt(primitive.sin_amplitudes[:, drone] ** 2 + primitive.cos_amplitudes[:, drone] ** 2)  # (M, 3)
    w = np.abs(primitive.frequencies)[:, None] ** order
    gain = w * (kappa - 1.0) * mag
    mask = np.full(gain.shape, -np.inf)
    mask[:, list(axes)] = gain[:, list(axes)]
    m, i = np.unravel_index(int(np.argmax(mask)), mask.shape)
    return int(m), int(i)


def _check_primitive(original: MotionPrimitive, comp: MotionPrimitive, kappa: FloatArray, limits: Limits) -> None:
    name = original.name
    if comp.n_modes == 0:
        return

    def fail(limit: str, drone: int, detail: str, order: int, axes: tuple[int, ...]) -> CompensationError:
        m, i = _blame(original, kappa, drone, order, axes)
        f_hz = abs(float(original.frequencies[m])) / (2 * math.pi)
        return _error(
            f"compensated primitive {name!r} is infeasible: {limit}: {detail}; "
            f"the largest "
            f"amplification is mode {m} at {f_hz:.4g} Hz on axis {AXES[i]} (kappa {kappa[m, i]:.3g})",
            primitive=name, frequency_hz=f_hz, axis=AXES[i], drone=drone, limit=limit,
        )

    # Certified continuous-time figures of the compensated primitive (the same proof as `check`).
    result = check_trajectory(comp, limits=limits, collision=None)
    if not result.violations:
        return
    v = result.violations[0]
    drone = v.drones[0] if v.drones else 0
    axes: tuple[int, ...] = (0, 1, 2) if v.axis is None else (v.axis,)
    raise fail(_LIMIT_NAMES.get(v.kind, str(v.kind)), drone, v.message, _ORDERS.get(v.kind, 2), axes)


_ORDERS = {ViolationKind.BOX: 0, ViolationKind.SPEED: 1, ViolationKind.ACCELERATION: 2}
"""The derivative order whose amplification a violation of each kind blames."""
_LIMIT_NAMES = {
    ViolationKind.BOX: "box", ViolationKind.SPEED: "max_velocity", ViolationKind.ACCELERATION: "max_acceleration",
    ViolationKind.TILT: "max_tilt_deg", ViolationKind.THRUST: "max_thrust",
}


# --------------------------------------------------------------------------------------------------
# Full-reference band-limited inversion
# --------------------------------------------------------------------------------------------------
def _smooth_step(u: FloatArray) -> FloatArray:
    """C-infinity step from 0 (u <= 0) to 1 (u >= 1)."""
    u = np.clip(u, 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        a = np.where(u > 0, np.exp(-1.0 / np.where(u > 0, u, 1.0)), 0.0)
        b = np.where(u < 1, np.exp(-1.0 / np.where(u < 1, 1.0 - u, 1.0)), 0.0)
    return np.asarray(a / (a + b))


CORRECTION_FADE = 3.0
"""Seconds over which a whole-show command's kept fraction of the correction changes between a span
that keeps less and its neighbours (a C-infinity blend outside the span, so the span itself keeps
exactly its fraction and the command stays as smooth as the reference)."""


@dataclass(frozen=True)
class CorrectionProfile:
    """How much of the full correction a whole-show command keeps, span by span: on span ``k``
    (``starts[k]``..``ends[k]``, s) the command is ``desired + kept[k] (compensated - desired)``, and
    outside a span that keeps less the weight rises back to 1 over :data:`CORRECTION_FADE` s.
    ``limits[k]`` names the requirements that bound span ``k`` (violation kinds of the command's proof,
    e.g. ``"thrust"``, ``"separation"``; empty where it keeps all), and ``predicted_error[k]`` (m) the
    tracking error that giving up ``1 - kept[k]`` of the correction is predicted to leave there: that
    fraction of the largest correction on the span (an estimate, not a bound)."""

    starts: tuple[float, ...]
    ends: tuple[float, ...]
    kept: tuple[float, ...]
    limits: tuple[tuple[str, ...], ...] = ()
    predicted_error: tuple[float, ...] = ()
    fade: float = CORRECTION_FADE

    @property
    def full(self) -> bool:
        """Every span keeps all of the correction."""
        return all(k >= 1.0 for k in self.kept)

    def weight(self, t: ArrayLike) -> FloatArray:
        """The kept fraction at show times ``t`` (T,), in [0, 1]."""
        tt = np.asarray(t, dtype=float)
        w = np.ones(tt.shape)
        for a, b, k in zip(self.starts, self.ends, self.kept, strict=True):
            if k >= 1.0:
                continue
            outside = np.maximum(np.maximum(a - tt, tt - b), 0.0)
            np.minimum(w, k + (1.0 - k) * _smooth_step(outside / self.fade), out=w)
        return w


def inverse_filter(
    model: ResponseModel | TableModel, f_hz: FloatArray, *, axis: int, bandwidth_hz: float, rolloff_hz: float
) -> NDArray[np.complex128]:
    """Band-limited inverse ``taper(f) / H(j 2 pi f)`` of one axis at ``f_hz`` >= 0 (K,): ``taper`` is 1
    up to ``bandwidth_hz``, a raised cosine down to 0 over ``rolloff_hz`` above it, 0 beyond."""
    f = np.asarray(f_hz, dtype=float)
    taper = np.where(
        f <= bandwidth_hz, 1.0,
        np.where(f >= bandwidth_hz + rolloff_hz, 0.0,
                 0.5 * (1.0 + np.cos(math.pi * (f - bandwidth_hz) / max(rolloff_hz, 1e-300)))),
    )
    out = np.zeros(f.shape, dtype=complex)
    live = taper > 0
    if np.any(live):
        out[live] = taper[live] / model.response(f[live], axis=axis)
    return out


class CompensatedReference:
    """A compensated reference: a degree-7 interpolating B-spline through band-limited-inverted samples.

    ``evaluate(t (T,), derivative=k)`` returns (T, N, 3) (or (N, 3) for a scalar ``t``) for k = 0..6,
    on the padded span ``[span[0], span[1]]`` (``[t_start - pad, t_end + pad]``) in absolute show
    time; outside it raises :class:`CompensationError`. Attributes: ``t_start``, ``t_end`` (s), ``span``,
    ``rate_hz`` (sample rate of the spline knots), ``bandwidth_hz``, ``rolloff_hz``, ``model`` (the
    :class:`ResponseModel` or :class:`TableModel` inverted, the fleet's), ``responses`` (the
    :class:`~swarmchoreo.sync.ResponseSet` inverted, ``None`` for a ``model``), ``axes`` (compensated axis indices),
    ``n_drones``, and over the
    samples in ``[t_start, t_end]``: ``peak_speed`` and ``peak_acceleration`` (N,) (m/s, m/s^2) and
    ``max_correction`` (N,), the largest distance between compensated and original position (m);
    ``correction`` the :class:`CorrectionProfile` of the part of the correction it keeps (``None``: all).
    """

    representation = "degree-7 interpolating B-spline (scipy.interpolate.make_interp_spline) on the rate_hz grid"

    def __init__(
        self,
        *,
        spline: BSpline,
        t_start: float,
        t_end: float,
        span: tuple[float, float],
        rate_hz: float,
        bandwidth_hz: float,
        rolloff_hz: float,
        model: ResponseModel | TableModel,
        axes: tuple[int, ...],
        n_drones: int,
        peak_speed: FloatArray,
        peak_acceleration: FloatArray,
        max_correction: FloatArray,
        responses: ResponseSet | None = None,
        correction: CorrectionProfile | None = None,
    ) -> None:
        self._spline = spline
        self.responses = responses
        self.correction = correction
        self.t_start = float(t_start)
        self.t_end = float(t_end)
        self.span = (float(span[0]), float(span[1]))
        self.rate_hz = float(rate_hz)
        self.bandwidth_hz = float(bandwidth_hz)
        self.rolloff_hz = float(rolloff_hz)
        self.model = model
        self.axes = axes
        self.n_drones = int(n_drones)
        for arr in (peak_speed, peak_acceleration, max_correction):
            arr.setflags(write=False)
        self.peak_speed = peak_speed
        self.peak_acceleration = peak_acceleration
        self.max_correction = max_correction

    def __repr__(self) -> str:
        return (f"CompensatedReference(drones={self.n_drones}, t={self.t_start:g}-{self.t_end:g} s, "
                f"bandwidth={self.bandwidth_hz:g} Hz, axes={''.join(AXES[i] for i in self.axes)})")

    def over(self, start: float, end: float) -> ReferenceWindow:
        """This reference on ``[start, end]`` as a bounded trajectory for the certified engine."""
        return ReferenceWindow(self, start, end)

    def _checked(self, t: ArrayLike, derivative: int) -> FloatArray:
        """``t`` as an array, once ``derivative`` is a valid order and every time lies in the span."""
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or not (
            0 <= derivative < SPLINE_DEGREE
        ):
            raise CompensationError(f"derivative must be an integer in 0..{SPLINE_DEGREE - 1}, got {derivative!r}")
        tt = np.asarray(t, dtype=float)
        lo, hi = self.span
        eps = 1e-9 * max(1.0, abs(lo), abs(hi))
        if tt.size and (not np.all(np.isfinite(tt)) or tt.min() < lo - eps or tt.max() > hi + eps):
            bad = tt[~np.isfinite(tt) | (tt < lo - eps) | (tt > hi + eps)].reshape(-1)[0]
            raise CompensationError(f"time {bad:g} s is outside the compensated span {lo:g}-{hi:g} s")
        return tt

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Compensated positions or their ``derivative``-th time derivative (from the spline
        coefficients): (T, N, 3) for ``t`` (T,), (N, 3) for a scalar."""
        tt = self._checked(t, derivative)
        lo, hi = self.span
        return np.asarray(self._spline(np.clip(tt, lo, hi), nu=int(derivative)))

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3) (:func:`paired_values`)."""
        tt = np.atleast_1d(self._checked(t, derivative))
        return paired_values(self._spline, tt, np.asarray(drones, dtype=np.intp), self.span, int(derivative))


def _differentiated(spline: BSpline) -> BSpline:
    """The derivative of ``spline`` (coefficients (M, ...)): degree k - 1 on the inner knots, with
    coefficients ``k (c_{i+1} - c_i) / (t_{i+k+1} - t_{i+1})`` (de Boor), vectorized over the
    trailing axes (scipy's ``derivative`` loops in Python over them)."""
    t, k = spline.t, spline.k
    n_coef = t.size - k - 1
    c = np.asarray(spline.c)[:n_coef]
    gap = t[k + 1 : n_coef + k] - t[1:n_coef]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(gap > 0, k / np.where(gap > 0, gap, 1.0), 0.0)
    dc = (c[1:] - c[:-1]) * scale.reshape(-1, *([1] * (c.ndim - 1)))
    return BSpline(t[1:-1], dc, k - 1, extrapolate=spline.extrapolate)


def paired_values(
    spline: BSpline, t: FloatArray, drones: NDArray[np.intp], span: tuple[float, float], derivative: int = 0
) -> FloatArray:
    """Drone ``drones[k]`` of ``spline`` (coefficients (M, N, 3)) or its ``derivative``-th derivative
    at ``t[k]`` (clipped to ``span``), (K, 3), from the k + 1 coefficients of that drone active
    there: O(K) work and memory, where evaluating every drone at every time would be O(K N).

    Compiled (:func:`_paired`): per sample, the knot interval by bisection, the degree k - d basis by
    Cox-de Boor's triangle and the active coefficients differenced on the spot for the derivative
    (de Boor, ``c_i <- (k - r + 1) (c_i - c_{i-1}) / (t_{i+k-r+1} - t_i)``), so no derivative spline of
    every drone is ever built."""
    tt = np.ascontiguousarray(t, dtype=float).reshape(-1)
    out = np.empty((tt.size, 3))
    if tt.size:
        knots = np.ascontiguousarray(spline.t, dtype=float)
        coef = np.asarray(spline.c)
        if coef.ndim != 3 or coef.shape[2] != 3:
            raise CompensationError(f"paired values need (M, N, 3) coefficients, got {coef.shape}")
        _paired(knots, np.ascontiguousarray(coef, dtype=float), int(spline.k), tt,
                np.ascontiguousarray(drones, dtype=np.int64).reshape(-1), float(span[0]), float(span[1]),
                int(derivative), out)
    return out


@njit(cache=True)
def _paired(knots: Any, coef: Any, k: int, t: Any, drones: Any, lo: float, hi: float, derivative: int,
            out: Any) -> None:
    n_coef = knots.size - k - 1
    p = k - derivative
    basis = np.empty(k + 1)
    left = np.empty(k + 1)
    right = np.empty(k + 1)
    c = np.empty((k + 1, 3))
    x_lo = max(lo, knots[k])
    x_hi = min(hi, knots[n_coef])
    for s in range(t.size):
        x = min(max(t[s], x_lo), x_hi)
        # the knot interval [knots[j], knots[j + 1]] holding x, k <= j <= n_coef - 1
        a, b = k, n_coef - 1
        while a < b:
            mid = (a + b + 1) // 2
            if knots[mid] <= x:
                a = mid
            else:
                b = mid - 1
        j = a
        # the active coefficients of this drone, differenced ``derivative`` times
        d = drones[s]
        for m in range(k + 1):
            for ax in range(3):
                c[m, ax] = coef[j - k + m, d, ax]
        for r in range(1, derivative + 1):
            for m in range(k, r - 1, -1):
                i = j - k + m
                gap = knots[i + k - r + 1] - knots[i]
                for ax in range(3):
                    c[m, ax] = (k - r + 1) * (c[m, ax] - c[m - 1, ax]) / gap
        # the degree-p basis B_{j-p..j} at x (Cox-de Boor)
        basis[0] = 1.0
        for r in range(1, p + 1):
            left[r] = x - knots[j + 1 - r]
            right[r] = knots[j + r] - x
            saved = 0.0
            for m in range(r):
                temp = basis[m] / (right[m + 1] + left[r - m])
                basis[m] = saved + right[m + 1] * temp
                saved = left[r - m] * temp
            basis[r] = saved
        for ax in range(3):
            acc = 0.0
            for m in range(p + 1):
                acc += basis[m] * c[derivative + m, ax]
            out[s, ax] = acc


class ReferenceWindow:
    """A :class:`CompensatedReference` on ``[start, end]`` as a
    :class:`~swarmchoreo.core.proof.BoundedTrajectory`, so the one certified engine proves the
    command's envelope (box, speed, acceleration, tilt, thrust) in continuous time.

    Bounds come from the convex-hull property of B-splines: on every knot interval a degree-k spline
    (and each derivative, itself a spline) lies in the convex hull of the k + 1 coefficients active
    there, so the coefficients active anywhere in the window bound the curve over the whole window."""

    def __init__(self, reference: CompensatedReference, start: float, end: float) -> None:
        lo, hi = reference.span
        if not (lo - 1e-9 <= start < end <= hi + 1e-9):
            raise CompensationError(f"window {start:g}-{end:g} s is outside the compensated span {lo:g}-{hi:g} s")
        self.reference = reference
        self.start = float(start)
        self.end = float(end)
        self.n_drones = reference.n_drones
        self._coef: dict[int, FloatArray] = {}
        self._splines: dict[int, BSpline] = {}
        self._grid: dict[int, FloatArray] = {}
        self._norms: dict[tuple[float, ...], FloatArray] = {}
        self._grid_times: FloatArray | None = None

    def __repr__(self) -> str:
        return f"ReferenceWindow({self.reference!r}, {self.start:g}-{self.end:g} s)"

    def _local(self, derivative: int) -> BSpline:
        """The reference's spline (or its ``derivative``-th derivative) built from the knots and
        coefficients active in the window only: equal to it on the window, O(window) memory."""
        if derivative not in self._splines:
            if 0 not in self._splines:
                spline = self.reference._spline
                t, k = spline.t, spline.k
                n_coef = t.size - k - 1
                first = int(np.clip(np.searchsorted(t, self.start, side="right") - 1, k, n_coef - 1))
                last = int(np.clip(np.searchsorted(t, self.end, side="left") - 1, k, n_coef - 1))
                self._splines[0] = BSpline(t[first - k : last + k + 2], spline.c[first - k : last + 1], k)
            for d in range(1, derivative + 1):
                if d not in self._splines:
                    self._splines[d] = _differentiated(self._splines[d - 1])
        return self._splines[derivative]

    def coefficients(self, derivative: int) -> FloatArray:
        """The B-spline coefficients of the ``derivative``-th derivative active in the window, (M, N, 3)."""
        if derivative not in self._coef:
            spline = self._local(derivative)
            n_coef = spline.t.size - spline.k - 1
            self._coef[derivative] = np.asarray(spline.c[:n_coef])
        return self._coef[derivative]

    def over(self, start: float, end: float) -> ReferenceWindow:
        return ReferenceWindow(self.reference, start, end)

    def _grid_table(self, derivative: int) -> FloatArray | None:
        """Every drone on the window's :meth:`suggested_samples` grid, (S, N, 3), evaluated once
        (one banded product of the basis and the coefficients), or None when it would exceed
        ``GRID_TABLE_VALUES`` values."""
        if derivative not in self._grid:
            s = self.suggested_samples()
            if s * self.n_drones * 3 > GRID_TABLE_VALUES:
                return None
            if self._grid_times is None:
                self._grid_times = np.linspace(self.start, self.end, s)
            lo, hi = self.reference.span
            self._grid[derivative] = np.asarray(self._local(derivative)(np.clip(self._grid_times, lo, hi)))
        return self._grid[derivative]

    def _paired(self, t: ArrayLike, drones: ArrayLike, derivative: int) -> FloatArray:
        """Drone ``drones[k]`` at ``t[k]`` from the k + 1 B-spline coefficients active there (the
        spline's basis at ``t`` times that drone's coefficients): O(K) work and memory, where
        evaluating every drone at every time would be O(K N).

        Times on the window's :meth:`suggested_samples` grid (where the certified engine starts,
        most of its evaluations) are read from :meth:`_grid_table`: O(N x grid) memory, bounded by
        ``GRID_TABLE_VALUES``, for the life of this window."""
        tt = np.atleast_1d(self.reference._checked(t, derivative))
        dd = np.asarray(drones, dtype=np.intp)
        table = self._grid_table(derivative) if tt.size else None
        if table is not None:
            s = table.shape[0]
            idx = np.clip(np.rint((tt - self.start) * ((s - 1) / (self.end - self.start))), 0, s - 1).astype(np.intp)
            assert self._grid_times is not None
            hit = self._grid_times[idx] == tt
            if hit.all():
                return np.asarray(table[idx, dd])
            out = np.empty((tt.size, 3))
            out[hit] = table[idx[hit], dd[hit]]
            miss = ~hit
            out[miss] = self._spline_paired(tt[miss], dd[miss], derivative)
            return out
        return self._spline_paired(tt, dd, derivative)

    def _spline_paired(self, tt: FloatArray, dd: NDArray[np.intp], derivative: int) -> FloatArray:
        return paired_values(self._local(0), tt, dd, self.reference.span, derivative)

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        return self._paired(t, drones, derivative)

    def sample_difference(self, t: ArrayLike, i: ArrayLike, j: ArrayLike, derivative: int = 0) -> FloatArray:
        return self._paired(t, i, derivative) - self._paired(t, j, derivative)

    def position_bounds(self) -> tuple[FloatArray, FloatArray]:
        c = self.coefficients(0)
        return np.asarray(c.min(axis=0)), np.asarray(c.max(axis=0))

    def axis_bounds(self, derivative: int) -> FloatArray:
        if derivative >= SPLINE_DEGREE:
            return np.zeros((self.n_drones, 3))
        return np.asarray(np.abs(self.coefficients(derivative)).max(axis=0))

    def norm_bound(
        self, derivative: int, drones: ArrayLike | None = None, scale: ArrayLike | None = None
    ) -> FloatArray:
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        key = (int(derivative), *s.tolist())
        full = self._norms.get(key)
        if full is None:  # every drone's, computed once per derivative and scale
            c = self.coefficients(derivative) if derivative < SPLINE_DEGREE else np.zeros((1, self.n_drones, 3))
            cs = c * s
            full = self._norms[key] = np.sqrt(np.einsum("mnd,mnd->mn", cs, cs).max(axis=0))
        return full.copy() if drones is None else full[np.asarray(drones, dtype=np.intp)]

    def relative_norm_bound(
        self, derivative: int, i: ArrayLike, j: ArrayLike, scale: ArrayLike | None = None
    ) -> FloatArray:
        c = self.coefficients(derivative) if derivative < SPLINE_DEGREE else np.zeros((1, self.n_drones, 3))
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        ii, jj = np.asarray(i, dtype=np.intp), np.asarray(j, dtype=np.intp)
        out = np.empty(ii.shape[0])
        step = max(1, EVALUATE_VALUES // (3 * c.shape[0]))  # pairs at a time: memory bounded whatever the count
        for lo in range(0, ii.shape[0], step):
            d = (c[:, ii[lo:lo + step]] - c[:, jj[lo:lo + step]]) * s
            out[lo:lo + step] = np.sqrt(np.einsum("mpd,mpd->mp", d, d).max(axis=0))
        return out

    def suggested_samples(self) -> int:
        """Uniform samples that resolve the reference's band over the window: 16 per period of its
        band edge (``bandwidth_hz + rolloff_hz``), 64..4096, like a primitive's fastest mode. The
        certified engine refines only the intervals whose bound needs it, so a grid at the knot rate
        (100 Hz) would cost more evaluations for the same proof."""
        edge = self.reference.bandwidth_hz + self.reference.rolloff_hz
        return int(np.clip(np.ceil((self.end - self.start) * edge * 16) + 1, 64, 4096))


def compensate_reference(
    reference: Reference,
    response: FrequencyResponse | ResponseSet,
    *,
    t_start: float,
    t_end: float,
    rate_hz: float = 100.0,
    bandwidth_hz: float | None = None,
    rolloff_hz: float = 0.5,
    limits: Limits | None = None,
    axes: str = "xyz",
    pad: float = 5.0,
    blend: float = 2.0,
    pad_mode: str = "reference",
    model: ResponseModel | TableModel | None = None,
    max_amplification: float = 10.0,
    chunk: int = 64,
    floor: float | None = None,
    profile: CorrectionProfile | None = None,
) -> CompensatedReference:
    """Compensate a whole reference (primitives and transitions) by band-limited model inversion.

    ``reference.evaluate(t (T,), derivative=0)`` must give (T, N, 3) positions (m) at absolute show
    times (s). The inverted model is ``model`` (e.g. ``response.resolved_model()``, a fitted
    :class:`ResponseModel`), by default the measured table itself (:class:`TableModel`: linear
    interpolation, as the paper compensates, anchored at ``H(0) = 1``). With a
    :class:`~swarmchoreo.sync.ResponseSet`, drone ``n`` (named ``cf01``, ... in drone order) is
    inverted through its own response (the fleet's when it has none; ``model``, when given, for all)
    and commanded against its steady offset, and the band is the one every drone's table covers.
    ``bandwidth_hz`` is where the raised-cosine roll-off of width ``rolloff_hz`` starts; by default the
    lowest of the highest measured frequencies of the compensated axes (minus ``rolloff_hz`` for the
    table, so the roll-off ends where the measurements do), lowered to below the first
    frequency where the model gain drops under ``1 / max_amplification`` (so the in-band amplification
    stays under ``max_amplification``; ignored when ``bandwidth_hz`` is given); ``axes`` (e.g. ``"xz"``) are
    compensated, the others pass through unchanged. ``pad`` s on each side of ``[t_start, t_end]``
    absorb edge effects: there the reference is evaluated itself (``pad_mode="reference"``, for
    references defined at all times) or held at its end values (``pad_mode="hold"``, e.g. hovering
    before and after the show); a ``blend`` s C-infinity segment closes the signal periodically for
    the FFT. ``rate_hz`` is the sample rate (and the spline knot rate); ``chunk`` drones are
    transformed (and their spline fitted) at a time. With ``limits``, the compensated samples in
    ``[t_start, t_end]`` must stay in the box and within ``max_velocity`` / ``max_acceleration`` (and ``max_tilt_deg`` /
    ``max_thrust`` when set, from ``a + g e_z``); otherwise
    :class:`CompensationError` names the earliest offending time, the drone and the limit
    (attributes ``time``, ``drone``, ``limit``). With ``floor`` (m, the height of the floor) the
    correction fades out near it (:data:`FLOOR_FADE`): takeoff, landing and drones resting on the
    floor are commanded their desired motion there. With ``profile`` (a :class:`CorrectionProfile`)
    only its kept fraction of the correction is commanded, span by span (the command is
    ``desired + weight(t) (compensated - desired)``, for every drone alike, so the drones stay in sync
    with each other where the correction is given up); the reference records it (``correction``).
    """
    t_start, t_end = float(t_start), float(t_end)
    if not (math.isfinite(t_start) and math.isfinite(t_end)) or t_end <= t_start:
        raise CompensationError(f"need finite t_start < t_end, got {t_start} and {t_end}")
    rate_hz, pad, blend, rolloff_hz = float(rate_hz), float(pad), float(blend), float(rolloff_hz)
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise CompensationError(f"rate_hz must be > 0, got {rate_hz}")
    if not math.isfinite(pad) or pad < 0:
        raise CompensationError(f"pad must be >= 0 s, got {pad}")
    if not math.isfinite(blend) or blend <= 0:
        raise CompensationError(f"blend must be > 0 s, got {blend}")
    if not math.isfinite(rolloff_hz) or rolloff_hz <= 0:
        raise CompensationError(f"rolloff_hz must be > 0 Hz, got {rolloff_hz}")
    if not math.isfinite(float(max_amplification)) or float(max_amplification) <= 1.0:
        raise CompensationError(f"max_amplification must be > 1, got {max_amplification}")
    max_amplification = float(max_amplification)
    if pad_mode not in ("reference", "hold"):
        raise CompensationError(f"pad_mode must be 'reference' or 'hold', got {pad_mode!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise CompensationError(f"chunk must be a positive integer, got {chunk!r}")
    ax = parse_axes(axes)
    responses = ResponseSet.of(response)
    # one model per distinct response (the fleet's first): drones share their response's model
    distinct: list[FrequencyResponse] = [responses.fleet, *responses.drones.values()]
    models: list[ResponseModel | TableModel] = [model] if model is not None else [TableModel(r) for r in distinct]
    for mdl in models:
        for i in ax:
            if not np.isfinite(mdl.gain[i]):
                raise CompensationError(f"the response model has no parameters for axis {AXES[i]}; "
                                        f"measure it or pass axes without it")
    if bandwidth_hz is None:
        bw = math.inf
        for resp, mdl in zip(distinct if model is None else [responses.fleet], models, strict=True):
            highs = []
            for i in ax:
                if i in resp.measured_axes:
                    highs.append(resp.frequency_range(axis=i)[1])
                elif np.isfinite(mdl.fitted_range_hz[i, 1]):
                    highs.append(float(mdl.fitted_range_hz[i, 1]))
                else:
                    raise CompensationError(f"axis {AXES[i]} has no measured range: pass bandwidth_hz")
            bw = min(bw, float(min(highs)) - (rolloff_hz if isinstance(mdl, TableModel) else 0.0))
            # (the table's roll-off ends at its top: nothing is extrapolated)
        # keep the amplification 1 / |H| below max_amplification inside the band
        for mdl in models:
            for i in ax:
                fgrid = np.linspace(0.0, bw, max(2, math.ceil(bw / 1e-3) + 1))
                weak = np.nonzero(np.abs(mdl.response(fgrid, axis=i)) < 1.0 / max_amplification)[0]
                if weak.size:
                    bw = min(bw, float(fgrid[max(int(weak[0]) - 1, 0)]))
        if bw <= 0:
            raise CompensationError(f"the model gain is below 1/max_amplification = {1 / max_amplification:g} "
                                    "at every frequency: pass bandwidth_hz")
    else:
        bw = float(bandwidth_hz)
    if not math.isfinite(bw) or bw <= 0:
        raise CompensationError(f"bandwidth_hz must be > 0, got {bandwidth_hz}")
    for mdl in models:
        if isinstance(mdl, TableModel):
            top = float(np.min(mdl.fitted_range_hz[list(ax), 1]))
            if bw + rolloff_hz > top * (1 + 1e-9):
                raise CompensationError(
                    f"bandwidth_hz + rolloff_hz = {bw + rolloff_hz:g} Hz reaches above the highest measured "
                    f"frequency {top:g} Hz; lower them or pass a fitted model (model=response.resolved_model())"
                )
    if 2.0 * (bw + rolloff_hz) >= rate_hz:
        raise CompensationError(
            f"rate_hz {rate_hz:g} must exceed twice bandwidth_hz + rolloff_hz = {2 * (bw + rolloff_hz):g} Hz"
        )

    dt = 1.0 / rate_hz
    t0 = t_start - pad
    n_keep = math.ceil((t_end + pad - t0) / dt - 1e-9) + 1
    n_total = next_fast_len(n_keep + max(2, math.ceil(blend / dt)))
    probe = _evaluate(reference, np.array([t_start]))
    need = 4 * n_total * probe.shape[1] * 3 * 8  # samples, inverted samples, spline coefficients, work
    if need > REFERENCE_MEMORY_BUDGET:
        raise CompensationError(
            f"compensating the whole {t_end - t_start:g} s reference of {probe.shape[1]} drones at {rate_hz:g} Hz "
            "needs "
            f"about {need / 2**30:.1f} GiB (budget {REFERENCE_MEMORY_BUDGET / 2**30:g} GiB): shorten the show, or use "
            "sync: primitives, which compensates each periodic primitive in closed form"
        )
    period = n_total * dt
    ts = t0 + dt * np.arange(n_total)
    t_last = ts[n_keep - 1]

    def clamp(t: FloatArray) -> FloatArray:
        return np.clip(t, t_start, t_end) if pad_mode == "hold" else t

    x = _evaluate(reference, clamp(ts))
    n_drones = x.shape[1]
    tail = ts[n_keep:]
    if tail.size:
        u = (tail - t_last) / (t0 + period - t_last)
        s = _smooth_step(u)[:, None, None]
        x_wrap = _evaluate(reference, clamp(tail - period))
        if x_wrap.shape[1] != n_drones:
            raise CompensationError("the reference changed its number of drones between evaluations")
        x[n_keep:] = (1.0 - s) * x[n_keep:] + s * x_wrap

    freqs = rfftfreq(n_total, dt)
    y = x.copy()
    if model is not None:
        groups = [(models[0], np.arange(n_drones))]
    else:  # the drones of each distinct response, in drone order
        own = responses.in_drone_order(n_drones)
        which = np.array([next(k for k, r in enumerate(distinct) if r is resp) for resp in own], dtype=np.intp)
        groups = [(mdl, np.nonzero(which == k)[0]) for k, mdl in enumerate(models) if np.any(which == k)]
    for i in ax:
        for mdl, members in groups:
            filt = inverse_filter(mdl, freqs, axis=i, bandwidth_hz=bw, rolloff_hz=rolloff_hz)[:, None]
            for c0 in range(0, members.size, int(chunk)):
                sl = members[c0 : c0 + int(chunk)]
                y[:, sl, i] = irfft(rfft(x[:, sl, i], axis=0) * filt, n_total, axis=0)
    if not np.all(np.isfinite(y)):
        raise CompensationError("the compensated reference is not finite (model response too small in band?)")
    if model is None and responses.offsets:  # each drone's steady offset, countered
        y -= np.array([responses.offset(name) for name in drone_names(n_drones)])[None, :, :]
    if floor is not None or (profile is not None and not profile.full):  # y <- x + weight (y - x)
        y -= x
        if floor is not None:
            low, high = FLOOR_FADE
            y *= _smooth_step((x[..., 2] - float(floor) - low) / (high - low))[..., None]
        if profile is not None and not profile.full:
            y *= profile.weight(ts)[:, None, None]
        y += x
    del x

    # The spline, fitted in blocks of drones (the same knots for all): its solver's work arrays are
    # those of a block, not of the swarm.
    grid = ts[:n_keep]
    block = max(1, int(chunk))
    first = make_interp_spline(grid, y[:n_keep, :block], k=SPLINE_DEGREE, axis=0)
    coef = np.empty((first.c.shape[0], n_drones, 3))
    coef[:, :block] = first.c
    for lo in range(block, n_drones, block):
        coef[:, lo:lo + block] = make_interp_spline(grid, y[:n_keep, lo:lo + block], k=SPLINE_DEGREE, axis=0).c
    del y
    spline = BSpline(first.t, coef, SPLINE_DEGREE, axis=0)
    inside = (grid >= t_start - 1e-9) & (grid <= t_end + 1e-9)
    tg = grid[inside]
    if tg.size == 0 or tg[-1] < t_end - 1e-9:
        tg = np.append(tg, t_end)
    # The figures over the samples, in blocks of time (earliest first, so a violation found is the earliest).
    peak_speed, peak_acc, correction = np.zeros(n_drones), np.zeros(n_drones), np.zeros(n_drones)
    step = max(1, EVALUATE_VALUES // (3 * n_drones))
    for lo in range(0, tg.size, step):
        tb = tg[lo:lo + step]
        pos = np.asarray(spline(tb))
        acc = np.asarray(spline(tb, nu=2))
        speed = np.linalg.norm(np.asarray(spline(tb, nu=1)), axis=-1)  # (T, N)
        accel = np.linalg.norm(acc, axis=-1)
        np.maximum(peak_speed, speed.max(axis=0), out=peak_speed)
        np.maximum(peak_acc, accel.max(axis=0), out=peak_acc)
        np.maximum(correction, np.linalg.norm(pos - _evaluate(reference, tb), axis=-1).max(axis=0), out=correction)
        if limits is not None:
            _check_samples(tb, pos, speed, accel, acc, limits)
    return CompensatedReference(
        spline=spline, t_start=t_start, t_end=t_end, span=(float(grid[0]), float(grid[-1])), rate_hz=rate_hz,
        bandwidth_hz=bw, rolloff_hz=rolloff_hz, model=models[0], axes=ax, n_drones=n_drones,
        peak_speed=peak_speed, peak_acceleration=peak_acc, max_correction=correction,
        responses=responses if model is None else None, correction=profile,
    )


def _evaluate(reference: Reference, t: FloatArray) -> FloatArray:
    try:
        x = np.array(reference.evaluate(t, derivative=0), dtype=float)
    except ChoreoError as exc:
        raise CompensationError(
            f"cannot evaluate the reference on {t.min():g}-{t.max():g} s: {exc} "
            "(use pad_mode='hold' for references defined only on [t_start, t_end])"
        ) from None
    if x.ndim != 3 or x.shape[0] != t.size or x.shape[2] != 3:
        raise CompensationError(f"reference.evaluate(t (T,)) must return (T, N, 3), got {x.shape} for T={t.size}")
    if not np.all(np.isfinite(x)):
        k = int(np.nonzero(~np.all(np.isfinite(x), axis=(1, 2)))[0][0])
        raise CompensationError(f"the reference is not finite at t={t[k]:g} s")
    return x


def _check_samples(
    t: FloatArray, pos: FloatArray, speed: FloatArray, accel: FloatArray, accel_vec: FloatArray, limits: Limits
) -> None:
    """Raise for the earliest sample that violates the box, speed, acceleration, tilt or thrust limit."""
    below = pos < limits.lower - COMMAND_BOX_TOLERANCE
    above = pos > limits.upper + COMMAND_BOX_TOLERANCE
    box = np.any(below | above, axis=-1)  # (T, N)
    fast = speed > limits.max_velocity * (1 + _TOL)
    hard = accel > limits.max_acceleration * (1 + _TOL)
    checks = [("box", box), ("max_velocity", fast), ("max_acceleration", hard)]
    thrust_dir = acc_plus_g = None
    if limits.max_tilt_deg is not None or limits.max_thrust is not None:
        acc_plus_g = accel_vec + np.array([0.0, 0.0, GRAVITY])
        thrust_dir = np.linalg.norm(acc_plus_g, axis=-1)
    if limits.max_tilt_deg is not None and acc_plus_g is not None and thrust_dir is not None:
        tilt = np.degrees(np.arccos(np.clip(acc_plus_g[..., 2] / np.maximum(thrust_dir, 1e-12), -1.0, 1.0)))
        checks.append(("max_tilt_deg", tilt > limits.max_tilt_deg * (1 + _TOL)))
    if limits.max_thrust is not None and thrust_dir is not None:
        checks.append(("max_thrust", limits.mass * thrust_dir > limits.max_thrust * (1 + _TOL)))
    candidates = []
    for name, mask in checks:
        if np.any(mask):
            k, n = (int(v[0]) for v in np.nonzero(mask))
            candidates.append((k, n, name))
    if not candidates:
        return
    k, n, name = min(candidates)
    if name == "box":
        i = int(np.nonzero(below[k, n] | above[k, n])[0][0])
        if above[k, n, i]:
            detail = f"{AXES[i]} = {pos[k, n, i]:.4g} m > box_max {limits.upper[i]:g} m"
        else:
            detail = f"{AXES[i]} = {pos[k, n, i]:.4g} m < box_min {limits.lower[i]:g} m"
    elif name == "max_velocity":
        detail = f"speed {speed[k, n]:.4g} m/s > {limits.max_velocity:g} m/s"
    elif name == "max_tilt_deg" and acc_plus_g is not None and thrust_dir is not None:
        tilt_kn = math.degrees(math.acos(min(1.0, max(-1.0, acc_plus_g[k, n, 2] / max(thrust_dir[k, n], 1e-12)))))
        detail = f"tilt {tilt_kn:.3g} deg > {limits.max_tilt_deg:g} deg"
    elif name == "max_thrust" and thrust_dir is not None:
        detail = f"thrust {limits.mass * thrust_dir[k, n]:.4g} N > {limits.max_thrust:g} N"
    else:
        detail = f"acceleration {accel[k, n]:.4g} m/s^2 > {limits.max_acceleration:g} m/s^2"
    raise _error(
        f"compensated reference is infeasible at t={t[k]:.3f} s for {drone_name(n, pos.shape[1])}: {name}: {detail}",
        time=float(t[k]), drone=n, limit=name,
    )
