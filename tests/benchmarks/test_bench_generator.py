"""The benchmark generator (random primitive pairs as in the paper) and the benchmark runner."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.benchmarks import transitions as bt
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.primitives.checks import check_primitive

ARRAYS = ("points", "center", "sin_amplitudes", "cos_amplitudes", "frequencies")


def assert_same_case(a: bt.BenchCase, b: bt.BenchCase) -> None:
    assert a.start == b.start and a.end == b.end and a.kinds == b.kinds
    for pa, pb in ((a.mp1, b.mp1), (a.mp2, b.mp2)):
        assert pa.name == pb.name and pa.start == pb.start and pa.end == pb.end
        for name in ARRAYS:
            x, y = getattr(pa, name), getattr(pb, name)
            assert x.shape == y.shape and x.tobytes() == y.tobytes(), name


def dense_figures(mp: sc.MotionPrimitive, radii: tuple[float, float, float], n: int = 4001) -> dict[str, float]:
    """Brute-force figures on a dense grid (independent of the certified checker)."""
    t = np.linspace(mp.start, mp.end, n)
    p = mp.evaluate(t)
    i, j = np.triu_indices(mp.n_drones, 1)
    sep = np.linalg.norm((p[:, i] - p[:, j]) / np.asarray(radii), axis=-1)
    return dict(
        sep=float(sep.min()),
        speed=float(np.linalg.norm(mp.evaluate(t, 1), axis=-1).max()),
        acc=float(np.linalg.norm(mp.evaluate(t, 2), axis=-1).max()),
        low=float(p.min()), lows=p.min(axis=(0, 1)), highs=p.max(axis=(0, 1)),
    )


@pytest.fixture(scope="module")
def sim_batch() -> list[bt.BenchCase]:
    return bt.cases(30, seed=5, n_drones=25, collision="sim")


def test_same_seed_same_arrays_and_other_seed_differs() -> None:
    a = bt.case(3, seed=7)
    b = bt.case(3, seed=7)
    assert_same_case(a, b)
    c = bt.case(3, seed=8)
    assert (a.start, a.mp1.name) != (c.start, c.mp1.name)


def test_case_recreated_alone_equals_batch_case(sim_batch: list[bt.BenchCase]) -> None:
    for k in (0, 7, 29):
        alone = bt.case(k, seed=5, n_drones=25, collision="sim")
        assert alone.index == k and alone.seed == 5
        assert_same_case(alone, sim_batch[k])
    # A batch that starts later holds the same cases.
    shifted = bt.cases(2, seed=5, first=7)
    assert_same_case(shifted[0], sim_batch[7])


def test_case_generator_is_the_spawned_seed_sequence() -> None:
    child = np.random.SeedSequence(5).spawn(4)[3]
    ours = bt.case_rng(5, 3)
    assert np.array_equal(np.random.default_rng(child).random(8), ours.random(8))


@pytest.mark.parametrize("radii", ["sim", "exp"])
def test_generated_primitives_are_valid_at_their_radii(radii: str) -> None:
    batch = bt.cases(5, seed=21, collision=radii)
    limits = bt.generation_limits()
    for bench in batch:
        assert bench.collision.radii == bt.RADII[radii]
        # Each primitive is valid over its window and the lead beyond it on the transition's side.
        led = (bench.mp1.over(bench.mp1.start, bench.start + bt.BOUNDARY_LEAD),
               bench.mp2.over(bench.end - bt.BOUNDARY_LEAD, bench.mp2.end))
        for mp in led:
            assert mp.n_drones == 25
            assert check_primitive(mp, limits=limits, collision=bench.collision).safe
            dense = dense_figures(mp, bt.RADII[radii])
            assert dense["sep"] >= 1.0
            assert dense["speed"] <= bt.MAX_VELOCITY and dense["acc"] <= bt.MAX_ACCELERATION
            assert np.all(dense["lows"] >= limits.lower) and np.all(dense["highs"] <= limits.upper)


def test_timing_windows_and_durations(sim_batch: list[bt.BenchCase]) -> None:
    durations = np.array([c.duration for c in sim_batch])
    assert np.all(durations >= 2.0) and np.all(durations <= 8.0)
    assert durations.max() - durations.min() > 2.0  # drawn over the range, not a constant
    for c in sim_batch:
        assert c.mp1.end == c.start and c.mp2.start == c.end
        assert 4.0 <= c.mp1.duration <= 8.0 and 4.0 <= c.mp2.duration <= 8.0
    starts = np.array([c.start for c in sim_batch])
    assert np.all((starts >= 10.0) & (starts <= 40.0)) and np.ptp(starts) > 10.0


def _tilt_deg(mp: sc.MotionPrimitive) -> float:
    """Angle (deg) between the spin axis of a rigid rotation and vertical, from its amplitudes."""
    a, b = mp.sin_amplitudes[0], mp.cos_amplitudes[0]
    k = int(np.argmax(np.linalg.norm(a, axis=1)))
    normal = np.cross(a[k], b[k])
    return float(np.degrees(np.arccos(abs(normal[2]) / np.linalg.norm(normal))))


def test_kinds_modes_and_tilts_vary(sim_batch: list[bt.BenchCase]) -> None:
    kinds = [k for c in sim_batch for k in c.kinds]
    assert set(kinds) == set(bt.KINDS)
    waves = [mp for c in sim_batch for mp in (c.mp1, c.mp2) if mp.name.startswith("wave")]
    rotations = [mp for c in sim_batch for mp in (c.mp1, c.mp2) if mp.name.startswith("rotation")]
    assert {mp.n_modes for mp in waves} == {1, 2, 3}
    assert all(mp.n_modes == 1 for mp in rotations)
    tilts = [_tilt_deg(mp) for mp in rotations]
    assert max(tilts) > 10.0 and min(tilts) < max(tilts) - 5.0
    # Both spin directions: the spin axis points up for some and down for others.
    ups = {bool(np.cross(mp.sin_amplitudes[0][-1], mp.cos_amplitudes[0][-1])[2] > 0) for mp in rotations}
    assert ups == {True, False}
    # Amplitudes of waves point in all directions, not only along z.
    horizontal = [np.abs(mp.sin_amplitudes[..., :2]).max() for mp in waves]
    assert max(horizontal) > 0.05
    # Frequencies are spread out (random phases at the boundary come from random times as well).
    freqs = np.concatenate([mp.frequencies for mp in waves])
    assert np.all(freqs > 0) and np.ptp(freqs) > 1.0


def test_layout_sizes_fit_the_density(sim_batch: list[bt.BenchCase]) -> None:
    for c in sim_batch:
        for mp in (c.mp1, c.mp2):
            kind = mp.name.split(":")[0]
            pts = mp.points
            if kind == "wave-grid":
                span = np.ptp(pts[:, :2], axis=0)
                assert np.all((span >= 3.0 - 1e-9) & (span <= 4.0 + 1e-9))
            elif kind in ("rotation-rings", "rotation-disc"):
                r = np.hypot(pts[:, 0], pts[:, 1]).max()
                assert 0.9 <= r <= 2.0 + 1e-9


def test_density_scaling_of_the_space() -> None:
    assert bt.default_space(25) == ((-2.5, -2.5, 0.0), (2.5, 2.5, 2.0))
    lo, hi = bt.default_space(100)
    assert np.allclose(np.subtract(hi, lo), (10.0, 10.0, 2.0))
    lo, hi = bt.default_space(1000)
    assert np.allclose(np.subtract(hi, lo)[:2], 5.0 * math.sqrt(40.0)) and hi[2] - lo[2] == 2.0
    big = bt.case(0, seed=1, n_drones=100, collision="sim")
    assert big.n_drones == 100
    for mp in (big.mp1, big.mp2):
        assert check_primitive(mp, limits=bt.generation_limits(n_drones=100), collision=big.collision).safe


@pytest.mark.parametrize("n", [25, 100])
def test_layout_sizes_scale_with_the_square_root_of_the_drone_count(n: int) -> None:
    scale = math.sqrt(n / 25)
    lo, hi = bt.default_space(n)
    limits = bt.generation_limits(n_drones=n)
    ell = sc.Ellipsoid(bt.RADII["sim"])
    rng = np.random.default_rng(12)
    for kind, low, high in (("wave-grid", 3.0, 4.0), ("rotation-disc", 3.0, 4.0), ("rotation-rings", 2.0, 4.0),
                            ("rotation-cone", 2.4, 4.0)):
        for _ in range(3):
            mp = bt.random_primitive(rng, n_drones=n, space_min=lo, space_max=hi, limits=limits, collision=ell,
                                     start=0.0, end=4.0, kinds=[kind], check=False)
            assert mp.name.startswith(kind)
            # Horizontal extent of the layout (body frame for rotations: the radius is yaw invariant).
            pts = mp.points
            if kind == "wave-grid":
                extent = float(np.ptp(pts[:, 0]))
            else:
                extent = 2 * float(np.hypot(pts[:, 0], pts[:, 1]).max())
            assert low * scale - 1e-9 <= extent <= high * scale + 1e-9, (kind, extent)


def test_rejections_are_counted() -> None:
    stats = bt.GeneratorStats()
    batch = bt.cases(8, seed=3, collision="exp", stats=stats)
    assert stats.n_accepted == 16
    assert stats.n_rejected == sum(c.rejections for c in batch)
    assert stats.n_rejected > 0  # the large experiment radii do reject draws
    allowed = {"separation", "speed", "acceleration", "box", "free-fall", "tilt", "thrust", "layout", "box-fit",
               "boundary-approach", "other"}
    assert set(stats.by_reason()) <= allowed
    assert 0.0 < stats.rejection_rate < 1.0


def test_a_primitive_failing_only_just_beyond_its_window_is_a_boundary_approach() -> None:
    # Case 6 of seed 0 (experiment radii) redraws a primitive whose only violation lies in the lead.
    stats = bt.GeneratorStats()
    bench = bt.case(6, seed=0, collision="exp", stats=stats)
    assert stats.by_reason().get("boundary-approach", 0) >= 1
    limits = bt.generation_limits()
    for mp in (bench.mp1.over(bench.mp1.start, bench.start + bt.BOUNDARY_LEAD),
               bench.mp2.over(bench.end - bt.BOUNDARY_LEAD, bench.mp2.end)):
        assert check_primitive(mp, limits=limits, collision=bench.collision).safe


def test_impossible_space_raises_a_primitive_error() -> None:
    rng = np.random.default_rng(0)
    lo, hi = (-0.4, -0.4, 0.0), (0.4, 0.4, 2.0)
    with pytest.raises(sc.PrimitiveError, match="no valid"):
        bt.random_primitive(rng, n_drones=25, space_min=lo, space_max=hi, limits=bt.generation_limits((lo, hi)),
                            collision=sc.Ellipsoid(bt.RADII["exp"]), start=0.0, end=5.0, max_attempts=5)
    with pytest.raises(sc.PrimitiveError, match="unknown radii"):
        bt.case(0, seed=0, collision="huge")


def test_pairwise_reference_matches_closed_form_and_scales() -> None:
    from swarmchoreo.planning.cost import min_snap_cost_matrix

    bench = bt.case(0, seed=2, n_drones=25, check=False)
    s, e = bt._boundary_derivatives(bench)
    s, e = s[:, :6], e[:, :6]
    slow = bt.pairwise_min_snap_costs(s, e, duration=bench.duration)
    fast = min_snap_cost_matrix(s, e, duration=bench.duration, degree=14)
    assert slow.shape == (6, 6)
    assert np.allclose(fast, slow, rtol=1e-8, atol=1e-10 * slow.max())
    # Rest-to-rest over L metres in T seconds costs L^2 T^-7 times the unit cost.
    rest = np.zeros((5, 1, 3))
    goal = rest.copy()
    goal[0, 0, 0] = 1.0
    unit = bt.pairwise_min_snap_costs(rest, goal, duration=1.0)[0, 0]
    goal[0, 0, 0] = 3.0
    assert bt.pairwise_min_snap_costs(rest, goal, duration=2.0)[0, 0] == pytest.approx(9.0 * unit / 2.0**7)
    assert unit > 0


def test_reason_categories_are_the_typed_failure_reasons() -> None:
    from swarmchoreo.planning.outcome import FailureReason

    assert bt.reason_category(str(FailureReason.COLLISION_UNRESOLVED)) == "collision unresolved"
    assert bt.reason_category(str(FailureReason.VERIFICATION_FAILED)) == "verification failed"
    assert bt.reason_category("error: ValueError: boom 3") == "error: ValueError"
    assert bt.reason_category("generation: no valid wave") == "generation failed"


def _check_rows(result: bt.BenchResult, pairs: int, radii: tuple[str, ...], combos: int) -> None:
    assert len(result.rows) == pairs * len(radii) * combos
    for row in result.rows:
        assert row.radii in radii and 0 <= row.case < pairs
        assert isinstance(row.success, bool)
        assert math.isfinite(row.time_s) and row.time_s > 0
        assert 2.0 <= row.duration <= 8.0 and row.n_drones == 25
        if row.success:
            assert row.min_separation >= 1.0 - 1e-9
            assert row.reason == "ok"
        else:
            assert row.reason and row.reason != "ok"
            assert row.reason.startswith(("error: ", "generation: ")) or row.reason in {str(f) for f in FailureReason}


def test_tiny_benchmark_run_in_process() -> None:
    seen: list[tuple[int, int]] = []
    result = bt.run_benchmark(pairs=2, drones=25, radii="sim", backends="scp", assignments="all", workers=1, seed=4,
                              progress=lambda d, t: seen.append((d, t)))
    _check_rows(result, 2, ("sim",), 2)
    assert [r.assignment for r in result.rows[:2]] == ["min-snap", "euclidean"]
    assert seen[0] == (0, 4) and seen[-1] == (4, 4)
    # The rows re-plan the recreated cases: same case, same plan outcome.
    bench = bt.case(1, seed=4, collision="sim")
    plan = sc.plan_transition(bench.mp1, bench.mp2, start=bench.start, end=bench.end, limits=bench.limits,
                              collision=bench.collision, backend="scp", seed=4)
    row = next(r for r in result.rows if r.case == 1 and r.assignment == "min-snap")
    assert row.success == plan.success and row.kinds == " -> ".join(bench.kinds)
    summaries = result.summaries()
    assert [(g.backend, g.assignment) for g in summaries] == [("scp", "min-snap"), ("scp", "euclidean")]
    for g in summaries:
        assert g.plans == 2 and 0 <= g.successes <= 2
        assert sum(g.failures.values()) == g.plans - g.successes
        assert g.time_median <= g.time_p95
    text = result.text()
    assert "success" in text and "min-snap" in text
    data = json.loads(json.dumps(result.to_dict()))
    assert len(data["rows"]) == 4 and data["config"]["pairs"] == 2


def test_benchmark_in_worker_processes_matches_in_process() -> None:
    kwargs = dict(pairs=1, drones=25, radii="exp", backends=("scp",), assignments=("min-snap",), seed=9)
    local = bt.run_benchmark(workers=1, **kwargs)  # type: ignore[arg-type]
    pooled = bt.run_benchmark(workers=2, **kwargs)  # type: ignore[arg-type]
    _check_rows(pooled, 1, ("exp",), 1)
    assert [(r.case, r.success, r.kinds) for r in pooled.rows] == [(r.case, r.success, r.kinds) for r in local.rows]
    assert pooled.generation["exp"].n_accepted == 2


def test_bad_runner_arguments_are_clear_errors() -> None:
    with pytest.raises(sc.PlanningError, match="unknown backend"):
        bt.run_benchmark(pairs=1, backends="fast")
    with pytest.raises(sc.PlanningError, match="unknown assignment"):
        bt.run_benchmark(pairs=1, assignments="random")
    with pytest.raises(sc.PlanningError, match="pairs"):
        bt.run_benchmark(pairs=0)


def test_main_cli_prints_tables_and_writes_json(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from io import StringIO

    from rich.console import Console

    buffer = StringIO()
    out = tmp_path / "sub" / "bench.json"
    calls: list[tuple[int, int]] = []
    result = bt.main_cli(1, 25, 1, radii="exp", backend="scp", seed=3, json_path=out, cost_matrix_sizes=(30, 12),
                         progress=lambda d, t: calls.append((d, t)), console=Console(file=buffer, width=200))
    text = buffer.getvalue()
    assert "Transition planning" in text and "Generation (rejection sampling" in text and "cost matrix" in text
    assert calls[-1] == (1, 1)
    data = json.loads(out.read_text())
    assert data["config"]["radii"] == {"exp": [0.28, 0.28, 0.85]}
    cm = result.cost_matrix
    assert cm is not None and cm.n_large == 30 and cm.n_small == 12
    assert cm.max_relative_difference < 1e-8 and cm.pairwise_time_small > 0
    assert data["cost_matrix"]["speedup"] == pytest.approx(cm.speedup)


def test_windows_at_1000_drones_meet_the_straight_line_bound() -> None:
    """Every drawn window lets some assignment fly each move on a straight line within the fractions of
    the limits: checked with an independent 0/1 assignment (a pairing is allowed when its average speed
    and its rest-to-rest bang-bang acceleration 4 d / T^2 are within the fractions)."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    stats = bt.GeneratorStats()
    for k in range(3):
        c = bt.case(k, seed=0, n_drones=1000, collision="sim", stats=stats, check=False)
        assert c.mp2.start == c.end and c.mp1.end == c.start
        d = cdist(c.mp1.evaluate(np.array([c.start]))[0], c.mp2.evaluate(np.array([c.end]))[0])
        t = c.duration
        lim = bt.generation_limits(n_drones=1000)
        bad = (d > bt.WINDOW_SPEED_FRACTION * lim.max_velocity * t) | (
            4.0 * d / t**2 > bt.WINDOW_ACCELERATION_FRACTION * lim.max_acceleration
        )
        rows, cols = linear_sum_assignment(bad.astype(float))
        assert bad[rows, cols].sum() == 0
    # At 1000 drones the 2-8 s draw is often too short: the lengthenings are tallied as window rejections.
    assert sum(v for (kind, _), v in stats.rejected.items() if kind == "window") > 0


def test_main_cli_piped_prints_a_progress_line_per_step(capsys) -> None:  # type: ignore[no-untyped-def]
    from io import StringIO

    from rich.console import Console

    bt.main_cli(2, 25, 1, radii="sim", backend="scp", seed=3, cost_matrix=False,
                console=Console(file=StringIO(), width=200))
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("planning:")]
    assert [ln.split(" plans")[0] for ln in lines] == ["planning: 0/2", "planning: 1/2", "planning: 2/2"]
