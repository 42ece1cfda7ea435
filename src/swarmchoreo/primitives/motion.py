"""The swarm motion primitive of the paper (eq. 1-2).

A primitive moves N drones over a time window ``[start, end]``; drone ``n`` follows

    x_n(t) = C_n + sum_m ( A_{m,n} sin(w_m t) + B_{m,n} cos(w_m t) )

with ``t`` absolute show time in seconds and ``w_m`` in rad/s. Shapes: ``points`` and ``center`` are
(N, 3), ``sin_amplitudes``/``cos_amplitudes`` are (M, N, 3), ``frequencies`` is (M,). Evaluating at
times of shape (T,) returns (T, N, 3); derivatives of any order come analytically from the
coefficients.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import reduce
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import PrimitiveError
from swarmchoreo.core.types import FloatArray

# d^k/dt^k of (sin, cos)(w t) is w^k times (sign_s * trig_s, sign_c * trig_c) with this 4-cycle.
PERIOD_MAX_DENOMINATOR = 1000
"""Frequency ratios are recognized as rational with denominators up to this (see :func:`common_period`)."""

PERIOD_RTOL = 1e-12
"""Relative tolerance within which a frequency ratio must equal its rational approximation."""

_SIN_CYCLE = ((1.0, "sin"), (1.0, "cos"), (-1.0, "sin"), (-1.0, "cos"))
_COS_CYCLE = ((1.0, "cos"), (-1.0, "sin"), (-1.0, "cos"), (1.0, "sin"))


def _frozen(arr: ArrayLike, name: str, shape: tuple[int | None, ...]) -> FloatArray:
    try:
        out = np.array(arr, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PrimitiveError(f"{name} must be numeric: {exc}") from None
    if out.ndim != len(shape) or any(s is not None and s != o for s, o in zip(shape, out.shape, strict=True)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise PrimitiveError(f"{name} must have shape {want}, got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise PrimitiveError(f"{name} contains non-finite values")
    out.setflags(write=False)
    return out


class MotionPrimitive:
    """Periodic swarm motion ``C + sum_m A_m sin(w_m t) + B_m cos(w_m t)`` on ``[start, end]``.

    Immutable: the arrays are stored as read-only copies. ``points`` are the characteristic vectors
    ``r^n`` (N, 3) that identify the drones; ``center`` is ``C(r^n)`` (N, 3); ``sin_amplitudes`` and
    ``cos_amplitudes`` are ``A_m(r^n)`` and ``B_m(r^n)`` (M, N, 3); ``frequencies`` are ``w_m`` (M,),
    rad/s; ``start < end`` are absolute show times in seconds. ``name`` is a label for reports.
    """

    __slots__ = ("center", "cos_amplitudes", "end", "frequencies", "name", "points", "sin_amplitudes", "start")

    points: FloatArray
    center: FloatArray
    sin_amplitudes: FloatArray
    cos_amplitudes: FloatArray
    frequencies: FloatArray
    start: float
    end: float
    name: str

    def __init__(
        self,
        points: ArrayLike,
        *,
        center: ArrayLike,
        sin_amplitudes: ArrayLike,
        cos_amplitudes: ArrayLike,
        frequencies: ArrayLike,
        start: float,
        end: float,
        name: str = "primitive",
    ) -> None:
        pts = _frozen(points, "points", (None, 3))
        n = pts.shape[0]
        if n < 1:
            raise PrimitiveError("a motion primitive needs at least one drone")
        ctr = _frozen(center, "center", (n, 3))
        freqs = _frozen(np.atleast_1d(np.asarray(frequencies, dtype=float)), "frequencies", (None,))
        m = freqs.shape[0]
        sin_a = _frozen(sin_amplitudes, "sin_amplitudes", (m, n, 3))
        cos_a = _frozen(cos_amplitudes, "cos_amplitudes", (m, n, 3))
        try:
            t0, t1 = float(start), float(end)
        except (TypeError, ValueError):
            raise PrimitiveError(f"start and end must be numbers, got {start!r} and {end!r}") from None
        if not (np.isfinite(t0) and np.isfinite(t1)):
            raise PrimitiveError(f"start and end must be finite, got {t0} and {t1}")
        if t0 >= t1:
            raise PrimitiveError(f"start ({t0}) must be before end ({t1})")
        for attr, value in (
            ("points", pts),
            ("center", ctr),
            ("sin_amplitudes", sin_a),
            ("cos_amplitudes", cos_a),
            ("frequencies", freqs),
            ("start", t0),
            ("end", t1),
            ("name", str(name)),
        ):
            object.__setattr__(self, attr, value)

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("MotionPrimitive is immutable; use replace() to derive a new one")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # Pickle through the constructor (process pools, Dask): it re-validates and freezes.
        return (_restore, (self._arguments(),))

    def _arguments(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__slots__}

    def __repr__(self) -> str:
        return (
            f"MotionPrimitive(name={self.name!r}, drones={self.n_drones}, modes={self.n_modes}, "
            f"start={self.start:g}, end={self.end:g})"
        )

    # -- shape facts -------------------------------------------------------------------------------
    @property
    def n_drones(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_modes(self) -> int:
        return int(self.frequencies.shape[0])

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def period(self) -> float | None:
        """A common period (s) of all modes, or None when the frequencies are incommensurate (or
        there are no moving modes): see :func:`common_period`."""
        return common_period(self.frequencies)

    def over(self, start: float, end: float) -> MotionPrimitive:
        """The same motion on the window ``[start, end]``."""
        return self.replace(start=float(start), end=float(end))

    def replace(self, **changes: Any) -> MotionPrimitive:
        """A copy with some constructor arguments changed (e.g. ``start``/``end``)."""
        args = self._arguments()
        args.update(changes)
        return _restore(args)

    # -- evaluation --------------------------------------------------------------------------------
    def _trig(self, t: FloatArray, derivative: int) -> tuple[FloatArray, FloatArray]:
        """Per-mode time factors of the sin and cos amplitudes for the given derivative, (..., M)."""
        phase = np.multiply.outer(t, self.frequencies)
        s, c = np.sin(phase), np.cos(phase)
        scale = self.frequencies**derivative
        sign_s, which_s = _SIN_CYCLE[derivative % 4]
        sign_c, which_c = _COS_CYCLE[derivative % 4]
        fs = (s if which_s == "sin" else c) * (sign_s * scale)
        fc = (s if which_c == "sin" else c) * (sign_c * scale)
        return fs, fc

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Positions (``derivative=0``) or their ``derivative``-th time derivative.

        ``t`` of shape (T,) gives (T, N, 3); a scalar ``t`` gives (N, 3). Any derivative order >= 0
        is computed analytically from the coefficients. The formula is defined for every ``t``; the
        primitive is meant to be flown on ``[start, end]``.
        """
        k = _check_derivative(derivative)
        tt = np.asarray(t, dtype=float)
        fs, fc = self._trig(tt, k)
        out = np.tensordot(fs, self.sin_amplitudes, axes=(-1, 0)) + np.tensordot(fc, self.cos_amplitudes, axes=(-1, 0))
        if k == 0:
            out = out + self.center
        return np.asarray(out)

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Evaluate drone ``drones[k]`` at time ``t[k]`` for paired (K,) arrays; returns (K, 3)."""
        k = _check_derivative(derivative)
        tt = np.asarray(t, dtype=float)
        idx = np.asarray(drones, dtype=np.intp)
        fs, fc = self._trig(tt, k)  # (K, M)
        out = np.einsum("km,mkd->kd", fs, self.sin_amplitudes[:, idx]) + np.einsum(
            "km,mkd->kd", fc, self.cos_amplitudes[:, idx]
        )
        if k == 0:
            out = out + self.center[idx]
        return np.asarray(out)

    def sample_difference(self, t: ArrayLike, i: ArrayLike, j: ArrayLike, derivative: int = 0) -> FloatArray:
        """``x_i - x_j`` (k-th derivative) for paired (K,) arrays of times and drone indices -> (K, 3)."""
        k = _check_derivative(derivative)
        tt = np.asarray(t, dtype=float)
        ii = np.asarray(i, dtype=np.intp)
        jj = np.asarray(j, dtype=np.intp)
        fs, fc = self._trig(tt, k)
        out = np.einsum("km,mkd->kd", fs, self.sin_amplitudes[:, ii] - self.sin_amplitudes[:, jj]) + np.einsum(
            "km,mkd->kd", fc, self.cos_amplitudes[:, ii] - self.cos_amplitudes[:, jj]
        )
        if k == 0:
            out = out + self.center[ii] - self.center[jj]
        return np.asarray(out)

    # -- analytic bounds over all time ---------------------------------------------------------------
    def amplitude_envelope(self, derivative: int = 0) -> FloatArray:
        """Per drone and axis, an upper bound on ``|x^(k)(t) - [k == 0] C|`` over all t, (N, 3).

        Each mode contributes ``w^k sqrt(A^2 + B^2)`` (exact for one mode)."""
        k = _check_derivative(derivative)
        mag = np.sqrt(self.sin_amplitudes**2 + self.cos_amplitudes**2)
        return np.asarray(
            np.tensordot(np.abs(self.frequencies) ** k, mag, axes=(0, 0))
            if self.n_modes
            else np.zeros_like(self.center)
        )

    def position_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Per drone, a box ``(lo, hi)`` (N, 3) containing its position at every time."""
        env = self.amplitude_envelope(0)
        return self.center - env, self.center + env

    def axis_bounds(self, derivative: int) -> FloatArray:
        """Per drone and axis, a bound (N, 3) on ``|x^(k)_axis(t)|`` over all t (k >= 1)."""
        if _check_derivative(derivative) == 0:
            raise PrimitiveError("axis_bounds is for derivatives >= 1")
        return self.amplitude_envelope(derivative)

    def suggested_samples(self) -> int:
        """Uniform samples that resolve the fastest mode over the window (16 per period, 64..4096)."""
        fmax = float(np.max(np.abs(self.frequencies))) / (2 * np.pi) if self.n_modes else 0.0
        return int(np.clip(np.ceil(self.duration * fmax * 16) + 1, 64, 4096))

    def norm_bound(
        self, derivative: int, drones: ArrayLike | None = None, scale: ArrayLike | None = None
    ) -> FloatArray:
        """Upper bound on ``||S x_n^(k)(t)||`` over all t for each drone n (derivative k >= 1).

        ``S = diag(scale)`` (default identity). Uses ``|a cos + b sin| <= sqrt(|a|^2 + |b|^2)`` per
        mode, so it is exact for a single mode."""
        k = _check_derivative(derivative)
        if k == 0:
            raise PrimitiveError("norm_bound is for derivatives >= 1")
        idx = slice(None) if drones is None else np.asarray(drones, dtype=np.intp)
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        a = self.sin_amplitudes[:, idx] * s
        b = self.cos_amplitudes[:, idx] * s
        per_mode = np.sqrt(np.sum(a**2 + b**2, axis=-1))  # (M, K)
        return np.asarray(np.tensordot(np.abs(self.frequencies) ** k, per_mode, axes=(0, 0)))

    def relative_norm_bound(
        self, derivative: int, i: ArrayLike, j: ArrayLike, scale: ArrayLike | None = None
    ) -> FloatArray:
        """Upper bound on ``||S (x_i^(k) - x_j^(k))(t)||`` over all t for paired drone index arrays."""
        k = _check_derivative(derivative)
        if k == 0:
            raise PrimitiveError("relative_norm_bound is for derivatives >= 1")
        ii = np.asarray(i, dtype=np.intp)
        jj = np.asarray(j, dtype=np.intp)
        s = np.ones(3) if scale is None else np.asarray(scale, dtype=float)
        a = (self.sin_amplitudes[:, ii] - self.sin_amplitudes[:, jj]) * s
        b = (self.cos_amplitudes[:, ii] - self.cos_amplitudes[:, jj]) * s
        per_mode = np.sqrt(np.sum(a**2 + b**2, axis=-1))
        return np.asarray(np.tensordot(np.abs(self.frequencies) ** k, per_mode, axes=(0, 0)))


