"""Interactive, self-contained HTML viewer of a planned show (plotly).

:func:`write_viewer` writes one HTML file that works offline (plotly.js is inlined): a 3D view of the
swarm with Play / Pause buttons, a timeline slider whose steps are labelled ``"12.4 s · wave-2"``,
optional trails (the last ~1 s of each drone's path), drones coloured by segment or by speed, and fixed
axes -- the flight box (widened to the data if a drone leaves it) at equal aspect, one metre as long on
every axis. Playback is in real time: frames are ``dt`` seconds of show time apart and each lasts
``1000 dt`` ms, with ``dt = 1 / fps`` unless the frame count had to be capped.

Size: at most ``max_frames`` frames (default 1500) and a budget of ~1 000 000 plotted points (drone
markers plus trail vertices over all frames), so long shows and ~1000 drones stay at tens of MB at
most; for big swarms the number of trail vertices is lowered first, then trails are dropped, then the
frame rate is lowered. Coordinates are
rounded to millimetres and stored as float32 typed arrays. :func:`viewer_timeline` computes the frame
plan without writing anything.

A small script publishes the playback state on ``window.swarmchoreoViewer = {frame, playing, frames,
time, label}`` (updated from plotly's ``plotly_animatingframe`` / ``plotly_sliderchange`` events), so
a browser test or an embedding page can follow the playback.
"""

from __future__ import annotations

import base64
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray, IntArray, drone_names
from swarmchoreo.report.plots import _box_edges, _check_choreo, _limits, _target, write_file

__all__ = ["VIEWER_DIV_ID", "ViewerTimeline", "viewer_figure", "viewer_timeline", "write_viewer"]

VIEWER_DIV_ID = "swarmchoreo-viewer"
"""``id`` of the plot's ``<div>`` in the HTML file."""


POINT_BUDGET = 1_000_000
"""Plotted points (drone markers + trail vertices + line breaks) over all frames of one viewer."""

SEGMENT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                  "#bcbd22", "#7f7f7f")
"""Colour of the drones during segment ``k`` (cycled) when ``color_by="segment"``."""

_MAX_TRAIL_VERTICES = 8
_MIN_TRAIL_VERTICES = 2
_MIN_FRAMES_WITH_TRAILS = 300


@dataclass(frozen=True)
class ViewerTimeline:
    """The frame plan of a viewer.

    ``times`` (F,) show times of the frames, s, uniformly ``dt`` apart (the last frame is at the show's
    end); ``frame_duration_ms`` = ``1000 dt`` (real-time playback); ``labels`` (F,) slider step labels
    ``"<t> s · <segment name>"``; ``segment_index`` (F,) index into ``choreo.segments``;
    ``trail_vertices`` points per drone in a trail (0: no trails), sampled uniformly over the last
    ``trail_seconds`` of show time.
    """

    times: FloatArray
    dt: float
    frame_duration_ms: float
    labels: tuple[str, ...]
    segment_index: IntArray
    trail_vertices: int
    trail_seconds: float

    @property
    def n_frames(self) -> int:
        return int(self.times.size)


