"""Rehearse: a plan and a flight log of it in, a plan with every drone's command learned out."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.core.types import drone_names
from swarmchoreo.io.planfile import read_plan
from swarmchoreo.sync import ResponseSet, read_flight_log, write_flight_log

SHOW = """
version: 1
name: tiny
drones: 4
space: {min: [-2, -2, 0.0], max: [2, 2, 2.0]}
collision: {radii: [0.2, 0.2, 0.5]}
limits: {max_velocity: 3.0, max_acceleration: 9.0}
home: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 0]}
takeoff: {duration: 3}
landing: {duration: 3}
sync: {mode: SYNC}
sequence:
  - wave:
      name: bob
      duration: 8
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      surface: {size: [6, 6], origin: [-3, -3]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.5}}
  - transition: {duration: 2}
  - wave:
      name: sweep
      duration: 8
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0.2, 1.1]}
      surface: {size: [6, 6], origin: [-3, -2.8]}
      modes:
        - {mu: [1, 1], sin: [0.25, 0.1, 0], frequency: {hz: 0.4}}
"""


@pytest.fixture(scope="module")
def planned(cli, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rehearse")
    show = root / "tiny.yaml"
    show.write_text(SHOW.replace("SYNC", "full"))
    code, text = cli("plan", str(show), "-o", str(root / "plan"), "--workers", "1", "--flown", "1")
    assert code == 0, text
    code, text = cli("export", str(root / "plan"), "--format", "crazyswarm")
    assert code == 0, text
    return root / "plan"


@pytest.fixture(scope="module")
def flight(cli, planned: Path) -> Path:
    log = planned.parent / "rehearsal-1.csv"
    code, text = cli("simulate", str(planned), "--sync", "full", "--variation", "0.1", "--seed", "4", "--noise",
                     "0.001", "--log", str(log))
    assert code == 0, text
    assert f"wrote the flight log {log}" in text
    return log


def test_simulate_writes_the_flight_log_layout(flight: Path, planned: Path) -> None:
    lines = flight.read_text().splitlines()
    header = next(ln for ln in lines if not ln.startswith("#"))
    assert header == "t,drone,x_d,y_d,z_d,x,y,z"
    assert any("x_d, y_d, z_d: the position each drone was commanded" in ln for ln in lines if ln.startswith("#"))
    log = read_flight_log(flight)
    plan = read_plan(planned)
    assert [r.drone for r in log.records] == drone_names(4)
    rec = log.records[2]
    # x_d is the plan's command (what its exports write), not the desired motion
    np.testing.assert_allclose(rec.commanded, plan.command().sample(rec.t, np.full(rec.t.size, 2)), atol=2e-6)
    assert np.max(np.abs(rec.commanded - plan.sample(rec.t, np.full(rec.t.size, 2)))) > 0.005
    assert 0.0005 < np.std(rec.measured[:50, 0] - rec.commanded[:50, 0]) < 0.005  # 1 mm measurement noise


def test_rehearse_learns_each_drone_and_writes_a_new_plan(cli, planned: Path, flight: Path) -> None:
    out = planned.parent / "rehearsed"
    code, text = cli("rehearse", str(planned), "--log", str(flight), "-o", str(out), "--flown", "1")
    assert code == 0, text
    assert re.search(r"rehearsal-1\.csv: 4 drones, clock offset \+0\.000 s; RMS tracking error in the log", text)
    assert "crazyswarm: " in text and (out / "exports" / "crazyswarm" / "fly.py").is_file()
    responses = ResponseSet.from_csv(out / "response.csv")
    assert sorted(responses.drones) == drone_names(4) and set(responses.offsets) <= set(drone_names(4))
    report = (out / "rehearsal.md").read_text()
    for name in drone_names(4):
        assert f"| {name} |" in report and (out / "figures" / f"response-{name}.png").is_file()
    doc = json.loads((out / "rehearsal.json").read_text())
    assert [d["drone"] for d in doc["drones"]] == drone_names(4)
    assert "predicted" in doc["units"]["after_predicted"]
    # the new plan loads as evidence with its per-drone responses, and is proven again
    again = read_plan(out)
    assert again.reference.responses == responses
    assert again.verify().proven
    # the rehearsed plan never replaces the one it learns from
    code, text = cli("rehearse", str(planned), "--log", str(flight), "-o", str(planned), "--overwrite")
    assert code == 2 and "new directory" in text


def test_rehearsing_the_learned_plan_brings_the_drones_closer_to_the_desired_motion(planned, flight, tmp_path) -> None:
    plan = read_plan(planned)
    first = sc.rehearse(plan, flight)
    from swarmchoreo.sim.tracking import simulate_show

    before = simulate_show(plan, variation=0.1, seed=4)
    after = simulate_show(first.choreography, variation=0.1, seed=4)
    assert after.rms["show"] < 0.8 * before.rms["show"], (before.rms, after.rms)
    second = sc.rehearse(first.choreography, after.write_log(tmp_path / "r2.csv", noise=0.001, seed=5))
    steady = [abs(d.steady_before[2]) for d in second.step.drones]
    steady_first = [abs(d.steady_before[2]) for d in first.step.drones]
    assert max(steady) < 0.5 * max(steady_first) + 0.002  # the learned offsets hold


def _log_of(plan, path, *, t_shift=0.0, edit=None):
    t = np.arange(plan.start, plan.end + 1e-9, 0.01)
    cmd = plan.command().evaluate(t)
    meas = plan.evaluate(t)
    if edit is not None:
        cmd, meas = edit(cmd.copy(), meas.copy())
    return write_flight_log(path, t + t_shift, drone_names(plan.n_drones), cmd, meas)


def test_a_clock_offset_is_found_and_a_perfect_log_changes_nothing(planned, tmp_path) -> None:
    plan = read_plan(planned)
    result = sc.rehearse(plan, _log_of(plan, tmp_path / "late.csv", t_shift=12.345))
    assert result.offset == pytest.approx(12.345, abs=2e-3)
    t = np.linspace(plan.start, plan.end, 2000)
    assert np.max(np.abs(result.choreography.command().evaluate(t) - plan.command().evaluate(t))) < 2e-5
    assert all(abs(b.before) < 1e-3 for d in result.step.drones for b in d.bands if b.reliability > 0.5)


def test_logs_that_cannot_teach_are_refused_with_file_and_line(planned, tmp_path) -> None:
    plan = read_plan(planned)

    def other_plan(cmd, meas):
        cmd[:, 1, 0] += 0.05
        return cmd, meas

    with pytest.raises(LogFormatError, match=r"other\.csv:\d+-\d+: drone cf02 was commanded something else"):
        sc.rehearse(plan, _log_of(plan, tmp_path / "other.csv", edit=other_plan))

    def frozen(cmd, meas):
        meas[:, 3, 2] = 0.0
        return cmd, meas

    with pytest.raises(LogFormatError, match=r"frozen\.csv:\d+-\d+: the measured z of drone cf04 stays within"):
        sc.rehearse(plan, _log_of(plan, tmp_path / "frozen.csv", edit=frozen))
    full = _log_of(plan, tmp_path / "full.csv").read_text().splitlines()
    (tmp_path / "missing.csv").write_text("\n".join(ln for ln in full if ",cf03," not in ln) + "\n")
    with pytest.raises(LogFormatError, match=r"missing\.csv: the log has no record of cf03"):
        sc.rehearse(plan, tmp_path / "missing.csv")
    # a dropout: 0.2 s of one drone's rows lost
    lines = [ln for k, ln in enumerate(full) if not (",cf01," in ln and 900 <= k // 4 <= 920)]
    (tmp_path / "gap.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"gap\.csv:\d+: gap in the record of drone cf01"):
        sc.rehearse(plan, tmp_path / "gap.csv")
    # time running backwards
    rows = list(full)
    rows[400], rows[404] = rows[404], rows[400]
    (tmp_path / "back.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(LogFormatError, match=r"back\.csv:\d+: time is not increasing for drone"):
        sc.rehearse(plan, tmp_path / "back.csv")


def test_rehearse_needs_a_sync_full_plan(cli, tmp_path) -> None:
    show = tmp_path / "none.yaml"
    show.write_text(SHOW.replace("SYNC", "none"))
    plan = sc.plan_show(sc.load_show(show))
    with pytest.raises(CompensationError, match="sync: full"):
        sc.rehearse(plan, tmp_path / "never-read.csv")


def test_fly_py_records_a_log_rehearse_accepts(planned: Path, tmp_path: Path) -> None:
    log = tmp_path / "dry.csv"
    fly = planned / "exports" / "crazyswarm" / "fly.py"
    done = subprocess.run([sys.executable, str(fly), "--dry-run", "--log", str(log)], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert f"wrote the flight log {log}" in done.stderr
    text = log.read_text()
    assert "DRY RUN: measured = commanded" in text.splitlines()[0]
    result = sc.rehearse(read_plan(planned), log)  # the log of the exported trajectories is this plan's
    assert result.offset == pytest.approx(0.0, abs=1e-3)
    assert max(d.command_rms for d in result.tracking) < 0.002  # the export's fit of the command
    again = subprocess.run([sys.executable, str(fly), "--dry-run", "--log", str(log)], capture_output=True, text=True,
                           check=False)
    assert again.returncode != 0 and "never overwritten" in again.stderr


def test_plan_compensates_each_drone_with_its_own_response_from_a_set_file(cli, planned: Path, tmp_path) -> None:
    from swarmchoreo.sync import FrequencyResponse, default_response

    fleet = default_response()
    slow = FrequencyResponse(fleet.frequencies_hz, fleet.gain * 1.03, fleet.phase * 0.95, source="a quicker drone")
    ResponseSet(fleet=fleet, drones={"cf02": slow}, offsets={"cf03": (0.0, 0.0, -0.02)}).to_csv(tmp_path / "set.csv")
    out = tmp_path / "plan"
    code, text = cli("plan", str(planned / "show.yaml"), "-o", str(out), "--response", str(tmp_path / "set.csv"),
                     "--flown", "0", "--workers", "1")
    assert code == 0, text
    mine, base = read_plan(out), read_plan(planned)
    t = np.linspace(mine.start, mine.end, 3000)
    diff = np.abs(mine.command().evaluate(t) - base.command().evaluate(t)).max(axis=(0, 2))
    assert diff[0] < 1e-9 and diff[3] < 1e-9  # the fleet's drones keep the fleet's command
    assert diff[1] > 0.002  # cf02 is compensated for its own, quicker loop
    # cf03 is commanded 2 cm higher where it flies (its learned sag), never near the floor
    lift = mine.command().evaluate(t)[:, 2, 2] - base.command().evaluate(t)[:, 2, 2]
    high = mine.evaluate(t)[:, 2, 2] > 0.35
    np.testing.assert_allclose(lift[high], 0.02, atol=1e-9)
    assert np.all(np.abs(lift[mine.evaluate(t)[:, 2, 2] < 0.015]) < 1e-9)
    assert "cf02,x," in (out / "response.csv").read_text()


def test_sync_primitives_compensates_each_point_through_the_drone_that_flies_it(tmp_path) -> None:
    from swarmchoreo.sync import FrequencyResponse, compensate, default_response

    show = tmp_path / "prims.yaml"
    show.write_text(SHOW.replace("SYNC", "primitives"))
    loaded = sc.load_show(show)
    fleet = default_response()
    quick = FrequencyResponse(fleet.frequencies_hz, fleet.gain * 1.03, fleet.phase * 0.95, source="a quicker drone")
    base = sc.plan_show(loaded, sync_response=fleet)
    mine = sc.plan_show(loaded, sync_response=ResponseSet(fleet=fleet, drones={"cf03": quick}))
    for seg_base, seg in zip(base.segments, mine.segments, strict=True):
        if seg.kind != "primitive":
            continue
        point = int(seg.order[2])  # the point cf03 flies in this primitive
        others = [p for p in range(4) if p != point]
        np.testing.assert_allclose(seg.command.sin_amplitudes[:, others], seg_base.command.sin_amplitudes[:, others])
        alone = compensate(seg.trajectory, quick)  # every point through cf03's response
        np.testing.assert_allclose(seg.command.sin_amplitudes[:, point], alone.sin_amplitudes[:, point])
        assert not np.allclose(seg.command.sin_amplitudes[:, point], seg_base.command.sin_amplitudes[:, point])
    assert mine.verify().proven
