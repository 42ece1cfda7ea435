"""Scaling of the planner: the broad phase, the split into independent groups, a formerly slow case."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.benchmarks.transitions import case
from swarmchoreo.core.certify import overlapping_pairs
from swarmchoreo.planning.basis import boundary_vector
from swarmchoreo.planning.candidates import candidates
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.planning.resolve import (
    NEIGHBOUR_REACH,
    SAMPLE_MARGIN,
    ResolveProblem,
    SampleBoxes,
    collision_groups,
    near_samples,
    resolve,
    sample_collisions,
    sample_grid,
)
from swarmchoreo.planning.verify import boundary_derivatives

RADII = np.array([0.14, 0.14, 0.35])


def _brute_box_pairs(lo: np.ndarray, hi: np.ndarray, margin: np.ndarray) -> set[tuple[int, int]]:
    out = set()
    for i in range(len(lo)):
        for j in range(i + 1, len(lo)):
            if np.all(lo[j] - margin / 2 < hi[i] + margin / 2) and np.all(lo[i] - margin / 2 < hi[j] + margin / 2):
                out.add((i, j))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_box_broad_phase_finds_exactly_the_brute_force_pairs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(70, 260))  # above the brute-force size, so the tree or the sweep answers
    lo = rng.uniform(0.0, 30.0, size=(n, 3)) * [1.0, 1.0, 0.1]
    size = rng.exponential(0.4, size=(n, 3))
    if seed % 2:
        size[rng.integers(n, size=3)] *= 60.0  # a few long swept boxes (the sweep's case)
    hi = lo + size
    margin = rng.uniform(0.1, 1.5, size=3)
    i, j = overlapping_pairs(lo, hi, margin)
    found = list(zip(i.tolist(), j.tolist(), strict=True))
    assert found == sorted(found)  # lexicographic, no duplicates
    assert set(found) == _brute_box_pairs(lo, hi, margin)


@pytest.mark.parametrize("seed", range(4))
def test_sampled_collisions_are_the_brute_force_pairs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, k = 150, 12
    start = rng.uniform([-6, -6, 0.2], [6, 6, 1.8], size=(n, 3))
    end = start + rng.normal(scale=1.5 if seed % 2 else 0.3, size=(n, 3))
    pos = start[:, None] + np.linspace(0, 1, k)[None, :, None] * (end - start)[:, None]
    pairs, sep = sample_collisions(pos, RADII, SAMPLE_MARGIN)
    expect = {}
    for a in range(n):
        for b in range(a):
            s = min(np.linalg.norm((pos[a, t] - pos[b, t]) / RADII) for t in range(k))
            if s < SAMPLE_MARGIN:
                expect[(a, b)] = s
    assert {(int(a), int(b)) for a, b in pairs} == set(expect)
    for (a, b), s in zip(pairs.tolist(), sep.tolist(), strict=True):
        assert s == pytest.approx(expect[(a, b)], rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_near_samples_are_the_brute_force_samples(seed: int) -> None:
    # A drone's close (drone, sample) pairs, found through the drones' chunk boxes, against measuring every
    # drone at every sample; with long crossing moves, one radius per drone, and a drone left out.
    rng = np.random.default_rng(seed)
    n, f = 120, 75  # 75 samples: the last chunk is short
    start = rng.uniform([-2.5, -2.5, 0.2], [2.5, 2.5, 1.8], size=(n, 3))
    end = start + rng.normal(scale=2.0 if seed % 2 else 0.4, size=(n, 3))
    pos = start[:, None] + np.linspace(0, 1, f)[None, :, None] * (end - start)[:, None]
    me, other = (int(v) for v in rng.choice(n, size=2, replace=False))
    pos[me] = pos[other] + np.linspace(-1.0, 1.0, f)[:, None] * np.array([1.0, 0.5, 0.2])  # passes through
    boxes = SampleBoxes.of(pos)
    radius = rng.uniform(1.0, 1.6, size=n) if seed >= 2 else 1.6
    got = near_samples(pos[me], pos, boxes, radius, RADII, me)
    rad = np.broadcast_to(radius, (n,))
    expect = [(m, k) for m in range(n) if m != me for k in range(f)
              if np.linalg.norm((pos[me, k] - pos[m, k]) / RADII) < rad[m]]
    assert len(expect) > 0
    assert [tuple(map(int, r)) for r in got] == expect  # the same pairs, in (drone, sample) order
    # A drone moved: its boxes follow, and so do the pairs found.
    pos[me] = pos[(me + 1) % n] + 0.01
    boxes.update(me, pos[me])
    got = near_samples(pos[me], pos, boxes, 1.0, RADII, me)
    assert any(int(m) == (me + 1) % n for m, _ in got)
    expect = [(m, k) for m in range(n) if m != me for k in range(f)
              if np.linalg.norm((pos[me, k] - pos[m, k]) / RADII) < 1.0]
    assert [tuple(map(int, r)) for r in got] == expect


def test_collision_groups_are_components_with_their_neighbours() -> None:
    rng = np.random.default_rng(3)
    n, k = 120, 8
    base = rng.uniform([-8, -8, 0.2], [8, 8, 1.8], size=(n, 3))
    base[100:] = base[:20] + np.array([0.1, 0.0, 0.0])  # 20 close pairs, some of them near each other
    pos = np.repeat(base[:, None], k, axis=1) + rng.normal(scale=0.02, size=(n, k, 3))
    pairs, _ = sample_collisions(pos, RADII, SAMPLE_MARGIN)
    assert pairs.shape[0] >= 20
    groups = collision_groups(pos, RADII, pairs)
    assert any(nb.size for _, nb in groups) and len(groups) > 1
    # Brute force: union-find over the collision pairs and the reach pairs among colliding drones.
    colliding = sorted({int(v) for v in pairs.ravel()})
    parent = {d: d for d in colliding}

    def find(d: int) -> int:
        while parent[d] != d:
            d = parent[d]
        return d

    def near(a: int, b: int, reach: float) -> bool:
        lo_a, hi_a, lo_b, hi_b = pos[a].min(0), pos[a].max(0), pos[b].min(0), pos[b].max(0)
        m = reach * RADII / 2
        return bool(np.all(lo_b - m < hi_a + m) and np.all(lo_a - m < hi_b + m))

    links = [tuple(p) for p in pairs.tolist()]
    links += [(a, b) for a in colliding for b in colliding if a < b and near(a, b, NEIGHBOUR_REACH)]
    for a, b in links:
        parent[find(a)] = find(b)
    expect_members = {}
    for d in colliding:
        expect_members.setdefault(find(d), []).append(d)
    got_members = sorted(tuple(m.tolist()) for m, _ in groups)
    assert got_members == sorted(tuple(v) for v in expect_members.values())
    for members, neighbours in groups:
        expect = {o for o in range(n) if o not in colliding and any(near(o, m, NEIGHBOUR_REACH) for m in members)}
        assert set(neighbours.tolist()) == expect
    grouped = {int(d) for m, nb in groups for d in (*m, *nb)}
    assert grouped < set(range(n))  # far, quiet drones are in no group


def _swap_cluster(centre: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Four drones on a square that cross to the opposite corners (every pair meets in the middle)."""
    square = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]])
    p = centre + square + rng.normal(scale=0.03, size=(4, 3))
    return p, p[[2, 3, 0, 1]]


