"""Closed-loop tracking of a whole show (swarmchoreo.sim.tracking)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.show import loads_show
from swarmchoreo.sim.tracking import (
    ShowSimulation,
    compensated_choreography,
    min_separation,
    relaxed_limits,
    simulate_show,
    write_tracking_report,
)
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
        - {mu: [1, 1], sin: [0, 0, 0.2], frequency: {hz: 0.6}}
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


@pytest.fixture(scope="module")
def desired(show: sc.show.Show) -> sc.Choreography:
    return sc.plan_show(show)


@pytest.fixture(scope="module")
def runs(show: sc.show.Show, desired: sc.Choreography) -> dict[str, ShowSimulation]:
    # nominal drones (no variation): the response was identified on the nominal drone. The whole-show
    # inversion leads the landing and dips a few mm under the floor: check against a box grown by 5 cm.
    lim = relaxed_limits(show.limits, margin=0.05)
    return {m: simulate_show(show, desired=desired, sync=m, seed=0, limits=lim)
            for m in ("none", "primitives", "full")}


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


def test_compensation_reduces_primitive_error(runs: dict[str, ShowSimulation]) -> None:
    base = runs["none"].rms["primitives"]
    assert base > 0.03  # the uncompensated drones visibly lag
    for mode in ("primitives", "full"):
        assert runs[mode].rms["primitives"] < 0.5 * base
    assert runs["full"].rms["show"] < 0.5 * runs["none"].rms["show"]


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


def test_subset_of_drones(show: sc.show.Show, desired: sc.Choreography) -> None:
    sim = simulate_show(show, desired=desired, sync="none", drones=[3, 1])
    assert sim.drones.tolist() == [3, 1]
    np.testing.assert_allclose(sim.desired, desired.evaluate(sim.t)[:, [3, 1]])
    assert set(sim.min_separation.drones) == {1, 3}
    with pytest.raises(SimulationError, match="distinct ids"):
        simulate_show(show, desired=desired, drones=[0, 0])
    with pytest.raises(SimulationError, match="distinct ids"):
        simulate_show(show, desired=desired, drones=[4])


def test_compensated_choreography_keeps_identities(desired: sc.Choreography) -> None:
    resp = default_response()
    comp = compensated_choreography(desired, resp)
    assert comp.sync == "primitives" and comp.success
    t = np.linspace(desired.start, desired.end, 500)
    for a, b in zip(desired.segments, comp.segments, strict=True):
        assert (a.name, a.kind, a.start, a.end) == (b.name, b.kind, b.start, b.end)
        np.testing.assert_array_equal(a.order, b.order)
        if a.kind == "primitive":
            tt = t[(t >= a.start) & (t < a.end)]
            np.testing.assert_allclose(b.evaluate(tt), compensate(a.trajectory, resp).evaluate(tt)[:, a.order])
    # continuous across segment boundaries (position and velocity), drone by drone
    for seg in comp.segments[1:]:
        left = comp.segments[comp.segments.index(seg) - 1]
        for k in (0, 1):
            np.testing.assert_allclose(left.evaluate([seg.start], k), seg.evaluate([seg.start], k), atol=1e-6)


def test_unity_response_reproduces_the_desired_show(desired: sc.Choreography) -> None:
    unity = FrequencyResponse([0.05, 5.0], np.ones((3, 2)), np.zeros((3, 2)), source="unity")
    comp = compensated_choreography(desired, unity)
    t = np.linspace(desired.start, desired.end, 400)
    np.testing.assert_allclose(comp.evaluate(t), desired.evaluate(t), atol=1e-9)


def test_bad_arguments(show: sc.show.Show, desired: sc.Choreography) -> None:
    with pytest.raises(SimulationError, match="unknown sync mode"):
        simulate_show(show, desired=desired, sync="bogus")  # type: ignore[arg-type]
    with pytest.raises(SimulationError, match="needs a Show or a Choreography"):
        simulate_show(42)  # type: ignore[arg-type]
    comp = compensated_choreography(desired, default_response())
    with pytest.raises(SimulationError, match="already compensated"):
        simulate_show(comp, sync="primitives")


def test_choreography_input(desired: sc.Choreography, runs: dict[str, ShowSimulation]) -> None:
    sim = simulate_show(desired, sync="primitives", limits=relaxed_limits(desired.limits, margin=0.05))
    np.testing.assert_allclose(sim.actual, runs["primitives"].actual)


def test_relaxed_limits(show: sc.show.Show) -> None:
    lim = relaxed_limits(show.limits, margin=0.1)
    assert lim.max_velocity == 4.0 and lim.max_acceleration == 15.0 and lim.max_tilt_deg is None
    np.testing.assert_allclose(lim.lower, np.asarray(show.limits.box_min) - 0.1)
    np.testing.assert_allclose(lim.upper, np.asarray(show.limits.box_max) + 0.1)


def test_report_files(runs: dict[str, ShowSimulation], tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "report"
    paths = write_tracking_report(list(runs.values()), out)
    names = sorted(p.name for p in paths)
    assert names == ["tracking.json", "tracking.md", "tracking_error.png", "tracking_primitive.png"]
    doc = json.loads((out / "tracking.json").read_text())
    assert [r["sync"] for r in doc["runs"]] == ["none", "primitives", "full"]
    assert doc["runs"][1]["rms"]["primitives"] == pytest.approx(runs["primitives"].rms["primitives"])
    assert doc["runs"][0]["min_separation"]["drones"] == list(runs["none"].min_separation.drones)
    md = (out / "tracking.md").read_text()
    assert "| primitives |" in md and "bob" in md
    for name in ("tracking_error.png", "tracking_primitive.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(sc.OutputExistsError):
        write_tracking_report(runs["none"], out)
    assert len(write_tracking_report(runs["none"], out, overwrite=True)) == 4
