"""Crazyswarm2 export: round trip through an independent uav_trajectories reader and through
Crazyswarm2's own (``tests/third_party/crazyswarm2/uav_trajectory.py``, commit named there),
splitting of long shows, the flight script against a fake crazyflie_py over a model of the firmware's
planner, golden files, atomic writing."""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
import runpy
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.export import write_crazyswarm

GOLDEN = Path(__file__).parents[1] / "data" / "golden" / "crazyswarm_line"
_UPSTREAM = Path(__file__).parents[1] / "third_party" / "crazyswarm2" / "uav_trajectory.py"
_spec = importlib.util.spec_from_file_location("upstream_uav_trajectory", _UPSTREAM)
assert _spec is not None and _spec.loader is not None
upstream = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(upstream)
HEADER = ["duration"] + [f"{axis}^{j}" for axis in ("x", "y", "z", "yaw") for j in range(8)]


# -- independent reader (from the format: header + rows of duration and 4 x 8 coefficients) ------------


class CsvTrajectory:
    """A uav_trajectories CSV: ``durations`` (P,), ``coeffs`` (P, 4, 8) lowest power first. Every file
    is also loaded by upstream ``Trajectory.loadcsv``, which must read the same pieces."""

    def __init__(self, path: Path) -> None:
        lines = path.read_text().splitlines()
        assert lines[0].split(",") == HEADER
        rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:] if line.strip()], ndmin=2)
        assert rows.shape[1] == 33
        self.durations = rows[:, 0]
        self.coeffs = rows[:, 1:].reshape(-1, 4, 8)
        theirs = upstream.Trajectory()
        theirs.loadcsv(str(path))  # a one-row file fails here, as it does in fly.py on Crazyswarm2
        np.testing.assert_array_equal([p.duration for p in theirs.polynomials], self.durations)
        np.testing.assert_array_equal([[p.px.p, p.py.p, p.pz.p, p.pyaw.p] for p in theirs.polynomials], self.coeffs)
        assert theirs.duration == pytest.approx(self.duration, abs=1e-12)
        self.upstream = theirs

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
    """(manifest, {name: [CsvTrajectory per part]}); every CSV, the home holds too, read by both readers."""
    manifest = json.loads((out / "manifest.json").read_text())
    trajs = {}
    for drone in manifest["drones"]:
        trajs[drone["name"]] = [CsvTrajectory(out / f) for f in drone["files"]]
        hold = CsvTrajectory(out / drone["home_hold_file"])
        assert len(hold.durations) == manifest["memory"]["home_hold"]["pieces"] == 2
        assert np.all(hold.coeffs[:, :, 1:] == 0.0) and np.all(hold.coeffs[:, 3] == 0.0)
        np.testing.assert_array_equal(hold.coeffs[:, :3, 0], np.broadcast_to(trajs[drone["name"]][0].coeffs[0, :3, 0],
                                                                              (2, 3)))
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
            assert 2 <= len(traj.durations) <= 29  # the last two pieces of memory hold the start position
            assert np.all(traj.durations > 0)
            scale = [1.0, 1.0, 10.0, 100.0]
            for k in range(4):  # position, velocity, acceleration, jerk
                assert traj.joint_jumps(k).max(initial=0.0) <= 1e-7 * scale[k], (name, k)
    total = sum(traj.duration for traj in trajs["cf07"])
    assert total == pytest.approx(choreo.end - choreo.start, abs=1e-9)
    assert manifest["max_error_after_rounding_m"] <= 1e-3


def test_single_precision_evaluation_stays_within_1mm(fakes, wave_export):
    """The Crazyflie firmware stores and evaluates the polynomials in float32 (Horner's rule)."""
    choreo, out, _ = wave_export
    _, trajs = load_export(out)
    t = np.linspace(choreo.start, choreo.end, 6001)
    ref = choreo.evaluate(t)
    for d, name in enumerate(trajs):
        traj = trajs[name][0]
        local = t - choreo.start
        dur = traj.durations.astype(np.float32)
        ends = np.cumsum(traj.durations)
        idx = np.minimum(np.searchsorted(ends, local, side="right"), len(ends) - 1)
        s = (local - (ends[idx] - traj.durations[idx])).astype(np.float32)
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
        assert 0.0 <= entry["max_error_float32_m"] <= 1e-3
    # Moving drones need more pieces than the drones on the wave's fixed edge.
    counts = {d["name"]: d["pieces"] for d in manifest["drones"]}
    assert counts["cf07"] > counts["cf01"]


def launch_rigid_bodies(cfg: dict) -> dict:
    """Crazyswarm2 ``crazyflie/launch/launch.py: parse_yaml``, the part that reads crazyflies.yaml:
    the motion capture rigid bodies of the enabled robots (fileversion 1: ``motion_capture.enabled``;
    fileversion >= 2: ``motion_capture.tracking == "librigidbodytracker"``). Missing keys raise
    KeyError exactly where launch.py does."""
    fileversion = cfg["fileversion"] if "fileversion" in cfg else 1
    bodies = {}
    for key, value in cfg["robots"].items():
        rtype = cfg["robot_types"][value["type"]]
        if value["enabled"] and (
            (fileversion == 1 and rtype["motion_capture"]["enabled"])
            or (fileversion >= 2 and rtype["motion_capture"]["tracking"] == "librigidbodytracker")
        ):
            bodies[key] = {"initial_position": value["initial_position"], "marker": rtype["motion_capture"]["marker"],
                           "dynamics": rtype["motion_capture"]["dynamics"]}
    return bodies


