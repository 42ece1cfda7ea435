"""Static PNG plots of a planned show (matplotlib, Agg canvas only).

Every function takes a choreography -- any object with ``n_drones``, ``start``, ``end`` (show time,
seconds), ``segments`` (contiguous ``Segment(name, kind, start, end)`` in time order) and
``evaluate(t (T,), derivative=k) -> (T, N, 3)``; ``limits`` (:class:`~swarmchoreo.core.limits.Limits`) and
``collision`` (:class:`~swarmchoreo.core.limits.Ellipsoid`) are used when present.

- :func:`plot_overview` -- one 3D PNG per segment: the segment's trajectories coloured by show time.
- :func:`plot_separation` -- minimum pairwise separation ``min_{i<j} ||E^-1 (p_i - p_j)||`` (ellipsoid
  units) over show time, with the threshold 1 and labelled segment bands; data from
  :func:`separation_series`.
- :func:`plot_dynamics` -- speed, acceleration and tilt over time (maximum over drones and percentiles)
  with the limit lines; data from :func:`dynamics_series`.
- :func:`plot_assignments` -- one 3D panel per transition with an arrow from each drone's start to its
  end position.

Units: metres, seconds, m/s, m/s^2; tilt in degrees (the angle between the thrust direction
``a + g e_z`` and vertical). matplotlib is imported inside the drawing functions only, and only its Agg
canvas is used: no display is needed and the caller's pyplot state is left alone. Files are written
atomically (through :mod:`swarmchoreo.core.files`). The numeric helpers
(:func:`separation_series`, :func:`dynamics_series`) do no I/O and scale to ~1000 drones (a KD-tree
finds the closest pair at each time for large swarms).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.core.files import write_stream_atomic
from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits
from swarmchoreo.core.neighbours import closest_pairs
from swarmchoreo.core.types import FloatArray, IntArray, drone_name

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "DynamicsSeries",
    "SeparationSeries",
    "dynamics_series",
    "plot_assignments",
    "plot_dynamics",
    "plot_overview",
    "plot_separation",
    "separation_series",
]


TIME_COLORMAP = "viridis_r"
"""Show-time colouring of trajectories: yellow at the beginning of a segment, blue at its end."""

_PAIRS_MAX_DRONES = 96  # above this, separation_series uses a KD-tree per time instead of all pairs
_CHUNK_VALUES = 3_000_000  # floats held at once while evaluating / comparing
_OVERVIEW_SEGMENTS = 30_000  # line segments per overview figure
_MAX_SERIES_SAMPLES = 4000
_MAX_SERIES_SAMPLES_LARGE = 1500  # for swarms above _PAIRS_MAX_DRONES drones
_SAMPLES_PER_SECOND = 50.0


# -- results ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SeparationSeries:
    """Minimum pairwise separation over show time.

    ``times`` (T,) s; ``separation`` (T,) is ``min_{i<j} ||E^-1 (p_i(t) - p_j(t))||`` in ellipsoid units
    (``inf`` with fewer than two drones); ``pairs`` (T, 2) the closest pair ``(i, j)``, ``i < j``, at each
    time (``-1`` with fewer than two drones); ``radii`` the ellipsoid radii ``E`` (m).
    """

    times: FloatArray
    separation: FloatArray
    pairs: IntArray
    radii: tuple[float, float, float]

    @property
    def minimum(self) -> float:
        """Smallest sampled separation (ellipsoid units)."""
        return float(np.min(self.separation)) if self.separation.size else math.inf

    @property
    def argmin(self) -> int:
        """Index into ``times`` of the smallest sampled separation."""
        return int(np.argmin(self.separation))


@dataclass(frozen=True)
class DynamicsSeries:
    """Speed, acceleration and tilt over show time, reduced over the drones.

    ``times`` (T,) s. ``speed`` / ``acceleration`` / ``tilt_deg`` (T,) are the maxima over drones of
    ``||v||`` (m/s), ``||a||`` (m/s^2) and the tilt ``atan2(||a_xy||, a_z + g)`` (degrees).
    ``percentiles`` (P,) in percent; ``speed_percentiles`` / ``acceleration_percentiles`` /
    ``tilt_percentiles_deg`` (P, T) are those percentiles over drones at each time.
    """

    times: FloatArray
    speed: FloatArray
    acceleration: FloatArray
    tilt_deg: FloatArray
    percentiles: FloatArray
    speed_percentiles: FloatArray
    acceleration_percentiles: FloatArray
    tilt_percentiles_deg: FloatArray


# -- validation ------------------------------------------------------------------------------------------
def _check_choreo(choreo: Any, what: str) -> None:
    missing = [name for name in ("n_drones", "start", "end", "segments", "evaluate") if not hasattr(choreo, name)]
    if missing:
        raise ExportError(
            f"{what} needs a Choreography (n_drones, start, end, segments, evaluate); "
            f"{type(choreo).__name__} lacks {', '.join(missing)}"
        )
    if int(choreo.n_drones) < 1:
        raise ExportError(f"{what}: the choreography has no drones")
    if not float(choreo.end) > float(choreo.start):
        raise ExportError(f"{what}: the choreography ends ({choreo.end}) before it starts ({choreo.start})")


def _times(choreo: Any, times: ArrayLike | None, samples: int | None, *, large: bool) -> FloatArray:
    """The sample times: ``times`` as given, or a uniform grid plus every segment boundary."""
    t0, t1 = float(choreo.start), float(choreo.end)
    if times is not None:
        tt = np.asarray(times, dtype=float)
        if tt.ndim != 1 or tt.size == 0 or not np.all(np.isfinite(tt)):
            raise ExportError(f"times must be a non-empty 1-D array of finite show times, got shape {tt.shape}")
        return tt
    if samples is None:
        cap = _MAX_SERIES_SAMPLES_LARGE if large else _MAX_SERIES_SAMPLES
        samples = int(min(max(math.ceil((t1 - t0) * _SAMPLES_PER_SECOND) + 1, 200), cap))
    if isinstance(samples, bool) or int(samples) < 2:
        raise ExportError(f"samples must be an integer >= 2, got {samples!r}")
    bounds = [float(s.start) for s in choreo.segments] + [float(s.end) for s in choreo.segments]
    grid = np.concatenate([np.linspace(t0, t1, int(samples)), np.clip(bounds, t0, t1)])
    return np.unique(grid)


def _chunks(count: int, per_item: int) -> list[slice]:
    step = max(1, _CHUNK_VALUES // max(per_item, 1))
    return [slice(k, min(k + step, count)) for k in range(0, count, step)]


def _collision(choreo: Any, collision: Ellipsoid | None) -> Ellipsoid:
    ell = collision if collision is not None else getattr(choreo, "collision", None)
    if ell is None:
        raise ExportError("the choreography has no collision ellipsoid: pass collision=Ellipsoid(...)")
    if not isinstance(ell, Ellipsoid):
        raise ExportError(f"collision must be a swarmchoreo.Ellipsoid, got {type(ell).__name__}")
    return ell


def _limits(choreo: Any, limits: Limits | None = None) -> Limits | None:
    lim = limits if limits is not None else getattr(choreo, "limits", None)
    if lim is not None and not isinstance(lim, Limits):
        raise ExportError(f"limits must be a swarmchoreo.Limits, got {type(lim).__name__}")
    return lim


# -- numerics (no I/O) -----------------------------------------------------------------------------------
def separation_series(
    choreo: Any,
    times: ArrayLike,
    *,
    collision: Ellipsoid | None = None,
    method: Literal["auto", "pairs", "tree"] = "auto",
) -> SeparationSeries:
    """Minimum pairwise separation ``min_{i<j} ||E^-1 (p_i(t) - p_j(t))||`` at each of ``times`` (T,) s.

    ``E`` is ``collision`` or else ``choreo.collision``. ``method="pairs"`` compares all N(N-1)/2 pairs
    (vectorized over times); ``"tree"`` finds each time's closest pair with a KD-tree in the scaled
    coordinates ``E^-1 p`` (exact, O(N log N) per time); ``"auto"`` uses pairs up to 96 drones.
    Returns a :class:`SeparationSeries`; positions are evaluated in chunks so memory stays bounded.
    """
    _check_choreo(choreo, "separation_series")
    if method not in ("auto", "pairs", "tree"):
        raise ExportError(f"method must be 'auto', 'pairs' or 'tree', got {method!r}")
    ell = _collision(choreo, collision)
    tt = np.asarray(times, dtype=float)
    if tt.ndim != 1 or not np.all(np.isfinite(tt)):
        raise ExportError(f"times must be a 1-D array of finite show times, got shape {tt.shape}")
    n = int(choreo.n_drones)
    sep = np.full(tt.size, math.inf)
    pairs = np.full((tt.size, 2), -1, dtype=np.intp)
    if n < 2 or tt.size == 0:
        return SeparationSeries(tt, sep, pairs, ell.radii)
    use_tree = method == "tree" or (method == "auto" and n > _PAIRS_MAX_DRONES)
    inv = ell.inverse
    for sl in _chunks(tt.size, n * 3 * (1 if use_tree else 8)):
        q = np.asarray(choreo.evaluate(tt[sl]), dtype=float) * inv  # (Tc, N, 3) scaled
        d, p = closest_pairs(q, method="tree" if use_tree else "pairs")
        sep[sl] = d
        pairs[sl] = p
    return SeparationSeries(tt, sep, pairs, ell.radii)


def dynamics_series(
    choreo: Any,
    times: ArrayLike,
    *,
    percentiles: Sequence[float] = (50.0,),
) -> DynamicsSeries:
    """Speed ``||v||`` (m/s), acceleration ``||a||`` (m/s^2) and tilt (degrees) at each of ``times`` (T,).

    The tilt of a drone is the angle between ``a + g e_z`` and vertical, ``atan2(||a_xy||, a_z + g)``.
    Reduced over the drones to the maximum and to the given ``percentiles`` (in percent, 0..100).
    Returns a :class:`DynamicsSeries`.
    """
    _check_choreo(choreo, "dynamics_series")
    tt = np.asarray(times, dtype=float)
    if tt.ndim != 1 or not np.all(np.isfinite(tt)):
        raise ExportError(f"times must be a 1-D array of finite show times, got shape {tt.shape}")
    pct = np.asarray(list(percentiles), dtype=float).reshape(-1)
    if np.any((pct < 0) | (pct > 100)) or not np.all(np.isfinite(pct)):
        raise ExportError(f"percentiles must lie in [0, 100], got {pct.tolist()}")
    n = int(choreo.n_drones)
    t_count, p_count = tt.size, pct.size
    speed, acc, tilt = np.empty(t_count), np.empty(t_count), np.empty(t_count)
    speed_p, acc_p, tilt_p = (np.empty((p_count, t_count)) for _ in range(3))
    for sl in _chunks(t_count, n * 3 * 3):
        v = np.asarray(choreo.evaluate(tt[sl], derivative=1), dtype=float)
        a = np.asarray(choreo.evaluate(tt[sl], derivative=2), dtype=float)
        s = np.linalg.norm(v, axis=-1)  # (Tc, N)
        m = np.linalg.norm(a, axis=-1)
        g = np.degrees(np.arctan2(np.linalg.norm(a[..., :2], axis=-1), a[..., 2] + GRAVITY))
        speed[sl], acc[sl], tilt[sl] = s.max(axis=1), m.max(axis=1), g.max(axis=1)
        if p_count:
            speed_p[:, sl] = np.percentile(s, pct, axis=1)
            acc_p[:, sl] = np.percentile(m, pct, axis=1)
            tilt_p[:, sl] = np.percentile(g, pct, axis=1)
    return DynamicsSeries(tt, speed, acc, tilt, pct, speed_p, acc_p, tilt_p)


# -- files -----------------------------------------------------------------------------------------------
def _target(path: str | os.PathLike[str], overwrite: bool, what: str) -> Path:
    out = Path(path)
    if out.is_dir():
        raise ExportError(f"cannot write the {what} to {out}: it is a directory")
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out} already exists (pass overwrite=True to replace it)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExportError(f"cannot create the folder for {out}: {exc}") from exc
    return out


def write_file(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Call ``write(fh)`` and put the result at ``path`` through the one atomic writer
    (:func:`swarmchoreo.core.files.write_stream_atomic`, its permission policy included); the
    overwrite decision was taken by :func:`_target`. An ``OSError`` becomes
    :class:`~swarmchoreo.core.errors.ExportError`."""
    try:
        write_stream_atomic(path, write, overwrite=True)
    except OSError as exc:
        raise ExportError(f"cannot write {path}: {exc}") from exc


