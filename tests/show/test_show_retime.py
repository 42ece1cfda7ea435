"""Durations the planner may choose: ``duration: auto`` (transitions, takeoff and landing only) and
:meth:`Show.with_durations`, which re-times those entries as if the show file gave them in seconds.
The expected spans are computed here by hand from the tempo or the click track's bpm."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import soundfile as sf

import swarmchoreo as sc
import swarmchoreo.show.build as build_module
from swarmchoreo.music.synth import synthetic_song
from swarmchoreo.show import loads_show

HEAD = """version: 1
drones: 4
space: {min: [-3, -3, 0], max: [3, 3, 3]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sync: {mode: none}
"""
HOME = "home: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 0]}\n"


def wave(name: str, duration: str, kind: str = "wave") -> str:
    return (f"  - {kind}:\n      name: {name}\n      {duration}\n"
            "      layout: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}\n"
            "      modes:\n        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {beats: 4}}\n")


def transition(duration: str) -> str:
    return f"  - transition: {{{duration}}}\n"


def spans(show: sc.Show) -> list[tuple[str, float, float]]:
    return [(s.name, s.start, s.end) for s in show.timeline()]


def approx(expected: list[tuple[str, float, float]]) -> list[tuple[str, object, object]]:
    return [(n, pytest.approx(s, abs=1e-9), pytest.approx(e, abs=1e-9)) for n, s, e in expected]


def line_of(text: str, start: str) -> int:
    """1-based line of the first line of ``text`` starting with ``start``."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(start))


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
TEMPO_SHOW = (HEAD + "tempo: 120\n" + HOME + "takeoff: {duration_beats: 8}\nsequence:\n"
              + wave("a", "duration_beats: 8") + transition("duration: 2") + wave("b", "duration: 3")
              + transition("duration_beats: auto") + wave("c", "duration_beats: 6"))
# beat 0.5 s: takeoff 8 beats, a 8 beats, transition-1 2 s, b 3 s, transition-2 auto (4 beats), c 6 beats, landing 4 s
TEMPO_SPANS = [("takeoff", 0.0, 4.0), ("a", 4.0, 8.0), ("transition-1", 8.0, 10.0), ("b", 10.0, 13.0),
               ("transition-2", 13.0, 15.0), ("c", 15.0, 18.0), ("landing", 18.0, 22.0)]


def test_with_durations_on_a_tempo_show_shifts_every_later_segment() -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    assert spans(show) == approx(TEMPO_SPANS)
    retimed = show.with_durations({"sequence[1]": 3.25, "sequence[3]": 1.5, "takeoff": 2.0})
    expected = [("takeoff", 0.0, 2.0), ("a", 2.0, 6.0), ("transition-1", 6.0, 9.25), ("b", 9.25, 12.25),
                ("transition-2", 12.25, 13.75), ("c", 13.75, 16.75), ("landing", 16.75, 20.75)]
    assert spans(retimed) == approx(expected)
    assert [(p.name, p.start, p.end) for p in retimed.primitives()] == approx(
        [e for e in expected if e[0] in "abc"])
    assert retimed.duration == pytest.approx(20.75) and retimed.takeoff_duration == pytest.approx(2.0)
    assert [(t.name, a.name, b.name) for t, a, b in retimed.transitions()] == [
        ("transition-1", "a", "b"), ("transition-2", "b", "c")]
    # the primitives keep their motion (frequencies in beats of the tempo)
    assert [p.frequencies[0] for p in retimed.primitives()] == pytest.approx(
        [p.frequencies[0] for p in show.primitives()])
    # the original is unchanged
    assert spans(show) == approx(TEMPO_SPANS) and show.overrides == {}
    assert [(p.name, p.start, p.end) for p in show.primitives()] == approx([e for e in TEMPO_SPANS if e[0] in "abc"])
    assert retimed.overrides == {"sequence[1]": 3.25, "sequence[3]": 1.5, "takeoff": 2.0}
    assert retimed.limits == show.limits and retimed.spec is show.spec and retimed.name == show.name


def test_with_durations_is_what_a_duration_in_seconds_in_the_file_gives() -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    retimed = show.with_durations({"sequence[3]": 1.7, "landing": 2.5})
    written = loads_show(TEMPO_SHOW.replace("duration_beats: auto", "duration: 1.7") + "landing: {duration: 2.5}\n")
    assert spans(retimed) == spans(written)
    assert [p.start for p in retimed.primitives()] == [p.start for p in written.primitives()]


def test_with_durations_keeps_earlier_ones_and_is_deterministic() -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    once = show.with_durations({"sequence[1]": 1.0})
    twice = once.with_durations({"landing": 1.0, "sequence[1]": 1.5})
    assert twice.overrides == {"sequence[1]": 1.5, "landing": 1.0}
    assert spans(twice) == spans(show.with_durations({"sequence[1]": 1.5, "landing": 1.0}))
    assert spans(once) == spans(show.with_durations({"sequence[1]": 1.0}))
    assert spans(show.with_durations({})) == spans(show)
    assert spans(once)[2] == ("transition-1", 8.0, 9.0)


def test_segments_record_their_path_unit_and_beat_length() -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    timeline = show.timeline()
    assert [s.path for s in timeline] == ["takeoff", "sequence[0]", "sequence[1]", "sequence[2]", "sequence[3]",
                                          "sequence[4]", "landing"]
    assert all(s.path == s.field for s in timeline)
    assert [s.unit for s in timeline] == ["beats", "beats", "s", "s", "beats", "beats", "s"]
    assert [s.auto for s in timeline] == [False, False, False, False, True, False, False]
    assert all(s.beat_seconds == pytest.approx(0.5) and s.bar_seconds is None for s in timeline)
    plain = loads_show(HEAD + "sequence:\n" + wave("a", "duration: 3").replace("{beats: 4}", "{hz: 0.5}"))
    assert [(s.beat_seconds, s.bar_seconds, s.unit, s.auto) for s in plain.timeline()] == [(None, None, "s", False)]


# -- with music ---------------------------------------------------------------------------------------
MUSIC = "music: {file: click.wav, bpm: 100, first_beat: 0, meter: 3}\n"
MUSIC_SHOW = (HEAD + MUSIC + HOME + "takeoff: {duration_bars: auto}\nlanding: {duration_beats: auto}\nsequence:\n"
              + wave("a", "duration_beats: 4") + transition("duration: auto") + wave("b", "duration: 2")
              + transition("duration_bars: 1") + wave("c", "duration_bars: 1"))
# beat 0.6 s, bar 1.8 s: takeoff auto (1 bar), a 4 beats, transition-1 auto (3 s = 5 beats), b 2 s (nearest:
# 3 beats), transition-2 1 bar, c 1 bar, landing auto (4 beats)
MUSIC_SPANS = [("takeoff", 0.0, 1.8), ("a", 1.8, 4.2), ("transition-1", 4.2, 7.2), ("b", 7.2, 9.0),
               ("transition-2", 9.0, 10.8), ("c", 10.8, 12.6), ("landing", 12.6, 15.0)]


def test_with_durations_on_a_music_show_ends_on_the_nearest_beat(tmp_path: Path) -> None:
    show = sc.load_show(click_show(tmp_path, MUSIC_SHOW, 100.0))
    assert spans(show) == approx(MUSIC_SPANS)
    retimed = show.with_durations({"sequence[1]": 1.1, "sequence[3]": 2.0, "landing": 0.7})
    # 4.2 + 1.1 = 5.3 s is nearest beat 9 (5.4 s); b keeps its 3 beats; 7.2 + 2.0 = 9.2 s is nearest
    # beat 15 (9.0 s); c keeps its bar; 10.8 + 0.7 = 11.5 s is nearest beat 19 (11.4 s)
    expected = [("takeoff", 0.0, 1.8), ("a", 1.8, 4.2), ("transition-1", 4.2, 5.4), ("b", 5.4, 7.2),
                ("transition-2", 7.2, 9.0), ("c", 9.0, 10.8), ("landing", 10.8, 11.4)]
    assert spans(retimed) == approx(expected)
    assert [(p.name, p.start, p.end) for p in retimed.primitives()] == approx(
        [e for e in expected if e[0] in "abc"])
    beats = retimed.music.beats() if retimed.music is not None else None
    assert beats is not None
    assert all(min(abs(beats - s.end)) < 1e-9 for s in retimed.timeline())  # every boundary on a beat
    assert spans(show) == approx(MUSIC_SPANS)  # the original is unchanged
    # a duration shorter than half a beat still ends on the next beat, as in a show file
    assert spans(show.with_durations({"sequence[1]": 0.1}))[2] == approx([("transition-1", 4.2, 4.8)])[0]
    # the song keeps setting the tempo of the frequencies in beats
    assert all(p.frequencies[0] / (2 * math.pi) == pytest.approx(100.0 / 60 / 4) for p in retimed.primitives())


def test_with_durations_does_not_analyse_the_song_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    show = sc.load_show(click_show(tmp_path, MUSIC_SHOW, 100.0))

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the song was analysed again")

    monkeypatch.setattr(build_module, "resolve_music", refuse)
    retimed = show.with_durations({"takeoff": 3.0})
    assert retimed.music is show.music
    assert spans(retimed)[:2] == approx([("takeoff", 0.0, 3.0), ("a", 3.0, 5.4)])


def test_auto_entries_with_music_start_from_their_guess_and_say_so(tmp_path: Path) -> None:
    show = sc.load_show(click_show(tmp_path, MUSIC_SHOW, 100.0))
    assert show.auto_paths() == ["takeoff", "sequence[1]", "landing"]
    by_name = {s.name: s for s in show.timeline()}
    assert [(n, by_name[n].auto, by_name[n].unit) for n in ("takeoff", "transition-1", "landing")] == [
        ("takeoff", True, "bars"), ("transition-1", True, "s"), ("landing", True, "beats")]
    assert [(s.auto, s.unit) for s in show.timeline() if s.path in ("sequence[0]", "sequence[3]")] == [
        (False, "beats"), (False, "bars")]
    assert all(s.beat_seconds == pytest.approx(0.6) and s.bar_seconds == pytest.approx(1.8) for s in show.timeline())
    # re-timed, they are still the planner's to choose, in the same unit
    retimed = show.with_durations({"sequence[1]": 1.2})
    assert retimed.auto_paths() == show.auto_paths()
    assert [(s.auto, s.unit) for s in retimed.timeline() if s.path == "sequence[1]"] == [(True, "s")]


# -- auto -----------------------------------------------------------------------------------------------
def test_auto_durations_parse_with_their_guesses_with_a_tempo() -> None:
    text = (HEAD + "tempo: 120\n" + HOME + "takeoff: {duration: auto}\nlanding: {duration_beats: auto}\nsequence:\n"
            + wave("a", "duration: 2") + transition("duration: auto") + wave("b", "duration: 2")
            + transition("name: slow, duration_beats: auto") + wave("c", "duration: 2"))
    show = loads_show(text)
    # takeoff: the default 4 s; transition-1: 3 s; slow: 4 beats (2 s); landing: 4 beats (2 s)
    assert build_module.DEFAULT_TAKEOFF_SECONDS == 4.0 and build_module.AUTO_TRANSITION_SECONDS == 3.0
    assert spans(show) == approx([("takeoff", 0.0, 4.0), ("a", 4.0, 6.0), ("transition-1", 6.0, 9.0),
                                  ("b", 9.0, 11.0), ("slow", 11.0, 13.0), ("c", 13.0, 15.0), ("landing", 15.0, 17.0)])
    assert show.auto_paths() == ["takeoff", "sequence[1]", "sequence[3]", "landing"]
    assert [(s.name, s.auto, s.unit) for s in show.timeline()] == [
        ("takeoff", True, "s"), ("a", False, "s"), ("transition-1", True, "s"), ("b", False, "s"),
        ("slow", True, "beats"), ("c", False, "s"), ("landing", True, "beats")]
    body = show.spec.sequence[1].body
    assert body.auto_unit == "s" and body.duration is None
    assert show.spec.sequence[0].body.auto_unit is None


def test_a_show_without_auto_has_no_auto_paths() -> None:
    show = loads_show(TEMPO_SHOW.replace("duration_beats: auto", "duration_beats: 4"))
    assert show.auto_paths() == [] and not any(s.auto for s in show.timeline())
    assert spans(show) == approx(TEMPO_SPANS)


@pytest.mark.parametrize("kind", ["wave", "rotation", "fourier"])
@pytest.mark.parametrize("key", ["duration", "duration_beats", "duration_bars"])
def test_auto_on_a_primitive_is_refused_with_field_and_line(kind: str, key: str) -> None:
    entry = wave("a", f"{key}: auto", kind)
    if kind == "rotation":
        entry = (f"  - rotation:\n      name: a\n      {key}: auto\n      layout: {{type: ring, radius: 1}}\n"
                 "      origin: [0, 0, 1.2]\n      rate: {hz: 0.2}\n")
    elif kind == "fourier":
        entry = f"  - fourier:\n      name: a\n      {key}: auto\n      layout: {{type: ring, radius: 1}}\n"
    text = HEAD + MUSIC + "sequence:\n" + entry
    err = load_error(text)
    assert err.file == "t.yaml" and err.field == f"sequence[0].{kind}.{key}"
    assert err.line == line_of(text, f"      {key}: auto")
    assert "transitions, takeoff and landing only" in err.message and err.hint and "duration" in err.hint


@pytest.mark.parametrize(
    ("top", "value", "field", "message"),
    [
        ("tempo: 120\n", "duration_bars: auto", "sequence[1].transition.duration_bars", "bars need music"),
        ("", "duration_beats: auto", "sequence[1].transition.duration_beats", "beats need a tempo"),
        ("tempo: 120\n", "duration: auto, duration_beats: 4", "sequence[1].transition.duration", "exactly one"),
        ("tempo: 120\n", "duration: Auto", "sequence[1].transition.duration", "expected a number"),
    ],
)
def test_auto_durations_follow_the_rules_of_their_unit(top: str, value: str, field: str, message: str) -> None:
    entries = wave("a", "duration: 2") + transition(value) + wave("b", "duration: 2")
    text = HEAD + top + "sequence:\n" + entries.replace("{beats: 4}", "{hz: 0.5}")
    err = load_error(text)
    assert err.field == field and message in err.message and err.line == line_of(text, "  - transition:")


def test_auto_takeoff_still_needs_home() -> None:
    err = load_error(HEAD + "takeoff: {duration: auto}\nsequence:\n" + wave("a", "duration: 2"))
    assert err.field == "takeoff" and "needs home" in err.message


# -- refused --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("path", "field", "message"),
    [
        ("sequence[0]", "sequence[0]", "is a wave primitive"),
        ("sequence[2]", "sequence[2]", "is a wave primitive"),
        ("sequence[9]", None, "not an entry"),
        ("sequence[1].transition", None, "not an entry"),
        ("transition-1", None, "not an entry"),
        ("", None, "not an entry"),
    ],
)
def test_a_bad_path_is_refused(path: str, field: str | None, message: str) -> None:
    text = TEMPO_SHOW
    show = loads_show(text, file="t.yaml")
    with pytest.raises(sc.ShowFileError) as info:
        show.with_durations({path: 2.0})
    err = info.value
    assert err.file == "t.yaml" and err.field == field and message in err.message and repr(path) in err.message
    assert err.hint is not None and "sequence[1], sequence[3]" in err.hint
    waves = [i for i, line in enumerate(text.splitlines(), 1) if line.startswith("  - wave:")]
    assert err.line == {"sequence[0]": waves[0], "sequence[2]": waves[1]}.get(path)
    assert spans(show) == approx(TEMPO_SPANS)


