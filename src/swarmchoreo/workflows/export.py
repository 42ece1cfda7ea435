"""The export workflow: a plan directory (or a choreography) in, flight files of its COMMAND out."""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from swarmchoreo.choreography import Choreography
from swarmchoreo.choreography.flown import FlownCheck
from swarmchoreo.choreography.proof import SafetyReport
from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import MANIFEST
from swarmchoreo.core.text import slug
from swarmchoreo.core.types import SyncMode, parse_enum
from swarmchoreo.export import consumer_setpoints, write_cflib, write_crazyswarm, write_setpoints, write_skyc
from swarmchoreo.export.setpoints import check_budget as check_setpoints_budget
from swarmchoreo.io.planfile import plan_music_file, read_manifest, read_plan, recorded_flown
from swarmchoreo.show import load_show
from swarmchoreo.workflows.progress import Progress, Stage, claim_output, emit


class ExportFormat(StrEnum):
    """The flight-file formats: Crazyswarm2 trajectories, a setpoint stream, a Skybrush show, and the
    Crazyflie's compressed trajectories flown with cflib."""

    CRAZYSWARM = "crazyswarm"
    SETPOINTS = "setpoints"
    SKYC = "skyc"
    CFLIB = "cflib"

    @classmethod
    def parse(cls, value: str | ExportFormat) -> ExportFormat:
        """The format named ``value``; :class:`ValueError` naming the valid ones otherwise."""
        return parse_enum(cls, value, "format")

    def default_name(self, show_name: str) -> str:
        """The file or directory name of this export inside ``exports/``: the format's name, and for
        ``.skyc`` the show's name as a :func:`~swarmchoreo.core.text.slug` (a show file's free-text
        name never becomes a path: no directory, parent or absolute path survives)."""
        return f"{slug(show_name)}.skyc" if self is ExportFormat.SKYC else self.value


class FlownEvidence(StrEnum):
    """What a plan's recorded flown runs say of its command: ``FLOWN`` every run kept separation;
    ``ACCEPTED`` a run came closer than 1 and the user accepted it at planning (``--accept-flown``);
    ``SHORTFALL`` a run came closer than 1, not accepted; ``NOT_FLOWN`` no runs were recorded."""

    FLOWN = "flown"
    ACCEPTED = "accepted"
    SHORTFALL = "shortfall"
    NOT_FLOWN = "not flown"


@dataclass(frozen=True)
class ExportResult:
    """One export: its ``format``, where it was written (``path``; ``None`` when ``refused``),
    whether it is stamped ``unverified``, the drones written and, for fitted formats (crazyswarm,
    skyc), the largest fitting error against the command (``max_error`` m; ``None`` for setpoints,
    which are sampled exactly). ``refused``: the plan is not proven safe (or its flown runs came
    closer than 1, not accepted) and ``force`` was not given, so nothing was written. ``flown`` is
    what the plan's flown record says (:class:`FlownEvidence`): only a proven plan whose runs all
    kept separation is exported verified; ``proven`` whether the plan's proof held, and ``report`` that
    proof as run again on the plan (``None`` for a choreography exported as it is)."""

    format: ExportFormat
    path: Path | None
    unverified: bool
    n_drones: int
    max_error: float | None
    refused: bool = False
    flown: FlownEvidence = FlownEvidence.FLOWN
    proven: bool = True
    report: SafetyReport | None = None


