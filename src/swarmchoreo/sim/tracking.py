"""Closed-loop tracking of a whole show: how well the simulated swarm shows the *desired* motion.

:func:`simulate_show` flies a planned :class:`~swarmchoreo.Choreography`'s command
(``choreo.command()``: exactly what the exports write; see :func:`~swarmchoreo.plan_show` for how
each sync mode builds it) on the closed-loop simulator (:func:`swarmchoreo.sim.simulate`) and
measures the actual motion against the choreography's desired motion. It plans and compensates
nothing: the choreography is the one source of both.

Measured (:class:`ShowSimulation`): the tracking error ``actual - desired`` per segment and per group
(``primitives``, ``primitives_settled`` = primitives after ``settle`` s, ``transitions`` = takeoff,
transitions and landing, ``show``), amplitude and phase errors per primitive, mode frequency and axis
(least-squares sin/cos fit over whole cycles after ``settle``, like
:func:`swarmchoreo.sync.fit_phasors`), and the minimum pairwise separation of the *simulated* drones
in ellipsoid units of the show's collision radii, sampled at the 100 Hz simulation rate (not a
continuous-time bound). :mod:`swarmchoreo.report.tracking` writes the report (JSON, Markdown, PNG).

Conventions: SI units (m, s), absolute show time, arrays (T, K, 3) for T samples of the K flown
drones (in the order of ``drones``), the tracking error is the Euclidean norm of ``actual -
desired``; RMS values are over all samples and drones of a group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.choreography import Choreography
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.files import atomic_file
from swarmchoreo.core.jsonio import jsonable as _jsonable
from swarmchoreo.core.limits import Ellipsoid
from swarmchoreo.core.neighbours import closest_pairs
from swarmchoreo.core.types import FloatArray, IntArray, SetpointPath, SyncMode, drone_name
from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.sim.simulate import SimResult, simulate
from swarmchoreo.sync import fit_phasors, write_flight_log

GROUPS = ("primitives", "primitives_settled", "transitions", "show")
"""Error groups of :attr:`ShowSimulation.rms`: primitive segments, primitives after the settle time,
takeoff + transitions + landing, the whole flight."""
AXES = "xyz"


# --------------------------------------------------------------------------------------------------
# Result objects
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SegmentError:
    """Tracking error over one segment: ``rms`` and ``max`` of ``||actual - desired||`` (m) over its
    samples and drones, ``rms_axes`` (x, y, z) per-axis RMS (m), ``samples`` the number of 100 Hz samples."""

    name: str
    kind: str
    start: float
    end: float
    rms: float
    max: float
    rms_axes: tuple[float, float, float]
    samples: int


@dataclass(frozen=True)
class Separation:
    """Minimum pairwise separation ``min ||E^-1 (p_i - p_j)||`` (ellipsoid units, >= 1 is separated)
    over the samples: ``value``, the drone ids ``drones = (i, j)``, the sample ``time`` (s),
    the ellipsoid ``radii`` (m) and the sampling ``rate_hz`` (a sampled figure, not a bound)."""

    value: float
    drones: tuple[int, int]
    time: float
    radii: tuple[float, float, float]
    rate_hz: float

    def to_dict(self, n_drones: int) -> dict[str, Any]:
        """JSON data; ``drones`` named as the exports name them in a fleet of ``n_drones``,
        ``drone_indices`` the 0-based ids."""
        return {"value": self.value, "drones": [drone_name(d, n_drones) for d in self.drones],
                "drone_indices": list(self.drones), "time": self.time, "radii": list(self.radii),
                "rate_hz": self.rate_hz, "units": "ellipsoid units (>= 1 separated), sampled"}


@dataclass(frozen=True)
class PhasorError:
    """Amplitude and phase error of the actual motion against the desired one, for one primitive,
    mode frequency and axis, over the ``drones`` (count) whose desired amplitude there is at least
    the threshold. ``amplitude_error = |P_actual / P_desired| - 1`` (fraction), ``phase_error_deg =
    arg(P_actual / P_desired)`` (degrees, negative = lag); ``*_mean`` are means of the signed values,
    ``*_max`` the largest absolute values; ``cycles`` is the number of fitted cycles."""

    primitive: str
    frequency_hz: float
    axis: str
    drones: int
    amplitude_error_mean: float
    amplitude_error_max: float
    phase_error_deg_mean: float
    phase_error_deg_max: float
    cycles: float


@dataclass(frozen=True, eq=False)
class ShowSimulation:
    """A show flown on the simulator for one sync mode (see the module docstring).

    ``t`` (T,) s at 100 Hz; ``desired``, ``commanded``, ``actual`` (T, K, 3) m for the K flown
    ``drones`` (ids into the show, (K,)); ``segments`` one :class:`SegmentError` per segment of the
    desired choreography; ``rms`` and ``max`` per group of :data:`GROUPS` (m); ``min_separation`` of the
    simulated drones (:class:`Separation`); ``phasors`` per primitive, frequency and axis
    (:class:`PhasorError`); ``sim`` the raw :class:`~swarmchoreo.sim.SimResult`; ``desired_choreography``
    (the choreography flown: its desired motion is what was measured against) and ``reference`` (what
    was commanded: ``desired_choreography.command()``); ``metadata`` (JSON-able).
    """

    name: str
    sync: SyncMode
    drones: IntArray
    t: FloatArray
    desired: FloatArray
    commanded: FloatArray
    actual: FloatArray
    segments: tuple[SegmentError, ...]
    rms: dict[str, float]
    max: dict[str, float]
    min_separation: Separation
    phasors: tuple[PhasorError, ...]
    sim: SimResult = field(repr=False)
    desired_choreography: Choreography = field(repr=False)
    reference: Any = field(repr=False)
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> FloatArray:
        """``actual - desired`` (T, K, 3), m."""
        return np.asarray(self.actual - self.desired)

    @property
    def error_norm(self) -> FloatArray:
        """``||actual - desired||`` (T, K), m."""
        return np.asarray(np.linalg.norm(self.actual - self.desired, axis=-1))

    def to_dict(self, *, samples: bool = False) -> dict[str, Any]:
        """A JSON-able summary (the arrays only with ``samples=True``: t, desired, commanded, actual);
        non-finite figures are written as ``None``."""
        out: dict[str, Any] = {
            "name": self.name,
            "sync": self.sync.value,
            "drones": [drone_name(d, self.desired_choreography.n_drones) for d in self.drones],
            "drone_indices": [int(d) for d in self.drones],
            "t_start": float(self.t[0]),
            "t_end": float(self.t[-1]),
            "samples": int(self.t.size),
            "rate_hz": _rate(self.t),
            "rms": dict(self.rms),
            "max": dict(self.max),
            "segments": [vars(s) | {"rms_axes": list(s.rms_axes)} for s in self.segments],
            "min_separation": self.min_separation.to_dict(self.desired_choreography.n_drones),
            "phasors": [vars(p) for p in self.phasors],
            "metadata": self.metadata,
        }
        if samples:
            out["t"] = self.t.tolist()
            out["desired"] = self.desired.tolist()
            out["commanded"] = self.commanded.tolist()
            out["actual"] = self.actual.tolist()
        return dict(_jsonable(out))

    def write_log(self, path: str | Path, *, noise: float = 0.0, seed: int = 0, overwrite: bool = False) -> Path:
        """Write this flight as a flight log (:mod:`swarmchoreo.sync.flightlog`): per drone, named as
        the exports name them, the command it was sent and its simulated position, plus white
        Gaussian measurement noise of standard deviation ``noise`` m per axis (e.g. 0.001, motion
        capture), drawn from ``seed``. Atomic; an existing ``path`` only with ``overwrite``."""
        sigma = float(noise)
        if not (math.isfinite(sigma) and sigma >= 0):
            raise SimulationError(f"the measurement noise must be >= 0 m, got {noise!r}")
        measured = self.actual
        if sigma > 0:
            measured = measured + np.random.default_rng(seed).normal(0.0, sigma, measured.shape)
        n = self.desired_choreography.n_drones
        comments = [f"swarmchoreo simulate: show {self.name!r}, sync {self.sync.value}, variation "
                    f"{self.metadata.get('variation')}, seed {self.metadata.get('seed')}, delay "
                    f"{self.metadata.get('delay')} s, measurement noise {sigma:g} m",
                    "t: show time (s); x_d, y_d, z_d: the position each drone was commanded (m); "
                    "x, y, z: its measured position (m)"]
        with atomic_file(path, overwrite=overwrite) as tmp:
            write_flight_log(tmp, self.t, [drone_name(d, n) for d in self.drones], self.commanded, measured,
                             comments=comments)
        return Path(path)

    def __repr__(self) -> str:
        return (f"ShowSimulation(name={self.name!r}, sync={self.sync.value!r}, drones={self.drones.size}, "
                f"rms_show={self.rms['show']:.4g} m, min_separation={self.min_separation.value:.3g})")


def _rate(t: FloatArray) -> float:
    return float(1.0 / np.median(np.diff(t))) if t.size > 1 else float("nan")


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------
class _Subset:
    """``reference`` restricted to drones ``idx``: evaluate(t, k) -> (T, K, 3)."""

    def __init__(self, reference: Any, idx: IntArray) -> None:
        self.reference = reference
        self.idx = idx

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        out = np.asarray(self.reference.evaluate(np.atleast_1d(np.asarray(t, dtype=float)), derivative))
        return np.asarray(out[:, self.idx])


def min_separation(
    positions: ArrayLike, radii: ArrayLike, *, t: ArrayLike | None = None, drones: ArrayLike | None = None
) -> Separation:
    """Minimum over samples and pairs of ``||E^-1 (p_i - p_j)||`` for ``positions`` (T, N, 3) m and
    ellipsoid ``radii`` (3,) m; ``t`` (T,) s (default sample index) and ``drones`` (N,) ids to report.

    Exact over the samples (:func:`swarmchoreo.core.neighbours.closest_pairs`).
    Needs N >= 2 (else :class:`SimulationError`).
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise SimulationError(f"positions must be (T, N, 3), got {pos.shape}")
    n_t, n = pos.shape[0], pos.shape[1]
    if n < 2 or n_t < 1:
        raise SimulationError(f"the minimum separation needs at least 2 drones and 1 sample, got {n} and {n_t}")
    r = Ellipsoid(radii)
    times = np.arange(n_t, dtype=float) if t is None else np.asarray(t, dtype=float)
    ids = np.arange(n) if drones is None else np.asarray(drones, dtype=np.intp)
    dist, pairs = closest_pairs(pos / np.asarray(r.radii))
    bk = int(np.argmin(dist))
    best, bi, bj = float(dist[bk]), int(pairs[bk, 0]), int(pairs[bk, 1])
    return Separation(value=best, drones=(int(ids[bi]), int(ids[bj])), time=float(times[bk]), radii=r.radii,
                      rate_hz=_rate(times) if t is not None else float("nan"))


