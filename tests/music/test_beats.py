"""Beat tracking on synthetic songs whose beats are known (generated here, nothing downloaded), the
bpm grid, and the clear errors for songs that cannot be used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from swarmchoreo.music import AudioError, beat_grid
from swarmchoreo.music.synth import synthetic_song


def write(path: Path, samples: np.ndarray, rate: int = 22050) -> Path:
    sf.write(str(path), np.asarray(samples, dtype=np.float32), rate)
    return path


def nearest(true: np.ndarray, found: np.ndarray) -> np.ndarray:
    """For each found beat, its distance (s) to the nearest true beat."""
    return np.min(np.abs(found[:, None] - true[None, :]), axis=1)


SONGS = [
    ("steady", 92.0, 0.0), ("steady", 121.0, 0.0), ("steady", 148.0, 0.0),
    ("tempo-change", 100.0, 130.0), ("quiet-intro", 110.0, 0.0), ("syncopated", 126.0, 0.0),
]


@pytest.mark.parametrize(("kind", "bpm", "after"), SONGS, ids=[f"{k}-{b:g}" for k, b, _ in SONGS])
def test_beats_of_synthetic_songs(tmp_path, kind, bpm, after):
    song = synthetic_song(kind, bpm=bpm, seconds=24.0, seed=7, bpm_after=after or None, intro=6.0)
    path = write(tmp_path / f"{kind}.wav", song.samples, song.rate)
    grid = beat_grid(path, meter=4)
    assert grid.source == "audio" and grid.path == path
    assert grid.duration == pytest.approx(24.0, abs=1e-3)
    errors = nearest(song.beats, grid.beats)
    assert np.percentile(errors, 95) < 0.020, "beats within 20 ms of the true ones (p95)"
    # almost every true beat is found (the tracker may drop one at either end)
    missed = nearest(grid.beats, song.beats[1:-1]) > 0.020
    assert np.count_nonzero(missed) <= 1
    if kind == "quiet-intro":
        assert grid.beats[0] > 6.0 - 0.02, "no beat in the quiet intro"
    if kind == "tempo-change":
        assert not grid.steady
        switch = song.beats[np.argmax(np.diff(song.beats) < 60.0 / bpm - 1e-6) + 1]
        assert grid.local_tempo(0.0, switch - 0.1) == pytest.approx(bpm, rel=0.01)
        assert grid.local_tempo(switch + 0.1, 24.0) == pytest.approx(after, rel=0.01)
    else:
        assert grid.steady
        assert grid.tempo == pytest.approx(bpm, rel=0.01)
    # downbeats: the bars' first beats
    assert np.mean(nearest(song.downbeats, grid.downbeats) < 0.02) >= 0.9


def test_lossy_songs_keep_their_beats(tmp_path):
    song = synthetic_song("steady", bpm=120.0, seconds=16.0, seed=3)
    for suffix, fmt, level in ((".ogg", "OGG", 1.0), (".mp3", "MP3", 0.9)):  # the lowest qualities
        path = tmp_path / f"lossy{suffix}"
        sf.write(str(path), song.samples, song.rate, format=fmt, compression_level=level)
        grid = beat_grid(path)
        assert np.percentile(nearest(song.beats, grid.beats), 95) < 0.020, fmt
        assert grid.tempo == pytest.approx(120.0, rel=0.01)


def test_a_click_track_with_a_given_bpm(tmp_path):
    song = synthetic_song("click", bpm=100.0, seconds=10.0)
    path = write(tmp_path / "click.wav", song.samples)
    grid = beat_grid(path, bpm=100.0, first_beat=0.3, meter=3)
    assert grid.source == "bpm" and grid.tempo == 100.0 and grid.meter == 3
    np.testing.assert_allclose(grid.beats, 0.3 + 0.6 * np.arange(17), atol=1e-12)
    np.testing.assert_allclose(grid.downbeats, grid.beats[::3])


def test_the_same_song_is_analysed_once(tmp_path, monkeypatch):
    from swarmchoreo.music import beats as beats_module

    song = synthetic_song("click", bpm=120.0, seconds=8.0)
    path = write(tmp_path / "again.wav", song.samples)
    calls = []
    real = beats_module.track_beats
    monkeypatch.setattr(beats_module, "track_beats", lambda audio: calls.append(1) or real(audio))
    first = beat_grid(path)
    second = beat_grid(path)
    assert len(calls) == 1 and np.array_equal(first.beats, second.beats)
    write(path, song.samples[::-1].copy())  # a changed file is analysed again
    beat_grid(path)
    assert len(calls) == 2


def test_songs_that_cannot_be_used_name_the_file(tmp_path):
    rate = 22050
    t = np.arange(rate * 6) / rate
    cases = {
        "garbage.wav": b"RIFF\x00\x00\x00\x00WAVEnot audio at all",
        "silence.wav": np.zeros(t.size),
        "hum.flac": 0.3 * np.sin(2 * np.pi * 220 * t),  # a steady tone: loud, but no beat
    }
    expected = {"garbage.wav": "cannot be read as audio", "silence.wav": "silent", "hum.flac": "no beat"}
    for name, content in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            sf.write(str(path), content.astype(np.float32), rate)
        with pytest.raises(AudioError, match=expected[name]) as info:
            beat_grid(path)
        assert str(path) in str(info.value) and info.value.file == str(path)
    with pytest.raises(AudioError, match="no such file"):
        beat_grid(tmp_path / "missing.ogg")
    (tmp_path / "notes.txt").write_text("la la la")
    with pytest.raises(AudioError, match=r"not a song file \(\.txt\)"):
        beat_grid(tmp_path / "notes.txt")


def test_the_song_formats_decode(tmp_path):
    from swarmchoreo.music import read_audio

    song = synthetic_song("click", bpm=120.0, seconds=3.0)
    for suffix, fmt, subtype in ((".wav", "WAV", "PCM_16"), (".flac", "FLAC", "PCM_16"), (".ogg", "OGG", "VORBIS"),
                                 (".mp3", "MP3", "MPEG_LAYER_III")):
        path = tmp_path / f"song{suffix}"
        sf.write(str(path), np.stack([song.samples, song.samples], axis=1), song.rate, format=fmt, subtype=subtype)
        audio = read_audio(path)
        assert audio.rate == song.rate
        assert audio.duration == pytest.approx(3.0, abs=0.1)  # MP3 pads a frame
        assert float(np.max(np.abs(audio.samples))) == pytest.approx(float(np.max(np.abs(song.samples))), rel=0.2)