_LAUNCH = Path(__file__).parents[1] / "third_party" / "crazyswarm2" / "launch.py"
_SHARE = Path(__file__).parents[1] / "third_party" / "crazyswarm2" / "share"


def upstream_launch_nodes(crazyflies_yaml: Path) -> list:
    """Crazyswarm2's own ``crazyflie/launch/launch.py: parse_yaml`` (copied unchanged, commit in
    ``tests/third_party/README.md``) on ``crazyflies_yaml``, with stand-ins for the ROS 2 modules it
    imports: ``LaunchConfiguration(name).perform(context)`` is ``context[name]``, package share
    directories are the upstream files under ``tests/third_party/crazyswarm2/share``, and a ``Node``
    keeps its arguments. Returns the nodes it would launch (motion capture, then the cflib, cpp and
    sim servers), each a SimpleNamespace of its arguments."""
    from types import SimpleNamespace

    class LaunchConfiguration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context: dict) -> str:
            return context[self.name]

    def module(name: str, **attrs: object) -> types.ModuleType:
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        return m

    def inert(*args: object, **kwargs: object) -> tuple:
        return args

    stubs = {
        "ament_index_python": module("ament_index_python"),
        "ament_index_python.packages": module("ament_index_python.packages",
                                              get_package_share_directory=lambda pkg: str(_SHARE / pkg)),
        "launch": module("launch", LaunchDescription=list),
        "launch.actions": module("launch.actions", DeclareLaunchArgument=inert, OpaqueFunction=inert),
        "launch.conditions": module("launch.conditions", LaunchConfigurationEquals=inert, IfCondition=inert),
        "launch.substitutions": module("launch.substitutions", LaunchConfiguration=LaunchConfiguration,
                                       PythonExpression=inert),
        "launch_ros": module("launch_ros"),
        "launch_ros.actions": module("launch_ros.actions", Node=lambda **kw: SimpleNamespace(**kw)),
    }
    saved = {name: sys.modules.get(name) for name in stubs}
    sys.modules.update(stubs)
    try:
        ns = runpy.run_path(str(_LAUNCH), run_name="crazyswarm2_launch")
        return ns["parse_yaml"]({"crazyflies_yaml_file": str(crazyflies_yaml),
                                 "motion_capture_yaml_file": str(_SHARE / "crazyflie" / "config" /
                                                                 "motion_capture.yaml")})
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old


def publishes_pose(cfg: dict, name: str, backend: str) -> bool:
    """Whether a backend publishes /<name>/pose: the C++ server merges all.firmware_logging, then the
    robot type's, then the robot's, requires ``enabled`` (``log_config_map["enabled"].get<bool>()``)
    and a ``default_topics.pose`` entry with an integer ``frequency`` (crazyflie_server.cpp); the cflib
    server publishes it with ``enabled`` and ``default_topics.pose.frequency`` (crazyflie_server.py
    ``_init_default_logblocks``); the sim backend never does."""
    if backend == "sim":
        return False
    merged: dict = {}
    robot = cfg["robots"][name]
    for level in (cfg["all"], cfg["robot_types"][robot["type"]], robot):
        merged.update(level.get("firmware_logging", {}))
    if not merged["enabled"]:
        return False
    freq = merged["default_topics"]["pose"]["frequency"]
    assert isinstance(freq, int) and freq > 0
    return True


def test_crazyflies_yaml_is_what_the_launch_file_parses(fakes, wave_export):
    choreo, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    assert cfg["fileversion"] == 3
    robots = cfg["robots"]
    assert list(robots) == [f"cf{i:02d}" for i in range(1, 26)]
    home = choreo.evaluate(np.array([choreo.start]))[0]
    for i, (_name, robot) in enumerate(robots.items()):
        assert robot["enabled"] is True
        assert robot["uri"].startswith("radio://")
        assert robot["type"] in cfg["robot_types"]
        np.testing.assert_allclose(robot["initial_position"], home[i], atol=1e-6)
    assert len({r["uri"] for r in robots.values()}) == 25
    bodies = launch_rigid_bodies(cfg)
    assert list(bodies) == list(robots)
    assert bodies["cf01"]["marker"] == "default_single_marker"
    # Crazyswarm2's own launch file reads it the same way, for every backend's server
    mocap, *servers = upstream_launch_nodes(out / "crazyflies.yaml")
    assert mocap.package == "motion_capture_tracking"
    assert mocap.parameters[0]["rigid_bodies"] == bodies
    assert [node.package for node in servers] == ["crazyflie_server_py", "crazyflie", "crazyflie_sim"]
    assert all(node.parameters[0] == cfg for node in servers)
    for backend in ("cpp", "cflib"):
        assert all(publishes_pose(cfg, name, backend) for name in robots)
    assert not publishes_pose(cfg, "cf01", "sim")
    assert cfg["all"]["reference_frame"] == "world"
    assert cfg["all"]["broadcasts"] == {"num_repeats": 15, "delay_between_repeats_ms": 1}


