"""Setpoint stream export: CSV and NPZ read back independently and compared with the choreography."""

from __future__ import annotations

import csv
import json
import runpy
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.export import write_setpoints

GOLDEN = Path(__file__).parents[1] / "data" / "golden" / "setpoints_line"
HEADER = ["t", "drone", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "wx", "wy", "wz",
          "x_desired", "y_desired", "z_desired"]


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,), drone index (T*N,), values (T, N, 16)) from the long-format CSV."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        assert next(reader) == HEADER
        rows = np.array([[float(v) for v in row] for row in reader])
    drones = rows[:, 1].astype(int)
    n = drones.max() + 1
    assert np.array_equal(drones, np.tile(np.arange(n), len(rows) // n))
    t = rows[::n, 0]
    assert np.all(rows[:, 0].reshape(-1, n) == t[:, None])
    return t, drones, rows[:, 2:].reshape(len(t), n, 16)


def line_choreo(fakes):
    coeffs = np.zeros((2, 2, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[0, 1] = (0.5, 0.0, 0.0)
    coeffs[1, 0] = (1.0, 0.0, 1.0)
    coeffs[1, 1] = (0.0, -0.25, 0.1)
    return fakes.PolyChoreo(coeffs, (fakes.Segment("a", "primitive", 0.0, 2.0),), name="line")


def test_roundtrip_csv_and_npz(fakes, tmp_path):
    choreo = fakes.wave_show(3, 12.0)
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=50.0)
    assert result.n_samples == 601 and result.n_drones == 9
    t, _, vals = read_csv(tmp_path / "sp" / "setpoints.csv")
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-6)
    assert t[0] == choreo.start and t[-1] == pytest.approx(choreo.end)
    for k, sl in enumerate((slice(0, 3), slice(3, 6), slice(6, 9))):
        np.testing.assert_allclose(vals[:, :, sl], choreo.evaluate(t, derivative=k), atol=6e-7)
    with np.load(tmp_path / "sp" / "setpoints.npz") as npz:
        assert npz["t"].shape == (601,)
        for key, k in (("position", 0), ("velocity", 1), ("acceleration", 2)):
            assert npz[key].shape == (601, 9, 3)
            np.testing.assert_allclose(npz[key], choreo.evaluate(npz["t"], derivative=k), rtol=0, atol=1e-12)
        np.testing.assert_allclose(npz["t"], t, atol=1e-6)
        assert list(npz["names"]) == [f"cf{i:02d}" for i in range(1, 10)]
        assert float(npz["rate_hz"]) == 50.0
        assert bool(npz["unverified"]) is False
        meta = json.loads(str(npz["metadata"]))
        assert meta["n_samples"] == 601
    manifest = json.loads((tmp_path / "sp" / "manifest.json").read_text())
    assert manifest["rate_hz"] == 50.0 and manifest["unverified"] is False


def test_golden_line_case(fakes, tmp_path):
    write_setpoints(line_choreo(fakes), tmp_path / "sp", rate_hz=2.0, formats=["csv"])
    got = (tmp_path / "sp" / "setpoints.csv").read_text().splitlines()
    want = (GOLDEN / "setpoints.csv").read_text().splitlines()
    assert len(got) == len(want)
    # the golden columns (t .. az) unchanged, text for text; a straight line has no body rates
    for g, w in zip(got, want, strict=True):
        fields = g.split(",")
        assert fields[:11] == w.split(",")
    for g in got[1:]:
        fields = g.split(",")
        assert fields[11:15] == ["0.000000"] * 4 and fields[15:18] == fields[2:5]
    assert not (tmp_path / "sp" / "setpoints.npz").exists()
    assert not (tmp_path / "sp" / "stream.py").exists()  # the script reads the NPZ


def test_grid_stops_at_last_tick_before_end(fakes, tmp_path):
    choreo = fakes.PolyChoreo(np.zeros((1, 1, 3)), (fakes.Segment("a", "primitive", 0.0, 1.05),))
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=10.0, formats=["npz"])
    with np.load(tmp_path / "sp" / "setpoints.npz") as npz:
        np.testing.assert_allclose(npz["t"], np.arange(11) / 10.0)
    assert result.n_samples == 11


def test_unverified_marked(fakes, tmp_path):
    result = write_setpoints(line_choreo(fakes), tmp_path / "sp", rate_hz=10.0, unverified=True)
    assert result.unverified
    assert (tmp_path / "sp" / "UNVERIFIED").exists()
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["unverified"] is True
    with np.load(tmp_path / "sp" / "setpoints.npz") as npz:
        assert bool(npz["unverified"]) is True


def test_bad_arguments_and_overwrite(fakes, tmp_path):
    with pytest.raises(ExportError, match="rate_hz"):
        write_setpoints(line_choreo(fakes), tmp_path / "a", rate_hz=0.0)
    with pytest.raises(ExportError, match="formats"):
        write_setpoints(line_choreo(fakes), tmp_path / "b", formats=["json"])
    write_setpoints(line_choreo(fakes), tmp_path / "c", rate_hz=4.0)
    with pytest.raises(OutputExistsError):
        write_setpoints(line_choreo(fakes), tmp_path / "c", rate_hz=4.0)
    write_setpoints(line_choreo(fakes), tmp_path / "c", rate_hz=2.0, overwrite=True)
    t, _, _ = read_csv(tmp_path / "c" / "setpoints.csv")
    assert len(t) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]


