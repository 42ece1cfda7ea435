"""The real-time HTML viewer: its compact sampling, its safety content, and playback in a real
headless browser (timing, audio sync, controls, drawing).

The browser tests need Chromium (Debian package ``chromium``) and Playwright's Python package
(``pip install playwright``); they launch ``/usr/bin/chromium`` directly (no ``playwright install``).
With ``CI=true`` a missing browser fails the tests; elsewhere they are skipped.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from swarmchoreo.core.errors import ExportError, OutputExistsError
from swarmchoreo.report.viewer import (
    VIEWER_DIV_ID,
    CloseMark,
    segment_colors,
    viewer_data,
    write_viewer,
)


@pytest.fixture(scope="module")
def choreo(fakes):
    return fakes.make_choreo()


def payload_of(html: str) -> dict:
    match = re.search(r'<script type="application/json" id="swarmchoreo-data">(.*?)</script>', html, re.S)
    assert match is not None
    return json.loads(match.group(1))


def decode_int16(spec: dict, shape: tuple[int, ...]) -> np.ndarray:
    codes = np.frombuffer(base64.b64decode(spec["data"]), dtype="<i2").astype(float).reshape(shape)
    return np.asarray(spec["mid"]) + spec["step"] * codes


def hermite(p: np.ndarray, v: np.ndarray, t0: float, dt: float, t: float) -> np.ndarray:
    """Cubic Hermite interpolation of samples p, v (S, N, 3) at time t (reference written for the test)."""
    k = min(int((t - t0) // dt), p.shape[0] - 2)
    u = (t - t0 - k * dt) / dt
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * p[k] + h10 * dt * v[k] + h01 * p[k + 1] + h11 * dt * v[k + 1]


def min_separation(points: np.ndarray, radii) -> float:
    q = points / np.asarray(radii)
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(q), 1)].min())


def write_song(path: Path, seconds: float, bpm: float = 120.0, rate: int = 22050) -> Path:
    import soundfile as sf

    t = np.arange(int(rate * seconds)) / rate
    y = 0.02 * np.sin(2 * np.pi * 220 * t)
    n = int(0.03 * rate)
    for beat in np.arange(0.0, seconds, 60.0 / bpm):
        k = int(beat * rate)
        seg = slice(k, min(k + n, y.size))
        y[seg] += 0.8 * np.sin(2 * np.pi * 1000 * t[: seg.stop - k]) * np.exp(-t[: seg.stop - k] / 0.008)
    sf.write(str(path), y.astype(np.float32), rate)
    return path


def _external_resources(html: str) -> list[str]:
    """src/href attributes of the page's tags that point anywhere but into the file itself."""
    from html.parser import HTMLParser

    found: list[str] = []

    class Collect(HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend(f"{tag} {k}={v[:40]}" for k, v in attrs
                         if k in ("src", "href") and v and not v.startswith("data:"))

    Collect().feed(html)
    return found


# -- the compact representation ---------------------------------------------------------------------------
def test_samples_reproduce_the_motion_within_a_millimetre(choreo, tmp_path):
    html = write_viewer(choreo, tmp_path / "v.html").read_text(encoding="utf-8")
    doc = payload_of(html)
    n, s = doc["n"], doc["samples"]
    assert n == choreo.n_drones and doc["t0"] == 0.0 and doc["t1"] == 12.0
    assert s == 121 and doc["dt"] == pytest.approx(0.1)
    pos = decode_int16(doc["pos"], (s, n, 3))
    vel = decode_int16(doc["vel"], (s, n, 3))
    rng = np.random.default_rng(1)
    # the stand-in switches from wave to rotation with a velocity jump at 6 s: stay off that interval
    times = np.concatenate([rng.uniform(0.0, 5.9, 40), rng.uniform(6.1, 12.0, 40)])
    for t in times:
        got = hermite(pos, vel, doc["t0"], doc["dt"], float(t))
        np.testing.assert_allclose(got, choreo.evaluate(np.array([t]))[0], atol=1e-3)
    # the stored names and segments
    assert doc["names"][0] == "cf01" and doc["names"][-1] == "cf16"
    assert [(g["name"], g["start"], g["end"]) for g in doc["segments"]] == [("wave-1", 0.0, 6.0), ("spin-2", 6.0, 12.0)]


def test_closest_pair_per_sample_is_the_true_one(fakes):
    choreo = fakes.make_choreo(z_amplitude=0.9, radii=(0.45, 0.45, 0.9))
    data = viewer_data(choreo)
    for k in (0, 13, 40, 77, 119):
        pts = choreo.evaluate(np.array([data.times[k]]))[0]
        expected = min_separation(pts, choreo.collision.radii)
        assert data.separation[k] == pytest.approx(expected, rel=1e-9)
        i, j = data.pairs[k]
        scaled = (pts[i] - pts[j]) / np.asarray(choreo.collision.radii)
        assert np.linalg.norm(scaled) == pytest.approx(expected, rel=1e-9)


def test_sampling_keeps_to_the_budget_for_big_swarms(fakes):
    big = fakes.make_choreo(32, 32, size=9.0, radii=(0.1, 0.1, 0.3), seg_seconds=60.0)  # 1024 drones, 120 s
    data = viewer_data(big, sample_budget=100_000)
    assert data.n_samples == 100_000 // 1024
    assert data.times[0] == 0.0 and data.times[-1] == 120.0
    np.testing.assert_allclose(np.diff(data.times), 120.0 / (data.n_samples - 1))
    small = viewer_data(big, sample_rate=0.5)
    assert small.n_samples == 61


def test_the_floor_pads_and_the_box_are_the_shows(fakes):
    choreo = fakes.make_choreo()
    assert viewer_data(choreo).payload["pads"] is None  # no home positions: no pads
    home = np.column_stack([np.linspace(-1.0, 1.0, 16), np.zeros(16), np.zeros(16)])
    choreo.home = home
    doc = viewer_data(choreo).payload
    np.testing.assert_allclose(doc["pads"], home, atol=5e-4)  # millimetres
    assert doc["box"] == {"min": list(choreo.limits.lower), "max": list(choreo.limits.upper)}


def test_segment_colours_are_distinct_for_many_segments():
    for count in (2, 10, 13, 40):
        colours = segment_colors(count)
        assert len(colours) == count and len(set(colours)) == count
        rgb = np.array([[int(c[k:k + 2], 16) for k in (1, 3, 5)] for c in colours])
        # neighbours on the timeline are far apart in colour
        assert np.all(np.abs(np.diff(rgb, axis=0)).sum(axis=1) > 60)


def test_marks_the_proof_minimum_below_one_and_the_given_marks(choreo):
    proof = SimpleNamespace(min_separation=0.82, closest=(2, 13, 8.25))
    flown = CloseMark(time=3.5, drones=("cf05", "cf06"), separation=0.95, source="flown")
    data = viewer_data(choreo, report=proof, marks=[flown])
    assert data.marks == (flown, CloseMark(time=8.25, drones=("cf03", "cf14"), separation=0.82, source="proven"))
    assert [m["indices"] for m in data.payload["marks"]] == [[4, 5], [2, 13]]
    safe_proof = SimpleNamespace(min_separation=1.4, closest=(2, 13, 8.25))
    assert viewer_data(choreo, report=safe_proof).marks == ()
    with pytest.raises(ExportError, match="cf99"):
        viewer_data(choreo, marks=[CloseMark(time=1.0, drones=("cf01", "cf99"), separation=0.5, source="flown")])
    with pytest.raises(ExportError, match="source"):
        CloseMark(time=1.0, drones=("cf01", "cf02"), separation=0.5, source="guessed")  # type: ignore[arg-type]
    with pytest.raises(ExportError, match="finite"):
        CloseMark(time=float("nan"), drones=("cf01", "cf02"), separation=0.5, source="flown")


def test_write_viewer_is_self_contained_and_small(choreo, tmp_path):
    out = write_viewer(choreo, tmp_path / "v" / "viewer.html")
    html = out.read_text(encoding="utf-8")
    assert html.lstrip().lower().startswith("<!doctype html>")
    assert _external_resources(html) == []
    assert "window.swarmchoreoViewer" in html and VIEWER_DIV_ID in html
    assert "plotly" not in html.lower()
    assert out.stat().st_size < 150_000
    assert sorted(p.name for p in out.parent.iterdir()) == ["viewer.html"]
    with pytest.raises(OutputExistsError):
        write_viewer(choreo, out, overwrite=False)
    with pytest.raises(ExportError, match="color_by"):
        write_viewer(choreo, tmp_path / "x.html", color_by="altitude")  # type: ignore[arg-type]
    assert not (tmp_path / "x.html").exists()


def test_write_viewer_escapes_names(fakes, choreo, tmp_path):
    hostile = fakes.FakeChoreography([p.replace(name="x</script><b>") for p in choreo.primitives], limits=choreo.limits,
                                     collision=choreo.collision, name="<i>show</i>")
    html = write_viewer(hostile, tmp_path / "v.html").read_text(encoding="utf-8")
    assert "</script><b>" not in html and "<i>show" not in html
    assert payload_of(html)["segments"][0]["name"] == "x</script><b>"


def test_the_song_is_embedded_compressed(choreo, tmp_path):
    song = write_song(tmp_path / "song.wav", 14.0)
    html = write_viewer(choreo, tmp_path / "v.html", music=SimpleNamespace(path=song, offset=0.5)).read_text()
    match = re.search(r'<audio id="song"[^>]*src="data:audio/ogg;base64,([A-Za-z0-9+/=]+)"', html)
    assert match is not None
    ogg = base64.b64decode(match.group(1))
    assert ogg[:4] == b"OggS" and len(ogg) < song.stat().st_size / 3
    audio = payload_of(html)["audio"]
    assert audio["offset"] == 0.5 and audio["file"] == "song.wav"
    assert audio["duration"] == pytest.approx(14.0, abs=0.01)


def test_a_five_minute_song_is_compressed_for_the_viewer(tmp_path):
    import soundfile as sf

    from swarmchoreo.music import viewer_audio

    rate = 8000
    t = np.arange(rate * 320) / rate
    path = tmp_path / "long.flac"
    sf.write(str(path), (0.3 * np.sin(2 * np.pi * 330 * t) * (1 + np.sin(2 * np.pi * 2 * t))).astype(np.float32), rate)
    song = viewer_audio(path)  # one long Vorbis write used to crash libsndfile
    assert song.mime == "audio/ogg" and song.data[:4] == b"OggS"
    assert song.duration == pytest.approx(320.0, abs=0.01)
    assert len(song.data) < 3_000_000


def test_a_bad_song_is_an_error_naming_the_file(choreo, tmp_path):
    from swarmchoreo.music import AudioError

    bad = tmp_path / "noise.wav"
    bad.write_bytes(b"RIFF....WAVEjunk")
    with pytest.raises(AudioError, match=r"noise\.wav"):
        write_viewer(choreo, tmp_path / "v.html", music=SimpleNamespace(path=bad, offset=0.0))
    assert not (tmp_path / "v.html").exists()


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


def _pixels_near(img: np.ndarray, rgb: tuple[int, ...], tol: int = 40) -> int:
    diff = np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1)
    return int(np.count_nonzero(diff <= tol))