def simulate_show(
    choreo: Choreography,
    *,
    drones: ArrayLike | None = None,
    variation: float = 0.0,
    seed: int = 0,
    delay: float = 0.02,
    setpoints: Literal["position", "full"] | None = None,
    settle: float = 1.0,
    min_amplitude: float = 0.02,
    drone: str = "cf2x_L250",
    response_source: str | None = None,
) -> ShowSimulation:
    """Fly ``choreo``'s command on the simulator and measure the actual motion against its desired one.

    ``choreo``: a planned :class:`~swarmchoreo.Choreography` (from :func:`~swarmchoreo.plan_show`);
    what is flown is exactly ``choreo.command()`` (what the exports write), what is measured against
    is ``choreo.evaluate`` (the desired motion). Nothing is planned or compensated here.
    ``drones``: ids of the drones to fly (default all; per-drone parameter draws follow this order,
    see :func:`~swarmchoreo.sim.simulate`). ``variation``, ``seed``, ``delay`` (s), ``setpoints``
    (default ``choreo.setpoints``: the path the command was compensated for and its exports are flown
    by), ``drone``: passed to :func:`~swarmchoreo.sim.simulate`. ``settle`` (s): skipped at the start of
    each primitive for the ``primitives_settled`` group and the phasor fits; ``min_amplitude`` (m):
    smallest desired mode amplitude fitted. ``response_source`` names the frequency response the
    command was compensated with (metadata only).

    Raises :class:`~swarmchoreo.core.errors.SimulationError` for bad arguments.
    """
    if not isinstance(choreo, Choreography):
        raise SimulationError(f"simulate_show needs a planned Choreography, got {type(choreo).__name__}")
    settle = float(settle)
    if not math.isfinite(settle) or settle < 0:
        raise SimulationError(f"settle must be >= 0 s, got {settle}")
    n = choreo.n_drones
    if drones is None:
        idx = np.arange(n, dtype=np.intp)
    else:
        idx = np.asarray(drones, dtype=np.intp).reshape(-1)
        if idx.size < 1 or np.any((idx < 0) | (idx >= n)) or np.unique(idx).size != idx.size:
            raise SimulationError(f"drones must be distinct ids in 0..{n - 1}, got {np.asarray(drones).tolist()}")
    if setpoints is None:
        setpoints = "full" if choreo.setpoints is SetpointPath.FULL else "position"
    command = choreo.command()
    flown = command if idx.size == n and np.array_equal(idx, np.arange(n)) else _Subset(command, idx)
    result = simulate(flown, t_start=choreo.start, t_end=choreo.end, drone=drone, setpoints=setpoints, delay=delay,
                      variation=variation, seed=seed)
    t = result.t
    want = choreo.evaluate(t)[:, idx]
    lim = choreo.command_limits
    sync = choreo.sync
    metadata: dict[str, Any] = {
        "drone": drone, "setpoints": setpoints, "delay": float(delay),
        "delay_effective": result.metadata.get("delay_effective"), "variation": float(variation), "seed": int(seed),
        "settle": settle, "min_amplitude": float(min_amplitude),
        "command_limits": {"box_min": list(lim.box_min), "box_max": list(lim.box_max),
                           "max_velocity": lim.max_velocity, "max_acceleration": lim.max_acceleration,
                           "max_tilt_deg": lim.max_tilt_deg},
        "response": response_source,
        "parameter_scale": result.metadata.get("parameter_scale"),
        "separation_sampling": "simulated positions at the 100 Hz simulation rate (sampled, not a bound)",
    }
    if sync is SyncMode.FULL:
        metadata["bandwidth_hz"] = float(choreo.reference.bandwidth_hz)
        metadata["max_correction"] = float(np.max(choreo.reference.max_correction))
    return _measure(choreo, idx, sync, t, want, result.reference, result.positions, result, command, settle,
                    float(min_amplitude), metadata)