def export_choreography(
    choreo: Choreography,
    fmt: ExportFormat | str,
    dest: str | Path,
    *,
    unverified: bool,
    overwrite: bool = False,
    bezier_degree: int = 3,
    music: Any = None,
    evidence: dict[str, Any] | None = None,
) -> ExportResult:
    """Write ``choreo``'s command (``choreo.command()``: exactly what the simulator flies) as ``fmt``
    to ``dest``. ``unverified`` stamps the export as not proven safe; ``bezier_degree`` (2, 3 or 7) is
    the ``.skyc`` curves' degree; ``music`` (a show's :class:`~swarmchoreo.show.music.ShowMusic`) goes
    into the ``.skyc`` media (and its offset into the cflib script, which says when to start it);
    ``evidence`` (:func:`evidence_record`) into the manifest.

    A compensated command is compensated for one setpoint path (``choreo.setpoints``); every format's
    consumer flies through :func:`~swarmchoreo.export.consumer_setpoints`, and a command made for
    another path is refused (:class:`~swarmchoreo.core.errors.ExportError`) rather than flown through
    a closed loop it was not compensated for."""
    form = ExportFormat.parse(fmt)
    consumer = consumer_setpoints(form.value)
    if choreo.sync is not SyncMode.NONE and choreo.setpoints.value != consumer:
        raise ExportError(
            f"the plan's command is compensated for {choreo.setpoints.value} setpoints, but {form.value} is flown "
            f"with {consumer} setpoints; plan the show again with `--setpoints {consumer}`"
        )
    target: Any = choreo.command()  # read through the exporters' ChoreographyLike protocol
    path = Path(dest)
    if form is ExportFormat.CRAZYSWARM:
        cs = write_crazyswarm(target, path, unverified=unverified, overwrite=overwrite, evidence=evidence,
                              music_offset=None if music is None else music.offset)
        return ExportResult(form, path, unverified, len(cs.drones), float(cs.max_error))
    if form is ExportFormat.SETPOINTS:
        sp = write_setpoints(target, path, unverified=unverified, overwrite=overwrite, evidence=evidence)
        return ExportResult(form, path, unverified, sp.n_drones, None)
    if form is ExportFormat.CFLIB:
        cl = write_cflib(target, path, unverified=unverified, overwrite=overwrite, evidence=evidence,
                         music_offset=None if music is None else music.offset)
        return ExportResult(form, path, unverified, len(cl.drones), float(cl.max_error))
    sk = write_skyc(target, path, unverified=unverified, overwrite=overwrite, bezier_degree=bezier_degree,
                    evidence=evidence,
                    music=None if music is None else music.path, music_offset=0.0 if music is None else music.offset)
    return ExportResult(form, path, unverified, choreo.n_drones, float(sk.max_error))


def export_destination(plan_dir: str | Path, fmt: ExportFormat | str, out: str | Path | None = None) -> Path:
    """Where :func:`export` writes ``fmt``: ``out``, or by default ``plan_dir/exports/<name>``."""
    if out is not None:
        return Path(out)
    return Path(plan_dir) / "exports" / ExportFormat.parse(fmt).default_name(str(read_manifest(plan_dir).get("name")))


def evidence_record(report: SafetyReport, flown: FlownEvidence, *, at_export: bool) -> dict[str, Any]:
    """What an export's verdict rests on, for its manifest: the proof (``at_export``: run again on the
    plan files when the export was written, else the proof of the choreography just planned) and the
    flown runs, which are never re-derived by an export (they are measured on simulated flights at
    planning, bound to the command by its sha256; re-flying them means planning again)."""
    check = report.flown
    runs = None if check is None else {
        "runs": len(check.runs), "seed": check.seed, "variation": check.variation,
        "delay_range_s": list(check.delay_range), "setpoints": check.setpoints,
        "min_separation": check.min_separation, "safe": check.safe,
    }
    return {
        "proof": {"proven": report.proven, "rederived": True,
                  "source": "proven again from the plan files when this export was written" if at_export
                  else "proven when the plan was made, in the same run as this export",
                  "desired_min_separation_bound": report.min_separation,
                  "command_min_separation_bound": None if report.command is None else report.command.min_separation},
        "flown": {"status": flown.value, "rederived": False,
                  "source": "measured on simulated flights when the plan was made (not re-derived by the export; "
                            "recorded in the plan's safety.json, bound to its command by sha256)",
                  "record": runs},
    }


