"""A show file written by someone else: its names stay data.

The show's name (and its segments' names) is free text from the show file. It must never become a
path outside the output (``name: ../../../evil``, an absolute path), code in a generated script
(a quote that closes a string literal, ``\"\"\"`` that closes a docstring, a placeholder token that a
second substitution pass would expand), a second line of a YAML or log comment, or HTML in a
markdown report. Every test here fails on an exporter that pastes the name as it is.
"""

from __future__ import annotations

import ast
import dataclasses
import html
import json
import py_compile
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

import swarmchoreo as sc
from swarmchoreo.choreography import Choreography
from swarmchoreo.choreography.flown import FlownCheck, FlownRun, FlownSegment
from swarmchoreo.core.text import markdown_text
from swarmchoreo.core.types import drone_names
from swarmchoreo.export import write_cflib, write_crazyswarm, write_setpoints, write_skyc
from swarmchoreo.io.planfile import write_plan
from swarmchoreo.report.rehearsal import rehearsal_markdown
from swarmchoreo.report.tracking import tracking_markdown, write_tracking_report
from swarmchoreo.report.viewer import write_viewer
from swarmchoreo.show import loads_show
from swarmchoreo.sim.tracking import simulate_show
from swarmchoreo.sync.flightlog import read_flight_log
from swarmchoreo.workflows.export import ExportFormat, export

ABSOLUTE = "<absolute>"  # replaced by an absolute path into the test's tmp_path
HOSTILE = [
    pytest.param(ABSOLUTE, id="absolute-path"),
    pytest.param("../../../evil", id="parent-path"),
    pytest.param('x" + str(__import__("os").system("touch PWNED")) + "', id="string-breakout"),
    pytest.param('a"""b', id="docstring-breakout"),
    pytest.param("line\nbreak: yes", id="newline"),
    pytest.param("</script><script>alert(1)</script>", id="html"),
    pytest.param("@UNVERIFIED@ \\ '''", id="placeholder-backslash"),
]

SHOW = """
version: 1
name: @NAME@
drones: 4
space: {min: [-2.0, -2.0, 0.0], max: [2.0, 2.0, 2.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 2.0, max_acceleration: 6.0, max_tilt_deg: 35}
home: auto
sequence:
  - wave:
      name: @SEGMENT@
      duration: 2
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}
"""


