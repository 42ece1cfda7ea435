"""Every input file of the command line is read through the guarded reader: a FIFO, a device, a
directory or an oversized file is exit 2 at once, naming the file (no hang, no traceback, no memory
blow-up); tables (responses, flight logs) are read line by line into compact arrays, with a
byte-order mark accepted and a memory budget for flight logs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from swarmchoreo.core import inputs
from swarmchoreo.core.errors import LogFormatError
from swarmchoreo.music.synth import synthetic_song
from swarmchoreo.sync import FrequencyResponse, ResponseSet, read_flight_log, write_flight_log
from swarmchoreo.sync._table import read_table

HAVE_FIFO = hasattr(os, "mkfifo")
HAVE_ZERO = Path("/dev/zero").exists() and os.name != "nt"

SHOW = """version: 1
name: tiny
drones: 4
space: {min: [-2, -2, 0.0], max: [2, 2, 2.0]}
collision: {radii: [0.2, 0.2, 0.5]}
limits: {max_velocity: 3.0, max_acceleration: 9.0}
home: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 0]}
takeoff: {duration: 3}
landing: {duration: 3}
MUSIC
sequence:
  - wave:
      name: bob
      duration: 8
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      surface: {size: [6, 6], origin: [-3, -3]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.5}}
"""

# Runs the real command line in a fresh interpreter, after importing what the commands import, so the
# time it prints is the command's own: the refusal must come at once (a hang is killed by the timeout).
RUNNER = """
import sys, time
from swarmchoreo import cli
import swarmchoreo.workflows, swarmchoreo.sync, swarmchoreo.show, swarmchoreo.music, swarmchoreo.io.planfile
t0 = time.perf_counter()
try:
    cli.main(sys.argv[1:])
finally:
    sys.stderr.write(f"\\nELAPSED {time.perf_counter() - t0:.3f}\\n")
