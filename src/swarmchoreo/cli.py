"""The ``swarmchoreo`` command line: one thin subcommand per pipeline stage.

Each command parses its arguments, calls the library and maps errors to exit codes through
:func:`run`; results go to stdout, messages to stderr, and no traceback reaches the user (set
``SWARMCHOREO_DEBUG=1`` to see one). Exit codes (:class:`ExitCode`):

====  =======================================================================
0     success (for ``check``: the show is valid and every primitive is safe)
1     internal error (a bug: please report it), or an unexpected I/O failure
2     invalid input: a malformed show file, a missing file, bad arguments
3     valid but unsafe: e.g. drones of a primitive collide or leave the space, or a plan directory
      whose files do not belong together (``UnsafeError``)
130   interrupted (Ctrl-C)
====  =======================================================================

Adding a command: write ``def _do_x(...) -> int`` that calls the library (import heavy modules
inside it, so ``swarmchoreo --help`` stays fast) and returns an :class:`ExitCode`, then register
``@app.command()`` ``def x(...): run(lambda: _do_x(...))``.
"""

from __future__ import annotations

import math
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from typer.exceptions import TyperException

from swarmchoreo.core.types import drone_name

if TYPE_CHECKING:
    from swarmchoreo.core.errors import ChoreoError
    from swarmchoreo.core.types import SyncMode
    from swarmchoreo.primitives.checks import PrimitiveCheck
    from swarmchoreo.show import Show
    from swarmchoreo.workflows import ExportResult, ProgressEvent

MAX_WORKERS = 4 * (os.cpu_count() or 1)
"""Most local worker processes an option may ask for (the workflows' own cap, ``workflows.plan.MAX_WORKERS``:
kept equal here so ``--help`` can name it without importing the library)."""

DEBUG_ENV = "SWARMCHOREO_DEBUG"
"""Environment variable: when set (to anything but 0/false/no), errors also print their traceback."""


class ExitCode(IntEnum):
    """Process exit codes of the ``swarmchoreo`` command."""

    OK = 0
    INTERNAL = 1
    INVALID = 2
    UNSAFE = 3
    INTERRUPTED = 130


app = typer.Typer(
    name="swarmchoreo",
    help="Design quadrotor swarm performances that are fast, safe and in sync.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


# -- output helpers --------------------------------------------------------------------------------
def message(text: str) -> None:
    """A message for the user, on stderr."""
    typer.echo(text, err=True)


def error(text: str) -> None:
    """An error message on stderr, prefixed with ``error:``."""
    typer.echo(f"error: {text}", err=True)


def _say_replacing(dest: Path, overwrite: bool) -> None:
    """With ``--overwrite``, say on stderr which existing output is about to be replaced."""
    from swarmchoreo.core.files import describe_existing

    what = describe_existing(dest) if overwrite else None
    if what:
        message(f"replacing {what}")


def _debug() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")


def _source_excerpt(file: str | None, line: int | None) -> str | None:
    """The offending line of a file, printable, for error messages (or ``None``)."""
    if not file or not line or line < 1:
        return None
    try:
        path = Path(file)
        if not path.is_file() or path.stat().st_size > 8 * 1024 * 1024:
            return None
        with path.open("rb") as handle:
            for k, raw in enumerate(handle, start=1):
                if k == line:
                    text = raw.decode("utf-8", errors="replace").rstrip("\r\n")
                    text = "".join(c if c.isprintable() or c == " " else "?" for c in text.replace("\t", "    "))
                    if len(text) > 120:
                        text = text[:117] + "..."
                    return f"  {line:>4} | {text}" if text.strip() else None
                if k > line:
                    break
    except OSError:
        return None
    return None


def report(exc: BaseException) -> ExitCode:
    """Print ``exc`` for the user (one line, plus the offending source line for show-file errors)
    and return the exit code it maps to."""
    from swarmchoreo.core.errors import ChoreoError, ShowFileError

    if isinstance(exc, KeyboardInterrupt):
        message("interrupted")
        return ExitCode.INTERRUPTED
    if _debug():
        traceback.print_exception(exc, file=sys.stderr)
    if isinstance(exc, ShowFileError):
        error(str(exc))
        excerpt = _source_excerpt(exc.file, exc.line)
        if excerpt:
            message(excerpt)
        return ExitCode.INVALID
    if isinstance(exc, ChoreoError):
        # Library messages speak of keyword arguments; on the command line it is the option.
        error(str(exc).replace("pass overwrite=True", "pass --overwrite"))
        return _choreo_exit_code(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        error(f"{where}{exc.strerror or exc}")
        user_fixable = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError, FileExistsError)
        return ExitCode.INVALID if isinstance(exc, user_fixable) else ExitCode.INTERNAL
    text = str(exc).splitlines()[0] if str(exc) else ""
    error(
        f"internal error: {type(exc).__name__}{': ' + text if text else ''}"
        + ("" if _debug() else f" (set {DEBUG_ENV}=1 for a traceback)")
    )
    return ExitCode.INTERNAL


def _choreo_exit_code(exc: ChoreoError) -> ExitCode:
    """Exit code of a deliberate library error, from its class: :class:`~swarmchoreo.core.errors.UnsafeError`
    (well-formed but not proven safe, e.g. a plan directory whose files do not belong together) is
    exit 3; every other one is an input problem (a show, limit, file or option the user can fix)."""
    from swarmchoreo.core.errors import UnsafeError

    return ExitCode.UNSAFE if isinstance(exc, UnsafeError) else ExitCode.INVALID


def run(fn: Callable[[], int | None]) -> None:
    """Call a command body and turn its result or error into the process exit code.

    ``fn`` returns an exit code (``None`` means OK). Library errors, OS errors, Ctrl-C and unexpected
    exceptions are reported on stderr without a traceback (see :func:`report`)."""
    try:
        code = fn()
    except (typer.Exit, typer.Abort, TyperException):
        raise
    except BaseException as exc:  # the one place where every error becomes an exit code
        if isinstance(exc, SystemExit):
            raise
        raise typer.Exit(int(report(exc))) from None
    raise typer.Exit(int(code or 0))


# -- root -------------------------------------------------------------------------------------------
def _version_callback(value: bool) -> None:
    if value:
        from swarmchoreo import __version__

        typer.echo(f"swarmchoreo {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", help="Print the version and exit.", callback=_version_callback, is_eager=True)
    ] = False,
) -> None:
    """Design quadrotor swarm performances that are fast, safe and in sync.

    Exit codes: 0 success, 1 internal error, 2 invalid input, 3 valid but unsafe, 130 interrupted.
    """


