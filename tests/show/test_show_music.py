"""Shows set to music: every boundary on a beat of the song (synthetic songs with known beats,
generated here), beats and bars as durations, beat frequencies at the song's tempo, the song in the
plan directory, and clear errors for songs that cannot carry the show."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from swarmchoreo.core.errors import PlanMismatchError, ShowFileError
from swarmchoreo.music.synth import synthetic_song
from swarmchoreo.show import load_show

HEAD = """version: 1
drones: 4
space: {min: [-3, -3, 0], max: [3, 3, 3]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
"""
GRID = "{type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}"


def write_song(folder: Path, name: str, kind: str = "steady", **kw) -> tuple[Path, object]:
    song = synthetic_song(kind, **kw)  # type: ignore[arg-type]
    path = folder / name
    sf.write(str(path), song.samples, song.rate)
    return path, song


def write_show(folder: Path, text: str, name: str = "show.yaml") -> Path:
    path = folder / name
    path.write_text(HEAD + text)
    return path


def wave(name: str, duration: str, beats: float = 4) -> str:
    return (f"  - wave:\n      name: {name}\n      {duration}\n      layout: {GRID}\n"
            f"      modes:\n        - {{mu: [1, 1], sin: [0, 0, 0.2], frequency: {{beats: {beats}}}}}\n")


def off_beat(times: np.ndarray, beats: np.ndarray) -> np.ndarray:
    return np.min(np.abs(times[:, None] - beats[None, :]), axis=1)


def test_every_boundary_falls_on_a_true_beat(tmp_path):
    _, song = write_song(tmp_path, "song.wav", bpm=128.0, seconds=24.0, seed=2)
    show_file = write_show(tmp_path, f"""music: {{file: song.wav, offset: 0.25, meter: 4}}
home: {{type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 0]}}
takeoff: {{duration: 4}}
landing: {{duration: 3}}
sequence:
{wave("bars", "duration_bars: 2")}  - transition: {{duration_beats: 4}}
{wave("seconds", "duration: 5.3", beats=2)}""")
    show = load_show(show_file)
    assert show.music is not None
    assert show.music.path == tmp_path / "song.wav" and show.music.offset == 0.25 and show.music.meter == 4
    assert show.tempo == pytest.approx(128.0, rel=0.01)
    period = 60.0 / 128.0
    timeline = show.timeline()
    boundaries = np.array([s.end for s in timeline])  # show time; song time is t + 0.25
    assert np.max(off_beat(boundaries + 0.25, song.beats)) < 0.020
    spans = {s.name: s.duration for s in timeline}
    assert spans["bars"] == pytest.approx(8 * period, abs=0.02)
    assert spans["transition-1"] == pytest.approx(4 * period, abs=0.02)
    assert spans["seconds"] == pytest.approx(round(5.3 / period) * period, abs=0.02)
    assert spans["takeoff"] == pytest.approx(4.0, abs=period / 2 + 0.02)
    first, second = show.primitives()
    assert first.frequencies[0] / (2 * math.pi) == pytest.approx(128.0 / 60 / 4, rel=0.01)
    assert second.frequencies[0] / (2 * math.pi) == pytest.approx(128.0 / 60 / 2, rel=0.01)


def test_where_the_tempo_changes_the_detected_beats_are_used(tmp_path):
    _, song = write_song(tmp_path, "change.wav", "tempo-change", bpm=100.0, bpm_after=130.0, seconds=30.0, seed=4)
    show_file = write_show(tmp_path, f"""music: {{file: change.wav}}
sequence:
{wave("a", "duration_beats: 12")}  - transition: {{duration_beats: 8}}
{wave("b", "duration_beats: 8")}  - transition: {{duration_beats: 8}}
{wave("c", "duration_beats: 16", beats=2)}""")
    show = load_show(show_file)
    boundaries = np.array([s.end for s in show.timeline()])
    assert np.percentile(off_beat(boundaries, song.beats), 95) < 0.020
    last = show.timeline()[-1]
    assert last.start > song.beats[np.argmax(np.diff(song.beats) < 0.6 - 1e-6) + 1], "c lies after the change"
    assert show.primitives()[-1].frequencies[0] / (2 * math.pi) == pytest.approx(130.0 / 60 / 2, rel=0.01)
    assert last.duration == pytest.approx(16 * 60 / 130.0, abs=0.02)


def test_a_click_track_with_its_bpm(tmp_path):
    write_song(tmp_path, "click.flac", "click", bpm=90.0, seconds=20.0)
    show = load_show(write_show(tmp_path, f"""music: {{file: click.flac, bpm: 90, first_beat: 0.0, meter: 3}}
