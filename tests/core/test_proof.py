"""The one certified engine (core.proof): typed violations, periodic primitives proven over one
period, the refinement budget, and the whole-show proof over the flown spans."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.choreography import Choreography, PlannedSegment
from swarmchoreo.core.certify import certified_minimum
from swarmchoreo.core.proof import Violation, ViolationKind, continuity_error
from swarmchoreo.planning import BernsteinTrajectory
from swarmchoreo.primitives.motion import common_period
from swarmchoreo.show import loads_show

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper-fig2-wave.yaml"


def _fig2(duration: float) -> sc.Show:
    """The paper's Fig. 2 wave over ``duration`` s, uncompensated (these tests prove the desired motion)."""
    text = EXAMPLE.read_text().replace("duration: 12", f"duration: {duration:g}")
    assert f"duration: {duration:g}" in text
    return loads_show(text + "sync: {mode: none}\n", file="fig2.yaml")


def test_common_period_of_rational_and_incommensurate_frequencies() -> None:
    w = 2 * math.pi
    assert common_period([0.75 * w, 0.25 * w]) == pytest.approx(4.0, rel=1e-12)
    assert common_period([-0.75 * w, 0.5 * w, 0.0]) == pytest.approx(4.0, rel=1e-12)  # signs, constant modes
    assert common_period([2.0]) == pytest.approx(math.pi, rel=1e-12)
    assert common_period([1.0, math.sqrt(2.0)]) is None
    assert common_period([]) is None and common_period([0.0]) is None


@pytest.mark.parametrize("duration", [3600.0, 86_400.0])
def test_fig2_wave_over_long_windows_gives_the_12_s_figures(duration: float) -> None:
    # Issue 8: over 3600 s the old check reported "drone 30 tilts 49.0 deg" (true peak 28.9 deg), over
    # 86,400 s "acceleration may reach 10.90 m/s^2" (true 5.05); both exited 3 although the wave is safe.
    short = _fig2(12).check()[0]
    long = _fig2(duration).check()[0]
    assert short.safe and long.safe, [v.message for v in long.violations]
    assert long.peak_tilt_deg == pytest.approx(28.9, abs=0.06)
    assert long.peak_acceleration == pytest.approx(5.05, abs=0.01)
    for name in ("min_separation", "peak_speed", "peak_acceleration", "peak_tilt_deg", "peak_thrust", "box_margin"):
        assert getattr(long, name) == pytest.approx(getattr(short, name), abs=1e-6), name
    assert long.end - long.start == duration and long.budget_exhausted == ()
    assert long.proven_window == pytest.approx((0.0, 4.0))  # 0.75 Hz and 0.25 Hz: one period is 4 s


def test_incommensurate_primitive_is_proven_over_its_whole_window() -> None:
    w = 2 * math.pi
    pts = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    amp = np.zeros((2, 2, 3))
    amp[0, 0, 0], amp[1, 0, 0] = 0.2, 0.2
    mp = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=amp, cos_amplitudes=np.zeros((2, 2, 3)),
                            frequencies=[0.5 * w, 0.5 * math.sqrt(2) * w], start=0.0, end=30.0)
    assert mp.period is None
    limits = sc.Limits((-3, -3, 0), (3, 3, 3), 3.0, 12.0)
    res = sc.check_primitive(mp, limits=limits, collision=sc.Ellipsoid((0.2,) * 3))
    assert res.proven_window == (0.0, 30.0)
    # Both velocity terms 0.2 w_m cos(w_m t) peak together at t = 0: 0.2 pi (1 + sqrt 2) m/s.
    exact = 0.2 * math.pi * (1 + math.sqrt(2))
    assert exact - 1e-9 <= res.peak_speed <= exact + 1e-3


