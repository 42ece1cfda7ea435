"""The one atomic writer of swarmchoreo: write next to the destination, then rename.

An interrupted write never leaves a half-written file under the final name: the data goes to a
hidden temporary sibling ``.NAME.tmp-PID-XXXXXXXX`` (``PID``: the writing process) that is renamed
onto the destination only once it is complete (``os.replace``, atomic on POSIX and Windows for
files). A directory is replaced by moving the old one aside first (``.NAME.old-PID-XXXXXXXX``), so
the destination holds the old complete output, nothing (for an instant), or the new one.

Permission policy (one for every output): a written file gets ``0o666`` and a written directory
``0o777``, both minus the process umask — the permissions of a file created the ordinary way —
whether or not it replaces an earlier output (an earlier file's mode is not carried over).

Existing outputs are never overwritten unless ``overwrite=True``; otherwise
:class:`~swarmchoreo.core.errors.OutputExistsError` is raised before any work is done. A non-empty
directory is only ever replaced when it is an earlier swarmchoreo output: its ``manifest.json`` is a
JSON object whose ``producer`` is :data:`PRODUCER` (:func:`earlier_output`). Temporaries left by
killed runs (their process is gone) are deleted by the next write into the same parent directory
(:func:`clean_stale_temporaries`), and :func:`is_temporary` tells such names apart so that readers
never take one for an output.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from swarmchoreo.core.errors import ExportError, OutputExistsError

__all__ = [
    "MANIFEST",
    "PRODUCER",
    "atomic_directory",
    "atomic_file",
    "check_apart",
    "check_destination",
    "clean_stale_temporaries",
    "describe_existing",
    "earlier_output",
    "is_temporary",
    "write_bytes_atomic",
    "write_stream_atomic",
    "write_text_atomic",
]

PRODUCER = "swarmchoreo"
"""Value of the ``producer`` key of every ``manifest.json`` swarmchoreo writes (plans and exports):
the marker that lets ``overwrite`` replace a directory."""

MANIFEST = "manifest.json"
"""Name of the manifest file of every output directory."""

STALE_SECONDS = 3600.0
"""A temporary without a recorded process id (written by an older version) is stale after this long."""

_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-(?:(?P<pid>\d+)-)?[A-Za-z0-9_]+$")


def is_temporary(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is named like a temporary of this writer (``.NAME.tmp-*`` or ``.NAME.old-*``)."""
    return _TEMP_RE.match(Path(os.path.abspath(path)).name) is not None


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. PermissionError: it exists, owned by someone else
        return True
    return True


