"""cflib export: each drone's command as the Crazyflie firmware's compressed trajectory, flown with
Bitcraze's own Python library (``cflib``, on the package index), with no ROS.

Output directory layout::

    show.json       per drone: name, radio uri, start position, land height and, per upload, its
                    compressed trajectory (start point and Bezier segments on the mm / ms grids)
    fly_cflib.py    uploads the trajectories and flies the show with cflib; ``--dry-run``, ``--log``
    manifest.json   sizes, errors, uploads, start scheme, landing, evidence; ``unverified`` flag
    UNVERIFIED      only for unverified exports (fly_cflib.py then refuses without --unverified-ok)

The format (crazyflie-firmware ``pptraj_compressed.c``; cflib ``mem/trajectory_memory.py``:
``CompressedStart``, ``CompressedSegment``): a start point (int16 x, y, z in mm, int16 yaw in
0.1 degree, 8 bytes), then segments of a type byte (2 bits per axis: 0, 1, 3 or 7 control points), a
uint16 duration in ms and the int16 control points in mm (3 + 2 per point bytes). A segment's first
control point is the end of the previous one; an axis with 0 points holds, with 1 it is a line,
with 3 a cubic Bezier. The firmware ends the trajectory at the first segment that lasts 0 ms: cflib
writes none, so fly_cflib.py appends one (3 bytes) to every upload, or stale bytes of an earlier,
longer upload would be flown as more segments. cflib encodes coordinates with ``int(x * 1000)`` and
durations with ``int(d * 1000)``, so every value in show.json is the double whose truncation is
its millimetre or millisecond (:func:`~swarmchoreo.export._fit.grid_values`).

The fit is the ``.skyc`` one (:func:`~swarmchoreo.export._fit.fit_pieces`, cubic, keyframes on the
1 ms grid, control points on the mm grid, every drone within ``max_error`` of the command after the
rounding), with segments up to :data:`MAX_SEGMENT_SECONDS`; an axis whose segment is constant, or a
line with evenly spaced points, on the mm grid is stored with 0 or 1 point (the same curve).

Uploads: the trajectory memory holds :data:`TRAJECTORY_MEMORY_BYTES`. Where every drone's whole show
fits it (the built-in show does), each drone gets one upload and the show has no boundary. Otherwise
the show is split at common boundaries, placed where the fastest drone is slowest, into parts that
alternate between two regions of :data:`REGION_BYTES` (trajectory ids 1 and 2 at byte offsets 0
and 2048); each part is uploaded while the previous one flies and starts at its show time: the
next part starts where the previous one ends (the same millimetre), so a start on time hands over
in flight.

Starts: cflib has no broadcast (the firmware has one, cflib does not send it), so fly_cflib.py
starts every drone over its own link, all links in parallel threads, with ``relative_position=False``:
each drone flies its part in absolute coordinates whatever its placement. Show time is wall time
since the first start; every start is scheduled on that clock (no drift). A drone whose start comes
``d`` ms off runs ``d`` ms off until its next start: off the plan by at most its speed times ``d``
(``error_per_ms_of_start_error_m``); the script prints the spread of every start's send times.
Landing as fly.py: ``land()`` to 5 cm above each drone's final height when the planned descent
reaches it, then ``stop()``.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import atomic_directory, check_destination
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    drone_names,
    dumps_json,
    manifest_head,
    radio_uris,
)
from swarmchoreo.export._fit import (
    LAND_CLEARANCE,
    MILLIMETRE,
    MS_GRID,
    ChoreographyLike,
    DroneFit,
    bezier_to_tau,
    choose_part_bounds,
    fit_pieces,
    grid_breaks,
    grid_values,
    landing,
    max_speed,
    piece_errors,
    pieces_per_part,
    tau_to_bezier,
)
from swarmchoreo.export._scripts import FLY_CFLIB_SCRIPT, POSE_FREQUENCY_HZ, render

__all__ = ["CONSUMER_SETPOINTS", "REGION_BYTES", "TRAJECTORY_MEMORY_BYTES", "CflibDrone", "CflibExport", "CflibPart",
           "write_cflib"]

#: The firmware's trajectory memory (``crtp_commander_high_level.c: TRAJECTORY_MEMORY_SIZE``), bytes.
TRAJECTORY_MEMORY_BYTES = 4096
#: A split show's two memory regions (trajectory ids 1 and 2 at byte offsets 0 and REGION_BYTES).
REGION_BYTES = TRAJECTORY_MEMORY_BYTES // 2
TRAJECTORY_IDS = (1, 2)
START_BYTES = 8
END_BYTES = 3
"""The start point, and the 0 ms segment that ends a trajectory (fly_cflib.py appends it), bytes."""
SEGMENT_HEADER_BYTES = 3
POINT_BYTES = 2
MAX_SEGMENT_SECONDS = 60.0
"""Longest segment written, s (the format's uint16 milliseconds allow 65.535 s)."""
CUBIC_SEGMENT_BYTES = SEGMENT_HEADER_BYTES + 3 * 3 * POINT_BYTES
"""The largest segment written: a cubic on every axis, no yaw."""
INT16_MM = 32767
"""The largest coordinate the format stores, mm."""
#: The setpoint path that flies this export: the firmware's high-level commander.
CONSUMER_SETPOINTS = "full"


@dataclass(frozen=True)
class CflibPart:
    """One upload: show times ``[start, end]`` (s), its trajectory id and byte offset, and the fastest
    drone's planned speed over it (m/s, every 10 ms): a start ``d`` ms off leaves a drone up to
    ``max_speed * d`` mm off the plan until the next start."""

    index: int
    start: float
    end: float
    trajectory_id: int
    offset: int
    max_speed: float

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "start": self.start, "end": self.end, "duration": self.end - self.start,
                "trajectory_id": self.trajectory_id, "offset": self.offset, "max_speed_m_s": self.max_speed,
                "error_per_ms_of_start_error_m": self.max_speed * 1e-3}


