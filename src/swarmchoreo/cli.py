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
    from swarmchoreo.errors import ChoreoError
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
    from swarmchoreo.errors import ChoreoError, ShowFileError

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
        error(str(exc))
        return _choreo_exit_code(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        error(f"{where}{exc.strerror or exc}")
        user_fixable = (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError, FileExistsError)
        return ExitCode.INVALID if isinstance(exc, user_fixable) else ExitCode.INTERNAL
    text = str(exc).splitlines()[0] if str(exc) else ""
    error(f"internal error: {type(exc).__name__}{': ' + text if text else ''}"
          + ("" if _debug() else f" (set {DEBUG_ENV}=1 for a traceback)"))
    return ExitCode.INTERNAL


def _choreo_exit_code(exc: ChoreoError) -> ExitCode:
    """Exit code of a deliberate library error: all of them are input problems today."""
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
        bool, typer.Option("--version", help="Print the version and exit.", callback=_version_callback,
                           is_eager=True)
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
        ("#", "right"), ("primitive", "left"), ("kind", "left"), ("start-end s", "right"), ("drones", "right"),
        ("freq Hz", "right"), ("speed m/s", "right"), ("acc m/s2", "right"), ("tilt deg", "right"),
        ("min sep", "right"), ("box m", "right"), ("verdict", "left"),
    ):
        table.add_column(header, justify=justify)  # type: ignore[arg-type]

    def mark(text: str, bad: bool) -> str:
        return f"[bold red]{text}[/]" if bad else text

    kinds = [seg.primitive or "" for seg in show.timeline() if seg.kind == "primitive"]
    for k, (c, kind) in enumerate(zip(checks, kinds, strict=True), start=1):
        tilt_bad = lim.max_tilt_deg is not None and c.peak_tilt_deg > lim.max_tilt_deg
        table.add_row(
            str(k), escape(c.name), kind, f"{c.start:g}-{c.end:g}", str(c.n_drones),
            ", ".join(f"{f:.3g}" for f in c.frequencies_hz) or "-",
            mark(_fmt(c.peak_speed), c.peak_speed > lim.max_velocity),
            mark(_fmt(c.peak_acceleration), c.peak_acceleration > lim.max_acceleration),
            mark(_fmt(c.peak_tilt_deg, 1), tilt_bad),
            mark((">=" if cap is not None and c.min_separation >= cap else "") + _fmt(c.min_separation),
                 c.min_separation < 1.0),
            mark(_fmt(c.box_margin), c.box_margin < 0),
            "[green]ok[/]" if c.safe else "[bold red]UNSAFE[/]",
        )
    return table


def _check_json(path: Path, show: Show, checks: Sequence[PrimitiveCheck]) -> str:
    rows = []
    for c in checks:
        rows.append({
            "name": c.name, "n_drones": c.n_drones, "frequencies_hz": list(c.frequencies_hz), "start": c.start,
            "end": c.end, "min_separation": c.min_separation, "min_separation_sampled": c.min_separation_sampled,
            "closest_pair": None if c.closest_pair is None else list(c.closest_pair),
            "closest_time": c.closest_time, "peak_speed": c.peak_speed, "peak_acceleration": c.peak_acceleration,
            "peak_tilt_deg": c.peak_tilt_deg, "box_margin": c.box_margin, "violations": list(c.violations),
            "safe": c.safe,
        })
    timeline = [{"name": s.name, "kind": s.kind, "start": s.start, "end": s.end} for s in show.timeline()]
    doc = {"show": str(path), "name": show.name, "drones": show.n_drones, "duration": show.duration,
           "safe": all(c.safe for c in checks), "timeline": timeline, "primitives": rows}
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
                console.print(f"  {c.name}: {v}", markup=False)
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
    from swarmchoreo.show import load_show
    from swarmchoreo.viz.preview import preview_show

    show = load_show(path)
    written = preview_show(show.primitives(), out_dir, limits=show.limits)
    for p in written:
        typer.echo(str(p))
    message(f"wrote {len(written)} figure(s) to {out_dir}")
    return ExitCode.OK


@app.command()
def preview(
    show: ShowArg,
    out: Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Directory for the PNG figures "
                                      "(created if needed).", show_default=False)],
) -> None:
    """Write a PNG figure of each primitive of a show (one file per primitive, in show order)."""
    run(lambda: _do_preview(show, out))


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
