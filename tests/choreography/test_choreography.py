"""Whole-show planning (plan_show), drone identity across segments, and the independent proof."""

from __future__ import annotations

import json
import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.choreography import FULL_SYNC_MAX_AMPLIFICATION, Choreography, PlannedSegment
from swarmchoreo.core.types import SyncMode
from swarmchoreo.show import loads_show

SHOW = """
version: 1
name: small
drones: 9
space: {min: [-2.5, -2.5, 0.0], max: [2.5, 2.5, 2.5]}
collision: {radii: [0.28, 0.28, 0.85]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 40}
home: {type: grid, rows: 3, cols: 3, size: [2, 2], center: [0, 0, 0]}
sync: {mode: none}
sequence:
  - wave:
      name: rolling
      duration: 6
      layout: {type: grid, rows: 3, cols: 3, size: [3, 3], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 2], sin: [0, 0, 0.3], frequency: {hz: 0.5}}
  - transition: {duration: 4}
  - rotation:
      name: spin
      duration: 8
      layout: {type: ring, radius: 1.5, center: [0, 0, 0]}
      origin: [0, 0, 1.2]
      rate: {hz: 0.25}
      tilt_deg: 15
"""


@pytest.fixture(scope="module")
def show() -> sc.Show:
    return loads_show(SHOW, file="small.yaml")


@pytest.fixture(scope="module")
def choreo(show: sc.Show) -> Choreography:
    return sc.plan_show(show, executor=ThreadPoolExecutor(2))


def test_segments_cover_the_show_and_plans_succeed(choreo: Choreography, show: sc.Show) -> None:
    kinds = [s.kind for s in choreo.segments]
    assert kinds == ["takeoff", "primitive", "transition", "primitive", "landing"]
    assert choreo.start == 0.0 and choreo.end == pytest.approx(show.end)
    assert choreo.success and all(p.success for p in choreo.plans)


def test_drones_follow_their_primitives_with_composed_identity(choreo: Choreography, show: sc.Show) -> None:
    wave, spin = show.primitives()
    t_wave = np.linspace(wave.start, wave.end, 7)
    # Drone n is point n of the first primitive.
    np.testing.assert_allclose(choreo.evaluate(t_wave), wave.evaluate(t_wave), atol=1e-12)
    # In the rotation every drone sits on some rotation point: a permutation of the rotation's drones.
    t_spin = np.linspace(spin.start, spin.end, 5)
    got, want = choreo.evaluate(t_spin), spin.evaluate(t_spin)
    perm = [int(np.argmin(np.linalg.norm(want[0] - p, axis=1))) for p in got[0]]
    assert sorted(perm) == list(range(9))
    np.testing.assert_allclose(got, want[:, perm], atol=1e-12)
    # That permutation is the transition's assignment.
    transition = choreo.plans[1]
    np.testing.assert_array_equal(perm, transition.assignment)


def test_show_starts_and_ends_at_rest_on_home_slots(choreo: Choreography, show: sc.Show) -> None:
    home = show.home_points()
    assert home is not None and choreo.home is not None
    p0, p1 = choreo.evaluate(np.array([choreo.start, choreo.end]))
    np.testing.assert_allclose(p0, choreo.home, atol=1e-9)
    assert sorted(map(tuple, np.round(p0, 9))) == sorted(map(tuple, np.round(home, 9)))
    assert sorted(map(tuple, np.round(p1, 9))) == sorted(map(tuple, np.round(home, 9)))
    for k in range(1, 5):
        np.testing.assert_allclose(choreo.evaluate(np.array([choreo.start, choreo.end]), k), 0.0, atol=1e-9)


def test_evaluate_and_sample_agree_and_are_continuous(choreo: Choreography) -> None:
    t = np.linspace(choreo.start, choreo.end, 301)
    full = choreo.evaluate(t, 1)
    drones = np.arange(t.size) % 9
    np.testing.assert_allclose(choreo.sample(t, drones, 1), full[np.arange(t.size), drones], atol=1e-12)
    for seg in choreo.segments[1:]:
        for k in range(5):
            left = choreo.segments[choreo.segments.index(seg) - 1].evaluate([seg.start], k)
            right = seg.evaluate([seg.start], k)
            np.testing.assert_allclose(left, right, atol=1e-8 * max(1.0, float(np.abs(left).max())))
    with pytest.raises(sc.PlanningError, match="show"):
        choreo.evaluate([choreo.end + 1.0])


