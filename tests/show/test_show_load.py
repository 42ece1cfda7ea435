"""Loading show files: examples, timelines, units, primitives and the located errors of the rules
checked when a show is built."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.show import loads_show

EXAMPLES = Path(__file__).parents[2] / "examples"

HEAD = """version: 1
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
"""

WAVE = """  - wave:
      duration: 10
      layout: {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {hz: 0.5}}
"""


def show_error(text: str) -> sc.ShowFileError:
    with pytest.raises(sc.ShowFileError) as info:
        loads_show(text, file="t.yaml")
    return info.value


# -- examples ---------------------------------------------------------------------------------------
def test_example_fig2_wave() -> None:
    show = sc.load_show(EXAMPLES / "paper-fig2-wave.yaml")
    assert show.n_drones == 49
    assert [(s.name, s.kind, s.start, s.end) for s in show.timeline()] == [("fig2-wave", "primitive", 0.0, 12.0)]
    (mp,) = show.primitives()
    assert mp.n_drones == 49 and mp.n_modes == 2
    assert mp.start == 0.0 and mp.end == 12.0
    assert show.collision.radii == (0.14, 0.14, 0.35)
    assert show.home_points() is None
    # the (8, 4) mode's x amplitude is a sin(2 pi s1) sin(pi s2) on the 4 m surface (Fig. 2b)
    grid = sc.layouts.grid(7, 7, size=(4, 4), center=(0, 0, 1.2))
    np.testing.assert_allclose(mp.points, grid)
    s = grid[:, :2] + 2.0
    np.testing.assert_allclose(mp.sin_amplitudes[0, :, 0], 0.3 * np.sin(2 * np.pi * s[:, 0]) * np.sin(np.pi * s[:, 1]),
                               atol=1e-12)


def test_example_fig3_helix() -> None:
    show = sc.load_show(EXAMPLES / "paper-fig3-helix.yaml")
    assert show.n_drones == 12
    assert [(s.name, s.kind, s.start, s.end) for s in show.timeline()] == [("tilted-cone", "primitive", 0.0, 12.0)]
    (mp,) = show.primitives()
    np.testing.assert_allclose(mp.frequencies, [2 * math.pi * 0.25])
    body = sc.layouts.helix_on_cone(12, base_radius=1.4, height=1.6, turns=3, center=(0, 0, -0.8))
    ref = sc.rigid_rotation(body, origin=(0, 0, 1.4), angular_rate=math.pi / 2,
                            orientation=sc.primitives.rotation_matrix([1, 0, 0], math.radians(20)), start=0, end=12)
    t = np.linspace(0, 12, 7)
    np.testing.assert_allclose(mp.evaluate(t), ref.evaluate(t), atol=1e-12)


def test_example_mixed_show_timeline() -> None:
    show = sc.load_show(EXAMPLES / "mixed-show.yaml")
    assert show.n_drones == 25
    assert show.tempo == 120
    assert show.sync_mode == "full"  # the default: the example names no sync mode
    expected = [
        ("takeoff", "takeoff", 0, 4), ("rolling-wave", "primitive", 4, 12), ("to-disc", "transition", 12, 16),
        ("spinning-disc", "primitive", 16, 24), ("to-ripple", "transition", 24, 28), ("ripple", "primitive", 28, 36),
        ("to-ring", "transition", 36, 40), ("ring-bob", "primitive", 40, 48), ("landing", "landing", 48, 52),
    ]
    assert [(s.name, s.kind, s.start, s.end) for s in show.timeline()] == expected
    assert [mp.name for mp in show.primitives()] == ["rolling-wave", "spinning-disc", "ripple", "ring-bob"]
    assert [(mp.start, mp.end) for mp in show.primitives()] == [(4, 12), (16, 24), (28, 36), (40, 48)]
    assert show.duration == 52 and show.takeoff_duration == 4 and show.landing_duration == 4
    home = show.home_points()
    assert home is not None and home.shape == (25, 3)
    np.testing.assert_allclose(home[:, 2], 0.0)
    pairs = show.transitions()
    assert [(seg.name, a.name, b.name) for seg, a, b in pairs] == [
        ("to-disc", "rolling-wave", "spinning-disc"), ("to-ripple", "spinning-disc", "ripple"),
        ("to-ring", "ripple", "ring-bob"),
    ]
    np.testing.assert_allclose(show.primitives()[0].frequencies, [math.pi / 2])  # 8 beats at 120 bpm: 0.25 Hz


def test_show_is_frozen() -> None:
    show = sc.load_show(EXAMPLES / "paper-fig2-wave.yaml")
    with pytest.raises(dataclasses.FrozenInstanceError):
        show.name = "other"  # type: ignore[misc]
    assert isinstance(show.limits, sc.Limits)
    assert show.limits.box_max == (2.5, 2.5, 2.5)
    assert show.source == EXAMPLES / "paper-fig2-wave.yaml"


# -- units and primitives ---------------------------------------------------------------------------
def test_wave_matches_surface_wave() -> None:
    show = loads_show(HEAD + "sequence:\n" + WAVE)
    (mp,) = show.primitives()
    pts = sc.layouts.grid(2, 2, size=(2, 2), center=(0, 0, 1.2))
    ref = sc.surface_wave(pts, size=(2, 2), origin=(-1, -1), modes=[sc.WaveMode(mu=(1, 1), sin_amplitude=(0, 0, 0.3))],
                          frequencies=[math.pi], start=0, end=10)
    t = np.linspace(0, 10, 11)
    np.testing.assert_allclose(mp.evaluate(t), ref.evaluate(t), atol=1e-12)
    assert mp.name == "wave-1"


def test_wave_speed_uses_dispersion_relation() -> None:
    text = HEAD + """tempo: 90
