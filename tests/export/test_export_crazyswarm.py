"""Crazyswarm2 export: round trip through an independent uav_trajectories reader, splitting of long
shows, the flight script against a fake crazyflie_py, golden files, atomic writing."""

from __future__ import annotations

import itertools
import json
import math
import runpy
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.export import write_crazyswarm

GOLDEN = Path(__file__).parents[1] / "data" / "golden" / "crazyswarm_line"
HEADER = ["duration"] + [f"{axis}^{j}" for axis in ("x", "y", "z", "yaw") for j in range(8)]


# -- independent reader (from the format: header + rows of duration and 4 x 8 coefficients) ------------


class CsvTrajectory:
    """A uav_trajectories CSV: ``durations`` (P,), ``coeffs`` (P, 4, 8) lowest power first."""

    def __init__(self, path: Path) -> None:
        lines = path.read_text().splitlines()
        assert lines[0].split(",") == HEADER
        rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:] if line.strip()], ndmin=2)
        assert rows.shape[1] == 33
        self.durations = rows[:, 0]
        self.coeffs = rows[:, 1:].reshape(-1, 4, 8)

    @property
    def duration(self) -> float:
        return float(self.durations.sum())

    def eval(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Position (or derivative) at local times t (T,) in [0, duration]; (T, 3)."""
        ends = np.cumsum(self.durations)
        idx = np.minimum(np.searchsorted(ends, t, side="right"), len(ends) - 1)
        s = t - (ends[idx] - self.durations[idx])
        c = self.coeffs[idx, :3, :]  # (T, 3, 8)
        out = np.zeros((t.size, 3))
        for j in range(derivative, 8):
            fac = math.factorial(j) / math.factorial(j - derivative)
            out += fac * c[:, :, j] * s[:, None] ** (j - derivative)
        return out

    def joint_jumps(self, derivative: int) -> np.ndarray:
        """|left - right| of the derivative at every joint between consecutive pieces, (P-1, 3)."""
        c = self.coeffs[:, :3, :]
        left = np.zeros((len(c) - 1, 3))
        for j in range(derivative, 8):
            fac = math.factorial(j) / math.factorial(j - derivative)
            left += fac * c[:-1, :, j] * self.durations[:-1, None] ** (j - derivative)
        right = math.factorial(derivative) * c[1:, :, derivative]
        return np.abs(left - right)


def load_export(out: Path):
    manifest = json.loads((out / "manifest.json").read_text())
    trajs = {}
    for drone in manifest["drones"]:
        trajs[drone["name"]] = [CsvTrajectory(out / f) for f in drone["files"]]
    return manifest, trajs


def evaluate_export(manifest, trajs, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Evaluate the exported show at absolute times t (T,): (T, N, 3), using the part schedule."""
    parts = manifest["parts"]
    out = np.zeros((t.size, len(trajs), 3))
    starts = np.array([p["start"] for p in parts])
    which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(parts) - 1)
    for d, name in enumerate(trajs):
        for k, part in enumerate(parts):
            sel = which == k
            if sel.any():
                out[sel, d] = trajs[name][k].eval(t[sel] - part["start"], derivative)
    return out


@pytest.fixture(scope="module")
def wave_export(fakes, tmp_path_factory):
    choreo = fakes.wave_show(5, 60.0)
    out = tmp_path_factory.mktemp("cs") / "wave"
    result = write_crazyswarm(choreo, out)
    return choreo, out, result


# -- round trip ----------------------------------------------------------------------------------------


