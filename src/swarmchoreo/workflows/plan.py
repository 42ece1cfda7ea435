"""The plan-and-prove workflow: a show file in, a planned, proven choreography (and plan directory) out."""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from swarmchoreo.choreography import Choreography, plan_show
from swarmchoreo.choreography.model import TRACKING_MARGIN
from swarmchoreo.choreography.proof import SafetyReport
from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.files import MANIFEST
from swarmchoreo.core.types import SetpointPath, SyncMode
from swarmchoreo.io.planfile import write_plan
from swarmchoreo.report.figures import write_figures
from swarmchoreo.show import Show, load_show
from swarmchoreo.sim.flight import DEFAULT_RUNS, fly_verification
from swarmchoreo.sync import FrequencyResponse, ResponseSet, default_response
from swarmchoreo.workflows.progress import Progress, Stage, claim_output, emit
from swarmchoreo.workflows.retime import (
    LONGEST_FACTOR,
    STEP,
    WAY_OUT_BUDGET,
    DurationChoice,
    SearchEnd,
    Trial,
    segment_proven,
    settle_auto,
    shortest_duration,
)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned show: the ``show`` planned, its ``choreography`` (desired motion and command), the
    proof ``report``, the frequency ``response`` the command was compensated with (``None`` for sync
    none) and ``out``, the plan directory written (or ``None``)."""

    show: Show
    choreography: Choreography
    report: SafetyReport
    response: FrequencyResponse | ResponseSet | None
    out: Path | None
    replans: tuple[Replan, ...] = ()
    durations: tuple[DurationChoice, ...] = ()
    way_out: DurationChoice | SearchEnd | None = None

    @property
    def safe(self) -> bool:
        return bool(self.report.safe)


REPLAN_ROUNDS = 2
"""Most rounds in which :func:`plan_and_prove` plans again, for the flight, the planned segments whose
flown runs came closer than 1."""

REPLAN_EXTRA = 0.05
"""Fraction added on top of what a re-planned segment's radii lacked in flight."""


@dataclass(frozen=True)
class Replan:
    """A planned segment (takeoff, transition, landing) planned again because a flown run brought two
    drones closer than 1 in it (``flown_separation``, measured): its collision radii grown by
    ``margin`` (a fraction) for the planner, what the pair lacked plus :data:`REPLAN_EXTRA`."""

    segment: str
    margin: float
    flown_separation: float


def _way_out(show: Show, choreo: Choreography, report: SafetyReport, trial: Trial,
             flies: Callable[[Show, Choreography, SafetyReport], bool]) -> DurationChoice | SearchEnd | None:
    """The shortest duration with which the first failing takeoff, transition or landing (its proof,
    or a flown run closest in it) plans, proves and flies, searched from its own duration up to
    :data:`~swarmchoreo.workflows.retime.LONGEST_FACTOR` times it within
    :data:`~swarmchoreo.workflows.retime.WAY_OUT_BUDGET` s; what that search tried
    (:class:`~swarmchoreo.workflows.retime.SearchEnd`) when no duration in that range (or budget)
    works; ``None`` when the show fails elsewhere (a primitive: its own design)."""
    flown_in = set() if report.flown is None else {r.segment for r in report.flown.runs if r.min_separation < 1.0}
    paths = {s.name: s.path for s in show.timeline()}
    for seg in choreo.segments:
        if seg.plan is None or seg.name not in paths:
            continue
        if segment_proven(report, seg.name) and seg.plan.success and seg.name not in flown_in:
            continue
        found = shortest_duration(show, paths[seg.name], trial, start=seg.duration * STEP,
                                  longest=seg.duration * LONGEST_FACTOR, auto=False, accept=flies,
                                  budget=WAY_OUT_BUDGET)
        return found if isinstance(found, SearchEnd) else found[0]
    return None


def _flown_in(report: SafetyReport, segment: str) -> float:
    runs = [] if report.flown is None else [r.min_separation for r in report.flown.runs if r.segment == segment]
    return min(runs, default=float("nan"))