sequence:
  - wave:
      duration: 10
      layout: {type: grid, rows: 2, cols: 2, size: [1, 1], center: [0, 0, 1.2]}
      surface: {size: [2, 2]}
      speed: 1.0
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3]}
"""
    (mp,) = loads_show(text).primitives()
    # w = c pi sqrt((1/2)^2 + (1/2)^2) for a 2 m x 2 m surface
    np.testing.assert_allclose(mp.frequencies, [math.pi * math.sqrt(0.5)])


@pytest.mark.parametrize(("freq", "hz"), [("{hz: 0.4}", 0.4), ("{beats: 3}", 0.5), ("{rad_s: 6.283185307179586}", 1.0)])
def test_frequency_units(freq: str, hz: float) -> None:
    text = HEAD + "tempo: 90\nsequence:\n" + WAVE.replace("{hz: 0.5}", freq)
    (mp,) = loads_show(text).primitives()
    np.testing.assert_allclose(mp.frequencies, [2 * math.pi * hz])


def test_duration_beats() -> None:
    text = HEAD + "tempo: 150\nsequence:\n" + WAVE.replace("duration: 10", "duration_beats: 20")
    (seg,) = loads_show(text).timeline()
    assert seg.end == pytest.approx(8.0)  # 20 beats at 150 bpm


def test_clockwise_rotation_is_the_same_motion() -> None:
    text = HEAD + """sequence:
  - rotation:
      duration: 8
      layout: {type: ring, radius: 1.0, center: [0, 0, 0]}
      origin: [0, 0, 1.2]
      rate: {hz: -0.25}
      orientation: {axis: [0, 1, 0], angle_deg: 10}
"""
    (mp,) = loads_show(text).primitives()
    assert np.all(mp.frequencies >= 0)
    body = sc.layouts.ring(4, radius=1.0, center=(0, 0, 0))
    ref = sc.rigid_rotation(body, origin=(0, 0, 1.2), angular_rate=-math.pi / 2,
                            orientation=sc.primitives.rotation_matrix([0, 1, 0], math.radians(10)), start=0, end=8)
    t = np.linspace(0, 8, 9)
    for k in (0, 1, 2):
        np.testing.assert_allclose(mp.evaluate(t, derivative=k), ref.evaluate(t, derivative=k), atol=1e-12)
    # a quarter turn clockwise after 1 s: the drone starting on body +x is then on body -y, which the
    # tilt about the world y axis leaves on world -y
    np.testing.assert_allclose(mp.evaluate(1.0)[0], [0.0, -1.0, 1.2], atol=1e-12)


def test_fourier_phase_step() -> None:
    text = HEAD + """sequence:
  - fourier:
      duration: 8
      layout: {type: ring, radius: 1.0, center: [0, 0, 1.0]}
      modes:
        - {frequency: {hz: 0.5}, sin: [0, 0, 0.3], cos: [0.1, 0, 0], phase_step_deg: 90}
"""
    (mp,) = loads_show(text).primitives()
    ring = sc.layouts.ring(4, radius=1.0, center=(0, 0, 1.0))
    t = np.array([0.0, 0.3, 1.7])
    w = math.pi
    for n in range(4):
        phase = w * t + n * math.pi / 2
        expected = ring[n] + np.outer(np.sin(phase), [0, 0, 0.3]) + np.outer(np.cos(phase), [0.1, 0, 0])
        np.testing.assert_allclose(mp.evaluate(t)[:, n], expected, atol=1e-12)


def test_fourier_per_drone_amplitudes_and_center() -> None:
    text = HEAD + """sequence:
  - fourier:
      duration: 8
      layout: {type: points, points: [[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]]}
      center: [[0, 0, 1.5], [1, 0, 1.5], [0, 1, 1.5], [1, 1, 1.5]]
      modes:
        - {frequency: {hz: 1}, sin_per_drone: [[0, 0, 0.1], [0, 0, 0.2], [0, 0, 0.3], [0, 0, 0.4]]}
