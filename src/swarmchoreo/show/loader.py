"""Safe YAML reading with line numbers for every mapping key and sequence item.

:func:`read_yaml` turns the text of a show file into plain Python data (dicts with string keys,
lists, and the scalars of YAML's safe schema) plus a :class:`LineMap` from field paths such as
``("sequence", 2, "wave", "modes")`` to 1-based line numbers, so later validation errors can point
at the offending line.

Safety: only the tags of the YAML safe schema are accepted (``!!python/...`` and any custom tag
are refused, so a show file never executes code); anchors and aliases are allowed, but the fully
expanded document must stay below :data:`MAX_NODES` nodes (the "billion laughs" document is
refused before anything is built), recursive aliases and nesting deeper than :data:`MAX_DEPTH`
are refused, duplicate keys are an error, and the file must be a single document of at most
:data:`MAX_FILE_BYTES` bytes of UTF-8 text.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from swarmchoreo.core.errors import ShowFileError
from swarmchoreo.core.inputs import MAX_SHOW_BYTES, read_input

MAX_FILE_BYTES = MAX_SHOW_BYTES
"""Largest show file accepted, bytes (:data:`swarmchoreo.core.inputs.MAX_SHOW_BYTES`)."""

MAX_NODES = 1_000_000
"""Largest number of YAML nodes after expanding every alias."""

MAX_DEPTH = 64
"""Deepest nesting of mappings and sequences accepted."""

MAX_NUMBER_CHARS = 100
"""Longest number literal accepted (Python refuses to convert integers of more than 4300 digits)."""

PathKey = tuple[str | int, ...]

_STR = "tag:yaml.org,2002:str"
_MAP = "tag:yaml.org,2002:map"
_SEQ = "tag:yaml.org,2002:seq"
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_MERGE = "tag:yaml.org,2002:merge"
_SAFE_SCALARS = frozenset(
    "tag:yaml.org,2002:" + t for t in ("null", "bool", "int", "float", "str", "binary", "timestamp")
)


class LineMap:
    """Line numbers (1-based) of the fields of a parsed document, keyed by field path."""

    def __init__(self, lines: dict[PathKey, int] | None = None) -> None:
        self._lines: dict[PathKey, int] = dict(lines or {})

    def __setitem__(self, path: PathKey, line: int) -> None:
        self._lines.setdefault(path, line)

    def exact(self, path: Iterable[str | int]) -> int | None:
        """The line of exactly this path, or ``None``."""
        return self._lines.get(tuple(path))

    def line(self, path: Iterable[str | int]) -> int | None:
        """The line of the longest prefix of ``path`` that was in the file (e.g. the parent mapping of
        a missing key), or ``None`` for an empty map."""
        key = tuple(path)
        while key:
            if key in self._lines:
                return self._lines[key]
            key = key[:-1]
        return self._lines.get(())


def format_path(path: Iterable[str | int]) -> str:
    """``("sequence", 2, "wave", "modes", 0)`` -> ``"sequence[2].wave.modes[0]"``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


