"""Every malformed show in tests/data/bad_shows/ is refused by the CLI with exit code 2 and a message
naming the file, the problem's location (field path and line) and no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

import swarmchoreo as sc
from swarmchoreo.cli import app

BAD = Path(__file__).parents[1] / "data" / "bad_shows"

# file -> (substring naming the field or, for whole-file problems, the problem; line number)
EXPECTED: dict[str, tuple[str, int]] = {
    "01_yaml_syntax.yaml": ("YAML syntax error", 11),
    "02_tab_indent.yaml": ("tabs", 9),
    "03_drones_string.yaml": ("drones", 3),
    "04_missing_limits.yaml": ("limits", 1),
    "05_unknown_key_duraton.yaml": ("sequence[0].wave.duraton", 9),
    "06_negative_duration.yaml": ("sequence[1].transition.duration", 13),
    "07_zero_duration.yaml": ("sequence[0].wave.duration", 9),
    "08_nan_amplitude.yaml": ("sequence[0].wave.modes[0].sin[2]", 12),
    "09_mode_index_zero.yaml": ("sequence[0].wave.modes[0].mu[0]", 12),
    "10_points_outside_surface.yaml": ("sequence[0].wave.layout", 10),
    "11_drone_count_mismatch.yaml": ("sequence[0].wave.layout", 10),
    "12_million_drones.yaml": ("drones", 3),
    "13_year_long.yaml": ("sequence[0].wave.duration", 9),
    "14_empty.yaml": ("empty", 1),
    "15_binary_garbage.yaml": ("not UTF-8", 1),
    "16_python_tag.yaml": ("name", 2),
    "17_billion_laughs.yaml": ("aliases", 8),
    "18_unknown_layout_type.yaml": ("sequence[0].wave.layout", 10),
    "19_consecutive_primitives.yaml": ("sequence[1]", 13),
    "20_beats_without_tempo.yaml": ("sequence[2].rotation.rate.beats", 18),
    "21_unsupported_version.yaml": ("version", 1),
    "22_duplicate_key.yaml": ("drones", 4),
    "23_top_level_list.yaml": ("top level", 1),
    "24_starts_with_transition.yaml": ("sequence[0]", 8),
    "25_vector_length.yaml": ("sequence[2].rotation.origin", 17),
    "26_bool_rows.yaml": ("sequence[0].wave.layout.rows", 10),
    "27_huge_frequency.yaml": ("sequence[0].wave.modes[0].frequency.hz", 12),
    "28_recursive_alias.yaml": ("recursive alias", 2),
    "29_deep_nesting.yaml": ("nested", 2),
    "30_string_number.yaml": ("limits.max_velocity", 6),
    "31_unknown_entry_kind.yaml": ("sequence[0].wav", 8),
    "32_space_inverted.yaml": ("space.max", 4),
    "33_infinite_value.yaml": ("limits.max_acceleration", 6),
    "34_ends_with_transition.yaml": ("sequence[1]", 13),
    "35_home_count.yaml": ("home.n", 7),
    "36_missing_version.yaml": ("version", 1),
    "37_python_name_tag.yaml": ("drones", 3),
    "38_two_documents.yaml": ("single document", 7),
    "39_five_thousand_digits.yaml": ("drones", 3),
    "40_denormal_radius.yaml": ("collision.radii[1]", 5),
    "41_speed_frequency.yaml": ("sequence[0].wave.speed", 11),
}

# the words that must appear in the message (what the problem is)
PROBLEM: dict[str, str] = {
    "03_drones_string.yaml": "integer",
    "04_missing_limits.yaml": "missing",
    "05_unknown_key_duraton.yaml": "did you mean `duration`",
    "06_negative_duration.yaml": "> 0",
    "07_zero_duration.yaml": "> 0",
    "08_nan_amplitude.yaml": "finite",
    "09_mode_index_zero.yaml": ">= 1",
    "10_points_outside_surface.yaml": "outside the wave surface",
    "11_drone_count_mismatch.yaml": "4 drones",
    "12_million_drones.yaml": "10000",
    "13_year_long.yaml": "86400",
    "16_python_tag.yaml": "never execute code",
    "17_billion_laughs.yaml": "billion laughs",
    "18_unknown_layout_type.yaml": "did you mean `grid`",
    "19_consecutive_primitives.yaml": "transition",
    "20_beats_without_tempo.yaml": "tempo",
    "21_unsupported_version.yaml": "version 2",
    "22_duplicate_key.yaml": "duplicate",
    "25_vector_length.yaml": "exactly 3",
    "27_huge_frequency.yaml": "20",
    "31_unknown_entry_kind.yaml": "did you mean `wave`",
    "33_infinite_value.yaml": "finite",
    "35_home_count.yaml": "4 drones",
    "37_python_name_tag.yaml": "never execute code",
    "39_five_thousand_digits.yaml": "5000 characters",
    "40_denormal_radius.yaml": ">= 0.001",
    "41_speed_frequency.yaml": "353.6 Hz is above the 20 Hz limit",
}


def test_corpus_is_complete() -> None:
    files = sorted(p.name for p in BAD.iterdir())
    assert files == sorted(EXPECTED)
    assert len(files) >= 20


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_cli_refuses_bad_show(name: str) -> None:
    path = BAD / name
    result = CliRunner().invoke(app, ["check", str(path)])
    field, line = EXPECTED[name]
    assert result.exit_code == 2, result.output
    err = result.stderr
    assert f"{path}:{line}:" in err
    assert field in err
    if name in PROBLEM:
        assert PROBLEM[name] in err
    assert "Traceback" not in result.output
    assert result.stdout == ""


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_load_show_raises_located_error(name: str) -> None:
    path = BAD / name
    with pytest.raises(sc.ShowFileError) as info:
        sc.load_show(path)
    err = info.value
    field, line = EXPECTED[name]
    assert err.file == str(path)
    assert err.line == line
    assert field in str(err)
    assert isinstance(err, ValueError)


def test_unknown_key_hint_names_the_valid_key() -> None:
    with pytest.raises(sc.ShowFileError) as info:
        sc.load_show(BAD / "05_unknown_key_duraton.yaml")
    assert info.value.field == "sequence[0].wave.duraton"
    assert info.value.hint is not None and "`duration`" in info.value.hint


@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
def test_check_refuses_non_regular_files_at_once(kind: str, tmp_path: Path) -> None:
    """A FIFO without a writer used to block `check` forever; devices and directories are refused too."""
    import os
    import subprocess
    import sys

    if kind == "fifo":
        if not hasattr(os, "mkfifo"):
            pytest.skip("no FIFOs on this platform")
        path = tmp_path / "show.yaml"
        os.mkfifo(path)
        word = "FIFO"
    elif kind == "directory":
        path = tmp_path / "show.yaml"
        path.mkdir()
        word = "directory"
    else:
        path = Path(os.devnull)
        if not path.exists() or os.name == "nt":
            pytest.skip("no device file")
        word = "device"
    proc = subprocess.run(
        [sys.executable, "-m", "swarmchoreo.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert proc.returncode == 2, proc.stderr
    assert f"{path}: a {word}" in proc.stderr and "not a show file" in proc.stderr
    assert "Traceback" not in proc.stderr
