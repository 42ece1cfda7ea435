"""Closed-loop tracking of a whole show (swarmchoreo.sim.tracking) and its report (swarmchoreo.report.tracking)."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.types import SyncMode, drone_name
from swarmchoreo.report.tracking import write_tracking_report
from swarmchoreo.show import loads_show
from swarmchoreo.sim.tracking import ShowSimulation, min_separation, simulate_show
from swarmchoreo.sync import FrequencyResponse, compensate, default_response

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
sequence:
  - wave:
      name: bob
      duration: 6
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0, 1.0]}
      surface: {size: [6, 6], origin: [-3, -3]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.12], frequency: {hz: 0.6}}
  - transition: {duration: 2}
  - wave:
      name: sweep
      duration: 6
      layout: {type: grid, rows: 2, cols: 2, size: [1.5, 1.5], center: [0, 0.2, 1.1]}
      surface: {size: [6, 6], origin: [-3, -2.8]}
      modes:
        - {mu: [1, 1], sin: [0.25, 0, 0], frequency: {hz: 0.5}}
"""


@pytest.fixture(scope="module")
def show() -> sc.show.Show:
    return loads_show(TINY, file="tiny.yaml")


def with_sync(show: sc.show.Show, mode: str) -> sc.show.Show:
    return dataclasses.replace(show, sync_mode=mode)


@pytest.fixture(scope="module")
def choreos(show: sc.show.Show) -> dict[str, sc.Choreography]:
    # position-only setpoints (the paper's experiments): uncompensated drones lag far behind there
    return {m: sc.plan_show(with_sync(show, m), setpoints="position") for m in ("none", "primitives", "full")}


@pytest.fixture(scope="module")
def desired(choreos: dict[str, sc.Choreography]) -> sc.Choreography:
    return choreos["none"]


@pytest.fixture(scope="module")
def runs(choreos: dict[str, sc.Choreography]) -> dict[str, ShowSimulation]:
    # nominal drones (no variation): the response was identified on the nominal drone
    return {m: simulate_show(c, seed=0) for m, c in choreos.items()}


def test_modes_run_and_share_the_desired_motion(runs: dict[str, ShowSimulation], desired: sc.Choreography) -> None:
    t = runs["none"].t
    assert np.allclose(t[1:] - t[:-1], 0.01)
    want = desired.evaluate(t)
    for mode, sim in runs.items():
        assert sim.sync == mode
        assert sim.actual.shape == sim.desired.shape == sim.commanded.shape == (t.size, 4, 3)
        np.testing.assert_allclose(sim.desired, want)
        np.testing.assert_allclose(sim.actual, sim.sim.positions)
        assert [s.name for s in sim.segments] == [s.name for s in desired.segments]
    # without sync the commanded reference is the desired motion; with sync it is not
    np.testing.assert_allclose(runs["none"].commanded, want)
    for mode in ("primitives", "full"):
        assert np.max(np.abs(runs[mode].commanded - want)) > 0.02


def test_compensation_reduces_primitive_error(runs: dict[str, ShowSimulation],
                                             choreos: dict[str, sc.Choreography]) -> None:
    base = runs["none"].rms["primitives"]
    assert base > 0.03  # the uncompensated drones visibly lag
    for mode in ("primitives", "full"):
        assert runs[mode].rms["primitives"] < 0.5 * base
    # Through position setpoints the fully compensated climb and descent need 0.69-0.75 N, more than the
    # vehicle has (0.42 N): the command keeps none of the correction there (the report says so), so
    # the whole show gains less than its primitives, but still gains.
    given = {g.segment: g for g in choreos["full"].verify().command.given_up}
    assert set(given) == {"takeoff", "landing"} and all("thrust" in g.limits for g in given.values())
    assert runs["full"].rms["show"] < 0.8 * runs["none"].rms["show"]


