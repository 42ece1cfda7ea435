"""Skybrush .skyc export: ZIP + show.json read back independently, Bezier curves evaluated with de
Casteljau's algorithm and compared with the choreography."""

from __future__ import annotations

import base64
import itertools
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.export import write_skyc

GOLDEN = Path(__file__).parents[1] / "data" / "golden" / "skyc_line"


def read_show(path: Path) -> dict:
    with zipfile.ZipFile(path) as zf:
        assert "show.json" in zf.namelist()
        return json.loads(zf.read("show.json"))


class BezierTrajectory:
    """A Skybrush trajectory: keyframes [t, point, control points]; segment = Bezier [prev, *cps, point]."""

    def __init__(self, spec: dict) -> None:
        assert spec["version"] == 1
        pts = spec["points"]
        assert pts[0][2] == []
        self.takeoff = float(spec.get("takeoffTime", 0.0))
        self.times = np.array([p[0] for p in pts], dtype=float)
        assert np.all(np.diff(self.times) > 0)
        np.testing.assert_allclose(self.times * 1000, np.round(self.times * 1000), atol=1e-6)
        self.segments = []
        for prev, cur in itertools.pairwise(pts):
            assert len(cur[2]) in (0, 2, 6)
            self.segments.append(np.array([prev[1], *cur[2], cur[1]], dtype=float))

    @staticmethod
    def _casteljau(ctrl: np.ndarray, s: np.ndarray) -> np.ndarray:
        pts = np.broadcast_to(ctrl, (s.size, *ctrl.shape)).copy()
        for _ in range(ctrl.shape[0] - 1):
            pts = (1 - s)[:, None, None] * pts[:, :-1] + s[:, None, None] * pts[:, 1:]
        return pts[:, 0]

    def position(self, t: np.ndarray) -> np.ndarray:
        """Positions at times t relative to the takeoff time, (T, 3)."""
        idx = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.segments) - 1)
        out = np.zeros((t.size, 3))
        for k in np.unique(idx):
            sel = idx == k
            dt = self.times[k + 1] - self.times[k]
            out[sel] = self._casteljau(self.segments[k], (t[sel] - self.times[k]) / dt)
        return out

    def end_derivative(self, k: int, at_end: bool, order: int) -> np.ndarray:
        """Time derivative ``order`` (1 or 2) of segment k at its start or end, from its control points."""
        c = self.segments[k]
        n = len(c) - 1
        dt = self.times[k + 1] - self.times[k]
        if at_end:
            c = c[::-1]
        if order == 1:
            d = n * (c[1] - c[0]) / dt
            return -d if at_end else d
        return n * (n - 1) * (c[2] - 2 * c[1] + c[0]) / dt**2


def check_roundtrip(choreo, path: Path, degree: int) -> dict:
    show = read_show(path)
    assert show["version"] == 1
    drones = show["swarm"]["drones"]
    assert len(drones) == choreo.n_drones
    t = np.linspace(choreo.start, choreo.end, int((choreo.end - choreo.start) / 0.002) + 1)
    ref = choreo.evaluate(t)
    for d, drone in enumerate(drones):
        assert drone["type"] == "generic"
        s = drone["settings"]
        traj = BezierTrajectory(s["trajectory"])
        assert traj.takeoff == 0.0
        assert all(len(seg) == degree + 1 for seg in traj.segments)
        assert traj.times[0] == 0.0 and traj.times[-1] == pytest.approx(choreo.end - choreo.start, abs=5e-4)
        np.testing.assert_allclose(s["home"], ref[0, d], atol=1e-9)
        np.testing.assert_allclose(s["trajectory"]["landingHeight"], ref[-1, d, 2], atol=1e-9)
        got = traj.position(np.clip(t - choreo.start, 0, traj.times[-1]))
        assert np.linalg.norm(got - ref[:, d], axis=1).max() <= 1e-3, s["name"]
        orders = (1, 2) if degree == 7 else (1,)
        for k in range(len(traj.segments) - 1):
            assert np.abs(traj.segments[k][-1] - traj.segments[k + 1][0]).max() == 0.0
            for order in orders:
                left = traj.end_derivative(k, True, order)
                right = traj.end_derivative(k + 1, False, order)
                assert np.abs(left - right).max() <= 1e-7 * 10**order, (s["name"], k, order)
    return show


def test_roundtrip_degree7(fakes, tmp_path):
    choreo = fakes.wave_show(4, 40.0)
    result = write_skyc(choreo, tmp_path / "show.skyc")
    show = check_roundtrip(choreo, tmp_path / "show.skyc", 7)
    assert result.bezier_degree == 7
    assert 0 < result.max_error <= 1e-3
    assert [d.segments for d in result.drones] == [len(d["settings"]["trajectory"]["points"]) - 1
                                                  for d in show["swarm"]["drones"]]
    assert show["meta"]["title"] == "wave show"
    assert show["meta"]["duration"] == 40.0
    assert show["meta"]["segments"] == {"takeoff": [0.0, 3.0], "landing": [37.0, 40.0], "show": [3.0, 37.0]}
    assert show["meta"]["unverified"] is False
    assert show["media"] == {}
    assert show["environment"]["type"] == "indoor"
    names = [d["settings"]["name"] for d in show["swarm"]["drones"]]
    assert names == [f"cf{i:02d}" for i in range(1, 17)]


