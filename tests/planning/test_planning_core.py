"""Planning core: Bernstein basis, closed-form min-snap cost, assignment."""

from __future__ import annotations

import itertools
from fractions import Fraction
from math import factorial

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.planning.assignment import check_assignment, cost_matrix, solve_assignment
from swarmchoreo.planning.basis import (
    basis_data,
    bernstein_matrix,
    boundary_vector,
    control_points_from,
    evaluate_tau,
    subdivision_matrices,
)
from swarmchoreo.planning.cost import min_snap_cost, min_snap_cost_matrix
from swarmchoreo.planning.verify import boundary_derivatives


def _legendre_kkt_cost(start: np.ndarray, end: np.ndarray, duration: float, degree: int) -> float:
    """Min-snap cost of one axis by a KKT solve in the Legendre basis on [-1, 1] (independent of basis.py).

    ``start``/``end``: time derivatives 0..4 at both ends (5,)."""
    leg = np.polynomial.legendre
    n = degree + 1
    nodes, wq = leg.leggauss(degree + 2)
    # t = t_s + (u + 1) T / 2, so d/dt = (2 / T) d/du.
    scale = 2.0 / duration

    def deriv_at(u: np.ndarray, k: int) -> np.ndarray:
        rows = []
        for i in range(n):
            c = np.zeros(n)
            c[i] = 1.0
            rows.append(leg.legval(u, leg.legder(c, k)) * scale**k if k else leg.legval(u, c))
        return np.array(rows).T

    snap = deriv_at(nodes, 4)  # (Q, n)
    hess = snap.T @ (wq[:, None] * snap) * (duration / 2.0)
    a = np.vstack([deriv_at(np.array([-1.0]), k) for k in range(5)] + [deriv_at(np.array([1.0]), k) for k in range(5)])
    b = np.concatenate([start, end])
    kkt = np.block([[2 * hess, a.T], [a, np.zeros((10, 10))]])
    sol = np.linalg.solve(kkt, np.concatenate([np.zeros(n), b]))
    x = sol[:n]
    return float(x @ hess @ x)


def _rational_cost(start: list[Fraction], end: list[Fraction], degree: int) -> Fraction:
    """Exact min-snap cost on tau in [0, 1] (T = 1) in the monomial basis with rational arithmetic."""
    n = degree + 1

    def ff(i: int, k: int) -> int:
        return factorial(i) // factorial(i - k) if i >= k else 0

    h = [[Fraction(0)] * n for _ in range(n)]
    for i in range(4, n):
        for j in range(4, n):
            h[i][j] = Fraction(ff(i, 4) * ff(j, 4), i + j - 7)
    a_rows = []
    rhs = []
    for k in range(5):
        row = [Fraction(0)] * n
        row[k] = Fraction(factorial(k))
        a_rows.append(row)
        rhs.append(start[k])
    for k in range(5):
        a_rows.append([Fraction(ff(i, k)) for i in range(n)])
        rhs.append(end[k])
    m = n + 10
    mat = [[Fraction(0)] * (m + 1) for _ in range(m)]
    for i in range(n):
        for j in range(n):
            mat[i][j] = 2 * h[i][j]
        for r in range(10):
            mat[i][n + r] = a_rows[r][i]
    for r in range(10):
        for j in range(n):
            mat[n + r][j] = a_rows[r][j]
        mat[n + r][m] = rhs[r]
    # Gauss-Jordan elimination, exact.
    for col in range(m):
        piv = next(r for r in range(col, m) if mat[r][col] != 0)
        mat[col], mat[piv] = mat[piv], mat[col]
        p = mat[col][col]
        mat[col] = [v / p for v in mat[col]]
        for r in range(m):
            if r != col and mat[r][col] != 0:
                f = mat[r][col]
                mat[r] = [vr - f * vc for vr, vc in zip(mat[r], mat[col], strict=True)]
    x = [mat[i][m] for i in range(n)]
    return sum((x[i] * h[i][j] * x[j] for i in range(n) for j in range(n)), Fraction(0))


def _random_derivs(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(5, n, 3))
    d[0] *= 2.0
    return d


