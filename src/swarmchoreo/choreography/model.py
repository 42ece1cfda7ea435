"""A whole planned show: primitives, the transitions between them, takeoff and landing.

``plan_show(show)`` plans every transition of a validated :class:`~swarmchoreo.show.Show` (with the
same planner and guarantees for takeoff from and landing on the ``home`` layout) and returns a
:class:`Choreography`. Transitions are independent once their primitives are fixed, so they are
planned concurrently on any :class:`concurrent.futures.Executor` (default: a local process pool).

Drone identity: drone ``n`` is point ``n`` of the first primitive for the whole show; each
transition's assignment re-labels the points of the next primitive, and the compositions are kept
per segment as an ``order`` array (``order[n]`` = index of drone ``n`` in that segment's own
trajectory). With a ``home`` layout, drone ``n`` takes off from the home slot the takeoff
assignment gives it (:attr:`Choreography.home`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.planning import TransitionPlan, plan_transition
from swarmchoreo.primitives.motion import MotionPrimitive

if TYPE_CHECKING:
    from swarmchoreo.choreography.proof import SafetyReport
    from swarmchoreo.show import Show

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

FULL_SYNC_MAX_AMPLIFICATION = 3.0
"""With ``sync: full`` the inversion stops where the drones' gain falls below 1/3: higher bands of
short transitions would otherwise be amplified up to 10x and command tilts no vehicle can fly."""


@dataclass(frozen=True)
class Segment:
    """One stretch of a planned show (absolute show time, seconds).

    ``kind`` is ``"takeoff"``, ``"primitive"``, ``"transition"`` or ``"landing"``; ``trajectory`` is
    the segment's own trajectory (a :class:`MotionPrimitive` or a transition's
    :class:`~swarmchoreo.planning.BernsteinTrajectory`) in its own drone order, and ``order[n]`` is
    the index of drone ``n`` in it. ``plan`` is the :class:`TransitionPlan` of planned segments.
    """

    name: str
    kind: str
    start: float
    end: float
    trajectory: Any
    order: IntArray
    plan: TransitionPlan | None = None

    @property
    def duration(self) -> float:
        return self.end - self.start

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """This segment's motion in show drone order: (T,) -> (T, N, 3)."""
        return np.asarray(self.trajectory.evaluate(np.atleast_1d(np.asarray(t, dtype=float)), derivative))[
            :, self.order
        ]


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

    ``evaluate(t, derivative)`` (T,) -> (T, N, 3) over the whole show, in show drone order;
    ``segments`` in time order; ``limits``/``collision`` from the show; ``home`` (N, 3) ground
    positions in drone order (or ``None``); ``success`` is true when every planned segment's plan
    verified (the independent whole-show proof is :meth:`verify`).

    ``sync`` says how the commanded reference relates to the planned motion: ``"none"`` (they are
    the same), ``"primitives"`` (the paper: the primitives were compensated before the transitions
    were planned between them, so the planned, proven motion *is* the commanded reference) or
    ``"full"`` (the planned motion is what the drones should do; ``reference`` is its band-limited
    inversion through the drones' response, a :class:`~swarmchoreo.sync.CompensatedReference`
    checked feasible). :meth:`command` gives what to stream or upload.
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        *,
        limits: Limits,
        collision: Ellipsoid,
        name: str = "show",
        home: ArrayLike | None = None,
        sync: str = "none",
        reference: Any = None,
    ) -> None:
        if not segments:
            raise PlanningError("a choreography needs at least one segment")
        self.segments: tuple[Segment, ...] = tuple(segments)
        for a, b in zip(self.segments, self.segments[1:], strict=False):
            if abs(a.end - b.start) > 1e-9:
                raise PlanningError(f"segments {a.name!r} and {b.name!r} are not contiguous")
        self.limits = limits
        self.collision = collision
        self.name = name
        self.sync = sync
        self.reference = reference
        self.home = None if home is None else np.asarray(home, dtype=float)
        self._starts = np.array([s.start for s in self.segments])
        self._report: SafetyReport | None = None

    def __repr__(self) -> str:
        return (
            f"Choreography(name={self.name!r}, drones={self.n_drones}, segments={len(self.segments)}, "
            f"start={self.start:g}, end={self.end:g})"
        )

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
        """The planned segments' plans (takeoff, transitions, landing) in time order."""
        return [s.plan for s in self.segments if s.plan is not None]

    @property
    def success(self) -> bool:
        return all(p.success for p in self.plans)

    def segment_index(self, t: ArrayLike) -> IntArray:
        """Index of the segment each time falls in (boundaries belong to the later segment, the
        show's end to the last one); times outside the show raise :class:`PlanningError`."""
        tt = np.asarray(t, dtype=float)
        if tt.size and (np.min(tt) < self.start - 1e-9 or np.max(tt) > self.end + 1e-9):
            raise PlanningError(f"times must lie in the show [{self.start:g}, {self.end:g}] s")
        idx = np.searchsorted(self._starts, tt, side="right") - 1
        return np.asarray(np.clip(idx, 0, len(self.segments) - 1), dtype=np.intp)

    def segment_at(self, t: float) -> Segment:
        return self.segments[int(self.segment_index(np.array([t]))[0])]

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """k-th time derivative of every drone's position: (T,) -> (T, N, 3); scalar -> (N, 3)."""
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        idx = self.segment_index(tt)
        out = np.empty((tt.size, self.n_drones, 3))
        for k in np.unique(idx):
            mask = idx == k
            out[mask] = self.segments[k].evaluate(tt[mask], derivative)
        return out[0] if scalar else out

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        tt = np.asarray(t, dtype=float)
        dd = np.asarray(drones, dtype=np.intp)
        idx = self.segment_index(tt)
        out = np.empty((tt.size, 3))
        for k in np.unique(idx):
            mask = idx == k
            seg = self.segments[k]
            out[mask] = seg.trajectory.sample(tt[mask], seg.order[dd[mask]], derivative)
        return out

    def command(self) -> Choreography | CommandedShow:
        """What the drones are to be commanded (for exports and simulation): the choreography itself,
        or with full compensation its ``reference`` on the same segments."""
        return self if self.reference is None else CommandedShow(self, self.reference)

    def verify(self) -> SafetyReport:
        """Prove the whole show safe (or say where it is not); see :mod:`swarmchoreo.choreography.proof`.
        Independent of the planner; the result is cached."""
        if self._report is None:
            from swarmchoreo.choreography.proof import verify_choreography

            self._report = verify_choreography(self)
        return self._report


