"""The export workflow hands each consumer what it flies: the setpoint path the command was
compensated for, the Bezier degree the player takes, and the show's song."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest

from swarmchoreo.core.errors import ExportError
from swarmchoreo.workflows import plan_and_prove
from swarmchoreo.workflows.export import export, export_choreography

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SHOW = """
version: 1
name: hop
drones: 4
space: {min: [-2.0, -2.0, 0.0], max: [2.0, 2.0, 2.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 2.0, max_acceleration: 6.0, max_tilt_deg: 35}
home: auto
sequence:
  - wave:
      name: bob
      duration: 5
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}
"""


def test_a_command_compensated_for_position_setpoints_is_not_exported_for_full_feed_forward(tmp_path: Path) -> None:
    src = tmp_path / "hop.yaml"
    src.write_text(SHOW)
    planned = plan_and_prove(src, sync="primitives", setpoints="position", flown=0)
    assert planned.safe and planned.choreography.setpoints.value == "position"
    for fmt in ("crazyswarm", "skyc", "setpoints"):
        with pytest.raises(ExportError, match=r"compensated for position setpoints.*--setpoints full"):
            export_choreography(planned.choreography, fmt, tmp_path / f"out-{fmt}", unverified=False)
        assert not (tmp_path / f"out-{fmt}").exists()
    # uncompensated, the command is the desired motion: any consumer may fly it
    none = plan_and_prove(src, sync="none", setpoints="position", flown=0)
    export_choreography(none.choreography, "setpoints", tmp_path / "none", unverified=False)
    manifest = json.loads((tmp_path / "none" / "manifest.json").read_text())
    assert manifest["consumer_setpoints"] == "full"


def test_the_skyc_degree_is_chosen_on_the_command_line(cli, tmp_path: Path) -> None:
    src = tmp_path / "hop.yaml"
    src.write_text(SHOW)
    code, text = cli("plan", str(src), "-o", str(tmp_path / "plan"), "--flown", "1")
    assert code == 0, text
    assert "flown in 1 simulated runs" in text
    for degree, points in ((2, 1), (3, 2)):
        out = tmp_path / f"d{degree}.skyc"
        code, text = cli("export", str(tmp_path / "plan"), "--format", "skyc", "--bezier-degree", str(degree),
                         "-o", str(out))
        assert code == 0, text
        show = json.loads(zipfile.ZipFile(out).read("show.json"))
        points_per_segment = {len(p[2]) for d in show["swarm"]["drones"] for p in d["settings"]["trajectory"]["points"]
                              if len(p) > 2}
        assert points_per_segment <= {0, points}, points_per_segment
    code, text = cli("export", str(tmp_path / "plan"), "--format", "skyc", "--bezier-degree", "5",
                     "-o", str(tmp_path / "d5.skyc"))
    assert code == 2 and "bezier_degree must be 2, 3 or 7" in text and not (tmp_path / "d5.skyc").exists()


def test_the_song_of_a_plan_travels_into_the_skyc(tmp_path: Path) -> None:
    plan_and_prove(EXAMPLES / "music-show.yaml", out=tmp_path / "plan", flown=0)
    done = export(tmp_path / "plan", "skyc", out=tmp_path / "music.skyc")
    assert not done.refused
    archive = zipfile.ZipFile(tmp_path / "music.skyc")
    assert "media/drums-120.ogg" in archive.namelist()
    assert archive.read("media/drums-120.ogg") == (EXAMPLES / "drums-120.ogg").read_bytes()
    media = json.loads(archive.read("show.json"))["media"]
    assert media["audio"]["url"] == "media/drums-120.ogg"