def _measure(des: Choreography, idx: IntArray, sync: SyncMode, t: FloatArray, desired: FloatArray,
             commanded: FloatArray, actual: FloatArray, result: SimResult, reference: Any, settle: float,
             min_amplitude: float, metadata: dict[str, Any]) -> ShowSimulation:
    err = actual - desired
    norm = np.linalg.norm(err, axis=-1)  # (T, K)
    seg_idx = des.segment_index(t)
    masks: dict[str, NDArray[np.bool_]] = {g: np.zeros(t.size, dtype=bool) for g in GROUPS}
    masks["show"][:] = True
    segments = []
    for k, seg in enumerate(des.segments):
        m = seg_idx == k
        if seg.kind == "primitive":
            masks["primitives"] |= m
            masks["primitives_settled"] |= m & (t >= seg.start + settle - 1e-9)
        else:
            masks["transitions"] |= m
        if not np.any(m):
            continue
        e = err[m]
        segments.append(SegmentError(
            name=seg.name, kind=seg.kind, start=seg.start, end=seg.end, rms=float(np.sqrt(np.mean(norm[m] ** 2))),
            max=float(norm[m].max()),
            rms_axes=tuple(float(v) for v in np.sqrt(np.mean(e**2, axis=(0, 1)))),  # type: ignore[arg-type]
            samples=int(m.sum()),
        ))
    rms = {g: float(np.sqrt(np.mean(norm[m] ** 2))) if np.any(m) else float("nan") for g, m in masks.items()}
    mx = {g: float(norm[m].max()) if np.any(m) else float("nan") for g, m in masks.items()}
    if idx.size >= 2:
        sep = min_separation(actual, des.collision.radii, t=t, drones=idx)
    else:
        sep = Separation(value=float("inf"), drones=(int(idx[0]), int(idx[0])), time=float(t[0]),
                         radii=des.collision.radii, rate_hz=_rate(t))
    if idx.size >= 2:
        # the same sampled figure for the desired motion itself, for comparison
        metadata["desired_min_separation"] = min_separation(desired, des.collision.radii, t=t, drones=idx).to_dict(
            des.n_drones)
    phasors = _phasor_errors(des, idx, t, desired, actual, settle, min_amplitude)
    return ShowSimulation(
        name=des.name, sync=sync, drones=idx, t=t, desired=desired, commanded=commanded, actual=actual,
        segments=tuple(segments), rms=rms, max=mx, min_separation=sep, phasors=tuple(phasors), sim=result,
        desired_choreography=des, reference=reference, metadata=metadata,
    )


