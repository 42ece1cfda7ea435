"""``swarmchoreo beats``: the tempo, the beat grid bar by bar and the figure; clear errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import soundfile as sf

from swarmchoreo.music.synth import synthetic_song


def test_beats_prints_the_grid_and_draws_the_figure(cli, tmp_path):
    song = synthetic_song("steady", bpm=128.0, seconds=16.0, seed=5)
    path = tmp_path / "song.wav"
    sf.write(str(path), song.samples, song.rate)
    figure = tmp_path / "beats.png"
    code, text = cli("beats", str(path), "-o", str(figure))
    assert code == 0, text
    assert re.search(r"tempo: 128\.0\d bpm \(steady\), meter 4", text)
    bars = [line.split() for line in text.splitlines() if line.strip().startswith("bar ")]
    assert len(bars) >= 7
    found = np.array([float(v) for bar in bars for v in bar[2:]])
    assert np.max(np.min(np.abs(found[:, None] - song.beats[None, :]), axis=1)) < 0.02
    first_of_bars = np.array([float(bar[2]) for bar in bars])
    assert np.max(np.min(np.abs(first_of_bars[:, None] - song.downbeats[None, :]), axis=1)) < 0.02
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    code, text = cli("beats", str(path), "-o", str(figure))
    assert code == 2 and "already exists" in text
    show = tmp_path / "show.yaml"
    show.write_text("""version: 1
drones: 1
music: {file: song.wav, offset: 1.0}
space: {min: [-3, -3, 0], max: [3, 3, 3]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - fourier: {name: hover, duration_bars: 2, layout: {type: points, points: [[0, 0, 1]]}}
""")
    code, text = cli("beats", str(path), "--show", str(show), "-o", str(figure), "--overwrite", "--json")
    assert code == 0, text


    doc, _ = json.JSONDecoder().raw_decode(text[text.index("{"):])  # stderr lines follow
    assert doc["tempo"] == pytest.approx(128.0, rel=0.01)
    (segment,) = doc["segments"]
    assert segment["name"] == "hover" and segment["start"] == 1.0
    # the show starts between two beats (song time 1.0): two bars later is 8 beats after the nearest one
    start_beat = int(np.argmin(np.abs(song.beats - 1.0)))
    assert segment["end"] == pytest.approx(song.beats[start_beat + 8], abs=0.02)


def test_beats_of_a_bad_song_is_exit_2_naming_it(cli, tmp_path):
    path = tmp_path / "quiet.wav"
    sf.write(str(path), np.zeros(22050 * 3, dtype=np.float32), 22050)
    figure = tmp_path / "quiet.png"
    code, text = cli("beats", str(path), "-o", str(figure))
    assert code == 2 and f"{path}: is silent" in text
    assert not figure.exists()
    code, text = cli("beats", str(tmp_path / "none.wav"), "-o", str(figure))
    assert code == 2 and "none.wav" in text and "no such file" in text
