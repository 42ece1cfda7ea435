"""Show files: a versioned YAML description of a swarm performance.

``load_show(path)`` reads a show file safely (YAML safe schema only; no code is ever executed),
validates it and returns a :class:`Show` with the motion primitives on an absolute timeline. Every
problem raises :class:`~swarmchoreo.core.errors.ShowFileError` naming the file, the field path (indices
from 0, e.g. ``sequence[2].wave.modes[0].mu``), the line and, where obvious, the fix.

Format, version 1 (full reference: ``docs/show-format.md``)::

    version: 1                      # required, first
    name: my-show                   # optional (default: the file name)
    drones: 25                      # 1 .. 10000
    tempo: 120                      # bpm, optional; enables `beats:` and `duration_beats:`
    # music: {file: song.wav, offset: 0.0, meter: 4}  # instead of tempo: beats found in the song
    space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}      # flight box, m
    collision: {radii: [0.14, 0.14, 0.35]}                       # ellipsoid radii, m
    limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35}  # + optional mass, max_thrust
    home: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 0]}  # optional ground layout
    takeoff: {duration: 4}          # optional, needs home (default 4 s with home); `auto`: the planner chooses
    landing: {duration: 4}          # optional, needs home (default 4 s with home)
    sync: {mode: full}              # full (default) | primitives | none: what is compensated for lag
    sequence:                       # primitive, transition, primitive, ..., primitive
      - wave:
          name: rolling             # optional, unique (default wave-1, ...)
          duration: 10              # seconds (or duration_beats: 20 with a tempo or music, duration_bars: 4 with music)
          layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.2]}
          surface: {size: [4, 4], origin: [-2, -2]}     # optional: default the layout's bounding box
          modes:                    # 1..64 modes; frequency per mode, or `speed:` (m/s) for all
            - {mu: [1, 2], sin: [0, 0, 0.2], cos: [0, 0, 0], frequency: {hz: 0.5}}
      - transition: {duration: 4}   # or {duration: auto} (duration_beats: auto, duration_bars: auto)
      - rotation:
          duration: 8
          layout: {type: disc, radius: 1.6, center: [0, 0, 0]}   # body frame (e.g. helix_on_cone)
          origin: [0, 0, 1.3]
          rate: {beats: 8}          # {hz: ..} | {beats: ..} | {rad_s: ..}; negative = clockwise
          tilt_deg: 20              # about world x; or orientation: {axis: [1, 0, 0], angle_deg: 20}
      - transition: {duration: 4}
      - fourier:                    # generic: C + sum_m A_m sin(w_m t) + B_m cos(w_m t)
          duration: 8
          layout: {type: ring, radius: 1.5, center: [0, 0, 1.2]}   # points r^n; C defaults to them
          modes:
            - {frequency: {hz: 0.5}, sin: [0, 0, 0.2], phase_step_deg: 30}

Layouts (``type``): grid (rows, cols, size, center), radial (rings, per_ring, radius, center,
with_center, twist_deg), ring / disc / sphere (n, radius, center), helix_on_cone (n, base_radius,
height, turns, center, apex_up), helix_on_cylinder (n, radius, height, turns, center), points
(points: list of [x, y, z]). ``n`` defaults to ``drones``; every layout must have exactly
``drones`` points.

A transition, takeoff or landing may give its duration as ``auto`` (``duration: auto``,
``duration_beats: auto`` or ``duration_bars: auto``): the planner chooses the shortest duration that
plans, proves and flies safely. The timeline starts from a guess and marks those segments
(:attr:`Segment.auto`, :attr:`Segment.unit`, :meth:`Show.auto_paths`); :meth:`Show.with_durations`
re-times them (by :attr:`Segment.path`) without reading the file or the song again.
"""

from __future__ import annotations

from pathlib import Path

from swarmchoreo.show.build import (
    AUTO_BARS,
    AUTO_BEATS,
    AUTO_TRANSITION_SECONDS,
    DEFAULT_LANDING_SECONDS,
    DEFAULT_TAKEOFF_SECONDS,
    Segment,
    Show,
    build_show,
)
from swarmchoreo.show.loader import LineMap, format_path, parse_yaml, read_yaml
from swarmchoreo.show.model import MAX_DRONES, MAX_SHOW_SECONDS, SHOW_VERSION, DurationUnit, ShowSpec
from swarmchoreo.show.music import ShowMusic
from swarmchoreo.show.validate import validate_spec


def load_show(path: str | Path, *, music_file: str | Path | None = None) -> Show:
    """Read, validate and build the show file at ``path``.

    ``music_file`` replaces the song the show names (a plan directory keeps its own copy). Raises
    :class:`~swarmchoreo.core.errors.ShowFileError` for any problem in the file or its song and
    ``OSError`` when it cannot be read (missing, a directory, no permission).
    """
    source = Path(path)
    file = str(path)
    data, lines, _ = read_yaml(source)
    spec = validate_spec(data, lines, file=file)
    song = None if music_file is None else Path(music_file)
    return build_show(spec, lines, file=file, source=source, music_file=song)


def loads_show(text: str, *, file: str = "<show>") -> Show:
    """Like :func:`load_show` for show-file text held in memory (``file`` names it in errors)."""
    data, lines = parse_yaml(text, file=file)
    spec = validate_spec(data, lines, file=file)
    return build_show(spec, lines, file=file, source=None)


__all__ = [
    "AUTO_BARS",
    "AUTO_BEATS",
    "AUTO_TRANSITION_SECONDS",
    "DEFAULT_LANDING_SECONDS",
    "DEFAULT_TAKEOFF_SECONDS",
    "MAX_DRONES",
    "MAX_SHOW_SECONDS",
    "SHOW_VERSION",
    "DurationUnit",
    "LineMap",
    "Segment",
    "Show",
    "ShowMusic",
    "ShowSpec",
    "format_path",
    "load_show",
    "loads_show",
]
