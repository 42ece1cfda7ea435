"""The rehearse workflow: a plan directory and a flight log of it in, a new plan directory out, with
every drone's command learned from the log, proven, flown in simulation and exported again."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from swarmchoreo.choreography.proof import SafetyReport
from swarmchoreo.choreography.rehearsal import Rehearsal
from swarmchoreo.choreography.rehearsal import rehearse as learn_from_log
from swarmchoreo.core.files import MANIFEST
from swarmchoreo.io.planfile import plan_music_file, read_manifest, read_plan, write_plan
from swarmchoreo.report.figures import write_figures
from swarmchoreo.report.rehearsal import write_rehearsal_report
from swarmchoreo.show import load_show
from swarmchoreo.sim.flight import DEFAULT_RUNS
from swarmchoreo.sync import read_flight_log
from swarmchoreo.workflows.export import (
    ExportFormat,
    ExportResult,
    evidence_record,
    export_choreography,
    flown_evidence,
)
from swarmchoreo.workflows.plan import prove_and_fly
from swarmchoreo.workflows.progress import Progress, Stage, claim_output, emit


@dataclass(frozen=True, eq=False)
class RehearseResult:
    """A rehearsal written: the ``rehearsal`` (new choreography, learning step), the proof ``report``
    of the new plan (flown runs included), the new plan directory ``out`` and the ``exports`` made
    again in it (those the original plan had; none when the new plan is not safe)."""

    rehearsal: Rehearsal
    report: SafetyReport
    out: Path
    exports: tuple[ExportResult, ...]

    @property
    def safe(self) -> bool:
        return bool(self.report.safe)


def rehearse(
    plan_dir: str | Path,
    log: str | Path,
    *,
    out: str | Path,
    overwrite: bool = False,
    gain: float = 1.0,
    flown: int = DEFAULT_RUNS,
    accept_flown: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
) -> RehearseResult:
    """Learn every drone's command of the plan in ``plan_dir`` from the flight ``log`` of it
    (:func:`swarmchoreo.choreography.rehearsal.rehearse`, learning gain ``gain``), prove the new plan
    and fly it ``flown`` times in simulation (as ``plan`` does), and write it to ``out``: the plan
    files with the per-drone responses as ``response.csv``, the rehearsal report
    (:mod:`swarmchoreo.report.rehearsal`) and, when safe, the exports the original plan had under
    ``exports/``. ``out`` must not be ``plan_dir``: the rehearsed plan never replaces the one it
    learned from. An unsafe result is still written (with its safety report)."""
    source, dest = Path(plan_dir), Path(out)
    read_manifest(source)  # a plan directory, or a clear error before any work
    claim_output(dest, overwrite=overwrite, directory=True, marker=MANIFEST, progress=progress, source=source)
    choreo = read_plan(source)
    flight_log = read_flight_log(log)
    emit(progress, Stage.LEARN, 0, None, str(log))
    rehearsal = learn_from_log(choreo, flight_log, gain=gain)
    new = rehearsal.choreography
    report = prove_and_fly(new, flown=flown, accept_flown=accept_flown, seed=seed, progress=progress)
    emit(progress, Stage.WRITE, 0, None)
    song = plan_music_file(source)
    music = None if song is None else load_show(source / "show.yaml", music_file=song).music
    formats = [f for f in ExportFormat if (source / "exports" / f.default_name(new.name)).exists()]
    safe = bool(report.safe)
    exports: list[ExportResult] = []

    def extra(tmp: Path) -> None:
        write_rehearsal_report(rehearsal, tmp)
        if not safe:
            return
        (tmp / "exports").mkdir(exist_ok=True)
        evidence = evidence_record(report, flown_evidence(report.flown, accepted=report.flown_accepted),
                                   at_export=False)
        for fmt in formats:
            emit(progress, Stage.EXPORT, len(exports), len(formats), fmt.value)
            result = export_choreography(new, fmt, tmp / "exports" / fmt.default_name(new.name),
                                         unverified=not report.verified, music=music, evidence=evidence)
            exports.append(ExportResult(fmt, dest / "exports" / fmt.default_name(new.name), result.unverified,
                                        result.n_drones, result.max_error))

    write_plan(new, dest, report=report, show_source=source / "show.yaml", response=rehearsal.step.responses,
               figures=write_figures, overwrite=overwrite, extra=extra, music=song)
    return RehearseResult(rehearsal=rehearsal, report=report, out=dest, exports=tuple(exports))
