"""Rehearse: learn every drone's own command from a flight log of the show (a rehearsal).

:func:`rehearse` takes a planned :class:`~swarmchoreo.choreography.Choreography` with ``sync: full``
and a flight log of its command (:mod:`swarmchoreo.sync.flightlog`: ``x_d`` what each drone was
commanded, ``x`` where it was measured), and returns the same desired motion with a new command:

1. the log is matched to the plan: every drone of the plan has a record (named as the exports name
   them), the clock offset between the log and show time is found by cross-correlating the logged
   command with the plan's, and each drone's logged command must then be the plan's (RMS within
   :data:`COMMAND_MATCH_RMS`), or the log is refused as one of another plan;
2. each drone is identified axis by axis, band by band, from the whole log
   (:func:`~swarmchoreo.sync.identify_drones`: primitives and transitions alike);
3. each drone's response, and its steady offset from the airborne samples, is updated by the
   learning law of :mod:`swarmchoreo.sync.learn` (convergence condition there) and the whole show
   is compensated again drone by drone.

The result is not proven here: prove it like any plan (:meth:`Choreography.verify`, the flown check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.optimize import minimize_scalar

from swarmchoreo.choreography.model import Choreography, feasible_full_sync
from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.core.types import FloatArray, SyncMode, drone_names
from swarmchoreo.sync import (
    DroneEstimate,
    FlightLog,
    LearningStep,
    ResponseSet,
    identify_drones,
    learn,
    read_flight_log,
)
from swarmchoreo.sync.compensate import FLOOR_FADE

COVERAGE = 0.75
"""The fraction of the show a drone's record must cover (fly.py stops logging when the land command
takes over the descent)."""
COMMAND_MATCH_RMS = 0.01
"""Metres: the largest RMS difference between a drone's logged command and the plan's (after the
clock offset) for the log to count as a flight of this plan."""


@dataclass(frozen=True)
class DroneTracking:
    """One drone in the rehearsal log: the RMS of measured - desired (m, flown, measured) and of
    logged - planned command (m) over the show."""

    drone: str
    rms_error: float
    command_rms: float


@dataclass(frozen=True)
class Rehearsal:
    """What :func:`rehearse` made: the new ``choreography`` (same desired motion, new command), the
    learning ``step`` (new responses, per-drone band updates), the responses it started from
    (``previous``), each drone's response identified from the log (``identified``: measured over
    commanded, band by band), the log's clock ``offset`` (s: log time = show time + offset) and each
    drone's ``tracking`` in the log."""

    choreography: Choreography
    step: LearningStep
    previous: ResponseSet
    identified: tuple[DroneEstimate, ...]
    offset: float
    tracking: tuple[DroneTracking, ...]
    log: str


def _current_responses(choreo: Choreography) -> ResponseSet:
    ref = choreo.reference
    responses = getattr(ref, "responses", None)
    if choreo.sync is not SyncMode.FULL or responses is None:
        raise CompensationError(
            f"rehearse learns the whole-show command of sync: full plans; this plan has sync {choreo.sync.value}"
            + ("" if choreo.sync is not SyncMode.FULL else " compensated with a fitted model")
            + " (plan the show again with sync: full)"
        )
    return ResponseSet.of(responses)


