"""The one guarded reader of every input file: regular files only, and never more than a stated cap.

Every file swarmchoreo reads on a user's behalf (show files, frequency responses, flight logs,
songs, plan directories) is opened by :func:`open_input` (or read whole by :func:`read_input`):

* the path is opened without blocking (``O_NONBLOCK``) and checked **on the descriptor** (``fstat``),
  so a FIFO without a writer, a device (``/dev/zero``, ``/dev/stdin``), a directory or a socket is
  refused at once -- reading one would block forever, never end, or fail -- and nothing can be
  swapped in between the check and the read (symbolic links to regular files are followed);
* a file larger than its cap (``max_bytes``) is refused before anything is read, by its size, and a
  file that grows past the cap while it is read is refused as soon as a read passes the cap;
* both refusals are raised as ``error(message)``, the caller's typed error (a
  :class:`~swarmchoreo.core.errors.ShowFileError`, ``LogFormatError``, ``AudioError``,
  ``PlanFileError``...), so the command line reports it as invalid input (exit 2). The message starts
  with the path and a colon (``"PATH: a FIFO (named pipe), not a flight log: ..."``) and says what
  the file is and what was expected, or its size and the cap.

A path that cannot be opened at all (missing, no permission) raises the ``OSError`` of ``open``
(``FileNotFoundError``, ``PermissionError``: the callers turn it into their own message), except a
path that is not a regular file and cannot even be opened (a Unix socket), which is ``error(...)``.

The caps (module constants, bytes) are what one file of each kind may hold; each is documented
where it is defined and in README.md.
"""

from __future__ import annotations

import io
import os
import stat
from collections.abc import Callable

__all__ = [
    "FLIGHT_LOG_MEMORY_BUDGET",
    "MAX_FLIGHT_LOG_BYTES",
    "MAX_PLAN_ARRAYS_BYTES",
    "MAX_PLAN_TEXT_BYTES",
    "MAX_RESPONSE_BYTES",
    "MAX_SHOW_BYTES",
    "MAX_SONG_BYTES",
    "InputFile",
    "describe_size",
    "file_kind",
    "open_input",
    "read_input",
]

MiB = 1024 * 1024

MAX_SHOW_BYTES = 8 * MiB
"""Largest show file (YAML) read, bytes: a show describes its primitives with a few parameters each,
so even a 10 000-drone show given point by point stays far below 8 MiB."""

MAX_RESPONSE_BYTES = 64 * MiB
"""Largest frequency-response CSV read (``--response``, a plan directory's ``response.csv``), bytes:
a fleet response is a few KB (60 points of about 70 bytes); a per-drone set keeps a few KB per drone,
so the 10 000 drones a show may have stay below about 60 MiB."""

MAX_FLIGHT_LOG_BYTES = 512 * MiB
"""Largest flight-log CSV read (``identify --log``, ``rehearse --log``), bytes: about 7 million rows
(one drone's sample each, e.g. 25 drones for 2.5 hours at 100 Hz). A log is read line by line and
kept in compact arrays, within :data:`FLIGHT_LOG_MEMORY_BUDGET`."""

FLIGHT_LOG_MEMORY_BUDGET = 1024 * MiB
"""Most memory a flight log may take once parsed (its samples as float64 arrays, the table read
from the file and the per-drone records made from it), bytes. The need is estimated from the file's
size and the length of its first rows while it is read, so a log that would not fit is refused
early (a file of very short rows can need more than its size on disk suggests)."""

MAX_SONG_BYTES = 256 * MiB
"""Largest song file read (``music.file``, ``beats SONG``, a plan's ``music/`` copy), bytes: about
25 minutes of CD-quality WAV, hours of FLAC, OGG or MP3 (songs are also limited to 3 hours)."""

MAX_PLAN_ARRAYS_BYTES = 4096 * MiB
"""Largest ``plan.npz`` of a plan directory read, bytes: a 1000-drone show's exact arrays take a
few hundred MB; 4 GiB leaves room for the 10 000 drones a show may have. Read it with
:func:`open_input` (a seekable file for ``numpy.load`` or a hash, never a second copy in memory)."""

MAX_PLAN_TEXT_BYTES = 64 * MiB
"""Largest JSON or text file of a plan directory read (``manifest.json``, ``safety.json``), bytes."""

_CHUNK = 1 * MiB


