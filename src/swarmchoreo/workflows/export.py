"""The export workflow: a plan directory (or a choreography) in, flight files of its COMMAND out."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from swarmchoreo.choreography import Choreography
from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import MANIFEST
from swarmchoreo.core.types import SyncMode, parse_enum
from swarmchoreo.export import consumer_setpoints, write_crazyswarm, write_setpoints, write_skyc
from swarmchoreo.io.planfile import plan_music_file, read_manifest, read_plan, recorded_flown
from swarmchoreo.show import load_show
from swarmchoreo.workflows.progress import Progress, Stage, claim_output, emit


class ExportFormat(StrEnum):
    """The flight-file formats: Crazyswarm2 trajectories, a setpoint stream, a Skybrush show."""

    CRAZYSWARM = "crazyswarm"
    SETPOINTS = "setpoints"
    SKYC = "skyc"

    @classmethod
    def parse(cls, value: str | ExportFormat) -> ExportFormat:
        """The format named ``value``; :class:`ValueError` naming the valid ones otherwise."""
        return parse_enum(cls, value, "format")

    def default_name(self, show_name: str) -> str:
        """The file or directory name of this export inside ``exports/``."""
        return f"{show_name}.skyc" if self is ExportFormat.SKYC else self.value


@dataclass(frozen=True)
class ExportResult:
    """One export: its ``format``, where it was written (``path``; ``None`` when ``refused``),
    whether it is stamped ``unverified``, the drones written and, for fitted formats (crazyswarm,
    skyc), the largest fitting error against the command (``max_error`` m; ``None`` for setpoints,
    which are sampled exactly). ``refused``: the plan is not proven safe and ``force`` was not given,
    so nothing was written."""

    format: ExportFormat
    path: Path | None
    unverified: bool
    n_drones: int
    max_error: float | None
    refused: bool = False


def export_choreography(
    choreo: Choreography,
    fmt: ExportFormat | str,
    dest: str | Path,
    *,
    unverified: bool,
    overwrite: bool = False,
    bezier_degree: int = 3,
    music: Any = None,
) -> ExportResult:
    """Write ``choreo``'s command (``choreo.command()``: exactly what the simulator flies) as ``fmt``
    to ``dest``. ``unverified`` stamps the export as not proven safe; ``bezier_degree`` (2, 3 or 7) is
    the ``.skyc`` curves' degree; ``music`` (a show's :class:`~swarmchoreo.show.music.ShowMusic`) goes
    into the ``.skyc`` media.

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
        cs = write_crazyswarm(target, path, unverified=unverified, overwrite=overwrite)
        return ExportResult(form, path, unverified, len(cs.drones), float(cs.max_error))
    if form is ExportFormat.SETPOINTS:
        sp = write_setpoints(target, path, unverified=unverified, overwrite=overwrite)
        return ExportResult(form, path, unverified, sp.n_drones, None)
    sk = write_skyc(target, path, unverified=unverified, overwrite=overwrite, bezier_degree=bezier_degree,
                    music=None if music is None else music.path, music_offset=0.0 if music is None else music.offset)
    return ExportResult(form, path, unverified, choreo.n_drones, float(sk.max_error))


def export_destination(plan_dir: str | Path, fmt: ExportFormat | str, out: str | Path | None = None) -> Path:
    """Where :func:`export` writes ``fmt``: ``out``, or by default ``plan_dir/exports/<name>``."""
    if out is not None:
        return Path(out)
    return Path(plan_dir) / "exports" / ExportFormat.parse(fmt).default_name(str(read_manifest(plan_dir).get("name")))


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

    An existing destination is refused before any work (replaced only with ``overwrite``). The
    plan is loaded as evidence (:func:`~swarmchoreo.io.planfile.read_plan`: its files must belong
    together, and it carries its show file's limits) and proven again
    (:meth:`~swarmchoreo.Choreography.verify`); the manifest's ``safe`` flag is never trusted. A
    plan that is not proven safe, or whose recorded flown runs came closer than 1 (not accepted with
    ``--accept-flown`` at planning), is refused (``refused`` True, nothing written) unless ``force``,
    which writes it stamped UNVERIFIED."""
    form = ExportFormat.parse(fmt)
    d = Path(plan_dir)
    dest = export_destination(d, form, out)
    if dest.parent.is_dir():  # refuse an existing output before the proof runs
        claim_output(dest, overwrite=overwrite, directory=form is not ExportFormat.SKYC, marker=MANIFEST,
                     progress=progress)
    choreo = read_plan(d)
    emit(progress, Stage.PROVE, 0, None)
    flown = recorded_flown(d)
    safe = choreo.verify().safe and (flown is None or flown[0].safe or flown[1])
    if not safe and not force:
        return ExportResult(form, None, True, choreo.n_drones, None, refused=True)
    dest.parent.mkdir(parents=True, exist_ok=True)
    emit(progress, Stage.EXPORT, 0, 1, form.value)
    song = plan_music_file(d)
    music = None if song is None else load_show(d / "show.yaml", music_file=song).music
    result = export_choreography(choreo, form, dest, unverified=not safe, overwrite=overwrite,
                                 bezier_degree=bezier_degree, music=music)
    emit(progress, Stage.EXPORT, 1, 1, form.value)
    return result
