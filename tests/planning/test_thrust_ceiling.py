"""The planner keeps the thrust ceiling ``m ||a + g e_z|| <= max_thrust`` (inner polytope rows of the thrust
ball, built only for the bound points that need them), and a show without ``max_thrust`` plans within the
vehicle's thrust of the command envelope (``Limits.with_thrust_ceiling``)."""

from __future__ import annotations

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.limits import GRAVITY, THRUST_TO_WEIGHT
from swarmchoreo.core.proof import ViolationKind, check_trajectory
from swarmchoreo.planning import plan_transition
from swarmchoreo.planning.bounds import (
    THRUST_POLYTOPE_LEVEL,
    LinearBounds,
    _above_ceiling,
    _over_ceiling,
    ball_polytope,
    thrust_excess,
    violations,
)
from swarmchoreo.planning.verify import HULL_PIECES, boundary_derivatives
from swarmchoreo.show import loads_show

ELL = sc.Ellipsoid((0.28, 0.28, 0.85))
UP = np.array([0.0, 0.0, 1.0])
GVEC = GRAVITY * UP


def _static(points: np.ndarray, start: float, end: float, name: str = "static") -> sc.MotionPrimitive:
    p = np.asarray(points, dtype=float)
    none = np.zeros((0, len(p), 3))
    return sc.MotionPrimitive(p, center=p, sin_amplitudes=none, cos_amplitudes=none, frequencies=[],
                              start=start, end=end, name=name)


def _certified(plan: sc.TransitionPlan, limits: sc.Limits, collision: sc.Ellipsoid | None) -> sc.TrajectoryCheck:
    """The tight certified check of a plan's whole window, piece by piece (as reports prove it)."""
    from swarmchoreo.core.proof import merge_checks

    return merge_checks([check_trajectory(p, limits=limits, collision=collision)
                         for p in plan.trajectory.pieces(HULL_PIECES)])


# -- the one ceiling ------------------------------------------------------------------------------------
def test_the_thrust_ceiling_is_the_shows_or_the_envelopes() -> None:
    bare = sc.Limits((-2, -2, 0), (2, 2, 2), 3.0, 12.0)
    assert bare.max_thrust is None and bare.thrust_per_kg is None
    assert bare.thrust_ceiling == pytest.approx(THRUST_TO_WEIGHT * 0.034 * GRAVITY)
    assert bare.thrust_ceiling == bare.command_envelope().max_thrust  # the vehicle's, the envelope's
    eff = bare.with_thrust_ceiling()
    assert eff.max_thrust == bare.thrust_ceiling and eff.thrust_per_kg == pytest.approx(THRUST_TO_WEIGHT * GRAVITY)
    assert eff.with_thrust_ceiling() is eff and eff.command_envelope() == bare.command_envelope()
    named = sc.Limits((-2, -2, 0), (2, 2, 2), 3.0, 12.0, max_thrust=0.40)
    assert named.with_thrust_ceiling() is named and named.thrust_ceiling == 0.40
    heavy = sc.Limits((-2, -2, 0), (2, 2, 2), 3.0, 12.0, mass=0.05)
    assert heavy.thrust_ceiling == pytest.approx(THRUST_TO_WEIGHT * 0.05 * GRAVITY)


# -- the rows -------------------------------------------------------------------------------------------
def test_the_thrust_polytope_is_inside_the_ball_and_reaches_it_straight_up() -> None:
    normals, offsets = ball_polytope(THRUST_POLYTOPE_LEVEL)
    rng = np.random.default_rng(0)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = np.vstack([u, [0.0, 0.0, 1.0]])
    d = u @ normals.T
    radial = np.min(np.where(d > 1e-12, offsets / np.where(d > 1e-12, d, 1.0), np.inf), axis=1)
    assert np.all(radial <= 1.0 + 1e-12) and radial.min() >= 0.995  # inner, and close
    assert radial[-1] == pytest.approx(1.0, abs=1e-12)  # a vertical thrust may use the whole ceiling