@dataclass(frozen=True)
class CflibDrone:
    """Per drone: name, radio uri, start position (m), segments in all, bytes per upload (start point
    and end segment included) and the largest sampled error against the command after the rounding (m)."""

    name: str
    uri: str
    start_position: tuple[float, float, float]
    segments: int
    bytes_per_part: tuple[int, ...]
    max_error: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "uri": self.uri, "start_position": list(self.start_position),
                "segments": self.segments, "bytes_per_part": list(self.bytes_per_part),
                "max_error_m": self.max_error}


@dataclass(frozen=True)
class CflibExport:
    """Result of :func:`write_cflib`: the directory, per drone and per part figures, the largest error
    (m, after the mm / ms rounding) and the requested bound."""

    out_dir: Path
    drones: tuple[CflibDrone, ...]
    parts: tuple[CflibPart, ...]
    max_error: float
    tolerance: float
    unverified: bool
    manifest: Path
    script: Path
    files: tuple[Path, ...] = field(default=())

    @property
    def max_bytes(self) -> int:
        return max(max(d.bytes_per_part) for d in self.drones)


@dataclass(frozen=True)
class _Stored:
    """One drone's curve as stored: keyframes ``breaks`` (s), the cubic's control points ``ctrl``
    (P, 4, 3, whole mm), which axes of which segments are stored as a line ``line`` (P, 3) and the
    largest sampled error of the stored curve against the command ``max_error`` (m)."""

    breaks: np.ndarray
    ctrl: np.ndarray
    line: np.ndarray
    max_error: float


