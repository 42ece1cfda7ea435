"""Types shared by every layer: array aliases, the sync modes and the drones' names.

Drone identity: drone ``n`` (0-based array index) is named ``cf{n+1}``, zero-padded to at least two
digits and to the width of the fleet's largest number (``cf01``..``cf25``, ``cf0001``..``cf1000``):
the names the exports give the drones, and the only names a person reads.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

MEMORY_BUDGET = 4 * 2**30
"""Bytes one stage of the pipeline may hold for its arrays (a whole-show compensation, a setpoint
export, a flight log): work that would need more is refused before it starts, naming the estimate."""

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

E = TypeVar("E", bound=StrEnum)


class SyncMode(StrEnum):
    """How the commanded reference relates to the desired motion.

    ``NONE``: the command is the desired motion. ``PRIMITIVES`` (the paper): each primitive is
    compensated for the drones' closed-loop response. ``FULL``: the whole show, transitions included,
    is inverted through the response."""

    NONE = "none"
    PRIMITIVES = "primitives"
    FULL = "full"

    @classmethod
    def parse(cls, value: str | SyncMode) -> SyncMode:
        """The mode named ``value``; :class:`ValueError` naming the valid ones otherwise."""
        return parse_enum(cls, value, "sync mode")


class SetpointPath(StrEnum):
    """What the flight controller is given, which decides the closed loop a command is compensated for.

    ``POSITION``: position setpoints only (velocity and acceleration feed-forward zero), as in the
    paper's experiments (a ``cmdPosition`` stream). ``FULL``: position, velocity and acceleration
    (and the yaw and body rates they imply) fed forward: what the Crazyflie firmware's high-level
    commander does with an uploaded trajectory (Crazyswarm2, Skybrush) and what a ``cmdFullState``
    stream sends."""

    POSITION = "position"
    FULL = "full"

    @classmethod
    def parse(cls, value: str | SetpointPath) -> SetpointPath:
        """The path named ``value``; :class:`ValueError` naming the valid ones otherwise."""
        return parse_enum(cls, value, "setpoint path")


def parse_enum(cls: type[E], value: str | E, what: str) -> E:
    """The member of the string enum ``cls`` whose value is ``value``; otherwise a
    :class:`ValueError` that says ``unknown <what> '<value>'`` and lists the valid values."""
    try:
        return cls(value)
    except ValueError:
        raise ValueError(f"unknown {what} {value!r}: use one of {', '.join(str(m.value) for m in cls)}") from None


def _width(n_drones: int) -> int:
    return max(2, len(str(max(int(n_drones), 1))))


def drone_name(index: int, n_drones: int) -> str:
    """The name of drone ``index`` (0-based) in a fleet of ``n_drones``: ``cf01``, ..."""
    return f"cf{int(index) + 1:0{_width(n_drones)}d}"


def drone_names(n_drones: int) -> list[str]:
    """The names of all ``n_drones`` drones, in drone order."""
    width = _width(n_drones)
    return [f"cf{i + 1:0{width}d}" for i in range(int(n_drones))]