def test_the_launch_reader_rejects_the_old_motion_capture_key(fakes, wave_export):
    """The issue's failure, reproduced by the reader: ``motion_capture: {enabled: true}`` with
    fileversion 3 raises KeyError: 'tracking' in launch.py."""
    _, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    for rtype in cfg["robot_types"].values():
        rtype["motion_capture"] = {"enabled": True, "marker": "default_single_marker", "dynamics": "default"}
    with pytest.raises(KeyError, match="tracking"):
        launch_rigid_bodies(cfg)
    old = out.parent / "old-crazyflies.yaml"
    old.write_text(yaml.safe_dump(cfg))
    with pytest.raises(KeyError, match="tracking"):  # and so does Crazyswarm2's own launch file
        upstream_launch_nodes(old)
    cfg["all"]["firmware_logging"] = {"enabled": False}
    assert not publishes_pose(cfg, "cf01", "cpp")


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
            assert 2 <= n and parts[k]["piece_offset"] + n <= 29, (name, k)  # pieces 29, 30 hold the start position
            assert traj.duration == pytest.approx(parts[k]["end"] - parts[k]["start"], abs=1e-9)
        for k in range(len(parts) - 1):
            lo = (parts[k]["piece_offset"], parts[k]["piece_offset"] + len(files[k].durations))
            hi = (parts[k + 1]["piece_offset"], parts[k + 1]["piece_offset"] + len(files[k + 1].durations))
            assert lo[1] <= hi[0] or hi[1] <= lo[0]
    assert sum(d["pieces"] for d in manifest["drones"]) > 31 * len(trajs)  # it really needed splitting
    t = np.linspace(choreo.start, choreo.end, 90001)
    got = evaluate_export(manifest, trajs, t)
    assert np.linalg.norm(got - choreo.evaluate(t), axis=-1).max() <= 1e-3
    # continuity across the part boundaries (derivatives 0..3): part k + 1 continues part k's motion
    for k in range(len(parts) - 1):
        for name, files in trajs.items():
            for der in range(4):
                left = files[k].eval(np.array([files[k].duration]), der)
                right = files[k + 1].eval(np.array([0.0]), der)
                assert np.abs(left - right).max() <= 1e-7 * 10**der, (name, k, der)


def test_long_show_refused_when_splitting_disabled(fakes, tmp_path):
    choreo = fakes.rotation_show(4, 180.0, rate=3.0)
    with pytest.raises(ExportError, match=r"holds 29 per upload") as info:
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


