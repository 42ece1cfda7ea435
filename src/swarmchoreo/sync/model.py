"""Parametric closed-loop models fitted to a measured frequency response.

Per axis, ``H(s) = N(s) / D(s) * exp(-s tau)`` with real polynomials in ``s`` (rad/s). Three kinds:

* ``"second_order_delay"``: ``k w0^2 / (s^2 + 2 zeta w0 s + w0^2) e^{-s tau}``;
* ``"third_order_delay"``: the same times an extra real pole ``p / (s + p)`` (the simulated
  Crazyflie with position-only setpoints needs it: its measured response has a slow real pole);
* ``"rational"``: ``k (1 + sum_j b_j s^j) / (1 + sum_j a_j s^j) e^{-s tau}`` of given orders.

Fits are least squares (``scipy.optimize.least_squares``, deterministic multi-start) on the relative
complex error ``H_model / H_measured - 1`` at the measured points; only stable models (poles in the
open left half plane) are accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from swarmchoreo.core.errors import CompensationError
from swarmchoreo.core.types import FloatArray

ComplexArray = NDArray[np.complex128]

AXES: tuple[str, str, str] = ("x", "y", "z")
MODEL_KINDS: tuple[str, ...] = ("auto", "second_order_delay", "third_order_delay", "rational")
"""Accepted ``kind`` values of :meth:`FrequencyResponse.fit_model`."""


def axis_index(axis: int | str) -> int:
    """Index 0, 1, 2 of an axis given as ``0..2`` or ``"x" | "y" | "z"``."""
    if isinstance(axis, str):
        name = axis.strip().lower()
        if name not in AXES:
            raise CompensationError(f"unknown axis {axis!r}: expected one of x, y, z")
        return AXES.index(name)
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not 0 <= int(axis) <= 2:
        raise CompensationError(f"unknown axis {axis!r}: expected 0, 1, 2 or x, y, z")
    return int(axis)


def _continuous_angle(jw: ComplexArray, root: complex) -> FloatArray:
    """Angle of ``jw - root`` continuous in ``w`` (no branch jump when ``root`` is in the right half plane)."""
    if root.real > 0:
        return np.asarray(np.angle(root - jw) + math.pi)
    return np.asarray(np.angle(jw - root))


@dataclass(frozen=True)
class AxisModel:
    """One axis: ``H(s) = polyval(numerator, s) / polyval(denominator, s) * exp(-s delay)``.

    ``numerator``/``denominator`` are real coefficients in ``s`` (rad/s), lowest power first;
    ``delay`` in s; ``kind`` one of the model kinds; ``parameters`` the named parameters of the
    structured kinds (``gain``, ``natural_frequency`` rad/s, ``damping``, ``pole`` rad/s, ``delay`` s);
    ``rms_error`` the RMS relative complex error of the fit (0 if not fitted); ``fitted_range_hz``
    the measured range it was fitted on (NaN if not fitted).
    """

    kind: str
    numerator: FloatArray
    denominator: FloatArray
    delay: float
    parameters: dict[str, float] = field(default_factory=dict)
    rms_error: float = 0.0
    fitted_range_hz: tuple[float, float] = (math.nan, math.nan)

    def __post_init__(self) -> None:
        num = np.array(self.numerator, dtype=float).reshape(-1)
        den = np.array(self.denominator, dtype=float).reshape(-1)
        if num.size < 1 or den.size < 1 or not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)):
            raise CompensationError("model numerator and denominator must be non-empty and finite")
        if den[-1] == 0 or num[-1] == 0:
            raise CompensationError("model polynomials must have a non-zero leading coefficient")
        if not math.isfinite(self.delay) or self.delay < 0:
            raise CompensationError(f"model delay must be >= 0 s, got {self.delay}")
        if np.any(self.poles.real >= 0):
            raise CompensationError(f"the model is unstable (poles {np.round(self.poles, 4).tolist()})")
        num.setflags(write=False)
        den.setflags(write=False)
        object.__setattr__(self, "numerator", num)
        object.__setattr__(self, "denominator", den)
        object.__setattr__(self, "delay", float(self.delay))

    @property
    def poles(self) -> ComplexArray:
        """Poles (rad/s), roots of the denominator."""
        return np.asarray(np.polynomial.polynomial.polyroots(np.asarray(self.denominator, dtype=float)), dtype=complex)

    @property
    def zeros(self) -> ComplexArray:
        """Zeros (rad/s), roots of the numerator."""
        num = np.asarray(self.numerator, dtype=float)
        return np.asarray(np.polynomial.polynomial.polyroots(num) if num.size > 1 else np.zeros(0), dtype=complex)

    @property
    def dc_gain(self) -> float:
        """``H(0)``."""
        return float(self.numerator[0] / self.denominator[0])

    def response(self, f_hz: FloatArray) -> ComplexArray:
        """Complex ``H(j 2 pi f)`` for frequencies (K,) in Hz."""
        s = 2j * math.pi * np.asarray(f_hz, dtype=float)
        pp = np.polynomial.polynomial
        return np.asarray(pp.polyval(s, self.numerator) / pp.polyval(s, self.denominator) * np.exp(-s * self.delay))

    def phase(self, f_hz: FloatArray) -> FloatArray:
        """Continuous phase (rad, negative = lag) at ``f_hz`` >= 0 (Hz): the sum of the angles of the
        zero and pole factors plus ``-w delay``, offset so that the phase at 0 Hz is in (-pi, pi]."""
        f = np.asarray(f_hz, dtype=float)
        jw = 2j * math.pi * f
        total = np.zeros(f.shape)
        for z in self.zeros:
            total = total + _continuous_angle(jw, complex(z))
        for p in self.poles:
            total = total - _continuous_angle(jw, complex(p))
        lead = float(self.numerator[-1] / self.denominator[-1])
        total = total + (0.0 if lead > 0 else math.pi)
        # anchor at DC
        z0 = np.zeros(1, dtype=complex)
        at0 = sum(float(_continuous_angle(z0, complex(z))[0]) for z in self.zeros) - sum(
            float(_continuous_angle(z0, complex(p))[0]) for p in self.poles) + (0.0 if lead > 0 else math.pi)
        shift = 2 * math.pi * round((at0 - float(np.angle(self.dc_gain + 0j))) / (2 * math.pi))
        return np.asarray(total - shift - 2 * math.pi * f * self.delay)


def structured_axis(
    *, gain: float, natural_frequency: float, damping: float, delay: float, pole: float | None = None,
    rms_error: float = 0.0, fitted_range_hz: tuple[float, float] = (math.nan, math.nan),
) -> AxisModel:
    """A second-order (``pole`` None) or third-order axis model from physical parameters."""
    k, w0, z, tau = float(gain), float(natural_frequency), float(damping), float(delay)
    if not all(math.isfinite(v) for v in (k, w0, z, tau)) or k <= 0 or w0 <= 0 or z <= 0 or tau < 0:
        raise CompensationError(
            f"need gain > 0, natural_frequency > 0, damping > 0 and delay >= 0, got {[k, w0, z, tau]}"
        )
    den = np.array([w0**2, 2 * z * w0, 1.0])
    num = np.array([k * w0**2])
    params = {"gain": k, "natural_frequency": w0, "damping": z, "delay": tau}
    kind = "second_order_delay"
    if pole is not None:
        p = float(pole)
        if not math.isfinite(p) or p <= 0:
            raise CompensationError(f"pole must be > 0 rad/s, got {pole}")
        den = np.polynomial.polynomial.polymul(den, [p, 1.0])
        num = num * p
        params["pole"] = p
        kind = "third_order_delay"
    return AxisModel(kind=kind, numerator=num, denominator=den, delay=tau, parameters=params,
                     rms_error=float(rms_error), fitted_range_hz=fitted_range_hz)


@dataclass(frozen=True)
class ResponseModel:
    """A fitted model for each axis (``axes``: three :class:`AxisModel` or None for an axis without data).

    Array views (3,) in axis order, NaN where an axis has no model or the kind lacks the parameter:
    ``gain`` (DC gain), ``natural_frequency`` (rad/s), ``damping``, ``pole`` (rad/s), ``delay`` (s),
    ``rms_error``; ``fitted_range_hz`` (3, 2).
    """

    axes: tuple[AxisModel | None, AxisModel | None, AxisModel | None]

    def __post_init__(self) -> None:
        ax = tuple(self.axes)
        if len(ax) != 3 or not all(a is None or isinstance(a, AxisModel) for a in ax):
            raise CompensationError("ResponseModel needs three AxisModel (or None) entries, for x, y and z")
        if all(a is None for a in ax):
            raise CompensationError("ResponseModel needs a model for at least one axis")
        object.__setattr__(self, "axes", ax)

    @classmethod
    def from_parameters(
        cls,
        *,
        gain: ArrayLike = 1.0,
        natural_frequency: ArrayLike,
        damping: ArrayLike,
        delay: ArrayLike = 0.0,
        pole: ArrayLike | None = None,
    ) -> ResponseModel:
        """Second-order (or, with ``pole``, third-order) models from parameters per axis (3,) or shared
        (scalar); ``natural_frequency`` and ``pole`` in rad/s, ``delay`` in s. An axis whose parameters
        are NaN gets no model."""

        def per_axis(v: ArrayLike) -> FloatArray:
            return np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()

        k, w0, z, tau = per_axis(gain), per_axis(natural_frequency), per_axis(damping), per_axis(delay)
        p = None if pole is None else per_axis(pole)
        axes: list[AxisModel | None] = []
        for i in range(3):
            vals = [k[i], w0[i], z[i], tau[i]] + ([] if p is None else [p[i]])
            if all(math.isnan(v) for v in vals):
                axes.append(None)
                continue
            axes.append(structured_axis(gain=k[i], natural_frequency=w0[i], damping=z[i], delay=tau[i],
                                        pole=None if p is None else p[i]))
        return cls(axes=(axes[0], axes[1], axes[2]))

    # -- views ---------------------------------------------------------------------------------------
    def _param(self, name: str) -> FloatArray:
        return np.array([math.nan if a is None else a.parameters.get(name, math.nan) for a in self.axes])

    @property
    def fitted_axes(self) -> tuple[int, ...]:
        """Indices of the axes that have a model."""
        return tuple(i for i, a in enumerate(self.axes) if a is not None)

    @property
    def kinds(self) -> tuple[str | None, ...]:
        return tuple(None if a is None else a.kind for a in self.axes)

    @property
    def gain(self) -> FloatArray:
        return np.array([math.nan if a is None else a.dc_gain for a in self.axes])

    @property
    def natural_frequency(self) -> FloatArray:
        return self._param("natural_frequency")

    @property
    def damping(self) -> FloatArray:
        return self._param("damping")

    @property
    def pole(self) -> FloatArray:
        return self._param("pole")

    @property
    def delay(self) -> FloatArray:
        return np.array([math.nan if a is None else a.delay for a in self.axes])

    @property
    def rms_error(self) -> FloatArray:
        return np.array([math.nan if a is None else a.rms_error for a in self.axes])

    @property
    def fitted_range_hz(self) -> FloatArray:
        return np.array([(math.nan, math.nan) if a is None else a.fitted_range_hz for a in self.axes], dtype=float)

    def axis(self, axis: int | str) -> AxisModel:
        """The model of one axis; CompensationError if it has none."""
        i = axis_index(axis)
        a = self.axes[i]
        if a is None:
            raise CompensationError(f"the response model has no parameters for axis {AXES[i]} (it was not measured)")
        return a

    # -- evaluation ----------------------------------------------------------------------------------
    def response(self, f_hz: ArrayLike, *, axis: int | str | None = None) -> Any:
        """Complex ``H(j 2 pi f)`` at ``f_hz`` (Hz; negative frequencies give the complex conjugate).
        Returns (3,) for a scalar ``f`` or (3, K) for (K,) when ``axis`` is None, else a complex scalar
        or (K,) for that axis."""
        arr = np.asarray(f_hz, dtype=float)
        scalar = arr.ndim == 0
        f = np.atleast_1d(arr)
        if f.ndim != 1 or not np.all(np.isfinite(f)):
            raise CompensationError(f"frequencies must be finite, 1-D, got shape {arr.shape}")
        idx = (0, 1, 2) if axis is None else (axis_index(axis),)
        out = np.empty((len(idx), f.size), dtype=complex)
        for row, i in enumerate(idx):
            out[row] = self.axis(i).response(f)
        res = out[:, 0] if scalar else out
        return res[0] if axis is not None else res

    def phase(self, f_hz: ArrayLike, *, axis: int | str) -> Any:
        """Continuous (unwrapped) phase of one axis at ``f_hz`` >= 0 Hz, radians, negative = lag."""
        arr = np.asarray(f_hz, dtype=float)
        out = self.axis(axis).phase(np.atleast_1d(arr))
        return float(out[0]) if arr.ndim == 0 else out


# --------------------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------------------
def _n_params(kind: str, dc_gain: float | None, orders: tuple[int, int]) -> int:
    base = {"second_order_delay": 3, "third_order_delay": 4}.get(kind, orders[0] + orders[1] + 1)
    return base + (1 if dc_gain is None else 0)


def _lsq(residual: Any, starts: list[FloatArray], lb: list[float], ub: list[float], accept: Any) -> Any:
    best: Any = None
    for x0 in starts:
        x0 = np.clip(x0, np.asarray(lb) + 1e-12, np.asarray(ub) - 1e-12)
        try:
            sol = least_squares(residual, x0, bounds=(lb, ub), x_scale="jac", xtol=1e-10, ftol=1e-12,
                                gtol=1e-12, max_nfev=300)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            continue
        if not np.all(np.isfinite(sol.fun)) or not accept(sol.x):
            continue
        if best is None or sol.cost < best.cost:
            best = sol
        if best.cost < 1e-16:
            break
    return best


def fit_axis(
    f: FloatArray,
    h: ComplexArray,
    *,
    kind: str,
    dc_gain: float | None,
    orders: tuple[int, int] = (2, 3),
    warm: AxisModel | None = None,
) -> AxisModel:
    """Fit one axis model of ``kind`` to the complex response ``h`` (K,) at ``f`` (K,) Hz; ``warm`` (a
    second-order fit) seeds the third-order search."""
    rng_hz = (float(f.min()), float(f.max()))
    need = _n_params("second_order_delay" if kind == "auto" else kind, dc_gain, orders)
    if 2 * f.size < need:
        raise CompensationError(f"{f.size} measured point(s) cannot determine a {kind} model ({need} parameters)")
    if kind == "auto":
        m2 = fit_axis(f, h, kind="second_order_delay", dc_gain=dc_gain)
        if 2 * f.size < _n_params("third_order_delay", dc_gain, orders) or m2.rms_error < 1e-6:
            return m2
        try:
            m3 = fit_axis(f, h, kind="third_order_delay", dc_gain=dc_gain, warm=m2)
        except CompensationError:
            return m2
        return m3 if m3.rms_error < 0.7 * m2.rms_error else m2
    w_lo, w_hi = 2 * math.pi * rng_hz[0], 2 * math.pi * rng_hz[1]
    free_k = dc_gain is None
    k0 = max(float(np.abs(h[0])), 1e-3) if free_k else float(dc_gain)  # type: ignore[arg-type]
    lk = [math.log(1e-4)] if free_k else []
    uk = [math.log(1e4)] if free_k else []

    if kind in ("second_order_delay", "third_order_delay"):
        third = kind == "third_order_delay"

        def unpack(x: FloatArray) -> dict[str, float]:
            j = 0
            k = k0
            if free_k:
                k, j = float(np.exp(x[0])), 1
            out = {"gain": k, "natural_frequency": float(np.exp(x[j])), "damping": float(np.exp(x[j + 1]))}
            if third:
                out["pole"] = float(np.exp(x[j + 2]))
            out["delay"] = float(x[-1])
            return out

        def model(x: FloatArray) -> ComplexArray:
            p = unpack(x)
            s = 2j * math.pi * f
            w0, z = p["natural_frequency"], p["damping"]
            hm = p["gain"] * w0**2 / (s**2 + 2 * z * w0 * s + w0**2) * np.exp(-s * p["delay"])
            if third:
                hm = hm * p["pole"] / (s + p["pole"])
            return np.asarray(hm)

        def residual(x: FloatArray) -> FloatArray:
            r = model(x) / h - 1.0
            return np.concatenate([r.real, r.imag])

        lb = [*lk, math.log(1e-3), math.log(1e-3)] + ([math.log(1e-3)] if third else []) + [0.0]
        ub = [*uk, math.log(1e4), math.log(1e3)] + ([math.log(1e5)] if third else []) + [10.0]
        if third and warm is None:
            warm = fit_axis(f, h, kind="second_order_delay", dc_gain=dc_gain)
        starts = []
        if third and warm is not None:
            wp = warm.parameters
            for scale in (4.0, 1.5, 0.5):
                x0 = [math.log(max(wp["gain"], 1e-3))] if free_k else []
                x0 += [math.log(wp["natural_frequency"] * (1.0 if scale > 1 else 1.5)), math.log(wp["damping"]),
                       math.log(scale * w_hi if scale > 1 else max(scale * w_lo, 1e-2)), wp["delay"]]
                starts.append(np.array(x0))
        w_guesses = np.geomspace(max(w_lo, 0.05), max(w_hi, w_lo * 1.01, 0.06) * 2.0, 3 if third else 4)
        p_guesses = np.geomspace(max(w_lo, 0.05), max(w_hi, 0.06) * 4.0, 2) if third else [None]
        for w0 in w_guesses:
            for zeta in (0.4, 1.2):
                for p0 in p_guesses:
                    for tau in (0.0,) if third else (0.0, 0.1):
                        x0 = [math.log(k0)] if free_k else []
                        x0 += [math.log(w0), math.log(zeta)] + ([] if p0 is None else [math.log(p0)]) + [tau]
                        starts.append(np.array(x0))
        sol = _lsq(residual, starts, lb, ub, lambda x: True)
        if sol is None:
            raise CompensationError(f"the {kind} model fit failed")
        p = unpack(sol.x)
        rms = float(np.sqrt(2.0 * sol.cost / f.size))
        return structured_axis(gain=p["gain"], natural_frequency=p["natural_frequency"], damping=p["damping"],
                               delay=p["delay"], pole=p.get("pole"), rms_error=rms, fitted_range_hz=rng_hz)

    if kind != "rational":
        raise CompensationError(f"unknown model kind {kind!r}: expected one of {', '.join(MODEL_KINDS)}")
    nb, na = (int(v) for v in orders)
    if nb < 0 or na < 1 or nb > na:
        raise CompensationError(f"rational model orders must satisfy 0 <= numerator <= denominator >= 1, got {orders}")
    ws = w_hi  # frequency scaling for conditioning
    sn = 2j * math.pi * f / ws

    def split(x: FloatArray) -> tuple[float, FloatArray, FloatArray, float]:
        j = 0
        k = k0
        if free_k:
            k, j = float(np.exp(x[0])), 1
        b = np.concatenate([[1.0], x[j : j + nb]])
        a = np.concatenate([[1.0], x[j + nb : j + nb + na]])
        return k, b, a, float(x[-1])

    def model_r(x: FloatArray) -> ComplexArray:
        k, b, a, tau = split(x)
        pp = np.polynomial.polynomial
        return np.asarray(k * pp.polyval(sn, b) / pp.polyval(sn, a) * np.exp(-sn * ws * tau))

    def residual_r(x: FloatArray) -> FloatArray:
        r = model_r(x) / h - 1.0
        return np.concatenate([r.real, r.imag])

    def stable(x: FloatArray) -> bool:
        _, _, a, _ = split(x)
        if a[-1] == 0:
            return False
        return bool(np.all(np.polynomial.polynomial.polyroots(a).real < 0))

    gen = np.random.default_rng(12345)  # fixed: the fit is deterministic
    starts = []
    for tau in (0.0, 0.05, 0.2):
        for _ in range(8):
            x0 = [math.log(k0)] if free_k else []
            # start from products of stable factors: denominator coefficients of (1 + s/c)^na, c ~ U(0.3, 3)
            c = gen.uniform(0.3, 3.0)
            a0 = [math.comb(na, j) / c**j for j in range(1, na + 1)]
            b0 = list(gen.normal(0.0, 0.5, nb))
            starts.append(np.array([*x0, *b0, *a0, tau]))
    lb = [*lk] + [-np.inf] * (nb + na) + [0.0]
    ub = [*uk] + [np.inf] * (nb + na) + [10.0]
    sol = _lsq(residual_r, starts, lb, ub, stable)
    if sol is None:
        raise CompensationError(f"no stable rational model of orders {orders} fits the response")
    k, b, a, tau = split(sol.x)
    scale_b = ws ** -np.arange(nb + 1)
    scale_a = ws ** -np.arange(na + 1)
    rms = float(np.sqrt(2.0 * sol.cost / f.size))
    return AxisModel(kind="rational", numerator=k * b * scale_b, denominator=a * scale_a, delay=tau,
                     parameters={"numerator_order": float(nb), "denominator_order": float(na)},
                     rms_error=rms, fitted_range_hz=rng_hz)
