"""A whole planned show: primitives, the transitions between them, takeoff and landing.

``plan_show(show)`` is the one builder of a :class:`Choreography`. It plans every transition of a
validated :class:`~swarmchoreo.show.Show` (with the same planner and guarantees for takeoff from and
landing on the ``home`` layout) and, for every segment, holds

* the span it is flown over (``start``, ``end``, absolute show time in seconds);
* the DESIRED motion (what the audience should see): the designed primitives and the transitions
  planned between them, under the show's limits (``Choreography.limits``);
* the COMMAND (what the drones are told, what exports write and the simulator flies): with sync
  ``none`` the desired motion itself; with sync ``primitives`` (the paper) the compensated primitives
  and the takeoff, transitions and landing planned between them *with the desired motion's
  assignments* (drone ``n`` plays the same part in both) under the command envelope
  (:meth:`~swarmchoreo.Limits.command_envelope`); with sync ``full`` the whole-show compensated
  reference of the desired motion (one amplification constant,
  :data:`FULL_SYNC_MAX_AMPLIFICATION`), checked against the command envelope.

Transitions are independent once their primitives are fixed, so they are planned concurrently on any
:class:`concurrent.futures.Executor` (default: a local process pool); the command's transitions go on
the same executor after the desired ones (they take their assignments).

Drone identity: drone ``n`` is point ``n`` of the first primitive for the whole show; each
transition's assignment re-labels the points of the next primitive, and the compositions are kept
per segment as an ``order`` array (``order[n]`` = index of drone ``n`` in that segment's own
trajectory, the same for the desired motion and the command). With a ``home`` layout, drone ``n``
takes off from the home slot the takeoff assignment gives it (:attr:`Choreography.home`).

A :class:`Choreography` is immutable once made: attributes cannot be set, and the proof
(:meth:`Choreography.verify`) is computed once and cached out of sight.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarmchoreo.choreography.proof import SafetyReport, check_command_segment, verify_choreography
from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.types import FloatArray, IntArray, SetpointPath, SyncMode
from swarmchoreo.planning import TransitionPlan, plan_transition
from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.show import Show
from swarmchoreo.sync import (
    CorrectionProfile,
    FrequencyResponse,
    ResponseSet,
    compensate_reference,
    default_response,
)
from swarmchoreo.sync.compensate import CORRECTION_FADE, KEPT_LEVELS, feasible_compensation

TRACKING_MARGIN = 0.3
"""Transitions, takeoff and landing are planned with the collision ellipsoid grown by this fraction
(then by half of it, then not at all, whichever the planner first solves): the flown drones track
their command within a few centimetres, not exactly, and the room keeps their flown separation at 1.
Measured on the built-in show, worst of 8 runs of +-10 % drones with 10-40 ms delays: 0.86 without a
margin, 0.98 with 0.15, 1.09 with 0.3. The proof still holds the plan to the show's own ellipsoid."""

FULL_SYNC_MAX_AMPLIFICATION = 3.0
"""With ``sync: full`` the inversion stops where the drones' gain falls below 1/3: higher bands of
short transitions would otherwise be amplified up to 10x and command tilts no vehicle can fly."""


