"""The swarmchoreo command line: exit codes, messages on stderr, no tracebacks."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from swarmchoreo import cli
from swarmchoreo.cli import ExitCode, app

ROOT = Path(__file__).parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.yaml"))
EXE = Path(sys.executable).parent / "swarmchoreo"

SHOW = """version: 1
name: tmp
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - wave:
      name: crossing
      duration: 10
      layout: {type: grid, rows: 2, cols: 2, size: [0.6, 0.6], center: [0, 0, 1.2]}
      surface: {size: [1.2, 1.2]}
      modes:
        - {mu: [2, 1], sin: [AX, 0, AZ], frequency: {hz: 0.25}}
"""


def write_show(tmp_path: Path, ax: float, az: float) -> Path:
    path = tmp_path / "show.yaml"
    path.write_text(SHOW.replace("AX", str(ax)).replace("AZ", str(az)))
    return path


def invoke(*args: str) -> object:
    return CliRunner().invoke(app, list(args))


def test_examples_exist() -> None:
    assert {p.name for p in EXAMPLES} >= {"paper-fig2-wave.yaml", "paper-fig3-helix.yaml", "mixed-show.yaml"}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_check_examples_pass(path: Path) -> None:
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 0, result.output
    assert "UNSAFE" not in result.stdout
    assert "safe" in result.stderr


def test_check_small_wave_is_safe(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", str(write_show(tmp_path, 0.05, 0.1))])
    assert result.exit_code == ExitCode.OK == 0, result.output
    assert "crossing" in result.stdout and "ok" in result.stdout


def test_check_colliding_wave_exits_3(tmp_path: Path) -> None:
    # the (2, 1) mode moves the two columns in opposite x directions by 0.5 * sin(pi/4) each: they cross
    result = CliRunner().invoke(app, ["check", str(write_show(tmp_path, 0.5, 0.0))])
    assert result.exit_code == ExitCode.UNSAFE == 3, result.output
    assert "UNSAFE" in result.stdout
    assert re.search(r"crossing: cf0[1-4] and cf0[1-4]: separation", result.stdout)  # named as exported
    assert not re.search(r"drones? \d", result.stdout)
    assert "UNSAFE" in result.stderr and "crossing" in result.stderr
    assert "Traceback" not in result.output


def test_check_leaving_the_space_exits_3(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", str(write_show(tmp_path, 0.0, 2.0))])
    assert result.exit_code == 3, result.output
    assert "UNSAFE" in result.stdout


def test_check_json(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", "--json", str(write_show(tmp_path, 0.5, 0.0))])
    assert result.exit_code == 3
    doc = json.loads(result.stdout)
    assert doc["safe"] is False and doc["drones"] == 4
    (row,) = doc["primitives"]
    assert row["name"] == "crossing" and row["safe"] is False and row["min_separation"] < 1
    assert row["frequencies_hz"] == pytest.approx([0.25])
    assert [s["kind"] for s in doc["timeline"]] == ["primitive"]
    names = [f"cf0{k}" for k in range(1, 5)]
    assert set(row["closest_pair"]) <= set(names)
    assert row["closest_pair"] == [names[i] for i in row["closest_pair_indices"]]
    sep = next(v for v in row["violations"] if v["kind"] == "separation")
    assert set(sep) >= {"kind", "axis", "drones", "drone_indices", "time", "value", "limit", "measured", "message"}
    assert len(sep["drones"]) == 2 and set(sep["drones"]) <= set(names)
    assert sep["drones"] == [names[i] for i in sep["drone_indices"]]
    assert sep["axis"] is None and sep["limit"] == 1.0 and sep["value"] < 1.0 and 0.0 <= sep["time"] <= 10.0
    assert isinstance(sep["measured"], bool)
    assert sep["message"].startswith(f"{sep['drones'][0]} and {sep['drones'][1]}: separation")


def test_check_json_box_violation_has_an_axis(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", "--json", str(write_show(tmp_path, 0.0, 2.0))])
    assert result.exit_code == 3
    (row,) = json.loads(result.stdout)["primitives"]
    box = next(v for v in row["violations"] if v["kind"] == "box")
    assert box["axis"] == "z" and len(box["drones"]) == 1 and box["drones"][0].startswith("cf0")
    assert box["limit"] == 0.0 and box["value"] < 0.0


def test_missing_file_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 2
    assert str(path) in result.stderr and "No such file" in result.stderr
    assert "Traceback" not in result.output


def test_directory_exits_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["check", str(tmp_path)])
    assert result.exit_code == 2
    assert str(tmp_path) in result.stderr
    assert "Traceback" not in result.output


def test_usage_error_exits_2() -> None:
    result = CliRunner().invoke(app, ["check"])
    assert result.exit_code == 2
    result = CliRunner().invoke(app, ["no-such-command"])
    assert result.exit_code == 2


def test_internal_error_is_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import swarmchoreo.show

    def boom(path: object) -> None:
        raise RuntimeError("something broke\nsecond line")

    monkeypatch.setattr(swarmchoreo.show, "load_show", boom)
    monkeypatch.delenv(cli.DEBUG_ENV, raising=False)
    result = CliRunner().invoke(app, ["check", str(tmp_path / "x.yaml")])
    assert result.exit_code == ExitCode.INTERNAL == 1
    assert "internal error: RuntimeError: something broke" in result.stderr
    assert "second line" not in result.stderr
    assert "Traceback" not in result.output
    monkeypatch.setenv(cli.DEBUG_ENV, "1")
    result = CliRunner().invoke(app, ["check", str(tmp_path / "x.yaml")])
    assert result.exit_code == 1
    assert "Traceback" in result.stderr


def test_keyboard_interrupt_exits_130(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import swarmchoreo.show

    def interrupted(path: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(swarmchoreo.show, "load_show", interrupted)
    result = CliRunner().invoke(app, ["check", str(tmp_path / "x.yaml")])
    assert result.exit_code == ExitCode.INTERRUPTED == 130
    assert "interrupted" in result.stderr


def test_run_maps_library_errors() -> None:
    from swarmchoreo.core.errors import PlanningError

    def fail() -> int:
        raise PlanningError("no feasible transition")

    with pytest.raises(cli.typer.Exit) as info:
        cli.run(fail)
    assert info.value.exit_code == 2
    with pytest.raises(cli.typer.Exit) as info:
        cli.run(lambda: ExitCode.UNSAFE)
    assert info.value.exit_code == 3


def test_preview_writes_pngs(tmp_path: Path) -> None:
    out = tmp_path / "figures"
    result = CliRunner().invoke(app, ["preview", str(ROOT / "examples" / "mixed-show.yaml"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 4
    assert [p.name for p in pngs] == [Path(line).name for line in result.stdout.split()]
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_preview_bad_show_exits_2(tmp_path: Path) -> None:
    bad = ROOT / "tests" / "data" / "bad_shows" / "09_mode_index_zero.yaml"
    result = CliRunner().invoke(app, ["preview", str(bad), "-o", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "mu[0]" in result.stderr
    assert not (tmp_path / "out").exists()


# -- the installed console script -------------------------------------------------------------------
@pytest.mark.skipif(not EXE.exists(), reason="console script not installed")
def test_console_script_exit_codes(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != cli.DEBUG_ENV}
    bad = ROOT / "tests" / "data" / "bad_shows" / "17_billion_laughs.yaml"
    proc = subprocess.run([str(EXE), "check", str(bad)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert f"{bad}:8:" in proc.stderr and "Traceback" not in proc.stderr + proc.stdout
    proc = subprocess.run([str(EXE), "check", str(write_show(tmp_path, 0.5, 0.0))], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 3
    proc = subprocess.run([str(EXE), "--help"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0 and "check" in proc.stdout and "preview" in proc.stdout


def test_cli_import_is_light() -> None:
    heavy = "('matplotlib', 'scipy', 'pydantic', 'yaml')"
    code = f"import sys, swarmchoreo.cli; print(sorted(m for m in {heavy} if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


@pytest.mark.parametrize("command", ["plan", "demo"])
def test_a_malformed_local_scheduler_exits_2_with_a_message(tmp_path: Path, command: str) -> None:
    args = [command, str(write_show(tmp_path, 0.05, 0.1))] if command == "plan" else [command]
    result = CliRunner().invoke(app, [*args, "-o", str(tmp_path / "out"), "--scheduler", "local:none"])
    assert result.exit_code == 2, result.output
    assert "local:K" in result.output and "Traceback" not in result.output
    assert not (tmp_path / "out" / "safety.json").exists()