class CommandedShow:
    """A choreography's segments and drones with another trajectory commanded over them (the fully
    compensated reference): the same interface the exporters and the simulator read."""

    def __init__(self, choreo: Choreography, reference: Any) -> None:
        self.choreography = choreo
        self.reference = reference
        self.segments = choreo.segments
        self.n_drones = choreo.n_drones
        self.start = choreo.start
        self.end = choreo.end
        self.limits = choreo.limits
        self.collision = choreo.collision
        self.name = choreo.name
        self.home = choreo.home

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        return np.asarray(self.reference.evaluate(t, derivative))

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        tt = np.asarray(t, dtype=float)
        dd = np.asarray(drones, dtype=np.intp)
        out = np.empty((tt.size, 3))
        step = max(1, 4_000_000 // (3 * self.n_drones))  # bound the (T, N, 3) block in memory
        for lo in range(0, tt.size, step):
            block = np.asarray(self.reference.evaluate(tt[lo : lo + step], derivative))
            out[lo : lo + step] = block[np.arange(block.shape[0]), dd[lo : lo + step]]
        return out


# -- planning ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One planner call: everything a worker process needs (picklable)."""

    mp1: MotionPrimitive
    mp2: MotionPrimitive
    start: float
    end: float
    limits: Limits
    collision: Ellipsoid
    seed: int
    options: tuple[tuple[str, Any], ...]


def _run_job(job: _Job) -> TransitionPlan:
    return plan_transition(
        job.mp1,
        job.mp2,
        start=job.start,
        end=job.end,
        limits=job.limits,
        collision=job.collision,
        seed=job.seed,
        **dict(job.options),
    )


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
    sync_response: Any = None,
    **planner_options: Any,
) -> Choreography:
    """Plan every transition (and takeoff/landing) of ``show`` and assemble the :class:`Choreography`.

    ``executor``: any :class:`concurrent.futures.Executor` (a Dask ``client.get_executor()`` works);
    default a local process pool sized to the cores (in-process when there is a single job).
    ``progress(done, total)`` is called as plans finish. ``planner_options`` go to
    :func:`~swarmchoreo.planning.plan_transition` (e.g. ``backend``, ``degree``). The result is
    deterministic: the same show and options give the same plans, whatever the executor.

    The show's ``sync`` mode uses ``sync_response`` (a :class:`~swarmchoreo.sync.FrequencyResponse`;
    default the built-in response of the simulated Crazyflie): ``"primitives"`` compensates every
    primitive (paper eq. 7) before the transitions are planned between the compensated references,
    ``"full"`` plans the designed motion and attaches its whole-show compensated reference.
    Compensation that makes a reference infeasible raises :class:`~swarmchoreo.CompensationError`
    naming the primitive (or time), frequency and axis.
    """
    response = None
    if show.sync_mode != "none":
        from swarmchoreo.sync import default_response

        response = sync_response if sync_response is not None else default_response()
    primitives = _references(show, response)
    timeline = show.timeline()
    home = show.home_points()
    options = tuple(sorted(planner_options.items()))

    # The sequence of motions to connect: home (static), primitives..., home (static).
    prims_iter = iter(primitives)
    jobs: list[_Job] = []
    plan_slots: list[int] = []  # timeline index of each job
    current: MotionPrimitive | None = None
    pending: int | None = None
    motions: dict[int, MotionPrimitive] = {}
    for k, seg in enumerate(timeline):
        if seg.kind == "primitive":
            mp = next(prims_iter)
            motions[k] = mp
            if pending is not None:
                if current is None:
                    raise PlanningError("a transition must follow a primitive or takeoff")
                gap = timeline[pending]
                jobs.append(_Job(current, mp, gap.start, gap.end, show.limits, show.collision, seed + pending, options))
                plan_slots.append(pending)
                pending = None
            current = mp
        elif seg.kind == "takeoff":
            if home is None:
                raise PlanningError("takeoff needs home positions")
            current = static_primitive(home, start=seg.start - 1.0, end=seg.start, name="home")
            pending = k
        elif seg.kind == "transition":
            pending = k
        elif seg.kind == "landing":
            if home is None or current is None:
                raise PlanningError("landing needs home positions and a primitive before it")
            ground = static_primitive(home, start=seg.end, end=seg.end + 1.0, name="home")
            jobs.append(_Job(current, ground, seg.start, seg.end, show.limits, show.collision, seed + k, options))
            plan_slots.append(k)
            current = ground

    plans = _run_all(jobs, executor, progress)
    by_slot = dict(zip(plan_slots, plans, strict=True))

    # Compose drone identities: sigma[n] = index of drone n in the current primitive's points.
    n = show.n_drones
    sigma = np.arange(n, dtype=np.intp)
    segments: list[Segment] = []
    home_order: FloatArray | None = None
    takeoff_plan = by_slot.get(0) if timeline[0].kind == "takeoff" else None
    if takeoff_plan is not None:
        # Drone n (point n of the first primitive) starts at the home slot assigned to point n.
        inv = _invert(takeoff_plan.assignment)
        assert home is not None
        home_order = home[inv]
        segments.append(
            Segment(
                timeline[0].name,
                "takeoff",
                timeline[0].start,
                timeline[0].end,
                takeoff_plan.trajectory,
                inv,
                takeoff_plan,
            )
        )
    elif home is not None:
        home_order = home
    for k, seg in enumerate(timeline):
        if seg.kind == "takeoff":
            continue
        if seg.kind == "primitive":
            segments.append(Segment(seg.name, "primitive", seg.start, seg.end, motions[k], sigma.copy()))
            continue
        plan = by_slot[k]
        segments.append(Segment(seg.name, seg.kind, seg.start, seg.end, plan.trajectory, sigma.copy(), plan))
        sigma = plan.assignment[sigma]
    choreo = Choreography(
        segments, limits=show.limits, collision=show.collision, name=show.name, home=home_order, sync=show.sync_mode
    )
    if show.sync_mode == "full":
        attach_full_sync(choreo, response)
    return choreo


