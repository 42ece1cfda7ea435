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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import LogFormatError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.sync._table import read_table

LOG_COLUMNS: tuple[str, ...] = ("t", "drone", "x_d", "y_d", "z_d", "x", "y", "z")
"""Required columns of a flight-log CSV."""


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
    missing columns, a wrong number of fields, a non-numeric or non-finite (NaN, inf) value, time that
    does not strictly increase per drone, a step longer than ``max_gap`` times the median step (a gap),
    a step deviating from the median by more than ``max_jitter`` times it (irregular sampling) and a
    drone with fewer than ``min_samples`` samples.
    """
    p = Path(path)
    numeric = [c for c in LOG_COLUMNS if c != "drone"]
    table, _ = read_table(p, LOG_COLUMNS, numeric=numeric, what="flight log")
    rows: dict[str, list[tuple[int, list[float]]]] = {}
    for lineno, texts, values in table:
        rows.setdefault(texts["drone"], []).append((lineno, [values[c] for c in numeric]))

    records = []
    for drone, samples in rows.items():
        lines = np.array([s[0] for s in samples], dtype=np.intp)
        data = np.array([s[1] for s in samples], dtype=float)
        t = data[:, 0]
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
        commanded = data[:, 1:4].copy()
        measured = data[:, 4:7].copy()
        t = t.copy()
        for arr in (t, lines, commanded, measured):
            arr.setflags(write=False)
        records.append(DroneRecord(drone=drone, t=t, commanded=commanded, measured=measured, lines=lines))
    return FlightLog(path=str(p), records=tuple(records))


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
