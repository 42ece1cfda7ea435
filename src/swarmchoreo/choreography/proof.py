"""Whole-show safety proof, independent of the planner.

:func:`verify_choreography` checks every segment of a :class:`~swarmchoreo.choreography.Choreography`
with the one certified engine, :func:`swarmchoreo.core.proof.check_trajectory` (continuous time:
certified lower bounds of the pairwise separation and the box margin, certified upper bounds of speed,
acceleration, tilt and thrust — see :mod:`swarmchoreo.core.proof` for how), and the continuity of
derivatives 0..4 at every segment boundary (:func:`swarmchoreo.core.proof.continuity_check`). Drone ids
in the report are show drone ids.

Each segment is proven over the span it is flown over, ``[seg.start, seg.end]``, not over its
trajectory's stored window: a motion primitive is re-windowed to the span (its formula holds at every
time); a polynomial transition is restricted to the span when the span lies within the window it was
planned on, and a span reaching outside that window is a ``span`` violation (the polynomial is not
the planned motion there, so nothing about it is proven).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from swarmchoreo.choreography.flown import FlownCheck, viewer_link
from swarmchoreo.core.jsonio import jsonable as _jsonable
from swarmchoreo.core.limits import GRAVITY, Ellipsoid, Limits
from swarmchoreo.core.neighbours import nearest_neighbours
from swarmchoreo.core.proof import (
    CONTINUITY_TOLERANCE,
    SEPARATION_REPORT_CAP,
    TrajectoryCheck,
    Violation,
    ViolationKind,
    check_trajectory,
    continuity_check,
)
from swarmchoreo.core.text import markdown_text
from swarmchoreo.core.types import FloatArray, SyncMode, drone_name
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.planning.verify import check_polynomial
from swarmchoreo.primitives.motion import MotionPrimitive

if TYPE_CHECKING:
    from swarmchoreo.choreography import Choreography


def check_segment(trajectory: Any, *, limits: Limits, collision: Ellipsoid | None) -> TrajectoryCheck:
    """The certified check of one segment's trajectory over its window: a motion primitive as it is
    (one period of it when periodic), a Bernstein trajectory as sub-curves
    (:func:`~swarmchoreo.planning.verify.check_polynomial`)."""
    if isinstance(trajectory, BernsteinTrajectory):
        return check_polynomial(trajectory, limits=limits, collision=collision)
    return check_trajectory(trajectory, limits=limits, collision=collision)


def flown(trajectory: Any, start: float, end: float) -> tuple[Any, Violation | None]:
    """``trajectory`` on the flown span ``[start, end]`` (see the module docstring), or, when it is not
    defined there, the trajectory on its own window and a ``span`` violation."""
    if (trajectory.start, trajectory.end) == (start, end):
        return trajectory, None
    if isinstance(trajectory, MotionPrimitive):
        return trajectory.over(start, end), None
    slack = 1e-9 * (trajectory.end - trajectory.start)
    if start >= trajectory.start - slack and end <= trajectory.end + slack:
        return trajectory.over(start, end), None
    outside = start if start < trajectory.start - slack else end
    return trajectory, Violation(
        ViolationKind.SPAN, (), outside, outside, trajectory.start if outside == start else trajectory.end, True,
        None, trajectory.n_drones,
        note=f"flown over [{start:g}, {end:g}] s but planned on [{trajectory.start:g}, {trajectory.end:g}] s only",
    )


@dataclass(frozen=True)
class SegmentSafety:
    """Certified figures of one segment (``closest``: 0-based drone indices in show order and the time;
    named ``cf01``.. in reports and JSON)."""

    name: str
    kind: str
    start: float
    end: float
    min_separation: float
    closest: tuple[int, int, float] | None
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    peak_thrust: float
    box_margin: float
    safe: bool


PER_DRONE_RATE_HZ = 50.0
"""Sample rate of the per-drone table (a sampled summary; the certified figures are the show's)."""


@dataclass(frozen=True)
class DroneSafety:
    """One drone over the whole show, *sampled* at ``PER_DRONE_RATE_HZ``: its smallest separation
    from any other drone (ellipsoid units) with that drone and time, its peak speed, acceleration and
    tilt, and its smallest distance to the flight box walls (m). ``drone`` and ``closest_drone`` are
    0-based indices in show order; reports and JSON name them ``cf01``..
    (:func:`~swarmchoreo.core.types.drone_name`)."""

    drone: int
    min_separation: float
    closest_drone: int
    closest_time: float
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    box_margin: float


@dataclass(frozen=True)
class CorrectionGivenUp:
    """A segment whose command keeps only part of the lag correction (sync full made feasible by
    construction, :func:`~swarmchoreo.choreography.model.feasible_full_sync`): ``kept`` the fraction
    of the correction commanded there (0: the desired motion itself), ``limits`` the requirements that
    bound it (violation kinds of the command's proof at a larger fraction), ``predicted_error`` (m) the
    tracking error giving up the rest is predicted to leave (an estimate: that fraction of the largest
    correction on the segment, not a bound)."""

    segment: str
    kind: str
    start: float
    end: float
    kept: float
    limits: tuple[str, ...]
    predicted_error: float


@dataclass(frozen=True)
class CommandSafety:
    """Certified figures of the COMMAND (what the drones are given), segment by segment over the whole
    show, proven as fully as the desired motion: a proven lower bound of the pairwise separation
    (``min_separation``, ellipsoid units of the show's collision radii, capped at
    ``SEPARATION_REPORT_CAP``; ``closest`` its drones and time, 0-based show ids), the continuity of
    derivatives 0..4 where segments meet (``continuity_error``, the largest relative jump), and, against
    the command envelope ``limits`` (:meth:`~swarmchoreo.Limits.command_envelope`), proven upper bounds
    of speed, acceleration, tilt and thrust and a proven lower bound of the margin to the envelope's
    box (m). ``sync`` and ``setpoints`` say how the command was made and for which closed loop;
    ``violations`` name the segment in their context."""

    sync: str
    setpoints: str
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    peak_thrust: float
    box_margin: float
    limits: dict[str, Any]
    violations: tuple[Violation, ...]
    min_separation: float = math.nan
    closest: tuple[int, int, float] | None = None
    continuity_error: float = 0.0
    given_up: tuple[CorrectionGivenUp, ...] = ()

    @property
    def safe(self) -> bool:
        return not self.violations

    @property
    def worst_kept(self) -> float:
        """The smallest fraction of the correction any segment keeps (1: all of it everywhere)."""
        return min((g.kept for g in self.given_up), default=1.0)

    def _verdict(self) -> str:
        if self.safe:
            return "separated, continuous and within the envelope"
        kinds = {v.kind for v in self.violations}
        named = ((ViolationKind.SEPARATION, "NOT SEPARATED"), (ViolationKind.CONTINUITY, "DISCONTINUOUS"))
        words = [w for k, w in named if k in kinds]
        if kinds - {ViolationKind.SEPARATION, ViolationKind.CONTINUITY}:
            words.append("OUTSIDE the envelope")
        return ", ".join(words)

    def markdown(self, n_drones: int) -> list[str]:
        """The report's section on the command (``n_drones`` sets the width of drone names)."""
        lim = self.limits
        lines = [
            f"## Command (sync {self.sync}, compensated for {self.setpoints} setpoints)",
            "",
            "What the drones are given, proven as fully as the desired motion: separated in continuous time, "
            "continuous in derivatives 0..4 where segments meet, and within the command envelope (the box grown on "
            "the sides and the top, never below the floor; the vehicle's speed, acceleration, tilt and thrust): "
            f"proven bounds, **{self._verdict()}**.",
            "",
            "| figure | proven bound | required |",
            "| --- | --- | --- |",
            f"| minimum separation (ellipsoid units) | {_fmt_sep(self.min_separation)} | >= 1 |",
            f"| continuity of derivatives 0..4 (relative jump) | {self.continuity_error:.2e} | "
            f"<= {CONTINUITY_TOLERANCE:g} |",
            f"| peak speed (m/s) | {self.peak_speed:.3f} | {lim['max_velocity']:g} |",
            f"| peak acceleration (m/s²) | {self.peak_acceleration:.3f} | {lim['max_acceleration']:g} |",
            f"| peak tilt (deg) | {self.peak_tilt_deg:.1f} | {_fmt_opt(lim.get('max_tilt_deg'))} |",
            f"| peak thrust (N) | {self.peak_thrust:.3f} | {_fmt_opt(lim.get('max_thrust'))} |",
            f"| envelope box margin (m) | {self.box_margin:.4f} | >= 0 |",
            "",
        ]
        if self.closest is not None:
            i, j, t = self.closest
            lines += [f"Closest commanded approach: {drone_name(i, n_drones)} and {drone_name(j, n_drones)} at "
                      f"[t = {t:.3f} s]({viewer_link(t)}).", ""]
        if self.given_up:
            lines += [
                "Where the full correction would leave the envelope or bring drones closer than the proof allows, "
                "the command keeps the largest part of it that is proven (every drone alike, so the swarm stays in "
                "sync), and the drones lag the desired motion there by about the predicted error:",
                "",
                "| segment | kind | start (s) | end (s) | correction kept | bound by | predicted tracking error (cm, "
                "estimate) |",
                "| --- | --- | --- | --- | --- | --- | --- |",
            ]
            lines += [f"| {markdown_text(g.segment)} | {g.kind} | {g.start:.2f} | {g.end:.2f} | {100 * g.kept:.0f} % | "
                      f"{', '.join(g.limits) or '—'} | {100 * g.predicted_error:.1f} |" for g in self.given_up]
            lines.append("")
        if self.violations:
            lines += [f"- **{v.kind}** ({markdown_text(v.context)}): {markdown_text(v.message)}"
                      for v in self.violations]
            lines.append("")
        return lines


def command_segment(choreo: Choreography, k: int) -> Any:
    """The command of segment ``k`` of ``choreo`` in show drone order over the segment's span (a window
    of a whole-show reference holds its own coefficients)."""
    seg = choreo.segments[k]
    if choreo.reference is not None:
        return choreo.reference.over(seg.start, seg.end)
    traj, _ = flown(in_show_order(seg.command_trajectory, seg.order), seg.start, seg.end)
    return traj


def command_segments(choreo: Choreography) -> Iterator[tuple[Any, Any]]:
    """``(segment, command trajectory in show drone order over the segment's span)`` per segment,
    made one at a time (:func:`command_segment`)."""
    for k, seg in enumerate(choreo.segments):
        yield seg, command_segment(choreo, k)


def check_command_segment(choreo: Choreography, k: int) -> TrajectoryCheck:
    """The certified check of segment ``k``'s command: within the command envelope, every pair
    separated by the show's collision ellipsoid."""
    return check_segment(command_segment(choreo, k), limits=choreo.command_limits, collision=choreo.collision)


def _closest(res: TrajectoryCheck) -> tuple[int, int, float] | None:
    if res.closest_pair is None or res.closest_time is None:
        return None
    return int(res.closest_pair[0]), int(res.closest_pair[1]), float(res.closest_time)


def _joint_states(traj: Any, t: float) -> FloatArray:
    """Derivatives 0..4 of every drone of ``traj`` at ``t``: (5, N, 3)."""
    n = int(traj.n_drones)
    times, drones = np.full(n, float(t)), np.arange(n)
    return np.stack([np.asarray(traj.sample(times, drones, k)) for k in range(5)])


def verify_command(choreo: Choreography, *, desired: TrajectoryCheck | None = None) -> CommandSafety:
    """Prove the command of ``choreo`` as fully as its desired motion, segment by segment, with the one
    certified engine (a whole-show compensated reference through its B-spline hull bounds): the
    separation of every pair (the show's collision ellipsoid, continuous time), continuity of
    derivatives 0..4 where segments meet, and the command envelope.

    With sync ``none`` the command IS the desired motion, so its separation is the desired motion's:
    ``desired`` (the desired motion's worst segment check) gives it instead of a second identical
    proof. Segments whose command was proven while the command was made
    (:func:`~swarmchoreo.choreography.model.feasible_full_sync` keeps them with the choreography) are
    not proven again."""
    lim = choreo.command_limits
    same = choreo.sync is SyncMode.NONE and desired is not None
    collision = None if same else choreo.collision
    violations: list[Violation] = []
    checks: list[TrajectoryCheck] = []
    worst_jump = 0.0
    previous: tuple[Any, Any] | None = None
    known: dict[int, TrajectoryCheck] = {} if same else choreo._cache.get("command_checks", {})
    for k, (seg, traj) in enumerate(command_segments(choreo)):
        res = known[k] if k in known else check_segment(traj, limits=lim, collision=collision)
        checks.append(res)
        violations += [dataclasses.replace(v, context=f"command, {seg.name}") for v in res.violations]
        if previous is not None:
            before, left_traj = previous
            jump, v = continuity_check(_joint_states(left_traj, before.end), _joint_states(traj, seg.start),
                                       time=seg.start, context=f"command, {before.name} -> {seg.name}")
            worst_jump = max(worst_jump, jump)
            if v is not None:
                violations.append(v)
        previous = (seg, traj)
    if same:
        assert desired is not None
        best = desired
    else:
        best = min(checks, key=lambda c: c.min_separation)
    return CommandSafety(
        sync=choreo.sync.value,
        setpoints=choreo.setpoints.value,
        peak_speed=max(c.peak_speed for c in checks),
        peak_acceleration=max(c.peak_acceleration for c in checks),
        peak_tilt_deg=max(c.peak_tilt_deg for c in checks),
        peak_thrust=max(c.peak_thrust for c in checks),
        box_margin=min(c.box_margin for c in checks),
        limits=lim.to_dict(),
        violations=tuple(violations),
        min_separation=best.min_separation,
        closest=_closest(best),
        continuity_error=worst_jump,
        given_up=_given_up(choreo),
    )


def _given_up(choreo: Choreography) -> tuple[CorrectionGivenUp, ...]:
    """The segments whose command keeps less than all of the correction (from the reference's profile)."""
    profile = getattr(choreo.reference, "correction", None)
    if profile is None or profile.full:  # sync primitives: each compensated primitive's own fraction
        return tuple(CorrectionGivenUp(seg.name, seg.kind, seg.start, seg.end, seg.kept, seg.kept_limits, math.nan)
                     for seg in choreo.segments if seg.kept < 1.0)
    limits = profile.limits or ((),) * len(choreo.segments)
    errors = profile.predicted_error or (math.nan,) * len(choreo.segments)
    return tuple(
        CorrectionGivenUp(seg.name, seg.kind, seg.start, seg.end, float(k), tuple(lim), float(err))
        for seg, k, lim, err in zip(choreo.segments, profile.kept, limits, errors, strict=True) if k < 1.0
    )


@dataclass(frozen=True)
class SafetyReport:
    """Whole-show safety figures (see the module docstring for what is certified).

    ``min_separation`` is a proven lower bound (ellipsoid units; capped at
    ``SEPARATION_REPORT_CAP``), ``closest`` the drones and time of the smallest sampled separation;
    peaks are proven upper bounds; ``box_margin`` (m) a proven lower bound of the distance to the
    flight box walls; ``continuity_error`` the largest relative jump of derivatives 0..4 at a
    segment boundary; ``violations`` every failed requirement of the desired motion with drone ids and
    times; ``command`` the proof of the command against the command envelope (:class:`CommandSafety`).
    ``safe`` holds when both are proven.
    """

    name: str
    n_drones: int
    duration: float
    safe: bool
    min_separation: float
    min_separation_sampled: float
    closest: tuple[int, int, float] | None
    peak_speed: float
    peak_acceleration: float
    peak_tilt_deg: float
    peak_thrust: float
    box_margin: float
    continuity_error: float
    limits: dict[str, Any]
    collision_radii: tuple[float, float, float]
    violations: tuple[Violation, ...]
    per_segment: tuple[SegmentSafety, ...]
    per_drone: tuple[DroneSafety, ...] = ()
    command: CommandSafety | None = None
    flown: FlownCheck | None = None
    flown_accepted: bool = False

    @property
    def proven(self) -> bool:
        """The desired motion and the command are proven (the flown runs aside)."""
        return not self.violations and (self.command is None or self.command.safe)

    @property
    def verified(self) -> bool:
        """Proven, flown, and every flown run kept separation: what an export needs to go out verified
        (a shortfall the user accepted, or a show not flown at all, is exported UNVERIFIED)."""
        return self.proven and self.flown is not None and self.flown.safe

    def with_flown(self, flown: FlownCheck, *, accepted: bool = False) -> SafetyReport:
        """This report with the flown verification ``flown``: safe only when proven and every run keeps
        separation (or, with ``accepted``, when the user explicitly accepts a flown shortfall, which
        the report records)."""
        return dataclasses.replace(self, flown=flown, flown_accepted=bool(accepted) and not flown.safe,
                                   safe=self.proven and (flown.safe or bool(accepted)))

    def verdict(self) -> str:
        """One line: SAFE or NOT SAFE and on what grounds."""
        if not self.proven:
            return "NOT SAFE"
        if self.flown is None:
            return "SAFE (proven; not flown)"
        if self.flown.safe:
            return f"SAFE (proven, and flown in {len(self.flown.runs)} runs)"
        if self.flown_accepted:
            return f"ACCEPTED BY THE USER (proven, but {self.flown.describe_worst()})"
        return f"NOT SAFE (proven, but {self.flown.describe_worst()})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (non-finite values as ``None``: :mod:`swarmchoreo.core.jsonio`).

        Drones are named as the exports name them (``cf01``..); the 0-based array indices appear
        only in fields named ``*_index``/``*_indices``."""
        n = self.n_drones
        doc = asdict(self)
        doc["closest"] = _closest_dict(self.closest, n)
        doc["violations"] = [v.to_dict() for v in self.violations]
        if self.command is not None:
            doc["command"]["violations"] = [v.to_dict() for v in self.command.violations]
            doc["command"]["safe"] = self.command.safe
            doc["command"]["closest"] = _closest_dict(self.command.closest, n)
            doc["command"]["worst_kept"] = self.command.worst_kept
        doc["flown"] = None if self.flown is None else self.flown.to_dict()
        doc["proven"] = self.proven
        doc["verdict"] = self.verdict()
        for seg, row in zip(self.per_segment, doc["per_segment"], strict=True):
            row["closest"] = _closest_dict(seg.closest, n)
        for d, row in zip(self.per_drone, doc["per_drone"], strict=True):
            row.update(drone=drone_name(d.drone, n), drone_index=d.drone,
                       closest_drone=drone_name(d.closest_drone, n), closest_drone_index=d.closest_drone)
        return _jsonable(doc)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def to_markdown(self, figures: dict[str, str] | None = None) -> str:
        """A human report; ``figures`` maps captions to image paths relative to the report."""
        verdict = self.verdict()
        lim = self.limits
        lines = [
            f"# Safety report: {markdown_text(self.name)}",
            "",
            f"**Verdict: {verdict}** — {self.n_drones} drones, {self.duration:.2f} s.",
            "",
            "All figures hold in continuous time over the whole show: separations and box margins are proven "
            "lower bounds, speeds, accelerations, tilts and thrusts proven upper bounds (samples plus Lipschitz "
            "bounds with adaptive refinement). The table is the DESIRED motion, with the COMMAND's separation "
            "beside it; the command's other figures follow in their own section.",
            "",
            "| figure | value | limit |",
            "| --- | --- | --- |",
            f"| minimum separation, desired motion (ellipsoid units) | {_fmt_sep(self.min_separation)} | >= 1 "
            f"(radii {', '.join(f'{r:g}' for r in self.collision_radii)} m) |",
            *([f"| minimum separation, command (ellipsoid units) | {_fmt_sep(self.command.min_separation)} | >= 1 |"]
              if self.command is not None else []),
            f"| peak speed (m/s) | {self.peak_speed:.3f} | {lim['max_velocity']:g} |",
            f"| peak acceleration (m/s²) | {self.peak_acceleration:.3f} | {lim['max_acceleration']:g} |",
            f"| peak tilt (deg) | {self.peak_tilt_deg:.1f} | {_fmt_opt(lim.get('max_tilt_deg'))} |",
            f"| peak thrust (N, mass {lim['mass']:g} kg) | {self.peak_thrust:.3f} | "
            f"{_fmt_opt(lim.get('max_thrust'))} |",
            f"| flight-box margin (m) | {self.box_margin:.3f} | >= 0 |",
            f"| continuity of derivatives 0..4 (relative jump) | {self.continuity_error:.2e} | "
            f"<= {CONTINUITY_TOLERANCE:g} |",
            "",
        ]
        if self.closest is not None:
            i, j, t = self.closest
            lines += [f"Closest approach: {drone_name(i, self.n_drones)} and {drone_name(j, self.n_drones)} "
                      f"at [t = {t:.3f} s]({viewer_link(t)}) (links open the plan's viewer, `swarmchoreo view`, "
                      "at that time).", ""]
        if self.violations:
            lines += ["## Violations", ""]
            lines += [f"- **{v.kind}**: {markdown_text(v.message)}" for v in self.violations]
            lines.append("")
        if self.command is not None:
            lines += self.command.markdown(self.n_drones)
        if self.flown is not None:
            lines += self.flown.markdown(self.flown_accepted)
        lines += [
            "## Per segment",
            "",
            "| segment | kind | start (s) | end (s) | min separation | peak speed | peak acc. | peak tilt | box margin "
            "| verdict |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for s in self.per_segment:
            lines.append(
                f"| {markdown_text(s.name)} | {s.kind} | {s.start:.2f} | {s.end:.2f} | {_fmt_sep(s.min_separation)} | "
                f"{s.peak_speed:.2f} | {s.peak_acceleration:.2f} | {s.peak_tilt_deg:.1f} | {s.box_margin:.3f} | "
                f"{'ok' if s.safe else '**unsafe**'} |"
            )
        if self.per_drone:
            worst = sorted(self.per_drone, key=lambda d: d.min_separation)[:20]
            lines += [
                "",
                f"## Per drone (sampled at {PER_DRONE_RATE_HZ:g} Hz; the {len(worst)} closest"
                f"{'' if len(worst) == len(self.per_drone) else f' of {len(self.per_drone)}'}; all in safety.json)",
                "",
                "| drone | min separation | with drone | at t (s) | peak speed | peak acc. | peak tilt | box margin |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |",
            ]
            lines += [
                f"| {drone_name(d.drone, self.n_drones)} | {d.min_separation:.3f} | "
                f"{drone_name(d.closest_drone, self.n_drones)} | {d.closest_time:.2f} | {d.peak_speed:.2f} "
                f"| {d.peak_acceleration:.2f} | {d.peak_tilt_deg:.1f} | {d.box_margin:.3f} |"
                for d in worst
            ]
        if figures:
            lines += ["", "## Figures", ""]
            lines += [f"![{markdown_text(caption)}]({path})" for caption, path in figures.items()]
        return "\n".join(lines) + "\n"


def _closest_dict(closest: tuple[int, int, float] | None, n_drones: int) -> dict[str, Any] | None:
    if closest is None:
        return None
    i, j, t = closest
    return {"drones": [drone_name(i, n_drones), drone_name(j, n_drones)], "drone_indices": [i, j], "time": t}


def _fmt_sep(value: float) -> str:
    return f">= {SEPARATION_REPORT_CAP:g}" if value >= SEPARATION_REPORT_CAP else f"{value:.3f}"


def _fmt_opt(value: float | None) -> str:
    return "—" if value is None else f"{value:g}"


def in_show_order(trajectory: Any, order: NDArray[np.intp]) -> Any:
    """``trajectory`` with its drones re-indexed so that drone ``n`` is its drone ``order[n]``
    (so every figure and message of the proof names show drone ids)."""
    if isinstance(trajectory, MotionPrimitive):
        return trajectory.replace(
            points=trajectory.points[order],
            center=trajectory.center[order],
            sin_amplitudes=trajectory.sin_amplitudes[:, order],
            cos_amplitudes=trajectory.cos_amplitudes[:, order],
        )
    return trajectory.reordered(order)


def _sample_times(choreo: Choreography, rate_hz: float) -> FloatArray:
    """Sample times at ``rate_hz`` over every segment's span, one period of a periodic primitive."""
    parts = []
    for seg in choreo.segments:
        end = seg.end
        if isinstance(seg.trajectory, MotionPrimitive):
            period = seg.trajectory.period
            if period is not None and period < seg.end - seg.start:
                end = seg.start + period
        parts.append(np.append(np.arange(seg.start, end, 1.0 / rate_hz), end))
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0)


