"""Static plots of a planned show: the numbers behind them and the PNG files."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.report.plots import (
    dynamics_series,
    plot_assignments,
    plot_dynamics,
    plot_overview,
    plot_separation,
    separation_series,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def choreo(fakes):
    return fakes.make_choreo()


def brute_force_separation(fakes, choreo, times: np.ndarray, radii: tuple[float, float, float]):
    """min over i < j of ||E^-1 (p_i - p_j)|| with explicit loops."""
    out = []
    for t in times:
        p = choreo.evaluate(np.array([t]))[0]
        best, pair = math.inf, (-1, -1)
        for i in range(choreo.n_drones):
            for j in range(i + 1, choreo.n_drones):
                d = math.sqrt(sum(((p[i, k] - p[j, k]) / radii[k]) ** 2 for k in range(3)))
                if d < best:
                    best, pair = d, (i, j)
        out.append((best, pair))
    return out


def read_png(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    return np.asarray(imread(path))


def assert_not_blank(img: np.ndarray, *, min_fraction: float = 0.01) -> None:
    rgb = img[..., :3]
    background = np.all(rgb > 0.97, axis=-1)
    assert 1.0 - background.mean() > min_fraction, "the image is (almost) all white"
    assert np.unique((rgb * 255).astype(np.uint8).reshape(-1, 3), axis=0).shape[0] > 50, "too few colours"


# -- separation_series ------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["auto", "pairs", "tree"])
def test_separation_series_matches_brute_force(fakes, choreo, method):
    times = np.linspace(0.0, 12.0, 23)
    series = separation_series(choreo, times, method=method)
    expected = brute_force_separation(fakes, choreo, times, choreo.collision.radii)
    np.testing.assert_allclose(series.separation, [d for d, _ in expected], rtol=1e-12)
    # the reported pair is a closest pair at that time
    for k, t in enumerate(times):
        i, j = series.pairs[k]
        assert i < j
        p = choreo.evaluate(np.array([t]))[0]
        assert np.linalg.norm((p[i] - p[j]) / np.array(choreo.collision.radii)) == pytest.approx(series.separation[k])
    assert series.minimum == pytest.approx(min(d for d, _ in expected))
    assert series.times is not None and series.times.shape == times.shape


def test_separation_series_tree_agrees_with_pairs_for_a_big_swarm(fakes):
    big = fakes.make_choreo(15, 15, size=6.0, radii=(0.15, 0.15, 0.4))  # 225 drones: auto uses the tree
    times = np.array([0.0, 0.7, 2.9, 6.5, 11.0])
    tree = separation_series(big, times)
    pairs = separation_series(big, times, method="pairs")
    np.testing.assert_allclose(tree.separation, pairs.separation, rtol=1e-12)


def test_separation_series_uses_the_given_ellipsoid(fakes, choreo):
    times = np.array([1.0, 7.0])
    wide = separation_series(choreo, times, collision=sc.Ellipsoid((0.6, 0.6, 1.2)))
    expected = brute_force_separation(fakes, choreo, times, (0.6, 0.6, 1.2))
    np.testing.assert_allclose(wide.separation, [d for d, _ in expected], rtol=1e-12)
    assert wide.radii == (0.6, 0.6, 1.2)


def test_separation_series_coincident_drones_and_single_drone(fakes):
    mp = sc.surface_wave(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]]), size=(2, 2),
                         origin=(-1, -1), modes=[sc.WaveMode((1, 1), sin_amplitude=(0, 0, 0.1))],
                         frequencies=[1.0], start=0, end=1)
    lim = sc.Limits((-2, -2, 0), (2, 2, 2), 3.0, 10.0)
    twins = fakes.FakeChoreography([mp], limits=lim, collision=sc.Ellipsoid((0.2, 0.2, 0.5)))
    for method in ("pairs", "tree"):
        s = separation_series(twins, np.array([0.0, 0.5]), method=method)
        np.testing.assert_array_equal(s.separation, [0.0, 0.0])
        assert [tuple(p) for p in s.pairs] == [(0, 1), (0, 1)]
    single = fakes.FakeChoreography([mp.replace(points=mp.points[:1], center=mp.center[:1],
                                          sin_amplitudes=mp.sin_amplitudes[:, :1],
                                          cos_amplitudes=mp.cos_amplitudes[:, :1])],
                              limits=lim, collision=sc.Ellipsoid((0.2, 0.2, 0.5)))
    s = separation_series(single, np.array([0.0, 1.0]))
    assert np.all(np.isinf(s.separation))


def test_separation_series_rejects_bad_input(fakes, choreo):
    with pytest.raises(ExportError, match="method"):
        separation_series(choreo, np.array([0.0]), method="fast")  # type: ignore[arg-type]
    with pytest.raises(ExportError, match="Choreography"):
        separation_series(object(), np.array([0.0]))
    no_collision = SimpleNamespace(n_drones=2, start=0.0, end=1.0, segments=(), evaluate=choreo.evaluate)
    with pytest.raises(ExportError, match="collision"):
        separation_series(no_collision, np.array([0.0]))


# -- dynamics_series ---------------------------------------------------------------------------------------
def test_dynamics_series_matches_brute_force_and_rotation_physics(fakes, choreo):
    times = np.linspace(0.0, 12.0, 41)
    series = dynamics_series(choreo, times, percentiles=(50.0, 90.0))
    v = choreo.evaluate(times, derivative=1)
    a = choreo.evaluate(times, derivative=2)
    speed = np.linalg.norm(v, axis=-1)
    np.testing.assert_allclose(series.speed, speed.max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(series.acceleration, np.linalg.norm(a, axis=-1).max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(series.speed_percentiles[1], np.percentile(speed, 90.0, axis=1), rtol=1e-12)
    assert series.speed_percentiles.shape == (2, times.size)

    # the rotation segment (6 s period) of a 3 m grid: the corners at radius 1.5 sqrt(2) are fastest
    w = 2 * math.pi / 6.0
    r = 1.5 * math.sqrt(2.0)
    spin = times > 6.0
    np.testing.assert_allclose(series.speed[spin], w * r, rtol=1e-9)
    np.testing.assert_allclose(series.acceleration[spin], w**2 * r, rtol=1e-9)
    np.testing.assert_allclose(series.tilt_deg[spin], math.degrees(math.atan2(w**2 * r, 9.81)), rtol=1e-9)
    # the wave moves vertically only: no tilt
    np.testing.assert_allclose(series.tilt_deg[times < 6.0], 0.0, atol=1e-9)


def test_dynamics_series_rejects_bad_percentiles(fakes, choreo):
    with pytest.raises(ExportError, match="percentiles"):
        dynamics_series(choreo, np.array([0.0]), percentiles=(120.0,))


# -- PNG files ---------------------------------------------------------------------------------------------
def test_plot_separation_writes_a_png(fakes, choreo, tmp_path):
    report = SimpleNamespace(min_separation=3.0, closest=(0, 1, 8.0))
    out = plot_separation(choreo, tmp_path / "sub" / "separation.png", report=report, dpi=80)
    assert out == tmp_path / "sub" / "separation.png"
    img = read_png(out)
    assert img.shape[:2] == (round(4.6 * 80), round(11.0 * 80))
    assert_not_blank(img)
    assert sorted(p.name for p in out.parent.iterdir()) == ["separation.png"]  # no temporary file left


def test_plot_separation_shows_the_threshold_line(fakes, tmp_path):
    # drones 0.2 m apart with 0.3 m radii: the curve is below 1 and the unsafe band is drawn
    tight = fakes.make_choreo(3, 3, size=0.4, radii=(0.3, 0.3, 0.6), z_amplitude=0.05)
    out = plot_separation(tight, tmp_path / "tight.png", samples=50)
    assert_not_blank(read_png(out))
    assert separation_series(tight, np.array([0.0])).separation[0] == pytest.approx(0.2 / 0.3)


def test_plot_dynamics_writes_a_png(fakes, choreo, tmp_path):
    out = plot_dynamics(choreo, tmp_path / "dynamics.png", percentiles=(50, 95), dpi=60)
    img = read_png(out)
    assert img.shape[:2] == (round(8.0 * 60), round(11.0 * 60))
    assert_not_blank(img)


def test_plot_overview_one_png_per_segment(fakes, choreo, tmp_path):
    paths = plot_overview(choreo, tmp_path / "overview", dpi=60)
    assert [p.name for p in paths] == ["01-wave-1.png", "02-spin-2.png"]
    images = [read_png(p) for p in paths]
    for img in images:
        assert img.shape[:2] == (round(7.0 * 60), round(9.0 * 60))
        assert_not_blank(img)
    assert not np.array_equal(images[0], images[1])  # each segment draws its own trajectories


def test_plot_assignments_writes_a_png(fakes, choreo, tmp_path):
    start = choreo.evaluate(np.array([0.0]))[0]
    end = start[::-1] + np.array([0.0, 0.0, 0.4])
    out = plot_assignments([("wave to spin", start, end), ("back", end, start), ("hold", start, start)],
                           tmp_path / "assign.png", limits=choreo.limits, dpi=60)
    img = read_png(out)
    assert img.shape[1] == round((5.2 * 3 + 0.8) * 60)
    assert_not_blank(img)


def test_plot_assignments_rejects_bad_transitions(tmp_path):
    with pytest.raises(ExportError, match="at least one"):
        plot_assignments([], tmp_path / "a.png")
    with pytest.raises(ExportError, match=r"\(N, 3\)"):
        plot_assignments([("t", np.zeros((4, 3)), np.zeros((5, 3)))], tmp_path / "a.png")
    with pytest.raises(ExportError, match="triple"):
        plot_assignments([("t", np.zeros((4, 3)))], tmp_path / "a.png")  # type: ignore[list-item]
    assert not (tmp_path / "a.png").exists()


def test_outputs_respect_overwrite_and_refuse_directories(fakes, choreo, tmp_path):
    target = tmp_path / "dyn.png"
    target.write_bytes(b"old")
    with pytest.raises(OutputExistsError):
        plot_dynamics(choreo, target, overwrite=False)
    assert target.read_bytes() == b"old"
    plot_dynamics(choreo, target, samples=40, dpi=40)
    assert target.read_bytes()[:8] == PNG_SIGNATURE
    with pytest.raises(ExportError, match="directory"):
        plot_separation(choreo, tmp_path)
    with pytest.raises(ExportError, match="dpi"):
        plot_separation(choreo, tmp_path / "s.png", dpi=0)


def test_importing_the_plot_modules_does_not_load_matplotlib_or_plotly():
    import subprocess
    import sys

    code = ("import sys, swarmchoreo.report.plots, swarmchoreo.report.viewer; "
            "print(sorted(m for m in ('matplotlib', 'plotly') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_plot_separation_legend_names_the_drones(fakes, choreo):
    from swarmchoreo.report.plots import _draw_separation

    series = separation_series(choreo, np.linspace(0.0, 12.0, 121))
    i, j = (int(v) for v in series.pairs[series.argmin])
    report = SimpleNamespace(min_separation=0.9, closest=(2, 13, 8.0))
    fig = _draw_separation(choreo, series, report, 60)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    sampled = next(label for label in labels if label.startswith("sampled min "))
    assert f"(cf{i + 1:02d} and cf{j + 1:02d} at t = " in sampled
    assert "report closest: cf03 and cf14 at t = 8.00 s" in labels
    assert not any("drones" in label for label in labels)
