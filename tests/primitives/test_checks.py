"""Continuous-time checks of primitives and the certified-minimum machinery behind them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmchoreo as sc
from swarmchoreo.core.certify import certified_minimum, overlapping_pairs
from swarmchoreo.core.proof import ViolationKind
from swarmchoreo.primitives.checks import check_primitive

LIMITS = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=4.0, max_acceleration=15.0)
ELL = sc.Ellipsoid((0.2, 0.2, 0.4))


def dense_figures(mp: sc.MotionPrimitive, n: int = 20001) -> dict[str, float]:
    t = np.linspace(mp.start, mp.end, n)
    p = mp.evaluate(t)
    i, j = np.triu_indices(mp.n_drones, 1)
    sep = np.linalg.norm((p[:, i] - p[:, j]) / np.array(ELL.radii), axis=-1)
    v = np.linalg.norm(mp.evaluate(t, 1), axis=-1)
    a2 = mp.evaluate(t, 2)
    tilt = np.degrees(np.arctan2(np.hypot(a2[..., 0], a2[..., 1]), a2[..., 2] + 9.81))
    margin = min(np.min(p - LIMITS.lower), np.min(LIMITS.upper - p))
    return dict(
        sep=float(sep.min()),
        speed=float(v.max()),
        acc=float(np.linalg.norm(a2, axis=-1).max()),
        tilt=float(tilt.max()),
        margin=float(margin),
    )


def test_certified_minimum_is_a_proof_and_tight() -> None:
    # f_p(t) = 1 + cos(w_p t + phase_p): exact minimum 0 where reached, Lipschitz w_p.
    w = np.array([1.0, 7.0, 20.0])
    ph = np.array([0.3, 1.0, 2.0])

    def f(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        return 1.0 + np.cos(w[items] * t + ph[items])

    res = certified_minimum(f, w, start=0.0, end=1.0, initial_samples=5, tolerance=1e-6)
    exact = 0.0  # w = 20 covers a whole period of the cosine inside [0, 1]
    assert res.lower_bound <= exact + 1e-12
    assert res.value >= exact - 1e-12
    assert res.value - res.lower_bound <= 1e-6 + 1e-12


def test_certified_minimum_with_threshold_stops_early() -> None:
    def f(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        return 5.0 + np.sin(t)

    full = certified_minimum(f, [1.0], start=0, end=10, initial_samples=8, tolerance=1e-8)
    quick = certified_minimum(f, [1.0], start=0, end=10, initial_samples=8, tolerance=1e-8, threshold=1.0)
    assert quick.proves_at_least(1.0) and full.proves_at_least(3.99)
    assert quick.evaluations < full.evaluations


def test_overlapping_pairs_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    c = rng.uniform(-20, 20, size=(400, 3))
    half = rng.uniform(0, 0.5, size=(400, 3))
    margin = np.array([0.3, 0.3, 0.8])
    i, j = overlapping_pairs(c - half, c + half, margin)
    bi, bj = np.triu_indices(400, 1)
    gap = np.abs(c[bi] - c[bj]) - half[bi] - half[bj]
    keep = np.all(gap < margin, axis=1)
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == set(zip(bi[keep].tolist(), bj[keep].tolist(), strict=True))


def test_colliding_wave_is_flagged() -> None:
    pts = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]])
    # Drones 0.5 m apart oscillating in x in antiphase (mode (1,1) changes sign across the middle).
    mp = sc.MotionPrimitive(
        pts,
        center=pts,
        sin_amplitudes=np.array([[[0.2, 0, 0], [-0.2, 0, 0]]]),
        cos_amplitudes=np.zeros((1, 2, 3)),
        frequencies=[2.0],
        start=0.0,
        end=5.0,
    )
    res = check_primitive(mp, limits=LIMITS, collision=ELL)
    assert not res.safe
    assert res.closest_pair == (0, 1)
    # Closest approach 0.5 - 0.4 = 0.1 m in x, i.e. 0.5 ellipsoid radii, at sin(2t) = 1.
    assert res.min_separation_sampled == pytest.approx(0.5, abs=1e-4)
    assert math.sin(2 * res.closest_time) == pytest.approx(1.0, abs=1e-3)  # type: ignore[operator]
    sep = next(v for v in res.violations if v.kind is ViolationKind.SEPARATION)
    assert sep.measured and sep.drones == (0, 1) and sep.value == pytest.approx(0.5, abs=1e-4) and sep.limit == 1.0
    assert "cf01 and cf02" in sep.message and "measured" in sep.message


def test_box_and_dynamic_limits_are_flagged() -> None:
    pts = np.array([[2.5, 0.0, 1.0]])
    mp = sc.MotionPrimitive(
        pts,
        center=pts,
        sin_amplitudes=np.array([[[0.8, 0, 0]]]),
        cos_amplitudes=np.zeros((1, 1, 3)),
        frequencies=[6.0],
        start=0.0,
        end=3.0,
    )
    res = check_primitive(mp, limits=LIMITS, collision=ELL)
    assert res.box_margin == pytest.approx(-0.3, abs=1e-3)
    assert res.peak_speed == pytest.approx(4.8, abs=1e-3)
    assert res.peak_acceleration == pytest.approx(28.8, abs=1e-2)
    by_kind = {v.kind: v for v in res.violations}
    box = by_kind[ViolationKind.BOX]
    assert box.axis == 0 and box.measured and box.value == pytest.approx(-0.3, abs=1e-3) and box.drones == (0,)
    speed, acc = by_kind[ViolationKind.SPEED], by_kind[ViolationKind.ACCELERATION]
    assert speed.measured and speed.value == pytest.approx(4.8, abs=1e-3) and speed.limit == LIMITS.max_velocity
    assert acc.measured and acc.value == pytest.approx(28.8, abs=1e-2) and acc.limit == LIMITS.max_acceleration
    assert "x box margin" in box.message and "cf01" in speed.message


def test_tilt_and_thrust_of_horizontal_circle() -> None:
    # A circle of radius r at rate w needs |a| = r w^2 horizontally: tilt atan(r w^2 / g).
    r, w = 0.5, 3.0
    mp = sc.rigid_rotation(np.array([[r, 0.0, 0.0]]), origin=(0, 0, 1), angular_rate=w, start=0, end=4)
    res = check_primitive(mp, limits=LIMITS, collision=ELL)
    exact = math.degrees(math.atan2(r * w * w, 9.81))
    assert exact - 1e-9 <= res.peak_tilt_deg <= exact + 0.05
    assert res.peak_thrust == pytest.approx(LIMITS.mass * math.hypot(r * w * w, 9.81), rel=1e-4)
    assert res.safe


amplitudes = st.floats(-0.4, 0.4, allow_nan=False)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 7),
    m=st.integers(1, 3),
    scale=st.floats(0.05, 0.6),
    duration=st.floats(0.5, 8.0),
)
def test_checks_are_consistent_with_dense_sampling(seed: int, n: int, m: int, scale: float, duration: float) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1.5, 1.5, size=(n, 3)) + np.array([0, 0, 1.5])
    mp = sc.MotionPrimitive(
        pts,
        center=pts,
        sin_amplitudes=scale * rng.normal(size=(m, n, 3)),
        cos_amplitudes=scale * rng.normal(size=(m, n, 3)),
        frequencies=rng.uniform(0.3, 6.0, size=m),
        start=1.0,
        end=1.0 + duration,
    )
    res = check_primitive(mp, limits=LIMITS, collision=ELL)
    dense = dense_figures(mp)
    # Certified bounds bracket the dense samples (dense samples cannot beat a proof) ...
    assert res.min_separation <= dense["sep"] + 1e-9 or res.min_separation >= 3.0
    assert res.peak_speed >= dense["speed"] - 1e-9
    assert res.peak_acceleration >= dense["acc"] - 1e-9
    unbounded_tilt = any(v.kind is ViolationKind.TILT and not v.measured for v in res.violations)
    if not unbounded_tilt:
        assert res.peak_tilt_deg >= dense["tilt"] - 1e-6
    assert res.box_margin <= dense["margin"] + 1e-9
    # ... and are tight (within the refinement tolerance plus the dense grid's own sampling error).
    assert res.peak_speed <= dense["speed"] + 1e-3
    assert res.box_margin >= dense["margin"] - 1e-3
    if dense["sep"] < 2.5:
        assert res.min_separation >= dense["sep"] - 1e-2
    # The verdict agrees with the dense figures wherever they are not borderline.
    clearly_bad = dense["sep"] < 0.99 or dense["speed"] > 4.01 or dense["acc"] > 15.01 or dense["margin"] < -0.01
    clearly_good = dense["sep"] > 1.01 and dense["speed"] < 3.99 and dense["acc"] < 14.99 and dense["margin"] > 0.01
    if clearly_bad:
        assert not res.safe
    if clearly_good:
        assert all(v.kind is ViolationKind.TILT and not v.measured for v in res.violations), res.violations


def test_negative_frequencies_are_checked_like_positive_ones() -> None:
    body = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    ccw = sc.rigid_rotation(body, origin=(0, 0, 1), angular_rate=2.0, start=0, end=3)
    cw = sc.rigid_rotation(body, origin=(0, 0, 1), angular_rate=-2.0, start=0, end=3)
    a, b = check_primitive(ccw, limits=LIMITS, collision=ELL), check_primitive(cw, limits=LIMITS, collision=ELL)
    assert b.peak_speed == pytest.approx(a.peak_speed, rel=1e-6) == pytest.approx(1.0, rel=1e-4)
    assert b.min_separation == pytest.approx(a.min_separation, rel=1e-6)


def _spinning_disc(tilt_deg: float, n: int = 30, rate: float = 0.9) -> sc.MotionPrimitive:
    from swarmchoreo.primitives.rotation import rotation_matrix

    body = sc.layouts.disc(n=n, radius=1.1, center=(0.0, 0.0, 0.0))
    body[:, 2] = np.linspace(-0.3, 0.3, n)  # a body with depth, so that the axis component matters
    return sc.rigid_rotation(body, origin=(0.2, -0.1, 1.5), angular_rate=rate,
                             orientation=rotation_matrix((1.0, 0.3, 0.0), math.radians(tilt_deg)),
                             start=2.0, end=2.0 + 2 * math.pi / rate)


@pytest.mark.parametrize(("tilt_deg", "radii"), [
    (0.0, (0.2, 0.2, 0.4)),    # vertical axis, round in x-y: separations are constant (body-frame path)
    (0.0, (0.15, 0.25, 0.4)),  # vertical axis but x and y radii differ: the metric is not invariant
    (35.0, (0.2, 0.2, 0.4)),   # tilted axis: the metric is not invariant
    (90.0, (0.1, 0.3, 0.2)),
])
def test_rigid_rotations_are_proven_in_the_body_frame_and_agree_with_dense_sampling(
    tilt_deg: float, radii: tuple[float, float, float]
) -> None:
    from swarmchoreo.core.proof import check_trajectory, rigid_frame

    mp = _spinning_disc(tilt_deg)
    ell = sc.Ellipsoid(radii)
    frame = rigid_frame(mp)
    assert frame is not None and float(frame.residual.max()) < 1e-12
    t = np.linspace(mp.start, mp.end, 6001)
    p = mp.evaluate(t)
    i, j = np.triu_indices(mp.n_drones, 1)
    sep = np.linalg.norm((p[:, i] - p[:, j]) / np.array(radii), axis=-1)  # (T, P)
    dense = sep.min()
    res = check_trajectory(mp, limits=None, collision=ell)
    assert res.min_separation <= dense + 1e-9  # a proof
    assert res.min_separation >= min(dense, 3.0) - 1e-3  # and tight
    assert res.min_separation <= res.min_separation_sampled <= dense + 1e-3
    # every listed pair's bound holds, and every pair left out stays at least the cap apart
    per_pair = sep.min(axis=0)
    listed = {(int(a), int(b)): k for k, (a, b) in enumerate(res.pair_separations.pairs)}
    for k, (a, b) in enumerate(zip(i, j, strict=True)):
        if (int(a), int(b)) in listed:
            assert res.pair_separations.lower[listed[(int(a), int(b))]] <= per_pair[k] + 1e-9
        else:
            assert per_pair[k] >= 3.0 - 1e-9
    # fewer pairs than those of the swept body's boxes
    lo, hi = mp.position_bounds()
    assert res.pair_separations.pairs.shape[0] < overlapping_pairs(lo, hi, 3.0 * np.array(radii))[0].size


def test_a_wave_and_a_two_mode_motion_are_not_rigid() -> None:
    from swarmchoreo.core.proof import rigid_frame

    assert rigid_frame(_wave()) is None
    mp = _spinning_disc(20.0)
    two = mp.replace(sin_amplitudes=np.concatenate([mp.sin_amplitudes, 0.1 * mp.sin_amplitudes]),
                     cos_amplitudes=np.concatenate([mp.cos_amplitudes, 0.1 * mp.cos_amplitudes]),
                     frequencies=[0.9, 1.8])
    assert rigid_frame(two) is None
    # a drone nudged off the rigid body: no longer rigid
    bent = mp.replace(cos_amplitudes=mp.cos_amplitudes + np.r_[[[1e-3, 0, 0]], np.zeros((mp.n_drones - 1, 3))][None])
    assert rigid_frame(bent) is None


def _wave() -> sc.MotionPrimitive:
    pts = sc.layouts.grid(rows=4, cols=4, size=(3.0, 3.0), center=(0, 0, 1.2))
    amp = np.zeros((1, 16, 3))
    amp[0, :, 2] = np.linspace(-0.2, 0.2, 16)
    return sc.MotionPrimitive(points=pts, center=pts, sin_amplitudes=amp, cos_amplitudes=np.zeros_like(amp),
                              frequencies=[2.0], start=0.0, end=5.0)


def test_a_pair_that_meets_just_before_the_window_dooms_the_transition_into_it() -> None:
    """Two drones whose motion meets 0.14 s before the primitive's window and parts within it: the
    window alone passes, but a transition into it follows that motion at its end (derivatives 0..4
    equal), so the check covers BOUNDARY_LEAD before it and refuses, at a time before the window."""
    from swarmchoreo.core.limits import Ellipsoid, Limits
    from swarmchoreo.primitives.checks import BOUNDARY_LEAD, check_primitives
    from swarmchoreo.primitives.motion import MotionPrimitive

    w = math.pi  # 0.5 Hz: x1 = -0.3 cos(w t), x2 = +0.3 cos(w t): together at t = 0.5 s
    meet = 0.5
    start = meet + 0.14  # the gap 0.6 |cos(w t)| is 0.075 m at start - 0.1 s, 0.256 m at start (radius 0.14 m)
    mp = MotionPrimitive(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), center=np.array([[0, 0, 1.0], [0, 0, 1.0]]),
                         sin_amplitudes=np.zeros((1, 2, 3)),
                         cos_amplitudes=np.array([[[-0.3, 0, 0], [0.3, 0, 0]]]), frequencies=[w], start=start,
                         end=start + 0.5, name="parting")
    limits = Limits([-2, -2, 0], [2, 2, 2], max_velocity=3.0, max_acceleration=12.0)
    radii = Ellipsoid((0.14, 0.14, 0.35))
    (alone,) = check_primitives([mp], limits=limits, collision=radii)
    assert alone.safe and alone.min_separation >= 1.0
    (led,) = check_primitives([mp], limits=limits, collision=radii, leads=[(BOUNDARY_LEAD, 0.0)])
    assert not led.safe and led.name == "parting" and led.min_separation < 1.0
    assert start - BOUNDARY_LEAD <= min(v.time for v in led.violations) < start