def _offset(choreo: Choreography, log: FlightLog) -> float:
    """Log time minus show time, from the cross-correlation of the fleet's summed command."""
    rec0 = log.records[0]
    dt = float(np.median(np.diff(rec0.t)))
    names = drone_names(choreo.n_drones)
    picked = [log.record(n) for n in names[:: max(1, len(names) // 4)]]
    recs = [r for r in picked if r is not None]
    t_plan = np.arange(choreo.start, choreo.end, dt)
    idx = [names.index(r.drone) for r in recs]
    plan_sum = choreo.command().evaluate(t_plan)[:, idx].sum(axis=(1, 2))
    t_log = rec0.t
    log_sum = np.zeros(t_log.size)
    for r in recs:
        log_sum += np.interp(t_log, r.t, r.commanded.sum(axis=1))
    a, b = plan_sum - plan_sum.mean(), log_sum - log_sum.mean()
    n = next_fast_len(a.size + b.size)
    corr = irfft(rfft(b, n) * np.conj(rfft(a, n)), n)
    lag = int(np.argmax(corr))
    if lag > n // 2:
        lag -= n
    coarse = float(t_log[0] - t_plan[0] + lag * dt)

    command = choreo.command()

    def cost(off: float) -> float:
        err = 0.0
        for r, k in zip(recs, idx, strict=True):
            inside = (r.t - off >= choreo.start) & (r.t - off <= choreo.end)
            if not np.any(inside):
                return math.inf
            want = command.sample(r.t[inside] - off, np.full(int(inside.sum()), k))
            err += float(np.mean(np.sum((r.commanded[inside] - want) ** 2, axis=1)))
        return err

    sol = minimize_scalar(cost, bounds=(coarse - 2 * dt, coarse + 2 * dt), method="bounded",
                          options={"xatol": 1e-5})
    return float(sol.x) if sol.success and sol.fun <= cost(coarse) else coarse


def rehearse(choreo: Choreography, log: FlightLog | str | Path, *, gain: float = 1.0) -> Rehearsal:
    """A rehearsal's new command for ``choreo`` from ``log`` (a :class:`~swarmchoreo.sync.FlightLog`
    or the path of one; module docstring), learning gain ``gain`` in (0, 1]. Raises
    :class:`~swarmchoreo.core.errors.LogFormatError` (naming the file, drone and lines) for a log
    that lacks a drone of the plan, has drones the plan lacks, does not cover the show or commanded
    something other than the plan, and what
    :func:`~swarmchoreo.sync.identify_drones` refuses; :class:`CompensationError` for a plan that is
    not ``sync: full`` or a learned command the inversion refuses."""
    current = _current_responses(choreo)
    if not isinstance(log, FlightLog):
        log = read_flight_log(log)
    names = drone_names(choreo.n_drones)
    extra = [r.drone for r in log.records if r.drone not in names]
    if extra:
        rec = log.record(extra[0])
        assert rec is not None
        raise LogFormatError(f"{log.path}:{rec.lines[0]}: drone {extra[0]} is not in the plan (its drones are "
                             f"{names[0]}-{names[-1]})")
    missing = [n for n in names if log.record(n) is None]
    if missing:
        more = " ..." if len(missing) > 8 else ""
        raise LogFormatError(f"{log.path}: the log has no record of {', '.join(missing[:8])}{more} (the plan's "
                             f"drones are {names[0]}-{names[-1]})")
    offset = _offset(choreo, log)
    command = choreo.command()
    tracking = []
    desired: dict[str, FloatArray] = {}
    steady: dict[str, FloatArray] = {}  # airborne mean error (where the whole correction applies)
    floor = float(choreo.limits.box_min[2])
    for k, name in enumerate(names):
        rec = log.record(name)
        assert rec is not None
        inside = (rec.t - offset >= choreo.start - 1e-9) & (rec.t - offset <= choreo.end + 1e-9)
        where = f"{log.path}:{rec.lines[0]}-{rec.lines[-1]}"
        if np.count_nonzero(inside) < COVERAGE * (choreo.duration / max(float(np.median(np.diff(rec.t))), 1e-9)):
            raise LogFormatError(f"{where}: the record of drone {name} covers {np.count_nonzero(inside)} samples "
                                 f"of the {choreo.duration:g} s show (log time = show time {offset:+.3f} s): it must "
                                 f"cover at least {100 * COVERAGE:g} % of it")
        ts = rec.t[inside] - offset
        drones = np.full(ts.size, k)
        cmd_rms = _rms(rec.commanded[inside] - command.sample(ts, drones))
        if cmd_rms > COMMAND_MATCH_RMS:
            raise LogFormatError(
                f"{where}: drone {name} was commanded something else than this plan's command (RMS difference "
                f"{cmd_rms:.3g} m after the clock offset {offset:+.3f} s, more than {COMMAND_MATCH_RMS:g} m): "
                "the log is of another plan or of another rehearsal"
            )
        # the desired motion at every sample (held at its ends outside the show)
        want = choreo.sample(np.clip(rec.t - offset, choreo.start, choreo.end), np.full(rec.t.size, k))
        desired[name] = want
        airborne = inside & (want[:, 2] >= floor + FLOOR_FADE[1])
        if np.count_nonzero(airborne) >= 8:
            steady[name] = np.mean(rec.measured[airborne] - want[airborne], axis=0)
        tracking.append(DroneTracking(name, _rms(rec.measured[inside] - want[inside]), cmd_rms))
    grid = np.unique(np.concatenate([current.fleet.measured(axis=i)[0] for i in range(3)]))
    plant = identify_drones(log, grid_hz=grid, drones=names)
    measured = identify_drones(log, grid_hz=grid, drones=names, against=desired)
    step = learn(current, plant, measured, gain=gain, steady=steady, source=f"rehearsal {log.path}")
    new = feasible_full_sync(choreo, step.responses)
    return Rehearsal(choreography=new, step=step, previous=current, identified=plant, offset=offset,
                     tracking=tuple(tracking), log=log.path)


def _rms(diff: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.sum(diff**2, axis=-1))))
