"""Skybrush export: a compiled show file (``.skyc``), a ZIP archive with ``show.json`` at its root.

``show.json`` layout (Skybrush show specification, version 1)::

    {"version": 1,
     "settings": {"cues": {"version": 1, "items": []}, "validation": {...}},
     "swarm": {"drones": [{"type": "generic",
                           "settings": {"name": "cf01", "home": [x, y, z],
                                        "trajectory": {"version": 1, "points": [[t, [x, y, z], [cp, ...]], ...],
                                                       "takeoffTime": 0.0, "landingHeight": z_end},
                                        "lights": {"version": 1, "data": "<base64 bytecode>"}}}, ...]},
     "environment": {"type": "indoor"},
     "meta": {"title": ..., "duration": ..., "segments": {...}, "unverified": false, "generator": ...},
     "media": {}}

Trajectory semantics: keyframe times ``t`` (s) are relative to ``takeoffTime``, which is 0 at the
start of the show (``choreo.start``, the start of the takeoff), strictly increasing, on a 1 ms
grid, at most 1 s apart. The first keyframe is the home position with no control points. The
segment ending at a keyframe is the Bezier curve ``[previous point, *control points, this point]``
in the normalized time of the segment. Its degree (``bezier_degree``):

- 3 (default, 2 control points): the cubic that matches the command's position and velocity at
  both keyframes (C1 before rounding);
- 2 (1 control point): the quadratic through both keyframes whose middle point is the mean of
  the two end tangents' points (C0);
- 7 (6 control points): derivatives 0..3 at both ends (C3). Only skybrush-server reads it:
  ``@skybrush/show-format``'s ``createTrajectoryPlayer`` (Skybrush Viewer and Live) throws "Only
  quadratic and cubic Bezier segments are supported", so it is written only on request, with a
  warning.

Every point is on the whole-millimetre grid, the grid Skybrush's binary encoders store
(skybrush-server ``show/formats.py: SegmentEncoder._scale_point`` truncates ``x * 1000`` with
``int()``; the Crazyflie encoder ``ext/crazyflie/trajectory.py`` rounds), and is written as the
double whose truncation and rounding both give that millimetre. Keyframes are placed adaptively
per drone until the error of the ROUNDED curve against the command is within ``max_error``, so
the JSON players and the binary encoders fly the same curve. Quadratic segments are promoted to
cubic and rounded again by both encoders (``_encode_coordinate_series``); ``meta.maxErrorBinaryM``
states the error after that. Segments last at most 1 s because the ``.skyb`` encoder stores
``floor(round(dt, 3) * 1000)`` ms, which loses a millisecond for many durations above 1 s (1.001 s
among them).

Collision model: Skybrush validates a spherical ``minDistance``; the show's ellipsoid
``diag(rx, ry, rz)`` implies a centre distance of at least ``min(rx, ry, rz)`` in every direction, so
that is the ``minDistance`` written; ``meta.collision`` records the ellipsoid and that Skybrush
does not check the larger vertical (or other) radii.

Music: ``music`` (a file) is stored in the archive as ``media/<file name>`` and referenced from the
``media`` section as ``{"audio": {"url": "media/<file name>", "mediaType": ..., "offset": s}}``,
``offset`` being the show time (s, relative to ``takeoffTime``) at which the music starts. The file
name is the song's made safe (:func:`media_name`: its stem and suffix each a
:func:`~swarmchoreo.core.text.slug`), so the entry stays inside ``media/`` whatever the song is called.

Lights: a constant colour for the whole show (bytecode ``SET_COLOR r g b <duration>`` then
``END``; durations in units of 20 ms, varuint encoded) or, with ``color=None``, an empty program.
"""

from __future__ import annotations