class FirmwareDrone:
    """One Crazyflie's high-level commander as fly.py drives it, after crazyflie-firmware:

    - 31 pieces of trajectory memory; an upload writes its pieces at the offset and defines the id
      as (offset, count) (crazyflie_cpp ``Crazyflie::uploadTrajectory``); a running trajectory reads
      the memory it points to (``trajectory.pieces = &trajectories_memory[offset]``), so an upload
      over a flying part changes what it flies;
    - ``start`` follows ``crtp_commander_high_level.c: start_trajectory`` and ``planner.c:
      plan_start_trajectory``: ``t_begin`` is the arrival time and a relative start shifts the
      trajectory by (last setpoint - trajectory start); the last setpoint is the state estimate while
      the commander is idle (``crtpCommanderHighLevelGetSetpoint``), else the evaluated setpoint,
      which after the end is the last piece at its duration (``pptraj.c: piecewise_eval``).

    Every trajectory's commanded positions are sampled (every 5 ms) when the next command replaces
    it, into ``flown`` as (trajectory id, t_begin, times, positions)."""

    def __init__(self, name: str, estimate) -> None:
        self.name = name
        self.estimate = np.asarray(estimate, dtype=float)
        self.memory: list = [None] * 31
        self.defs: dict[int, tuple[int, int]] = {}
        self.active: tuple[int, float, np.ndarray] | None = None  # (id, t_begin, shift)
        self.flown: list[tuple[int, float, np.ndarray, np.ndarray]] = []
        self.landed_at: tuple[float, float] | None = None

    def upload(self, tid: int, offset: int, csv: CsvTrajectory, *, define_bytes: int | None = None) -> None:
        """Write the pieces at piece ``offset`` and define ``tid`` there (crazyflie_cpp). With
        ``define_bytes`` (the cflib backend) the pieces are written at the start of memory and the
        id is defined at that BYTE offset, which is a piece only at multiples of 132."""
        n = len(csv.durations)
        assert offset + n <= 31, "upload beyond the trajectory memory"
        for j in range(n):
            self.memory[offset + j] = (csv.durations[j], csv.coeffs[j, :3])
        if define_bytes is None:
            self.defs[tid] = (offset, n)
        else:
            self.defs[tid] = (define_bytes // 132 if define_bytes % 132 == 0 else -1, n)

    def _positions(self, tid: int, local: np.ndarray) -> np.ndarray:
        """Positions (K, 3) of trajectory ``tid`` at local times ``local`` (K,), from the memory now."""
        offset, n = self.defs[tid]
        if offset < 0:  # a definition inside a piece: the firmware reads garbage
            return np.full((local.size, 3), np.nan)
        durs = np.array([self.memory[offset + j][0] for j in range(n)])
        coeffs = np.array([self.memory[offset + j][1] for j in range(n)])  # (n, 3, 8)
        ends = np.cumsum(durs)
        idx = np.minimum(np.searchsorted(ends, local, side="left"), n - 1)
        s = np.minimum(local - (ends[idx] - durs[idx]), durs[idx])  # after the end: last piece at its end
        out = np.zeros((local.size, 3))
        for j in range(7, -1, -1):
            out = out * s[:, None] + coeffs[idx, :, j]
        return out

    def _position(self, tid: int, local: float) -> np.ndarray:
        return self._positions(tid, np.array([local]))[0]

    def setpoint(self, t: float) -> np.ndarray:
        if self.active is None:
            return self.estimate
        tid, t_begin, shift = self.active
        return self._position(tid, max(t - t_begin, 0.0)) + shift

    def _flush(self, t: float) -> None:
        if self.active is not None:
            tid, t_begin, shift = self.active
            times = np.append(np.arange(t_begin, t, 0.005), t)
            self.flown.append((tid, t_begin, times, self._positions(tid, times - t_begin) + shift))

    def start(self, tid: int, relative: bool, t: float) -> None:
        last = self.setpoint(t)
        self._flush(t)
        shift = last - self._position(tid, 0.0) if relative else np.zeros(3)
        self.active = (tid, t, shift)

    def land(self, height: float, t: float) -> None:
        self._flush(t)
        self.active = None
        self.landed_at = (t, height)


def _fake_crazyswarm(clock, events, positions, *, backend="cpp", upload_seconds=0.01, num_repeats=15,
                     repeat_period=0.0011, latencies=(0.0,)):
    """crazyflie_py's Crazyswarm over the firmware model, with each backend's start semantics: cpp broadcasts
    always start relative (crazyflie_cpp ``CrazyflieBroadcaster::startTrajectory`` has no relative argument) and
    repeat ``num_repeats`` times ``repeat_period`` apart (crazyflie_server.cpp ``start_trajectory`` for ``all``:
    1 ms of sleep and the send); cflib's broadcast is one unicast per link, 2 ms apart, with relative passed on
    (crazyflie_server_py ``_start_trajectory_callback``); sim passes relative on to every drone at once; every
    backend's unicast service passes relative on. The cflib backend writes every upload at the start of memory
    and defines it at ``piece_offset`` bytes (crazyflie_server_py ``_upload_trajectory_callback``). Poses: cpp
    and cflib publish /cfXX/pose (firmware pose logging is on in the export's crazyflies.yaml); sim none, and
    then ``get_position()`` is crazyflie_py's initial [0, 0, 0]. Broadcast k reaches the drones ``latencies[k %
    len(latencies)]`` s after it is sent."""
    drones = {n: FirmwareDrone(n, p) for n, p in positions.items()}

    class Trajectory(upstream.Trajectory):
        """Crazyswarm2's own reader; the firmware model is given what it parsed."""

        def loadcsv(self, filename):
            super().loadcsv(filename)
            self.csv = types.SimpleNamespace(
                durations=np.array([p.duration for p in self.polynomials]),
                coeffs=np.array([[p.px.p, p.py.p, p.pz.p, p.pyaw.p] for p in self.polynomials]))

    class FakeCf:
        def __init__(self, name):
            self.name = name

        def uploadTrajectory(self, trajectoryId, pieceOffset, trajectory):
            clock.now += upload_seconds
            if backend == "cflib":  # crazyflie_server_py: write_data_sync() at 0, define at pieceOffset bytes
                drones[self.name].upload(trajectoryId, 0, trajectory.csv, define_bytes=pieceOffset)
            else:
                drones[self.name].upload(trajectoryId, pieceOffset, trajectory.csv)
            events.append(("upload", clock.now, self.name, trajectoryId, pieceOffset, trajectory))

        def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True, groupMask=0):
            assert timescale == 1.0 and reverse is False and groupMask == 0
            drones[self.name].start(trajectoryId, relative, clock.now)
            events.append(("unicast-start", clock.now, self.name, trajectoryId, relative))

        def land(self, targetHeight, duration, groupMask=0):
            drones[self.name].land(targetHeight, clock.now)
            events.append(("land", clock.now, targetHeight, duration, self.name))

        def get_pose(self):
            return {} if backend == "sim" else {"position": list(drones[self.name].estimate)}

        def get_position(self):
            return [0.0, 0.0, 0.0] if backend == "sim" else list(drones[self.name].estimate)

    class Server:
        def __init__(self):
            self.crazyfliesByName = {n: FakeCf(n) for n in positions}
            self.crazyflies = list(self.crazyfliesByName.values())

        def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True, groupMask=0):
            assert timescale == 1.0 and reverse is False and groupMask == 0
            events.append(("start", clock.now, trajectoryId, relative))
            arrival = clock.now + latencies[(len([e for e in events if e[0] == "start"]) - 1) % len(latencies)]
            if backend == "cpp":
                for j in range(num_repeats):
                    for d in drones.values():
                        d.start(trajectoryId, True, arrival + repeat_period * j)
            elif backend == "cflib":
                for i, d in enumerate(drones.values()):
                    d.start(trajectoryId, relative, arrival + 0.002 * i)
            else:
                for d in drones.values():
                    d.start(trajectoryId, relative, arrival)

        def land(self, targetHeight, duration, groupMask=0):
            for d in drones.values():
                d.land(targetHeight, clock.now)
            events.append(("land", clock.now, targetHeight, duration, "all"))

    class Crazyswarm:
        def __init__(self):
            self.timeHelper = clock
            self.allcfs = Server()

    return Crazyswarm, Trajectory, drones


