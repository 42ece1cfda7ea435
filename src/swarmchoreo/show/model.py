"""Pydantic models of the show file, version 1 (structure, types and ranges).

These models check what can be checked field by field: types (strict: ``"5"`` is not a number,
``true`` is not an integer), required and unknown keys, finite numbers, ranges and the caps that
refuse absurd sizes. Cross-field rules (drone counts, transitions between primitives, beats needing
a tempo, points on the wave surface, total duration) are checked when the show is built
(:mod:`swarmchoreo.show.build`). See ``docs/show-format.md`` for the format.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    ValidatorFunctionWrapHandler,
    field_validator,
    model_validator,
)

SHOW_VERSION = 1
"""The show-file format version this module reads."""

MAX_DRONES = 10_000
"""Most drones a show may have."""

MAX_SHOW_SECONDS = 24 * 3600.0
"""Longest show accepted (takeoff, sequence and landing together), seconds."""

MAX_ENTRIES = 10_000
"""Most entries (primitives and transitions) in a sequence."""

MAX_MODES = 64
"""Most modes (frequencies) in one primitive."""

MAX_HZ = 20.0
"""Highest frequency accepted anywhere, Hz (quadrotors cannot follow much above a few Hz)."""

MAX_COORD = 10_000.0
"""Largest coordinate or length accepted, metres."""

MIN_COLLISION_RADIUS = 1e-3
"""Smallest collision radius accepted, m: below a millimetre the ellipsoid is not a vehicle (and
its inverse overflows)."""

MAX_TEMPO = 1_000.0
"""Fastest tempo accepted, beats per minute."""


class SpecError(ValueError):
    """A rule failed inside a model validator; carries an optional hint for the user."""

    def __init__(self, message: str, hint: str | None = None, *, key: str | None = None) -> None:
        super().__init__(message)
        self.hint = hint
        self.key = key


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


Coord = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD)]
Length = Annotated[float, Field(gt=0, le=MAX_COORD)]
Vec3 = Annotated[list[Coord], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[Coord], Field(min_length=2, max_length=2)]
Size2 = Annotated[list[Length], Field(min_length=2, max_length=2)]
Radius = Annotated[float, Field(ge=MIN_COLLISION_RADIUS, le=MAX_COORD)]
Radii3 = Annotated[list[Radius], Field(min_length=3, max_length=3)]
Duration = Annotated[float, Field(gt=0, le=MAX_SHOW_SECONDS)]
Count = Annotated[int, Field(ge=1, le=MAX_DRONES)]
Angle = Annotated[float, Field(ge=-360_000.0, le=360_000.0)]
Name = Annotated[str, Field(min_length=1, max_length=200)]


# -- frequencies ------------------------------------------------------------------------------------
class FrequencySpec(_Spec):
    """Exactly one of ``hz`` (cycles per second), ``beats`` (one cycle per this many beats of the
    show's ``tempo``) or ``rad_s`` (rad/s). Negative values are allowed for rotation rates only
    (clockwise); wave and Fourier frequencies must be positive."""

    hz: Annotated[float, Field(ge=-MAX_HZ, le=MAX_HZ)] | None = None
    beats: Annotated[float, Field(ge=-1e6, le=1e6)] | None = None
    rad_s: Annotated[float, Field(ge=-MAX_HZ * 6.2832, le=MAX_HZ * 6.2832)] | None = None

    @model_validator(mode="after")
    def _one_unit(self) -> FrequencySpec:
        given = [k for k in ("hz", "beats", "rad_s") if getattr(self, k) is not None]
        if len(given) != 1:
            raise SpecError(
                "give exactly one of hz, beats or rad_s" + (f" (got {', '.join(given)})" if given else ""),
                hint="e.g. `{hz: 0.5}`, `{beats: 4}` (one cycle per 4 beats of `tempo`) or `{rad_s: 3.14}`",
            )
        if self.beats == 0:
            raise SpecError("beats must not be 0 (it is the number of beats per cycle)")
        return self


# -- layouts ----------------------------------------------------------------------------------------
class GridLayout(_Spec):
    """``rows x cols`` mesh spanning ``size = [width (x), depth (y)]`` around ``center``."""

    type: Literal["grid"]
    rows: Count
    cols: Count
    size: Size2
    center: Vec3 = [0.0, 0.0, 1.0]


class RadialLayout(_Spec):
    """Concentric rings (optionally with a centre point first); ``twist_deg`` turns ring k by k times it."""

    type: Literal["radial"]
    rings: Count
    per_ring: Count
    radius: Length
    center: Vec3 = [0.0, 0.0, 1.0]
    with_center: Annotated[bool, Field(strict=True)] = True
    twist_deg: Angle = 0.0


class RingLayout(_Spec):
    """``n`` points on a horizontal circle (``n`` defaults to the show's drone count)."""

    type: Literal["ring"]
    n: Count | None = None
    radius: Length
    center: Vec3 = [0.0, 0.0, 1.0]
    phase_deg: Angle = 0.0


class DiscLayout(_Spec):
    """``n`` points covering a horizontal disc evenly (sunflower spiral)."""

    type: Literal["disc"]
    n: Count | None = None
    radius: Length
    center: Vec3 = [0.0, 0.0, 1.0]


class HelixOnConeLayout(_Spec):
    """The paper's Fig. 3 helix on a cone with vertical axis (tilt it with the rotation's orientation)."""

    type: Literal["helix_on_cone"]
    n: Count | None = None
    base_radius: Length
    height: Length
    turns: Annotated[float, Field(gt=0, le=1000)]
    center: Vec3 = [0.0, 0.0, 0.0]
    apex_up: Annotated[bool, Field(strict=True)] = True


class HelixOnCylinderLayout(_Spec):
    """A helix on a vertical cylinder."""

    type: Literal["helix_on_cylinder"]
    n: Count | None = None
    radius: Length
    height: Length
    turns: Annotated[float, Field(gt=0, le=1000)]
    center: Vec3 = [0.0, 0.0, 0.0]


class SphereLayout(_Spec):
    """Near-uniform points on a sphere (Fibonacci lattice)."""

    type: Literal["sphere"]
    n: Count | None = None
    radius: Length
    center: Vec3 = [0.0, 0.0, 1.0]


class PointsLayout(_Spec):
    """Explicit points, one ``[x, y, z]`` per drone (for small shows)."""

    type: Literal["points"]
    points: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_DRONES)]


