"""The viewer and the music: beat alignment on synthetic songs, viewer sizes, and the frame rate and
real-time factor of the viewer in headless Chromium (prints tables; not a test).

1. Beat alignment. Synthetic songs with known beats (``swarmchoreo.music.synth``: steady drums at
   90-150 bpm, a tempo change, a quiet intro, syncopated drums; generated, not downloaded) carry a
   show of 8-beat waves and 4-beat transitions (``music: {file: ...}``, beats found in the audio).
   Printed: the p95 and worst distance of the show's segment boundaries from the true beats, and the
   tempo error (the song's tempo against the true one; for the tempo change, the local tempo of
   each half).
2. Viewer size: the built-in show (planned as ``make demo`` does) with a synthetic song of its
   length, and a 1000-drone, 5-minute stand-in show (five 60 s primitives of a 25 x 40 grid).
3. Playback in headless Chromium (software rendering, ``--disable-gpu``) at 25, 200 and 1000
   drones: frames drawn per second and show seconds per wall second over 3 s of Play at speed 1.

Usage: ``.venv/bin/python bench/viewer.py [--quick] [--json out.json]`` (``--quick`` skips the
built-in show's planning and uses fewer songs).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import swarmchoreo as sc
from swarmchoreo.primitives.layouts import grid

SONGS = [("steady", 90.0, None), ("steady", 110.0, None), ("steady", 130.0, None), ("steady", 150.0, None),
         ("tempo-change", 100.0, 125.0), ("quiet-intro", 120.0, None), ("syncopated", 124.0, None)]


class StandIn:
    """A piecewise choreography of motion primitives (what the viewer reads: evaluate, segments, ...)."""

    def __init__(self, primitives: list[Any], limits: Any, collision: Any, name: str) -> None:
        self.primitives = primitives
        self.n_drones = primitives[0].n_drones
        self.start, self.end = primitives[0].start, primitives[-1].end
        self.segments = tuple(type("Seg", (), {"name": p.name, "kind": "primitive", "start": p.start, "end": p.end})()
                              for p in primitives)
        self.limits, self.collision, self.name = limits, collision, name

    def evaluate(self, t: Any, derivative: int = 0) -> np.ndarray:
        tt = np.asarray(t, dtype=float)
        idx = np.searchsorted(np.array([p.start for p in self.primitives[1:]]), tt, side="right")
        out = np.empty((tt.size, self.n_drones, 3))
        for k, p in enumerate(self.primitives):
            mask = idx == k
            if mask.any():
                out[mask] = p.evaluate(tt[mask], derivative=derivative)
        return out


def stand_in(rows: int, cols: int, *, seconds: float, pieces: int) -> StandIn:
    spacing = 0.5
    size = (spacing * (cols - 1), spacing * (rows - 1))
    centre = (0.0, 0.0, 2.0)
    pts = grid(rows, cols, size=size, center=centre)
    prims = []
    length = seconds / pieces
    for k in range(pieces):
        a, b = k * length, (k + 1) * length
        if k % 2 == 0:
            prims.append(sc.surface_wave(pts, size=size, origin=(-size[0] / 2, -size[1] / 2),
                                         modes=[sc.WaveMode((1, 2), sin_amplitude=(0.0, 0.0, 0.6))],
                                         frequencies=[2 * math.pi * 0.25], start=a, end=b, name=f"wave-{k + 1}"))
        else:
            prims.append(sc.rigid_rotation(pts - np.array(centre), origin=centre, angular_rate=2 * math.pi / 30,
                                           start=a, end=b, name=f"spin-{k + 1}"))
    half = max(size) / 2 + 1.0
    limits = sc.Limits(box_min=(-half, -half, 0.0), box_max=(half, half, 4.0), max_velocity=4.0,
                       max_acceleration=10.0)
    return StandIn(prims, limits, sc.Ellipsoid((0.12, 0.12, 0.3)), f"stand-in-{rows * cols}")


def write_song(path: Path, kind: str, bpm: float, seconds: float, after: float | None = None) -> Any:
    import soundfile as sf

    from swarmchoreo.music.synth import synthetic_song

    song = synthetic_song(kind, bpm=bpm, seconds=seconds, bpm_after=after, seed=11)  # type: ignore[arg-type]
    sf.write(str(path), song.samples, song.rate)
    return song


SHOW = """version: 1
drones: 4
music: {{file: {song}}}
space: {{min: [-3, -3, 0], max: [3, 3, 3]}}
collision: {{radii: [0.14, 0.14, 0.35]}}
limits: {{max_velocity: 3.0, max_acceleration: 12.0}}
sequence:
{entries}"""


def beat_alignment(songs: list[tuple[str, float, float | None]], folder: Path) -> list[dict[str, Any]]:
    from swarmchoreo.show import load_show

    rows = []
    for kind, bpm, after in songs:
        song_path = folder / f"{kind}-{bpm:g}.wav"
        song = write_song(song_path, kind, bpm, 40.0, after)
        wave = ("  - wave: {{name: w{k}, duration_beats: 8, layout: {{type: grid, rows: 2, cols: 2, size: [2, 2], "
                "center: [0, 0, 1.2]}}, modes: [{{mu: [1, 1], sin: [0, 0, 0.2], frequency: {{beats: 4}}}}]}}\n")
        count = int((song.beats[-1] - song.beats[0] - 2.0) / (12 * 60 / min(bpm, after or bpm)))
        entries = "".join(wave.format(k=k) + ("  - transition: {duration_beats: 4}\n" if k < count - 1 else "")
                          for k in range(count))
        show_path = folder / f"{kind}-{bpm:g}.yaml"
        show_path.write_text(SHOW.format(song=song_path.name, entries=entries))
        started = time.perf_counter()
        show = load_show(show_path)
        elapsed = time.perf_counter() - started
        ends = np.array([s.end for s in show.timeline()])
        err = np.min(np.abs(ends[:, None] - song.beats[None, :]), axis=1)
        assert show.music is not None
        if kind == "tempo-change":
            switch = song.beats[int(np.argmax(np.diff(song.beats) < 60.0 / bpm - 1e-6)) + 1]
            tempo_err = max(abs(show.music.grid.local_tempo(0.0, switch - 0.1) / bpm - 1),
                            abs(show.music.grid.local_tempo(switch + 0.1, 40.0) / float(after or bpm) - 1))
        else:
            tempo_err = abs(show.music.tempo / bpm - 1)
        rows.append({"song": f"{kind} {bpm:g}" + (f"->{after:g}" if after else ""), "boundaries": int(ends.size),
                     "p95_ms": 1000 * float(np.percentile(err, 95)), "max_ms": 1000 * float(err.max()),
                     "tempo_error_pct": 100 * tempo_err, "seconds": elapsed})
    return rows


def playback(page: Any, seconds: float = 3.0) -> tuple[float, float]:
    page.click("#play")
    page.wait_for_timeout(300)
    wall, advanced, fps = page.evaluate("""async (s) => { const v = window.swarmchoreoViewer;
      const w0 = performance.now(), t0 = v.time; await new Promise(r => setTimeout(r, s * 1000));
      return [(performance.now() - w0) / 1000, v.time - t0, v.fps]; }""", seconds)
    page.evaluate("window.swarmchoreoViewer.pause()")
    return float(fps), float(advanced / wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer songs, no built-in show")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args()
    from swarmchoreo.report.viewer import write_viewer

    folder = Path(tempfile.mkdtemp(prefix="swarmchoreo-bench-viewer-"))
    results: dict[str, Any] = {}
    try:
        songs = [*SONGS[::2], SONGS[4]] if args.quick else SONGS
        songs = list(dict.fromkeys(songs))
        rows = beat_alignment(songs, folder)
        print("beat alignment (segment boundaries against the true beats; tempo against the true tempo)")
        print(f"{'song':26s} {'bounds':>6s} {'p95 ms':>7s} {'max ms':>7s} {'tempo %':>8s} {'load s':>7s}")
        for r in rows:
            print(f"{r['song']:26s} {r['boundaries']:6d} {r['p95_ms']:7.2f} {r['max_ms']:7.2f} "
                  f"{r['tempo_error_pct']:8.4f} {r['seconds']:7.1f}")
        results["beats"] = rows

        sizes: list[dict[str, Any]] = []
        from types import SimpleNamespace

        if not args.quick:
            from importlib import resources

            from swarmchoreo.workflows import plan_and_prove
            from swarmchoreo.workflows.plan import builtin_show_path

            with resources.as_file(builtin_show_path()) as show_path:
                planned = plan_and_prove(show_path)
            choreo = planned.choreography
            song = folder / "builtin-song.wav"
            write_song(song, "steady", 120.0, float(choreo.duration) + 1.0)
            out = write_viewer(choreo, folder / "builtin.html", report=planned.report,
                               music=SimpleNamespace(path=song, offset=0.0))
            sizes.append({"show": f"built-in ({choreo.n_drones} drones, {choreo.duration:.0f} s, with its song)",
                          "mb": out.stat().st_size / 1e6, "path": out})
        big = stand_in(25, 40, seconds=300.0, pieces=5)
        song = folder / "big-song.wav"
        write_song(song, "steady", 120.0, 301.0)
        started = time.perf_counter()
        out = write_viewer(big, folder / "big.html", music=SimpleNamespace(path=song, offset=0.0))
        sizes.append({"show": "stand-in (1000 drones, 300 s, with a song)", "mb": out.stat().st_size / 1e6,
                      "path": out, "write_s": time.perf_counter() - started})
        print("\nviewer size")
        for s in sizes:
            print(f"  {s['show']:52s} {s['mb']:6.2f} MB")

        print("\nplayback in headless Chromium (software rendering), 3 s of Play at speed 1")
        print(f"{'drones':>7s} {'fps':>6s} {'real-time factor':>17s}")
        from playwright.sync_api import sync_playwright

        views = [(25, folder / "v25.html", stand_in(5, 5, seconds=60, pieces=3)),
                 (200, folder / "v200.html", stand_in(10, 20, seconds=60, pieces=3)),
                 (1000, folder / "big.html", None)]
        play_rows = []
        profile = tempfile.mkdtemp(prefix="swarmchoreo-chromium-")
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile, executable_path=shutil.which("chromium") or "/usr/bin/chromium", headless=True,
                args=["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run"],
                viewport={"width": 1200, "height": 800})
            for n, path, show in views:
                if show is not None:
                    write_viewer(show, path)
                page = context.new_page()
                page.goto(path.resolve().as_uri())
                page.wait_for_function("window.swarmchoreoViewer !== undefined", timeout=120_000)
                fps, factor = playback(page)
                play_rows.append({"drones": n, "fps": fps, "real_time_factor": factor})
                print(f"{n:7d} {fps:6.1f} {factor:17.3f}")
                page.close()
            context.close()
        shutil.rmtree(profile, ignore_errors=True)
        results["sizes"] = [{k: v for k, v in s.items() if k != "path"} for s in sizes]
        results["playback"] = play_rows
        if args.json is not None:
            args.json.write_text(json.dumps(results, indent=2) + "\n")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