def test_roundtrip_wave_within_1mm_and_continuous(fakes, wave_export):
    choreo, out, result = wave_export
    manifest, trajs = load_export(out)
    assert list(trajs) == [f"cf{i:02d}" for i in range(1, 26)]
    t = np.linspace(choreo.start, choreo.end, 30001)  # every 2 ms
    err = np.linalg.norm(evaluate_export(manifest, trajs, t) - choreo.evaluate(t), axis=-1)
    assert err.max() <= 1e-3
    # The reported error is honest: close to (and never above) the error found by dense sampling.
    assert result.max_error <= err.max() + 1e-9
    assert result.max_error >= 0.95 * err.max()
    assert manifest["max_error_m"] == pytest.approx(result.max_error)
    for name, parts in trajs.items():
        for traj in parts:
            assert len(traj.durations) <= 31
            assert np.all(traj.durations > 0)
            scale = [1.0, 1.0, 10.0, 100.0]
            for k in range(4):  # position, velocity, acceleration, jerk
                assert traj.joint_jumps(k).max(initial=0.0) <= 1e-7 * scale[k], (name, k)
    total = sum(traj.duration for traj in trajs["cf07"])
    assert total == pytest.approx(choreo.end - choreo.start, abs=1e-9)


def test_single_precision_evaluation_stays_within_1mm(fakes, wave_export):
    """The Crazyflie firmware stores and evaluates the polynomials in float32 (Horner's rule)."""
    choreo, out, _ = wave_export
    _, trajs = load_export(out)
    t = np.linspace(choreo.start, choreo.end, 6001)
    ref = choreo.evaluate(t)
    for d, name in enumerate(trajs):
        traj = trajs[name][0]
        dur = traj.durations.astype(np.float32)
        ends = np.cumsum(traj.durations)
        idx = np.minimum(np.searchsorted(ends, t, side="right"), len(ends) - 1)
        s = (t - (ends[idx] - traj.durations[idx])).astype(np.float32)
        s = np.minimum(s, dur[idx])
        c = traj.coeffs[idx, :3, :].astype(np.float32)
        acc = np.zeros((t.size, 3), dtype=np.float32)
        for j in range(7, -1, -1):
            acc = acc * s[:, None] + c[:, :, j]
        assert acc.dtype == np.float32
        assert np.linalg.norm(acc.astype(float) - ref[:, d], axis=1).max() <= 1e-3, name


def test_manifest_reports_pieces_and_errors(fakes, wave_export):
    _choreo, out, result = wave_export
    manifest, trajs = load_export(out)
    assert manifest["unverified"] is False
    assert not (out / "UNVERIFIED").exists()
    for entry, drone in zip(manifest["drones"], result.drones, strict=True):
        assert entry["pieces"] == sum(len(tr.durations) for tr in trajs[entry["name"]]) == drone.pieces
        assert 0.0 <= entry["max_error_m"] <= 1e-3
    # Moving drones need more pieces than the drones on the wave's fixed edge.
    counts = {d["name"]: d["pieces"] for d in manifest["drones"]}
    assert counts["cf07"] > counts["cf01"]


def test_crazyflies_yaml_layout(fakes, wave_export):
    choreo, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    robots = cfg["robots"]
    assert list(robots) == [f"cf{i:02d}" for i in range(1, 26)]
    home = choreo.evaluate(np.array([choreo.start]))[0]
    for i, (_name, robot) in enumerate(robots.items()):
        assert robot["enabled"] is True
        assert robot["uri"].startswith("radio://")
        assert robot["type"] in cfg["robot_types"]
        np.testing.assert_allclose(robot["initial_position"], home[i], atol=1e-6)
    assert len({r["uri"] for r in robots.values()}) == 25


def test_segment_boundaries_are_piece_breaks(fakes, wave_export):
    choreo, out, _ = wave_export
    _manifest, trajs = load_export(out)
    breaks = np.concatenate([[0.0], np.cumsum(trajs["cf07"][0].durations)])
    for seg in choreo.segments:
        assert np.min(np.abs(breaks - seg.start)) < 1e-9


# -- long shows: splitting and refusal -----------------------------------------------------------------


@pytest.fixture(scope="module")
def long_export(fakes, tmp_path_factory):
    choreo = fakes.rotation_show(4, 180.0, rate=3.0)  # 3 minutes of fast spinning
    out = tmp_path_factory.mktemp("cs") / "long"
    return choreo, out, write_crazyswarm(choreo, out)