"""


def run_cli(*args: str, cwd: Path) -> tuple[int, str, float]:
    env = {k: v for k, v in os.environ.items() if k != "SWARMCHOREO_DEBUG"}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    proc = subprocess.run([sys.executable, "-c", RUNNER, *args], capture_output=True, text=True, timeout=90,
                          env=env, cwd=cwd)
    match = re.search(r"ELAPSED ([0-9.]+)", proc.stderr)
    assert match is not None, proc.stderr
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text, text
    return proc.returncode, text, float(match.group(1))


def make_input(folder: Path, name: str, kind: str, oversize: int = 0) -> Path:
    """An input path of ``kind``: a FIFO without a writer, /dev/zero, a directory, or a sparse regular
    file of ``oversize`` bytes (larger than its cap; nothing is written)."""
    if kind == "fifo":
        path = folder / name
        os.mkfifo(path)
        return path
    if kind == "zero":
        return Path("/dev/zero")
    if kind == "directory":
        path = folder / name
        path.mkdir()
        return path
    assert kind == "oversized"
    path = folder / name
    with path.open("wb") as fh:
        fh.truncate(oversize)
    return path


KINDS = [
    pytest.param("fifo", marks=pytest.mark.skipif(not HAVE_FIFO, reason="no FIFOs")),
    pytest.param("zero", marks=pytest.mark.skipif(not HAVE_ZERO, reason="no /dev/zero")),
    "directory",
    "oversized",
]


def expected(kind: str, path: Path, what: str, cap: int) -> str:
    if kind == "fifo":
        return f"{path}: a FIFO (named pipe), not a {what}"
    if kind == "zero":
        return f"{path}: a device, not a {what}"
    if kind == "directory":
        return f"{path}: a directory, not a {what}"
    return f"larger than the cap on a {what}: {inputs.describe_size(cap)} ({cap} bytes)"


def check_refused(code: int, text: str, elapsed: float, needle: str) -> None:
    assert code == 2, text
    assert needle in text, text
    assert elapsed < 1.0, f"refused only after {elapsed:.2f} s"


@pytest.fixture(scope="module")
def plan_dir(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("guarded")
    show = root / "tiny.yaml"
    show.write_text(SHOW.replace("MUSIC\n", ""))
    code, text = cli("plan", str(show), "-o", str(root / "plan"), "--workers", "1", "--flown", "1")
    assert code == 0, text
    return root / "plan"


# -- every input option of the command line ---------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_the_show_file(kind: str, tmp_path: Path) -> None:
    path = make_input(tmp_path, "show.yaml", kind, inputs.MAX_SHOW_BYTES + 1)
    code, text, elapsed = run_cli("check", str(path), cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "show file", inputs.MAX_SHOW_BYTES))


@pytest.mark.parametrize("kind", KINDS)
def test_plan_response(kind: str, tmp_path: Path) -> None:
    show = tmp_path / "tiny.yaml"
    show.write_text(SHOW.replace("MUSIC\n", ""))
    path = make_input(tmp_path, "response.csv", kind, inputs.MAX_RESPONSE_BYTES + 1)
    code, text, elapsed = run_cli("plan", str(show), "--sync", "primitives", "--response", str(path),
                                  "-o", str(tmp_path / "out"), "--workers", "1", cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "frequency response file", inputs.MAX_RESPONSE_BYTES))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", KINDS)
def test_simulate_response(kind: str, plan_dir: Path, tmp_path: Path) -> None:
    path = make_input(tmp_path, "response.csv", kind, inputs.MAX_RESPONSE_BYTES + 1)
    code, text, elapsed = run_cli("simulate", str(plan_dir), "--sync", "primitives", "--response", str(path),
                                  cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "frequency response file", inputs.MAX_RESPONSE_BYTES))


@pytest.mark.parametrize("kind", KINDS)
def test_identify_log(kind: str, tmp_path: Path) -> None:
    path = make_input(tmp_path, "flight.csv", kind, inputs.MAX_FLIGHT_LOG_BYTES + 1)
    code, text, elapsed = run_cli("identify", "--log", str(path), "-o", str(tmp_path / "r.csv"), cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "flight log", inputs.MAX_FLIGHT_LOG_BYTES))
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("kind", KINDS)
def test_rehearse_log(kind: str, plan_dir: Path, tmp_path: Path) -> None:
    path = make_input(tmp_path, "flight.csv", kind, inputs.MAX_FLIGHT_LOG_BYTES + 1)
    code, text, elapsed = run_cli("rehearse", str(plan_dir), "--log", str(path), "-o", str(tmp_path / "out"),
                                  cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "flight log", inputs.MAX_FLIGHT_LOG_BYTES))


@pytest.mark.parametrize("kind", KINDS)
def test_the_song_of_a_show(kind: str, tmp_path: Path) -> None:
    folder = tmp_path / "show"
    folder.mkdir()
    if kind == "zero":  # the show names its song relative to itself: a link to the device is the way in
        (folder / "song.wav").symlink_to("/dev/zero")
        needle = "music.file: the song 'song.wav' resolves to /dev/zero, outside the show file's folder"
    else:
        song = make_input(folder, "song.wav", kind, inputs.MAX_SONG_BYTES + 1)
        needle = expected(kind, song, "song", inputs.MAX_SONG_BYTES)
        needle = f"music.file: {song}: the song is" if kind == "oversized" else f"music.file: {needle}"
    show = folder / "show.yaml"
    show.write_text(SHOW.replace("MUSIC", "music: {file: song.wav, bpm: 120}"))
    code, text, elapsed = run_cli("check", str(show), cwd=tmp_path)
    check_refused(code, text, elapsed, needle)
    assert f"{show}:10:" in text  # the line of music.file
    if kind == "oversized":
        assert expected(kind, folder / "song.wav", "song", inputs.MAX_SONG_BYTES) in text


@pytest.mark.parametrize("kind", KINDS)
def test_beats_song(kind: str, tmp_path: Path) -> None:
    path = make_input(tmp_path, "song.wav", kind, inputs.MAX_SONG_BYTES + 1)
    code, text, elapsed = run_cli("beats", str(path), "-o", str(tmp_path / "beats.png"), cwd=tmp_path)
    check_refused(code, text, elapsed, expected(kind, path, "song", inputs.MAX_SONG_BYTES))
    assert not (tmp_path / "beats.png").exists()


# -- tables: line by line, BOM, compact rows, memory budget ------------------------------------------
def small_log(path: Path, *, samples: int = 40, drones: int = 2, bom: bool = False, newline: str = "\n") -> Path:
    t = 0.01 * np.arange(samples)
    pos = np.zeros((samples, drones, 3))
    pos[:, :, 0] = 0.1 * np.sin(2 * np.pi * t)[:, None]
    pos[:, :, 2] = 1.0
    write_flight_log(path, t, [f"cf{i + 1:02d}" for i in range(drones)], pos, pos + 0.001, comments=["test"])
    text = path.read_text()
    data = ("\ufeff" if bom else "") + text.replace("\n", newline)
    path.write_bytes(data.encode("utf-8"))
    return path


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
def test_a_flight_log_with_a_byte_order_mark_is_read(tmp_path: Path, newline: str) -> None:
    plain = read_flight_log(small_log(tmp_path / "plain.csv"))
    marked = read_flight_log(small_log(tmp_path / "bom.csv", bom=True, newline=newline))
    assert [r.drone for r in marked.records] == ["cf01", "cf02"]
    for a, b in zip(plain.records, marked.records, strict=True):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.commanded, b.commanded)
        assert np.array_equal(a.measured, b.measured) and np.array_equal(a.lines, b.lines)


def test_errors_keep_their_file_and_line_after_a_byte_order_mark(tmp_path: Path) -> None:
    path = small_log(tmp_path / "bom.csv", bom=True, newline="\r\n")
    lines = path.read_bytes().split(b"\r\n")
    lines[7] = lines[7].replace(b"0.000000,", b"oops,", 1)  # line 8 of the file
    path.write_bytes(b"\r\n".join(lines))
    with pytest.raises(LogFormatError, match=rf"^{re.escape(str(path))}:8: column \w+ is not a number: 'oops'$"):
        read_flight_log(path)
    path.write_bytes(b"\xef\xbb\xbft,drone,x_d,y_d,z_d,x,y,z\n0,cf01,0,0,0,0,0,0\n0.01,cf01,\xff,0,0,0,0,0\n")
    with pytest.raises(LogFormatError, match=r":3: the flight log is not UTF-8 text$"):
        read_flight_log(path)


def test_a_response_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    src = tmp_path / "plain.csv"
    FrequencyResponse.from_csv(Path(__file__).parents[2] / "src/swarmchoreo/data/cf2x_L250_full.csv").to_csv(src)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    a, b = FrequencyResponse.from_csv(src), FrequencyResponse.from_csv(bom)
    assert np.array_equal(a.gain, b.gain, equal_nan=True) and np.array_equal(a.phase, b.phase, equal_nan=True)
    assert ResponseSet.from_csv(bom).fleet.source == a.source


def test_a_response_set_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    fleet = FrequencyResponse.from_csv(Path(__file__).parents[2] / "src/swarmchoreo/data/cf2x_L250_full.csv")
    src = tmp_path / "set.csv"
    ResponseSet(fleet=fleet, drones={"cf02": fleet}, offsets={"cf02": (0.0, 0.0, -0.01)}, source="s").to_csv(src)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
    assert ResponseSet.from_csv(bom) == ResponseSet.from_csv(src)
    with pytest.raises(LogFormatError, match="per-drone response set"):
        FrequencyResponse.from_csv(bom)


def test_identify_reads_a_log_with_a_byte_order_mark(cli, tmp_path: Path) -> None:
    t = np.arange(0, 20, 0.01)
    rows = ["t,drone,x_d,y_d,z_d,x,y,z"]
    for tv in t:
        xd = 0.2 * np.sin(2 * np.pi * 0.5 * tv)
        x = 0.1 * np.sin(2 * np.pi * 0.5 * tv - np.pi / 4)
        rows.append(f"{tv:.2f},cf01,{xd:.6f},0,1,{x:.6f},0,1")
    log = tmp_path / "flight.csv"
    log.write_bytes(("\ufeff" + "\r\n".join(rows) + "\r\n").encode("utf-8"))
    code, text = cli("identify", "--log", str(log), "-o", str(tmp_path / "response.csv"))
    assert code == 0, text
    resp = FrequencyResponse.from_csv(tmp_path / "response.csv")
    assert np.nanmax(resp.gain[0]) == pytest.approx(0.5, rel=1e-3)


def test_rows_are_kept_by_column(tmp_path: Path) -> None:
    path = small_log(tmp_path / "log.csv", samples=10, drones=3)
    table = read_table(path, ("t", "drone", "x"), numeric=("t", "x"), what="flight log", max_bytes=1 << 20)
    assert len(table) == 30 and table.comments == ("test",)
    assert table.numbers["t"].dtype == np.float64 and table.numbers["t"].shape == (30,)
    assert table.lines[0] == 3 and table.lines[-1] == 32
    drone = table.texts["drone"]
    assert drone.codes.dtype == np.int32 and drone.levels == ("cf01", "cf02", "cf03")
    assert [drone[i] for i in range(4)] == ["cf01", "cf02", "cf03", "cf01"]
    line, texts, values = table.row(4)
    assert line == 7 and texts == {"drone": "cf02"} and values == {"t": 0.01, "x": table.numbers["x"][4]}


def test_a_long_line_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    path.write_bytes(b"t,drone,x_d,y_d,z_d,x,y,z\n" + b"1" * 100_000 + b"\n")
    with pytest.raises(LogFormatError, match=r"log\.csv:2: a line longer than 65536 bytes"):
        read_flight_log(path)


def test_reading_a_flight_log_takes_a_small_multiple_of_its_size(tmp_path: Path) -> None:
    """The rows used to be kept as a dict each (a 146 MB log took 3.5 GB); they are arrays now."""
    path = small_log(tmp_path / "log.csv", samples=2000, drones=25)  # 50 000 rows, ~3.6 MB
    size = path.stat().st_size
    tracemalloc.start()
    try:
        log = read_flight_log(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert sum(r.t.size for r in log.records) == 50_000
    assert peak < 3 * size, f"peak {peak / size:.1f} x the file's size"


def test_a_flight_log_over_the_memory_budget_is_refused_with_the_estimate(
    cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = small_log(tmp_path / "log.csv", samples=2000, drones=5)  # 10 000 rows
    with path.open("a") as fh:
        fh.write("20.0,cf01,bad,0,0,0,0,0\n")  # never reached: the estimate refuses the log first
    monkeypatch.setattr("swarmchoreo.sync.flightlog.FLIGHT_LOG_MEMORY_BUDGET", 512 * 1024)
    with pytest.raises(LogFormatError) as info:
        read_flight_log(path)
    message = str(info.value)
    assert re.search(r"would take about 1\.\d MiB of memory once read \(10,\d{3} rows estimated from its", message)
    assert "more than the 512 KiB budget for a flight log" in message
    code, text = cli("identify", "--log", str(path), "-o", str(tmp_path / "r.csv"))
    assert code == 2 and "budget for a flight log" in text
    monkeypatch.setattr("swarmchoreo.sync.flightlog.FLIGHT_LOG_MEMORY_BUDGET", 4 * 1024 * 1024)
    with pytest.raises(LogFormatError, match=r":10003: column x_d is not a number: 'bad'"):
        read_flight_log(path)


def test_a_song_that_is_not_a_regular_file_is_refused_before_the_decoder(tmp_path: Path) -> None:
    from swarmchoreo.music import AudioError, read_audio

    song = synthetic_song("click", bpm=120.0, seconds=4.0, seed=1)
    path = tmp_path / "song.flac"
    sf.write(str(path), song.samples, song.rate)
    assert read_audio(path).samples.size == song.samples.size
    (tmp_path / "songs.wav").mkdir()
    with pytest.raises(AudioError, match=r"songs\.wav: a directory, not a song: only regular files are read"):
        read_audio(tmp_path / "songs.wav")
    with pytest.raises(AudioError, match=r"nothere\.wav: no such file"):
        read_audio(tmp_path / "nothere.wav")
    (tmp_path / "broken.ogg").write_bytes(b"OggS and nothing else")
    with pytest.raises(AudioError, match=r"cannot be read as audio \(Error opening '.*broken\.ogg'"):
        read_audio(tmp_path / "broken.ogg")