def _run_fly(out: Path, monkeypatch, argv=(), positions=None, upload_seconds=0.01, backend="cpp", latencies=(0.0,),
             repeat_period=0.0011):
    clock = _Clock()
    events: list[tuple] = []
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    positions = positions or {n: r["initial_position"] for n, r in cfg["robots"].items()}
    crazyswarm, trajectory, drones = _fake_crazyswarm(clock, events, positions, backend=backend,
                                                      upload_seconds=upload_seconds, latencies=latencies,
                                                      repeat_period=repeat_period)
    pkg = types.ModuleType("crazyflie_py")
    pkg.Crazyswarm = crazyswarm
    sub = types.ModuleType("crazyflie_py.uav_trajectory")
    sub.Trajectory = trajectory
    monkeypatch.setitem(sys.modules, "crazyflie_py", pkg)
    monkeypatch.setitem(sys.modules, "crazyflie_py.uav_trajectory", sub)
    monkeypatch.setattr(sys, "argv", ["fly.py", "--backend", backend, *argv])
    ns = runpy.run_path(str(out / "fly.py"), run_name="fly")
    rc = ns["main"]()
    _run_fly.drones = drones  # type: ignore[attr-defined]
    return rc, events


def _stated_tolerance(manifest, backend, timing_ms=None):
    """What the manifest says a drone may be off the plan on ``backend`` of the fake: the fit's 1 mm,
    plus the stated error per ms of timing error times the backend's timing error (``timing_ms``, by
    default the fake's: cpp's last repeat lands 14 x 0.1 ms late, cflib's links start 2 ms apart,
    sim on time), plus on cpp the first start's shift (the repeats from the hold: 0 from rest)."""
    scheme = manifest["start_scheme"]
    if timing_ms is None:
        timing_ms = {"cpp": 14 * 0.1, "cflib": 2.0 * (len(manifest["drones"]) - 1), "sim": 0.0}[backend]
    first = scheme["first_start_shift_m"] * 1.1 if backend == "cpp" else 0.0
    return 1e-3 + scheme["jump_per_ms_of_timing_error_m"] * timing_ms + first


def _check_flight(manifest, events, drones, choreo, tol=1e-3, backend="cpp"):
    """What every drone is commanded through the firmware model, at every wall time, is the plan at
    show time = wall time since the first part's start (the landing of its last repeat), within
    ``tol``: the home hold at the start position first (cpp, sim), then the parts handed over in
    flight (no hold, no pause). Every start is sent on that one clock (no drift), and the land
    command at ``land_at`` by it. Returns the worst error (m)."""
    parts = manifest["parts"]
    lead = manifest["start_scheme"]["start_lead_s"] if backend == "cpp" else 0.0  # cpp: the repeats' span
    starts = [e for e in events if e[0] == "start"]
    land_at = manifest["landing"]["land_at"]
    landing_part = next(k for k, p in enumerate(parts) if land_at <= p["end"] or k == len(parts) - 1)
    # parts are started in order up to the one in which the land command takes over, none after it
    assert [e[2] for e in starts] == [p["trajectory_id"] for p in parts[: landing_part + 1]]
    # relative from the exact hold (cflib: no hold, absolute), relative at every handover
    assert [e[3] for e in starts] == [backend != "cflib"] + [True] * (len(starts) - 1)
    unicast = [e for e in events if e[0] == "unicast-start"]
    if backend == "cflib":
        assert unicast == []
    else:
        assert sorted(e[2] for e in unicast) == sorted(d["name"] for d in manifest["drones"])
        assert all(e[3] == manifest["memory"]["home_hold"]["trajectory_id"] and e[4] is False for e in unicast)
        assert max(e[1] for e in unicast) < starts[0][1]
    t0 = starts[0][1] + lead
    show0 = parts[0]["start"]
    # one clock: each start is sent lead before its part's show time, the land at land_at
    for e, part in zip(starts, parts, strict=False):
        assert e[1] == pytest.approx(t0 - lead + part["start"] - show0, abs=1e-9)
    lands = [e for e in events if e[0] == "land"]
    assert lands and lands[0][1] == pytest.approx(t0 + land_at - show0, abs=1e-9)
    assert events[-1][0] == "land"
    home = choreo.evaluate(np.array([choreo.start]))[0]
    worst = 0.0
    for d, entry in enumerate(manifest["drones"]):
        drone = drones[entry["name"]]
        records = drone.flown
        if backend != "cflib":
            assert records[0][0] == manifest["memory"]["home_hold"]["trajectory_id"]
            np.testing.assert_allclose(records[0][3], np.broadcast_to(home[d], records[0][3].shape), rtol=0,
                                       atol=1e-12)
            records = records[1:]
        assert [r[0] for r in records][-1] == parts[landing_part]["trajectory_id"]
        for _tid, _t_begin, times, pos in records:
            tau = np.clip(show0 + (times - t0), choreo.start, choreo.end)
            err = float(np.linalg.norm(pos - choreo.sample(tau, np.full(tau.size, d)), axis=1).max())
            worst = max(worst, err)
            assert err <= tol, (entry["name"], err, tol)
        assert drone.landed_at is not None
        assert drone.landed_at[1] == pytest.approx(manifest["landing"]["heights_m"][d], abs=1e-4)
    return worst


