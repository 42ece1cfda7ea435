"""Closed-loop Crazyflie swarm simulation (drone-models + drone-controllers + our loop)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

import swarmchoreo as sc
from swarmchoreo.core.errors import SimulationError
from swarmchoreo.sim import SetpointDelay, available_drones, run_simulation, simulate
from swarmchoreo.sim.controller import FastMellinger, PackageMellinger
from swarmchoreo.sim.plant import (
    FastPlant,
    package_derivatives,
    plant_params,
    quat_exp_step,
    quat_multiply,
    quat_to_matrix,
)


# --------------------------------------------------------------------------------------------------
# references
# --------------------------------------------------------------------------------------------------
class Const:
    """Every drone holds its own point."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.asarray(points, dtype=float)

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.shape[0], *self.points.shape))
        if derivative == 0:
            out[:] = self.points
        return out


class Sines:
    """Drone n: ``centers[n] + amp[n] * sin(2 pi f[n] t) e_axis``, analytic derivatives."""

    def __init__(self, centers: ArrayLike, freqs_hz: ArrayLike, amps: ArrayLike, axis: int = 0) -> None:
        self.centers = np.asarray(centers, dtype=float)
        self.w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
        self.amps = np.asarray(amps, dtype=float)
        self.axis = axis

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.shape[0], *self.centers.shape))
        if derivative == 0:
            out[:] = self.centers
        phase = np.outer(t, self.w) + derivative * np.pi / 2
        out[:, :, self.axis] += self.amps * self.w**derivative * np.sin(phase)
        return out


class Column:
    """Drone ``i`` of another reference, alone."""

    def __init__(self, ref: object, i: int) -> None:
        self.ref, self.i = ref, i

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        return self.ref.evaluate(t, derivative=derivative)[:, self.i : self.i + 1]  # type: ignore[attr-defined]


def fit_sine(t: np.ndarray, x: np.ndarray, w: float) -> tuple[float, float]:
    """Amplitude and phase (rad) of the best fit ``a sin(w t + phase) + c``."""
    basis = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], axis=1)
    a, b, _ = np.linalg.lstsq(basis, x, rcond=None)[0]
    return float(np.hypot(a, b)), float(np.arctan2(b, a))


CENTERS3 = np.array([[0.0, 0.0, 1.0], [1.0, 0.5, 1.5], [-1.0, 1.0, 0.7]])
PLANT_WEIGHT = 0.0319 * 9.81  # cf2x_L250 mass from drone_models' data/params.toml, times g


# --------------------------------------------------------------------------------------------------
# result layout and conventions
# --------------------------------------------------------------------------------------------------
def test_result_shapes_initial_state_and_metadata() -> None:
    ref = Sines(CENTERS3, [0.5, 0.7, 0.9], [0.1, 0.2, 0.1])
    r = simulate(ref, t_start=2.0, t_end=3.005)
    assert r.t.shape == (101,)
    np.testing.assert_allclose(np.diff(r.t), 0.01, atol=1e-12)
    assert r.t[0] == 2.0 and r.t[-1] <= 3.005
    for name, shape in [("positions", (101, 3, 3)), ("velocities", (101, 3, 3)), ("attitudes", (101, 3, 4)),
                        ("body_rates", (101, 3, 3)), ("rotor_speeds", (101, 3, 4)), ("thrust", (101, 3)),
                        ("reference", (101, 3, 3))]:
        assert getattr(r, name).shape == shape, name
    np.testing.assert_array_equal(r.reference, ref.evaluate(r.t))
    # at rest, level, at the reference position at t_start, rotors at hover speed
    np.testing.assert_array_equal(r.positions[0], ref.evaluate(np.array([2.0]))[0])
    np.testing.assert_array_equal(r.velocities[0], 0.0)
    np.testing.assert_array_equal(r.attitudes[0], np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    rpm2thrust = np.array([0.0, -5.382196214637237e-7, 2.4582929831265485e-10])  # data/params.toml
    hover = np.polyval(rpm2thrust[::-1], r.rotor_speeds[0])
    np.testing.assert_allclose(4 * hover, PLANT_WEIGHT, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(r.attitudes, axis=-1), 1.0, atol=1e-12)
    md = r.metadata
    assert md["drone"] == "cf2x_L250" and md["setpoints"] == "position" and md["seed"] == 0
    assert md["delay"] == 0.02 and md["delay_steps"] == 2 and md["variation"] == 0.0
    assert md["rates"] == {"position": 100, "attitude": 500, "physics": 500}
    assert "Euler" in md["integrator"] and "exp" in md["integrator"]
    assert r.tracking_error.shape == (101, 3, 3)


def test_public_entry_point_and_motion_primitive() -> None:
    pts = sc.layouts.grid(rows=2, cols=2, size=(1.0, 1.0), center=(0.0, 0.0, 1.0))
    amp = np.zeros((1, 4, 3))
    amp[0, :, 2] = 0.1
    mp = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=amp, cos_amplitudes=np.zeros_like(amp),
                            frequencies=[2.0], start=0.0, end=5.0)
    r = sc.simulate(mp, t_start=0.0, t_end=2.0, setpoints="full")
    assert isinstance(r, sc.SimResult)
    assert r.positions.shape == (201, 4, 3)
    assert np.abs(r.positions[:, :, :2] - pts[:, :2]).max() < 1e-3


