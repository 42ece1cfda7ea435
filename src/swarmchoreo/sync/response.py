"""Measured closed-loop frequency response of a position-controlled drone (paper section IV-V).

A :class:`FrequencyResponse` is the look-up table of the paper: for each spatial axis ``i`` (x, y, z)
and each measured frequency ``f`` (Hz) the gain ``|H_i(j 2 pi f)|`` and the phase ``arg H_i`` in
radians, unwrapped over frequency, negative meaning lag. :meth:`FrequencyResponse.at` interpolates
linearly in gain and in phase between measured points, as the paper does, and refuses to extrapolate;
:meth:`FrequencyResponse.fit_model` fits a parametric model per axis, a second order with delay

    H(s) = k w0^2 / (s^2 + 2 zeta w0 s + w0^2) * exp(-s tau),

optionally times a real pole ``p / (s + p)``, or a rational model (:mod:`swarmchoreo.sync.model`), which
:meth:`FrequencyResponse.at` uses with ``model=True`` for smooth interpolation and extrapolation (and
:func:`swarmchoreo.sync.compensate_reference` for full inversion).

CSV layout (:meth:`FrequencyResponse.to_csv` / :meth:`FrequencyResponse.from_csv`): optional comment
lines starting with ``#``, then the header ``axis,frequency_hz,gain,phase_rad`` (columns in any order),
then one row per measured point: ``axis`` is ``x``, ``y`` or ``z``; ``frequency_hz`` > 0 in Hz;
``gain`` >= 0 is ``|H|`` (dimensionless, metres per metre); ``phase_rad`` is ``arg H`` in radians,
unwrapped, negative = lag. Axes may have different frequency grids; an axis may have no rows.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.core.inputs import MAX_RESPONSE_BYTES
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sync._table import Row, read_table
from swarmchoreo.sync.model import AXES, MODEL_KINDS, ResponseModel, axis_index, fit_axis

ComplexArray = NDArray[np.complex128]

CSV_COLUMNS: tuple[str, str, str, str] = ("axis", "frequency_hz", "gain", "phase_rad")
"""Columns of the frequency-response CSV file."""

_RANGE_TOL = 1e-9  # relative tolerance on the measured frequency range
FLEET = "fleet"
"""The ``drone`` value of a response file's fleet rows (an empty field means the same)."""


def parse_axes(axes: str | ArrayLike) -> tuple[int, ...]:
    """Axis indices from ``"xz"``, ``("x", "z")`` or ``(0, 2)``; sorted, without duplicates."""
    items = list(axes) if isinstance(axes, str) else list(np.atleast_1d(np.asarray(axes, dtype=object)))
    if not items:
        raise CompensationError("no axes given")
    idx = sorted({axis_index(a) for a in items})
    return tuple(idx)


def _frequencies(f_hz: ArrayLike, name: str = "frequency") -> tuple[FloatArray, bool]:
    try:
        arr = np.asarray(f_hz, dtype=float)
    except (TypeError, ValueError):
        raise CompensationError(f"{name} must be numeric, got {f_hz!r}") from None
    if arr.ndim > 1:
        raise CompensationError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise CompensationError(f"{name} must be finite and >= 0 Hz, got {np.atleast_1d(arr).tolist()}")
    return np.atleast_1d(arr), arr.ndim == 0


