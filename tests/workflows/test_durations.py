"""Every refusal of a too-short transition has a way out, and `duration: auto` lets the planner choose:
the shortest duration on the beat grid with which the show plans, proves and flies safely."""

from __future__ import annotations

import json
import re
from pathlib import Path

from swarmchoreo.io.planfile import read_plan

SHORT = """\
version: 1
name: short
drones: 4
tempo: 120
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
  - transition: {duration: 0.5}
  - wave:
      duration: 8
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0.9, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
"""


def test_a_too_short_transition_is_refused_with_a_duration_that_then_plans(cli, tmp_path: Path) -> None:
    show = tmp_path / "short.yaml"
    show.write_text(SHORT)
    code, text = cli("plan", str(show), "-o", str(tmp_path / "a"), "--workers", "1", "--flown", "1")
    assert code == 3, text
    found = re.search(r"transition-1 needs at least ([0-9.]+) s \(([0-9.]+) beats\); it has 0\.5 s", text)
    assert found, text
    seconds, beats = float(found.group(1)), float(found.group(2))
    assert beats == round(beats) and seconds == beats * 0.5  # on the 120 bpm beat grid
    fixed = tmp_path / "fixed.yaml"
    fixed.write_text(SHORT.replace("transition: {duration: 0.5}", f"transition: {{duration: {seconds:g}}}"))
    code, text = cli("plan", str(fixed), "-o", str(tmp_path / "b"), "--workers", "1", "--flown", "1")
    assert code == 0, text


def test_duration_beats_auto_chooses_whole_beats_and_the_plan_stays_evidence(cli, tmp_path: Path) -> None:
    show = tmp_path / "auto.yaml"
    show.write_text(SHORT.replace("transition: {duration: 0.5}", "transition: {duration_beats: auto}"))
    code, text = cli("plan", str(show), "-o", str(tmp_path / "plan"), "--workers", "1", "--flown", "1")
    assert code == 0, text
    found = re.search(r"transition-1: duration auto chose ([0-9.]+) s \(([0-9.]+) beats\)", text)
    assert found, text
    beats = float(found.group(2))
    assert beats == round(beats) and beats >= 1
    plan = read_plan(tmp_path / "plan")  # the chosen duration is part of the plan: read back as evidence
    seg = next(s for s in plan.segments if s.name == "transition-1")
    assert seg.end - seg.start == float(found.group(1)) == beats * 0.5
    code, text = cli("export", str(tmp_path / "plan"), "--format", "setpoints", "-o", str(tmp_path / "sp"))
    assert code == 0, text
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["unverified"] is False


def test_a_search_that_finds_nothing_says_what_it_tried() -> None:
    from types import SimpleNamespace

    from swarmchoreo.show import loads_show
    from swarmchoreo.workflows import SearchEnd
    from swarmchoreo.workflows.retime import AUTO_LONGEST, shortest_duration

    show = loads_show(SHORT, file="short.yaml")
    path = next(s.path for s in show.timeline() if s.name == "transition-1")
    asked: list[float] = []

    def refuses(candidate):  # type: ignore[no-untyped-def]
        seg = next(s for s in candidate.timeline() if s.name == "transition-1")
        asked.append(seg.end - seg.start)
        return None, SimpleNamespace(violations=[SimpleNamespace(context="transition-1")], command=None)

    end = shortest_duration(show, path, refuses, start=0.5, longest=2.0, auto=False)
    assert isinstance(end, SearchEnd) and not end.out_of_time
    assert end.tried == (0.5, 1.0, 1.5, 2.0) and asked == list(end.tried)  # whole beats at 120 bpm, up to 2 s
    text = end.describe()
    assert "transition-1: no duration tried plans, proves and flies (0.5, 1, 1.5, 2 s; up to 4 times" in text
    assert f"`duration: auto` to search up to {AUTO_LONGEST:g} s" in text and path in text
    late = shortest_duration(show, path, refuses, start=0.5, longest=2.0, auto=False, budget=-1.0)
    assert isinstance(late, SearchEnd) and late.out_of_time and late.tried == ()
    assert "ran out of time" in late.describe()