def test_bernstein_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(1)
    cp = rng.normal(size=(2, 15, 3))
    tau = np.linspace(0.1, 0.9, 7)
    h = 1e-5
    for k in range(1, 4):
        analytic = evaluate_tau(cp, tau, k)
        fd = (evaluate_tau(cp, tau + h, k - 1) - evaluate_tau(cp, tau - h, k - 1)) / (2 * h)
        np.testing.assert_allclose(analytic, fd, rtol=1e-5, atol=1e-4 * 10**k)


def test_subdivision_reproduces_curve() -> None:
    rng = np.random.default_rng(2)
    c = rng.normal(size=15)
    sub = subdivision_matrices(14, 3)
    u = np.linspace(0, 1, 9)
    for s in range(3):
        original = bernstein_matrix(14, (s + u) / 3) @ c
        np.testing.assert_allclose(bernstein_matrix(14, u) @ (sub[s] @ c), original, atol=1e-12)


@pytest.mark.parametrize("degree", [9, 14, 18])
def test_boundary_elimination_matches_derivatives(degree: int) -> None:
    rng = np.random.default_rng(degree)
    bd = basis_data(degree)
    d = rng.normal(size=10)
    for _ in range(3):
        z = rng.normal(size=bd.n_free)
        c = bd.M @ d + bd.Nz @ z
        cp = np.repeat(c[None, :, None], 3, axis=2)
        got0 = [evaluate_tau(cp, [0.0], k)[0, 0, 0] for k in range(5)]
        got1 = [evaluate_tau(cp, [1.0], k)[0, 0, 0] for k in range(5)]
        np.testing.assert_allclose(got0, d[:5], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(got1, d[5:], rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("duration", [0.7, 3.0, 20.0])
def test_closed_form_cost_matches_kkt_solve_in_legendre_basis(duration: float) -> None:
    rng = np.random.default_rng(int(duration * 10))
    s, e = _random_derivs(rng, 3), _random_derivs(rng, 3)
    got = min_snap_cost(s, e, duration=duration)
    for n in range(3):
        ref = sum(_legendre_kkt_cost(s[:, n, a], e[:, n, a], duration, 14) for a in range(3))
        assert got[n] == pytest.approx(ref, rel=1e-7)


def test_closed_form_cost_matches_exact_rational_reference() -> None:
    start = [Fraction(v) for v in (1, -2, 3, 0, 5)]
    end = [Fraction(v) for v in (-3, 1, 0, 2, -4)]
    exact = _rational_cost(start, end, 14)
    s = np.zeros((5, 1, 3))
    e = np.zeros((5, 1, 3))
    s[:, 0, 0] = [float(v) for v in start]
    e[:, 0, 0] = [float(v) for v in end]
    got = min_snap_cost(s, e, duration=1.0)[0]
    assert got == pytest.approx(float(exact), rel=1e-10)


def test_cost_matrix_equals_pairwise_costs() -> None:
    rng = np.random.default_rng(5)
    s, e = _random_derivs(rng, 6), _random_derivs(rng, 6)
    mat = min_snap_cost_matrix(s, e, duration=4.0)
    for b in range(6):
        col = min_snap_cost(s, e[:, [b] * 6], duration=4.0)
        np.testing.assert_allclose(mat[:, b], col, rtol=1e-9)


def _primitives(rng: np.random.Generator, n: int) -> tuple[sc.MotionPrimitive, sc.MotionPrimitive]:
    p1 = rng.uniform(-2, 2, size=(n, 3)) + np.array([0.0, 0.0, 3.0])
    p2 = rng.uniform(-2, 2, size=(n, 3)) + np.array([0.0, 0.0, 3.0])
    mp1 = sc.rigid_rotation(p1, origin=(0, 0, 0), angular_rate=rng.uniform(-0.5, 0.5), start=0, end=5)
    mp2 = sc.rigid_rotation(p2, origin=(0, 0, 0), angular_rate=rng.uniform(-0.5, 0.5), start=8, end=12)
    return mp1, mp2


@pytest.mark.parametrize("n", [3, 5, 7])
def test_assignment_equals_brute_force(n: int) -> None:
    rng = np.random.default_rng(n)
    mp1, mp2 = _primitives(rng, n)
    s, e = boundary_derivatives(mp1, 5.0), boundary_derivatives(mp2, 8.0)
    # Brute force with costs from the independent Legendre KKT solve.
    pair = np.array([[sum(_legendre_kkt_cost(s[:, i, a], e[:, j, a], 3.0, 14) for a in range(3)) for j in range(n)]
                     for i in range(n)])
    best = min(itertools.permutations(range(n)), key=lambda p: sum(pair[i, p[i]] for i in range(n)))
    got = solve_assignment(cost_matrix("min-snap", s, e, duration=3.0, degree=14))
    assert sum(pair[i, got[i]] for i in range(n)) == pytest.approx(sum(pair[i, best[i]] for i in range(n)), rel=1e-9)
    # Euclidean baseline: brute force on distances.
    dist = np.linalg.norm(s[0][:, None] - e[0][None], axis=-1)
    best_e = min(itertools.permutations(range(n)), key=lambda p: sum(dist[i, p[i]] for i in range(n)))
    got_e = solve_assignment(cost_matrix("euclidean", s, e, duration=3.0, degree=14))
    assert sum(dist[i, got_e[i]] for i in range(n)) == pytest.approx(sum(dist[i, best_e[i]] for i in range(n)))


def test_cost_matrix_large_is_finite_and_consistent() -> None:
    rng = np.random.default_rng(0)
    s, e = _random_derivs(rng, 1000), _random_derivs(rng, 1000)
    mat = min_snap_cost_matrix(s, e, duration=5.0)
    assert mat.shape == (1000, 1000)
    assert np.all(np.isfinite(mat)) and np.all(mat >= 0)
    idx = rng.integers(0, 1000, size=20)
    jdx = rng.integers(0, 1000, size=20)
    np.testing.assert_allclose(mat[idx, jdx], min_snap_cost(s[:, idx], e[:, jdx], duration=5.0), rtol=1e-9)


def test_check_assignment_rejects_bad_arrays() -> None:
    with pytest.raises(sc.PlanningError):
        check_assignment([0, 0, 1], 3)
    with pytest.raises(sc.PlanningError):
        check_assignment([0, 1], 3)
    with pytest.raises(sc.PlanningError):
        check_assignment([0.5, 1, 2], 3)
    assert check_assignment(np.array([2, 0, 1]), 3).tolist() == [2, 0, 1]


def test_hull_bounds_contain_dense_samples() -> None:
    from swarmchoreo.planning.bounds import BOUND_PIECES, hull_bounds

    rng = np.random.default_rng(7)
    cp = rng.normal(size=(4, 15, 3))
    duration = 3.0
    hb = hull_bounds(cp, duration, BOUND_PIECES)
    tau = np.linspace(0, 1, 4001)
    pos = evaluate_tau(cp, tau, 0)
    vel = evaluate_tau(cp, tau, 1) / duration
    acc = evaluate_tau(cp, tau, 2) / duration**2
    assert np.all(pos.min(axis=0) >= hb.lower - 1e-12) and np.all(pos.max(axis=0) <= hb.upper + 1e-12)
    assert np.all(np.linalg.norm(vel, axis=-1).max(axis=0) <= hb.speed + 1e-12)
    assert np.all(np.linalg.norm(acc, axis=-1).max(axis=0) <= hb.acceleration + 1e-12)
    # Subdivision makes the bounds tighter than the raw control polygon.
    raw = hull_bounds(cp, duration, 1)
    assert np.all(hb.speed <= raw.speed + 1e-12) and np.any(hb.speed < raw.speed - 1e-6)


def test_degree_elevation_keeps_the_curve() -> None:
    from swarmchoreo.planning.basis import elevate

    # By hand: the line 0 -> 1 at degree 2 is (0, 1/2, 1); the parabola (0, 1, 0) at degree 3 is (0, 2/3, 2/3, 0).
    np.testing.assert_allclose(elevate(np.array([[0.0], [1.0]]), 2)[:, 0], [0, 0.5, 1], atol=1e-15)
    np.testing.assert_allclose(elevate(np.array([[0.0], [1.0], [0.0]]), 3)[:, 0], [0, 2 / 3, 2 / 3, 0], atol=1e-15)
    cp = np.random.default_rng(3).normal(size=(2, 15, 3))
    up = elevate(cp, 18)
    assert up.shape == (2, 19, 3)
    tau = np.linspace(0, 1, 41)
    for k in range(5):
        np.testing.assert_allclose(evaluate_tau(up, tau, k), evaluate_tau(cp, tau, k), atol=1e-9 * 10**k)


def test_free_points_raised_are_the_same_curves_with_the_same_boundary_states() -> None:
    from swarmchoreo.planning.basis import control_points_from, elevate_free

    rng = np.random.default_rng(4)
    d, z = rng.normal(size=(3, 3, 10)), rng.normal(size=(3, 3, 5))  # degree 14: 5 free points per axis
    up = elevate_free(d, z, 14, 18)
    assert up.shape == (3, 3, 9)
    tau = np.linspace(0, 1, 41)
    for k in range(5):  # the degree-18 curve with the same boundary vector is the same curve
        np.testing.assert_allclose(evaluate_tau(control_points_from(d, up, 18), tau, k),
                                   evaluate_tau(control_points_from(d, z, 14), tau, k), atol=1e-9 * 10**k)


def test_acceleration_energy_of_a_cubic_is_its_integral() -> None:
    from math import comb

    from swarmchoreo.planning.basis import acceleration_hessian

    for degree in (9, 14, 18):
        c = np.array([comb(i, 3) / comb(degree, 3) for i in range(degree + 1)])  # tau^3 in Bernstein form
        assert c @ acceleration_hessian(degree) @ c == pytest.approx(12.0, rel=1e-10)  # int (6 tau)^2 dtau


def test_tethered_closed_form_is_the_least_cost_curve() -> None:
    """``-K d`` of ``basis_data(P, w)`` minimizes snap + w * acceleration energy over the free points."""
    from swarmchoreo.planning.basis import acceleration_hessian, snap_hessian

    rng = np.random.default_rng(8)
    d = rng.normal(size=10)
    for w in (0.0, 1e2, 1e5):
        bd = basis_data(14, w)
        h = snap_hessian(14) + w * acceleration_hessian(14)

        def cost(z: np.ndarray, bd: object = bd, h: np.ndarray = h) -> float:
            c = bd.M @ d + bd.Nz @ z
            return float(c @ h @ c)

        best = -bd.K @ d
        for _ in range(20):
            assert cost(best) < cost(best + rng.normal(scale=1e-3, size=best.size))
        assert cost(best) == pytest.approx(float(d @ bd.Q @ d), rel=1e-8)
    assert not np.allclose(-basis_data(14, 1e3).K @ d, -basis_data(14).K @ d)  # the weight changes the curve


def test_candidates_that_would_leave_the_box_get_one_tether_for_the_whole_swarm() -> None:
    from swarmchoreo.planning.candidates import TETHER_WEIGHTS, candidates, unconstrained_free

    lim = sc.Limits(box_min=(-2.5, -2.5, 0), box_max=(2.5, 2.5, 2), max_velocity=3.0, max_acceleration=12.0)
    start, end = np.zeros((5, 2, 3)), np.zeros((5, 2, 3))
    start[0] = end[0] = ((0.0, 0.0, 1.0), (0.0, 1.5, 1.0))
    end[0, 1] = (1.0, 1.5, 1.0)
    start[3, 0] = (8.0, 0.0, 0.0)  # drone 0 leaves with a fast wave's jerk (m/s^3); drone 1 moves calmly
    duration = 7.0
    d = boundary_vector(start, end, duration)
    tau = np.linspace(0, 1, 401)

    def path(free: np.ndarray, drones: np.ndarray = d) -> np.ndarray:
        return evaluate_tau(control_points_from(drones, free, 14), tau)  # (T, N, 3)

    def inside(p: np.ndarray) -> bool:
        return bool(np.all(p >= lim.lower - 1e-9) and np.all(p <= lim.upper + 1e-9))

    wild = path(unconstrained_free(d, 14))
    assert wild[:, 0, 0].max() > 4.0  # min snap carries drone 0 over 1.5 m out of the box
    assert inside(wild[:, 1])  # drone 1's min-snap curve keeps it
    cand = candidates(d, duration=duration, limits=lim, degree=14)
    assert not cand.failed and cand.tether in TETHER_WEIGHTS and cand.qp_drones == 0
    assert inside(path(cand.free))  # no drone is left for the limits QP to clip against a wall
    # the smallest weight that keeps the box, the same for every drone: drone 1 takes it too
    assert all(not inside(path(unconstrained_free(d, 14, w))) for w in TETHER_WEIGHTS if w < cand.tether)
    np.testing.assert_allclose(cand.free, unconstrained_free(d, 14, cand.tether), atol=1e-12)
    assert not np.allclose(cand.free[1], unconstrained_free(d, 14)[1])
    # alone, drone 1 keeps its min-snap curve
    calm = candidates(d[1:], duration=duration, limits=lim, degree=14)
    assert calm.tether == 0.0
    np.testing.assert_allclose(calm.free, unconstrained_free(d[1:], 14), atol=1e-12)


def test_limit_rows_cut_off_a_violating_iterate_and_keep_a_well_feasible_one() -> None:
    from swarmchoreo.planning.bounds import LinearBounds
    from swarmchoreo.planning.candidates import unconstrained_free

    lim = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=2.0, max_acceleration=8.0, max_tilt_deg=35)
    start = np.zeros((5, 1, 3))
    end = np.zeros((5, 1, 3))
    start[0, 0] = (0.0, 0.0, 1.0)
    end[0, 0] = (1.0, 0.5, 1.5)
    duration = 4.0
    d = boundary_vector(start, end, duration)
    calm = unconstrained_free(d, 14)[0].reshape(-1)  # min snap: slow, well inside every limit
    bounds = LinearBounds(d[0], duration, lim, 14)
    assert bounds.satisfied(calm) and not bounds.update(calm) and bounds.rows()[0].shape[0] == 0
    rng = np.random.default_rng(0)
    for _ in range(5):
        wild = calm + rng.normal(scale=3.0, size=calm.size)  # fast, high and tilted
        assert not bounds.satisfied(wild)
        n_rows = bounds.rows()[0].shape[0]
        assert bounds.update(wild)
        g, lo, hi = bounds.rows()
        assert g.shape[0] > n_rows  # rows are only ever added
        assert np.any((g @ wild < lo - 1e-9) | (g @ wild > hi + 1e-9))  # the new rows cut it off
        assert np.all((g @ calm >= lo) & (g @ calm <= hi))  # and keep the well-feasible point
        assert not bounds.update(wild)  # nothing left to add for it


def test_compiled_limit_checks_are_the_exact_limits() -> None:
    """The bound points that ``LinearBounds.update`` finds violated are those the exact formulas say."""
    from swarmchoreo.planning.bounds import _TOL, _violated, thrust_deficit, tilt_excess

    lim = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=2.0, max_acceleration=12.0, max_tilt_deg=30)
    rng = np.random.default_rng(5)
    pos, vel = rng.uniform(-4, 4, (200, 3)), rng.normal(scale=1.3, size=(200, 3))
    acc = rng.normal(scale=6, size=(200, 3))
    vel[:20] *= 2.0 / np.linalg.norm(vel[:20], axis=1, keepdims=True)  # on the sphere, within rounding
    acc[:20, 2] = -9.81 + 2 * 0.05 * 9.81  # at the thrust floor
    movable = [rng.random(200) < 0.9 for _ in range(3)]
    tan = float(np.tan(np.radians(30)))
    box, v, a, tilt, low = _violated(pos, vel, acc, lim.lower, lim.upper, 2.0 * (1 + _TOL), 12.0 * (1 + _TOL), tan,
                                     *movable)
    outside = np.any(pos < lim.lower - 1e-9, axis=1) | np.any(pos > lim.upper + 1e-9, axis=1)
    np.testing.assert_array_equal(box, outside & movable[0])
    np.testing.assert_array_equal(v, (np.linalg.norm(vel, axis=1) > 2.0 * (1 + _TOL)) & movable[1])
    np.testing.assert_array_equal(a, (np.linalg.norm(acc, axis=1) > 12.0 * (1 + _TOL)) & movable[2])
    np.testing.assert_array_equal(tilt, (tilt_excess(acc, lim) > _TOL) & movable[2])
    np.testing.assert_array_equal(low, (thrust_deficit(acc) > _TOL) & movable[2])
    assert box.any() and v.any() and a.any() and tilt.any() and low.any()
    no_tilt = _violated(pos, vel, acc, lim.lower, lim.upper, 2.0, 12.0, -1.0, *movable)[3]
    assert not no_tilt.any()  # no tilt limit: nothing to constrain