def test_attitude_convention_xyzw_body_to_world() -> None:
    """Accelerating towards +x tilts the thrust axis (body z in world) towards +x."""
    ref = Sines(CENTERS3[:1], [0.5], [0.3])
    r = simulate(ref, t_start=0.0, t_end=3.0, delay=0.0)
    acc = np.gradient(r.velocities[:, 0, 0], r.t)
    z_body = Rotation.from_quat(r.attitudes[:, 0]).apply([0.0, 0.0, 1.0])  # scipy: xyzw, body -> world
    strong = np.abs(acc) > 0.5
    assert strong.sum() > 20
    # a_x = (thrust / m) * z_body_x (drag is small): same sign wherever the acceleration is strong
    assert np.all(np.sign(z_body[strong, 0]) == np.sign(acc[strong]))


# --------------------------------------------------------------------------------------------------
# behaviour
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("drone", "z_band"), [("cf2x_L250", (-0.01, 0.01)), ("cf2x_P250", (-0.01, 0.01)), ("cf21B_500", (0.09, 0.13))]
)
def test_hover_is_stable(drone: str, z_band: tuple[float, float]) -> None:
    """Constant reference: horizontal position exact, vertical settled within 1 cm of the setpoint.

    The controller is configured with the plant's nominal mass; the remaining sag of the Crazyflie 2.x
    models (~7 mm) comes from drone_controllers' thrust -> PWM constant, which scales the command by
    0.967. For cf21B_500 the same legacy constant scales the command by 1.61, so it hovers ~11 cm high:
    a parameter mismatch of the packages, kept as they ship it. Either way the loop is stable and the
    thrust balances the weight.
    """
    ref = Const(CENTERS3)
    r = simulate(ref, t_start=0.0, t_end=6.0, drone=drone)
    after = r.t >= 3.0
    err = r.positions[after] - CENTERS3
    assert np.abs(err[..., :2]).max() < 1e-6
    assert np.all(err[..., 2] > z_band[0]) and np.all(err[..., 2] < z_band[1])
    assert np.abs(r.velocities[after]).max() < 5e-3
    assert np.abs(r.body_rates[after]).max() < 1e-3
    # the commanded collective thrust carries the plant's weight (mass from drone_models' params file)
    weight = plant_params(drone, n_drones=1, variation=0.0, rng=np.random.default_rng()).mass[0] * 9.81
    np.testing.assert_allclose(r.thrust[-1], weight, rtol=0.01)


def test_batched_equals_looped() -> None:
    ref = Sines(CENTERS3, [0.5, 0.8, 1.1], [0.2, 0.15, 0.1])
    for setpoints in ("position", "full"):
        together = simulate(ref, t_start=0.0, t_end=4.0, setpoints=setpoints)
        for i in range(3):
            alone = simulate(Column(ref, i), t_start=0.0, t_end=4.0, setpoints=setpoints)
            for name in ("positions", "velocities", "attitudes", "body_rates"):
                np.testing.assert_allclose(getattr(together, name)[:, i], getattr(alone, name)[:, 0],
                                           rtol=0, atol=1e-9, err_msg=name)
            np.testing.assert_allclose(together.rotor_speeds[:, i], alone.rotor_speeds[:, 0], rtol=1e-12)


