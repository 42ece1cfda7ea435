"""Untrusted text stays data: names that become file names, free text that goes into markdown.

A show file (and so its ``name`` and segment names) may come from someone else. Nothing in it
becomes a path outside an output or code in a generated file:

- :func:`slug` turns a name into a file-name component: letters, digits, ``-`` and ``_`` only
  (every other character, ``/``, ``.``, spaces and non-ASCII letters included, becomes ``_``), never
  empty, never starting with ``-``, at most :data:`SLUG_MAX` characters. A slug can never name a
  parent directory, an absolute path or a hidden file.
- :func:`markdown_text` escapes free text for a markdown report (HTML special characters as
  entities, markdown punctuation with a backslash, line breaks as spaces), so a name renders as the
  text it is, in a paragraph and in a table cell alike.
- :func:`comment_text` makes free text safe for a one-line comment of a generated file (YAML,
  Python, CSV): printable characters only, no line break.

Python literals in generated scripts are written with ``repr`` and YAML with a YAML emitter; those
serializers, not these helpers, make values safe there.
"""

from __future__ import annotations

import re

__all__ = ["SLUG_MAX", "comment_text", "markdown_text", "slug"]

SLUG_MAX = 64
"""Longest slug (characters)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def slug(name: str, *, default: str = "show") -> str:
    """``name`` as a safe file-name component (see the module docstring); ``default`` when nothing
    of it is left. ``slug("Fête d'été / 2027") == "F_te_d_t_2027"``."""
    text = _UNSAFE.sub("_", str(name)).strip("_")
    text = text.lstrip("-") or default
    return text[:SLUG_MAX].rstrip("_") or default


def markdown_text(text: str) -> str:
    """``text`` escaped for markdown and the HTML a markdown renderer lets through."""
    flat = " ".join(str(text).split())
    flat = flat.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _MARKDOWN.sub(r"\\\1", flat)


def comment_text(text: str, *, limit: int = 200) -> str:
    """``text`` on one line of printable characters (others replaced by ``?``), at most ``limit``."""
    flat = " ".join(str(text).split())
    out = "".join(c if c.isprintable() else "?" for c in flat)
    return out if len(out) <= limit else out[: limit - 3] + "..."