def _two_cluster_problem() -> ResolveProblem:
    rng = np.random.default_rng(5)
    a0, a1 = _swap_cluster(np.array([-3.0, 0.0, 1.0]), rng)
    b0, b1 = _swap_cluster(np.array([3.0, 0.0, 1.0]), rng)
    still = np.array([[0.0, 3.0, 1.0], [0.0, -3.0, 1.0]])
    p0, p1 = np.vstack([a0, b0, still]), np.vstack([a1, b1, still])
    zeros = np.zeros((1, len(p0), 3))
    mp1 = sc.MotionPrimitive(p0, center=p0, sin_amplitudes=zeros, cos_amplitudes=zeros, frequencies=[1.0],
                             start=0.0, end=10.0)
    mp2 = sc.MotionPrimitive(p1, center=p1, sin_amplitudes=zeros, cos_amplitudes=zeros, frequencies=[1.0],
                             start=14.0, end=20.0)
    limits = sc.Limits(box_min=(-5, -5, 0), box_max=(5, 5, 2), max_velocity=3.0, max_acceleration=10.0)
    d = boundary_vector(boundary_derivatives(mp1, 10.0), boundary_derivatives(mp2, 14.0), 4.0)
    cand = candidates(d, duration=4.0, limits=limits, degree=14)
    assert not cand.failed
    return ResolveProblem(d=d, z_cand=cand.free.copy(), z=cand.free.copy(), duration=4.0, limits=limits,
                          radii=RADII, weights=np.ones(3), degree=14)


