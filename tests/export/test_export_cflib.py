"""cflib export: fly_cflib.py run against cflib's own classes (the trajectory memory element that
serializes the compressed format, the high-level commander that packs the commands) with the radio
link replaced, and the bytes it writes decoded and flown by a model of the firmware's
``pptraj_compressed.c`` (float32, as the Crazyflie evaluates them)."""

from __future__ import annotations

import json
import re
import runpy
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cflib.crazyflie.high_level_commander import HighLevelCommander
from cflib.crazyflie.mem import MemoryElement
from cflib.crazyflie.mem.trajectory_memory import TrajectoryMemory

from swarmchoreo.core.errors import ExportError
from swarmchoreo.export import write_cflib

F = np.float32
_FACS = [F(v) for v in (1, 1, 2, 6, 24, 120, 720, 5040)]
_POINTS = (0, 1, 3, 7)


def _polybezier(points: list[np.float32], duration: np.float32) -> list[np.float32]:
    """``pptraj.c: polybezier``: Bezier control points to ascending polynomial coefficients in local
    time (float32), then ``polystretchtime``."""
    p = [F(0)] * 8
    dim = len(points)
    if dim == 1:
        p[0] = points[0]
        return p
    if dim == 2:
        p[0], p[1] = points[0], F((points[1] - points[0]) / duration)
        return p
    n = min(dim, 8) - 1
    for j in range(n + 1):
        coeff, sign = F(0), F(-1 if j % 2 else 1)
        for i in range(j + 1):
            coeff = F(coeff + sign * points[i] / _FACS[i] / _FACS[j - i])
            sign = F(-sign)
        p[j] = F(coeff * _FACS[n] / _FACS[n - j])
    recip = F(F(1) / duration)
    scale = recip
    for i in range(1, 8):
        p[i] = F(p[i] * scale)
        scale = F(scale * recip)
    return p


class CompressedTrajectory:
    """``pptraj_compressed.c``: the trajectory at a byte offset of the memory, read as the firmware
    reads it (start point int16 mm, segments of a type byte, uint16 ms and int16 mm points, ending at
    the first 0 ms segment; each axis' first control point is the previous segment's end)."""

    def __init__(self, memory: bytes, offset: int) -> None:
        x, y, z, _yaw = struct.unpack_from("<hhhh", memory, offset)
        ptr = offset + 8
        end = [F(F(v) / F(1000)) for v in (x, y, z)]
        self.start = list(end)
        self.pieces: list[tuple[np.float32, list[list[np.float32]]]] = []
        self.mm: list[tuple[int, list[list[int]]]] = []
        while True:
            header, ms = struct.unpack_from("<BH", memory, ptr)
            ptr += 3
            if ms == 0:
                break
            duration = F(F(ms) / F(1000.0))
            coeffs, raw = [], []
            for axis in range(4):
                k = _POINTS[(header >> (2 * axis)) & 3]
                pts = list(struct.unpack_from(f"<{k}h", memory, ptr))
                ptr += 2 * k
                if axis < 3:
                    raw.append(pts)
                    coeffs.append(_polybezier([end[axis], *[F(F(v) / F(1000)) for v in pts]], duration))
            self.mm.append((ms, raw))
            self.pieces.append((duration, coeffs))
            end = [self._horner(c, duration) for c in coeffs]
        self.end_position = end
        self.bytes = ptr - offset

    @staticmethod
    def _horner(p: list[np.float32], t: np.float32) -> np.float32:
        x = F(0)
        for c in reversed(p):
            x = F(x * t + c)
        return x

    def position(self, t: float) -> np.ndarray:
        """The setpoint at ``t`` s after the start (the last point held after the end)."""
        begin = F(0)
        tt = F(t)
        for duration, coeffs in self.pieces:
            if tt < F(begin + duration):
                return np.array([self._horner(c, F(tt - begin)) for c in coeffs], dtype=float)
            begin = F(begin + duration)
        return np.array(self.end_position, dtype=float)


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def time(self) -> float:
        return self.now

    def sleep_until(self, t: float) -> None:
        self.now = max(self.now, t)


class MemHandler:
    """The link under cflib's TrajectoryMemory: 4096 bytes of trajectory memory, written as the
    firmware's ``crtp_mem.c`` does (a write past the end fails)."""

    def __init__(self) -> None:
        self.memory = bytearray(4096)

    def write(self, mem, addr, data, flush_queue=False):  # cflib's mem_handler.write
        if addr + len(data) > len(self.memory):
            mem.write_failed(mem, addr)
        else:
            self.memory[addr:addr + len(data)] = data
            mem.write_done(mem, addr)