def clean_stale_temporaries(parent: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporaries of killed writers in ``parent``; returns what was deleted.

    A temporary is stale when the process that made it no longer runs (or, for a name without a
    process id, when it is older than :data:`STALE_SECONDS`); temporaries of running writers stay.
    A previous output moved aside by a killed replacement (``.NAME.old-*``) is put back under
    ``NAME`` when nothing took its place, instead of being deleted."""
    removed: list[Path] = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        if m is None:
            continue
        pid = m.group("pid")
        try:
            if pid is not None:
                if _process_alive(int(pid)):
                    continue
            elif now - entry.lstat().st_mtime < STALE_SECONDS:
                continue
            original = entry.parent / m.group("name")
            if m.group("kind") == "old" and (entry / original.name).exists() and not original.exists():
                # Killed between moving the previous output aside and putting the new one in place:
                # the previous output is the only copy, so it goes back under its name.
                os.replace(entry / original.name, original)
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            continue
        removed.append(entry)
    return removed


def _temp_name(dest: Path, kind: str) -> str:
    return f".{dest.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"


def earlier_output(directory: str | os.PathLike[str], marker: str = MANIFEST) -> dict[str, Any] | None:
    """The manifest of an earlier swarmchoreo output in ``directory``, or ``None`` when it is not one.

    It is one when its file ``marker`` is a regular file holding a JSON object whose ``producer``
    is :data:`PRODUCER`; a file of that name written by anything else does not count."""
    path = Path(directory) / marker
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > 64 * 1024 * 1024:
            return None
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and doc.get("producer") == PRODUCER:
        return doc
    return None


def describe_existing(path: str | os.PathLike[str], marker: str = MANIFEST) -> str | None:
    """A short description of what an output at ``path`` would replace, for messages (``None`` when
    nothing is there or only an empty directory)."""
    p = Path(os.path.abspath(path))
    if p.is_dir():
        if not any(p.iterdir()):
            return None
        doc = earlier_output(p, marker)
        what = doc.get("format", "output") if doc else "directory"
        return f"{p} (an earlier {what})" if doc else f"{p} ({what})"
    if p.exists() or p.is_symlink():
        return f"{p} (a file of {p.stat().st_size if p.exists() else 0} bytes)"
    return None


def check_destination(
    path: str | os.PathLike[str], *, overwrite: bool, directory: bool, marker: str | None = None
) -> Path:
    """Validate an output path before writing to it and return it as an absolute Path.

    Raises OutputExistsError if it exists and ``overwrite`` is False (an empty directory does not
    count as an existing output), and ExportError if it exists with the wrong kind (a file where a
    directory is wanted or the reverse), if its parent directory does not exist, or if it is a
    non-empty directory that is not an earlier swarmchoreo output (when ``marker`` is given, see
    :func:`earlier_output`): only earlier outputs are ever replaced.
    """
    dest = Path(os.path.abspath(path))
    parent = dest.parent
    if not parent.is_dir():
        raise ExportError(f"cannot write {dest}: directory {parent} does not exist")
    if is_temporary(dest):
        raise ExportError(f"cannot write {dest}: the name is reserved for temporaries of interrupted writes")
    if dest.exists() or dest.is_symlink():
        if directory and not dest.is_dir():
            raise ExportError(f"cannot write directory {dest}: a file of that name exists")
        if not directory and dest.is_dir():
            raise ExportError(f"cannot write file {dest}: a directory of that name exists")
        empty_dir = directory and dest.is_dir() and not any(dest.iterdir())
        if directory and marker is not None and not empty_dir and earlier_output(dest, marker) is None:
            raise ExportError(
                f"refusing to replace {dest}: it is not empty and has no swarmchoreo {marker}, so it does not look "
                "like an earlier export; choose a new or empty directory"
            )
        if not overwrite and not empty_dir:
            raise OutputExistsError(f"{dest} already exists (pass overwrite=True to replace it)")
    return dest


def check_apart(
    path: str | os.PathLike[str], source: str | os.PathLike[str], *, inside_ok: tuple[str, ...] = ()
) -> Path:
    """Refuse an output ``path`` that would overwrite its own input directory ``source``: equal to it,
    containing it, or inside it (except under one of the entries ``inside_ok`` of ``source``, e.g.
    ``("exports",)`` where a plan directory keeps its exports). Symlinks are resolved first. Raises
    :class:`~swarmchoreo.core.errors.ExportError` (exit 2) naming both; returns the resolved output."""
    dest = Path(os.path.realpath(path))
    src = Path(os.path.realpath(source))
    if dest == src or src.is_relative_to(dest):
        raise ExportError(f"cannot write {dest}: it is (or contains) the input {src} it is made from; "
                          "choose a new directory or file outside it")
    if dest.is_relative_to(src):
        first = dest.relative_to(src).parts[0]
        if first not in inside_ok:
            where = f" (only under {', '.join(f'{src / k}' for k in inside_ok)})" if inside_ok else ""
            raise ExportError(f"cannot write {dest}: it is inside the input {src}{where}; choose an output "
                              "outside it")
    return dest


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not supported on every platform / file system
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Context manager yielding a temporary path next to ``path``; on normal exit the temporary
    file is flushed to disk and renamed onto ``path``, on an exception it is deleted."""
    dest = check_destination(path, overwrite=overwrite, directory=False)
    clean_stale_temporaries(dest.parent)
    tmp = dest.parent / _temp_name(dest, "tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies: the policy
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if not overwrite and (dest.exists() or dest.is_symlink()):
            raise OutputExistsError(f"{dest} appeared while writing (pass overwrite=True to replace it)")
        os.replace(tmp, dest)
        _fsync_dir(dest.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, *, overwrite: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_file(path, overwrite=overwrite) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike[str], text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode("utf-8"), overwrite=overwrite)


def write_stream_atomic(
    path: str | os.PathLike[str], write: Callable[[IO[bytes]], object], *, overwrite: bool = False
) -> Path:
    """Call ``write(fh)`` on a binary file handle and put the result at ``path`` atomically (for
    writers that stream, such as ``Figure.savefig``); returns the path."""
    with atomic_file(path, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
        write(fh)
    return Path(path)


@contextlib.contextmanager
def atomic_directory(
    path: str | os.PathLike[str], *, overwrite: bool = False, marker: str | None = MANIFEST
) -> Iterator[Path]:
    """Context manager yielding a fresh temporary directory next to ``path``.

    Fill it inside the ``with`` block. On normal exit its files are flushed and it replaces
    ``path`` (an existing ``path`` is moved aside first and deleted afterwards); on an exception it
    is deleted and ``path`` is untouched. With ``overwrite``, a non-empty existing directory is only
    replaced if it is an earlier swarmchoreo output (:func:`earlier_output` with ``marker``): a
    directory that does not look like one (say, the user's home) is never deleted (ExportError).
    """
    dest = check_destination(path, overwrite=overwrite, directory=True, marker=marker)
    clean_stale_temporaries(dest.parent)
    tmp = dest.parent / _temp_name(dest, "tmp")
    tmp.mkdir(0o777)
    old: Path | None = None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        for item in tmp.rglob("*"):
            if item.is_file():
                with open(item, "rb+") as fh:
                    os.fsync(fh.fileno())
        if dest.exists() or dest.is_symlink():
            if not dest.is_dir():
                raise ExportError(f"cannot write directory {dest}: a file of that name appeared")
            if not any(dest.iterdir()):
                dest.rmdir()
            elif overwrite and (marker is None or earlier_output(dest, marker) is not None):
                old = dest.parent / _temp_name(dest, "old")
                old.mkdir(0o700)
                os.replace(dest, old / dest.name)
            elif overwrite:
                raise ExportError(f"refusing to replace {dest}: it changed while writing and is no earlier export")
            else:
                raise OutputExistsError(f"{dest} appeared while writing (pass overwrite=True to replace it)")
        os.replace(tmp, dest)
        _fsync_dir(dest.parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not dest.exists():
            # Put the previous output back if the final rename failed.
            with contextlib.suppress(OSError):
                os.replace(old / dest.name, dest)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