def file_kind(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is, for messages: ``"a regular file"``, ``"a directory"``,
    ``"a FIFO (named pipe)"``, ``"a device"``, ``"a socket"`` or ``"a special file"``."""
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"


def describe_size(n: int) -> str:
    """``n`` bytes for messages: ``"8 MiB"``, ``"1.5 GiB"``, ``"812 bytes"``."""
    if n < 1024:
        return f"{n} bytes"
    for unit, scale in (("GiB", 1024 * MiB), ("MiB", MiB), ("KiB", 1024)):
        if n >= scale:
            value = n / scale
            return f"{value:.0f} {unit}" if value == int(value) or value >= 100 else f"{value:.1f} {unit}"
    return f"{n} bytes"  # pragma: no cover - every n >= 1024 has a unit


def _article(what: str) -> str:
    return "an" if what[:1].lower() in "aeiou" else "a"


def _exact(n: int) -> str:
    """``"8 MiB (8388608 bytes)"``, or ``"812 bytes"`` below a KiB."""
    return describe_size(n) if n < 1024 else f"{describe_size(n)} ({n} bytes)"


def _too_large(path: str, what: str, size: int, max_bytes: int) -> str:
    return f"{path}: the {what} is {_exact(size)}, larger than the cap on {_article(what)} {what}: {_exact(max_bytes)}"


def _grew(path: str, what: str, max_bytes: int) -> str:
    return (f"{path}: the {what} grew past the cap on {_article(what)} {what} ({_exact(max_bytes)}) "
            "while it was read")


def _not_regular(path: str, what: str, kind: str) -> str:
    return f"{path}: {kind}, not {_article(what)} {what}: only regular files are read"


class _CappedFileIO(io.FileIO):
    """A read-only :class:`io.FileIO` that raises ``error`` as soon as a read ends past ``max_bytes``."""

    def __init__(self, fd: int, *, path: str, what: str, max_bytes: int, size: int,
                 error: Callable[[str], Exception]) -> None:
        super().__init__(fd, "rb", closefd=True)
        self.name = path  # type: ignore[misc]  # FileIO's name is writable (open() sets it so)
        self._what = what
        self._max = max_bytes
        self._size = size
        self._error = error

    def _check(self, got: int) -> None:
        if got and self.tell() > self._max:
            raise self._error(_grew(str(self.name), self._what, self._max))

    def readinto(self, buffer: object) -> int | None:  # type: ignore[override]
        n = super().readinto(buffer)  # type: ignore[arg-type]
        self._check(n or 0)
        return n

    def read(self, size: int | None = -1, /) -> bytes:
        if size is None or size < 0:
            return self.readall()
        data = super().read(size) or b""  # None only for a non-blocking descriptor: this one blocks
        self._check(len(data))
        return data

    def readall(self) -> bytes:
        # One more byte than the cap allows shows that the file is too large (or grew past it).
        remaining = self._max - self.tell() + 1
        parts: list[bytes] = []
        while remaining > 0:
            hint = max(self._size - self.tell() + 1, _CHUNK)
            chunk = super().read(min(remaining, hint))
            if not chunk:
                break
            parts.append(chunk)
            remaining -= len(chunk)
            self._check(len(chunk))
        return parts[0] if len(parts) == 1 else b"".join(parts)


class InputFile(io.BufferedReader):
    """A guarded input file (returned by :func:`open_input`): a binary, seekable, buffered reader
    (``read``, ``readline``, iteration by lines, ``seek``, ``tell``; a context manager) whose reads
    raise the caller's error once they pass the cap. ``path`` the path as given, ``what`` the kind of
    file, ``size`` its size when opened (bytes), ``max_bytes`` the cap."""

    def __init__(self, raw: _CappedFileIO, *, path: str, what: str, size: int, max_bytes: int) -> None:
        super().__init__(raw, buffer_size=64 * 1024)
        self.path = path
        self.what = what
        self.size = size
        self.max_bytes = max_bytes


def open_input(
    path: str | os.PathLike[str], *, what: str, max_bytes: int, error: Callable[[str], Exception]
) -> InputFile:
    """Open the input file ``path`` for reading (binary), refusing at once anything but a regular
    file of at most ``max_bytes`` bytes (module docstring).

    ``what`` names the kind of file in messages, a noun that takes an article (``"flight log"``,
    ``"show file"``, ``"song"``); ``error`` builds the exception raised for a refusal from its
    message (which starts with ``"PATH: "``). Returns an :class:`InputFile`; use it as a context
    manager. Raises ``error(...)`` for a directory, FIFO, device, socket or other special file, for
    a file larger than ``max_bytes`` and (while reading) for a file that grows past it; ``OSError``
    when the path cannot be opened (missing, no permission)."""
    if max_bytes < 0:
        raise ValueError(f"max_bytes must be >= 0, got {max_bytes}")
    name = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(name, flags)
    except OSError:
        # A Unix socket cannot even be opened (ENXIO); say what it is instead of the errno.
        try:
            mode = os.stat(name).st_mode
        except OSError:
            mode = None
        if mode is not None and not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
            raise error(_not_regular(name, what, file_kind(mode))) from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(_not_regular(name, what, file_kind(st.st_mode)))
        if st.st_size > max_bytes:
            raise error(_too_large(name, what, st.st_size, max_bytes))
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        raw = _CappedFileIO(fd, path=name, what=what, max_bytes=max_bytes, size=st.st_size, error=error)
    except BaseException:
        os.close(fd)
        raise
    return InputFile(raw, path=name, what=what, size=st.st_size, max_bytes=max_bytes)


def read_input(
    path: str | os.PathLike[str], *, what: str, max_bytes: int, error: Callable[[str], Exception]
) -> bytes:
    """The whole content of the input file ``path`` (at most ``max_bytes`` bytes), read once by
    :func:`open_input` (its checks and errors). For large files prefer :func:`open_input` and read
    or hash them in pieces."""
    with open_input(path, what=what, max_bytes=max_bytes, error=error) as fh:
        return fh.read()