def test_subdivision_with_breakpoints_reproduces_curve() -> None:
    rng = np.random.default_rng(3)
    c = rng.normal(size=15)
    breaks = (0.0, 0.01, 0.3, 0.99, 1.0)
    sub = subdivision_matrices(14, breaks)
    u = np.linspace(0, 1, 7)
    for s in range(len(breaks) - 1):
        a, b = breaks[s], breaks[s + 1]
        np.testing.assert_allclose(bernstein_matrix(14, u) @ (sub[s] @ c), bernstein_matrix(14, a + (b - a) * u) @ c,
                                   atol=1e-12)


def test_hull_bounds_and_pieces_bound_the_curve() -> None:
    """BernsteinTrajectory bounds itself for the safety proofs: every bound holds on a dense grid, and
    sub-curves evaluate like the whole and have tighter bounds."""
    from swarmchoreo.planning.trajectory import BernsteinTrajectory

    rng = np.random.default_rng(5)
    traj = BernsteinTrajectory(rng.normal(size=(4, 15, 3)), start=2.0, end=6.0)
    t = np.linspace(2.0, 6.0, 4001)
    lo, hi = traj.position_bounds()
    p = traj.evaluate(t)
    assert np.all(p >= lo - 1e-12) and np.all(p <= hi + 1e-12)
    for k in (1, 2, 3):
        d = traj.evaluate(t, k)
        assert np.all(np.abs(d) <= traj.axis_bounds(k) + 1e-9)
        assert np.all(np.linalg.norm(d, axis=-1) <= traj.norm_bound(k) + 1e-9)
        rel = np.linalg.norm(d[:, 0] - d[:, 3], axis=-1)
        assert np.all(rel <= traj.relative_norm_bound(k, [0], [3]) + 1e-9)
    parts = traj.pieces(4)
    for part in parts:
        tt = np.linspace(part.start, part.end, 50)
        np.testing.assert_allclose(part.evaluate(tt, 2), traj.evaluate(tt, 2), rtol=1e-9, atol=1e-9)
    assert max(float(part.norm_bound(1).max()) for part in parts) <= float(traj.norm_bound(1).max()) + 1e-12
    np.testing.assert_array_equal(traj.reordered([3, 2, 1, 0]).control_points, traj.control_points[::-1])


