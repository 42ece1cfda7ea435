"""Plans and flown runs on a Dask cluster: the same plan directory, byte for byte, as on the default
executor; a malformed scheduler is a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmchoreo.core.errors import PlanningError
from swarmchoreo.workflows import plan_and_prove
from swarmchoreo.workflows.plan import planning_executor

pytest.importorskip("dask.distributed")

SHOW = """
version: 1
name: lift
drones: 9
space: {min: [-2.0, -2.0, 0.0], max: [2.0, 2.0, 2.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 2.0, max_acceleration: 6.0, max_tilt_deg: 35}
home: auto
takeoff: {duration: 3}
landing: {duration: 3}
sequence:
  - wave:
      name: bob
      duration: 6
      layout: {type: grid, rows: 3, cols: 3, size: [2, 2], center: [0, 0, 1.0]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.12], frequency: {hz: 0.6}}
"""


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_plan_on_a_local_dask_cluster_is_byte_identical_to_the_default_one(tmp_path: Path) -> None:
    src = tmp_path / "lift.yaml"
    src.write_text(SHOW)
    here = plan_and_prove(src, out=tmp_path / "here", flown=2)
    there = plan_and_prove(src, out=tmp_path / "there", flown=2, scheduler="local:2")
    assert here.report.flown is not None and there.report.flown is not None
    a, b = _files(tmp_path / "here"), _files(tmp_path / "there")
    assert sorted(a) == sorted(b) and "safety.json" in a
    assert [name for name in a if a[name] != b[name]] == []


def test_a_malformed_local_scheduler_is_a_planning_error() -> None:
    for bad in ("local:0", "local:two", "local:-1"):
        with pytest.raises(PlanningError, match="local:K"), planning_executor(scheduler=bad):
            pass


def test_the_transition_benchmark_on_a_local_dask_cluster_has_the_rows_of_one_process() -> None:
    from swarmchoreo.benchmarks import transitions as bt

    kwargs = dict(pairs=2, drones=25, radii="sim", backends=("scp",), assignments=("min-snap",), seed=3)
    here = bt.run_benchmark(workers=1, **kwargs)  # type: ignore[arg-type]
    with planning_executor(scheduler="local:2") as executor:
        there = bt.run_benchmark(executor=executor, **kwargs)  # type: ignore[arg-type]

    def rows(result: bt.BenchResult) -> list[tuple[object, ...]]:
        return [(r.case, r.success, r.kinds, r.min_separation) for r in result.rows]

    assert rows(there) == rows(here) and len(here.rows) == 2
    assert there.generation["sim"].n_accepted == here.generation["sim"].n_accepted == 4
