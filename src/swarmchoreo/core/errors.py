"""One error hierarchy for the whole library.

Every error raised on purpose by swarmchoreo derives from :class:`ChoreoError`, and each subclass
also inherits the built-in exception it corresponds to, so ``except ValueError`` keeps working for
callers that do not know this library.
"""

from __future__ import annotations


class ChoreoError(Exception):
    """Base class of every deliberate swarmchoreo error."""


class PrimitiveError(ChoreoError, ValueError):
    """A motion primitive (or its layout) was built from invalid arguments."""


class LimitsError(ChoreoError, ValueError):
    """Flight limits or a collision ellipsoid are invalid (non-finite, empty box, ...)."""


class ShowFileError(ChoreoError, ValueError):
    """A show file is malformed or describes something impossible.

    Attributes name where the problem is: ``file`` (path as given), ``field`` (dotted field path such
    as ``sequence[2].modes[0].mu``, or ``None`` for the whole file), ``line`` (1-based line number in
    the file, or ``None`` when it cannot be located) and ``hint`` (a suggested fix, or ``None``).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        field: str | None = None,
        line: int | None = None,
        hint: str | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.field = field
        self.line = line
        self.hint = hint
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = self.file or "<show>"
        if self.line is not None:
            where += f":{self.line}"
        text = f"{where}: "
        if self.field:
            text += f"{self.field}: "
        text += self.message
        if self.hint:
            text += f" ({self.hint})"
        return text


class PlanningError(ChoreoError, RuntimeError):
    """A planner was called with arguments it cannot work with (ordinary infeasibility is not an
    error: it is a failed plan with its reason)."""


class CompensationError(ChoreoError, ValueError):
    """A compensated reference would be infeasible, or a frequency response cannot be used."""


class SimulationError(ChoreoError, RuntimeError):
    """The closed-loop simulation cannot run as asked (unknown drone model, bad arguments)."""


class LogFormatError(ChoreoError, ValueError):
    """A recorded flight log is malformed (missing columns, gaps, irregular or too short)."""


class ExportError(ChoreoError, RuntimeError):
    """An export cannot be written faithfully (unsafe plan without force, too many pieces, ...)."""


class OutputExistsError(ChoreoError, FileExistsError):
    """An output path already exists and overwriting it was not asked for."""


class PlanFileError(ChoreoError, ValueError):
    """A plan directory is missing, incomplete, malformed or from an incompatible version (a file
    problem the user fixes by planning again: exit 2)."""


class UnsafeError(ChoreoError):
    """The input is well-formed but not proven safe, so nothing is flown or exported (exit 3)."""


class PlanMismatchError(UnsafeError, ValueError):
    """A plan directory's files do not belong together: a content hash, the limits or collision
    radii, the segment spans or the trajectory windows differ between ``plan.npz``, ``show.yaml``
    and ``manifest.json`` (edited or mixed up). ``differences`` lists each one."""

    def __init__(self, message: str, *, differences: tuple[str, ...] = ()) -> None:
        self.differences = differences
        super().__init__(message)
