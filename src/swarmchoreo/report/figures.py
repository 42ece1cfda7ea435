"""The static figures of a plan directory (``figures/``): separation, dynamics, assignments, segments."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swarmchoreo.choreography import Choreography
from swarmchoreo.report.plots import plot_assignments, plot_dynamics, plot_overview, plot_separation


def write_figures(choreo: Choreography, figures_dir: Path, report: Any = None) -> dict[str, str]:
    """The static figures of a plan into ``figures_dir``; returns {caption: path relative to the plan}."""
    figures_dir.mkdir(parents=True, exist_ok=True)
    out: dict[str, str] = {}
    rel = figures_dir.name
    plot_separation(choreo, figures_dir / "separation.png", report=report)
    out["Pairwise separation over time"] = f"{rel}/separation.png"
    plot_dynamics(choreo, figures_dir / "dynamics.png")
    out["Speed, acceleration and tilt over time"] = f"{rel}/dynamics.png"
    moves = [(s.name, s.evaluate([s.start])[0], s.evaluate([s.end])[0]) for s in choreo.segments if s.plan is not None]
    if moves:
        plot_assignments(moves, figures_dir / "assignments.png", limits=choreo.limits)
        out["Assignments of the transitions"] = f"{rel}/assignments.png"
    for path in plot_overview(choreo, figures_dir / "segments"):
        out[f"Segment {path.stem}"] = f"{rel}/segments/{path.name}"
    return out