import base64
import math
import mimetypes
import os
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import atomic_file, check_destination
from swarmchoreo.core.inputs import MAX_SONG_BYTES, read_input
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.text import slug
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    command_setpoints,
    drone_names,
    generator,
)
from swarmchoreo.export._fit import (
    MILLIMETRE,
    MS_GRID,
    ChoreographyLike,
    bezier_to_tau,
    fit_pieces,
    grid_breaks,
    grid_values,
    piece_errors,
    tau_to_bezier,
)

__all__ = ["CONSUMER_SETPOINTS", "PLAYER_DEGREES", "SkycDrone", "SkycExport", "light_program", "media_name",
           "write_skyc"]

_GRID = MS_GRID  # keyframe time resolution, s
MAX_SEGMENT_SECONDS = 1.0
"""Longest segment written, s (the .skyb encoder's duration rounding is exact up to 1 s)."""
#: Bezier degrees Skybrush Viewer / Live (``createTrajectoryPlayer``) play.
PLAYER_DEGREES = (2, 3)
#: The setpoint path that flies a .skyc on a Crazyflie: the firmware's high-level commander.
CONSUMER_SETPOINTS = "full"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed timestamps: same input, same bytes


@dataclass(frozen=True)
class SkycDrone:
    """Per drone: name, home position (m), number of Bezier segments, maximum sampled error (m)."""

    name: str
    home: tuple[float, float, float]
    segments: int
    max_error: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "home": list(self.home), "segments": self.segments, "max_error_m": self.max_error}


@dataclass(frozen=True)
class SkycExport:
    """Result of :func:`write_skyc`: the file written, per-drone segment counts and errors, the
    Bezier degree (2, 3 or 7), largest sampled error of the millimetre-grid curves against the
    command (m; what the JSON players and, for degrees 3 and 7, the binary encoders fly),
    ``max_error_binary`` after the binary encoders' own rounding (m; degree 2 is promoted to cubic
    and rounded again), the requested bound (m), show duration (s) and any ``warnings``."""

    path: Path
    drones: tuple[SkycDrone, ...]
    bezier_degree: int
    max_error: float
    tolerance: float
    duration: float
    unverified: bool
    max_error_binary: float = 0.0
    warnings: tuple[str, ...] = ()

    @property
    def n_segments(self) -> int:
        return sum(d.segments for d in self.drones)

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "drones": [d.to_dict() for d in self.drones],
                "bezier_degree": self.bezier_degree, "max_error_m": self.max_error,
                "max_error_binary_m": self.max_error_binary, "tolerance_m": self.tolerance,
                "duration": self.duration, "unverified": self.unverified, "warnings": list(self.warnings)}


def _varuint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def light_program(color: tuple[int, int, int] | None, duration: float) -> dict[str, Any]:
    """Skybrush light program (version 1, base64 bytecode): ``color`` (RGB 0..255) held for
    ``duration`` seconds, or an empty program when ``color`` is None."""
    if color is None:
        return {"version": 1, "data": ""}
    rgb = [int(c) for c in color]
    if len(rgb) != 3 or any(not 0 <= c <= 255 for c in rgb):
        raise ExportError(f"light color must be three integers in 0..255, got {color!r}")
    ticks = max(1, math.ceil(duration * 50.0 - 1e-9))  # 20 ms units
    code = bytes([0x04, *rgb]) + _varuint(ticks) + b"\x00"
    return {"version": 1, "data": base64.b64encode(code).decode("ascii")}


def media_name(path: str | os.PathLike[str]) -> str:
    """The archive's name for the song at ``path`` (below ``media/``): the file name's stem and
    suffix each as a :func:`~swarmchoreo.core.text.slug` (``"drums-120.ogg"`` stays as it is; no
    ``/``, backslash or ``..`` survives, and a name with nothing safe in it becomes ``music``)."""
    name = Path(path).name
    stem, _, suffix = name.rpartition(".")
    if not stem.strip("."):  # no dot, or only a leading one: no suffix
        stem, suffix = name, ""
    safe_suffix = slug(suffix, default="")
    return slug(stem, default="music") + (f".{safe_suffix}" if safe_suffix else "")


