"""The interactive HTML viewer: frame plan, figure content, and playback in a real headless browser.

The browser test needs Chromium (Debian package ``chromium``) and Playwright's Python package
(``pip install playwright``); it launches ``/usr/bin/chromium`` directly (no ``playwright install``).
With ``CI=true`` a missing browser fails the test; elsewhere it is skipped.
"""

from __future__ import annotations

import base64
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.report.viewer import VIEWER_DIV_ID, viewer_figure, viewer_timeline, write_viewer

SEGMENT_0_RGB = (0x1F, 0x77, 0xB4)  # SEGMENT_COLORS[0]
SEGMENT_1_RGB = (0xFF, 0x7F, 0x0E)  # SEGMENT_COLORS[1]


@pytest.fixture(scope="module")
def choreo(fakes):
    return fakes.make_choreo()


def decode(spec: dict) -> np.ndarray:
    assert spec["dtype"] == "f4"
    return np.frombuffer(base64.b64decode(spec["bdata"]), dtype="<f4").astype(float)


def _external_resources(html: str) -> list[str]:
    """src/href attributes of the page's tags (script bodies are not parsed as markup)."""
    from html.parser import HTMLParser

    found: list[str] = []

    class Collect(HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend(f"{tag} {k}={v}" for k, v in attrs if k in ("src", "href") and v)

    Collect().feed(html)
    return found


# -- frame plan --------------------------------------------------------------------------------------------
def test_timeline_is_real_time_at_fps(fakes, choreo):
    tl = viewer_timeline(choreo, fps=25)
    assert tl.n_frames == 12 * 25 + 1
    np.testing.assert_allclose(np.diff(tl.times), 1 / 25, rtol=1e-9)
    assert tl.times[0] == 0.0 and tl.times[-1] == 12.0
    assert tl.frame_duration_ms == pytest.approx(40.0)
    assert tl.trail_vertices >= 2


def test_timeline_labels_name_time_and_segment(fakes, choreo):
    tl = viewer_timeline(choreo, fps=5)
    k = int(np.argmin(np.abs(tl.times - 7.4)))
    assert tl.labels[k] == "7.4 s · spin-2"
    assert tl.labels[0] == "0.0 s · wave-1"
    assert list(tl.segment_index[:3]) == [0, 0, 0] and tl.segment_index[-1] == 1


def test_timeline_caps_frames_and_stays_real_time(fakes, choreo):
    tl = viewer_timeline(choreo, fps=25, max_frames=50)
    assert tl.n_frames == 50
    # the whole show still lasts as long as it does in show time
    assert (tl.n_frames - 1) * tl.frame_duration_ms == pytest.approx(12_000.0)
    np.testing.assert_allclose(np.diff(tl.times), 12.0 / 49, rtol=1e-9)


def test_timeline_budget_drops_trails_then_frames_for_big_swarms(fakes):
    big = fakes.make_choreo(32, 32, size=9.0, radii=(0.1, 0.1, 0.3), seg_seconds=60.0)  # 1024 drones, 120 s
    tl = viewer_timeline(big, fps=25)
    assert tl.trail_vertices == 0
    assert tl.n_frames * big.n_drones <= 1_000_000
    assert tl.n_frames >= 300
    small = viewer_timeline(big, fps=25, trails=False, max_frames=100)
    assert small.n_frames == 100


def test_timeline_rejects_bad_arguments(fakes, choreo):
    with pytest.raises(ExportError, match="fps"):
        viewer_timeline(choreo, fps=0)
    with pytest.raises(ExportError, match="max_frames"):
        viewer_timeline(choreo, max_frames=1)


# -- figure content ----------------------------------------------------------------------------------------
def test_figure_frames_hold_the_positions_in_mm(fakes, choreo):
    fig = viewer_figure(choreo, fps=5)
    times = np.array(fig["layout"]["meta"]["times"])
    assert len(fig["frames"]) == times.size == 61
    for f in (0, 17, 33, 60):
        frame = fig["frames"][f]
        assert frame["name"] == str(f) and frame["traces"] == [1, 2]
        drones = frame["data"][1]
        got = np.stack([decode(drones[axis]) for axis in "xyz"], axis=1)
        expected = choreo.evaluate(np.array([times[f]]))[0]
        np.testing.assert_allclose(got, expected, atol=6e-4)  # millimetres (float32)
    # trails: V vertices then a break per drone, ending at the current position
    trail = fig["frames"][33]["data"][0]
    xs = decode(trail["x"])
    v = xs.size // choreo.n_drones - 1
    assert v >= 2 and xs.size == choreo.n_drones * (v + 1)
    assert np.all(np.isnan(xs[v :: v + 1]))
    np.testing.assert_allclose(xs[v - 1], choreo.evaluate(np.array([times[33]]))[0, 0, 0], atol=6e-4)


def test_figure_colours_by_segment_and_speed(fakes, choreo):
    fig = viewer_figure(choreo, fps=5)
    colours = [frame["data"][1]["marker"]["color"] for frame in fig["frames"]]
    seg = fig["layout"]["meta"]["segment_index"]
    assert len({c for c, s in zip(colours, seg, strict=True) if s == 0}) == 1
    assert colours[0] != colours[-1]
    legend = [trace["name"] for trace in fig["data"] if trace.get("showlegend")]
    assert legend == ["wave-1 (0.0-6.0 s)", "spin-2 (6.0-12.0 s)"]

    fig = viewer_figure(choreo, fps=5, color_by="speed", trails=False)
    times = np.array(fig["layout"]["meta"]["times"])
    speed = decode(fig["frames"][40]["data"][1]["marker"]["color"])
    expected = np.linalg.norm(choreo.evaluate(np.array([times[40]]), derivative=1)[0], axis=-1)
    np.testing.assert_allclose(speed, expected, atol=6e-3)
    assert fig["data"][2]["marker"]["cmax"] == choreo.limits.max_velocity
    assert fig["frames"][0]["data"][0]["x"] == []  # no trails


def test_figure_axes_are_the_box_at_equal_aspect(fakes, choreo):
    scene = viewer_figure(choreo, fps=2)["layout"]["scene"]
    lo = np.array([scene[a]["range"][0] for a in ("xaxis", "yaxis", "zaxis")])
    hi = np.array([scene[a]["range"][1] for a in ("xaxis", "yaxis", "zaxis")])
    assert np.all(lo <= choreo.limits.lower) and np.all(hi >= choreo.limits.upper)
    assert np.all(lo > choreo.limits.lower - 0.5) and np.all(hi < choreo.limits.upper + 0.5)
    ratio = np.array([scene["aspectratio"][a] for a in "xyz"])
    assert scene["aspectmode"] == "manual"
    np.testing.assert_allclose(ratio / ratio.max(), (hi - lo) / (hi - lo).max(), rtol=1e-9)


def test_write_viewer_is_self_contained(fakes, choreo, tmp_path):
    out = write_viewer(choreo, tmp_path / "v" / "viewer.html", fps=5)
    html = out.read_text(encoding="utf-8")
    assert html.startswith("<html>") or html.lstrip().lower().startswith(("<!doctype", "<html"))
    assert "plotly.js v" in html  # the library is inlined
    assert _external_resources(html) == []  # works offline
    assert "window.swarmchoreoViewer" in html and VIEWER_DIV_ID in html
    assert json.dumps("7.4 s · spin-2")[1:-1] in html  # a slider step label (JSON-escaped)
    assert out.stat().st_size < 8_000_000
    assert sorted(p.name for p in out.parent.iterdir()) == ["viewer.html"]
    with pytest.raises(OutputExistsError):
        write_viewer(choreo, out, overwrite=False)
    with pytest.raises(ExportError, match="color_by"):
        write_viewer(choreo, tmp_path / "x.html", color_by="altitude")  # type: ignore[arg-type]


def test_write_viewer_escapes_names(fakes, choreo, tmp_path):
    hostile = fakes.FakeChoreography([p.replace(name="x</script><b>") for p in choreo.primitives], limits=choreo.limits,
                               collision=choreo.collision, name="<i>show</i>")
    html = write_viewer(hostile, tmp_path / "v.html", fps=2).read_text(encoding="utf-8")
    assert "</script><b>" not in html and "<i>show" not in html


# -- the real browser --------------------------------------------------------------------------------------
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
MISSING_BROWSER = (
    "the viewer browser test needs Chromium (Debian package `chromium`: apt-get install -y chromium) "
    "and Playwright's Python package (`pip install playwright`; no `playwright install` needed)"
)


def _chromium() -> str | None:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None and os.path.exists("/usr/bin/chromium"):
        path = "/usr/bin/chromium"
    return path


@pytest.fixture(scope="module")
def browser_context():
    executable = _chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if executable is None or sync_playwright is None:
        if os.environ.get("CI") == "true":
            pytest.fail(MISSING_BROWSER)
        pytest.skip(MISSING_BROWSER)
    profile = tempfile.mkdtemp(prefix="swarmchoreo-chromium-")
    try:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=executable, headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 1200, "height": 800},
            )
            try:
                yield context
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def _open(context, path: Path):
    page = context.new_page()
    problems: list[str] = []
    page.on("console", lambda msg: problems.append(f"console {msg.type}: {msg.text}") if msg.type == "error" else None)
    page.on("pageerror", lambda exc: problems.append(f"page error: {exc}"))
    page.goto(path.resolve().as_uri())
    page.wait_for_function("window.swarmchoreoViewer !== undefined", timeout=60_000)
    return page, problems


