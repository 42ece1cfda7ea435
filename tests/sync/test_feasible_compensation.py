"""A compensated primitive keeps the largest part of the correction that the envelope allows, and a
frequency below the measured range is compensated through the table towards H(0) = 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.proof import check_trajectory
from swarmchoreo.sync import compensate, default_response
from swarmchoreo.sync.compensate import blend_primitive, compensation_factors, feasible_compensation


def _wave(amplitude: float, hz: float) -> sc.MotionPrimitive:
    grid = sc.layouts.grid(3, 3, size=(2.0, 2.0), center=(0.0, 0.0, 1.2))
    return sc.surface_wave(grid, size=(3.0, 3.0), origin=(-1.5, -1.5),
                           modes=[sc.WaveMode(mu=(1, 1), sin_amplitude=(0.0, 0.0, amplitude))],
                           frequencies=[2 * math.pi * hz], start=0.0, end=10.0)


def test_a_primitive_keeps_the_largest_part_of_the_correction_that_fits() -> None:
    resp = default_response(setpoints="position")  # gain 0.67 at 0.75 Hz: the correction amplifies
    wave = _wave(0.25, 0.75)
    full = compensate(wave, resp)
    need = check_trajectory(full, limits=sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=10,
                                                    max_acceleration=50), collision=None).peak_thrust
    own = check_trajectory(wave, limits=sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=10,
                                                   max_acceleration=50), collision=None).peak_thrust
    assert need > own  # the correction amplifies this wave
    between = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=10, max_acceleration=50,
                        max_thrust=(own + need) / 2)
    command, kept, bound = feasible_compensation(wave, resp, limits=between)
    assert 0.0 < kept < 1.0 and bound == ("thrust",)
    assert check_trajectory(command, limits=between, collision=None).safe
    assert np.array_equal(command.sin_amplitudes, blend_primitive(wave, full, kept).sin_amplitudes)
    # the next larger fraction would not fit: the largest that does was kept
    larger = blend_primitive(wave, full, min(1.0, kept + 0.25))
    assert not check_trajectory(larger, limits=between, collision=None).safe
    ample = sc.Limits(box_min=(-3, -3, 0), box_max=(3, 3, 3), max_velocity=10, max_acceleration=50)
    again, kept_all, why = feasible_compensation(wave, resp, limits=ample)
    assert kept_all == 1.0 and why == () and np.array_equal(again.sin_amplitudes, full.sin_amplitudes)


def test_a_frequency_below_the_measured_range_is_compensated_towards_unit_dc_gain() -> None:
    resp = default_response()  # measured from 0.2 Hz
    f0 = resp.frequency_range(axis=2)[0]
    fm, gm, pm = resp.measured(axis=2)
    assert fm[0] == pytest.approx(f0) == pytest.approx(0.2)
    kappa, phi = compensation_factors(_wave(0.1, 0.1), resp)
    # linear in gain and phase between H(0) = 1 and the lowest measurement, halfway at 0.1 Hz
    gain = 1.0 + (gm[0] - 1.0) * 0.5
    assert kappa[0, 2] == pytest.approx(1.0 / gain, rel=1e-9)
    assert phi[0, 2] == pytest.approx(-pm[0] * 0.5, abs=1e-9)
