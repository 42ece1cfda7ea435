"""Closed-loop tracking of a whole show: how well the simulated swarm shows the *desired* motion.

:func:`simulate_show` plans the desired choreography (the motion the audience should see, sync
``none``), builds the reference commanded for a synchronization mode, flies it on the closed-loop
simulator (:func:`swarmchoreo.sim.simulate`) and measures the actual motion against the desired one:

* ``"none"``: the desired choreography is commanded as it is;
* ``"primitives"`` (paper eq. 7): every primitive is replaced by its compensated version
  (:func:`swarmchoreo.sync.compensate`) and the takeoff, transitions and landing are re-planned
  between the compensated primitives with the *same assignments* as the desired choreography
  (:func:`compensated_choreography`), so drone ``n`` plays the same part in both and the comparison
  is drone by drone (``plan_show`` with sync ``primitives`` chooses its own assignments, which may
  differ from the desired show's);
* ``"full"``: the band-limited inversion of the whole desired show, transitions included
  (:func:`swarmchoreo.sync.compensate_reference` with ``pad_mode="hold"``).

Measured (:class:`ShowSimulation`): the tracking error ``actual - desired`` per segment and per group
(``primitives``, ``primitives_settled`` = primitives after ``settle`` s, ``transitions`` = takeoff,
transitions and landing, ``show``), amplitude and phase errors per primitive, mode frequency and axis
(least-squares sin/cos fit over whole cycles after ``settle``, like
:func:`swarmchoreo.sync.fit_phasors`), and the minimum pairwise separation of the *simulated* drones
in ellipsoid units of the show's collision radii, sampled at the 100 Hz simulation rate (not a
continuous-time bound). :func:`write_tracking_report` writes JSON, Markdown tables and PNG figures.

Conventions: SI units (m, s), absolute show time, arrays (T, K, 3) for T samples of the K flown
drones (in the order of ``drones``), the tracking error is the Euclidean norm of ``actual -
desired``; RMS values are over all samples and drones of a group.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import CompensationError, PlanningError, SimulationError
from swarmchoreo.core.jsonio import jsonable as _jsonable
from swarmchoreo.core.limits import Ellipsoid, Limits

if TYPE_CHECKING:
    from swarmchoreo.choreography import Choreography
    from swarmchoreo.show import Show
    from swarmchoreo.sim.simulate import SimResult
    from swarmchoreo.sync import FrequencyResponse

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

SYNC_MODES = ("none", "primitives", "full")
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

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "drones": list(self.drones), "time": self.time, "radii": list(self.radii),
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
    and ``reference`` (what was commanded, an object with ``evaluate``); ``metadata`` (JSON-able).
    """

    name: str
    sync: str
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
        """A JSON-able summary (the arrays only with ``samples=True``: t, desired, commanded, actual)."""
        out: dict[str, Any] = {
            "name": self.name,
            "sync": self.sync,
            "drones": [int(d) for d in self.drones],
            "t_start": float(self.t[0]),
            "t_end": float(self.t[-1]),
            "samples": int(self.t.size),
            "rate_hz": _rate(self.t),
            "rms": dict(self.rms),
            "max": dict(self.max),
            "segments": [vars(s) | {"rms_axes": list(s.rms_axes)} for s in self.segments],
            "min_separation": self.min_separation.to_dict(),
            "phasors": [vars(p) for p in self.phasors],
            "metadata": _jsonable(self.metadata),
        }
        if samples:
            out["t"] = self.t.tolist()
            out["desired"] = self.desired.tolist()
            out["commanded"] = self.commanded.tolist()
            out["actual"] = self.actual.tolist()
        return out

    def __repr__(self) -> str:
        return (f"ShowSimulation(name={self.name!r}, sync={self.sync!r}, drones={self.drones.size}, "
                f"rms_show={self.rms['show']:.4g} m, min_separation={self.min_separation.value:.3g})")