@pytest.mark.parametrize("backend", ["cpp", "cflib", "sim"])
def test_fly_script_flies_the_plan_on_every_backend(fakes, wave_export, monkeypatch, backend):
    choreo, out, _ = wave_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch, backend=backend)
    assert rc == 0
    assert len(manifest["parts"]) == 1
    _check_flight(manifest, events, _run_fly.drones, choreo, tol=_stated_tolerance(manifest, backend),  # type: ignore[attr-defined]
                  backend=backend)


def test_a_drone_standing_off_its_pad_flies_the_plan_not_an_offset_copy(fakes, wave_export, monkeypatch):
    """Issue: a relative start flies the whole show shifted by the drone's placement error."""
    choreo, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    positions = {n: r["initial_position"] for n, r in cfg["robots"].items()}
    positions["cf07"] = [positions["cf07"][0] + 0.05, positions["cf07"][1], positions["cf07"][2]]
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch, positions=positions, backend="cpp")
    assert rc == 0
    _check_flight(manifest, events, _run_fly.drones, choreo, tol=_stated_tolerance(manifest, "cpp"))  # type: ignore[attr-defined]


def test_the_firmware_model_shifts_a_relative_start(fakes, wave_export):
    """The reader itself: a relative start from an idle drone 5 cm off flies 5 cm off; a relative
    start 10 ms before the end of a moving trajectory keeps the offset it had then."""
    _choreo, out, _ = wave_export
    csv = CsvTrajectory(out / "cf07.csv")
    start = csv.coeffs[0, :3, 0]
    drone = FirmwareDrone("cf07", start + np.array([0.05, 0.0, 0.0]))
    drone.upload(1, 0, csv)
    drone.start(1, True, 0.0)
    np.testing.assert_allclose(drone.setpoint(10.0) - csv.eval(np.array([10.0]))[0], [0.05, 0.0, 0.0], atol=1e-12)
    drone.start(1, False, 20.0)
    np.testing.assert_allclose(drone.setpoint(30.0), csv.eval(np.array([10.0]))[0], atol=1e-12)
    early = csv.eval(np.array([10.0 - 0.01]))[0] - csv.eval(np.array([0.0]))[0]
    drone.start(1, True, 30.0 - 0.01)  # restart 10 ms before local t = 10 s of the running trajectory
    np.testing.assert_allclose(drone.setpoint(35.0) - csv.eval(np.array([5.01]))[0], early, atol=1e-12)


@pytest.mark.parametrize("backend", ["cpp", "sim"])
def test_fly_script_flies_a_split_show(fakes, long_export, monkeypatch, backend):
    choreo, out, _ = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch, backend=backend)
    assert rc == 0
    # (an upload over the part in flight would change what the firmware model flies: caught here)
    _check_flight(manifest, events, _run_fly.drones, choreo, tol=_stated_tolerance(manifest, backend),  # type: ignore[attr-defined]
                  backend=backend)


def test_cflib_refuses_a_split_show_and_flies_one_upload_at_offset_0(fakes, long_export, wave_export,
                                                                       monkeypatch, capsys):
    _, out, _ = long_export
    rc, events = _run_fly(out, monkeypatch, backend="cflib")
    assert rc == 1 and events == []
    assert "fly it with --backend cpp" in capsys.readouterr().err
    choreo, out, _ = wave_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch, backend="cflib")
    assert rc == 0 and all(e[4] == 0 for e in events if e[0] == "upload")
    # cflib's broadcast starts one drone after the other, 2 ms apart: bounded by the stated error per ms
    _check_flight(manifest, events, _run_fly.drones, choreo, tol=_stated_tolerance(manifest, "cflib"),  # type: ignore[attr-defined]
                  backend="cflib")