def test_long_show_is_split_into_uploads_that_fit(fakes, long_export):
    choreo, out, _result = long_export
    manifest, trajs = load_export(out)
    parts = manifest["parts"]
    assert len(parts) >= 3
    assert parts[0]["start"] == choreo.start and parts[-1]["end"] == choreo.end
    for a, b in itertools.pairwise(parts):
        assert a["end"] == b["start"]
        # consecutive parts live in disjoint memory regions
        assert a["trajectory_id"] != b["trajectory_id"]
    for name, files in trajs.items():
        assert len(files) == len(parts)
        for k, traj in enumerate(files):
            n = len(traj.durations)
            assert parts[k]["piece_offset"] + n <= 31, (name, k)
            assert traj.duration == pytest.approx(parts[k]["end"] - parts[k]["start"], abs=1e-9)
        for k in range(len(parts) - 1):
            lo = (parts[k]["piece_offset"], parts[k]["piece_offset"] + len(files[k].durations))
            hi = (parts[k + 1]["piece_offset"], parts[k + 1]["piece_offset"] + len(files[k + 1].durations))
            assert lo[1] <= hi[0] or hi[1] <= lo[0]
    assert sum(d["pieces"] for d in manifest["drones"]) > 31 * len(trajs)  # it really needed splitting
    t = np.linspace(choreo.start, choreo.end, 90001)
    got = evaluate_export(manifest, trajs, t)
    assert np.linalg.norm(got - choreo.evaluate(t), axis=-1).max() <= 1e-3
    # continuity across the part boundaries (end of part k vs start of part k + 1)
    for k in range(len(parts) - 1):
        for name, files in trajs.items():
            for der in range(3):
                left = files[k].eval(np.array([files[k].duration]), der)
                right = files[k + 1].eval(np.array([0.0]), der)
                assert np.abs(left - right).max() <= 1e-7 * 10**der, (name, k, der)


def test_long_show_refused_when_splitting_disabled(fakes, tmp_path):
    choreo = fakes.rotation_show(4, 180.0, rate=3.0)
    with pytest.raises(ExportError, match=r"holds 31 per upload") as info:
        write_crazyswarm(choreo, tmp_path / "out", split=False)
    assert "cf0" in str(info.value) and "split" in str(info.value)
    assert not (tmp_path / "out").exists()


# -- the flight script, run against a fake crazyflie_py --------------------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def time(self) -> float:
        return self.now

    def sleep(self, duration: float) -> None:
        assert duration >= 0
        self.now += duration


def _run_fly(out: Path, monkeypatch, argv=(), positions=None, upload_seconds=0.01):
    clock = _Clock()
    events: list[tuple] = []

    class Trajectory:
        def loadcsv(self, path):
            self.csv = CsvTrajectory(Path(path))
            self.polynomials = list(range(len(self.csv.durations)))
            self.duration = self.csv.duration

    class FakeCf:
        def __init__(self, name, pos):
            self.name, self.pos = name, pos

        def uploadTrajectory(self, trajectoryId, pieceOffset, trajectory):
            clock.now += upload_seconds
            events.append(("upload", clock.now, self.name, trajectoryId, pieceOffset, trajectory))

        def get_position(self):
            return list(self.pos)

    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    positions = positions or {n: r["initial_position"] for n, r in cfg["robots"].items()}

    class Server:
        def __init__(self):
            self.crazyfliesByName = {n: FakeCf(n, p) for n, p in positions.items()}
            self.crazyflies = list(self.crazyfliesByName.values())

        def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True, groupMask=0):
            events.append(("start", clock.now, trajectoryId, timescale, reverse, relative, groupMask))

        def land(self, targetHeight, duration, groupMask=0):
            events.append(("land", clock.now, targetHeight, duration))

    class Crazyswarm:
        def __init__(self):
            self.timeHelper = clock
            self.allcfs = Server()

    pkg = types.ModuleType("crazyflie_py")
    pkg.Crazyswarm = Crazyswarm
    sub = types.ModuleType("crazyflie_py.uav_trajectory")
    sub.Trajectory = Trajectory
    monkeypatch.setitem(sys.modules, "crazyflie_py", pkg)
    monkeypatch.setitem(sys.modules, "crazyflie_py.uav_trajectory", sub)
    monkeypatch.setattr(sys, "argv", ["fly.py", *argv])
    ns = runpy.run_path(str(out / "fly.py"), run_name="fly")
    return ns["main"](), events