def test_groups_solved_apart_equal_one_solve_of_all_drones() -> None:
    whole, apart, pooled = _two_cluster_problem(), _two_cluster_problem(), _two_cluster_problem()
    grid = sample_grid(14, 10)
    pairs, _ = sample_collisions(apart.positions(grid), RADII, SAMPLE_MARGIN, apart)
    groups = collision_groups(apart.positions(grid), RADII, pairs)
    assert [m.tolist() for m, _ in groups] == [[0, 1, 2, 3], [4, 5, 6, 7]]
    ok_whole, _, _ = resolve(whole, samples=10, backend="scp", split=False)
    ok_apart, _, _ = resolve(apart, samples=10, backend="scp")
    with ThreadPoolExecutor(max_workers=2) as pool:
        ok_pooled, _, _ = resolve(pooled, samples=10, backend="scp", executor=pool)
    assert ok_whole and ok_apart and ok_pooled
    assert not np.allclose(whole.z, whole.z_cand)  # there was something to resolve
    np.testing.assert_allclose(apart.z, whole.z, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pooled.z, apart.z)
    np.testing.assert_array_equal(apart.z[8:], apart.z_cand[8:])  # drones in no close pair are left alone


# Case 53 of seed 0 at the experiment radii took 33 s on the planner before the targets and limit rows
# were vectorized (most of it in the Viterbi targets of a few drones); it must still plan and verify.
def test_formerly_slow_experiment_radii_case_plans_and_verifies() -> None:
    bench = case(53, seed=0, n_drones=25, collision="exp")
    plan = sc.plan_transition(bench.mp1, bench.mp2, start=bench.start, end=bench.end, limits=bench.limits,
                              collision=bench.collision, seed=0)
    assert plan.success and plan.report.resolved_drones > 0
    t = np.linspace(plan.start, plan.end, 2001)
    x = plan.evaluate(t)
    i, j = np.triu_indices(plan.n_drones, 1)
    assert np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(bench.collision.radii), axis=-1).min() >= 1.0
    assert np.linalg.norm(plan.evaluate(t, 1), axis=-1).max() <= bench.limits.max_velocity
    for k in range(5):
        np.testing.assert_allclose(plan.evaluate(np.array([plan.end]), k)[0],
                                   bench.mp2.evaluate(np.array([plan.end]), k)[0][plan.assignment], atol=1e-8)


# Case 630 at the experiment radii: a radial wave leaves with a jerk of 8-10 m/s^3, and its min-snap
# curves reach 7.5 m beyond the box. Clipped drone by drone they pressed the swarm against the wall, and
# every repair failed there; tethered (one weight for the swarm), the first attempt plans it.
def test_a_wave_whose_min_snap_curves_leave_the_box_plans_with_tethered_candidates() -> None:
    bench = case(630, seed=0, n_drones=25, collision="exp")
    args = dict(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision, seed=0)
    plan = sc.plan_transition(bench.mp1, bench.mp2, **args)  # type: ignore[arg-type]
    assert plan.success and plan.report.candidate_tether > 0
    assert not any(r.split(":")[0] in ("degree 18", "collision-aware assignment", "drone order")
                   for r in plan.report.repairs)
    t = np.linspace(plan.start, plan.end, 2001)
    x = plan.evaluate(t)
    assert np.all(x >= bench.limits.lower - 1e-9) and np.all(x <= bench.limits.upper + 1e-9)
    i, j = np.triu_indices(plan.n_drones, 1)
    assert np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(bench.collision.radii), axis=-1).min() >= 1.0


