"""All three exporters on the real planned built-in show, checked with the independent readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_export_crazyswarm import evaluate_export, load_export
from test_export_skyc import BezierTrajectory, read_show

import swarmchoreo as sc
from swarmchoreo.export import write_crazyswarm, write_setpoints, write_skyc

SHOW = Path(sc.__file__).parent / "data" / "paper_performance.yaml"


@pytest.mark.slow
def test_exports_of_the_planned_paper_show(tmp_path):
    choreo = sc.plan_show(sc.load_show(SHOW))
    t = np.linspace(choreo.start, choreo.end, int((choreo.end - choreo.start) / 0.002) + 1)
    ref = choreo.evaluate(t)

    cs = write_crazyswarm(choreo, tmp_path / "cs")
    manifest, trajs = load_export(tmp_path / "cs")
    err = np.linalg.norm(evaluate_export(manifest, trajs, t) - ref, axis=-1)
    assert err.max() <= 1e-3
    assert cs.max_pieces_per_upload <= 31
    assert all(len(tr.durations) + p["piece_offset"] <= 31
               for files in trajs.values() for tr, p in zip(files, manifest["parts"], strict=True))

    write_skyc(choreo, tmp_path / "show.skyc")
    show = read_show(tmp_path / "show.skyc")
    for d, drone in enumerate(show["swarm"]["drones"]):
        traj = BezierTrajectory(drone["settings"]["trajectory"])
        got = traj.position(np.clip(t - choreo.start, 0, traj.times[-1]))
        assert np.linalg.norm(got - ref[:, d], axis=1).max() <= 1e-3

    sp = write_setpoints(choreo, tmp_path / "sp", rate_hz=100.0, formats=["npz"])
    with np.load(sp.npz) as npz:
        np.testing.assert_allclose(npz["position"], choreo.evaluate(npz["t"]), atol=1e-12)
        np.testing.assert_allclose(npz["velocity"], choreo.evaluate(npz["t"], derivative=1), atol=1e-12)
