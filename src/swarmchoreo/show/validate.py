"""Validate parsed show data against :class:`~swarmchoreo.show.model.ShowSpec`, turning pydantic's
errors into one :class:`~swarmchoreo.core.errors.ShowFileError` that names the file, the field path
(``sequence[2].wave.modes[0].mu``, indices from 0), the line and, where obvious, the fix (for an
unknown key, the closest valid key)."""

from __future__ import annotations

import difflib
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ValidationError

from swarmchoreo.core.errors import ShowFileError
from swarmchoreo.show.loader import LineMap, format_path
from swarmchoreo.show.model import (
    ENTRY_KINDS,
    MAX_DRONES,
    MAX_SHOW_SECONDS,
    SHOW_VERSION,
    ShowSpec,
    SpecError,
)

# Hints for range errors, by the name of the field.
_RANGE_HINTS: dict[str, str] = {
    "drones": f"a show has between 1 and {MAX_DRONES} drones",
    "duration": f"durations are seconds, positive and at most {MAX_SHOW_SECONDS / 3600:g} h",
    "mu": "wave mode indices (mu1, mu2) are integers starting at 1",
    "radii": "collision radii are positive distances in metres",
    "tempo": "tempo is in beats per minute",
    "hz": "frequencies are in Hz (cycles per second); quadrotors follow a few Hz at most",
    "rad_s": "angular frequencies are in rad/s",
}


def _members(tp: Any) -> list[Any]:
    """Strip Annotated and Optional; return the remaining alternatives."""
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        out: list[Any] = []
        for arg in typing.get_args(tp):
            if arg is not type(None):
                out.extend(_members(arg))
        return out
    return [tp]


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _tag_of(model: type[BaseModel]) -> str | None:
    field = model.model_fields.get("type")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    return str(args[0]) if args else None


def resolve_loc(loc: tuple[int | str, ...]) -> tuple[tuple[int | str, ...], type[BaseModel] | None]:
    """Map a pydantic error location onto the file's field path (dropping discriminator tags) and
    return the model that holds the last key (for suggestions), if known."""
    path: list[int | str] = []
    current: list[Any] = [ShowSpec]
    holder: type[BaseModel] | None = None
    for item in loc:
        models = [m for m in current if _is_model(m)]
        if isinstance(item, str) and len(models) > 1:
            tagged = [m for m in models if _tag_of(m) == item]
            if tagged:  # the discriminator tag pydantic inserts for a tagged union
                current = [tagged[0]]
                continue
        if isinstance(item, str) and len(models) == 1:
            holder = models[0]
            path.append(item)
            field = holder.model_fields.get(item)
            current = _members(field.annotation) if field is not None else []
            continue
        path.append(item)
        if isinstance(item, int):
            nxt: list[Any] = []
            for m in current:
                if typing.get_origin(m) in (list, tuple):
                    nxt.extend(_members(typing.get_args(m)[0]))
            current = nxt
        else:
            current = []
    return tuple(path), holder


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, float) and not math.isfinite(value):
        return f"{value} (not finite)"
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def _suggest(word: str, choices: list[str]) -> str | None:
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if close:
        return f"did you mean `{close[0]}`?"
    return f"valid keys here: {', '.join(choices)}" if choices else None