def test_sinusoid_response_is_plausible() -> None:
    """0.5 Hz, 0.2 m in x, position-only setpoints, 20 ms delay: attenuated and lagging."""
    f = 0.5
    ref = Sines(CENTERS3[:2], [f, f], [0.2, 0.2])
    pos_only = simulate(ref, t_start=0.0, t_end=11.0)
    full = simulate(ref, t_start=0.0, t_end=11.0, setpoints="full")
    w = 2 * np.pi * f
    win = pos_only.t >= 3.0
    gains, lags = [], []
    for r in (pos_only, full):
        amp, phase = fit_sine(r.t[win], r.positions[win, 0, 0], w)
        gains.append(amp / 0.2)
        lags.append(-np.degrees(phase))
    assert 0.6 <= gains[0] <= 1.0
    assert 40.0 <= lags[0] <= 130.0
    # feed-forward of velocity and acceleration: more gain, much less lag
    assert gains[1] > gains[0] and lags[1] < lags[0] - 30.0
    # the other axes barely move
    assert np.abs(pos_only.positions[win, :, 1] - CENTERS3[:2, 1]).max() < 1e-6


def test_delay_shifts_response_by_the_delay() -> None:
    ref = Sines(np.array([[0.0, 0.0, 1.0]]), [0.6], [0.2])
    r0 = simulate(ref, t_start=0.0, t_end=8.0, delay=0.0)
    r1 = simulate(ref, t_start=0.0, t_end=8.0, delay=0.1)
    assert r1.metadata["delay_steps"] == 10
    x0 = r0.positions[:, 0, 0] - r0.positions[:, 0, 0].mean()
    x1 = r1.positions[:, 0, 0] - r1.positions[:, 0, 0].mean()
    lags = np.arange(-30, 31)
    core = slice(200, 700)
    score = [np.dot(x0[core], x1[core.start + k : core.stop + k]) for k in lags]
    best = int(lags[int(np.argmax(score))])
    assert best == 10  # samples of 10 ms: 0.1 s
    # the delayed flight is the undelayed one shifted by 0.1 s, up to the coupling with the (unshifted)
    # height transient; a shift off by one 10 ms sample would differ by ~6e-3 m
    np.testing.assert_allclose(x1[10 + 100 :], x0[100:-10], atol=1e-3)


def test_delay_is_rounded_to_the_command_period() -> None:
    ref = Sines(CENTERS3[:1], [0.6], [0.2])
    for delay, steps in [(0.0, 0), (0.004, 0), (0.014, 1), (0.016, 2), (0.02, 2), (0.1, 10)]:
        r = simulate(ref, t_start=0.0, t_end=0.05, delay=delay)
        assert r.metadata["delay_steps"] == steps
        assert r.metadata["delay_effective"] == pytest.approx(steps * 0.01)


def test_setpoint_ring_buffer() -> None:
    buf = SetpointDelay(np.array([-1.0]), steps=3)
    out = [float(buf.push(np.array([float(k)]))[0]) for k in range(7)]
    assert out == [-1.0, -1.0, -1.0, 0.0, 1.0, 2.0, 3.0]
    none = SetpointDelay(np.array([-1.0]), steps=0)
    assert [float(none.push(np.array([float(k)]))[0]) for k in range(3)] == [0.0, 1.0, 2.0]


def test_per_drone_delays_shift_each_drone_by_its_own_delay() -> None:
    buf = SetpointDelay(np.array([[-1.0], [-2.0]]), steps=np.array([1, 3]))
    out = [buf.push(np.array([[float(k)], [10.0 + k]]))[:, 0].tolist() for k in range(5)]
    assert out == [[-1.0, -2.0], [0.0, -2.0], [1.0, -2.0], [2.0, 10.0], [3.0, 11.0]]
    ref = Sines(np.tile([0.0, 0.0, 1.0], (2, 1)), [0.6, 0.6], [0.2, 0.2])
    r = simulate(ref, t_start=0.0, t_end=3.0, delay=np.array([0.01, 0.04]))
    assert r.metadata["delay_steps"] == [1, 4]
    alone = simulate(Column(ref, 1), t_start=0.0, t_end=3.0, delay=0.04)
    np.testing.assert_allclose(r.positions[:, 1], alone.positions[:, 0], atol=1e-9)
    with pytest.raises(SimulationError, match="3 values but the reference has 2 drones"):
        simulate(ref, t_start=0.0, t_end=1.0, delay=np.array([0.01, 0.02, 0.03]))
    with pytest.raises(SimulationError, match="delay must be >= 0"):
        simulate(ref, t_start=0.0, t_end=1.0, delay=np.array([0.01, -0.02]))


