"""Frequency-response identification from sinusoidal tests (paper section V-A).

Two sources of data:

* :func:`identify` runs the tests on a closed-loop simulator passed in (``swarmchoreo.sim.simulate``
  or any function with the same signature; this package never imports the simulator): one drone
  per (axis, frequency) pair, all in one batched call,
  each following its own smoothly ramped sinusoid (:class:`SineTestReference`).
* :func:`identify_from_log` reads a recorded flight log.

In both cases gain and phase come from a least-squares fit of ``a sin(w t) + b cos(w t) + c`` to the
desired and to the actual position of the excited axis over whole cycles after a settling time; the
response is the ratio of the two complex amplitudes. Phases are unwrapped over frequency with the
lowest frequency in (-3 pi/2, pi/2].

Flight logs are read by :mod:`swarmchoreo.sync.flightlog`; a sine-test log must cover at least 2
full cycles of the excited frequency after ``settle``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.fft import next_fast_len, rfft, rfftfreq
from scipy.optimize import minimize_scalar

from swarmchoreo.core.errors import CompensationError, LogFormatError, SimulationError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sync.flightlog import FlightLog, read_flight_log
from swarmchoreo.sync.response import AXES, FrequencyResponse, parse_axes, unwrap_phase

DEFAULT_FREQUENCIES_HZ: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 0.9, 1.0, 1.25, 1.5, 1.75, 2.0)
"""Default identification grid (Hz): dense enough that the phase changes by well under 180 degrees
between neighbours, so it unwraps reliably."""


# Coefficients of the degree-9 smooth step p(u) = u^5 (126 - 420 u + 540 u^2 - 315 u^3 + 70 u^4), lowest
# power first: p(0) = 0, p(1) = 1, derivatives 1..4 vanish at both ends.
_STEP = np.polynomial.Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])


# --------------------------------------------------------------------------------------------------
# Test reference
# --------------------------------------------------------------------------------------------------
class SineTestReference:
    """Batched sinusoidal test reference: drone ``n`` oscillates along one axis about its centre,

        x_n(t) = c_n + e_{axis_n} a_n s((t - t0) / r_n) sin(2 pi f_n (t - t0)),

    where ``s`` is a C^4 smooth step (0 before ``t0``, 1 after ``t0 + r_n``) that ramps the amplitude in
    so that velocity and acceleration start at zero. ``centers`` (N, 3) m, ``axes`` (N,) indices
    0..2, ``amplitudes`` (N,) m, ``frequencies_hz`` (N,) Hz, ``ramp`` (N,) or scalar s (> 0), ``start``
    ``t0`` s. ``evaluate(t (T,), derivative=k)`` returns (T, N, 3) for any k >= 0, analytically.
    """

    def __init__(
        self,
        *,
        centers: ArrayLike,
        axes: ArrayLike,
        amplitudes: ArrayLike,
        frequencies_hz: ArrayLike,
        ramp: ArrayLike = 1.0,
        start: float = 0.0,
    ) -> None:
        c = np.array(centers, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] < 1 or not np.all(np.isfinite(c)):
            raise CompensationError(f"centers must be a finite (N, 3) array, got shape {c.shape}")
        n = c.shape[0]
        ax = np.array(axes, dtype=np.intp).reshape(-1)
        a = np.broadcast_to(np.asarray(amplitudes, dtype=float), (n,)).copy()
        f = np.broadcast_to(np.asarray(frequencies_hz, dtype=float), (n,)).copy()
        r = np.broadcast_to(np.asarray(ramp, dtype=float), (n,)).copy()
        if ax.shape != (n,) or np.any((ax < 0) | (ax > 2)):
            raise CompensationError(f"axes must be (N,) = ({n},) indices in 0..2, got {ax.tolist()}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(f)) and np.all(np.isfinite(r))):
            raise CompensationError("amplitudes, frequencies and ramps must be finite")
        if np.any(f <= 0) or np.any(r <= 0) or np.any(a < 0):
            raise CompensationError("frequencies and ramps must be > 0 and amplitudes >= 0")
        self.centers = c
        self.axes = ax
        self.amplitudes = a
        self.frequencies_hz = f
        self.ramp = r
        self.start = float(start)
        for arr in (c, ax, a, f, r):
            arr.setflags(write=False)

    @property
    def n_drones(self) -> int:
        return int(self.centers.shape[0])

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Desired positions (``derivative=0``) or their k-th derivative: (T, N, 3) for t (T,), (N, 3)
        for a scalar t."""
        if isinstance(derivative, bool) or not isinstance(derivative, (int, np.integer)) or derivative < 0:
            raise CompensationError(f"derivative must be a non-negative integer, got {derivative!r}")
        k = int(derivative)
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        ts = np.atleast_1d(tt)[:, None] - self.start  # (T, 1)
        u = ts / self.ramp  # (T, N)
        inside = (u > 0) & (u < 1)
        w = 2 * math.pi * self.frequencies_hz
        value = np.zeros(u.shape)
        for j in range(k + 1):
            # j-th derivative of the ramp s(t), (T, N)
            if j == 0:
                sj = np.where(u >= 1, 1.0, np.where(inside, _STEP(np.clip(u, 0, 1)), 0.0))
            else:
                sj = np.where(inside, _STEP.deriv(j)(np.clip(u, 0, 1)), 0.0) / self.ramp**j
            m = k - j
            gm = w**m * np.sin(w * ts + m * math.pi / 2)
            value += math.comb(k, j) * sj * gm
        out = np.zeros((u.shape[0], self.n_drones, 3))
        out[:, np.arange(self.n_drones), self.axes] = value * self.amplitudes
        if k == 0:
            out += self.centers
        return out[0] if scalar else out


