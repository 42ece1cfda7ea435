"""Takeoff and landing take their duration like every sequence entry: exactly one of ``duration``
(seconds), ``duration_beats`` (needs ``tempo`` or ``music``) or ``duration_bars`` (needs ``music``),
with the same validation and the same located errors. The expected spans are computed here from the
bpm (songs are click tracks given with their ``bpm``, so their beats are exact)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import soundfile as sf

import swarmchoreo as sc
from swarmchoreo.music.synth import synthetic_song
from swarmchoreo.show import loads_show

HEAD = """version: 1
drones: 4
space: {min: [-3, -3, 0], max: [3, 3, 3]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
home: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 0]}
sync: {mode: none}
"""


def wave(duration: str, name: str = "a") -> str:
    return (f"  - wave:\n      name: {name}\n      {duration}\n"
            "      layout: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}\n"
            "      modes:\n        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.5}}\n")


def show_text(top: str, phases: str, sequence: str | None = None) -> str:
    return HEAD + top + phases + "sequence:\n" + (sequence or wave("duration_beats: 8"))


def line_of(text: str, start: str) -> int:
    """1-based line of the first line of ``text`` starting with ``start``."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


def spans(show: sc.Show) -> list[tuple[str, float, float]]:
    return [(s.name, s.start, s.end) for s in show.timeline()]


def load_error(text: str) -> sc.ShowFileError:
    with pytest.raises(sc.ShowFileError) as info:
        loads_show(text, file="t.yaml")
    return info.value


def click_show(tmp_path: Path, text: str, bpm: float, seconds: float = 20.0) -> Path:
    song = synthetic_song("click", bpm=bpm, seconds=seconds)
    sf.write(str(tmp_path / "click.wav"), song.samples, song.rate)
    path = tmp_path / "show.yaml"
    path.write_text(text)
    return path


# -- with a tempo -------------------------------------------------------------------------------------
@pytest.mark.parametrize("bpm", [120.0, 90.0])
def test_takeoff_and_landing_in_beats_with_a_tempo(bpm: float) -> None:
    beat = 60.0 / bpm
    show = loads_show(show_text(f"tempo: {bpm:g}\n", "takeoff: {duration_beats: 8}\nlanding: {duration_beats: 6}\n"))
    expected = [("takeoff", 0.0, 8 * beat), ("a", 8 * beat, 16 * beat), ("landing", 16 * beat, 22 * beat)]
    assert spans(show) == [(n, pytest.approx(s), pytest.approx(e)) for n, s, e in expected]
    assert show.takeoff_duration == pytest.approx(8 * beat)
    assert show.landing_duration == pytest.approx(6 * beat)


def test_fractional_beats_with_a_tempo_like_other_entries() -> None:
    show = loads_show(show_text("tempo: 120\n", "takeoff: {duration_beats: 2.5}\n", wave("duration: 3")))
    assert spans(show)[0] == ("takeoff", 0.0, pytest.approx(1.25))
    assert spans(show)[-1] == ("landing", pytest.approx(4.25), pytest.approx(8.25))  # default 4 s landing


def test_seconds_and_defaults_are_unchanged() -> None:
    show = loads_show(show_text("", "takeoff: {duration: 3}\n", wave("duration: 5")))
    assert spans(show) == [("takeoff", 0.0, 3.0), ("a", 3.0, 8.0), ("landing", 8.0, 12.0)]
    show = loads_show(show_text("", "", wave("duration: 5")))
    assert spans(show) == [("takeoff", 0.0, 4.0), ("a", 4.0, 9.0), ("landing", 9.0, 13.0)]


# -- with music ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("offset", [0.0, 1.2])  # 1.2 s is two beats at 100 bpm: show time 0 is on a beat
def test_takeoff_in_beats_and_landing_in_bars_with_music(tmp_path: Path, offset: float) -> None:
    bpm, meter = 100.0, 3
    beat = 60.0 / bpm  # 0.6 s
    text = show_text(f"music: {{file: click.wav, bpm: {bpm:g}, first_beat: 0.0, meter: {meter}, offset: {offset}}}\n",
                     "takeoff: {duration_beats: 8}\nlanding: {duration_bars: 2}\n",
                     wave("duration_bars: 1") + "  - transition: {duration_beats: 4}\n" + wave("duration: 2", "b"))
    show = sc.load_show(click_show(tmp_path, text, bpm))
    takeoff_end = 8 * beat  # counted from show time 0, not from the song's start
    a_end = takeoff_end + meter * beat
    t_end = a_end + 4 * beat
    b_end = t_end + 3 * beat  # 2 s is nearest 3 beats (1.8 s)
    landed = b_end + 2 * meter * beat
    expected = [("takeoff", 0.0, takeoff_end), ("a", takeoff_end, a_end), ("transition-1", a_end, t_end),
                ("b", t_end, b_end), ("landing", b_end, landed)]
    assert spans(show) == [(n, pytest.approx(s, abs=1e-6), pytest.approx(e, abs=1e-6)) for n, s, e in expected]


def test_landing_in_beats_with_music_lasts_that_many_beats(tmp_path: Path) -> None:
    bpm = 120.0
    beat = 60.0 / bpm
    text = show_text(f"music: {{file: click.wav, bpm: {bpm:g}, first_beat: 0.0}}\n",
                     "takeoff: {duration_bars: 1}\nlanding: {duration_beats: 5}\n", wave("duration_beats: 6"))
    show = sc.load_show(click_show(tmp_path, text, bpm))
    expected = [("takeoff", 0.0, 4 * beat), ("a", 4 * beat, 10 * beat), ("landing", 10 * beat, 15 * beat)]
    assert spans(show) == [(n, pytest.approx(s, abs=1e-6), pytest.approx(e, abs=1e-6)) for n, s, e in expected]