def test_a_drone_short_of_thrust_keeps_its_attitude_and_falls_behind_instead_of_flipping() -> None:
    # 0.8 m at 0.6 Hz sideways needs about 1.5 g; this drone has 20 % less thrust and 10 % more mass
    # (1.1 g). The firmware's thrust capping keeps attitude control while the motors saturate: it falls
    # behind, it does not tumble (with per-motor clipping alone it flipped over and fell 100 m).
    ref = Sines(np.array([[0.0, 0.0, 1.0]]), [0.6], [0.8], axis=0)
    weak = run_simulation(ref, t_start=0.0, t_end=8.0, setpoints="full", parameter_scale=np.array([[1.1, 0.8, 1.0]]))
    tilt = np.degrees(2 * np.arccos(np.clip(np.abs(weak.attitudes[:, 0, 3]), 0.0, 1.0)))
    assert tilt.max() < 80.0
    err = np.linalg.norm(weak.positions[:, 0] - weak.reference[:, 0], axis=-1).max()
    assert 0.1 < err < 5.0  # it cannot follow, but it stays near


def test_variation_draws_reproducible_distinct_drones() -> None:
    ref = Sines(np.tile([0.0, 0.0, 1.0], (4, 1)), [0.7] * 4, [0.2] * 4)
    same = simulate(ref, t_start=0.0, t_end=3.0, variation=0.0)
    np.testing.assert_array_equal(same.positions, np.repeat(same.positions[:, :1], 4, axis=1))
    a = simulate(ref, t_start=0.0, t_end=3.0, variation=0.2, seed=7)
    b = simulate(ref, t_start=0.0, t_end=3.0, variation=0.2, seed=7)
    c = simulate(ref, t_start=0.0, t_end=3.0, variation=0.2, seed=8)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert np.abs(a.positions - c.positions).max() > 1e-3
    spread = np.abs(a.positions - a.positions[:, :1]).max(axis=(0, 2))
    assert np.all(spread[1:] > 1e-3)
    scale = a.metadata["parameter_scale"]
    assert scale.shape == (4, 3) and np.all(np.abs(scale - 1) <= 0.2) and np.unique(scale).size == 12
    # one draw per drone: drone n's factors do not depend on the swarm size
    small = simulate(Column(ref, 0), t_start=0.0, t_end=0.1, variation=0.2, seed=7)
    np.testing.assert_array_equal(small.metadata["parameter_scale"][0], scale[0])
    # the seed may also be a Generator
    g = simulate(ref, t_start=0.0, t_end=0.1, variation=0.2, seed=np.random.default_rng(7))
    np.testing.assert_array_equal(g.metadata["parameter_scale"], scale)
    # heavier drones (mass factor > 1, same thrust curve) sag more at the start of the flight
    hover = simulate(Const(np.tile([0.0, 0.0, 1.0], (4, 1))), t_start=0.0, t_end=1.0, variation=0.2, seed=7)
    ratio = scale[:, 0] / scale[:, 1]
    sag = hover.positions[-1, :, 2]
    assert np.argmin(sag) == np.argmax(ratio) and np.argmax(sag) == np.argmin(ratio)