# --------------------------------------------------------------------------------------------------
# Sinusoid fit
# --------------------------------------------------------------------------------------------------
def fit_phasors(t: FloatArray, y: FloatArray, frequencies_hz: ArrayLike) -> tuple[NDArray[np.complex128], FloatArray]:
    """Least-squares fit of ``c + sum_m a_m sin(2 pi f_m t) + b_m cos(2 pi f_m t)`` to columns of ``y``.

    ``t`` (K,) s, ``y`` (K,) or (K, C), ``frequencies_hz`` (M,) Hz. Returns the complex amplitudes
    ``P = b - j a`` (so that the fitted sinusoid is ``Re(P e^{j w t})``) as (M, C) (or (M,) for 1-D ``y``)
    and the RMS residual per column (C,) (or a scalar array), in the units of ``y``.
    """
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    yy = np.asarray(y, dtype=float)
    one = yy.ndim == 1
    y2 = yy[:, None] if one else yy
    w = 2 * math.pi * f
    phase = np.multiply.outer(t, w)
    reg = np.concatenate([np.sin(phase), np.cos(phase), np.ones((t.size, 1))], axis=1)
    coef, *_ = np.linalg.lstsq(reg, y2, rcond=None)
    m = f.size
    p = coef[m : 2 * m] - 1j * coef[:m]
    resid = np.sqrt(np.mean((y2 - reg @ coef) ** 2, axis=0))
    return (p[:, 0], resid[0]) if one else (p, resid)


def whole_cycles_window(t: FloatArray, start: float, f_hz: float) -> tuple[NDArray[np.bool_], float]:
    """Mask of ``t`` inside ``[start, start + n / f]`` for the largest whole number of cycles ``n`` that
    fits before ``t[-1]``, and ``n`` as a float (number of cycles, possibly fractional if < 1)."""
    span = float(t[-1]) - start
    cycles = span * f_hz
    n = math.floor(cycles + 1e-9)
    if n < 1:
        return np.zeros(t.shape, dtype=bool), cycles
    end = start + n / f_hz
    eps = 1e-9 * max(1.0, abs(end))
    return (t >= start - eps) & (t <= end + eps), float(n)


# --------------------------------------------------------------------------------------------------
# Identification on the simulator
# --------------------------------------------------------------------------------------------------
Simulator = Callable[..., Any]
"""A closed-loop simulator: ``simulator(reference, t_start=, t_end=, drone=, setpoints=, delay=,
variation=, seed=)`` returning an object with ``t`` (T,), ``positions`` (T, N, 3) and optionally
``reference`` (T, N, 3), like :func:`swarmchoreo.sim.simulate` (sync never imports sim: pass it)."""