def _stored(choreo: ChoreographyLike, drone: int, fit: DroneFit, max_error: float, sample_step: float) -> _Stored:
    """The fit as the format stores it. An axis of a segment whose inner points are the rounded
    thirds of a line is stored as that line (one point instead of three) where the stored curve
    stays within ``max_error`` of the command (measured: the line is not the rounded cubic)."""
    ctrl = np.round(tau_to_bezier(fit.coeffs) / MILLIMETRE).astype(np.int64)  # (P, 4, 3)
    p0, p1, p2, p3 = (ctrl[:, k, :] for k in range(4))
    line = (p1 == np.round((2 * p0 + p3) / 3)) & (p2 == np.round((p0 + 2 * p3) / 3)) & ~((p0 == p3) & (p1 == p0)
                                                                                            & (p2 == p0))
    exact = ctrl.astype(float)
    exact[:, 1] = np.where(line, (2 * p0 + p3) / 3, p1)
    exact[:, 2] = np.where(line, (p0 + 2 * p3) / 3, p2)
    dr = np.full(fit.n_pieces, drone, dtype=np.intp)

    def errors(points: np.ndarray) -> np.ndarray:
        return piece_errors(choreo, dr, fit.breaks[:-1], fit.breaks[1:], bezier_to_tau(points * MILLIMETRE),
                            sample_step=sample_step)

    err = errors(exact)
    worse = err > max_error
    if worse.any():  # those segments keep their cubic, which the fit measured
        line[worse] = False
        err = errors(np.where(line[:, None, :], exact, ctrl.astype(float)))
    return _Stored(fit.breaks, ctrl, line, float(err.max()) if err.size else 0.0)


def _axis_points(points: np.ndarray, line: bool) -> list[int]:
    """An axis of one cubic segment (4 control points, whole mm) as the format stores it: [] when
    constant, [end] when a line, else the three last."""
    p0, p1, p2, p3 = (int(v) for v in points)
    if p0 == p1 == p2 == p3:
        return []
    return [p3] if line else [p1, p2, p3]


_Segment = tuple[int, list[int], list[int], list[int]]
"""One stored segment: its duration (ms) and the x, y, z points it stores (mm; no yaw)."""


def _encoded(stored: _Stored, lo: float, hi: float, origin: float) -> tuple[list[int], list[_Segment], int]:
    """One drone's upload over ``[lo, hi]``: its start point (mm), its segments and its size in bytes
    (start point and end segment included)."""
    mids = 0.5 * (stored.breaks[:-1] + stored.breaks[1:])
    sel = np.flatnonzero((mids > lo) & (mids < hi))
    ms = np.round((stored.breaks - origin) / MS_GRID).astype(np.int64)
    def axis(p: int, ax: int) -> list[int]:
        return _axis_points(stored.ctrl[p, :, ax], bool(stored.line[p, ax]))

    segments: list[_Segment] = [(int(ms[p + 1] - ms[p]), axis(p, 0), axis(p, 1), axis(p, 2)) for p in sel.tolist()]
    size = START_BYTES + END_BYTES + sum(SEGMENT_HEADER_BYTES + POINT_BYTES * (len(x) + len(y) + len(z))
                                         for _, x, y, z in segments)
    return [int(v) for v in stored.ctrl[sel[0], 0]], segments, size


def _as_cflib_values(start_mm: list[int], segments: list[_Segment]) -> dict[str, Any]:
    """show.json's record of one upload: metres and seconds whose ``int(x * 1000)`` (cflib's encoding)
    is the millimetre or millisecond."""

    def m(values: Sequence[int]) -> list[float]:
        return [float(v) for v in grid_values(np.asarray(values, dtype=np.int64))] if len(values) else []

    return {"start": [*m(start_mm), 0.0],
            "segments": [[m([ms])[0], m(x), m(y), m(z), []] for ms, x, y, z in segments]}