def test_rotor_saturation_holds_on_aggressive_reference() -> None:
    # a 3 m step up (and back down) in height: the position loop asks for far more than 4 x 0.12 N
    class Step(Const):
        def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
            out = super().evaluate(t, derivative)
            if derivative == 0:
                out[(t >= 0.5) & (t < 2.0), :, 2] += 3.0
            return out

    r = simulate(Step(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])), t_start=0.0, t_end=3.0)
    lo, hi = r.metadata["rotor_limits_rpm"]
    # rotor speeds at the model's per-motor thrust limits (0.0128 N and 0.12 N, data/params.toml)
    curve = np.array([0.0, -5.382196214637237e-7, 2.4582929831265485e-10])
    np.testing.assert_allclose(np.polyval(curve[::-1], [lo, hi]), [0.012817578393224994, 0.12], rtol=1e-12)
    assert r.thrust.max() > 2 * 4 * 0.12  # the demand is far beyond the motors
    assert r.rotor_speeds.max() <= hi and r.rotor_speeds.min() >= lo
    assert r.rotor_speeds.max() > hi - 20.0  # the rotors really run up against the limit


def test_integrators_agree() -> None:
    ref = Sines(CENTERS3[:1], [1.0], [0.1])
    euler = run_simulation(ref, t_start=0.0, t_end=4.0)
    rk4 = run_simulation(ref, t_start=0.0, t_end=4.0, integrator="rk4", substeps=2)
    assert rk4.metadata["rates"]["physics"] == 1000
    assert np.abs(euler.positions - rk4.positions).max() < 2e-3
    assert np.abs(euler.positions - rk4.positions).max() > 0  # really two different schemes


# --------------------------------------------------------------------------------------------------
# fast path == the packages' functions
# --------------------------------------------------------------------------------------------------
def random_state(rng: np.random.Generator, n: int, lo: float, hi: float) -> dict[str, np.ndarray]:
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return {
        "pos": rng.normal(size=(n, 3)), "quat": quat, "vel": rng.normal(size=(n, 3)),
        "ang_vel": 3 * rng.normal(size=(n, 3)), "rotor": rng.uniform(lo, hi, (n, 4)),
        "cmd": rng.uniform(lo, hi, (n, 4)),
    }


