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
    """A Skybrush trajectory: keyframes [t, point, control points]; segment = Bezier [prev, *cps, point].

    ``player=True`` reads it as ``@skybrush/show-format``'s ``createTrajectoryPlayer`` (Skybrush
    Viewer and Live) does: segments with more than 2 control points throw."""

    def __init__(self, spec: dict, *, player: bool = False) -> None:
        assert spec["version"] == 1
        pts = spec["points"]
        assert pts[0][2] == []
        self.takeoff = float(spec.get("takeoffTime", 0.0))
        self.times = np.array([p[0] for p in pts], dtype=float)
        assert np.all(np.diff(self.times) > 0)
        np.testing.assert_allclose(self.times * 1000, np.round(self.times * 1000), atol=1e-6)
        self.segments = []
        for prev, cur in itertools.pairwise(pts):
            assert len(cur[2]) in (0, 1, 2, 6)
            if player and len(cur[2]) > 2:
                raise ValueError("Only quadratic and cubic Bezier segments are supported")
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


class SkybEncoded(BezierTrajectory):
    """The trajectory as skybrush-server's ``.skyb`` encoder stores it (``show/formats.py``):
    ``TrajectorySpecification.iter_segments`` takes ``dt = round(t - prev_t, 3)``;
    ``SegmentEncoder.encode_segment`` stores ``floor(dt * 1000)`` ms and every point as
    ``int(x * 1000)`` mm (``_scale_point``, scale 1); ``_encode_coordinate_series`` promotes a
    quadratic to cubic, ``int(round((first + 2 b1) / 3))``, ``int(round((2 b1 + last) / 3))``. Read
    back in metres and seconds. ``crazyflie=True`` reads the Crazyflie encoder
    (``ext/crazyflie/trajectory.py``) instead, which rounds: ``round(x * 1000)``, ``round(dt * 1000)``."""

    def __init__(self, spec: dict, *, crazyflie: bool = False) -> None:
        super().__init__(spec)
        pts = spec["points"]
        ms = [0]
        segs = []

        def scale(v: float) -> int:
            return round(v * 1000) if crazyflie else int(v * 1000)

        for prev, cur in itertools.pairwise(pts):
            dt = round(cur[0] - prev[0], 3)
            ms.append(ms[-1] + (round(dt * 1000) if crazyflie else math.floor(dt * 1000)))
            raw = np.array([[scale(v) for v in p] for p in [prev[1], *cur[2], cur[1]]], dtype=float)
            if len(raw) == 3:  # quadratic -> cubic, per axis
                raw = np.array([raw[0], np.round((raw[0] + 2 * raw[1]) / 3), np.round((2 * raw[1] + raw[2]) / 3),
                                raw[2]])
            segs.append(raw / 1000.0)
        self.times = np.array(ms, dtype=float) / 1000.0
        self.segments = segs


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
        traj = BezierTrajectory(s["trajectory"], player=degree in (2, 3))
        assert traj.takeoff == 0.0
        assert all(len(seg) == degree + 1 for seg in traj.segments)
        assert traj.times[0] == 0.0 and traj.times[-1] == pytest.approx(choreo.end - choreo.start, abs=5e-4)
        assert np.diff(traj.times).max() <= 1.0 + 1e-9
        np.testing.assert_allclose(s["home"], ref[0, d], atol=5e-4 + 1e-9)
        np.testing.assert_allclose(s["trajectory"]["landingHeight"], ref[-1, d, 2], atol=5e-4 + 1e-9)
        got = traj.position(np.clip(t - choreo.start, 0, traj.times[-1]))
        assert np.linalg.norm(got - ref[:, d], axis=1).max() <= 1e-3, s["name"]
        # every coordinate is a whole millimetre that both binary encoders read back unchanged
        coords = np.concatenate([seg.ravel() for seg in traj.segments])
        assert np.all(np.trunc(coords * 1000) == np.round(coords * 1000))
        for crazyflie in (False, True):
            binary = SkybEncoded(s["trajectory"], crazyflie=crazyflie)
            np.testing.assert_array_equal(binary.times, traj.times)
            if degree != 2:
                for a, b in zip(binary.segments, traj.segments, strict=True):
                    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
            got = binary.position(np.clip(t - choreo.start, 0, binary.times[-1]))
            assert np.linalg.norm(got - ref[:, d], axis=1).max() <= 1.5e-3, s["name"]
        for k in range(len(traj.segments) - 1):
            assert np.abs(traj.segments[k][-1] - traj.segments[k + 1][0]).max() == 0.0
            if degree != 2:
                # C1 before rounding; rounding moves each point by <= 0.5 mm per axis
                dt = min(traj.times[k + 1] - traj.times[k], traj.times[k + 2] - traj.times[k + 1])
                left = traj.end_derivative(k, True, 1)
                right = traj.end_derivative(k + 1, False, 1)
                assert np.abs(left - right).max() <= 2 * degree * 1e-3 / dt + 1e-9, (s["name"], k)
    return show


