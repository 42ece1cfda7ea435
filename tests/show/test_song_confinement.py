"""A show's song stays in the show file's folder: ``..``, absolute paths and symbolic links out of it
are refused at load (``music.file`` and its line), a subfolder is fine, and a plan directory's
copy (the ``music_file`` override) keeps working."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import soundfile as sf

from swarmchoreo.core.errors import ShowFileError
from swarmchoreo.music.synth import synthetic_song
from swarmchoreo.show import load_show, loads_show

SHOW = """version: 1
drones: 4
space: {min: [-3, -3, 0], max: [3, 3, 3]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
music: {file: SONG, bpm: 120}
sequence:
  - wave:
      name: a
      duration_beats: 8
      layout: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {beats: 4}}
"""
MUSIC_LINE = 6


def write_song(path: Path) -> Path:
    song = synthetic_song("click", bpm=120.0, seconds=10.0, seed=3)
    path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(path), song.samples, song.rate)
    return path


def write_show(folder: Path, song: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "show.yaml"
    path.write_text(SHOW.replace("SONG", repr(song) if song.startswith(("/", "~")) else song))
    return path


def refused(path: Path) -> ShowFileError:
    with pytest.raises(ShowFileError) as info:
        load_show(path)
    err = info.value
    assert err.field == "music.file" and err.line == MUSIC_LINE and err.file == str(path)
    assert err.hint is not None and "copy the song next to the show file" in err.hint
    return err


def test_a_song_in_the_parent_folder_is_refused(tmp_path: Path) -> None:
    write_song(tmp_path / "x.wav")  # a real song: the old loader read it
    err = refused(write_show(tmp_path / "show", "../x.wav"))
    assert "'../x.wav'" in str(err) and "outside the show file's folder" in str(err)
    assert str((tmp_path / "x.wav").resolve()) in str(err)


def test_a_deep_escape_is_refused(tmp_path: Path) -> None:
    write_song(tmp_path / "secret" / "x.wav")
    err = refused(write_show(tmp_path / "shows" / "a", "../../secret/x.wav"))
    assert "outside the show file's folder" in str(err)


def test_an_escape_through_a_subfolder_is_refused(tmp_path: Path) -> None:
    write_song(tmp_path / "x.wav")
    (tmp_path / "show" / "songs").mkdir(parents=True)
    refused(write_show(tmp_path / "show", "songs/../../x.wav"))


def test_an_absolute_song_path_is_refused(tmp_path: Path) -> None:
    song = write_song(tmp_path / "elsewhere" / "x.wav")
    err = refused(write_show(tmp_path / "show", str(song)))
    assert "absolute path" in str(err)
    # even one that points into the show's own folder: the show file names its song relative to itself
    inside = write_song(tmp_path / "show" / "y.wav")
    refused(write_show(tmp_path / "show", str(inside)))


def test_a_home_relative_song_path_is_refused(tmp_path: Path) -> None:
    err = refused(write_show(tmp_path / "show", "~/x.wav"))
    assert "absolute path" in str(err)


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links")
def test_a_symbolic_link_out_of_the_folder_is_refused(tmp_path: Path) -> None:
    song = write_song(tmp_path / "secret" / "x.wav")
    folder = tmp_path / "show"
    folder.mkdir()
    (folder / "song.wav").symlink_to(song)
    err = refused(write_show(folder, "song.wav"))
    assert str(song.resolve()) in str(err)
    (folder / "all").symlink_to(tmp_path / "secret", target_is_directory=True)
    refused(write_show(folder, "all/x.wav"))


@pytest.mark.skipif(not Path("/dev/zero").exists() or not hasattr(os, "symlink"), reason="no /dev/zero")
def test_a_link_to_a_device_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "show"
    folder.mkdir()
    (folder / "zero.wav").symlink_to("/dev/zero")
    refused(write_show(folder, "zero.wav"))


def test_a_song_in_a_subfolder_is_accepted(tmp_path: Path) -> None:
    song = write_song(tmp_path / "show" / "music" / "x.wav")
    show = load_show(write_show(tmp_path / "show", "music/x.wav"))
    assert show.music is not None and show.music.path.resolve() == song.resolve()
    assert show.music.file == "music/x.wav"
    show = load_show(write_show(tmp_path / "show", "./music/../music/x.wav"))
    assert show.music is not None and show.music.path.resolve() == song.resolve()


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links")
def test_a_link_within_the_folder_is_accepted(tmp_path: Path) -> None:
    song = write_song(tmp_path / "show" / "songs" / "x.wav")
    (tmp_path / "show" / "song.wav").symlink_to(song)
    show = load_show(write_show(tmp_path / "show", "song.wav"))
    assert show.music is not None


def test_a_relative_show_path_confines_to_its_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_song(tmp_path / "x.wav")
    write_show(tmp_path / "show", "../x.wav")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ShowFileError) as info:
        load_show(Path("show") / "show.yaml")
    assert info.value.field == "music.file"
    write_song(tmp_path / "show" / "x.wav")
    write_show(tmp_path / "show", "x.wav")
    assert load_show(Path("show") / "show.yaml").music is not None


def test_a_show_given_as_text_keeps_its_song_in_the_current_folder(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    write_song(tmp_path / "x.wav")
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    with pytest.raises(ShowFileError) as info:
        loads_show(SHOW.replace("SONG", "../x.wav"), file="text.yaml")
    assert info.value.field == "music.file" and info.value.line == MUSIC_LINE
    monkeypatch.chdir(tmp_path)
    assert loads_show(SHOW.replace("SONG", "x.wav"), file="text.yaml").music is not None


def test_the_music_file_override_is_not_confined(tmp_path: Path) -> None:
    """A plan directory's copy, or the song given to `swarmchoreo beats SONG --show`, is the caller's
    choice: the show's own `music.file` is not consulted."""
    song = write_song(tmp_path / "plan" / "music" / "x.wav")
    show_file = write_show(tmp_path / "plan", "../../somewhere/x.wav")
    show = load_show(show_file, music_file=song)
    assert show.music is not None and show.music.path == song
    other = write_song(tmp_path / "other" / "y.wav")
    show = load_show(show_file, music_file=other)
    assert show.music is not None and show.music.path == other


def test_the_cli_refuses_with_exit_2_naming_the_field(cli, tmp_path: Path) -> None:
    write_song(tmp_path / "x.wav")
    path = write_show(tmp_path / "show", "../x.wav")
    code, text = cli("check", str(path))
    assert code == 2
    assert f"{path}:{MUSIC_LINE}: music.file:" in text and "outside the show file's folder" in text
    assert "copy the song next to the show file" in text