def _check_frequencies(frequencies_hz: ArrayLike) -> FloatArray:
    try:
        f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise CompensationError(f"frequencies_hz must be numeric, got {frequencies_hz!r}") from None
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise CompensationError(f"frequencies_hz must be finite and > 0 Hz, got {f.tolist()}")
    if np.any(np.diff(f) <= 0):
        raise CompensationError(f"frequencies_hz must be strictly increasing, got {f.tolist()}")
    return f


def default_amplitudes(
    frequencies_hz: ArrayLike, *, max_acceleration: float = 2.0, max_amplitude: float = 0.3
) -> FloatArray:
    """Default test amplitudes (m): ``min(max_amplitude, max_acceleration / w^2)`` per frequency (Hz),
    so the peak acceleration ``a w^2`` stays at or below ``max_acceleration`` (m/s^2) and the drone
    stays in its linear regime."""
    f = _check_frequencies(frequencies_hz)
    w = 2 * math.pi * f
    return np.asarray(np.minimum(max_amplitude, max_acceleration / w**2))


def identify(
    *,
    simulator: Simulator,
    drone: str = "cf2x_L250",
    frequencies_hz: ArrayLike = DEFAULT_FREQUENCIES_HZ,
    axes: str | Sequence[str | int] = "xyz",
    amplitude: ArrayLike | None = None,
    setpoints: str = "position",
    delay: float = 0.02,
    cycles: int = 4,
    settle: float = 4.0,
    seed: int = 0,
    variation: float = 0.0,
    max_acceleration: float = 2.0,
    max_amplitude: float = 0.3,
    spacing: float = 1.0,
    height: float = 1.0,
) -> FrequencyResponse:
    """Identify the closed-loop frequency response on the simulator with sinusoidal tests.

    One simulated drone per (axis, frequency) pair, all in a single batched ``simulator`` call
    (:data:`Simulator`, e.g. ``swarmchoreo.sim.simulate``: keywords ``reference, t_start, t_end,
    drone, setpoints, delay, variation, seed``; it returns an object with ``t`` (T,), ``positions``
    (T, N, 3) and optionally ``reference`` (T, N, 3)). Drone centres sit on a grid with
    ``spacing`` (m) at ``height`` (m). Each drone's amplitude ramps in smoothly over
    ``min(settle / 2, 2 / f)`` s; after ``settle`` s the desired and actual positions of the excited
    axis are fitted over the largest whole number of cycles (at least ``cycles``; the simulation
    lasts until the lowest frequency has ``cycles`` of them). ``amplitude`` (m, scalar or (F,))
    defaults to :func:`default_amplitudes` with ``max_acceleration`` (m/s^2) and ``max_amplitude`` (m),
    reduced where needed so the peak acceleration during the ramp-in also stays below ``max_acceleration``.
    ``frequencies_hz`` (F,) strictly increasing in Hz; ``axes`` e.g. ``"xyz"`` or ``"xz"`` (the others
    are NaN in the result). Returns a :class:`FrequencyResponse` on that grid.
    """
    f = _check_frequencies(frequencies_hz)
    ax = parse_axes(axes)
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise CompensationError(f"cycles must be a positive integer, got {cycles!r}")
    settle = float(settle)
    if not math.isfinite(settle) or settle < 0:
        raise CompensationError(f"settle must be >= 0 s, got {settle}")
    if amplitude is None:
        amp = default_amplitudes(f, max_acceleration=max_acceleration, max_amplitude=max_amplitude)
    else:
        amp = np.broadcast_to(np.asarray(amplitude, dtype=float), f.shape).copy()
        if not np.all(np.isfinite(amp)) or np.any(amp <= 0):
            raise CompensationError(f"amplitude must be > 0 m, got {np.atleast_1d(amplitude).tolist()}")
    if not callable(simulator):
        raise SimulationError(f"simulator must be callable (e.g. swarmchoreo.sim.simulate), got {simulator!r}")
    sim = simulator

    n_f = f.size
    n = len(ax) * n_f
    cols = math.ceil(math.sqrt(n))
    idx = np.arange(n)
    centers = np.stack(
        [(idx % cols - (cols - 1) / 2) * spacing, (idx // cols - (math.ceil(n / cols) - 1) / 2) * spacing,
         np.full(n, float(height))], axis=1,
    )
    drone_axes = np.repeat(np.asarray(ax), n_f)
    drone_f = np.tile(f, len(ax))
    drone_a = np.tile(amp, len(ax))
    ramp = np.minimum(max(settle, 1e-3) / 2, 2.0 / drone_f)
    if amplitude is None:
        # the ramp-in adds to the peak acceleration: scale the amplitude so the whole test stays in bounds
        unit = SineTestReference(centers=centers, axes=drone_axes, amplitudes=1.0, frequencies_hz=drone_f,
                                 ramp=ramp, start=0.0)
        tt = np.linspace(0.0, float(np.max(ramp + 1.0 / drone_f)), 4001)
        peak = np.abs(unit.evaluate(tt, 2)).max(axis=(0, 2))
        drone_a = np.minimum(drone_a, max_acceleration / peak)
    reference = SineTestReference(centers=centers, axes=drone_axes, amplitudes=drone_a, frequencies_hz=drone_f,
                                  ramp=ramp, start=0.0)
    t_end = settle + cycles / float(f.min()) + 0.02
    result = sim(reference, t_start=0.0, t_end=t_end, drone=drone, setpoints=setpoints, delay=delay,
                 variation=variation, seed=seed)

    t = np.asarray(getattr(result, "t", None), dtype=float)
    pos = np.asarray(getattr(result, "positions", None), dtype=float)
    if t.ndim != 1 or pos.shape != (t.size, n, 3):
        raise SimulationError(
            f"the simulator returned t {t.shape} and positions {pos.shape}; expected (T,) and (T, {n}, 3)"
        )
    des_raw = getattr(result, "reference", None)
    des = np.asarray(des_raw, dtype=float) if des_raw is not None else reference.evaluate(t)
    if des.shape != pos.shape:
        des = reference.evaluate(t)

    gain = np.full((3, n_f), np.nan)
    phase = np.full((3, n_f), np.nan)
    for d in range(n):
        i, fd = int(drone_axes[d]), float(drone_f[d])
        mask, n_cyc = whole_cycles_window(t, settle, fd)
        if n_cyc < 1 or mask.sum() < 8:
            raise SimulationError(
                f"the simulation ({t[0]:g}-{t[-1]:g} s) is too short for {fd:g} Hz on axis {AXES[i]} after "
                f"settle {settle:g} s"
            )
        y = np.stack([des[mask, d, i], pos[mask, d, i]], axis=1)
        if not np.all(np.isfinite(y)):
            raise SimulationError(f"the simulation of the {fd:g} Hz test on axis {AXES[i]} has non-finite positions")
        p, _ = fit_phasors(t[mask], y, [fd])
        if abs(p[0, 0]) <= 0:
            raise CompensationError(f"the desired test signal at {fd:g} Hz on axis {AXES[i]} has zero amplitude")
        h = p[0, 1] / p[0, 0]
        gain[i, d % n_f] = abs(h)
        phase[i, d % n_f] = np.angle(h)
    for i in ax:
        phase[i] = unwrap_phase(phase[i])
    source = (f"identify(drone={drone!r}, setpoints={setpoints!r}, delay={delay:g}, variation={variation:g}, "
              f"seed={seed})")
    return FrequencyResponse(f, gain, phase, source=source)


def estimate_frequency(t: FloatArray, y: FloatArray) -> float:
    """Dominant frequency (Hz) of a regularly sampled signal ``y`` (K,) at times ``t`` (K,) s: the peak
    of the Hann-windowed, zero-padded FFT, refined by minimizing the residual of a least-squares sinusoid
    fit (bounded scalar search within one FFT bin of the peak)."""
    dt = float(np.median(np.diff(t)))
    yc = y - y.mean()
    nfft = next_fast_len(8 * y.size)
    spec = np.abs(rfft(yc * np.hanning(y.size), nfft))
    freqs = rfftfreq(nfft, dt)
    k = int(np.argmax(spec[1:])) + 1
    f0 = float(freqs[k])
    span = float(t[-1] - t[0])
    half = 1.0 / span

    def cost(fh: float) -> float:
        _, resid = fit_phasors(t, yc, [fh])
        return float(resid)

    lo = max(f0 - half, 0.25 * f0, 1e-6)
    sol = minimize_scalar(cost, bounds=(lo, f0 + half), method="bounded", options={"xatol": 1e-10 * max(f0, 1)})
    return float(sol.x) if sol.success else f0


def identify_from_log(
    path: str | Path,
    *,
    frequencies_hz: ArrayLike | None = None,
    axes: str | Sequence[str | int] = "xyz",
    settle: float = 1.0,
    min_cycles: float = 2.0,
    min_amplitude: float = 1e-3,
    max_jitter: float = 0.1,
    max_gap: float = 3.0,
    merge_tolerance: float = 1e-3,
) -> FrequencyResponse:
    """Identify the frequency response from a recorded flight log (CSV layout in the module docstring).

    For each drone and each axis in ``axes`` whose desired position moves (peak-to-peak amplitude of
    the fitted sinusoid >= ``min_amplitude`` m), the excited frequency is the FFT peak of the desired
    signal (refined by least squares), unless ``frequencies_hz`` lists them; then all listed
    frequencies are fitted jointly and those with a desired amplitude >= ``min_amplitude`` count.
    The first ``settle`` s of each drone's record are skipped; with estimated frequencies the fit
    uses whole cycles. Points from several drones at the same axis and frequency (within relative
    ``merge_tolerance``) are averaged (complex mean). Log problems raise :class:`LogFormatError`
    naming the file, line(s) and problem (see :func:`read_flight_log`), as does a record with fewer
    than ``min_cycles`` full cycles of its frequency after ``settle`` and a log with no excited axis.
    """
    log = read_flight_log(path, max_jitter=max_jitter, max_gap=max_gap)
    ax = parse_axes(axes)
    given = None if frequencies_hz is None else _check_frequencies(np.sort(np.asarray(frequencies_hz, dtype=float)))
    p = log.path
    points: list[tuple[int, float, complex]] = []
    for rec in log.records:
        t0 = float(rec.t[0]) + float(settle)
        sel = rec.t >= t0 - 1e-9
        where = f"{p}:{rec.lines[0]}-{rec.lines[-1]}"
        if np.count_nonzero(sel) < 8:
            raise LogFormatError(
                f"{where}: record of drone {rec.drone} is too short: {rec.t[-1] - rec.t[0]:g} s, "
                f"nothing left after settle {settle:g} s"
            )
        ts = rec.t[sel]
        for i in ax:
            yd, ya = rec.commanded[sel, i], rec.measured[sel, i]
            if float(np.ptp(yd)) < min_amplitude:
                continue
            if given is None:
                f_hz = estimate_frequency(ts, yd)
                mask, n_cyc = whole_cycles_window(ts, float(ts[0]), f_hz)
                if n_cyc < min_cycles:
                    raise LogFormatError(
                        f"{where}: record of drone {rec.drone} is too short: "
                        f"{(ts[-1] - ts[0]) * f_hz:.2f} full cycles of {f_hz:.4g} Hz on axis {AXES[i]} after "
                        f"settle {settle:g} s (need >= {min_cycles:g})"
                    )
                ph, _ = fit_phasors(ts[mask], np.stack([yd[mask], ya[mask]], axis=1), [f_hz])
                if 2 * abs(ph[0, 0]) >= min_amplitude:
                    points.append((i, f_hz, complex(ph[0, 1] / ph[0, 0])))
            else:
                ph, _ = fit_phasors(ts, np.stack([yd, ya], axis=1), given)
                for m, f_hz in enumerate(given):
                    if 2 * abs(ph[m, 0]) < min_amplitude:
                        continue
                    n_cyc = float(ts[-1] - ts[0]) * f_hz
                    if n_cyc < min_cycles:
                        raise LogFormatError(
                            f"{where}: record of drone {rec.drone} is too short: {n_cyc:.2f} full cycles of "
                            f"{f_hz:g} Hz on axis {AXES[i]} after settle {settle:g} s (need >= {min_cycles:g})"
                        )
                    points.append((i, float(f_hz), complex(ph[m, 1] / ph[m, 0])))
    if not points:
        raise LogFormatError(
            f"{p}: no excited axis found (desired positions on axes {''.join(AXES[i] for i in ax)} move less than "
            f"{min_amplitude:g} m)"
        )
    # merge points per axis and (nearly) equal frequency
    merged: dict[int, list[tuple[float, complex]]] = {}
    for i in ax:
        pts = sorted(((f, h) for a, f, h in points if a == i), key=lambda fh: fh[0])
        groups: list[list[tuple[float, complex]]] = []
        for f, h in pts:
            if groups and abs(f - groups[-1][0][0]) <= merge_tolerance * f:
                groups[-1].append((f, h))
            else:
                groups.append([(f, h)])
        merged[i] = [(float(np.mean([g[0] for g in grp])), complex(np.mean([g[1] for g in grp]))) for grp in groups]
    grid = np.array(sorted({f for v in merged.values() for f, _ in v}), dtype=float)
    gain = np.full((3, grid.size), np.nan)
    phase = np.full((3, grid.size), np.nan)
    for i, vals in merged.items():
        for f, h in vals:
            k = int(np.searchsorted(grid, f))
            gain[i, k] = abs(h)
            phase[i, k] = np.angle(h)
        ok = ~np.isnan(phase[i])
        phase[i, ok] = unwrap_phase(phase[i, ok])
    return FrequencyResponse(grid, gain, phase, source=p)


# --------------------------------------------------------------------------------------------------
# Per-drone identification from any flight log
# --------------------------------------------------------------------------------------------------
WEIGHT_ERRORS = (0.01, 0.05)
"""Relative standard errors of a band's estimate at and above which it counts fully (weight 1) and
not at all (weight 0), linearly in between: the learning update trusts an estimate by its noise."""


@dataclass(frozen=True)
class AxisEstimate:
    """One drone's closed-loop response on one axis, estimated from a flight log band by band.

    Per band ``k``: ``frequencies_hz[k]``, the input-energy centroid of the band (where the estimate
    stands), ``response[k]`` the complex ``H = sum Y conj(U) / sum |U|^2`` over the band's FFT bins
    (``U`` commanded, ``Y`` measured), ``rel_error[k]`` its relative standard error (from the
    residual ``Y - H U`` in the band: noise, non-linearity, the response's change across the band)
    and ``weight[k]`` in [0, 1] from it (:data:`WEIGHT_ERRORS`; 0: the log does not excite the band
    enough to say). ``amplitude[k]`` is the commanded amplitude in the band (m)."""

    frequencies_hz: FloatArray
    response: NDArray[np.complex128]
    rel_error: FloatArray
    weight: FloatArray
    amplitude: FloatArray

    @property
    def used(self) -> NDArray[np.bool_]:
        """Bands whose estimate counts (weight > 0)."""
        return np.asarray(self.weight > 0)


@dataclass(frozen=True)
class DroneEstimate:
    """The estimates of one drone (``axes``: x, y, z, ``None`` for an axis the log does not move),
    from ``samples`` samples over ``seconds`` s on lines ``lines`` of the log."""

    drone: str
    axes: tuple[AxisEstimate | None, AxisEstimate | None, AxisEstimate | None]
    samples: int
    seconds: float
    lines: tuple[int, int]


def frequency_bands(grid_hz: ArrayLike) -> FloatArray:
    """Band edges (K + 1,) around the frequencies ``grid_hz`` (K,) Hz: midpoints between neighbours,
    the outer bands as wide as their inner halves."""
    g = _check_frequencies(grid_hz)
    if g.size == 1:
        return np.array([g[0] / 2, g[0] * 1.5])
    mid = (g[1:] + g[:-1]) / 2
    return np.concatenate([[max(g[0] - (mid[0] - g[0]), g[0] / 2)], mid, [g[-1] + (g[-1] - mid[-1])]])


def estimate_bands(
    t: FloatArray, commanded: FloatArray, measured: FloatArray, edges: FloatArray, *, min_bins: int = 3
) -> AxisEstimate:
    """:class:`AxisEstimate` of one axis from regularly sampled ``commanded`` (the input: what was
    commanded, or any reference) and ``measured`` (K,) positions at ``t`` (K,) s, over the bands
    between ``edges`` (B + 1,) Hz.

    The ratio of spectra over the whole record: each signal less the straight line through its end
    values (their means over half a second; a drone at rest on its pad at both ends of a show: no
    window is needed), transformed by
    FFT, and per band the least-squares ratio of the measured to the commanded bins. Bands with
    fewer than ``min_bins`` bins get weight 0."""
    dt = float(np.median(np.diff(t)))
    k = t.size

    edge = max(1, min(k // 10, round(0.5 / dt)))  # end values: means over half a second (noise)

    def detrended(y: FloatArray) -> FloatArray:
        u = np.linspace(0.0, 1.0, k)
        first, last = float(np.mean(y[:edge])), float(np.mean(y[-edge:]))
        return np.asarray(y - (first + (last - first) * u))

    u_f = rfft(detrended(commanded))
    y_f = rfft(detrended(measured))
    freqs = rfftfreq(k, dt)
    n_bands = edges.size - 1
    fc = (edges[:-1] + edges[1:]) / 2
    resp = np.zeros(n_bands, dtype=complex)
    rel = np.full(n_bands, np.inf)
    amp = np.zeros(n_bands)
    for b in range(n_bands):
        sel = (freqs >= edges[b]) & (freqs < edges[b + 1])
        if np.count_nonzero(sel) < min_bins:
            continue
        ub, yb = u_f[sel], y_f[sel]
        energy = float(np.sum(np.abs(ub) ** 2))
        amp[b] = 2.0 * math.sqrt(energy) / k
        if energy <= 0:
            continue
        h = complex(np.sum(yb * np.conj(ub)) / energy)
        fc[b] = float(np.sum(freqs[sel] * np.abs(ub) ** 2) / energy)
        resid = float(np.sum(np.abs(yb - h * ub) ** 2)) / max(int(np.count_nonzero(sel)) - 1, 1)
        resp[b] = h
        rel[b] = math.sqrt(resid / energy) / max(abs(h), 1e-12)
    lo, hi = WEIGHT_ERRORS
    weight = np.clip((hi - rel) / (hi - lo), 0.0, 1.0)
    weight[~np.isfinite(rel)] = 0.0
    return AxisEstimate(frequencies_hz=fc, response=resp, rel_error=rel, weight=weight, amplitude=amp)


def identify_drones(
    log: FlightLog,
    *,
    grid_hz: ArrayLike,
    drones: Sequence[str] | None = None,
    min_motion: float = 0.01,
    against: Mapping[str, FloatArray] | None = None,
) -> tuple[DroneEstimate, ...]:
    """Identify every drone of ``log`` (or the named ``drones``, in that order) axis by axis on the
    bands around ``grid_hz`` (:func:`frequency_bands`, :func:`estimate_bands`), from what each was
    commanded and where it was measured: the show's primitives excite their modes, its transitions
    the frequencies between, and a band neither excites gets weight 0. With ``against`` (drone name
    -> (K, 3) positions at the record's samples, e.g. the desired motion) the measured positions are
    related to those instead of the commanded ones (the tracking ratio).

    Raises :class:`LogFormatError` naming the file and lines for a drone the log lacks, and for a
    measured axis that stays constant (within ``min_motion`` m) while the command moves it by more
    (a drone that did not fly, or a frozen motion-capture channel): never a silent wrong estimate.
    An axis whose command stays within ``min_motion`` has no estimate (``None``)."""
    edges = frequency_bands(grid_hz)
    wanted = [r.drone for r in log.records] if drones is None else list(drones)
    out = []
    for name in wanted:
        rec = log.record(name)
        if rec is None:
            have = ", ".join(r.drone for r in log.records[:6]) + (" ..." if len(log.records) > 6 else "")
            raise LogFormatError(f"{log.path}: the log has no record of drone {name} (it has {have})")
        where = f"{log.path}:{rec.lines[0]}-{rec.lines[-1]}"
        axes: list[AxisEstimate | None] = []
        inputs = rec.commanded if against is None else np.asarray(against[name], dtype=float)
        if inputs.shape != rec.commanded.shape:
            raise LogFormatError(f"{where}: {inputs.shape} positions to relate drone {name}'s to, expected "
                                 f"{rec.commanded.shape}")
        for i in range(3):
            u, y = inputs[:, i], rec.measured[:, i]
            if float(np.ptp(u)) < min_motion:
                axes.append(None)
                continue
            if float(np.ptp(y)) < min_motion:
                raise LogFormatError(
                    f"{where}: the measured {AXES[i]} of drone {name} stays within {min_motion:g} m while its command "
                    f"moves {float(np.ptp(u)):.3g} m: the drone did not fly or its position was not measured"
                )
            axes.append(estimate_bands(rec.t, u, y, edges))
        out.append(DroneEstimate(drone=name, axes=(axes[0], axes[1], axes[2]), samples=int(rec.t.size),
                                 seconds=float(rec.t[-1] - rec.t[0]), lines=(int(rec.lines[0]), int(rec.lines[-1]))))
    return tuple(out)