def _fit_with_parts(choreo: ChoreographyLike, *, max_error: float, names: Sequence[str], sample_step: float,
                    ) -> tuple[list[_Stored], list[float]]:
    """Fit every drone and plan the uploads: (stored curves, part boundaries). One upload where every drone's
    show fits the memory, else parts of at most ``budget`` segments per drone (the largest segment's
    size bounds each part's bytes within a region), boundaries where the swarm is slowest."""
    start, end = float(choreo.start), float(choreo.end)
    base = grid_breaks(choreo, MAX_SEGMENT_SECONDS)
    cache: dict[Any, Any] = {}
    fits = fit_pieces(choreo, base, max_error=max_error, sample_step=sample_step, grid=MS_GRID, drone_names=names,
                      degree=3, quantum=MILLIMETRE, cache=cache)
    stored = [_stored(choreo, d, f, max_error, sample_step) for d, f in enumerate(fits)]
    if all(_encoded(st, start, end, start)[2] <= TRAJECTORY_MEMORY_BYTES for st in stored):
        return stored, [start, end]
    budget = (REGION_BYTES - START_BYTES - END_BYTES) // CUBIC_SEGMENT_BYTES
    for cap in range(budget, 0, -1):
        bounds = choose_part_bounds(choreo, fits, cap)
        bounds = [start, *[start + round((b - start) / MS_GRID) * MS_GRID for b in bounds[1:-1]], end]
        merged = np.unique(np.concatenate([base, bounds]))
        refit = fit_pieces(choreo, merged, max_error=max_error, sample_step=sample_step, grid=MS_GRID,
                           drone_names=names, degree=3, quantum=MILLIMETRE, cache=cache)
        if all(max(pieces_per_part(f, bounds)) <= budget for f in refit):
            return [_stored(choreo, d, f, max_error, sample_step) for d, f in enumerate(refit)], bounds
    raise ExportError(f"cannot split the show into uploads of at most {budget} segments per drone")  # pragma: no cover


