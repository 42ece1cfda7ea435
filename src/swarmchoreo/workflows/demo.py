"""The demo workflow: the built-in show end to end (plan, proof, exports, viewer, simulation)."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from swarmchoreo.core.types import SyncMode
from swarmchoreo.report.viewer import write_viewer
from swarmchoreo.workflows.export import ExportFormat, ExportResult, export_choreography
from swarmchoreo.workflows.plan import PlanResult, builtin_show_path, plan_and_prove
from swarmchoreo.workflows.progress import Progress, Stage, emit
from swarmchoreo.workflows.simulate import SimulationResult, simulate


@dataclass(frozen=True, eq=False)
class DemoResult:
    """What the demo did: the ``plan`` (with its proof), the ``exports`` written (all formats, only
    when the show is proven safe), the ``viewer`` file, the ``simulation`` of every sync mode (only
    when safe) and the wall-clock ``elapsed`` seconds."""

    plan: PlanResult
    exports: tuple[ExportResult, ...]
    viewer: Path
    simulation: SimulationResult | None
    elapsed: float

    @property
    def safe(self) -> bool:
        return self.plan.safe

    @property
    def out(self) -> Path:
        assert self.plan.out is not None
        return self.plan.out


def demo(out: str | Path = "demo-out", *, overwrite: bool = False, progress: Progress | None = None) -> DemoResult:
    """Plan and prove the built-in show into the plan directory ``out``; when it is proven safe,
    export it in every format (``out/exports/``) and fly every sync mode on the simulator
    (``out/simulation/``); always write the viewer (``out/viewer.html``)."""
    started = time.perf_counter()
    dest = Path(out)
    exports: list[ExportResult] = []

    def extras(tmp: Path, planned: PlanResult) -> None:
        choreo = planned.choreography
        if planned.safe:
            (tmp / "exports").mkdir()
            formats = list(ExportFormat)
            for k, fmt in enumerate(formats):
                emit(progress, Stage.EXPORT, k, len(formats), fmt.value)
                name = fmt.default_name(choreo.name)
                done = export_choreography(choreo, fmt, tmp / "exports" / name, unverified=False)
                exports.append(dataclasses.replace(done, path=dest / "exports" / name))
            emit(progress, Stage.EXPORT, len(formats), len(formats))
        write_viewer(choreo, tmp / "viewer.html", report=planned.report)

    with resources.as_file(builtin_show_path()) as show_path:
        # plan_and_prove checks (and claims) ``out`` before any work
        planned = plan_and_prove(show_path, out=dest, overwrite=overwrite, progress=progress, extra=extras)
    simulation = None
    if planned.safe:
        simulation = simulate(dest, modes=list(SyncMode), out=dest / "simulation", overwrite=True, progress=progress)
    return DemoResult(
        plan=planned,
        exports=tuple(exports),
        viewer=dest / "viewer.html",
        simulation=simulation,
        elapsed=time.perf_counter() - started,
    )