def test_a_limits_qp_whose_duality_gap_stalls_is_accepted_when_its_iterate_is_feasible() -> None:
    # A 4-drone limits QP from a 1000-drone takeoff (rows active at the boundary states): PIQP's
    # duality gap stalls at ~1e-9 with a feasible iterate; it must not read as "limits infeasible".
    from pathlib import Path

    from scipy.optimize import LinearConstraint, minimize

    from swarmchoreo.planning.qp import _solve_piqp, solve_qp

    data = np.load(Path(__file__).parents[1] / "data" / "qp_stalled_gap.npz")
    hess, grad, g, lo, hi = (data[k] for k in ("hess", "grad", "g", "lo", "hi"))
    h, c = hess / np.abs(np.diag(hess)).max(), grad / np.abs(np.diag(hess)).max()
    nrm = np.linalg.norm(g, axis=1)
    ref = None
    # the interior point alone (the fallback) and the solver the planner calls (DAQP first)
    for ok, x, status in (_solve_piqp(h, c, g / nrm[:, None], lo / nrm, hi / nrm), solve_qp(hess, grad, g, lo, hi)):
        assert ok and status in ("PIQP_MAX_ITER_REACHED", "DAQP_SOLVED")
        assert np.all(g @ x >= lo - 1e-8 * nrm) and np.all(g @ x <= hi + 1e-8 * nrm)
        # as good as an independent solver's optimum
        if ref is None:
            assert status == "PIQP_MAX_ITER_REACHED"
            ref = minimize(lambda z: 0.5 * z @ h @ z + c @ z, x, jac=lambda z: h @ z + c, hess=lambda z: h,
                           method="trust-constr", constraints=[LinearConstraint(g, lo, hi)],
                           options={"maxiter": 2000, "gtol": 1e-12, "xtol": 1e-14})
        cost = 0.5 * x @ h @ x + c @ x
        assert cost <= ref.fun + 1e-7 * abs(ref.fun), (status, cost, ref.fun)
    empty = lo.copy()
    empty[0] = hi[0] + 1.0  # a row no point satisfies: nothing may be accepted
    assert not solve_qp(hess, grad, g, empty, hi)[0]


