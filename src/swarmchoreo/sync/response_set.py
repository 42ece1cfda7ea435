"""Per-drone frequency responses: one closed-loop response per drone name, and the fleet's for the rest.

Real Crazyflies differ (mass, battery, propellers, motors), so a drone compensated with the fleet's
response keeps a residual of its own. A :class:`ResponseSet` holds a :class:`FrequencyResponse` per
drone name (``cf01``, ... as the exports name them) and the ``fleet`` response for drones without
one; :func:`~swarmchoreo.sync.compensate_reference` inverts each drone's own.

A drone may also have a steady ``offset`` (m, per axis): where its closed loop settles away from
its command (a heavy drone or a tired battery sags in z), learned at 0 Hz and added to its
airborne command.

CSV layout (:meth:`ResponseSet.to_csv` / :meth:`ResponseSet.from_csv`): the frequency-response
layout (:mod:`swarmchoreo.sync.response`) with two more columns: ``drone``, ``fleet`` (or empty) for
the fleet's rows, a drone name for that drone's; ``offset_m`` (optional), read on rows at
``frequency_hz`` 0 (``gain`` 1, ``phase_rad`` 0: a position controller's steady state), the drone's
steady offset on that axis. A file without a ``drone`` column is the fleet response alone, so every
single-response file is a valid response set.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.core.inputs import MAX_RESPONSE_BYTES
from swarmchoreo.core.types import drone_names
from swarmchoreo.sync._table import read_table
from swarmchoreo.sync.response import AXES, CSV_COLUMNS, FLEET, FrequencyResponse, csv_writer, response_from_rows


@dataclass(frozen=True, eq=True)
class ResponseSet:
    """The ``fleet`` response and ``drones``, a response per drone name (read-only mapping), and
    ``offsets``, the steady offsets (m, x y z) of the drones that have one. ``source`` says where
    the set came from (free text)."""

    fleet: FrequencyResponse
    drones: Mapping[str, FrequencyResponse] = field(default_factory=dict)
    source: str = ""
    offsets: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.fleet, FrequencyResponse):
            raise CompensationError(f"the fleet response must be a FrequencyResponse, got {type(self.fleet).__name__}")
        for name, resp in self.drones.items():
            if not isinstance(resp, FrequencyResponse):
                raise CompensationError(f"the response of drone {name} must be a FrequencyResponse")
            if not name or name == FLEET:
                raise CompensationError(f"{name!r} cannot name a drone in a response set")
        object.__setattr__(self, "drones", dict(sorted(self.drones.items())))
        offsets = {}
        for name, off in self.offsets.items():
            vec = tuple(float(v) for v in off)
            if len(vec) != 3 or not all(math.isfinite(v) for v in vec):
                raise CompensationError(f"the offset of drone {name} must be 3 finite metres, got {off!r}")
            if any(vec):
                offsets[name] = (vec[0], vec[1], vec[2])
        object.__setattr__(self, "offsets", dict(sorted(offsets.items())))
        if not self.source:
            object.__setattr__(self, "source", self.fleet.source)

    @classmethod
    def of(cls, response: FrequencyResponse | ResponseSet) -> ResponseSet:
        """``response`` as a set: itself, or a single response as the fleet's."""
        return response if isinstance(response, ResponseSet) else cls(fleet=response)

    def __repr__(self) -> str:
        return f"ResponseSet(fleet={self.fleet!r}, drones={list(self.drones)})"

    def for_drone(self, name: str) -> FrequencyResponse:
        """The response of drone ``name``: its own, else the fleet's."""
        return self.drones.get(name, self.fleet)

    def in_drone_order(self, n_drones: int) -> list[FrequencyResponse]:
        """The response of each of ``n_drones`` drones in drone order (``cf01``, ...). A set naming
        drones that the fleet does not have raises :class:`CompensationError`."""
        names = drone_names(n_drones)
        unknown = sorted((set(self.drones) | set(self.offsets)) - set(names))
        if unknown:
            raise CompensationError(
                f"the response set has responses for {', '.join(unknown)}, but the show's {n_drones} drones are "
                f"{names[0]}-{names[-1]}"
            )
        return [self.for_drone(n) for n in names]

    def offset(self, name: str) -> tuple[float, float, float]:
        """The steady offset (m) of drone ``name`` (zeros when it has none)."""
        return self.offsets.get(name, (0.0, 0.0, 0.0))

    def with_drones(
        self,
        updates: Mapping[str, FrequencyResponse],
        *,
        offsets: Mapping[str, tuple[float, float, float]] | None = None,
        source: str | None = None,
    ) -> ResponseSet:
        """A copy with the responses of ``updates`` (and the ``offsets``) replacing or adding those drones'."""
        return ResponseSet(fleet=self.fleet, drones={**self.drones, **updates},
                           offsets={**self.offsets, **(offsets or {})},
                           source=self.source if source is None else source)

    # -- files ---------------------------------------------------------------------------------------
    def to_csv(self, path: str | Path) -> Path:
        """Write the set (module docstring); floats with 17 significant digits, so :meth:`from_csv`
        restores it exactly. Returns the path."""
        columns = "drone: a drone name, or fleet for drones without their own; "
        header = ("drone", *CSV_COLUMNS, "offset_m")
        with csv_writer(path, "swarmchoreo frequency responses per drone", columns, self.source, header) as writer:
            for name, resp in ((FLEET, self.fleet), *self.drones.items()):
                writer.writerows([name, *row, ""] for row in resp.rows())
            for name, off in self.offsets.items():
                for i in range(3):
                    writer.writerow([name, AXES[i], "0", "1", "0", f"{off[i]:.17g}"])
        return Path(path)

    @classmethod
    def from_csv(cls, path: str | Path) -> ResponseSet:
        """Read a set written by :meth:`to_csv`, or a single-response file (the fleet's). Problems
        raise :class:`LogFormatError` naming the file and line (as
        :meth:`FrequencyResponse.from_csv` does: regular files of at most
        :data:`~swarmchoreo.core.inputs.MAX_RESPONSE_BYTES` only), and a set without fleet rows."""
        p = Path(path)
        table = read_table(p, CSV_COLUMNS, numeric=CSV_COLUMNS[1:], what="frequency response file",
                           max_bytes=MAX_RESPONSE_BYTES, optional=("drone", "offset_m"))
        comments = list(table.comments)
        groups: dict[str, list[int]] = {}  # row indices per drone (rows are built one at a time)
        offsets: dict[str, list[float]] = {}
        for k, (lineno, texts, values) in enumerate(table.rows()):
            name = texts.get("drone") or FLEET
            if values["frequency_hz"] != 0:
                groups.setdefault(name, []).append(k)
                continue
            axis = _axis(p, lineno, texts["axis"])
            offsets.setdefault(name, [0.0, 0.0, 0.0])[axis] = _offset(p, lineno, texts, values)
        if FLEET not in groups:
            raise LogFormatError(f"{p}: the response set has no fleet rows (drone column 'fleet' or empty), "
                                 "the response of drones without their own")
        source = next((c[len("source:"):].strip() for c in comments if c.startswith("source:")), "") or str(p)
        fleet = response_from_rows(p, table.rows(groups.pop(FLEET)), comments)
        drones = {name: response_from_rows(p, table.rows(rows), [f"source: {source} ({name})"])
                  for name, rows in groups.items()}
        return cls(fleet=fleet, drones=drones, source=source,
                   offsets={name: (v[0], v[1], v[2]) for name, v in offsets.items()})


def _axis(p: Path, lineno: int, text: str) -> int:
    if text.lower() not in AXES:
        raise LogFormatError(f"{p}:{lineno}: axis must be x, y or z, got {text!r}")
    return AXES.index(text.lower())


def _offset(p: Path, lineno: int, texts: dict[str, str], values: dict[str, float]) -> float:
    """The steady offset of a 0 Hz row (whose gain must be 1 and phase 0)."""
    if values["gain"] != 1 or values["phase_rad"] != 0:
        raise LogFormatError(f"{p}:{lineno}: a 0 Hz row carries a steady offset: its gain must be 1 and its "
                             f"phase 0, got {values['gain']:g} and {values['phase_rad']:g}")
    raw = texts.get("offset_m", "").strip()
    try:
        value = float(raw)
    except ValueError:
        raise LogFormatError(f"{p}:{lineno}: column offset_m of a 0 Hz row must be a number (m), got {raw!r}") from None
    if not math.isfinite(value):
        raise LogFormatError(f"{p}:{lineno}: column offset_m must be finite, got {raw!r}")
    return value

