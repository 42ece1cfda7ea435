"""Atomic file and directory writing used by every exporter."""

from __future__ import annotations

import os
import stat

import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.core.files import atomic_directory, atomic_file, write_text_atomic


def test_file_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "a.txt"
    with pytest.raises(RuntimeError), atomic_file(path) as tmp:
        tmp.write_text("half")
        assert not path.exists()
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    write_text_atomic(path, "whole\n")
    assert path.read_text() == "whole\n"
    mode = stat.S_IMODE(path.stat().st_mode)
    assert mode == 0o666 & ~_umask()


def test_file_overwrite_rules(tmp_path):
    path = tmp_path / "a.txt"
    write_text_atomic(path, "one")
    with pytest.raises(OutputExistsError):
        write_text_atomic(path, "two")
    assert path.read_text() == "one"
    write_text_atomic(path, "two", overwrite=True)
    assert path.read_text() == "two"
    (tmp_path / "d").mkdir()
    with pytest.raises(ExportError, match="directory"):
        write_text_atomic(tmp_path / "d", "x", overwrite=True)


def test_directory_replaced_atomically(tmp_path):
    out = tmp_path / "out"
    out.mkdir()  # an empty directory is not an existing output
    with atomic_directory(out, marker="a") as tmp:
        (tmp / "a").write_text("1")
        assert not (out / "a").exists()
    assert (out / "a").read_text() == "1"
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~_umask()
    with pytest.raises(OutputExistsError), atomic_directory(out, marker="a"):
        pass
    with pytest.raises(ValueError), atomic_directory(out, overwrite=True, marker="a") as tmp:
        (tmp / "b").write_text("2")
        raise ValueError("interrupted")
    assert sorted(p.name for p in out.iterdir()) == ["a"]
    with atomic_directory(out, overwrite=True, marker="a") as tmp:
        (tmp / "b").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_directory_that_is_not_an_export_is_never_replaced(tmp_path):
    precious = tmp_path / "home"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(ExportError, match="does not look like an earlier export"), atomic_directory(
        precious, overwrite=True
    ):
        pass
    assert (precious / "thesis.tex").read_text() == "years of work"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