@dataclass(frozen=True)
class PlannedSegment:
    """One stretch of a planned show, flown over ``[start, end]`` (absolute show time, seconds).

    ``kind`` is ``"takeoff"``, ``"primitive"``, ``"transition"`` or ``"landing"``. The DESIRED motion:
    ``trajectory`` (a :class:`MotionPrimitive` or a transition's
    :class:`~swarmchoreo.planning.BernsteinTrajectory`) in its own drone order, ``order[n]`` the index
    of drone ``n`` in it, ``plan`` the :class:`TransitionPlan` of planned segments and ``margin`` the
    tracking margin it was planned with (the fraction its collision radii were grown by,
    :data:`TRACKING_MARGIN`). The COMMAND of
    sync ``primitives``: ``command`` (the compensated primitive, or the transition planned between
    compensated primitives with the same assignment; same ``order``) and ``command_plan``; ``None``
    when the command over this segment is the desired motion (or, with sync ``full``, a whole-show
    reference held by the :class:`Choreography`). ``kept`` is the fraction of the correction a
    compensated primitive keeps (less than 1 where all of it would leave the command envelope) and
    ``kept_limits`` the requirements that bound it.
    """

    name: str
    kind: str
    start: float
    end: float
    trajectory: Any
    order: IntArray
    plan: TransitionPlan | None = None
    command: Any = None
    command_plan: TransitionPlan | None = None
    margin: float = 0.0
    kept: float = 1.0
    kept_limits: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def command_trajectory(self) -> Any:
        """The per-segment commanded trajectory (own drone order): ``command`` or the desired one."""
        return self.trajectory if self.command is None else self.command

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """This segment's desired motion in show drone order: (T,) -> (T, N, 3)."""
        return _in_order(self.trajectory, self.order, t, derivative)

    def evaluate_command(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """This segment's per-segment command in show drone order: (T,) -> (T, N, 3)."""
        return _in_order(self.command_trajectory, self.order, t, derivative)


def _in_order(trajectory: Any, order: IntArray, t: ArrayLike, derivative: int) -> FloatArray:
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    return np.asarray(trajectory.evaluate(tt, derivative))[:, order]


def static_primitive(points: ArrayLike, *, start: float, end: float, name: str) -> MotionPrimitive:
    """Drones holding still at ``points`` (N, 3) on ``[start, end]`` (a primitive without modes)."""
    pts = np.asarray(points, dtype=float)
    n = pts.shape[0]
    return MotionPrimitive(
        pts,
        center=pts,
        sin_amplitudes=np.zeros((0, n, 3)),
        cos_amplitudes=np.zeros((0, n, 3)),
        frequencies=np.zeros(0),
        start=start,
        end=end,
        name=name,
    )


class Choreography:
    """A planned show of ``n_drones`` drones on ``[start, end]`` made of contiguous segments.

    ``evaluate(t, derivative)`` (T,) -> (T, N, 3) is the DESIRED motion over the whole show, in show
    drone order; ``segments`` (:class:`PlannedSegment`) in time order; ``limits``/``collision`` from
    the show (the desired motion is proven against them); ``command_limits`` the command envelope
    (what the command is held to); ``home`` (N, 3) ground positions in drone order (or ``None``);
    ``success`` is true when every planned segment's plan (desired and command) verified (the
    independent whole-show proof is :meth:`verify`).

    ``sync`` (:class:`~swarmchoreo.core.types.SyncMode`) says how the COMMAND relates to the desired
    motion (module docstring); ``reference`` is the whole-show compensated reference of sync
    ``full`` (``None`` otherwise). :meth:`command` gives what to stream, upload or simulate.

    Immutable: setting an attribute raises :class:`AttributeError`.
    """

    __slots__ = ("_cache", "_starts", "collision", "command_limits", "home", "limits", "name", "reference",
                 "segments", "setpoints", "sync")

    segments: tuple[PlannedSegment, ...]
    limits: Limits
    command_limits: Limits
    collision: Ellipsoid
    name: str
    sync: SyncMode
    setpoints: SetpointPath
    reference: Any
    home: FloatArray | None
    _starts: FloatArray
    _cache: dict[str, Any]

    def __init__(
        self,
        segments: Sequence[PlannedSegment],
        *,
        limits: Limits,
        collision: Ellipsoid,
        name: str = "show",
        home: ArrayLike | None = None,
        sync: SyncMode | str = SyncMode.NONE,
        reference: Any = None,
        command_limits: Limits | None = None,
        setpoints: SetpointPath | str = SetpointPath.FULL,
    ) -> None:
        if not segments:
            raise PlanningError("a choreography needs at least one segment")
        segs = tuple(segments)
        for a, b in itertools.pairwise(segs):
            if abs(a.end - b.start) > 1e-9:
                raise PlanningError(f"segments {a.name!r} and {b.name!r} are not contiguous")
        mode = SyncMode.parse(sync)
        if (reference is not None) != (mode is SyncMode.FULL):
            raise PlanningError("a whole-show reference goes with sync 'full' and only with it")
        if mode is not SyncMode.PRIMITIVES and any(s.command is not None for s in segs):
            raise PlanningError(f"per-segment commands go with sync 'primitives', not {mode.value!r}")
        hm = None if home is None else np.array(home, dtype=float)
        if hm is not None:
            hm.setflags(write=False)
        starts = np.array([s.start for s in segs])
        starts.setflags(write=False)
        init = object.__setattr__
        init(self, "segments", segs)
        init(self, "limits", limits)
        init(self, "command_limits", limits.command_envelope() if command_limits is None else command_limits)
        init(self, "collision", collision)
        init(self, "name", name)
        init(self, "sync", mode)
        init(self, "setpoints", SetpointPath.parse(setpoints))
        init(self, "reference", reference)
        init(self, "home", hm)
        init(self, "_starts", starts)
        init(self, "_cache", {})

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"a Choreography is immutable: cannot set {key!r}")

    def __delattr__(self, key: str) -> None:
        raise AttributeError(f"a Choreography is immutable: cannot delete {key!r}")

    def __repr__(self) -> str:
        return (
            f"Choreography(name={self.name!r}, drones={self.n_drones}, segments={len(self.segments)}, "
            f"start={self.start:g}, end={self.end:g}, sync={self.sync.value!r}, setpoints={self.setpoints.value!r})"
        )

    def __reduce__(self) -> Any:
        return (_rebuild, (self.segments, self.limits, self.collision, self.name, self.home, self.sync,
                           self.reference, self.command_limits, self.setpoints))

    @property
    def n_drones(self) -> int:
        return int(self.segments[0].order.shape[0])

    @property
    def start(self) -> float:
        return self.segments[0].start

    @property
    def end(self) -> float:
        return self.segments[-1].end

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def plans(self) -> list[TransitionPlan]:
        """The desired motion's planned segments' plans (takeoff, transitions, landing) in time order."""
        return [s.plan for s in self.segments if s.plan is not None]

    @property
    def command_plans(self) -> list[TransitionPlan]:
        """The command's own plans (sync ``primitives``: transitions between compensated primitives)."""
        return [s.command_plan for s in self.segments if s.command_plan is not None]

    @property
    def success(self) -> bool:
        return all(p.success for p in (*self.plans, *self.command_plans))

    def segment_index(self, t: ArrayLike) -> IntArray:
        """Index of the segment each time falls in (boundaries belong to the later segment, the
        show's end to the last one); times outside the show raise :class:`PlanningError`."""
        tt = np.asarray(t, dtype=float)
        if tt.size and (np.min(tt) < self.start - 1e-9 or np.max(tt) > self.end + 1e-9):
            raise PlanningError(f"times must lie in the show [{self.start:g}, {self.end:g}] s")
        idx = np.searchsorted(self._starts, tt, side="right") - 1
        return np.asarray(np.clip(idx, 0, len(self.segments) - 1), dtype=np.intp)

    def segment_at(self, t: float) -> PlannedSegment:
        return self.segments[int(self.segment_index(np.array([t]))[0])]

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """k-th time derivative of every drone's desired position: (T,) -> (T, N, 3); scalar -> (N, 3)."""
        return self._by_segment(t, derivative, command=False)

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Desired motion of drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        return self._sample_by_segment(t, drones, derivative, command=False)

    def _by_segment(self, t: ArrayLike, derivative: int, *, command: bool) -> FloatArray:
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        idx = self.segment_index(tt)
        out = np.empty((tt.size, self.n_drones, 3))
        for k in np.unique(idx):
            mask = idx == k
            seg = self.segments[k]
            out[mask] = seg.evaluate_command(tt[mask], derivative) if command else seg.evaluate(tt[mask], derivative)
        return out[0] if scalar else out

    def _sample_by_segment(self, t: ArrayLike, drones: ArrayLike, derivative: int, *, command: bool) -> FloatArray:
        tt = np.asarray(t, dtype=float)
        dd = np.asarray(drones, dtype=np.intp)
        idx = self.segment_index(tt)
        out = np.empty((tt.size, 3))
        for k in np.unique(idx):
            mask = idx == k
            seg = self.segments[k]
            traj = seg.command_trajectory if command else seg.trajectory
            out[mask] = traj.sample(tt[mask], seg.order[dd[mask]], derivative)
        return out

    def command(self) -> Choreography | CommandedShow:
        """What the drones are commanded (what exports write and the simulator flies): the
        choreography itself with sync ``none``, otherwise a :class:`CommandedShow` over its segments."""
        return self if self.sync is SyncMode.NONE else CommandedShow(self)

    def desired_only(self) -> Choreography:
        """This show's desired motion as a sync-``none`` choreography (commanded as it is): the
        uncompensated baseline a tracking comparison flies. Plans nothing."""
        if self.sync is SyncMode.NONE:
            return self
        segs = [replace(s, command=None, command_plan=None) for s in self.segments]
        return Choreography(segs, limits=self.limits, collision=self.collision, name=self.name, home=self.home,
                            command_limits=self.command_limits, setpoints=self.setpoints)

    def verify(self) -> SafetyReport:
        """Prove the whole show safe (or say where it is not); see :mod:`swarmchoreo.choreography.proof`.
        Independent of the planner; computed once (the cache is not observable state)."""
        report = self._cache.get("report")
        if report is None:
            report = self._cache["report"] = verify_choreography(self)
        return report


