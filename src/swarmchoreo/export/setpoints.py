"""Setpoint stream export: the full-state setpoints of every drone at a fixed rate, and a script
that streams them with Crazyswarm2's ``cmdFullState``.

What a central computer streams to the drones at a fixed rate (as in the paper's experiments,
where desired positions were sent by radio to each drone's onboard controller). Each tick carries
what ``cmdFullState(pos, vel, acc, yaw, omega)`` takes: position, velocity, acceleration of the
command, yaw (0 rad: the shows do not turn the drones) and the body rates ``omega`` from the
differential-flatness map, as the firmware's trajectory evaluation and Crazyswarm2's
``crazyflie_py/uav_trajectory.py: Polynomial4D.eval`` compute them: ``thrust = acc + (0, 0, 9.81)``,
``z_b = thrust / |thrust|``, ``y_b = z_b x (cos yaw, sin yaw, 0)`` normalized, ``x_b = y_b x z_b``,
``h = (jerk - (jerk . z_b) z_b) / |thrust|``, ``omega = (-h . y_b, h . x_b, z_b[2] dyaw)``. Beside
the command, the desired motion (what the audience should see) at the same ticks, so tracking can
be measured against the plan's own intent.

Output directory layout::

    setpoints.csv    one file for the whole swarm, long format, header
                     ``t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw,wx,wy,wz,x_desired,y_desired,z_desired``;
                     rows ordered by time, then drone index (all drones of one tick are consecutive
                     rows); ``t`` absolute show time (s), ``drone`` the 0-based drone index (names in
                     manifest.json), m, m/s, m/s^2, rad, rad/s, printed with 6 decimals
    setpoints.npz    ``t`` (T,), ``position``/``velocity``/``acceleration``/``omega`` (T, N, 3),
                     ``yaw`` (T, N), ``desired_position`` (T, N, 3) float64, ``names`` (N,) str,
                     ``rate_hz`` (), ``unverified`` () bool, ``metadata`` () JSON str
    stream.py        streams setpoints.npz with Crazyswarm2's Python API; ``--dry-run``
    manifest.json    rate, sample count, names, files, errors after the packet's rounding, ``unverified``
    UNVERIFIED       only for unverified exports

Sample times are ``t_k = start + k / rate_hz`` for ``k = 0 .. floor((end - start) * rate_hz)``:
a uniform grid, so the last sample is the last tick at or before ``end`` (``end`` itself when the
duration is a whole number of ticks). Values come straight from ``choreo.evaluate`` (derivatives
from coefficients, no finite differences).

The full-state packet (crazyflie_cpp ``crtpFullStateSetpointRequest``) stores position, velocity
and acceleration as int16 thousandths (mm, mm/s, mm/s^2) and body rates in mrad/s, converting
``1000 * value`` by C++ truncation; stream.py therefore sends each value as its nearest thousandth
plus 0.4 thousandths away from zero, so the truncation lands on the nearest thousandth, and the
manifest states the position error that rounding leaves.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import atomic_directory, check_destination
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.types import MEMORY_BUDGET
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    desired_motion,
    drone_names,
    dumps_json,
    generator,
    manifest_head,
)
from swarmchoreo.export._fit import ChoreographyLike
from swarmchoreo.export._scripts import STREAM_SCRIPT, render

__all__ = ["CONSUMER_SETPOINTS", "GRAVITY", "SETPOINTS_HEADER", "SetpointsExport", "flatness_omega",
           "write_setpoints"]

SETPOINTS_HEADER = "t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw,wx,wy,wz,x_desired,y_desired,z_desired"
_FORMATS = ("csv", "npz")
#: The setpoint path that flies the stream: full-state setpoints (position, velocity, acceleration, rates).
CONSUMER_SETPOINTS = "full"
#: Gravity of the flatness map, m/s^2 (the value of crazyflie_py/uav_trajectory.py).
GRAVITY = 9.81
LAND_CLEARANCE = 0.05
"""Land command target above each drone's final height, m (as the Crazyswarm2 export)."""