def _show_segments(choreo: ChoreographyLike, start: float, end: float) -> dict[str, list[float]]:
    segs = list(getattr(choreo, "segments", ()))
    takeoff = [s for s in segs if getattr(s, "kind", None) == "takeoff"]
    landing = [s for s in segs if getattr(s, "kind", None) == "landing"]
    out: dict[str, list[float]] = {}
    show_lo, show_hi = start, end
    if takeoff:
        out["takeoff"] = [round(float(takeoff[0].start) - start, 3), round(float(takeoff[0].end) - start, 3)]
        show_lo = float(takeoff[0].end)
    if landing:
        out["landing"] = [round(float(landing[-1].start) - start, 3), round(float(landing[-1].end) - start, 3)]
        show_hi = float(landing[-1].start)
    if show_hi > show_lo:
        out["show"] = [round(show_lo - start, 3), round(show_hi - start, 3)]
    return out


def _validation(choreo: ChoreographyLike) -> tuple[dict[str, float], dict[str, Any] | None]:
    """Skybrush validation settings from the choreography's limits and collision model, if any, and
    the collision record for ``meta`` (the ellipsoid, the sphere written, what Skybrush misses)."""
    out: dict[str, float] = {}
    limits = getattr(choreo, "limits", None)
    if limits is not None:
        for key, attr in (("maxVelocityXY", "max_velocity"), ("maxVelocityZ", "max_velocity")):
            v = getattr(limits, attr, None)
            if v is not None and math.isfinite(float(v)):
                out[key] = float(v)
        box_max = getattr(limits, "box_max", None)
        if box_max is not None:
            out["maxAltitude"] = float(np.asarray(box_max, dtype=float)[2])
    collision = getattr(choreo, "collision", None)
    radii = getattr(collision, "radii", None)
    record = None
    if radii is not None:
        r = [float(v) for v in np.asarray(radii, dtype=float)]
        out["minDistance"] = min(r)
        record = {
            "ellipsoidRadiiM": r,
            "minDistanceM": min(r),
            "implies": (f"the plan keeps every pair at least {min(r):g} m apart in every direction (the smallest "
                        f"radius of the ellipsoid {r}); Skybrush's spherical minDistance checks only that, not the "
                        f"larger radii (vertically {r[2]:g} m)" if max(r) > min(r) else
                        "the ellipsoid is a sphere: Skybrush's minDistance checks it exactly"),
        }
    return out, record


def _binary_errors(choreo: ChoreographyLike, drone: int, breaks: np.ndarray, ctrl_mm: np.ndarray,
                   sample_step: float) -> float:
    """Largest error (m) of quadratic segments (control points ``ctrl_mm`` (P, 3, 3), whole mm) once
    the binary encoders promote them to cubic and round (``_encode_coordinate_series``:
    ``(first + 2 b1) / 3``, ``(2 b1 + last) / 3``, ``int(round(x))``)."""
    b0, b1, b2 = ctrl_mm[:, 0], ctrl_mm[:, 1], ctrl_mm[:, 2]
    cubic = np.stack([b0, np.round((b0 + 2 * b1) / 3), np.round((2 * b1 + b2) / 3), b2], axis=1) / 1000.0
    coeffs = bezier_to_tau(cubic)
    dr = np.full(breaks.size - 1, drone, dtype=np.intp)
    err = piece_errors(choreo, dr, breaks[:-1], breaks[1:], coeffs, sample_step=sample_step)
    return float(err.max()) if err.size else 0.0