class Drone:
    """One Crazyflie: cflib's own TrajectoryMemory and HighLevelCommander on a replaced link; the
    commander's packets are decoded into the firmware planner's state (define, start, land)."""

    def __init__(self, name: str, position, clock: Clock, latency: float = 0.0) -> None:
        self.name, self.clock, self.latency = name, clock, latency
        self.handler = MemHandler()
        self.element = TrajectoryMemory(id=1, type=MemoryElement.TYPE_TRAJ, size=4096, mem_handler=self.handler)
        self.cf = self
        self.mem = self
        self.platform = self
        self.high_level_commander = HighLevelCommander(self)
        self.position = list(position)
        self.defs: dict[int, int] = {}
        self.flights: list[tuple[float, CompressedTrajectory]] = []  # (start time, trajectory)
        self.landed: tuple[float, float] | None = None
        self.stopped = False
        self.armed = False

    # what cflib's classes call on the Crazyflie
    def get_mems(self, kind):
        assert kind == MemoryElement.TYPE_TRAJ
        return [self.element]

    def get_protocol_version(self) -> int:
        return 12

    def send_packet(self, pk) -> None:
        data, at = bytes(pk.data), self.clock.now + self.latency
        if data[0] == HighLevelCommander.COMMAND_DEFINE_TRAJECTORY:
            _, tid, location, kind, offset, _n = struct.unpack("<BBBBIB", data)
            assert location == HighLevelCommander.TRAJECTORY_LOCATION_MEM
            assert kind == HighLevelCommander.TRAJECTORY_TYPE_POLY4D_COMPRESSED
            self.defs[tid] = offset
        elif data[0] == HighLevelCommander.COMMAND_START_TRAJECTORY_2:
            _, mask, relative, relative_yaw, reversed_, tid, scale = struct.unpack("<BBBBBBf", data)
            assert (mask, relative, relative_yaw, reversed_, scale) == (0, 0, 0, 0, 1.0)
            self.flights.append((at, CompressedTrajectory(bytes(self.handler.memory), self.defs[tid])))
        elif data[0] == HighLevelCommander.COMMAND_LAND_2:
            _, _mask, height, _yaw, _current, _duration = struct.unpack("<BBff?f", data)
            self.landed = (at, float(height))
        elif data[0] == HighLevelCommander.COMMAND_STOP:
            self.stopped = True
        else:  # pragma: no cover
            raise AssertionError(f"unexpected packet {data!r}")

    # what the script asks of a link
    def arm(self) -> None:
        self.armed = True

    def get_position(self):
        return self.position

    def commanded(self, t: float) -> np.ndarray:
        """The firmware's setpoint at clock time ``t`` (absolute starts: no shift)."""
        current = [f for f in self.flights if f[0] <= t]
        if not current:  # the commander is idle: its setpoint is the state estimate
            return np.asarray(self.position, dtype=float)
        begin, traj = current[-1]
        return traj.position(t - begin)


def fly(out: Path, clock: Clock, *, latencies=None, argv=()) -> tuple[int, dict[str, Drone], dict]:
    ns = runpy.run_path(str(out / "fly_cflib.py"), run_name="fly_cflib")
    show = json.loads((out / "show.json").read_text())
    drones = {d["name"]: Drone(d["name"], d["start_position"], clock, (latencies or {}).get(d["name"], 0.0))
              for d in show["drones"]}
    opts = ns["parse_args"](list(argv))
    rc = ns["fly"](ns["Cflib"](), list(drones.values()), clock, opts)
    return rc, drones, show


def worst_error(choreo, drones: dict[str, Drone], t0: float, step: float = 0.01) -> float:
    """Largest distance between the firmware's setpoint at clock time and the command at show time
    (clock time - t0), over the show up to the land command."""
    worst = 0.0
    for d, (name, drone) in enumerate(drones.items()):
        land_at = drone.landed[0] if drone.landed else t0 + (choreo.end - choreo.start)
        t = np.arange(t0, land_at, step)
        got = np.array([drone.commanded(v) for v in t])
        want = choreo.sample(np.clip(choreo.start + t - t0, choreo.start, choreo.end), np.full(t.size, d))
        worst = max(worst, float(np.linalg.norm(got - want, axis=1).max()))
        assert name == f"cf{d + 1:02d}"
    return worst


@pytest.fixture(scope="module")
def wave(fakes, tmp_path_factory):
    choreo = fakes.wave_show(5, 60.0)
    out = tmp_path_factory.mktemp("cflib") / "wave"
    return choreo, out, write_cflib(choreo, out)