def test_compiled_ceiling_test_is_the_exact_one() -> None:
    lim = sc.Limits((-3, -3, 0), (3, 3, 3), 3.0, 20.0, max_thrust=0.45)
    rng = np.random.default_rng(2)
    acc = rng.normal(scale=4, size=(300, 3))
    w = acc[:40] + GVEC
    acc[:40] = w / np.linalg.norm(w, axis=1, keepdims=True) * (0.45 / 0.034) - GVEC  # on the sphere
    movable = rng.random(300) < 0.9
    compiled = _above_ceiling(acc, 0.45 / 0.034 * (1 + 1e-9), movable)
    np.testing.assert_array_equal(compiled, _over_ceiling(acc, lim) & movable)
    assert compiled.any() and not compiled[:40].any()
    np.testing.assert_array_equal(_over_ceiling(acc, lim), thrust_excess(acc, lim) > 1e-9 * 0.45 / 0.034)
    assert not _over_ceiling(acc, sc.Limits((-3, -3, 0), (3, 3, 3), 3.0, 20.0)).any()


def _rise(height: float = 2.0, duration: float = 2.0) -> tuple[sc.MotionPrimitive, sc.MotionPrimitive, float, float]:
    low = np.array([[0.0, 0.0, 0.3], [3.0, 0.0, 0.3]])
    return _static(low, 0.0, 1.0), _static(low + height * UP, 1.0 + duration, 2.0 + duration), 1.0, \
        1.0 + duration


def test_thrust_rows_are_built_only_where_a_point_needs_them() -> None:
    from swarmchoreo.planning.basis import boundary_vector
    from swarmchoreo.planning.candidates import unconstrained_free

    mp1, mp2, ts, te = _rise()
    d = boundary_vector(boundary_derivatives(mp1, ts), boundary_derivatives(mp2, te), te - ts)
    z = unconstrained_free(d, 14)
    free = sc.Limits((-5, -5, 0), (5, 5, 4), 3.0, 12.0)
    lb = LinearBounds(d[0], te - ts, free, 14)
    lb.update(z[0].reshape(-1))
    assert lb.thrust.size == 0 and lb.rows()[0].shape[0] == 0  # no ceiling: no row, no mask
    capped = free.with_thrust_ceiling()  # 0.417 N; the min-snap rise needs 0.465 N
    lb = LinearBounds(d[0], te - ts, capped, 14)
    assert not lb.satisfied(z[0].reshape(-1))
    assert lb.update(z[0].reshape(-1)) and lb.thrust_points.any()
    g, lo, _ = lb.rows()
    assert g.shape[0] == np.count_nonzero(lb.thrust) and np.all(np.isinf(lo))  # only thrust facets, one-sided
    assert lb.thrust.sum(axis=1).max() <= 6


# -- planning within the ceiling ------------------------------------------------------------------------
def test_a_rise_whose_min_snap_curve_needs_more_than_max_thrust_is_planned_within_it() -> None:
    """Two drones rise 2 m in 2 s: the min-snap curve needs 0.465 N (the degree-18 one 0.464 N); held to
    0.44 N by the QPs, the degree-14 plan is proven within it without a repair."""
    mp1, mp2, ts, te = _rise()
    lim = sc.Limits(box_min=(-5, -5, 0), box_max=(5, 5, 4), max_velocity=3.0, max_acceleration=12.0,
                    max_thrust=0.44)
    free = plan_transition(mp1, mp2, start=ts, end=te, limits=sc.Limits((-5, -5, 0), (5, 5, 4), 3.0, 12.0),
                           collision=ELL)
    assert free.success and _certified(free, lim, None).peak_thrust > 0.46  # min snap alone: too much
    plan = plan_transition(mp1, mp2, start=ts, end=te, limits=lim, collision=ELL)
    assert plan.success, plan.report.reason
    assert plan.degree == 14 and plan.report.repairs == []
    cert = _certified(plan, lim, ELL)
    assert cert.safe and cert.peak_thrust <= 0.44
    assert cert.peak_thrust >= 0.43  # the ceiling is what held it, and the polytope gives little away
    t = np.linspace(ts, te, 4001)
    thrust = 0.034 * np.linalg.norm(plan.evaluate(t, 2) + GVEC, axis=-1)
    assert thrust.max() <= 0.44