def flown_evidence(flown: FlownCheck | None, *, accepted: bool = False) -> FlownEvidence:
    """What a flown record says (``None``: not flown; ``accepted``: a shortfall accepted at planning)."""
    if flown is None:
        return FlownEvidence.NOT_FLOWN
    if flown.safe:
        return FlownEvidence.FLOWN
    return FlownEvidence.ACCEPTED if accepted else FlownEvidence.SHORTFALL


def export(
    plan_dir: str | Path,
    fmt: ExportFormat | str,
    *,
    out: str | Path | None = None,
    force: bool = False,
    overwrite: bool = False,
    progress: Progress | None = None,
    bezier_degree: int = 3,
) -> ExportResult:
    """Export the plan in ``plan_dir`` as ``fmt`` to ``out`` (default :func:`export_destination`).

    An existing destination is refused before any work (replaced only with ``overwrite``), and so is
    one whose folder does not exist (the default ``exports/`` folder of the plan is made, and removed
    again when the export fails) and one that is, contains or lies inside the plan directory other
    than under its ``exports/``. The plan is loaded as evidence
    (:func:`~swarmchoreo.io.planfile.read_plan`: its files must belong together, and it carries its
    show file's limits) and proven again (:meth:`~swarmchoreo.Choreography.verify`: the desired
    motion and the command); the manifest's ``safe`` flag is never trusted. A plan that is not
    proven, or whose recorded flown runs came closer than 1 (not accepted with ``--accept-flown`` at
    planning), is refused (``refused`` True, nothing written) unless ``force``, which writes it
    stamped UNVERIFIED. A proven plan that was not flown, or whose shortfall was accepted, is written
    stamped UNVERIFIED (``flown`` says why)."""
    form = ExportFormat.parse(fmt)
    d = Path(plan_dir)
    read_manifest(d)  # a plan directory at all, before its outputs are looked at
    dest = export_destination(d, form, out)
    made = dest.parent if out is None and not dest.parent.exists() else None  # the plan's exports/ folder
    if made is None:
        claim_output(dest, overwrite=overwrite, directory=form is not ExportFormat.SKYC, marker=MANIFEST,
                     progress=progress, source=d, inside_ok=("exports",))
    choreo = read_plan(d)
    if form is ExportFormat.SETPOINTS:  # a stream too large to hold is refused before the proof runs
        check_setpoints_budget(choreo.n_drones, choreo.start, choreo.end)
    emit(progress, Stage.PROVE, 0, None)
    report = choreo.verify()
    if not report.proven and not force:
        return ExportResult(form, None, True, choreo.n_drones, None, refused=True, flown=FlownEvidence.NOT_FLOWN,
                            proven=False, report=report)
    proven = report.proven
    recorded = recorded_flown(d)  # refuses a record that flew another command
    if recorded is not None:
        report = report.with_flown(recorded[0], accepted=recorded[1])
    evidence = flown_evidence(report.flown, accepted=report.flown_accepted)
    if evidence is FlownEvidence.SHORTFALL and not force:
        return ExportResult(form, None, True, choreo.n_drones, None, refused=True, flown=evidence, report=report)
    unverified = not (proven and evidence is FlownEvidence.FLOWN)
    emit(progress, Stage.EXPORT, 0, 1, form.value)
    song = plan_music_file(d)
    music = None if song is None else load_show(d / "show.yaml", music_file=song).music
    try:
        if made is not None:
            made.mkdir()
        result = export_choreography(choreo, form, dest, unverified=unverified, overwrite=overwrite,
                                     bezier_degree=bezier_degree, music=music,
                                     evidence=evidence_record(report, evidence, at_export=True))
    except BaseException:
        if made is not None:
            with contextlib.suppress(OSError):
                made.rmdir()  # only when the failed export left it empty
        raise
    emit(progress, Stage.EXPORT, 1, 1, form.value)
    return dataclasses.replace(result, flown=evidence, proven=proven, report=report)