def _rate(t: FloatArray) -> float:
    return float(1.0 / np.median(np.diff(t))) if t.size > 1 else float("nan")


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------
def relaxed_limits(
    limits: Limits, *, max_velocity: float = 4.0, max_acceleration: float = 15.0, margin: float = 0.0
) -> Limits:
    """A copy of ``limits`` with the drone's physical limits instead of the show's: ``max_velocity``
    m/s, ``max_acceleration`` m/s^2 (never below the show's), no tilt or thrust limit, and the box
    grown by ``margin`` m on every side (default the same box). For checking compensated references,
    which are commands, not motions."""
    pad = float(margin)
    return Limits(np.asarray(limits.box_min) - pad, np.asarray(limits.box_max) + pad,
                  max(max_velocity, limits.max_velocity), max(max_acceleration, limits.max_acceleration), None,
                  limits.mass, None)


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

    Exact over the samples: a brute-force pairwise minimum per block of samples for up to 64 drones,
    a k-d tree nearest-neighbour query per sample beyond. Needs N >= 2 (else :class:`SimulationError`).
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
    q = pos / np.asarray(r.radii)
    best, bk, bi, bj = math.inf, 0, 0, 1
    if n <= 64:
        iu, ju = np.triu_indices(n, 1)
        block = max(1, 200_000 // iu.size)
        for k0 in range(0, n_t, block):
            d = np.linalg.norm(q[k0:k0 + block, iu] - q[k0:k0 + block, ju], axis=-1)  # (B, P)
            kb, pb = (int(v) for v in np.unravel_index(int(np.argmin(d)), d.shape))
            if d[kb, pb] < best:
                best, bk, bi, bj = float(d[kb, pb]), k0 + kb, int(iu[pb]), int(ju[pb])
    else:
        from scipy.spatial import cKDTree

        for ks in range(n_t):
            dist, nn = cKDTree(q[ks]).query(q[ks], k=2)
            i = int(np.argmin(dist[:, 1]))
            if dist[i, 1] < best:
                best, bk, bi, bj = float(dist[i, 1]), ks, min(i, int(nn[i, 1])), max(i, int(nn[i, 1]))
    return Separation(value=best, drones=(int(ids[bi]), int(ids[bj])), time=float(times[bk]), radii=r.radii,
                      rate_hz=_rate(times) if t is not None else float("nan"))


def compensated_choreography(
    desired: Choreography,
    response: FrequencyResponse,
    *,
    limits: Limits | None = None,
    check: bool = True,
    seed: int = 0,
    **planner_options: Any,
) -> Choreography:
    """The paper's sync mode ``primitives`` for a planned (sync ``none``) choreography ``desired``.

    (A sync-``full`` choreography is accepted too: its segments are the designed motion.) Every
    primitive segment is compensated (:func:`~swarmchoreo.sync.compensate`, checked feasible
    against ``limits`` when ``check``); takeoff, transitions and landing are re-planned between the
    compensated primitives (and the home positions) with :func:`~swarmchoreo.planning.plan_transition`
    under ``limits`` (default ``desired.limits``) and *the desired choreography's assignments*, so the
    drone identities (segment ``order`` arrays) are those of ``desired``. ``seed`` + segment index
    seeds each plan (as :func:`~swarmchoreo.plan_show` does); ``planner_options`` go to the planner.
    Returns a :class:`~swarmchoreo.Choreography` with ``sync="primitives"``; a failed plan is kept
    (its ``plan.success`` is false, so is the choreography's ``success``).
    """
    from swarmchoreo.choreography import Choreography, Segment, static_primitive
    from swarmchoreo.planning import plan_transition
    from swarmchoreo.primitives.motion import MotionPrimitive
    from swarmchoreo.sync import compensate

    if desired.sync == "primitives":
        raise CompensationError(
            "compensated_choreography needs the desired choreography (sync 'none' or 'full', whose segments are the "
            "designed motion); this one has sync 'primitives': its primitives are already compensated"
        )
    lim = desired.limits if limits is None else limits
    segs = desired.segments
    comp: dict[int, MotionPrimitive] = {}
    for k, seg in enumerate(segs):
        if seg.kind == "primitive":
            if not isinstance(seg.trajectory, MotionPrimitive):
                raise CompensationError(f"primitive segment {seg.name!r} is not a MotionPrimitive")
            comp[k] = compensate(seg.trajectory, response, limits=lim if check else None)
    out: list[Any] = []
    for k, seg in enumerate(segs):
        if seg.kind == "primitive":
            out.append(Segment(seg.name, "primitive", seg.start, seg.end, comp[k], seg.order.copy()))
            continue
        if seg.plan is None:
            raise PlanningError(f"segment {seg.name!r} ({seg.kind}) has no transition plan to re-plan")
        assignment = np.asarray(seg.plan.assignment, dtype=np.intp)
        if seg.kind == "takeoff":
            # own order = home-slot order; the home positions are where the takeoff starts
            home = np.asarray(seg.trajectory.evaluate(np.array([seg.start]), 0))[0]
            mp1: MotionPrimitive = static_primitive(home, start=seg.start - 1.0, end=seg.start, name="home")
        else:
            prev = k - 1
            if prev < 0 or segs[prev].kind != "primitive":
                raise PlanningError(f"segment {seg.name!r} does not follow a primitive")
            mp1 = comp[prev]
        if seg.kind == "landing":
            ends = np.asarray(seg.trajectory.evaluate(np.array([seg.end]), 0))[0]  # in mp1's order
            ground = np.empty_like(ends)
            ground[assignment] = ends
            mp2: MotionPrimitive = static_primitive(ground, start=seg.end, end=seg.end + 1.0, name="home")
        else:
            nxt = k + 1
            if nxt >= len(segs) or segs[nxt].kind != "primitive":
                raise PlanningError(f"segment {seg.name!r} does not lead to a primitive")
            mp2 = comp[nxt]
        plan = plan_transition(mp1, mp2, start=seg.start, end=seg.end, limits=lim, collision=desired.collision,
                               assignment=assignment, seed=seed + k, **planner_options)
        out.append(Segment(seg.name, seg.kind, seg.start, seg.end, plan.trajectory, seg.order.copy(), plan))
    return Choreography(out, limits=lim, collision=desired.collision, name=desired.name, home=desired.home,
                        sync="primitives")


# --------------------------------------------------------------------------------------------------
# Simulation of a show
# --------------------------------------------------------------------------------------------------
def simulate_show(
    show_or_choreo: Show | Choreography,
    *,
    sync: Literal["none", "primitives", "full"] = "none",
    response: FrequencyResponse | None = None,
    drones: ArrayLike | None = None,
    variation: float = 0.0,
    seed: int = 0,
    delay: float = 0.02,
    setpoints: Literal["position", "full"] = "position",
    limits: Limits | None = None,
    check: bool = True,
    settle: float = 1.0,
    min_amplitude: float = 0.02,
    drone: str = "cf2x_L250",
    desired: Choreography | None = None,
    executor: Any = None,
) -> ShowSimulation:
    """Fly a show for one sync mode and measure the actual motion against the desired one.

    ``show_or_choreo``: a :class:`~swarmchoreo.show.Show` (the desired choreography is
    ``plan_show`` of it with sync ``none``, or ``desired`` when given, e.g. to reuse one plan for
    several modes) or an already planned sync-``none`` :class:`~swarmchoreo.Choreography` (the
    desired motion itself). ``sync``: ``"none"``, ``"primitives"`` or ``"full"`` (module docstring).
    ``response``: the :class:`~swarmchoreo.sync.FrequencyResponse` to compensate with (default the
    built-in :func:`~swarmchoreo.sync.default_response` of ``drone``). ``drones``: ids of the drones
    to fly (default all; per-drone parameter draws follow this order, see
    :func:`~swarmchoreo.sim.simulate`). ``variation``, ``seed``, ``delay`` (s), ``setpoints``,
    ``drone``: passed to :func:`~swarmchoreo.sim.simulate`. ``limits``: the limits the compensated
    references are checked against and the re-planned transitions obey (default the show's);
    ``check=False`` skips the feasibility check of compensated primitives / references (they are
    commands: with position setpoints the drone never flies them itself), transitions still obey
    ``limits``. ``settle`` (s): skipped at the start of each primitive for the ``primitives_settled``
    group and the phasor fits; ``min_amplitude`` (m): smallest desired mode amplitude fitted.
    ``executor``: for ``plan_show``.

    Raises :class:`~swarmchoreo.core.errors.CompensationError` when a compensated reference is infeasible
    (with ``check``), :class:`~swarmchoreo.core.errors.SimulationError` for bad arguments.
    """
    from swarmchoreo.choreography import Choreography, plan_show
    from swarmchoreo.sim.simulate import simulate

    if sync not in SYNC_MODES:
        raise SimulationError(f"unknown sync mode {sync!r}; use one of {', '.join(SYNC_MODES)}")
    settle = float(settle)
    if not math.isfinite(settle) or settle < 0:
        raise SimulationError(f"settle must be >= 0 s, got {settle}")
    if isinstance(show_or_choreo, Choreography):
        des = show_or_choreo
        if des.sync == "primitives":
            raise SimulationError(
                f"the choreography has sync {des.sync!r}: its primitives are already compensated; pass the desired "
                "(sync 'none') choreography, e.g. plan_show of the show with sync none"
            )
    elif desired is not None:
        des = desired
    else:
        import dataclasses

        show = show_or_choreo
        if not hasattr(show, "sync_mode"):
            raise SimulationError(f"simulate_show needs a Show or a Choreography, got {type(show).__name__}")
        des = plan_show(dataclasses.replace(show, sync_mode="none"), executor=executor)
    n = des.n_drones
    if drones is None:
        idx = np.arange(n, dtype=np.intp)
    else:
        idx = np.asarray(drones, dtype=np.intp).reshape(-1)
        if idx.size < 1 or np.any((idx < 0) | (idx >= n)) or np.unique(idx).size != idx.size:
            raise SimulationError(f"drones must be distinct ids in 0..{n - 1}, got {np.asarray(drones).tolist()}")
    resp = response
    if sync != "none" and resp is None:
        from swarmchoreo.sync import default_response

        resp = default_response(drone)
    lim = des.limits if limits is None else limits
    desired_sub = _Subset(des, idx)
    reference: Any
    if sync == "none":
        reference = desired_sub
    elif sync == "primitives":
        assert resp is not None
        reference = _Subset(compensated_choreography(des, resp, limits=lim, check=check), idx)
    else:
        from swarmchoreo.sync import compensate_reference

        assert resp is not None
        reference = compensate_reference(desired_sub, resp, t_start=des.start, t_end=des.end, pad_mode="hold",
                                         limits=lim if check else None)
    result = simulate(reference, t_start=des.start, t_end=des.end, drone=drone, setpoints=setpoints, delay=delay,
                      variation=variation, seed=seed)
    t = result.t
    want = desired_sub.evaluate(t)
    metadata: dict[str, Any] = {
        "drone": drone, "setpoints": setpoints, "delay": float(delay),
        "delay_effective": result.metadata.get("delay_effective"), "variation": float(variation), "seed": int(seed),
        "settle": settle, "min_amplitude": float(min_amplitude), "checked": bool(check),
        "limits": {"box_min": list(lim.box_min), "box_max": list(lim.box_max), "max_velocity": lim.max_velocity,
                   "max_acceleration": lim.max_acceleration, "max_tilt_deg": lim.max_tilt_deg},
        "response": None if resp is None else resp.source,
        "parameter_scale": result.metadata.get("parameter_scale"),
        "separation_sampling": "simulated positions at the 100 Hz simulation rate (sampled, not a bound)",
    }
    if sync == "full":
        metadata["bandwidth_hz"] = float(reference.bandwidth_hz)
        metadata["max_correction"] = float(np.max(reference.max_correction))
    return _measure(des, idx, sync, t, want, result.reference, result.positions, result, reference, settle,
                    float(min_amplitude), metadata)


def _measure(des: Choreography, idx: IntArray, sync: str, t: FloatArray, desired: FloatArray, commanded: FloatArray,
             actual: FloatArray, result: SimResult, reference: Any, settle: float, min_amplitude: float,
             metadata: dict[str, Any]) -> ShowSimulation:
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
        metadata["desired_min_separation"] = min_separation(desired, des.collision.radii, t=t, drones=idx).to_dict()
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
    from swarmchoreo.primitives.motion import MotionPrimitive
    from swarmchoreo.sync import fit_phasors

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


# --------------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------------
def _fmt(v: float, digits: int = 4) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"


def tracking_markdown(sims: Sequence[ShowSimulation]) -> str:
    """Markdown tables for one or more :class:`ShowSimulation` of the same show (e.g. one per mode)."""
    lines = [f"# Tracking: {sims[0].name}", ""]
    s0 = sims[0]
    md = s0.metadata
    lines += [
        f"Drones flown: {s0.drones.size}; setpoints {md.get('setpoints')}; delay {md.get('delay')} s; parameter "
        f"variation +/-{100 * float(md.get('variation', 0)):g} % (seed {md.get('seed')}); response: "
        f"{md.get('response')}. Error = ||actual - desired|| (m), desired = the sync-none show. Separation: "
        "simulated positions sampled at 100 Hz, ellipsoid units (desired motion, same sampling: "
        f"{_fmt(float(md.get('desired_min_separation', {}).get('value', float('nan'))), 3)}).", "",
        "## RMS tracking error (m)", "",
        "| sync | primitives | primitives (settled) | transitions | whole show | max (show) | min separation |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in sims:
        sep = s.min_separation
        lines.append(
            f"| {s.sync} | {_fmt(s.rms['primitives'])} | {_fmt(s.rms['primitives_settled'])} | "
            f"{_fmt(s.rms['transitions'])} | {_fmt(s.rms['show'])} | {_fmt(s.max['show'])} | "
            f"{_fmt(sep.value, 3)} (drones {sep.drones[0]}-{sep.drones[1]} at {sep.time:.2f} s) |"
        )
    base = next((s for s in sims if s.sync == "none"), None)
    if base is not None and len(sims) > 1:
        lines += ["", "Reduction against sync none (ratio of RMS):", "",
                  "| sync | primitives | primitives (settled) | transitions | whole show |",
                  "| --- | --- | --- | --- | --- |"]
        for s in sims:
            if s is base:
                continue
            cells = [_fmt(base.rms[g] / s.rms[g], 3) if s.rms[g] > 0 else "n/a" for g in GROUPS]
            lines.append(f"| {s.sync} | " + " | ".join(cells) + " |")
    lines += ["", "## RMS per segment (m)", "", "| segment | kind | " + " | ".join(s.sync for s in sims) + " |",
              "| --- | --- | " + " | ".join("---" for _ in sims) + " |"]
    for k, seg in enumerate(s0.segments):
        lines.append(f"| {seg.name} | {seg.kind} | " + " | ".join(_fmt(s.segments[k].rms) for s in sims) + " |")
    lines += ["", "## Amplitude / phase error per primitive, frequency and axis", "",
              "Signed mean over drones (max |.| in brackets); amplitude error in %, phase error in degrees.", "",
              "| primitive | f (Hz) | axis | drones | " + " | ".join(f"{s.sync} amp | {s.sync} phase" for s in sims)
              + " |", "| --- | --- | --- | --- | " + " | ".join("--- | ---" for _ in sims) + " |"]
    for k, p in enumerate(s0.phasors):
        cells = []
        for s in sims:
            q = s.phasors[k] if k < len(s.phasors) else None
            if q is None:
                cells.append("n/a | n/a")
            else:
                cells.append(f"{100 * q.amplitude_error_mean:+.1f} ({100 * q.amplitude_error_max:.1f}) | "
                             f"{q.phase_error_deg_mean:+.1f} ({q.phase_error_deg_max:.1f})")
        lines.append(f"| {p.primitive} | {p.frequency_hz:.3g} | {p.axis} | {p.drones} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _png(fig: Any) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _pick_primitive(sim: ShowSimulation, primitive: str | None) -> Any:
    segs = [s for s in sim.desired_choreography.segments if s.kind == "primitive"]
    if not segs:
        raise SimulationError("the show has no primitive to plot")
    if primitive is not None:
        for s in segs:
            if s.name == primitive:
                return s
        raise SimulationError(f"no primitive named {primitive!r}; primitives: {', '.join(s.name for s in segs)}")
    return segs[0]


def figure_primitive(sim: ShowSimulation, *, baseline: ShowSimulation | None = None, primitive: str | None = None,
                     axis: str | int | None = None, n_drones: int = 3) -> Any:
    """Matplotlib Figure like the paper's Fig. 7 over one primitive and axis for a few drones:
    desired (yellow), commanded reference (green), actual with ``sim``'s sync (blue) and, with
    ``baseline`` (a sync-none run of the same drones and times; ignored otherwise), the actual motion
    without compensation (red)."""
    from matplotlib.figure import Figure

    seg = _pick_primitive(sim, primitive)
    m = (sim.t >= seg.start) & (sim.t <= seg.end)
    amp = np.ptp(sim.desired[m], axis=0)  # (K, 3)
    if axis is None:
        i = int(np.argmax(amp.max(axis=0)))
    else:
        i = AXES.index(axis) if isinstance(axis, str) else int(axis)
    order = np.argsort(-amp[:, i], kind="stable")[: max(1, n_drones)]
    same_flight = (baseline is not None and baseline.t.shape == sim.t.shape
                   and np.array_equal(baseline.drones, sim.drones))
    fig = Figure(figsize=(8, 2.2 * order.size + 0.6), layout="constrained")
    axs = fig.subplots(order.size, 1, sharex=True, squeeze=False)[:, 0]
    for ax, k in zip(axs, order, strict=True):
        tt = sim.t[m]
        ax.plot(tt, sim.desired[m, k, i], color="#e6b800", lw=2.2, label="desired")
        if sim.sync != "none":
            ax.plot(tt, sim.commanded[m, k, i], color="#2ca02c", lw=1.2, label="compensated reference")
        if same_flight:
            assert baseline is not None
            ax.plot(baseline.t[m], baseline.actual[m, k, i], color="#d62728", lw=1.2, label="actual, no sync")
        ax.plot(tt, sim.actual[m, k, i], color="#1f77b4", lw=1.4, label=f"actual, sync {sim.sync}")
        ax.set_ylabel(f"drone {int(sim.drones[k])}: {AXES[i]} (m)")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=8, ncol=2)
    axs[-1].set_xlabel("show time (s)")
    fig.suptitle(f"{sim.name}: primitive {seg.name!r}, axis {AXES[i]} (sync {sim.sync})")
    return fig


def figure_error(sims: Sequence[ShowSimulation]) -> Any:
    """Matplotlib Figure: RMS over drones of ``||actual - desired||`` against time for each run, with
    the segments shaded (primitives light, transitions white)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax = fig.subplots()
    for seg in sims[0].desired_choreography.segments:
        if seg.kind == "primitive":
            ax.axvspan(seg.start, seg.end, color="#dddddd", alpha=0.6, lw=0)
            ax.text(0.5 * (seg.start + seg.end), 1.0, seg.name, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=7)
    for s in sims:
        ax.plot(s.t, np.sqrt(np.mean(s.error_norm**2, axis=1)), lw=1.2,
                label=f"sync {s.sync} (show RMS {s.rms['show']:.3g} m)")
    ax.set_xlabel("show time (s)")
    ax.set_ylabel("RMS over drones of ||actual - desired|| (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def write_tracking_report(
    sim: ShowSimulation | Sequence[ShowSimulation],
    out_dir: str | Path,
    *,
    baseline: ShowSimulation | None = None,
    primitive: str | None = None,
    axis: str | int | None = None,
    n_drones: int = 3,
    overwrite: bool = False,
) -> list[Path]:
    """Write ``tracking.json``, ``tracking.md``, ``tracking_primitive.png`` (Fig. 7 style, for the
    compensated run if any: desired, commanded, actual, and the sync-none actual when available) and
    ``tracking_error.png`` (error over time with segment bands) into ``out_dir`` (created if missing).
    ``sim`` is one run or several of the same show (e.g. none / primitives / full). Files are written
    atomically; existing ones are replaced only with ``overwrite``. Returns the paths."""
    from swarmchoreo.core.files import write_bytes_atomic, write_text_atomic

    sims = [sim] if isinstance(sim, ShowSimulation) else list(sim)
    if not sims:
        raise SimulationError("write_tracking_report needs at least one ShowSimulation")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    import json

    base = baseline if baseline is not None else next((s for s in sims if s.sync == "none"), None)
    shown = next((s for s in reversed(sims) if s.sync != "none"), sims[-1])
    doc = {"runs": [s.to_dict() for s in sims]}
    paths = [
        write_text_atomic(out / "tracking.json", json.dumps(_jsonable(doc), indent=2, allow_nan=False) + "\n",
                          overwrite=overwrite),
        write_text_atomic(out / "tracking.md", tracking_markdown(sims), overwrite=overwrite),
        write_bytes_atomic(out / "tracking_primitive.png",
                           _png(figure_primitive(shown, baseline=base if base is not shown else None,
                                                 primitive=primitive, axis=axis, n_drones=n_drones)),
                           overwrite=overwrite),
        write_bytes_atomic(out / "tracking_error.png", _png(figure_error(sims)), overwrite=overwrite),
    ]
    return [Path(p) for p in paths]


__all__ = [
    "GROUPS",
    "SYNC_MODES",
    "PhasorError",
    "SegmentError",
    "Separation",
    "ShowSimulation",
    "compensated_choreography",
    "figure_error",
    "figure_primitive",
    "min_separation",
    "relaxed_limits",
    "simulate_show",
    "tracking_markdown",
    "write_tracking_report",
]