def _check_flight(manifest, events):
    """Simulate each drone's 31-piece trajectory memory through the recorded events."""
    parts = manifest["parts"]
    starts = [e for e in events if e[0] == "start"]
    assert [e[2] for e in starts] == [p["trajectory_id"] for p in parts]
    assert all(e[3] == 1.0 and e[4] is False and e[5] is False and e[6] == 0 for e in starts)
    t0 = starts[0][1]
    for e, p in zip(starts, parts, strict=True):
        assert e[1] == pytest.approx(t0 + p["start"] - parts[0]["start"], abs=1e-9)
    tables: dict[str, dict[int, tuple[int, int, object]]] = {}
    flying: tuple[int, int] | None = None
    k_started = -1
    for e in events:
        if e[0] == "upload":
            _, _, name, tid, offset, traj = e
            n = len(traj.csv.durations)
            assert offset + n <= 31
            if flying is not None:
                assert offset + n <= flying[0] or offset >= flying[1], "upload overwrote the part in flight"
            tables.setdefault(name, {})[tid] = (offset, n, traj)
        elif e[0] == "start":
            k_started += 1
            part = parts[k_started]
            for drone in manifest["drones"]:
                offset, n, traj = tables[drone["name"]][e[2]]
                assert offset == part["piece_offset"]
                assert traj.duration == pytest.approx(part["end"] - part["start"], abs=1e-9)
            flying = (part["piece_offset"], part["piece_offset"] + max(
                tables[d["name"]][e[2]][1] for d in manifest["drones"]))
    lands = [e for e in events if e[0] == "land"]
    assert len(lands) == 1 and lands[0][1] >= t0 + parts[-1]["end"] - parts[0]["start"] - 1e-9
    assert events[-1][0] == "land"


def test_fly_script_single_upload(fakes, wave_export, monkeypatch):
    _, out, _ = wave_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch)
    assert rc == 0
    assert len(manifest["parts"]) == 1
    _check_flight(manifest, events)


def test_fly_script_alternates_memory_regions_on_long_show(fakes, long_export, monkeypatch):
    _, out, _ = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch)
    assert rc == 0
    _check_flight(manifest, events)


def test_fly_script_lands_when_uploads_are_too_slow(fakes, long_export, monkeypatch):
    _, out, _ = long_export
    rc, events = _run_fly(out, monkeypatch, upload_seconds=5.0)
    assert rc == 1
    assert events[-1][0] == "land"


def test_fly_script_refuses_when_a_drone_is_misplaced(fakes, wave_export, monkeypatch):
    _, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    positions = {n: r["initial_position"] for n, r in cfg["robots"].items()}
    positions["cf03"] = [p + 0.5 for p in positions["cf03"]]
    rc, events = _run_fly(out, monkeypatch, positions=positions)
    assert rc == 1
    assert not [e for e in events if e[0] in ("start", "upload")]


# -- unverified exports, golden files, overwrite and atomicity -----------------------------------------