def test_verify_proves_the_show_safe_and_matches_dense_sampling(choreo: Choreography) -> None:
    report = choreo.verify()
    assert report.safe, report.violations
    t = np.linspace(choreo.start, choreo.end, 8001)
    p = choreo.evaluate(t)
    i, j = np.triu_indices(9, 1)
    sep = np.linalg.norm((p[:, i] - p[:, j]) / np.array(choreo.collision.radii), axis=-1).min()
    assert report.min_separation <= sep + 1e-9
    assert report.min_separation >= min(sep, 3.0) - 1e-3
    speed = np.linalg.norm(choreo.evaluate(t, 1), axis=-1).max()
    assert speed - 1e-9 <= report.peak_speed <= speed + 1e-2
    assert report.continuity_error <= 1e-9
    assert [s.name for s in report.per_segment] == [s.name for s in choreo.segments]
    doc = report.to_dict()
    assert doc["safe"] is True and len(doc["per_segment"]) == 5
    assert "Verdict: SAFE" in report.to_markdown()


def test_verify_catches_a_broken_show(choreo: Choreography) -> None:
    # Replace the rotation by one whose drones sit on top of each other: verify must name them.
    seg = choreo.segments[3]
    mp = seg.trajectory
    squeezed = mp.replace(
        center=mp.center * 0.05, sin_amplitudes=mp.sin_amplitudes * 0.05, cos_amplitudes=mp.cos_amplitudes * 0.05
    )
    broken = Choreography(
        [
            *choreo.segments[:3],
            PlannedSegment(seg.name, seg.kind, seg.start, seg.end, squeezed, seg.order),
            *choreo.segments[4:],
        ],
        limits=choreo.limits,
        collision=choreo.collision,
        name="broken",
    )
    report = broken.verify()
    assert not report.safe
    kinds = {v.kind for v in report.violations}
    assert "separation" in kinds and "continuity" in kinds
    sep = next(v for v in report.violations if v.kind == "separation")
    assert sep.message.startswith("spin:") and len(sep.drones) == 2
    assert "NOT SAFE" in report.to_markdown()


def test_plans_are_deterministic_whatever_the_executor(show: sc.Show, choreo: Choreography) -> None:
    again = sc.plan_show(show, executor=None)
    for a, b in zip(choreo.plans, again.plans, strict=True):
        assert np.array_equal(a.control_points, b.control_points)
        assert np.array_equal(a.assignment, b.assignment)


def test_primitives_pickle_for_process_pools(show: sc.Show) -> None:
    mp = show.primitives()[0]
    back = pickle.loads(pickle.dumps(mp))
    assert back.name == mp.name and np.array_equal(back.sin_amplitudes, mp.sin_amplitudes)


def test_sync_primitives_commands_compensated_references(show: sc.Show, choreo: Choreography) -> None:
    from swarmchoreo.sync import compensation_factors, default_response

    synced = loads_show(SHOW.replace("sync: {mode: none}", "sync: {mode: primitives}"), file="synced.yaml")
    comp = sc.plan_show(synced, executor=ThreadPoolExecutor(2))
    assert comp.sync is SyncMode.PRIMITIVES and comp.success
    response = default_response()
    wave = show.primitives()[0]
    # The desired motion is the designed one; the command is the compensated primitive.
    assert comp.segments[1].trajectory is not comp.segments[1].command
    np.testing.assert_array_equal(comp.segments[1].trajectory.sin_amplitudes, wave.sin_amplitudes)
    commanded = comp.segments[1].command
    kappa, _ = compensation_factors(wave, response)
    # The z amplitude of the wave is scaled by 1/|H(j w)| in z (paper eq. 7).
    amp = np.hypot(commanded.sin_amplitudes[0, :, 2], commanded.cos_amplitudes[0, :, 2])
    np.testing.assert_allclose(amp, kappa[0, 2] * np.abs(wave.sin_amplitudes[0, :, 2]), rtol=1e-12)
    assert abs(kappa[0, 2] - 1.0) > 0.02  # a real correction (full feed-forward overshoots at 0.5 Hz: kappa < 1)
    # Same desired plans as without sync, command plans with the same assignments.
    for a, b in zip(choreo.plans, comp.plans, strict=True):
        np.testing.assert_array_equal(a.control_points, b.control_points)
    assert len(comp.command_plans) == len(comp.plans)
    for p, c in zip(comp.plans, comp.command_plans, strict=True):
        np.testing.assert_array_equal(p.assignment, c.assignment)
        assert c.success
    assert comp.verify().safe