@pytest.mark.parametrize("backend", ["cpp", "sim"])
@pytest.mark.parametrize("late", [-0.005, 0.005])
def test_starts_5ms_early_or_late_stay_within_the_stated_jump(fakes, long_export, monkeypatch, backend, late):
    """Every broadcast reaches the drones 5 ms early or late: every drone stays within the stated
    error per ms of timing error times 5 ms (plus the fit's 1 mm) of the plan at wall time, with no
    pause and no drift (the land command comes at land_at by the show clock)."""
    choreo, out, _ = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["parts"]) >= 5
    rc, events = _run_fly(out, monkeypatch, backend=backend, latencies=(late,))
    assert rc == 0
    timing_ms = abs(late) * 1e3 + (14 * 0.1 if backend == "cpp" else 0.0)
    tol = _stated_tolerance(manifest, backend, timing_ms)
    scheme = manifest["start_scheme"]
    assert scheme["pauses"] == 0 and scheme["drift_s"] == 0.0
    assert scheme["error_at_timing_error_m"] == pytest.approx(scheme["jump_per_ms_of_timing_error_m"] * 5)
    worst = _check_flight(manifest, events, _run_fly.drones, choreo, tol=tol, backend=backend)  # type: ignore[attr-defined]
    assert worst > 1e-3  # the timing error shows (the check would catch a larger one)


def test_a_stop_at_each_boundary_is_caught(fakes, long_export, monkeypatch):
    """A consumer that holds 0.15 s at every boundary (the previous scheme) is off the plan by far more
    than the stated tolerance: the check does not pass it."""
    choreo, out, _ = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    rc, events = _run_fly(out, monkeypatch, backend="sim", latencies=(0.15,))
    assert rc == 0
    with pytest.raises(AssertionError):
        _check_flight(manifest, events, _run_fly.drones, choreo, tol=_stated_tolerance(manifest, "sim", 5.0),  # type: ignore[attr-defined]
                      backend="sim")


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
    assert not [e for e in events if e[0] in ("start", "upload", "unicast-start")]


def test_fly_script_says_what_to_enable_when_no_pose_arrives(fakes, wave_export, monkeypatch, capsys):
    """Issue: with pose logging off, get_position() is [0, 0, 0] and the check refused every drone."""
    _, out, _ = wave_export
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    positions = {n: r["initial_position"] for n, r in cfg["robots"].items()}
    clock = _Clock()
    events: list[tuple] = []
    crazyswarm, _trajectory, _drones = _fake_crazyswarm(clock, events, positions, backend="cpp")
    swarm = crazyswarm()
    for cf in swarm.allcfs.crazyflies:
        cf.get_pose = dict  # nothing published
    ns = runpy.run_path(str(out / "fly.py"), run_name="fly")
    assert ns["check_positions"](swarm.allcfs, clock, "cpp") == 1
    err = capsys.readouterr().err
    assert "all.firmware_logging.enabled: true" in err and "default_topics.pose" in err and "cf01" in err
    assert ns["check_positions"](swarm.allcfs, clock, "sim") == 0
    assert "sim backend publishes no /cfXX/pose" in capsys.readouterr().err