def _rotation(choreo, t: np.ndarray) -> np.ndarray:
    """Body frames (T, N, 3, 3) (columns x_b, y_b, z_b) of drones following the command at yaw 0."""
    thrust = choreo.evaluate(t, derivative=2) + np.array([0.0, 0.0, 9.81])
    z_b = thrust / np.linalg.norm(thrust, axis=-1, keepdims=True)
    y_b = np.cross(z_b, np.array([1.0, 0.0, 0.0]))
    y_b /= np.linalg.norm(y_b, axis=-1, keepdims=True)
    return np.stack([np.cross(y_b, z_b), y_b, z_b], axis=-1)


def test_body_rates_match_the_rotation_of_the_thrust_direction(fakes, tmp_path):
    """omega (x, y) equals vee(R^T dR/dt) of the body frame the thrust direction defines, by central
    differences: an independent check of the flatness map."""
    choreo = fakes.rotation_show(4, 12.0, rate=2.0)
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=20.0, formats=["npz"])
    with np.load(result.npz) as npz:
        t, omega, yaw = npz["t"], npz["omega"], npz["yaw"]
    assert np.all(yaw == 0.0)
    inner = slice(1, -1)
    h = 1e-5
    r = _rotation(choreo, t[inner])
    dr = (_rotation(choreo, t[inner] + h) - _rotation(choreo, t[inner] - h)) / (2 * h)
    skew = np.einsum("tnji,tnjk->tnik", r, dr)  # R^T dR/dt
    want = np.stack([skew[..., 2, 1], skew[..., 0, 2]], axis=-1)
    np.testing.assert_allclose(omega[inner][..., :2], want, atol=1e-5)
    assert np.abs(omega).max() > 0.1  # the spin really turns the tilted drones
    assert result.max_omega == pytest.approx(np.linalg.norm(omega, axis=-1).max())


class _Commanded:
    """A commanded show: the command (a fake choreography) and its desired motion as ``choreography``."""

    def __init__(self, command, desired, setpoints):
        self._command = command
        self.choreography = desired
        self.setpoints = setpoints
        self.n_drones, self.start, self.end = command.n_drones, command.start, command.end
        self.segments, self.name = command.segments, command.name

    def evaluate(self, t, derivative=0):
        return self._command.evaluate(t, derivative)

    def sample(self, t, drones, derivative=0):
        return self._command.sample(t, drones, derivative)


