"""Outputs that respect the user: every command that writes refuses an existing output without
--overwrite (exit 2, before the work), --overwrite says what it replaces and replaces only earlier
swarmchoreo outputs, and temporaries of killed runs are cleaned up by the next write."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

SHOW = """\
version: 1
name: small
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
  - transition: {duration: 2}
  - wave:
      duration: 8
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0.5, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
"""

def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture(scope="module")
def show(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("show") / "small.yaml"
    path.write_text(SHOW)
    return path


@pytest.fixture(scope="module")
def planned(cli, show: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plans") / "small"
    code, text = cli("plan", str(show), "-o", str(out), "--workers", "1")
    assert code == 0, text
    return out


def test_overwrite_of_a_web_app_with_a_manifest_json_is_refused(cli, show: Path, tmp_path: Path) -> None:
    app_dir = tmp_path / "webapp"
    (app_dir / "src").mkdir(parents=True)
    (app_dir / "index.html").write_text("<html>")
    (app_dir / "src" / "app.js").write_text("code")
    (app_dir / "manifest.json").write_text('{"name": "My App", "start_url": "/index.html"}')
    code, text = cli("plan", str(show), "-o", str(app_dir), "--overwrite")
    assert code == 2, text
    assert "does not look like an earlier export" in text
    assert (app_dir / "index.html").read_text() == "<html>" and (app_dir / "src" / "app.js").read_text() == "code"


def test_overwrite_says_what_it_replaces(cli, planned: Path, show: Path, tmp_path: Path) -> None:
    import shutil

    again = tmp_path / "again"
    shutil.copytree(planned, again)
    code, text = cli("plan", str(show), "-o", str(again), "--overwrite", "--workers", "1")
    assert code == 0, text
    assert f"replacing {again} (an earlier swarmchoreo-plan)" in text


def test_preview_refuses_existing_figures(cli, show: Path, tmp_path: Path) -> None:
    out = tmp_path / "figs"
    code, text = cli("preview", str(show), "-o", str(out))
    assert code == 0, text
    first = out / "01-wave-1.png"
    before = first.read_bytes()
    first.write_bytes(b"mine")
    code, text = cli("preview", str(show), "-o", str(out))
    assert code == 2 and "already exist" in text and "--overwrite" in text
    assert first.read_bytes() == b"mine"
    code, text = cli("preview", str(show), "-o", str(out), "--overwrite")
    assert code == 0 and first.read_bytes() == before


def test_identify_refuses_an_existing_bode_plot_before_identifying(cli, tmp_path: Path) -> None:
    out = tmp_path / "resp.csv"
    bode = tmp_path / "resp.png"
    bode.write_bytes(b"someone's figure")
    # The log does not exist: had the identification run first, the error would name it.
    code, text = cli("identify", "--log", str(tmp_path / "no-such-log.csv"), "-o", str(out))
    assert code == 2, text
    assert f"{bode} already exists" in text and "--overwrite" in text and "no-such-log" not in text
    assert bode.read_bytes() == b"someone's figure" and not out.exists()


def test_view_refuses_an_existing_viewer_and_cleans_killed_runs(cli, planned: Path) -> None:
    stale = planned / f".viewer.html.tmp-{dead_pid()}-0badc0de"
    stale.write_text("half a viewer")
    code, text = cli("view", str(planned))
    assert code == 0, text
    assert not stale.exists(), "the temporary of a killed run is cleaned by the next write"
    viewer = planned / "viewer.html"
    before = viewer.read_bytes()
    code, text = cli("view", str(planned))
    assert code == 2 and "viewer.html already exists" in text and "--overwrite" in text
    assert viewer.read_bytes() == before
    code, text = cli("view", str(planned), "--overwrite")
    assert code == 0 and f"replacing {viewer.resolve()}" in text


def test_simulate_refuses_an_existing_report_before_flying(cli, planned: Path) -> None:
    sim = planned / "simulation"
    sim.mkdir(exist_ok=True)
    (sim / "tracking.md").write_text("an earlier report")
    code, text = cli("simulate", str(planned))
    assert code == 2, text
    assert "simulation already exists" in text and "--overwrite" in text
    assert (sim / "tracking.md").read_text() == "an earlier report"


def test_export_refuses_an_existing_export_before_proving(cli, planned: Path, tmp_path: Path) -> None:
    dest = tmp_path / "show.skyc"
    dest.write_bytes(b"an earlier show")
    code, text = cli("export", str(planned), "--format", "skyc", "-o", str(dest))
    assert code == 2 and "already exists" in text and "--overwrite" in text
    assert dest.read_bytes() == b"an earlier show"
    code, text = cli("export", str(planned), "--format", "skyc", "-o", str(dest), "--overwrite")
    assert code == 0 and f"replacing {dest}" in text
    assert json.loads(__import__("zipfile").ZipFile(dest).read("show.json"))["version"] == 1
