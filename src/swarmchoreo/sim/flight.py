"""Flown verification: the show's command flown ``K`` times by imperfect drones, in one batch.

:func:`fly_verification` flies ``choreo.command()`` (exactly what the exports write) through the
setpoint path it was compensated for (``choreo.setpoints``), ``runs`` times, with every drone's mass,
thrust and drag scaled by its own factors ``1 + U(-variation, variation)`` and its own setpoint
delay drawn uniformly from ``delay_range`` (rounded to the 10 ms command period). The runs are
flown together as one swarm of ``runs x N`` simulated drones that do not interact (one
:func:`~swarmchoreo.sim.simulate` call costs far less than ``runs`` calls), and each run is measured
on its own against the desired motion: minimum separation over every pair and 100 Hz sample, box
excursion and tracking error per segment (:class:`~swarmchoreo.choreography.flown.FlownCheck`).
With ``baseline`` the desired motion itself (sync none) is flown once more by the drones of run 0,
as the uncompensated figure to compare with.

Run ``k`` draws from ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``: the same
seed gives the same drones and delays, whatever else is flown beside them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.choreography import Choreography
from swarmchoreo.choreography.flown import FlownCheck, FlownRun, FlownSegment
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.neighbours import closest_pairs
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sim.plant import parameter_scales
from swarmchoreo.sim.simulate import COMMAND_PERIOD, SimResult, run_simulation

DEFAULT_RUNS = 4
"""Flown runs of ``swarmchoreo plan`` and ``demo`` by default (``--flown K``)."""
DEFAULT_VARIATION = 0.1
DEFAULT_DELAY_RANGE = (0.01, 0.04)


class _Batch:
    """Commands side by side as one reference of their drones, each ``(command, copies)`` evaluated
    once and repeated: evaluate -> (T, sum copies x N, 3)."""

    def __init__(self, commands: Sequence[tuple[object, int]]) -> None:
        self.commands = commands

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        return np.concatenate([np.tile(np.asarray(c.evaluate(tt, derivative)), (1, copies, 1))  # type: ignore[attr-defined]
                               for c, copies in self.commands], axis=1)


def _draws(seed: int, runs: int, n: int, variation: float, delay_range: tuple[float, float]
           ) -> tuple[FloatArray, FloatArray]:
    """Per run the drones' parameter scales (runs, N, 3) and setpoint delays (runs, N)."""
    scales, delays = [], []
    for k in range(runs):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
        scales.append(parameter_scales(n, variation, rng))
        delays.append(rng.uniform(delay_range[0], delay_range[1], n))
    return np.asarray(scales), np.asarray(delays)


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
) -> FlownCheck:
    """Fly ``choreo``'s command ``runs`` times and measure every run (module docstring).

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
    scales, delays = _draws(int(seed), int(runs), n, float(variation), (lo, hi))
    command = choreo.command()
    flown = [(command, int(runs))] + ([(choreo.desired_only(), 1)] if baseline else [])
    scale = np.concatenate([*scales, scales[:1].reshape(-1, 3)] if baseline else list(scales))
    delay = np.concatenate([*delays, delays[0]] if baseline else list(delays))
    if progress is not None:
        progress(f"flying {runs} run(s) of {n} drones{' and the uncompensated baseline' if baseline else ''}")
    result = run_simulation(_Batch(flown), t_start=choreo.start, t_end=choreo.end, drone=drone,
                            setpoints=choreo.setpoints.value, delay=delay, variation=0.0, seed=0,
                            parameter_scale=scale)
    t = result.t
    desired = choreo.evaluate(t)
    measured = [_measure(choreo, k, t, result, desired, delays[k]) for k in range(int(runs))]
    baseline_rms = None
    if baseline:
        err = np.linalg.norm(result.positions[:, runs * n:] - desired, axis=-1)
        baseline_rms = float(np.sqrt(np.mean(err**2)))
    return FlownCheck(runs=tuple(measured), setpoints=choreo.setpoints.value, variation=float(variation),
                      delay_range=(lo, hi), rate_hz=1.0 / COMMAND_PERIOD, n_drones=n, seed=int(seed),
                      baseline_rms=baseline_rms)


def _measure(choreo: Choreography, k: int, t: FloatArray, result: SimResult, desired: FloatArray,
             delays: FloatArray) -> FlownRun:
    n = choreo.n_drones
    pos = result.positions[:, k * n:(k + 1) * n]
    if n >= 2:
        dist, pairs = closest_pairs(pos * choreo.collision.inverse)
        at = int(np.argmin(dist))
        sep, closest, when = float(dist[at]), (int(pairs[at, 0]), int(pairs[at, 1])), float(t[at])
    else:
        sep, closest, when = math.inf, (0, 0), float(t[0])
    outside = np.maximum(choreo.limits.lower - pos, pos - choreo.limits.upper).max(axis=-1)  # (T, N)
    ti, di = np.unravel_index(int(np.argmax(outside)), outside.shape)
    err = np.linalg.norm(pos - desired, axis=-1)
    seg_idx = choreo.segment_index(t)
    segments = []
    for s, seg in enumerate(choreo.segments):
        m = seg_idx == s
        if np.any(m):
            segments.append(FlownSegment(seg.name, seg.kind, float(np.sqrt(np.mean(err[m] ** 2))), float(err[m].max())))
    steps = np.rint(delays / COMMAND_PERIOD) * COMMAND_PERIOD
    near = choreo.segment_at(when)
    return FlownRun(
        run=k, delay_range=(float(steps.min()), float(steps.max())), min_separation=sep, closest=closest,
        time=when, segment=near.name, segment_kind=near.kind, box_excursion=max(0.0, float(outside[ti, di])),
        box_drone=int(di), box_time=float(t[ti]),
        rms=float(np.sqrt(np.mean(err**2))), max=float(err.max()), segments=tuple(segments),
    )


__all__ = ["DEFAULT_DELAY_RANGE", "DEFAULT_RUNS", "DEFAULT_VARIATION", "fly_verification"]