def test_roundtrip_cubic(fakes, tmp_path):
    choreo = fakes.wave_show(3, 20.0)
    result7 = write_skyc(choreo, tmp_path / "a.skyc")
    result3 = write_skyc(choreo, tmp_path / "b.skyc", bezier_degree=3)
    check_roundtrip(choreo, tmp_path / "b.skyc", 3)
    assert result3.n_segments > result7.n_segments  # cubic needs more segments for the same bound


def test_keyframes_on_millisecond_grid_with_off_grid_segments(fakes, tmp_path):
    base = fakes.wave_show(2, 10.0)
    segs = (fakes.Segment("takeoff", "takeoff", 0.0, 1.2345), fakes.Segment("w", "primitive", 1.2345, 8.76543),
            fakes.Segment("landing", "landing", 8.76543, 10.0004))
    choreo = fakes.PrimitiveChoreo(base.mp, segs)
    write_skyc(choreo, tmp_path / "s.skyc", max_error=2e-4)
    show = read_show(tmp_path / "s.skyc")
    for drone in show["swarm"]["drones"]:
        times = np.array([p[0] for p in drone["settings"]["trajectory"]["points"]])
        assert np.any(np.abs(times - 1.234) < 1e-9) or np.any(np.abs(times - 1.235) < 1e-9)
        assert times[-1] == 10.0
    t = np.linspace(0.0, 10.0, 5001)
    for d, drone in enumerate(show["swarm"]["drones"]):
        got = BezierTrajectory(drone["settings"]["trajectory"]).position(t)
        assert np.linalg.norm(got - choreo.evaluate(t)[:, d], axis=1).max() <= 2e-4


def test_lights_constant_color_program(fakes, tmp_path):
    choreo = fakes.wave_show(2, 10.0)
    write_skyc(choreo, tmp_path / "a.skyc", color=(255, 0, 128))
    write_skyc(choreo, tmp_path / "b.skyc", color=None)
    lights = read_show(tmp_path / "a.skyc")["swarm"]["drones"][0]["settings"]["lights"]
    assert lights["version"] == 1
    code = base64.b64decode(lights["data"])
    # SET_COLOR r g b, duration as varuint in 20 ms units, END
    assert code[:4] == bytes([0x04, 255, 0, 128]) and code[-1] == 0x00
    duration, shift = 0, 0
    for byte in code[4:-1]:
        duration |= (byte & 0x7F) << shift
        shift += 7
    assert duration * 0.02 >= 10.0 and math.isclose(duration, 500)
    empty = read_show(tmp_path / "b.skyc")["swarm"]["drones"][0]["settings"]["lights"]
    assert empty == {"version": 1, "data": ""}


def test_golden_line_case(fakes, tmp_path):
    coeffs = np.zeros((2, 2, 3))
    coeffs[0, 0] = (0.0, 0.0, 1.0)
    coeffs[0, 1] = (0.5, 0.0, 0.0)
    coeffs[1, 0] = (1.0, 0.0, 1.0)
    coeffs[1, 1] = (0.0, -0.25, 0.1)
    segs = (fakes.Segment("a", "primitive", 0.0, 1.0), fakes.Segment("b", "primitive", 1.0, 2.0))
    choreo = fakes.PolyChoreo(coeffs, segs)
    write_skyc(choreo, tmp_path / "line.skyc")
    show = read_show(tmp_path / "line.skyc")
    golden = json.loads((GOLDEN / "points.json").read_text())
    for drone in show["swarm"]["drones"]:
        name = drone["settings"]["name"]
        got = drone["settings"]["trajectory"]["points"]
        want = golden[name]
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert g[0] == w[0]
            np.testing.assert_allclose(g[1], w[1], atol=1e-12)
            assert len(g[2]) == len(w[2])
            if w[2]:
                np.testing.assert_allclose(g[2], w[2], atol=1e-12)


def test_unverified_overwrite_and_determinism(fakes, tmp_path):
    choreo = fakes.wave_show(2, 6.0)
    path = tmp_path / "s.skyc"
    write_skyc(choreo, path, unverified=True)
    show = read_show(path)
    assert show["meta"]["unverified"] is True
    with zipfile.ZipFile(path) as zf:
        assert "UNVERIFIED" in zf.read("UNVERIFIED.txt").decode()
    first = path.read_bytes()
    with pytest.raises(OutputExistsError):
        write_skyc(choreo, path)
    write_skyc(choreo, path, overwrite=True, unverified=True)
    assert path.read_bytes() == first  # same input, same bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.skyc"]


def test_bad_arguments(fakes, tmp_path):
    choreo = fakes.wave_show(2, 6.0)
    with pytest.raises(ExportError, match="bezier_degree"):
        write_skyc(choreo, tmp_path / "a.skyc", bezier_degree=5)
    with pytest.raises(ExportError, match="color"):
        write_skyc(choreo, tmp_path / "b.skyc", color=(300, 0, 0))
    with pytest.raises(ExportError, match="does not exist"):
        write_skyc(choreo, tmp_path / "missing" / "c.skyc")
    # motion far too fast for 1 ms keyframes: refused with the drone and the time window named
    mp = sc.MotionPrimitive(np.zeros((1, 3)), center=np.zeros((1, 3)), sin_amplitudes=np.ones((1, 1, 3)),
                            cos_amplitudes=np.zeros((1, 1, 3)), frequencies=[3000.0], start=0.0, end=0.5)
    fast = fakes.PrimitiveChoreo(mp, (fakes.Segment("buzz", "primitive", 0.0, 0.5),))
    with pytest.raises(ExportError, match=r"cf01: cannot fit the motion on \[0\.000, 0\.500\] s"):
        write_skyc(fast, tmp_path / "d.skyc")
    assert list(tmp_path.iterdir()) == []
