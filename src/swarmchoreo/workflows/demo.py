"""The demo workflow: the built-in show end to end (plan, proof, flown runs, exports, viewer)."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from swarmchoreo.report.viewer import write_viewer
from swarmchoreo.sim.flight import DEFAULT_RUNS
from swarmchoreo.workflows.export import (
    ExportFormat,
    ExportResult,
    evidence_record,
    export_choreography,
    flown_evidence,
)
from swarmchoreo.workflows.plan import PlanResult, builtin_show_path, plan_and_prove
from swarmchoreo.workflows.progress import Progress, Stage, emit


@dataclass(frozen=True, eq=False)
class DemoResult:
    """What the demo did: the ``plan`` (with its proof and its flown runs, whose report compares the
    command with the uncompensated desired motion), the ``exports`` written (all formats, only when
    the show is safe), the ``viewer`` file and the wall-clock ``elapsed`` seconds."""

    plan: PlanResult
    exports: tuple[ExportResult, ...]
    viewer: Path
    elapsed: float

    @property
    def safe(self) -> bool:
        return self.plan.safe

    @property
    def out(self) -> Path:
        assert self.plan.out is not None
        return self.plan.out


def demo(
    out: str | Path = "demo-out",
    *,
    overwrite: bool = False,
    progress: Progress | None = None,
    flown: int = DEFAULT_RUNS,
    scheduler: str | None = None,
) -> DemoResult:
    """Plan, prove and fly (``flown`` simulated runs) the built-in show into the plan directory ``out``;
    when it is safe, export it in every format (``out/exports/``); always write the viewer
    (``out/viewer.html``). ``scheduler``: plan and fly on a Dask cluster (an address or ``local:K``,
    see :func:`~swarmchoreo.workflows.plan.planning_executor`)."""
    started = time.perf_counter()
    dest = Path(out)
    exports: list[ExportResult] = []

    def extras(tmp: Path, planned: PlanResult) -> None:
        choreo = planned.choreography
        if planned.safe:
            (tmp / "exports").mkdir()
            formats = list(ExportFormat)
            rep = planned.report
            evidence = evidence_record(rep, flown_evidence(rep.flown, accepted=rep.flown_accepted), at_export=False)
            for k, fmt in enumerate(formats):
                emit(progress, Stage.EXPORT, k, len(formats), fmt.value)
                name = fmt.default_name(choreo.name)
                done = export_choreography(choreo, fmt, tmp / "exports" / name,
                                           unverified=not planned.report.verified, evidence=evidence)
                exports.append(dataclasses.replace(done, path=dest / "exports" / name))
            emit(progress, Stage.EXPORT, len(formats), len(formats))
        write_viewer(choreo, tmp / "viewer.html", report=planned.report)

    with resources.as_file(builtin_show_path()) as show_path:
        # plan_and_prove checks (and claims) ``out`` before any work
        planned = plan_and_prove(show_path, out=dest, overwrite=overwrite, progress=progress, extra=extras,
                                 flown=flown, scheduler=scheduler)
    return DemoResult(
        plan=planned,
        exports=tuple(exports),
        viewer=dest / "viewer.html",
        elapsed=time.perf_counter() - started,
    )
