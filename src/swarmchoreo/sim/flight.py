"""Flown verification: the show's command flown ``K`` times by imperfect drones, in bounded memory.

:func:`fly_verification` flies ``choreo.command()`` (exactly what the exports write) through the
setpoint path it was compensated for (``choreo.setpoints``), ``runs`` times, with every drone's mass,
thrust and drag scaled by its own factors ``1 + U(-variation, variation)`` and its own setpoint
delay drawn uniformly from ``delay_range`` (rounded to the 10 ms command period). Each run is
measured on its own against the desired motion: minimum separation over every pair and 100 Hz
sample, box excursion and tracking error per segment
(:class:`~swarmchoreo.choreography.flown.FlownCheck`). With ``baseline`` the desired motion itself
(sync none) is flown once more by the drones of run 0, as the uncompensated figure to compare with.

Memory. The simulated drones do not interact, so a run is flown in batches of at most
``batch_bytes // (SIM_BYTES_PER_DRONE_SAMPLE * T)`` drones (T samples at 100 Hz; the simulator keeps
about that many bytes per drone and sample: setpoints, reference and every recorded state), and
only the positions of the run are kept, ``T x N x 3`` float64 (1000 drones for 5 min: 0.72 GB).
The run is then measured in windows of ``WINDOW_SAMPLES`` samples: per window the desired motion
is evaluated, tracking errors and box excursions are accumulated, and the separation is computed
exactly only for the pairs whose swept boxes (the window's per-drone bounding boxes in ellipsoid
units) come within the smallest separation found so far (``SEPARATION_REPORT_CAP`` before the
first; a window with no pair that close is compared sample by sample by
:func:`~swarmchoreo.core.neighbours.closest_pairs`): every other pair is farther apart on some axis,
so the minimum, its pair and time are those of the all-pairs comparison. A task therefore holds
O(T N) floats of positions per flight plus the batch budget, never pairs x samples.

Flights are packed into groups by :func:`flight_groups` (whole flights side by side in one batch
while they fit the budget, as one swarm that does not interact: one simulator call costs far less
than several), a function of the show and the budget alone; with an ``executor`` (a process pool or
a Dask ``client.get_executor()``) the groups fly in parallel, with the same figures bit for bit.

Run ``k`` draws from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``: the same
seed gives the same drones and delays, whatever else is flown and wherever.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.choreography import Choreography
from swarmchoreo.choreography.flown import FlownCheck, FlownRun, FlownSegment
from swarmchoreo.core.certify import overlapping_pairs
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.neighbours import closest_pairs
from swarmchoreo.core.proof import SEPARATION_REPORT_CAP
from swarmchoreo.core.types import FloatArray, IntArray
from swarmchoreo.sim.plant import parameter_scales
from swarmchoreo.sim.simulate import COMMAND_PERIOD, run_simulation

DEFAULT_RUNS = 4
"""Flown runs of ``swarmchoreo plan`` and ``demo`` by default (``--flown K``)."""
DEFAULT_VARIATION = 0.1
DEFAULT_DELAY_RANGE = (0.01, 0.04)

SIM_BYTES_PER_DRONE_SAMPLE = 8 * 40
"""Bytes the simulator holds per drone and sample (9 setpoint, 3 reference and 18 recorded state
floats, plus the reference's evaluation temporaries), used to size the batches."""

DEFAULT_BATCH_BYTES = 1 << 30
"""Memory budget of one simulated batch (bytes): 1 GiB."""

WINDOW_SAMPLES = 25
"""Samples (0.25 s at 100 Hz) per window of the separation's broad phase."""

EVALUATE_SAMPLES = 500
"""Samples per block in which the desired motion is evaluated to measure a run."""

EVALUATE_VALUES = 3 * 1 << 20
"""Values per block in which a batch's drones are sampled from the show (24 MiB)."""


class _Subset:
    """The drones ``drones`` of ``reference`` (a show's command or desired motion): evaluate ->
    (T, len(drones), 3), those drones alone sampled (``reference.sample``, paired times and drones)
    in time blocks of bounded size: the cost of the batch's drones, not of the swarm's."""

    def __init__(self, reference: Any, drones: IntArray, n_drones: int) -> None:
        self.reference, self.drones, self.n_drones = reference, drones, n_drones

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if self.drones.size == self.n_drones:
            return np.asarray(self.reference.evaluate(tt, derivative))
        d = self.drones.size
        out = np.empty((tt.size, d, 3))
        step = max(1, EVALUATE_VALUES // (3 * d))
        for lo in range(0, tt.size, step):
            tb = tt[lo:lo + step]
            values = self.reference.sample(np.repeat(tb, d), np.tile(self.drones, tb.size), derivative)
            out[lo:lo + step] = np.asarray(values).reshape(tb.size, d, 3)
        return out


def _draws(seed: int, k: int, n: int, variation: float, delay_range: tuple[float, float]
           ) -> tuple[FloatArray, FloatArray]:
    """Run ``k``'s drones: parameter scales (N, 3) and setpoint delays (N,)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
    scales = parameter_scales(n, variation, rng)
    return np.asarray(scales), np.asarray(rng.uniform(delay_range[0], delay_range[1], n))


def batch_drones(n_samples: int, batch_bytes: int = DEFAULT_BATCH_BYTES) -> int:
    """Drones flown together in one simulated batch of ``n_samples`` samples within ``batch_bytes``."""
    return max(1, int(batch_bytes) // (SIM_BYTES_PER_DRONE_SAMPLE * max(1, int(n_samples))))


class _Batch:
    """References side by side as one reference of their drones, each ``(reference, copies)``
    evaluated once and repeated: evaluate -> (T, sum copies x N, 3)."""

    def __init__(self, references: list[tuple[Any, int]]) -> None:
        self.references = references

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        return np.concatenate([np.tile(np.asarray(r.evaluate(tt, derivative)), (1, copies, 1))
                               for r, copies in self.references], axis=1)


BASELINE = -1
"""The flight index of the uncompensated baseline (the desired motion flown by run 0's drones)."""


def _n_samples(choreo: Choreography) -> int:
    return math.floor((choreo.end - choreo.start) / COMMAND_PERIOD + 1e-9) + 1


def flight_groups(choreo: Choreography, runs: int, baseline: bool, batch_bytes: int = DEFAULT_BATCH_BYTES
                  ) -> list[list[int]]:
    """The flights (run indices, :data:`BASELINE` last) packed, in order, into groups flown as one
    simulated batch: as many whole flights as fit ``batch_bytes``, else one flight per group (flown
    in batches of drones). A function of the show and the budget only, so that the figures are the
    same whatever executor flies the groups."""
    flights = list(range(int(runs))) + ([BASELINE] if baseline else [])
    per = batch_drones(_n_samples(choreo), batch_bytes) // max(1, choreo.n_drones)
    if per <= 1:
        return [[f] for f in flights]
    return [flights[a:a + per] for a in range(0, len(flights), per)]


def _fly_group(choreo: Choreography, flights: list[int], opts: dict[str, Any]) -> list[tuple[int, Any]]:
    """Fly the group ``flights`` and measure each: ``(flight, FlownRun)``, or ``(BASELINE, rms)``."""
    n = choreo.n_drones
    seed, variation, delay_range = opts["seed"], opts["variation"], opts["delay_range"]
    draws = {f: _draws(seed, max(f, 0), n, variation, delay_range) for f in flights}
    runs = [f for f in flights if f != BASELINE]
    refs: list[tuple[Any, int]] = [(choreo.command(), len(runs))] if runs else []
    if BASELINE in flights:
        refs.append((choreo.desired_only(), 1))
    order = runs + ([BASELINE] if BASELINE in flights else [])
    scales = np.concatenate([draws[f][0] for f in order])
    delays = np.concatenate([draws[f][1] for f in order])
    per = batch_drones(_n_samples(choreo), opts["batch_bytes"])
    if len(order) * n <= per:
        res = run_simulation(_Batch(refs), t_start=choreo.start, t_end=choreo.end, drone=opts["drone"],
                             setpoints=choreo.setpoints.value, delay=delays, variation=0.0, seed=0,
                             parameter_scale=scales)
        t, positions = res.t, [res.positions[:, m * n:(m + 1) * n] for m in range(len(order))]
    else:
        assert len(order) == 1
        ref = choreo.desired_only() if order[0] == BASELINE else choreo.command()
        t, pos = _fly_positions(ref, choreo, scales, delays, opts["drone"], per)
        positions = [pos]
    out: list[tuple[int, Any]] = []
    for f, pos in zip(order, positions, strict=True):
        if f == BASELINE:
            out.append((f, _baseline_rms(choreo, t, pos)))
        else:
            out.append((f, _measure(choreo, f, t, pos, draws[f][1])))
    return out


def _fly_positions(reference: Any, choreo: Choreography, scales: FloatArray, delays: FloatArray,
                   drone: str, per: int) -> tuple[FloatArray, FloatArray]:
    """The flown positions (T, N, 3) of every drone of one flight and the sample times (T,), in
    batches of ``per`` drones."""
    n = choreo.n_drones
    pos: FloatArray | None = None
    t: FloatArray | None = None
    for lo in range(0, n, per):
        drones = np.arange(lo, min(n, lo + per), dtype=np.intp)
        res = run_simulation(_Subset(reference, drones, n), t_start=choreo.start, t_end=choreo.end, drone=drone,
                             setpoints=choreo.setpoints.value, delay=delays[drones], variation=0.0, seed=0,
                             parameter_scale=scales[drones])
        if pos is None:
            t = res.t
            pos = np.empty((res.t.size, n, 3))
        pos[:, drones] = res.positions
        del res
    assert pos is not None and t is not None
    return t, pos


def _baseline_rms(choreo: Choreography, t: FloatArray, pos: FloatArray) -> float:
    total = 0.0
    for a in range(0, t.size, EVALUATE_SAMPLES):
        b = min(t.size, a + EVALUATE_SAMPLES)
        total += float((np.linalg.norm(pos[a:b] - choreo.evaluate(t[a:b]), axis=-1) ** 2).sum())
    return float(np.sqrt(total / (t.size * choreo.n_drones)))


@dataclass
class _Closest:
    """The running smallest separation of a run: value, pair, sample index."""

    value: float = math.inf
    pair: tuple[int, int] = (0, 0)
    index: int = 0


def _window_separation(scaled: FloatArray, offset: int, best: _Closest) -> None:
    """Update ``best`` with the window ``scaled`` (W, N, 3; ellipsoid units) starting at sample ``offset``:
    only pairs whose swept boxes come within ``best`` (the cap before the first) on every axis can be closer."""
    n = scaled.shape[1]
    if best.value <= 0.0:
        return  # two drones already coincide: nothing is closer
    margin = best.value if math.isfinite(best.value) else SEPARATION_REPORT_CAP
    i, j = overlapping_pairs(scaled.min(axis=0), scaled.max(axis=0), np.full(3, margin))
    found = False
    if i.size:
        order = np.lexsort((j, i))
        i, j = i[order], j[order]
        d = np.linalg.norm(scaled[:, i] - scaled[:, j], axis=-1)  # (W, P)
        k = int(np.argmin(d))
        w, p = divmod(k, i.size)
        if d[w, p] < margin:
            found = True
            if d[w, p] < best.value:
                best.value, best.pair, best.index = float(d[w, p]), (int(i[p]), int(j[p])), offset + w
    if not found and not math.isfinite(best.value) and n >= 2:
        # Nothing within the cap yet: the window's exact closest pair, sample by sample.
        dist, pairs = closest_pairs(scaled)
        w = int(np.argmin(dist))
        best.value, best.pair, best.index = float(dist[w]), (int(pairs[w, 0]), int(pairs[w, 1])), offset + w


def _measure(choreo: Choreography, k: int, t: FloatArray, pos: FloatArray, delays: FloatArray) -> FlownRun:
    """Run ``k``'s figures from its flown positions ``pos`` (T, N, 3), window by window."""
    n = choreo.n_drones
    inv = choreo.collision.inverse
    lo, hi = choreo.limits.lower, choreo.limits.upper
    n_seg = len(choreo.segments)
    seg_sq, seg_count, seg_max = np.zeros(n_seg), np.zeros(n_seg, dtype=np.int64), np.full(n_seg, -np.inf)
    total_sq, total_max = 0.0, 0.0
    box, box_at = -np.inf, (0, 0)
    best = _Closest()
    seg_idx = choreo.segment_index(t)
    for a in range(0, t.size, EVALUATE_SAMPLES):
        b = min(t.size, a + EVALUATE_SAMPLES)
        p = pos[a:b]
        err = np.linalg.norm(p - choreo.evaluate(t[a:b]), axis=-1)  # (W, N)
        sq = err**2
        total_sq += float(sq.sum())
        total_max = max(total_max, float(err.max()))
        idx = seg_idx[a:b]
        np.add.at(seg_sq, idx, sq.sum(axis=1))
        np.add.at(seg_count, idx, n)
        np.maximum.at(seg_max, idx, err.max(axis=1))
        outside = np.maximum(lo - p, p - hi).max(axis=-1)  # (W, N)
        ti, di = np.unravel_index(int(np.argmax(outside)), outside.shape)
        if outside[ti, di] > box:
            box, box_at = float(outside[ti, di]), (a + int(ti), int(di))
        if n >= 2:
            scaled = p * inv
            for w in range(0, b - a, WINDOW_SAMPLES):
                _window_separation(scaled[w:w + WINDOW_SAMPLES], a + w, best)
    segments = tuple(FlownSegment(seg.name, seg.kind, float(np.sqrt(seg_sq[s] / seg_count[s])), float(seg_max[s]))
                     for s, seg in enumerate(choreo.segments) if seg_count[s])
    when = float(t[best.index])
    steps = np.rint(delays / COMMAND_PERIOD) * COMMAND_PERIOD
    near = choreo.segment_at(when)
    return FlownRun(
        run=k, delay_range=(float(steps.min()), float(steps.max())), min_separation=best.value, closest=best.pair,
        time=when, segment=near.name, segment_kind=near.kind, box_excursion=max(0.0, box),
        box_drone=box_at[1], box_time=float(t[box_at[0]]),
        rms=float(np.sqrt(total_sq / (t.size * n))), max=total_max, segments=segments,
    )


def fly_verification(
    choreo: Choreography,
    *,
    runs: int = DEFAULT_RUNS,
    variation: float = DEFAULT_VARIATION,
    delay_range: tuple[float, float] = DEFAULT_DELAY_RANGE,
    seed: int = 0,
    baseline: bool = True,
    drone: str = "cf2x_L250",
    progress: Callable[[str], None] | None = None,
    executor: Executor | None = None,
    batch_bytes: int = DEFAULT_BATCH_BYTES,
) -> FlownCheck:
    """Fly ``choreo``'s command ``runs`` times and measure every run (module docstring).

    ``executor``: fly the runs (and the baseline) as parallel tasks on it (the caller owns it; a
    Dask ``client.get_executor()`` works); default one after the other in this process. The
    figures do not depend on it. ``batch_bytes`` bounds the simulator's memory per batch.

    Raises :class:`~swarmchoreo.core.errors.SimulationError` for ``runs < 1``, a ``variation`` outside
    [0, 0.5) or a delay range that is not ``0 <= low <= high``."""
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise SimulationError(f"the flown verification needs at least 1 run, got {runs!r}")
    lo, hi = (float(v) for v in delay_range)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
        raise SimulationError(f"delay_range must be 0 <= low <= high seconds, got {delay_range!r}")
    if not 0.0 <= float(variation) < 0.5:
        raise SimulationError(f"variation must be in [0, 0.5), got {variation!r}")
    n = choreo.n_drones
    opts: dict[str, Any] = {"variation": float(variation), "delay_range": (lo, hi), "seed": int(seed),
                            "drone": drone, "batch_bytes": int(batch_bytes)}
    if progress is not None:
        progress(f"flying {runs} run(s) of {n} drones{' and the uncompensated baseline' if baseline else ''}")
    groups = flight_groups(choreo, int(runs), bool(baseline), int(batch_bytes))
    if executor is None:
        done = [_fly_group(choreo, g, opts) for g in groups]
    else:
        futures = [executor.submit(_fly_group, choreo, g, opts) for g in groups]
        done = [f.result() for f in futures]
    found = dict(item for group in done for item in group)
    measured = [found[k] for k in range(int(runs))]
    baseline_rms = float(found[BASELINE]) if baseline else None
    return FlownCheck(runs=tuple(measured), setpoints=choreo.setpoints.value, variation=float(variation),
                      delay_range=(lo, hi), rate_hz=1.0 / COMMAND_PERIOD, n_drones=n, seed=int(seed),
                      baseline_rms=baseline_rms)


__all__ = ["DEFAULT_DELAY_RANGE", "DEFAULT_RUNS", "DEFAULT_VARIATION", "flight_groups", "fly_verification"]
