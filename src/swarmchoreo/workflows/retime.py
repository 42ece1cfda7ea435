"""Durations the planner chooses: the shortest duration of a takeoff, transition or landing that is
planned and proven (and, at the end, flown) safely.

A show's ``duration: auto`` entries (``duration_beats: auto``, ``duration_bars: auto``) are settled in
time order before the show is planned as a whole: each is tried at growing durations (from
:data:`SHORTEST` s, or one beat or bar, by :data:`STEP`, on the beat grid of a tempo or a song) with
the entries before it settled and those after it at their guesses, and keeps the first one whose
segment the planner plans and the proof proves and whose show then flies safely (when the workflow
flies shows). A show refused for a planned segment is searched the
same way from that segment's own duration up, so the refusal can say what works:
``transition-2 needs at least 6.4 s (2.6 bars); it has 5.0 s``.

Each candidate plans the whole show again (every later segment moves with the entry), so the search
costs a plan and a proof per candidate: a few seconds for the shows a person writes by hand.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from swarmchoreo.choreography import Choreography
from swarmchoreo.choreography.proof import SafetyReport
from swarmchoreo.show import Show

SHORTEST = 1.0
"""Shortest duration (s) an ``auto`` entry is tried at (one beat or bar with a tempo or a song)."""

STEP = 1.25
"""Factor between consecutive candidate durations."""

LONGEST_FACTOR = 4.0
"""A refused segment is searched up to this many times its own duration (``auto``: up to 30 s)."""

AUTO_LONGEST = 30.0
"""Longest duration (s) an ``auto`` entry is tried at."""

WAY_OUT_BUDGET = 300.0
"""Seconds (wall clock) the search for a refused show's way out may take: each candidate plans the
whole show again, which for a thousand drones takes minutes; past the budget the refusal says no more."""


@dataclass(frozen=True)
class DurationChoice:
    """A duration the search found for the entry at ``path`` (segment ``segment``): ``seconds``, and
    ``in_units`` the same in the entry's ``unit`` (``"s"``, ``"beats"``, ``"bars"``); ``was`` the
    duration it had (its guess for ``auto``); ``auto`` whether the show asked for it, else the
    duration that would make a refused show plan."""

    segment: str
    path: str
    seconds: float
    unit: str
    in_units: float
    was: float
    auto: bool

    def describe(self) -> str:
        """``transition-2 needs at least 6.4 s (2.6 bars); it has 5.0 s`` (or, for auto, what was chosen)."""
        units = "" if self.unit == "s" else f" ({self.in_units:.3g} {self.unit})"
        if self.auto:
            return (f"{self.segment}: duration auto chose {self.seconds:.3g} s{units}, the shortest that plans, "
                    "proves and flies")
        return f"{self.segment} needs at least {self.seconds:.3g} s{units}; it has {self.was:.3g} s"


@dataclass(frozen=True)
class SearchEnd:
    """A search that found no duration for the entry at ``path`` (segment ``segment``): the durations
    it ``tried`` (s), in order, and whether it stopped because its wall-clock budget ran out
    (``out_of_time``) rather than at its longest candidate."""

    segment: str
    path: str
    tried: tuple[float, ...]
    out_of_time: bool

    def describe(self) -> str:
        """What was tried, and the search that goes further: ``duration: auto`` (up to
        :data:`AUTO_LONGEST` s, with no budget)."""
        tried = ", ".join(f"{t:.3g}" for t in self.tried) or "none"
        why = (f"the {WAY_OUT_BUDGET:g} s search ran out of time" if self.out_of_time
               else f"up to {LONGEST_FACTOR:g} times its duration")
        return (f"{self.segment}: no duration tried plans, proves and flies ({tried} s; {why}): give {self.path} "
                f"`duration: auto` to search up to {AUTO_LONGEST:g} s with no time limit")


Trial = Callable[[Show], tuple[Choreography, SafetyReport]]
"""Plans and proves a show: (choreography, its proof)."""


def segment_proven(report: SafetyReport, name: str) -> bool:
    """Whether the proof found nothing wrong in segment ``name`` (desired motion and command)."""
    found = [*report.violations, *(report.command.violations if report.command is not None else ())]
    return not any(v.context in (name, f"command, {name}") for v in found)


def _unit_seconds(show: Show, path: str) -> tuple[str, float]:
    seg = next(s for s in show.timeline() if s.path == path)
    if seg.unit == "bars" and seg.bar_seconds:
        return "bars", float(seg.bar_seconds)
    if seg.beat_seconds:  # with a tempo or a song every candidate is a whole number of beats
        return "beats", float(seg.beat_seconds)
    return "s", 0.0


def candidates(start: float, longest: float, grid: float) -> list[float]:
    """Durations from ``start`` to ``longest`` growing by :data:`STEP`, each rounded up to a whole
    multiple of ``grid`` (s; 0 for none), without repeats."""
    out: list[float] = []
    d = start
    while d <= longest * (1 + 1e-9):
        c = math.ceil(d / grid - 1e-9) * grid if grid > 0 else round(d, 3)
        if not out or c > out[-1] + 1e-9:
            out.append(c)
        d *= STEP
    return out


def shortest_duration(
    show: Show, path: str, trial: Trial, *, start: float, longest: float, auto: bool,
    accept: Callable[[Show, Choreography, SafetyReport], bool] | None = None, budget: float | None = None,
) -> tuple[DurationChoice, Show] | SearchEnd:
    """The shortest candidate duration (:func:`candidates`) of the entry at ``path`` whose segment
    ``trial`` plans and proves (and ``accept`` takes, e.g. after flying it), with the re-timed show;
    a :class:`SearchEnd` (what was tried) when none up to ``longest`` does, or when ``budget``
    seconds (wall clock) ran out first."""
    seg = next(s for s in show.timeline() if s.path == path)
    unit, grid = _unit_seconds(show, path)
    stop = None if budget is None else time.monotonic() + budget
    tried: list[float] = []
    for seconds in candidates(start, longest, grid):
        if stop is not None and time.monotonic() > stop:
            return SearchEnd(seg.name, path, tuple(tried), out_of_time=True)
        tried.append(seconds)
        retimed = show.with_durations({path: seconds})
        choreo, report = trial(retimed)
        got = next(s for s in retimed.timeline() if s.path == path)
        if not segment_proven(report, got.name) or (accept is not None and not accept(retimed, choreo, report)):
            continue
        length = got.end - got.start
        return DurationChoice(got.name, path, length, unit, length / grid if grid else length,
                              seg.end - seg.start, auto), retimed
    return SearchEnd(seg.name, path, tuple(tried), out_of_time=False)


def settle_auto(
    show: Show, trial: Trial, accept: Callable[[Show, Choreography, SafetyReport], bool] | None = None,
) -> tuple[Show, tuple[DurationChoice, ...]]:
    """``show`` with every ``auto`` entry at the shortest duration that plans and proves (and that
    ``accept`` takes: the workflow flies it), in time order (each with the ones before it settled); an
    entry for which none does up to :data:`AUTO_LONGEST` s keeps its guess (the plan then says what is
    wrong there)."""
    chosen: list[DurationChoice] = []
    for path in show.auto_paths():
        _, grid = _unit_seconds(show, path)
        found = shortest_duration(show, path, trial, start=grid or SHORTEST, longest=AUTO_LONGEST, auto=True,
                                  accept=accept)
        if not isinstance(found, SearchEnd):
            choice, show = found
            chosen.append(choice)
    return show, tuple(chosen)


__all__ = ["DurationChoice", "SearchEnd", "Trial", "candidates", "segment_proven", "settle_auto", "shortest_duration"]