LayoutSpec = Annotated[
    GridLayout | RadialLayout | RingLayout | DiscLayout | HelixOnConeLayout | HelixOnCylinderLayout
    | SphereLayout | PointsLayout,
    Field(discriminator="type"),
]

LAYOUT_TYPES = ("grid", "radial", "ring", "disc", "helix_on_cone", "helix_on_cylinder", "sphere", "points")


# -- sequence entries -------------------------------------------------------------------------------
AUTO = "auto"
"""The value of ``duration``, ``duration_beats`` or ``duration_bars`` that lets the planner choose the
duration (transitions, takeoff and landing only)."""

DurationUnit = Literal["s", "beats", "bars"]
"""The unit an entry's duration is given in: ``duration`` (seconds), ``duration_beats``, ``duration_bars``."""

DURATION_UNITS: dict[str, DurationUnit] = {"duration": "s", "duration_beats": "beats", "duration_bars": "bars"}
"""The duration keys and their units."""


class _Lasting(_Spec):
    """A duration in seconds, beats or bars: exactly one of ``duration``, ``duration_beats`` (needs
    ``tempo`` or ``music``) or ``duration_bars`` (needs ``music``). Shared by every sequence entry
    and by takeoff and landing; :meth:`swarmchoreo.show.build._Builder.end_of` turns it into show time.

    Transitions, takeoff and landing may give the value ``auto`` (the planner chooses the duration):
    the three numbers are then ``None`` and :attr:`auto_unit` says which key was ``auto``; the
    timeline starts from a guess (:mod:`swarmchoreo.show.build`)."""

    _AUTO_ALLOWED: ClassVar[bool] = False
    _auto: str | None = PrivateAttr(default=None)

    duration: Duration | None = None
    duration_beats: Annotated[float, Field(gt=0, le=1e7)] | None = None
    duration_bars: Annotated[int, Field(ge=1, le=1_000_000)] | None = None

    @field_validator("duration", "duration_beats", "duration_bars", mode="wrap")
    @classmethod
    def _auto_value(cls, value: Any, handler: ValidatorFunctionWrapHandler, info: ValidationInfo) -> Any:
        if not (isinstance(value, str) and value == AUTO):
            return handler(value)
        if not cls._AUTO_ALLOWED:
            kind = cls.__name__.removesuffix("Spec").lower()
            raise SpecError(
                f"`{info.field_name}: auto` is for transitions, takeoff and landing only: a {kind}'s duration is "
                "part of the choreography",
                hint=f"give the {kind} its duration, e.g. `duration: 8` (seconds), `duration_beats: 16` or "
                "`duration_bars: 4`; the planner chooses the duration of a transition with `duration: auto`",
            )
        return AUTO  # replaced by None in _one_duration, which records the key

    @model_validator(mode="after")
    def _one_duration(self) -> Any:
        given = [k for k in DURATION_UNITS if getattr(self, k) is not None]
        if len(given) != 1:
            raise SpecError(
                f"give exactly one of duration (seconds), duration_beats or duration_bars (got {', '.join(given)})"
                if given else "missing duration",
                hint="e.g. `duration: 8` (seconds), `duration_beats: 16` (needs `tempo` or `music`) or "
                "`duration_bars: 4` (needs `music`)",
                key="duration",
            )
        key = given[0]
        if getattr(self, key) == AUTO:
            chosen = self.model_copy(update={key: None})
            chosen._auto = key
            return chosen
        return self

    @property
    def auto_unit(self) -> DurationUnit | None:
        """The unit of the duration given as ``auto`` (``"s"``, ``"beats"``, ``"bars"``), or ``None``
        when the duration is given."""
        return None if self._auto is None else DURATION_UNITS[self._auto]

    @property
    def unit(self) -> DurationUnit:
        """The unit the duration is given in (``"s"``, ``"beats"`` or ``"bars"``), ``auto`` or not."""
        if self._auto is not None:
            return DURATION_UNITS[self._auto]
        return next(u for k, u in DURATION_UNITS.items() if getattr(self, k) is not None)


