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
grid. The first keyframe is the home position with no control points. The segment ending at a
keyframe is the Bezier curve ``[previous point, *control points, this point]`` in the normalized
time of the segment; its control points are those of the degree-7 (6 control points, default)
or cubic (2 control points) polynomial that matches the choreography's derivatives 0..3 (or 0..1)
at both keyframes, so segments join with continuous position, velocity, acceleration and jerk (C1
for cubic). Keyframes are placed adaptively per drone until the sampled position error is within
``max_error``.

Lights: a constant colour for the whole show (bytecode ``SET_COLOR r g b <duration>`` then
``END``; durations in units of 20 ms, varuint encoded) or, with ``color=None``, an empty program.
"""

from __future__ import annotations

import base64
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import atomic_file, check_destination
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    drone_names,
    generator,
)
from swarmchoreo.export._fit import ChoreographyLike, fit_pieces, initial_breaks, tau_to_bezier

__all__ = ["SkycDrone", "SkycExport", "light_program", "write_skyc"]

_GRID = 1e-3  # keyframe time resolution, s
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
    Bezier degree (3 or 7), largest sampled error and requested bound (m), show duration (s)."""

    path: Path
    drones: tuple[SkycDrone, ...]
    bezier_degree: int
    max_error: float
    tolerance: float
    duration: float
    unverified: bool

    @property
    def n_segments(self) -> int:
        return sum(d.segments for d in self.drones)

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "drones": [d.to_dict() for d in self.drones],
                "bezier_degree": self.bezier_degree, "max_error_m": self.max_error, "tolerance_m": self.tolerance,
                "duration": self.duration, "unverified": self.unverified}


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


def _validation(choreo: ChoreographyLike) -> dict[str, float]:
    """Skybrush validation settings from the choreography's limits and collision model, if any."""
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
    if radii is not None:
        out["minDistance"] = float(np.min(np.asarray(radii, dtype=float)))
    return out


def write_skyc(
    choreo: ChoreographyLike,
    path: str | os.PathLike[str],
    *,
    unverified: bool = False,
    max_error: float = 1e-3,
    bezier_degree: int = 7,
    color: tuple[int, int, int] | None = (255, 255, 255),
    names: Sequence[str] | None = None,
    environment: str = "indoor",
    overwrite: bool = False,
    sample_step: float = 0.01,
) -> SkycExport:
    """Write ``choreo`` as a Skybrush ``.skyc`` show file at ``path`` (see the module doc).

    ``max_error`` (m) bounds each drone's position error against ``choreo.evaluate``, sampled every
    ``sample_step`` s (at least 33 samples per segment), with the keyframe times rounded to 1 ms
    before fitting. ``bezier_degree`` is 7 (6 control points per segment, C3) or 3 (2 control
    points, C1). ``color`` is the constant light colour (None: empty light program); ``names``
    default to cf01, cf02, ...; ``environment`` is ``"indoor"`` or ``"outdoor"``.
    ``unverified=True`` sets ``meta.unverified`` and adds an ``UNVERIFIED.txt`` entry to the archive.
    Written atomically; an existing ``path`` raises OutputExistsError unless ``overwrite``.
    """
    n, start, end = check_choreography(choreo)
    if bezier_degree not in (3, 7):
        raise ExportError(f"bezier_degree must be 3 or 7 (Skybrush stores 2 or 6 control points), got {bezier_degree}")
    if not (np.isfinite(max_error) and max_error > 0):
        raise ExportError(f"max_error must be a positive number of metres, got {max_error!r}")
    if environment not in ("indoor", "outdoor"):
        raise ExportError(f"environment must be 'indoor' or 'outdoor', got {environment!r}")
    ids = drone_names(n, names)
    lights = light_program(color, end - start)
    dest = Path(path)
    check_destination(dest, overwrite=overwrite, directory=False)

    breaks = initial_breaks(choreo, grid=_GRID)
    if breaks.size < 2:
        raise ExportError("the show is shorter than the 1 ms keyframe resolution")
    fits = fit_pieces(choreo, breaks, max_error=max_error, sample_step=sample_step, grid=_GRID, drone_names=ids,
                      degree=bezier_degree)
    ends = np.asarray(choreo.evaluate(np.array([start, end]), derivative=0), dtype=float)
    drones_json: list[dict[str, Any]] = []
    summary: list[SkycDrone] = []
    for d, fit in enumerate(fits):
        ms = np.round((fit.breaks - start) / _GRID).astype(np.int64)
        if np.any(np.diff(ms) <= 0):
            raise ExportError(f"internal: {ids[d]} keyframe times are not strictly increasing at 1 ms resolution")
        ctrl = tau_to_bezier(fit.coeffs)  # (P, deg + 1, 3)
        home = [float(v) for v in ends[0, d]]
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
                               "landingHeight": float(ends[1, d, 2])},
                "lights": lights,
            },
        })
        summary.append(SkycDrone(name=ids[d], home=(home[0], home[1], home[2]), segments=fit.n_pieces,
                                 max_error=fit.max_error))
    measured = max(s.max_error for s in summary)
    settings: dict[str, Any] = {"cues": {"version": 1, "items": []}}
    validation = _validation(choreo)
    if validation:
        settings["validation"] = validation
    show = {
        "version": 1,
        "settings": settings,
        "swarm": {"drones": drones_json},
        "environment": {"type": environment},
        "meta": {
            "title": choreography_name(choreo),
            "duration": round(end - start, 3),
            "segments": _show_segments(choreo, start, end),
            "unverified": bool(unverified),
            "generator": generator(),
            "maxErrorM": measured,
        },
        "media": {},
    }
    try:
        text = dumps(show, compact=True, require_finite=True)
    except ValueError as exc:  # a null coordinate would be a broken show: refuse it
        raise ExportError(f"cannot write {dest}: the show data has a {exc}") from None
    with atomic_file(dest, overwrite=overwrite) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(zipfile.ZipInfo("show.json", date_time=_ZIP_TIME), text, compress_type=zipfile.ZIP_DEFLATED)
        if unverified:
            zf.writestr(zipfile.ZipInfo("UNVERIFIED.txt", date_time=_ZIP_TIME), UNVERIFIED_TEXT,
                        compress_type=zipfile.ZIP_DEFLATED)
    return SkycExport(path=dest, drones=tuple(summary), bezier_degree=bezier_degree, max_error=measured,
                      tolerance=float(max_error), duration=end - start, unverified=bool(unverified))