def test_exhausted_budget_is_flagged_and_printed_as_a_bound() -> None:
    def f(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.sin(40.0 * t)

    full = certified_minimum(f, [40.0], curvature=[1600.0], start=0.0, end=10.0, initial_samples=8)
    cut = certified_minimum(f, [40.0], curvature=[1600.0], start=0.0, end=10.0, initial_samples=8, max_rounds=2)
    assert not full.exhausted and full.lower_bound == pytest.approx(-1.0, abs=1e-3)
    assert cut.exhausted and cut.lower_bound < -1.5  # still a proof, but a loose one
    assert cut.item_lower_bound[0] == cut.lower_bound
    bound = Violation(ViolationKind.TILT, (29,), 1.0, 49.0, 35.0, False, n_drones=49)
    seen = Violation(ViolationKind.SPEED, (2,), 1.0, 3.5, 3.0, True, n_drones=49)
    assert "cf30" in bound.message and "bound" in bound.message and "measured" not in bound.message
    assert "cf03" in seen.message and "measured" in seen.message


def test_continuity_metric_is_relative_per_drone() -> None:
    a = np.zeros((5, 2, 3))
    b = a.copy()
    b[3, 1, 0] = 1e-6  # drone 1, third derivative
    err, drone, k = continuity_error(a, b)
    assert (err, drone, k) == (pytest.approx(1e-6), 1, 3)
    a[2, 0, 2], b[2, 0, 2] = 100.0, 100.0 + 1e-6  # relative to a large value
    assert continuity_error(a, a + 0.0)[0] == 0.0
    assert continuity_error(a, b)[0] == pytest.approx(1e-6)


LIMITS = sc.Limits((-2.5, -2.5, 0.0), (2.5, 2.5, 2.5), 3.0, 12.0)
ELL = sc.Ellipsoid((0.28, 0.28, 0.85))


def _slow_pass() -> sc.MotionPrimitive:
    """Drone 0 swings in x with a 16 s period and comes within 0.1 m of drone 1 at t = 12 s only."""
    om = 2 * math.pi / 16
    pts = np.array([[0.0, 0.0, 1.2], [1.0, 0.0, 1.2]])
    sin_a, cos_a = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    # x0 = 0.9 cos(om (t - 12))
    sin_a[0, 0, 0], cos_a[0, 0, 0] = 0.9 * math.sin(12 * om), 0.9 * math.cos(12 * om)
    return sc.MotionPrimitive(pts, center=pts, sin_amplitudes=sin_a, cos_amplitudes=cos_a,
                              frequencies=[om], start=6.0, end=7.0)


def test_whole_show_proof_covers_the_flown_span_of_a_primitive() -> None:
    mp = _slow_pass()
    assert sc.check_primitive(mp, limits=LIMITS, collision=ELL).safe  # its stored window [6, 7] is safe
    tampered = Choreography([PlannedSegment("hold", "primitive", 6.0, 14.0, mp, np.arange(2))], limits=LIMITS,
                            collision=ELL, name="tampered")
    report = tampered.verify()
    assert not report.safe
    sep = next(v for v in report.violations if v.kind is ViolationKind.SEPARATION)
    assert sep.measured and sep.drones == (0, 1) and sep.time == pytest.approx(12.0, abs=0.05)
    assert sep.value == pytest.approx(0.1 / 0.28, abs=1e-3)
    assert sep.message.startswith("hold: cf01 and cf02")


def test_whole_show_proof_refuses_a_polynomial_flown_outside_its_window() -> None:
    cp = np.zeros((2, 15, 3))
    cp[:, :, 2] = 1.2
    cp[1, :, 0] = 1.0
    curve = BernsteinTrajectory(cp, start=6.0, end=7.0)
    ok = Choreography([PlannedSegment("move", "transition", 6.0, 7.0, curve, np.arange(2))], limits=LIMITS,
                      collision=ELL, name="ok").verify()
    assert ok.safe, ok.violations
    inner = Choreography([PlannedSegment("move", "transition", 6.25, 6.75, curve, np.arange(2))], limits=LIMITS,
                         collision=ELL, name="inner").verify()
    assert inner.safe and inner.per_segment[0].start == 6.25
    bad = Choreography([PlannedSegment("move", "transition", 6.0, 14.0, curve, np.arange(2))], limits=LIMITS,
                       collision=ELL, name="tampered").verify()
    assert not bad.safe
    span = next(v for v in bad.violations if v.kind is ViolationKind.SPAN)
    assert span.time == 14.0 and span.limit == 7.0 and "planned on [6, 7]" in span.message


def test_a_24_h_show_of_a_periodic_wave_proves_like_its_12_s_version() -> None:
    short = sc.plan_show(_fig2(12)).verify()
    day = sc.plan_show(_fig2(86_400)).verify()
    assert day.safe and day.duration == 86_400
    for name in ("min_separation", "peak_speed", "peak_acceleration", "peak_tilt_deg", "box_margin"):
        assert getattr(day, name) == pytest.approx(getattr(short, name), abs=1e-6), name
    # The sampled per-drone table covers one period of the wave, which every later period repeats.
    assert [d.min_separation for d in day.per_drone] == pytest.approx([d.min_separation for d in short.per_drone])


def test_items_refined_in_blocks_give_a_proof_within_tolerance_of_the_dense_minimum() -> None:
    # 300 signals f_p(t) = cos(w_p t + phi_p) + c_p with known Lipschitz and curvature bounds
    rng = np.random.default_rng(4)
    w, phi, c = rng.uniform(0.5, 6.0, 300), rng.uniform(0, 2 * np.pi, 300), rng.uniform(0.0, 0.5, 300)

    def f(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.cos(w[items] * t + phi[items]) + c[items]

    whole = certified_minimum(f, w, curvature=w**2, start=0.0, end=7.0, initial_samples=64, tolerance=1e-6)
    blocks = certified_minimum(f, w, curvature=w**2, start=0.0, end=7.0, initial_samples=64, tolerance=1e-6,
                               grid_budget=64 * 7)  # 7 items per block: 43 blocks
    t = np.linspace(0.0, 7.0, 200_001)
    dense = np.cos(np.multiply.outer(w, t) + phi[:, None]) + c[:, None]
    for res in (whole, blocks):
        assert res.lower_bound <= dense.min() + 1e-12  # a proof
        assert res.lower_bound >= dense.min() - 1e-5  # and tight
        assert np.all(res.item_lower_bound <= dense.min(axis=1) + 1e-12)
    assert blocks.item == int(np.argmin(dense.min(axis=1)))
    assert blocks.value == pytest.approx(whole.value, abs=1e-6)


def test_items_whose_floor_is_above_the_worst_sample_are_proven_without_samples() -> None:
    # 400 signals c_p + 0.3 cos(w_p t): the floor c_p - 0.3 is exact for the lowest ones
    rng = np.random.default_rng(9)
    w, c = rng.uniform(0.5, 3.0, 400), rng.uniform(0.0, 5.0, 400)
    calls: list[int] = []

    def f(items: np.ndarray, t: np.ndarray) -> np.ndarray:
        calls.append(items.size)
        return c[items] + 0.3 * np.cos(w[items] * t)

    kwargs = dict(curvature=0.3 * w**2, start=0.0, end=6.0, initial_samples=50, tolerance=1e-6, grid_budget=500)
    plain = certified_minimum(f, 0.3 * w, **kwargs)
    n_plain = sum(calls)
    calls.clear()
    pruned = certified_minimum(f, 0.3 * w, floor=c - 0.3, **kwargs)
    t = np.linspace(0.0, 6.0, 60001)
    dense = (c[:, None] + 0.3 * np.cos(np.multiply.outer(w, t))).min(axis=1)
    for res in (plain, pruned):
        assert dense.min() - 1e-5 <= res.lower_bound <= dense.min() + 1e-12
        assert np.all(res.item_lower_bound <= dense + 1e-12)
    assert pruned.item == plain.item == int(np.argmin(dense))
    assert sum(calls) < n_plain / 4  # most items were never sampled
    assert np.isinf(pruned.item_minimum).sum() > 300