def test_a_choreography_is_immutable(choreo: Choreography) -> None:
    with pytest.raises(AttributeError, match="immutable"):
        choreo.reference = object()  # type: ignore[misc]
    with pytest.raises(AttributeError, match="immutable"):
        choreo.sync = SyncMode.FULL  # type: ignore[misc]
    assert choreo.verify() is choreo.verify()  # proven once, cached out of sight
    with pytest.raises(ValueError):
        choreo.home[0, 0] = 5.0  # type: ignore[index]
    back = pickle.loads(pickle.dumps(choreo))
    t = np.linspace(choreo.start, choreo.end, 20)
    np.testing.assert_array_equal(back.evaluate(t), choreo.evaluate(t))


def test_sync_full_commands_a_feasible_compensated_reference(choreo: Choreography) -> None:
    # Without takeoff and landing (the floor fade is tested with them in test_flight_safety).
    text = SHOW.replace("sync: {mode: none}", "sync: {mode: full}")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("home:"))
    synced = loads_show(text, file="synced.yaml")
    full = sc.plan_show(synced, executor=ThreadPoolExecutor(2))
    assert full.sync is SyncMode.FULL and full.reference is not None
    ref = full.command()
    assert ref is not full and ref.reference is full.reference and ref.segments == full.segments
    t = np.linspace(full.start, full.end, 50)
    assert ref.evaluate(t).shape == (50, 9, 3)
    # The correction leads the motion: it differs from the desired motion where the drones move.
    assert np.max(np.abs(ref.evaluate(t) - full.evaluate(t))) > 0.01
    # The measured table is inverted; its roll-off ends at the highest measured frequency (2 Hz), and the
    # full feed-forward loop never falls to 1/FULL_SYNC_MAX_AMPLIFICATION below it.
    model, bw = full.reference.model, full.reference.bandwidth_hz
    assert model.kind == "table" and bw + full.reference.rolloff_hz == pytest.approx(2.0)
    gains = [abs(model.response(np.linspace(0, 2.0, 201), axis=i)) for i in full.reference.axes]
    assert min(float(g.min()) for g in gains) >= 1.0 / FULL_SYNC_MAX_AMPLIFICATION
    # The command stays inside the command envelope (the show's box grown by 0.1 m).
    lo = np.asarray(full.command_limits.box_min) - 1e-6
    assert np.all(ref.evaluate(np.linspace(full.start, full.end, 400)) >= lo)
    assert full.command_limits == synced.limits.command_envelope()


def test_builtin_response_matches_a_fresh_identification() -> None:
    from swarmchoreo.sim import simulate
    from swarmchoreo.sync import default_response

    for path in ("position", "full"):
        shipped = default_response(setpoints=path)
        fresh = sc.identify(frequencies_hz=[0.5, 1.0], simulator=simulate, setpoints=path)
        np.testing.assert_allclose(np.abs(fresh.at([0.5, 1.0])), np.abs(shipped.at([0.5, 1.0])), rtol=0.01)
        assert f"setpoints={path!r}" in shipped.source


def test_a_dask_cluster_plans_the_same_show_byte_for_byte(show: sc.Show, choreo: Choreography) -> None:
    from dask.distributed import Client, LocalCluster

    from swarmchoreo.io.planfile import plan_arrays

    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        remote = sc.plan_show(show, executor=client.get_executor())
    assert plan_arrays(remote) == plan_arrays(choreo)


def test_per_drone_table_matches_brute_force(choreo: Choreography) -> None:
    from swarmchoreo.choreography.proof import PER_DRONE_RATE_HZ

    report = choreo.verify()
    t = np.unique(np.append(np.arange(choreo.start, choreo.end, 1.0 / PER_DRONE_RATE_HZ), choreo.end))
    p = choreo.evaluate(t) / np.array(choreo.collision.radii)
    d = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1) + np.eye(9) * 1e9  # (T, N, N)
    speed = np.linalg.norm(choreo.evaluate(t, 1), axis=-1).max(axis=0)
    assert [r.drone for r in report.per_drone] == list(range(9))
    for row in report.per_drone:
        assert row.min_separation == pytest.approx(d[:, row.drone].min(), rel=1e-9)
        assert row.closest_drone == int(np.unravel_index(np.argmin(d[:, row.drone]), d[:, row.drone].shape)[1])
        assert row.peak_speed == pytest.approx(speed[row.drone], rel=1e-9)
        # Sampled figures never beat the certified ones.
        assert row.min_separation >= report.min_separation - 1e-12
        assert row.peak_speed <= report.peak_speed + 1e-12
    assert "## Per drone" in report.to_markdown()