def _phasor_errors(des: Choreography, idx: IntArray, t: FloatArray, desired: FloatArray, actual: FloatArray,
                   settle: float, min_amplitude: float) -> list[PhasorError]:
    """Per primitive, distinct mode frequency and axis: fit sin/cos regressors of all the primitive's
    frequencies over whole cycles of its lowest one after ``settle`` (or all that is left when less
    than one cycle fits) to desired and actual positions and compare the complex amplitudes."""
    out: list[PhasorError] = []
    for seg in des.segments:
        mp = seg.trajectory
        if seg.kind != "primitive" or not isinstance(mp, MotionPrimitive) or mp.n_modes == 0:
            continue
        f_all = np.abs(np.asarray(mp.frequencies, dtype=float)) / (2 * math.pi)
        freqs = np.unique(np.round(f_all[f_all > 0], 12))
        if freqs.size == 0:
            continue
        t0 = seg.start + settle
        span = seg.end - t0
        cycles = math.floor(span * freqs[0] + 1e-9)
        t1 = t0 + cycles / freqs[0] if cycles >= 1 else seg.end
        mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        if mask.sum() < 4 * freqs.size + 2:
            continue
        k = idx.size
        y = np.concatenate([desired[mask].reshape(-1, 3 * k), actual[mask].reshape(-1, 3 * k)], axis=1)
        p, _ = fit_phasors(t[mask], y, freqs)  # (F, 2 * 3K)
        pd = p[:, : 3 * k].reshape(freqs.size, k, 3)
        pa = p[:, 3 * k:].reshape(freqs.size, k, 3)
        for m, f in enumerate(freqs):
            for i in range(3):
                ok = np.abs(pd[m, :, i]) >= min_amplitude
                if not np.any(ok):
                    continue
                ratio = pa[m, ok, i] / pd[m, ok, i]
                amp = np.abs(ratio) - 1.0
                ph = np.degrees(np.angle(ratio))
                out.append(PhasorError(
                    primitive=seg.name, frequency_hz=float(f), axis=AXES[i], drones=int(ok.sum()),
                    amplitude_error_mean=float(amp.mean()), amplitude_error_max=float(np.abs(amp).max()),
                    phase_error_deg_mean=float(ph.mean()), phase_error_deg_max=float(np.abs(ph).max()),
                    cycles=float((t1 - t0) * freqs[0]),
                ))
    return out


__all__ = [
    "GROUPS",
    "PhasorError",
    "SegmentError",
    "Separation",
    "ShowSimulation",
    "min_separation",
    "simulate_show",
]