ShowArg = Annotated[Path, typer.Argument(metavar="SHOW", help="Show file (YAML, version 1).", show_default=False)]


# -- check ------------------------------------------------------------------------------------------
def _fmt(value: float | None, digits: int = 2) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}f}"


def _check_table(show: Show, checks: Sequence[PrimitiveCheck], limits: Any = None) -> Any:
    """One row per primitive; ``limits`` (a :class:`~swarmchoreo.core.limits.Limits`): what the checks
    were held to (default the show's, with its thrust ceiling:
    :meth:`~swarmchoreo.core.limits.Limits.with_thrust_ceiling`)."""
    from rich.markup import escape
    from rich.table import Table

    from swarmchoreo.primitives import checks as checks_module

    cap = getattr(checks_module, "SEPARATION_REPORT_CAP", None)  # separations are reported up to this value
    lim = show.limits.with_thrust_ceiling() if limits is None else limits
    table = Table(title=escape(f"{show.name}: {show.n_drones} drones, {show.duration:g} s"), title_justify="left")
    for header, justify in (
        ("#", "right"),
        ("primitive", "left"),
        ("kind", "left"),
        ("checked s", "right"),
        ("drones", "right"),
        ("freq Hz", "right"),
        ("speed m/s", "right"),
        ("acc m/s2", "right"),
        ("tilt deg", "right"),
        ("thrust N", "right"),
        ("min sep", "right"),
        ("box m", "right"),
        ("verdict", "left"),
    ):
        table.add_column(header, justify=justify)  # type: ignore[arg-type]

    def mark(text: str, bad: bool) -> str:
        return f"[bold red]{text}[/]" if bad else text

    kinds = [seg.primitive or "" for seg in show.timeline() if seg.kind == "primitive"]
    for k, (c, kind) in enumerate(zip(checks, kinds, strict=True), start=1):
        tilt_bad = lim.max_tilt_deg is not None and c.peak_tilt_deg > lim.max_tilt_deg
        thrust_bad = lim.max_thrust is not None and c.peak_thrust > lim.max_thrust
        table.add_row(
            str(k),
            escape(c.name),
            kind,
            f"{c.start:g}-{c.end:g}",
            str(c.n_drones),
            ", ".join(f"{f:.3g}" for f in c.frequencies_hz) or "-",
            mark(_fmt(c.peak_speed), c.peak_speed > lim.max_velocity),
            mark(_fmt(c.peak_acceleration), c.peak_acceleration > lim.max_acceleration),
            mark(_fmt(c.peak_tilt_deg, 1), tilt_bad),
            mark(_fmt(c.peak_thrust, 3), thrust_bad),
            mark(
                (">=" if cap is not None and c.min_separation >= cap else "") + _fmt(c.min_separation),
                c.min_separation < 1.0,
            ),
            mark(_fmt(c.box_margin), c.box_margin < 0),
            "[green]ok[/]" if c.safe else "[bold red]UNSAFE[/]",
        )
    return table


def _check_json(path: Path, show: Show, checks: Sequence[PrimitiveCheck], fits: Sequence[Any] | None = None) -> str:
    """The checks as JSON; ``fits`` (one :class:`~swarmchoreo.primitives.checks.PrimitiveFit` or None per
    check) say what amplitude or frequency would make an unsafe primitive fit its dynamic limits."""
    fitted = list(fits) if fits is not None else [None] * len(checks)
    lim = show.limits.with_thrust_ceiling()
    rows = []
    for c, fit in zip(checks, fitted, strict=True):
        rows.append(
            {
                "name": c.name,
                "n_drones": c.n_drones,
                "frequencies_hz": list(c.frequencies_hz),
                "start": c.start,
                "end": c.end,
                "min_separation": c.min_separation,
                "min_separation_sampled": c.min_separation_sampled,
                "closest_pair": None if c.closest_pair is None else [drone_name(d, c.n_drones) for d in c.closest_pair],
                "closest_pair_indices": None if c.closest_pair is None else list(c.closest_pair),
                "closest_time": c.closest_time,
                "peak_speed": c.peak_speed,
                "peak_acceleration": c.peak_acceleration,
                "peak_tilt_deg": c.peak_tilt_deg,
                "peak_thrust": c.peak_thrust,
                "box_margin": c.box_margin,
                "violations": [v.to_dict() for v in c.violations],
                "fit": None if fit is None else {
                    "amplitude_scale": fit.amplitude_scale,
                    "amplitudes": None if fit.fitted_amplitudes is None else list(fit.fitted_amplitudes),
                    "frequency_scale": fit.frequency_scale,
                    "frequencies_hz": None if fit.fitted_frequencies_hz is None else list(fit.fitted_frequencies_hz),
                    "needed_thrust": fit.needed_thrust,
                    "message": fit.message,
                },
                "safe": c.safe,
            }
        )
    timeline = [{"name": s.name, "kind": s.kind, "start": s.start, "end": s.end} for s in show.timeline()]
    doc = {
        "show": str(path),
        "name": show.name,
        "drones": show.n_drones,
        "duration": show.duration,
        "safe": all(c.safe for c in checks),
        "thrust_ceiling": lim.thrust_ceiling,
        "thrust_ceiling_source": "max_thrust" if show.limits.max_thrust is not None else "vehicle",
        "timeline": timeline,
        "primitives": rows,
    }
    from swarmchoreo.core.jsonio import dumps

    return dumps(doc, indent=2)