def per_drone_figures(choreo: Choreography, rate_hz: float = PER_DRONE_RATE_HZ) -> tuple[DroneSafety, ...]:
    """The sampled per-drone table of :class:`DroneSafety` (nearest neighbour per sample time on
    ``E^-1``-scaled positions by :func:`~swarmchoreo.core.neighbours.nearest_neighbours`, a KD-tree
    beyond a few dozen drones, so it scales to thousands of drones). A periodic primitive
    is sampled over its first period only (every later period repeats it), so a long show of
    periodic motions costs about as much as its distinct motions."""
    n = choreo.n_drones
    t = _sample_times(choreo, rate_hz)
    inv = choreo.collision.inverse
    lo, hi = choreo.limits.lower, choreo.limits.upper
    sep = np.full(n, np.inf)
    other = np.zeros(n, dtype=np.intp)
    when = np.zeros(n)
    speed = np.zeros(n)
    acc = np.zeros(n)
    tilt = np.zeros(n)
    margin = np.full(n, np.inf)
    step = max(1, 200_000 // max(n, 1))
    for a in range(0, t.size, step):
        tt = t[a : a + step]
        p, v, w = (choreo.evaluate(tt, k) for k in range(3))
        speed = np.maximum(speed, np.linalg.norm(v, axis=-1).max(axis=0))
        acc = np.maximum(acc, np.linalg.norm(w, axis=-1).max(axis=0))
        w = w + np.array([0.0, 0.0, GRAVITY])
        tilt = np.maximum(tilt, np.degrees(np.arctan2(np.hypot(w[..., 0], w[..., 1]), w[..., 2])).max(axis=0))
        margin = np.minimum(margin, np.minimum(p - lo, hi - p).min(axis=(0, 2)))
        if n < 2:
            continue
        dist, idx = nearest_neighbours(p * inv)
        for k, tv in enumerate(tt):
            closer = dist[k] < sep
            sep[closer], other[closer], when[closer] = dist[k, closer], idx[k, closer], tv
    return tuple(
        DroneSafety(
            i,
            float(sep[i]),
            int(other[i]),
            float(when[i]),
            float(speed[i]),
            float(acc[i]),
            float(tilt[i]),
            float(margin[i]),
        )
        for i in range(n)
    )


def verify_choreography(choreo: Choreography) -> SafetyReport:
    """Prove ``choreo`` safe segment by segment and check continuity at every boundary. The desired
    motion is proven within ``choreo.limits.with_thrust_ceiling()``: where the show names no
    ``max_thrust``, the vehicle's thrust (the limits the planner and ``check`` hold), so a motion the
    vehicle cannot fly is never proven, whatever the sync mode."""
    violations: list[Violation] = []
    per: list[SegmentSafety] = []
    checks: list[TrajectoryCheck] = []
    # the thrust ceiling the planner and `check` hold (the vehicle's where the show names none)
    lim = choreo.limits.with_thrust_ceiling()
    for seg in choreo.segments:
        traj, span = flown(in_show_order(seg.trajectory, seg.order), seg.start, seg.end)
        res = check_segment(traj, limits=lim, collision=choreo.collision)
        if span is not None:
            res = dataclasses.replace(res, violations=(*res.violations, span))
        checks.append(res)
        closest = _closest(res)
        per.append(
            SegmentSafety(
                seg.name,
                seg.kind,
                seg.start,
                seg.end,
                res.min_separation,
                closest,
                res.peak_speed,
                res.peak_acceleration,
                res.peak_tilt_deg,
                res.peak_thrust,
                res.box_margin,
                res.safe,
            )
        )
        violations += [dataclasses.replace(v, context=seg.name) for v in res.violations]

    worst_jump = 0.0
    for a, b in zip(choreo.segments, choreo.segments[1:], strict=False):
        left = np.stack([a.evaluate([a.end], k)[0] for k in range(5)])
        right = np.stack([b.evaluate([b.start], k)[0] for k in range(5)])
        jump, v = continuity_check(left, right, time=b.start, context=f"{a.name} -> {b.name}")
        worst_jump = max(worst_jump, jump)
        if v is not None:
            violations.append(v)

    command = verify_command(choreo, desired=min(checks, key=lambda c: c.min_separation))
    best = min(per, key=lambda s: s.min_separation)
    sampled = min(c.min_separation_sampled for c in checks)
    return SafetyReport(
        name=choreo.name,
        n_drones=choreo.n_drones,
        duration=choreo.duration,
        safe=not violations and command.safe,
        min_separation=best.min_separation,
        min_separation_sampled=sampled,
        closest=best.closest,
        peak_speed=max(s.peak_speed for s in per),
        peak_acceleration=max(s.peak_acceleration for s in per),
        peak_tilt_deg=max(s.peak_tilt_deg for s in per),
        peak_thrust=max(s.peak_thrust for s in per),
        box_margin=min(s.box_margin for s in per),
        continuity_error=worst_jump,
        limits=lim.to_dict(),
        collision_radii=choreo.collision.radii,
        violations=tuple(violations),
        per_segment=tuple(per),
        per_drone=per_drone_figures(choreo),
        command=command,
    )


__all__ = [
    "CONTINUITY_TOLERANCE",
    "CommandSafety",
    "CorrectionGivenUp",
    "DroneSafety",
    "SafetyReport",
    "SegmentSafety",
    "verify_choreography",
    "verify_command",
]