def test_seconds_and_defaults_with_music_still_end_on_the_nearest_beat(tmp_path: Path) -> None:
    bpm = 100.0
    beat = 60.0 / bpm  # 0.6 s: 4 s is nearest 7 beats (4.2 s)
    text = show_text(f"music: {{file: click.wav, bpm: {bpm:g}, first_beat: 0.0}}\n", "landing: {duration: 2}\n",
                     wave("duration_beats: 5"))
    show = sc.load_show(click_show(tmp_path, text, bpm))
    expected = [("takeoff", 0.0, 7 * beat), ("a", 7 * beat, 12 * beat), ("landing", 12 * beat, 15 * beat)]
    assert spans(show) == [(n, pytest.approx(s, abs=1e-6), pytest.approx(e, abs=1e-6)) for n, s, e in expected]


def test_fractional_beats_with_music_are_refused_like_other_entries(tmp_path: Path) -> None:
    text = show_text("music: {file: click.wav, bpm: 120, first_beat: 0.0}\n", "takeoff: {duration_beats: 2.5}\n")
    path = click_show(tmp_path, text, 120.0)
    with pytest.raises(sc.ShowFileError) as info:
        sc.load_show(path)
    err = info.value
    assert err.file == str(path) and err.field == "takeoff.duration_beats"
    assert err.line == line_of(text, "takeoff:")
    assert "whole beats" in err.message and err.hint == "use 2"


# -- refused like other entries -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("key", "value"),
    [("takeoff", "{duration: 4, duration_beats: 8}"), ("landing", "{duration_beats: 4, duration_bars: 1}")],
)
def test_two_durations_are_refused_with_file_field_and_line(key: str, value: str) -> None:
    text = show_text("tempo: 120\n", f"{key}: {value}\n")
    err = load_error(text)
    assert err.file == "t.yaml" and err.field == f"{key}.duration"
    assert err.line == line_of(text, f"{key}:")
    assert "give exactly one of duration (seconds), duration_beats or duration_bars" in err.message
    # the very message and hint a sequence entry gets
    entry = load_error(show_text("tempo: 120\n", "", wave(f"duration: 8\n      {value[1:-1].split(', ')[1]}")))
    assert entry.field == "sequence[0].wave.duration"
    assert entry.message.split(" (got")[0] == err.message.split(" (got")[0] and entry.hint == err.hint


@pytest.mark.parametrize("key", ["takeoff", "landing"])
def test_bars_without_music_are_refused_like_other_entries(key: str) -> None:
    text = show_text("tempo: 120\n", f"{key}: {{duration_bars: 2}}\n")
    err = load_error(text)
    assert err.file == "t.yaml" and err.field == f"{key}.duration_bars"
    assert err.line == line_of(text, f"{key}:")
    entry = load_error(show_text("tempo: 120\n", "", wave("duration_bars: 2")))
    assert entry.field == "sequence[0].wave.duration_bars"
    assert "bars need music" in err.message and err.message == entry.message and err.hint == entry.hint


@pytest.mark.parametrize("key", ["takeoff", "landing"])
def test_beats_without_tempo_or_music_are_refused_like_other_entries(key: str) -> None:
    text = show_text("", f"{key}: {{duration_beats: 8}}\n", wave("duration: 4"))
    err = load_error(text)
    assert err.file == "t.yaml" and err.field == f"{key}.duration_beats"
    assert err.line == line_of(text, f"{key}:")
    entry = load_error(show_text("", "", wave("duration_beats: 8")))
    assert entry.field == "sequence[0].wave.duration_beats"
    assert "beats need a tempo" in err.message and err.message == entry.message and err.hint == entry.hint


def test_a_takeoff_in_beats_longer_than_a_day_is_refused() -> None:
    err = load_error(show_text("tempo: 1\n", "takeoff: {duration_beats: 2000}\n"))  # 2000 min
    assert err.field == "takeoff" and "24 h" in err.message


def test_phases_without_home_are_still_refused() -> None:
    text = show_text("tempo: 120\n", "landing: {duration_beats: 8}\n").replace(HEAD.splitlines()[5] + "\n", "")
    err = load_error(text)
    assert err.field == "landing" and "needs home" in err.message


# -- end to end ---------------------------------------------------------------------------------------
def test_a_show_with_a_takeoff_in_beats_plans_end_to_end() -> None:
    beat = 60.0 / 120.0
    show = loads_show(show_text("tempo: 120\n", "takeoff: {duration_beats: 8}\nlanding: {duration_beats: 8}\n"),
                      file="beats.yaml")
    with ThreadPoolExecutor(1) as pool:
        choreo = sc.plan_show(show, executor=pool)
    assert [(s.kind, s.start, s.end) for s in choreo.segments] == [
        ("takeoff", 0.0, pytest.approx(8 * beat)), ("primitive", pytest.approx(8 * beat), pytest.approx(16 * beat)),
        ("landing", pytest.approx(16 * beat), pytest.approx(24 * beat))]
    assert choreo.success and all(p.success for p in choreo.plans)
    assert choreo.verify().safe
