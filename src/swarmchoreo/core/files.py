"""Atomic writing of export files and directories: write next to the destination, then rename.

An interrupted export never leaves a half-written file under the final name: the data goes to a
hidden temporary sibling (``.NAME.tmp-XXXXXX``) that is renamed onto the destination only once it
is complete (``os.replace``, atomic on POSIX and Windows for files). A directory is replaced by
moving the old one aside first, so the destination either holds the old complete output, nothing
(for an instant), or the new complete output.

Existing outputs are never overwritten unless ``overwrite=True``; otherwise
:class:`~swarmchoreo.core.errors.OutputExistsError` is raised before any work is done.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from swarmchoreo.core.errors import ExportError, OutputExistsError

__all__ = ["atomic_directory", "atomic_file", "check_destination", "write_bytes_atomic", "write_text_atomic"]


def check_destination(
    path: str | os.PathLike[str], *, overwrite: bool, directory: bool, marker: str | None = None
) -> Path:
    """Validate an output path before exporting to it and return it as an absolute Path.

    Raises OutputExistsError if it exists and ``overwrite`` is False (an empty directory does not
    count as an existing output), and ExportError if it exists with the wrong kind (a file where a
    directory is wanted or the reverse), if its parent directory does not exist, or if it is a
    non-empty directory without the file ``marker`` (when given): only earlier exports are replaced.
    """
    dest = Path(os.path.abspath(path))
    parent = dest.parent
    if not parent.is_dir():
        raise ExportError(f"cannot write {dest}: directory {parent} does not exist")
    if dest.exists() or dest.is_symlink():
        if directory and not dest.is_dir():
            raise ExportError(f"cannot write directory {dest}: a file of that name exists")
        if not directory and dest.is_dir():
            raise ExportError(f"cannot write file {dest}: a directory of that name exists")
        empty_dir = directory and dest.is_dir() and not any(dest.iterdir())
        if not overwrite and not empty_dir:
            raise OutputExistsError(f"{dest} already exists (pass overwrite=True to replace it)")
        if directory and marker is not None and not empty_dir and not (dest / marker).is_file():
            raise ExportError(
                f"refusing to replace {dest}: it is not empty and has no {marker}, so it does not look like an "
                "earlier export; choose a new or empty directory"
            )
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
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.name}.tmp-", dir=dest.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the final file ordinary permissions
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if not overwrite and (dest.exists() or dest.is_symlink()):
            raise OutputExistsError(f"{dest} appeared while exporting (pass overwrite=True to replace it)")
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


@contextlib.contextmanager
def atomic_directory(
    path: str | os.PathLike[str], *, overwrite: bool = False, marker: str | None = "manifest.json"
) -> Iterator[Path]:
    """Context manager yielding a fresh temporary directory next to ``path``.

    Fill it inside the ``with`` block. On normal exit its files are flushed and it replaces
    ``path`` (an existing ``path`` is moved aside first and deleted afterwards); on an exception it
    is deleted and ``path`` is untouched. With ``overwrite``, a non-empty existing directory is only
    replaced if it contains the file ``marker`` (a previous export's manifest): a directory that
    does not look like an export (say, the user's home) is never deleted (ExportError).
    """
    dest = check_destination(path, overwrite=overwrite, directory=True, marker=marker)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=dest.parent))
    old: Path | None = None
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp creates 0700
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
            elif overwrite:
                old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
                os.replace(dest, old / dest.name)
            else:
                raise OutputExistsError(f"{dest} appeared while exporting (pass overwrite=True to replace it)")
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