"""
    (mp,) = loads_show(text).primitives()
    np.testing.assert_allclose(mp.evaluate(0.25)[:, 2], [1.6, 1.7, 1.8, 1.9])  # sin(2 pi 0.25) = 1
    np.testing.assert_allclose(mp.points[:, 2], 1.0)


def test_home_defaults_takeoff_and_landing() -> None:
    text = HEAD + "home: {type: grid, rows: 2, cols: 2, size: [1, 1], center: [0, 0, 0]}\nsequence:\n" + WAVE
    show = loads_show(text)
    kinds = [(s.kind, s.start, s.end) for s in show.timeline()]
    assert kinds == [("takeoff", 0, 4), ("primitive", 4, 14), ("landing", 14, 18)]


def test_merge_keys_and_anchors() -> None:
    text = HEAD + """sequence:
  - wave:
      duration: 4
      layout: &grid {type: grid, rows: 2, cols: 2, size: [2, 2], center: [0, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.3], frequency: {hz: 0.5}}]
  - transition: {duration: 2}
  - wave:
      duration: 4
      layout: {<<: *grid, center: [0, 0, 1.5]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.5}}]
"""
    prims = loads_show(text).primitives()
    np.testing.assert_allclose(prims[0].points[:, 2], 1.2)
    np.testing.assert_allclose(prims[1].points[:, 2], 1.5)
    np.testing.assert_allclose(prims[1].points[:, :2], prims[0].points[:, :2])


# -- located errors ---------------------------------------------------------------------------------
def test_python_tag_is_never_executed(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.yaml"
    path.write_text(f'version: 1\nname: !!python/object/apply:os.system ["touch {marker}"]\n')
    with pytest.raises(sc.ShowFileError):
        sc.load_show(path)
    assert not marker.exists()


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        sc.load_show(tmp_path / "nope.yaml")


def test_duplicate_names() -> None:
    text = HEAD + "sequence:\n" + WAVE.replace("duration: 10", "name: a\n      duration: 10") + \
        "  - transition: {duration: 2}\n" + WAVE.replace("duration: 10", "name: a\n      duration: 10")
    err = show_error(text)
    assert err.field == "sequence[2].wave.name"
    assert err.line == 15
    assert "line 8" in err.message


def test_takeoff_needs_home() -> None:
    err = show_error(HEAD + "takeoff: {duration: 3}\nsequence:\n" + WAVE)
    assert err.field == "takeoff" and err.line == 6
    assert err.hint is not None and "home" in err.hint


def test_show_longer_than_a_day_is_refused() -> None:
    long_wave = WAVE.replace("duration: 10", "duration: 50000")
    err = show_error(HEAD + "sequence:\n" + long_wave + "  - transition: {duration: 10}\n" + long_wave)
    assert err.field == "sequence[2].wave.duration"
    assert "24 h" in err.message


def test_speed_and_frequency_conflict() -> None:
    err = show_error(HEAD + "sequence:\n" + WAVE.replace("modes:", "speed: 1.0\n      modes:"))
    assert err.field == "sequence[0].wave.modes[0].frequency"
    assert err.line == 12


def test_missing_frequency_without_speed() -> None:
    err = show_error(HEAD + "sequence:\n" + WAVE.replace(", frequency: {hz: 0.5}", ""))
    assert err.field == "sequence[0].wave.modes[0]" and err.line == 11


def test_sequence_item_with_two_kinds() -> None:
    text = HEAD + "sequence:\n  - {transition: {duration: 2}, wave: {duration: 3}}\n"
    err = show_error(text)
    assert err.field == "sequence[0]" and err.line == 7
    assert "exactly one" in err.message


def test_missing_duration_names_the_field() -> None:
    err = show_error(HEAD + "sequence:\n" + WAVE.replace("      duration: 10\n", ""))
    assert err.field == "sequence[0].wave.duration"
    assert err.line == 7


def test_frequency_needs_exactly_one_unit() -> None:
    err = show_error(HEAD + "sequence:\n" + WAVE.replace("{hz: 0.5}", "{hz: 0.5, rad_s: 3}"))
    assert err.field == "sequence[0].wave.modes[0].frequency" and err.line == 11
    assert "exactly one" in err.message


def test_home_collisions_and_bounds() -> None:
    err = show_error(HEAD + "home: {type: ring, radius: 0.05, center: [0, 0, 0]}\nsequence:\n" + WAVE)
    assert err.field == "home" and "closer than the collision ellipsoid" in err.message
    # the index is of the home layout (not yet a drone: takeoff assigns drones to slots), counted from 1
    slots = re.search(r"home slots (\d+) and (\d+) \(1-based\)", err.message)
    assert slots is not None, err.message
    assert 1 <= int(slots[1]) < int(slots[2]) and "drones" not in err.message
    err = show_error(HEAD + "home: {type: ring, radius: 4, center: [0, 0, 0]}\nsequence:\n" + WAVE)
    assert err.field == "home" and "outside the flight space" in err.message
    assert "e.g. home slot 1 (1-based) at [" in err.message, err.message


def test_multiple_problems_are_counted() -> None:
    err = show_error(HEAD.replace("drones: 4", 'drones: "x"').replace("max_velocity: 3.0", "max_velocity: -1")
                     + "sequence:\n" + WAVE)
    assert err.field == "drones" and err.line == 2
    assert "1 more problem" in err.message


@pytest.mark.parametrize(
    ("old", "new", "field", "hint"),
    [
        ("rows: 2", "row: 2", "sequence[0].wave.layout.row", "`rows`"),
        ("drones: 4", "drone: 4", "drone", "`drones`"),
        ("      modes:", "      mdoes:", "sequence[0].wave.mdoes", "`modes`"),
        ("{hz: 0.5}", "0.5", "sequence[0].wave.modes[0].frequency", "{hz: 0.5}"),
        ("duration: 10", "duration: 1e3", "sequence[0].wave.duration", "1.0e3"),
        ("duration: 10", "duration: '10'", "sequence[0].wave.duration", "quotes"),
    ],
)
def test_hints(old: str, new: str, field: str, hint: str) -> None:
    text = HEAD + "sequence:\n" + WAVE
    assert old in text
    err = show_error(text.replace(old, new, 1))
    assert err.field == field
    assert err.hint is not None and hint in err.hint


def test_yaml_boolean_word_hint() -> None:
    err = show_error(HEAD + "sync: {mode: off}\nsequence:\n" + WAVE)
    assert err.field == "sync.mode" and err.line == 6
    assert err.hint is not None and "quote" in err.hint


def test_static_fourier_formation() -> None:
    text = HEAD + """sequence:
  - fourier:
      duration: 5
      layout: {type: ring, radius: 1.0, center: [0, 0, 1.0]}