def test_a_boundary_state_beyond_the_ceiling_is_a_boundary_failure() -> None:
    """A primitive that itself needs more thrust than the ceiling at the transition's end cannot be met."""
    from swarmchoreo.planning.outcome import FailureReason

    grid = sc.layouts.grid(rows=2, cols=2, size=(2.0, 2.0), center=(0.0, 0.0, 1.5))
    wave = sc.MotionPrimitive(grid, center=grid, sin_amplitudes=np.full((1, 4, 3), [0.0, 0.0, 0.5]),
                              cos_amplitudes=np.zeros((1, 4, 3)), frequencies=[2 * np.pi * 0.6], start=4.0, end=10.0)
    lim = sc.Limits((-3, -3, 0), (3, 3, 3), 3.0, 12.0).with_thrust_ceiling()
    te = 4.75 / 0.6  # the wave at its lowest, accelerating up at 0.5 (1.2 pi)^2 = 7.1 m/s^2: 1.72 g
    assert 0.034 * np.linalg.norm(wave.evaluate([te], 2)[0] + GVEC, axis=-1).min() > 0.57
    plan = plan_transition(_static(grid, 0.0, 1.0), wave.over(te, 10.0), start=1.0, end=te, limits=lim,
                           collision=sc.Ellipsoid((0.14, 0.14, 0.35)), repair=False)
    assert not plan.success and plan.report.failure is FailureReason.BOUNDARY_LIMITS
    assert "max_thrust" in (plan.report.reason or "")


SHOW36 = """version: 1
name: show36
drones: 36
tempo: 96
space: {min: [-3, -3, 0.0], max: [3, 3, 2.5]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35, max_thrust: 0.40}
sync: {mode: none}
sequence:
  - wave:
      name: rolling-wave
      duration_beats: 16
      layout: {type: grid, rows: 6, cols: 6, size: [4.5, 4.5], center: [0, 0, 1.2]}
      modes:
        - {mu: [1, 2], sin: [0, 0, 0.33], frequency: {beats: 4}}
  - transition: {name: to-disc, duration_beats: 4}
  - rotation:
      name: spinning-disc
      duration_beats: 16
      layout: {type: disc, radius: 1.8, center: [0, 0, 0]}
      origin: [0, 0, 0.6]
      rate: {beats: -8}
      tilt_deg: 15
  - transition: {name: to-ripple, duration_beats: 4}
  - wave:
      name: ripple
      duration_beats: 8
      layout: {type: radial, rings: 5, per_ring: 7, radius: 2.0, center: [0, 0, 1.9]}
      surface: {size: [4.5, 4.5]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {beats: 8}}
"""


def test_a_show_transition_needing_more_than_max_thrust_is_planned_within_it() -> None:
    """36 drones, max_thrust 0.40 N, one-bar (2.5 s) transitions: the min-snap way from the spinning disc up
    to the ripple needs 0.425 N (planned but UNSAFE before the planner held the ceiling); now it is planned
    within 0.40 N and proven so."""
    show = loads_show(SHOW36)
    (_, _, _), (seg, mp1, mp2) = show.transitions()
    assert seg.end - seg.start == pytest.approx(2.5)
    lim = show.limits.with_thrust_ceiling()
    assert lim is show.limits  # the show names its max_thrust: that is the ceiling
    unbounded = sc.Limits(lim.box_min, lim.box_max, lim.max_velocity, lim.max_acceleration, lim.max_tilt_deg)
    before = plan_transition(mp1, mp2, start=seg.start, end=seg.end, limits=unbounded, collision=show.collision)
    assert before.success and _certified(before, lim, None).peak_thrust > 0.42
    plan = plan_transition(mp1, mp2, start=seg.start, end=seg.end, limits=lim, collision=show.collision)
    assert plan.success, plan.report.reason
    assert plan.report.check is not None and plan.report.check.safe
    cert = _certified(plan, lim, show.collision)
    assert cert.safe and cert.peak_thrust <= 0.40 and not cert.failed()