@pytest.mark.parametrize("seed", range(4))
def test_qp_answers_agree_with_the_interior_point(seed: int) -> None:
    # Random strictly convex QPs shaped like the planner's (16 variables, hundreds of one- and two-sided
    # rows): the active-set answer equals piqp's; an infeasible pair of rows is refused.
    from swarmchoreo.planning.qp import _solve_piqp, solve_qp

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(16, 16))
    hess, grad = a @ a.T + 0.1 * np.eye(16), rng.normal(size=16)
    g = rng.normal(size=(300, 16))
    lo = np.where(rng.random(300) < 0.5, -np.inf, -rng.random(300))
    hi = np.where(np.isinf(lo), rng.random(300), np.inf)
    hi[:20] = np.where(np.isfinite(lo[:20]), lo[:20] + 1.5, hi[:20])  # two-sided rows (x = 0 is feasible)
    ok, x, status = solve_qp(hess, grad, g, lo, hi)
    assert ok and status == "DAQP_SOLVED"
    s = float(np.abs(np.diag(hess)).max())
    nrm = np.linalg.norm(g, axis=1)
    ok_ref, x_ref, _ = _solve_piqp(hess / s, grad / s, g / nrm[:, None], lo / nrm, hi / nrm)
    assert ok_ref
    assert np.all(g @ x >= lo - 1e-9 * nrm) and np.all(g @ x <= hi + 1e-9 * nrm)

    def cost(z: np.ndarray) -> float:
        return float(0.5 * z @ hess @ z + grad @ z)

    assert cost(x) <= cost(x_ref) + 1e-9 * abs(cost(x_ref))  # piqp stops at its tolerance; no worse than it
    np.testing.assert_allclose(x, x_ref, atol=1e-4)
    from swarmchoreo.planning.bounds import unit_rows
    from swarmchoreo.planning.qp import _solve_unit

    for start in (x, np.zeros(16), rng.normal(size=16)):  # a warm start changes the path, not the optimum
        ok, x_warm, _ = _solve_unit(hess / s, grad / s, *unit_rows(g, lo, hi), confirm_infeasible=True, start=start)
        assert ok
        np.testing.assert_allclose(x_warm, x, atol=1e-8)
    bad_g = np.vstack([g, g[:1], -g[:1]])
    bad_lo, bad_hi = np.r_[lo, 1.0, 1.0], np.r_[hi, np.inf, np.inf]  # g0 x >= 1 and -g0 x >= 1
    ok, _, status = solve_qp(hess, grad, bad_g, bad_lo, bad_hi)
    assert not ok and status.startswith("PIQP")  # DAQP's verdict, confirmed by piqp
    ok, _, status = solve_qp(hess, grad, bad_g, bad_lo, bad_hi, confirm_infeasible=False)
    assert not ok and status == "DAQP_INFEASIBLE"  # taken as it is
