"""Frequency response, identification on an injected linear simulator, and compensation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import signal

import swarmchoreo as sc
from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.core.types import drone_name
from swarmchoreo.sync import (
    CompensatedReference,
    FrequencyResponse,
    ResponseModel,
    SineTestReference,
    TableModel,
    compensate,
    compensate_reference,
    identify,
)

# A known closed loop: second order with delay, H(s) = K W0^2 / (s^2 + 2 ZETA W0 s + W0^2) e^{-s TAU}.
K, W0, ZETA, TAU = 1.0, 2 * math.pi * 0.9, 0.55, 0.06
GRID = np.array([0.2, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5])


def true_h(f_hz: np.ndarray, k: float = K) -> np.ndarray:
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    return k * W0**2 / (s**2 + 2 * ZETA * W0 * s + W0**2) * np.exp(-s * TAU)


def true_phase(f_hz: np.ndarray) -> np.ndarray:
    w = 2 * math.pi * np.asarray(f_hz, dtype=float)
    return -np.arctan2(2 * ZETA * W0 * w, W0**2 - w**2) - w * TAU


def exact_response(grid: np.ndarray = GRID) -> FrequencyResponse:
    return FrequencyResponse(grid, np.tile(np.abs(true_h(grid)), (3, 1)), np.tile(true_phase(grid), (3, 1)))


@dataclass
class FakeResult:
    t: np.ndarray
    positions: np.ndarray
    reference: np.ndarray


class LinearSimulator:
    """Same keyword signature as swarmchoreo.sim.simulate; each axis of each drone is the known linear
    system (scipy.signal.lsim) fed with the reference delayed by TAU, starting at rest."""

    def __init__(self) -> None:
        self.calls: list[dict] = []

    def __call__(self, reference, *, t_start, t_end, drone="cf2x_L250", setpoints="position", delay=0.02,
                 variation=0.0, seed=0):
        self.calls.append(dict(reference=reference, t_start=t_start, t_end=t_end, drone=drone,
                               setpoints=setpoints, delay=delay, seed=seed))
        t = t_start + 0.01 * np.arange(round((t_end - t_start) / 0.01) + 1)
        u = reference.evaluate(t - TAU)
        sys = signal.StateSpace(*signal.tf2ss([K * W0**2], [1.0, 2 * ZETA * W0, W0**2]))
        x_unit = -np.linalg.solve(sys.A, sys.B)[:, 0]
        out = np.empty_like(u)
        for n in range(u.shape[1]):
            for i in range(3):
                _, y, _ = signal.lsim(sys, u[:, n, i], t - t[0], X0=x_unit * u[0, n, i])
                out[:, n, i] = y
        return FakeResult(t, out, reference.evaluate(t))


# --------------------------------------------------------------------------------------------------
# FrequencyResponse
# --------------------------------------------------------------------------------------------------
def test_at_interpolates_gain_and_phase_linearly():
    r = FrequencyResponse([0.5, 1.0, 2.0], [[0.8, 0.4, 0.1]] * 3, [[-1.0, -2.0, -4.0]] * 3)
    # halfway between 0.5 and 1.0 Hz: gain 0.6, phase -1.5; a quarter from 1.0 to 2.0: 0.325, -2.5
    h = r.at(0.75)
    assert h.shape == (3,)
    np.testing.assert_allclose(h, 0.6 * np.exp(-1.5j), rtol=1e-12)
    hk = r.at([0.75, 1.25, 0.5, 2.0])
    assert hk.shape == (3, 4)
    np.testing.assert_allclose(hk[1], [0.6 * np.exp(-1.5j), 0.325 * np.exp(-2.5j), 0.8 * np.exp(-1j),
                                       0.1 * np.exp(-4j)], rtol=1e-12)
    assert r.at(1.25, axis="z") == pytest.approx(0.325 * np.exp(-2.5j))
    g, p = r.gain_phase(1.5, axis="x")
    assert (g, p) == pytest.approx((0.25, -3.0))  # the unwrapped phase, not a wrapped angle


def test_at_refuses_out_of_range_and_unmeasured_axis():
    r = FrequencyResponse([0.5, 1.0], [[0.8, 0.4], [np.nan, np.nan], [0.9, 0.5]], [[-1, -2], [np.nan] * 2, [-1, -2]])
    with pytest.raises(CompensationError, match=r"2\.5 Hz is outside the measured range 0\.5-1 Hz of axis x"):
        r.at(2.5)
    with pytest.raises(CompensationError, match=r"0\.1 Hz"):
        r.at(0.1, axis="z")
    with pytest.raises(CompensationError, match="axis y"):
        r.at(0.7, axis="y")
    assert r.measured_axes == (0, 2)


def test_model_fit_recovers_parameters_and_extrapolates():
    r = exact_response()
    m = r.fit_model()
    np.testing.assert_allclose(m.natural_frequency, W0, rtol=1e-6)
    np.testing.assert_allclose(m.damping, ZETA, rtol=1e-6)
    np.testing.assert_allclose(m.delay, TAU, atol=1e-8)
    assert np.all(m.rms_error < 1e-8)
    with pytest.raises(CompensationError):
        r.at(3.0)
    np.testing.assert_allclose(r.at(3.0, model=True), np.full(3, true_h(np.array(3.0))), rtol=1e-6)
    # free DC gain
    r09 = FrequencyResponse(GRID, np.tile(np.abs(true_h(GRID, 0.9)), (3, 1)), np.tile(true_phase(GRID), (3, 1)))
    assert r09.fit_model(dc_gain=None).gain == pytest.approx([0.9] * 3, rel=1e-6)
    # sampled model round trip, with continuous phase below -pi
    f = np.array([0.1, 1.0, 2.5, 4.0])
    s = FrequencyResponse.from_model(m, f)
    np.testing.assert_allclose(s.phase[0], true_phase(f), atol=1e-6)
    assert s.phase[0, -1] < -math.pi
    assert s.model is m


def test_third_order_and_rational_models():
    pole = 2.0 * math.pi * 0.45
    m_true = ResponseModel.from_parameters(natural_frequency=W0, damping=ZETA, delay=TAU, pole=pole)
    r = FrequencyResponse.from_model(m_true, GRID)
    # hand-computed response of the third-order model at one frequency
    s = 2j * math.pi * 0.75
    h = W0**2 / (s**2 + 2 * ZETA * W0 * s + W0**2) * pole / (s + pole) * np.exp(-s * TAU)
    assert r.at(0.75, axis="y") == pytest.approx(h, rel=1e-12)
    # the continuous phase is the unwrapped angle
    f = np.linspace(0.0, 3.0, 301)
    np.testing.assert_allclose(m_true.phase(f, axis="x"), np.unwrap(np.angle(m_true.response(f, axis="x"))),
                               atol=1e-9)
    third = r.fit_model(kind="third_order_delay")
    np.testing.assert_allclose(third.pole, pole, rtol=1e-5)
    np.testing.assert_allclose(third.natural_frequency, W0, rtol=1e-5)
    auto = r.fit_model()  # a second-order model cannot fit this: auto picks the third-order one
    assert auto.kinds == ("third_order_delay",) * 3
    assert r.fit_model(kind="second_order_delay").rms_error[0] > 0.01
    rational = r.fit_model(kind="rational", orders=(1, 3))
    assert np.all(rational.rms_error < 1e-3)
    assert np.all(rational.axis("x").poles.real < 0)
    np.testing.assert_allclose(rational.response(2.0), m_true.response(2.0), rtol=0.02)
    with pytest.raises(CompensationError, match="unknown model kind"):
        r.fit_model(kind="fourier")


def test_model_from_parameters_and_missing_axis():
    m = ResponseModel.from_parameters(natural_frequency=[W0, np.nan, W0], damping=[ZETA, np.nan, ZETA],
                                      delay=[TAU, np.nan, TAU], gain=[1.0, np.nan, 1.0])
    assert m.kinds == ("second_order_delay", None, "second_order_delay")
    assert m.fitted_axes == (0, 2)
    np.testing.assert_allclose(m.response([0.3, 1.1], axis="z"), true_h(np.array([0.3, 1.1])), rtol=1e-12)
    with pytest.raises(CompensationError, match="axis y"):
        m.response(0.5)
    with pytest.raises(CompensationError):
        ResponseModel.from_parameters(natural_frequency=-1.0, damping=0.5)


def test_frequency_response_is_immutable_and_validated():
    r = exact_response()
    with pytest.raises(AttributeError):
        r.gain = r.gain  # type: ignore[misc]
    with pytest.raises(ValueError):
        r.gain[0, 0] = 2.0
    with pytest.raises(CompensationError, match="strictly increasing"):
        FrequencyResponse([1.0, 0.5], [[1, 1]] * 3, [[0, 0]] * 3)
    with pytest.raises(CompensationError, match="shape"):
        FrequencyResponse([1.0, 2.0], [[1, 1]] * 2, [[0, 0]] * 2)
    with pytest.raises(CompensationError, match=">= 0"):
        FrequencyResponse([1.0], [[-1.0]] * 3, [[0.0]] * 3)


def test_csv_round_trip(tmp_path):
    f = np.array([[0.2, 0.5, 1.0], [0.3, 0.6, 1.2], [0.2, 0.5, 1.0]])
    g = np.array([[1.0, 0.81234567890123, 0.45], [0.99, 0.7, 0.4], [1.0, 0.9, np.nan]])
    p = np.array([[-0.1, -1.48, -2.97], [-0.2, -1.5, -3.3], [-0.05, -0.7, np.nan]])
    r = FrequencyResponse(f, g, p, source="bench flight")
    path = r.to_csv(tmp_path / "resp.csv")
    text = path.read_text().splitlines()
    assert "axis,frequency_hz,gain,phase_rad" in text
    assert sum(1 for line in text if line[:1] in "xyz") == 8  # NaN points are not written
    back = FrequencyResponse.from_csv(path)
    for i in range(3):
        for a, b in zip(r.measured(axis=i), back.measured(axis=i), strict=True):
            np.testing.assert_array_equal(a, b)
    assert back.source == "bench flight"
    np.testing.assert_allclose(back.at(0.4, axis="y"), r.at(0.4, axis="y"), rtol=0)


@pytest.mark.parametrize(
    ("body", "line", "needle"),
    [
        ("axis,frequency_hz,gain\nx,0.5,0.8\n", 1, "phase_rad"),
        ("axis,frequency_hz,gain,phase_rad\nx,0.5,0.8,-1\nq,0.7,0.8,-1\n", 3, "axis must be"),
        ("# c\naxis,frequency_hz,gain,phase_rad\nx,0.5,0.8,-1\nx,0.7,abc,-1\n", 4, "gain is not a number"),
        ("axis,frequency_hz,gain,phase_rad\nx,0.5,0.8,-1\nx,0.7,0.6,nan\n", 3, "column phase_rad must be finite"),
        ("axis,frequency_hz,gain,phase_rad\nx,0.5,0.8,-1\nx,0.5,0.6,-1\n", 3, "duplicate"),
        ("axis,frequency_hz,gain,phase_rad\nx,-0.5,0.8,-1\n", 2, "frequency_hz must be > 0"),
        ("axis,frequency_hz,gain,phase_rad\nz,0.5,0.8\n", 2, "expected 4 fields"),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, body, line, needle):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(LogFormatError) as exc:
        FrequencyResponse.from_csv(path)
    assert f"{path}:{line}:" in str(exc.value)
    assert needle in str(exc.value)


# --------------------------------------------------------------------------------------------------
# Identification
# --------------------------------------------------------------------------------------------------
def test_sine_test_reference_derivatives_match_finite_differences():
    ref = SineTestReference(centers=[[0, 0, 1], [1, 0, 1]], axes=[0, 2], amplitudes=[0.3, 0.1],
                            frequencies_hz=[0.4, 1.3], ramp=[1.5, 0.7], start=0.5)
    t = np.linspace(-0.5, 4.0, 91)
    h = 1e-4
    for k in range(4):
        fd = (ref.evaluate(t + h, k) - ref.evaluate(t - h, k)) / (2 * h)
        np.testing.assert_allclose(ref.evaluate(t, k + 1), fd, atol=2e-4 * (2 * math.pi * 1.3) ** (k + 2))
    x = ref.evaluate(t)
    assert x.shape == (91, 2, 3)
    np.testing.assert_array_equal(x[:, 0, 1:], [[0.0, 1.0]] * 91)  # other axes stay at the centre
    early = t[t <= 0.5]
    np.testing.assert_array_equal(ref.evaluate(early), np.broadcast_to([[0, 0, 1], [1, 0, 1]], (early.size, 2, 3)))


def test_identify_recovers_known_linear_system():
    sim = LinearSimulator()
    r = identify(frequencies_hz=GRID, simulator=sim, setpoints="position", delay=0.02, seed=3)
    assert len(sim.calls) == 1  # one batched simulation
    call = sim.calls[0]
    ref = call["reference"]
    assert ref.n_drones == 3 * GRID.size
    assert (call["drone"], call["setpoints"], call["seed"]) == ("cf2x_L250", "position", 3)
    h = true_h(GRID)
    for i in range(3):
        assert np.max(np.abs(r.gain[i] / np.abs(h) - 1)) < 0.005
        assert np.max(np.degrees(np.abs(r.phase[i] - true_phase(GRID)))) < 0.5
    # amplitudes keep the test linear: a w^2 <= 2 m/s^2 and a <= 0.3 m
    t = np.linspace(0, call["t_end"], 4001)
    acc = np.abs(ref.evaluate(t, 2)).max(axis=0).max(axis=1)
    amp = np.abs(ref.evaluate(t) - ref.centers).max(axis=0).max(axis=1)
    assert np.all(amp <= 0.3 + 1e-12)
    assert np.all(acc <= 2.0 + 1e-3)


def test_identify_subset_of_axes_leaves_others_unmeasured():
    r = identify(frequencies_hz=[0.4, 0.8], axes="xz", simulator=LinearSimulator(), cycles=2, settle=2.0)
    assert r.measured_axes == (0, 2)
    with pytest.raises(CompensationError, match="axis y"):
        r.at(0.5, axis="y")


# --------------------------------------------------------------------------------------------------
# Compensation of a primitive (paper eq. 7)
# --------------------------------------------------------------------------------------------------
def two_mode_primitive(scale: float = 1.0) -> sc.MotionPrimitive:
    pts = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.2]])
    a = np.zeros((2, 2, 3))
    b = np.zeros((2, 2, 3))
    a[0, :, 0] = [0.3, 0.2]
    b[0, :, 2] = [0.1, 0.15]
    a[1, :, 2] = [0.05, 0.02]
    b[1, :, 0] = [0.04, 0.0]
    return sc.MotionPrimitive(pts, center=pts, sin_amplitudes=scale * a, cos_amplitudes=scale * b,
                              frequencies=2 * math.pi * np.array([0.5, 1.0]), start=0.0, end=20.0, name="wave1")


def test_compensate_is_paper_eq7():
    mp = two_mode_primitive()
    cp = compensate(mp, exact_response())
    t = np.linspace(0, 20, 501)
    expected = np.broadcast_to(mp.center, (t.size, 2, 3)).copy()
    for m, f in enumerate([0.5, 1.0]):
        kappa = 1 / abs(true_h(np.array(f)))
        phi = -true_phase(np.array(f))
        w = 2 * math.pi * f
        expected += kappa * (mp.sin_amplitudes[m] * np.sin(w * t + phi)[:, None, None]
                             + mp.cos_amplitudes[m] * np.cos(w * t + phi)[:, None, None])
    np.testing.assert_allclose(cp.evaluate(t), expected, atol=1e-12)
    assert isinstance(cp, sc.MotionPrimitive) and cp.name == "wave1"
    np.testing.assert_array_equal(cp.center, mp.center)


def test_compensated_primitive_tracks_through_linear_system():
    mp = two_mode_primitive()
    grid = np.array([0.2, 0.35, 0.5, 0.75, 0.9, 1.1, 1.25, 1.5])  # 1.0 Hz is interpolated, not on the grid
    cp = compensate(mp, exact_response(grid))
    sim = LinearSimulator()
    plain, comp = sim(mp, t_start=0.0, t_end=20.0), sim(cp, t_start=0.0, t_end=20.0)
    after = plain.t >= 8.0
    want = mp.evaluate(plain.t)[after]
    e_plain = np.sqrt(np.mean((plain.positions[after] - want) ** 2))
    e_comp = np.sqrt(np.mean((comp.positions[after] - want) ** 2))
    assert e_plain / e_comp > 20


def test_negative_frequency_mode_is_compensated_consistently():
    mp = two_mode_primitive()
    flipped = mp.replace(frequencies=-mp.frequencies, sin_amplitudes=-mp.sin_amplitudes)  # same motion
    t = np.linspace(0, 5, 101)
    np.testing.assert_allclose(flipped.evaluate(t), mp.evaluate(t), atol=1e-12)
    r = exact_response()
    np.testing.assert_allclose(compensate(flipped, r).evaluate(t), compensate(mp, r).evaluate(t), atol=1e-12)


def test_infeasible_amplification_names_frequency_and_axis():
    mp = two_mode_primitive()
    # uncompensated peak speed bound: about 1.1 m/s for drone 0; the 1 Hz x mode is amplified by 1/0.49
    limits = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=1.6, max_acceleration=50.0)
    assert np.all(mp.norm_bound(1) <= 1.6)
    resp = FrequencyResponse([0.5, 1.0], [[1.0, 0.2], [1.0, 1.0], [1.0, 1.0]], [[0.0, -0.5], [0, 0], [0, 0]])
    with pytest.raises(CompensationError) as exc:
        compensate(mp, resp, limits=limits)
    msg = str(exc.value)
    assert "wave1" in msg and "1 Hz" in msg and "axis x" in msg and "max_velocity" in msg
    assert (exc.value.frequency_hz, exc.value.axis) == (pytest.approx(1.0), "x")
    assert f"max_velocity: {drone_name(exc.value.drone, mp.n_drones)}: speed " in msg and "drone " not in msg
    # box: the 0.5 Hz z mode amplified 4x leaves a 1.0 m ceiling
    low = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 1.6), max_velocity=50.0, max_acceleration=500.0)
    resp_z = FrequencyResponse([0.5, 1.0], [[1.0, 1.0], [1.0, 1.0], [0.25, 1.0]], [[0.0, 0.0]] * 3)
    with pytest.raises(CompensationError, match=r"box.*0\.5 Hz on axis z"):
        compensate(mp, resp_z, limits=low)
    # with room to spare it passes
    compensate(mp, resp_z, limits=sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=50.0,
                                            max_acceleration=500.0))


def test_compensate_outside_measured_range_names_primitive():
    resp = FrequencyResponse([0.2, 0.6], [[1.0, 0.8]] * 3, [[-0.1, -1.0]] * 3)
    with pytest.raises(CompensationError, match=r"'wave1'.*1 Hz on axis x"):
        compensate(two_mode_primitive(), resp)
    compensate(two_mode_primitive(), exact_response(np.array([0.2, 0.6])).with_model(), model=True)


# --------------------------------------------------------------------------------------------------
# Full compensation (beyond the paper)
# --------------------------------------------------------------------------------------------------
class SineTransitionSine:
    """x(t): 0.5 Hz primitive before 10 s, a degree-9 polynomial transition on [10, 13] matching
    derivatives 0..4 at both ends, a 0.8 Hz primitive after 13 s (defined for every t)."""

    ta, tb = 10.0, 13.0

    def __init__(self) -> None:
        pts = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.2]])
        a1 = np.zeros((1, 2, 3))
        a1[0, :, 0] = [0.3, 0.2]
        b1 = np.zeros((1, 2, 3))
        b1[0, :, 2] = [0.1, 0.15]
        self.first = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=a1, cos_amplitudes=b1,
                                        frequencies=[math.pi], start=0.0, end=10.0)
        a2 = np.zeros((1, 2, 3))
        a2[0, :, 0] = [0.1, 0.2]
        a2[0, :, 1] = [0.15, 0.1]
        self.second = sc.MotionPrimitive(pts, center=pts + np.array([0.0, 0.5, 0.3]), sin_amplitudes=a2,
                                         cos_amplitudes=np.zeros((1, 2, 3)), frequencies=[1.6 * math.pi],
                                         start=13.0, end=25.0)
        d = self.tb - self.ta
        lhs = np.zeros((10, 10))
        rhs = np.zeros((10, 6))
        for k in range(5):
            for j in range(k, 10):
                lhs[k, j] = math.perm(j, k) * (1.0 if j == k else 0.0)
                lhs[5 + k, j] = math.perm(j, k)
            rhs[k] = self.first.evaluate(self.ta, k).ravel() * d**k
            rhs[5 + k] = self.second.evaluate(self.tb, k).ravel() * d**k
        coef = np.linalg.solve(lhs, rhs)
        self.polys = [np.polynomial.Polynomial(coef[:, c]) for c in range(6)]

    def evaluate(self, t, derivative=0):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.where((t < self.ta)[:, None, None], self.first.evaluate(t, derivative),
                       self.second.evaluate(t, derivative))
        mid = (t >= self.ta) & (t <= self.tb)
        d = self.tb - self.ta
        tau = (t[mid] - self.ta) / d
        vals = [p.deriv(derivative)(tau) / d**derivative if derivative else p(tau) for p in self.polys]
        out[mid] = np.stack(vals, axis=1).reshape(-1, 2, 3)
        return out


def test_show_reference_is_smooth_at_the_joins():
    ref = SineTransitionSine()
    for tj in (ref.ta, ref.tb):
        for k in range(5):
            np.testing.assert_allclose(ref.evaluate([tj - 1e-9], k), ref.evaluate([tj + 1e-9], k), atol=1e-5)


def test_full_compensation_reduces_whole_show_error():
    ref = SineTransitionSine()
    resp = exact_response()
    comp = compensate_reference(ref, resp, t_start=0.0, t_end=25.0)
    assert isinstance(comp, CompensatedReference)
    sim = LinearSimulator()
    plain = sim(ref, t_start=-4.0, t_end=25.0)
    full = sim(comp, t_start=-4.0, t_end=25.0)
    show = plain.t >= 0.0
    want = ref.evaluate(plain.t)
    e_plain = np.sqrt(np.mean((plain.positions - want)[show] ** 2))
    e_full = np.sqrt(np.mean((full.positions - want)[show] ** 2))
    assert e_plain / e_full >= 3
    trans = (plain.t >= 10.0) & (plain.t <= 14.0)
    assert np.sqrt(np.mean((plain.positions - want)[trans] ** 2)) >= 3 * np.sqrt(
        np.mean((full.positions - want)[trans] ** 2))
    assert np.all(comp.max_correction > 0.1)  # the reference really was changed


def test_full_compensation_edges_match_a_longer_window():
    ref = SineTransitionSine()
    resp = exact_response().with_model()
    short = compensate_reference(ref, resp, t_start=0.0, t_end=25.0, model=resp.model)
    long = compensate_reference(ref, resp, t_start=-10.0, t_end=35.0, model=resp.model)
    t = np.linspace(0.0, 25.0, 1001)
    np.testing.assert_allclose(short.evaluate(t), long.evaluate(t), atol=1e-4)
    np.testing.assert_allclose(short.evaluate(t, 1), long.evaluate(t, 1), atol=1e-3)
    with pytest.raises(CompensationError, match="outside the compensated span"):
        short.evaluate([40.0])


def test_full_compensation_derivatives_are_consistent():
    comp = compensate_reference(SineTransitionSine(), exact_response(), t_start=0.0, t_end=25.0)
    t = np.linspace(1.0, 24.0, 300)
    h = 1e-4
    for k in range(4):
        fd = (comp.evaluate(t + h, k) - comp.evaluate(t - h, k)) / (2 * h)
        scale = np.abs(comp.evaluate(t, k + 1)).max()
        np.testing.assert_allclose(comp.evaluate(t, k + 1), fd, atol=1e-4 * scale)
    assert comp.evaluate(3.0).shape == (2, 3)


def test_paired_samples_equal_the_spline_at_every_derivative_on_and_off_the_grid():
    comp = compensate_reference(SineTransitionSine(), exact_response(), t_start=0.0, t_end=25.0)
    rng = np.random.default_rng(3)
    lo, hi = comp.span
    # random times, the span's ends and the knots themselves (where the knot interval changes)
    t = np.concatenate([rng.uniform(lo, hi, 400), [lo, hi], comp._spline.t[comp._spline.k:-comp._spline.k][::37]])
    drones = rng.integers(0, comp.n_drones, t.size)
    window = comp.over(9.0, 15.0)
    grid = np.linspace(window.start, window.end, window.suggested_samples())
    inside = rng.uniform(9.0, 15.0, 200)
    mixed = np.concatenate([grid, inside])  # grid times come from the window's table, the others from the basis
    mixed_drones = rng.integers(0, comp.n_drones, mixed.size)
    for k in range(7):
        # scipy's derivative spline as the oracle (its in-place evaluate(nu=k) is less exact at high k)
        spline = comp._spline.derivative(k) if k else comp._spline
        # differencing k times loses about k digits: the tolerance scales with the derivative's size
        want = spline(t)[np.arange(t.size), drones]
        np.testing.assert_allclose(comp.sample(t, drones, k), want, rtol=0, atol=1e-12 * 10**k * np.abs(want).max())
        want = spline(mixed)[np.arange(mixed.size), mixed_drones]
        np.testing.assert_allclose(window.sample(mixed, mixed_drones, k), want, rtol=0,
                                   atol=1e-12 * 10**k * np.abs(want).max(), err_msg=f"derivative {k}")
    with pytest.raises(CompensationError, match="outside the compensated span"):
        comp.sample([hi + 1.0], [0])


def test_full_compensation_checks_feasibility():
    ref = SineTransitionSine()
    # a sluggish closed loop (gain < 1 at 0.5 and 0.8 Hz): compensation must amplify
    slow_loop = FrequencyResponse.from_model(
        ResponseModel.from_parameters(natural_frequency=2 * math.pi * 0.6, damping=0.9, delay=0.05), GRID)
    assert np.all(np.abs(slow_loop.at([0.5, 0.8])) < 0.8)
    t = np.linspace(0, 25, 2501)
    x = ref.evaluate(t)
    # the uncompensated show fits this box with 1 cm to spare, the amplified one does not
    limits = sc.Limits(box_min=x.min(axis=(0, 1)) - 0.01, box_max=x.max(axis=(0, 1)) + 0.01,
                       max_velocity=20.0, max_acceleration=100.0)
    with pytest.raises(CompensationError) as exc:
        compensate_reference(ref, slow_loop, t_start=0.0, t_end=25.0, limits=limits)
    err = exc.value
    assert err.limit == "box" and err.drone in (0, 1) and 0.0 <= err.time <= 25.0
    assert f"t={err.time:.3f} s for {drone_name(err.drone, x.shape[1])}: box" in str(err)
    comp = compensate_reference(ref, slow_loop, t_start=0.0, t_end=25.0)
    v_lim = 0.5 * (np.linalg.norm(ref.evaluate(t, 1), axis=-1).max() + comp.peak_speed.max())
    fast = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=v_lim, max_acceleration=100.0)
    with pytest.raises(CompensationError, match="max_velocity"):
        compensate_reference(ref, slow_loop, t_start=0.0, t_end=25.0, limits=fast)


def test_full_compensation_hold_mode_and_pass_through_axes():
    ref = SineTransitionSine()
    comp = compensate_reference(ref, exact_response(), t_start=0.0, t_end=25.0, pad_mode="hold", axes="xz")
    t = np.linspace(0.0, 25.0, 501)
    # y is not compensated: it passes through unchanged
    np.testing.assert_allclose(comp.evaluate(t)[..., 1], ref.evaluate(t)[..., 1], atol=1e-6)
    assert not np.allclose(comp.evaluate(t)[..., 0], ref.evaluate(t)[..., 0], atol=1e-2)
    # hold: before t_start the compensated reference sees a hovering drone, so it is near the start point
    before = comp.evaluate(np.array([-2.5]))[0]
    np.testing.assert_allclose(before, ref.evaluate([0.0])[0], atol=1e-3)


def test_identify_on_the_closed_loop_simulator():
    sim = pytest.importorskip("swarmchoreo.sim")
    r = identify(frequencies_hz=[0.5, 1.0], axes="x", cycles=2, settle=2.0, simulator=sim.simulate)
    f, g, p = r.measured(axis="x")
    assert f.tolist() == [0.5, 1.0]
    assert np.all((g > 0.05) & (g < 1.5))
    assert g[1] < g[0] and p[1] < p[0] < 0  # position-only setpoints: attenuation and growing lag


def test_full_compensation_of_a_primitive_equals_the_closed_form():
    # a sinusoid inside the band: the FFT inversion must give the paper's closed form with the same model
    mp = two_mode_primitive()
    resp = exact_response().with_model()
    full = compensate_reference(mp, resp, t_start=0.0, t_end=20.0, model=resp.model)
    closed = compensate(mp, resp, model=True)
    t = np.linspace(0.0, 20.0, 801)
    # edge effects of the 5 s default pad stay below some 10 micrometres
    np.testing.assert_allclose(full.evaluate(t), closed.evaluate(t), atol=3e-5)
    np.testing.assert_allclose(full.evaluate(t, 2), closed.evaluate(t, 2), atol=3e-3)
    inner = (t > 5.0) & (t < 15.0)
    np.testing.assert_allclose(full.evaluate(t[inner]), closed.evaluate(t[inner]), atol=3e-6)


def test_full_compensation_chunked_equals_batched():
    ref = SineTransitionSine()
    resp = exact_response().with_model()
    one = compensate_reference(ref, resp, t_start=0.0, t_end=25.0, chunk=1)
    all_ = compensate_reference(ref, resp, t_start=0.0, t_end=25.0)
    t = np.linspace(-5.0, 30.0, 701)
    np.testing.assert_allclose(one.evaluate(t), all_.evaluate(t), atol=1e-12)


def test_full_compensation_checks_tilt():
    ref = SineTransitionSine()
    comp = compensate_reference(ref, exact_response(), t_start=0.0, t_end=25.0)
    t = np.linspace(0.0, 25.0, 2501)
    a = comp.evaluate(t, 2)
    tilt = np.degrees(np.arctan2(np.linalg.norm(a[..., :2], axis=-1), a[..., 2] + 9.81)).max()
    limits = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=20.0, max_acceleration=100.0,
                       max_tilt_deg=0.9 * tilt)
    with pytest.raises(CompensationError, match="max_tilt_deg") as exc:
        compensate_reference(ref, exact_response(), t_start=0.0, t_end=25.0, limits=limits)
    assert exc.value.limit == "max_tilt_deg"
    ok = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=20.0, max_acceleration=100.0,
                   max_tilt_deg=1.1 * tilt)
    compensate_reference(ref, exact_response(), t_start=0.0, t_end=25.0, limits=ok)


def test_default_bandwidth_limits_the_amplification():
    # gain 1 up to 1 Hz, then 0.05 at 2 Hz: the default band must stop before |H| < 1 / max_amplification
    model = ResponseModel.from_parameters(natural_frequency=2 * math.pi * 0.5, damping=1.0)
    resp = FrequencyResponse.from_model(model, [0.2, 0.5, 1.0, 2.0])
    mp = two_mode_primitive()
    comp = compensate_reference(mp, resp, t_start=0.0, t_end=10.0, max_amplification=4.0, model=model)
    g = abs(model.response(comp.bandwidth_hz, axis="x"))
    assert 1 / 4.0 <= g < 1 / 4.0 + 0.01
    explicit = compensate_reference(mp, resp, t_start=0.0, t_end=10.0, bandwidth_hz=1.5, model=model)
    assert explicit.bandwidth_hz == 1.5
    # the measured table (the default) is inverted only where it was measured: its roll-off ends at 2 Hz
    table = compensate_reference(mp, resp, t_start=0.0, t_end=10.0, max_amplification=4.0)
    assert table.model.kind == "table" and table.bandwidth_hz <= 2.0 - table.rolloff_hz + 1e-12
    assert abs(table.model.response(np.array([table.bandwidth_hz]), axis="x")[0]) >= 1 / 4.0
    with pytest.raises(CompensationError, match="above the highest measured frequency"):
        compensate_reference(mp, resp, t_start=0.0, t_end=10.0, bandwidth_hz=1.8)


def test_the_table_model_interpolates_the_measurements_from_a_unit_dc_gain():
    resp = exact_response()
    table = TableModel(resp)
    f, g, p = resp.measured(axis="x")
    np.testing.assert_allclose(table.response(f, axis="x"), g * np.exp(1j * p), rtol=1e-12)
    assert table.response(np.array([0.0]), axis="z")[0] == 1.0
    mid = 0.5 * (f[0] + f[1])
    want = 0.5 * (g[0] + g[1]) * np.exp(1j * 0.5 * (p[0] + p[1]))
    np.testing.assert_allclose(table.response(np.array([mid]), axis="x")[0], want, rtol=1e-12)
    with pytest.raises(CompensationError, match="above the highest measured frequency"):
        table.response(np.array([f[-1] * 1.01]), axis="x")
