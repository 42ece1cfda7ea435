"""Real-time, self-contained HTML viewer of a planned show (a 2D canvas with its own projection).

:func:`write_viewer` writes one HTML file that opens from disk and needs no network: the page's
script (``viewer.js`` beside this module, inlined) draws the swarm on a ``<canvas>`` with its own
perspective projection and plays it against the wall clock -- or against the song's clock while
the show's song plays, so sound and motion stay together at every speed.

Why no plotting library: a frame is at most a few thousand projected points and line segments,
which a 2D canvas draws in a few milliseconds even with software rendering; plotly.js alone is
larger (about 4.6 MB) than the whole viewer budget, and its frame-by-frame animation re-lays the
figure (3 s of Play once advanced 0.35 s of show time). A WebGL scene library would add ~0.7 MB and
nothing a few thousand canvas calls do not already do here.

Compact representation: the desired motion is sampled every ``dt`` seconds (``dt`` = 1/10 s, or
longer for big shows so that samples x drones stays within :data:`SAMPLE_BUDGET`), positions and
velocities quantized to int16 (steps well below a millimetre, resp. a millimetre per second) and
interpolated in the page by cubic Hermite polynomials, which follow the show's smooth motion to
within :attr:`ViewerData.interpolation_error` (measured at every mid-sample on writing). The
closest pair of each sample (scaled by the collision ellipsoid: separation < 1 means touching) is
stored too; the page evaluates the closest pair *now* among those of the neighbouring samples.

Controls: Play/Pause (also the space bar), a scrub slider, speed 0.25x-4x, jump to a segment,
camera presets (audience, top, side; drag to orbit, wheel to zoom), drone names (``cf01``..) on
hover or for all, trails, the flight box and the floor pads (home positions). Safety while it
plays: the closest pair drawn as a line coloured by separation (red below 1, orange below 1.5),
close-pair marks (:class:`CloseMark`, proven or flown, plus the proof's own minimum when below 1)
ringed at their time and listed, and a timeline strip with the segments in distinct colours, the
minimum separation over time and the marks.

JavaScript API (for tests and automation): ``window.swarmchoreoViewer`` with ``time``,
``duration``, ``playing``, ``speed`` (settable), ``play()``, ``pause()``, ``seek(t)``,
``drones`` (names), ``closestPair()`` -> ``{names, separation}``, ``position(name)``, ``audio``
(the ``<audio>`` element or ``null``), ``segments``, ``marks``, ``fps`` (frames drawn in the last
second) and ``setCamera(name)``.
"""

from __future__ import annotations

import base64
import html as html_lib
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray, IntArray, drone_names
from swarmchoreo.report.plots import _check_choreo, _limits, _target, separation_series, write_file

__all__ = ["SAMPLE_BUDGET", "VIEWER_DIV_ID", "CloseMark", "ViewerData", "segment_colors", "viewer_data",
           "write_viewer"]

VIEWER_DIV_ID = "swarmchoreo-viewer"
"""``id`` of the viewer's root ``<div>`` in the HTML file."""

SAMPLE_BUDGET = 1_300_000
"""Most drone-samples (samples x drones) stored in one viewer: about 20 MB of HTML; a 1000-drone,
5-minute show is sampled every 0.24 s."""

MAX_SAMPLE_RATE = 10.0
"""Samples per second of show time for shows within the budget."""

MarkSource = Literal["proven", "flown"]


