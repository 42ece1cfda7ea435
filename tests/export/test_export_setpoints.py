"""Setpoint stream export: CSV and NPZ read back independently and compared with the choreography."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.export import write_setpoints

GOLDEN = Path(__file__).parents[1] / "data" / "golden" / "setpoints_line"
HEADER = ["t", "drone", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"]


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,), drone index (T*N,), values (T, N, 9)) from the long-format CSV."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        assert next(reader) == HEADER
        rows = np.array([[float(v) for v in row] for row in reader])
    drones = rows[:, 1].astype(int)
    n = drones.max() + 1
    assert np.array_equal(drones, np.tile(np.arange(n), len(rows) // n))
    t = rows[::n, 0]
    assert np.all(rows[:, 0].reshape(-1, n) == t[:, None])
    return t, drones, rows[:, 2:].reshape(len(t), n, 9)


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
    assert (tmp_path / "sp" / "setpoints.csv").read_text() == (GOLDEN / "setpoints.csv").read_text()
    assert not (tmp_path / "sp" / "setpoints.npz").exists()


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