WAVES25 = """version: 1
name: waves25
drones: 25
space: {min: [-5, -5, 0.0], max: [5, 5, 3.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35}
home: {type: grid, rows: 5, cols: 5, size: [8, 8], center: [0, 0, 0]}
takeoff: {duration: 4}
landing: {duration: 2}
sync: {mode: none}
sequence:
  - wave:
      duration: 8
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.5]}
      modes:
        - {mu: [1, 2], sin: [0, 0, 0.3], frequency: {hz: 0.25}}
  - transition: {duration: 4}
  - wave:
      duration: 8
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.5]}
      modes:
        - {mu: [2, 2], sin: [0, 0, 0.3], frequency: {hz: 0.3}}
  - transition: {duration: 4}
  - wave:
      duration: 8
      layout: {type: grid, rows: 5, cols: 5, size: [4, 4], center: [0, 0, 1.5]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.3], frequency: {hz: 0.45}}
"""


def test_a_landing_without_max_thrust_is_planned_within_the_envelopes_thrust() -> None:
    """Three grid waves, a 5 x 5 home grid 8 m wide and no max_thrust: the min-snap landing needs 0.486 N,
    more than the vehicle's 0.417 N of the command envelope (near the floor the command is the desired
    motion: it could never be flown). Planned with the show's limits held to that ceiling (what plan_show
    gives the planner), it is proven within the envelope."""
    from swarmchoreo.choreography.model import static_primitive

    show = loads_show(WAVES25)
    assert show.limits.max_thrust is None
    envelope = show.limits.command_envelope()
    lim = show.limits.with_thrust_ceiling()
    assert lim.max_thrust == envelope.max_thrust
    landing = next(s for s in show.timeline() if s.kind == "landing")
    home = show.home_points()
    assert home is not None
    ground = static_primitive(home, start=landing.end, end=landing.end + 1.0, name="home")
    last = show.primitives()[-1]
    args = dict(start=landing.start, end=landing.end, collision=show.collision, seed=0)
    before = plan_transition(last, ground, limits=show.limits, **args)  # type: ignore[arg-type]
    need = _certified(before, envelope, None)
    assert before.success and need.peak_thrust > 0.48 and ViolationKind.THRUST in need.failed()
    plan = plan_transition(last, ground, limits=lim, **args)  # type: ignore[arg-type]
    assert plan.success, plan.report.reason
    desired = _certified(plan, show.limits, show.collision)
    command = _certified(plan, envelope, None)  # sync none: the command is this motion
    assert desired.safe and command.safe and command.peak_thrust <= envelope.max_thrust


def test_without_a_thrust_limit_nothing_changes() -> None:
    """Limits without max_thrust bound no thrust (the benchmark's paper limits): same plan as before."""
    mp1, mp2, ts, te = _rise()
    free = sc.Limits((-5, -5, 0), (5, 5, 4), 3.0, 12.0)
    plan = plan_transition(mp1, mp2, start=ts, end=te, limits=free, collision=ELL)
    assert plan.success and plan.report.candidate_qp_drones == 0  # min snap: no QP
    assert not violations(plan.control_points, te - ts, free).any()
    assert violations(plan.control_points, te - ts, free.with_thrust_ceiling()).all()
