"""Turn a validated :class:`ShowSpec` into a :class:`Show`: motion primitives on an absolute
timeline, flight limits, collision ellipsoid and home positions.

Cross-field rules are checked here and reported as :class:`~swarmchoreo.core.errors.ShowFileError`
naming the file, the field path and the line: layout point counts must equal ``drones``; the
sequence alternates primitive, transition, primitive, ... and starts and ends with a primitive;
``beats`` and ``duration_beats`` need a ``tempo`` or ``music`` (``duration_bars`` needs ``music``,
and with music every boundary falls on a beat: :mod:`swarmchoreo.show.music`); wave points must
lie on the wave's surface;
home positions must lie in the flight space and be separated; the whole show lasts at most 24 h.
Errors raised by the primitive constructors (``PrimitiveError``, ``LimitsError``) are converted
into ``ShowFileError`` at the offending entry.

A transition, takeoff or landing whose duration is ``auto`` (the planner chooses it) starts from a
guess: :data:`AUTO_TRANSITION_SECONDS` for a transition's ``duration: auto``, the default takeoff or
landing duration for theirs, :data:`AUTO_BEATS` beats for ``duration_beats: auto`` and
:data:`AUTO_BARS` bar for ``duration_bars: auto``. :meth:`Show.with_durations` rebuilds the timeline
with some of those entries lasting given seconds instead, through the same builder.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from swarmchoreo.core.errors import LimitsError, PrimitiveError, ShowFileError
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.neighbours import pairs_within
from swarmchoreo.core.types import FloatArray
from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.primitives.rotation import rigid_rotation, rotation_matrix
from swarmchoreo.primitives.waves import WaveMode, surface_wave
from swarmchoreo.show.loader import LineMap, PathKey, format_path
from swarmchoreo.show.model import (
    MAX_HZ,
    MAX_SHOW_SECONDS,
    PRIMITIVE_KINDS,
    DiscLayout,
    DurationUnit,
    FourierSpec,
    FrequencySpec,
    GridLayout,
    HelixOnConeLayout,
    HelixOnCylinderLayout,
    PhaseSpec,
    PointsLayout,
    RadialLayout,
    RingLayout,
    RotationSpec,
    ShowSpec,
    SphereLayout,
    WaveSpec,
)
from swarmchoreo.show.music import ShowMusic, resolve_music

if TYPE_CHECKING:
    from swarmchoreo.primitives.checks import PrimitiveCheck

DEFAULT_TAKEOFF_SECONDS = 4.0
"""Takeoff duration when ``home`` is given without ``takeoff``, seconds."""

DEFAULT_LANDING_SECONDS = 4.0
"""Landing duration when ``home`` is given without ``landing``, seconds."""

AUTO_TRANSITION_SECONDS = 3.0
"""The starting guess for a transition with ``duration: auto``, seconds (takeoff and landing start
from :data:`DEFAULT_TAKEOFF_SECONDS` and :data:`DEFAULT_LANDING_SECONDS`)."""

AUTO_BEATS = 4
"""The starting guess for ``duration_beats: auto``, beats."""

AUTO_BARS = 1
"""The starting guess for ``duration_bars: auto``, bars."""

RETIMED_KINDS = ("transition", "takeoff", "landing")
"""The kinds of segment whose duration may be ``auto`` and :meth:`Show.with_durations` may change."""

SegmentKind = Literal["primitive", "transition", "takeoff", "landing"]


@dataclass(frozen=True)
class Segment:
    """One stretch of the show timeline, absolute show time in seconds.

    ``kind`` is ``"primitive"``, ``"transition"``, ``"takeoff"`` or ``"landing"``; ``primitive`` is
    ``"wave"``, ``"rotation"`` or ``"fourier"`` for primitives (else ``None``); ``field`` (also
    :attr:`path`) is the entry's field path in the file (``"sequence[2]"``, ``"takeoff"``) and
    ``line`` its line.

    ``auto`` says the file leaves the duration to the planner (``duration: auto``, transitions,
    takeoff and landing only: the span is then a starting guess or the duration given to
    :meth:`Show.with_durations`); ``unit`` is the unit the file gives the duration in, ``"s"``,
    ``"beats"`` or ``"bars"`` (how to step through candidate durations and report them);
    ``beat_seconds`` and ``bar_seconds`` the length of one beat and one bar at the segment's start:
    ``60 / tempo`` per beat with a tempo (no bars without music), from the song's beat grid with
    music (the beat and the bar starting at the beat nearest ``start``), ``None`` without either.
    """

    name: str
    kind: SegmentKind
    start: float
    end: float
    field: str
    line: int | None = None
    primitive: str | None = None
    auto: bool = False
    unit: DurationUnit = "s"
    beat_seconds: float | None = None
    bar_seconds: float | None = None

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def path(self) -> str:
        """The entry's field path in the file (``"sequence[2]"``, ``"takeoff"``, ``"landing"``): the key
        :meth:`Show.with_durations` takes."""
        return self.field


@dataclass(frozen=True, eq=False)
class Show:
    """A validated show, ready for planning.

    Attributes: ``name``; ``n_drones``; ``tempo`` (bpm or ``None``); ``limits``
    (:class:`~swarmchoreo.Limits`); ``collision`` (:class:`~swarmchoreo.Ellipsoid`); ``sync_mode``
    (``"none"``, ``"primitives"`` or ``"full"``); ``source`` (the file's path or ``None``); ``spec``
    (the validated :class:`~swarmchoreo.show.model.ShowSpec`); ``music`` the song
    (:class:`~swarmchoreo.show.music.ShowMusic`: ``path``, ``offset``, beats) or ``None``, and then
    ``tempo`` is the song's. Drone ``n`` is row ``n`` of the first primitive's points (and of
    :meth:`home_points`).

    Durations left to the planner (``duration: auto``) are listed by :meth:`auto_paths`;
    :meth:`with_durations` gives the show with some transitions, takeoff or landing lasting other
    seconds (:attr:`overrides` records them).
    """

    name: str
    n_drones: int
    tempo: float | None
    limits: Limits
    collision: Ellipsoid
    sync_mode: str
    source: Path | None
    spec: ShowSpec = field(repr=False)
    _segments: tuple[Segment, ...] = field(repr=False)
    _primitives: tuple[MotionPrimitive, ...] = field(repr=False)
    _home: FloatArray | None = field(repr=False)
    _lines: LineMap = field(repr=False)
    music: ShowMusic | None = None
    _file: str = field(default="<show>", repr=False)
    _overrides: Mapping[str, float] = field(default_factory=dict, repr=False)

    def primitives(self) -> list[MotionPrimitive]:
        """The motion primitives in show order, with absolute ``start``/``end`` and their names."""
        return list(self._primitives)

    def timeline(self) -> list[Segment]:
        """Every segment in time order: takeoff (if ``home``), primitives and transitions, landing."""
        return list(self._segments)

    def transitions(self) -> list[tuple[Segment, MotionPrimitive, MotionPrimitive]]:
        """Each transition segment with the primitive before and after it."""
        out = []
        prims = iter(self._primitives)
        before = next(prims)
        pending: Segment | None = None
        for seg in self._segments:
            if seg.kind == "transition":
                pending = seg
            elif seg.kind == "primitive" and pending is not None:
                after = next(prims)
                out.append((pending, before, after))
                before, pending = after, None
        return out

    def home_points(self) -> FloatArray | None:
        """Ground positions (N, 3), m, for takeoff and landing, or ``None`` without ``home``."""
        return None if self._home is None else self._home.copy()

    @property
    def start(self) -> float:
        return self._segments[0].start

    @property
    def end(self) -> float:
        return self._segments[-1].end

    @property
    def duration(self) -> float:
        """Whole show, takeoff to landing, seconds."""
        return self.end - self.start

    @property
    def takeoff_duration(self) -> float | None:
        return next((s.duration for s in self._segments if s.kind == "takeoff"), None)

    @property
    def landing_duration(self) -> float | None:
        return next((s.duration for s in self._segments if s.kind == "landing"), None)

    def field_line(self, field_path: Sequence[str | int]) -> int | None:
        """The line of a field given as a path tuple such as ``("sequence", 2)`` (for later stages
        that report problems of an entry), or ``None``."""
        return self._lines.line(tuple(field_path))

    def error(self, message: str, *, segment: Segment | None = None, hint: str | None = None) -> ShowFileError:
        """A :class:`ShowFileError` located at ``segment`` of this show (for later stages)."""
        return ShowFileError(message, file=None if self.source is None else str(self.source),
                             field=None if segment is None else segment.field,
                             line=None if segment is None else segment.line, hint=hint)

    def auto_paths(self) -> list[str]:
        """The paths (:attr:`Segment.path`) of the entries whose duration is ``auto``, in time order."""
        return [s.path for s in self._segments if s.auto]

    @property
    def overrides(self) -> dict[str, float]:
        """The durations (seconds, by path) this show was given by :meth:`with_durations` (empty for a
        show as its file describes it)."""
        return dict(self._overrides)

    def with_durations(self, durations: Mapping[str, float]) -> Show:
        """A new show (this one is unchanged) in which the transitions, takeoff and landing named by
        their path (``"sequence[3]"``, ``"takeoff"``, ``"landing"``: :attr:`Segment.path`) last the
        given seconds instead, exactly as if the show file said ``duration: <seconds>`` for each (with
        music the entry ends on the beat nearest that; every later segment moves with it and keeps its
        own duration). Durations given to this show before are kept unless named again.

        Raises :class:`ShowFileError` naming the entry for a path that is not a transition, takeoff or
        landing of this show, a duration that is not a positive number, or a timeline that cannot be
        built (longer than 24 h, beyond the end of the song). The song is not analysed again.
        """
        by_path = {s.path: s for s in self._segments}
        merged = dict(self._overrides)
        for path, seconds in durations.items():
            seg = by_path.get(path) if isinstance(path, str) else None
            if seg is None or seg.kind not in RETIMED_KINDS:
                retimable = [s.path for s in self._segments if s.kind in RETIMED_KINDS]
                what = (f"is a {seg.primitive} primitive, whose duration is part of the choreography"
                        if seg is not None else "is not an entry of this show's timeline")
                raise ShowFileError(f"cannot set the duration of {path!r}: it {what}; only transitions, takeoff "
                                    "and landing can be given another duration",
                                    file=self._file, field=path if seg is not None else None,
                                    line=None if seg is None else seg.line,
                                    hint=f"name one of {', '.join(retimable)}" if retimable else
                                    "this show has no transition, takeoff or landing")
            if isinstance(seconds, bool) or not isinstance(seconds, numbers.Real) \
                    or not math.isfinite(float(seconds)) or float(seconds) <= 0:
                raise ShowFileError(f"the duration of {seg.name} must be a positive number of seconds, got "
                                    f"{seconds!r}", file=self._file, field=path, line=seg.line)
            if float(seconds) > MAX_SHOW_SECONDS:
                raise ShowFileError(f"{seg.name} would last {float(seconds):g} s: the show would last more than "
                                    f"{MAX_SHOW_SECONDS / 3600:g} h", file=self._file, field=path, line=seg.line,
                                    hint="shorten the durations")
            merged[path] = float(seconds)
        return _Builder(self.spec, self._lines, self._file, overrides=merged).build(self.source, prior=self)

    def check(self) -> list[PrimitiveCheck]:
        """:func:`~swarmchoreo.primitives.checks.check_primitives` of every primitive: the show's limits
        held to the thrust ceiling (``max_thrust``, else the vehicle's), as the planner holds them,
        each over its window and :data:`~swarmchoreo.primitives.checks.BOUNDARY_LEAD` beyond it where a
        takeoff, transition or landing meets it (whose end follows the primitive's motion there)."""
        from swarmchoreo.primitives.checks import BOUNDARY_LEAD, check_primitives

        segs = self._segments
        kinds = [s.kind for s in segs]
        leads = []
        for k, seg in enumerate(segs):
            if seg.kind == "primitive":
                before = BOUNDARY_LEAD if k > 0 and kinds[k - 1] != "primitive" else 0.0
                after = BOUNDARY_LEAD if k + 1 < len(segs) and kinds[k + 1] != "primitive" else 0.0
                leads.append((before, after))
        return check_primitives(self._primitives, limits=self.limits, collision=self.collision, leads=leads)


# -- building ---------------------------------------------------------------------------------------
class _Builder:
    def __init__(self, spec: ShowSpec, lines: LineMap, file: str, *,
                 overrides: Mapping[str, float] | None = None) -> None:
        self.spec = spec
        self.lines = lines
        self.file = file
        self.overrides = dict(overrides or {})  # seconds by entry path (Show.with_durations)
        self.n = spec.drones
        self.music: ShowMusic | None = None
        self.tempo_now: float | None = spec.tempo  # the tempo frequencies in beats follow (per segment with music)

    def fail(self, path: PathKey, message: str, hint: str | None = None) -> ShowFileError:
        return ShowFileError(message, file=self.file, field=format_path(path) or None, line=self.lines.line(path),
                             hint=hint)

    # units -------------------------------------------------------------------------------------------
    def seconds(self, body: Any, path: PathKey) -> float:
        if body.duration is not None:
            return float(body.duration)
        if body.duration_bars is not None:
            raise self.fail((*path, "duration_bars"), "bars need music (its meter and beats)",
                            hint="add `music: {file: song.wav}` at the top level, or give `duration_beats:`")
        return self.beats_to_seconds(float(body.duration_beats), (*path, "duration_beats"))

    def end_of(self, start: float, body: Any, path: PathKey) -> float:
        """Show time at which an entry starting at ``start`` ends (on a beat of the song with music)."""
        if self.music is None:
            return start + self.seconds(body, path)

        def fail(message: str, hint: str | None) -> ShowFileError:
            return self.fail(path, message, hint)

        if body.duration is not None:
            return self.music.end_after(start, seconds=float(body.duration), fail=fail)
        if body.duration_bars is not None:
            return self.music.end_after(start, beats=int(body.duration_bars) * self.music.meter, fail=fail)
        beats = float(body.duration_beats)
        if beats != round(beats):
            raise self.fail((*path, "duration_beats"), f"with music, durations are whole beats (got {beats:g}), so "
                            "that every boundary falls on a beat", hint=f"use {max(1, round(beats))}")
        return self.music.end_after(start, beats=round(beats), fail=fail)

    def lasting(self, body: Any, entry: PathKey, default: float) -> Any:
        """The duration an entry lasts (a spec with one of ``duration``, ``duration_beats`` or
        ``duration_bars``): the seconds given to :meth:`Show.with_durations` for its path, else the
        starting guess of an ``auto`` duration (``default`` seconds, :data:`AUTO_BEATS` beats or
        :data:`AUTO_BARS` bars), else the body itself (``None``: ``default`` seconds)."""
        override = self.overrides.get(format_path(entry))
        if override is not None:
            return PhaseSpec(duration=override)
        if body is None:
            return PhaseSpec(duration=default)
        unit = body.auto_unit
        if unit is None:
            return body
        return PhaseSpec(duration=default) if unit == "s" else \
            PhaseSpec(duration_beats=AUTO_BEATS) if unit == "beats" else PhaseSpec(duration_bars=AUTO_BARS)

    def segment(self, name: str, kind: SegmentKind, start: float, end: float, entry: PathKey, line: int | None,
                body: Any, primitive: str | None = None) -> Segment:
        """The timeline segment of an entry (``body`` its spec, ``None`` for a default takeoff or landing)."""
        beat = bar = None
        if self.music is not None:
            grid, meter = self.music.grid.beats, self.music.meter
            k = min(self.music.grid.index_at(start + self.music.offset), grid.size - 2)
            beat = float(grid[k + 1] - grid[k]) if k >= 0 else 60.0 / self.music.tempo  # a grid of one beat
            bar = float(grid[k + meter] - grid[k]) if 0 <= k and k + meter < grid.size else meter * beat
        elif self.spec.tempo is not None:
            beat = 60.0 / float(self.spec.tempo)
        return Segment(name, kind, start, end, format_path(entry), line, primitive,
                       auto=body is not None and body.auto_unit is not None,
                       unit="s" if body is None else body.unit, beat_seconds=beat, bar_seconds=bar)

    def phase_end(self, start: float, key: Literal["takeoff", "landing"], default: float) -> float:
        """End of takeoff or landing (``key``) starting at ``start``: given, it ends as a sequence entry
        does (:meth:`end_of`; on a beat with music); left out, after ``default`` seconds (the beat
        nearest it with music)."""
        end = self.end_of(start, self.lasting(getattr(self.spec, key), (key,), default), (key,))
        if end > MAX_SHOW_SECONDS:
            raise self.fail((key,), f"the show would last more than {MAX_SHOW_SECONDS / 3600:g} h",
                            hint="shorten the durations")
        return end

    def beats_to_seconds(self, beats: float, path: PathKey) -> float:
        if self.spec.tempo is None:
            raise self.fail(path, "beats need a tempo", hint="add `tempo: <bpm>` at the top level of the show")
        return beats * 60.0 / float(self.spec.tempo)

    def omega(self, freq: FrequencySpec, path: PathKey, *, positive: bool) -> float:
        """Angular frequency, rad/s."""
        if freq.hz is not None:
            unit, hz = "hz", float(freq.hz)
        elif freq.beats is not None:
            unit = "beats"
            if self.tempo_now is None:
                raise self.fail((*path, "beats"), "beats need a tempo",
                                hint="add `tempo: <bpm>` or `music:` at the top level of the show, or give `hz:`")
            hz = float(self.tempo_now) / 60.0 / float(freq.beats)
        else:
            unit, hz = "rad_s", float(freq.rad_s) / (2 * math.pi)  # type: ignore[arg-type]
        self.check_hz(hz, (*path, unit))
        if positive and hz <= 0:
            raise self.fail((*path, unit), f"frequency must be positive, got {hz:g} Hz")
        return 2 * math.pi * hz

    def check_hz(self, hz: float, path: PathKey, *, how: str = "") -> None:
        """The one frequency cap (:data:`MAX_HZ`), however the frequency was given (``how`` says how,
        for frequencies derived from other fields)."""
        if not math.isfinite(hz) or abs(hz) > MAX_HZ:
            raise self.fail(path, f"{how}frequency {abs(hz):.4g} Hz is above the {MAX_HZ:g} Hz limit",
                            hint="quadrotors follow a few Hz at most")

    # layouts -----------------------------------------------------------------------------------------
    def points(self, layout: Any, path: PathKey, *, what: str = "layout") -> FloatArray:
        from swarmchoreo.primitives import layouts

        def n_of() -> int:
            if layout.n is None:
                return self.n
            if layout.n != self.n:
                raise self.fail((*path, "n"), f"{what} has n: {layout.n} points but the show has {self.n} drones",
                                hint=f"use n: {self.n} or leave n out (it defaults to `drones`)")
            return int(layout.n)

        try:
            if isinstance(layout, GridLayout):
                count = layout.rows * layout.cols
                if count != self.n:
                    raise self.fail(path, f"{what} has {layout.rows} x {layout.cols} = {count} points but the show "
                                    f"has {self.n} drones", hint=f"rows x cols must equal drones ({self.n})")
                pts = layouts.grid(layout.rows, layout.cols, size=_t2(layout.size), center=_t3(layout.center))
            elif isinstance(layout, RadialLayout):
                count = layout.rings * layout.per_ring + int(layout.with_center)
                if count != self.n:
                    raise self.fail(path, f"{what} has {layout.rings} x {layout.per_ring}"
                                    f"{' + 1' if layout.with_center else ''} = {count} points but the show has "
                                    f"{self.n} drones",
                                    hint=f"rings x per_ring (+1 with_center) must equal drones ({self.n})")
                pts = layouts.radial(layout.rings, layout.per_ring, radius=layout.radius, center=_t3(layout.center),
                                     with_center=layout.with_center, twist=math.radians(layout.twist_deg))
            elif isinstance(layout, RingLayout):
                pts = layouts.ring(n_of(), radius=layout.radius, center=_t3(layout.center),
                                   phase=math.radians(layout.phase_deg))
            elif isinstance(layout, DiscLayout):
                pts = layouts.disc(n_of(), radius=layout.radius, center=_t3(layout.center))
            elif isinstance(layout, HelixOnConeLayout):
                pts = layouts.helix_on_cone(n_of(), base_radius=layout.base_radius, height=layout.height,
                                            turns=layout.turns, center=_t3(layout.center), apex_up=layout.apex_up)
            elif isinstance(layout, HelixOnCylinderLayout):
                pts = layouts.helix_on_cylinder(n_of(), radius=layout.radius, height=layout.height,
                                                turns=layout.turns, center=_t3(layout.center))
            elif isinstance(layout, SphereLayout):
                pts = layouts.sphere(n_of(), radius=layout.radius, center=_t3(layout.center))
            elif isinstance(layout, PointsLayout):
                if len(layout.points) != self.n:
                    raise self.fail((*path, "points"), f"{what} lists {len(layout.points)} points but the show has "
                                    f"{self.n} drones", hint=f"give one [x, y, z] per drone ({self.n})")
                pts = np.asarray(layout.points, dtype=float)
            else:  # pragma: no cover - the model admits no other layout
                raise self.fail(path, f"unsupported layout {type(layout).__name__}")
        except PrimitiveError as exc:
            raise self.fail(path, f"invalid {what}: {exc}") from None
        pts = np.asarray(pts, dtype=float)
        if pts.shape != (self.n, 3):  # pragma: no cover - guarded by the counts above
            raise self.fail(path, f"{what} produced {pts.shape[0]} points but the show has {self.n} drones")
        return pts

    # primitives --------------------------------------------------------------------------------------
    def wave(self, body: WaveSpec, path: PathKey, start: float, end: float, name: str) -> MotionPrimitive:
        pts = self.points(body.layout, (*path, "layout"))
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        if body.surface is None:
            size = hi - lo
            if np.any(size <= 1e-9):
                raise self.fail((*path, "layout"), "the layout has no extent in x or y, so the wave surface "
                                "cannot default to its bounding rectangle",
                                hint="give `surface: {size: [a, b], origin: [x0, y0]}`")
            origin = lo
        else:
            size = np.asarray(body.surface.size, dtype=float)
            origin = ((lo + hi) / 2 - size / 2 if body.surface.origin is None
                      else np.asarray(body.surface.origin, dtype=float))
        tol = 1e-9 * max(1.0, float(np.max(np.abs(pts[:, :2]))))
        s = pts[:, :2] - origin
        outside = np.flatnonzero(np.any((s < -tol) | (s > size + tol), axis=1))
        if outside.size:
            k = int(outside[0])
            raise self.fail(
                (*path, "layout"),
                f"{outside.size} point(s) lie outside the wave surface [{origin[0]:g}, {origin[0] + size[0]:g}] x "
                f"[{origin[1]:g}, {origin[1] + size[1]:g}], e.g. point {k} at ({pts[k, 0]:g}, {pts[k, 1]:g})",
                hint="enlarge or move `surface`, or shrink the layout",
            )
        modes = []
        freqs = []
        for m, mode in enumerate(body.modes):
            mpath = (*path, "modes", m)
            if body.speed is not None and mode.frequency is not None:
                raise self.fail((*mpath, "frequency"), "a wave with `speed` takes its frequencies from the "
                                "dispersion relation", hint="remove `speed` or this mode's `frequency`")
            if body.speed is None:
                if mode.frequency is None:
                    raise self.fail(mpath, "missing frequency for this mode",
                                    hint="give `frequency: {hz: ...}` for every mode, or `speed:` for the wave")
                freqs.append(self.omega(mode.frequency, (*mpath, "frequency"), positive=True))
            try:
                modes.append(WaveMode(mu=(mode.mu[0], mode.mu[1]), sin_amplitude=_t3(mode.sin),
                                      cos_amplitude=_t3(mode.cos)))
            except PrimitiveError as exc:
                raise self.fail(mpath, str(exc)) from None
            if body.speed is not None:  # the dispersion relation gives this mode's frequency
                hz = modes[-1].dispersion_frequency(float(body.speed), _t2(size)) / (2 * math.pi)
                self.check_hz(hz, (*path, "speed"),
                              how=f"wave speed {body.speed:g} m/s gives mode {m} (mu {list(mode.mu)}) the ")
        try:
            return surface_wave(pts, size=_t2(size), origin=_t2(origin), modes=modes, speed=body.speed,
                                frequencies=None if body.speed is not None else freqs, start=start, end=end,
                                name=name)
        except PrimitiveError as exc:
            raise self.fail(path, str(exc)) from None

    def rotation(self, body: RotationSpec, path: PathKey, start: float, end: float, name: str) -> MotionPrimitive:
        pts = self.points(body.layout, (*path, "layout"))
        w = self.omega(body.rate, (*path, "rate"), positive=False)
        if body.tilt_deg is not None and body.orientation is not None:
            raise self.fail((*path, "tilt_deg"), "give tilt_deg or orientation, not both")
        orientation: FloatArray | None = None
        try:
            if body.tilt_deg is not None:
                orientation = rotation_matrix([1.0, 0.0, 0.0], math.radians(body.tilt_deg))
            elif body.orientation is not None:
                orientation = rotation_matrix(body.orientation.axis, math.radians(body.orientation.angle_deg))
        except PrimitiveError as exc:
            raise self.fail((*path, "orientation", "axis"), str(exc), hint="the axis must be a non-zero vector") \
                from None
        try:
            mp = rigid_rotation(pts, origin=body.origin, angular_rate=w, orientation=orientation, start=start,
                                end=end, name=name)
        except PrimitiveError as exc:
            raise self.fail(path, str(exc)) from None
        if w < 0:  # sin(-|w| t) = -sin(|w| t): the same motion, stored with a non-negative frequency
            mp = mp.replace(frequencies=-mp.frequencies, sin_amplitudes=-mp.sin_amplitudes)
        return mp

    def fourier(self, body: FourierSpec, path: PathKey, start: float, end: float, name: str) -> MotionPrimitive:
        pts = self.points(body.layout, (*path, "layout"))
        if body.center is None:
            center = pts
        else:
            if len(body.center) != self.n:
                raise self.fail((*path, "center"), f"center lists {len(body.center)} points but the show has "
                                f"{self.n} drones", hint="give one [x, y, z] per drone, or leave center out "
                                "(it defaults to the layout's points)")
            center = np.asarray(body.center, dtype=float)
        n_modes = len(body.modes)
        sin_a = np.zeros((n_modes, self.n, 3))
        cos_a = np.zeros((n_modes, self.n, 3))
        freqs = np.zeros(n_modes)
        for m, mode in enumerate(body.modes):
            mpath = (*path, "modes", m)
            freqs[m] = self.omega(mode.frequency, (*mpath, "frequency"), positive=True)
            amps = []
            for key in ("sin", "cos"):
                uniform = getattr(mode, key)
                per_drone = getattr(mode, key + "_per_drone")
                if per_drone is not None:
                    if len(per_drone) != self.n:
                        raise self.fail((*mpath, key + "_per_drone"), f"{key}_per_drone lists {len(per_drone)} "
                                        f"vectors but the show has {self.n} drones",
                                        hint=f"give one [x, y, z] per drone, or a single `{key}: [x, y, z]`")
                    amps.append(np.asarray(per_drone, dtype=float))
                elif uniform is not None:
                    amps.append(np.broadcast_to(np.asarray(uniform, dtype=float), (self.n, 3)))
                else:
                    amps.append(np.zeros((self.n, 3)))
            phase = math.radians(mode.phase_step_deg) * np.arange(self.n)[:, None]
            # S sin(wt + p) + K cos(wt + p) = (S cos p - K sin p) sin wt + (S sin p + K cos p) cos wt
            sin_a[m] = amps[0] * np.cos(phase) - amps[1] * np.sin(phase)
            cos_a[m] = amps[0] * np.sin(phase) + amps[1] * np.cos(phase)
        try:
            return MotionPrimitive(pts, center=center, sin_amplitudes=sin_a, cos_amplitudes=cos_a, frequencies=freqs,
                                   start=start, end=end, name=name)
        except PrimitiveError as exc:
            raise self.fail(path, str(exc)) from None

    # the whole show ----------------------------------------------------------------------------------
    def limits(self) -> tuple[Limits, Ellipsoid]:
        spec = self.spec
        for axis in range(3):
            if spec.space.min[axis] >= spec.space.max[axis]:
                raise self.fail(("space", "max"), f"space.max {spec.space.max} must be above space.min "
                                f"{spec.space.min} on every axis (axis {'xyz'[axis]})")
        lim = spec.limits
        kwargs: dict[str, Any] = {}
        if lim.mass is not None:
            kwargs["mass"] = lim.mass
        try:
            limits = Limits(box_min=spec.space.min, box_max=spec.space.max, max_velocity=lim.max_velocity,
                            max_acceleration=lim.max_acceleration, max_tilt_deg=lim.max_tilt_deg,
                            max_thrust=lim.max_thrust, **kwargs)
        except LimitsError as exc:
            raise self.fail(("limits",), str(exc)) from None
        try:
            collision = Ellipsoid(spec.collision.radii)
        except LimitsError as exc:  # pragma: no cover - the model enforces positive radii
            raise self.fail(("collision", "radii"), str(exc)) from None
        return limits, collision

    def home(self, limits: Limits, collision: Ellipsoid) -> FloatArray | None:
        spec = self.spec
        if spec.home is None:
            for key in ("takeoff", "landing"):
                if getattr(spec, key) is not None:
                    raise self.fail((key,), f"{key} needs home positions", hint="add `home:` (a layout on the "
                                    "ground, e.g. `{type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 0]}`)")
            return None
        pts = (self.auto_home(limits, collision) if spec.home == "auto"
               else self.points(spec.home, ("home",), what="home layout"))
        out = np.flatnonzero(np.any((pts < limits.lower - 1e-9) | (pts > limits.upper + 1e-9), axis=1))
        if out.size:
            k = int(out[0])
            raise self.fail(("home",), f"{out.size} home position(s) lie outside the flight space, e.g. home slot "
                            f"{k + 1} (1-based) at {np.round(pts[k], 3).tolist()}",
                            hint="move the home layout inside `space`")
        pair = _closest_pair(pts, collision)
        if pair is not None:
            i, j, sep = pair
            raise self.fail(("home",), f"home slots {i + 1} and {j + 1} (1-based) are closer than the collision "
                            f"ellipsoid ({sep:.2f} < 1)", hint="spread the home layout out")
        return pts

    def auto_home(self, limits: Limits, collision: Ellipsoid) -> FloatArray:
        """``home: auto``: a near-square grid on the floor of the flight space (z = box_min z), inset
        by the collision radii, with at least 1.5 radii between neighbours."""
        from swarmchoreo.primitives import layouts

        lo, hi = limits.lower, limits.upper
        rx, ry = collision.radii[0], collision.radii[1]
        width, depth = hi[0] - lo[0] - 2 * rx, hi[1] - lo[1] - 2 * ry
        cols = max(1, math.ceil(math.sqrt(self.n * width / max(depth, 1e-9))))
        rows = max(1, math.ceil(self.n / cols))
        step_x = width / max(cols - 1, 1)
        step_y = depth / max(rows - 1, 1)
        if width <= 0 or depth <= 0 or (cols > 1 and step_x < 1.5 * rx) or (rows > 1 and step_y < 1.5 * ry):
            raise self.fail(("home",), f"the floor of the flight space is too small for {self.n} drones on a grid "
                            f"spaced 1.5 collision radii apart", hint="give `home:` as a layout")
        center = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), float(lo[2]))
        size = (max(step_x * (cols - 1), 1e-9), max(step_y * (rows - 1), 1e-9))  # a single row/column is a line
        return np.asarray(layouts.grid(rows, cols, size=size, center=center)[: self.n])

    def build(self, source: Path | None, music_file: Path | None = None, *, prior: Show | None = None) -> Show:
        """The show; ``prior`` (the same spec, built before) lends its song, limits and home positions,
        so that :meth:`Show.with_durations` rebuilds only the timeline and the primitives."""
        spec = self.spec
        if spec.music is not None:
            if spec.tempo is not None:
                raise self.fail(("tempo",), "give `tempo` or `music`, not both: the song sets the tempo",
                                hint="remove `tempo`; for a click-perfect track give `music: {file: ..., bpm: ...}`")
            self.music = prior.music if prior is not None else resolve_music(
                spec.music, source=source, music_file=music_file,
                fail=lambda path, message, hint: self.fail(path, message, hint))
        if prior is not None:
            limits, collision, home = prior.limits, prior.collision, prior._home
        else:
            limits, collision = self.limits()
            home = self.home(limits, collision)
        segments: list[Segment] = []
        primitives: list[MotionPrimitive] = []
        t = 0.0
        if home is not None:
            d = self.phase_end(0.0, "takeoff", DEFAULT_TAKEOFF_SECONDS)
            segments.append(self.segment("takeoff", "takeoff", 0.0, d, ("takeoff",),
                                         self.lines.exact(("takeoff",)) or self.lines.exact(("home",)), spec.takeoff))
            t = d
        names: dict[str, int] = {}
        counters: dict[str, int] = {}
        previous: str | None = None
        last = len(spec.sequence) - 1
        for i, entry in enumerate(spec.sequence):
            kind = entry.kind
            body = entry.body
            path: PathKey = ("sequence", i, kind)
            is_prim = kind in PRIMITIVE_KINDS
            if is_prim and previous == "primitive":
                raise self.fail(("sequence", i), f"this {kind} follows the previous primitive directly",
                                hint="put `- transition: {duration: ...}` between two primitives")
            if not is_prim:
                if previous is None:
                    raise self.fail(("sequence", i), "the sequence starts with a transition",
                                    hint="a transition sits between two primitives; the first primitive starts the "
                                    "show (after takeoff when `home` is given)")
                if previous == "transition":
                    raise self.fail(("sequence", i), "two transitions in a row", hint="merge them into one")
                if i == last:
                    raise self.fail(("sequence", i), "the sequence ends with a transition",
                                    hint="a transition sits between two primitives; end with a primitive")
            end = self.end_of(t, body if is_prim else self.lasting(body, ("sequence", i), AUTO_TRANSITION_SECONDS),
                              path)
            if end > MAX_SHOW_SECONDS:
                raise self.fail((*path, "duration"), f"the show would last more than {MAX_SHOW_SECONDS / 3600:g} h",
                                hint="shorten the durations")
            counters[kind] = counters.get(kind, 0) + 1
            name = body.name if body.name is not None else f"{kind}-{counters[kind]}"
            if name in names:
                raise self.fail((*path, "name") if body.name is not None else path,
                                f"duplicate name {name!r} (also used at line {names[name]})",
                                hint="give each primitive and transition its own name")
            names[name] = self.lines.line((*path, "name") if body.name is not None else path) or 0
            start = t
            if self.music is not None:
                self.tempo_now = self.music.local_tempo(start, end)
            if is_prim:
                builder = {"wave": self.wave, "rotation": self.rotation, "fourier": self.fourier}[kind]
                primitives.append(builder(body, path, start, end, name))  # type: ignore[operator]
            segments.append(self.segment(name, "primitive" if is_prim else "transition", start, end, ("sequence", i),
                                         self.lines.line(("sequence", i)), body, kind if is_prim else None))
            previous = "primitive" if is_prim else "transition"
            t = end
        if home is not None:
            landed = self.phase_end(t, "landing", DEFAULT_LANDING_SECONDS)
            segments.append(self.segment("landing", "landing", t, landed, ("landing",),
                                         self.lines.exact(("landing",)) or self.lines.exact(("home",)), spec.landing))
        name = spec.name if spec.name is not None else (source.stem if source is not None else "show")
        tempo = self.music.tempo if self.music is not None else spec.tempo
        return Show(name=name, n_drones=self.n, tempo=tempo, limits=limits, collision=collision,
                    sync_mode=spec.sync.mode, source=source, spec=spec, _segments=tuple(segments),
                    _primitives=tuple(primitives), _home=home, _lines=self.lines, music=self.music, _file=self.file,
                    _overrides=dict(self.overrides))


def _t2(v: Any) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def _t3(v: Any) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _closest_pair(pts: FloatArray, collision: Ellipsoid) -> tuple[int, int, float] | None:
    """A pair of points closer than the ellipsoid (separation < 1), or ``None``."""
    scaled = pts * collision.inverse
    pairs = pairs_within(scaled, 1.0 - 1e-9)
    if len(pairs) == 0:
        return None
    seps = np.linalg.norm(scaled[pairs[:, 0]] - scaled[pairs[:, 1]], axis=1)
    k = int(np.argmin(seps))
    return int(pairs[k, 0]), int(pairs[k, 1]), float(seps[k])


def build_show(spec: ShowSpec, lines: LineMap, *, file: str, source: Path | None = None,
               music_file: Path | None = None) -> Show:
    """Build a :class:`Show` from a validated spec (raises ShowFileError for cross-field problems);
    ``music_file`` replaces the song the show names (a plan directory's copy)."""
    return _Builder(spec, lines, file).build(source, music_file)