@dataclass(frozen=True)
class CloseMark:
    """A close pair to mark in the viewer: at show ``time`` (s) the drones ``drones`` (names,
    ``("cf03", "cf07")``) are ``separation`` apart (ellipsoid units: below 1 the collision
    ellipsoids overlap); ``source`` says which figure it is: ``"proven"`` (the proof's bound on the
    desired motion) or ``"flown"`` (a simulated or logged flight)."""

    time: float
    drones: tuple[str, str]
    separation: float
    source: MarkSource

    def __post_init__(self) -> None:
        if self.source not in ("proven", "flown"):
            raise ExportError(f"CloseMark.source must be 'proven' or 'flown', got {self.source!r}")
        if len(self.drones) != 2:
            raise ExportError(f"CloseMark.drones names two drones, got {self.drones!r}")
        for name, value in (("time", self.time), ("separation", self.separation)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ExportError(f"CloseMark.{name} must be a finite number, got {value!r}")


@dataclass(frozen=True, eq=False)
class ViewerData:
    """What a viewer stores (no I/O): ``times`` (S,) sample times, s, ``dt`` apart from the show's start
    to its end; ``positions`` / ``velocities`` (S, N, 3) as the page decodes them (quantized);
    ``separation`` (S,) and ``pairs`` (S, 2) the closest pair per sample; ``segment_colors`` one
    distinct colour per segment; ``marks`` the close-pair marks shown; ``interpolation_error`` the
    largest distance, m, between the page's Hermite interpolation and the show at the mid-samples."""

    times: FloatArray
    dt: float
    positions: FloatArray
    velocities: FloatArray
    separation: FloatArray
    pairs: IntArray
    segment_colors: tuple[str, ...]
    marks: tuple[CloseMark, ...]
    interpolation_error: float
    payload: dict[str, Any]

    @property
    def n_samples(self) -> int:
        return int(self.times.size)


def segment_colors(count: int) -> tuple[str, ...]:
    """``count`` distinct colours (``#rrggbb``), one per segment: hues evenly around the circle,
    alternating two lightnesses so that neighbours differ even for many segments."""
    import colorsys

    out = []
    for k in range(count):
        hue = (k * 0.61803398875 + 0.58) % 1.0 if count > 12 else (0.58 + k / max(count, 1)) % 1.0
        light = 0.45 if k % 2 == 0 else 0.58
        r, g, b = colorsys.hls_to_rgb(hue, light, 0.72)
        out.append(f"#{round(255 * r):02x}{round(255 * g):02x}{round(255 * b):02x}")
    return tuple(out)


def _check_positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ExportError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _evaluate(choreo: Any, times: FloatArray, derivative: int = 0) -> FloatArray:
    """``choreo.evaluate`` in chunks of bounded size; (T, N, 3)."""
    n = int(choreo.n_drones)
    step = max(1, 2_000_000 // (3 * n))
    parts = [np.asarray(choreo.evaluate(times[k:k + step], derivative=derivative), dtype=float)
             for k in range(0, times.size, step)]
    return np.concatenate(parts, axis=0) if parts else np.empty((0, n, 3))


def _quantize(values: FloatArray, finest: float) -> tuple[dict[str, Any], FloatArray]:
    """int16 codes of ``values`` (S, N, 3) per axis around the axis' midrange, step at least ``finest``;
    returns the page's spec and the decoded values."""
    flat = values.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    mid = np.round((lo + hi) / 2, 4)
    step = max(finest, float(np.max(np.maximum(hi - mid, mid - lo))) / 32000.0)
    step = float(np.float32(step))
    codes = np.clip(np.round((values - mid) / step), -32767, 32767).astype("<i2")
    decoded = (mid.astype(np.float32) + np.float32(step) * codes.astype(np.float32)).astype(float)
    spec = {"data": base64.b64encode(codes.tobytes()).decode("ascii"), "step": step,
            "mid": [float(np.float32(m)) for m in mid]}
    return spec, decoded


def _hermite_mid(p: FloatArray, v: FloatArray, dt: float) -> FloatArray:
    """Cubic Hermite interpolation at the middle of each sample interval (as the page computes it)."""
    return 0.5 * (p[:-1] + p[1:]) + dt / 8.0 * (v[:-1] - v[1:])


def report_marks(report: Any, names: Sequence[str]) -> list[CloseMark]:
    """The close pairs a safety report knows of: its proven minimum when below 1, and the closest
    pair of every flown run that came closer than 1."""
    out = []
    if report is not None and getattr(report, "closest", None) is not None and float(report.min_separation) < 1.0:
        i, j, t = report.closest
        out.append(CloseMark(time=float(t), drones=(names[int(i)], names[int(j)]),
                             separation=float(report.min_separation), source="proven"))
    return out + flown_marks(getattr(report, "flown", None), names)


def flown_marks(flown: Any, names: Sequence[str]) -> list[CloseMark]:
    """The closest pair of every flown run (:class:`~swarmchoreo.choreography.flown.FlownCheck`) that
    came closer than 1."""
    out = []
    for run in getattr(flown, "runs", ()):
        if run.min_separation < 1.0:
            i, j = run.closest
            out.append(CloseMark(time=float(run.time), drones=(names[int(i)], names[int(j)]),
                                 separation=float(run.min_separation), source="flown"))
    return out


def viewer_data(
    choreo: Any,
    *,
    marks: Sequence[CloseMark] | None = None,
    report: Any = None,
    sample_rate: float | None = None,
    sample_budget: int = SAMPLE_BUDGET,
    limits: Limits | None = None,
    color_by: Literal["segment", "speed"] = "segment",
    trails: bool = True,
    trail_seconds: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> ViewerData:
    """Sample ``choreo`` for a viewer (see the module docstring); nothing is written.

    ``sample_rate`` samples per second (default :data:`MAX_SAMPLE_RATE`, lowered so that samples x
    drones <= ``sample_budget``); ``report`` the proof (:class:`~swarmchoreo.choreography.proof.SafetyReport`)
    whose minimum is marked when below 1; ``marks`` more close pairs (e.g. from flown runs).
    ``progress(done, total)`` is called as the samples are evaluated.
    """
    _check_choreo(choreo, "write_viewer")
    if color_by not in ("segment", "speed"):
        raise ExportError(f"color_by must be 'segment' or 'speed', got {color_by!r}")
    tail = _check_positive(trail_seconds, "trail_seconds")
    if isinstance(sample_budget, bool) or not isinstance(sample_budget, (int, np.integer)) or sample_budget < 2:
        raise ExportError(f"sample_budget must be an integer >= 2, got {sample_budget!r}")
    rate = MAX_SAMPLE_RATE if sample_rate is None else _check_positive(sample_rate, "sample_rate")
    lim = _limits(choreo, limits)
    n = int(choreo.n_drones)
    t0, t1 = float(choreo.start), float(choreo.end)
    duration = t1 - t0
    count = max(2, min(math.ceil(duration * rate - 1e-9) + 1, int(sample_budget) // n))
    times = np.linspace(t0, t1, count)
    dt = duration / (count - 1)
    segments = list(choreo.segments)
    if not segments:
        raise ExportError("write_viewer: the choreography has no segments")
    total = 4
    if progress is not None:
        progress(0, total)
    pos = _evaluate(choreo, times)
    vel = _evaluate(choreo, times, derivative=1)
    if progress is not None:
        progress(1, total)
    pos_spec, pos_q = _quantize(pos, 1e-5)
    vel_spec, vel_q = _quantize(vel, 1e-4)
    mids = times[:-1] + dt / 2
    true_mid = _evaluate(choreo, mids)
    err = float(np.max(np.linalg.norm(_hermite_mid(pos_q, vel_q, dt) - true_mid, axis=-1))) if mids.size else 0.0
    if progress is not None:
        progress(2, total)
    series = separation_series(choreo, times, collision=getattr(choreo, "collision", None))
    sep = np.asarray(series.separation, dtype=float)
    pairs = np.asarray(series.pairs, dtype=np.intp)
    if progress is not None:
        progress(3, total)
    names = drone_names(n)
    given = [] if marks is None else list(marks)
    for m in given:
        if not isinstance(m, CloseMark):
            raise ExportError(f"marks must be CloseMark records, got {type(m).__name__}")
        unknown = [d for d in m.drones if d not in names]
        if unknown:
            raise ExportError(f"close mark at t = {m.time:g} s names {', '.join(unknown)}, not a drone of this "
                              f"show (cf01..{names[-1]})")
    all_marks = tuple(sorted(report_marks(report, names) + given, key=lambda m: m.time))
    # the fraction of the lag correction each segment's command keeps (marked where below 1)
    command = getattr(report, "command", None)
    kept = {str(g.segment): float(g.kept) for g in getattr(command, "given_up", ())}
    colours = segment_colors(len(segments))
    index = {name: k for k, name in enumerate(names)}
    home = getattr(choreo, "home", None)
    pads = None if home is None else np.round(np.asarray(home, dtype=float), 3).tolist()
    bounds_lo = pos.reshape(-1, 3).min(axis=0)
    bounds_hi = pos.reshape(-1, 3).max(axis=0)
    if lim is not None:
        bounds_lo, bounds_hi = np.minimum(bounds_lo, lim.lower), np.maximum(bounds_hi, lim.upper)
    radii = getattr(getattr(choreo, "collision", None), "radii", (1.0, 1.0, 1.0))
    vmax = float(lim.max_velocity) if lim is not None else max(float(np.linalg.norm(vel, axis=-1).max()), 1e-3)
    payload: dict[str, Any] = {
        "n": n, "samples": count, "t0": t0, "t1": t1, "dt": dt, "names": names,
        "pos": pos_spec, "vel": vel_spec,
        "sep": base64.b64encode(np.where(np.isfinite(sep), sep, np.inf).astype("<f4").tobytes()).decode("ascii"),
        "pair": base64.b64encode(pairs.astype("<i4").tobytes()).decode("ascii"),
        "radii": [float(r) for r in radii],
        "segments": [{"name": str(s.name), "kind": str(s.kind), "start": float(s.start), "end": float(s.end),
                      "color": c, "kept": kept.get(str(s.name), 1.0)} for s, c in zip(segments, colours, strict=True)],
        "marks": [{"time": m.time, "drones": list(m.drones), "indices": [index[m.drones[0]], index[m.drones[1]]],
                   "separation": m.separation, "source": m.source} for m in all_marks],
        "box": None if lim is None else {"min": [float(v) for v in lim.lower], "max": [float(v) for v in lim.upper]},
        "bounds": {"min": [float(v) for v in bounds_lo], "max": [float(v) for v in bounds_hi]},
        "pads": pads, "colorBy": color_by, "vmax": vmax, "trails": bool(trails), "trailSeconds": tail,
        "interpolationError": err, "audio": None,
    }
    if progress is not None:
        progress(total, total)
    return ViewerData(times=times, dt=dt, positions=pos_q, velocities=vel_q, separation=sep, pairs=pairs,
                      segment_colors=colours, marks=all_marks, interpolation_error=err, payload=payload)


def _asset(name: str) -> str:
    return (resources.files("swarmchoreo.report") / name).read_text(encoding="utf-8")


def _script_json(doc: Any) -> str:
    """JSON safe inside a ``<script>`` block (no ``</script>`` or ``<!--`` can appear)."""
    return dumps(doc, indent=None).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{css}</style></head>
<body><div id="{div_id}">
<header><h1>{title}</h1><span id="info" class="seg"></span><span id="pair"></span></header>
<div class="stage"><canvas id="view"></canvas><div id="hover"></div>
<aside id="marks-box"><b>close pairs</b><ul id="marks"></ul></aside></div>
<canvas id="strip" title="segments, minimum separation over time and close pairs: click to jump"></canvas>
<nav>
<button id="play" title="play / pause (space)">Play</button>
<input id="scrub" type="range" aria-label="show time">
<span id="clock"></span>
<label>speed <select id="speed"><option value="0.25">0.25x</option><option value="0.5">0.5x</option>
<option value="1" selected>1x</option><option value="1.5">1.5x</option><option value="2">2x</option>
<option value="4">4x</option></select></label>
<label>segment <select id="segment"></select></label>
<span class="group">camera <button id="cam-audience">audience</button><button id="cam-top">top</button><button
 id="cam-side">side</button></span>
<label><input id="opt-names" type="checkbox">names</label>
<label><input id="opt-trails" type="checkbox">trails</label>
<label><input id="opt-box" type="checkbox">box</label>
<label><input id="opt-pads" type="checkbox">pads</label>
<label><input id="opt-pair" type="checkbox">closest pair</label>
</nav>
<p class="note">{note}</p>
{audio}
</div>
<script type="application/json" id="swarmchoreo-data">{data}</script>
<script>{script}</script>
</body></html>
"""


def write_viewer(
    choreo: Any,
    path: str | os.PathLike[str],
    *,
    marks: Sequence[CloseMark] | None = None,
    report: Any = None,
    music: Any = None,
    color_by: Literal["segment", "speed"] = "segment",
    trails: bool = True,
    trail_seconds: float = 1.0,
    sample_rate: float | None = None,
    sample_budget: int = SAMPLE_BUDGET,
    limits: Limits | None = None,
    title: str | None = None,
    overwrite: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the real-time HTML viewer of ``choreo`` to ``path`` (self-contained: opens from disk,
    no network); returns the path.

    ``marks`` close pairs to mark (:class:`CloseMark`, e.g. from flown runs); ``report`` the proof
    whose minimum separation is marked when below 1 (default: ``choreo.verify()`` when the
    choreography has it); ``music`` the show's song (an object with ``path`` and ``offset``, such as
    :attr:`swarmchoreo.show.Show.music`): it is embedded, compressed, and plays in sync (song time =
    show time + ``offset``). ``color_by``: ``"segment"`` (one distinct colour per segment) or
    ``"speed"``. The sampling is described in the module docstring (:func:`viewer_data`). Written
    atomically; ``overwrite=False`` refuses an existing file
    (:class:`~swarmchoreo.core.errors.OutputExistsError`).
    """
    _check_choreo(choreo, "write_viewer")
    out = _target(path, overwrite, "viewer")
    if report is None and callable(getattr(choreo, "verify", None)):
        report = choreo.verify()
    data = viewer_data(choreo, marks=marks, report=report, sample_rate=sample_rate, sample_budget=sample_budget,
                       limits=limits, color_by=color_by, trails=trails, trail_seconds=trail_seconds,
                       progress=progress)
    payload = dict(data.payload)
    audio = ""
    if music is not None:
        from swarmchoreo.music import viewer_audio

        song = viewer_audio(music.path)
        payload["audio"] = {"offset": float(music.offset), "duration": song.duration, "file": Path(music.path).name}
        uri = f"data:{song.mime};base64," + base64.b64encode(song.data).decode("ascii")
        audio = f'<audio id="song" preload="auto" src="{uri}"></audio>'
    n = int(choreo.n_drones)
    name = str(getattr(choreo, "name", "") or "show")
    heading = title if title is not None else (
        f"{name}: {n} drones, {float(choreo.end) - float(choreo.start):.1f} s, {len(data.segment_colors)} segments")
    note = (f"Desired motion, sampled every {data.dt:.3g} s and interpolated (within "
            f"{1000 * data.interpolation_error:.2f} mm). Separation in collision-ellipsoid units: below 1 the "
            "drones touch. Marks: proven = the proof's bound on the desired motion; flown = a simulated or "
            "logged flight.")
    page = _PAGE.format(title=html_lib.escape(heading), css=_asset("viewer.css"), div_id=VIEWER_DIV_ID,
                        note=html_lib.escape(note), audio=audio, data=_script_json(payload),
                        script=_asset("viewer.js").replace("</", "<\\/"))
    blob = page.encode("utf-8")
    write_file(out, lambda fh: fh.write(blob))
    return out
