"""Tests of swarmchoreo.report.preview: PNG files, their content, atomic writes and names."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.core.errors import ExportError, LimitsError, OutputExistsError, PrimitiveError
from swarmchoreo.primitives import layouts, rotation_matrix
from swarmchoreo.report import preview, preview_primitive, preview_show

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def wave() -> sc.MotionPrimitive:
    pts = layouts.grid(4, 4, size=(3.0, 3.0), center=(0.0, 0.0, 1.2))
    return sc.surface_wave(
        pts,
        size=(3.0, 3.0),
        origin=(-1.5, -1.5),
        modes=[sc.WaveMode((1, 1), sin_amplitude=(0.0, 0.0, 0.4)), sc.WaveMode((2, 1), cos_amplitude=(0.2, 0, 0))],
        speed=1.0,
        start=2.0,
        end=20.0,
        name="wave",
    )


@pytest.fixture(scope="module")
def rotation() -> sc.MotionPrimitive:
    body = layouts.helix_on_cone(12, base_radius=1.0, height=1.0, turns=2.0, center=(0, 0, -0.5))
    return sc.rigid_rotation(
        body,
        origin=(0.0, 0.0, 1.0),
        angular_rate=2.0,
        orientation=rotation_matrix((1, 0, 0), 0.4),
        start=0.0,
        end=10.0,
        name="cone rotation",
    )


@pytest.fixture(scope="module")
def limits() -> sc.Limits:
    return sc.Limits(box_min=(-2.5, -2.5, 0.0), box_max=(2.5, 2.5, 2.5), max_velocity=3.0, max_acceleration=10.0)


def read_png(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    return np.asarray(imread(path))


def yellow_fraction(img: np.ndarray) -> float:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(np.mean((r + g) / 2 - b > 0.3))


def blue_fraction(img: np.ndarray) -> float:
    return float(np.mean(img[..., 2] - img[..., 0] > 0.15))


def test_import_viz_does_not_import_matplotlib() -> None:
    code = "import sys, swarmchoreo.report; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("which", ["wave", "rotation"])
def test_preview_writes_nonblank_png(which: str, request: pytest.FixtureRequest, tmp_path: Path,
                                     limits: sc.Limits) -> None:
    from matplotlib import colormaps

    mp = request.getfixturevalue(which)
    target = tmp_path / f"{which}.png"
    result = preview_primitive(mp, target, limits=limits, title=f"test {which}", dpi=60)
    assert result == target
    img = read_png(target)
    assert img.shape[:2] == (312, 780)  # 13 x 5.2 inches at 60 dpi
    assert float(img[:, :, :3].var()) > 0.0
    non_white = np.mean(img[:, :, :3].min(axis=-1) < 0.9)
    assert 0.02 < non_white < 0.6
    # coloured by time, yellow -> blue: panel (a) shows the swarm at the start (yellow only), panel (b)
    # the trajectories (both early yellow and late blue segments); the colorbar is excluded
    cmap = colormaps[preview.COLORMAP]
    first, last = cmap(0.0)[:3], cmap(1.0)[:3]
    assert first[0] > 0.8 and first[1] > 0.8 and first[2] < 0.5  # the colormap starts yellow
    assert last[2] > last[0] + 0.2  # and ends blue
    width = img.shape[1]
    left, right = img[:, : int(0.47 * width)], img[:, int(0.5 * width) : int(0.92 * width)]
    assert yellow_fraction(left) > 1e-3
    assert blue_fraction(left) < 1e-4
    assert yellow_fraction(right) > 1e-4
    assert blue_fraction(right) > 1e-3
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{which}.png"]  # no temp files left


def test_preview_default_size_and_overwrite(tmp_path: Path, wave: sc.MotionPrimitive) -> None:
    target = tmp_path / "nested" / "dir" / "w.png"
    preview_primitive(wave, target)
    img = read_png(target)
    assert img.shape[:2] == (520, 1300)
    target.write_bytes(b"old")
    preview_primitive(wave, str(target))
    assert target.read_bytes()[:8] == PNG_SIGNATURE
    with pytest.raises(OutputExistsError):
        preview_primitive(wave, target, overwrite=False)
    assert sorted(p.name for p in target.parent.iterdir()) == ["w.png"]


def test_failed_write_leaves_old_file_and_no_temp(tmp_path: Path, wave: sc.MotionPrimitive,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.figure import Figure

    target = tmp_path / "w.png"
    target.write_bytes(b"previous")

    def broken(self: Figure, *args: object, **kwargs: object) -> None:
        fh = args[0]
        fh.write(b"\x89PNG partial")  # type: ignore[attr-defined]
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(ExportError, match="disk full"):
        preview_primitive(wave, target, dpi=30)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["w.png"]


def test_figure_axes_equal_aspect_labels_and_box(wave: sc.MotionPrimitive, limits: sc.Limits) -> None:
    fig = preview._draw(wave, limits, None, None, 50)
    axes3d = [ax for ax in fig.axes if ax.name == "3d"]
    assert len(axes3d) == 2
    for ax in axes3d:
        lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
        ranges = lims[:, 1] - lims[:, 0]
        aspect = np.asarray(ax.get_box_aspect())
        np.testing.assert_allclose(aspect / aspect[0], ranges / ranges[0], rtol=1e-9)  # 1 m = 1 m on all axes
        assert lims[0, 0] <= -2.5 and lims[0, 1] >= 2.5 and lims[2, 0] <= 0.0 and lims[2, 1] >= 2.5
        assert [ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()] == ["x [m]", "y [m]", "z [m]"]
    assert fig.get_suptitle().startswith("wave: 16 drones")


def test_trajectory_window_is_one_slowest_period(rotation: sc.MotionPrimitive, wave: sc.MotionPrimitive) -> None:
    assert preview.trajectory_window(rotation) == pytest.approx((0.0, math.pi))  # 2 rad/s
    w_slow = 1.0 * math.pi * math.hypot(1 / 3, 1 / 3)  # mode (1, 1) on a 3 m x 3 m surface, c = 1 m/s
    assert preview.trajectory_window(wave) == pytest.approx((2.0, 2.0 + 2 * math.pi / w_slow))
    short = rotation.replace(start=1.0, end=2.5)
    assert preview.trajectory_window(short) == (1.0, 2.5)


def test_rest_markers_default(wave: sc.MotionPrimitive, rotation: sc.MotionPrimitive) -> None:
    assert preview.has_rest_positions(wave)
    assert not preview.has_rest_positions(rotation)  # centres sit on the rotation axis


def test_static_primitive_preview(tmp_path: Path) -> None:
    pts = layouts.ring(6, radius=1.0)
    still = sc.MotionPrimitive(pts, center=pts, sin_amplitudes=np.zeros((1, 6, 3)),
                               cos_amplitudes=np.zeros((1, 6, 3)), frequencies=[0.0], start=0.0, end=5.0)
    assert preview.trajectory_window(still) == (0.0, 5.0)
    img = read_png(preview_primitive(still, tmp_path / "still.png", dpi=30))
    assert float(img.var()) > 0.0


def test_preview_show_names_and_order(tmp_path: Path, wave: sc.MotionPrimitive, rotation: sc.MotionPrimitive,
                                      limits: sc.Limits) -> None:
    odd = wave.replace(name="  a/b c?  ")
    paths = preview_show([wave, rotation, odd], tmp_path / "out", limits=limits)
    assert [p.name for p in paths] == ["01-wave.png", "02-cone-rotation.png", "03-a-b-c.png"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(p.name for p in paths)
    for p in paths:
        assert p.read_bytes()[:8] == PNG_SIGNATURE


def test_invalid_arguments(tmp_path: Path, wave: sc.MotionPrimitive) -> None:
    with pytest.raises(PrimitiveError):
        preview_primitive(np.zeros((3, 3)), tmp_path / "x.png")  # type: ignore[arg-type]
    with pytest.raises(LimitsError):
        preview_primitive(wave, tmp_path / "x.png", limits=((0, 0, 0), (1, 1, 1)))  # type: ignore[arg-type]
    with pytest.raises(PrimitiveError):
        preview_show([wave, "not a primitive"], tmp_path)  # type: ignore[list-item]
    with pytest.raises(ExportError):
        preview_primitive(wave, tmp_path)  # a directory
    assert list(tmp_path.iterdir()) == []


def test_written_file_respects_umask(tmp_path: Path, wave: sc.MotionPrimitive) -> None:
    import os

    old = os.umask(0o022)
    try:
        target = preview_primitive(wave, tmp_path / "perm.png", dpi=30)
    finally:
        os.umask(old)
    assert target.stat().st_mode & 0o777 == 0o644