def _rebuild(segments: tuple[PlannedSegment, ...], limits: Limits, collision: Ellipsoid, name: str,
             home: FloatArray | None, sync: SyncMode, reference: Any, command_limits: Limits,
             setpoints: SetpointPath) -> Choreography:
    return Choreography(segments, limits=limits, collision=collision, name=name, home=home, sync=sync,
                        reference=reference, command_limits=command_limits, setpoints=setpoints)


class CommandedShow:
    """The COMMAND of a synchronized :class:`Choreography` on its segments and drones: the interface
    the exporters and the simulator read (``segments``, ``n_drones``, ``start``, ``end``, ``name``,
    ``home``, ``evaluate``, ``sample``). ``limits`` is the command envelope the command is held to;
    ``choreography`` the show it commands (whose ``evaluate`` is the desired motion)."""

    def __init__(self, choreo: Choreography) -> None:
        self.choreography = choreo
        self.sync = choreo.sync
        self.setpoints = choreo.setpoints
        self.reference = choreo.reference
        self.segments = choreo.segments
        self.n_drones = choreo.n_drones
        self.start = choreo.start
        self.end = choreo.end
        self.limits = choreo.command_limits
        self.collision = choreo.collision
        self.name = choreo.name
        self.home = choreo.home

    def __repr__(self) -> str:
        return f"CommandedShow({self.choreography!r})"

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """k-th time derivative of every drone's commanded position: (T,) -> (T, N, 3); scalar -> (N, 3)."""
        if self.reference is None:
            return self.choreography._by_segment(t, derivative, command=True)
        return np.asarray(self.reference.evaluate(t, derivative))

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Commanded drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        if self.reference is None:
            return self.choreography._sample_by_segment(t, drones, derivative, command=True)
        return np.asarray(self.reference.sample(t, drones, derivative))