@pytest.fixture(scope="module")
def long(fakes, tmp_path_factory):
    choreo = fakes.rotation_show(4, 180.0, rate=3.0)
    out = tmp_path_factory.mktemp("cflib") / "long"
    return choreo, out, write_cflib(choreo, out)


def test_one_upload_per_drone_decodes_to_the_command_within_1mm(wave):
    choreo, out, result = wave
    manifest = json.loads((out / "manifest.json").read_text())
    assert not result.parts[1:] and manifest["split"] is False and manifest["max_bytes_per_upload"] <= 4096
    clock = Clock()
    rc, drones, show = fly(out, clock)
    assert rc == 0
    for name, drone in drones.items():
        assert drone.armed and drone.stopped and len(drone.flights) == 1
        traj = drone.flights[0][1]
        entry = next(d for d in manifest["drones"] if d["name"] == name)
        assert traj.bytes == entry["bytes_per_part"][0] <= 4096  # what cflib wrote is what the manifest says
        # cflib's int() encoding gives back the export's millimetres and milliseconds
        seg = next(d for d in show["drones"] if d["name"] == name)["parts"][0]["segments"]
        assert [ms for ms, _ in traj.mm] == [round(s[0] * 1000) for s in seg]
        assert [axes for _, axes in traj.mm] == [[[round(v * 1000) for v in s[i]] for i in (1, 2, 3)] for s in seg]
    t0 = min(d.flights[0][0] for d in drones.values())
    assert worst_error(choreo, drones, t0) <= 1e-3 + 1e-5  # the fit's 1 mm, and float32
    assert max(d.max_error for d in result.drones) <= 1e-3
    # land on time by the show clock, to 5 cm above the final height
    final = choreo.evaluate(np.array([choreo.end]))[0, :, 2]
    for d, drone in enumerate(drones.values()):
        assert drone.landed is not None
        assert drone.landed[0] == pytest.approx(t0 + manifest["landing"]["land_at"] - choreo.start, abs=1e-9)
        assert drone.landed[1] == pytest.approx(final[d] + 0.05, abs=1e-4)


