"""Setpoint stream export: time-stamped position, velocity and acceleration of every drone.

What a central computer streams to the drones at a fixed rate (as in the paper's experiments,
where desired positions were sent by radio to each drone's onboard position controller).

Output directory layout::

    setpoints.csv    one file for the whole swarm, long format, header
                     ``t,drone,x,y,z,vx,vy,vz,ax,ay,az``; rows ordered by time, then drone index
                     (all drones of one tick are consecutive rows); ``t`` absolute show time (s),
                     ``drone`` the 0-based drone index (names in manifest.json), positions m,
                     velocities m/s, accelerations m/s^2, printed with 6 decimals
    setpoints.npz    ``t`` (T,), ``position``/``velocity``/``acceleration`` (T, N, 3) float64,
                     ``names`` (N,) str, ``rate_hz`` (), ``unverified`` () bool, ``metadata`` () JSON str
    manifest.json    rate, sample count, names, files, ``unverified`` flag
    UNVERIFIED       only for unverified exports

Sample times are ``t_k = start + k / rate_hz`` for ``k = 0 .. floor((end - start) * rate_hz)``:
a uniform grid, so the last sample is the last tick at or before ``end`` (``end`` itself when the
duration is a whole number of ticks). Values come straight from ``choreo.evaluate`` (derivatives
from coefficients, no finite differences).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import PRODUCER, atomic_directory, check_destination
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    drone_names,
    dumps_json,
    generator,
)
from swarmchoreo.export._fit import ChoreographyLike

__all__ = ["SETPOINTS_HEADER", "SetpointsExport", "write_setpoints"]

SETPOINTS_HEADER = "t,drone,x,y,z,vx,vy,vz,ax,ay,az"
_FORMATS = ("csv", "npz")


@dataclass(frozen=True)
class SetpointsExport:
    """Result of :func:`write_setpoints`: where the files are, the rate (Hz), T samples of N drones."""

    out_dir: Path
    csv: Path | None
    npz: Path | None
    manifest: Path
    rate_hz: float
    n_samples: int
    n_drones: int
    start: float
    end: float
    unverified: bool

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "csv": None if self.csv is None else str(self.csv),
                "npz": None if self.npz is None else str(self.npz), "rate_hz": self.rate_hz,
                "n_samples": self.n_samples, "n_drones": self.n_drones, "start": self.start, "end": self.end,
                "unverified": self.unverified}


def sample_times(start: float, end: float, rate_hz: float) -> np.ndarray:
    """The uniform tick times (T,) of the stream (see the module doc)."""
    count = math.floor((end - start) * rate_hz + 1e-9) + 1
    return np.asarray(start + np.arange(count) / rate_hz)


def write_setpoints(
    choreo: ChoreographyLike,
    out_dir: str | os.PathLike[str],
    *,
    rate_hz: float = 100.0,
    unverified: bool = False,
    formats: Sequence[str] = _FORMATS,
    names: Sequence[str] | None = None,
    overwrite: bool = False,
    chunk: int = 2000,
) -> SetpointsExport:
    """Write the setpoint stream of ``choreo`` at ``rate_hz`` into the directory ``out_dir``.

    ``formats`` picks any of ``"csv"`` and ``"npz"`` (default both). ``names`` label the drones in
    the manifest and NPZ (default cf01, cf02, ...). ``unverified=True`` marks the export (manifest
    and NPZ flag, UNVERIFIED file). Written atomically; an existing non-empty ``out_dir`` raises
    OutputExistsError unless ``overwrite``. ``chunk`` is the number of ticks evaluated at a time.
    """
    n, start, end = check_choreography(choreo)
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise ExportError(f"rate_hz must be a number, got {rate_hz!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise ExportError(f"rate_hz must be positive, got {rate_hz!r}")
    fmts = tuple(dict.fromkeys(str(f).lower() for f in formats))
    unknown = [f for f in fmts if f not in _FORMATS]
    if unknown or not fmts:
        raise ExportError(f"formats must be a non-empty subset of {list(_FORMATS)}, got {list(formats)}")
    ids = drone_names(n, names)
    dest = check_destination(out_dir, overwrite=overwrite, directory=True, marker="manifest.json")
    t = sample_times(start, end, rate)
    n_t = t.size

    meta = {
        "format": "swarmchoreo-setpoints",
        "producer": PRODUCER,
        "generator": generator(),
        "choreography": choreography_name(choreo),
        "unverified": bool(unverified),
        "rate_hz": rate,
        "n_samples": int(n_t),
        "n_drones": n,
        "start": start,
        "end": end,
        "time": "absolute show time, seconds; t_k = start + k / rate_hz",
        "units": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2"},
        "names": ids,
        "csv": {"file": "setpoints.csv", "header": SETPOINTS_HEADER, "layout": "one row per tick and drone, "
                "ordered by t then drone index"} if "csv" in fmts else None,
        "npz": {"file": "setpoints.npz", "arrays": {"t": "(T,)", "position": "(T, N, 3)", "velocity": "(T, N, 3)",
                "acceleration": "(T, N, 3)", "names": "(N,)"}} if "npz" in fmts else None,
    }
    with atomic_directory(dest, overwrite=overwrite) as tmp:
        pos = np.empty((n_t, n, 3))
        vel = np.empty((n_t, n, 3))
        acc = np.empty((n_t, n, 3))
        for lo in range(0, n_t, chunk):
            tt = t[lo:lo + chunk]
            for arr, k in ((pos, 0), (vel, 1), (acc, 2)):
                arr[lo:lo + chunk] = np.asarray(choreo.evaluate(tt, derivative=k), dtype=float)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
            raise ExportError("the choreography evaluates to non-finite values; nothing written")
        csv_path = npz_path = None
        if "csv" in fmts:
            csv_path = dest / "setpoints.csv"
            with open(tmp / "setpoints.csv", "w", encoding="utf-8", newline="\n") as fh:
                fh.write(SETPOINTS_HEADER + "\n")
                drone_col = np.arange(n)
                for lo in range(0, n_t, chunk):
                    hi = min(lo + chunk, n_t)
                    rows = hi - lo
                    block = np.empty((rows * n, 11))
                    block[:, 0] = np.repeat(t[lo:hi], n)
                    block[:, 1] = np.tile(drone_col, rows)
                    block[:, 2:5] = pos[lo:hi].reshape(-1, 3)
                    block[:, 5:8] = vel[lo:hi].reshape(-1, 3)
                    block[:, 8:11] = acc[lo:hi].reshape(-1, 3)
                    buf = io.StringIO()
                    np.savetxt(buf, block, fmt=["%.6f", "%d"] + ["%.6f"] * 9, delimiter=",")
                    fh.write(buf.getvalue())
        if "npz" in fmts:
            npz_path = dest / "setpoints.npz"
            with open(tmp / "setpoints.npz", "wb") as fh:
                np.savez(
                    fh, t=t, position=pos, velocity=vel, acceleration=acc, names=np.array(ids),
                    rate_hz=np.float64(rate), unverified=np.bool_(unverified),
                    metadata=np.array(dumps(meta, indent=None)),
                )
        (tmp / "manifest.json").write_text(dumps_json(meta), encoding="utf-8")
        if unverified:
            (tmp / "UNVERIFIED").write_text(UNVERIFIED_TEXT, encoding="utf-8")
    return SetpointsExport(
        out_dir=dest, csv=csv_path, npz=npz_path, manifest=dest / "manifest.json", rate_hz=rate, n_samples=int(n_t),
        n_drones=n, start=start, end=end, unverified=bool(unverified),
    )
