"""Everything a plan directory says is checked before it goes out: the COMMAND is proven as fully as
the desired motion (a forged command is refused even when every hash is recomputed), the flown record
is bound to the command it flew, every evidence file must be listed, outputs never overwrite their own
input, and a plan whose numbers would overflow the proof is malformed (exit 2), not an internal error."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_planfile import SMALL, _plan, copy_plan, edit_plan

from swarmchoreo.io.planfile import command_sha256

PRIMITIVES = SMALL.replace("name: small", "name: small\nsync: {mode: primitives}")

# Two slow hovering waves with cf01 and cf02 0.4 m apart (2.9 radii) and an 8 s transition between them.
SIDE_BY_SIDE = """\
version: 1
name: side-by-side
drones: 4
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0}
sync: {mode: primitives}
sequence:
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [0.4, 1.6], center: [0, 0, 1.2]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.05], frequency: {hz: 0.25}}]
  - transition: {duration: 8}
  - wave:
      duration: 4
      layout: {type: grid, rows: 2, cols: 2, size: [0.4, 1.6], center: [0, 0, 1.3]}
      modes: [{mu: [1, 1], sin: [0, 0, 0.05], frequency: {hz: 0.25}}]
"""


@pytest.fixture(scope="module")
def primitives_plan(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _plan(cli, tmp_path_factory.mktemp("plans"), PRIMITIVES, "prim")


@pytest.fixture(scope="module")
def full_plan(cli, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _plan(cli, tmp_path_factory.mktemp("plans"), SMALL, "full")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def rehash_all(d: Path, *, rebind: bool = True) -> None:
    """What a careful forger does after editing: bind safety.json's flown record to the edited command
    and record every file's new sha256 in the manifest."""
    manifest = json.loads((d / "manifest.json").read_text())
    manifest["sha256"]["plan.npz"] = _sha(d / "plan.npz")
    if rebind:
        safety = json.loads((d / "safety.json").read_text())
        if safety.get("flown") is not None:
            safety["flown"]["command_sha256"] = command_sha256(manifest["sha256"])
        (d / "safety.json").write_text(json.dumps(safety))
    manifest["sha256"]["safety.json"] = _sha(d / "safety.json")
    (d / "manifest.json").write_text(json.dumps(manifest))


def _transition_command(meta: dict[str, Any]) -> int:
    k = next(i for i, s in enumerate(meta["segments"]) if s["kind"] == "transition")
    assert meta["segments"][k]["command"]["trajectory"] == "bernstein"
    return k


