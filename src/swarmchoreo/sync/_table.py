"""The small CSV dialect of frequency responses and flight logs: ``#`` comment lines, one header
line naming the columns (any order, case-insensitive, extra columns ignored), then data rows. Every
problem is a :class:`~swarmchoreo.core.errors.LogFormatError` naming the file and the line.

The file is opened by :func:`swarmchoreo.core.inputs.open_input` (regular files only, at most the
caller's cap) and read line by line: UTF-8, a leading byte-order mark accepted (``utf-8-sig``),
lines ending in ``\\n``, ``\\r\\n`` or ``\\r``. The rows are kept by column, compactly (a
:class:`Table`): numeric columns as float64 arrays, text columns as codes into their distinct
values, the file line of every row as an int64 array, about ``8 x numeric + 4 x text + 8`` bytes a
row whatever the file's size, instead of Python objects per row.
"""

from __future__ import annotations

import csv
import math
from array import array
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from swarmchoreo.core.errors import LogFormatError
from swarmchoreo.core.inputs import InputFile, describe_size, open_input
from swarmchoreo.core.types import FloatArray

Row = tuple[int, dict[str, str], dict[str, float]]
"""(line number, text fields by column, finite numeric fields by column): one row of a small table."""

MAX_LINE_BYTES = 64 * 1024
"""Longest line of a table file read, bytes (a data row of a response or a log is under 200)."""

_FIRST_ESTIMATE = 1024  # rows read before the first memory estimate (then each time the rows double)


@dataclass(frozen=True, eq=False)
class TextColumn:
    """A text column of a :class:`Table`: ``codes`` (R,) int32 indices into ``levels``, its distinct
    values in order of first appearance (stripped of surrounding spaces)."""

    codes: NDArray[np.int32]
    levels: tuple[str, ...]

    def __getitem__(self, row: int) -> str:
        return self.levels[int(self.codes[row])]

    def __len__(self) -> int:
        return int(self.codes.size)


@dataclass(frozen=True, eq=False)
class Table:
    """The data rows of a table file, by column: ``path``; ``lines`` (R,) the 1-based file line of
    each row; ``numbers`` a float64 (R,) array per numeric column (every value finite); ``texts`` a
    :class:`TextColumn` per other column read (an optional column absent from the header is absent
    here); ``comments`` the comment lines without ``#``."""

    path: Path
    lines: NDArray[np.int64]
    numbers: Mapping[str, FloatArray]
    texts: Mapping[str, TextColumn]
    comments: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.lines.size)

    def row(self, i: int) -> Row:
        """Row ``i`` as (line, text fields, numeric fields): for the small tables of responses."""
        return (int(self.lines[i]), {c: col[i] for c, col in self.texts.items()},
                {c: float(v[i]) for c, v in self.numbers.items()})

    def rows(self, indices: Sequence[int] | NDArray[np.intp] | None = None) -> Iterator[Row]:
        """The rows ``indices`` (all by default) as :meth:`row` gives them, one at a time."""
        for i in range(len(self)) if indices is None else indices:
            yield self.row(int(i))