def _do_check(path: Path, as_json: bool) -> ExitCode:
    from rich.console import Console

    from swarmchoreo.primitives.checks import fit_primitive
    from swarmchoreo.show import load_show

    show = load_show(path)
    # The limits plan holds a show to: its max_thrust, else the vehicle's (the command envelope's).
    limits = show.limits.with_thrust_ceiling()
    primitives = show.primitives()
    checks = show.check()
    fits = [None if c.safe else fit_primitive(mp, limits=show.limits, collision=show.collision, check=c)
            for mp, c in zip(primitives, checks, strict=True)]
    unsafe = [c for c in checks if not c.safe]
    if as_json:
        typer.echo(_check_json(path, show, checks, fits))
    else:
        console = Console(highlight=False, soft_wrap=False)
        if not console.is_terminal:
            console = Console(highlight=False, width=160)
        console.print(_check_table(show, checks, limits))
        for c, fit in zip(checks, fits, strict=True):
            if c.safe:
                continue
            for v in c.violations:
                console.print(f"  {c.name}: {v.message}", markup=False)
            if fit is not None:
                console.print(f"  {fit.message}", markup=False)
    if unsafe:
        names = ", ".join(c.name for c in unsafe)
        message(f"{path}: valid but UNSAFE: {len(unsafe)} of {len(checks)} primitive(s) violate limits ({names})")
        if as_json:  # the table's lines say it otherwise
            for fit in fits:
                if fit is not None:
                    message(f"  {fit.message}")
        return ExitCode.UNSAFE
    message(f"{path}: valid; all {len(checks)} primitive(s) are safe")
    return ExitCode.OK


@app.command()
def check(
    show: ShowArg,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON instead of a table.")] = False,
) -> None:
    """Validate a show file and check the safety of every primitive.

    One row per primitive: drones, frequencies, peak speed/acceleration/tilt/thrust, min separation, box
    margin. The thrust is held to the show's max_thrust, else to the vehicle's (the command envelope's,
    what plan holds the show to); a primitive that needs more speed, acceleration, tilt or thrust is
    given the amplitude or the frequency at which it would fit (verified by the same check).

    Exit 0 if valid and safe, 2 if the file is invalid, 3 if valid but unsafe."""
    run(lambda: _do_check(show, as_json))


# -- preview ----------------------------------------------------------------------------------------
def _do_preview(path: Path, out_dir: Path, overwrite: bool = False) -> ExitCode:
    from swarmchoreo.report.preview import preview_show
    from swarmchoreo.show import load_show

    show = load_show(path)
    written = preview_show(show.primitives(), out_dir, limits=show.limits, overwrite=overwrite)
    for p in written:
        typer.echo(str(p))
    message(f"wrote {len(written)} figure(s) to {out_dir}")
    return ExitCode.OK


@app.command()
def preview(
    show: ShowArg,
    out: Annotated[
        Path,
        typer.Option(
            "-o", "--out", metavar="DIR", help="Directory for the PNG figures (created if needed).", show_default=False
        ),
    ],
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace existing figures of the same names.")] = False,
) -> None:
    """Write a PNG figure of each primitive of a show (one file per primitive, in show order).

    Refuses (exit 2) to replace existing figures unless --overwrite."""
    run(lambda: _do_preview(show, out, overwrite))


# -- plan -------------------------------------------------------------------------------------------
OutDir = Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Output directory.", show_default=False)]
Overwrite = Annotated[
    bool, typer.Option("--overwrite", help="Replace an existing output (only an earlier one written by swarmchoreo).")
]
PlanDir = Annotated[
    Path, typer.Argument(metavar="DIR", help="Plan directory written by `swarmchoreo plan`.", show_default=False)
]
SyncOpt = Annotated[
    str | None,
    typer.Option("--sync", help="Override the show's sync mode: none, primitives or full.", show_default=False),
]
FlownOpt = Annotated[
    int,
    typer.Option("--flown", metavar="K", min=0, max=1000, help="Fly the proven show K times in closed-loop simulation "
                 "(±10 % drones, 10-40 ms delays) before calling it safe; 0 skips it."),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        metavar="ADDRESS",
        help="Plan the transitions and fly the flown runs on a Dask cluster: its address (e.g. tcp://host:8786), "
        "or local:K for a local Dask cluster of K worker processes (needs the cluster extra).",
        show_default=False,
    ),
]
AcceptFlownOpt = Annotated[
    bool,
    typer.Option("--accept-flown", help="Accept a show whose flown separation falls below 1 (the report records it)."),
]
SetpointsOpt = Annotated[
    str,
    typer.Option("--setpoints", help="The setpoint path the command is compensated for and flown through: full "
                 "(uploaded trajectories, full-state streams) or position."),
]
ResponseOpt = Annotated[
    Path | None,
    typer.Option(
        "--response",
        metavar="FILE",
        help="Frequency response CSV (default: the built-in simulated Crazyflie).",
        show_default=False,
    ),
]


def _progress() -> Any:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )


class _StageProgress:
    """Draws a workflow's progress events: a progress bar on a terminal, one line per stage (on
    stderr) when piped."""

    def __init__(self) -> None:
        from rich.console import Console

        self._bar = _progress() if Console(stderr=True).is_terminal else None
        self._task: Any = None
        self._last: tuple[str, str] | None = None

    def __enter__(self) -> _StageProgress:
        if self._bar is not None:
            self._bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)  # type: ignore[arg-type]

    def __call__(self, event: ProgressEvent) -> None:
        from swarmchoreo.workflows import Stage

        if event.stage is Stage.REPLACE:  # said once, whatever the output
            message(f"replacing {event.detail}")
            return
        label = event.stage.value + (f" ({event.detail})" if event.detail else "")
        if self._bar is not None:
            if self._task is None:
                self._task = self._bar.add_task(label, total=event.total)
            self._bar.update(self._task, description=label, completed=event.done, total=event.total)
            return
        key = (event.stage.value, event.detail)
        if self._last is None or (key != self._last and (event.detail or key[0] != self._last[0])):
            message(f"{label} ...")
            self._last = key


