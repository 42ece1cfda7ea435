"""The generator of bench/shows.py (shows a new user writes): deterministic, every show loads, and
together the shows use every primitive kind and layout of the format; and the runner's text rules."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

from swarmchoreo import load_show
from swarmchoreo.show.model import LAYOUT_TYPES, PRIMITIVE_KINDS

BENCH = Path(__file__).resolve().parents[2] / "bench" / "shows.py"
SEEDS = range(30)


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_shows", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_shows"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def generated(bench: ModuleType, tmp_path_factory: pytest.TempPathFactory) -> list[Any]:
    root = tmp_path_factory.mktemp("shows")
    return [bench.generate_show(seed, 0, root / f"seed-{seed}") for seed in SEEDS]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_same_seed_same_files_byte_for_byte(bench: ModuleType, generated: list[Any], tmp_path: Path) -> None:
    musical = next(g for g in generated if g.song is not None)  # a show with its song
    for name, (seed, index) in {"a": (musical.seed, 0), "b": (4, 2), "c": (4, 3)}.items():
        first = bench.generate_show(seed, index, tmp_path / name / "1")
        second = bench.generate_show(seed, index, tmp_path / name / "2")
        assert first.kinds == second.kinds and first.features == second.features
        one, two = _files(tmp_path / name / "1"), _files(tmp_path / name / "2")
        assert one.keys() == two.keys() and one == two
    assert _files(tmp_path / "a" / "1") == _files(musical.path.parent)
    assert (tmp_path / "a" / "1" / musical.song.name).stat().st_size > 10_000
    other = bench.generate_show(5, 2, tmp_path / "other")
    assert other.path.read_text() != (tmp_path / "b" / "1" / "user-show-4-2.yaml").read_text()


def test_every_show_loads(generated: list[Any]) -> None:
    for g in generated:
        show = load_show(g.path)  # a ShowFileError (exit 2) here is a generator bug
        assert show.n_drones == g.n_drones and 9 <= g.n_drones <= 100
        prims = show.primitives()
        assert 2 <= len(prims) <= 5
        assert [f"{seg.primitive}" for seg in show.timeline() if seg.kind == "primitive"] == \
            [k.split("/")[0] for k in g.kinds]
        assert show.home_points() is not None and show.takeoff_duration and show.landing_duration
        for seg, _, _ in show.transitions():
            assert 2.5 <= seg.duration <= 6.7, (g.label, seg.name, seg.duration)  # 3-6 s, on a beat with music
        if g.song is not None:
            assert show.music is not None and g.song.parent == g.path.parent


def _walk(doc: Any, out: dict[str, set[Any]], key: str = "") -> None:
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.setdefault("keys", set()).add(k)
            _walk(v, out, k)
        if key == "frequency" or key == "rate":
            out.setdefault("units", set()).update(doc)
    elif isinstance(doc, list):
        for v in doc:
            _walk(v, out, key)


def test_the_shows_cover_the_format(generated: list[Any]) -> None:
    kinds: set[str] = set()
    layouts: set[str] = set()
    seen: dict[str, set[Any]] = {}
    homes: set[str] = set()
    radii: set[tuple[float, ...]] = set()
    negative_rate = False
    static = False
    for g in generated:
        doc = yaml.safe_load(g.path.read_text())
        homes.add("auto" if doc["home"] == "auto" else doc["home"]["type"])
        radii.add(tuple(doc["collision"]["radii"]))
        lim = doc["limits"]
        assert 2.0 <= lim["max_velocity"] <= 4.0 and 6.0 <= lim["max_acceleration"] <= 12.0
        assert 25 <= lim.get("max_tilt_deg", 30) <= 45 and 0.38 <= lim.get("max_thrust", 0.4) <= 0.5
        assert 0.03 <= lim.get("mass", 0.034) <= 0.037
        assert not ("tempo" in doc and "music" in doc)
        _walk(doc, seen)
        for entry in doc["sequence"]:
            (kind, body), = entry.items()
            kinds.add(kind)
            if kind == "transition":
                continue
            layouts.add(body["layout"]["type"])
            rate = body.get("rate", {})
            negative_rate |= any(v < 0 for v in rate.values())
            static |= kind == "fourier" and not body.get("modes")
    assert kinds == {*PRIMITIVE_KINDS, "transition"}
    assert layouts == set(LAYOUT_TYPES)
    assert homes == {"auto", "grid"}
    assert radii == {(0.14, 0.14, 0.35), (0.28, 0.28, 0.85)}
    assert seen["units"] >= {"hz", "beats", "rad_s"}
    wanted = {"tempo", "music", "bpm", "offset", "duration", "duration_beats", "duration_bars", "surface", "origin",
              "speed", "sin", "cos", "tilt_deg", "orientation", "center", "sin_per_drone", "cos_per_drone",
              "phase_step_deg", "max_tilt_deg", "max_thrust", "mass", "twist_deg", "with_center", "phase_deg",
              "apex_up", "takeoff", "landing"}
    assert wanted <= seen["keys"], wanted - seen["keys"]
    assert negative_rate and static


def test_duration_auto_writes_auto_for_every_transition(bench: ModuleType, tmp_path: Path) -> None:
    g = bench.generate_show(2, 1, tmp_path, duration_auto=True)
    doc = yaml.safe_load(g.path.read_text())
    transitions = [e["transition"] for e in doc["sequence"] if "transition" in e]
    assert transitions and all(t == {"duration": "auto"} for t in transitions)
    assert len(transitions) == len(g.kinds) - 1


def test_max_drones_caps_the_draw(bench: ModuleType, tmp_path: Path) -> None:
    counts = {bench.generate_show(1, k, tmp_path / str(k), max_drones=20).n_drones for k in range(8)}
    assert counts <= set(range(9, 21)) and len(counts) > 1
    with pytest.raises(ValueError, match="max_drones"):
        bench.generate_show(1, 0, tmp_path, max_drones=5)


@pytest.mark.parametrize(("text", "expected"), [
    ("to-disc: cf05: acceleration 35.778 m/s^2 (measured) at t=8.770 s; required <= 12 m/s^2", False),
    ("show.yaml: planned but UNSAFE (45 violation(s)); report in out/safety.md; no flight files written", False),
    ("proven, but NOT SAFE when flown: run 2, cf03 and cf07 at t = 12.1 s. Fix the show, or pass --accept-flown",
     False),
    ("transition to-disc cannot be planned in 3 s: lengthen it to at least 5.2 s", True),
    ("the takeoff needs max_velocity: 4.5 or more", True),
    ("spread the home grid to a spacing of 0.6 m", True),
    ("try a duration of 7 s for `to-ring`", True),
])
def test_way_out_is_a_suggestion_with_a_value(bench: ModuleType, text: str, expected: bool) -> None:
    assert bench.way_out(text) is expected


def test_sync_kept_reads_a_kept_share_if_safety_json_records_one(bench: ModuleType) -> None:
    assert bench.sync_kept({"command": {"sync": "full", "peak_speed": 2.0}, "min_separation": 1.5}) is None
    doc = {"command": {"sync": "full", "worst_kept": 0.6, "given_up": [{"segment": "to-disc", "kept": 0.6},
                                                                      {"segment": "landing", "kept": 0.9}]}}
    assert bench.sync_kept(doc) == 0.6
    assert bench.sync_kept({"command": {"worst_kept": 1.0, "given_up": []}}) == 1.0
    assert bench.sync_kept({"flown": {"kept_runs": 4}}) is None  # not about the correction