def test_rms_groups_match_a_direct_computation(runs: dict[str, ShowSimulation], desired: sc.Choreography) -> None:
    sim = runs["primitives"]
    err = np.linalg.norm(sim.sim.positions - desired.evaluate(sim.t), axis=-1)
    prim = np.zeros(sim.t.size, dtype=bool)
    for seg in desired.segments:
        if seg.kind == "primitive":
            prim |= (sim.t >= seg.start) & (sim.t < seg.end)
    assert sim.rms["primitives"] == pytest.approx(np.sqrt(np.mean(err[prim] ** 2)), rel=1e-9)
    assert sim.rms["transitions"] == pytest.approx(np.sqrt(np.mean(err[~prim] ** 2)), rel=1e-9)
    assert sim.rms["show"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-9)
    assert sim.max["show"] == pytest.approx(err.max())


def test_phasors_show_lag_without_sync_and_none_with_it(runs: dict[str, ShowSimulation]) -> None:
    by_key = {m: {(p.primitive, round(p.frequency_hz, 6), p.axis): p for p in s.phasors} for m, s in runs.items()}
    assert set(by_key["none"]) == {("bob", 0.6, "z"), ("sweep", 0.5, "x")}
    for p in by_key["none"].values():
        assert p.phase_error_deg_mean < -30 and p.amplitude_error_mean < -0.1
    for p in by_key["primitives"].values():
        assert abs(p.phase_error_deg_mean) < 3 and abs(p.amplitude_error_mean) < 0.03


def test_min_separation_matches_brute_force(runs: dict[str, ShowSimulation], show: sc.show.Show) -> None:
    sim = runs["none"]
    pos = sim.sim.positions
    radii = np.asarray(show.collision.radii)
    best: tuple[float, tuple[int, int] | None, float] = (np.inf, None, 0.0)
    for k in range(pos.shape[0]):
        for i, j in itertools.combinations(range(pos.shape[1]), 2):
            d = float(np.linalg.norm((pos[k, i] - pos[k, j]) / radii))
            if d < best[0]:
                best = (d, (i, j), sim.t[k])
    sep = sim.min_separation
    assert sep.value == pytest.approx(best[0], rel=1e-12)
    # the reported pair at the reported time has that separation (ties may pick another sample / pair)
    k = int(np.argmin(np.abs(sim.t - sep.time)))
    i, j = sep.drones
    assert float(np.linalg.norm((pos[k, i] - pos[k, j]) / radii)) == pytest.approx(best[0], rel=1e-12)
    assert sep.rate_hz == pytest.approx(100.0)


def test_min_separation_large_swarm_path_agrees() -> None:
    rng = np.random.default_rng(3)
    pos = rng.uniform(-3, 3, size=(4, 70, 3))
    radii = (0.3, 0.3, 0.8)
    fast = min_separation(pos, radii, drones=np.arange(100, 170))
    q = pos / np.asarray(radii)
    d = np.linalg.norm(q[:, :, None] - q[:, None], axis=-1)
    d[:, np.arange(70), np.arange(70)] = np.inf
    k, i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    assert fast.value == pytest.approx(d[k, i, j])
    assert fast.drones == (100 + min(i, j), 100 + max(i, j))
    assert fast.time == k


def test_subset_of_drones(desired: sc.Choreography) -> None:
    sim = simulate_show(desired, drones=[3, 1])
    assert sim.drones.tolist() == [3, 1]
    np.testing.assert_allclose(sim.desired, desired.evaluate(sim.t)[:, [3, 1]])
    assert set(sim.min_separation.drones) == {1, 3}
    with pytest.raises(SimulationError, match="distinct ids"):
        simulate_show(desired, drones=[0, 0])
    with pytest.raises(SimulationError, match="distinct ids"):
        simulate_show(desired, drones=[4])