def attach_full_sync(choreo: Choreography, response: Any) -> None:
    """Set ``choreo.reference`` to the band-limited inversion of the whole planned show through
    ``response`` (checked feasible against the show's limits; deterministic)."""
    from swarmchoreo.sync import compensate_reference

    choreo.reference = compensate_reference(
        choreo,
        response,
        t_start=choreo.start,
        t_end=choreo.end,
        limits=choreo.limits,
        pad_mode="hold",
        max_amplification=FULL_SYNC_MAX_AMPLIFICATION,
    )


def _references(show: Show, response: Any) -> list[MotionPrimitive]:
    """The primitives to connect: as designed, or compensated for the closed-loop response."""
    if show.sync_mode != "primitives":
        return show.primitives()
    from swarmchoreo.sync import compensate

    return [compensate(mp, response, limits=show.limits) for mp in show.primitives()]


def _run_all(
    jobs: list[_Job], executor: Executor | None, progress: Callable[[int, int], None] | None
) -> list[TransitionPlan]:
    total = len(jobs)
    results: list[TransitionPlan | None] = [None] * total
    own = None
    if executor is None and total > 1:
        own = ProcessPoolExecutor(max_workers=min(total, os.cpu_count() or 1))
        executor = own
    try:
        if executor is None:
            for i, job in enumerate(jobs):
                results[i] = _run_job(job)
                if progress:
                    progress(i + 1, total)
        else:
            futures = {executor.submit(_run_job, job): i for i, job in enumerate(jobs)}
            from concurrent.futures import as_completed

            for done, fut in enumerate(as_completed(futures), start=1):
                results[futures[fut]] = fut.result()
                if progress:
                    progress(done, total)
    finally:
        if own is not None:
            own.shutdown(cancel_futures=True)
    return [r for r in results if r is not None]