def flatness_omega(acc: np.ndarray, jerk: np.ndarray, yaw: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """Body rates (..., 3) rad/s of a multirotor following acceleration ``acc`` and jerk ``jerk``
    (..., 3) with yaw ``yaw`` and yaw rate ``yaw_rate`` (...), by Crazyswarm2's
    ``uav_trajectory.py: Polynomial4D.eval`` (see the module doc). Undefined in free fall
    (``acc = (0, 0, -g)``): ExportError."""
    thrust = acc + np.array([0.0, 0.0, GRAVITY])
    norm = np.linalg.norm(thrust, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ExportError("the command reaches free fall (acceleration -g): no body rates there")
    z_b = thrust / norm
    x_w = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    y_b = np.cross(z_b, x_w)
    y_b = y_b / np.linalg.norm(y_b, axis=-1, keepdims=True)
    x_b = np.cross(y_b, z_b)
    h = (jerk - np.sum(jerk * z_b, axis=-1, keepdims=True) * z_b) / norm
    omega = np.stack([-np.sum(h * y_b, axis=-1), np.sum(h * x_b, axis=-1), z_b[..., 2] * yaw_rate], axis=-1)
    return np.asarray(omega + 0.0)  # no negative zeros in the files


def packet_values(v: np.ndarray) -> np.ndarray:
    """What stream.py sends for values ``v``: the nearest thousandth plus 0.4 thousandths away from
    zero, so the full-state packet's truncation of ``1000 * value`` keeps the nearest thousandth."""
    k = np.round(np.asarray(v, dtype=float) * 1000.0)
    return np.asarray((k + 0.4 * np.sign(k)) / 1000.0)


@dataclass(frozen=True)
class SetpointsExport:
    """Result of :func:`write_setpoints`: where the files are, the rate (Hz), T samples of N drones,
    the stream script (written with the NPZ), the largest position error (m) after the full-state
    packet's millimetre rounding, and the largest body rate (rad/s)."""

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
    script: Path | None = None
    max_error_after_rounding: float = 0.0
    max_omega: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "csv": None if self.csv is None else str(self.csv),
                "npz": None if self.npz is None else str(self.npz), "rate_hz": self.rate_hz,
                "n_samples": self.n_samples, "n_drones": self.n_drones, "start": self.start, "end": self.end,
                "unverified": self.unverified, "script": None if self.script is None else str(self.script),
                "max_error_after_rounding_m": self.max_error_after_rounding, "max_omega_rad_s": self.max_omega}


def sample_times(start: float, end: float, rate_hz: float) -> np.ndarray:
    """The uniform tick times (T,) of the stream (see the module doc)."""
    count = math.floor((end - start) * rate_hz + 1e-9) + 1
    return np.asarray(start + np.arange(count) / rate_hz)


def _landing(choreo: ChoreographyLike, t: np.ndarray, pos: np.ndarray) -> tuple[float, np.ndarray]:
    """(show time at which stream.py stops streaming and lands, per-drone land heights): the first
    tick after which every drone of the final landing segment stays within ``LAND_CLEARANCE`` of
    its final height (the last tick if the show does not end with a landing)."""
    heights = pos[-1, :, 2] + LAND_CLEARANCE
    segs = list(getattr(choreo, "segments", ()))
    if not segs or getattr(segs[-1], "kind", None) != "landing":
        return float(t[-1]), heights
    inside = t >= float(segs[-1].start)
    above = np.flatnonzero(inside & np.any(pos[:, :, 2] > heights[None, :], axis=1))
    k = min(int(above[-1]) + 1, t.size - 1) if above.size else int(np.flatnonzero(inside)[0])
    return float(t[k]), heights


SAMPLE_BYTES = 6 * 3 * 8 + 8 + 3 * 4
"""Bytes held per tick and drone while the stream is written: position, velocity, acceleration, body
rates, desired position and the received packet (float64 triples), yaw, and the float32 packet."""


def check_budget(n_drones: int, start: float, end: float, rate_hz: float = 100.0) -> int:
    """The bytes a stream of ``n_drones`` over ``[start, end]`` at ``rate_hz`` holds while it is written
    (``SAMPLE_BYTES`` per tick and drone); :class:`~swarmchoreo.core.errors.ExportError` naming the
    estimate when that is more than :data:`~swarmchoreo.core.types.MEMORY_BUDGET`."""
    need = (math.floor((end - start) * rate_hz + 1e-9) + 1) * int(n_drones) * SAMPLE_BYTES
    if need > MEMORY_BUDGET:
        raise ExportError(
            f"the setpoint stream of {n_drones} drones over {end - start:g} s at {rate_hz:g} Hz needs about "
            f"{need / 2**30:.1f} GiB of memory (budget {MEMORY_BUDGET / 2**30:g} GiB) and files as large: export "
            "it as crazyswarm or skyc (fitted pieces, a few kB per drone), or stream a shorter show"
        )
    return need


def write_setpoints(
    choreo: ChoreographyLike,
    out_dir: str | os.PathLike[str],
    *,
    rate_hz: float = 100.0,
    unverified: bool = False,
    evidence: Mapping[str, Any] | None = None,
    formats: Sequence[str] = _FORMATS,
    names: Sequence[str] | None = None,
    overwrite: bool = False,
    chunk: int = 2000,
) -> SetpointsExport:
    """Write the full-state setpoint stream of ``choreo`` (the command) at ``rate_hz`` into the
    directory ``out_dir``, with the desired motion beside it (``choreo.choreography`` for a
    commanded show, else ``choreo`` itself).

    ``formats`` picks any of ``"csv"`` and ``"npz"`` (default both); stream.py is written with the
    NPZ, which it reads. ``names`` label the drones in the manifest and NPZ (default cf01, cf02,
    ...). ``unverified=True`` marks the export (manifest and NPZ flag, UNVERIFIED file, a refusal in
    stream.py). Written atomically; an existing non-empty ``out_dir`` raises OutputExistsError
    unless ``overwrite``. ``chunk`` is the number of ticks evaluated at a time. A stream that would
    hold more than :data:`~swarmchoreo.core.types.MEMORY_BUDGET` (``SAMPLE_BYTES`` per tick and
    drone) is refused before any work (ExportError, naming the estimate).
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
    check_budget(n, start, end, rate)
    t = sample_times(start, end, rate)
    n_t = t.size
    desired_source: Any = desired_motion(choreo)

    pos = np.empty((n_t, n, 3))
    vel = np.empty((n_t, n, 3))
    acc = np.empty((n_t, n, 3))
    omega = np.empty((n_t, n, 3))
    desired = np.empty((n_t, n, 3))
    yaw = np.zeros((n_t, n))
    for lo in range(0, n_t, chunk):
        tt = t[lo:lo + chunk]
        for arr, k in ((pos, 0), (vel, 1), (acc, 2)):
            arr[lo:lo + chunk] = np.asarray(choreo.evaluate(tt, derivative=k), dtype=float)
        jerk = np.asarray(choreo.evaluate(tt, derivative=3), dtype=float)
        # yaw is held at 0: no yaw rate
        omega[lo:lo + chunk] = flatness_omega(acc[lo:lo + chunk], jerk, yaw[lo:lo + chunk],
                                              np.zeros_like(yaw[lo:lo + chunk]))
        desired[lo:lo + chunk] = np.asarray(desired_source.evaluate(tt, derivative=0), dtype=float)
    if not all(np.all(np.isfinite(a)) for a in (pos, vel, acc, omega, desired)):
        raise ExportError("the choreography evaluates to non-finite values; nothing written")
    # What the drones receive: stream.py's values truncated to thousandths by the full-state packet.
    received = np.trunc(np.float32(1000.0) * packet_values(pos).astype(np.float32)) / 1000.0
    rounding = float(np.linalg.norm(received - pos, axis=-1).max())
    max_omega = float(np.linalg.norm(omega, axis=-1).max())
    land_at, land_heights = _landing(choreo, t, pos)

    meta = {
        **manifest_head("swarmchoreo-setpoints", choreo, unverified=unverified, evidence=evidence,
                        consumer=CONSUMER_SETPOINTS),
        "rate_hz": rate,
        "n_samples": int(n_t),
        "time": "absolute show time, seconds; t_k = start + k / rate_hz",
        "units": {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "yaw": "rad", "omega": "rad/s",
                  "desired_position": "m"},
        "omega": "body rates from the differential-flatness map (crazyflie_py uav_trajectory.py), g = 9.81 m/s^2",
        "desired": "the plan's desired motion at the same ticks (the command is compensated for tracking lag)",
        "max_omega_rad_s": max_omega,
        "max_error_after_rounding_m": rounding,
        "rounding": "full-state packet: int16 thousandths by truncation, values sent as nearest thousandth "
                    "+ 0.4 thousandths away from zero (stream.py)",
        "landing": {"land_at": land_at, "heights_m": [float(h) for h in land_heights],
                    "clearance_m": LAND_CLEARANCE},
        "names": ids,
        "csv": {"file": "setpoints.csv", "header": SETPOINTS_HEADER, "layout": "one row per tick and drone, "
                "ordered by t then drone index"} if "csv" in fmts else None,
        "npz": {"file": "setpoints.npz", "arrays": {"t": "(T,)", "position": "(T, N, 3)", "velocity": "(T, N, 3)",
                "acceleration": "(T, N, 3)", "yaw": "(T, N)", "omega": "(T, N, 3)",
                "desired_position": "(T, N, 3)", "names": "(N,)"}} if "npz" in fmts else None,
        "script": "stream.py" if "npz" in fmts else None,
    }
    with atomic_directory(dest, overwrite=overwrite) as tmp:
        csv_path = npz_path = script_path = None
        if "csv" in fmts:
            csv_path = dest / "setpoints.csv"
            with open(tmp / "setpoints.csv", "w", encoding="utf-8", newline="\n") as fh:
                fh.write(SETPOINTS_HEADER + "\n")
                drone_col = np.arange(n)
                for lo in range(0, n_t, chunk):
                    hi = min(lo + chunk, n_t)
                    rows = hi - lo
                    block = np.empty((rows * n, 18))
                    block[:, 0] = np.repeat(t[lo:hi], n)
                    block[:, 1] = np.tile(drone_col, rows)
                    block[:, 2:5] = pos[lo:hi].reshape(-1, 3)
                    block[:, 5:8] = vel[lo:hi].reshape(-1, 3)
                    block[:, 8:11] = acc[lo:hi].reshape(-1, 3)
                    block[:, 11] = yaw[lo:hi].reshape(-1)
                    block[:, 12:15] = omega[lo:hi].reshape(-1, 3)
                    block[:, 15:18] = desired[lo:hi].reshape(-1, 3)
                    buf = io.StringIO()
                    np.savetxt(buf, block, fmt=["%.6f", "%d"] + ["%.6f"] * 16, delimiter=",")
                    fh.write(buf.getvalue())
        if "npz" in fmts:
            npz_path = dest / "setpoints.npz"
            with open(tmp / "setpoints.npz", "wb") as fh:
                np.savez(
                    fh, t=t, position=pos, velocity=vel, acceleration=acc, yaw=yaw, omega=omega,
                    desired_position=desired, names=np.array(ids), rate_hz=np.float64(rate),
                    unverified=np.bool_(unverified), metadata=np.array(dumps(meta, indent=None)),
                )
            script_path = dest / "stream.py"
            (tmp / "stream.py").write_text(_stream_text(choreography_name(choreo), ids, rate, start, end, land_at,
                                                        land_heights, pos[0], unverified), encoding="utf-8")
        (tmp / "manifest.json").write_text(dumps_json(meta), encoding="utf-8")
        if unverified:
            (tmp / "UNVERIFIED").write_text(UNVERIFIED_TEXT, encoding="utf-8")
    return SetpointsExport(
        out_dir=dest, csv=csv_path, npz=npz_path, manifest=dest / "manifest.json", rate_hz=rate, n_samples=int(n_t),
        n_drones=n, start=start, end=end, unverified=bool(unverified), script=script_path,
        max_error_after_rounding=rounding, max_omega=max_omega,
    )


def _stream_text(title: str, names: Sequence[str], rate: float, start: float, end: float, land_at: float,
                 land_heights: np.ndarray, first: np.ndarray, unverified: bool) -> str:
    heights = "\n".join(f"    {name!r}: {round(float(land_heights[i]), 4)!r}," for i, name in enumerate(names))
    starts = "\n".join(f"    {name!r}: ({float(first[i, 0])!r}, {float(first[i, 1])!r}, {float(first[i, 2])!r}),"
                       for i, name in enumerate(names))
    values = {
        "@TITLE@": repr(title), "@N@": str(len(names)), "@DURATION@": f"{end - start:.3f}",
        "@GENERATOR@": generator(), "@RATE@": repr(rate), "@UNVERIFIED@": repr(bool(unverified)),
        "@RUN_FLAG@": " --unverified-ok" if unverified else "", "@LAND_AT@": repr(float(land_at)),
        "@LAND_HEIGHTS@": heights, "@LAND_CLEARANCE@": repr(LAND_CLEARANCE), "@START_POSITIONS@": starts,
    }
    return render(STREAM_SCRIPT, values)
