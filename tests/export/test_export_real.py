"""All three exporters on the real planned built-in show's command, checked with the independent
readers: the launch file, the firmware's start semantics, Skybrush's players and encoders."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_export_crazyswarm import (
    _check_flight,
    _run_fly,
    _stated_tolerance,
    evaluate_export,
    launch_rigid_bodies,
    load_export,
)
from test_export_skyc import check_roundtrip

import swarmchoreo as sc
from swarmchoreo.export import write_crazyswarm, write_setpoints, write_skyc

SHOW = Path(sc.__file__).parent / "data" / "paper_performance.yaml"


@pytest.mark.slow
def test_exports_of_the_planned_paper_show(tmp_path, monkeypatch):
    choreo = sc.plan_show(sc.load_show(SHOW))
    command = choreo.command()
    t = np.linspace(choreo.start, choreo.end, int((choreo.end - choreo.start) / 0.002) + 1)
    ref = command.evaluate(t)

    cs = write_crazyswarm(command, tmp_path / "cs")
    manifest, trajs = load_export(tmp_path / "cs")
    err = np.linalg.norm(evaluate_export(manifest, trajs, t) - ref, axis=-1)
    assert err.max() <= 1e-3 and manifest["max_error_after_rounding_m"] <= 1e-3
    assert all(len(tr.durations) + p["piece_offset"] <= 29
               for files in trajs.values() for tr, p in zip(files, manifest["parts"], strict=True))
    # the manifest states the fastest drone's planned speed at the worst part boundary truthfully
    starts = np.array([p.start for p in cs.parts[1:]])
    speeds = np.linalg.norm(command.evaluate(starts, 1), axis=-1).max(axis=1)
    assert len(cs.parts) > 1
    assert cs.worst_boundary_speed == pytest.approx(float(speeds.max()), rel=1e-9)
    stated = json.loads((tmp_path / "cs" / "manifest.json").read_text())["start_scheme"]["worst_boundary_speed_m_s"]
    assert stated == pytest.approx(cs.worst_boundary_speed, rel=1e-12)
    cfg = yaml.safe_load((tmp_path / "cs" / "crazyflies.yaml").read_text())
    assert len(launch_rigid_bodies(cfg)) == 25
    for backend in ("cpp", "sim"):
        rc, events = _run_fly(tmp_path / "cs", monkeypatch, backend=backend)
        assert rc == 0
        _check_flight(manifest, events, _run_fly.drones, command, tol=_stated_tolerance(manifest, backend),  # type: ignore[attr-defined]
                      backend=backend)
    assert manifest["compensated_for_setpoints"] == str(getattr(command, "setpoints", "position"))

    sk = write_skyc(command, tmp_path / "show.skyc")
    show = check_roundtrip(command, tmp_path / "show.skyc", 3)
    assert sk.max_error <= 1e-3 and sk.max_error_binary <= 1.5e-3
    assert show["settings"]["validation"]["minDistance"] == min(choreo.collision.radii)

    sp = write_setpoints(command, tmp_path / "sp", rate_hz=100.0, formats=["npz"])
    with np.load(sp.npz) as npz:
        np.testing.assert_allclose(npz["position"], command.evaluate(npz["t"]), atol=1e-12)
        np.testing.assert_allclose(npz["velocity"], command.evaluate(npz["t"], derivative=1), atol=1e-12)
        np.testing.assert_allclose(npz["desired_position"], choreo.evaluate(npz["t"]), atol=1e-12)
    assert json.loads((tmp_path / "sp" / "manifest.json").read_text())["max_error_after_rounding_m"] <= 0.87e-3