@pytest.mark.parametrize("drone", available_drones())
def test_fast_plant_equals_package(drone: str) -> None:
    rng = np.random.default_rng(1)
    params = plant_params(drone, n_drones=30, variation=0.3, rng=np.random.default_rng(0))
    s = random_state(rng, 30, params.rotor_min * 0.8, params.rotor_max * 1.1)
    rot = quat_to_matrix(s["quat"])
    np.testing.assert_allclose(rot, Rotation.from_quat(s["quat"]).as_matrix(), rtol=0, atol=1e-14)
    fast = FastPlant(params).derivatives(rot, s["vel"], s["ang_vel"], s["rotor"], s["cmd"])
    ref = package_derivatives(params, s["pos"], s["quat"], s["vel"], s["ang_vel"], s["rotor"], s["cmd"])
    for a, b in zip(fast, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize("drone", available_drones())
def test_fast_controller_equals_package(drone: str) -> None:
    rng = np.random.default_rng(2)
    n = 30
    s = random_state(rng, n, 0.0, 1.0)
    rot = quat_to_matrix(s["quat"])
    fast, pkg = FastMellinger(drone, thrust_capping=False), PackageMellinger(drone)
    sp = s["pos"] + 0.3 * rng.normal(size=(n, 3))
    sp_vel, sp_acc = rng.normal(size=(n, 3)), 3 * rng.normal(size=(n, 3))
    int_pos = 0.2 * rng.normal(size=(n, 3))
    rot_des, thrust, int_a = fast.position(s["pos"], rot, s["vel"], sp, sp_vel, sp_acc, int_pos)
    rpyt, thrust_b, int_b = pkg.position(s["pos"], s["quat"], s["vel"], s["ang_vel"], sp, sp_vel, sp_acc, int_pos)
    np.testing.assert_allclose(rot_des, Rotation.from_euler("xyz", rpyt[:, :3]).as_matrix(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(thrust, thrust_b, rtol=1e-12)
    np.testing.assert_allclose(int_a, int_b, rtol=0, atol=1e-15)
    assert np.any(np.abs(int_a) == fast.pos_int_max)  # the integrator clamp is exercised
    prev = s["ang_vel"] + 0.1 * rng.normal(size=(n, 3))
    int_att = 0.5 * rng.normal(size=(n, 3))
    thrust[:2] = [-0.1, 0.6]  # negative and saturating thrust commands
    rpyt[:2, 3] = thrust[:2]
    cmd_a, att_a = fast.attitude(rot, s["ang_vel"], prev, rot_des, thrust, int_att)
    cmd_b, att_b = pkg.attitude(s["pos"], s["quat"], s["vel"], s["ang_vel"], prev, rpyt, int_att)
    np.testing.assert_allclose(cmd_a, cmd_b, rtol=1e-12)
    np.testing.assert_allclose(att_a, att_b, rtol=0, atol=1e-12)
    # zero thrust: the package zeroes the motors only when *every* PWM of the batch is 0, so compare one
    # drone at a time (the fast path decides per drone)
    thrust[2] = rpyt[2, 3] = 0.0
    cmd_a, _ = fast.attitude(rot, s["ang_vel"], prev, rot_des, thrust, int_att)
    one = slice(2, 3)
    cmd_b, _ = pkg.attitude(s["pos"][one], s["quat"][one], s["vel"][one], s["ang_vel"][one], prev[one], rpyt[one],
                            int_att[one])
    np.testing.assert_allclose(cmd_a[one], cmd_b, rtol=1e-12)


def test_quaternion_exponential_map() -> None:
    rng = np.random.default_rng(3)
    q = Rotation.random(20, random_state=4).as_quat()
    w = 5 * rng.normal(size=(20, 3))
    w[0] = 0.0
    w[1] = 1e-12
    got = quat_exp_step(q, w, 0.002)
    want = (Rotation.from_quat(q) * Rotation.from_rotvec(w * 0.002)).as_quat()  # body-rate increment, right
    want *= np.sign(np.sum(want * got, axis=1))[:, None]
    np.testing.assert_allclose(got, want, atol=1e-15)
    p = Rotation.random(5, random_state=5).as_quat()
    prod = quat_multiply(p, q[:5])
    want = (Rotation.from_quat(p) * Rotation.from_quat(q[:5])).as_quat()
    want *= np.sign(np.sum(want * prod, axis=1))[:, None]
    np.testing.assert_allclose(prod, want, atol=1e-15)


def test_fast_simulation_equals_package_simulation() -> None:
    ref = Sines(CENTERS3[:2], [0.8, 1.2], [0.2, 0.1])
    kw = dict(t_start=0.0, t_end=1.0, setpoints="full", variation=0.2, seed=3)
    # the package clips each motor alone: compare the arithmetic without the firmware's thrust capping
    fast = run_simulation(ref, thrust_capping=False, **kw)  # type: ignore[arg-type]
    pkg = run_simulation(ref, backend="package", **kw)  # type: ignore[arg-type]
    for name in ("positions", "velocities", "attitudes", "body_rates"):
        np.testing.assert_allclose(getattr(fast, name), getattr(pkg, name), rtol=0, atol=1e-10, err_msg=name)
    np.testing.assert_allclose(fast.rotor_speeds, pkg.rotor_speeds, rtol=1e-12)


def test_compiled_loop_equals_the_numpy_loop() -> None:
    ref = Sines(CENTERS3, [0.8, 1.2, 0.5], [0.3, 0.1, 0.2])
    for substeps in (1, 2):
        kw = dict(t_start=0.0, t_end=3.0, setpoints="full", variation=0.2, seed=5, substeps=substeps,
                  delay=np.array([0.0, 0.02, 0.05]))
        compiled = run_simulation(ref, **kw)  # type: ignore[arg-type]
        numpy_loop = run_simulation(ref, backend="fast", **kw)  # type: ignore[arg-type]
        assert compiled.metadata["backend"] == "compiled" and numpy_loop.metadata["backend"] == "fast"
        for name in ("positions", "velocities", "attitudes", "body_rates", "thrust"):
            np.testing.assert_allclose(getattr(compiled, name), getattr(numpy_loop, name), rtol=0, atol=1e-11,
                                       err_msg=f"{name}, {substeps} substeps")
        np.testing.assert_allclose(compiled.rotor_speeds, numpy_loop.rotor_speeds, rtol=1e-12)
    rk4 = run_simulation(ref, t_start=0.0, t_end=0.5, integrator="rk4")
    assert rk4.metadata["backend"] == "fast"  # the compiled loop is Euler's


# --------------------------------------------------------------------------------------------------
# errors and the scipy import trap
# --------------------------------------------------------------------------------------------------
class Returns:
    """A reference whose evaluate returns ``fn(T, derivative)``."""

    def __init__(self, fn: object) -> None:
        self.fn = fn

    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        return self.fn(np.asarray(t).shape[0], derivative)  # type: ignore[operator]


class Raises:
    def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        raise ValueError("outside the plan")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"drone": "cf9_nope"}, r"unknown drone 'cf9_nope'; available drones: cf2x_L250, .*cf21B_500"),
        ({"t_start": 1.0, "t_end": 1.0}, r"t_end \(1\) must be after t_start \(1\)"),
        ({"t_start": 2.0, "t_end": 1.0}, "must be after"),
        ({"t_end": 0.005}, "shorter than one command period"),
        ({"t_end": float("nan")}, "t_end must be finite"),
        ({"delay": -0.01}, r"delay must be >= 0"),
        ({"variation": 0.5}, r"variation must be in \[0, 0.5\)"),
        ({"variation": -0.1}, "variation must be in"),
        ({"setpoints": "velocity"}, "unknown setpoints mode 'velocity'; use one of position, full"),
        ({"seed": "abc"}, "seed must be"),
    ],
)
def test_bad_arguments(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"t_start": 0.0, "t_end": 1.0}
    args.update(kwargs)
    with pytest.raises(SimulationError, match=match):
        simulate(Const(CENTERS3), **args)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("ref", "setpoints", "match"),
    [
        (Returns(lambda n, k: np.zeros((n, 2))), "position",
         r"must return shape \(T, N, 3\) = \(101, N, 3\).*got \(101, 2\)"),
        (Returns(lambda n, k: np.zeros((n, 2, 4))), "position", r"got \(101, 2, 4\)"),
        (Returns(lambda n, k: np.zeros((5, 2, 3))), "position", r"got \(5, 2, 3\)"),
        (Returns(lambda n, k: np.zeros((n, 0, 3))), "position", r"got \(101, 0, 3\)"),
        (Returns(lambda n, k: "abc"), "position", "numeric"),
        (Returns(lambda n, k: np.zeros((n, 3 if k == 0 else 2, 3))), "full",
         r"derivative=1\) must return shape \(T, 3, 3\)"),
        (Raises(), "position", "reference.evaluate.*failed: ValueError: outside the plan"),
        (object(), "position", "must have an evaluate"),
    ],
)
def test_bad_reference(ref: object, setpoints: str, match: str) -> None:
    with pytest.raises(SimulationError, match=match):
        simulate(ref, t_start=0.0, t_end=1.0, setpoints=setpoints)  # type: ignore[arg-type]