def test_a_choreography_holds_commands_only_for_its_sync_mode(choreo: Choreography) -> None:
    from swarmchoreo.core.errors import PlanningError

    with pytest.raises(PlanningError, match="whole-show reference"):
        Choreography(choreo.segments, limits=choreo.limits, collision=choreo.collision, reference=object())
    with pytest.raises(PlanningError, match="whole-show reference"):
        Choreography(choreo.segments, limits=choreo.limits, collision=choreo.collision, sync="full")
    seg = choreo.segments[1]
    commanded = [*choreo.segments[:1], PlannedSegment(seg.name, seg.kind, seg.start, seg.end, seg.trajectory,
                                                      seg.order, command=seg.trajectory), *choreo.segments[2:]]
    with pytest.raises(PlanningError, match="per-segment commands"):
        Choreography(commanded, limits=choreo.limits, collision=choreo.collision, sync="none")
    with pytest.raises(ValueError, match="unknown sync mode"):
        Choreography(choreo.segments, limits=choreo.limits, collision=choreo.collision, sync="sideways")
    # without sync the command is the desired motion itself
    assert choreo.command() is choreo and choreo.desired_only() is choreo


def _crossing_pair() -> Choreography:
    """Two drones 1 m apart in x that pass within 0.1 m: x0 = 0.45 sin(pi t / 2), x1 = 1 - 0.45 sin(pi t / 2)
    (closest at t = 1 s)."""
    pts = np.array([[0.0, 0.0, 1.2], [1.0, 0.0, 1.2]])
    sin_a = np.zeros((1, 2, 3))
    sin_a[0, 0, 0], sin_a[0, 1, 0] = 0.45, -0.45
    mp = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=sin_a, cos_amplitudes=np.zeros((1, 2, 3)),
                            frequencies=[np.pi / 2], start=0.0, end=4.0)
    limits = sc.Limits((-2.5, -2.5, 0.0), (2.5, 2.5, 2.5), 3.0, 12.0)
    return Choreography([PlannedSegment("cross", "primitive", 0.0, 4.0, mp, np.arange(2))], limits=limits,
                        collision=sc.Ellipsoid((0.28, 0.28, 0.85)), name="cross")


def test_safety_report_names_the_drones_as_the_exports_do() -> None:
    report = _crossing_pair().verify()
    assert not report.safe
    sep = next(v for v in report.violations if v.kind == "separation")
    assert sep.drones == (0, 1) and sep.message.startswith("cross: cf01 and cf02: separation")
    md = report.to_markdown()
    assert "Closest approach: cf01 and cf02 at [t = " in md and "](viewer.html#t=" in md
    assert "- **separation**: cross: cf01 and cf02: separation" in md
    rows = [line for line in md.splitlines() if line.startswith("| cf0")]
    assert [row.split(" | ")[0] for row in rows] == ["| cf01", "| cf02"]  # per-drone table, 'drone' column
    assert [row.split(" | ")[2] for row in rows] == ["cf02", "cf01"]  # 'with drone' column
    assert "drones 0 and 1" not in md and "drone 0" not in md

    doc = json.loads(report.to_json())
    (v,) = [v for v in doc["violations"] if v["kind"] == "separation"]
    assert v["drones"] == ["cf01", "cf02"] and v["drone_indices"] == [0, 1]
    assert v["measured"] is True and v["axis"] is None and v["limit"] == 1.0
    assert v["time"] == pytest.approx(1.0, abs=0.05) and v["value"] == pytest.approx(0.1 / 0.28, abs=1e-3)
    assert v["message"] == sep.message
    assert doc["closest"]["drones"] == ["cf01", "cf02"] and doc["closest"]["drone_indices"] == [0, 1]
    assert doc["per_segment"][0]["closest"]["drones"] == ["cf01", "cf02"]
    first, second = doc["per_drone"]
    assert (first["drone"], first["drone_index"], first["closest_drone"], first["closest_drone_index"]) == (
        "cf01", 0, "cf02", 1)
    assert (second["drone"], second["closest_drone"]) == ("cf02", "cf01")