class _Timed(_Lasting):
    """Shared by every sequence entry: an optional name and a duration in seconds, beats or bars."""

    name: Name | None = None


class SurfaceSpec(_Spec):
    """The wave's rectangular surface ``[x0, x0 + a] x [y0, y0 + b]``."""

    size: Size2
    origin: Vec2 | None = None


class WaveModeSpec(_Spec):
    """One standing-wave mode ``(mu1, mu2)`` with 3D sin/cos amplitude vectors (m)."""

    mu: Annotated[list[Annotated[int, Field(ge=1, le=1000)]], Field(min_length=2, max_length=2)]
    sin: Vec3 = [0.0, 0.0, 0.0]
    cos: Vec3 = [0.0, 0.0, 0.0]
    frequency: FrequencySpec | None = None


class WaveSpec(_Timed):
    """A standing wave on a rectangular surface carried by the layout's points (paper eq. 3-4)."""

    layout: LayoutSpec
    surface: SurfaceSpec | None = None
    speed: Annotated[float, Field(gt=0, le=1000)] | None = None
    modes: Annotated[list[WaveModeSpec], Field(min_length=1, max_length=MAX_MODES)]


class OrientationSpec(_Spec):
    """Rotation of the body frame at t = 0: ``angle_deg`` about ``axis`` (world frame)."""

    axis: Vec3
    angle_deg: Angle


class RotationSpec(_Timed):
    """Rigid rotation of the layout's body points about the body z axis (paper eq. 5-6)."""

    layout: LayoutSpec
    origin: Vec3
    rate: FrequencySpec
    tilt_deg: Annotated[float, Field(ge=-180, le=180)] | None = None
    orientation: OrientationSpec | None = None


class FourierModeSpec(_Spec):
    """One frequency of a generic primitive: uniform (``sin``/``cos``) or per-drone
    (``sin_per_drone``/``cos_per_drone``, N x 3) amplitude vectors, optionally phase-shifted by
    ``phase_step_deg`` per drone index."""

    frequency: FrequencySpec
    sin: Vec3 | None = None
    cos: Vec3 | None = None
    sin_per_drone: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_DRONES)] | None = None
    cos_per_drone: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_DRONES)] | None = None
    phase_step_deg: Angle = 0.0

    @model_validator(mode="after")
    def _one_form(self) -> FourierModeSpec:
        if self.sin is not None and self.sin_per_drone is not None:
            raise SpecError("give sin or sin_per_drone, not both")
        if self.cos is not None and self.cos_per_drone is not None:
            raise SpecError("give cos or cos_per_drone, not both")
        if all(v is None for v in (self.sin, self.cos, self.sin_per_drone, self.cos_per_drone)):
            raise SpecError("a mode needs an amplitude", hint="add e.g. `sin: [0, 0, 0.3]`")
        return self


class FourierSpec(_Timed):
    """Generic primitive ``C + sum_m A_m sin(w_m t) + B_m cos(w_m t)`` on the layout's points."""

    layout: LayoutSpec
    center: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_DRONES)] | None = None
    modes: Annotated[list[FourierModeSpec], Field(max_length=MAX_MODES)] = []


class TransitionSpec(_Timed):
    """The gap between two primitives, filled later by the transition planner (its duration may be
    ``auto``: the planner chooses it)."""

    _AUTO_ALLOWED: ClassVar[bool] = True


PRIMITIVE_KINDS = ("wave", "rotation", "fourier")
ENTRY_KINDS = (*PRIMITIVE_KINDS, "transition")