def test_default_is_cubic_and_plays_in_skybrush_players(fakes, tmp_path):
    choreo = fakes.wave_show(4, 40.0)
    result = write_skyc(choreo, tmp_path / "show.skyc")
    show = check_roundtrip(choreo, tmp_path / "show.skyc", 3)
    assert result.bezier_degree == 3 and result.warnings == ()
    assert 0 < result.max_error <= 1e-3 and result.max_error_binary == result.max_error
    assert [d.segments for d in result.drones] == [len(d["settings"]["trajectory"]["points"]) - 1
                                                  for d in show["swarm"]["drones"]]
    meta = show["meta"]
    assert meta["title"] == "wave show"
    assert meta["duration"] == 40.0
    assert meta["segments"] == {"takeoff": [0.0, 3.0], "landing": [37.0, 40.0], "show": [3.0, 37.0]}
    assert meta["unverified"] is False
    assert meta["bezierDegree"] == 3 and meta["maxErrorM"] == result.max_error <= 1e-3
    assert meta["compensatedForSetpoints"] == "position" and meta["consumerSetpoints"] == "full"
    assert show["media"] == {}
    assert show["environment"]["type"] == "indoor"
    names = [d["settings"]["name"] for d in show["swarm"]["drones"]]
    assert names == [f"cf{i:02d}" for i in range(1, 17)]


def test_degree7_only_on_request_with_a_warning(fakes, tmp_path):
    choreo = fakes.wave_show(3, 20.0)
    with pytest.warns(UserWarning, match="Only quadratic and cubic Bezier segments are supported"):
        result7 = write_skyc(choreo, tmp_path / "a.skyc", bezier_degree=7)
    show = check_roundtrip(choreo, tmp_path / "a.skyc", 7)
    assert result7.warnings and show["meta"]["warnings"] == list(result7.warnings)
    # the Skybrush players' reader refuses it, as createTrajectoryPlayer does
    with pytest.raises(ValueError, match="Only quadratic and cubic"):
        BezierTrajectory(show["swarm"]["drones"][0]["settings"]["trajectory"], player=True)
    result3 = write_skyc(choreo, tmp_path / "b.skyc", bezier_degree=3)
    assert result3.n_segments > result7.n_segments  # cubic needs more segments for the same bound


def test_quadratic_within_bounds_after_the_encoders_promote_and_round(fakes, tmp_path):
    choreo = fakes.wave_show(3, 20.0)
    result = write_skyc(choreo, tmp_path / "q.skyc", bezier_degree=2)
    check_roundtrip(choreo, tmp_path / "q.skyc", 2)
    assert result.max_error <= 1e-3 and result.max_error_binary <= 1.5e-3
    # the reported binary error is what the encoder reader measures
    show = read_show(tmp_path / "q.skyc")
    t = np.linspace(choreo.start, choreo.end, 20001)
    worst = max(np.linalg.norm(SkybEncoded(d["settings"]["trajectory"]).position(t) - choreo.evaluate(t)[:, i],
                               axis=1).max() for i, d in enumerate(show["swarm"]["drones"]))
    assert result.max_error_binary == pytest.approx(worst, rel=0.05)