def test_a_forged_command_that_brings_two_drones_together_is_refused_with_the_pair(cli, tmp_path: Path) -> None:
    planned = _plan(cli, tmp_path, SIDE_BY_SIDE, "side")
    d = copy_plan(planned, tmp_path / "plan")
    found: dict[str, Any] = {}

    def bump(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        # A smooth bump: cf01's five inner control points of the slow transition moved onto cf02's, 3 cm
        # off. The first and last five (derivatives 0..4 at both ends) stay, so the command is as
        # continuous as before, and over 8 s the bump is gentle: within the envelope, only separation fails.
        k = _transition_command(meta)
        key = f"s{k}_command_control_points"
        cp = arrays[key].copy()
        order = arrays[f"s{k}_order"]
        a, b = int(order[0]), int(order[1])  # show drones cf01 and cf02, 0.4 m apart
        cp[a, 5:-5] = cp[b, 5:-5] - np.array([0.03, 0.0, 0.0])
        arrays[key] = cp
        found["segment"] = meta["segments"][k]["name"]

    edit_plan(d, bump, rehash=True)
    rehash_all(d)
    code, text = cli("export", str(d), "--format", "crazyswarm")
    assert code == 3, text
    flat = " ".join(text.split())
    assert f"command, {found['segment']}" in flat and "separation" in flat
    assert "cf01 and cf02" in flat and "at t=" in flat
    assert not (d / "exports").exists()


def test_a_forged_jump_of_the_command_is_refused_as_a_discontinuity(cli, primitives_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(primitives_plan, tmp_path / "plan")

    def jump(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        # the last primitive's command, one drone moved 1.7 m sideways: a jump where the transition ends
        k = len(meta["segments"]) - 1
        center = arrays[f"s{k}_command_center"].copy()
        center[int(arrays[f"s{k}_order"][2])] += np.array([0.0, 1.7, 0.0])
        arrays[f"s{k}_command_center"] = center

    edit_plan(d, jump, rehash=True)
    rehash_all(d)
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 3, text
    flat = " ".join(text.split())
    assert "derivative 0 jumps" in flat and "cf03" in flat and "command, transition-1 -> wave-2" in flat


def _edit_safety(d: Path, edit: Any, *, rehash: bool = True) -> None:
    safety = json.loads((d / "safety.json").read_text())
    edit(safety)
    (d / "safety.json").write_text(json.dumps(safety))
    if rehash:
        manifest = json.loads((d / "manifest.json").read_text())
        manifest["sha256"]["safety.json"] = _sha(d / "safety.json")
        (d / "manifest.json").write_text(json.dumps(manifest))


def test_a_plan_whose_flown_record_was_removed_exports_only_unverified(cli, full_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")
    _edit_safety(d, lambda s: s.update(flown=None))
    code, text = cli("export", str(d), "--format", "setpoints", "-o", str(tmp_path / "sp"))
    assert code == 0, text
    assert "UNVERIFIED" in text and "never flown" in text
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["unverified"] is True


def test_an_accepted_flown_shortfall_is_never_exported_as_verified(cli, full_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")

    def short(s: dict[str, Any]) -> None:
        s["flown"]["runs"][0]["min_separation"] = 0.9
        s["flown_accepted"] = True

    _edit_safety(d, short)
    code, text = cli("export", str(d), "--format", "setpoints", "-o", str(tmp_path / "sp"))
    assert code == 0, text
    assert "UNVERIFIED" in text and "--accept-flown" in text
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["unverified"] is True
    # the same shortfall, not accepted: refused
    _edit_safety(d, lambda s: s.update(flown_accepted=False))
    code, text = cli("export", str(d), "--format", "setpoints", "-o", str(tmp_path / "sp2"))
    assert code == 3 and not (tmp_path / "sp2").exists(), text


def test_safety_json_must_be_listed_in_the_manifest(cli, full_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")
    manifest = json.loads((d / "manifest.json").read_text())
    del manifest["sha256"]["safety.json"]
    (d / "manifest.json").write_text(json.dumps(manifest))
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 3 and "safety.json is not recorded in manifest.json" in text, text
    assert not (d / "exports").exists()


def test_a_flown_record_of_another_command_is_refused(cli, full_plan: Path, primitives_plan: Path,
                                                       tmp_path: Path) -> None:
    # safety.json copied from another plan (and rehashed): its runs flew another command
    d = copy_plan(full_plan, tmp_path / "plan")
    (d / "safety.json").write_bytes((primitives_plan / "safety.json").read_bytes())
    _edit_safety(d, lambda s: None)
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 3 and "not flown with this plan's command" in text, text
    # and a plan.npz rewritten after it was flown, every hash recomputed but the record left as it was
    e = copy_plan(full_plan, tmp_path / "plan2")
    edit_plan(e, lambda meta, arrays: meta["segments"][1]["plan"].update(reason="edited"), rehash=True)
    rehash_all(e, rebind=False)
    code, text = cli("export", str(e), "--format", "setpoints")
    assert code == 3 and "not flown with this plan's command" in text, text


@pytest.mark.parametrize("out", ["same", "plan.npz", "parent"])
def test_export_never_writes_over_its_own_plan(cli, full_plan: Path, tmp_path: Path, out: str) -> None:
    d = copy_plan(full_plan, tmp_path / "work" / "plan")
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    dest = {"same": d, "plan.npz": d / "plan.npz", "parent": d.parent}[out]
    fmt = "skyc" if out == "plan.npz" else "crazyswarm"
    code, text = cli("export", str(d), "--format", fmt, "-o", str(dest), "--overwrite")
    assert code == 2, text
    assert "input" in text and {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before


def test_export_refuses_a_missing_folder_and_a_failed_export_leaves_nothing(
    cli, full_plan: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")
    code, text = cli("export", str(d), "--format", "skyc", "-o", str(tmp_path / "no" / "such" / "x.skyc"))
    assert code == 2 and "does not exist" in text and not (tmp_path / "no").exists(), text
    import importlib

    wf = importlib.import_module("swarmchoreo.workflows.export")

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise MemoryError("out of memory while writing")

    monkeypatch.setattr(wf, "write_setpoints", broken)
    with pytest.raises(MemoryError):
        wf.export(d, "setpoints")
    assert not (d / "exports").exists()


def test_rehearse_and_simulate_never_write_over_the_plan(cli, full_plan: Path, tmp_path: Path) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")
    code, text = cli("simulate", str(d), "--log", str(d / "plan.npz"), "--overwrite")
    assert code == 2 and "input" in text, text
    code, text = cli("rehearse", str(d), "--log", str(d / "safety.json"), "-o", str(d / "figures"), "--overwrite")
    assert code == 2 and "input" in text, text
    assert json.loads((d / "manifest.json").read_text())["format"] == "swarmchoreo-plan"


def _huge(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    arrays["s0_sin_amplitudes"] = arrays["s0_sin_amplitudes"] * 0 + 1e300


def _long(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    k = next(i for i, s in enumerate(meta["segments"]) if s["kind"] == "transition")
    cp = arrays[f"s{k}_control_points"]
    arrays[f"s{k}_control_points"] = np.repeat(cp[:, :1], 5000, axis=1)


@pytest.mark.parametrize(("edit", "problem"), [(_huge, "is beyond"), (_long, "5000 control points per drone")])
def test_plan_numbers_that_would_overflow_the_proof_are_malformed(
    cli, full_plan: Path, tmp_path: Path, edit: Any, problem: str
) -> None:
    d = copy_plan(full_plan, tmp_path / "plan")
    edit_plan(d, edit, rehash=True)
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 2 and problem in text, text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--workers", "100000"], "--workers"),
        (["--workers", "0"], "--workers"),
        (["--workers", "-3"], "--workers"),
        (["--scheduler", "bogus"], "--scheduler"),
        (["--scheduler", "tcp://127.0.0.1:99999"], "--scheduler"),
        (["--scheduler", "local:0"], "--scheduler"),
    ],
)
def test_planning_options_are_checked_before_any_work(cli, tmp_path: Path, args: list[str], needle: str) -> None:
    show = tmp_path / "show.yaml"
    show.write_text(SMALL)
    started = time.perf_counter()
    code, text = cli("plan", str(show), "-o", str(tmp_path / "out"), *args)
    assert code == 2 and needle in text, text
    assert time.perf_counter() - started < 30 and not (tmp_path / "out").exists()


def test_negative_seeds_and_out_of_range_numbers_exit_2(cli, full_plan: Path) -> None:
    for args in (["--seed", "-5"], ["--variation", "0.7"], ["--noise", "-1"]):
        code, text = cli("simulate", str(full_plan), *args)
        assert code == 2 and args[0] in text, (args, text)


def test_a_setpoint_stream_too_large_to_hold_is_refused_with_the_estimate(cli, tmp_path: Path) -> None:
    show = tmp_path / "long.yaml"
    show.write_text(SMALL.replace("name: small", "name: long\nsync: {mode: none}").split("  - transition")[0]
                    .replace("duration: 4", "duration: 86400"))
    code, text = cli("plan", str(show), "-o", str(tmp_path / "plan"), "--flown", "0")
    assert code == 0, text
    started = time.perf_counter()
    code, text = cli("export", str(tmp_path / "plan"), "--format", "setpoints")
    flat = " ".join(text.split())
    assert code == 2 and "needs about 1.3 GiB" not in flat and "GiB of memory (budget 4 GiB)" in flat, text
    assert time.perf_counter() - started < 30 and not (tmp_path / "plan" / "exports").exists()


def test_every_export_manifest_says_what_was_rederived(cli, full_plan: Path, tmp_path: Path) -> None:
    code, text = cli("export", str(full_plan), "--format", "skyc", "-o", str(tmp_path / "a.skyc"))
    assert code == 0, text
    import zipfile

    with zipfile.ZipFile(tmp_path / "a.skyc") as zf:
        evidence = json.loads(zf.read("show.json"))["meta"]["evidence"]
    assert evidence["proof"]["rederived"] is True and evidence["proof"]["proven"] is True
    assert evidence["proof"]["command_min_separation_bound"] >= 1.0
    assert evidence["flown"] == {**evidence["flown"], "status": "flown", "rederived": False}
    assert evidence["flown"]["record"]["runs"] == 4 and evidence["flown"]["record"]["safe"] is True
    code, text = cli("export", str(full_plan), "--format", "crazyswarm", "-o", str(tmp_path / "cs"))
    assert code == 0, text
    assert json.loads((tmp_path / "cs" / "manifest.json").read_text())["evidence"]["flown"]["status"] == "flown"


@pytest.mark.parametrize("name", ["safety.json", "plan.npz", "manifest.json", "response.csv"])
def test_a_fifo_in_a_plan_directory_is_refused_at_once(cli, full_plan: Path, tmp_path: Path, name: str) -> None:
    import os

    d = copy_plan(full_plan, tmp_path / "plan")
    (d / name).unlink()
    os.mkfifo(d / name)  # nothing ever writes to it: reading it would block forever
    started = time.perf_counter()
    code, text = cli("export", str(d), "--format", "setpoints")
    assert code == 2 and "FIFO" in text and name in text, text
    assert time.perf_counter() - started < 10