def test_fly_script_dry_run_prints_the_service_calls(fakes, long_export):
    choreo, out, _ = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    proc = subprocess.run([sys.executable, str(out / "fly.py"), "--dry-run"], capture_output=True, text=True,
                          check=False, env={"PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    calls = [line.split(" s  ", 1)[1] for line in proc.stdout.splitlines()]
    n = len(manifest["drones"])
    names = [d["name"] for d in manifest["drones"]]
    home = manifest["memory"]["home_hold"]
    assert calls[:n] == [f"{nm}/upload_trajectory(trajectory_id={home['trajectory_id']}, piece_offset="
                         f"{home['piece_offset']}, pieces=2)  # {nm}_home.csv" for nm in names]
    unicast = [c for c in calls if "/start_trajectory" in c and not c.startswith("all/")]
    assert unicast == [f"{nm}/start_trajectory(trajectory_id={home['trajectory_id']}, timescale=1.0, "
                       "reversed=False, relative=False, group_mask=0)" for nm in names]
    broadcasts = [c for c in calls if c.startswith("all/start_trajectory")]
    assert broadcasts == [f"all/start_trajectory(trajectory_id={p['trajectory_id']}, timescale=1.0, "
                          "reversed=False, relative=True, group_mask=0)" for p in manifest["parts"]]
    # the drones of this show end at different heights: one land per drone, each above its final height
    heights = manifest["landing"]["heights_m"]
    assert calls[-n:] == [f"{nm}/land(height={round(h, 4)!r}, duration=1.0, group_mask=0)"
                          for nm, h in zip(names, heights, strict=True)]
    final = choreo.evaluate(np.array([choreo.end]))[0, :, 2]
    np.testing.assert_allclose(heights, final + 0.05, atol=1e-9)
    assert calls.index(unicast[-1]) < calls.index(broadcasts[0])


def test_part_boundaries_fall_where_the_swarm_is_slow(fakes, long_export):
    choreo, out, result = long_export
    manifest = json.loads((out / "manifest.json").read_text())
    scheme = manifest["start_scheme"]
    t = np.linspace(choreo.start, choreo.end, 18001)
    fastest = np.linalg.norm(choreo.evaluate(t, derivative=1), axis=-1).max(axis=1)
    for part in manifest["parts"][1:]:
        v = np.linalg.norm(choreo.evaluate(np.array([part["start"]]), derivative=1)[0], axis=-1).max()
        assert part["start_speed_m_s"] == pytest.approx(v, abs=1e-9)
        # no slower instant within 0.25 s of the boundary: it sits at a local minimum of the fastest speed
        near = np.abs(t - part["start"]) <= 0.25
        assert v <= fastest[near].min() + 0.03
    assert scheme["worst_boundary_speed_m_s"] == pytest.approx(
        max(p["start_speed_m_s"] for p in manifest["parts"][1:]))
    assert result.worst_boundary_speed == scheme["worst_boundary_speed_m_s"]
    assert scheme["max_boundary_shift_m"] < 1e-5
    # what a start error costs: each drone's largest change of velocity since its part's start
    for part in manifest["parts"]:
        tt = np.linspace(part["start"], part["end"], 2001)
        v = choreo.evaluate(tt, derivative=1)
        assert part["max_speed_m_s"] == pytest.approx(np.linalg.norm(v, axis=-1).max(), rel=1e-3)
        change = np.linalg.norm(v - v[0], axis=-1).max()
        assert part["velocity_change_m_s"] == pytest.approx(change, rel=1e-3)
        # early: off by the velocity change since the start; late: by the speed (a lag)
        assert part["error_per_ms_of_start_error_m"] == pytest.approx(
            max(part["velocity_change_m_s"], part["max_speed_m_s"]) * 1e-3)
    assert scheme["jump_per_ms_of_timing_error_m"] == pytest.approx(
        max(p["error_per_ms_of_start_error_m"] for p in manifest["parts"]))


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
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)  # the pieces, no leading hold
        # the home hold: two constant pieces of 0.5 s at the first piece's start, nothing else
        home = (out / f"{name}_home.csv").read_text().splitlines()
        assert home[0] == want_lines[0] and len(home) == 3
        hold = np.zeros(33)
        hold[0] = 0.5
        hold[[1, 9, 17]] = want[0, [1, 9, 17]]
        for row in home[1:]:
            np.testing.assert_array_equal([float(v) for v in row.split(",")], hold)
    got_cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    want_cfg = yaml.safe_load((GOLDEN / "crazyflies.yaml").read_text())
    assert got_cfg["fileversion"] == want_cfg["fileversion"]
    assert got_cfg["robots"] == want_cfg["robots"]
    assert result.max_error < 1e-12


def test_a_part_of_one_piece_is_written_as_its_two_halves(fakes, tmp_path):
    """Upstream loadcsv reads a one-row file as a 1-D array and fails: every file has two rows, and
    the halves are the same polynomial."""
    coeffs = np.zeros((1, 4, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[0, 1] = (0.5, 0.2, 0.0)
    coeffs[0, 3] = (0.0, 0.0, 0.1)
    choreo = fakes.PolyChoreo(coeffs, (fakes.Segment("a", "primitive", 0.0, 1.0),), name="one")
    out = tmp_path / "one"
    write_crazyswarm(choreo, out)
    traj = CsvTrajectory(out / "cf01.csv")  # upstream's reader too
    assert len(traj.durations) == 2 and traj.durations.tolist() == [0.5, 0.5]
    t = np.linspace(0.0, 1.0, 101)
    want = choreo.evaluate(t)[:, 0]
    got = np.array([traj.upstream.eval(float(v)).pos for v in t])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    for der in range(4):
        assert traj.joint_jumps(der).max() <= 1e-12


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


def test_the_land_command_takes_over_above_the_floor(fakes, tmp_path, monkeypatch):
    """Item 5: the drones descend z = 1 - t^2 / 4 ... to the floor; the land command must take over
    when the first drone is 5 cm above its final height, not at the floor."""
    coeffs = np.zeros((2, 3, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[1, 0] = (1.0, 0.0, 1.2)
    coeffs[:, 2, 2] = -0.25  # z = z0 - t^2 / 4 on [0, 2]: lands at z0 - 1
    choreo = fakes.PolyChoreo(coeffs, (fakes.Segment("down", "landing", 0.0, 2.0),), name="descent")
    write_crazyswarm(choreo, tmp_path / "out")
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    landing = manifest["landing"]
    np.testing.assert_allclose(landing["heights_m"], [0.05, 0.25], atol=1e-9)
    # z0 - t^2 / 4 = z0 - 1 + 0.05  <=>  t = sqrt(3.8)
    assert landing["land_at"] == pytest.approx(np.sqrt(3.8), abs=1.5e-3)
    rc, events = _run_fly(tmp_path / "out", monkeypatch, backend="sim")
    assert rc == 0
    lands = [e for e in events if e[0] == "land"]
    assert sorted((e[4], e[2]) for e in lands) == [("cf01", 0.05), ("cf02", 0.25)]
