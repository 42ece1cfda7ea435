"""The ``swarmchoreo`` command line: one thin subcommand per pipeline stage.

Each command parses its arguments, calls the library and maps errors to exit codes through
:func:`run`; results go to stdout, messages to stderr, and no traceback reaches the user (set
``SWARMCHOREO_DEBUG=1`` to see one). Exit codes (:class:`ExitCode`):

====  =======================================================================
0     success (for ``check``: the show is valid and every primitive is safe)
1     internal error (a bug: please report it), or an unexpected I/O failure
2     invalid input: a malformed show file, a missing file, bad arguments
3     valid but unsafe: e.g. drones of a primitive collide or leave the space
130   interrupted (Ctrl-C)
====  =======================================================================

Adding a command: write ``def _do_x(...) -> int`` that calls the library (import heavy modules
inside it, so ``swarmchoreo --help`` stays fast) and returns an :class:`ExitCode`, then register
``@app.command()`` ``def x(...): run(lambda: _do_x(...))``.
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from typer.exceptions import TyperException

if TYPE_CHECKING:
    from swarmchoreo.core.errors import ChoreoError
    from swarmchoreo.primitives.checks import PrimitiveCheck
    from swarmchoreo.show import Show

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
    """Exit code of a deliberate library error: all of them are input problems (a show, limit, file
    or option the user can fix)."""
    return ExitCode.INVALID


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


def _check_table(show: Show, checks: Sequence[PrimitiveCheck]) -> Any:
    from rich.markup import escape
    from rich.table import Table

    from swarmchoreo.primitives import checks as checks_module

    cap = getattr(checks_module, "SEPARATION_REPORT_CAP", None)  # separations are reported up to this value
    lim = show.limits
    table = Table(title=escape(f"{show.name}: {show.n_drones} drones, {show.duration:g} s"), title_justify="left")
    for header, justify in (
        ("#", "right"),
        ("primitive", "left"),
        ("kind", "left"),
        ("start-end s", "right"),
        ("drones", "right"),
        ("freq Hz", "right"),
        ("speed m/s", "right"),
        ("acc m/s2", "right"),
        ("tilt deg", "right"),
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
            mark(
                (">=" if cap is not None and c.min_separation >= cap else "") + _fmt(c.min_separation),
                c.min_separation < 1.0,
            ),
            mark(_fmt(c.box_margin), c.box_margin < 0),
            "[green]ok[/]" if c.safe else "[bold red]UNSAFE[/]",
        )
    return table


def _check_json(path: Path, show: Show, checks: Sequence[PrimitiveCheck]) -> str:
    rows = []
    for c in checks:
        rows.append(
            {
                "name": c.name,
                "n_drones": c.n_drones,
                "frequencies_hz": list(c.frequencies_hz),
                "start": c.start,
                "end": c.end,
                "min_separation": c.min_separation,
                "min_separation_sampled": c.min_separation_sampled,
                "closest_pair": None if c.closest_pair is None else list(c.closest_pair),
                "closest_time": c.closest_time,
                "peak_speed": c.peak_speed,
                "peak_acceleration": c.peak_acceleration,
                "peak_tilt_deg": c.peak_tilt_deg,
                "box_margin": c.box_margin,
                "violations": [v.message for v in c.violations],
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
        "timeline": timeline,
        "primitives": rows,
    }
    return json.dumps(doc, indent=2)


def _do_check(path: Path, as_json: bool) -> ExitCode:
    from rich.console import Console

    from swarmchoreo.show import load_show

    show = load_show(path)
    checks = show.check()
    unsafe = [c for c in checks if not c.safe]
    if as_json:
        typer.echo(_check_json(path, show, checks))
    else:
        console = Console(highlight=False, soft_wrap=False)
        if not console.is_terminal:
            console = Console(highlight=False, width=150)
        console.print(_check_table(show, checks))
        for c in unsafe:
            for v in c.violations:
                console.print(f"  {c.name}: {v.message}", markup=False)
    if unsafe:
        names = ", ".join(c.name for c in unsafe)
        message(f"{path}: valid but UNSAFE: {len(unsafe)} of {len(checks)} primitive(s) violate limits ({names})")
        return ExitCode.UNSAFE
    message(f"{path}: valid; all {len(checks)} primitive(s) are safe")
    return ExitCode.OK


@app.command()
def check(
    show: ShowArg,
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON instead of a table.")] = False,
) -> None:
    """Validate a show file and check the safety of every primitive.

    One row per primitive: drones, frequencies, peak speed/acceleration/tilt, min separation, box margin.

    Exit 0 if valid and safe, 2 if the file is invalid, 3 if valid but unsafe."""
    run(lambda: _do_check(show, as_json))


# -- preview ----------------------------------------------------------------------------------------
def _do_preview(path: Path, out_dir: Path) -> ExitCode:
    from swarmchoreo.report.preview import preview_show
    from swarmchoreo.show import load_show

    show = load_show(path)
    written = preview_show(show.primitives(), out_dir, limits=show.limits)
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
) -> None:
    """Write a PNG figure of each primitive of a show (one file per primitive, in show order)."""
    run(lambda: _do_preview(show, out))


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


def _load_show_for_plan(path: Path, sync: str | None) -> Show:
    from dataclasses import replace

    from swarmchoreo.core.errors import ShowFileError
    from swarmchoreo.show import load_show

    show = load_show(path)
    if sync is not None:
        if sync not in ("none", "primitives", "full"):
            raise ShowFileError(f"unknown sync mode {sync!r}", file="--sync", hint="use none, primitives or full")
        show = replace(show, sync_mode=sync)
    return show


def _plan(show: Show, *, response_path: Path | None, scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """Plan and verify ``show`` with progress bars; returns (choreography, response or None)."""
    from concurrent.futures import ProcessPoolExecutor

    from swarmchoreo.choreography import plan_show

    response = None
    if show.sync_mode != "none":
        from swarmchoreo.sync import FrequencyResponse, default_response

        response = FrequencyResponse.from_csv(response_path) if response_path else default_response()
    executor: Any = None
    client: Any = None
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            from swarmchoreo.core.errors import PlanningError

            raise PlanningError("--scheduler needs dask.distributed: pip install 'swarmchoreo[cluster]'") from None
        client = Client(scheduler)
        executor = client.get_executor()
    elif workers is not None:
        executor = ProcessPoolExecutor(max_workers=max(1, workers))
    try:
        with _progress() as bar:
            task = bar.add_task("planning transitions", total=None)

            def tick(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            choreo = plan_show(show, executor=executor, progress=tick, sync_response=response)
            bar.update(task, description="proving the show safe", completed=0, total=None)
            choreo.verify()
    finally:
        if client is not None:
            client.close()
        elif executor is not None:
            executor.shutdown()
    return choreo, response


def _summary(report: Any) -> str:
    sep = report.to_dict()["min_separation"]
    sep_text = f"{sep:.3f}" if isinstance(sep, float) else str(sep)
    return (
        f"min separation {sep_text}, peak speed {report.peak_speed:.2f} m/s, peak acceleration "
        f"{report.peak_acceleration:.2f} m/s^2, peak tilt {report.peak_tilt_deg:.1f} deg"
    )


def _print_violations(report: Any, limit: int = 20) -> None:
    for v in report.violations[:limit]:
        message(f"  {v.message}")
    if len(report.violations) > limit:
        message(f"  ... and {len(report.violations) - limit} more (see safety.md)")


def _do_plan(
    path: Path,
    out: Path,
    overwrite: bool,
    sync: str | None,
    response: Path | None,
    scheduler: str | None,
    workers: int | None,
) -> ExitCode:
    from swarmchoreo.core.files import check_destination
    from swarmchoreo.io.planfile import write_plan

    check_destination(out, overwrite=overwrite, directory=True, marker="manifest.json")  # before the work
    show = _load_show_for_plan(path, sync)
    choreo, resp = _plan(show, response_path=response, scheduler=scheduler, workers=workers)
    report = choreo.verify()
    write_plan(choreo, out, report=report, show_source=path, response=resp, overwrite=overwrite)
    if not report.safe:
        message(
            f"{path}: planned but UNSAFE ({len(report.violations)} violation(s)); report in {out / 'safety.md'}; "
            "no flight files written"
        )
        _print_violations(report)
        return ExitCode.UNSAFE
    message(f"{path}: planned and proven safe: {_summary(report)}")
    message(f"wrote {out} (export with `swarmchoreo export {out} --format crazyswarm|setpoints|skyc`)")
    return ExitCode.OK


@app.command()
def plan(
    show: ShowArg,
    out: OutDir,
    overwrite: Overwrite = False,
    sync: SyncOpt = None,
    response: ResponseOpt = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            metavar="ADDRESS",
            help="Plan the transitions on a Dask cluster (e.g. tcp://host:8786).",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="Local worker processes (default: one per core).", show_default=False),
    ] = None,
) -> None:
    """Plan a whole show, prove it safe and write the plan, safety report and figures to DIR.

    Exit 0 planned and safe; 2 invalid input; 3 planned but unsafe (report written, no flight files)."""
    run(lambda: _do_plan(show, out, overwrite, sync, response, scheduler, workers))


# -- export -----------------------------------------------------------------------------------------
FORMATS = ("crazyswarm", "setpoints", "skyc")


def export_plan(
    choreo: Any, fmt: str, dest: Path, *, unverified: bool, overwrite: bool, shown: Path | None = None
) -> str:
    """Write one export of a (verified or forced) choreography; returns a one-line summary naming
    ``shown`` (default ``dest``: where the user will find it)."""
    from swarmchoreo.export import write_crazyswarm, write_setpoints, write_skyc

    target = choreo.command()
    if fmt == "crazyswarm":
        cs = write_crazyswarm(target, dest, unverified=unverified, overwrite=overwrite)
        return f"crazyswarm: {shown or dest} ({len(cs.drones)} drones, max error {1000 * cs.max_error:.2f} mm)"
    if fmt == "setpoints":
        write_setpoints(target, dest, unverified=unverified, overwrite=overwrite)
        return f"setpoints: {shown or dest}"
    sk = write_skyc(target, dest, unverified=unverified, overwrite=overwrite)
    return f"skyc: {shown or dest} (max error {1000 * sk.max_error:.2f} mm)"


def _do_export(plan_dir: Path, fmt: str, out: Path | None, force: bool, overwrite: bool) -> ExitCode:
    from swarmchoreo.io.planfile import read_manifest, read_plan

    if fmt not in FORMATS:
        error(f"unknown format {fmt!r}: use one of {', '.join(FORMATS)}")
        return ExitCode.INVALID
    manifest = read_manifest(plan_dir)
    choreo = read_plan(plan_dir)
    safe = bool(manifest.get("safe")) and choreo.verify().safe
    if not safe and not force:
        error(
            f"{plan_dir}: the plan is not proven safe (see {plan_dir / 'safety.md'}); refusing to export. "
            "Pass --force to export it anyway, stamped as UNVERIFIED."
        )
        return ExitCode.UNSAFE
    dest = out or plan_dir / "exports" / (f"{choreo.name}.skyc" if fmt == "skyc" else fmt)
    dest.parent.mkdir(parents=True, exist_ok=True)
    message(export_plan(choreo, fmt, dest, unverified=not safe, overwrite=overwrite))
    if not safe:
        message("warning: exported an UNVERIFIED plan (--force)")
    return ExitCode.OK


@app.command()
def export(
    plan_dir: PlanDir,
    fmt: Annotated[str, typer.Option("--format", "-f", help="crazyswarm, setpoints or skyc.", show_default=False)],
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Destination (default: DIR/exports/...).", show_default=False)
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Export even an unsafe plan, stamped as unverified.")] = False,
    overwrite: Overwrite = False,
) -> None:
    """Export a planned show for a flight stack: Crazyswarm2 trajectories, setpoint streams or a Skybrush show.

    Refuses (exit 3) a plan that is not proven safe unless --force."""
    run(lambda: _do_export(plan_dir, fmt, out, force, overwrite))


# -- view -------------------------------------------------------------------------------------------
def _do_view(plan_dir: Path, open_browser: bool, color_by: str) -> ExitCode:
    from swarmchoreo.io.planfile import read_plan
    from swarmchoreo.report.viewer import write_viewer

    choreo = read_plan(plan_dir)
    if color_by not in ("segment", "speed"):
        error(f"--color-by must be segment or speed, not {color_by!r}")
        return ExitCode.INVALID
    path = write_viewer(choreo, plan_dir / "viewer.html", color_by=color_by, overwrite=True)  # type: ignore[arg-type]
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
) -> None:
    """Write the interactive 3D viewer (self-contained HTML) of a planned show to DIR/viewer.html."""
    run(lambda: _do_view(plan_dir, open_browser, color_by))


# -- identify ---------------------------------------------------------------------------------------
def _do_identify(drone: str | None, log: Path | None, out: Path, overwrite: bool) -> ExitCode:
    from swarmchoreo.core.files import atomic_file
    from swarmchoreo.report.plots import plot_bode
    from swarmchoreo.sync import identify, identify_from_log

    if (drone is None) == (log is None):
        error("give exactly one of --drone NAME (simulated tests) or --log FILE (a recorded flight)")
        return ExitCode.INVALID
    response = identify_from_log(log) if log is not None else identify(drone=str(drone))
    with atomic_file(out, overwrite=overwrite) as tmp:
        response.to_csv(tmp)
    bode = plot_bode(response, out.with_suffix(".png"), overwrite=True)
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
SYNC_MODES = ("none", "primitives", "full")


def simulate_plan(
    plan_dir: Path,
    modes: Sequence[str],
    *,
    response_path: Path | None,
    variation: float,
    seed: int,
    out: Path,
    overwrite: bool,
) -> list[Any]:
    """Fly the show of a plan directory on the simulator for each sync mode; write the tracking report."""
    from dataclasses import replace

    from swarmchoreo.choreography import plan_show
    from swarmchoreo.io.planfile import read_plan
    from swarmchoreo.show import load_show
    from swarmchoreo.sim.tracking import relaxed_limits, simulate_show, write_tracking_report
    from swarmchoreo.sync import FrequencyResponse, default_response

    planned = read_plan(plan_dir)
    response = (
        FrequencyResponse.from_csv(response_path)
        if response_path
        else FrequencyResponse.from_csv(plan_dir / "response.csv")
        if (plan_dir / "response.csv").is_file()
        else default_response()
    )
    if planned.sync == "none":
        desired = planned
    else:  # the motion the audience should see: the same show planned without compensation
        show = load_show(plan_dir / "show.yaml")
        desired = plan_show(replace(show, sync_mode="none"))
    # Compensated references are commands, not motions: checked against the drone's physical limits,
    # with a little room below the floor for the phase lead of a fully inverted landing.
    limits = relaxed_limits(desired.limits, margin=0.1)
    runs = []
    with _progress() as bar:
        task = bar.add_task("simulating", total=len(modes))
        for mode in modes:
            bar.update(task, description=f"simulating (sync {mode})")
            runs.append(
                simulate_show(
                    desired,
                    sync=mode,  # type: ignore[arg-type]
                    response=response,
                    variation=variation,
                    seed=seed,
                    limits=limits,
                )
            )
            bar.advance(task)
    write_tracking_report(runs, out, overwrite=overwrite)
    return runs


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
            f"{r.min_separation.value:.2f}{gain}"
        )
    return lines


def _do_simulate(
    plan_dir: Path, sync: str | None, response: Path | None, variation: float, seed: int, overwrite: bool
) -> ExitCode:
    from swarmchoreo.io.planfile import read_manifest

    manifest = read_manifest(plan_dir)
    mode = sync or manifest.get("sync", "none")
    if mode not in (*SYNC_MODES, "all"):
        error(f"unknown sync mode {mode!r}: use none, primitives, full or all")
        return ExitCode.INVALID
    modes = list(SYNC_MODES) if mode == "all" else ["none"] if mode == "none" else ["none", mode]
    out = plan_dir / "simulation"
    runs = simulate_plan(
        plan_dir, modes, response_path=response, variation=variation, seed=seed, out=out, overwrite=overwrite
    )
    for line in _tracking_lines(runs):
        message(line)
    message(f"wrote the tracking report to {out}")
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
        float, typer.Option("--variation", help="Per-drone parameter variation (0.1 = +/-10%).")
    ] = 0.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the parameter draws.")] = 0,
    overwrite: Overwrite = False,
) -> None:
    """Fly a planned show on the closed-loop Crazyflie simulator and report how well the drones track it.

    Writes DIR/simulation/: tracking.json, tracking.md and figures (desired vs compensated reference vs
    actual, like the paper's Fig. 7; tracking error over time), and the simulated drones' closest approach."""
    run(lambda: _do_simulate(plan_dir, sync, response, variation, seed, overwrite))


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
    pairs: Annotated[int, typer.Option("--pairs", help="Random primitive pairs.")] = 50,
    drones: Annotated[int, typer.Option("--drones", help="Drones per pair (space scales with sqrt(N/25)).")] = 25,
    workers: Annotated[int, typer.Option("--workers", help="Worker processes (one core each).")] = 1,
    radii: Annotated[
        str, typer.Option("--radii", help="sim (0.14, 0.14, 0.35), exp (0.28, 0.28, 0.85) or both.")
    ] = "both",
    backend: Annotated[str, typer.Option("--backend", help="scp, ipopt, auto, all, or a comma list.")] = "auto",
    assignment: Annotated[
        str, typer.Option("--assignment", help="min-snap, euclidean, all, or a comma list.")
    ] = "min-snap",
    seed: Annotated[int, typer.Option("--seed")] = 0,
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Also write the results as JSON.", show_default=False)
    ] = None,
) -> None:
    """Plan seeded random primitive pairs (as in the paper) and print success rate, median and 95th
    percentile planning time and minimum separation per radii, backend and assignment, plus the
    N = 1000 cost-matrix time and its speed-up against per-pair solves."""
    run(lambda: _do_bench_transitions(pairs, drones, workers, radii, backend, assignment, seed, json_path))


# -- demo -------------------------------------------------------------------------------------------
def builtin_show_path() -> Any:
    from importlib import resources

    return resources.files("swarmchoreo") / "data" / "paper_performance.yaml"


def _do_demo(out: Path, overwrite: bool) -> ExitCode:
    import time
    from importlib import resources

    from swarmchoreo.core.files import check_destination
    from swarmchoreo.io.planfile import write_plan
    from swarmchoreo.report.viewer import write_viewer

    started = time.perf_counter()
    check_destination(out, overwrite=overwrite, directory=True, marker="manifest.json")  # before the work
    with resources.as_file(builtin_show_path()) as show_path:
        show = _load_show_for_plan(show_path, None)
        message(f"built-in show {show.name!r}: {show.n_drones} drones, {show.duration:g} s")
        choreo, response = _plan(show, response_path=None, scheduler=None, workers=None)
        report = choreo.verify()
        lines: list[str] = []

        def extras(tmp: Path) -> None:
            if report.safe:
                (tmp / "exports").mkdir()
                for fmt, name in (
                    ("crazyswarm", "crazyswarm"),
                    ("setpoints", "setpoints"),
                    ("skyc", f"{choreo.name}.skyc"),
                ):
                    lines.append(
                        export_plan(
                            choreo,
                            fmt,
                            tmp / "exports" / name,
                            unverified=False,
                            overwrite=False,
                            shown=out / "exports" / name,
                        )
                    )
            write_viewer(choreo, tmp / "viewer.html")
            lines.append(f"viewer: {out / 'viewer.html'}")

        write_plan(
            choreo, out, report=report, show_source=show_path, response=response, overwrite=overwrite, extra=extras
        )
    for line in lines:
        message(line)
    if report.safe:
        runs = simulate_plan(
            out, SYNC_MODES, response_path=None, variation=0.0, seed=0, out=out / "simulation", overwrite=True
        )
        for line in _tracking_lines(runs):
            message(line)
        message(f"simulation report: {out / 'simulation' / 'tracking.md'}")
    elapsed = time.perf_counter() - started
    if not report.safe:
        message(f"the built-in show is NOT proven safe: see {out / 'safety.md'}")
        _print_violations(report)
        return ExitCode.UNSAFE
    message(f"proven safe: {_summary(report)}")
    message(f"wrote {out} in {elapsed:.1f} s (open {out / 'viewer.html'} in a browser)")
    return ExitCode.OK


@app.command()
def demo(
    out: Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Output directory.")] = Path("demo-out"),
    overwrite: Overwrite = False,
) -> None:
    """Run the built-in show end to end: the paper's one-minute 25-drone performance, planned, proven safe,
    exported in all three formats, with report, figures and viewer."""
    run(lambda: _do_demo(out, overwrite))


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
