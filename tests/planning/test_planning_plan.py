"""plan_transition end to end: continuity, limits, separation, backends, weights, failures."""

from __future__ import annotations

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.proof import ViolationKind
from swarmchoreo.planning import BernsteinTrajectory, plan_transition, verify_transition
from swarmchoreo.planning.basis import bernstein_matrix
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.planning.verify import boundary_derivatives

LIMITS = sc.Limits(box_min=(-2.5, -2.5, 0.0), box_max=(2.5, 2.5, 2.0), max_velocity=3.0, max_acceleration=10.0)
ELL = sc.Ellipsoid(radii=(0.14, 0.14, 0.35))
TS, TE = 10.0, 15.0


def _static(points: np.ndarray, start: float, end: float) -> sc.MotionPrimitive:
    p = np.asarray(points, dtype=float)
    zeros = np.zeros((1, len(p), 3))
    return sc.MotionPrimitive(p, center=p, sin_amplitudes=zeros, cos_amplitudes=zeros, frequencies=[1.0],
                              start=start, end=end)


def _pair(seed: int) -> tuple[sc.MotionPrimitive, sc.MotionPrimitive]:
    """25 drones: a surface wave on a 5x5 grid, then a rotating scattered formation."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.linspace(-2, 2, 5), np.linspace(-2, 2, 5)), -1).reshape(-1, 2)
    p1 = np.column_stack([g, np.full(25, 1.0)])
    mode = sc.WaveMode(mu=(1, 2), sin_amplitude=(0.0, 0.0, float(rng.uniform(0.1, 0.4))))
    mp1 = sc.surface_wave(p1, size=(4.0, 4.0), origin=(-2.0, -2.0), modes=[mode], speed=float(rng.uniform(0.3, 0.8)),
                          start=0.0, end=TS)
    lo, hi = np.array([-1.3, -1.3, -0.6]), np.array([1.3, 1.3, 0.6])
    pts = rng.uniform(lo, hi, size=(25, 3))
    for _ in range(200):  # spread the points so the formation itself is separated
        d = pts[:, None] - pts[None]
        s = np.linalg.norm(d / [0.3, 0.3, 0.7], axis=-1) + 10 * np.eye(25)
        pts = np.clip(pts + 0.05 * ((s < 1.2)[..., None] * d).sum(axis=1), lo, hi)
    mp2 = sc.rigid_rotation(pts, origin=(0.0, 0.0, 1.0), angular_rate=float(rng.uniform(-0.3, 0.3)), start=TE, end=30.0)
    return mp1, mp2


def _crossing_assignment(seed: int) -> np.ndarray:
    return np.random.default_rng(seed + 100).permutation(25)


def _dense_check(plan: sc.TransitionPlan, mp1: sc.MotionPrimitive, mp2: sc.MotionPrimitive) -> None:
    """Independent checks by dense sampling and direct primitive evaluation."""
    t = np.linspace(plan.start, plan.end, 1500)
    x = plan.evaluate(t)
    assert np.all(x >= LIMITS.lower - 1e-9) and np.all(x <= LIMITS.upper + 1e-9)
    assert np.linalg.norm(plan.evaluate(t, 1), axis=-1).max() <= LIMITS.max_velocity + 1e-9
    assert np.linalg.norm(plan.evaluate(t, 2), axis=-1).max() <= LIMITS.max_acceleration + 1e-9
    i, j = np.triu_indices(plan.n_drones, 1)
    if i.size:
        sep = np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(ELL.radii), axis=-1)
        assert sep.min() >= 1.0
    for k in range(5):
        a = plan.evaluate(np.array([plan.start]), k)[0]
        ref = mp1.evaluate(np.array([plan.start]), k)[0]
        assert np.max(np.abs(a - ref)) <= 1e-9 * max(1.0, np.abs(ref).max())
        b = plan.evaluate(np.array([plan.end]), k)[0]
        ref2 = mp2.evaluate(np.array([plan.end]), k)[0][plan.assignment]
        assert np.max(np.abs(b - ref2)) <= 1e-9 * max(1.0, np.abs(ref2).max())


def test_min_snap_plan_is_continuous_and_within_limits() -> None:
    mp1, mp2 = _pair(0)
    plan = plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL)
    assert plan.success, plan.report.reason
    assert sorted(plan.assignment.tolist()) == list(range(25))
    assert plan.control_points.shape == (25, 15, 3)
    _dense_check(plan, mp1, mp2)
    assert plan.report.min_separation >= 1.0
    assert plan.report.continuity_error <= 1e-9
    t = np.array([TS + 0.3, TS + 2.0, TE - 0.1])
    drones = np.array([3, 17, 24])
    np.testing.assert_allclose(plan.sample(t, drones, 1), plan.evaluate(t, 1)[np.arange(3), drones], atol=1e-12)


@pytest.mark.parametrize("backend", ["scp", "ipopt", "auto"])
@pytest.mark.parametrize("seed", [1, 2])
def test_backends_resolve_crossing_transitions(backend: str, seed: int) -> None:
    mp1, mp2 = _pair(seed)
    plan = plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, backend=backend,
                           assignment=_crossing_assignment(seed))
    assert plan.candidate is not None
    # The candidates collide (this is a real resolution problem) ...
    cand_check = verify_transition(plan.candidate, start_derivs=boundary_derivatives(mp1, TS),
                                   end_derivs=boundary_derivatives(mp2, TE, plan.assignment), limits=LIMITS,
                                   collision=ELL)
    assert ViolationKind.SEPARATION in cand_check.failed() and cand_check.pair_separations.colliding.size
    # ... and the plan is verified and passes independent dense checks.
    assert plan.success, plan.report.reason
    assert plan.report.resolved_drones > 0
    _dense_check(plan, mp1, mp2)


def _crossing_rows() -> tuple[sc.MotionPrimitive, sc.MotionPrimitive]:
    """Two rows of three drones swap sides head-on at the same height."""
    xs = [-0.6, 0.0, 0.6]
    p1 = np.array([[x, -1.0, 1.0] for x in xs] + [[x, 1.0, 1.0] for x in xs])
    p2 = np.array([[x, 1.0, 1.0] for x in xs] + [[x, -1.0, 1.0] for x in xs])
    return _static(p1, 0.0, 5.0), _static(p2, 9.0, 12.0)


@pytest.mark.parametrize("backend", ["scp", "ipopt"])
def test_weights_move_avoidance_into_z(backend: str) -> None:
    mp1, mp2 = _crossing_rows()
    t = np.linspace(5.0, 9.0, 400)
    dev = {}
    for w in ((1.0, 1.0, 1.0), (30.0, 30.0, 1.0)):
        plan = plan_transition(mp1, mp2, start=5.0, end=9.0, limits=LIMITS, collision=ELL, weights=w,
                               assignment=np.arange(6), backend=backend)
        assert plan.success, plan.report.reason
        assert plan.candidate is not None
        d = plan.evaluate(t) - plan.candidate.evaluate(t)
        dev[w] = np.sqrt(np.mean(d**2, axis=(0, 1)))  # RMS deviation per axis, m
    uniform, xy_heavy = dev[(1.0, 1.0, 1.0)], dev[(30.0, 30.0, 1.0)]
    # Uniform weights: the cheap escape is sideways (x radius 0.14 m < z radius 0.35 m).
    assert uniform[0] > 5 * uniform[2]
    # Heavy x/y weights: the avoidance happens in z.
    assert xy_heavy[2] > 5 * max(xy_heavy[0], xy_heavy[1])


def test_verification_catches_collision_between_samples() -> None:
    mp1, mp2 = _pair(3)
    plan = plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL)
    assert plan.success
    sd, ed = boundary_derivatives(mp1, TS), boundary_derivatives(mp2, TE, plan.assignment)
    cp = np.array(plan.control_points)
    # Move drone 0's interior control points (ends untouched: derivatives 0..4 unchanged) so it meets
    # drone 1 at tau = 0.53, between the planner's samples.
    tau = 0.53
    b = bernstein_matrix(14, [tau])[0]
    here = b @ cp[0]
    there = b @ cp[1]
    cp[0, 5:10] += (there - here) / b[5:10].sum()
    bad = BernsteinTrajectory(cp, start=TS, end=TE)
    np.testing.assert_allclose(bad.evaluate(np.array([TS + tau * (TE - TS)]))[0, 0],
                               bad.evaluate(np.array([TS + tau * (TE - TS)]))[0, 1], atol=1e-9)
    ver = verify_transition(bad, start_derivs=sd, end_derivs=ed, limits=sc.Limits(
        box_min=(-50, -50, -50), box_max=(50, 50, 50), max_velocity=1e3, max_acceleration=1e5), collision=ELL)
    assert ver.continuity_error <= 1e-9
    assert ver.failed() == {ViolationKind.SEPARATION} and not ver.safe
    sep = next(v for v in ver.violations if v.kind is ViolationKind.SEPARATION)
    assert sep.measured and sep.value < 0.01  # the drones meet: separation 0 (sampled to the tolerance)
    assert [0, 1] in ver.pair_separations.colliding.tolist()
    good = verify_transition(plan.trajectory, start_derivs=sd, end_derivs=ed, limits=LIMITS, collision=ELL)
    assert good.safe


def test_too_short_transition_fails_with_reason() -> None:
    mp1 = _static(np.array([[-2.0, -2.0, 1.0], [2.0, 2.0, 1.0]]), 0.0, 1.0)
    mp2 = _static(np.array([[2.0, 2.0, 1.0], [-2.0, -2.0, 1.0]]), 1.3, 3.0)
    plan = plan_transition(mp1, mp2, start=1.0, end=1.3, limits=LIMITS, collision=ELL, assignment=np.array([0, 1]))
    assert not plan.success
    assert plan.report.failure is FailureReason.AVERAGE_SPEED and plan.report.failure.is_limits
    assert plan.report.reason is not None and "average speed" in plan.report.reason
    assert plan.report.repairs == []  # the typed reason says no repair can help: none is tried
    assert set(plan.report.drones) == {0, 1}
    assert plan.evaluate(np.array([1.0, 1.3])).shape == (2, 2, 3)


def test_overlapping_primitives_fail_with_reason() -> None:
    mp1 = _static(np.array([[0.0, 0.0, 1.0], [0.05, 0.0, 1.0], [1.0, 1.0, 1.0]]), 0.0, 1.0)
    mp2 = _static(np.array([[0.0, 1.0, 1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]), 4.0, 5.0)
    plan = plan_transition(mp1, mp2, start=1.0, end=4.0, limits=LIMITS, collision=ELL)
    assert not plan.success
    assert plan.report.failure is FailureReason.BOUNDARY_COLLISION
    assert "collide" in (plan.report.reason or "")
    assert set(plan.report.drones) == {0, 1}


def test_bad_arguments_raise_planning_error() -> None:
    mp1, mp2 = _pair(0)
    small = _static(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]), TE, 30.0)
    with pytest.raises(sc.PlanningError):
        plan_transition(mp1, small, start=TS, end=TE, limits=LIMITS, collision=ELL)
    with pytest.raises(sc.PlanningError):
        plan_transition(mp1, mp2, start=TE, end=TS, limits=LIMITS, collision=ELL)
    with pytest.raises(sc.PlanningError):
        plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, assignment=np.zeros(25, dtype=int))
    with pytest.raises(sc.PlanningError):
        plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, assignment="nearest")
    with pytest.raises(sc.PlanningError):
        plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, backend="osqp")


def test_euclidean_and_explicit_assignments_are_used() -> None:
    mp1, mp2 = _pair(4)
    plan = plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, assignment="euclidean")
    assert plan.success, plan.report.reason
    p, q = mp1.evaluate(np.array([TS]))[0], mp2.evaluate(np.array([TE]))[0]
    from scipy.optimize import linear_sum_assignment

    dist = np.linalg.norm(p[:, None] - q[None], axis=-1)
    r, c = linear_sum_assignment(dist)
    assert dist[np.arange(25), plan.assignment].sum() == pytest.approx(dist[r, c].sum())
    explicit = np.roll(np.arange(25), 1)
    plan2 = plan_transition(mp1, mp2, start=TS, end=TE, limits=LIMITS, collision=ELL, assignment=explicit)
    assert plan2.assignment.tolist() == explicit.tolist()
    if plan2.success:
        _dense_check(plan2, mp1, mp2)


def test_long_transition_stays_accurate() -> None:
    mp1, mp2 = _pair(5)
    mp2 = mp2.replace(start=TS + 25.0, end=TS + 40.0)
    plan = plan_transition(mp1, mp2, start=TS, end=TS + 25.0, limits=LIMITS, collision=ELL,
                           assignment=_crossing_assignment(5))
    assert plan.success, plan.report.reason
    _dense_check(plan, mp1, mp2)


def test_tight_formation_closer_than_sample_margin_is_planned() -> None:
    # Neighbours 0.145 m apart in x (1.036 ellipsoid units, below the planner's 1.05 sample margin).
    p1 = np.array([[0.145 * i, 0.0, 1.0] for i in range(6)])
    mp1, mp2 = _static(p1, 0.0, 1.0), _static(p1 + np.array([0.2, 1.0, 0.3]), 4.0, 5.0)
    plan = plan_transition(mp1, mp2, start=1.0, end=4.0, limits=LIMITS, collision=ELL)
    assert plan.success, plan.report.reason
    assert plan.assignment.tolist() == list(range(6))
    _dense_check(plan, mp1, mp2)


def test_planning_is_deterministic() -> None:
    mp1, mp2 = _pair(6)
    kwargs = dict(start=TS, end=TE, limits=LIMITS, collision=ELL, assignment=_crossing_assignment(6), seed=3)
    a = plan_transition(mp1, mp2, **kwargs)  # type: ignore[arg-type]
    b = plan_transition(mp1, mp2, **kwargs)  # type: ignore[arg-type]
    assert a.success and b.success
    assert a.control_points.tobytes() == b.control_points.tobytes()


def test_degree_repair_rescues_a_tight_limits_case() -> None:
    # 4 m in 1.95 s with v_max = 3 m/s: infeasible for one degree-14 piece under the hull bounds, feasible at 18.
    mp1 = _static(np.array([[-2.0, 0.0, 1.0]]), 0.0, 1.0)
    mp2 = _static(np.array([[2.0, 0.0, 1.0]]), 2.95, 5.0)
    plain = plan_transition(mp1, mp2, start=1.0, end=2.95, limits=LIMITS, collision=ELL, repair=False)
    assert not plain.success and plain.report.failure is not None and plain.report.failure.is_limits
    plan = plan_transition(mp1, mp2, start=1.0, end=2.95, limits=LIMITS, collision=ELL)
    assert plan.success, plan.report.reason
    assert plan.degree == 18 and plan.control_points.shape == (1, 19, 3)
    assert plan.report.repairs and plan.report.repairs[-1].startswith("degree 18: ok")
    _dense_check(plan, mp1, mp2)


def test_limits_aware_reassignment_is_repeated_until_the_candidates_keep_the_limits() -> None:
    # Benchmark case 101 (seed 0, 25 drones) squeezed to 30 % of its window: the min-snap assignment's
    # fastest pairings break the limits; excluding them once leaves others just below that speed that
    # break them too, and the second exclusion keeps the limits.
    from swarmchoreo.benchmarks import transitions as bt

    b = bt.case(101, seed=0, n_drones=25, collision="sim")
    end = b.start + 0.3 * (b.end - b.start)
    kwargs = dict(start=b.start, end=end, limits=b.limits, collision=b.collision, seed=0)
    plain = plan_transition(b.mp1, b.mp2, repair=False, **kwargs)  # type: ignore[arg-type]
    assert plain.report.failure is FailureReason.LIMITS_INFEASIBLE
    plan = plan_transition(b.mp1, b.mp2, **kwargs)  # type: ignore[arg-type]
    assert plan.success, plan.report.reason
    assert [r.split(":")[0] for r in plan.report.repairs] == ["limits-aware assignment"] * 2
    assert plan.report.repairs[0].startswith("limits-aware assignment: failed")
    p, q = b.mp1.evaluate(np.array([b.start]))[0], b.mp2.evaluate(np.array([end]))[0]

    def speed(a: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.norm(p - q[a], axis=1) / (end - b.start))

    # every pairing as fast as the slowest failing one of the first attempt is excluded
    assert speed(plan.assignment).max() < speed(plain.assignment)[list(plain.report.drones)].min()


def test_tilt_limit_holds_for_all_t() -> None:
    """With max_tilt_deg the planner keeps a + g e_z inside the tilt cone everywhere (convex hull of the
    acceleration control points), and verification checks it."""
    import swarmchoreo as sc

    pts = np.array([[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    still = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=np.zeros((0, 2, 3)),
                               cos_amplitudes=np.zeros((0, 2, 3)), frequencies=[], start=0.0, end=1.0)
    moved = still.replace(points=pts[::-1], center=pts[::-1] + np.array([0.0, 1.5, 0.0]), start=3.0, end=4.0)
    free = sc.Limits((-3, -3, 0), (3, 3, 3), 5.0, 20.0)
    capped = sc.Limits((-3, -3, 0), (3, 3, 3), 5.0, 20.0, max_tilt_deg=20.0)
    ell = sc.Ellipsoid((0.2, 0.2, 0.4))

    def peak_tilt(plan) -> float:  # type: ignore[no-untyped-def]
        a = plan.evaluate(np.linspace(1.0, 3.0, 4001), 2) + np.array([0.0, 0.0, 9.81])
        return float(np.degrees(np.arctan2(np.hypot(a[..., 0], a[..., 1]), a[..., 2])).max())

    loose = sc.plan_transition(still, moved, start=1.0, end=3.0, limits=free, collision=ell, assignment=[0, 1])
    assert loose.success and peak_tilt(loose) > 20.0
    tight = sc.plan_transition(still, moved, start=1.0, end=3.0, limits=capped, collision=ell, assignment=[0, 1])
    assert tight.success, tight.report.reason
    assert peak_tilt(tight) <= 20.0 + 1e-9


def test_a_fast_descent_keeps_the_thrust_above_its_floor() -> None:
    """max_acceleration above g lets a min-snap descent demand negative thrust, whose direction (the tilt)
    the proof cannot bound; the planner holds g + a_z above THRUST_FLOOR for all t instead."""
    import swarmchoreo as sc
    from swarmchoreo.planning.bounds import THRUST_FLOOR

    high = np.array([[0.0, 0.0, 2.8]])
    low = np.array([[0.0, 0.0, 0.2]])
    none = np.zeros((0, 1, 3))
    mp1 = sc.MotionPrimitive(high, center=high, sin_amplitudes=none, cos_amplitudes=none, frequencies=[],
                             start=0.0, end=1.0)
    mp2 = mp1.replace(points=low, center=low, start=2.2, end=3.0)
    limits = sc.Limits((-3, -3, 0), (3, 3, 3), 5.0, 20.0)
    plan = sc.plan_transition(mp1, mp2, start=1.0, end=2.2, limits=limits, collision=sc.Ellipsoid((0.2, 0.2, 0.4)))
    assert plan.success, plan.report.reason
    thrust = plan.evaluate(np.linspace(1.0, 2.2, 4001), 2)[..., 2] + 9.81
    assert thrust.min() >= THRUST_FLOOR - 1e-9
    assert thrust.min() < 0.5 * 9.81  # the floor is what held it: the descent uses most of the fall


def test_a_pair_carried_below_the_sample_margin_by_its_boundary_motion_is_left_to_the_proof() -> None:
    # Benchmark case 57 (seed 0, experiment radii): drones 23 and 24 of a spinning cone close in as the
    # transition starts (1.043 apart, then 1.01 along the cone); the samples cannot reach their target
    # there, yet the plan is safe, and the certified check is what says so.
    from swarmchoreo.benchmarks import transitions as bt

    b = bt.case(57, seed=0, n_drones=25, collision=sc.Ellipsoid(bt.RADII["exp"]))
    limits = b.limits if b.limits is not None else bt.generation_limits(n_drones=25)
    plan = plan_transition(b.mp1, b.mp2, start=b.start, end=b.end, limits=limits, collision=b.collision, seed=0,
                           repair=False)
    assert plan.success and plan.report.check is not None and plan.report.check.safe
    assert 1.0 <= plan.report.check.min_separation < 1.05  # proven, and below the samples' target
    t = np.linspace(b.start, b.end, 2001)
    x = plan.trajectory.evaluate(t)
    radii = np.asarray(bt.RADII["exp"])
    assert np.linalg.norm((x[:, 23] - x[:, 24]) / radii, axis=1).min() >= 1.0


def test_a_collision_hidden_between_samples_is_resolved_while_a_pinned_pair_stays_below_its_target() -> None:
    # Benchmark case 322 (seed 0, simulation radii): drones 1 and 12 pass 1.001 apart just before the end,
    # where the end state pins them (their samples cannot reach SAMPLE_MARGIN), while drones 5 and 23
    # collide between the K = 10 samples. The grid is refined for the hidden pair all the same. On the
    # tethered candidates the pinned pair meets before the end; the min-snap candidates' repair plans it.
    from swarmchoreo.benchmarks import transitions as bt

    b = bt.case(322, seed=0, n_drones=25, collision="sim")
    plan = plan_transition(b.mp1, b.mp2, start=b.start, end=b.end, limits=b.limits, collision=b.collision, seed=0)
    assert plan.success, plan.report.reason
    assert "min-snap candidates: ok" in [r.split(" (")[0] for r in plan.report.repairs]
    assert plan.report.candidate_tether == 0.0
    assert plan.report.samples > 10
    x = plan.trajectory.evaluate(np.linspace(b.start, b.end, 4001))
    i, j = np.triu_indices(25, 1)
    sep = np.linalg.norm((x[:, i] - x[:, j]) / np.asarray(bt.RADII["sim"]), axis=-1).min(axis=0)
    assert sep.min() >= 1.0
    assert sep[(i == 1) & (j == 12)][0] < 1.01 and sep[(i == 5) & (j == 23)][0] >= 1.0


def test_a_thrust_bound_is_held_by_the_qps_not_only_checked_by_the_verification() -> None:
    """Two drones rise 2 m in 2 s under a tight thrust bound: the degree-14 min-snap curve needs 0.465 N
    and used to fail the verification (the QPs held no thrust ceiling, so only a degree-18 repair
    passed). The QPs now hold the ceiling, so the first attempt at degree 14 is planned within it."""
    lim = sc.Limits(box_min=(-5, -5, 0), box_max=(5, 5, 4), max_velocity=3.0, max_acceleration=12.0, mass=0.034,
                    max_thrust=0.4645)
    low, high = np.array([[0.0, 0.0, 0.3], [3.0, 0.0, 0.3]]), np.array([[0.0, 0.0, 2.3], [3.0, 0.0, 2.3]])
    mp1, mp2 = _static(low, 0.0, 1.0), _static(high, 3.0, 4.0)
    args = dict(start=1.0, end=3.0, limits=lim, collision=sc.Ellipsoid((0.28, 0.28, 0.85)))
    first = sc.plan_transition(mp1, mp2, repair=False, **args)  # type: ignore[arg-type]
    assert first.success and first.degree == 14 and not first.report.repairs
    assert first.report.check is not None and first.report.check.peak_thrust <= 0.4645