def _sync_option(sync: str | None) -> SyncMode | None:
    """The --sync option as a mode (a ShowFileError naming the option otherwise)."""
    from swarmchoreo.core.errors import ShowFileError
    from swarmchoreo.core.types import SyncMode

    if sync is None:
        return None
    try:
        return SyncMode.parse(sync)
    except ValueError:
        raise ShowFileError(f"unknown sync mode {sync!r}", file="--sync", hint="use none, primitives or full") from None


def _summary(report: Any) -> str:
    sep = report.to_dict()["min_separation"]
    sep_text = f"{sep:.3f}" if isinstance(sep, float) else str(sep)
    if report.closest is not None:
        i, j, t = report.closest
        sep_text += f" ({drone_name(i, report.n_drones)} and {drone_name(j, report.n_drones)} at t = {t:.2f} s)"
    return (
        f"min separation {sep_text}, peak speed {report.peak_speed:.2f} m/s, peak acceleration "
        f"{report.peak_acceleration:.2f} m/s^2, peak tilt {report.peak_tilt_deg:.1f} deg"
    )


def _flown_lines(report: Any) -> list[str]:
    """What the flown runs showed, for the console (empty when the show was not flown)."""
    f = report.flown
    if f is None:
        return []
    rms = [r.rms for r in f.runs]
    line = (f"flown in {len(f.runs)} simulated runs (±{100 * f.variation:g} % drones, "
            f"{1e3 * f.delay_range[0]:g}-{1e3 * f.delay_range[1]:g} ms delays, measured): min separation "
            f"{f.min_separation:.3f}, RMS tracking error {100 * min(rms):.1f}-{100 * max(rms):.1f} cm")
    if f.baseline_rms is not None:
        line += f" (uncompensated: {100 * f.baseline_rms:.1f} cm)"
    return [line]


def _verdict(path: Path, out: Path, report: Any, made: str = "planned") -> ExitCode:
    """Print the verdict of a planned (or ``made``) show and return its exit code (3 unless safe)."""
    if not report.proven:
        message(
            f"{path}: {made} but UNSAFE ({len(report.violations) + len(report.command.violations)} violation(s)); "
            f"report in {out / 'safety.md'}; no flight files written"
        )
        _print_violations(report)
        return ExitCode.UNSAFE
    for line in _flown_lines(report):
        message(line)
    if not report.safe:
        message(f"{path}: proven, but NOT SAFE when flown: {report.flown.describe_worst()}; report in "
                f"{out / 'safety.md'}. Fix the show, or pass --accept-flown to accept it (the report records it)")
        return ExitCode.UNSAFE
    if report.flown_accepted:
        message(f"{path}: proven; the flown separation below 1 was ACCEPTED with --accept-flown (recorded in "
                f"{out / 'safety.md'})")
    return ExitCode.OK


def _print_violations(report: Any, limit: int = 20) -> None:
    found = [*report.violations, *(report.command.violations if report.command is not None else ())]
    for v in found[:limit]:
        message(f"  {v.message}")
    if len(found) > limit:
        message(f"  ... and {len(found) - limit} more (see safety.md)")


def _do_plan(
    path: Path,
    out: Path,
    overwrite: bool,
    sync: str | None,
    response: Path | None,
    scheduler: str | None,
    workers: int | None,
    flown: int = 4,
    accept_flown: bool = False,
    setpoints: str = "full",
) -> ExitCode:
    from swarmchoreo.workflows import SearchEnd, plan_and_prove

    mode = _sync_option(sync)
    if setpoints not in ("full", "position"):
        error(f"--setpoints: unknown setpoint path {setpoints!r}: use full or position")
        return ExitCode.INVALID
    with _StageProgress() as progress:
        result = plan_and_prove(
            path,
            out=out,
            overwrite=overwrite,
            sync=mode,
            response=response,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            flown=flown,
            accept_flown=accept_flown,
            setpoints=setpoints,
        )
    report = result.report
    for choice in result.durations:
        message(choice.describe())
    for r in result.replans:
        message(f"{r.segment}: flown separation {r.flown_separation:.3f} (measured); planned again for the flight "
                f"with its collision radii grown {100 * r.margin:.0f} %")
    code = _verdict(path, out, report)
    if code is not ExitCode.OK:
        w = result.way_out
        if isinstance(w, SearchEnd):
            message(f"no way out found: {w.describe()}")
        elif w is not None:
            message(f"way out: {w.describe()}: give {w.path} `duration: {w.seconds:.3g}`"
                    + ("" if w.unit == "s" else f" (`duration_{w.unit}: {math.ceil(w.in_units - 1e-9)}`)")
                    + ", or `duration: auto` to let the planner choose")
        return code
    message(f"{path}: planned and proven safe: {_summary(report)}")
    message(f"wrote {out} (export with `swarmchoreo export {out} --format crazyswarm|setpoints|skyc|cflib`)")
    return ExitCode.OK


@app.command()
def plan(
    show: ShowArg,
    out: OutDir,
    overwrite: Overwrite = False,
    sync: SyncOpt = None,
    response: ResponseOpt = None,
    scheduler: SchedulerOpt = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, max=MAX_WORKERS, help=f"Local worker processes, 1 to {MAX_WORKERS} "
                     "(default: one per core).", show_default=False),
    ] = None,
    flown: FlownOpt = 4,
    accept_flown: AcceptFlownOpt = False,
    setpoints: SetpointsOpt = "full",
) -> None:
    """Plan a whole show, prove it safe, fly it in simulation and write the plan, safety report and
    figures to DIR.

    Exit 0 planned, proven and flown safe; 2 invalid input; 3 planned but unsafe, or flown closer than
    the collision ellipsoid (report written)."""
    run(lambda: _do_plan(show, out, overwrite, sync, response, scheduler, workers, flown, accept_flown, setpoints))