def test_nonfinite_reference_rejected() -> None:
    class NaNs(Const):
        def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
            out = super().evaluate(t, derivative)
            out[3, 0, 0] = np.nan
            return out

    with pytest.raises(SimulationError, match="non-finite"):
        simulate(NaNs(CENTERS3), t_start=0.0, t_end=1.0)


@pytest.mark.parametrize("flag", [None, "0"])
def test_works_when_scipy_was_imported_first(flag: str | None) -> None:
    """drone_models refuses to import after scipy unless SCIPY_ARRAY_API=1; sim handles it."""
    code = textwrap.dedent(
        """
        import os, sys
        import scipy.optimize, scipy.spatial  # the rest of swarmchoreo may import scipy first
        import numpy as np
        import swarmchoreo as sc
        from swarmchoreo.sim import run_simulation

        class Hold:
            def evaluate(self, t, derivative=0):
                out = np.zeros((len(t), 1, 3)); out[:, 0, 2] = 1.0 if derivative == 0 else 0.0
                return out

        fast = sc.simulate(Hold(), t_start=0.0, t_end=0.2)
        pkg = run_simulation(Hold(), t_start=0.0, t_end=0.2, backend="package")
        assert np.abs(fast.positions - pkg.positions).max() < 1e-12
        print("ok", os.environ.get("SCIPY_ARRAY_API"))
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "SCIPY_ARRAY_API"}
    if flag is not None:
        env["SCIPY_ARRAY_API"] = flag
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "ok"