def _screenshot(page, path: Path, selector: str = "#view") -> np.ndarray:
    from matplotlib.image import imread

    page.locator(selector).screenshot(path=str(path))
    return (np.asarray(imread(path))[..., :3] * 255).round().astype(int)


def _rgb(colour: str) -> tuple[int, int, int]:
    return int(colour[1:3], 16), int(colour[3:5], 16), int(colour[5:7], 16)


ADVANCE = """async (seconds) => {
  const v = window.swarmchoreoViewer;
  const w0 = performance.now(), s0 = v.time;
  await new Promise(r => setTimeout(r, seconds * 1000));
  return [(performance.now() - w0) / 1000, v.time - s0, v.fps];
}"""


@pytest.mark.browser
def test_viewer_plays_in_real_time_at_every_speed(browser_context, choreo, tmp_path):
    out = write_viewer(choreo, tmp_path / "viewer.html")
    page, problems = _open(browser_context, out)
    api = "window.swarmchoreoViewer"
    assert page.evaluate(f"[{api}.time, {api}.duration, {api}.playing, {api}.speed]") == [0, 12, False, 1]
    assert page.evaluate(f"{api}.drones") == [f"cf{k:02d}" for k in range(1, 17)]
    assert page.evaluate(f"{api}.audio") is None

    page.click("#play")
    wall, advanced, fps = page.evaluate(ADVANCE, 3.0)
    assert page.evaluate(f"{api}.playing") is True
    assert advanced == pytest.approx(wall, rel=0.10), "show time must follow wall time at speed 1"
    assert fps > 15

    page.keyboard.press("Space")  # pause
    assert page.evaluate(f"{api}.playing") is False
    paused_at = page.evaluate(f"{api}.time")
    page.wait_for_timeout(400)
    assert page.evaluate(f"{api}.time") == paused_at
    assert page.locator("#play").text_content() == "Play"

    page.select_option("#speed", "2")
    page.evaluate(f"{api}.seek(1.0)")
    page.keyboard.press("Space")
    wall, advanced, _ = page.evaluate(ADVANCE, 2.0)
    assert advanced == pytest.approx(2 * wall, rel=0.10)
    page.evaluate(f"{api}.pause()")
    page.evaluate(f"{api}.speed = 0.25")
    page.evaluate(f"{api}.play()")
    wall, advanced, _ = page.evaluate(ADVANCE, 2.0)
    assert advanced == pytest.approx(0.25 * wall, rel=0.10)
    page.evaluate(f"{api}.pause()")
    with pytest.raises(Exception, match="speed"):
        page.evaluate(f"{api}.speed = 8")

    # jump to a segment; the end stops playback
    page.select_option("#segment", "1")
    assert page.evaluate(f"{api}.time") == 6.0
    page.evaluate(f"{api}.speed = 4; {api}.seek(11.5); {api}.play()")
    page.wait_for_function(f"{api}.playing === false", timeout=10_000)
    assert page.evaluate(f"{api}.time") == 12.0
    assert problems == []
    page.close()