def write_cflib(
    choreo: ChoreographyLike,
    out_dir: str | os.PathLike[str],
    *,
    unverified: bool = False,
    evidence: Mapping[str, Any] | None = None,
    max_error: float = 1e-3,
    names: Sequence[str] | None = None,
    uris: Sequence[str] | None = None,
    overwrite: bool = False,
    sample_step: float = 0.01,
    music_offset: float | None = None,
) -> CflibExport:
    """Write a cflib export of ``choreo`` (the command) into the directory ``out_dir`` (see the module
    doc). ``max_error`` (m) bounds each drone's position error against ``choreo.evaluate`` after the
    mm / ms rounding, sampled every ``sample_step`` s. ``names`` default to cf01, cf02, ...; ``uris``
    to :func:`~swarmchoreo.export._common.default_uri`. ``music_offset`` (s, show time at which
    the song starts) makes the script print the wall-clock instant to start the song. Written
    atomically; an existing non-empty ``out_dir`` raises OutputExistsError unless ``overwrite``."""
    n, start, end = check_choreography(choreo)
    if not (np.isfinite(max_error) and max_error > 0.5 * np.sqrt(3) * MILLIMETRE):
        raise ExportError(f"max_error must exceed {0.5 * np.sqrt(3):.3f} mm (the millimetre grid alone moves a "
                          f"point that far), got {max_error!r}")
    if end - start < MS_GRID:
        raise ExportError(f"the show lasts {end - start:.3g} s, shorter than the format's 1 ms resolution")
    ids = drone_names(n, names)
    radio = radio_uris(n, uris)
    dest = check_destination(out_dir, overwrite=overwrite, directory=True, marker="manifest.json")

    stored, bounds = _fit_with_parts(choreo, max_error=max_error, names=ids, sample_step=sample_step)
    multi = len(bounds) > 2
    parts = tuple(
        CflibPart(index=k, start=float(a), end=float(b), trajectory_id=TRAJECTORY_IDS[k % 2] if multi else 1,
                  offset=(k % 2) * REGION_BYTES if multi else 0,
                  max_speed=float(max_speed(choreo, np.append(np.arange(a, b, 0.01), b)).max()))
        for k, (a, b) in enumerate(itertools.pairwise(bounds))
    )
    at_ends = np.asarray(choreo.evaluate(np.array([start, end]), derivative=0), dtype=float)
    land_at, land_heights = landing(choreo, at_ends[1])
    drones_json: list[dict[str, Any]] = []
    drones: list[CflibDrone] = []
    for d, st in enumerate(stored):
        uploads, sizes = [], []
        for part in parts:
            start_mm, segments, size = _encoded(st, part.start, part.end, start)
            limit = REGION_BYTES if multi else TRAJECTORY_MEMORY_BYTES
            if size > limit:
                raise ExportError(f"internal: {ids[d]} part {part.index} needs {size} bytes")  # pragma: no cover
            if max(max(abs(v) for v in start_mm),
                   max((abs(v) for _, *axes in segments for axis in axes for v in axis), default=0)) > INT16_MM:
                raise ExportError(f"{ids[d]} flies beyond {INT16_MM / 1000:g} m of the origin, which the "
                                  "Crazyflie's compressed trajectories cannot store: move the show's origin")
            uploads.append(_as_cflib_values(start_mm, segments))
            sizes.append(size)
        first = uploads[0]["start"]
        drones_json.append({"name": ids[d], "uri": radio[d], "start_position": first[:3],
                            "land_height": round(float(land_heights[d]), 4), "parts": uploads})
        drones.append(CflibDrone(name=ids[d], uri=radio[d], start_position=(first[0], first[1], first[2]),
                                 segments=st.breaks.size - 1, bytes_per_part=tuple(sizes), max_error=st.max_error))
    title = choreography_name(choreo)
    show = {
        "title": title,
        "unverified": bool(unverified),
        "duration": end - start,
        "land_at": float(land_at) - start,
        "land_clearance": LAND_CLEARANCE,
        "music_offset": None if music_offset is None else float(music_offset),
        "parts": [{"start": p.start - start, "end": p.end - start, "trajectory_id": p.trajectory_id,
                   "offset": p.offset} for p in parts],
        "drones": drones_json,
    }
    measured = max(dr.max_error for dr in drones)
    with atomic_directory(dest, overwrite=overwrite) as tmp:
        (tmp / "show.json").write_text(json.dumps(show, indent=1) + "\n", encoding="utf-8")
        (tmp / "fly_cflib.py").write_text(render(FLY_CFLIB_SCRIPT, {"@POSE_FREQUENCY@": str(POSE_FREQUENCY_HZ)}),
                                          encoding="utf-8")
        manifest = {
            **manifest_head("cflib-compressed-trajectories", choreo, unverified=unverified, evidence=evidence,
                            consumer=CONSUMER_SETPOINTS),
            "encoding": "crazyflie-firmware pptraj_compressed: start int16 mm x3 + yaw; segments: type byte, "
                        "uint16 ms, int16 mm control points (0, 1 or 3 per axis); a 0 ms segment ends it",
            "tolerance_m": float(max_error),
            "max_error_m": measured,
            "error_after": "control points on the whole-millimetre grid, keyframes on the 1 ms grid",
            "error_sample_step_s": sample_step,
            "memory_bytes": TRAJECTORY_MEMORY_BYTES,
            "max_bytes_per_upload": max(max(dr.bytes_per_part) for dr in drones),
            "split": multi,
            "parts": [p.to_dict() for p in parts],
            "start_scheme": {
                "starts": "start_trajectory(part, relative_position=False) on every drone's own link, the links "
                          "in parallel threads (cflib has no broadcast), at the part's show time",
                "clock": "show time is wall time since the first start; every start is scheduled on that clock",
                "pauses": 0,
                "drift_s": 0.0,
                "handover": "the next part starts at the previous part's last point (the same millimetre)",
                "error_per_ms_of_start_error_m": max(p.max_speed for p in parts) * 1e-3,
                "flown_check": "the plan's flown runs fly the continuous command: a start off the show clock "
                               "is stated here (error_per_ms_of_start_error_m), not flown",
            },
            "landing": {"land_at": float(land_at), "heights_m": [float(h) for h in land_heights],
                        "clearance_m": LAND_CLEARANCE},
            "drones": [dr.to_dict() for dr in drones],
            "files": {"show": "show.json", "script": "fly_cflib.py"},
        }
        (tmp / "manifest.json").write_text(dumps_json(manifest), encoding="utf-8")
        if unverified:
            (tmp / "UNVERIFIED").write_text(UNVERIFIED_TEXT, encoding="utf-8")
    files = [dest / "show.json", dest / "fly_cflib.py", dest / "manifest.json"]
    if unverified:
        files.append(dest / "UNVERIFIED")
    return CflibExport(out_dir=dest, drones=tuple(drones), parts=parts, max_error=measured,
                       tolerance=float(max_error), unverified=bool(unverified), manifest=dest / "manifest.json",
                       script=dest / "fly_cflib.py", files=tuple(files))
