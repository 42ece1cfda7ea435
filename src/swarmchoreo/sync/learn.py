"""Learning each drone's command from its rehearsals: an iterative update of its response, band by band.

A drone commanded ``U_k = G_k D`` (``D`` the desired motion at frequency ``f``, ``G_k = 1 / H^_k``
the inverse of the response its command was compensated with) and measured ``Y_k = H U_k`` misses
by the relative error ``E_k = 1 - Y_k / D``. The update is iterative learning control in the
frequency domain, per drone, axis and band,

    U_{k+1} = U_k + gamma w L (D - Y_k),   L = 1 / H_log,

with ``H_log`` the drone's response identified from the rehearsal log (measured over commanded,
:func:`~swarmchoreo.sync.identify.identify_drones`), ``E_k`` measured on the same log (measured over
desired), ``gamma`` in (0, 1] the learning gain and ``w = |E_k|^2 / (|E_k|^2 + s^2)`` in [0, 1]
how far the error stands out of the estimates' relative standard error ``s`` (a Wiener weight: an
error well above the noise is learned whole, one within it hardly; a band whose estimate is too
noisy to count, weight 0 in :class:`~swarmchoreo.sync.identify.AxisEstimate`, not at all). In
terms of the response the command inverts, ``G_{k+1} = G_k + gamma w E_k / H_log``, and
the error becomes

    E_{k+1} = E_k (1 - gamma w H / H_log).

**Convergence condition:** the error of every band contracts when ``|1 - gamma w H / H_log| < 1``;
with ``gamma w = 1`` that is ``|eps / (1 + eps)| < 1`` for an identification error
``H_log = H (1 + eps)`` (any identification better than 50 % converges), and one rehearsal leaves
``E_k eps / (1 + eps)``. A band the log does not excite (``w = 0``) keeps its command; on a
perfectly tracked log (``Y_k = D``, so ``E_k = 0``) nothing changes.

At 0 Hz the airborne closed loop is ``Y = U + c``: a drone settles at a steady offset ``c`` from
its command (a heavy drone, a tired battery). The same law with ``L = 1`` learns it: the offset
``b_{k+1} = b_k + gamma e_k`` countered in the command, from the mean error ``e_k`` of the airborne
samples, leaves ``e_{k+1} = (1 - gamma) e_k``.

The new response is kept as a table: the update's ratio ``H^_{k+1} / H^_k`` at the estimated
frequencies is interpolated (linearly in log-gain and in phase, held beyond the ends) onto the
drone's table grid and the estimated frequencies, so transitions, whose spectrum lies between the
primitives' modes, are corrected too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import CompensationError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sync.identify import AxisEstimate, DroneEstimate
from swarmchoreo.sync.response import AXES, FrequencyResponse
from swarmchoreo.sync.response_set import ResponseSet

MERGE_HZ = 2e-3
"""An estimated frequency closer than this (Hz) to a table point updates that point instead of adding one."""
WELL_MEASURED = 0.5
"""The weight from which a band counts in a drone's worst figures (:meth:`DroneUpdate.worst`): a band
the log barely excites is learned from in proportion, but its error is too noisy to report as measured."""


@dataclass(frozen=True)
class BandUpdate:
    """One drone, axis and band of a learning step: at ``frequency_hz``, the relative error ``before``
    (``E_k = 1 - Y / D``, measured on the log against the desired motion) and the error the update
    law predicts ``after`` (``E_k (1 - gamma w)``, with the identification's ``rel_error`` as its
    noise), the learning ``weight`` ``w``, the estimates' ``rel_error`` and their ``reliability``
    (the smaller :attr:`~swarmchoreo.sync.identify.AxisEstimate.weight` of the two)."""

    axis: int
    frequency_hz: float
    before: complex
    after: complex
    weight: float
    rel_error: float
    reliability: float = 1.0

    @property
    def amplitude_error(self) -> tuple[float, float]:
        """``|1 - E| - 1`` before and after (fraction): the amplitude error against the desired motion."""
        return abs(1 - self.before) - 1, abs(1 - self.after) - 1

    @property
    def phase_error_deg(self) -> tuple[float, float]:
        """``arg(1 - E)`` before and after (degrees, negative = lag)."""
        return math.degrees(np.angle(1 - self.before)), math.degrees(np.angle(1 - self.after))


@dataclass(frozen=True)
class DroneUpdate:
    """The learning step of one drone: its ``bands``, the axes it left alone (``unexcited``) and its
    steady error (m, x y z: the airborne mean of measured - desired) ``steady_before`` (measured on the
    log) and ``steady_after`` (predicted: ``(1 - gamma)`` of it)."""

    drone: str
    bands: tuple[BandUpdate, ...]
    unexcited: tuple[str, ...]
    steady_before: tuple[float, float, float] = (0.0, 0.0, 0.0)
    steady_after: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def worst(self, *, band_hz: tuple[float, float] = (0.0, math.inf), after: bool = False) -> tuple[float, float]:
        """Largest |amplitude error| (fraction) and |phase error| (deg) over the well-measured bands
        (reliability >= :data:`WELL_MEASURED`) in ``band_hz``: before, or predicted ``after`` the step."""
        k = 1 if after else 0
        sel = [b for b in self.bands
               if b.reliability >= WELL_MEASURED and band_hz[0] <= b.frequency_hz <= band_hz[1]]
        if not sel:
            return 0.0, 0.0
        return (max(abs(b.amplitude_error[k]) for b in sel), max(abs(b.phase_error_deg[k]) for b in sel))


@dataclass(frozen=True)
class LearningStep:
    """The result of :func:`learn`: the new ``responses`` and one :class:`DroneUpdate` per drone."""

    responses: ResponseSet
    drones: tuple[DroneUpdate, ...]
    gain: float


def _updated_axis(
    current: FrequencyResponse, i: int, plant: AxisEstimate, tracking: AxisEstimate, gain: float
) -> tuple[FloatArray, FloatArray, FloatArray, list[BandUpdate]] | None:
    """The axis ``i`` table after the update (frequencies, gain, phase) and its band records."""
    fm = current.measured(axis=i)[0]
    if fm.size == 0:
        raise CompensationError(f"the current response has no measurements on axis {AXES[i]}")
    f_all = tracking.frequencies_hz
    reliability = np.minimum(plant.weight, tracking.weight)
    used = (reliability > 0) & (f_all >= fm[0]) & (f_all <= fm[-1])
    if not np.any(used):
        return None
    f_est = f_all[used]
    h_log = plant.response[used]
    err = 1.0 - tracking.response[used]  # E_k = 1 - Y / D
    rel = np.maximum(plant.rel_error, tracking.rel_error)[used]
    w = np.abs(err) ** 2 / (np.abs(err) ** 2 + rel**2)  # learn what stands out of the estimate's noise
    g_old, p_old = (np.asarray(v) for v in current.gain_phase(f_est, axis=i))
    h_old = g_old * np.exp(1j * p_old)
    g_inv = 1.0 / h_old
    g_new = g_inv + gain * w * err / h_log  # the update law (module docstring)
    ratio = g_inv / g_new  # H^_{k+1} / H^_k
    bands = [BandUpdate(axis=i, frequency_hz=float(f_est[k]), before=complex(err[k]),
                        after=complex(err[k] * (1.0 - gain * w[k])), weight=float(w[k]), rel_error=float(rel[k]),
                        reliability=float(reliability[used][k]))
             for k in range(f_est.size)]
    # the ratio between the estimated frequencies, held beyond them, on the table grid and the
    # estimated frequencies not already on it
    log_gain = np.log(np.abs(ratio))
    phase = np.unwrap(np.angle(ratio))
    new_points = np.array([f for f in f_est if np.min(np.abs(fm - f)) > MERGE_HZ])
    grid = np.sort(np.concatenate([fm, new_points]))
    g_cur, p_cur = (np.asarray(v) for v in current.gain_phase(grid, axis=i))
    new_gain = g_cur * np.exp(np.interp(grid, f_est, log_gain))
    new_phase = p_cur + np.interp(grid, f_est, phase)
    return grid, new_gain, new_phase, bands


def learn(
    responses: FrequencyResponse | ResponseSet,
    plant: Sequence[DroneEstimate],
    tracking: Sequence[DroneEstimate],
    *,
    gain: float = 1.0,
    source: str = "",
    steady: Mapping[str, ArrayLike] | None = None,
) -> LearningStep:
    """One learning step (module docstring) for every drone of ``plant`` (its response identified
    from the log: measured over commanded) and ``tracking`` (the same drones and bands: measured over
    desired): each drone's response (its own in ``responses``, else the fleet's) updated band by band
    with learning gain ``gain`` in (0, 1]; with ``steady`` (drone name -> its airborne mean error,
    measured - desired, m) its steady offset too. Returns the new set (the fleet response unchanged)
    and what changed per drone."""
    gamma = float(gain)
    if not (math.isfinite(gamma) and 0 < gamma <= 1):
        raise CompensationError(f"the learning gain must be in (0, 1], got {gain!r}")
    current = ResponseSet.of(responses)
    new: dict[str, FrequencyResponse] = {}
    offsets: dict[str, tuple[float, float, float]] = {}
    records = []
    if [e.drone for e in plant] != [e.drone for e in tracking]:
        raise CompensationError("the plant and tracking estimates must be of the same drones, in the same order")
    for est, track in zip(plant, tracking, strict=True):
        resp = current.for_drone(est.drone)
        tables: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        bands: list[BandUpdate] = []
        unexcited: list[str] = []
        for i in range(3):
            fm, gm, pm = resp.measured(axis=i)
            axis_est, axis_track = est.axes[i], track.axes[i]
            upd = (None if axis_est is None or axis_track is None or fm.size == 0
                   else _updated_axis(resp, i, axis_est, axis_track, gamma))
            if upd is None:
                if fm.size:
                    unexcited.append(AXES[i])
                tables.append((fm, gm, pm))
                continue
            grid, g, p, b = upd
            tables.append((grid, g, p))
            bands.extend(b)
        new[est.drone] = _table(tables, f"{source or 'learned'} ({est.drone})")
        err = np.zeros(3) if steady is None or est.drone not in steady else np.asarray(steady[est.drone], dtype=float)
        if err.shape != (3,) or not np.all(np.isfinite(err)):
            raise CompensationError(f"the steady error of drone {est.drone} must be 3 finite metres, got {err!r}")
        offsets[est.drone] = _vec(np.asarray(current.offset(est.drone)) + gamma * err)
        records.append(DroneUpdate(drone=est.drone, bands=tuple(bands), unexcited=tuple(unexcited),
                                   steady_before=_vec(err), steady_after=_vec((1.0 - gamma) * err)))
    out = current.with_drones(new, offsets=offsets, source=source or current.source)
    return LearningStep(responses=out, drones=tuple(records), gain=gamma)


def _vec(v: ArrayLike) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    return float(a[0]), float(a[1]), float(a[2])


def _table(axes: list[tuple[FloatArray, FloatArray, FloatArray]], source: str) -> FrequencyResponse:
    """A response from per-axis (frequencies, gain, phase) tables on their union grid (NaN elsewhere)."""
    grid = np.unique(np.concatenate([a[0] for a in axes]))
    gain: NDArray[np.float64] = np.full((3, grid.size), np.nan)
    phase: NDArray[np.float64] = np.full((3, grid.size), np.nan)
    for i, (f, g, p) in enumerate(axes):
        idx = np.searchsorted(grid, f)
        gain[i, idx] = g
        phase[i, idx] = p
    return FrequencyResponse(grid, gain, phase, source=source)