@pytest.mark.browser
def test_the_song_plays_in_sync_at_every_speed(browser_context, choreo, tmp_path):
    song = write_song(tmp_path / "song.wav", 20.0)
    out = write_viewer(choreo, tmp_path / "viewer.html", music=SimpleNamespace(path=song, offset=0.5))
    page, problems = _open(browser_context, out)
    api = "window.swarmchoreoViewer"
    page.wait_for_function(f"{api}.audio.readyState >= 3", timeout=30_000)
    drift = f"Math.abs({api}.audio.currentTime - ({api}.time + {api}.offset))"
    page.click("#play")  # a person's click: the browser lets the song play
    page.wait_for_timeout(500)
    for speed in (1, 2, 0.5):
        page.evaluate(f"{api}.speed = {speed}")
        page.wait_for_timeout(300)
        drifts = []
        for _ in range(12):
            page.wait_for_timeout(150)
            state = page.evaluate(f"[{drift}, {api}.audio.paused, {api}.audio.playbackRate]")
            assert state[1] is False and state[2] == speed
            drifts.append(state[0])
        # In sync: the typical reading within 50 ms. A song that the loaded machine starves for a moment
        # falls behind until the viewer re-anchors to it (one reading of 55-109 ms at speed 2 in a busy
        # test run); never beyond the 0.25 s at which the viewer re-seeks the song.
        typical, worst = float(np.median(drifts)), max(drifts)
        assert typical < 0.05, f"song and show drift {1000 * typical:.0f} ms apart at speed {speed}"
        assert worst < 0.25, f"song and show drift {1000 * worst:.0f} ms apart at speed {speed} at worst"
    wall, advanced, _ = page.evaluate(ADVANCE, 1.5)
    assert advanced == pytest.approx(0.5 * wall, rel=0.10)
    page.evaluate(f"{api}.pause()")
    assert page.evaluate(f"{api}.audio.paused") is True
    page.evaluate(f"{api}.seek(7.25)")
    assert page.evaluate(drift) < 0.01  # a scrub moves the song too
    assert problems == []
    page.close()