def _flight_margins(choreo: Choreography, report: SafetyReport) -> dict[str, float]:
    """The planned segments whose flown runs came closer than 1, with the tracking margin that gives
    their radii what the closest pair lacked (the flown separation scales with the radii the planner
    kept). A primitive's own spacing stays the designer's: it is not re-planned."""
    if not report.proven or report.flown is None or report.flown.safe:
        return {}
    planned = {s.name: s for s in choreo.segments if s.plan is not None}
    out: dict[str, float] = {}
    for run in report.flown.runs:
        seg = planned.get(run.segment)
        if seg is None or run.min_separation >= 1.0:
            continue
        need = (1.0 + seg.margin) / max(run.min_separation, 1e-3) * (1.0 + REPLAN_EXTRA) - 1.0
        out[seg.name] = max(out.get(seg.name, 0.0), need)
    return out


def builtin_show_path() -> Traversable:
    """The built-in show (the paper's one-minute 25-drone performance) in the package data."""
    return resources.files("swarmchoreo") / "data" / "paper_performance.yaml"


def load_response(
    path: str | Path | None, setpoints: SetpointPath | str = SetpointPath.FULL
) -> FrequencyResponse | ResponseSet:
    """The frequency response in the CSV ``path`` (a per-drone :class:`~swarmchoreo.sync.ResponseSet`
    when it has per-drone rows), or the built-in one of the simulated Crazyflie for the setpoint path
    ``setpoints``."""
    if path is None:
        return default_response(setpoints=setpoints)
    responses = ResponseSet.from_csv(path)
    return responses if responses.drones else responses.fleet


MAX_WORKERS = 4 * (os.cpu_count() or 1)
"""Most local worker processes a workflow starts (``workers``, ``local:K``): four per core. More only
thrash the machine (each one plans in its own process)."""