def _message(
    err: Mapping[str, Any], path: tuple[int | str, ...], holder: type[BaseModel] | None
) -> tuple[str, str | None]:
    hint: str | None = None
    kind = err["type"]
    value = err.get("input")
    ctx = err.get("ctx") or {}
    last = next((p for p in reversed(path) if isinstance(p, str)), "")
    if kind == "extra_forbidden":
        choices = list(holder.model_fields) if holder is not None else []
        if holder is not None and holder.__name__ == "SequenceEntry":
            choices = list(ENTRY_KINDS)
        return f"unknown key `{path[-1]}`", _suggest(str(path[-1]), choices)
    if kind == "missing":
        return f"missing required key `{path[-1]}`", None
    if kind == "union_tag_invalid":
        tags = re.findall(r"'([^']*)'", str(ctx.get("expected_tags", "")))
        tag = str(ctx.get("tag", ""))
        close = difflib.get_close_matches(tag, tags, n=1, cutoff=0.5)
        hint = f"did you mean `{close[0]}`?" if close else f"valid types: {', '.join(tags)}"
        return f"unknown layout type `{tag}`", hint
    if kind == "union_tag_not_found":
        return "missing required key `type`", "a layout names its kind, e.g. `type: grid`"
    if kind in ("model_attributes_type", "model_type", "dict_type"):
        hint = None
        if last in ("frequency", "rate") and isinstance(value, int | float) and not isinstance(value, bool):
            hint = f"name the unit: `{{hz: {value}}}`, `{{beats: {value}}}` or `{{rad_s: {value}}}`"
        return f"expected a mapping (key: value pairs), got {_describe(value)}", hint
    if kind in ("list_type", "tuple_type"):
        return f"expected a list, got {_describe(value)}", None
    if kind in ("too_short", "too_long"):
        lo, hi, n = ctx.get("min_length"), ctx.get("max_length"), ctx.get("actual_length")
        if (lo if kind == "too_short" else hi) in (2, 3):  # the only such lists are 2- and 3-vectors
            want = f"exactly {lo or hi}"
        elif kind == "too_short":
            want = f"at least {lo}"
        else:
            want = f"at most {hi}"
        return f"expected {want} item{'' if want.endswith(' 1') else 's'}, got {n}", _RANGE_HINTS.get(last)
    if kind == "finite_number":
        return f"must be a finite number, got {_describe(value)}", None
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {_describe(value)}", None
    if kind in ("float_type", "float_parsing"):
        hint = None
        if isinstance(value, str):
            try:
                float(value)
                hint = "remove the quotes" if not re.fullmatch(r"[-+]?\d+(\.\d*)?[eE][-+]?\d+", value) else \
                    "YAML reads exponents without a dot as text: write e.g. 1.0e3"
            except ValueError:
                pass
        return f"expected a number, got {_describe(value)}", hint
    if kind in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {_describe(value)}", None
    if kind in ("string_type", "str_type"):
        return f"expected text, got {_describe(value)}", None
    if kind in ("string_too_short", "string_too_long"):
        return str(err["msg"]).replace("String should", "text should"), None
    if kind == "literal_error":
        if last == "version":
            return (f"unsupported format version {value!r}",
                    f"this swarmchoreo reads `version: {SHOW_VERSION}` show files")
        hint = "YAML reads on/off/yes/no as true/false: quote the word" if isinstance(value, bool) else None
        return f"got {_describe(value)}, expected {ctx.get('expected', 'one of the listed values')}", hint
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values())) if ctx else "?"
        return f"must be {op} {bound}, got {_describe(value)}", _RANGE_HINTS.get(last)
    if kind == "value_error":
        exc = ctx.get("error")
        value_hint = exc.hint if isinstance(exc, SpecError) else None
        return str(exc) if exc is not None else str(err["msg"]), value_hint
    msg = str(err["msg"])
    return msg[:1].lower() + msg[1:], None


def _sort_key(item: tuple[bool, int | None, int]) -> tuple[bool, int, int]:
    """Precise problems first (a missing key only knows its parent's line), then in file order."""
    missing, line, order = item
    return (missing, line if line is not None else 1 << 30, order)


def validate_spec(data: Any, lines: LineMap, *, file: str) -> ShowSpec:
    """Validate parsed YAML ``data`` into a :class:`ShowSpec` or raise :class:`ShowFileError` for the
    first problem in file order (the message says how many more were found)."""
    if not isinstance(data, dict):
        raise ShowFileError(
            f"the top level must be a mapping of show settings, got {_describe(data)}",
            file=file, line=lines.line(()), hint=f"a show starts with `version: {SHOW_VERSION}`",
        )
    if "version" not in data:
        raise ShowFileError("missing required key `version`", file=file, field="version", line=lines.line(()),
                            hint=f"add `version: {SHOW_VERSION}` as the first line")
    if data["version"] != SHOW_VERSION or isinstance(data["version"], bool):
        raise ShowFileError(f"unsupported format version {data['version']!r}", file=file, field="version",
                            line=lines.line(("version",)),
                            hint=f"this swarmchoreo reads `version: {SHOW_VERSION}` show files")
    try:
        return ShowSpec.model_validate(data)
    except ValidationError as exc:
        problems: list[tuple[tuple[bool, int | None, int], ShowFileError]] = []
        for order, err in enumerate(exc.errors()):
            path, holder = resolve_loc(tuple(err["loc"]))
            message, hint = _message(err, path, holder)
            ctx_err = (err.get("ctx") or {}).get("error")
            if isinstance(ctx_err, SpecError) and ctx_err.key:
                field_path = (*path, ctx_err.key)
            else:
                field_path = path
            line = lines.line(path)
            located = ShowFileError(message, file=file, field=format_path(field_path) or None, line=line, hint=hint)
            problems.append(((err["type"] == "missing", line, order), located))
        problems.sort(key=lambda p: _sort_key(p[0]))
        first = problems[0][1]
        if len(problems) > 1:
            more = len(problems) - 1
            first = ShowFileError(f"{first.message} [and {more} more problem{'s' if more > 1 else ''}]",
                                  file=first.file, field=first.field, line=first.line, hint=first.hint)
        raise first from None
