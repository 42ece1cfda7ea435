"""Flight logs: what each drone was commanded and where it was measured, sample by sample.

CSV layout (long format, one row per drone and sample): optional comment lines starting with ``#``, a
header naming at least the columns ``t, drone, x_d, y_d, z_d, x, y, z`` (any order, case-insensitive;
other columns are ignored), then rows with

* ``t``: time (s) — show time when written by swarmchoreo (``swarmchoreo simulate --log``, ``fly.py
  --log``); another clock origin is allowed (``swarmchoreo rehearse`` finds the offset);
* ``drone``: the drone's name as the exports name it (``cf01``, ...);
* ``x_d, y_d, z_d``: the position the drone was COMMANDED (m): the setpoint it was sent, i.e. the
  plan's command (compensated when the plan's sync mode is not ``none``), not the desired motion;
* ``x, y, z``: the MEASURED position (m): motion capture or the simulator's state.

Rows of different drones may be interleaved; each drone's rows must be in strictly increasing time
and regularly sampled (every step within 10 % of the median step, none longer than 3 times the
median). :func:`read_flight_log` refuses anything else naming the file and line;
:func:`write_flight_log` writes the layout.

A log is a regular file of at most :data:`~swarmchoreo.core.inputs.MAX_FLIGHT_LOG_BYTES` (UTF-8, a
byte-order mark accepted), read line by line into arrays (about 140 bytes of memory per row); one
whose rows would need more than :data:`~swarmchoreo.core.inputs.FLIGHT_LOG_MEMORY_BUDGET` is refused,
with the estimate, while it is read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import LogFormatError
from swarmchoreo.core.inputs import FLIGHT_LOG_MEMORY_BUDGET, MAX_FLIGHT_LOG_BYTES
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sync._table import read_table

LOG_COLUMNS: tuple[str, ...] = ("t", "drone", "x_d", "y_d", "z_d", "x", "y", "z")
"""Required columns of a flight-log CSV."""

_RECORD_BYTES_PER_ROW = 8 + 6 * 8 + 8 + 8
"""Memory a row takes in the records besides the table it is read into (bytes): time, six
positions, line number, and its place in the sort by drone; the log's budget is
:data:`~swarmchoreo.core.inputs.FLIGHT_LOG_MEMORY_BUDGET`."""


@dataclass(frozen=True)
class DroneRecord:
    """One drone's samples from a flight log: ``t`` (K,) s, ``commanded`` and ``measured`` (K, 3) m
    and ``lines`` (K,) the 1-based file line of each sample."""

    drone: str
    t: FloatArray
    commanded: FloatArray
    measured: FloatArray
    lines: NDArray[np.intp]


@dataclass(frozen=True)
class FlightLog:
    """A parsed flight log: the file ``path`` and one :class:`DroneRecord` per drone in order of first
    appearance."""

    path: str
    records: tuple[DroneRecord, ...]

    def record(self, drone: str) -> DroneRecord | None:
        """The record of ``drone``, or ``None`` when the log has none."""
        return next((r for r in self.records if r.drone == drone), None)


def read_flight_log(
    path: str | Path, *, max_jitter: float = 0.1, max_gap: float = 3.0, min_samples: int = 8
) -> FlightLog:
    """Parse and validate a flight-log CSV (layout in the module docstring).

    Raises :class:`LogFormatError` naming the file, the line and the problem for: a missing file,
    anything but a regular file (a FIFO, a device, a directory), a file larger than
    :data:`~swarmchoreo.core.inputs.MAX_FLIGHT_LOG_BYTES` or needing more memory than
    :data:`~swarmchoreo.core.inputs.FLIGHT_LOG_MEMORY_BUDGET`, text that is not UTF-8, missing
    columns, a wrong number of fields, a non-numeric or non-finite (NaN, inf) value, time that does
    not strictly increase per drone, a step longer than ``max_gap`` times the median step (a gap), a
    step deviating from the median by more than ``max_jitter`` times it (irregular sampling) and a
    drone with fewer than ``min_samples`` samples.
    """
    p = Path(path)
    numeric = [c for c in LOG_COLUMNS if c != "drone"]
    table = read_table(p, LOG_COLUMNS, numeric=numeric, what="flight log", max_bytes=MAX_FLIGHT_LOG_BYTES,
                       memory_budget=FLIGHT_LOG_MEMORY_BUDGET, extra_bytes_per_row=_RECORD_BYTES_PER_ROW)
    # Group the rows by drone (a stable sort keeps each drone's rows in file order), one column at a
    # time so that at most one column of the table is held twice.
    drone = table.texts["drone"]
    order = np.argsort(drone.codes, kind="stable")
    counts = np.bincount(drone.codes, minlength=len(drone.levels))
    bounds = np.concatenate([[0], np.cumsum(counts)])
    t_all = table.numbers["t"][order]
    commanded = np.empty((order.size, 3), dtype=float)
    measured = np.empty((order.size, 3), dtype=float)
    for j in range(3):
        commanded[:, j] = table.numbers[numeric[1 + j]][order]
        measured[:, j] = table.numbers[numeric[4 + j]][order]
    lines_all = table.lines[order].astype(np.intp, copy=False)
    del table, order

    records = []  # each record's arrays are contiguous slices of the sorted ones
    for code, drone_name in enumerate(drone.levels):
        s, e = int(bounds[code]), int(bounds[code + 1])
        records.append(_record(p, drone_name, t_all[s:e], commanded[s:e], measured[s:e], lines_all[s:e],
                               max_jitter=max_jitter, max_gap=max_gap, min_samples=min_samples))
    return FlightLog(path=str(p), records=tuple(records))


def _record(p: Path, drone: str, t: FloatArray, commanded: FloatArray, measured: FloatArray,
            lines: NDArray[np.intp], *, max_jitter: float, max_gap: float, min_samples: int) -> DroneRecord:
    """The validated record of one drone: times ``t`` (K,), ``commanded`` and ``measured`` (K, 3),
    file ``lines`` (K,)."""
    dt = np.diff(t)
    back = np.nonzero(dt <= 0)[0]
    if back.size:
        k = int(back[0])
        raise LogFormatError(
            f"{p}:{lines[k + 1]}: time is not increasing for drone {drone}: t={t[k + 1]:g} s after "
            f"t={t[k]:g} s on line {lines[k]}"
        )
    if t.size < min_samples:
        raise LogFormatError(
            f"{p}:{lines[0]}-{lines[-1]}: drone {drone} has only {t.size} samples (need >= {min_samples})"
        )
    med = float(np.median(dt))
    gaps = np.nonzero(dt > max_gap * med)[0]
    if gaps.size:
        k = int(gaps[0])
        raise LogFormatError(
            f"{p}:{lines[k + 1]}: gap in the record of drone {drone}: {dt[k]:.6g} s between t={t[k]:g} s "
            f"(line {lines[k]}) and t={t[k + 1]:g} s, more than {max_gap:g} x the median step {med:.6g} s"
        )
    jitter = np.nonzero(np.abs(dt - med) > max_jitter * med)[0]
    if jitter.size:
        k = int(jitter[0])
        raise LogFormatError(
            f"{p}:{lines[k + 1]}: irregular sampling for drone {drone}: step {dt[k]:.6g} s from line "
            f"{lines[k]} differs from the median step {med:.6g} s by more than {100 * max_jitter:g} %"
        )
    for arr in (t, lines, commanded, measured):
        arr.setflags(write=False)
    return DroneRecord(drone=drone, t=t, commanded=commanded, measured=measured, lines=lines)


def write_flight_log(
    path: str | Path,
    t: ArrayLike,
    drones: Sequence[str],
    commanded: ArrayLike,
    measured: ArrayLike,
    *,
    comments: Sequence[str] = (),
) -> Path:
    """Write a flight log (module docstring): ``t`` (T,) s, ``drones`` (K,) names, ``commanded`` and
    ``measured`` (T, K, 3) m; rows in time order, the drones of each sample together; values with
    6 decimals (microseconds, micrometres). ``comments`` become ``#`` lines. Returns the path."""
    tt = np.asarray(t, dtype=float)
    cmd = np.asarray(commanded, dtype=float)
    act = np.asarray(measured, dtype=float)
    k = len(drones)
    if cmd.shape != (tt.size, k, 3) or act.shape != cmd.shape:
        raise LogFormatError(f"a flight log needs (T, K, 3) = ({tt.size}, {k}, 3) positions, got {cmd.shape} "
                             f"and {act.shape}")
    out = Path(path)
    with out.open("w", encoding="utf-8", newline="") as fh:
        for line in comments:
            fh.write(f"# {line}\n")
        fh.write(",".join(LOG_COLUMNS) + "\n")
        names = np.asarray(list(drones), dtype=object)
        for j in range(tt.size):
            block = np.concatenate([cmd[j], act[j]], axis=1)
            ts = f"{tt[j]:.6f}"
            fh.write("".join(f"{ts},{names[n]}," + ",".join(f"{v:.6f}" for v in block[n]) + "\n" for n in range(k)))
    return out
