"""Static PNG previews of motion primitives, in the style of the paper's Fig. 2 and Fig. 3.

Each preview has two 3D panels drawn with equal axis aspect and axes in metres:

- (a) a snapshot of the swarm at the primitive's ``start`` (solid markers), with hollow markers at
  the rest positions ``mp.center`` when those are rest positions (see :func:`has_rest_positions`:
  true for waves; a rotation's centres lie on its axis and are not drawn by default);
- (b) every drone's trajectory over one period of the slowest frequency, starting at ``start`` (or
  over the whole window if that is shorter), coloured by show time from yellow to blue, with
  hollow markers at the beginning and solid markers at the end of the drawn interval.

If flight ``limits`` are given, their box is drawn in both panels. Files are written atomically
(through :mod:`swarmchoreo.core.files`). matplotlib is imported only when a
preview is drawn, and only its Agg canvas is used: no display is needed and the caller's pyplot
backend is left alone.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmchoreo.core.errors import ExportError, LimitsError, OutputExistsError, PrimitiveError
from swarmchoreo.core.files import write_stream_atomic
from swarmchoreo.core.limits import Limits
from swarmchoreo.core.types import FloatArray
from swarmchoreo.primitives.motion import MotionPrimitive

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["has_rest_positions", "preview_paths", "preview_primitive", "preview_show", "trajectory_window"]


COLORMAP = "cividis_r"
"""Time colouring of trajectories: yellow at the beginning of the drawn interval, blue at the end."""

FIGSIZE = (13.0, 5.2)
"""Figure size in inches; at the default ``dpi=100`` a preview is 1300 x 520 pixels."""

_MAX_SEGMENTS = 24_000  # total line segments drawn in panel (b); keeps large swarms fast
_MIN_SAMPLES = 16
_MAX_SAMPLES = 361
_SAMPLES_PER_FAST_PERIOD = 48


# -- what to draw (pure numerics) ------------------------------------------------------------------------
def trajectory_window(mp: MotionPrimitive) -> tuple[float, float]:
    """Show-time interval ``(t0, t1)`` drawn in panel (b), seconds.

    One period ``2 pi / min |w_m|`` of the slowest non-zero frequency from ``mp.start``, cut at
    ``mp.end``; the whole window if no mode moves.
    """
    w = np.abs(mp.frequencies)
    w = w[w > 0]
    if w.size == 0:
        return mp.start, mp.end
    period = 2.0 * math.pi / float(w.min())
    return mp.start, min(mp.end, mp.start + period)


def _sample_times(mp: MotionPrimitive, t0: float, t1: float) -> FloatArray:
    w = np.abs(mp.frequencies)
    w_max = float(w.max()) if w.size else 0.0
    wanted = math.ceil((t1 - t0) * w_max / (2.0 * math.pi) * _SAMPLES_PER_FAST_PERIOD) + 1
    budget = max(_MIN_SAMPLES, _MAX_SEGMENTS // max(mp.n_drones, 1) + 1)
    count = int(min(max(wanted, _MIN_SAMPLES), _MAX_SAMPLES, budget))
    return np.linspace(t0, t1, count)


def has_rest_positions(mp: MotionPrimitive) -> bool:
    """Whether ``mp.center`` reads as the drones' rest positions (default of ``rest_markers``).

    True when the centres are the characteristic points themselves (``C(r) = r``, as for surface
    waves), or when every drone oscillates about its own centre by less than half the smallest
    distance between two centres (so the hollow markers cannot be confused with other drones).
    """
    if np.allclose(mp.center, mp.points, rtol=0.0, atol=1e-9):
        return True
    if mp.n_drones < 2:
        return True
    diff = mp.center[:, None, :] - mp.center[None, :, :]
    dist = np.sqrt(np.sum(diff**2, axis=-1))
    np.fill_diagonal(dist, np.inf)
    reach = float(np.linalg.norm(mp.amplitude_envelope(), axis=-1).max())
    return bool(reach < 0.5 * float(dist.min()))


def _equal_extent(*clouds: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Axis limits (lo, hi), each (3,), enclosing all ``clouds`` (..., 3) with a small margin.

    Every axis gets at least a quarter of the largest range (and 0.2 m), so flat swarms still show
    their height; the box aspect is then set to the ranges, which makes one metre the same length
    on every axis.
    """
    pts = np.concatenate([c.reshape(-1, 3) for c in clouds], axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    biggest = float(span.max())
    pad = 0.06 * max(biggest, 0.2)
    half = np.maximum(span / 2 + pad, max(0.25 * biggest / 2, 0.1))
    mid = (lo + hi) / 2
    return mid - half, mid + half


def _box_edges(limits: Limits) -> FloatArray:
    """The 12 edges of the flight box as segments, (12, 2, 3)."""
    lo, hi = limits.lower, limits.upper
    corners = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    edges = [(i, i | (1 << a)) for i in range(8) for a in range(3) if not (i >> a) & 1]
    return np.stack([corners[[i, j]] for i, j in edges])


def _s(t: float) -> str:
    """Seconds for labels: at most two decimals, no trailing zeros."""
    return f"{round(t, 2):g}" if abs(t) < 1e5 else f"{t:.6g}"


# -- drawing -------------------------------------------------------------------------------------------
def _style_axes(ax: Any, lo: FloatArray, hi: FloatArray, subtitle: str) -> None:
    from matplotlib.ticker import MaxNLocator

    span = hi - lo
    for axis, extent in zip((ax.xaxis, ax.yaxis, ax.zaxis), span, strict=True):
        nbins = max(2, round(7 * float(extent / span.max())))
        axis.set_major_locator(MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(float(v) for v in hi - lo), zoom=0.96)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(subtitle, fontsize=10, y=0.94)
    ax.view_init(elev=24, azim=-58)


def _draw(mp: MotionPrimitive, limits: Limits | None, title: str | None, rest_markers: bool | None,
          dpi: float) -> Figure:
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    t0, t1 = trajectory_window(mp)
    times = _sample_times(mp, t0, t1)
    path = mp.evaluate(times)  # (T, N, 3)
    snapshot = path[0]
    end = path[-1]
    rest = mp.center
    show_rest = has_rest_positions(mp) if rest_markers is None else bool(rest_markers)

    clouds = [path, rest] if show_rest else [path]
    edges = _box_edges(limits) if limits is not None else None
    if edges is not None:
        clouds.append(edges)
    lo, hi = _equal_extent(*clouds)

    cmap = colormaps[COLORMAP]
    norm = Normalize(vmin=t0, vmax=t1 if t1 > t0 else t0 + 1.0)
    n = mp.n_drones
    marker = float(np.clip(36.0 * 49.0 / max(n, 1), 6.0, 40.0))

    fig = Figure(figsize=FIGSIZE, dpi=dpi, layout=None)
    fig.subplots_adjust(left=-0.01, right=0.925, bottom=-0.04, top=0.90, wspace=0.04)
    ax_a = fig.add_subplot(1, 2, 1, projection="3d")
    ax_b = fig.add_subplot(1, 2, 2, projection="3d")

    for ax in (ax_a, ax_b):
        if edges is not None:
            ax.add_collection3d(Line3DCollection(list(edges), colors="0.55", linewidths=0.8, linestyles="--"))

    # (a) swarm at the start, rest positions hollow
    if show_rest:
        ax_a.scatter(rest[:, 0], rest[:, 1], rest[:, 2], s=marker, facecolors="none", edgecolors="0.45",
                     linewidths=0.9, depthshade=False, label="rest position")
    ax_a.scatter(snapshot[:, 0], snapshot[:, 1], snapshot[:, 2], s=marker, c=[cmap(norm(t0))],
                 edgecolors="0.15", linewidths=0.4, depthshade=False, label=f"t = {_s(t0)} s")
    ax_a.legend(loc="upper left", fontsize=8, frameon=False)
    _style_axes(ax_a, lo, hi, f"(a) swarm at t = {_s(t0)} s")

    # (b) trajectories coloured by time
    if times.size > 1:
        segments = np.stack([path[:-1], path[1:]], axis=2)  # (T-1, N, 2, 3)
        segments = segments.transpose(1, 0, 2, 3).reshape(-1, 2, 3)
        mids = np.tile((times[:-1] + times[1:]) / 2, n)
        lines = Line3DCollection(list(segments), cmap=cmap, norm=norm, linewidths=1.3)
        lines.set_array(mids)
        ax_b.add_collection3d(lines)
    ax_b.scatter(snapshot[:, 0], snapshot[:, 1], snapshot[:, 2], s=marker * 0.7, facecolors="none",
                 edgecolors="0.2", linewidths=0.8, depthshade=False)
    ax_b.scatter(end[:, 0], end[:, 1], end[:, 2], s=marker * 0.55, c=[cmap(norm(t1))], edgecolors="0.15",
                 linewidths=0.3, depthshade=False)
    moving = np.abs(mp.frequencies) > 0
    one_period = bool(moving.any()) and 2.0 * math.pi / float(np.abs(mp.frequencies[moving]).min()) <= mp.duration
    what = "one period" if one_period else "whole window"
    _style_axes(ax_b, lo, hi, f"(b) trajectories, {what}: t = {_s(t0)} to {_s(t1)} s")

    bar_ax = fig.add_axes((0.935, 0.2, 0.011, 0.58))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=bar_ax)
    bar.set_label("show time t [s]")

    given = title is not None
    if title is None:
        hz = ", ".join(f"{abs(w) / (2 * math.pi):.3g}" for w in mp.frequencies) or "none"
        title = f"{mp.name}: {n} drones, frequencies {hz} Hz, window {_s(mp.start)} to {_s(mp.end)} s"
    # the primitive's name is free text from a show file: plain text, never mathtext ("$" in a name)
    fig.suptitle(title, fontsize=12, y=0.97, parse_math=given)
    return fig