def _save(fig: Figure, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    write_file(path, lambda fh: fig.savefig(fh, format="png", metadata={"Software": None}))
    return path


def _check_dpi(dpi: float) -> float:
    if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not math.isfinite(dpi) or dpi <= 0:
        raise ExportError(f"dpi must be a positive number, got {dpi!r}")
    return float(dpi)


def _slug(name: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.")
    return slug or "segment"


# -- drawing helpers -------------------------------------------------------------------------------------
def _box_edges(limits: Limits) -> FloatArray:
    """The 12 edges of the flight box as segments, (12, 2, 3) m."""
    lo, hi = limits.lower, limits.upper
    corners = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    edges = [(i, i | (1 << a)) for i in range(8) for a in range(3) if not (i >> a) & 1]
    return np.stack([corners[[i, j]] for i, j in edges])


def _extent(*clouds: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Axis limits (lo, hi), each (3,) m, around all ``clouds`` (..., 3); every axis at least 0.2 m."""
    pts = np.concatenate([c.reshape(-1, 3) for c in clouds], axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    pad = 0.04 * max(float(span.max()), 0.2)
    half = np.maximum(span / 2 + pad, 0.1)
    mid = (lo + hi) / 2
    return mid - half, mid + half


def _style_3d(ax: Any, lo: FloatArray, hi: FloatArray, title: str) -> None:
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(float(v) for v in hi - lo), zoom=0.9)  # one metre is as long on every axis
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title, fontsize=10, parse_math=False)  # names are free text, not mathtext
    ax.view_init(elev=24, azim=-58)


def _marker_size(n: int) -> float:
    return float(np.clip(36.0 * 49.0 / max(n, 1), 4.0, 36.0))


_BAND_COLORS = {"takeoff": "#dfe8f3", "landing": "#dfe8f3", "transition": "#eeeeee", "primitive": "#fbf1dc"}


def _segment_bands(ax: Axes, segments: Sequence[Any], *, labels: bool, notes: Sequence[str] | None = None) -> None:
    """Shade each segment's time span (colour by kind) and, if ``labels``, write its name at the top."""
    from matplotlib.transforms import blended_transform_factory

    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for k, seg in enumerate(segments):
        ax.axvspan(
            float(seg.start),
            float(seg.end),
            color=_BAND_COLORS.get(str(seg.kind), "#f3f3f3"),
            alpha=0.8 if k % 2 == 0 else 0.5,
            lw=0,
            zorder=0,
        )
        if k > 0:
            ax.axvline(float(seg.start), color="0.6", lw=0.6, zorder=0.5)
        if labels:
            text = str(seg.name) if notes is None else f"{seg.name}\n{notes[k]}"
            ax.text(
                (float(seg.start) + float(seg.end)) / 2,
                0.98,
                text,
                transform=trans,
                ha="center",
                va="top",
                fontsize=7,
                parse_math=False,
                color="0.25",
                clip_on=True,
                zorder=3,
            )


# -- plot_overview ---------------------------------------------------------------------------------------
def plot_overview(
    choreo: Any,
    out_dir: str | os.PathLike[str],
    *,
    limits: Limits | None = None,
    dpi: float = 100,
    overwrite: bool = True,
) -> list[Path]:
    """Write one 3D overview PNG per segment into ``out_dir`` (created); returns the paths in segment order.

    Each figure shows the drones' trajectories over the segment ``[start, end]`` coloured by show time
    (yellow to blue, with a colour bar in seconds), hollow markers at the start and solid markers at the
    end positions, and the flight box (``limits`` or ``choreo.limits``) dashed; axes in metres with equal
    aspect. Files are named ``NN-<segment name>.png`` (``NN`` 1-based, zero-padded; characters other than
    letters, digits, ``.``, ``_``, ``-`` become ``-``). The number of drawn line segments is capped
    (~30 000 per figure, ~15 samples per second): for big swarms the trajectories of an evenly spread
    subset of drones (at least 64, named in the subtitle) are drawn, and the markers of all of them.
    ``overwrite=False`` refuses existing files (:class:`~swarmchoreo.core.errors.OutputExistsError`).
    """
    _check_choreo(choreo, "plot_overview")
    lim = _limits(choreo, limits)
    res = _check_dpi(dpi)
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"cannot write the overview into {folder}: it is not a directory")
    segments = list(choreo.segments)
    if not segments:
        raise ExportError("plot_overview: the choreography has no segments")
    width = max(2, len(str(len(segments))))
    targets = [folder / f"{k:0{width}d}-{_slug(str(seg.name))}.png" for k, seg in enumerate(segments, start=1)]
    for target in targets:
        _target(target, overwrite, "overview")
    for k, (seg, target) in enumerate(zip(segments, targets, strict=True), start=1):
        fig = _draw_overview(choreo, seg, lim, res, f"segment {k}/{len(segments)}")
        _save(fig, target)
    return targets


def _overview_sampling(n: int, duration: float) -> tuple[int, int]:
    """(samples per drone, drones drawn) for an overview of ``n`` drones over ``duration`` s.

    About 15 samples per second (at least 120, at most 900) within a budget of ~30 000 line segments;
    when the budget cannot give every drone that resolution, at least 64 evenly spread drones are drawn.
    """
    if duration <= 0:
        return 1, n
    wanted = int(np.clip(math.ceil(duration * 15.0) + 1, 120, 900))
    drawn = min(n, max(64, _OVERVIEW_SEGMENTS // wanted))
    samples = int(np.clip(_OVERVIEW_SEGMENTS // drawn, 8, wanted))
    return samples, drawn


def _draw_overview(choreo: Any, seg: Any, limits: Limits | None, dpi: float, label: str) -> Figure:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n = int(choreo.n_drones)
    t0, t1 = float(seg.start), float(seg.end)
    count, drawn = _overview_sampling(n, t1 - t0)
    times = np.linspace(t0, t1, count)
    path = np.asarray(choreo.evaluate(times), dtype=float)  # (T, N, 3)
    shown = np.unique(np.linspace(0, n - 1, drawn).round().astype(np.intp))  # drones whose paths are drawn

    clouds = [path]
    edges = _box_edges(limits) if limits is not None else None
    if edges is not None:
        clouds.append(edges)
    lo, hi = _extent(*clouds)
    cmap = colormaps[TIME_COLORMAP]
    norm = Normalize(vmin=t0, vmax=t1 if t1 > t0 else t0 + 1.0)
    marker = _marker_size(n)

    fig = Figure(figsize=(9.0, 7.0), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=0.88, bottom=0.02, top=0.92)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    if edges is not None:
        ax.add_collection3d(Line3DCollection(list(edges), colors="0.55", linewidths=0.8, linestyles="--"))
    if count > 1:
        sub = path[:, shown]
        segs = np.stack([sub[:-1], sub[1:]], axis=2).transpose(1, 0, 2, 3).reshape(-1, 2, 3)
        lines = Line3DCollection(list(segs), cmap=cmap, norm=norm, linewidths=1.0 if shown.size <= 100 else 0.7)
        lines.set_array(np.tile((times[:-1] + times[1:]) / 2, shown.size))
        ax.add_collection3d(lines)
    first, last = path[0], path[-1]
    ax.scatter(
        first[:, 0],
        first[:, 1],
        first[:, 2],
        s=marker,
        facecolors="none",
        edgecolors="0.2",
        linewidths=0.8,
        depthshade=False,
        label=f"start, t = {t0:g} s",
    )
    ax.scatter(
        last[:, 0],
        last[:, 1],
        last[:, 2],
        s=marker,
        c=[cmap(norm(t1))],
        edgecolors="0.15",
        linewidths=0.3,
        depthshade=False,
        label=f"end, t = {t1:g} s",
    )
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    which = "all trajectories" if shown.size == n else f"trajectories of {shown.size} of {n} drones"
    _style_3d(ax, lo, hi, f"{label}: {seg.kind}, t = {t0:g} to {t1:g} s, {which}")
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=fig.add_axes((0.9, 0.2, 0.018, 0.6)))
    bar.set_label("show time t [s]")
    name = getattr(choreo, "name", "")
    fig.suptitle(f"{name + ': ' if name else ''}{seg.name} ({n} drones)", fontsize=12, parse_math=False)
    return fig


# -- plot_separation -------------------------------------------------------------------------------------
def plot_separation(
    choreo: Any,
    path: str | os.PathLike[str],
    *,
    report: Any = None,
    collision: Ellipsoid | None = None,
    times: ArrayLike | None = None,
    samples: int | None = None,
    dpi: float = 100,
    overwrite: bool = True,
) -> Path:
    """Write a PNG of the minimum pairwise separation over show time to ``path``; returns the path.

    The curve is :func:`separation_series` (ellipsoid units, 1 = touching ellipsoids) on ``times`` or on
    a uniform grid of ``samples`` points (default ~50 per second, at most 4000, 1500 above 96 drones)
    plus every segment boundary. The threshold 1 is drawn in red with the unsafe region shaded;
    segments are shaded bands labelled with their name and their sampled minimum; the sampled minimum
    is marked with its pair. If a ``report`` (:class:`~swarmchoreo.choreography.proof.SafetyReport`) is given, its
    certified ``min_separation`` is drawn as a dotted line and its ``closest`` ``(i, j, t)`` is marked.
    """
    _check_choreo(choreo, "plot_separation")
    res = _check_dpi(dpi)
    out = _target(path, overwrite, "separation plot")
    n = int(choreo.n_drones)
    tt = _times(choreo, times, samples, large=n > _PAIRS_MAX_DRONES)
    series = separation_series(choreo, tt, collision=collision)
    fig = _draw_separation(choreo, series, report, res)
    return _save(fig, out)


def _draw_separation(choreo: Any, series: SeparationSeries, report: Any, dpi: float) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.6), dpi=dpi, layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    t, s = series.times, series.separation
    segments = list(choreo.segments)
    finite = np.isfinite(s)
    notes = []
    for seg in segments:
        inside = finite & (t >= float(seg.start)) & (t <= float(seg.end))
        notes.append(f"min {float(s[inside].min()):.2f}" if inside.any() else "")
    _segment_bands(ax, segments, labels=True, notes=notes)
    name = getattr(choreo, "name", "")
    n = int(choreo.n_drones)
    rx, ry, rz = series.radii
    title = (
        f"{name + ': ' if name else ''}minimum pairwise separation, {int(choreo.n_drones)} drones, "
        f"E = diag({rx:g}, {ry:g}, {rz:g}) m"
    )
    ax.set_title(title, fontsize=11, parse_math=False)
    ax.set_xlabel("show time t [s]")
    ax.set_ylabel(r"$\min_{i<j}\ \|E^{-1}(p_i - p_j)\|$")
    ax.set_xlim(float(choreo.start), float(choreo.end))
    if not finite.any():
        ax.text(0.5, 0.5, "fewer than two drones: no pairs", transform=ax.transAxes, ha="center", va="center")
        ax.set_ylim(0.0, 2.0)
        return fig
    top = max(float(s[finite].max()), 1.0) * 1.25
    ax.axhspan(0.0, 1.0, color="#d62728", alpha=0.08, lw=0, zorder=0.6)
    ax.axhline(1.0, color="#d62728", lw=1.4, ls="--", label="threshold 1 (ellipsoids touch)", zorder=2)
    ax.plot(t, s, color="#1f4e9a", lw=1.4, label="sampled minimum over pairs", zorder=4)
    k = series.argmin
    i, j = (int(v) for v in series.pairs[k])
    ax.plot(
        [t[k]],
        [s[k]],
        "o",
        color="#1f4e9a",
        ms=6,
        zorder=5,
        label=f"sampled min {s[k]:.3f} ({drone_name(i, n)} and {drone_name(j, n)} at t = {t[k]:.2f} s)",
    )
    if report is not None:
        certified = getattr(report, "min_separation", None)
        if certified is not None and math.isfinite(float(certified)):
            ax.axhline(
                float(certified),
                color="#2ca02c",
                lw=1.2,
                ls=":",
                zorder=3,
                label=f"certified lower bound {float(certified):.3f}",
            )
        closest = getattr(report, "closest", None)
        if closest is not None and len(closest) == 3:
            ci, cj, ct = closest
            ax.axvline(
                float(ct),
                color="#2ca02c",
                lw=0.9,
                ls="-.",
                zorder=3,
                label=f"report closest: {drone_name(int(ci), n)} and {drone_name(int(cj), n)} at t = {float(ct):.2f} s",
            )
    ax.set_ylim(0.0, top)
    ax.grid(True, axis="y", color="0.85", lw=0.6)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    return fig


# -- plot_dynamics ---------------------------------------------------------------------------------------
def plot_dynamics(
    choreo: Any,
    path: str | os.PathLike[str],
    *,
    percentiles: Sequence[float] = (50.0, 95.0),
    limits: Limits | None = None,
    times: ArrayLike | None = None,
    samples: int | None = None,
    dpi: float = 100,
    overwrite: bool = True,
) -> Path:
    """Write a three-panel PNG of speed (m/s), acceleration (m/s^2) and tilt (deg) over show time.

    Each panel draws the maximum over drones (solid) and the given ``percentiles`` over drones (thin
    lines; ``()`` for none), the limit from ``limits`` or ``choreo.limits`` (``max_velocity``,
    ``max_acceleration``, ``max_tilt_deg`` when set) as a red dashed line, and the segments as shaded
    bands labelled in the top panel. Data: :func:`dynamics_series` on ``times`` or on a uniform grid of
    ``samples`` points (default ~50 per second, at most 4000) plus the segment boundaries.
    """
    _check_choreo(choreo, "plot_dynamics")
    res = _check_dpi(dpi)
    lim = _limits(choreo, limits)
    out = _target(path, overwrite, "dynamics plot")
    tt = _times(choreo, times, samples, large=int(choreo.n_drones) > _PAIRS_MAX_DRONES)
    series = dynamics_series(choreo, tt, percentiles=percentiles)
    fig = _draw_dynamics(choreo, series, lim, res)
    return _save(fig, out)


def _draw_dynamics(choreo: Any, series: DynamicsSeries, limits: Limits | None, dpi: float) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 8.0), dpi=dpi, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    segments = list(choreo.segments)
    panels = [
        ("speed [m/s]", series.speed, series.speed_percentiles, limits.max_velocity if limits else None, "m/s"),
        (
            "acceleration [m/s²]",
            series.acceleration,
            series.acceleration_percentiles,
            limits.max_acceleration if limits else None,
            "m/s²",
        ),
        ("tilt [deg]", series.tilt_deg, series.tilt_percentiles_deg, limits.max_tilt_deg if limits else None, "°"),
    ]
    shades = ["#ff7f0e", "#2ca02c", "#9467bd", "#8c564b"]
    styles = ["-", "--", "-.", ":"]
    for k, (ax, (label, peak, pct, limit, unit)) in enumerate(zip(axes, panels, strict=True)):
        _segment_bands(ax, segments, labels=k == 0)
        ax.plot(series.times, peak, color="#1f4e9a", lw=1.3, label="max over drones", zorder=4)
        for p, (q, row) in enumerate(zip(series.percentiles, pct, strict=True)):
            ax.plot(
                series.times,
                row,
                color=shades[p % len(shades)],
                ls=styles[p % len(styles)],
                lw=0.9,
                zorder=3,
                label=f"{q:g}th percentile",
            )
        top = float(np.max(peak)) if peak.size else 1.0
        if limit is not None:
            ax.axhline(float(limit), color="#d62728", lw=1.3, ls="--", zorder=5, label=f"limit {float(limit):g} {unit}")
            top = max(top, float(limit))
        ax.set_ylim(0.0, max(top, 1e-3) * 1.22)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", color="0.85", lw=0.6)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, frameon=False)
    axes[-1].set_xlabel("show time t [s]")
    axes[-1].set_xlim(float(choreo.start), float(choreo.end))
    name = getattr(choreo, "name", "")
    axes[0].set_title(f"{name + ': ' if name else ''}dynamics of {int(choreo.n_drones)} drones", fontsize=11,
                      parse_math=False)
    return fig


# -- plot_assignments ------------------------------------------------------------------------------------
def _check_transitions(transitions: Sequence[Any]) -> list[tuple[str, FloatArray, FloatArray]]:
    items = list(transitions)
    if not items:
        raise ExportError("plot_assignments needs at least one (name, start_positions, end_positions) transition")
    out = []
    for k, item in enumerate(items):
        try:
            name, start, end = item
        except (TypeError, ValueError):
            raise ExportError(f"transitions[{k}] must be a (name, start_positions, end_positions) triple") from None
        a = np.asarray(start, dtype=float)
        b = np.asarray(end, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or a.shape[0] < 1:
            raise ExportError(
                f"transitions[{k}] ({name}): start and end positions must both be (N, 3) with N >= 1, "
                f"got {a.shape} and {b.shape}"
            )
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ExportError(f"transitions[{k}] ({name}): positions must be finite")
        out.append((str(name), a, b))
    return out


def plot_assignments(
    transitions: Sequence[tuple[str, ArrayLike, ArrayLike]],
    path: str | os.PathLike[str],
    *,
    limits: Limits | None = None,
    dpi: float = 100,
    overwrite: bool = True,
) -> Path:
    """Write a PNG with one 3D panel per transition: an arrow from each drone's start to its end position.

    ``transitions`` is a sequence of ``(name, start_positions (N, 3), end_positions (N, 3))`` in metres,
    row ``n`` being drone ``n`` (so the arrows show the assignment). Arrows are coloured by the distance
    travelled; start positions are hollow and end positions solid markers; ``limits`` adds the flight
    box. Panels are laid out in up to three columns with equal-aspect axes in metres.
    """
    items = _check_transitions(transitions)
    if limits is not None and not isinstance(limits, Limits):
        raise ExportError(f"limits must be a swarmchoreo.Limits, got {type(limits).__name__}")
    res = _check_dpi(dpi)
    out = _target(path, overwrite, "assignment plot")
    fig = _draw_assignments(items, limits, res)
    return _save(fig, out)


def _draw_assignments(items: list[tuple[str, FloatArray, FloatArray]], limits: Limits | None, dpi: float) -> Figure:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    cols = min(3, len(items))
    rows = math.ceil(len(items) / cols)
    fig = Figure(figsize=(5.2 * cols + 0.8, 5.0 * rows), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=0.9, bottom=0.03, top=0.9, wspace=0.05, hspace=0.12)
    cmap = colormaps["plasma"]
    longest = max(float(np.max(np.linalg.norm(b - a, axis=1))) for _, a, b in items)
    norm = Normalize(vmin=0.0, vmax=longest if longest > 0 else 1.0)
    edges = _box_edges(limits) if limits is not None else None
    for k, (name, a, b) in enumerate(items):
        ax: Any = fig.add_subplot(rows, cols, k + 1, projection="3d")
        clouds = [a, b] + ([edges] if edges is not None else [])
        lo, hi = _extent(*clouds)
        if edges is not None:
            ax.add_collection3d(Line3DCollection(list(edges), colors="0.6", linewidths=0.7, linestyles="--"))
        d = b - a
        dist = np.linalg.norm(d, axis=1)
        moving = dist > 1e-9
        colors = cmap(norm(dist[moving]))
        if moving.any():
            # arrow heads scale with the arrow length in mplot3d: a fixed fraction keeps them visible
            ax.quiver(
                a[moving, 0],
                a[moving, 1],
                a[moving, 2],
                d[moving, 0],
                d[moving, 1],
                d[moving, 2],
                colors=colors,
                arrow_length_ratio=0.18,
                linewidths=0.9,
                normalize=False,
            )
        marker = _marker_size(a.shape[0]) * 0.7
        ax.scatter(
            a[:, 0], a[:, 1], a[:, 2], s=marker, facecolors="none", edgecolors="0.3", linewidths=0.7, depthshade=False
        )
        ax.scatter(b[:, 0], b[:, 1], b[:, 2], s=marker, c="0.1", depthshade=False)
        _style_3d(ax, lo, hi, f"{name}: {a.shape[0]} drones, mean {dist.mean():.2f} m, max {dist.max():.2f} m")
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=fig.add_axes((0.92, 0.25, 0.014, 0.5)))
    bar.set_label("distance travelled [m]")
    fig.suptitle("transition assignments: start (hollow) to end (solid)", fontsize=12)
    return fig


def plot_bode(
    response: Any,
    path: str | os.PathLike[str],
    *,
    model: bool = True,
    dpi: float = 100,
    overwrite: bool = True,
    title: str = "Closed-loop frequency response",
    compare: Any = None,
    compare_label: str = "fleet",
    estimates: Any = None,
) -> Path:
    """Bode plot PNG of a :class:`~swarmchoreo.sync.FrequencyResponse`: gain in dB and phase in
    degrees over a logarithmic frequency axis (Hz), one colour per axis: the table (markers and
    lines; with ``model``, the fitted model as thin lines). ``compare`` (another response, e.g. the
    fleet's) is drawn dashed as ``compare_label``; ``estimates`` (x, y, z
    :class:`~swarmchoreo.sync.AxisEstimate` or ``None``, e.g. a rehearsal log's) as hollow markers
    where they count (weight > 0). ``title`` names it (a drone's name, for a per-drone plot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = _target(path, overwrite, "Bode plot")
    fig = Figure(figsize=(8, 6), dpi=_check_dpi(dpi))
    FigureCanvasAgg(fig)
    ax_gain, ax_phase = fig.subplots(2, 1, sharex=True)
    fitted = None
    if model:
        try:
            fitted = response.model if response.model is not None else response.fit_model()
        except Exception:  # a response too sparse to fit still gets its measured points drawn
            fitted = None

    def db(g: Any) -> Any:
        return 20.0 * np.log10(np.maximum(np.asarray(g, dtype=float), 1e-12))

    for axis, (name, color) in enumerate(zip("xyz", ("tab:blue", "tab:orange", "tab:green"), strict=True)):
        f, g, p = response.measured(axis=axis)
        if f.size == 0:
            continue
        ax_gain.plot(f, db(g), "o-", color=color, ms=3.5, lw=1.2, label=f"{name}")
        ax_phase.plot(f, np.degrees(p), "o-", color=color, ms=3.5, lw=1.2)
        if compare is not None:
            fc, gc, pc = compare.measured(axis=axis)
            if fc.size:
                ax_gain.plot(fc, db(gc), "--", color=color, lw=0.9, alpha=0.7, label=f"{name} {compare_label}")
                ax_phase.plot(fc, np.degrees(pc), "--", color=color, lw=0.9, alpha=0.7)
        if estimates is not None and estimates[axis] is not None:
            est = estimates[axis]
            used = np.asarray(est.weight) > 0
            if np.any(used):
                h = np.asarray(est.response)[used]
                ax_gain.plot(np.asarray(est.frequencies_hz)[used], db(np.abs(h)), "o", mfc="none", color=color, ms=6,
                             label=f"{name} log")
                ax_phase.plot(np.asarray(est.frequencies_hz)[used], np.degrees(np.unwrap(np.angle(h))), "o",
                              mfc="none", color=color, ms=6)
        if fitted is not None:
            fine = np.geomspace(f.min(), f.max(), 200)
            hm = np.asarray(fitted.response(fine, axis=axis))
            ax_gain.plot(fine, db(np.abs(hm)), "-", color=color, alpha=0.4, lw=0.8, label=f"{name} model")
            ax_phase.plot(fine, np.degrees(np.unwrap(np.angle(hm))), "-", color=color, alpha=0.4, lw=0.8)
    ax_gain.set_xscale("log")
    ax_gain.set_ylabel("gain (dB)")
    ax_gain.axhline(0.0, color="0.6", lw=0.8, ls="--")
    ax_gain.legend(fontsize=7, ncol=3)
    ax_gain.grid(alpha=0.3, which="both")
    ax_phase.set_ylabel("phase (deg)")
    ax_phase.set_xlabel("frequency (Hz, log scale)")
    ax_phase.grid(alpha=0.3, which="both")
    fig.suptitle(title, parse_math=False)
    return _save(fig, out)