# --------------------------------------------------------------------------------------------------
# Look-up table
# --------------------------------------------------------------------------------------------------
class FrequencyResponse:
    """Measured closed-loop frequency response per axis (immutable look-up table).

    ``frequencies_hz`` is (F,) (shared by the axes) or (3, F) (per axis, each row strictly
    increasing, > 0 Hz); ``gain`` (``|H|`` >= 0) and ``phase`` (``arg H`` in radians, unwrapped,
    negative = lag) are (3, F) in axis order x, y, z. A point that was not measured on an axis has
    ``gain`` and ``phase`` NaN (so axes may have different grids; an axis may be all NaN when it
    was not identified). ``model`` optionally attaches a :class:`ResponseModel` used by
    ``at(..., model=True)``; ``source`` is a free-text description of where the data came from.
    """

    __slots__ = ("_fitted", "frequencies_hz", "gain", "model", "phase", "source")

    frequencies_hz: FloatArray
    gain: FloatArray
    phase: FloatArray
    model: ResponseModel | None
    source: str
    _fitted: dict[str, ResponseModel]

    def __init__(
        self,
        frequencies_hz: ArrayLike,
        gain: ArrayLike,
        phase: ArrayLike,
        *,
        model: ResponseModel | None = None,
        source: str = "",
    ) -> None:
        try:
            g = np.array(gain, dtype=float)
            p = np.array(phase, dtype=float)
            f = np.array(frequencies_hz, dtype=float)
        except (TypeError, ValueError) as exc:
            raise CompensationError(f"FrequencyResponse arrays must be numeric: {exc}") from None
        if g.ndim != 2 or g.shape[0] != 3 or g.shape[1] < 1:
            raise CompensationError(f"gain must have shape (3, F) with F >= 1, got {g.shape}")
        if p.shape != g.shape:
            raise CompensationError(f"phase must have the shape of gain {g.shape}, got {p.shape}")
        if f.ndim == 1:
            f = np.broadcast_to(f, g.shape).copy()
        if f.shape != g.shape:
            raise CompensationError(f"frequencies_hz must have shape (F,) or (3, F) = {g.shape}, got {f.shape}")
        if not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise CompensationError("frequencies_hz must be finite and > 0 Hz")
        for i in range(3):
            if np.any(np.diff(f[i]) <= 0):
                raise CompensationError(
                    f"frequencies_hz of axis {AXES[i]} must be strictly increasing: {f[i].tolist()}"
                )
            if np.any(np.isnan(g[i]) != np.isnan(p[i])):
                raise CompensationError(f"axis {AXES[i]}: gain and phase must be NaN at the same (unmeasured) points")
            ok = ~np.isnan(g[i])
            if not np.all(np.isfinite(g[i, ok])) or np.any(g[i, ok] < 0):
                raise CompensationError(f"axis {AXES[i]}: gain must be finite and >= 0, got {g[i].tolist()}")
            if not np.all(np.isfinite(p[i, ok])):
                raise CompensationError(f"axis {AXES[i]}: phase must be finite, got {p[i].tolist()}")
        if np.all(np.isnan(g)):
            raise CompensationError("a FrequencyResponse needs at least one measured point")
        if model is not None and not isinstance(model, ResponseModel):
            raise CompensationError(f"model must be a ResponseModel, got {type(model).__name__}")
        for arr in (f, g, p):
            arr.setflags(write=False)
        object.__setattr__(self, "frequencies_hz", f)
        object.__setattr__(self, "gain", g)
        object.__setattr__(self, "phase", p)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "source", str(source))
        object.__setattr__(self, "_fitted", {})

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("FrequencyResponse is immutable")

    def __reduce__(self) -> Any:  # immutable slots: rebuilt through the constructor (process pools)
        return (_rebuild_response, (self.frequencies_hz, self.gain, self.phase, self.model, self.source))

    def __repr__(self) -> str:
        parts = []
        for i in self.measured_axes:
            lo, hi = self.frequency_range(axis=i)
            parts.append(f"{AXES[i]}: {self.measured(axis=i)[0].size} points {lo:g}-{hi:g} Hz")
        extra = ", model" if self.model is not None else ""
        return f"FrequencyResponse({'; '.join(parts)}{extra})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FrequencyResponse):
            return NotImplemented
        return all(
            np.array_equal(a, b, equal_nan=True)
            for a, b in ((self.frequencies_hz, other.frequencies_hz), (self.gain, other.gain),
                         (self.phase, other.phase))
        )

    __hash__ = None  # type: ignore[assignment]

    # -- facts ---------------------------------------------------------------------------------------
    @property
    def measured_axes(self) -> tuple[int, ...]:
        """Indices of the axes with at least one measured point."""
        return tuple(i for i in range(3) if np.any(~np.isnan(self.gain[i])))

    def measured(self, *, axis: int | str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(frequencies_hz, gain, phase)`` of the measured points of ``axis``, each (K,)."""
        i = axis_index(axis)
        ok = ~np.isnan(self.gain[i])
        return self.frequencies_hz[i, ok], self.gain[i, ok], self.phase[i, ok]

    def frequency_range(self, *, axis: int | str) -> tuple[float, float]:
        """Lowest and highest measured frequency (Hz) of ``axis``; CompensationError if none."""
        i = axis_index(axis)
        f = self.measured(axis=i)[0]
        if f.size == 0:
            raise CompensationError(f"the frequency response has no measurements for axis {AXES[i]}")
        return float(f[0]), float(f[-1])

    # -- evaluation ----------------------------------------------------------------------------------
    def at(self, f_hz: ArrayLike, *, model: bool = False, axis: int | str | None = None) -> Any:
        """Complex ``H(j 2 pi f)`` at ``f_hz`` (Hz).

        Without ``model``: linear interpolation in gain and in (unwrapped) phase between measured
        points, as in the paper; a frequency outside the measured range of an axis raises
        :class:`CompensationError`. With ``model=True``: the attached :attr:`model`, or else the
        default :meth:`fit_model` (fitted once and cached), valid at any frequency.
        Returns (3,) for a scalar ``f`` or (3, K) for (K,) when ``axis`` is None; with ``axis``
        a complex scalar or (K,).
        """
        f, scalar = _frequencies(f_hz)
        if model:
            return self.resolved_model().response(f[0] if scalar else f, axis=axis)
        idx = (0, 1, 2) if axis is None else (axis_index(axis),)
        out = np.empty((len(idx), f.size), dtype=complex)
        for row, i in enumerate(idx):
            fm, gm, pm = self.measured(axis=i)
            if fm.size == 0:
                raise CompensationError(f"the frequency response has no measurements for axis {AXES[i]}")
            lo, hi = fm[0] * (1 - _RANGE_TOL), fm[-1] * (1 + _RANGE_TOL)
            bad = (f < lo) | (f > hi)
            if np.any(bad):
                fb = float(f[bad][0])
                raise CompensationError(
                    f"frequency {fb:g} Hz is outside the measured range {fm[0]:g}-{fm[-1]:g} Hz of axis {AXES[i]}; "
                    "measure it or use the fitted model (model=True)"
                )
            fc = np.clip(f, fm[0], fm[-1])
            out[row] = np.interp(fc, fm, gm) * np.exp(1j * np.interp(fc, fm, pm))
        res = out[:, 0] if scalar else out
        return res[0] if axis is not None else res

    def gain_phase(self, f_hz: ArrayLike, *, axis: int | str, model: bool = False) -> tuple[Any, Any]:
        """``(gain, phase)`` at ``f_hz`` for one axis: the interpolated values (not re-derived from
        the complex number, so the phase stays unwrapped), or the model's continuous phase."""
        i = axis_index(axis)
        if model:
            m = self.resolved_model()
            return np.abs(m.response(f_hz, axis=i)), m.phase(f_hz, axis=i)
        h = self.at(f_hz, axis=i)
        f, scalar = _frequencies(f_hz)
        fm, _, pm = self.measured(axis=i)
        ph = np.interp(np.clip(f, fm[0], fm[-1]), fm, pm)
        return np.abs(h), (float(ph[0]) if scalar else ph)

    # -- model ---------------------------------------------------------------------------------------
    def fit_model(
        self, *, kind: str = "auto", dc_gain: float | None = 1.0, orders: tuple[int, int] = (2, 3)
    ) -> ResponseModel:
        """Fit a parametric model per measured axis (see :mod:`swarmchoreo.sync.model`).

        ``kind``: ``"second_order_delay"`` (``k w0^2 / (s^2 + 2 zeta w0 s + w0^2) e^{-s tau}``),
        ``"third_order_delay"`` (times ``p / (s + p)``), ``"rational"`` (numerator/denominator orders
        ``orders``) or ``"auto"`` (default: the third-order model where it lowers the RMS error by more
        than 30 %, else the second-order one). Least squares on the relative complex error
        ``H_model / H_measured - 1``. ``dc_gain`` fixes ``H(0)`` (default 1: a position-controlled
        drone reaches a constant setpoint, and a DC gain extrapolated from oscillation tests is
        unreliable); ``None`` fits it. Axes without data get no model.
        """
        if kind not in MODEL_KINDS:
            raise CompensationError(f"unknown model kind {kind!r}: expected one of {', '.join(MODEL_KINDS)}")
        if dc_gain is not None and (not math.isfinite(float(dc_gain)) or float(dc_gain) <= 0):
            raise CompensationError(f"dc_gain must be a positive number or None, got {dc_gain!r}")
        axes: list[Any] = [None, None, None]
        for i in self.measured_axes:
            fm, gm, pm = self.measured(axis=i)
            if np.any(gm <= 0):
                raise CompensationError(f"axis {AXES[i]} has a zero gain; the model cannot be fitted")
            try:
                axes[i] = fit_axis(fm, gm * np.exp(1j * pm), kind=kind,
                                   dc_gain=None if dc_gain is None else float(dc_gain), orders=orders)
            except CompensationError as exc:
                raise CompensationError(f"axis {AXES[i]}: {exc}") from None
        return ResponseModel(axes=(axes[0], axes[1], axes[2]))

    def resolved_model(self) -> ResponseModel:
        """The attached :attr:`model`, or the default :meth:`fit_model` (fitted once, cached)."""
        if self.model is not None:
            return self.model
        cached = self._fitted.get("default")
        if cached is None:
            cached = self.fit_model()
            self._fitted["default"] = cached
        return cached

    def with_model(self, model: ResponseModel | None = None) -> FrequencyResponse:
        """A copy with ``model`` attached (default: :meth:`fit_model` with its defaults)."""
        return FrequencyResponse(self.frequencies_hz, self.gain, self.phase,
                                 model=self.fit_model() if model is None else model, source=self.source)

    @classmethod
    def from_model(cls, model: ResponseModel, frequencies_hz: ArrayLike, *, source: str = "model") -> FrequencyResponse:
        """The response of ``model`` sampled at ``frequencies_hz`` (F,) Hz, with ``model`` attached;
        axes the model lacks are NaN. The phase is the model's continuous phase."""
        f, _ = _frequencies(frequencies_hz, "frequencies_hz")
        g = np.full((3, f.size), np.nan)
        p = np.full((3, f.size), np.nan)
        for i in model.fitted_axes:
            g[i] = np.abs(model.response(f, axis=i))
            p[i] = model.phase(f, axis=i)
        return cls(f, g, p, model=model, source=source)

    # -- files ---------------------------------------------------------------------------------------
    def to_csv(self, path: str | Path) -> Path:
        """Write the measured points as CSV (layout in the module docstring); returns the path.
        Floats are written with 17 significant digits, so :meth:`from_csv` restores them exactly."""
        with csv_writer(path, "swarmchoreo frequency response", "", self.source, CSV_COLUMNS) as writer:
            writer.writerows(self.rows())
        return Path(path)

    def rows(self) -> Iterator[list[str]]:
        """The CSV rows of the measured points: axis, frequency, gain, phase (17 significant digits)."""
        for i in range(3):
            fm, gm, pm = self.measured(axis=i)
            for f, g, p in zip(fm, gm, pm, strict=True):
                yield [AXES[i], f"{f:.17g}", f"{g:.17g}", f"{p:.17g}"]

    @classmethod
    def from_csv(cls, path: str | Path) -> FrequencyResponse:
        """Read a CSV written by :meth:`to_csv` (or by hand, same layout).

        Raises :class:`LogFormatError` naming the file and line for a missing file, anything but a
        regular file, a file larger than :data:`~swarmchoreo.core.inputs.MAX_RESPONSE_BYTES`, a missing or
        unknown column, a non-numeric, non-finite, negative or duplicate value; and for an empty table.
        A file with per-drone rows (a ``drone`` column naming drones) is a response set: read it with
        :meth:`swarmchoreo.sync.ResponseSet.from_csv`.
        """
        p = Path(path)
        table = read_table(p, CSV_COLUMNS, numeric=CSV_COLUMNS[1:], what="frequency response file",
                           max_bytes=MAX_RESPONSE_BYTES, optional=("drone",))
        drone = table.texts.get("drone")
        if drone is not None:
            per_drone = [k for k, name in enumerate(drone.levels) if (name or FLEET) != FLEET]
            if per_drone:
                row = int(np.flatnonzero(np.isin(drone.codes, per_drone))[0])
                raise LogFormatError(f"{p}:{table.lines[row]}: a row for drone {drone[row]!r}: this is a per-drone "
                                     "response set, not one response (read it with ResponseSet.from_csv)")
        return response_from_rows(p, table.rows(), table.comments)


@contextmanager
def csv_writer(path: str | Path, title: str, columns_doc: str, source: str, header: Sequence[str]) -> Iterator[Any]:
    """A CSV writer on ``path`` after the response files' comment lines (``title``, what the columns
    mean, with ``columns_doc`` first, and ``source``) and ``header``."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        fh.write(f"# {title}\n")
        fh.write(f"# {columns_doc}axis: x|y|z; frequency_hz: Hz (> 0); gain: |H| (>= 0); "
                 "phase_rad: arg H in radians, unwrapped, negative = lag\n")
        if source:
            fh.write("# source: " + source.replace("\n", " ") + "\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        yield writer


def response_from_rows(p: Path, table: Iterable[Row], comments: Sequence[str]) -> FrequencyResponse:
    """The :class:`FrequencyResponse` of CSV rows read by ``read_table`` from ``p`` (one response's
    rows, as :meth:`~swarmchoreo.sync._table.Table.rows` gives them, one at a time)."""
    source = next((c[len("source:"):].strip() for c in comments if c.startswith("source:")), "")
    points: dict[int, dict[float, tuple[float, float, int]]] = {0: {}, 1: {}, 2: {}}
    first: int | None = None
    for lineno, texts, values in table:
        if first is None:
            first = lineno
        name = texts["axis"].lower()
        if name not in AXES:
            raise LogFormatError(f"{p}:{lineno}: axis must be x, y or z, got {texts['axis']!r}")
        f, g, ph = (values[c] for c in CSV_COLUMNS[1:])
        if f <= 0:
            raise LogFormatError(f"{p}:{lineno}: frequency_hz must be > 0, got {f:g}")
        if g < 0:
            raise LogFormatError(f"{p}:{lineno}: gain must be >= 0, got {g:g}")
        i = AXES.index(name)
        if f in points[i]:
            raise LogFormatError(
                f"{p}:{lineno}: duplicate point for axis {name} at {f:g} Hz (first on line {points[i][f][2]})"
            )
        points[i][f] = (g, ph, lineno)
    grid = np.array(sorted({f for d in points.values() for f in d}), dtype=float)
    gain = np.full((3, grid.size), np.nan)
    phase = np.full((3, grid.size), np.nan)
    for i in range(3):
        for f, (g, ph, _) in points[i].items():
            k = int(np.searchsorted(grid, f))
            gain[i, k] = g
            phase[i, k] = ph
    try:
        return FrequencyResponse(grid, gain, phase, source=source or str(p))
    except CompensationError as exc:
        raise LogFormatError(f"{p}:{first or 0}: {exc}") from None


def _rebuild_response(f: FloatArray, gain: FloatArray, phase: FloatArray, model: ResponseModel | None,
                      source: str) -> FrequencyResponse:
    return FrequencyResponse(f, gain, phase, model=model, source=source)


class TableModel:
    """The measured table of a :class:`FrequencyResponse` as the model that
    :func:`~swarmchoreo.sync.compensate_reference` inverts (its default): ``H`` is interpolated
    linearly in gain and in unwrapped phase between measured points, as :meth:`FrequencyResponse.at`
    does and as the paper compensates, and between 0 Hz and the lowest measured frequency towards
    ``H(0) = 1`` (a position-controlled drone reaches a constant setpoint). It is defined from 0 Hz up
    to the highest measured frequency of each axis (``fitted_range_hz``), so the inversion never uses
    a model's extrapolation or its fitting error: on the closed loop with full feed-forward, whose
    gain peaks near 1.8 at 0.7 Hz, the default fitted model is up to 30 % off the table.
    ``gain`` (3,) is the DC gain (1, NaN for an axis without measurements)."""

    kind = "table"

    def __init__(self, response: FrequencyResponse) -> None:
        self.source = response
        self._axes: list[tuple[FloatArray, FloatArray, FloatArray] | None] = []
        rng = np.full((3, 2), np.nan)
        for i in range(3):
            fm, gm, pm = response.measured(axis=i)
            if fm.size == 0:
                self._axes.append(None)
                continue
            self._axes.append((np.r_[0.0, fm], np.r_[1.0, gm], np.r_[0.0, pm]))
            rng[i] = (0.0, float(fm[-1]))
        self.fitted_range_hz = rng
        self.gain = np.where(np.isfinite(rng[:, 1]), 1.0, np.nan)

    def __repr__(self) -> str:
        return f"TableModel({self.source!r})"

    def response(self, f_hz: ArrayLike, *, axis: int | str) -> ComplexArray:
        """Complex ``H(j 2 pi f)`` of one axis at ``f_hz`` >= 0 (K,), within the measured range."""
        i = axis_index(axis)
        data = self._axes[i]
        if data is None:
            raise CompensationError(f"the frequency response has no measurements for axis {AXES[i]}")
        f, _ = _frequencies(f_hz)
        fm, gm, pm = data
        if np.any(f > fm[-1] * (1 + _RANGE_TOL)):
            raise CompensationError(
                f"frequency {float(f.max()):g} Hz is above the highest measured frequency {fm[-1]:g} Hz of axis "
                f"{AXES[i]}"
            )
        return np.asarray(np.interp(f, fm, gm) * np.exp(1j * np.interp(f, fm, pm)))


def unwrap_phase(phase: ArrayLike) -> FloatArray:
    """Unwrap a phase sequence (radians) ordered by increasing frequency, then shift it by a multiple
    of 2 pi so that the first value lies in (-3 pi / 2, pi / 2] (a causal system lags)."""
    ph = np.unwrap(np.asarray(phase, dtype=float))
    if ph.size:
        shift = 2 * math.pi * np.ceil((ph[0] - math.pi / 2) / (2 * math.pi))
        ph = ph - shift
    return np.asarray(ph)