def test_unrounded_points_would_break_the_binary_bound(fakes):
    """The encoder reader is not vacuous: a point at 0.0289 m is stored as 28 mm by .skyb (int()),
    and a 1.001 s segment as 1000 ms."""
    spec = {"version": 1, "points": [[0.0, [0.0, 0.0, 0.0], []], [1.001, [0.0289, 0.0, -0.0289], []]]}
    enc = SkybEncoded(spec)
    assert enc.times[-1] == 1.0
    np.testing.assert_array_equal(enc.segments[0][-1], [0.028, 0.0, -0.028])
    assert SkybEncoded(spec, crazyflie=True).segments[0][-1][0] == 0.029


def test_keyframes_on_millisecond_grid_with_off_grid_segments(fakes, tmp_path):
    base = fakes.wave_show(2, 10.0)
    segs = (fakes.Segment("takeoff", "takeoff", 0.0, 1.2345), fakes.Segment("w", "primitive", 1.2345, 8.76543),
            fakes.Segment("landing", "landing", 8.76543, 10.0004))
    choreo = fakes.PrimitiveChoreo(base.mp, segs)
    write_skyc(choreo, tmp_path / "s.skyc")
    show = read_show(tmp_path / "s.skyc")
    for drone in show["swarm"]["drones"]:
        times = np.array([p[0] for p in drone["settings"]["trajectory"]["points"]])
        assert np.any(np.abs(times - 1.234) < 1e-9) or np.any(np.abs(times - 1.235) < 1e-9)
        assert times[-1] == 10.0
    t = np.linspace(0.0, 10.0, 5001)
    for d, drone in enumerate(show["swarm"]["drones"]):
        got = BezierTrajectory(drone["settings"]["trajectory"]).position(t)
        assert np.linalg.norm(got - choreo.evaluate(np.minimum(t, choreo.end))[:, d], axis=1).max() <= 1e-3


def test_validation_records_the_collision_model_honestly(fakes, tmp_path):
    choreo = fakes.wave_show(2, 6.0)
    choreo.collision = sc.Ellipsoid(radii=(0.28, 0.28, 0.85))
    write_skyc(choreo, tmp_path / "v.skyc")
    show = read_show(tmp_path / "v.skyc")
    assert show["settings"]["validation"]["minDistance"] == 0.28
    record = show["meta"]["collision"]
    assert record["ellipsoidRadiiM"] == [0.28, 0.28, 0.85] and record["minDistanceM"] == 0.28
    assert "0.85" in record["implies"] and "not" in record["implies"]


def test_music_goes_into_the_archive_and_the_media_section(fakes, tmp_path):
    choreo = fakes.wave_show(2, 6.0)
    song = tmp_path / "song.mp3"
    song.write_bytes(b"ID3fake-audio")
    write_skyc(choreo, tmp_path / "m.skyc", music=song, music_offset=1.5)
    show = read_show(tmp_path / "m.skyc")
    assert show["media"] == {"audio": {"url": "media/song.mp3", "mediaType": "audio/mpeg", "offset": 1.5}}
    with zipfile.ZipFile(tmp_path / "m.skyc") as zf:
        assert zf.read("media/song.mp3") == b"ID3fake-audio"
    with pytest.raises(ExportError, match="music file"):
        write_skyc(choreo, tmp_path / "n.skyc", music=tmp_path / "missing.mp3")
    assert not (tmp_path / "n.skyc").exists()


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
    with pytest.warns(UserWarning):
        write_skyc(choreo, tmp_path / "line.skyc", bezier_degree=7)
    show = read_show(tmp_path / "line.skyc")
    golden = json.loads((GOLDEN / "points.json").read_text())
    for drone in show["swarm"]["drones"]:
        name = drone["settings"]["name"]
        got = drone["settings"]["trajectory"]["points"]
        want = golden[name]
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert g[0] == w[0]
            # the golden (unrounded) points, on the millimetre grid
            np.testing.assert_allclose(g[1], np.round(np.asarray(w[1]) * 1000) / 1000, atol=1e-12)
            assert len(g[2]) == len(w[2])
            if w[2]:
                np.testing.assert_allclose(g[2], np.round(np.asarray(w[2]) * 1000) / 1000, atol=1e-12)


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
    with pytest.raises(ExportError, match=r"max_error must exceed 0\.866 mm"):
        write_skyc(choreo, tmp_path / "a.skyc", max_error=5e-4)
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