def test_axes_that_hold_or_move_on_a_line_are_stored_small(fakes, tmp_path):
    """A drone on a straight line at constant speed: one point per moving axis and segment, none on
    the still ones (the same curve in fewer bytes)."""
    coeffs = np.zeros((1, 2, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[0, 1] = (0.5, 0.0, 0.0)
    choreo = fakes.PolyChoreo(coeffs, (fakes.Segment("a", "primitive", 0.0, 4.0),), name="line")
    write_cflib(choreo, tmp_path / "line")
    clock = Clock()
    rc, drones, _ = fly(tmp_path / "line", clock)
    assert rc == 0
    traj = drones["cf01"].flights[0][1]
    assert all(len(axes[0]) == 1 and axes[1:] == [[], []] for _, axes in traj.mm)
    assert traj.bytes == 8 + 3 + len(traj.mm) * (3 + 2)
    t = np.linspace(0.0, 4.0, 41)
    got = np.array([traj.position(v) for v in t])
    np.testing.assert_allclose(got, choreo.evaluate(t)[:, 0], atol=1e-6)


def test_a_long_show_hands_over_in_flight_on_the_show_clock(long):
    choreo, out, _ = long
    manifest = json.loads((out / "manifest.json").read_text())
    parts = manifest["parts"]
    assert len(parts) >= 3 and manifest["split"] is True
    assert all(b <= 2048 for d in manifest["drones"] for b in d["bytes_per_part"])
    assert [p["offset"] for p in parts[:3]] == [0, 2048, 0] and [p["trajectory_id"] for p in parts[:3]] == [1, 2, 1]
    clock = Clock()
    rc, drones, _ = fly(out, clock)
    assert rc == 0
    t0 = min(d.flights[0][0] for d in drones.values())
    for drone in drones.values():
        # every part started at its show time (no drift), at the previous part's last point (no jump)
        assert [f[0] - t0 for f in drone.flights] == pytest.approx([p["start"] - choreo.start for p in parts], abs=1e-9)
        for (_, a), (_, b) in zip(drone.flights, drone.flights[1:], strict=False):
            np.testing.assert_allclose(a.end_position, b.start, atol=1e-6)
    assert worst_error(choreo, drones, t0) <= 1e-3 + 1e-5


@pytest.mark.parametrize("late", [-0.005, 0.005])
def test_starts_5ms_off_stay_within_the_stated_error(long, late):
    choreo, out, _ = long
    manifest = json.loads((out / "manifest.json").read_text())
    clock = Clock()
    names = [d["name"] for d in manifest["drones"]]
    rc, drones, _ = fly(out, clock, latencies={names[0]: late})
    assert rc == 0
    t0 = min(d.flights[0][0] for d in drones.values())
    stated = manifest["start_scheme"]["error_per_ms_of_start_error_m"] * abs(late) * 1e3
    worst = worst_error(choreo, drones, t0 if late > 0 else t0 - late)
    assert 1e-3 < worst <= 1e-3 + stated + 1e-5


def test_dry_run_lists_every_call(wave, tmp_path):
    _, out, _ = wave
    manifest = json.loads((out / "manifest.json").read_text())
    proc = subprocess.run([sys.executable, str(out / "fly_cflib.py"), "--dry-run"], capture_output=True, text=True,
                          check=False, env={"PATH": "/usr/bin:/bin"}, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    calls = [line.split(" s  ", 1)[1] for line in proc.stdout.splitlines()]
    names = [d["name"] for d in manifest["drones"]]
    for name, entry in zip(names, manifest["drones"], strict=True):
        mine = [c.split(": ", 1)[1] for c in calls if c.startswith(name + ":")]
        assert mine == [
            "supervisor.send_arming_request(True)",
            f"write trajectory memory at byte 0: {entry['bytes_per_part'][0]} bytes ({entry['segments']} segments "
            "and a 0 ms end)",
            f"define_trajectory(trajectory_id=1, offset=0, n_pieces={min(entry['segments'], 255)}, type=1)",
            "start_trajectory(trajectory_id=1, time_scale=1.0, relative_position=False)",
            f"land(absolute_height_m={entry_height(out, name)}, duration_s=1.0)",
            "stop()",
        ]
    assert "show time 0 at" in proc.stderr


def entry_height(out: Path, name: str) -> float:
    show = json.loads((out / "show.json").read_text())
    return next(d["land_height"] for d in show["drones"] if d["name"] == name)


def test_an_unverified_export_refuses_to_fly_and_start_at_is_checked(fakes, tmp_path):
    out = tmp_path / "u"
    write_cflib(fakes.wave_show(2, 6.0), out, unverified=True)
    assert (out / "UNVERIFIED").exists() and json.loads((out / "manifest.json").read_text())["unverified"] is True
    proc = subprocess.run([sys.executable, str(out / "fly_cflib.py")], capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and "REFUSING TO FLY" in proc.stderr
    bad = subprocess.run([sys.executable, str(out / "fly_cflib.py"), "--dry-run", "--start-at", "25:00:00"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode != 0 and "--start-at must be HH:MM:SS" in bad.stderr


def test_bad_arguments(fakes, tmp_path):
    choreo = fakes.wave_show(2, 6.0)
    with pytest.raises(ExportError, match=r"max_error must exceed 0\.866 mm"):
        write_cflib(choreo, tmp_path / "a", max_error=5e-4)
    with pytest.raises(ExportError, match="need 4 uris"):
        write_cflib(choreo, tmp_path / "b", uris=["radio://0/80/2M"])
    coeffs = np.zeros((1, 1, 3))
    coeffs[0, 0] = (40.0, 0.0, 1.0)  # 40 m from the origin: beyond int16 millimetres
    far = fakes.PolyChoreo(coeffs, (fakes.Segment("a", "primitive", 0.0, 2.0),), name="far")
    with pytest.raises(ExportError, match=r"beyond 32\.767 m"):
        write_cflib(far, tmp_path / "c")
    assert not (tmp_path / "c").exists()


def test_both_scripts_say_when_the_song_starts(fakes, tmp_path):
    from swarmchoreo.export import write_crazyswarm

    def seconds(line: str) -> float:
        clock = re.search(r"(\d\d):(\d\d):(\d\d\.\d\d\d)", line.split(" at ")[-1])
        assert clock is not None, line
        return int(clock[1]) * 3600 + int(clock[2]) * 60 + float(clock[3])

    choreo = fakes.wave_show(2, 6.0)
    write_cflib(choreo, tmp_path / "cl", music_offset=2.5)
    write_crazyswarm(choreo, tmp_path / "cs", music_offset=2.5)
    for script in (tmp_path / "cl" / "fly_cflib.py", tmp_path / "cs" / "fly.py"):
        proc = subprocess.run([sys.executable, str(script), "--dry-run"], capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
        lines = proc.stderr.splitlines()
        zero = next(line for line in lines if line.startswith("show time 0 at"))
        song = next(line for line in lines if line.startswith("the song starts at show time 2.500 s"))
        assert (seconds(song) - seconds(zero)) % 86400 == pytest.approx(2.5, abs=1e-3)