def test_takeoff_and_landing_of_a_show_without_home_are_refused() -> None:
    show = loads_show(HEAD + "sequence:\n" + wave("a", "duration: 2").replace("{beats: 4}", "{hz: 1}")
                      + transition("duration: auto") + wave("b", "duration: 2").replace("{beats: 4}", "{hz: 1}"))
    assert show.auto_paths() == ["sequence[1]"]
    for path in ("takeoff", "landing"):
        with pytest.raises(sc.ShowFileError, match="not an entry"):
            show.with_durations({path: 2.0})
    assert spans(show.with_durations({"sequence[1]": 0.5}))[1:] == approx([("transition-1", 2.0, 2.5),
                                                                            ("b", 2.5, 4.5)])


@pytest.mark.parametrize("seconds", [0.0, -1.0, math.nan, math.inf, True, "3"])
def test_a_duration_that_is_not_positive_is_refused(seconds: object) -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    with pytest.raises(sc.ShowFileError) as info:
        show.with_durations({"sequence[3]": seconds})  # type: ignore[dict-item]
    err = info.value
    assert err.field == "sequence[3]" and "transition-2" in err.message and "positive" in err.message
    assert err.line == line_of(TEMPO_SHOW, "  - transition: {duration_beats: auto}")


def test_a_retimed_show_beyond_its_limits_is_refused_at_the_entry(tmp_path: Path) -> None:
    show = loads_show(TEMPO_SHOW, file="t.yaml")
    with pytest.raises(sc.ShowFileError) as info:
        show.with_durations({"sequence[1]": 90_000.0})  # longer than a show by itself
    assert info.value.field == "sequence[1]" and "24 h" in info.value.message
    with pytest.raises(sc.ShowFileError) as info:
        show.with_durations({"sequence[1]": 50_000.0, "sequence[3]": 50_000.0})
    assert info.value.field == "sequence[3].transition.duration" and "24 h" in info.value.message
    song_show = sc.load_show(click_show(tmp_path, MUSIC_SHOW, 100.0))
    with pytest.raises(sc.ShowFileError, match="shorter than the show") as info:
        song_show.with_durations({"sequence[3]": 30.0})  # the 20 s song ends before the entries after it
    assert info.value.file == str(tmp_path / "show.yaml")
