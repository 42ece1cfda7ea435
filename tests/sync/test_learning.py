"""Per-drone responses: the response set, identification of every drone from any flight log, and the
learning update, on drones whose closed loop is a known analytic system."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.fft import irfft, rfft, rfftfreq

from swarmchoreo.core.errors import CompensationError, LogFormatError
from swarmchoreo.sync import (
    FrequencyResponse,
    ResponseSet,
    compensate_reference,
    identify_drones,
    learn,
    read_flight_log,
    write_flight_log,
)
from swarmchoreo.sync.learn import WELL_MEASURED

DT = 0.01
DURATION = 80.0
GRID = np.round(np.arange(0.1, 2.01, 0.1), 10)
# per drone: natural frequency (Hz), damping and delay (s) of its closed loop on every axis
DRONES = {"cf01": (1.10, 0.60, 0.020), "cf02": (0.95, 0.55, 0.035), "cf03": (1.25, 0.70, 0.015)}
NOMINAL = (1.10, 0.60, 0.020)


def analytic(f_hz, params):
    """H(j 2 pi f) = w0^2 / (s^2 + 2 zeta w0 s + w0^2) e^{-s tau}."""
    fn, zeta, tau = params
    w0 = 2 * math.pi * fn
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    return w0**2 / (s**2 + 2 * zeta * w0 * s + w0**2) * np.exp(-s * tau)


def table(params, grid=GRID) -> FrequencyResponse:
    h = analytic(grid, params)
    phase = np.unwrap(np.angle(h))
    return FrequencyResponse(grid, np.tile(np.abs(h), (3, 1)), np.tile(phase, (3, 1)), source="analytic")


def envelope(t):
    u = np.clip((t - 2.0) / 6.0, 0, 1)
    v = np.clip((DURATION - 2.0 - t) / 6.0, 0, 1)
    return u * u * (3 - 2 * u) * v * v * (3 - 2 * v)


class Show:
    """Desired motion of the three drones: primitives (sines) and a chirp-like transition content."""

    def evaluate(self, t, derivative=0):
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        e = envelope(tt)
        out = np.zeros((tt.size, len(DRONES), 3))
        for n in range(len(DRONES)):
            out[:, n, 0] = n + e * (0.25 * np.sin(2 * math.pi * 0.4 * tt + n) + 0.08 * np.sin(2 * math.pi * 0.9 * tt))
            out[:, n, 1] = e * 0.15 * np.sin(2 * math.pi * (0.3 + 0.004 * tt) * tt)
            out[:, n, 2] = 1.0 + e * 0.12 * np.sin(2 * math.pi * 0.6 * tt + 0.5 * n)
        return out


T = np.arange(0.0, DURATION + 1e-9, DT)


def fly(command, noise=0.001, seed=0):
    """Each drone's measured positions: its analytic closed loop applied to the command (FFT), plus
    motion-capture noise."""
    u = np.asarray(command)
    freqs = rfftfreq(u.shape[0], DT)
    y = np.empty_like(u)
    for n, params in enumerate(DRONES.values()):
        h = analytic(freqs, params)
        for i in range(3):
            base = u[0, n, i]
            y[:, n, i] = irfft(rfft(u[:, n, i] - base) * h, u.shape[0]) + base
    return y + np.random.default_rng(seed).normal(0.0, noise, y.shape)


def rehearsal(responses, tmp_path, gain, name="log.csv"):
    """Fly the show compensated with ``responses``, log it, learn: (measured, step)."""
    desired = Show().evaluate(T)
    command = compensate_reference(Show(), responses, t_start=0.0, t_end=DURATION, pad_mode="hold").evaluate(T)
    measured = fly(command)
    path = write_flight_log(tmp_path / name, T, list(DRONES), command, measured)
    log = read_flight_log(path)
    plant = identify_drones(log, grid_hz=GRID)
    tracking = identify_drones(log, grid_hz=GRID, against={d: desired[:, n] for n, d in enumerate(DRONES)})
    return measured, plant, learn(responses, plant, tracking, gain=gain)


def test_identification_recovers_each_drones_response_from_a_show_log(tmp_path) -> None:
    fleet = ResponseSet(fleet=table(NOMINAL))
    _, plant, _ = rehearsal(fleet, tmp_path, gain=1.0)
    checked = 0
    for est in plant:
        for axis in range(3):
            a = est.axes[axis]
            good = a.weight >= WELL_MEASURED
            ratio = a.response[good] / analytic(a.frequencies_hz[good], DRONES[est.drone])
            # within three of its stated relative standard errors (1 mm noise) where it counts ...
            assert np.all(np.abs(ratio - 1) <= 3 * a.rel_error[good]), (est.drone, axis, ratio, a.rel_error[good])
            # ... and within 0.5 % and 0.3 deg at the show's modes (amplitudes of 5 cm and more)
            strong = a.amplitude[good] >= 0.05
            assert np.all(np.abs(np.abs(ratio[strong]) - 1) < 0.005), (est.drone, axis)
            assert np.all(np.abs(np.degrees(np.angle(ratio[strong]))) < 0.3), (est.drone, axis)
            checked += int(good.sum())
        # the show's own modes are among the well-measured bands
        x = est.axes[0]
        assert np.any(np.abs(x.frequencies_hz[x.weight >= WELL_MEASURED] - 0.4) < 0.01)
    assert checked >= 3 * 3 * 3


def test_two_rehearsals_reduce_each_drones_error_as_the_update_law_predicts(tmp_path) -> None:
    responses = ResponseSet(fleet=table(NOMINAL))
    desired = Show().evaluate(T)
    errors = []
    steps = []
    for k in range(3):
        measured, _, step = rehearsal(responses, tmp_path, gain=0.5, name=f"log{k}.csv")
        errors.append(measured - desired)
        steps.append(step)
        responses = step.responses
    # gain 0.5: the law predicts every band's error halves per rehearsal (E_{k+1} = E_k (1 - gamma w))
    checked = 0
    for before, after in itertools.pairwise(steps):
        for d_before, d_after in zip(before.drones, after.drones, strict=True):
            for b in d_before.bands:
                if b.weight < 0.99 or abs(b.before) < 0.02 or not 0.2 <= b.frequency_hz <= 1.2:
                    continue
                nxt = min((a for a in d_after.bands if a.axis == b.axis),
                          key=lambda a, f=b.frequency_hz: abs(a.frequency_hz - f))
                assert abs(nxt.frequency_hz - b.frequency_hz) < 0.02
                # the next rehearsal measures what the law predicted: about half the error
                assert abs(nxt.before) == pytest.approx(0.5 * abs(b.before), rel=0.25, abs=0.003), (d_before.drone, b)
                checked += 1
    assert checked >= 10
    # and the drones' tracking error in the flown motion shrinks rehearsal after rehearsal
    rms = [float(np.sqrt(np.mean(e[1000:-1000] ** 2))) for e in errors]
    assert rms[1] < 0.7 * rms[0] and rms[2] < 0.7 * rms[1], rms


def test_a_perfectly_tracked_log_changes_nothing(tmp_path) -> None:
    responses = ResponseSet(fleet=table(NOMINAL))
    desired = Show().evaluate(T)
    command = compensate_reference(Show(), responses, t_start=0.0, t_end=DURATION, pad_mode="hold")
    log = read_flight_log(write_flight_log(tmp_path / "perfect.csv", T, list(DRONES), command.evaluate(T), desired))
    plant = identify_drones(log, grid_hz=GRID)
    tracking = identify_drones(log, grid_hz=GRID, against={d: desired[:, n] for n, d in enumerate(DRONES)})
    step = learn(responses, plant, tracking)
    fine = np.linspace(0.1, 2.0, 400)
    for d in DRONES:
        new, old = step.responses.for_drone(d), responses.fleet
        for axis in range(3):
            g_new, p_new = new.gain_phase(fine, axis=axis)
            g_old, p_old = old.gain_phase(fine, axis=axis)
            np.testing.assert_allclose(g_new, g_old, rtol=1e-3)  # the log is written to 1 um
            np.testing.assert_allclose(p_new, p_old, atol=1e-3)
    again = compensate_reference(Show(), step.responses, t_start=0.0, t_end=DURATION, pad_mode="hold")
    assert np.max(np.abs(again.evaluate(T) - command.evaluate(T))) < 1e-5  # the log's micrometre rounding


def test_compensation_inverts_each_drones_own_response() -> None:
    fleet = table(NOMINAL)
    own = table(DRONES["cf02"])
    both = ResponseSet(fleet=fleet, drones={"cf02": own})
    per_drone = compensate_reference(Show(), both, t_start=0.0, t_end=DURATION, pad_mode="hold").evaluate(T)
    fleet_only = compensate_reference(Show(), fleet, t_start=0.0, t_end=DURATION, pad_mode="hold").evaluate(T)
    own_only = compensate_reference(Show(), own, t_start=0.0, t_end=DURATION, pad_mode="hold").evaluate(T)
    np.testing.assert_allclose(per_drone[:, [0, 2]], fleet_only[:, [0, 2]], atol=1e-12)
    np.testing.assert_allclose(per_drone[:, 1], own_only[:, 1], atol=1e-12)
    assert np.max(np.abs(per_drone[:, 1] - fleet_only[:, 1])) > 0.005


def test_response_set_files(tmp_path) -> None:
    fleet = table(NOMINAL)
    both = ResponseSet(fleet=fleet, drones={"cf03": table(DRONES["cf03"], GRID[:12])})
    path = both.to_csv(tmp_path / "set.csv")
    text = path.read_text()
    assert "drone,axis,frequency_hz,gain,phase_rad" in text and "\ncf03,x," in text and "\nfleet,z," in text
    again = ResponseSet.from_csv(path)
    assert again == both and again.for_drone("cf01") == fleet and again.for_drone("cf03") != fleet
    # a single-response file is a valid set: the fleet's response
    single = ResponseSet.from_csv(fleet.to_csv(tmp_path / "one.csv"))
    assert single.fleet == fleet and not single.drones
    with pytest.raises(LogFormatError, match=r"set\.csv:\d+: a row for drone 'cf03'.*ResponseSet"):
        FrequencyResponse.from_csv(path)
    no_fleet = tmp_path / "nofleet.csv"
    no_fleet.write_text("drone,axis,frequency_hz,gain,phase_rad\ncf01,x,0.5,1.1,-0.3\n")
    with pytest.raises(LogFormatError, match="no fleet rows"):
        ResponseSet.from_csv(no_fleet)
    with pytest.raises(CompensationError, match="cf09"):
        ResponseSet(fleet=fleet, drones={"cf09": fleet}).in_drone_order(3)


def test_a_frozen_axis_and_a_missing_drone_are_refused(tmp_path) -> None:
    desired = Show().evaluate(T)
    measured = desired.copy()
    measured[:, 1, 2] = 0.0  # cf02's z was never measured (or it never took off)
    log = read_flight_log(write_flight_log(tmp_path / "frozen.csv", T, list(DRONES), desired, measured))
    with pytest.raises(LogFormatError, match=r"frozen\.csv:\d+-\d+: the measured z of drone cf02 stays within"):
        identify_drones(log, grid_hz=GRID)
    with pytest.raises(LogFormatError, match=r"frozen\.csv: the log has no record of drone cf07"):
        identify_drones(log, grid_hz=GRID, drones=["cf01", "cf07"])