@pytest.mark.browser
def test_positions_closest_pair_and_drawing(fakes, browser_context, tmp_path):
    choreo = fakes.make_choreo(z_amplitude=0.9, radii=(0.45, 0.45, 0.9))
    mark = CloseMark(time=4.0, drones=("cf06", "cf07"), separation=0.9, source="flown")
    out = write_viewer(choreo, tmp_path / "viewer.html", marks=[mark])
    page, problems = _open(browser_context, out)
    api = "window.swarmchoreoViewer"
    for t in (2.37, 8.61):
        page.evaluate(f"{api}.seek({t})")
        expected = choreo.evaluate(np.array([t]))[0]
        got = page.evaluate(f"{api}.position('cf06')")
        np.testing.assert_allclose(got, expected[5], atol=2e-3)
        pair = page.evaluate(f"{api}.closestPair()")
        assert pair["separation"] == pytest.approx(min_separation(expected, choreo.collision.radii), abs=2e-3)
        assert all(name in page.evaluate(f"{api}.drones") for name in pair["names"])
    assert page.evaluate(f"{api}.marks") == [{"time": 4.0, "drones": ["cf06", "cf07"], "separation": 0.9,
                                              "source": "flown"}]

    colours = [s["color"] for s in page.evaluate(f"{api}.segments")]
    page.evaluate(f"{api}.seek(2.0)")
    page.wait_for_timeout(200)
    img = _screenshot(page, tmp_path / "wave.png")
    assert _pixels_near(img, _rgb(colours[0]), 30) > 16 * 30, "the drones (segment 1 colour) are not drawn"
    page.evaluate(f"{api}.seek(9.0)")
    page.wait_for_timeout(200)
    img = _screenshot(page, tmp_path / "spin.png")
    assert _pixels_near(img, _rgb(colours[1]), 30) > 16 * 30, "the drones (segment 2 colour) are not drawn"
    assert page.locator("#info").text_content() == "spin-2"

    # names: hover one drone, then show them all
    x, y = page.evaluate(f"{api}.project('cf11')")
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + x, box["y"] + y)
    page.wait_for_function(f"{api}.hovered === 'cf11'", timeout=5_000)
    assert page.locator("#hover").text_content().startswith("cf11")
    page.mouse.move(box["x"] + 3, box["y"] + 3)
    dark_before = np.count_nonzero(np.all(_screenshot(page, tmp_path / "a.png") < 110, axis=-1))
    page.check("#opt-names")
    page.wait_for_timeout(200)
    dark_after = np.count_nonzero(np.all(_screenshot(page, tmp_path / "b.png") < 110, axis=-1))
    assert dark_after > dark_before + 16 * 15, "the names are not drawn"

    # camera presets show different views
    page.evaluate(f"{api}.setCamera('top')")
    page.wait_for_timeout(200)
    top = _screenshot(page, tmp_path / "top.png")
    page.click("#cam-side")
    page.wait_for_timeout(200)
    side = _screenshot(page, tmp_path / "side.png")
    assert page.evaluate(f"{api}.camera") == "side"
    assert np.abs(top - side).sum() > 1e5

    # the mark: listed, and a click jumps to it
    page.locator("#marks li").first.click()
    assert page.evaluate(f"{api}.time") == 4.0
    assert page.locator("#marks li").first.text_content().startswith("4.00 s  cf06-cf07  0.900 (flown)")
    strip = _screenshot(page, tmp_path / "strip.png", "#strip")
    for colour in colours:
        assert _pixels_near(strip, _rgb(colour), 12) > 200, "the timeline strip shows every segment"
    assert problems == []
    page.close()


def test_segments_whose_command_keeps_part_of_the_correction_are_marked(choreo) -> None:
    from swarmchoreo.choreography.proof import CorrectionGivenUp

    first = choreo.segments[0]
    given = CorrectionGivenUp(first.name, first.kind, first.start, first.end, 0.5, ("thrust",), 0.02)
    report = SimpleNamespace(command=SimpleNamespace(given_up=(given,)), min_separation=2.0, closest=None, flown=None)
    segments = viewer_data(choreo, report=report).payload["segments"]
    assert segments[0]["kept"] == 0.5 and all(s["kept"] == 1.0 for s in segments[1:])
