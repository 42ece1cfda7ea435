"""Tests of swarmchoreo.primitives.layouts: counts, bounds, analytic spacings, coverage and argument checks."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist, squareform

import swarmchoreo
from swarmchoreo.core.errors import PrimitiveError
from swarmchoreo.primitives import layouts
from swarmchoreo.primitives.layouts import disc, grid, helix_on_cone, helix_on_cylinder, radial, ring, sphere

REL = 1e-12


def min_spacing(points: np.ndarray) -> float:
    return float(pdist(points).min())


def nearest_neighbour(points: np.ndarray) -> np.ndarray:
    d = squareform(pdist(points))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def horizontal_radius(points: np.ndarray, center: tuple[float, float, float]) -> np.ndarray:
    return np.hypot(points[:, 0] - center[0], points[:, 1] - center[1])


# -- generic contract ----------------------------------------------------------------------------------
BUILDERS = {
    "grid": lambda n: grid(n, 3, size=(2.0, 1.0)),
    "radial": lambda n: radial(n, 5, radius=1.0),
    "ring": lambda n: ring(n, radius=1.0),
    "disc": lambda n: disc(n, radius=1.0),
    "helix_on_cone": lambda n: helix_on_cone(n, base_radius=1.0, height=1.0, turns=2.0),
    "helix_on_cylinder": lambda n: helix_on_cylinder(n, radius=1.0, height=1.0, turns=2.0),
    "sphere": lambda n: sphere(n, radius=1.0),
}
EXPECTED_COUNT = {
    "grid": lambda n: 3 * n,
    "radial": lambda n: 5 * n + 1,
    "ring": lambda n: n,
    "disc": lambda n: n,
    "helix_on_cone": lambda n: n,
    "helix_on_cylinder": lambda n: n,
    "sphere": lambda n: n,
}


@pytest.mark.parametrize("name", sorted(BUILDERS))
@pytest.mark.parametrize("n", [1, 2, 7, 25, 100])
def test_exact_count_shape_and_dtype(name: str, n: int) -> None:
    pts = BUILDERS[name](n)
    assert pts.shape == (EXPECTED_COUNT[name](n), 3)
    assert pts.dtype == np.float64
    assert np.all(np.isfinite(pts))


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_deterministic_new_writable_arrays(name: str) -> None:
    a = BUILDERS[name](9)
    b = BUILDERS[name](9)
    assert a is not b
    assert a.tobytes() == b.tobytes()
    a[0, 0] += 1.0  # a fresh array the caller may modify
    assert not np.array_equal(a, BUILDERS[name](9))


@pytest.mark.parametrize("name", sorted(BUILDERS))
@pytest.mark.parametrize("n", [2, 16, 64])
def test_points_are_distinct(name: str, n: int) -> None:
    assert min_spacing(BUILDERS[name](n)) > 1e-6


def test_module_interface() -> None:
    assert sorted(layouts.__all__) == sorted(BUILDERS)
    assert swarmchoreo.primitives.layouts is layouts
    for name in layouts.__all__:
        assert name in (layouts.__doc__ or "")


def test_docstring_examples_run() -> None:
    result = doctest.testmod(layouts, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 14
    assert result.failed == 0


# -- grid ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("rows", "cols"), [(7, 7), (5, 5), (2, 9), (6, 3)])
def test_grid_spans_exactly_size_and_spacing(rows: int, cols: int) -> None:
    width, depth = 4.0, 2.5
    cx, cy, cz = 0.3, -1.0, 1.2
    pts = grid(rows, cols, size=(width, depth), center=(cx, cy, cz))
    assert pts[:, 0].max() - pts[:, 0].min() == pytest.approx(width, rel=REL)
    assert pts[:, 1].max() - pts[:, 1].min() == pytest.approx(depth, rel=REL)
    assert pts[:, 0].min() == pytest.approx(cx - width / 2)
    assert pts[:, 1].max() == pytest.approx(cy + depth / 2)
    np.testing.assert_array_equal(pts[:, 2], cz)
    expected = min(width / (cols - 1), depth / (rows - 1))
    assert min_spacing(pts) == pytest.approx(expected, rel=1e-12)
    # neighbours along x are exactly width / (cols - 1) apart
    xs = pts.reshape(rows, cols, 3)[:, :, 0]
    np.testing.assert_allclose(np.diff(xs, axis=1), width / (cols - 1), rtol=1e-12)


def test_grid_row_major_order() -> None:
    pts = grid(3, 4, size=(3.0, 2.0), center=(0, 0, 1))
    cells = pts.reshape(3, 4, 3)
    # column index fast: x increases along a row, y is constant within a row
    assert np.all(np.diff(cells[:, :, 0], axis=1) > 0)
    np.testing.assert_array_equal(cells[:, :, 1], cells[:, :1, 1].repeat(4, axis=1))
    assert np.all(np.diff(cells[:, 0, 1]) > 0)
    np.testing.assert_allclose(pts[0], [-1.5, -1.0, 1.0])
    np.testing.assert_allclose(pts[5], [-0.5, 0.0, 1.0])


def test_grid_single_row_or_column_on_centre_line() -> None:
    row = grid(1, 5, size=(4.0, 3.0), center=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(row[:, 1], 2.0)
    assert row[:, 0].max() - row[:, 0].min() == pytest.approx(4.0)
    col = grid(4, 1, size=(4.0, 3.0), center=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(col[:, 0], 1.0)
    assert col[:, 1].max() - col[:, 1].min() == pytest.approx(3.0)
    single = grid(1, 1, size=(4.0, 3.0), center=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(single, [[1.0, 2.0, 0.5]])


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(1, 12),
    cols=st.integers(1, 12),
    width=st.floats(0.1, 20.0),
    depth=st.floats(0.1, 20.0),
    cx=st.floats(-50, 50),
    cy=st.floats(-50, 50),
)
def test_grid_property(rows: int, cols: int, width: float, depth: float, cx: float, cy: float) -> None:
    pts = grid(rows, cols, size=(width, depth), center=(cx, cy, 1.0))
    assert pts.shape == (rows * cols, 3)
    tol = 1e-9 * (1 + abs(cx) + abs(cy) + width + depth)
    assert np.all(np.abs(pts[:, 0] - cx) <= width / 2 + tol)
    assert np.all(np.abs(pts[:, 1] - cy) <= depth / 2 + tol)
    np.testing.assert_allclose(pts[:, :2].mean(axis=0), [cx, cy], atol=tol)
    spacings = ([width / (cols - 1)] if cols > 1 else []) + ([depth / (rows - 1)] if rows > 1 else [])
    if spacings:
        assert min_spacing(pts) == pytest.approx(min(spacings), rel=1e-9, abs=tol)


# -- radial --------------------------------------------------------------------------------------------
def test_radial_rings_radii_centre_and_twist() -> None:
    rings, per, rad, tw = 3, 8, 2.0, 0.2
    c = (0.5, -0.5, 1.5)
    pts = radial(rings, per, radius=rad, center=c, twist=tw)
    assert pts.shape == (rings * per + 1, 3)
    np.testing.assert_allclose(pts[0], c)
    np.testing.assert_array_equal(pts[:, 2], 1.5)
    r = horizontal_radius(pts[1:], c).reshape(rings, per)
    np.testing.assert_allclose(r, np.array([[rad * k / rings] for k in range(1, rings + 1)]).repeat(per, axis=1))
    for k in range(1, rings + 1):
        first = pts[1 + (k - 1) * per]
        angle = math.atan2(first[1] - c[1], first[0] - c[0])
        assert angle == pytest.approx(tw * k, abs=1e-12)
    # min spacing >= the ring step and >= the chord of the innermost ring
    bound = (rad / rings) * min(1.0, 2 * math.sin(math.pi / per))
    assert min_spacing(pts) >= bound * (1 - 1e-12)


def test_radial_without_centre() -> None:
    pts = radial(2, 6, radius=1.0, with_center=False)
    assert pts.shape == (12, 3)
    np.testing.assert_allclose(sorted(set(np.round(horizontal_radius(pts, (0, 0, 1)), 12))), [0.5, 1.0])


# -- ring ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 12, 50])
def test_ring_radius_chord_and_phase(n: int) -> None:
    c = (1.0, 2.0, 0.8)
    pts = ring(n, radius=1.5, center=c, phase=0.3)
    np.testing.assert_allclose(horizontal_radius(pts, c), 1.5, rtol=1e-12)
    np.testing.assert_array_equal(pts[:, 2], 0.8)
    assert min_spacing(pts) == pytest.approx(2 * 1.5 * math.sin(math.pi / n), rel=1e-9)
    assert math.atan2(pts[0, 1] - c[1], pts[0, 0] - c[0]) == pytest.approx(0.3)
    np.testing.assert_allclose(pts.mean(axis=0), c, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 300), radius=st.floats(0.05, 30.0), phase=st.floats(-10, 10))
def test_ring_property(n: int, radius: float, phase: float) -> None:
    pts = ring(n, radius=radius, phase=phase)
    assert pts.shape == (n, 3)
    np.testing.assert_allclose(horizontal_radius(pts, (0, 0, 1)), radius, rtol=1e-12)
    assert min_spacing(pts) >= 2 * radius * math.sin(math.pi / n) * (1 - 1e-9)


# -- disc ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [10, 49, 200, 1000])
def test_disc_even_coverage(n: int) -> None:
    rad = 2.0
    c = (0.0, 1.0, 1.2)
    pts = disc(n, radius=rad, center=c)
    r = horizontal_radius(pts, c)
    np.testing.assert_array_equal(pts[:, 2], 1.2)
    assert r.max() == pytest.approx(rad * math.sqrt((n - 0.5) / n))
    assert r.max() < rad
    # equal area per point: the inner disc of radius R/2 (a quarter of the area) holds ~n/4 points
    assert abs(int(np.sum(r <= rad / 2)) - n / 4) <= 1
    # the annulus between 0.7R and R (51% of the area) holds its share
    assert abs(int(np.sum(r > 0.7 * rad)) - 0.51 * n) <= 1
    cell = math.sqrt(math.pi * rad**2 / n)
    assert min_spacing(pts) >= 0.8 * cell  # no two drones much closer than the area per drone allows
    assert nearest_neighbour(pts).max() <= 1.5 * cell  # and no lonely drone (no holes)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 400), radius=st.floats(0.1, 10.0))
def test_disc_property(n: int, radius: float) -> None:
    pts = disc(n, radius=radius)
    r = horizontal_radius(pts, (0, 0, 1))
    assert pts.shape == (n, 3)
    assert np.all(r < radius)
    assert abs(int(np.sum(r <= radius / 2)) - n / 4) <= 1
    if n > 1:
        assert min_spacing(pts) >= 0.8 * math.sqrt(math.pi * radius**2 / n)


# -- helix on cone ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("apex_up", [True, False])
@pytest.mark.parametrize("n", [1, 9, 25])
def test_helix_on_cone_lies_on_cone(apex_up: bool, n: int) -> None:
    r0, h, turns = 1.2, 1.5, 2.5
    c = (0.4, -0.2, 0.3)
    pts = helix_on_cone(n, base_radius=r0, height=h, turns=turns, center=c, apex_up=apex_up)
    r = horizontal_radius(pts, c)
    height_above_base = (pts[:, 2] - c[2]) if apex_up else (c[2] + h - pts[:, 2])
    # on the cone surface: radius shrinks linearly from r0 at the base to 0 at the apex
    np.testing.assert_allclose(r, r0 * (1 - height_above_base / h), atol=1e-12)
    assert np.all(pts[:, 2] >= c[2] - 1e-12)
    assert np.all(pts[:, 2] <= c[2] + h + 1e-12)
    assert np.all(height_above_base < h)  # apex excluded
    np.testing.assert_allclose(height_above_base, h * np.arange(n) / n, atol=1e-12)
    np.testing.assert_allclose(pts[0], [c[0] + r0, c[1], c[2] if apex_up else c[2] + h], atol=1e-12)
    # angles advance by 2 pi turns / n
    expected = 2 * math.pi * turns * np.arange(n) / n
    np.testing.assert_allclose(pts[:, 0] - c[0], r * np.cos(expected), atol=1e-12)
    np.testing.assert_allclose(pts[:, 1] - c[1], r * np.sin(expected), atol=1e-12)


def test_helix_on_cone_spacing_lower_bound() -> None:
    # successive points differ by height/n in z, so any two points at least that far apart
    n, h = 40, 2.0
    pts = helix_on_cone(n, base_radius=1.0, height=h, turns=3.0)
    assert min_spacing(pts) >= h / n * (1 - 1e-12)


# -- helix on cylinder -----------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 10, 33])
def test_helix_on_cylinder_lies_on_cylinder(n: int) -> None:
    rad, h, turns = 0.9, 1.8, 2.0
    c = (0.0, 0.5, 0.2)
    pts = helix_on_cylinder(n, radius=rad, height=h, turns=turns, center=c)
    np.testing.assert_allclose(horizontal_radius(pts, c), rad, rtol=1e-12)
    assert pts[0, 2] == pytest.approx(c[2])
    assert pts[-1, 2] == pytest.approx(c[2] + h)
    np.testing.assert_allclose(np.diff(pts[:, 2]), h / (n - 1), rtol=1e-9)
    expected = 2 * math.pi * turns * np.arange(n) / (n - 1)
    np.testing.assert_allclose(pts[:, 0] - c[0], rad * np.cos(expected), atol=1e-12)
    np.testing.assert_allclose(pts[:, 1] - c[1], rad * np.sin(expected), atol=1e-12)
    assert min_spacing(pts) >= h / (n - 1) * (1 - 1e-12)


def test_helix_on_cylinder_single_point() -> None:
    np.testing.assert_allclose(
        helix_on_cylinder(1, radius=2.0, height=1.0, turns=3.0, center=(1, 1, 1)), [[3.0, 1.0, 1.0]]
    )


# -- sphere --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [12, 64, 500])
def test_sphere_on_surface_and_uniform(n: int) -> None:
    rad = 1.3
    c = (0.5, 0.0, 1.6)
    pts = sphere(n, radius=rad, center=c)
    rel = pts - np.asarray(c)
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), rad, rtol=1e-12)
    # Archimedes: equal-height bands have equal area, so each of 4 bands holds ~n/4 points
    bands = np.floor((rel[:, 2] / rad + 1) * 2).clip(0, 3).astype(int)
    np.testing.assert_array_less(np.abs(np.bincount(bands, minlength=4) - n / 4), 1.01)
    assert abs(rel[:, 2].mean()) < 1e-12
    np.testing.assert_array_less(np.abs(rel[:, :2].mean(axis=0)), 0.1 * rad)
    cell = math.sqrt(4 * math.pi * rad**2 / n)
    assert min_spacing(pts) >= 0.7 * cell
    assert nearest_neighbour(pts).max() <= 1.5 * cell


# -- invalid arguments -----------------------------------------------------------------------------------
INVALID = [
    lambda: grid(0, 3, size=(1, 1)),
    lambda: grid(3, -1, size=(1, 1)),
    lambda: grid(2.5, 3, size=(1, 1)),
    lambda: grid(True, 3, size=(1, 1)),
    lambda: grid(3, 3, size=(0, 1)),
    lambda: grid(3, 3, size=(1, -2)),
    lambda: grid(3, 3, size=(1, math.nan)),
    lambda: grid(3, 3, size=(1, 1, 1)),
    lambda: grid(3, 3, size=(1, 1), center=(0, 0)),
    lambda: grid(3, 3, size=(1, 1), center=(0, math.inf, 1)),
    lambda: grid(3, 3, size="big"),
    lambda: radial(0, 4, radius=1),
    lambda: radial(2, 0, radius=1),
    lambda: radial(2, 4, radius=0),
    lambda: radial(2, 4, radius=1, twist=math.nan),
    lambda: radial(2, 4, radius=1, with_center="yes"),
    lambda: ring(0, radius=1),
    lambda: ring(4, radius=-1),
    lambda: ring(4, radius=1, phase=math.inf),
    lambda: ring("4", radius=1),
    lambda: disc(0, radius=1),
    lambda: disc(10, radius=math.inf),
    lambda: disc(10, radius=None),
    lambda: helix_on_cone(0, base_radius=1, height=1, turns=1),
    lambda: helix_on_cone(5, base_radius=0, height=1, turns=1),
    lambda: helix_on_cone(5, base_radius=1, height=-1, turns=1),
    lambda: helix_on_cone(5, base_radius=1, height=1, turns=math.nan),
    lambda: helix_on_cylinder(-3, radius=1, height=1, turns=1),
    lambda: helix_on_cylinder(5, radius=1, height=0, turns=1),
    lambda: helix_on_cylinder(5, radius=1, height=1, turns=1, center=(0, 0, math.nan)),
    lambda: sphere(0, radius=1),
    lambda: sphere(10, radius=0),
]


@pytest.mark.parametrize("call", INVALID)
def test_invalid_arguments_raise_primitive_error(call) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(PrimitiveError) as info:
        call()
    assert isinstance(info.value, ValueError)
    assert str(info.value)


def test_numpy_integer_counts_accepted() -> None:
    assert grid(np.int64(3), np.int32(2), size=(1.0, 1.0)).shape == (6, 3)
    assert ring(np.int64(5), radius=1.0).shape == (5, 3)


def test_parameters_after_counts_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        ring(5, 1.0)  # type: ignore[misc]
    with pytest.raises(TypeError):
        grid(3, 3, (1.0, 1.0))  # type: ignore[misc]
