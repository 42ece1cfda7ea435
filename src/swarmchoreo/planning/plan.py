"""``plan_transition``: assignment -> candidates -> collision resolution -> verification (-> repairs)."""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmchoreo.core.errors import PlanningError
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.proof import TrajectoryCheck, ViolationKind
from swarmchoreo.core.types import FloatArray, IntArray
from swarmchoreo.planning.assignment import check_assignment, cost_matrix, solve_assignment
from swarmchoreo.planning.basis import basis_data, boundary_vector, control_points_from, elevate, free_points
from swarmchoreo.planning.candidates import candidates, unconstrained_free
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.planning.resolve import SAMPLE_MARGIN, ResolveProblem, resolve, sample_collisions
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.planning.verify import boundary_derivatives, verify_transition
from swarmchoreo.primitives.motion import MotionPrimitive

MAX_SAMPLES = 160
"""Upper limit of the paper's K doubling."""
LIMITS_REASSIGNMENTS = 4
"""Rounds of the limits-aware re-assignment repair (each excludes the pairings as fast as the slowest failing one)."""


@dataclass
class TransitionReport:
    """What happened while planning a transition.

    ``failure``: the typed reason a failed plan failed (None on success; it drives the repairs);
    ``reason``: the same in words with its figures, for display only; ``drones``: the drones involved
    (mp1 order, 0-based). ``check``: the certified check of the returned trajectory (the one record of a
    trajectory's figures, :class:`~swarmchoreo.core.proof.TrajectoryCheck`), when verification ran;
    the properties ``min_separation`` etc. read it (nan without a check). ``iterations``: resolution
    passes in total; ``samples``: K used at the end; ``times``: seconds per stage; ``candidate_tether``:
    the weight of the acceleration energy in the returned attempt's candidates (0: min snap, see
    :mod:`~swarmchoreo.planning.candidates`); ``raised_drones``: the
    drones of the returned attempt that its resolution raised to degree + 4 (see ``plan_transition``);
    ``repairs``: the repairs tried, in order, with their outcomes (and the raise, when there was one)."""

    success: bool
    failure: FailureReason | None = None
    reason: str | None = None
    drones: tuple[int, ...] = ()
    iterations: int = 0
    samples: int = 0
    times: dict[str, float] = field(default_factory=dict)
    assignment_cost: float = float("nan")
    candidate_qp_drones: int = 0
    candidate_tether: float = 0.0
    resolved_drones: int = 0
    raised_drones: int = 0
    qp_solves: int = 0
    ipopt_solves: int = 0
    backend: str = ""
    repairs: list[str] = field(default_factory=list)
    check: TrajectoryCheck | None = None

    @property
    def min_separation(self) -> float:
        """Proven lower bound on ``min_t min_{i<j} ||E^-1 (x_i - x_j)||`` (ellipsoid units). The planner
        proves separations up to 1 only, so above 1 it may be loose; ``inf`` when no pair can come
        within ``SEPARATION_REPORT_CAP`` radii."""
        if self.check is None:
            return float("nan")
        return self.check.min_separation if self.check.pair_separations.pairs.size else float("inf")

    @property
    def sampled_min_separation(self) -> float:
        """The smallest sampled separation (ellipsoid units; ``inf`` as for ``min_separation``)."""
        if self.check is None:
            return float("nan")
        return self.check.min_separation_sampled if self.check.pair_separations.pairs.size else float("inf")

    @property
    def peak_speed(self) -> float:
        """Certified upper bound of the speed (m/s)."""
        return float("nan") if self.check is None else self.check.peak_speed

    @property
    def peak_acceleration(self) -> float:
        """Certified upper bound of the acceleration (m/s^2)."""
        return float("nan") if self.check is None else self.check.peak_acceleration

    @property
    def continuity_error(self) -> float:
        """Largest relative jump of derivatives 0..4 at the two ends
        (:func:`~swarmchoreo.core.proof.continuity_error`)."""
        return float("nan") if self.check is None else self.check.continuity_error


