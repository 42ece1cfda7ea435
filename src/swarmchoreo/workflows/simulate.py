"""The simulate workflow: fly a plan's command on the closed-loop simulator and report the tracking."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmchoreo.choreography import Choreography, feasible_full_sync, plan_show
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.types import SyncMode
from swarmchoreo.io.planfile import read_plan
from swarmchoreo.report.tracking import write_tracking_report
from swarmchoreo.show import load_show
from swarmchoreo.sim.tracking import ShowSimulation, simulate_show
from swarmchoreo.sync import FrequencyResponse, ResponseSet
from swarmchoreo.workflows.plan import load_response
from swarmchoreo.workflows.progress import Progress, Stage, claim_output, emit


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """The simulated runs (one :class:`~swarmchoreo.sim.ShowSimulation` per sync mode, in the order
    asked), the tracking report's ``files`` and its directory ``out``."""

    runs: tuple[ShowSimulation, ...]
    out: Path
    files: tuple[Path, ...]

    def run(self, mode: SyncMode | str) -> ShowSimulation | None:
        """The run with sync ``mode`` (or ``None``)."""
        want = SyncMode.parse(mode)
        return next((r for r in self.runs if r.sync is want), None)


def default_modes(plan_mode: SyncMode) -> tuple[SyncMode, ...]:
    """What ``simulate`` flies by default: the plan's mode, compared with sync none."""
    return (SyncMode.NONE,) if plan_mode is SyncMode.NONE else (SyncMode.NONE, plan_mode)


def choreography_for(
    plan: Choreography, mode: SyncMode, *, show_file: Path | None, response: FrequencyResponse | ResponseSet
) -> Choreography:
    """The choreography that sync ``mode`` flies, with ``plan``'s desired motion: ``plan`` itself for
    its own mode (exactly what its exports write), its desired motion commanded as it is for
    ``none``, its whole-show inversion through ``response`` for ``full`` (no planning). For
    ``primitives`` when the plan has another mode, the show (``show_file``) is planned with that mode
    by :func:`~swarmchoreo.plan_show`, whose desired motion is the same as the plan's."""
    if mode is plan.sync:
        return plan
    if mode is SyncMode.NONE:
        return plan.desired_only()
    if mode is SyncMode.FULL:
        return feasible_full_sync(plan, response)
    if show_file is None or not show_file.is_file():
        raise FileNotFoundError(2, "the show file is needed to plan sync primitives", str(show_file))
    show = dataclasses.replace(load_show(show_file), sync_mode=mode.value)
    return plan_show(show, sync_response=response, setpoints=plan.setpoints)


def simulate(
    plan: str | Path | Choreography,
    *,
    modes: Sequence[SyncMode | str] | None = None,
    response: FrequencyResponse | ResponseSet | str | Path | None = None,
    variation: float = 0.0,
    seed: int = 0,
    out: str | Path | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
    delay: float = 0.02,
    log: str | Path | None = None,
    noise: float = 0.0,
) -> SimulationResult:
    """Fly the plan (a plan directory or a :class:`~swarmchoreo.Choreography`) on the simulator for
    each sync mode in ``modes`` (default :func:`default_modes`) and write the tracking report to
    ``out`` (default ``plan_dir/simulation``; needed for a choreography).

    The plan's own mode flies exactly the plan's command, the one its exports write; other modes
    are built by :func:`choreography_for`. ``response`` (a response or a CSV path; default the
    plan's ``response.csv``, else the built-in one) compensates the modes the plan does not hold.
    ``variation`` and ``seed``: per-drone parameter variation of the simulated drones; ``delay`` (s)
    their setpoint delay. ``log``: also write the flight of the plan's own mode as a flight log
    (:meth:`~swarmchoreo.sim.ShowSimulation.write_log`, with ``noise`` m of measurement noise), what
    ``swarmchoreo rehearse`` learns from."""
    if isinstance(plan, Choreography):
        choreo, plan_dir = plan, None
    else:
        plan_dir = Path(plan)
        choreo = read_plan(plan_dir)
    if out is None:
        if plan_dir is None:
            raise ValueError("simulate needs out= for a choreography that is not a plan directory")
        out = plan_dir / "simulation"
    # an earlier report: before flying; never over the plan's own files (only its simulation/ folder)
    claim_output(out, overwrite=overwrite, directory=True, progress=progress, source=plan_dir,
                 inside_ok=("simulation",))
    if log is not None:
        claim_output(log, overwrite=overwrite, directory=False, progress=progress, source=plan_dir,
                     inside_ok=("simulation",))
    resp: FrequencyResponse | ResponseSet
    if isinstance(response, (FrequencyResponse, ResponseSet)):
        resp = response
    elif response is None and plan_dir is not None and (plan_dir / "response.csv").is_file():
        resp = load_response(plan_dir / "response.csv")
    else:
        resp = load_response(response, choreo.setpoints)
    wanted = default_modes(choreo.sync) if modes is None else tuple(SyncMode.parse(m) for m in modes)
    if log is not None and choreo.sync not in wanted:
        raise SimulationError(f"--log records the plan's own command (sync {choreo.sync.value}): fly that mode too")
    show_file = None if plan_dir is None else plan_dir / "show.yaml"
    runs = []
    for k, mode in enumerate(wanted):
        emit(progress, Stage.SIMULATE, k, len(wanted), f"sync {mode.value}")
        flown = choreography_for(choreo, mode, show_file=show_file, response=resp)
        source = None if mode is SyncMode.NONE else resp.source
        runs.append(simulate_show(flown, variation=variation, seed=seed, delay=delay, response_source=source))
    emit(progress, Stage.SIMULATE, len(wanted), len(wanted))
    if log is not None:
        own = next(r for r in runs if r.sync is choreo.sync)
        own.write_log(log, noise=noise, seed=seed, overwrite=overwrite)
    files = write_tracking_report(runs, out, overwrite=overwrite)
    return SimulationResult(runs=tuple(runs), out=Path(out), files=tuple(files))