# -- export -----------------------------------------------------------------------------------------
def _export_line(result: ExportResult) -> str:
    """One line saying where an export is (and how closely its fit follows the command)."""
    fit = "" if result.max_error is None else f"max error {1000 * result.max_error:.2f} mm"
    if result.format.value == "crazyswarm":
        fit = f" ({result.n_drones} drones, {fit})"
    elif fit:
        fit = f" ({fit})"
    return f"{result.format.value}: {result.path}{fit}"


def _do_export(
    plan_dir: Path, fmt: str, out: Path | None, force: bool, overwrite: bool, bezier_degree: int = 3
) -> ExitCode:
    from swarmchoreo.workflows import ExportFormat, export

    try:
        form = ExportFormat.parse(fmt)
    except ValueError as exc:
        error(str(exc))
        return ExitCode.INVALID
    import warnings

    with _StageProgress() as progress, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = export(plan_dir, form, out=out, force=force, overwrite=overwrite, progress=progress,
                        bezier_degree=bezier_degree)
    for w in caught:
        message(f"warning: {w.message}")
    if result.refused:
        if result.report is not None and not result.report.proven:
            error(f"{plan_dir}: the plan is not proven safe (its proof, run again now):")
            _print_violations(result.report)
        else:
            error(f"{plan_dir}: its flown runs came closer than the collision ellipsoid (see "
                  f"{plan_dir / 'safety.md'})")
        error("refusing to export. Pass --force to export it anyway, stamped as UNVERIFIED.")
        return ExitCode.UNSAFE
    message(_export_line(result))
    if result.unverified:
        from swarmchoreo.workflows import FlownEvidence

        why = {
            FlownEvidence.NOT_FLOWN: "the plan was proven but never flown in simulation (plan it with --flown K "
                                     "to fly it)",
            FlownEvidence.ACCEPTED: "its flown runs came closer than the collision ellipsoid, accepted at "
                                    "planning with --accept-flown",
        }.get(result.flown, "its flown runs came closer than the collision ellipsoid (--force)")
        if not result.proven:
            why = "it is not proven safe (--force)"
        message(f"warning: exported as UNVERIFIED: {why}")
    return ExitCode.OK


@app.command()
def export(
    plan_dir: PlanDir,
    fmt: Annotated[str, typer.Option("--format", "-f", help="crazyswarm, setpoints, skyc or cflib.",
                                      show_default=False)],
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Destination (default: DIR/exports/...).", show_default=False)
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Export even an unsafe plan, stamped as unverified.")] = False,
    overwrite: Overwrite = False,
    bezier_degree: Annotated[
        int, typer.Option("--bezier-degree", min=2, max=7, help="skyc: Bezier degree of the curves, 3 (default) "
                          "or 2; 7 only for players that take it (Skybrush's viewer and Live reject it).")
    ] = 3,
) -> None:
    """Export a planned show for a flight stack: Crazyswarm2 trajectories, setpoint streams, a Skybrush show or
    the Crazyflie's compressed trajectories with a cflib flight script.

    Refuses (exit 3) a plan that is not proven safe unless --force."""
    run(lambda: _do_export(plan_dir, fmt, out, force, overwrite, bezier_degree))


# -- view -------------------------------------------------------------------------------------------
def _do_view(plan_dir: Path, open_browser: bool, color_by: str, overwrite: bool = False) -> ExitCode:
    from swarmchoreo.core.files import check_destination
    from swarmchoreo.core.types import drone_names
    from swarmchoreo.io.planfile import plan_music_file, read_manifest, read_plan, recorded_flown
    from swarmchoreo.report.viewer import flown_marks, write_viewer
    from swarmchoreo.show import load_show

    if color_by not in ("segment", "speed"):
        error(f"--color-by must be segment or speed, not {color_by!r}")
        return ExitCode.INVALID
    read_manifest(plan_dir)  # a plan directory at all, before its viewer.html is checked
    target = check_destination(plan_dir / "viewer.html", overwrite=overwrite, directory=False)
    choreo = read_plan(plan_dir)
    song = plan_music_file(plan_dir)
    music = None if song is None else load_show(plan_dir / "show.yaml", music_file=song).music
    _say_replacing(target, overwrite)
    message("proving the plan and sampling it for the viewer ...")
    flown = recorded_flown(plan_dir)
    marks = [] if flown is None else flown_marks(flown[0], drone_names(choreo.n_drones))
    path = write_viewer(choreo, target, color_by=color_by, overwrite=overwrite, music=music,  # type: ignore[arg-type]
                        marks=marks)
    typer.echo(str(path))
    if open_browser:
        import webbrowser

        webbrowser.open(path.resolve().as_uri())
    return ExitCode.OK


@app.command()
def view(
    plan_dir: PlanDir,
    open_browser: Annotated[bool, typer.Option("--open/--no-open", help="Open the viewer in a browser.")] = False,
    color_by: Annotated[str, typer.Option("--color-by", help="segment or speed.")] = "segment",
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing DIR/viewer.html.")] = False,
) -> None:
    """Write the real-time 3D viewer (self-contained HTML, with the show's song) of a planned show to
    DIR/viewer.html: play/pause (space), scrub, speed, segments, cameras, names, and the closest pair
    while it plays.

    Refuses (exit 2) to replace an existing viewer.html unless --overwrite."""
    run(lambda: _do_view(plan_dir, open_browser, color_by, overwrite))