"""
    (mp,) = loads_show(text).primitives()
    assert mp.n_modes == 0
    np.testing.assert_allclose(mp.evaluate(np.array([0.0, 2.5])), np.stack([mp.points, mp.points]))


def test_documented_examples_load_and_are_safe() -> None:
    import re
    import textwrap

    import swarmchoreo.show

    doc = (Path(__file__).parents[2] / "docs" / "show-format.md").read_text()
    match = re.search(r"```yaml\n(.*?)```", doc, re.S)
    assert match is not None
    module_doc = swarmchoreo.show.__doc__ or ""
    snippet = textwrap.dedent(module_doc.split("::\n\n", 1)[1].split("\n\nLayouts")[0])
    for text in (match.group(1), snippet):
        show = loads_show(text, file="doc.yaml")
        assert show.n_drones == 25
        assert all(c.safe for c in show.check())


AUTO_HOME = """version: 1
drones: {n}
space: {{min: [-2.5, -2.5, 0], max: [2.5, 2.5, 2.5]}}
collision: {{radii: [0.28, 0.28, 0.85]}}
limits: {{max_velocity: 3.0, max_acceleration: 9.0}}
home: auto
sequence:
  - wave:
      duration: 4
      layout: {{type: disc, radius: 1.5, center: [0, 0, 1.2]}}
      modes: [{{mu: [1, 1], sin: [0, 0, 0.1], frequency: {{hz: 0.5}}}}]
"""


@pytest.mark.parametrize("n", [2, 3, 7, 25, 60])
def test_auto_home_is_a_separated_floor_grid_inside_the_space(n: int) -> None:
    from swarmchoreo.show import loads_show

    show = loads_show(AUTO_HOME.format(n=n), file="auto.yaml")
    home = show.home_points()
    assert home is not None and home.shape == (n, 3)
    np.testing.assert_array_equal(home[:, 2], 0.0)
    assert np.all(np.abs(home[:, :2]) <= 2.5 - 0.28 + 1e-9)
    if n > 1:
        d = np.linalg.norm(home[:, None, :2] - home[None, :, :2], axis=-1) + np.eye(n) * 1e9
        assert d.min() >= 1.5 * 0.28
    assert [s.kind for s in show.timeline()] == ["takeoff", "primitive", "landing"]


def test_auto_home_refuses_a_floor_too_small() -> None:
    from swarmchoreo.core.errors import ShowFileError
    from swarmchoreo.show import loads_show

    with pytest.raises(ShowFileError, match="too small") as info:
        loads_show(AUTO_HOME.format(n=400), file="auto.yaml")
    assert info.value.field == "home" and info.value.line == 6