# -- files ---------------------------------------------------------------------------------------------
def _write_png(fig: Figure, path: Path) -> None:
    """Render ``fig`` to ``path`` through the one atomic writer (:mod:`swarmchoreo.core.files`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    write_stream_atomic(path, lambda fh: fig.savefig(fh, format="png", metadata={"Software": None}), overwrite=True)


def preview_primitive(
    mp: MotionPrimitive,
    path: str | os.PathLike[str],
    *,
    limits: Limits | None = None,
    title: str | None = None,
    rest_markers: bool | None = None,
    dpi: float = 100,
    overwrite: bool = True,
) -> Path:
    """Write a two-panel PNG preview of ``mp`` to ``path`` and return the path.

    Panel (a): the swarm at ``mp.start`` (solid) and, if ``rest_markers`` (default:
    :func:`has_rest_positions`), hollow markers at the rest positions ``mp.center``. Panel (b):
    each drone's trajectory over one period of the slowest frequency from ``mp.start`` (or the whole
    window if shorter), coloured by show time from yellow to blue. Axes are in metres with equal
    aspect; ``limits`` adds the flight box. ``title`` replaces the default heading (name, drone
    count, frequencies in Hz, time window). The image is ``FIGSIZE * dpi`` pixels. Parent
    directories are created; an existing file is replaced atomically unless ``overwrite=False``,
    which raises :class:`~swarmchoreo.core.errors.OutputExistsError`. Failures to write raise
    :class:`~swarmchoreo.core.errors.ExportError`.
    """
    if not isinstance(mp, MotionPrimitive):
        raise PrimitiveError(f"preview_primitive needs a MotionPrimitive, got {type(mp).__name__}")
    if limits is not None and not isinstance(limits, Limits):
        raise LimitsError(f"limits must be a swarmchoreo.Limits or None, got {type(limits).__name__}")
    if not (isinstance(dpi, (int, float)) and math.isfinite(dpi) and dpi > 0):
        raise ExportError(f"dpi must be a positive number, got {dpi!r}")
    out = Path(path)
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out} already exists (pass overwrite=True to replace it)")
    if out.is_dir():
        raise ExportError(f"cannot write the preview to {out}: it is a directory")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig = _draw(mp, limits, title, rest_markers, dpi)
        _write_png(fig, out)
    except OSError as exc:
        raise ExportError(f"cannot write the preview to {out}: {exc}") from exc
    return out


def _slug(name: str) -> str:
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.")
    return slug or "primitive"


def preview_show(
    primitives: Sequence[MotionPrimitive],
    out_dir: str | os.PathLike[str],
    *,
    limits: Limits | None = None,
    overwrite: bool = False,
) -> list[Path]:
    """Write one preview per primitive into ``out_dir`` (created if needed); returns the paths in order.

    Files are named ``NN-<name>.png``: ``NN`` is the 1-based position in ``primitives``, zero-padded to
    two digits (more for 100 or more primitives), and ``<name>`` is ``mp.name`` with every run of
    characters other than letters, digits, ``.``, ``_`` and ``-`` replaced by ``-``. If any of them
    exists, :class:`~swarmchoreo.core.errors.OutputExistsError` is raised before anything is drawn,
    unless ``overwrite`` (then they are replaced atomically).
    """
    items = list(primitives)
    for k, mp in enumerate(items):
        if not isinstance(mp, MotionPrimitive):
            raise PrimitiveError(f"primitives[{k}] is not a MotionPrimitive (got {type(mp).__name__})")
    targets = preview_paths(items, out_dir)
    existing = [t for t in targets if t.exists() or t.is_symlink()]
    if existing and not overwrite:
        more = f" and {len(existing) - 1} more" if len(existing) > 1 else ""
        raise OutputExistsError(f"{existing[0]}{more} already exist(s) (pass overwrite=True to replace them)")
    pairs = zip(items, targets, strict=True)
    return [preview_primitive(mp, target, limits=limits, overwrite=True) for mp, target in pairs]


def preview_paths(primitives: Sequence[MotionPrimitive], out_dir: str | os.PathLike[str]) -> list[Path]:
    """The files :func:`preview_show` writes for ``primitives`` into ``out_dir``, in order."""
    folder = Path(out_dir)
    width = max(2, len(str(len(primitives))))
    return [folder / f"{k:0{width}d}-{_slug(mp.name)}.png" for k, mp in enumerate(primitives, start=1)]