def test_sync_primitives_command_keeps_identities(choreos: dict[str, sc.Choreography]) -> None:
    desired, comp = choreos["none"], choreos["primitives"]
    resp = default_response(setpoints="position")
    assert comp.sync is SyncMode.PRIMITIVES and comp.success
    t = np.linspace(desired.start, desired.end, 500)
    # the desired motion does not depend on the sync mode
    np.testing.assert_array_equal(comp.evaluate(t), desired.evaluate(t))
    command = comp.command()
    for k, (a, b) in enumerate(zip(desired.segments, comp.segments, strict=True)):
        assert (a.name, a.kind, a.start, a.end) == (b.name, b.kind, b.start, b.end)
        np.testing.assert_array_equal(a.order, b.order)
        tt = t[(t >= a.start) & (t < a.end)]
        if a.kind == "primitive":
            want = compensate(a.trajectory, resp).evaluate(tt)[:, a.order]
            np.testing.assert_allclose(command.evaluate(tt), want)
        else:  # planned between the compensated primitives with the desired motion's assignment
            assert b.command_plan is not None and b.command_plan.success
            np.testing.assert_array_equal(b.command_plan.assignment, a.plan.assignment)
            assert np.max(np.abs(command.evaluate(tt) - desired.evaluate(tt))) > 1e-3, k
    # the command is continuous across segment boundaries (position and velocity), drone by drone
    for seg in comp.segments[1:]:
        for k in (0, 1):
            left = command.evaluate([seg.start - 1e-9], k)
            np.testing.assert_allclose(left, command.evaluate([seg.start], k), atol=1e-5)


def test_unity_response_commands_the_desired_show(show: sc.show.Show, desired: sc.Choreography) -> None:
    unity = FrequencyResponse([0.05, 5.0], np.ones((3, 2)), np.zeros((3, 2)), source="unity")
    comp = sc.plan_show(with_sync(show, "primitives"), sync_response=unity)
    t = np.linspace(desired.start, desired.end, 400)
    np.testing.assert_allclose(comp.command().evaluate(t), desired.evaluate(t), atol=1e-6)


def test_bad_arguments(show: sc.show.Show) -> None:
    with pytest.raises(SimulationError, match="needs a planned Choreography"):
        simulate_show(show)  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="needs a planned Choreography"):
        simulate_show(42)  # type: ignore[arg-type]


def test_simulation_flies_the_command_it_is_given(choreos: dict[str, sc.Choreography],
                                                   runs: dict[str, ShowSimulation]) -> None:
    for mode, sim in runs.items():
        np.testing.assert_array_equal(sim.commanded, choreos[mode].command().evaluate(sim.t))
        assert sim.reference is not None and sim.desired_choreography is choreos[mode]
    # the uncompensated baseline of a synchronized plan is its own desired motion, flown as it is
    base = simulate_show(choreos["primitives"].desired_only())
    np.testing.assert_array_equal(base.actual, runs["none"].actual)


def test_report_files(runs: dict[str, ShowSimulation], tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "report"
    paths = write_tracking_report(list(runs.values()), out)
    names = sorted(p.name for p in paths)
    assert names == ["tracking.json", "tracking.md", "tracking_error.png", "tracking_primitive.png"]
    doc = json.loads((out / "tracking.json").read_text())
    assert [r["sync"] for r in doc["runs"]] == ["none", "primitives", "full"]
    assert doc["runs"][1]["rms"]["primitives"] == pytest.approx(runs["primitives"].rms["primitives"])
    sep = runs["none"].min_separation
    n = runs["none"].desired_choreography.n_drones
    assert doc["runs"][0]["min_separation"]["drone_indices"] == list(sep.drones)
    assert doc["runs"][0]["min_separation"]["drones"] == [drone_name(d, n) for d in sep.drones]
    assert doc["runs"][0]["drones"] == [drone_name(int(d), n) for d in runs["none"].drones]
    md = (out / "tracking.md").read_text()
    assert "| primitives |" in md and "bob" in md
    for name in ("tracking_error.png", "tracking_primitive.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(sc.OutputExistsError):
        write_tracking_report(runs["none"], out)
    assert len(write_tracking_report(runs["none"], out, overwrite=True)) == 4
