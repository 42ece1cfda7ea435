"""The plan -> export -> view pipeline on the command line, end to end, and its guarantees."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
@pytest.fixture(scope="module")
def planned(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "mixed"
    code, text = cli("plan", str(EXAMPLES / "mixed-show.yaml"), "-o", str(out), "--workers", "2")
    assert code == 0, text
    PLAN_OUTPUT[out] = text
    return out


PLAN_OUTPUT: dict[Path, str] = {}
"""What `plan` printed for the fixture's plan directory."""


def test_plan_reports_name_drones_as_the_exports_do(cli, planned: Path) -> None:
    # the summary line, safety.md and safety.json name drones cf01..cf25, never by 0-based number
    name = r"cf(0[1-9]|1\d|2[0-5])"
    assert re.search(rf"min separation [\d.]+ \({name} and {name} at t = [\d.]+ s\)", PLAN_OUTPUT[planned])
    md = (planned / "safety.md").read_text()
    assert re.search(rf"Closest approach: {name} and {name} at \[t = [\d.]+ s\]\(viewer.html#t=[\d.]+\)", md), md
    assert not re.search(r"drones? \d", md)
    safety = json.loads((planned / "safety.json").read_text())
    i, j = safety["closest"]["drone_indices"]
    assert safety["closest"]["drones"] == [f"cf{i + 1:02d}", f"cf{j + 1:02d}"]
    assert [d["drone"] for d in safety["per_drone"]] == [f"cf{k:02d}" for k in range(1, 26)]
    assert [d["drone_index"] for d in safety["per_drone"]] == list(range(25))


def test_plan_writes_a_complete_plan_directory(cli, planned: Path) -> None:
    manifest = json.loads((planned / "manifest.json").read_text())
    assert manifest["safe"] is True and manifest["drones"] == 25
    for name in (
        "plan.npz",
        "safety.json",
        "safety.md",
        "show.yaml",
        "figures/separation.png",
        "figures/dynamics.png",
        "figures/assignments.png",
    ):
        assert (planned / name).is_file(), name
    safety = json.loads((planned / "safety.json").read_text())
    assert safety["safe"] is True and safety["min_separation"] >= 1.0
    assert not list(planned.parent.glob(".*tmp*")), "no temporary directory is left behind"


def test_existing_output_is_not_clobbered(cli, planned: Path) -> None:
    before = (planned / "plan.npz").read_bytes()
    code, text = cli("plan", str(EXAMPLES / "mixed-show.yaml"), "-o", str(planned))
    assert code == 2 and "--overwrite" in text
    assert (planned / "plan.npz").read_bytes() == before
    # A directory that is not an earlier plan is never replaced, even with --overwrite.
    foreign = planned.parent / "notes"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep me")
    code, text = cli("plan", str(EXAMPLES / "mixed-show.yaml"), "-o", str(foreign), "--overwrite")
    assert code == 2 and (foreign / "mine.txt").read_text() == "keep me"


