"""MotionPrimitive, surface waves and rigid rotations (paper eq. 1-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.primitives.rotation import rotation_matrix


def random_primitive(rng: np.random.Generator, n: int = 6, m: int = 3) -> sc.MotionPrimitive:
    return sc.MotionPrimitive(
        rng.normal(size=(n, 3)),
        center=rng.normal(size=(n, 3)),
        sin_amplitudes=rng.normal(size=(m, n, 3)),
        cos_amplitudes=rng.normal(size=(m, n, 3)),
        frequencies=rng.uniform(0.5, 3.0, size=m),
        start=0.0,
        end=10.0,
    )


def looped(mp: sc.MotionPrimitive, t: np.ndarray, k: int) -> np.ndarray:
    """Independent per-drone, per-mode evaluation written from eq. 2 with explicit derivatives."""
    out = np.zeros((t.size, mp.n_drones, 3))
    for n in range(mp.n_drones):
        for ti, tv in enumerate(t):
            x = mp.center[n].copy() if k == 0 else np.zeros(3)
            for m, w in enumerate(mp.frequencies):
                # d^k/dt^k sin(wt) = w^k sin(wt + k pi/2), cos likewise.
                x += mp.sin_amplitudes[m, n] * w**k * math.sin(w * tv + k * math.pi / 2)
                x += mp.cos_amplitudes[m, n] * w**k * math.cos(w * tv + k * math.pi / 2)
            out[ti, n] = x
    return out


@pytest.mark.parametrize("k", range(6))
def test_evaluate_matches_independent_loop(k: int) -> None:
    mp = random_primitive(np.random.default_rng(k))
    t = np.linspace(-1.0, 11.0, 17)
    np.testing.assert_allclose(mp.evaluate(t, k), looped(mp, t, k), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("k", range(5))
def test_derivatives_match_central_differences(k: int) -> None:
    mp = random_primitive(np.random.default_rng(10 + k))
    t = np.linspace(0.3, 9.7, 11)
    h = 1e-4
    fd = (mp.evaluate(t + h, k) - mp.evaluate(t - h, k)) / (2 * h)
    scale = np.max(np.abs(mp.evaluate(t, k + 1)))
    np.testing.assert_allclose(mp.evaluate(t, k + 1), fd, atol=1e-6 * scale)


def test_batched_equals_looped_and_sample() -> None:
    mp = random_primitive(np.random.default_rng(3), n=9)
    t = np.linspace(0, 10, 23)
    full = mp.evaluate(t, 2)
    for ti, tv in enumerate(t):
        np.testing.assert_allclose(mp.evaluate(tv, 2), full[ti], rtol=0, atol=1e-12)
    drones = np.arange(t.size) % mp.n_drones
    np.testing.assert_allclose(mp.sample(t, drones, 2), full[np.arange(t.size), drones], atol=1e-12)


def test_primitive_is_immutable() -> None:
    mp = random_primitive(np.random.default_rng(0))
    with pytest.raises(AttributeError):
        mp.start = 3.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        mp.center[0, 0] = 1.0
    later = mp.replace(start=1.0, end=4.0)
    assert (later.start, later.end) == (1.0, 4.0) and mp.start == 0.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"center": np.zeros((5, 3))}, "center"),
        ({"sin_amplitudes": np.zeros((2, 6, 3))}, "sin_amplitudes"),
        ({"frequencies": [1.0, np.nan, 2.0]}, "non-finite"),
        ({"start": 5.0, "end": 5.0}, "before end"),
        ({"start": 0.0, "end": np.inf}, "finite"),
        ({"center": np.full((6, 3), np.nan)}, "non-finite"),
    ],
)
def test_invalid_primitives_are_rejected(kwargs: dict, message: str) -> None:
    rng = np.random.default_rng(0)
    args = dict(
        center=rng.normal(size=(6, 3)),
        sin_amplitudes=np.zeros((3, 6, 3)),
        cos_amplitudes=np.zeros((3, 6, 3)),
        frequencies=[1.0, 2.0, 3.0],
        start=0.0,
        end=1.0,
    )
    args.update(kwargs)
    with pytest.raises(sc.PrimitiveError, match=message):
        sc.MotionPrimitive(rng.normal(size=(6, 3)), **args)


def test_derivative_order_must_be_natural() -> None:
    mp = random_primitive(np.random.default_rng(0))
    for bad in (-1, 1.5, True):
        with pytest.raises(sc.PrimitiveError):
            mp.evaluate(0.0, bad)  # type: ignore[arg-type]


def test_surface_wave_satisfies_wave_equation() -> None:
    """c^2 laplacian(u) = u_tt for the mode functions, on a fine grid (finite-difference Laplacian)."""
    a, b, c = 4.0, 3.0, 1.3
    modes = [sc.WaveMode((2, 1), (0.1, 0.0, 0.3), (0.0, 0.2, 0.0)), sc.WaveMode((1, 3), (0.0, 0.1, 0.2))]
    n = 81
    xs, ys = np.linspace(0, a, n), np.linspace(0, b, n)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.c_[X.ravel() - 2.0, Y.ravel() + 1.0, np.full(X.size, 1.0)]
    mp = sc.surface_wave(pts, size=(a, b), origin=(-2.0, 1.0), modes=modes, speed=c, start=0.0, end=5.0)
    t = np.array([0.37, 1.9])
    u = (mp.evaluate(t) - mp.center).reshape(t.size, n, n, 3)
    utt = mp.evaluate(t, 2).reshape(t.size, n, n, 3)
    hx, hy = xs[1] - xs[0], ys[1] - ys[0]
    lap = (u[:, 2:, 1:-1] - 2 * u[:, 1:-1, 1:-1] + u[:, :-2, 1:-1]) / hx**2 + (
        u[:, 1:-1, 2:] - 2 * u[:, 1:-1, 1:-1] + u[:, 1:-1, :-2]
    ) / hy**2
    np.testing.assert_allclose(c**2 * lap, utt[:, 1:-1, 1:-1], atol=2e-3 * np.max(np.abs(utt)))
    # Edges of the bounded surface do not move.
    edge = (np.isclose(X.ravel(), 0) | np.isclose(X.ravel(), a)).nonzero()[0]
    np.testing.assert_allclose(mp.evaluate(t)[:, edge], mp.center[edge][None].repeat(2, 0), atol=1e-12)


def test_surface_wave_dispersion_and_explicit_frequencies() -> None:
    pts = np.array([[0.5, 0.5, 1.0], [1.0, 0.25, 1.0]])
    mode = sc.WaveMode((3, 2), (0, 0, 0.1))
    mp = sc.surface_wave(pts, size=(2.0, 1.0), modes=[mode], speed=0.5, start=0, end=1)
    assert mp.frequencies[0] == pytest.approx(0.5 * math.pi * math.sqrt(9 / 4 + 4 / 1))
    mp2 = sc.surface_wave(pts, size=(2.0, 1.0), modes=[mode], frequencies=[2.0], start=0, end=1)
    assert mp2.frequencies.tolist() == [2.0]
    # A_m(r) = a sin(mu1 pi s1 / a) sin(mu2 pi s2 / b)
    expect = 0.1 * math.sin(3 * math.pi * 1.0 / 2.0) * math.sin(2 * math.pi * 0.25 / 1.0)
    assert mp.sin_amplitudes[0, 1, 2] == pytest.approx(expect)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"points": [[5.0, 0.5, 1.0]]}, "outside the surface"),
        ({"modes": []}, "at least one mode"),
        ({"speed": None}, "exactly one"),
        ({"speed": None, "frequencies": [1.0, 2.0]}, "one value per mode"),
        ({"size": (0.0, 1.0)}, "positive"),
    ],
)
def test_surface_wave_errors(kwargs: dict, message: str) -> None:
    args = dict(
        points=[[0.5, 0.5, 1.0]],
        size=(1.0, 1.0),
        modes=[sc.WaveMode((1, 1), (0, 0, 0.1))],
        speed=1.0,
        start=0.0,
        end=1.0,
    )
    args.update(kwargs)
    with pytest.raises(sc.PrimitiveError, match=message):
        sc.surface_wave(**args)  # type: ignore[arg-type]


def test_wave_mode_indices_must_be_positive() -> None:
    with pytest.raises(sc.PrimitiveError, match=">= 1"):
        sc.WaveMode((0, 1))


def test_rigid_rotation_equals_explicit_rotation_and_keeps_distances() -> None:
    rng = np.random.default_rng(7)
    body = rng.normal(size=(8, 3))
    orient = rotation_matrix([1.0, 0.5, 0.2], 0.6)
    origin = np.array([0.3, -0.2, 1.5])
    w = 1.7
    mp = sc.rigid_rotation(body, origin=origin, angular_rate=w, orientation=orient, start=0.0, end=6.0)
    t = np.linspace(0, 6, 13)
    pos = mp.evaluate(t)
    for ti, tv in enumerate(t):
        rz = np.array([[math.cos(w * tv), -math.sin(w * tv), 0], [math.sin(w * tv), math.cos(w * tv), 0], [0, 0, 1]])
        np.testing.assert_allclose(pos[ti], origin + (orient @ rz @ body.T).T, atol=1e-12)
    d0 = np.linalg.norm(pos[0][:, None] - pos[0][None], axis=-1)
    for p in pos[1:]:
        np.testing.assert_allclose(np.linalg.norm(p[:, None] - p[None], axis=-1), d0, atol=1e-12)


def test_rigid_rotation_rejects_improper_orientation() -> None:
    with pytest.raises(sc.PrimitiveError, match="rotation matrix"):
        sc.rigid_rotation(np.zeros((2, 3)), origin=(0, 0, 1), angular_rate=1.0, orientation=-np.eye(3), start=0, end=1)