class SequenceEntry(_Spec):
    """One item of ``sequence``: a mapping with exactly one key naming its kind."""

    wave: WaveSpec | None = None
    rotation: RotationSpec | None = None
    fourier: FourierSpec | None = None
    transition: TransitionSpec | None = None

    @model_validator(mode="before")
    @classmethod
    def _one_kind(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise SpecError(
                f"each sequence item must be a mapping with one of {', '.join(ENTRY_KINDS)}",
                hint="e.g. `- transition: {duration: 4}`",
            )
        if len(data) != 1:
            keys = ", ".join(map(str, data)) or "nothing"
            raise SpecError(
                f"each sequence item needs exactly one of {', '.join(ENTRY_KINDS)} (got {keys})",
                hint="start a new item with `- ` for each primitive or transition",
            )
        key = next(iter(data))
        if key in ENTRY_KINDS and data[key] is None:
            raise SpecError(f"`{key}:` needs its parameters", hint=f"e.g. `{key}: {{duration: 4, ...}}`")
        return data

    @property
    def kind(self) -> str:
        return next(k for k in ENTRY_KINDS if getattr(self, k) is not None)

    @property
    def body(self) -> WaveSpec | RotationSpec | FourierSpec | TransitionSpec:
        value = getattr(self, self.kind)
        assert value is not None
        return value  # type: ignore[no-any-return]


# -- top level --------------------------------------------------------------------------------------
class SpaceSpec(_Spec):
    """The flight space box, metres."""

    min: Vec3
    max: Vec3


class CollisionSpec(_Spec):
    """Collision ellipsoid radii (m): minimum centre distances along x, y, z."""

    radii: Radii3


class LimitsSpec(_Spec):
    """Dynamic limits (see :class:`swarmchoreo.Limits`)."""

    max_velocity: Annotated[float, Field(gt=0, le=100)]
    max_acceleration: Annotated[float, Field(gt=0, le=1000)]
    max_tilt_deg: Annotated[float, Field(gt=0, lt=90)] | None = None
    mass: Annotated[float, Field(gt=0, le=1000)] | None = None
    max_thrust: Annotated[float, Field(gt=0, le=1e5)] | None = None


class PhaseSpec(_Lasting):
    """Takeoff or landing: its duration in seconds, beats or bars, exactly like a sequence entry's
    (with music a takeoff in beats ends on that beat counted from show time 0; a landing lasts that
    many beats from the end of the last segment). The duration may be ``auto``: the planner chooses it."""

    _AUTO_ALLOWED: ClassVar[bool] = True


class SyncSpec(_Spec):
    """Which part of the command is compensated for the drones' closed-loop lag (default ``full``):
    ``none`` commands the desired motion as it is; ``primitives`` (the paper) compensates each motion
    primitive's modes, the transitions between them are planned but uncompensated; ``full``
    compensates the whole show, transitions, takeoff and landing included."""

    mode: Literal["none", "primitives", "full"] = "full"


class MusicSpec(_Spec):
    """The show's song: ``file`` (WAV, FLAC, OGG or MP3; relative to the show file), ``offset`` (the
    song's time, s, at show time 0: 12.5 starts the show 12.5 s into the song, -2 starts the song 2 s
    after the show), ``meter`` (beats per bar) and, for a click-perfect track, ``bpm`` (the beats are
    then ``first_beat + k * 60 / bpm`` instead of being found in the audio)."""

    file: Annotated[str, Field(min_length=1, max_length=4096)]
    offset: Annotated[float, Field(ge=-MAX_SHOW_SECONDS, le=MAX_SHOW_SECONDS)] = 0.0
    meter: Annotated[int, Field(ge=1, le=32)] = 4
    bpm: Annotated[float, Field(gt=0, le=MAX_TEMPO)] | None = None
    first_beat: Annotated[float, Field(ge=0, le=MAX_SHOW_SECONDS)] | None = None

    @model_validator(mode="after")
    def _first_beat_needs_bpm(self) -> MusicSpec:
        if self.first_beat is not None and self.bpm is None:
            raise SpecError("first_beat goes with bpm (without bpm the beats are found in the song)",
                            hint="remove `first_beat`, or give `bpm:` for a click-perfect track", key="first_beat")
        return self


class ShowSpec(_Spec):
    """The whole show file."""

    version: Literal[1]
    name: Name | None = None
    description: Annotated[str, Field(max_length=10_000)] | None = None
    drones: Count
    tempo: Annotated[float, Field(gt=0, le=MAX_TEMPO)] | None = None
    music: MusicSpec | None = None
    space: SpaceSpec
    collision: CollisionSpec
    limits: LimitsSpec
    home: LayoutSpec | Literal["auto"] | None = None
    takeoff: PhaseSpec | None = None
    landing: PhaseSpec | None = None
    sync: SyncSpec = SyncSpec()
    sequence: Annotated[list[SequenceEntry], Field(min_length=1, max_length=MAX_ENTRIES)]