def read_table(
    path: str | Path,
    columns: Sequence[str],
    *,
    numeric: Sequence[str],
    what: str,
    max_bytes: int,
    optional: Sequence[str] = (),
    memory_budget: int | None = None,
    extra_bytes_per_row: int = 0,
) -> Table:
    """Read the table file ``path`` (module docstring) into a :class:`Table`.

    ``columns`` must all appear in the header; ``optional`` ones are read when they do; ``numeric``
    ones (a subset of ``columns``) must parse as finite floats, the others are kept as text.
    ``what`` names the file's kind in messages (e.g. "flight log"); ``max_bytes`` is the largest file
    read. With ``memory_budget`` (bytes) a file whose rows would take more memory than that is
    refused while it is read, from the estimate of its rows (its size over the length of the rows
    read so far) times the table's bytes per row plus ``extra_bytes_per_row`` (what the caller keeps
    per row besides). Every problem is a LogFormatError naming the file (and the line)."""
    p = Path(path)
    header: list[str] | None = None
    width = 0
    num_cols: list[tuple[str, int, array[float]]] = []
    text_cols: list[tuple[str, int, array[int], dict[str, int]]] = []
    lines: array[int] = array("q")
    comments: list[str] = []
    lineno = 0
    consumed = 0
    next_estimate = _FIRST_ESTIMATE
    finite = math.isfinite

    def refuse(message: str) -> LogFormatError:
        return LogFormatError(message)

    try:
        handle = open_input(p, what=what, max_bytes=max_bytes, error=refuse)
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    with handle:
        size = handle.size
        for raw in _physical_lines(handle, p, what):
            lineno += 1
            consumed += len(raw) + 1
            try:
                line = raw.decode("utf-8-sig" if lineno == 1 else "utf-8")
            except UnicodeDecodeError:
                raise LogFormatError(f"{p}:{lineno}: the {what} is not UTF-8 text") from None
            stripped = line.strip()
            if not stripped:
                continue
            if stripped[0] == "#":
                comments.append(stripped[1:].strip())
                continue
            if '"' in stripped:
                try:
                    fields = next(csv.reader([stripped]))
                except (csv.Error, StopIteration) as exc:
                    raise LogFormatError(f"{p}:{lineno}: malformed CSV: {exc}") from None
            else:
                fields = stripped.split(",")
            if header is None:
                header = [c.strip().lower() for c in fields]
                missing = [c for c in columns if c not in header]
                if missing:
                    raise LogFormatError(
                        f"{p}:{lineno}: missing column(s) {', '.join(missing)} in the header "
                        f"(need {', '.join(columns)}; got {', '.join(c.strip() for c in fields)})"
                    )
                width = len(header)
                read = [c for c in dict.fromkeys((*columns, *optional)) if c in header]
                num_cols = [(c, header.index(c), array("d")) for c in read if c in numeric]
                text_cols = [(c, header.index(c), array("i"), {}) for c in read if c not in numeric]
                continue
            if len(fields) != width:
                raise LogFormatError(f"{p}:{lineno}: expected {width} fields, got {len(fields)}")
            for c, i, values in num_cols:
                text = fields[i]
                try:
                    v = float(text)
                except ValueError:
                    raise LogFormatError(f"{p}:{lineno}: column {c} is not a number: {text.strip()!r}") from None
                if not finite(v):
                    raise LogFormatError(f"{p}:{lineno}: column {c} must be finite, got {text.strip()!r}")
                values.append(v)
            for _, i, codes, levels in text_cols:
                text = fields[i].strip()
                code = levels.get(text)
                if code is None:
                    code = levels[text] = len(levels)
                codes.append(code)
            lines.append(lineno)
            if memory_budget is not None and len(lines) >= next_estimate:
                next_estimate *= 2
                _check_memory(p, what, len(lines), consumed, size, memory_budget,
                              _row_bytes(num_cols, text_cols) + extra_bytes_per_row)
    if header is None:
        raise LogFormatError(f"{p}: empty {what} (no header line {','.join(columns)})")
    if not lines:
        raise LogFormatError(f"{p}: the {what} has a header but no data rows")
    if memory_budget is not None:
        _check_memory(p, what, len(lines), size, size, memory_budget,
                      _row_bytes(num_cols, text_cols) + extra_bytes_per_row)
    numbers = {c: np.frombuffer(values, dtype=np.float64) for c, _, values in num_cols}
    texts = {c: TextColumn(codes=np.frombuffer(codes, dtype=np.int32), levels=tuple(levels))
             for c, _, codes, levels in text_cols}
    return Table(path=p, lines=np.frombuffer(lines, dtype=np.int64), numbers=numbers, texts=texts,
                 comments=tuple(comments))


def _physical_lines(handle: InputFile, p: Path, what: str) -> Iterator[bytes]:
    """The lines of ``handle`` without their line ends (``\\n``, ``\\r\\n`` or a lone ``\\r``),
    refusing one longer than :data:`MAX_LINE_BYTES`."""
    lineno = 0
    while True:
        raw = handle.readline(MAX_LINE_BYTES + 1)
        if not raw:
            return
        lineno += 1
        if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
            raise LogFormatError(f"{p}:{lineno}: a line longer than {MAX_LINE_BYTES} bytes: this is not "
                                 f"{'an' if what[:1] in 'aeiou' else 'a'} {what}")
        body = raw[:-1] if raw.endswith(b"\n") else raw
        if body.endswith(b"\r"):
            body = body[:-1]
        if b"\r" in body:  # old Mac line ends: one line per \r
            parts = body.split(b"\r")
            lineno += len(parts) - 1
            yield from parts
            continue
        yield body


def _row_bytes(num_cols: Sequence[object], text_cols: Sequence[object]) -> int:
    """Memory of one row of a table: 8 bytes a number, 4 a text code, 8 its line number."""
    return 8 * len(num_cols) + 4 * len(text_cols) + 8


def _check_memory(p: Path, what: str, rows: int, consumed: int, size: int, budget: int, per_row: int) -> None:
    """Refuse the file when ``rows`` rows read from ``consumed`` of its ``size`` bytes announce more
    than ``budget`` bytes of memory at ``per_row`` bytes a row."""
    estimate_rows = rows if consumed >= size else math.ceil(rows * size / max(consumed, 1))
    need = estimate_rows * per_row
    if need > budget:
        raise LogFormatError(
            f"{p}: the {what} would take about {describe_size(need)} of memory once read ({estimate_rows:,} rows "
            f"{'counted' if consumed >= size else 'estimated from its ' + describe_size(size)}, {per_row} bytes "
            f"each), more than the {describe_size(budget)} budget for {'an' if what[:1] in 'aeiou' else 'a'} {what}; "
            "split it (by drone or by time) into smaller logs"
        )