@pytest.fixture
def hostile(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    name = str(request.param)
    return str(tmp_path / "abs" / "absname") if name == ABSOLUTE else name


def show_text(name: str, segment: str = "bob") -> str:
    """The show above with ``name`` and ``segment`` as YAML strings (JSON strings are YAML)."""
    return SHOW.replace("@NAME@", json.dumps(name)).replace("@SEGMENT@", json.dumps(segment))


def files_under(root: Path) -> set[Path]:
    return {p.resolve() for p in root.rglob("*")}


def assert_inside(paths: set[Path], root: Path) -> None:
    outside = sorted(str(p) for p in paths if not p.resolve().is_relative_to(root.resolve()))
    assert not outside, f"written outside {root}: {outside}"


def constant(script: Path, key: str) -> object:
    """The value of the module constant ``key`` of ``script`` (assigned once, a literal)."""
    tree = ast.parse(script.read_text(encoding="utf-8"))
    values = [node.value for node in tree.body if isinstance(node, ast.Assign)
              and any(isinstance(t, ast.Name) and t.id == key for t in node.targets)]
    assert len(values) == 1
    return ast.literal_eval(values[0])


def script_title(script: Path, scratch: Path, name: str) -> object:
    """The generated script compiles (byte code into ``scratch``), the name is not in its docstring
    and its ``TITLE`` constant is returned."""
    scratch.mkdir(exist_ok=True)
    py_compile.compile(str(script), cfile=str(scratch / f"{script.stem}.pyc"), doraise=True)
    doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
    assert name not in doc
    return constant(script, "TITLE")


def check_yaml(path: Path, names: list[str], title: str) -> None:
    text = path.read_text(encoding="utf-8")
    cfg = yaml.safe_load(text)
    assert set(cfg) == {"fileversion", "robots", "robot_types", "all"}  # no key smuggled in by the name
    assert list(cfg["robots"]) == names
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert len(header) == 7 and text.splitlines()[:7] == header  # the name did not add or break a line
    assert " ".join(title.split()) in header[0]


def run_dry(script: Path, run_dir: Path, tmp_root: Path, name: str) -> None:
    """``python SCRIPT --dry-run --log L.csv`` in a fresh directory: exits 0, runs no code of the
    name and writes a log whose comment is one line that ``read_flight_log`` reads."""
    run_dir.mkdir()
    proc = subprocess.run([sys.executable, str(script), "--dry-run", "--log", "L.csv"], cwd=run_dir,
                          capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert not list(tmp_root.rglob("PWNED"))
    lines = (run_dir / "L.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("# flight log of ") and lines[1] == "t,drone,x_d,y_d,z_d,x,y,z"
    assert " ".join(name.split()) in lines[0]
    log = read_flight_log(run_dir / "L.csv")
    assert [r.drone for r in log.records] == drone_names(4)


@pytest.mark.parametrize("hostile", HOSTILE, indirect=True)
def test_the_writers_keep_a_hostile_name_as_data(fakes, tmp_path: Path, hostile: str) -> None:
    choreo = fakes.wave_show(2, 6.0)
    choreo.name = hostile
    out = tmp_path / "out"
    out.mkdir()
    before = files_under(tmp_path)
    cs = write_crazyswarm(choreo, out / "cs")
    sp = write_setpoints(choreo, out / "sp", rate_hz=20.0)
    sk = write_skyc(choreo, out / "show.skyc")
    cl = write_cflib(choreo, out / "cflib")
    assert_inside(files_under(tmp_path) - before, out)
    assert_inside({*cs.files, sp.manifest, sk.path, *cl.files}, out)
    assert not (tmp_path / "abs").exists() and not (tmp_path / "PWNED").exists()

    assert sp.script is not None
    run_dry(cs.script, tmp_path / "run-fly", tmp_path, hostile)
    run_dry(sp.script, tmp_path / "run-stream", tmp_path, hostile)
    run_dry(cl.script, tmp_path / "run-cflib", tmp_path, hostile)
    # fly_cflib.py reads the name from show.json, as data: it is nowhere in the script
    assert hostile not in cl.script.read_text(encoding="utf-8")
    assert json.loads((cl.out_dir / "show.json").read_text(encoding="utf-8"))["title"] == hostile
    check_yaml(cs.config, drone_names(4), hostile)
    assert script_title(cs.script, tmp_path / "pyc", hostile) == hostile
    assert script_title(sp.script, tmp_path / "pyc", hostile) == hostile
    # the display name stays the free text it is, through json
    assert json.loads(cs.manifest.read_text())["choreography"] == hostile
    assert json.loads(sp.manifest.read_text())["choreography"] == hostile
    assert json.loads(zipfile.ZipFile(sk.path).read("show.json"))["meta"]["title"] == hostile


@pytest.mark.parametrize("hostile", HOSTILE, indirect=True)
def test_the_export_workflow_names_its_outputs_inside_exports(tmp_path: Path, hostile: str) -> None:
    (tmp_path / "a" / "b").mkdir(parents=True)
    src = tmp_path / "show.yaml"
    src.write_text(show_text(hostile), encoding="utf-8")
    plan = tmp_path / "a" / "b" / "plan"  # ../../../ from plan/exports is still inside tmp_path
    # a plan directory as `swarmchoreo plan` writes it, without the figures (matplotlib is the slow part)
    choreo = sc.plan_show(dataclasses.replace(loads_show(src.read_text(encoding="utf-8"), file=str(src)),
                                              sync_mode="none"))
    report = choreo.verify()
    assert report.safe and choreo.name == hostile
    write_plan(choreo, plan, report=report, show_source=src)
    exports = plan / "exports"
    before = files_under(tmp_path)
    done = {fmt: export(plan, fmt) for fmt in ExportFormat}
    assert_inside(files_under(tmp_path) - before, exports)
    for fmt, result in done.items():
        assert not result.refused and result.path is not None
        assert result.path.resolve().parent == exports.resolve(), (fmt, result.path)
    skyc = done[ExportFormat.SKYC].path
    assert skyc is not None and skyc.suffix == ".skyc" and not skyc.name.startswith(".")
    assert not (tmp_path / "abs").exists() and not (tmp_path / "a" / "evil.skyc").exists()

    cs, sp = exports / "crazyswarm", exports / "setpoints"
    check_yaml(cs / "crazyflies.yaml", drone_names(4), hostile)
    assert script_title(cs / "fly.py", tmp_path / "pyc", hostile) == hostile
    assert script_title(sp / "stream.py", tmp_path / "pyc", hostile) == hostile
    assert json.loads(zipfile.ZipFile(skyc).read("show.json"))["meta"]["title"] == hostile


def test_a_name_holding_a_placeholder_is_substituted_once(fakes, tmp_path: Path) -> None:
    choreo = fakes.wave_show(2, 6.0)
    choreo.name = "@UNVERIFIED@ @TITLE@ @START_POSITIONS@ @SHARED_LOG@"
    cs = write_crazyswarm(choreo, tmp_path / "cs", unverified=True)
    sp = write_setpoints(choreo, tmp_path / "sp", rate_hz=20.0)
    for script in (cs.script, sp.script):
        assert script is not None
        assert script_title(script, tmp_path / "pyc", choreo.name) == choreo.name
        assert script.read_text(encoding="utf-8").count("def one_line(") == 1  # @SHARED_LOG@ inserted once
        assert constant(script, "UNVERIFIED") is (script == cs.script)


def test_a_song_file_name_stays_inside_media(fakes, tmp_path: Path) -> None:
    song = tmp_path / "..\\..\\evil song?.ogg"
    song.write_bytes(b"OggS")
    sk = write_skyc(fakes.wave_show(2, 6.0), tmp_path / "show.skyc", music=song)
    archive = zipfile.ZipFile(sk.path)
    assert sorted(archive.namelist()) == ["media/evil_song.ogg", "show.json"]
    assert json.loads(archive.read("show.json"))["media"]["audio"]["url"] == "media/evil_song.ogg"


# -- markdown and HTML --------------------------------------------------------------------------------------


def assert_inert_markdown(text: str, name: str) -> None:
    assert "<script" not in text and "</script" not in text
    assert markdown_text(name) in text
    for line in text.splitlines():
        if line.startswith("|"):
            assert line.endswith("|"), line  # a name did not break a table row


@pytest.fixture(scope="module")
def tiny() -> Choreography:
    return sc.plan_show(dataclasses.replace(loads_show(show_text("tiny"), file="tiny.yaml"), sync_mode="none"))


def renamed(choreo: Choreography, name: str) -> Choreography:
    return Choreography(choreo.segments, limits=choreo.limits, collision=choreo.collision, name=name,
                        home=choreo.home, sync=choreo.sync, reference=choreo.reference,
                        command_limits=choreo.command_limits, setpoints=choreo.setpoints)


@pytest.mark.parametrize("hostile", HOSTILE, indirect=True)
def test_the_flown_section_escapes_segment_names(hostile: str) -> None:
    seg = FlownSegment(name=hostile, kind="primitive", rms=0.01, max=0.02)
    run = FlownRun(run=0, delay_range=(0.01, 0.02), min_separation=0.8, closest=(0, 1), time=1.0, segment=hostile,
                   segment_kind="primitive", box_excursion=0.0, box_drone=0, box_time=0.0, rms=0.01, max=0.02,
                   segments=(seg, FlownSegment(name="landing", kind="landing", rms=0.0, max=0.0)))
    check = FlownCheck(runs=(run,), setpoints="full", variation=0.1, delay_range=(0.01, 0.02), rate_hz=100.0,
                       n_drones=4, seed=0)
    text = "\n".join(check.markdown())
    assert_inert_markdown(text, hostile)
    assert f"**{markdown_text(hostile)}**" in text


@pytest.mark.parametrize("hostile", [*HOSTILE, pytest.param("$\\frac$ 50% _x_", id="mathtext")], indirect=True)
def test_the_tracking_report_escapes_names(tiny: Choreography, tmp_path: Path, hostile: str) -> None:
    base = simulate_show(tiny, seed=0)
    sim = dataclasses.replace(base, name=hostile,
                              segments=tuple(dataclasses.replace(s, name=hostile) for s in base.segments),
                              phasors=tuple(dataclasses.replace(p, primitive=hostile) for p in base.phasors),
                              metadata={**base.metadata, "response": hostile})
    text = tracking_markdown([sim])
    assert_inert_markdown(text, hostile)
    assert text.splitlines()[0] == f"# Tracking: {markdown_text(hostile)}"
    # the figures draw the name as text (no mathtext to fail on); every file inside the report dir
    paths = write_tracking_report(sim, tmp_path / "report")
    assert_inside(set(paths), tmp_path / "report")
    assert "<script" not in (tmp_path / "report" / "tracking.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("hostile", HOSTILE, indirect=True)
def test_the_rehearsal_report_escapes_the_log_and_the_drones(hostile: str) -> None:
    upd = SimpleNamespace(drone=hostile, worst=lambda band_hz, after=False: (0.01, 2.0),
                          steady_before=np.zeros(3), steady_after=np.zeros(3), bands=(), unexcited=("z",))
    step = SimpleNamespace(gain=0.5, drones=(upd,))
    rehearsal = SimpleNamespace(log=f"/logs/{hostile}/L.csv", offset=0.0, step=step,
                                tracking=(SimpleNamespace(rms_error=0.01),))
    text = rehearsal_markdown(rehearsal, {hostile: "figures/response-cf01.png"})  # type: ignore[arg-type]
    assert_inert_markdown(text, hostile)
    assert markdown_text(f"/logs/{hostile}/L.csv") in text


@pytest.mark.parametrize("hostile", HOSTILE, indirect=True)
def test_the_viewer_keeps_a_hostile_name_inert(tiny: Choreography, tmp_path: Path, hostile: str) -> None:
    path = write_viewer(renamed(tiny, hostile), tmp_path / "viewer.html")
    page = path.read_text(encoding="utf-8")
    assert page.count("<script") == 2 and page.count("</script>") == 2  # the page's own data and code
    assert "<script>alert" not in page
    heading = page.split("<h1>", 1)[1].split("</h1>", 1)[0]
    assert "<" not in heading and heading.startswith(html.escape(hostile) + ": 4 drones")


def test_a_preview_draws_a_name_with_dollars_as_text(tmp_path: Path) -> None:
    """A primitive named like mathtext (``$\\frac$``) is drawn as text; matplotlib would fail to parse it."""
    pts = sc.layouts.grid(rows=2, cols=2, size=(2.0, 2.0), center=(0.0, 0.0, 1.0))
    mp = sc.surface_wave(pts, size=(4.0, 4.0), origin=(-2.0, -2.0), modes=[sc.WaveMode(mu=(1, 1), sin_amplitude=(
        0.0, 0.0, 0.1))], speed=1.0, start=0.0, end=4.0, name="$\\frac$ </script>")
    [path] = sc.report.preview_show([mp], tmp_path / "previews")
    assert path.parent == tmp_path / "previews" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