# -- beats ------------------------------------------------------------------------------------------
def _beats_lines(grid: Any, offset: float) -> list[str]:
    """The beat grid bar by bar: ``bar   3   4.012   4.512 ...`` (song time, s)."""
    lines = []
    downbeats = list(grid.downbeats)
    first = float(downbeats[0]) if downbeats else float(grid.beats[0])
    lead = [float(b) for b in grid.beats if b < first - 1e-9]
    if lead:
        lines.append("pickup  " + " ".join(f"{b:8.3f}" for b in lead))
    bars = [float(b) for b in grid.beats if b >= first - 1e-9]
    for k in range(0, len(bars), grid.meter):
        lines.append(f"bar {k // grid.meter + 1:3d} " + " ".join(f"{b:8.3f}" for b in bars[k:k + grid.meter]))
    return lines


def _do_beats(song: Path, show_path: Path | None, bpm: float | None, meter: int | None, out: Path | None,
              overwrite: bool, as_json: bool) -> ExitCode:
    from swarmchoreo.core.files import check_destination
    from swarmchoreo.music import beat_grid
    from swarmchoreo.music.figure import plot_beats

    offset, segments, first_beat = 0.0, [], 0.0
    if show_path is not None:
        from swarmchoreo.show import load_show

        loaded = load_show(show_path, music_file=song)
        segments = loaded.timeline()
        if loaded.spec.music is not None:
            offset = loaded.spec.music.offset
            meter = meter if meter is not None else loaded.spec.music.meter
            bpm = bpm if bpm is not None else loaded.spec.music.bpm
            first_beat = loaded.spec.music.first_beat or 0.0
    figure = out if out is not None else Path(f"{song.stem}-beats.png")
    check_destination(figure, overwrite=overwrite, directory=False)  # refused before the analysis
    message(f"finding the beats of {song} ...")
    grid = beat_grid(song, bpm=bpm, meter=4 if meter is None else meter, first_beat=first_beat)
    plot_beats(grid, figure, segments=segments, offset=offset, overwrite=overwrite)
    if as_json:
        from swarmchoreo.core.jsonio import dumps

        doc = {"song": str(song), "duration": grid.duration, "tempo": grid.tempo, "steady": grid.steady,
               "source": grid.source, "meter": grid.meter, "beats": [round(float(b), 4) for b in grid.beats],
               "downbeats": [round(float(b), 4) for b in grid.downbeats], "figure": str(figure),
               "segments": [{"name": g.name, "start": g.start + offset, "end": g.end + offset} for g in segments]}
        typer.echo(dumps(doc, indent=2))
    else:
        how = "from the given bpm" if grid.source == "bpm" else ("steady" if grid.steady else "drifting: the detected "
                                                                  "beats are used")
        typer.echo(f"song: {song} ({grid.duration:.2f} s)")
        typer.echo(f"tempo: {grid.tempo:.2f} bpm ({how}), meter {grid.meter}")
        typer.echo(f"beats: {grid.beats.size} from {grid.beats[0]:.3f} s to {grid.beats[-1]:.3f} s; "
                   f"{grid.downbeats.size} bars")
        if segments:
            typer.echo("segments (song time, s): " + ", ".join(
                f"{g.name} {g.start + offset:.3f}-{g.end + offset:.3f}" for g in segments))
        typer.echo("beat grid (song time, s):")
        for line in _beats_lines(grid, offset):
            typer.echo("  " + line)
        typer.echo(f"figure: {figure}")
    return ExitCode.OK


@app.command()
def beats(
    song: Annotated[
        Path, typer.Argument(metavar="SONG", help="Song file (WAV, FLAC, OGG or MP3).", show_default=False)
    ],
    show: Annotated[
        Path | None,
        typer.Option("--show", metavar="SHOW", help="Show file set to this song: draw its segments (and use its "
                     "music offset, meter and bpm).", show_default=False),
    ] = None,
    bpm: Annotated[
        float | None,
        typer.Option("--bpm", help="Tempo of a click-perfect track (no beat tracking).", show_default=False),
    ] = None,
    meter: Annotated[int | None, typer.Option("--meter", help="Beats per bar (default 4).", show_default=False)] = None,
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", metavar="FILE", help="Figure to write (default SONG-beats.png here).",
                     show_default=False),
    ] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="Replace an existing figure.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the beat grid as JSON.")] = False,
) -> None:
    """Find a song's tempo and beats: print the tempo and the beat grid bar by bar, and write a figure
    of the waveform with its beats (and the show's segments with --show).

    Exit 2 for a song that cannot be used (unreadable, silent, no beat)."""
    run(lambda: _do_beats(song, show, bpm, meter, out, overwrite, as_json))


# -- identify ---------------------------------------------------------------------------------------
def _do_identify(drone: str | None, log: Path | None, out: Path, overwrite: bool) -> ExitCode:
    from swarmchoreo.core.files import atomic_file, check_destination
    from swarmchoreo.report.plots import plot_bode
    from swarmchoreo.sync import identify, identify_from_log

    if (drone is None) == (log is None):
        error("give exactly one of --drone NAME (simulated tests) or --log FILE (a recorded flight)")
        return ExitCode.INVALID
    bode_path = out.with_suffix(".png")
    if bode_path == out:
        error(f"{out}: the response CSV needs a name that is not .png (its Bode plot is written beside it as .png)")
        return ExitCode.INVALID
    for target in (out, bode_path):  # both outputs are refused before the identification runs
        check_destination(target, overwrite=overwrite, directory=False)
        _say_replacing(target, overwrite)
    if log is not None:
        response = identify_from_log(log)
    else:
        from swarmchoreo.sim import simulate as simulator

        response = identify(drone=str(drone), simulator=simulator)
    with atomic_file(out, overwrite=overwrite) as tmp:
        response.to_csv(tmp)
    bode = plot_bode(response, bode_path, overwrite=overwrite)
    typer.echo(str(out))
    message(f"wrote {out} and the Bode plot {bode}")
    return ExitCode.OK


