"""Plan directories are evidence, not trust: `export`, `view` and `simulate` load a plan only when its
arrays, its show.yaml and its manifest belong together, and take the safety verdict from the proof run
again, never from the manifest's `safe` flag."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarmchoreo.core.errors import PlanFileError, PlanMismatchError, UnsafeError
from swarmchoreo.io.planfile import read_plan

SMALL = """\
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

# The transition is far too short: the plan is written, but it is not safe.
UNSAFE = SMALL.replace("transition: {duration: 2}", "transition: {duration: 0.3}").replace(
    "center: [0.5, 0, 1.2]", "center: [2, 0, 1.2]"
)

def _plan(cli, root: Path, text: str, name: str) -> Path:
    show = root / f"{name}.yaml"
    show.write_text(text)
    out = root / name
    code, output = cli("plan", str(show), "-o", str(out), "--workers", "1")
    assert code in (0, 3), output
    return out


@pytest.fixture(scope="module")
def planned(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _plan(cli, tmp_path_factory.mktemp("plans"), SMALL, "small")


@pytest.fixture(scope="module")
def unsafe_plan(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = _plan(cli, tmp_path_factory.mktemp("plans"), UNSAFE, "unsafe")
    assert json.loads((out / "manifest.json").read_text())["safe"] is False
    return out


def copy_plan(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def edit_plan(d: Path, edit: Callable[[dict[str, Any], dict[str, np.ndarray]], None], *, rehash: bool) -> None:
    """Rewrite d/plan.npz after ``edit(meta, arrays)``; with ``rehash`` also record its new sha256 in the
    manifest (as a careful forger, or a tool rewriting the plan, would)."""
    with np.load(d / "plan.npz") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["meta"].tobytes())
    edit(meta, arrays)
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    (d / "plan.npz").write_bytes(buf.getvalue())
    manifest = json.loads((d / "manifest.json").read_text())
    manifest["safe"] = True
    if rehash:
        manifest["sha256"]["plan.npz"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (d / "manifest.json").write_text(json.dumps(manifest))


def set_window(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    assert meta["segments"][-1]["window"] == [6.0, 14.0]
    meta["segments"][-1]["window"] = [6.0, 7.0]


def shrink_radii(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    meta["collision"] = [0.01, 0.01, 0.01]


def widen_box(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    meta["limits"]["box_max"] = [50.0, 50.0, 50.0]


def test_an_untouched_plan_exports_as_verified(cli, planned: Path, tmp_path: Path) -> None:
    code, text = cli("export", str(planned), "--format", "setpoints", "-o", str(tmp_path / "sp"))
    assert code == 0, text
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["unverified"] is False


def test_the_manifest_records_the_marker_and_the_hashes(cli, planned: Path) -> None:
    manifest = json.loads((planned / "manifest.json").read_text())
    assert manifest["format"] == "swarmchoreo-plan" and manifest["producer"] == "swarmchoreo"
    assert manifest["version"] == 2
    for name in ("plan.npz", "show.yaml"):
        assert manifest["sha256"][name] == hashlib.sha256((planned / name).read_bytes()).hexdigest()


@pytest.mark.parametrize("rehash", [False, True], ids=["stale-hash", "forged-hash"])
def test_a_shortened_window_is_refused_and_nothing_is_exported(
    cli, planned: Path, tmp_path: Path, rehash: bool
) -> None:
    d = copy_plan(planned, tmp_path / "plan")
    edit_plan(d, set_window, rehash=rehash)
    code, text = cli("export", str(d), "--format", "crazyswarm")
    assert code == 3, text
    assert "its trajectory window [6, 7] does not cover the span [6, 14]" in text and "'wave-2'" in text
    assert ("plan.npz differs" in text) is not rehash
    assert not (d / "exports").exists()
    code, text = cli("export", str(d), "--format", "crazyswarm", "--force")
    assert code == 3 and not (d / "exports").exists(), "--force never exports a plan whose files disagree"


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (shrink_radii, "collision radii: plan.npz has [0.01, 0.01, 0.01], show.yaml has [0.14, 0.14, 0.35]"),
        (widen_box, "limits.box_max: plan.npz has [50.0, 50.0, 50.0], show.yaml has [2.5, 2.5, 2.5]"),
    ],
    ids=["radii", "box"],
)
def test_limits_stored_in_the_plan_must_be_the_shows(
    cli, planned: Path, tmp_path: Path, edit: Any, expected: str
) -> None:
    d = copy_plan(planned, tmp_path / "plan")
    edit_plan(d, edit, rehash=True)
    code, text = cli("export", str(d), "--format", "skyc")
    assert code == 3, text
    assert expected in text
    assert not (d / "exports").exists()
    with pytest.raises(PlanMismatchError) as info:
        read_plan(d)
    assert isinstance(info.value, UnsafeError) and info.value.differences == (expected,)


def test_an_edited_show_file_is_refused(cli, planned: Path, tmp_path: Path) -> None:
    d = copy_plan(planned, tmp_path / "plan")
    show = d / "show.yaml"
    show.write_text(show.read_text().replace("radii: [0.14, 0.14, 0.35]", "radii: [0.1, 0.1, 0.35]"))
    code, text = cli("view", str(d))
    assert code == 3, text
    assert "show.yaml differs from the file the plan was written with (sha256 mismatch)" in text
    assert "collision radii: plan.npz has [0.14, 0.14, 0.35], show.yaml has [0.1, 0.1, 0.35]" in text
    assert not (d / "viewer.html").exists()


def test_the_verdict_is_the_proof_not_the_manifest_flag(cli, unsafe_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(unsafe_plan, tmp_path / "plan")
    manifest = json.loads((d / "manifest.json").read_text())
    manifest["safe"] = True  # the flag is not covered by any hash: it must simply not matter
    (d / "manifest.json").write_text(json.dumps(manifest))
    code, text = cli("export", str(d), "--format", "crazyswarm")
    assert code == 3, text
    assert "not proven safe" in text and not (d / "exports").exists()


def test_loaded_plans_carry_the_show_files_limits(cli, planned: Path) -> None:
    from swarmchoreo.show import load_show

    choreo = read_plan(planned)
    show = load_show(planned / "show.yaml")
    assert choreo.limits == show.limits and choreo.collision == show.collision
    assert [s.trajectory.end for s in choreo.segments] == [4.0, 6.0, 14.0]


def _truncate(d: Path) -> None:
    data = (d / "plan.npz").read_bytes()
    (d / "plan.npz").write_bytes(data[: len(data) // 2])


def _empty(d: Path) -> None:
    (d / "plan.npz").write_bytes(b"")


def _arrays(edit: Callable[[dict[str, np.ndarray]], None]) -> Callable[[Path], None]:
    return lambda d: edit_plan(d, lambda meta, arrays: edit(arrays), rehash=True)


def _meta(edit: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    return lambda d: edit_plan(d, lambda meta, arrays: edit(meta), rehash=True)


def _set(key: str, value: Any) -> Callable[[dict[str, np.ndarray]], None]:
    def edit(arrays: dict[str, np.ndarray]) -> None:
        arrays[key] = np.asarray(value)

    return edit


def _nan_center(arrays: dict[str, np.ndarray]) -> None:
    arrays["s2_center"] = arrays["s2_center"].copy()
    arrays["s2_center"][1, 2] = np.nan


MALFORMED: dict[str, tuple[Callable[[Path], None], str]] = {
    "truncated": (_truncate, "not a readable plan archive (truncated or damaged?)"),
    "empty": (_empty, "the file is empty"),
    "missing-key": (_arrays(lambda a: a.pop("s2_center")), "missing key 's2_center'"),
    "missing-meta-key": (_meta(lambda m: m.pop("collision")), "meta: missing key 'collision'"),
    "order-out-of-range": (_arrays(_set("s0_order", [0, 1, 2, 7])), "s0_order: drone index 7 at position 3 is out "
                           "of range 0..3"),
    "negative-index": (_arrays(_set("s1_assignment", [0, -1, 2, 3])), "s1_assignment: drone index -1 at position 1"),
    "duplicate-index": (_arrays(_set("s2_order", [0, 1, 1, 3])), "s2_order: not a permutation of the 4 drones "
                        "(index 1 appears 2 times)"),
    "float-index": (_arrays(_set("s0_order", [0.0, 1.0, 2.0, 3.0])), "s0_order: expected integer values"),
    "wrong-shape": (_arrays(_set("s2_center", np.zeros((4, 2)))), "s2_center: expected shape (4, 3), got (4, 2)"),
    "non-finite": (_arrays(_nan_center), "s2_center: contains non-finite values"),
    "bad-window": (_meta(lambda m: m["segments"][0].__setitem__("window", [4.0, 0.0])),
                   "meta.segments[0].window: expected finite start < end"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_plan_files_exit_2_naming_the_file_and_the_problem(
    cli, planned: Path, tmp_path: Path, case: str
) -> None:
    d = copy_plan(planned, tmp_path / "plan")
    damage, problem = MALFORMED[case]
    damage(d)
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 2, text
    assert f"{d / 'plan.npz'}: " in text and problem in " ".join(text.split())
    assert not (d / "exports").exists()
    with pytest.raises(PlanFileError):
        read_plan(d)


def test_a_version_1_plan_is_refused_with_a_way_out(cli, planned: Path, tmp_path: Path) -> None:
    d = copy_plan(planned, tmp_path / "plan")
    manifest = json.loads((d / "manifest.json").read_text())
    manifest["version"] = 1
    (d / "manifest.json").write_text(json.dumps(manifest))
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 2 and "plan format version 1" in text and "swarmchoreo plan" in text


def test_a_temporary_directory_is_never_a_plan(cli, planned: Path, tmp_path: Path) -> None:
    d = copy_plan(planned, tmp_path / ".demo-out.tmp-xyz")
    code, text = cli("view", str(d))
    assert code == 2, text
    assert "temporary directory" in text and not (d / "viewer.html").exists()


HOMED = """\
version: 1
name: homed
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
home: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0, 0, 0]}
sequence:
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [1.6, 1.6], center: [0, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.1], frequency: {hz: 0.5}}]
"""


def test_home_positions_must_be_the_show_files(cli, tmp_path: Path) -> None:
    planned = _plan(cli, tmp_path, HOMED, "homed")
    assert read_plan(planned).home is not None  # an untouched plan with takeoff and landing loads

    def move_home(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        arrays["home"] = arrays["home"] + np.array([0.0, 0.0, 0.5])

    d = copy_plan(planned, tmp_path / "moved")
    edit_plan(d, move_home, rehash=True)
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 3, text
    assert "home: the home positions in plan.npz are not the home slots of show.yaml" in text


def test_the_exit_code_comes_from_the_error_class_not_its_text() -> None:
    from swarmchoreo.cli import ExitCode, report
    from swarmchoreo.core.errors import ShowFileError

    assert report(PlanMismatchError("the files differ")) == ExitCode.UNSAFE
    assert report(UnsafeError("x")) == ExitCode.UNSAFE
    assert report(PlanFileError("tampered, unsafe, not proven safe")) == ExitCode.INVALID
    assert report(ShowFileError("UNSAFE unsafe tampered")) == ExitCode.INVALID


CLOSE_AT_12 = """\
version: 1
name: close-at-12
drones: 2
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sequence:
  - fourier:
      duration: 4
      layout: {type: points, points: [[-0.6, 0, 1.2], [0.6, 0, 1.2]]}
  - transition: {duration: 2}
  - fourier:
      duration: 8
      layout: {type: points, points: [[-0.6, 0, 1.2], [0.6, 0, 1.2]]}
      modes:
        - frequency: {hz: 0.041666666666666664}
          cos_per_drone: [[-0.55, 0, 0], [0.55, 0, 0]]
"""


def test_the_reported_forgery_is_refused(cli, tmp_path: Path) -> None:
    """The report: the last window cut from [6, 14] to [6, 7] and `safe: true` exported a show whose
    drones come 0.10 m apart at t = 12 s as verified."""
    planned = _plan(cli, tmp_path, CLOSE_AT_12, "close")
    # x = -+0.6 -+ 0.55 cos(2 pi t / 24): at t = 12 the drones are 0.10 m apart, at t = 6 1.2 m.
    gap = read_plan(planned).evaluate(np.array([6.0, 12.0]))
    assert np.linalg.norm(gap[:, 0] - gap[:, 1], axis=1) == pytest.approx([1.2, 0.1])
    d = copy_plan(planned, tmp_path / "forged")
    edit_plan(d, set_window, rehash=True)
    code, text = cli("export", str(d), "--format", "crazyswarm")
    assert code == 3, text
    assert "segment 'fourier-2': its trajectory window [6, 7] does not cover the span [6, 14]" in text
    assert not (d / "exports").exists()