# Case 451 at the experiment radii: its first attempt raises 2 stuck drones to degree 18 and still leaves a
# sampled pair; the degree + 4 repair, started from that attempt's curves, clears it in well under a second
# (the collision-aware re-assignment, once tried first, failed in 13 of 23 such plans after 3-27 s each).
def test_a_collision_failure_tries_degree_plus_four_first() -> None:
    bench = case(451, seed=0, n_drones=25, collision="exp")
    args = dict(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision, seed=0)
    plan = sc.plan_transition(bench.mp1, bench.mp2, **args)  # type: ignore[arg-type]
    assert plan.success and plan.degree == 18
    assert plan.report.repairs[0].startswith("degree 18 for")
    assert [r.split(":")[0] for r in plan.report.repairs[1:]] == ["degree 18"]
    t = np.linspace(plan.start, plan.end, 2001)
    x = plan.evaluate(t)
    i, j = np.triu_indices(plan.n_drones, 1)
    assert np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(bench.collision.radii), axis=-1).min() >= 1.0


def test_a_degree_repair_starts_from_the_failed_attempts_resolved_curves() -> None:
    """Raised to degree 18, the first attempt's resolved curves are where the repair starts: a drone that
    the first resolution moved off its candidate, and that the repair leaves alone, keeps that curve.
    Case 451 at the experiment radii: the first attempt (its 2 stuck drones raised) fails, degree 18 plans."""
    from swarmchoreo.planning.plan import TransitionReport, _Attempt, _attempt

    bench = case(451, seed=0, n_drones=25, collision="exp")
    args = dict(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision, seed=0)
    plan = sc.plan_transition(bench.mp1, bench.mp2, **args)  # type: ignore[arg-type]
    assert plan.success and plan.degree == 18
    assert plan.report.repairs[0].startswith("degree 18 for")
    assert [r.split(":")[0] for r in plan.report.repairs[1:]] == ["degree 18"]
    # The first attempt, as plan_transition ran it: scp, its stuck drones raised to degree 18.
    options = _Attempt(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision,
                       weights=np.ones(3), degree=14, samples=10, backend="scp", order_seed=None, raise_to=18)
    s_der, e_all = boundary_derivatives(bench.mp1, bench.start), boundary_derivatives(bench.mp2, bench.end)
    first = _attempt(s_der, e_all, plan.assignment, options, TransitionReport(success=False))
    assert not first.success and first.report.failure is FailureReason.COLLISION_UNRESOLVED
    t = np.linspace(plan.start, plan.end, 301)
    resolved = np.abs(first.evaluate(t) - first.candidate.evaluate(t)).max(axis=(0, 2)) > 1e-3  # type: ignore[union-attr]
    kept = np.abs(plan.evaluate(t) - first.evaluate(t)).max(axis=(0, 2)) < 1e-9
    assert np.any(resolved & kept)
    # From the candidates instead, as an attempt at degree 18 alone, no drone keeps the first attempt's curve.
    cold = sc.plan_transition(bench.mp1, bench.mp2, degree=18, repair=False, backend="scp", **args)  # type: ignore[arg-type]
    assert not np.any(resolved & (np.abs(cold.evaluate(t) - first.evaluate(t)).max(axis=(0, 2)) < 1e-9))


