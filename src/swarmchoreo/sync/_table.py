"""The small CSV dialect of frequency responses and flight logs: ``#`` comment lines, one header
line naming the columns (any order, case-insensitive, extra columns ignored), then data rows. Every
problem is a :class:`~swarmchoreo.core.errors.LogFormatError` naming the file and the line."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

from swarmchoreo.core.errors import LogFormatError

Row = tuple[int, dict[str, str], dict[str, float]]
"""(line number, text fields by column, finite numeric fields by column)."""


def read_table(
    path: str | Path, columns: Sequence[str], *, numeric: Sequence[str], what: str, optional: Sequence[str] = ()
) -> tuple[list[Row], list[str]]:
    """Read ``path``: returns its data rows and its comment lines (without ``#``).

    ``columns`` must all appear in the header; ``optional`` ones are read when they do (text, absent
    from the rows' fields otherwise); ``numeric`` ones must parse as finite floats. ``what`` names the
    file's kind in messages (e.g. "flight log")."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise LogFormatError(f"{p}: the {what} is not UTF-8 text") from None
    header: list[str] | None = None
    cols: dict[str, int] = {}
    rows: list[Row] = []
    comments: list[str] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            comments.append(stripped[1:].strip())
            continue
        fields = [c.strip() for c in next(csv.reader([line]))]
        if header is None:
            header = [c.lower() for c in fields]
            missing = [c for c in columns if c not in header]
            if missing:
                raise LogFormatError(
                    f"{p}:{lineno}: missing column(s) {', '.join(missing)} in the header "
                    f"(need {', '.join(columns)}; got {', '.join(fields)})"
                )
            cols = {c: header.index(c) for c in (*columns, *optional) if c in header}
            continue
        if len(fields) != len(header):
            raise LogFormatError(f"{p}:{lineno}: expected {len(header)} fields, got {len(fields)}")
        texts = {c: fields[i] for c, i in cols.items()}
        values: dict[str, float] = {}
        for c in numeric:
            raw = texts[c]
            try:
                v = float(raw)
            except ValueError:
                raise LogFormatError(f"{p}:{lineno}: column {c} is not a number: {raw!r}") from None
            if not math.isfinite(v):
                raise LogFormatError(f"{p}:{lineno}: column {c} must be finite, got {raw!r}")
            values[c] = v
        rows.append((lineno, texts, values))
    if header is None:
        raise LogFormatError(f"{p}: empty {what} (no header line {','.join(columns)})")
    if not rows:
        raise LogFormatError(f"{p}: the {what} has a header but no data rows")
    return rows, comments
