"""Progress of a workflow: typed events passed to a callback (the CLI draws bars or prints lines)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum


class Stage(StrEnum):
    """The stages a workflow goes through, in pipeline order."""

    PLAN = "planning transitions"
    PROVE = "proving the show safe"
    WRITE = "writing the plan"
    EXPORT = "exporting"
    SIMULATE = "simulating"


@dataclass(frozen=True)
class ProgressEvent:
    """``done`` of ``total`` steps of ``stage`` (``total`` ``None``: unknown); ``detail`` names the
    item in hand (e.g. an export format or a sync mode), or is empty."""

    stage: Stage
    done: int
    total: int | None
    detail: str = ""


Progress = Callable[[ProgressEvent], None]
"""A progress callback: called with each :class:`ProgressEvent` as a workflow advances."""


def emit(progress: Progress | None, stage: Stage, done: int, total: int | None, detail: str = "") -> None:
    """Send one event to ``progress`` (nothing without a callback)."""
    if progress is not None:
        progress(ProgressEvent(stage, done, total, detail))