def line_choreo(fakes):
    """Two drones on straight lines at constant velocity, two segments of 1 s."""
    coeffs = np.zeros((2, 2, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[0, 1] = (0.5, 0.0, 0.0)
    coeffs[1, 0] = (1.0, 0.0, 1.0)
    coeffs[1, 1] = (0.0, -0.25, 0.1)
    segs = (fakes.Segment("a", "primitive", 0.0, 1.0), fakes.Segment("b", "primitive", 1.0, 2.0))
    return fakes.PolyChoreo(coeffs, segs, name="line")


def test_golden_line_case(fakes, tmp_path):
    out = tmp_path / "line"
    result = write_crazyswarm(line_choreo(fakes), out)
    assert [d.pieces for d in result.drones] == [2, 2]
    for name in ("cf01", "cf02"):
        got_lines = (out / f"{name}.csv").read_text().splitlines()
        want_lines = (GOLDEN / f"{name}.csv").read_text().splitlines()
        assert got_lines[0] == want_lines[0]
        got = np.array([[float(v) for v in line.split(",")] for line in got_lines[1:]])
        want = np.array([[float(v) for v in line.split(",")] for line in want_lines[1:]])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    got_cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    want_cfg = yaml.safe_load((GOLDEN / "crazyflies.yaml").read_text())
    assert got_cfg["fileversion"] == want_cfg["fileversion"]
    assert got_cfg["robots"] == want_cfg["robots"]
    assert result.max_error < 1e-12


def test_unverified_export_is_marked_and_script_refuses(fakes, tmp_path, monkeypatch):
    out = tmp_path / "unv"
    result = write_crazyswarm(line_choreo(fakes), out, unverified=True)
    assert result.unverified
    assert json.loads((out / "manifest.json").read_text())["unverified"] is True
    assert "UNVERIFIED" in (out / "UNVERIFIED").read_text()
    script = (out / "fly.py").read_text()
    assert "UNVERIFIED EXPORT" in script
    rc, events = _run_fly(out, monkeypatch)
    assert rc == 2 and events == []
    rc, events = _run_fly(out, monkeypatch, argv=["--unverified-ok"])
    assert rc == 0 and [e[0] for e in events].count("start") == 1
    # the CSVs stay plain uav_trajectories files
    assert (out / "cf01.csv").read_text().splitlines()[0].split(",") == HEADER


def test_refuses_to_overwrite_unless_asked(fakes, tmp_path):
    out = tmp_path / "out"
    write_crazyswarm(line_choreo(fakes), out)
    (out / "stray.txt").write_text("old")
    with pytest.raises(OutputExistsError):
        write_crazyswarm(line_choreo(fakes), out)
    assert (out / "stray.txt").exists()
    write_crazyswarm(line_choreo(fakes), out, overwrite=True)
    assert not (out / "stray.txt").exists()
    assert (out / "cf01.csv").exists()


def test_interrupted_export_leaves_nothing_behind(fakes, tmp_path, monkeypatch):
    import swarmchoreo.export.crazyswarm as mod

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "out"
    monkeypatch.setattr(mod, "_script_text", boom)
    with pytest.raises(KeyboardInterrupt):
        write_crazyswarm(line_choreo(fakes), out)
    assert list(tmp_path.iterdir()) == []
    # an existing export survives an interrupted overwrite untouched
    monkeypatch.undo()
    write_crazyswarm(line_choreo(fakes), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(mod, "_script_text", boom)
    with pytest.raises(KeyboardInterrupt):
        write_crazyswarm(fakes.wave_show(2, 10.0), out, overwrite=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_bad_arguments(fakes, tmp_path):
    with pytest.raises(ExportError, match="max_error"):
        write_crazyswarm(line_choreo(fakes), tmp_path / "a", max_error=0.0)
    with pytest.raises(ExportError, match="names"):
        write_crazyswarm(line_choreo(fakes), tmp_path / "b", names=["cf1"])
    with pytest.raises(ExportError, match="uris"):
        write_crazyswarm(line_choreo(fakes), tmp_path / "c", uris=["radio://0/80/2M/E7E7E7E701"])
    (tmp_path / "file").write_text("x")
    with pytest.raises(ExportError, match="file"):
        write_crazyswarm(line_choreo(fakes), tmp_path / "file", overwrite=True)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "keep.txt").write_text("mine")
    with pytest.raises(ExportError, match="earlier export"):
        write_crazyswarm(line_choreo(fakes), tmp_path / "notes", overwrite=True)
    assert (tmp_path / "notes" / "keep.txt").read_text() == "mine"


def test_a_show_shorter_than_one_piece_is_refused_with_its_duration(fakes, tmp_path):
    """A valid 1e-9 s show used to crash the piece fit (exit 1); it is an input the format cannot hold."""
    coeffs = np.zeros((1, 1, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    choreo = fakes.PolyChoreo(coeffs, (fakes.Segment("a", "primitive", 0.0, 1e-9),), name="blink")
    with pytest.raises(ExportError, match=r"lasts 1e-09 s, shorter than one trajectory piece"):
        write_crazyswarm(choreo, tmp_path / "out")
    assert not (tmp_path / "out").exists()