def write_skyc(
    choreo: ChoreographyLike,
    path: str | os.PathLike[str],
    *,
    unverified: bool = False,
    evidence: Mapping[str, Any] | None = None,
    max_error: float = 1e-3,
    bezier_degree: int = 3,
    color: tuple[int, int, int] | None = (255, 255, 255),
    names: Sequence[str] | None = None,
    environment: str = "indoor",
    overwrite: bool = False,
    sample_step: float = 0.01,
    music: str | os.PathLike[str] | None = None,
    music_offset: float = 0.0,
) -> SkycExport:
    """Write ``choreo`` (the command) as a Skybrush ``.skyc`` show file at ``path`` (see the module doc).

    ``max_error`` (m) bounds each drone's position error against ``choreo.evaluate`` of the curves
    as written (control points on the millimetre grid, keyframes on the 1 ms grid), sampled every
    ``sample_step`` s (at least 33 samples per segment). ``bezier_degree`` is 3 (default), 2 or 7
    (7 warns: Skybrush's own players reject it). ``color`` is the constant light colour (None: an
    empty light program); ``names`` default to cf01, cf02, ...; ``environment`` is ``"indoor"`` or
    ``"outdoor"``; ``music`` an audio file stored in the archive, starting ``music_offset`` s after
    the takeoff time. ``unverified=True`` sets ``meta.unverified`` and adds an ``UNVERIFIED.txt``
    entry to the archive. Written atomically; an existing ``path`` raises OutputExistsError unless
    ``overwrite``.
    """
    n, start, end = check_choreography(choreo)
    if bezier_degree not in (2, 3, 7):
        raise ExportError(
            f"bezier_degree must be 2, 3 or 7 (Skybrush stores 1, 2 or 6 control points), got {bezier_degree}"
        )
    if not (np.isfinite(max_error) and max_error > 0):
        raise ExportError(f"max_error must be a positive number of metres, got {max_error!r}")
    if max_error <= 0.5 * math.sqrt(3) * MILLIMETRE:
        raise ExportError(
            f"max_error must exceed {0.5 * math.sqrt(3):.3f} mm: rounding a keyframe to whole millimetres "
            f"alone moves it that far, got {max_error * 1e3:g} mm"
        )
    if environment not in ("indoor", "outdoor"):
        raise ExportError(f"environment must be 'indoor' or 'outdoor', got {environment!r}")
    music_path = None if music is None else Path(music)
    if music_path is not None and not music_path.is_file():
        raise ExportError(f"music file {music_path} does not exist or is not a file")
    if not math.isfinite(float(music_offset)):
        raise ExportError(f"music_offset must be a finite number of seconds, got {music_offset!r}")
    ids = drone_names(n, names)
    lights = light_program(color, end - start)
    dest = Path(path)
    check_destination(dest, overwrite=overwrite, directory=False)
    notes: list[str] = []
    if bezier_degree == 7:
        notes.append("degree-7 Bezier segments: Skybrush Viewer and Live (@skybrush/show-format "
                     "createTrajectoryPlayer) reject them ('Only quadratic and cubic Bezier segments are "
                     "supported'); only skybrush-server plays this file")
        warnings.warn(notes[-1], UserWarning, stacklevel=2)

    breaks = grid_breaks(choreo, MAX_SEGMENT_SECONDS)
    if breaks.size < 2:
        raise ExportError("the show is shorter than the 1 ms keyframe resolution")
    fits = fit_pieces(choreo, breaks, max_error=max_error, sample_step=sample_step, grid=_GRID, drone_names=ids,
                      degree=bezier_degree, quantum=MILLIMETRE)
    drones_json: list[dict[str, Any]] = []
    summary: list[SkycDrone] = []
    binary = 0.0
    for d, fit in enumerate(fits):
        ms = np.round((fit.breaks - start) / _GRID).astype(np.int64)
        if np.any(np.diff(ms) <= 0) or np.any(np.diff(ms) > round(MAX_SEGMENT_SECONDS / _GRID)):
            raise ExportError(f"internal: {ids[d]} keyframe times are not strictly increasing within 1 s at 1 ms")
        ctrl_mm = np.round(tau_to_bezier(fit.coeffs) / MILLIMETRE).astype(np.int64)  # (P, deg + 1, 3)
        ctrl = grid_values(ctrl_mm)
        home = [float(v) for v in ctrl[0, 0]]
        points: list[list[Any]] = [[ms[0] / 1000.0, home, []]]
        for p in range(fit.n_pieces):
            points.append([
                int(ms[p + 1]) / 1000.0,
                [float(v) for v in ctrl[p, -1]],
                [[float(v) for v in cp] for cp in ctrl[p, 1:-1]],
            ])
        drones_json.append({
            "type": "generic",
            "settings": {
                "name": ids[d],
                "home": home,
                "trajectory": {"version": 1, "points": points, "takeoffTime": 0.0,
                               "landingHeight": float(ctrl[-1, -1, 2])},
                "lights": lights,
            },
        })
        summary.append(SkycDrone(name=ids[d], home=(home[0], home[1], home[2]), segments=fit.n_pieces,
                                 max_error=fit.max_error))
        drone_binary = (_binary_errors(choreo, d, fit.breaks, ctrl_mm, sample_step) if bezier_degree == 2
                        else fit.max_error)
        binary = max(binary, drone_binary)
    measured = max(s.max_error for s in summary)
    settings: dict[str, Any] = {"cues": {"version": 1, "items": []}}
    validation, collision = _validation(choreo)
    if validation:
        settings["validation"] = validation
    media: dict[str, Any] = {}
    if music_path is not None:
        media_type = mimetypes.guess_type(music_path.name)[0] or "application/octet-stream"
        media["audio"] = {"url": f"media/{media_name(music_path)}", "mediaType": media_type,
                          "offset": round(float(music_offset), 3)}
    meta: dict[str, Any] = {
        "title": choreography_name(choreo),
        "duration": round(end - start, 3),
        "segments": _show_segments(choreo, start, end),
        "unverified": bool(unverified),
        "evidence": None if evidence is None else dict(evidence),
        "generator": generator(),
        "bezierDegree": bezier_degree,
        "maxErrorM": measured,
        "maxErrorBinaryM": binary,
        "errorAfter": "control points on the whole-millimetre grid, keyframes on the 1 ms grid",
        "compensatedForSetpoints": command_setpoints(choreo),
        "consumerSetpoints": CONSUMER_SETPOINTS,
    }
    if collision is not None:
        meta["collision"] = collision
    if notes:
        meta["warnings"] = notes
    show = {
        "version": 1,
        "settings": settings,
        "swarm": {"drones": drones_json},
        "environment": {"type": environment},
        "meta": meta,
        "media": media,
    }
    try:
        text = dumps(show, compact=True, require_finite=True)
    except ValueError as exc:  # a null coordinate would be a broken show: refuse it
        raise ExportError(f"cannot write {dest}: the show data has a {exc}") from None
    with atomic_file(dest, overwrite=overwrite) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(zipfile.ZipInfo("show.json", date_time=_ZIP_TIME), text, compress_type=zipfile.ZIP_DEFLATED)
        if music_path is not None:
            song = read_input(music_path, what="song", max_bytes=MAX_SONG_BYTES, error=ExportError)
            zf.writestr(zipfile.ZipInfo(f"media/{media_name(music_path)}", date_time=_ZIP_TIME), song,
                        compress_type=zipfile.ZIP_STORED)
        if unverified:
            zf.writestr(zipfile.ZipInfo("UNVERIFIED.txt", date_time=_ZIP_TIME), UNVERIFIED_TEXT,
                        compress_type=zipfile.ZIP_DEFLATED)
    return SkycExport(path=dest, drones=tuple(summary), bezier_degree=bezier_degree, max_error=measured,
                      tolerance=float(max_error), duration=end - start, unverified=bool(unverified),
                      max_error_binary=binary, warnings=tuple(notes))
