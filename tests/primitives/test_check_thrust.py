"""``check`` judges a primitive by the limits ``plan`` holds it to: the show's ``max_thrust``, else the
vehicle's thrust of the command envelope; a primitive that needs more is refused with the amplitude or the
frequency that would fit (:func:`~swarmchoreo.primitives.checks.fit_primitive`), and that suggestion passes."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.limits import GRAVITY
from swarmchoreo.core.proof import ViolationKind
from swarmchoreo.primitives.checks import check_primitive, check_primitives, fit_primitive
from swarmchoreo.show import load_show, loads_show

SHOW = """version: 1
name: waves
drones: 25
space: {min: [-5, -5, 0.0], max: [5, 5, 3.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35LIMITS}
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
        - {mu: [1, 1], sin: [0, 0, AMP], frequency: {hz: FREQ}}
"""


def _show_text(amplitude: float = 0.53, frequency: float = 0.45, limits: str = "") -> str:
    return SHOW.replace("AMP", f"{amplitude:g}").replace("FREQ", f"{frequency:g}").replace("LIMITS", limits)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "show.yaml"
    path.write_text(text)
    return path


def test_check_and_plan_hold_a_show_to_the_same_thrust() -> None:
    show = loads_show(_show_text())
    assert show.limits.max_thrust is None
    checks = check_primitives(show.primitives(), limits=show.limits, collision=show.collision)
    wave3 = checks[2]
    assert [c.safe for c in checks] == [True, True, False]
    (v,) = wave3.violations
    # the ceiling is the command envelope's thrust, what the command of a planned show is proven against
    assert v.kind is ViolationKind.THRUST and v.limit == pytest.approx(show.limits.command_envelope().max_thrust)
    assert wave3.peak_thrust / (0.034 * GRAVITY) == pytest.approx(1.43, abs=0.005)
    # held to the show's own limits alone (no max_thrust) the proof bounds no thrust
    assert check_primitive(show.primitives()[2], limits=show.limits, collision=show.collision).safe


def test_the_fit_of_a_wave_needing_143_g_passes_the_certified_check() -> None:
    show = loads_show(_show_text())
    mp = show.primitives()[2]
    fit = fit_primitive(mp, limits=show.limits, collision=show.collision)
    assert fit is not None and not fit.ceiling_named and fit.violations == (ViolationKind.THRUST,)
    assert fit.message == (f"{mp.name} needs 1.43 g; the weakest drone has 1.25 g: amplitude <= 0.30 m at 0.45 Hz, "
                           "or frequency <= 0.34 Hz")
    # from the coefficients: a vertical wave needs g + A w^2, so A <= 0.25 g / w^2 and f <= f sqrt(0.25 / 0.43)
    w = 2 * math.pi * 0.45
    assert fit.fitted_amplitudes == pytest.approx((0.30,)) and 0.30 <= 0.25 * GRAVITY / w**2 < 0.31
    assert fit.fitted_frequencies_hz == pytest.approx((0.34,)) and 0.34 <= 0.45 * math.sqrt(0.25 / 0.4316) < 0.35
    lim = show.limits.with_thrust_ceiling()
    assert fit.amplitude_scale is not None and fit.frequency_scale is not None
    smaller = mp.replace(sin_amplitudes=mp.sin_amplitudes * fit.amplitude_scale,
                         cos_amplitudes=mp.cos_amplitudes * fit.amplitude_scale)
    slower = mp.replace(frequencies=mp.frequencies * fit.frequency_scale)
    for scaled in (smaller, slower):
        c = check_primitive(scaled, limits=lim, collision=show.collision)
        assert c.safe and c.peak_thrust <= lim.thrust_ceiling
    assert fit_primitive(smaller, limits=show.limits, collision=show.collision) is None


def test_check_refuses_the_wave_with_the_suggestion_and_the_suggestion_passes(
    tmp_path: Path, cli: Callable[..., tuple[int, str]]
) -> None:
    code, out = cli("check", str(_write(tmp_path, _show_text())))
    assert code == 3
    assert ("wave-3 needs 1.43 g; the weakest drone has 1.25 g: amplitude <= 0.30 m at 0.45 Hz, "
            "or frequency <= 0.34 Hz") in out
    found = re.search(r"amplitude <= ([0-9.]+) m at ([0-9.]+) Hz, or frequency <= ([0-9.]+) Hz", out)
    assert found is not None
    amplitude, frequency, slower = (float(x) for x in found.groups())
    # the show as suggested: check passes
    code, out = cli("check", str(_write(tmp_path, _show_text(amplitude, frequency))))
    assert code == 0, out
    code, out = cli("check", str(_write(tmp_path, _show_text(0.53, slower))))
    assert code == 0, out


def test_check_json_has_the_thrust_and_the_fit(tmp_path: Path, cli: Callable[..., tuple[int, str]]) -> None:
    from typer.testing import CliRunner

    from swarmchoreo.cli import app

    result = CliRunner().invoke(app, ["check", "--json", str(_write(tmp_path, _show_text()))])
    assert result.exit_code == 3
    doc = json.loads(result.stdout)
    assert doc["thrust_ceiling"] == pytest.approx(0.034 * GRAVITY * 1.25) and doc["thrust_ceiling_source"] == "vehicle"
    rows = doc["primitives"]
    assert [r["fit"] is None for r in rows] == [True, True, False]
    fit = rows[2]["fit"]
    assert rows[2]["peak_thrust"] == pytest.approx(fit["needed_thrust"]) and rows[2]["peak_thrust"] > 0.47
    assert fit["amplitudes"] == pytest.approx([0.30]) and fit["frequencies_hz"] == pytest.approx([0.34])
    assert "needs 1.43 g" in fit["message"] and "needs 1.43 g" in result.stderr


def test_a_named_max_thrust_is_the_ceiling(tmp_path: Path, cli: Callable[..., tuple[int, str]]) -> None:
    text = _show_text(0.3, 0.45, ", max_thrust: 0.40")  # 1.24 g: within the vehicle, beyond the show's 1.20 g
    show = loads_show(text)
    assert show.limits.with_thrust_ceiling() is show.limits
    code, out = cli("check", str(_write(tmp_path, text)))
    assert code == 3
    assert "needs 1.24 g; the show's max_thrust is 1.20 g (0.4 N): amplitude <= 0.2" in out
    mp = show.primitives()[2]
    fit = fit_primitive(mp, limits=show.limits, collision=show.collision)
    assert fit is not None and fit.ceiling_named and fit.amplitude_scale is not None
    smaller = mp.replace(sin_amplitudes=mp.sin_amplitudes * fit.amplitude_scale,
                         cos_amplitudes=mp.cos_amplitudes * fit.amplitude_scale)
    assert check_primitive(smaller, limits=show.limits, collision=show.collision).peak_thrust <= 0.40


def _spin() -> sc.MotionPrimitive:
    ring = sc.layouts.ring(n=12, radius=1.5, center=(0.0, 0.0, 0.0))
    return sc.rigid_rotation(ring, origin=(0.0, 0.0, 1.5), angular_rate=2 * np.pi * 0.42, start=0.0, end=10.0,
                             name="spin")


def _two_modes() -> sc.MotionPrimitive:
    grid = sc.layouts.grid(rows=5, cols=5, size=(4.0, 4.0), center=(0.0, 0.0, 1.4))
    modes = [sc.WaveMode((1, 1), (0.0, 0.0, 0.3)), sc.WaveMode((2, 1), (0.0, 0.0, 0.12))]
    return sc.surface_wave(grid, size=(4.0, 4.0), origin=(-2.0, -2.0), modes=modes,
                           frequencies=[2 * np.pi * 0.5, 2 * np.pi * 1.0], start=0.0, end=10.0, name="two-mode")


@pytest.mark.parametrize("make", [_spin, _two_modes], ids=["rotation", "two-modes"])
def test_every_fit_passes_the_check(make: Callable[[], sc.MotionPrimitive]) -> None:
    """A rotation (its amplitude is the radius; tilt and thrust both exceeded) and a two-mode wave (one scale
    for all modes, frequency ratios kept): scaled as suggested, they pass."""
    mp = make()
    limits = sc.Limits((-3, -3, 0), (3, 3, 3), 4.0, 15.0, max_tilt_deg=35)
    ell = sc.Ellipsoid((0.14, 0.14, 0.35))
    lim = limits.with_thrust_ceiling()
    assert not check_primitive(mp, limits=lim, collision=ell).safe
    fit = fit_primitive(mp, limits=limits, collision=ell)
    assert fit is not None and fit.amplitude_scale is not None and fit.frequency_scale is not None
    assert 0 < fit.amplitude_scale < 1 and 0 < fit.frequency_scale < 1
    smaller = mp.replace(sin_amplitudes=mp.sin_amplitudes * fit.amplitude_scale,
                         cos_amplitudes=mp.cos_amplitudes * fit.amplitude_scale)
    slower = mp.replace(frequencies=mp.frequencies * fit.frequency_scale)
    assert check_primitive(smaller, limits=lim, collision=ell).safe
    assert check_primitive(slower, limits=lim, collision=ell).safe
    if mp.name == "spin":
        assert fit.amplitudes == pytest.approx((1.5,))  # the ring's radius
        assert "amplitude <= 0.98 m at 0.42 Hz" in fit.message
    else:
        assert "amplitudes x" in fit.message and "frequencies <= " in fit.message


def test_a_primitive_within_the_ceiling_needs_no_fit() -> None:
    show = loads_show(_show_text(0.3, 0.45))
    assert all(fit_primitive(mp, limits=show.limits, collision=show.collision) is None for mp in show.primitives())


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[2] / "examples").glob("*.yaml")), ids=lambda p: p.name)
def test_the_examples_fit_the_vehicle(path: Path) -> None:
    show = load_show(path)
    assert all(c.safe for c in check_primitives(show.primitives(), limits=show.limits, collision=show.collision))