class TransitionPlan:
    """A planned transition of N drones on ``[start, end]``, immutable.

    ``success`` is true only when independent verification passed (separation, box, speed,
    acceleration in continuous time; derivatives 0..4 continuous with both primitives).
    ``assignment[i] = j``: drone i of mp1 takes point j of mp2. ``trajectory`` holds the per-drone
    Bernstein control points (N, degree+1, 3) on tau in [0, 1]. Evaluation is in mp1's drone order.
    """

    def __init__(
        self,
        trajectory: BernsteinTrajectory,
        *,
        assignment: IntArray,
        success: bool,
        report: TransitionReport,
        candidate: BernsteinTrajectory | None = None,
    ) -> None:
        self.trajectory = trajectory
        a = np.array(assignment, dtype=np.intp)
        a.setflags(write=False)
        self.assignment = a
        self.success = bool(success)
        self.report = report
        self.candidate = candidate

    def __repr__(self) -> str:
        state = "ok" if self.success else f"failed: {self.report.reason}"
        return f"TransitionPlan(drones={self.n_drones}, start={self.start:g}, end={self.end:g}, {state})"

    @property
    def start(self) -> float:
        return self.trajectory.start

    @property
    def end(self) -> float:
        return self.trajectory.end

    @property
    def n_drones(self) -> int:
        return self.trajectory.n_drones

    @property
    def degree(self) -> int:
        return self.trajectory.degree

    @property
    def control_points(self) -> FloatArray:
        """(N, degree+1, 3) Bernstein control points on tau in [0, 1], metres."""
        return self.trajectory.control_points

    def evaluate(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """k-th time derivative at t (T,) -> (T, N, 3), t in [start, end]."""
        return self.trajectory.evaluate(t, derivative)

    def sample(self, t: ArrayLike, drones: ArrayLike, derivative: int = 0) -> FloatArray:
        """Drone ``drones[k]`` at ``t[k]`` for paired (K,) arrays -> (K, 3)."""
        return self.trajectory.sample(t, drones, derivative)


def _check_args(
    mp1: Any, mp2: Any, start: float, end: float, weights: Any, degree: int, samples: int, backend: str
) -> None:
    if not isinstance(mp1, MotionPrimitive) or not isinstance(mp2, MotionPrimitive):
        raise PlanningError("mp1 and mp2 must be MotionPrimitive objects")
    if mp1.n_drones != mp2.n_drones:
        raise PlanningError(f"drone counts differ: mp1 has {mp1.n_drones}, mp2 has {mp2.n_drones}")
    if not (np.isfinite(start) and np.isfinite(end)):
        raise PlanningError(f"start and end must be finite, got {start} and {end}")
    if not end > start:
        raise PlanningError(f"end ({end}) must be after start ({start})")
    w = np.asarray(weights, dtype=float)
    if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise PlanningError(f"weights must be 3 positive numbers, got {weights!r}")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 9:
        raise PlanningError(f"degree must be an integer >= 9 (10 boundary conditions), got {degree!r}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise PlanningError(f"samples must be an integer >= 2, got {samples!r}")
    if backend not in ("auto", "scp", "ipopt"):
        raise PlanningError(f"backend must be 'auto', 'scp' or 'ipopt', got {backend!r}")


def _boundary_collisions(p: FloatArray, radii: FloatArray) -> list[int]:
    pairs, _ = sample_collisions(p[:, None, :], radii, 1.0)
    return sorted({int(v) for v in pairs.ravel()})


def plan_transition(
    mp1: MotionPrimitive,
    mp2: MotionPrimitive,
    *,
    start: float,
    end: float,
    limits: Limits,
    collision: Ellipsoid,
    weights: ArrayLike = (1.0, 1.0, 1.0),
    degree: int = 14,
    samples: int = 10,
    backend: str = "auto",
    assignment: str | ArrayLike = "min-snap",
    seed: int = 0,
    repair: bool = True,
    executor: Executor | None = None,
) -> TransitionPlan:
    """Plan a smooth, collision-free transition from ``mp1`` (left at ``start``) to ``mp2`` (joined at ``end``).

    Times in seconds (absolute show time). ``limits``: flight box (m), max speed (m/s) and acceleration
    (m/s^2), the tilt (``max_tilt_deg``), a thrust floor (:data:`~swarmchoreo.planning.bounds.THRUST_FLOOR`)
    and, when ``limits.max_thrust`` is set, the thrust ceiling ``m ||a + g e_z|| <= max_thrust``, all
    enforced for all t by the candidates' and the resolution's QPs and certified by the verification.
    Without ``max_thrust`` no thrust ceiling is enforced: a show plans with
    ``show.limits.with_thrust_ceiling()`` (:meth:`~swarmchoreo.core.limits.Limits.with_thrust_ceiling`: the
    show's ``max_thrust``, else the vehicle's thrust of the command envelope). ``collision``: ellipsoid
    radii (m). ``weights``: diagonal of W in the deviation cost (larger x/y weights move avoidance into z).
    ``degree``: polynomial degree (>= 9) of the
    single piece per axis; ``samples``: initial K (doubled when a collision hides between samples).
    ``backend``: ``"scp"``, ``"ipopt"`` or ``"auto"``. ``assignment``: ``"min-snap"``, ``"euclidean"`` or
    an (N,) permutation. ``seed`` drives the only random choice (drone-order shuffles in repairs).
    ``repair``: a drone whose avoidance problem gets stuck at ``degree`` (no collision-free solution) goes on
    at degree + 4 from there (its curve raised exactly: four more free control points per axis), and
    the plan then has that degree; when the first attempt fails, try in turn degree + 4 (starting from the
    first attempt's resolved curves, raised to that degree), the plain min-snap candidates when the
    attempt's were tethered (:mod:`~swarmchoreo.planning.candidates`), a collision-aware re-assignment (the
    failing drones' pairings are penalized), another drone order and (backend ``"auto"``, whose other
    attempts use scp alone) degree + 4 with IPOPT for the drones scp could not fix; for a limits failure,
    up to ``LIMITS_REASSIGNMENTS`` limits-aware re-assignments (each excludes the pairings at least as
    fast, on a straight line, as the slowest failing one), then degree + 4 from the last of them and the
    min-snap candidates (and, when it kept the limits but not the separation, the collision repairs too).
    The first verified plan is returned and
    ``report.repairs`` logs the attempts. A repaired plan may therefore have a different degree or
    assignment than asked.
    ``executor`` (a ``concurrent.futures.Executor``, e.g. a process pool or ``dask`` client's executor):
    independent groups of colliding drones are resolved on it in parallel; the plan does not depend on it. Before any
    of this, pairings whose straight line alone needs more than ``max_velocity`` are excluded from a
    computed assignment when a full assignment without them exists.

    Infeasibility is not an exception: the plan has ``success=False`` and ``report.reason``. Raises
    :class:`~swarmchoreo.core.errors.PlanningError` for bad arguments only.
    """
    _check_args(mp1, mp2, start, end, weights, degree, samples, backend)
    ts, te = float(start), float(end)
    n = mp1.n_drones
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    s_der = boundary_derivatives(mp1, ts)
    e_all = boundary_derivatives(mp2, te)
    duration = te - ts
    pre_repairs: list[str] = []
    if isinstance(assignment, str):
        cmat = cost_matrix(assignment, s_der, e_all, duration=duration, degree=degree)
        assign = solve_assignment(cmat)
        # A pairing whose straight line already needs more than max_velocity on average is infeasible for
        # any trajectory: if the optimal assignment has one, exclude such pairings (when possible) and re-solve.
        dist = np.linalg.norm(s_der[0][:, None, :] - e_all[0][None, :, :], axis=-1)
        too_fast = dist > limits.max_velocity * duration
        if np.any(too_fast[np.arange(n), assign]):
            penal = cmat + too_fast * (float(np.max(cmat)) * n + 1.0)
            a2 = solve_assignment(penal)
            if not np.any(too_fast[np.arange(n), a2]):
                assign = a2
                pre_repairs.append("speed-feasible assignment: pairings needing more than max_velocity excluded")
    else:
        assign = check_assignment(assignment, n)
        cmat = cost_matrix("min-snap", s_der, e_all, duration=duration, degree=degree)
    times["assignment"] = time.perf_counter() - t0
    w = np.asarray(weights, dtype=float)
    radii = np.asarray(collision.radii)
    report = TransitionReport(success=False, backend=backend)

    # Boundary states that already collide can never be fixed by a transition.
    for label, pos in (("start", s_der[0]), ("end", e_all[0][assign])):
        bad = _boundary_collisions(pos, radii)
        if bad:
            return _failed(ts, te, degree, s_der, e_all, assign, report, times, FailureReason.BOUNDARY_COLLISION,
                           f"drones collide at the {label} of the transition (primitives overlap)", bad)

    # Backend auto with repairs: scp in every attempt, and IPOPT (for the drones scp could not fix) only in
    # the last repair. Where scp is stuck IPOPT rarely succeeds: in 14 experiment-radii plans that used it,
    # 2 of its 17 avoidance solves did, and 15 ran out of iterations after 0.3-0.9 s each (bench/README.md).
    attempt_backend = "scp" if backend == "auto" and repair else backend

    def run(a: IntArray, deg: int, order_seed: int | None, be: str = attempt_backend,
            warm: TransitionPlan | None = None, tether: bool = True) -> TransitionPlan:
        rep = TransitionReport(success=False, backend=backend, assignment_cost=float(cmat[np.arange(n), a].sum()))
        rep.times.update(times)
        options = _Attempt(start=ts, end=te, limits=limits, collision=collision, weights=w, degree=deg,
                           samples=samples, backend=be, order_seed=order_seed, executor=executor,
                           raise_to=deg + 4 if repair and deg == degree else None, tether=tether)
        start_free = None
        if warm is not None:
            start_free = free_points(elevate(warm.control_points, deg))
        return _attempt(s_der, e_all, a, options, rep, start_free)

    first = run(assign, degree, None)
    first.report.repairs = pre_repairs + first.report.repairs
    failure = first.report.failure
    hopeless = failure in (FailureReason.BOUNDARY_COLLISION, FailureReason.AVERAGE_SPEED)
    limits_failure = failure is not None and failure.is_limits
    if first.success or not repair or hopeless:
        first.report.times["total"] = time.perf_counter() - t0
        return first
    # Repairs: each result is verified like any plan, so every guarantee is kept. A limits failure can
    # only be helped by more freedom (higher degree: the hull bounds get tighter too) or by other pairings;
    # collision failures also try other drone orders and a collision-aware re-assignment.
    log: list[str] = list(first.report.repairs)

    def tried(label: str, plan: TransitionPlan, t_r: float) -> TransitionPlan:
        log.append(f"{label}: {'ok' if plan.success else 'failed'} ({time.perf_counter() - t_r:.2f} s)")
        log.extend(plan.report.repairs)  # what the attempt itself did (a raised degree)
        plan.report.repairs = log
        plan.report.times["total"] = time.perf_counter() - t0
        return plan

    base, last = assign, first
    if limits_failure and isinstance(assignment, str):
        # Limits-aware re-assignment, repeated: the failing pairings set a speed threshold (the slowest
        # failing straight-line average speed); every pairing at least that fast is excluded and the
        # assignment solved again, until the candidates keep the limits or no assignment is below it.
        speed = np.linalg.norm(s_der[0][:, None, :] - e_all[0][None, :, :], axis=-1) / duration
        for _ in range(LIMITS_REASSIGNMENTS):
            if last.report.failure is None or not last.report.failure.is_limits or not last.report.drones:
                break
            failing = np.asarray(last.report.drones, dtype=np.intp)
            threshold = 0.98 * float(speed[failing, last.assignment[failing]].min())
            a2 = solve_assignment(cmat + (speed >= threshold) * (float(np.max(cmat)) * n + 1.0))
            if float(speed[np.arange(n), a2].max()) >= threshold:
                break
            t_r = time.perf_counter()
            last = tried("limits-aware assignment", run(a2, degree, None), t_r)
            if last.success:
                return last
        base = last.assignment  # the slowest pairings tried: the degree repair starts from them
        if last.report.failure is not None and not last.report.failure.is_limits:
            limits_failure = False  # the limits now hold: repair its collisions
    # Degree + 4 first: on the experiment-radii benchmark it cleared 21 of 23 collision failures, where the
    # collision-aware re-assignment, tried first, had failed in 13 after 3-27 s each (bench/README.md).
    # It starts from the last attempt's resolved trajectories (raised to the higher degree: the same curves,
    # within the limits) when that attempt, with these pairings, failed only for collisions left: curves
    # that the verification refuted otherwise (a figure the QPs' hull rows do not bound) would keep
    # their fault where the resolution does not touch them.
    resolved = last.report.failure is FailureReason.COLLISION_UNRESOLVED and np.array_equal(last.assignment, base)
    warm = last if resolved else None
    repairs: list[tuple[str, IntArray, int, int | None, str, TransitionPlan | None, bool]] = [
        (f"degree {degree + 4}", base, degree + 4, None, attempt_backend, warm, True)]
    if last.report.candidate_tether > 0:
        # Tethered candidates settle into the end states faster than min snap: a pair that the end state
        # holds close can meet just before it on the tethered curves and not on the min-snap ones.
        repairs.append(("min-snap candidates", base, degree, None, attempt_backend, None, False))
    if not limits_failure:
        involved = list(last.report.drones)
        if involved and isinstance(assignment, str):
            penal = cmat.copy()
            penal[involved, base[involved]] += float(np.max(cmat)) + 1.0
            a2 = solve_assignment(penal)
            if not np.array_equal(a2, base):
                repairs.append(("collision-aware assignment", a2, degree, None, attempt_backend, None, True))
    if not limits_failure:
        rng = np.random.default_rng(seed)
        repairs.append(("drone order", base, degree, int(rng.integers(1 << 31)), attempt_backend, None, True))
        if backend == "auto":
            repairs.append((f"degree {degree + 4} with ipopt", base, degree + 4, None, "auto", warm, True))
    for label, a, deg, order_seed, be, warm_plan, tether in repairs:
        t_r = time.perf_counter()
        plan = tried(label, run(a, deg, order_seed, be, warm_plan, tether), t_r)
        if plan.success:
            return plan
    first.report.repairs = log
    first.report.times["total"] = time.perf_counter() - t0
    return first


def _shares_a_pair(a: NDArray[Any], b: NDArray[Any]) -> bool:
    """True when some drone pair (a row, in either order) is in both ``a`` (P, 2) and ``b`` (Q, 2)."""
    def rows(x: NDArray[Any]) -> set[tuple[int, int]]:
        return {(min(int(i), int(j)), max(int(i), int(j))) for i, j in x.reshape(-1, 2).tolist()}

    return bool(rows(a) & rows(b))


def _failed(
    ts: float, te: float, degree: int, s_der: FloatArray, e_all: FloatArray, assign: IntArray,
    report: TransitionReport, times: dict[str, float], failure: FailureReason, reason: str, drones: list[int]
) -> TransitionPlan:
    d = boundary_vector(s_der, e_all[:, assign], te - ts)
    cp = control_points_from(d, unconstrained_free(d, degree), degree)
    report.success = False
    report.failure = failure
    report.reason = reason
    report.drones = tuple(int(i) for i in drones)
    report.times.update(times)
    report.times["total"] = sum(times.values())
    return TransitionPlan(BernsteinTrajectory(cp, start=ts, end=te), assignment=assign, success=False, report=report)


@dataclass(frozen=True)
class _Attempt:
    """The options of one planning attempt (one assignment, degree and drone order)."""

    start: float
    end: float
    limits: Limits
    collision: Ellipsoid
    weights: FloatArray
    degree: int
    samples: int
    backend: str
    order_seed: int | None
    executor: Executor | None = None
    raise_to: int | None = None  # the degree a drone stuck in the resolution goes on at (resolve's raise_to)
    tether: bool = True  # candidates tethered where min snap leaves the box (planning.candidates)


def _attempt(
    s_der: FloatArray, e_all: FloatArray, assign: IntArray, opt: _Attempt, report: TransitionReport,
    start_free: FloatArray | None = None,
) -> TransitionPlan:
    """Candidates, collision resolution with the paper's K doubling, and the certified verification.
    ``start_free`` (N, 3, nf): where the resolution starts (default: the candidates, which stay the cost's
    reference either way)."""
    times = report.times
    ts, te, limits, degree = opt.start, opt.end, opt.limits, opt.degree
    duration = te - ts
    e_der = e_all[:, assign]
    d = boundary_vector(s_der, e_der, duration)
    t0 = time.perf_counter()
    cand = candidates(d, duration=duration, limits=limits, degree=degree, tether=opt.tether)
    times["candidates"] = times.get("candidates", 0.0) + time.perf_counter() - t0
    report.candidate_qp_drones += cand.qp_drones
    report.candidate_tether = cand.tether
    cand_traj = BernsteinTrajectory(cand.control_points, start=ts, end=te)
    if cand.failed:
        kinds = {f for f, _ in cand.failed.values()}
        report.success = False
        report.failure = (
            FailureReason.LIMITS_INFEASIBLE if FailureReason.LIMITS_INFEASIBLE in kinds
            else FailureReason.AVERAGE_SPEED if FailureReason.AVERAGE_SPEED in kinds
            else FailureReason.BOUNDARY_LIMITS
        )
        report.reason = "limits: " + "; ".join(sorted({text for _, text in cand.failed.values()}))
        report.drones = tuple(sorted(cand.failed))
        return TransitionPlan(cand_traj, assignment=assign, success=False, report=report, candidate=cand_traj)
    prob = ResolveProblem(
        d=d, z_cand=cand.free.copy(), z=(cand.free if start_free is None else start_free).copy(), duration=duration,
        limits=limits,
        radii=np.asarray(opt.collision.radii), weights=opt.weights, degree=degree,
    )
    k = opt.samples
    focus: IntArray | None = None  # after a K doubling: the drones of the unproven pairs
    ver: TrajectoryCheck | None = None
    traj = cand_traj
    while True:
        t1 = time.perf_counter()
        clear, pairs, stats = resolve(prob, samples=k, backend=opt.backend, order_seed=opt.order_seed,
                                        executor=opt.executor, focus=focus, raise_to=opt.raise_to)
        times["resolve"] = times.get("resolve", 0.0) + time.perf_counter() - t1
        report.iterations += stats.iterations
        report.qp_solves += stats.qp_solves
        report.ipopt_solves += stats.ipopt_solves
        report.resolved_drones += stats.drone_solves
        report.samples = k
        report.raised_drones += stats.raised
        traj = BernsteinTrajectory(control_points_from(prob.d, prob.z, prob.degree), start=ts, end=te)
        t2 = time.perf_counter()
        ver = verify_transition(traj, start_derivs=s_der, end_derivs=e_der, limits=limits, collision=opt.collision)
        times["verify"] = times.get("verify", 0.0) + time.perf_counter() - t2
        # Proven even when the resolution did not clear every sample: their target is SAMPLE_MARGIN,
        # above the requirement, and a pair that its boundary motion carries below it (two drones
        # closing in as the transition starts) can be unresolvable there and still safe.
        if ver.safe:
            report.failure = None
            report.reason = None
            report.drones = ()
            break
        unproven = ver.pair_separations.unproven
        refine = ver.failed() == {ViolationKind.SEPARATION} and k * 2 <= MAX_SAMPLES
        # Sampled pairs left below their target are a failure when one of them really collides. When
        # none does (a pair pinned near an end, just above 1), the pairs the proof refutes collide
        # between samples, and a finer grid is worth trying.
        if not clear and not (refine and not _shares_a_pair(pairs, ver.pair_separations.colliding)):
            report.failure = FailureReason.COLLISION_UNRESOLVED
            report.reason = (
                f"collision resolution did not converge at K={k} samples ({len(pairs)} colliding pairs left)"
            )
            report.drones = tuple(sorted({int(v) for v in pairs.ravel()}))
            break
        if refine:
            k *= 2  # the paper's K doubling: a collision hides between samples
            # Only the unproven pairs' drones are re-solved on the finer grid (the proof checks all).
            focus = np.unique(unproven.ravel()).astype(np.intp) if unproven.size else None
            continue
        report.failure = FailureReason.VERIFICATION_FAILED
        report.reason = f"verification failed at K={k}: " + "; ".join(v.message for v in ver.violations)
        bad = unproven.ravel().tolist() + [
            d for v in ver.violations if v.kind is ViolationKind.BOX for d in v.drones
        ]
        report.drones = tuple(sorted(set(int(b) for b in bad)))
        break
    if report.raised_drones:
        report.repairs.append(f"degree {prob.degree} for {report.raised_drones} drone(s) stuck at degree {degree}")
    report.check = ver
    success = ver is not None and ver.safe
    report.success = success
    return TransitionPlan(traj, assignment=assign, success=success, report=report, candidate=cand_traj)


__all__ = ["SAMPLE_MARGIN", "FailureReason", "TransitionPlan", "TransitionReport", "basis_data", "plan_transition"]