sequence:
{wave("a", "duration_bars: 2")}  - transition: {{duration_beats: 3}}
{wave("b", "duration: 4")}"""))
    assert [round(s.end, 9) for s in show.timeline()] == [4.0, 6.0, round(6.0 + 6 * 2 / 3, 9)]


@pytest.mark.parametrize(
    ("music", "sequence", "field", "message"),
    [
        ("{file: nothere.wav}", None, "music.file", "no such file"),
        ("{file: silent.wav}", None, "music.file", "silent"),
        ("{file: short.wav}", None, "sequence[1].transition", "shorter than the show"),
        ("{file: song.wav, first_beat: 1.0}", None, "music.first_beat", "first_beat goes with bpm"),
        ("{file: song.wav}", wave("a", "duration_beats: 2.5"), "sequence[0].wave.duration_beats", "whole beats"),
        (None, wave("a", "duration_bars: 2"), "sequence[0].wave.duration_bars", "bars need music"),
    ],
    ids=["missing", "silent", "too-short", "first-beat", "fractional-beats", "bars-without-music"],
)
def test_songs_and_fields_that_cannot_work_are_clear_errors(tmp_path, music, sequence, field, message):
    write_song(tmp_path, "song.wav", "click", bpm=120.0, seconds=12.0)
    write_song(tmp_path, "short.wav", "click", bpm=120.0, seconds=3.3)
    sf.write(str(tmp_path / "silent.wav"), np.zeros(22050 * 4, dtype=np.float32), 22050)
    body = sequence or (wave("a", "duration_beats: 4") + "  - transition: {duration_beats: 4}\n" +
                        wave("b", "duration_beats: 4"))
    text = (f"music: {music}\n" if music else "") + "sequence:\n" + body
    path = write_show(tmp_path, text)
    with pytest.raises(ShowFileError) as info:
        load_show(path)
    err = info.value
    assert err.field == field and message in str(err)
    assert err.file == str(path) and err.line is not None
    if field == "music.file":
        assert err.line == 6
        assert str(tmp_path / music.split()[1].rstrip("}")) in str(err)
    if field.startswith("sequence[1]"):
        assert str(tmp_path / "short.wav") in str(err)


def test_tempo_and_music_together_are_refused(tmp_path):
    write_song(tmp_path, "song.wav", "click", bpm=120.0, seconds=12.0)
    path = write_show(tmp_path, "tempo: 120\nmusic: {file: song.wav}\nsequence:\n" + wave("a", "duration_beats: 4"))
    with pytest.raises(ShowFileError, match="not both") as info:
        load_show(path)
    assert info.value.field == "tempo" and info.value.line == 6


def test_the_cli_names_the_song_and_exits_2(cli, tmp_path):
    (tmp_path / "broken.mp3").write_bytes(b"ID3 but nothing else")
    path = write_show(tmp_path, "music: {file: broken.mp3}\nsequence:\n" + wave("a", "duration_beats: 4"))
    code, text = cli("check", str(path))
    assert code == 2
    assert "music.file" in text and str(tmp_path / "broken.mp3") in text and "cannot be read as audio" in text


@pytest.mark.slow
def test_the_song_travels_in_the_plan_directory_and_the_viewer(cli, tmp_path):
    from swarmchoreo.io.planfile import read_plan
    from swarmchoreo.workflows import plan_and_prove

    song_path, _ = write_song(tmp_path, "song.ogg", "click", bpm=120.0, seconds=16.0)
    data, rate = sf.read(str(song_path))
    sf.write(str(song_path), data, rate, format="OGG", subtype="VORBIS")
    show_file = write_show(tmp_path, "music: {file: song.ogg, offset: 0.5}\nsequence:\n" + wave("a", "duration_bars: 1")
                           + "  - transition: {duration_beats: 6}\n" + wave("b", "duration_bars: 1", beats=2))
    result = plan_and_prove(show_file, out=tmp_path / "plan")
    assert result.safe and result.show.music is not None
    moved = tmp_path / "elsewhere" / "plan"
    shutil.copytree(tmp_path / "plan", moved)
    song_path.unlink()  # the plan directory needs no song outside it
    copy = moved / "music" / "song.ogg"
    assert copy.is_file()
    choreo = read_plan(moved)
    assert [s.end for s in choreo.segments] == [s.end for s in result.show.timeline()]
    code, text = cli("view", str(moved))
    assert code == 0, text
    html = (moved / "viewer.html").read_text()
    assert '<audio id="song"' in html and '"offset":0.5' in html.replace(" ", "")
    # the song is evidence too: another song in its place is refused
    other = synthetic_song("click", bpm=120.0, seconds=16.0, seed=9)
    sf.write(str(copy), other.samples * 0.5, other.rate, format="OGG", subtype="VORBIS")
    with pytest.raises(PlanMismatchError, match=r"music/song\.ogg differs"):
        read_plan(moved)