def common_period(frequencies: ArrayLike) -> float | None:
    """The smallest common period (s) of modes ``sin/cos(w_m t)``, or None when there is none.

    Zero frequencies are constant and ignored; signs do not matter. With ``w_0`` the smallest
    non-zero ``|w_m|``, every ratio ``|w_m| / w_0`` must equal a fraction ``p_m / q_m`` with
    ``q_m <= PERIOD_MAX_DENOMINATOR`` to a relative ``PERIOD_RTOL`` (``Fraction.limit_denominator``);
    then ``w_m = n_m w_f`` with integers ``n_m`` and ``w_f = w_0 / lcm(q_m)``, and the period is
    ``2 pi / (gcd(n_m) w_f)``. Otherwise the frequencies count as incommensurate (None) and a proof
    covers the whole window. A ratio accepted within ``PERIOD_RTOL`` makes the motion periodic up
    to a phase drift of at most ``PERIOD_RTOL * |w_m| * duration`` rad (8.6e-7 rad for 10 rad/s over
    24 h, sub-micrometre for metre amplitudes), the order of the rounding of ``w t`` itself."""
    w = np.abs(np.asarray(frequencies, dtype=float).ravel())
    w = w[w > 0]
    if w.size == 0 or not np.all(np.isfinite(w)):
        return None
    base = float(w.min())
    ratios = []
    for x in (w / base).tolist():
        f = Fraction(x).limit_denominator(PERIOD_MAX_DENOMINATOR)
        if abs(float(f) - x) > PERIOD_RTOL * x:
            return None
        ratios.append(f)
    den = reduce(math.lcm, (f.denominator for f in ratios), 1)
    ints = [int(f * den) for f in ratios]
    g = reduce(math.gcd, ints)
    return 2 * math.pi * den / (g * base)


def _restore(args: dict[str, Any]) -> MotionPrimitive:
    args = dict(args)
    return MotionPrimitive(args.pop("points"), **args)


def _check_derivative(derivative: int) -> int:
    if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or derivative < 0:
        raise PrimitiveError(f"derivative must be a non-negative integer, got {derivative!r}")
    return int(derivative)
