"""Workflows: the pipeline's end-to-end tasks as library functions (the CLI only calls them).

Each takes paths or objects and options, owns the executors and Dask clients it creates, reports
progress through a callback (:class:`ProgressEvent`) and returns a typed result:

* :func:`plan_and_prove` -> :class:`PlanResult` (plan directory, proof);
* :func:`export` -> :class:`ExportResult` (flight files of the command);
* :func:`simulate` -> :class:`SimulationResult` (the command flown on the simulator, tracking report);
* :func:`rehearse` -> :class:`RehearseResult` (every drone's command learned from a flight log);
* :func:`demo` -> :class:`DemoResult` (the built-in show end to end).
"""

from swarmchoreo.workflows.demo import DemoResult, demo
from swarmchoreo.workflows.export import (
    ExportFormat,
    ExportResult,
    FlownEvidence,
    export,
    export_choreography,
    export_destination,
)
from swarmchoreo.workflows.plan import (
    PlanResult,
    builtin_show_path,
    load_response,
    plan_and_prove,
    planning_executor,
    prove_and_fly,
)
from swarmchoreo.workflows.progress import Progress, ProgressEvent, Stage, claim_output
from swarmchoreo.workflows.rehearse import RehearseResult, rehearse
from swarmchoreo.workflows.retime import DurationChoice, SearchEnd
from swarmchoreo.workflows.simulate import SimulationResult, choreography_for, default_modes, simulate

__all__ = [
    "DemoResult",
    "DurationChoice",
    "ExportFormat",
    "ExportResult",
    "FlownEvidence",
    "PlanResult",
    "Progress",
    "ProgressEvent",
    "RehearseResult",
    "SearchEnd",
    "SimulationResult",
    "Stage",
    "builtin_show_path",
    "choreography_for",
    "claim_output",
    "default_modes",
    "demo",
    "export",
    "export_choreography",
    "export_destination",
    "load_response",
    "plan_and_prove",
    "planning_executor",
    "prove_and_fly",
    "rehearse",
    "simulate",
]