class _LineLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, used to compose the node graph and construct safe scalars only; the
    containers are built by :func:`_build` so that line numbers and limits are tracked."""


def _line_of(text: str, position: int) -> int:
    return text.count("\n", 0, max(position, 0)) + 1


def _decode(data: bytes, file: str) -> str:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ShowFileError(
            f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})",
            file=file, line=line, hint="a show file is a YAML text file; is this the right file?",
        ) from None
    if "\x00" in text:
        raise ShowFileError(
            "contains NUL characters: this is a binary file, not YAML",
            file=file, line=_line_of(text, text.index("\x00")), hint="a show file is a YAML text file",
        )
    return text


def _yaml_error(exc: yaml.YAMLError, text: str, file: str) -> ShowFileError:
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        context = exc.context or ""
        if context and exc.context_mark is not None and exc.problem_mark is not None \
                and exc.context_mark.line != exc.problem_mark.line:
            context += f" (started at line {exc.context_mark.line + 1})"
        parts = [p for p in (context, exc.problem) if p]
        message = "YAML syntax error: " + ("; ".join(parts) if parts else "malformed document")
        hint = None
        if exc.problem and ("'\\t'" in exc.problem or "tab" in exc.problem):
            hint = "indent with spaces, not tabs"
        elif exc.problem and "mapping values are not allowed" in exc.problem:
            hint = "a value containing ': ' must be quoted, or the indentation is off"
        return ShowFileError(message, file=file, line=line, hint=hint)
    if isinstance(exc, yaml.reader.ReaderError):
        return ShowFileError(
            f"unacceptable character #x{exc.character:04x} for YAML" if isinstance(exc.character, int)
            else f"unreadable text: {exc.reason}",
            file=file, line=_line_of(text, exc.position), hint="a show file is a YAML text file",
        )
    return ShowFileError(f"YAML error: {exc}", file=file, line=1)


def _check_depth(text: str, file: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH before composing (PyYAML's composer recurses)."""
    depth = 0
    for event in yaml.parse(text, Loader=_LineLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                mark = event.start_mark
                raise ShowFileError(
                    f"nested more than {MAX_DEPTH} levels deep", file=file,
                    line=None if mark is None else mark.line + 1,
                    hint="a show file needs only a few levels of nesting",
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _expanded_size(root: yaml.Node, file: str) -> int:
    """Number of nodes after expanding aliases (memoized, so linear in the composed graph); refuses
    recursive aliases and documents that expand beyond MAX_NODES."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: yaml.Node) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise ShowFileError("an alias refers to a node that contains it (recursive alias)",
                                file=file, line=node.start_mark.line + 1, hint="remove the recursive alias")
        total = 1
        if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
            active.add(key)
            children: list[yaml.Node] = []
            if isinstance(node, yaml.MappingNode):
                for k, v in node.value:
                    children.extend((k, v))
            else:
                children.extend(node.value)
            for child in children:
                total += size(child)
                if total > MAX_NODES:
                    raise ShowFileError(
                        f"expands to more than {MAX_NODES} YAML nodes once aliases are resolved",
                        file=file, line=node.start_mark.line + 1,
                        hint="nested aliases multiply the document size ('billion laughs'); write the values out",
                    )
            active.discard(key)
        sizes[key] = total
        return total

    return size(root)


def _build(loader: _LineLoader, node: yaml.Node, path: PathKey, lines: LineMap, file: str) -> Any:
    line = node.start_mark.line + 1
    if isinstance(node, yaml.ScalarNode):
        if node.tag not in _SAFE_SCALARS:
            raise _tag_error(node, path, file)
        field = format_path(path) or None
        if node.tag in (_INT, _FLOAT) and len(node.value) > MAX_NUMBER_CHARS:
            raise ShowFileError(f"a number written with {len(node.value)} characters; numbers in a show file are at "
                                f"most {MAX_NUMBER_CHARS} characters long", file=file, field=field, line=line)
        try:
            return loader.construct_object(node, deep=True)
        except (yaml.YAMLError, ValueError, OverflowError) as exc:
            shown = node.value if len(node.value) <= 40 else node.value[:37] + "..."
            raise ShowFileError(f"invalid value {shown!r}: {getattr(exc, 'problem', None) or exc}",
                                file=file, field=field, line=line) from None
    if isinstance(node, yaml.SequenceNode):
        if node.tag != _SEQ:
            raise _tag_error(node, path, file)
        items = []
        for i, child in enumerate(node.value):
            lines[(*path, i)] = child.start_mark.line + 1
            items.append(_build(loader, child, (*path, i), lines, file))
        return items
    if isinstance(node, yaml.MappingNode):
        if node.tag != _MAP:
            raise _tag_error(node, path, file)
        out: dict[str, Any] = {}
        first_line: dict[str, int] = {}
        merged: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key_line = key_node.start_mark.line + 1
            if key_node.tag == _MERGE:
                merged.update(_merge_values(loader, value_node, path, lines, file))
                continue
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag not in _SAFE_SCALARS:
                raise ShowFileError("mapping keys must be plain words", file=file, field=format_path(path) or None,
                                    line=key_line, hint="write keys such as `duration:`")
            key = str(key_node.value)
            if key in first_line:
                raise ShowFileError(f"duplicate key {key!r} (first given at line {first_line[key]})",
                                    file=file, field=format_path((*path, key)), line=key_line,
                                    hint="remove one of them")
            first_line[key] = key_line
            lines[(*path, key)] = key_line
            out[key] = _build(loader, value_node, (*path, key), lines, file)
        for key, value in merged.items():
            if key not in out:
                lines[(*path, key)] = line
                out[key] = value
        return out
    raise ShowFileError("unsupported YAML node", file=file, field=format_path(path) or None, line=line)


def _merge_values(loader: _LineLoader, node: yaml.Node, path: PathKey, lines: LineMap, file: str) -> dict[str, Any]:
    """Values of a ``<<: *anchor`` (or ``<<: [*a, *b]``) merge key; earlier sources win."""
    sources = node.value if isinstance(node, yaml.SequenceNode) else [node]
    merged: dict[str, Any] = {}
    for source in sources:
        value = _build(loader, source, path, LineMap(), file)
        if not isinstance(value, dict):
            raise ShowFileError("`<<` (merge) needs a mapping or a list of mappings", file=file,
                                field=format_path(path) or None, line=source.start_mark.line + 1)
        for key, item in value.items():
            merged.setdefault(key, item)
    return merged


def _tag_error(node: yaml.Node, path: PathKey, file: str) -> ShowFileError:
    tag = node.tag or "?"
    if tag.startswith("tag:yaml.org,2002:python/"):
        message = f"the YAML tag !!{tag[len('tag:yaml.org,2002:'):]} is refused: show files never execute code"
    else:
        message = f"the YAML tag {tag!r} is not allowed in a show file"
    return ShowFileError(message, file=file, field=format_path(path) or None, line=node.start_mark.line + 1,
                         hint="remove the tag; plain numbers, strings, lists and mappings are all a show needs")


def parse_yaml(text: str, *, file: str = "<show>") -> tuple[Any, LineMap]:
    """Parse YAML text safely into plain data and its :class:`LineMap`; raise ShowFileError."""
    if not text.strip() or all(not ln.strip() or ln.lstrip().startswith("#") for ln in text.splitlines()):
        raise ShowFileError("the file is empty", file=file, line=1,
                            hint="a show starts with `version: 1`; see docs/show-format.md")
    try:
        _check_depth(text, file)
        loader = _LineLoader(text)
        try:
            root = loader.get_single_node()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _yaml_error(exc, text, file) from None
    except RecursionError:
        raise ShowFileError("nested too deeply", file=file, line=1) from None
    if root is None:
        raise ShowFileError("the file has no content", file=file, line=1, hint="a show starts with `version: 1`")
    _expanded_size(root, file)
    lines = LineMap()
    lines[()] = root.start_mark.line + 1
    data = _build(loader, root, (), lines, file)
    return data, lines


def read_yaml(path: str | Path) -> tuple[Any, LineMap, str]:
    """Read and parse the YAML file at ``path``; returns (data, line map, decoded text).

    The file is read by :func:`swarmchoreo.core.inputs.read_input`: anything but a regular file (a
    FIFO, a device, a directory) is refused at once and a file larger than :data:`MAX_FILE_BYTES`
    before it is read, both as ShowFileError. Raises OSError when the file cannot be opened (missing,
    no permission) and ShowFileError when it is not acceptable YAML.
    """
    file = str(path)

    def refuse(message: str) -> ShowFileError:
        return ShowFileError(message.removeprefix(f"{file}: "), file=file,
                             hint="give the path of a YAML show file: a small regular text file")

    data = read_input(file, what="show file", max_bytes=MAX_FILE_BYTES, error=refuse)
    text = _decode(data, file)
    parsed, lines = parse_yaml(text, file=file)
    return parsed, lines, text