def _check_positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ExportError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def viewer_timeline(
    choreo: Any,
    *,
    fps: float = 25,
    trails: bool = True,
    trail_seconds: float = 1.0,
    max_frames: int = 1500,
    point_budget: int = POINT_BUDGET,
) -> ViewerTimeline:
    """Plan the frames of a viewer of ``choreo``: ``fps`` frames per second of show time (real time).

    The frame count is capped by ``max_frames`` and by ``point_budget`` / (points per frame); when
    capped, frames are spread uniformly over the show (``dt > 1 / fps``) and still play in real time.
    With ``trails`` each drone gets ``2..8`` trail vertices over the last ``trail_seconds`` s (fewer for
    big swarms, to keep the frame rate); trails are dropped (``trail_vertices == 0``) when even two
    vertices per drone would leave fewer than 300 frames (about 250+ drones at the default budget).
    """
    _check_choreo(choreo, "viewer_timeline")
    rate = _check_positive(fps, "fps")
    tail = _check_positive(trail_seconds, "trail_seconds")
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 2:
        raise ExportError(f"max_frames must be an integer >= 2, got {max_frames!r}")
    if isinstance(point_budget, bool) or not isinstance(point_budget, (int, np.integer)) or point_budget < 1:
        raise ExportError(f"point_budget must be a positive integer, got {point_budget!r}")
    t0, t1 = float(choreo.start), float(choreo.end)
    duration = t1 - t0
    n = int(choreo.n_drones)
    natural = math.floor(duration * rate + 1e-9) + 1
    if t0 + (natural - 1) / rate < t1 - 1e-9:
        natural += 1  # a last, shorter step lands on the end
    frames = min(natural, int(max_frames))
    vertices = 0
    if trails:
        vertices = int(np.clip(round(tail * rate) + 1, _MIN_TRAIL_VERTICES, _MAX_TRAIL_VERTICES))
        while vertices > _MIN_TRAIL_VERTICES and frames * n * (vertices + 2) > point_budget:
            vertices -= 1
        if int(point_budget) // (n * (vertices + 2)) < min(frames, _MIN_FRAMES_WITH_TRAILS):
            vertices = 0  # a big swarm: smooth playback matters more than trails
    per_frame = n * (1 + (vertices + 1 if vertices else 0))
    frames = max(2, min(frames, int(point_budget) // per_frame))
    if frames == natural:
        dt = 1.0 / rate
        times = np.minimum(t0 + np.arange(frames) * dt, t1)
    else:
        dt = duration / (frames - 1)
        times = t0 + np.arange(frames) * dt
    times[-1] = t1
    segments = list(choreo.segments)
    if not segments:
        raise ExportError("viewer_timeline: the choreography has no segments")
    starts = np.array([float(s.start) for s in segments])
    seg_idx = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1).astype(np.intp)
    labels = tuple(f"{t:.1f} s · {segments[k].name}" for t, k in zip(times, seg_idx, strict=True))
    return ViewerTimeline(times=times, dt=dt, frame_duration_ms=1000.0 * dt, labels=labels, segment_index=seg_idx,
                          trail_vertices=vertices, trail_seconds=tail)


# -- data encoding ---------------------------------------------------------------------------------------
def _typed(values: FloatArray, decimals: int = 3) -> dict[str, str]:
    """A plotly.js typed-array spec of ``values`` rounded to ``decimals`` (mm for metres), float32."""
    arr = np.ascontiguousarray(np.round(np.asarray(values, dtype=float), decimals), dtype="<f4")
    return {"dtype": "f4", "bdata": base64.b64encode(arr.tobytes()).decode("ascii")}


def _evaluate(choreo: Any, times: FloatArray, derivative: int = 0) -> FloatArray:
    """``choreo.evaluate`` in chunks of bounded size; (T, N, 3)."""
    n = int(choreo.n_drones)
    step = max(1, 2_000_000 // (3 * n))
    parts = [np.asarray(choreo.evaluate(times[k:k + step], derivative=derivative), dtype=float)
             for k in range(0, times.size, step)]
    return np.concatenate(parts, axis=0) if parts else np.empty((0, n, 3))


def _axes(choreo: Any, limits: Limits | None, positions: FloatArray) -> tuple[FloatArray, FloatArray]:
    lo = positions.reshape(-1, 3).min(axis=0)
    hi = positions.reshape(-1, 3).max(axis=0)
    if limits is not None:
        lo = np.minimum(lo, limits.lower)
        hi = np.maximum(hi, limits.upper)
    span = hi - lo
    pad = 0.02 * max(float(span.max()), 0.5)
    half = np.maximum(span / 2 + pad, 0.25)
    mid = (lo + hi) / 2
    return mid - half, mid + half


def _box_trace(limits: Limits | None) -> dict[str, Any]:
    if limits is None:
        return {"type": "scatter3d", "mode": "lines", "x": [], "y": [], "z": [], "name": "flight box",
                "showlegend": False, "hoverinfo": "skip"}
    edges = _box_edges(limits)  # (12, 2, 3)
    pts = np.concatenate([edges, np.full((12, 1, 3), np.nan)], axis=1).reshape(-1, 3)
    coords = [None if math.isnan(v) else round(float(v), 3) for v in pts.ravel()]
    return {"type": "scatter3d", "mode": "lines", "x": coords[0::3], "y": coords[1::3], "z": coords[2::3],
            "name": "flight box", "showlegend": False, "hoverinfo": "skip",
            "line": {"color": "rgba(90,90,100,0.55)", "width": 2}}


def _trail_points(choreo: Any, timeline: ViewerTimeline) -> FloatArray:
    """Trail polylines per frame, (F, N * (V + 1), 3): V vertices per drone, then a NaN break."""
    v = timeline.trail_vertices
    n = int(choreo.n_drones)
    offsets = np.linspace(-timeline.trail_seconds, 0.0, v)  # (V,)
    times = np.clip(timeline.times[:, None] + offsets[None, :], float(choreo.start), float(choreo.end))
    pos = _evaluate(choreo, times.ravel()).reshape(timeline.n_frames, v, n, 3)
    pos = pos.transpose(0, 2, 1, 3)  # (F, N, V, 3)
    gaps = np.full((timeline.n_frames, n, 1, 3), np.nan)
    return np.concatenate([pos, gaps], axis=2).reshape(timeline.n_frames, n * (v + 1), 3)


_HOOK = """
(function () {
  var gd = document.getElementById('{plot_id}');
  var times = %(times)s;
  var labels = %(labels)s;
  var state = {frame: 0, playing: false, frames: times.length, time: times[0], label: labels[0],
               frameDuration: %(duration)s};
  window.swarmchoreoViewer = state;
  function show(name) {
    var k = parseInt(name, 10);
    if (!isNaN(k) && k >= 0 && k < times.length) {
      state.frame = k; state.time = times[k]; state.label = labels[k];
    }
  }
  gd.on('plotly_animatingframe', function (ev) { show(ev.name); state.playing = true; });
  gd.on('plotly_animated', function () { state.playing = false; });
  gd.on('plotly_animationinterrupted', function () { state.playing = false; });
  function ignore() {}
  function play() {
    var restart = state.frame >= times.length - 1;
    Plotly.animate(gd, null, {frame: {duration: state.frameDuration, redraw: true}, fromcurrent: !restart,
                              transition: {duration: 0}, mode: 'immediate'}).catch(ignore);
  }
  function pause() {
    Plotly.animate(gd, [null], {frame: {duration: 0, redraw: false}, transition: {duration: 0},
                                mode: 'immediate'}).catch(ignore);
    state.playing = false;
  }
  state.play = play;
  state.pause = pause;
  gd.on('plotly_buttonclicked', function (ev) {
    var label = ev && ev.button ? ev.button.label : '';
    if (label === 'Play') { play(); } else if (label === 'Pause') { pause(); }
  });
  gd.on('plotly_sliderchange', function (ev) {
    if (ev && ev.step && ev.step.args && ev.step.args[0]) { show(ev.step.args[0][0]); }
  });
})();
"""


def viewer_figure(
    choreo: Any,
    *,
    fps: float = 25,
    trails: bool = True,
    color_by: Literal["segment", "speed"] = "segment",
    trail_seconds: float = 1.0,
    max_frames: int = 1500,
    limits: Limits | None = None,
    title: str | None = None,
) -> dict[str, Any]:
    """The plotly figure of :func:`write_viewer` as a dict (``data``, ``layout``, ``frames``).

    Traces: 0 the flight box, 1 the trails (polylines with NaN breaks), 2 the drones (``customdata`` =
    drone names, ``cf01``..), then (``color_by="segment"``) one legend entry per segment. Frame ``f`` is named
    ``str(f)`` and updates traces 1 and 2; coordinates are float32 typed-array specs
    (``{"dtype": "f4", "bdata": <base64>}``) rounded to mm. ``layout.meta`` holds the frame plan:
    ``times`` (s), ``labels``, ``frame_duration_ms``, ``segment_index``.
    """
    return _build(choreo, fps=fps, trails=trails, color_by=color_by, trail_seconds=trail_seconds,
                  max_frames=max_frames, limits=limits, title=title)[1]


def _build(choreo: Any, *, fps: float, trails: bool, color_by: str, trail_seconds: float, max_frames: int,
           limits: Limits | None, title: str | None) -> tuple[ViewerTimeline, dict[str, Any]]:
    _check_choreo(choreo, "write_viewer")
    if color_by not in ("segment", "speed"):
        raise ExportError(f"color_by must be 'segment' or 'speed', got {color_by!r}")
    lim = _limits(choreo, limits)
    timeline = viewer_timeline(choreo, fps=fps, trails=bool(trails), trail_seconds=trail_seconds,
                               max_frames=max_frames)
    return timeline, _figure(choreo, timeline, lim, color_by, title)


def write_viewer(
    choreo: Any,
    path: str | os.PathLike[str],
    *,
    fps: float = 25,
    trails: bool = True,
    color_by: Literal["segment", "speed"] = "segment",
    trail_seconds: float = 1.0,
    max_frames: int = 1500,
    limits: Limits | None = None,
    title: str | None = None,
    overwrite: bool = True,
) -> Path:
    """Write a self-contained interactive HTML viewer of ``choreo`` to ``path``; returns the path.

    ``fps`` frames per second of show time, played in real time (frame duration ``1000 / fps`` ms; when
    more than ``max_frames`` frames or the point budget would be needed, frames are spread further apart
    and last correspondingly longer, see :func:`viewer_timeline`). ``trails`` draws each drone's last
    ``trail_seconds`` s. ``color_by="segment"`` colours all drones by the current segment (legend lists
    the segments); ``"speed"`` colours each drone by its speed ``||v||`` (m/s, colour bar from 0 to
    ``limits.max_velocity`` or the peak speed). Axes are fixed to the flight box (``limits`` or
    ``choreo.limits``, widened to the trajectories) with equal aspect. plotly.js is inlined, so the file
    works offline. The file is written atomically; ``overwrite=False`` refuses an existing file
    (:class:`~swarmchoreo.core.errors.OutputExistsError`).
    """
    import plotly.io as pio

    _check_choreo(choreo, "write_viewer")
    out = _target(path, overwrite, "viewer")
    timeline, fig = _build(choreo, fps=fps, trails=trails, color_by=color_by, trail_seconds=trail_seconds,
                           max_frames=max_frames, limits=limits, title=title)
    hook = _HOOK % {"times": dumps([round(float(t), 3) for t in timeline.times], indent=None),
                    "duration": dumps(round(timeline.frame_duration_ms, 3), indent=None),
                    "labels": dumps(list(timeline.labels), indent=None).replace("<", "\\u003c")}
    html = pio.to_html(fig, include_plotlyjs=True, full_html=True, auto_play=False, validate=False,
                       post_script=hook, div_id=VIEWER_DIV_ID, default_width="100%", default_height="96vh",
                       config={"responsive": True, "displaylogo": False, "scrollZoom": True})
    html = html.replace("<head>", f"<head><title>{_escape(fig['layout']['title']['text'])}</title>", 1)
    data = html.encode("utf-8")
    write_file(out, lambda fh: fh.write(data))
    return out


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _figure(choreo: Any, timeline: ViewerTimeline, limits: Limits | None, color_by: str,
            title: str | None) -> dict[str, Any]:
    n = int(choreo.n_drones)
    segments = list(choreo.segments)
    positions = _evaluate(choreo, timeline.times)  # (F, N, 3)
    trails = _trail_points(choreo, timeline) if timeline.trail_vertices else None
    lo, hi = _axes(choreo, limits, positions if trails is None else np.concatenate(
        [positions.reshape(-1, 3), trails.reshape(-1, 3)[np.isfinite(trails.reshape(-1, 3)[:, 0])]]))
    span = hi - lo
    ratio = span / float(span.max())

    speeds = None
    cmax = 1.0
    if color_by == "speed":
        speeds = np.linalg.norm(_evaluate(choreo, timeline.times, derivative=1), axis=-1)  # (F, N)
        cmax = float(limits.max_velocity) if limits is not None else max(float(speeds.max()), 1e-3)

    size = float(np.clip(9.0 - 1.6 * math.log10(max(n, 1)), 3.0, 8.0))
    names = drone_names(n)

    def seg_color(k: int) -> str:
        return SEGMENT_COLORS[k % len(SEGMENT_COLORS)]

    def drones_at(f: int) -> dict[str, Any]:
        p = positions[f]
        trace: dict[str, Any] = {"x": _typed(p[:, 0]), "y": _typed(p[:, 1]), "z": _typed(p[:, 2])}
        if speeds is not None:
            trace["marker"] = {"color": _typed(speeds[f], 2)}
        else:
            trace["marker"] = {"color": seg_color(int(timeline.segment_index[f]))}
        return trace

    def trail_at(f: int) -> dict[str, Any]:
        if trails is None:
            return {"x": [], "y": [], "z": []}
        p = trails[f]
        trace: dict[str, Any] = {"x": _typed(p[:, 0]), "y": _typed(p[:, 1]), "z": _typed(p[:, 2])}
        if speeds is None:
            trace["line"] = {"color": seg_color(int(timeline.segment_index[f]))}
        return trace

    drone_marker: dict[str, Any] = {"size": size, "opacity": 1.0, "line": {"width": 0}}
    if speeds is not None:
        drone_marker.update(colorscale="Viridis", cmin=0.0, cmax=cmax, showscale=True,
                            colorbar={"title": {"text": "speed [m/s]"}, "len": 0.6})
    trail0 = trail_at(0)
    drones0 = drones_at(0)
    drones0["marker"] = {**drone_marker, **drones0["marker"]}
    trail_line = {"width": 2, "color": "rgba(120,120,120,0.6)"}
    trail_line.update(trail0.pop("line", {}))
    data: list[dict[str, Any]] = [
        _box_trace(limits),
        {"type": "scatter3d", "mode": "lines", "name": "trails", "showlegend": False, "hoverinfo": "skip",
         "opacity": 0.45, "connectgaps": False, "line": trail_line, **trail0},
        {"type": "scatter3d", "mode": "markers", "name": "drones", "showlegend": False, "customdata": names,
         "hovertemplate": "%{customdata}<br>x %{x:.2f} m<br>y %{y:.2f} m<br>z %{z:.2f} m<extra></extra>",
         **drones0},
    ]
    if speeds is None:  # legend: one entry per segment colour
        for k, seg in enumerate(segments):
            data.append({"type": "scatter3d", "mode": "markers", "x": [None], "y": [None], "z": [None],
                         "name": f"{seg.name} ({float(seg.start):.1f}-{float(seg.end):.1f} s)",
                         "marker": {"color": seg_color(k), "size": 8}, "hoverinfo": "skip", "showlegend": True})

    frames = [{"name": str(f), "data": [trail_at(f), drones_at(f)], "traces": [1, 2]}
              for f in range(timeline.n_frames)]
    steps = [{"method": "animate", "label": label,
              "args": [[str(f)], {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                                  "transition": {"duration": 0}}]}
             for f, label in enumerate(timeline.labels)]
    name = getattr(choreo, "name", "") or "show"
    heading = title if title is not None else (
        f"{name}: {n} drones, {float(choreo.end) - float(choreo.start):.1f} s, {len(segments)} segments")
    axis = {"showbackground": True, "backgroundcolor": "rgb(245,246,250)", "gridcolor": "rgb(220,220,228)",
            "zerolinecolor": "rgb(200,200,210)"}
    layout: dict[str, Any] = {
        "meta": {"times": [round(float(t), 6) for t in timeline.times], "labels": list(timeline.labels),
                 "frame_duration_ms": timeline.frame_duration_ms,
                 "segment_index": [int(k) for k in timeline.segment_index]},
        "title": {"text": heading, "x": 0.02, "xanchor": "left"},
        "uirevision": "swarmchoreo",
        "margin": {"l": 0, "r": 0, "t": 48, "b": 0},
        "paper_bgcolor": "white",
        "legend": {"x": 0.01, "y": 0.92, "bgcolor": "rgba(255,255,255,0.7)"},
        "scene": {
            "xaxis": {**axis, "title": {"text": "x [m]"}, "range": [float(lo[0]), float(hi[0])], "autorange": False},
            "yaxis": {**axis, "title": {"text": "y [m]"}, "range": [float(lo[1]), float(hi[1])], "autorange": False},
            "zaxis": {**axis, "title": {"text": "z [m]"}, "range": [float(lo[2]), float(hi[2])], "autorange": False},
            "aspectmode": "manual",
            "aspectratio": {"x": float(ratio[0]), "y": float(ratio[1]), "z": float(ratio[2])},
            "camera": {"eye": {"x": 1.25, "y": -1.45, "z": 0.85}},
        },
        "updatemenus": [{
            "type": "buttons", "direction": "left", "showactive": False, "x": 0.02, "y": 0.02,
            "xanchor": "left", "yanchor": "bottom", "pad": {"r": 8, "t": 8},
            # "skip": the page script runs Plotly.animate itself (and catches interrupted animations)
            "buttons": [{"label": "Play", "method": "skip", "args": []},
                        {"label": "Pause", "method": "skip", "args": []}],
        }],
        "sliders": [{
            "active": 0, "steps": steps, "x": 0.16, "len": 0.82, "y": 0.02, "yanchor": "bottom",
            "pad": {"t": 8, "b": 4},
            "currentvalue": {"visible": True, "prefix": "t = ", "xanchor": "left",
                             "font": {"size": 14, "color": "rgb(40,40,40)"}},
            "font": {"color": "rgba(0,0,0,0)", "size": 1},  # 1500 step labels would overlap: shown above
            "ticklen": 0, "minorticklen": 0, "tickcolor": "rgba(0,0,0,0)",
            "transition": {"duration": 0},
        }],
    }
    return {"data": data, "layout": layout, "frames": frames}
