"""The one JSON encoder of swarmchoreo: every JSON file or string the library writes goes through it.

Policy (one way, everywhere):

- numpy scalars become Python numbers or booleans, numpy arrays and tuples become lists, mapping
  keys become strings, enums their value, paths their string;
- **non-finite floats (``inf``, ``-inf``, ``nan``) are written as ``null``**: JSON has no infinity,
  and a reader gets "no finite value" instead of a string where a number is expected. A field that
  can be unbounded (e.g. the separation of a one-drone show) is documented as "number or null";
- the output is strict JSON (``allow_nan=False``): a non-finite value that slipped past
  :func:`jsonable` is a bug and raises, it is never written as ``Infinity``.
"""

from __future__ import annotations

import json
import math
from enum import Enum
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON data under the module's policy (non-finite floats -> ``None``).

    Objects of other types are written as their ``str`` (say, an exception in free-form metadata)."""
    if isinstance(value, dict):
        return {_key(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, Enum):
        return jsonable(value.value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, PurePath):
        return str(value)
    return str(value)


def _first_nonfinite(value: Any, where: str) -> str | None:
    if isinstance(value, dict):
        return next((w for k, v in value.items() if (w := _first_nonfinite(v, f"{where}.{k}")) is not None), None)
    if isinstance(value, (list, tuple, np.ndarray)):
        return next((w for i, v in enumerate(value) if (w := _first_nonfinite(v, f"{where}[{i}]")) is not None), None)
    if isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        return where
    return None


def _key(key: Any) -> str:
    if isinstance(key, Enum):
        return str(key.value)
    return str(key)


def dumps(
    value: Any,
    *,
    indent: int | None = 2,
    sort_keys: bool = False,
    compact: bool = False,
    require_finite: bool = False,
) -> str:
    """``value`` encoded under the module's policy. ``indent`` as :func:`json.dumps` (``None``: one
    line); ``compact`` drops the spaces after separators (for embedded or zipped data). Files get a
    final newline from their writer, not from here. ``require_finite`` (for flight data, where a
    ``null`` coordinate would be a broken show): a non-finite value raises ValueError naming where
    it is, instead of being written as ``null``."""
    if require_finite:
        where = _first_nonfinite(value, "$")
        if where is not None:
            raise ValueError(f"non-finite value at {where}")
    separators = (",", ":") if compact else None
    return json.dumps(
        jsonable(value), indent=None if compact else indent, sort_keys=sort_keys, separators=separators, allow_nan=False
    )
