"""Atomic file and directory writing used by every exporter."""

from __future__ import annotations

import os
import stat

import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.core.files import (
    atomic_directory,
    atomic_file,
    describe_existing,
    earlier_output,
    is_temporary,
    write_text_atomic,
)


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


OURS = '{"producer": "swarmchoreo", "format": "test-output"}\n'


def test_directory_replaced_atomically(tmp_path):
    out = tmp_path / "out"
    out.mkdir()  # an empty directory is not an existing output
    with atomic_directory(out) as tmp:
        (tmp / "manifest.json").write_text(OURS)
        (tmp / "a").write_text("1")
        assert not (out / "a").exists()
    assert (out / "a").read_text() == "1"
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~_umask()
    with pytest.raises(OutputExistsError), atomic_directory(out):
        pass
    with pytest.raises(ValueError), atomic_directory(out, overwrite=True) as tmp:
        (tmp / "b").write_text("2")
        raise ValueError("interrupted")
    assert sorted(p.name for p in out.iterdir()) == ["a", "manifest.json"]
    with atomic_directory(out, overwrite=True) as tmp:
        (tmp / "b").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize(
    "manifest",
    [
        '{"name": "my-web-app", "version": "1.0.0"}',  # a web app's manifest.json
        '{"producer": "someone-else"}',
        '["producer", "swarmchoreo"]',
        "not json at all",
        "",
    ],
)
def test_a_foreign_manifest_json_does_not_make_a_directory_replaceable(tmp_path, manifest):
    app = tmp_path / "webapp"
    (app / "src").mkdir(parents=True)
    (app / "index.html").write_text("<html>")
    (app / "src" / "main.js").write_text("code")
    (app / "manifest.json").write_text(manifest)
    with pytest.raises(ExportError, match="does not look like an earlier export"), atomic_directory(
        app, overwrite=True
    ) as tmp:
        (tmp / "x").write_text("new")
    assert (app / "index.html").read_text() == "<html>" and (app / "src" / "main.js").read_text() == "code"
    assert earlier_output(app) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["webapp"]


def test_replacing_says_what_it_replaces(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(OURS)
    assert describe_existing(out) == f"{out} (an earlier test-output)"
    assert describe_existing(tmp_path / "nothing") is None


def test_temporaries_of_killed_runs_are_cleaned_by_the_next_write(tmp_path):
    dead = _dead_pid()
    stale_dir = tmp_path / f".plan.tmp-{dead}-0123abcd"
    stale_dir.mkdir()
    (stale_dir / "plan.npz").write_bytes(b"half")
    stale_file = tmp_path / f".out.skyc.tmp-{dead}-89abcdef"
    stale_file.write_bytes(b"half")
    old_legacy = tmp_path / ".plan.tmp-k2j3h4"  # an older version's name, without a process id
    old_legacy.mkdir()
    os.utime(old_legacy, (1.0e9, 1.0e9))
    running = tmp_path / f".other.tmp-{os.getpid()}-00000000"  # a write still in progress
    running.mkdir()
    young_legacy = tmp_path / ".other.tmp-abcdef"
    young_legacy.mkdir()
    unrelated = tmp_path / ".hidden"
    unrelated.write_text("mine")
    write_text_atomic(tmp_path / "new.txt", "x")
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["new.txt", running.name, young_legacy.name, ".hidden"])
    assert is_temporary(stale_dir) and is_temporary(old_legacy) and not is_temporary(unrelated)


def test_an_output_moved_aside_by_a_killed_replacement_is_restored(tmp_path):
    aside = tmp_path / f".plan.old-{_dead_pid()}-0123abcd"
    (aside / "plan").mkdir(parents=True)
    (aside / "plan" / "manifest.json").write_text(OURS)
    write_text_atomic(tmp_path / "other.txt", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt", "plan"]
    assert (tmp_path / "plan" / "manifest.json").read_text() == OURS


def test_temporary_names_are_never_outputs(tmp_path):
    with pytest.raises(ExportError, match="reserved"):
        write_text_atomic(tmp_path / ".a.txt.tmp-1-abc", "x")


def test_one_permission_policy_even_when_replacing(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")
    path.chmod(0o600)
    write_text_atomic(path, "new", overwrite=True)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~_umask()


def _dead_pid() -> int:
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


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