def test_desired_motion_and_setpoint_paths_beside_the_command(fakes, tmp_path):
    desired = fakes.rotation_show(4, 8.0, rate=1.0)
    command = fakes.rotation_show(4, 8.0, rate=1.1)  # "compensated": it leads
    write_setpoints(_Commanded(command, desired, "full"), tmp_path / "a", rate_hz=10.0)
    with np.load(tmp_path / "a" / "setpoints.npz") as npz:
        np.testing.assert_allclose(npz["position"], command.evaluate(npz["t"]), atol=1e-12)
        np.testing.assert_allclose(npz["desired_position"], desired.evaluate(npz["t"]), atol=1e-12)
        assert np.abs(npz["desired_position"] - npz["position"]).max() > 0.01
    t, _, vals = read_csv(tmp_path / "a" / "setpoints.csv")
    np.testing.assert_allclose(vals[:, :, 13:16], desired.evaluate(t), atol=6e-7)
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["compensated_for_setpoints"] == "full" and manifest["consumer_setpoints"] == "full"
    # sync none: the command is the desired motion; no setpoints attribute reads as "position"
    write_setpoints(desired, tmp_path / "b", rate_hz=10.0, formats=["npz"])
    with np.load(tmp_path / "b" / "setpoints.npz") as npz:
        np.testing.assert_array_equal(npz["desired_position"], npz["position"])
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["compensated_for_setpoints"] == "position"


def _packet(v):
    """crazyflie_cpp ``crtpFullStateSetpointRequest``: ``int16 = float(1000) * float(value)``, truncated."""
    return np.trunc(np.float32(1000.0) * np.asarray(v, dtype=np.float32)) / 1000.0


def _run_stream(script: Path, monkeypatch, standing: dict, calls: list, argv=()):
    """Run stream.py against a fake crazyflie_py whose drones stand at ``standing`` (name -> xyz,
    published as /cfXX/pose as on the cpp backend with pose logging), recording every call."""

    class Clock:
        now = 0.0

        def time(self):
            return self.now

        def sleep(self, d):
            self.now += d

        def sleepForRate(self, rate):
            assert rate == 50.0
            self.now += 1.0 / rate

    clock = Clock()

    class Cf:
        def __init__(self, name):
            self.name = name

        def get_pose(self):
            return {"position": standing[self.name]}

        def get_position(self):
            return list(standing[self.name])

        def cmdFullState(self, pos, vel, acc, yaw, omega):
            calls.append(("full", clock.now, self.name, np.array(pos), np.array(vel), np.array(acc), yaw,
                          np.array(omega)))

        def notifySetpointsStop(self, remainValidMillisecs=100, groupMask=0):
            calls.append(("stop", clock.now, self.name, remainValidMillisecs))

        def land(self, targetHeight, duration, groupMask=0):
            calls.append(("land", clock.now, self.name, targetHeight))

    class Server:
        def __init__(self):
            self.crazyfliesByName = {n: Cf(n) for n in standing}

        def land(self, targetHeight, duration, groupMask=0):
            calls.append(("land", clock.now, "all", targetHeight))

    class Crazyswarm:
        def __init__(self):
            self.timeHelper, self.allcfs = clock, Server()

    pkg = types.ModuleType("crazyflie_py")
    pkg.Crazyswarm = Crazyswarm
    monkeypatch.setitem(sys.modules, "crazyflie_py", pkg)
    monkeypatch.setattr(sys, "argv", ["stream.py", *argv])
    ns = runpy.run_path(str(script), run_name="stream")
    return ns["main"](), ns