@app.command()
def identify(
    out: Annotated[
        Path, typer.Option("-o", "--out", metavar="FILE", help="Response CSV to write.", show_default=False)
    ],
    drone: Annotated[
        str | None, typer.Option("--drone", help="Identify on the simulator (e.g. cf2x_L250).", show_default=False)
    ] = None,
    log: Annotated[
        Path | None,
        typer.Option(
            "--log",
            metavar="FILE",
            help="Identify from a flight log CSV (t, drone, x_d, y_d, z_d, x, y, z).",
            show_default=False,
        ),
    ] = None,
    overwrite: Overwrite = False,
) -> None:
    """Identify the drones' closed-loop frequency response (gain and phase per axis) and write it as CSV,
    with a Bode plot PNG next to it."""
    run(lambda: _do_identify(drone, log, out, overwrite))


# -- simulate ---------------------------------------------------------------------------------------
def _tracking_lines(runs: Sequence[Any]) -> list[str]:
    base = next((r for r in runs if r.sync == "none"), None)
    lines = []
    for r in runs:
        gain = ""
        if base is not None and r is not base:
            gain = (
                f" ({base.rms['primitives'] / r.rms['primitives']:.1f}x better on primitives, "
                f"{base.rms['show'] / r.rms['show']:.1f}x on the whole show)"
            )
        lines.append(
            f"sync {r.sync:10s}: RMS tracking error {100 * r.rms['primitives']:.1f} cm on primitives, "
            f"{100 * r.rms['show']:.1f} cm whole show; simulated min separation "
            f"{r.min_separation.value:.2f} "
            f"({' and '.join(drone_name(d, r.desired_choreography.n_drones) for d in r.min_separation.drones)}){gain}"
        )
    return lines


def _do_simulate(
    plan_dir: Path, sync: str | None, response: Path | None, variation: float, seed: int, overwrite: bool,
    delay: float = 0.02, log: Path | None = None, noise: float = 0.0,
) -> ExitCode:
    from swarmchoreo.core.types import SyncMode
    from swarmchoreo.io.planfile import read_manifest
    from swarmchoreo.workflows import simulate

    read_manifest(plan_dir)  # a plan directory, or exit 2 before any work
    modes: list[SyncMode] | None = None
    if sync == "all":
        modes = list(SyncMode)
    elif sync is not None:
        try:
            mode = SyncMode.parse(sync)
        except ValueError:
            error(f"unknown sync mode {sync!r}: use none, primitives, full or all")
            return ExitCode.INVALID
        modes = [SyncMode.NONE] if mode is SyncMode.NONE else [SyncMode.NONE, mode]
    with _StageProgress() as progress:
        result = simulate(
            plan_dir, modes=modes, response=response, variation=variation, seed=seed, overwrite=overwrite,
            progress=progress, delay=delay, log=log, noise=noise,
        )
    for line in _tracking_lines(result.runs):
        message(line)
    message(f"wrote the tracking report to {result.out}")
    if log is not None:
        message(f"wrote the flight log {log} (learn from it with `swarmchoreo rehearse {plan_dir} --log {log} -o DIR`)")
    return ExitCode.OK


@app.command()
def simulate(
    plan_dir: PlanDir,
    sync: Annotated[
        str | None,
        typer.Option(
            "--sync",
            help="none, primitives, full or all (default: the plan's mode, compared with none).",
            show_default=False,
        ),
    ] = None,
    response: ResponseOpt = None,
    variation: Annotated[
        float, typer.Option("--variation", min=0.0, max=0.49, help="Per-drone parameter variation (0.1 = +/-10%), "
                            "0 to 0.49.")
    ] = 0.0,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the parameter draws (>= 0).")] = 0,
    overwrite: Overwrite = False,
    delay: Annotated[float, typer.Option("--delay", min=0.0, max=1.0, help="Setpoint delay of the simulated drones, "
                                         "s (0 to 1).")] = 0.02,
    log: Annotated[
        Path | None,
        typer.Option("--log", metavar="LOG.csv", help="Also write the flight of the plan's command as a flight log "
                     "(t, drone, x_d, y_d, z_d = commanded, x, y, z = measured), for `swarmchoreo rehearse`.",
                     show_default=False),
    ] = None,
    noise: Annotated[
        float, typer.Option("--noise", min=0.0, max=1.0, help="Measurement noise added to the log's positions, m "
                            "(e.g. 0.001; at most 1).")
    ] = 0.0,
) -> None:
    """Fly a planned show on the closed-loop Crazyflie simulator and report how well the drones track it.

    The plan's own sync mode flies exactly the command its exports write. Writes DIR/simulation/:
    tracking.json, tracking.md and figures (desired vs commanded reference vs actual, like the paper's
    Fig. 7; tracking error over time), and the simulated drones' closest approach."""
    run(lambda: _do_simulate(plan_dir, sync, response, variation, seed, overwrite, delay, log, noise))


# -- rehearse ---------------------------------------------------------------------------------------
def _do_rehearse(plan_dir: Path, log: Path, out: Path, overwrite: bool, gain: float, flown: int,
                 accept_flown: bool) -> ExitCode:
    from swarmchoreo.workflows import rehearse

    if not 0 < gain <= 1:
        error(f"--gain: the learning gain must be in (0, 1], got {gain:g}")
        return ExitCode.INVALID
    with _StageProgress() as progress:
        result = rehearse(plan_dir, log, out=out, overwrite=overwrite, gain=gain, flown=flown,
                          accept_flown=accept_flown, progress=progress)
    r = result.rehearsal
    worst_before = max((d.worst()[0] for d in r.step.drones), default=0.0)
    worst_phase = max((d.worst()[1] for d in r.step.drones), default=0.0)
    rms = [d.rms_error for d in r.tracking]
    message(f"{log}: {len(r.tracking)} drones, clock offset {r.offset:+.3f} s; RMS tracking error in the log "
            f"(flown, measured) {100 * min(rms):.1f}-{100 * max(rms):.1f} cm; worst amplitude / phase error "
            f"{100 * worst_before:.2f} % / {worst_phase:.2f} deg (measured), learned per drone "
            f"(report in {out / 'rehearsal.md'})")
    code = _verdict(out, out, result.report, made="rehearsed")
    if code is not ExitCode.OK:
        return code
    message(f"rehearsed plan proven safe: {_summary(result.report)}")
    for exp in result.exports:
        message(_export_line(exp))
    message(f"wrote {out} (fly it, log it, and rehearse again to learn more)")
    return ExitCode.OK


