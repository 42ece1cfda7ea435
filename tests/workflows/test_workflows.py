"""The workflows as library functions: plan_and_prove -> export -> simulate, and what they guarantee."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from swarmchoreo.core.types import SyncMode
from swarmchoreo.io.planfile import read_plan
from swarmchoreo.workflows import (
    ExportFormat,
    ProgressEvent,
    Stage,
    export,
    plan_and_prove,
    simulate,
)

TINY = """
version: 1
name: tiny
drones: 4
space: {min: [-2, -2, 0.0], max: [2, 2, 2.0]}
collision: {radii: [0.2, 0.2, 0.5]}
limits: {max_velocity: 3.0, max_acceleration: 9.0}
home: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 0]}
takeoff: {duration: 3}
landing: {duration: 3}
sync: {mode: MODE}
sequence:
  - wave:
      name: bob
      duration: 5
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      surface: {size: [6, 6], origin: [-3, -3]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.6}}
  - transition: {duration: 2}
  - wave:
      name: sweep
      duration: 5
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0.2, 1.1]}
      surface: {size: [6, 6], origin: [-3, -2.8]}
      modes:
        - {mu: [1, 1], sin: [0.25, 0, 0], frequency: {hz: 0.5}}
"""


@pytest.fixture(scope="module", params=["none", "primitives", "full"])
def planned(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    mode = request.param
    show = tmp_path_factory.mktemp(mode) / "tiny.yaml"
    show.write_text(TINY.replace("MODE", mode))
    events: list[ProgressEvent] = []
    result = plan_and_prove(show, out=show.parent / "plan", workers=1, progress=events.append)
    assert result.safe and result.choreography.sync is SyncMode(mode)
    assert result.out == show.parent / "plan"
    stages = [e.stage for e in events]
    assert stages[0] is Stage.PLAN and Stage.PROVE in stages and stages[-1] is Stage.WRITE
    plan_events = [e for e in events if e.stage is Stage.PLAN and e.total is not None]
    # takeoff, one transition and landing; with sync primitives the command's three as well
    assert plan_events[-1].done == plan_events[-1].total == (6 if mode == "primitives" else 3)
    return result.out


def test_simulate_flies_exactly_what_export_writes(planned: Path) -> None:
    exp = export(planned, ExportFormat.SETPOINTS, out=planned.parent / "setpoints")
    assert not exp.refused and not exp.unverified and exp.path is not None
    stream = np.load(exp.path / "setpoints.npz")
    choreo = read_plan(planned)
    sim = simulate(planned, modes=[choreo.sync], out=planned.parent / "sim").run(choreo.sync)
    assert sim is not None
    fed = sim.sim.reference  # the setpoints the simulator was fed, before the transport delay
    assert fed.shape == stream["position"].shape
    np.testing.assert_array_equal(sim.t, stream["t"])
    np.testing.assert_allclose(fed, stream["position"], rtol=0, atol=1e-12)
    if choreo.sync is not SyncMode.NONE:
        # what was flown is the command, not the desired motion it is measured against
        assert np.max(np.abs(fed - sim.desired)) > 0.02
    else:
        np.testing.assert_array_equal(fed, sim.desired)


def test_default_modes_compare_with_the_plans_own_desired_motion(planned: Path) -> None:
    choreo = read_plan(planned)
    result = simulate(planned, out=planned.parent / "default")
    want = [SyncMode.NONE] if choreo.sync is SyncMode.NONE else [SyncMode.NONE, choreo.sync]
    assert [r.sync for r in result.runs] == want
    t = result.runs[0].t
    for run in result.runs:  # one desired motion for every mode
        np.testing.assert_array_equal(run.desired, choreo.evaluate(t))
    assert sorted(p.name for p in result.files) == [
        "tracking.json", "tracking.md", "tracking_error.png", "tracking_primitive.png"
    ]


def test_export_trusts_the_proof_not_the_manifest(planned: Path, tmp_path: Path, monkeypatch) -> None:
    # The manifest's safe flag is informative only: the verdict is the proof run again on loading.
    copy = tmp_path / "plan"
    copy.mkdir()
    for f in planned.iterdir():
        if f.is_file():
            (copy / f.name).write_bytes(f.read_bytes())
    manifest = (copy / "manifest.json").read_text().replace('"safe": true', '"safe": false')
    (copy / "manifest.json").write_text(manifest)
    trusted = export(copy, "skyc", out=tmp_path / "a.skyc")
    assert not trusted.refused and not trusted.unverified and trusted.path == tmp_path / "a.skyc"

    # A plan the proof does not find safe: refused without force, stamped UNVERIFIED with it.
    from swarmchoreo.choreography import Choreography

    real = Choreography.verify

    def unsafe(self: Choreography):
        from swarmchoreo.core.proof import Violation, ViolationKind

        bad = Violation(ViolationKind.SEPARATION, (0, 1), 1.0, 0.5, 1.0, True, n_drones=self.n_drones)
        return dataclasses.replace(real(self), safe=False, violations=(bad,))

    monkeypatch.setattr(Choreography, "verify", unsafe)
    refused = export(copy, "skyc")
    assert refused.refused and refused.path is None and not (copy / "exports").exists()
    forced = export(copy, "skyc", force=True)
    assert forced.unverified and forced.path == copy / "exports" / "tiny.skyc" and forced.path.is_file()


def test_the_show_files_sync_modes_are_the_enums() -> None:
    from typing import get_args

    from swarmchoreo.show.model import SyncSpec

    assert get_args(SyncSpec.model_fields["mode"].annotation) == tuple(m.value for m in SyncMode)