def test_backend_auto_keeps_ipopt_for_the_last_repair() -> None:
    """Case 57: without repairs, auto falls back to IPOPT once scp is stuck; with them, its first attempt runs
    scp alone (which plans it) and IPOPT is never started."""
    bench = case(57, seed=0, n_drones=25, collision="exp")
    args = dict(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision, seed=0)
    alone = sc.plan_transition(bench.mp1, bench.mp2, repair=False, **args)  # type: ignore[arg-type]
    assert alone.report.ipopt_solves >= 1
    plan = sc.plan_transition(bench.mp1, bench.mp2, **args)  # type: ignore[arg-type]
    assert plan.success and plan.report.ipopt_solves == 0 and plan.report.backend == "auto"


def _viterbi_reference(inside: np.ndarray, node: np.ndarray, to_zero: np.ndarray, t_axis: np.ndarray) -> np.ndarray:
    """Min-plus dynamic programming with the full (L, L) transition matrix, one run at a time."""
    m = t_axis.shape[1]
    p = np.stack(np.meshgrid(*(np.arange(m),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    trans = sum(t_axis[a][p[:, a][:, None], p[:, a][None, :]] for a in range(3))  # (L, L)
    choice = np.full(inside.size, -1)
    runs = np.flatnonzero(np.diff(np.r_[0, inside.astype(int), 0]))
    slot = 0
    for a, b in zip(runs[::2], runs[1::2], strict=True):
        cost, back = to_zero + node[slot], []
        for k in range(a + 1, b):
            total = cost[:, None] + trans
            back.append(np.argmin(total, axis=0))
            cost = total.min(axis=0) + node[slot + k - a]
        idx = int(np.argmin(cost + to_zero))
        for k in range(b - 1, a - 1, -1):
            choice[k] = idx
            if k > a:
                idx = int(back[k - a - 1][idx])
        slot += b - a
    return choice


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_viterbi_targets_are_the_full_dynamic_programme(seed: int) -> None:
    from swarmchoreo.planning.resolve import _STEPS, _viterbi

    rng = np.random.default_rng(seed)
    inside = rng.random(60) < 0.7
    slot = np.full(inside.size, -1, dtype=np.intp)
    slot[inside] = np.arange(int(inside.sum()))
    m = _STEPS.size
    node = rng.random((int(inside.sum()), m**3)) * 5.0
    to_zero = rng.random(m**3)
    w = rng.random(3) + 0.1
    t_axis = np.stack([2.0 * w[a] * (_STEPS[:, None] - _STEPS[None, :]) ** 2 for a in range(3)])
    got = _viterbi(inside, slot, node, to_zero, t_axis)
    np.testing.assert_array_equal(got, _viterbi_reference(inside, node, to_zero, t_axis))
    assert np.all(got[~inside] == -1) and np.all(got[inside] >= 0)


def test_a_drone_solve_repeated_from_the_same_state_is_not_solved_again() -> None:
    from swarmchoreo.planning.resolve import DroneSolver, ResolveStats

    prob = _two_cluster_problem()
    grid = sample_grid(14, 10)
    pos = prob.positions(grid)
    solver = DroneSolver(prob, grid, "scp")
    first, again = ResolveStats(), ResolveStats()
    x = solver.solve(1, pos, first)
    assert x is not None and first.qp_solves > 0
    np.testing.assert_array_equal(solver.solve(1, pos, again), x)
    assert again.qp_solves == 0
    moved = pos.copy()
    moved[0] += 0.01  # another state of the others: solved anew
    solver.solve(1, moved, again)
    assert again.qp_solves > 0
    # With the caller's change counters standing for the samples: the same answers.
    stamp = np.zeros(pos.shape[0], dtype=np.int64)
    stamped = DroneSolver(prob, grid, "scp")
    np.testing.assert_array_equal(stamped.solve(1, pos, ResolveStats(), stamp=stamp), x)
    again = ResolveStats()
    stamped.solve(1, pos, again, stamp=stamp)
    assert again.qp_solves == 0
    stamp[0] += 1  # drone 0 changed: solved anew
    stamped.solve(1, moved, again, stamp=stamp)
    assert again.qp_solves > 0


@pytest.mark.parametrize(("slacks", "rounds"), [
    ([0.5, 0.4, 0.45, 0.42, 0.41, 0.43, 0.2, 0.1], 6),  # 4 rounds without a new least slack after round 2
    ([0.5, 0.6, 0.7, 0.45, 0.5, 0.55, 0.4, 0.47, 0.52, 0.38, 0.6, 0.36], 12),  # a new least one every 3 rounds
])
def test_the_exact_penalty_phase_gives_up_when_its_slack_stops_improving(
    monkeypatch: pytest.MonkeyPatch, slacks: list[float], rounds: int
) -> None:
    from swarmchoreo.planning import resolve as rs
    from swarmchoreo.planning.qp import QPResult

    prob = _two_cluster_problem()
    grid = sample_grid(14, 10)
    pos = prob.positions(grid)
    solver = rs.DroneSolver(prob, grid, "scp")
    solver._self, solver._margin = 1, prob.margins(1, np.arange(pos.shape[0]))
    solver._viol = solver._margin * (1 - 1e-7)
    x = prob.z[1].reshape(-1).copy()
    calls: list[int] = []

    def scripted(hess, grad, bounds, x0, **_kw):  # type: ignore[no-untyped-def]
        calls.append(1)
        return QPResult(True, np.r_[x0[:-1], slacks[len(calls) - 1]], "solved", 1)

    monkeypatch.setattr(rs, "solve_with_bounds", scripted)
    monkeypatch.setattr(rs.DroneSolver, "_near", lambda self, pn, others, radius: np.array([[0, 3]]))  # never clear
    bounds = rs.LinearBounds(prob.d[1], prob.duration, prob.limits, prob.degree)
    assert solver._penalty_phase(1, x, -solver.hess @ x, pos, bounds, np.zeros((0, 2), dtype=np.intp),
                                 rs.ResolveStats()) is None
    assert len(calls) == rounds


def test_a_drone_stuck_at_degree_14_goes_on_at_degree_18_alone() -> None:
    """Case 294 at the experiment radii: at degree 14 (5 free control points per axis) one drone cannot get
    clear, and the attempt fails. With repairs that drone is solved again at degree 18 at once, in the same
    attempt, which then succeeds; the other drones' curves stay degree-14 curves."""
    from swarmchoreo.planning.basis import elevate

    bench = case(294, seed=0, n_drones=25, collision="exp")
    args = dict(start=bench.start, end=bench.end, limits=bench.limits, collision=bench.collision, seed=0)
    plain = sc.plan_transition(bench.mp1, bench.mp2, repair=False, **args)  # type: ignore[arg-type]
    assert not plain.success and plain.report.failure is FailureReason.COLLISION_UNRESOLVED
    assert plain.degree == 14 and plain.report.raised_drones == 0
    plan = sc.plan_transition(bench.mp1, bench.mp2, **args)  # type: ignore[arg-type]
    assert plan.success and plan.degree == 18
    assert 1 <= plan.report.raised_drones <= 3
    assert plan.report.repairs == [f"degree 18 for {plan.report.raised_drones} drone(s) stuck at degree 14"]
    # A degree-18 curve is a degree-14 one iff its control points are in the span of the elevation.
    lift = np.stack([elevate(np.eye(15)[j][:, None], 18)[:, 0] for j in range(15)], axis=1)  # (19, 15)
    cp = plan.control_points
    low = np.einsum("pq,nqa->npa", lift @ np.linalg.pinv(lift), cp)
    residual = np.abs(cp - low).max(axis=(1, 2))
    assert int(np.sum(residual > 1e-6)) == plan.report.raised_drones
    assert residual.min() < 1e-9
    t = np.linspace(plan.start, plan.end, 2001)
    x = plan.evaluate(t)
    i, j = np.triu_indices(plan.n_drones, 1)
    assert np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(bench.collision.radii), axis=-1).min() >= 1.0