@app.command()
def rehearse(
    plan_dir: PlanDir,
    log: Annotated[
        Path,
        typer.Option("--log", metavar="LOG.csv", help="Flight log of the plan (t, drone, x_d, y_d, z_d = commanded, "
                     "x, y, z = measured): from `swarmchoreo simulate --log` or fly.py --log.", show_default=False),
    ],
    out: OutDir,
    overwrite: Overwrite = False,
    gain: Annotated[float, typer.Option("--gain", min=0.0, max=1.0,
                                        help="Learning gain in (0, 1]: 1 learns all the log shows.")] = 1.0,
    flown: FlownOpt = 4,
    accept_flown: AcceptFlownOpt = False,
) -> None:
    """Learn every drone's command from a flight log of a plan (a rehearsal), prove it, fly it in
    simulation and write the new plan (and the exports the plan had) to DIR.

    Each drone is identified from the log band by band (primitives and transitions) and its command
    updated by iterative learning; rehearsing the new plan's own log again converges. Exit 0 safe;
    2 invalid input (a log with gaps, missing drones, a frozen axis, or of another plan); 3 unsafe."""
    run(lambda: _do_rehearse(plan_dir, log, out, overwrite, gain, flown, accept_flown))


# -- bench ------------------------------------------------------------------------------------------
bench_app = typer.Typer(help="Benchmarks (figures printed as tables; see bench/README.md).", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


def _do_bench_transitions(
    pairs: int, drones: int, workers: int, radii: str, backend: str, assignment: str, seed: int, json_path: Path | None
) -> ExitCode:
    from swarmchoreo.benchmarks.transitions import main_cli

    def split(value: str) -> str | list[str]:
        return value if "," not in value else [v.strip() for v in value.split(",") if v.strip()]

    with _progress() as bar:
        task = bar.add_task("planning transitions", total=None)
        main_cli(
            pairs,
            drones,
            workers,
            radii=radii,
            backend=split(backend),
            assignment=split(assignment),
            seed=seed,
            json_path=json_path,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    return ExitCode.OK


@bench_app.command("transitions")
def bench_transitions(
    pairs: Annotated[int, typer.Option("--pairs", min=1, max=100_000, help="Random primitive pairs.")] = 50,
    drones: Annotated[int, typer.Option("--drones", min=2, max=10_000,
                                        help="Drones per pair (space scales with sqrt(N/25)).")] = 25,
    workers: Annotated[int, typer.Option("--workers", min=1, max=MAX_WORKERS,
                                         help="Worker processes (one core each).")] = 1,
    radii: Annotated[
        str, typer.Option("--radii", help="sim (0.14, 0.14, 0.35), exp (0.28, 0.28, 0.85) or both.")
    ] = "both",
    backend: Annotated[str, typer.Option("--backend", help="scp, ipopt, auto, all, or a comma list.")] = "auto",
    assignment: Annotated[
        str, typer.Option("--assignment", help="min-snap, euclidean, all, or a comma list.")
    ] = "min-snap",
    seed: Annotated[int, typer.Option("--seed", min=0)] = 0,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Also write the results as JSON.", show_default=False)
    ] = None,
) -> None:
    """Plan seeded random primitive pairs (as in the paper) and print success rate, median and 95th
    percentile planning time and minimum separation per radii, backend and assignment, plus the
    N = 1000 cost-matrix time and its speed-up against per-pair solves."""
    run(lambda: _do_bench_transitions(pairs, drones, workers, radii, backend, assignment, seed, json_path))


# -- demo -------------------------------------------------------------------------------------------
def _do_demo(out: Path, overwrite: bool, flown: int, scheduler: str | None = None) -> ExitCode:
    from swarmchoreo.workflows import demo

    with _StageProgress() as progress:
        result = demo(out, overwrite=overwrite, progress=progress, flown=flown, scheduler=scheduler)
    show = result.plan.show
    report = result.plan.report
    message(f"built-in show {show.name!r}: {show.n_drones} drones, {show.duration:g} s, sync {show.sync_mode}")
    for exp in result.exports:
        message(_export_line(exp))
    message(f"viewer: {result.viewer}")
    code = _verdict(Path("the built-in show"), out, report)
    if code is not ExitCode.OK:
        return code
    message(f"proven safe: {_summary(report)}")
    message(f"wrote {out} in {result.elapsed:.1f} s (open {out / 'viewer.html'} in a browser)")
    return ExitCode.OK


@app.command()
def demo(
    out: Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Output directory.")] = Path("demo-out"),
    overwrite: Overwrite = False,
    flown: FlownOpt = 4,
    scheduler: SchedulerOpt = None,
) -> None:
    """Run the built-in show end to end: the paper's one-minute 25-drone performance, planned, proven safe,
    flown in simulation, exported in every format, with report, figures and viewer."""
    run(lambda: _do_demo(out, overwrite, flown, scheduler))


# -- entry point ------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point: run the app and exit with its code; never shows a traceback
    unless ``SWARMCHOREO_DEBUG`` is set (usage errors exit 2, Ctrl-C 130)."""
    try:
        app(args=list(argv) if argv is not None else None, prog_name="swarmchoreo")
    except SystemExit:
        raise
    except BaseException as exc:  # last line of defence: no traceback for the user
        sys.exit(int(report(exc)))
    sys.exit(0)


if __name__ == "__main__":  # pragma: no cover
    main()
