"""Progress of a workflow: typed events passed to a callback (the CLI draws bars or prints lines)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from swarmchoreo.core.files import check_apart, check_destination, describe_existing


class Stage(StrEnum):
    """The stages a workflow goes through, in pipeline order."""

    REPLACE = "replacing"
    PLAN = "planning transitions"
    LEARN = "learning each drone's command from the log"
    PROVE = "proving the show safe"
    FLY = "flying the show in simulation"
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


def claim_output(
    path: str | os.PathLike[str],
    *,
    overwrite: bool,
    directory: bool,
    marker: str | None = None,
    progress: Progress | None = None,
    source: str | os.PathLike[str] | None = None,
    inside_ok: tuple[str, ...] = (),
) -> Path:
    """Check an output before any work (:func:`~swarmchoreo.core.files.check_destination`: an
    existing one only with ``overwrite``, a directory only if it is an earlier swarmchoreo output, its
    parent folder must exist; and, with ``source``, :func:`~swarmchoreo.core.files.check_apart`: never
    the input directory it is made from, nor inside it except under ``inside_ok``) and, when it will
    replace something, say what in a :attr:`Stage.REPLACE` event."""
    if source is not None:
        check_apart(path, source, inside_ok=inside_ok)
    dest = check_destination(path, overwrite=overwrite, directory=directory, marker=marker)
    what = describe_existing(dest) if overwrite else None
    if what:
        emit(progress, Stage.REPLACE, 0, None, what)
    return dest