def test_stream_script_sends_full_state_then_stops_and_lands(fakes, tmp_path, monkeypatch):
    choreo = fakes.rotation_show(4, 6.0, rate=2.0)
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=50.0)
    manifest = json.loads((tmp_path / "sp" / "manifest.json").read_text())
    first = choreo.evaluate(np.array([choreo.start]))[0]
    standing = {f"cf{i + 1:02d}": list(first[i]) for i in range(4)}
    calls: list[tuple] = []
    rc, ns = _run_stream(result.script, monkeypatch, standing, calls)
    assert rc == 0
    with np.load(result.npz) as npz:
        t, pos, omega = npz["t"], npz["position"], npz["omega"]
    full = [c for c in calls if c[0] == "full"]
    ticks = int(np.searchsorted(t, manifest["landing"]["land_at"] + 1e-9))
    assert len(full) == ticks * 4
    got = np.array([c[3] for c in full]).reshape(ticks, 4, 3)
    err = np.linalg.norm(_packet(got) - pos[:ticks], axis=-1)
    assert err.max() <= 0.5e-3 * np.sqrt(3) + 1e-9
    assert manifest["max_error_after_rounding_m"] == pytest.approx(
        np.linalg.norm(_packet(ns["packet_values"](pos)) - pos, axis=-1).max())
    np.testing.assert_allclose(_packet(np.array([c[7] for c in full]).reshape(ticks, 4, 3)), omega[:ticks],
                               atol=0.5e-3 + 1e-9)
    # 1000 * raw values truncated would lose up to a whole millimetre per axis
    assert np.abs(_packet(pos) - pos).max() > 0.5e-3
    # ticks at the stated rate, then every drone is told the stream stops, then the land
    assert np.allclose(np.diff([c[1] for c in full[::4]]), 0.02)
    rest = calls[len(full):]
    assert [c[0] for c in rest[:4]] == ["stop"] * 4 and {c[2] for c in rest[:4]} == {"cf01", "cf02", "cf03", "cf04"}
    assert rest[4][0] == "land" and rest[4][3] == pytest.approx(pos[-1, 0, 2] + 0.05, abs=1e-4)


def test_stream_script_refuses_a_misplaced_drone(fakes, tmp_path, monkeypatch, capsys):
    choreo = fakes.rotation_show(4, 6.0, rate=2.0)
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=50.0)
    first = choreo.evaluate(np.array([choreo.start]))[0]
    standing = {f"cf{i + 1:02d}": list(first[i]) for i in range(4)}
    standing["cf03"] = [v + 0.3 for v in standing["cf03"]]
    calls: list[tuple] = []
    rc, _ = _run_stream(result.script, monkeypatch, standing, calls)
    assert rc == 1 and calls == []
    assert "cf03 stands 0.52 m from its start position" in capsys.readouterr().err
    rc, _ = _run_stream(result.script, monkeypatch, standing, calls, argv=["--skip-position-check"])
    assert rc == 0 and calls


def test_stream_dry_run(fakes, tmp_path):
    result = write_setpoints(fakes.wave_show(2, 6.0), tmp_path / "sp", rate_hz=50.0)
    proc = subprocess.run([sys.executable, str(result.script), "--dry-run"], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    lines = [line.split(" s  ", 1)[1] for line in proc.stdout.splitlines()]
    assert [line.split("/")[0] for line in lines[:4]] == ["cf01", "cf02", "cf03", "cf04"]
    assert all("/cmd_full_state(pos=" in line and "at 50.0 Hz" in line for line in lines[:4])
    assert all("/notify_setpoints_stop(remain_valid_millisecs=100" in line for line in lines[4:8])
    assert lines[8].startswith("all/land(height=")


def test_every_format_names_the_setpoint_path_its_consumer_flies():
    from swarmchoreo.export import CONSUMER_SETPOINTS, consumer_setpoints

    assert dict(CONSUMER_SETPOINTS) == {"crazyswarm": "full", "setpoints": "full", "skyc": "full", "cflib": "full"}
    assert consumer_setpoints("skyc") == "full"
    with pytest.raises(ValueError, match="unknown export format 'csv'"):
        consumer_setpoints("csv")


def test_stream_sends_the_sim_backend_unrounded_values(fakes, tmp_path, monkeypatch):
    choreo = fakes.rotation_show(4, 3.0, rate=2.0)
    result = write_setpoints(choreo, tmp_path / "sp", rate_hz=50.0)
    first = choreo.evaluate(np.array([choreo.start]))[0]
    calls: list[tuple] = []
    rc, _ = _run_stream(result.script, monkeypatch, {f"cf{i + 1:02d}": list(first[i]) for i in range(4)}, calls,
                        argv=["--backend", "sim"])
    assert rc == 0
    with np.load(result.npz) as npz:
        pos = npz["position"]
    full = [c for c in calls if c[0] == "full"]
    got = np.array([c[3] for c in full]).reshape(-1, 4, 3)
    np.testing.assert_array_equal(got, pos[: got.shape[0]])
