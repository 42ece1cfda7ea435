"""Identification from recorded flight logs, and log format errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

import swarmchoreo as sc
from swarmchoreo.core.errors import LogFormatError
from swarmchoreo.sync import identify_from_log, read_flight_log

K, W0, ZETA, TAU = 1.0, 2 * math.pi * 1.1, 0.6, 0.04
DT = 0.01
# drone id, axis, frequency (Hz), amplitude (m), phase of the desired sinusoid (rad)
TESTS = (("cf1", 0, 0.5, 0.3, 0.2), ("cf2", 2, 0.8, 0.1, 1.0), ("cf3", 0, 0.5, 0.2, -0.7))
CENTERS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.2], [2.0, 0.0, 1.0]])


def true_h(f_hz: float) -> complex:
    s = 2j * math.pi * f_hz
    return complex(K * W0**2 / (s**2 + 2 * ZETA * W0 * s + W0**2) * np.exp(-s * TAU))


def true_phase(f_hz: float) -> float:
    w = 2 * math.pi * f_hz
    return float(-math.atan2(2 * ZETA * W0 * w, W0**2 - w**2) - w * TAU)


def make_records(duration: float = 12.0, t0: float = 100.0) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """Steady-state sinusoid records through the known system (the test started 10 s before the log)."""
    sys = signal.StateSpace(*signal.tf2ss([K * W0**2], [1.0, 2 * ZETA * W0, W0**2]))
    t_sim = (t0 - 10.0) + DT * np.arange(round((duration + 10.0) / DT) + 1)
    keep = t_sim >= t0 - 1e-9
    records = []
    for n, (name, axis, f, a, ph) in enumerate(TESTS):
        desired = np.broadcast_to(CENTERS[n], (t_sim.size, 3)).copy()
        desired[:, axis] += a * np.sin(2 * math.pi * f * t_sim + ph)
        delayed = np.broadcast_to(CENTERS[n], (t_sim.size, 3)).copy()
        delayed[:, axis] += a * np.sin(2 * math.pi * f * (t_sim - TAU) + ph)
        actual = np.empty_like(desired)
        x_unit = -np.linalg.solve(sys.A, sys.B)[:, 0]
        for i in range(3):
            _, y, _ = signal.lsim(sys, delayed[:, i], t_sim - t_sim[0], X0=x_unit * delayed[0, i])
            actual[:, i] = y
        records.append((name, t_sim[keep], desired[keep], actual[keep]))
    return records


def write_log(path, records, *, columns=("t", "drone", "x_d", "y_d", "z_d", "x", "y", "z"), edit=None):
    """Interleaved rows (time-major). ``edit(rows)`` may change the list of row dicts before writing.
    Line 1 is a comment, line 2 the header, so row r is on line r + 3."""
    rows = []
    for k in range(len(records[0][1])):
        for name, t, des, act in records:
            row = {"t": f"{t[k]:.6f}", "drone": name, "yaw": "0.0"}
            row.update({c: f"{des[k, i]:.17g}" for i, c in enumerate(("x_d", "y_d", "z_d"))})
            row.update({c: f"{act[k, i]:.17g}" for i, c in enumerate(("x", "y", "z"))})
            rows.append(row)
    if edit is not None:
        edit(rows)
    lines = ["# recorded on the bench", ",".join(columns)]
    lines += [",".join(r[c] for c in columns) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return rows


def line_of(drone_index: int, sample: int) -> int:
    return 3 + sample * len(TESTS) + drone_index


def test_identify_from_log_recovers_the_system(tmp_path):
    path = tmp_path / "flight.csv"
    write_log(path, make_records(), columns=("t", "drone", "x_d", "y_d", "z_d", "x", "y", "z", "yaw"))
    r = identify_from_log(path)
    assert r.measured_axes == (0, 2)
    fx, gx, px = r.measured(axis="x")
    fz, gz, pz = r.measured(axis="z")
    assert fx == pytest.approx([0.5], rel=1e-5) and fz == pytest.approx([0.8], rel=1e-5)  # FFT + refinement
    assert gx[0] == pytest.approx(abs(true_h(0.5)), rel=0.005)
    assert gz[0] == pytest.approx(abs(true_h(0.8)), rel=0.005)
    assert math.degrees(abs(px[0] - true_phase(0.5))) < 0.5
    assert math.degrees(abs(pz[0] - true_phase(0.8))) < 0.5
    # given frequencies: the same answer
    rg = identify_from_log(path, frequencies_hz=[0.5, 0.8])
    assert rg.at(0.5, axis="x") == pytest.approx(true_h(0.5), rel=0.005)
    assert rg.at(0.8, axis="z") == pytest.approx(true_h(0.8), rel=0.005)


def test_read_flight_log_groups_interleaved_drones(tmp_path):
    path = tmp_path / "flight.csv"
    records = make_records(duration=3.0)
    write_log(path, records)
    log = read_flight_log(path)
    assert [rec.drone for rec in log.records] == ["cf1", "cf2", "cf3"]
    rec = log.records[1]
    np.testing.assert_allclose(rec.t, records[1][1], atol=1e-6)
    np.testing.assert_array_equal(rec.commanded, records[1][2])
    assert rec.lines[0] == line_of(1, 0) and rec.lines[5] == line_of(1, 5)


def shift_time(drone: int, sample: int, delta: float):
    def edit(rows):
        r = rows[sample * len(TESTS) + drone]
        r["t"] = f"{float(r['t']) + delta:.6f}"
    return edit


def drop_samples(drone: int, first: int, count: int):
    def edit(rows):
        for k in sorted((s * len(TESTS) + drone for s in range(first, first + count)), reverse=True):
            del rows[k]
    return edit


def test_irregular_sampling_names_the_line(tmp_path):
    path = tmp_path / "jitter.csv"
    write_log(path, make_records(duration=4.0), edit=shift_time(1, 50, 0.002))  # a 12 ms step
    with pytest.raises(LogFormatError) as exc:
        identify_from_log(path)
    assert f"{path}:{line_of(1, 50)}:" in str(exc.value)
    assert "irregular sampling" in str(exc.value) and "cf2" in str(exc.value)


def test_gap_names_the_line(tmp_path):
    path = tmp_path / "gap.csv"
    write_log(path, make_records(duration=4.0), edit=drop_samples(2, 100, 5))
    with pytest.raises(LogFormatError) as exc:
        identify_from_log(path)
    # rows after the deleted ones moved up by 5 lines (all deleted rows were before the next cf3 row)
    assert f"{path}:{line_of(2, 105) - 5}:" in str(exc.value)
    assert "gap" in str(exc.value) and "cf3" in str(exc.value)


def test_time_going_backwards_names_the_line(tmp_path):
    path = tmp_path / "back.csv"
    write_log(path, make_records(duration=4.0), edit=shift_time(0, 30, -0.02))
    with pytest.raises(LogFormatError, match=rf"{path}:{line_of(0, 30)}: time is not increasing for drone cf1"):
        identify_from_log(path)


def test_too_short_record_names_the_lines(tmp_path):
    path = tmp_path / "short.csv"
    write_log(path, make_records(duration=3.5))  # 1.25 cycles at 0.5 Hz after the 1 s settle
    with pytest.raises(LogFormatError) as exc:
        identify_from_log(path)
    msg = str(exc.value)
    assert f"{path}:{line_of(0, 0)}-{line_of(0, 350)}:" in msg
    assert "too short" in msg and "cf1" in msg and "need >= 2" in msg


def test_missing_column_names_the_header_line(tmp_path):
    path = tmp_path / "cols.csv"
    write_log(path, make_records(duration=2.0), columns=("t", "drone", "x_d", "z_d", "x", "y", "z"))
    with pytest.raises(LogFormatError, match=rf"{path}:2: missing column\(s\) y_d"):
        identify_from_log(path)


def test_nan_and_bad_numbers_name_the_line(tmp_path):
    path = tmp_path / "nan.csv"

    def edit(rows):
        rows[40]["z"] = "nan"

    write_log(path, make_records(duration=2.0), edit=edit)
    with pytest.raises(LogFormatError, match=rf"{path}:43: column z must be finite, got .nan."):
        identify_from_log(path)

    def edit2(rows):
        rows[7]["x_d"] = "1.2.3"

    write_log(path, make_records(duration=2.0), edit=edit2)
    with pytest.raises(LogFormatError, match=rf"{path}:10: column x_d is not a number"):
        identify_from_log(path)


def test_log_without_motion_is_an_error(tmp_path):
    path = tmp_path / "hover.csv"
    t = 0.01 * np.arange(500)
    still = np.broadcast_to([0.0, 0.0, 1.0], (t.size, 3))
    write_log(path, [("cf1", t, still, still)])
    with pytest.raises(LogFormatError, match="no excited axis"):
        identify_from_log(path)
    with pytest.raises(LogFormatError, match="cannot read"):
        identify_from_log(tmp_path / "missing.csv")


def test_lazy_top_level_names():
    assert sc.identify is sc.sync.identify
    assert sc.FrequencyResponse is sc.sync.FrequencyResponse
    assert sc.compensate is sc.sync.compensate