# -- planning ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One planner call: everything a worker process needs (picklable). ``assignment`` ``None``:
    the planner chooses it."""

    mp1: MotionPrimitive
    mp2: MotionPrimitive
    start: float
    end: float
    limits: Limits
    collision: Ellipsoid
    seed: int
    options: tuple[tuple[str, Any], ...]
    assignment: IntArray | None = None
    margins: tuple[float, ...] = (0.0,)


def _run_job(job: _Job) -> tuple[TransitionPlan, float]:
    """The plan of the first margin (collision radii grown by it) that succeeds, and that margin; the
    last margin's plan when none does."""
    options = dict(job.options)
    if job.assignment is not None:
        options["assignment"] = job.assignment
    radii = np.asarray(job.collision.radii)
    for margin in job.margins:
        plan = plan_transition(
            job.mp1,
            job.mp2,
            start=job.start,
            end=job.end,
            limits=job.limits,
            collision=Ellipsoid(radii * (1.0 + margin)),
            seed=job.seed,
            **options,
        )
        if plan.success:
            break
    return plan, margin


def _invert(perm: IntArray) -> IntArray:
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size, dtype=perm.dtype)
    return inv


def plan_show(
    show: Show,
    *,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
    seed: int = 0,
    sync_response: FrequencyResponse | ResponseSet | None = None,
    command_limits: Limits | None = None,
    setpoints: SetpointPath | str = SetpointPath.FULL,
    tracking_margin: float = TRACKING_MARGIN,
    segment_margins: Mapping[str, float] | None = None,
    **planner_options: Any,
) -> Choreography:
    """Plan every transition (and takeoff/landing) of ``show`` and assemble the :class:`Choreography`:
    the desired motion and the command of every segment (module docstring).

    ``executor``: any :class:`concurrent.futures.Executor` (a Dask ``client.get_executor()`` works);
    default a local process pool sized to the cores (in-process when there is a single job).
    ``progress(done, total)`` is called as plans finish (desired and command plans together).
    ``planner_options`` go to :func:`~swarmchoreo.planning.plan_transition` (e.g. ``backend``,
    ``degree``). Every planned segment is planned with the collision radii grown by
    ``tracking_margin`` (or half of it, or none; :data:`TRACKING_MARGIN`); ``segment_margins`` gives
    named segments a larger margin of their own (tried first, then the default ones: a re-plan for the
    flight, :func:`~swarmchoreo.workflows.plan.plan_and_prove`). The result is deterministic:
    the same show and options give the same plans, whatever
    the executor.

    The show's ``sync`` mode (:class:`~swarmchoreo.core.types.SyncMode`) compensates for the closed
    loop of the setpoint path ``setpoints`` (:class:`~swarmchoreo.core.types.SetpointPath`; default
    ``full``, what uploaded trajectories and full-state streams fly) with ``sync_response`` (a
    :class:`~swarmchoreo.sync.FrequencyResponse`, or a :class:`~swarmchoreo.sync.ResponseSet` whose
    drones are each compensated through their own, point by point for ``primitives`` (the point a
    drone flies in each primitive follows from the desired plans' assignments); default the
    built-in response of the simulated
    Crazyflie for that path) and holds the command to ``command_limits`` (default
    ``show.limits.command_envelope()``). The desired motion is the same whatever the mode.
    Where the full correction would take the command outside the envelope, the command keeps the
    largest part of it that is proven (:func:`feasible_full_sync`; with sync ``primitives`` per
    primitive, :func:`~swarmchoreo.sync.compensate.feasible_compensation`), never refused for it. A
    command transition (sync ``primitives``) that cannot be planned within the envelope while its
    desired transition can lowers the fraction its neighbours keep (reported as bound by
    ``command transition``) until it can: with both at 0 it is the desired transition.
    """
    mode = SyncMode.parse(show.sync_mode)
    path = SetpointPath.parse(setpoints)
    margin = float(tracking_margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise PlanningError(f"tracking_margin must be >= 0, got {tracking_margin!r}")
    margins = (margin, margin / 2, 0.0) if margin > 0 else (0.0,)
    grown = dict(segment_margins or {})
    if not all(math.isfinite(float(m)) and float(m) >= 0 for m in grown.values()):
        raise PlanningError(f"segment_margins must be >= 0, got {grown!r}")

    def margins_of(name: str) -> tuple[float, ...]:
        own = float(grown.get(name, 0.0))
        return (own, *margins) if own > margin else margins
    envelope = show.limits.command_envelope() if command_limits is None else command_limits
    # the planner holds every limit the proof checks, the thrust ceiling included (the vehicle's when
    # the show names none: near the floor the command is the desired motion)
    planner_limits = show.limits.with_thrust_ceiling()
    response = None
    if mode is not SyncMode.NONE:
        response = sync_response if sync_response is not None else default_response(setpoints=path)
    designed = show.primitives()
    timeline = show.timeline()
    home = show.home_points()
    options = tuple(sorted(planner_options.items()))
    compensated: list[MotionPrimitive] | None = None
    kept_of: list[_Kept] = []  # per primitive (sync primitives): fraction kept, what bound it
    responses = None if response is None else ResponseSet.of(response)
    shared = mode is SyncMode.PRIMITIVES and responses is not None and not responses.drones
    caps: dict[int, float] = {}  # primitive index: the largest fraction of its correction it may keep

    def compensate_all(plans: dict[int, TransitionPlan]) -> tuple[list[MotionPrimitive], list[_Kept]]:
        assert responses is not None
        if shared:  # one response for all: as much as the envelope lets each primitive keep
            made = [feasible_compensation(mp, responses.fleet, limits=envelope, **_capped(caps, i))
                    for i, mp in enumerate(designed)]
            return [c for c, _, _ in made], [(k, why) for _, k, why in made]
        return _compensate_per_drone(designed, timeline, motions, plans, responses, show.n_drones, envelope, caps)

    # The sequence of motions to connect: home (static), primitives..., home (static).
    prims_iter = iter(range(len(designed)))
    jobs: list[_Job] = []
    # the command's (mp1, mp2) per job: a static primitive, or the index of a compensated primitive
    command_ends: list[tuple[MotionPrimitive | int, MotionPrimitive | int]] = []
    plan_slots: list[int] = []  # timeline index of each job
    current: int | None = None  # index of the last primitive, -1 for a static home
    static: MotionPrimitive | None = None
    pending: int | None = None
    motions: dict[int, int] = {}

    def ends(index: int | None, fallback: MotionPrimitive | None) -> tuple[MotionPrimitive, MotionPrimitive | int]:
        if index is None or index < 0:
            assert fallback is not None
            return fallback, fallback
        return designed[index], index

    for k, seg in enumerate(timeline):
        if seg.kind == "primitive":
            i = next(prims_iter)
            motions[k] = i
            if pending is not None:
                if current is None:
                    raise PlanningError("a transition must follow a primitive or takeoff")
                gap = timeline[pending]
                (d1, c1), (d2, c2) = ends(current, static), ends(i, None)
                jobs.append(_Job(d1, d2, gap.start, gap.end, planner_limits, show.collision, seed + pending,
                                 options, margins=margins_of(gap.name)))
                command_ends.append((c1, c2))
                plan_slots.append(pending)
                pending = None
            current = i
        elif seg.kind == "takeoff":
            if home is None:
                raise PlanningError("takeoff needs home positions")
            static = static_primitive(home, start=seg.start - 1.0, end=seg.start, name="home")
            current = -1
            pending = k
        elif seg.kind == "transition":
            pending = k
        elif seg.kind == "landing":
            if home is None or current is None:
                raise PlanningError("landing needs home positions and a primitive before it")
            ground = static_primitive(home, start=seg.end, end=seg.end + 1.0, name="home")
            d1, c1 = ends(current, static)
            jobs.append(_Job(d1, ground, seg.start, seg.end, planner_limits, show.collision, seed + k, options,
                             margins=margins_of(seg.name)))
            command_ends.append((c1, ground))
            plan_slots.append(k)
            current, static = -1, ground

    n_command = len(jobs) if mode is SyncMode.PRIMITIVES else 0
    total = len(jobs) + n_command
    own = None
    if executor is None and total > 1:
        own = ProcessPoolExecutor(max_workers=min(len(jobs), os.cpu_count() or 1))
        executor = own
    try:
        planned = _run_all(jobs, executor, progress, offset=0, total=total)
        plans = [p for p, _ in planned]
        command_plans: list[TransitionPlan] = []
        if n_command:
            by_slot = dict(zip(plan_slots, plans, strict=True))
            compensated, kept_of = compensate_all(by_slot)
            redo = list(range(len(jobs)))
            command_plans = list(plans)
            # A command transition that cannot be planned within the envelope while its desired one is:
            # its compensated neighbours keep the next smaller fraction of their correction, and the
            # command transitions they touch are planned again. With both ends at 0 the command
            # transition is the desired one, so this ends within len(KEPT_LEVELS) rounds.
            while redo:
                ends_of = [tuple(c if not isinstance(c, int) else (compensated[c], kept_of[c][0]) for c in pair)
                           for pair in command_ends]
                ask = [j for j in redo if any(isinstance(c, tuple) and c[1] > 0 for c in ends_of[j])]
                for j in redo:
                    command_plans[j] = plans[j]  # both ends uncorrected: the command is the desired motion
                # The command between compensated primitives keeps the desired motion's assignments.
                cjobs = [replace(jobs[j], mp1=_motion(ends_of[j][0]), mp2=_motion(ends_of[j][1]), limits=envelope,
                                 assignment=plans[j].assignment, margins=(planned[j][1],)) for j in ask]
                for j, (cp, _) in zip(ask, _run_all(cjobs, executor, progress, offset=len(jobs), total=total),
                                      strict=True):
                    command_plans[j] = cp
                failed = [j for j in ask if not command_plans[j].success and plans[j].success]
                lowered = {c for j in failed for c in command_ends[j] if isinstance(c, int) and kept_of[c][0] > 0}
                for c in lowered:
                    caps[c] = next(v for v in KEPT_LEVELS if v < kept_of[c][0])
                if lowered:
                    compensated, kept_of = compensate_all(by_slot)
                redo = [j for j, ends_j in enumerate(command_ends) if any(c in lowered for c in ends_j)]
    finally:
        if own is not None:
            own.shutdown(cancel_futures=True)
    by_slot = dict(zip(plan_slots, plans, strict=True))
    margin_by_slot = {slot: used for slot, (_, used) in zip(plan_slots, planned, strict=True)}
    command_by_slot = dict(zip(plan_slots, command_plans, strict=False))

    # Compose drone identities: sigma[n] = index of drone n in the current primitive's points.
    n = show.n_drones
    sigma = np.arange(n, dtype=np.intp)
    segments: list[PlannedSegment] = []
    home_order: FloatArray | None = None
    takeoff_plan = by_slot.get(0) if timeline[0].kind == "takeoff" else None

    def command_of(slot: int) -> dict[str, Any]:
        cp = command_by_slot.get(slot)
        return {} if cp is None else {"command": cp.trajectory, "command_plan": cp}

    if takeoff_plan is not None:
        # Drone n (point n of the first primitive) starts at the home slot assigned to point n.
        inv = _invert(takeoff_plan.assignment)
        assert home is not None
        home_order = home[inv]
        tk = timeline[0]
        segments.append(
            PlannedSegment(tk.name, "takeoff", tk.start, tk.end, takeoff_plan.trajectory, inv, takeoff_plan,
                           margin=margin_by_slot[0], **command_of(0))
        )
    elif home is not None:
        home_order = home
    for k, seg in enumerate(timeline):
        if seg.kind == "takeoff":
            continue
        if seg.kind == "primitive":
            i = motions[k]
            command = compensated[i] if compensated is not None and mode is SyncMode.PRIMITIVES else None
            kept, why = (1.0, ()) if command is None or not kept_of else kept_of[i]
            segments.append(
                PlannedSegment(seg.name, "primitive", seg.start, seg.end, designed[i], sigma.copy(), command=command,
                               kept=kept, kept_limits=why)
            )
            continue
        plan = by_slot[k]
        segments.append(
            PlannedSegment(seg.name, seg.kind, seg.start, seg.end, plan.trajectory, sigma.copy(), plan,
                           margin=margin_by_slot[k], **command_of(k))
        )
        sigma = plan.assignment[sigma]
    desired = Choreography(
        segments, limits=show.limits, collision=show.collision, name=show.name, home=home_order,
        sync=mode if mode is not SyncMode.FULL else SyncMode.NONE, command_limits=envelope, setpoints=path,
    )
    if mode is SyncMode.FULL:
        assert response is not None
        return feasible_full_sync(desired, response)
    return desired


_Kept = tuple[float, tuple[str, ...]]  # a primitive's fraction of its correction kept, and what bound it


def _motion(end: MotionPrimitive | tuple[MotionPrimitive, float]) -> MotionPrimitive:
    return end[0] if isinstance(end, tuple) else end


def _capped(caps: Mapping[int, float], i: int) -> dict[str, Any]:
    """:func:`~swarmchoreo.sync.compensate.feasible_compensation`'s cap for primitive ``i``: lowered
    because a command transition next to it could not be planned within the envelope."""
    return {"at_most": caps[i], "bound_by": ("command transition",)} if i in caps else {}


def _compensate_per_drone(
    designed: list[MotionPrimitive], timeline: Sequence[Any], motions: dict[int, int], plans: dict[int, TransitionPlan],
    responses: ResponseSet, n_drones: int, envelope: Limits, caps: Mapping[int, float],
) -> tuple[list[MotionPrimitive], list[tuple[float, tuple[str, ...]]]]:
    """Each primitive compensated point by point through the response of the drone that flies the
    point (drone ``n`` is point ``n`` of the first primitive; each transition's assignment relabels),
    as much as the envelope lets it keep (:func:`~swarmchoreo.sync.compensate.feasible_compensation`),
    and at most its fraction in ``caps``."""
    own = responses.in_drone_order(n_drones)
    sigma = np.arange(n_drones, dtype=np.intp)  # sigma[n]: the point drone n flies
    out: dict[int, tuple[MotionPrimitive, float, tuple[str, ...]]] = {}
    for k, seg in enumerate(timeline):
        if seg.kind == "primitive":
            i = motions[k]
            flies = np.argsort(sigma)  # flies[p]: the drone at point p
            out[i] = feasible_compensation(designed[i], [own[d] for d in flies], limits=envelope, **_capped(caps, i))
        elif seg.kind != "takeoff" and k in plans:
            sigma = plans[k].assignment[sigma]
    done = [out[i] for i in range(len(designed))]
    return [c for c, _, _ in done], [(kept, why) for _, kept, why in done]


def with_full_sync(
    choreo: Choreography, response: FrequencyResponse | ResponseSet, *, correction: CorrectionProfile | None = None,
) -> Choreography:
    """``choreo``'s desired motion with sync ``full``: the command is the band-limited inversion of
    the whole desired show through ``response`` (a response, or a :class:`~swarmchoreo.sync.ResponseSet`:
    each drone through its own; :data:`FULL_SYNC_MAX_AMPLIFICATION`, hold padding),
    faded out near the floor (:data:`~swarmchoreo.sync.compensate.FLOOR_FADE`), for the closed loop of
    ``choreo.setpoints``, keeping on each segment the fraction of the correction that ``correction``
    (a :class:`~swarmchoreo.sync.CorrectionProfile` over the segments; default all) gives;
    deterministic. Plans nothing; returns a new choreography. The command is proven within
    ``choreo.command_limits`` by :meth:`Choreography.verify` (the certified engine on the reference's
    B-spline), not here: :func:`feasible_full_sync` chooses the profile."""
    desired = choreo.desired_only()
    reference = compensate_reference(
        desired,
        response,
        t_start=desired.start,
        t_end=desired.end,
        pad_mode="hold",
        max_amplification=FULL_SYNC_MAX_AMPLIFICATION,
        floor=desired.limits.box_min[2],
        profile=correction,
    )
    return Choreography(desired.segments, limits=desired.limits, collision=desired.collision, name=desired.name,
                        home=desired.home, sync=SyncMode.FULL, reference=reference,
                        command_limits=desired.command_limits, setpoints=desired.setpoints)


def feasible_full_sync(choreo: Choreography, response: FrequencyResponse | ResponseSet) -> Choreography:
    """:func:`with_full_sync`, keeping on every segment the largest part of the correction whose command
    the certified engine proves (the command envelope, the separation of every pair): a command
    feasible by construction, never refused for its compensation.

    Every segment's command is proven (:func:`~swarmchoreo.choreography.proof.check_command_segment`);
    each segment it refutes or cannot prove keeps the next smaller fraction of :data:`KEPT_LEVELS`, and
    the segments whose command that changes (within :data:`~swarmchoreo.sync.compensate.CORRECTION_FADE`
    and a second of spline reach) are proven again, until all are. At 0 a segment is commanded its
    desired motion (proven within the show's limits, inside the envelope). The result's reference
    records the profile (kept fraction, the limits that bound it, the predicted tracking error), and
    its proof of the command is kept, so :meth:`Choreography.verify` does not prove it twice."""
    segs = choreo.segments
    kept = [1.0] * len(segs)
    bound: list[set[str]] = [set() for _ in segs]
    current = with_full_sync(choreo, response)
    full_reference = current.reference
    checks: dict[int, Any] = {}
    todo = set(range(len(segs)))
    reach = CORRECTION_FADE + 1.0
    while True:  # each round lowers some segment's fraction one level: at most len(KEPT_LEVELS) per segment
        for k in sorted(todo):
            checks[k] = check_command_segment(current, k)
        bad = [k for k in range(len(segs)) if not checks[k].safe and kept[k] > 0.0]
        if not bad:
            break
        for k in bad:
            kept[k] = next(v for v in KEPT_LEVELS if v < kept[k])
            bound[k] |= {v.kind.value for v in checks[k].violations}
        starts = tuple(s.start for s in segs)
        ends = tuple(s.end for s in segs)
        profile = CorrectionProfile(starts, ends, tuple(kept), tuple(tuple(sorted(b)) for b in bound),
                                    _predicted_errors(choreo, full_reference, kept))
        current = with_full_sync(choreo, response, correction=profile)
        todo = {j for j, s in enumerate(segs)
                if any(s.start < segs[k].end + reach and s.end > segs[k].start - reach for k in bad)}
    current._cache["command_checks"] = checks
    return current


def _predicted_errors(choreo: Choreography, reference: Any, kept: Sequence[float], rate_hz: float = 20.0) -> tuple[
        float, ...]:
    """Per segment, ``(1 - kept)`` times the largest full correction (m) on it, sampled at ``rate_hz``."""
    out = []
    for seg, k in zip(choreo.segments, kept, strict=True):
        if k >= 1.0:
            out.append(0.0)
            continue
        t = np.append(np.arange(seg.start, seg.end, 1.0 / rate_hz), seg.end)
        worst = 0.0
        for lo in range(0, t.size, 256):
            tt = t[lo:lo + 256]
            diff = np.asarray(reference.evaluate(tt)) - choreo.evaluate(tt)
            worst = max(worst, float(np.linalg.norm(diff, axis=-1).max()))
        out.append((1.0 - k) * worst)
    return tuple(out)


def _run_all(
    jobs: list[_Job],
    executor: Executor | None,
    progress: Callable[[int, int], None] | None,
    *,
    offset: int,
    total: int,
) -> list[tuple[TransitionPlan, float]]:
    results: list[tuple[TransitionPlan, float] | None] = [None] * len(jobs)
    if executor is None:
        for i, job in enumerate(jobs):
            results[i] = _run_job(job)
            if progress:
                progress(offset + i + 1, total)
    else:
        futures = {executor.submit(_run_job, job): i for i, job in enumerate(jobs)}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress:
                progress(offset + done, total)
    return [r for r in results if r is not None]