def _pixels_near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> int:
    diff = np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1)
    return int(np.count_nonzero(diff <= tol))


def _screenshot(page, path: Path) -> np.ndarray:
    from matplotlib.image import imread

    page.screenshot(path=str(path))
    return (np.asarray(imread(path))[..., :3] * 255).round().astype(int)


@pytest.mark.browser
def test_viewer_plays_in_a_headless_browser(fakes, browser_context, choreo, tmp_path):
    out = write_viewer(choreo, tmp_path / "viewer.html", fps=10)
    page, problems = _open(browser_context, out)
    state = page.evaluate("window.swarmchoreoViewer")
    assert state["frame"] == 0 and state["playing"] is False and state["frames"] == 121
    assert state["label"] == "0.0 s · wave-1"

    page.locator("g.updatemenu-button", has_text="Play").click()
    page.wait_for_function("window.swarmchoreoViewer.frame >= 5", timeout=60_000)
    state = page.evaluate("window.swarmchoreoViewer")
    assert state["playing"] is True
    assert state["time"] == pytest.approx(state["frame"] / 10, abs=1e-6)

    page.locator("g.updatemenu-button", has_text="Pause").click()
    page.wait_for_function("window.swarmchoreoViewer.playing === false", timeout=30_000)
    paused_at = page.evaluate("window.swarmchoreoViewer.frame")
    page.wait_for_timeout(600)
    assert page.evaluate("window.swarmchoreoViewer.frame") == paused_at  # stays paused
    slider_text = page.evaluate("document.querySelector('.slider-group > text.slider-label').textContent")
    assert slider_text == "t = " + page.evaluate("window.swarmchoreoViewer.label")

    img = _screenshot(page, tmp_path / "wave.png")
    h, w = img.shape[:2]
    plot_area = img[int(0.1 * h): int(0.85 * h), int(0.15 * w): int(0.9 * w)]
    background = np.all(plot_area >= 235, axis=-1)
    assert np.count_nonzero(~background) > 5000, "the plot area is empty"
    assert _pixels_near(plot_area, SEGMENT_0_RGB) > 16 * 20, "the drones (segment-1 colour) are not drawn"

    # jump into the second segment: the drones take its colour
    page.evaluate(f"""Plotly.animate(document.getElementById('{VIEWER_DIV_ID}'), ['90'],
                      {{frame: {{duration: 0, redraw: true}}, transition: {{duration: 0}}, mode: 'immediate'}})""")
    page.wait_for_function("window.swarmchoreoViewer.frame === 90", timeout=30_000)
    page.wait_for_timeout(300)
    img = _screenshot(page, tmp_path / "spin.png")
    plot_area = img[int(0.1 * h): int(0.85 * h), int(0.15 * w): int(0.9 * w)]
    assert _pixels_near(plot_area, SEGMENT_1_RGB) > 16 * 20, "the drones (segment-2 colour) are not drawn"
    assert page.evaluate("window.swarmchoreoViewer.label") == "9.0 s · spin-2"
    assert problems == []
    page.close()


@pytest.mark.browser
def test_viewer_coloured_by_speed_loads_cleanly(fakes, browser_context, choreo, tmp_path):
    out = write_viewer(choreo, tmp_path / "speed.html", fps=4, color_by="speed", trails=False)
    page, problems = _open(browser_context, out)
    page.wait_for_selector(".colorbar", timeout=30_000)
    assert "speed [m/s]" in (page.locator(".colorbar").first.text_content() or "")
    img = _screenshot(page, tmp_path / "speed.png")
    h, w = img.shape[:2]
    plot_area = img[int(0.1 * h): int(0.85 * h), int(0.15 * w): int(0.85 * w)]
    assert np.count_nonzero(~np.all(plot_area >= 235, axis=-1)) > 5000
    assert problems == []
    assert math.isclose(page.evaluate("window.swarmchoreoViewer.frameDuration"), 250.0)
    page.close()


def test_hover_names_the_drones_as_the_exports_do(fakes, choreo):
    fig = viewer_figure(choreo, fps=5)
    drones = fig["data"][2]
    assert drones["name"] == "drones"
    assert drones["customdata"] == [f"cf{k:02d}" for k in range(1, choreo.n_drones + 1)]
    assert drones["hovertemplate"].startswith("%{customdata}<br>x ")