def test_plans_are_byte_identical(cli, planned: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    code, _ = cli("plan", str(EXAMPLES / "mixed-show.yaml"), "-o", str(again), "--workers", "1")
    assert code == 0
    for name in ("plan.npz", "safety.json", "manifest.json"):
        assert (again / name).read_bytes() == (planned / name).read_bytes(), name


@pytest.mark.parametrize("fmt", ["crazyswarm", "setpoints", "skyc"])
def test_export_each_format(cli, planned: Path, fmt: str, tmp_path: Path) -> None:
    dest = tmp_path / (f"show.{fmt}" if fmt == "skyc" else fmt)
    code, text = cli("export", str(planned), "--format", fmt, "-o", str(dest))
    assert code == 0, text
    if fmt == "crazyswarm":
        csvs = sorted(dest.glob("*.csv"))
        assert len(csvs) >= 25 and (dest / "crazyflies.yaml").is_file() and (dest / "fly.py").is_file()
        header = csvs[0].read_text().splitlines()[0].split(",")
        assert len(header) == 33 and header[0] == "duration"
        cfg = yaml.safe_load((dest / "crazyflies.yaml").read_text())
        assert cfg["fileversion"] == 3
        assert all(t["motion_capture"]["tracking"] == "librigidbodytracker" for t in cfg["robot_types"].values())
        dry = subprocess.run([sys.executable, str(dest / "fly.py"), "--dry-run"], capture_output=True, text=True,
                             check=False)
        assert dry.returncode == 0 and "all/start_trajectory(" in dry.stdout and "/land(" in dry.stdout
    elif fmt == "setpoints":
        data = np.load(dest / "setpoints.npz")
        assert data["position"].shape[1:] == (25, 3)
        assert data["omega"].shape[1:] == (25, 3) and data["desired_position"].shape[1:] == (25, 3)
        assert (dest / "stream.py").is_file()
    else:
        with zipfile.ZipFile(dest) as z:
            show = json.loads(z.read("show.json"))
        assert len(show["swarm"]["drones"]) == 25
        # the default plays in Skybrush Viewer / Live: at most 2 control points per segment
        assert show["meta"]["bezierDegree"] == 3
        assert all(len(p[2]) <= 2 for d in show["swarm"]["drones"] for p in d["settings"]["trajectory"]["points"])
    code, text = cli("export", str(planned), "--format", fmt, "-o", str(dest))
    assert code == 2 and "--overwrite" in text


def test_unknown_format_and_missing_plan(cli, tmp_path: Path, planned: Path) -> None:
    assert cli("export", str(planned), "--format", "kml")[0] == 2
    code, text = cli("export", str(tmp_path / "nothing"), "--format", "skyc")
    assert code == 2 and "plan" in text


UNSAFE = """
version: 1
drones: 4
space: {min: [-2, -2, 0], max: [2, 2, 2.5]}
collision: {radii: [0.28, 0.28, 0.85]}
limits: {max_velocity: 3.0, max_acceleration: 10.0}
sequence:
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [-1, -1, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
  - transition: {duration: 0.3}
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [1, 1, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
"""


def test_unsafe_show_exits_3_names_the_problem_and_writes_no_flight_files(cli, tmp_path: Path) -> None:
    show = tmp_path / "short.yaml"
    show.write_text(UNSAFE)
    out = tmp_path / "plan"
    code, text = cli("plan", str(show), "-o", str(out))
    assert code == 3, text
    assert "UNSAFE" in text and "transition-1" in text
    report = json.loads((out / "safety.json").read_text())
    assert report["safe"] is False and report["violations"]
    assert not (out / "exports").exists()
    code, text = cli("export", str(out), "--format", "crazyswarm")
    assert code == 3 and "--force" in text and not (out / "exports").exists()
    code, text = cli("export", str(out), "--format", "crazyswarm", "--force")
    assert code == 0 and "UNVERIFIED" in text
    assert (out / "exports" / "crazyswarm" / "UNVERIFIED").exists()


def test_view_writes_a_self_contained_viewer(cli, planned: Path) -> None:
    code, text = cli("view", str(planned))
    assert code == 0, text
    html = (planned / "viewer.html").read_text()
    assert "swarmchoreoViewer" in html and "<script" in html
    assert not re.search(r"<script[^>]*\bsrc=", html), "plotly.js must be inlined (works offline)"


def test_identify_from_a_flight_log(cli, tmp_path: Path) -> None:
    t = np.arange(0, 20, 0.01)
    rows = ["t,drone,x_d,y_d,z_d,x,y,z"]
    for tv in t:
        xd = 0.2 * np.sin(2 * np.pi * 0.5 * tv)
        x = 0.1 * np.sin(2 * np.pi * 0.5 * tv - np.pi / 4)
        rows.append(f"{tv:.2f},0,{xd:.6f},0,1,{x:.6f},0,1")
    log = tmp_path / "flight.csv"
    log.write_text("\n".join(rows) + "\n")
    out = tmp_path / "response.csv"
    code, text = cli("identify", "--log", str(log), "-o", str(out))
    assert code == 0, text
    assert out.is_file() and out.with_suffix(".png").is_file()
    from swarmchoreo.sync import FrequencyResponse

    resp = FrequencyResponse.from_csv(out)
    f = np.broadcast_to(resp.frequencies_hz, resp.gain.shape)[0]
    ok = np.isfinite(resp.gain[0])
    assert f[ok] == pytest.approx([0.5], rel=1e-3)
    assert resp.gain[0][ok] == pytest.approx([0.5], rel=1e-3)
    assert np.degrees(resp.phase[0][ok]) == pytest.approx([-45.0], abs=0.2)
    # A log with a gap is refused with its line.
    lines = log.read_text().splitlines()
    del lines[500:700]
    log.write_text("\n".join(lines) + "\n")
    code, text = cli("identify", "--log", str(log), "-o", str(tmp_path / "r2.csv"))
    assert code == 2 and "flight.csv" in text and not (tmp_path / "r2.csv").exists()


@pytest.mark.slow
def test_demo_runs_end_to_end(cli, tmp_path: Path) -> None:
    out = tmp_path / "demo"
    code, text = cli("demo", "-o", str(out))
    assert code == 0, text
    for name in ("exports/crazyswarm/fly.py", "exports/setpoints/setpoints.npz", "viewer.html", "safety.md"):
        assert (out / name).exists(), name
    report = json.loads((out / "safety.json").read_text())
    assert report["safe"] and report["n_drones"] == 25 and report["peak_speed"] >= 2.5


COLLIDING = UNSAFE.replace("transition: {duration: 0.3}", "transition: {duration: 4}").replace(
    "size: [1.6, 1.6], center: [1, 1, 1.2]}\n      modes: [{mu: [1, 1], sin: [0, 0, 0.1]",
    "size: [0.2, 0.2], center: [1, 1, 1.2]}\n      modes: [{mu: [1, 1], sin: [0, 0, 0.1]",
)


def test_primitive_putting_drones_together_exits_3_and_names_them(cli, tmp_path: Path) -> None:
    show = tmp_path / "crowded.yaml"
    show.write_text(COLLIDING)
    out = tmp_path / "plan"
    code, text = cli("plan", str(show), "-o", str(out))
    assert code == 3, text
    report = json.loads((out / "safety.json").read_text())
    seps = [v for v in report["violations"] if v["kind"] == "separation"]
    assert any(v["message"].startswith("wave-2:") and len(v["drones"]) == 2 for v in seps), seps
    assert not (out / "exports").exists()


def test_simulate_flies_the_plan_and_reports_tracking(cli, planned: Path) -> None:
    code, text = cli("simulate", str(planned))
    assert code == 0, text
    # piped: one line per stage, then a line per sync mode (the plan's mode compared with none)
    assert "simulating (sync none) ..." in text and "simulating (sync full) ..." in text
    assert re.search(r"sync full\s*: RMS tracking error [\d.]+ cm on primitives", text), text
    assert re.search(r"simulated min separation [\d.]+ \(cf\d\d and cf\d\d\)", text), text
    doc = json.loads((planned / "simulation" / "tracking.json").read_text())
    assert [r["sync"] for r in doc["runs"]] == ["none", "full"]
    none, prim = (r["rms"]["primitives"] for r in doc["runs"])
    assert prim < 0.5 * none  # the compensated command tracks the desired motion better
    code, text = cli("simulate", str(planned))
    assert code == 2 and "--overwrite" in text
    code, text = cli("simulate", str(planned), "--sync", "sideways")
    assert code == 2 and "unknown sync mode" in text
