"""Helpers shared by the exporters: argument checks, drone names, manifest fields."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.types import drone_names as default_drone_names
from swarmchoreo.export._fit import ChoreographyLike

UNVERIFIED_TEXT = (
    "UNVERIFIED: this export was written from a choreography whose safety report did not pass (or was\n"
    "not computed). Separation, geofence and dynamic limits are NOT guaranteed. Do not fly it with\n"
    "people or property at risk.\n"
)

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def check_choreography(choreo: ChoreographyLike) -> tuple[int, float, float]:
    """(n_drones, start, end) of ``choreo``, or ExportError if they are unusable."""
    try:
        n = int(choreo.n_drones)
        start, end = float(choreo.start), float(choreo.end)
    except (AttributeError, TypeError, ValueError) as exc:
        raise ExportError(f"not a choreography (needs n_drones, start, end): {exc}") from None
    if n < 1:
        raise ExportError("the choreography has no drones")
    if not (math.isfinite(start) and math.isfinite(end)) or end <= start:
        raise ExportError(f"the choreography must have finite start < end, got [{start}, {end}]")
    return n, start, end


def drone_names(n: int, names: Sequence[str] | None) -> list[str]:
    """``names`` checked (n unique identifiers: a letter, then letters, digits, underscores) or the
    default ``cf01, cf02, ...`` (zero-padded to at least two digits)."""
    if names is None:
        return default_drone_names(n)
    out = [str(x) for x in names]
    if len(out) != n:
        raise ExportError(f"need {n} drone names, got {len(out)}")
    bad = [x for x in out if not _NAME_RE.match(x)]
    if bad:
        raise ExportError(f"drone names must be a letter followed by letters, digits or '_': {bad[:3]}")
    if len(set(out)) != n:
        raise ExportError("drone names must be unique")
    return out


def default_uri(index: int) -> str:
    """Placeholder radio uri for drone ``index`` (0-based): address E7E7E7E7XX with XX = index + 1 in
    hex, 15 drones per Crazyradio (radio index = index // 15), channel 80, 2M. Edit to your setup."""
    ident = index + 1
    address = f"E7E7E7E7{ident:02X}" if ident < 256 else f"E7E7E7{ident:04X}"
    return f"radio://{index // 15}/80/2M/{address}"


def radio_uris(n: int, uris: Sequence[str] | None) -> list[str]:
    """``uris`` checked (one per drone) or the placeholders of :func:`default_uri`."""
    radio = [default_uri(i) for i in range(n)] if uris is None else [str(u) for u in uris]
    if len(radio) != n:
        raise ExportError(f"need {n} uris, got {len(radio)}")
    return radio


def choreography_name(choreo: ChoreographyLike) -> str:
    return str(getattr(choreo, "name", "") or "swarmchoreo show")


def generator() -> str:
    from swarmchoreo import __version__

    return f"swarmchoreo {__version__}"


def dumps_json(data: Any) -> str:
    """Deterministic, readable JSON through the one encoder (:mod:`swarmchoreo.core.jsonio`; sorted
    keys are not used: field order is meaningful), ending in a newline."""
    return dumps(data, indent=2) + "\n"


def command_setpoints(command: object) -> str:
    """The setpoint path the command was compensated for (``"position"`` or ``"full"``): the
    command's ``setpoints`` attribute, ``"position"`` where it has none."""
    return str(getattr(command, "setpoints", "position"))


def manifest_head(fmt: str, choreo: ChoreographyLike, *, unverified: bool, evidence: Mapping[str, Any] | None,
                  consumer: str) -> dict[str, Any]:
    """The fields every export's manifest begins with: its format, who wrote it, the show's name, the
    unverified flag, the evidence, the setpoint paths (compensated for, flown by), drones and times."""
    from swarmchoreo.core.files import PRODUCER

    n, start, end = check_choreography(choreo)
    return {
        "format": fmt,
        "producer": PRODUCER,
        "generator": generator(),
        "choreography": choreography_name(choreo),
        "unverified": bool(unverified),
        "evidence": None if evidence is None else dict(evidence),
        "compensated_for_setpoints": command_setpoints(choreo),
        "consumer_setpoints": consumer,
        "n_drones": n,
        "start": start,
        "end": end,
        "duration": end - start,
    }


def desired_motion(command: object) -> object:
    """The desired motion behind a command: ``command.choreography`` for a commanded show, the
    command itself otherwise (sync none: the command is the desired motion)."""
    return getattr(command, "choreography", command)