_ADDRESS = re.compile(r"^(?:(?P<scheme>[a-z][a-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>\d+)$")
_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def check_workers(workers: int) -> int:
    """``workers`` when it is an integer from 1 to :data:`MAX_WORKERS`, else
    :class:`~swarmchoreo.core.errors.PlanningError` naming the range."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise PlanningError(f"--workers {workers!r}: use 1 to {MAX_WORKERS} local worker processes "
                            f"(four per core of this machine)")
    return workers


def _local_workers(scheduler: str) -> int | None:
    """K of ``local:K`` (a Dask LocalCluster of K worker processes; ``local`` alone: 2), None for a
    cluster address (``host:port`` with an optional ``tcp://``, ``tls://``, ... scheme, a port from 1 to
    65535); :class:`~swarmchoreo.core.errors.PlanningError` for anything else."""
    if scheduler == "local" or scheduler.startswith("local:"):
        _, _, count = scheduler.partition(":")
        try:
            workers = int(count) if count else 2
        except ValueError:
            workers = 0
        if not 1 <= workers <= MAX_WORKERS:
            raise PlanningError(f"--scheduler {scheduler!r}: use local:K with K from 1 to {MAX_WORKERS} worker(s), "
                                "or a cluster address such as tcp://host:8786")
        return workers
    m = _ADDRESS.match(scheduler)
    if m is None or (m.group("scheme") or "tcp") not in _SCHEMES or not 1 <= int(m.group("port")) <= 65535:
        raise PlanningError(f"--scheduler {scheduler!r}: not a Dask scheduler address; use HOST:PORT or "
                            f"SCHEME://HOST:PORT ({', '.join(_SCHEMES)}; port 1-65535), e.g. tcp://127.0.0.1:8786, "
                            f"or local:K")
    return None


@contextmanager
def planning_executor(*, scheduler: str | None = None, workers: int | None = None) -> Iterator[Executor | None]:
    """The executor to plan (and fly the flown runs) on, closed on exit: a Dask cluster at
    ``scheduler`` (an address such as ``tcp://host:8786``, or ``local:K`` for a Dask
    ``LocalCluster`` of K single-threaded worker processes started here; needs the ``cluster``
    extra), a pool of ``workers`` local processes, or ``None`` (plan_show's own pool).
    Raises :class:`~swarmchoreo.core.errors.PlanningError` for a malformed address or ``local:K``, a
    scheduler that cannot be reached, or ``workers`` outside 1..:data:`MAX_WORKERS`."""
    if workers is not None:
        check_workers(workers)
    if scheduler:
        local = _local_workers(scheduler)
        try:
            from dask.distributed import Client, LocalCluster  # optional dependency: imported where used
        except ImportError:
            raise PlanningError("--scheduler needs dask.distributed: pip install 'swarmchoreo[cluster]'") from None
        cluster = None
        try:
            if local is not None:
                cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
                client = Client(cluster)
            else:
                client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            if cluster is not None:
                cluster.close()
            raise PlanningError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler: {exc}") from None
        try:
            yield client.get_executor()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif workers is not None:
        pool = ProcessPoolExecutor(max_workers=check_workers(workers))
        try:
            yield pool
        finally:
            pool.shutdown()
    else:
        yield None


def prove_and_fly(
    choreo: Choreography, *, flown: int = DEFAULT_RUNS, accept_flown: bool = False, seed: int = 0,
    progress: Progress | None = None, fly_on: Executor | None = None,
) -> SafetyReport:
    """Prove ``choreo`` (:meth:`~swarmchoreo.Choreography.verify`) and, when proven, fly it ``flown``
    times in closed-loop simulation (:func:`~swarmchoreo.sim.flight.fly_verification`, seeded by
    ``seed``; 0 skips it): the report with its flown runs (``accept_flown`` recorded). The flights
    fly beside the proof: on ``fly_on`` (a cluster) when given, else in one local process; they
    count only once the show is proven, and their figures do not depend on where they fly."""
    pool: Executor | None = None
    if flown:
        # on a cluster a local thread waits for the cluster's flights; else one local process flies
        pool = ThreadPoolExecutor(max_workers=1) if fly_on is not None else ProcessPoolExecutor(max_workers=1)
    try:
        flight = None
        if pool is not None:
            flight = pool.submit(fly_verification, choreo, runs=int(flown), seed=seed, executor=fly_on)
        emit(progress, Stage.PROVE, 0, None)
        report = choreo.verify()
        if flight is not None and report.proven:
            emit(progress, Stage.FLY, 0, None, f"{flown} run(s)")
            report = report.with_flown(flight.result(), accepted=accept_flown)
    finally:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
    return report


def plan_and_prove(
    show: str | Path | Show,
    *,
    out: str | Path | None = None,
    overwrite: bool = False,
    sync: SyncMode | str | None = None,
    response: FrequencyResponse | ResponseSet | str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: Progress | None = None,
    extra: Callable[[Path, PlanResult], None] | None = None,
    flown: int = DEFAULT_RUNS,
    accept_flown: bool = False,
    setpoints: SetpointPath | str = SetpointPath.FULL,
    seed: int = 0,
    tracking_margin: float = TRACKING_MARGIN,
) -> PlanResult:
    """Plan ``show`` (a show file or a loaded :class:`~swarmchoreo.show.Show`) with
    :func:`~swarmchoreo.plan_show`, prove it (:meth:`~swarmchoreo.Choreography.verify`) and, with
    ``out``, write the plan directory (:func:`~swarmchoreo.io.planfile.write_plan`, with figures and
    a copy of the show file).

    ``sync`` overrides the show's sync mode; ``response`` is the frequency response (a
    :class:`~swarmchoreo.sync.FrequencyResponse` or a CSV path; default the built-in one) used
    when the mode is not ``none``. The planner runs on ``executor`` if given (the caller owns it),
    else on a Dask cluster at ``scheduler`` (an address, or ``local:K`` for a local Dask cluster of
    K workers; :func:`planning_executor`) or ``workers`` local processes (created and closed here),
    else plan_show's default pool. On a Dask cluster the flown runs fly on it too. The plan files
    and the safety report are the same, byte for byte, whatever the executor. An existing ``out``
    is checked before any work (replaced only with ``overwrite``). ``extra(tmp_dir, result)`` may add files to the plan
    directory before it appears. An unsafe show is still written (with its safety report): the
    result says ``safe`` False.

    After the proof, a proven show is flown ``flown`` times in closed-loop simulation
    (:func:`~swarmchoreo.sim.flight.fly_verification`: +-10 % drones, 10-40 ms delays, seeded by
    ``seed``; 0 skips it) and is safe only when every run keeps separation, unless ``accept_flown``
    (recorded in the report). ``setpoints`` is the setpoint path the command is compensated for.
    A takeoff, transition or landing whose flown runs come closer than 1 is planned again for the
    flight with its collision radii grown by what the closest pair lacked (``tracking_margin`` is
    every planned segment's margin to begin with), then proven and flown again, in at most
    :data:`REPLAN_ROUNDS` rounds (``replans`` of the result lists them); a primitive's own spacing
    stays the designer's (the report names the primitive and the spacing it lacks).
    """
    if out is not None:
        claim_output(out, overwrite=overwrite, directory=True, marker=MANIFEST, progress=progress)
    source: Path | None
    if isinstance(show, Show):
        loaded, source = show, show.source
    else:
        source = Path(show)
        loaded = load_show(source)
    if sync is not None:
        loaded = dataclasses.replace(loaded, sync_mode=SyncMode.parse(sync).value)
    mode = SyncMode.parse(loaded.sync_mode)
    path = SetpointPath.parse(setpoints)
    resp: FrequencyResponse | ResponseSet | None = None
    if mode is not SyncMode.NONE:
        resp = response if isinstance(response, (FrequencyResponse, ResponseSet)) else load_response(response, path)

    def tick(done: int, total: int) -> None:
        emit(progress, Stage.PLAN, done, total)

    def plan_fly(
        shown: Show, ex: Executor | None, fly_on: Executor | None,
    ) -> tuple[Choreography, SafetyReport, tuple[Replan, ...]]:
        grown: dict[str, float] = {}
        rounds: list[Replan] = []
        while True:
            again = f"re-planning {', '.join(sorted(grown))} for the flight" if grown else ""
            emit(progress, Stage.PLAN, 0, None, again)
            choreo = plan_show(shown, executor=ex, progress=tick, sync_response=resp, setpoints=path,
                               tracking_margin=tracking_margin, segment_margins=grown)
            report = prove_and_fly(choreo, flown=flown, accept_flown=accept_flown, seed=seed, progress=progress,
                                   fly_on=fly_on)
            more = _flight_margins(choreo, report) if len(rounds) < REPLAN_ROUNDS else {}
            if not more:
                return choreo, report, tuple(rounds)
            rounds += [Replan(name, margin, _flown_in(report, name)) for name, margin in sorted(more.items())]
            grown.update(more)

    def run(ex: Executor | None, fly_on: Executor | None) -> PlanResult:
        def trial(candidate: Show) -> tuple[Choreography, SafetyReport]:
            emit(progress, Stage.PLAN, 0, None, "trying durations")
            planned = plan_show(candidate, executor=ex, sync_response=resp, setpoints=path,
                                tracking_margin=tracking_margin)
            return planned, planned.verify()

        def flies(_: Show, planned: Choreography, proof: SafetyReport) -> bool:
            return not flown or prove_and_fly(planned, flown=flown, seed=seed, fly_on=fly_on).safe

        shown, chosen = settle_auto(loaded, trial, flies) if loaded.auto_paths() else (loaded, ())
        choreo, report, replans = plan_fly(shown, ex, fly_on)
        way_out = None
        if not report.safe:
            way_out = _way_out(shown, choreo, report, trial, flies)
        return PlanResult(show=shown, choreography=choreo, report=report, response=resp, out=None,
                          replans=replans, durations=chosen, way_out=way_out)

    emit(progress, Stage.PLAN, 0, None)
    if executor is not None:
        result = run(executor, executor)
    else:
        with planning_executor(scheduler=scheduler, workers=workers) as ex:
            result = run(ex, ex if scheduler else None)
    choreo, report, loaded = result.choreography, result.report, result.show
    if out is None:
        return result
    emit(progress, Stage.WRITE, 0, None)
    done = dataclasses.replace(result, out=Path(out))
    write_plan(
        choreo,
        out,
        report=report,
        durations=loaded.overrides,
        show_source=source if source is not None and source.is_file() else None,
        response=resp,
        figures=write_figures,
        overwrite=overwrite,
        extra=None if extra is None else (lambda tmp: extra(tmp, done)),
        music=None if loaded.music is None else loaded.music.path,
    )
    return done
