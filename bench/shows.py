#!/usr/bin/env python
"""Shows a new user writes: seeded, diverse show files planned with the defaults, as a user would.

The benchmark of ``bench/transitions.py`` draws primitive pairs the developers designed; this one
writes whole show files of the kind a new user writes after reading ``docs/show-format.md`` and runs
the command line on them as a black box, the way that user would:

1. **Generate** show ``k`` of ``--seed S`` from ``numpy.random.default_rng(SeedSequence(S,
   spawn_key=(k,)))`` (any show can be re-created alone: ``--only K``): 9-``--max-drones`` drones
   (log-uniform), 2-5 primitives of every kind of the format (waves of every mode shape: any
   ``mu``, sin / cos / both, vertical and lateral amplitudes, frequencies per mode or a wave
   ``speed``, a default, centred or placed ``surface``; rigid rotations, some tilted by ``tilt_deg``
   or an ``orientation``, either spin direction; Fourier primitives with uniform, per-drone and
   phase-stepped modes, explicit centres, or none: a static formation) on every layout of the
   format (grid, radial, ring, disc, sphere, helix_on_cone, helix_on_cylinder, points), with
   transitions of 3-6 s, ``home: auto`` or a home grid, takeoff and landing. Timing in seconds,
   with a ``tempo`` (durations in beats, frequencies in beats, sometimes) or set to a synthesized
   song (``swarmchoreo.music.synth``, written as a WAV next to the show file; beats found in the
   audio or, for a click-perfect track, ``bpm``; durations in bars or beats). Frequencies in
   ``hz``, ``beats`` or ``rad_s``. Limits drawn from a realistic range: ``max_velocity`` 2-4 m/s,
   ``max_acceleration`` 6-12 m/s^2, sometimes ``max_tilt_deg`` 25-45, sometimes ``max_thrust``
   0.38-0.50 N (with ``mass`` 0.031-0.037 kg or the default 0.034). Collision radii of the
   paper's simulation (0.14, 0.14, 0.35) m or experiment (0.28, 0.28, 0.85) m; the layouts are
   spaced 1.8-3.7 horizontal radii apart and scaled up until their separation (sampled over a turn
   for tilted rotations) is 1.15-1.6 ellipsoid units; a quarter of the waves and Fourier
   primitives sit up to 1.5 m off the middle. Amplitudes and rates are chosen like a user with a
   rough feel for the limits: a rough peak-speed, peak-acceleration and upward-acceleration estimate
   (the thrust above hovering: ``max_thrust``, else the README's vehicle, 1.25 times its weight) at
   30-100 % of them, one primitive in ten up to 40 % over. The flight ``space`` fits the layouts'
   swept extents (and the home grid) with a 0.3-1 m margin, rounded out to 0.5 m.
2. **Check** each show with ``swarmchoreo check --json``: a show with an unsafe primitive (exit 3)
   is discarded and counted by the check's verdict (the kinds of its violations); exit 2 is a
   generator bug (or, with ``--duration-auto``, the format refusing ``duration: auto``).
3. **Plan** each kept show with the defaults: ``swarmchoreo plan SHOW -o DIR --workers 1`` in a
   subprocess (one at a time; ``--timeout`` per show, counted as a failure), and classify: proven and
   flown safe (exit 0); refused (exit 3: the first lines of its message, and whether the message
   names a concrete way out, such as a duration, a limit value or a spacing: a regular expression on
   the text, only for this statistic); invalid (exit 2); other (exit 1, a crash, a timeout).

Printed: shows generated and kept, the discards by reason, the share proven and flown safe, the
share refused with a way out, median and p95 planning time (wall time of the ``plan`` subprocess),
and, where the plan directory's ``safety.json`` records the share of the sync correction kept, its
median and worst ("n/a" while no such field exists); ``--verbose`` adds a line per show.

    .venv/bin/python bench/shows.py --shows 12 --seed 0
    .venv/bin/python bench/shows.py --shows 50 --seed 0 --out bench/out/shows --json bench/out/shows.json
    .venv/bin/python bench/shows.py --shows 20 --duration-auto       # transitions `duration: auto`

It prints figures; it is a benchmark, not a timed test.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

RADII = {"sim": (0.14, 0.14, 0.35), "exp": (0.28, 0.28, 0.85)}
"""The paper's collision radii (m): its simulation and its flight experiments."""

G = 9.81
DEFAULT_MASS = 0.034  # the format's default mass (kg) when a show gives max_thrust without mass
VEHICLE_THRUST_TO_WEIGHT = 1.25  # the README's command envelope: the weakest drone lifts 1.25 times its weight
MIN_DRONES = 9
MAX_DRONES = 100

KINDS = ("wave", "rotation", "fourier")
LAYOUTS_FOR = {
    "wave": ("grid", "radial", "ring", "disc", "points"),
    "rotation": ("ring", "disc", "radial", "grid", "sphere", "helix_on_cone", "helix_on_cylinder", "points"),
    "fourier": ("ring", "disc", "grid", "radial", "sphere", "helix_on_cylinder", "points"),
}
LINEAR_KEYS = ("size", "radius", "base_radius", "height")  # layout parameters that scale its spacing
SONG_KINDS = ("steady", "syncopated", "click", "tempo-change")


# == YAML text ======================================================================================
def num(x: float | int, digits: int = 4) -> str:
    """A number as a user types it: integers as integers, floats with at most ``digits`` decimals."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | np.integer):
        return str(int(x))
    v = round(float(x), digits)
    if v == 0:
        return "0"
    return f"{v:.{digits}f}".rstrip("0").rstrip(".")


PLAIN = re.compile(r"[A-Za-z][A-Za-z0-9_.-]*")


def flow(v: Any) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {flow(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(flow(x) for x in v) + "]"
    if isinstance(v, str):
        return v if PLAIN.fullmatch(v) else json.dumps(v)
    return num(v)


def emit(d: dict[str, Any], indent: int = 0, width: int = 110) -> list[str]:
    """Block YAML of a mapping: short values in flow style, long ones as nested blocks."""
    pad = " " * indent
    lines: list[str] = []
    for key, value in d.items():
        text = flow(value)
        if not isinstance(value, dict | list) or indent + len(key) + 2 + len(text) <= width:
            lines.append(f"{pad}{key}: {text}")
        elif isinstance(value, dict):
            lines.append(f"{pad}{key}:")
            lines.extend(emit(value, indent + 2, width))
        else:
            lines.append(f"{pad}{key}:")
            for item in value:
                item_text = flow(item)
                single = isinstance(item, dict) and len(item) == 1
                if not isinstance(item, dict) or (not single and indent + 4 + len(item_text) <= width):
                    lines.append(f"{pad}  - {item_text}")
                else:
                    sub = emit(item, indent + 4, width)
                    sub[0] = f"{pad}  - {sub[0].lstrip()}"
                    lines.extend(sub)
    return lines


# == drawing helpers ================================================================================
def r2(x: float, step: float = 0.01) -> float:
    return round(round(x / step) * step, 6)


def up(x: float, step: float = 0.01) -> float:
    return round(math.ceil(x / step - 1e-9) * step, 6)


def down(x: float, step: float = 0.01) -> float:
    return round(math.floor(x / step + 1e-9) * step, 6)


def grid_shapes(n: int) -> list[tuple[int, int]]:
    """(rows, cols) with rows * cols = n, 2 <= rows <= cols <= 3 rows."""
    return [(r, n // r) for r in range(2, math.isqrt(n) + 1) if n % r == 0 and n // r <= 3 * r]


def radial_size(rings: int, per_ring: int, spacing: float) -> float:
    """Radius of a radial layout whose rings are ``spacing`` apart and whose inner ring's neighbours too."""
    return rings * max(spacing, spacing / (2 * math.sin(math.pi / per_ring)))


def radial_shapes(n: int) -> list[tuple[int, int, bool]]:
    """(rings, per_ring, with_center) with rings * per_ring + with_center = n, 1-6 rings of 5-16, at most
    1.6 times as wide as a disc of the same spacing (every ring holds the same count, so many per ring
    spread the outer rings far apart)."""
    out = []
    for rings in range(1, 7):
        for with_center in (True, False):
            rest = n - int(with_center)
            if rest % rings == 0 and 5 <= rest // rings <= 16 and \
                    radial_size(rings, rest // rings, 1.0) <= 1.6 * 1.1 * math.sqrt(n / math.pi):
                out.append((rings, rest // rings, with_center))
    return out


def rot_z(phi: float) -> Array:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rodrigues(axis: Any, angle: float) -> Array:
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx)


def min_separation(points: Array, radii: tuple[float, float, float], frames: list[Array] | None = None) -> float:
    """Smallest ellipsoid separation of the points, over the frames (rotation matrices) given."""
    from scipy.spatial.distance import pdist

    if len(points) < 2:
        return math.inf
    best = math.inf
    for q in frames or [np.eye(3)]:
        best = min(best, float(pdist((points @ q.T) / np.asarray(radii)).min()))
    return best


@dataclass
class Layout:
    """A layout as the show file spells it: ``type`` and its keys; ``center`` kept apart; ``rel`` the
    explicit points of a ``points`` layout relative to ``center``."""

    type: str
    params: dict[str, Any]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rel: Array | None = None

    def spec(self) -> dict[str, Any]:
        if self.type == "points":
            assert self.rel is not None
            pts = self.rel + np.asarray(self.center)
            return {"type": "points", "points": [[r2(v) for v in p] for p in pts]}
        return {"type": self.type, **self.params, "center": [r2(v) for v in self.center]}

    def points(self) -> Array:
        """The layout's points, as the show loader builds them."""
        from swarmchoreo.primitives import layouts

        p, c = self.params, tuple(r2(v) for v in self.center)
        if self.type == "grid":
            return layouts.grid(p["rows"], p["cols"], size=tuple(p["size"]), center=c)
        if self.type == "radial":
            return layouts.radial(p["rings"], p["per_ring"], radius=p["radius"], center=c,
                                  with_center=p.get("with_center", True), twist=math.radians(p.get("twist_deg", 0.0)))
        if self.type == "ring":
            return layouts.ring(p["n"], radius=p["radius"], center=c, phase=math.radians(p.get("phase_deg", 0.0)))
        if self.type == "disc":
            return layouts.disc(p["n"], radius=p["radius"], center=c)
        if self.type == "sphere":
            return layouts.sphere(p["n"], radius=p["radius"], center=c)
        if self.type == "helix_on_cone":
            return layouts.helix_on_cone(p["n"], base_radius=p["base_radius"], height=p["height"], turns=p["turns"],
                                         center=c, apex_up=p.get("apex_up", True))
        if self.type == "helix_on_cylinder":
            return layouts.helix_on_cylinder(p["n"], radius=p["radius"], height=p["height"], turns=p["turns"], center=c)
        assert self.rel is not None
        return np.array([[r2(v) for v in q] for q in self.rel + np.asarray(self.center)])

    def scaled(self, factor: float) -> Layout:
        """The layout grown by ``factor`` about its centre (its spacing grows by ``factor``)."""
        params = dict(self.params)
        for key in LINEAR_KEYS:
            if key in params:
                v = params[key]
                params[key] = [up(x * factor) for x in v] if isinstance(v, list) else up(v * factor)
        rel = None if self.rel is None else self.rel * factor
        return Layout(self.type, params, self.center, rel)

    def with_center(self, center: tuple[float, float, float]) -> Layout:
        return Layout(self.type, self.params, tuple(r2(v) for v in center), self.rel)  # type: ignore[arg-type]


def draw_layout(rng: np.random.Generator, ltype: str, n: int, spacing: float, radii: tuple[float, float, float],
                body: bool) -> Layout:
    """A layout of ``n`` points about the origin, neighbours about ``spacing`` apart horizontally (a
    user's rule of thumb; the separation is fixed afterwards by :func:`plausible`)."""
    s = spacing * rng.uniform(1.0, 1.15)
    rz = radii[2]
    if ltype == "grid":
        rows, cols = grid_shapes(n)[rng.integers(len(grid_shapes(n)))]
        if rng.random() < 0.3:
            rows, cols = cols, rows
        sy = s * rng.uniform(1.0, 1.3)
        size = [up((cols - 1) * s, 0.05), up((rows - 1) * sy, 0.05)]
        return Layout("grid", {"rows": rows, "cols": cols, "size": size})
    if ltype == "radial":
        shapes = radial_shapes(n)
        sizes = [radial_size(r, p, s) for r, p, _ in shapes]
        pick = int(np.argmin(sizes)) if rng.random() < 0.6 else int(rng.integers(len(shapes)))
        rings, per, with_center = shapes[pick]
        radius = sizes[pick]
        params: dict[str, Any] = {"rings": rings, "per_ring": per, "radius": up(radius, 0.05)}
        if not with_center:
            params["with_center"] = False
        if rng.random() < 0.4:
            params["twist_deg"] = float(rng.integers(5, 31))
        return Layout("radial", params)
    if ltype == "ring":
        params = {"n": n, "radius": up(s / (2 * math.sin(math.pi / n)), 0.05)}
        if rng.random() < 0.3:
            params["phase_deg"] = float(rng.integers(5, 46))
        return Layout("ring", params)
    if ltype == "disc":
        return Layout("disc", {"n": n, "radius": up(1.1 * s * math.sqrt(n / math.pi), 0.05)})
    if ltype == "sphere":
        return Layout("sphere", {"n": n, "radius": up(1.2 * s * math.sqrt(n / (4 * math.pi)), 0.05)})
    if ltype == "helix_on_cylinder":
        turns = float(rng.choice([1.0, 1.5, 2.0, 2.5, 3.0]))
        height = up(turns * rz * rng.uniform(1.5, 2.2), 0.1)
        radius = up(max(s * (n - 1) / (2 * math.pi * turns), 0.6), 0.05)
        center = (0.0, 0.0, -r2(height / 2)) if body else (0.0, 0.0, 0.0)
        return Layout("helix_on_cylinder", {"n": n, "radius": radius, "height": height, "turns": turns}, center)
    if ltype == "helix_on_cone":  # the paper's Fig. 3: 12 drones, base radius 1.4 m, 1.6 m high, 3 turns
        turns = float(rng.choice([1.5, 2.0, 2.5, 3.0]))
        base = up(1.4 * max(1.0, n / 12) * max(1.0, s / 0.4), 0.05)
        height = up(max(1.6, turns * rz * rng.uniform(1.3, 1.7)), 0.1)  # turns rz apart vertically
        params = {"n": n, "base_radius": base, "height": height, "turns": turns}
        if rng.random() < 0.3:
            params["apex_up"] = False
        return Layout("helix_on_cone", params, (0.0, 0.0, -r2(height / 2)))
    # points: a hand-typed, slightly irregular grid
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    k = np.arange(n)
    xy = np.stack([(k % cols) - (cols - 1) / 2, (k // cols) - (rows - 1) / 2], axis=1) * s
    xy += rng.uniform(-0.12, 0.12, size=xy.shape) * s
    z = rng.uniform(-0.1, 0.1, size=(n, 1)) * rz if rng.random() < 0.3 else np.zeros((n, 1))
    return Layout("points", {}, (0.0, 0.0, 0.0), np.round(np.hstack([xy, z]), 2))


def plausible(layout: Layout, radii: tuple[float, float, float], target: float,
              frames: list[Array] | None = None) -> tuple[Layout, float]:
    """The layout scaled up (never down) until its separation, over ``frames``, is ``target``; and the
    factor used."""
    sep = min_separation(layout.points() - np.asarray(layout.center), radii, frames)
    if sep >= target:
        return layout, 1.0
    factor = target / max(sep, 1e-6)
    return layout.scaled(factor * 1.005), factor


# == frequencies, amplitudes, durations =============================================================
@dataclass
class Timing:
    mode: str  # "seconds" | "tempo" | "music"
    bpm: float | None = None
    meter: int = 4

    @property
    def beats(self) -> bool:
        return self.bpm is not None


def frequency(rng: np.random.Generator, hz: float, timing: Timing, *, slower: bool = True,
              sign: float = 1.0) -> tuple[dict[str, float], float]:
    """A frequency as a user writes it (``hz``, ``beats`` or ``rad_s``) near ``hz`` (never faster when
    ``slower``), and the Hz it means at the nominal tempo."""
    u = rng.random()
    if timing.beats and u < 0.55:
        assert timing.bpm is not None
        cycle = timing.bpm / 60.0 / hz
        if cycle >= 2:
            beats = max(2, 2 ** math.ceil(math.log2(cycle))) if rng.random() < 0.7 else math.ceil(cycle)
        else:
            beats = max(1, math.ceil(cycle))
        return {"beats": sign * beats}, timing.bpm / 60.0 / beats
    if u < 0.8:
        step = 0.01 if hz >= 0.05 else 0.001
        value = max(step, down(hz, step) if slower else r2(hz, step))
        return {"hz": sign * value}, value
    value = max(0.01, down(2 * math.pi * hz, 0.01))
    return {"rad_s": sign * value}, value / (2 * math.pi)


@dataclass(frozen=True)
class Feel:
    """A user's rough feel for the limits: speed (m/s), acceleration (m/s^2) and upward acceleration
    (m/s^2, what the thrust leaves above hovering) the motion may reach."""

    speed: float
    acceleration: float
    upward: float

    def times(self, fv: float, fa: float) -> Feel:
        return Feel(fv * self.speed, fa * self.acceleration, fa * self.upward)


def limit_scale(amplitudes: list[float], vertical: list[float], hz: list[float], feel: Feel) -> float:
    """The factor that brings the rough peak speed and acceleration (sum over modes of amplitude
    times omega, and omega squared; the vertical part alone against the upward allowance) within
    ``feel``."""
    w = [2 * math.pi * f for f in hz]
    speed = sum(a * x for a, x in zip(amplitudes, w, strict=True))
    acc = sum(a * x * x for a, x in zip(amplitudes, w, strict=True))
    up_acc = sum(a * x * x for a, x in zip(vertical, w, strict=True))
    return min(1.0, feel.speed / max(speed, 1e-9), feel.acceleration / max(acc, 1e-9),
               feel.upward / max(up_acc, 1e-9))


def duration(rng: np.random.Generator, seconds: float, timing: Timing, *, step: float = 0.5,
             bars_ok: bool = True, beat_multiple: int = 1) -> tuple[dict[str, Any], float]:
    """A duration near ``seconds`` as a user writes it, and the seconds it means at the nominal tempo."""
    if timing.bpm is not None:
        beat = 60.0 / timing.bpm
        u = rng.random()
        bar = timing.meter * beat
        if timing.mode == "music" and bars_ok and u < 0.45 and round(seconds / bar) >= 1:
            bars = max(1, round(seconds / bar))
            return {"duration_bars": bars}, bars * bar
        if u < 0.85:
            beats = max(beat_multiple, beat_multiple * round(seconds / beat / beat_multiple))
            return {"duration_beats": beats}, beats * beat
    value = max(step, r2(seconds, step))
    return {"duration": value}, value


# == one show =======================================================================================
@dataclass
class GeneratedShow:
    """What :func:`generate_show` wrote: ``path`` (the show file), ``song`` (its WAV or ``None``) and
    what it contains (``kinds``: ``kind/layout`` per primitive; ``features``: format features used)."""

    seed: int
    index: int
    name: str
    path: Path
    song: Path | None
    n_drones: int
    radii: str
    timing: str
    kinds: list[str]
    features: list[str]
    seconds: float  # the show's length at the nominal tempo, s

    @property
    def label(self) -> str:
        return f"{self.seed}:{self.index}"


@dataclass
class _Primitive:
    kind: str
    layout: Layout
    body: dict[str, Any]
    low: Array  # swept extents (3,), m
    high: Array
    features: set[str] = field(default_factory=set)


def _limits(rng: np.random.Generator) -> tuple[dict[str, float], Feel, set[str]]:
    """Limits as a user sets them, what they leave for the motion (a rough bound: the README's
    vehicle lifts 1.25 times its weight when the show names no ``max_thrust``), and the features used."""
    lim: dict[str, float] = {"max_velocity": r2(rng.uniform(2.0, 4.0), 0.1),
                             "max_acceleration": r2(rng.uniform(6.0, 12.0), 0.5)}
    a_eff = lim["max_acceleration"]
    feats = set()
    if rng.random() < 0.5:
        lim["max_tilt_deg"] = float(rng.integers(25, 46))
        a_eff = min(a_eff, G * math.sin(math.radians(lim["max_tilt_deg"])), 0.85 * G)
        feats.add("limits:max_tilt_deg")
    mass = DEFAULT_MASS
    thrust = VEHICLE_THRUST_TO_WEIGHT * mass * G
    if rng.random() < 0.4:
        lim["max_thrust"] = r2(rng.uniform(0.38, 0.50), 0.01)
        if rng.random() < 0.5:
            mass = r2(rng.uniform(0.031, 0.037), 0.001)
            lim["mass"] = mass
            feats.add("limits:mass")
        thrust = lim["max_thrust"]
        feats.add("limits:max_thrust")
    per_kg = thrust / mass
    a_eff = min(a_eff, math.sqrt(max(per_kg**2 - G**2, 0.09)), 0.85 * G)
    return lim, Feel(lim["max_velocity"], max(a_eff, 0.3), max(per_kg - G, 0.3)), feats


def _wave(rng: np.random.Generator, layout: Layout, pts: Array, timing: Timing, feel: Feel,
          spacing: float) -> tuple[dict[str, Any], Array, set[str]]:
    feats: set[str] = set()
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    ext = hi - lo
    body: dict[str, Any] = {}
    u = rng.random()
    if u < 0.5:
        size = ext
        feats.add("wave:surface-default")
    else:
        margin = rng.uniform(0.2, 1.0, size=2) * np.maximum(ext, 1.0) * 0.3
        size = np.array([up(v, 0.05) for v in ext + margin])
        surface: dict[str, Any] = {"size": [float(v) for v in size]}
        if u < 0.75:
            origin = [down(v, 0.01) for v in lo - (size - ext) * rng.uniform(0.2, 0.8)]
            size = np.array([up(max(s, h - o), 0.05) for s, h, o in zip(size, hi, origin, strict=True)])
            surface = {"size": [float(v) for v in size], "origin": origin}
            feats.add("wave:surface-origin")
        else:
            feats.add("wave:surface-centred")
        body["surface"] = surface
    a, b = float(max(size[0], 1e-3)), float(max(size[1], 1e-3))
    n_modes = int(rng.choice([1, 1, 1, 2, 2, 3]))
    by_speed = rng.random() < 0.2
    modes: list[dict[str, Any]] = []
    hz: list[float] = []
    first_hz = rng.uniform(0.12, 0.5)
    speed = None
    for m in range(n_modes):
        mu = [int(rng.integers(1, 4)), int(rng.integers(1, 4))]
        if rng.random() < 0.1:
            mu[int(rng.integers(2))] = 4
        shape = 2 * math.sqrt(mu[0] ** 2 / a**2 + mu[1] ** 2 / b**2)
        if by_speed:
            if speed is None:
                speed = max(0.01, down(first_hz * 2 / shape, 0.01))
            hz.append(speed * shape / 4)  # omega = c pi sqrt(...) -> hz = c sqrt(...) / 2
        direction = rng.random()
        vertical = rng.uniform(0.2, 0.6)
        lateral = rng.uniform(0.05, 0.3) * min(1.0, spacing / 0.5)
        if direction < 0.6:
            vec = [0.0, 0.0, vertical]
            feats.add("wave:vertical")
        elif direction < 0.85:
            vec = [lateral, 0.0, vertical] if rng.random() < 0.5 else [0.0, lateral, vertical]
            feats.add("wave:oblique")
        else:
            vec = [lateral, lateral * rng.uniform(-1, 1), 0.0]
            feats.add("wave:lateral")
        mode: dict[str, Any] = {"mu": mu}
        form = rng.random()
        if form < 0.5:
            mode["sin"] = vec
            feats.add("wave:sin")
        elif form < 0.7:
            mode["cos"] = vec
            feats.add("wave:cos")
        else:
            mix = rng.uniform(0.3, 0.7)
            mode["sin"] = [v * mix for v in vec]
            mode["cos"] = [v * (1 - mix) for v in vec]
            feats.add("wave:sin+cos")
        if not by_speed:
            f, actual = frequency(rng, first_hz * (1 + 0.6 * m) * rng.uniform(0.8, 1.2), timing)
            mode["frequency"] = f
            hz.append(actual)
            feats.add("freq:" + next(iter(f)))
        feats.add(f"wave:mu{mu[0]}{mu[1]}")
        modes.append(mode)
    amps = [float(np.linalg.norm(np.hypot(md.get("sin", [0.0] * 3), md.get("cos", [0.0] * 3)))) for md in modes]
    vert = [float(np.hypot(md.get("sin", [0.0] * 3)[2], md.get("cos", [0.0] * 3)[2])) for md in modes]
    k = limit_scale(amps, vert, hz, feel)
    reach = np.zeros(3)
    for md in modes:
        for key in ("sin", "cos"):
            if key in md:
                md[key] = [r2(v * k) for v in md[key]]
        reach += np.hypot(md.get("sin", [0.0] * 3), md.get("cos", [0.0] * 3))
    if speed is not None:
        body["speed"] = speed
        feats.add("wave:speed")
    body["modes"] = modes
    return body, reach, feats


def _fourier(rng: np.random.Generator, layout: Layout, pts: Array, timing: Timing, feel: Feel,
             spacing: float, target: float) -> tuple[dict[str, Any], Array, set[str], Array]:
    """Body, per-drone reach (N, 3) and centres."""
    feats: set[str] = set()
    n = len(pts)
    body: dict[str, Any] = {}
    centres = pts.copy()
    if rng.random() < 0.15:
        jitter = np.round(rng.uniform(-0.1, 0.1, size=(n, 3)) * spacing, 2)
        jitter[:, 2] = 0.0
        centres = np.round(pts + jitter, 2)
        body["center"] = [[r2(v) for v in p] for p in centres]
        feats.add("fourier:center")
    reach = np.zeros((n, 3))
    if rng.random() < 0.1:
        feats.add("fourier:static")
        return body, reach, feats, centres
    mid = pts.mean(axis=0)
    rel = pts - mid
    flat = rel.copy()
    flat[:, 2] = 0.0
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    modes: list[dict[str, Any]] = []
    per_drone: list[tuple[Array, Array]] = []
    hz: list[float] = []
    for _ in range(int(rng.choice([1, 1, 2, 2, 3]))):
        f, actual = frequency(rng, rng.uniform(0.1, 0.45), timing)
        mode: dict[str, Any] = {"frequency": f}
        feats.add("freq:" + next(iter(f)))
        u = rng.random()
        s_vec, c_vec = np.zeros((n, 3)), np.zeros((n, 3))
        if u < 0.5:  # uniform, often a wave travelling along the drone order
            vertical = rng.uniform(0.15, 0.5)
            vec = np.array([0.0, 0.0, vertical])
            if rng.random() < 0.3:
                vec[int(rng.integers(2))] = rng.uniform(0.05, 0.25) * min(1.0, spacing / 0.5)
            key = "sin" if rng.random() < 0.6 else "cos"
            mode[key] = [r2(v) for v in vec]
            (s_vec if key == "sin" else c_vec)[:] = vec
            feats.add(f"fourier:{key}")
            if rng.random() < 0.6:
                step = 360.0 * int(rng.integers(1, 4)) / n if rng.random() < 0.6 else float(rng.integers(5, 46))
                mode["phase_step_deg"] = r2(step, 0.1)
                feats.add("fourier:phase_step_deg")
        elif u < 0.75:  # the formation breathes: every drone moves along its offset from the middle
            k = rng.uniform(0.08, min(0.3, 1 - 1 / max(target, 1.01)))
            s_vec = k * (flat if rng.random() < 0.6 else rel)
            mode["sin_per_drone"] = [[r2(v) for v in p] for p in s_vec]
            s_vec = np.array(mode["sin_per_drone"])
            feats.add("fourier:sin_per_drone")
        else:  # each drone bobs with its own height, or the plane wobbles
            a = rng.uniform(0.15, 0.45)
            if rng.random() < 0.5:
                z = a * rng.uniform(0.4, 1.0, size=n)
                key = "sin_per_drone"
            else:
                z = a * np.cos(angle)
                key = "cos_per_drone"
            vecs = np.zeros((n, 3))
            vecs[:, 2] = z
            mode[key] = [[r2(v) for v in p] for p in vecs]
            vecs = np.array(mode[key])
            if key == "sin_per_drone":
                s_vec = vecs
            else:
                c_vec = vecs
            feats.add(f"fourier:{key}")
        modes.append(mode)
        per_drone.append((s_vec, c_vec))
        hz.append(actual)
    amps = [float(np.hypot(np.linalg.norm(s, axis=1), np.linalg.norm(c, axis=1)).max()) for s, c in per_drone]
    vert = [float(np.hypot(s[:, 2], c[:, 2]).max()) for s, c in per_drone]
    k = limit_scale(amps, vert, hz, feel)
    for mode, (s_vec, c_vec) in zip(modes, per_drone, strict=True):
        for key in ("sin", "cos", "sin_per_drone", "cos_per_drone"):
            if key in mode:
                if key.endswith("per_drone"):
                    mode[key] = [[r2(v * k) for v in p] for p in mode[key]]
                else:
                    mode[key] = [r2(v * k) for v in mode[key]]
        reach += np.hypot(s_vec, c_vec) * k
    body["modes"] = modes
    return body, reach, feats, centres


def _rotation(rng: np.random.Generator, layout: Layout, radii: tuple[float, float, float], target: float,
              timing: Timing, feel: Feel) -> tuple[Layout, dict[str, Any], Array, Array, set[str]]:
    """The (re-scaled) body layout, the body keys but ``origin``, the orientation and the swept body
    points relative to the origin (K, N, 3)."""
    feats: set[str] = set()
    body_pts = layout.points()
    reach = float(np.hypot(body_pts[:, 0], body_pts[:, 1]).max())
    orientation = np.eye(3)
    keys: dict[str, Any] = {}
    u = rng.random()
    max_tilt = math.degrees(math.asin(min(1.0, 1.2 / max(reach, 1e-3))))
    if u < 0.45:
        tilt = float(min(int(rng.integers(5, 31)), max(5, int(max_tilt))))
        keys["tilt_deg"] = tilt
        orientation = rodrigues([1.0, 0.0, 0.0], math.radians(tilt))
        feats.add("rotation:tilt_deg")
    elif u < 0.65:
        a = rng.uniform(0, 2 * math.pi)
        axis = [r2(math.cos(a)), r2(math.sin(a)), 0.0]
        if abs(axis[0]) + abs(axis[1]) < 0.1:
            axis = [1.0, 0.0, 0.0]
        angle = float(min(int(rng.integers(5, 31)), max(5, int(max_tilt))))
        keys["orientation"] = {"axis": axis, "angle_deg": angle}
        orientation = rodrigues(axis, math.radians(angle))
        feats.add("rotation:orientation")
    frames = [orientation @ rot_z(phi) for phi in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    if not np.allclose(orientation, np.eye(3)) or radii[0] != radii[1]:
        tilted, factor = plausible(layout, radii, target, frames)
        if factor > 1.6:  # tilted, the body would have to grow too much: spin it upright
            keys.pop("tilt_deg", None)
            keys.pop("orientation", None)
            feats = set()
            orientation = np.eye(3)
        else:
            layout = tilted
        body_pts = layout.points()
        reach = float(np.hypot(body_pts[:, 0], body_pts[:, 1]).max())
    tilt = math.acos(min(1.0, abs(float(orientation[2, 2]))))  # the spin axis against vertical
    amax = min(feel.acceleration, feel.upward / max(math.sin(tilt), 1e-3))  # centripetal, tilted up and down
    speed = min(rng.uniform(0.4, 2.2), feel.speed, math.sqrt(amax * max(reach, 1e-3)))
    hz = speed / (2 * math.pi * max(reach, 1e-3))
    sign = -1.0 if rng.random() < 0.4 else 1.0
    rate, _ = frequency(rng, hz, timing, sign=sign)
    keys["rate"] = rate
    feats.add("freq:" + next(iter(rate)))
    if sign < 0:
        feats.add("rotation:clockwise")
    swept = np.stack([body_pts @ (orientation @ rot_z(phi)).T for phi in np.linspace(0, 2 * math.pi, 72,
                                                                                     endpoint=False)])
    return layout, keys, orientation, swept, feats


def _primitive(rng: np.random.Generator, kind: str, n: int, spacing: float, radii: tuple[float, float, float],
               timing: Timing, feel: Feel) -> _Primitive:
    allowed = [t for t in LAYOUTS_FOR[kind] if _fits(t, n, radii)]
    weights = np.array([3.0 if t == "helix_on_cone" else 1.0 for t in allowed])  # the paper's Fig. 3, where it fits
    target = rng.uniform(1.15, 1.6)
    for _ in range(20):
        ltype = str(allowed[rng.choice(len(allowed), p=weights / weights.sum())])
        layout, factor = plausible(draw_layout(rng, ltype, n, spacing, radii, body=kind == "rotation"), radii, target)
        if factor <= 2.0:
            break
    fv, fa = rng.uniform(0.3, 0.95), rng.uniform(0.3, 1.0) if rng.random() < 0.9 else rng.uniform(1.0, 1.4)
    rough = feel.times(fv, fa)
    feats = {f"layout:{ltype}", kind}
    clearance = rng.uniform(0.5, 1.0)
    if kind == "rotation":
        layout, keys, _, swept, more = _rotation(rng, layout, radii, target, timing, rough)
        oz = up(clearance - float(swept[..., 2].min()), 0.05)
        offset = np.array([r2(rng.uniform(-0.5, 0.5), 0.1), 0.0, 0.0]) if rng.random() < 0.2 else np.zeros(3)
        origin = np.array([offset[0], offset[1], oz])
        body = {"layout": layout.spec(), "origin": [r2(v) for v in origin], **keys}
        world = swept + origin
        low, high = world.min(axis=(0, 1)), world.max(axis=(0, 1))
        margin = 0.01 * np.hypot(swept[..., 0], swept[..., 1]).max()
        return _Primitive(kind, layout, body, low - margin, high + margin, feats | more)
    pts0 = layout.points() - np.asarray(layout.center)
    # some users place a formation off the middle of the room
    shift = (r2(rng.uniform(-1.5, 1.5), 0.1), r2(rng.uniform(-1.5, 1.5), 0.1)) if rng.random() < 0.25 else (0.0, 0.0)
    if kind == "wave":
        wave_body, reach, more = _wave(rng, layout, pts0, timing, rough, spacing)
        cz = up(clearance + reach[2] - float(pts0[:, 2].min()), 0.05)
        layout = layout.with_center((shift[0], shift[1], cz))
        pts = layout.points()
        if "surface" in wave_body and "origin" in wave_body["surface"]:  # the surface moves with the layout
            o = wave_body["surface"]["origin"]
            wave_body["surface"]["origin"] = [r2(o[0] + shift[0]), r2(o[1] + shift[1])]
        body = {"layout": layout.spec(), **wave_body}
        return _Primitive(kind, layout, body, pts.min(axis=0) - reach, pts.max(axis=0) + reach, feats | more)
    f_body, reach_n, more, centres0 = _fourier(rng, layout, pts0, timing, rough, spacing, target)
    cz = up(clearance + float((reach_n[:, 2] - centres0[:, 2]).max()), 0.05)
    layout = layout.with_center((shift[0], shift[1], cz))
    centres = centres0 + np.array([shift[0], shift[1], cz])
    body = {"layout": layout.spec()}
    if "center" in f_body:
        f_body["center"] = [[r2(v) for v in p] for p in centres]
    body.update(f_body)
    if not body.get("modes"):
        body.pop("modes", None)
    return _Primitive(kind, layout, body, (centres - reach_n).min(axis=0), (centres + reach_n).max(axis=0),
                      feats | more)


def _fits(ltype: str, n: int, radii: tuple[float, float, float]) -> bool:
    if ltype == "grid":
        return bool(grid_shapes(n))
    if ltype == "radial":
        return bool(radial_shapes(n))
    if ltype == "ring":
        return n <= 48
    if ltype == "helix_on_cone":
        return n <= (30 if radii[2] < 0.5 else 16)
    if ltype == "helix_on_cylinder":
        return n <= 60
    if ltype == "sphere":
        return 12 <= n <= (100 if radii[2] < 0.5 else 50)
    return True


def show_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of show ``index`` of ``seed``: the index-th child of ``SeedSequence(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def generate_show(seed: int, index: int, folder: str | Path, *, max_drones: int = MAX_DRONES,
                  duration_auto: bool = False) -> GeneratedShow:
    """Write show ``index`` of ``seed`` (and its song, if it has one) into ``folder``; deterministic
    for (seed, index, max_drones, duration_auto), byte for byte."""
    if max_drones < MIN_DRONES:
        raise ValueError(f"max_drones must be at least {MIN_DRONES}, got {max_drones}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = show_rng(seed, index)
    name = f"user-show-{seed}-{index}"
    n = round(math.exp(rng.uniform(math.log(MIN_DRONES), math.log(max_drones + 0.499))))
    n = min(max(n, MIN_DRONES), max_drones)
    radii_name = "exp" if rng.random() < 0.4 else "sim"
    radii = RADII[radii_name]
    spacing = up(radii[0] * rng.uniform(1.8, 3.2), 0.05)
    limits, feel, features = _limits(rng)
    features |= {f"radii:{radii_name}"}
    u = rng.random()
    if u < 0.4:
        timing = Timing("seconds")
    elif u < 0.7:
        timing = Timing("tempo", bpm=float(rng.integers(80, 141)))
    else:
        timing = Timing("music", bpm=r2(rng.uniform(90.0, 140.0), 0.5), meter=4 if rng.random() < 0.8 else 3)
    features.add(f"timing:{timing.mode}")

    prims: list[_Primitive] = []
    for _ in range(int(rng.integers(2, 6))):
        kind = str(KINDS[rng.integers(len(KINDS))])
        prims.append(_primitive(rng, kind, n, spacing, radii, timing, feel))

    sequence: list[dict[str, Any]] = []
    seconds = 0.0
    counts: dict[str, int] = {}
    for k, p in enumerate(prims):
        if k:
            if duration_auto:
                sequence.append({"transition": {"duration": "auto"}})
                seconds += 6.0
                features.add("duration:auto")
            else:
                d, secs = duration(rng, rng.uniform(3.0, 6.0), timing)
                if not 2.5 <= secs <= 6.6:  # a bar can be long: beats then
                    d, secs = duration(rng, rng.uniform(3.0, 6.0), Timing(timing.mode, timing.bpm, 10**6))
                sequence.append({"transition": d})
                seconds += secs
                features.add("duration:" + next(iter(d)))
        counts[p.kind] = counts.get(p.kind, 0) + 1
        d, secs = duration(rng, rng.uniform(6.0, 16.0), timing, beat_multiple=4 if rng.random() < 0.85 else 1)
        named = {"name": f"{p.kind}-{p.layout.type.replace('_', '-')}-{counts[p.kind]}"} if rng.random() < 0.5 else {}
        sequence.append({p.kind: {**named, **d, **p.body}})
        seconds += secs
        features.add("duration:" + next(iter(d)))
        features |= p.features

    low = np.min([p.low for p in prims], axis=0)
    high = np.max([p.high for p in prims], axis=0)
    top: dict[str, Any] = {"version": 1, "name": name,
                           "description": f"bench/shows.py --seed {seed}, show {index}: a show a new user writes",
                           "drones": n}
    song_path: Path | None = None
    music: dict[str, Any] | None = None
    if timing.mode == "tempo":
        top["tempo"] = timing.bpm
    home: Any = "auto"
    home_low, home_high = None, None
    if grid_shapes(n) and rng.random() < 0.5:
        rows, cols = grid_shapes(n)[-1]
        hs = up(max(spacing, 2.5 * radii[0]), 0.05)
        size = [r2((cols - 1) * hs), r2((rows - 1) * hs)]
        home = {"type": "grid", "rows": rows, "cols": cols, "size": size, "center": [0.0, 0.0, 0.0]}
        home_low = np.array([-size[0] / 2, -size[1] / 2, 0.0])
        home_high = np.array([size[0] / 2, size[1] / 2, 0.0])
        features.add("home:grid")
    else:
        features.add("home:auto")
    if home_low is not None:
        low, high = np.minimum(low, home_low), np.maximum(high, home_high)
    margin = rng.uniform(0.3, 1.0)
    lo = [down(low[0] - margin, 0.5), down(low[1] - margin, 0.5), 0.0]
    hi = [up(high[0] + margin, 0.5), up(high[1] + margin, 0.5), up(high[2] + rng.uniform(0.3, 0.8), 0.5)]
    phases: dict[str, Any] = {}
    phase_seconds = 0.0
    for key in ("takeoff", "landing"):
        if rng.random() < 0.5:
            if timing.beats and rng.random() < 0.5:
                phases[key], secs = duration(rng, rng.uniform(3.0, 6.0), timing)
            else:
                secs = r2(rng.uniform(3.0, 6.0), 0.5)
                phases[key] = {"duration": secs}
            features.add(f"{key}:" + next(iter(phases[key])))
            phase_seconds += secs
    seconds += phase_seconds + 4.0 * (2 - len(phases))
    if timing.mode == "music":
        assert timing.bpm is not None
        kind = str(SONG_KINDS[rng.integers(len(SONG_KINDS))])
        click_perfect = kind != "tempo-change" and rng.random() < 0.3
        offset = 0.0 if rng.random() < 0.6 else r2(rng.uniform(0.2, 4.0))
        song_seconds = math.ceil(offset + seconds * 1.1 + 10.0)
        song_seed = int(rng.integers(2**31))
        song_path = folder / f"{name}.wav"
        _write_song(song_path, kind, timing.bpm, song_seconds, timing.meter, song_seed)
        music = {"file": song_path.name}
        if offset:
            music["offset"] = offset
        if timing.meter != 4 or rng.random() < 0.3:
            music["meter"] = timing.meter
        if click_perfect:
            music["bpm"] = timing.bpm
            features.add("music:bpm")
        features.add(f"music:{kind}")
        top["music"] = music
    top["space"] = {"min": lo, "max": hi}
    top["collision"] = {"radii": list(radii)}
    top["limits"] = limits
    top["home"] = home
    top.update(phases)
    top["sequence"] = sequence
    kinds = [f"{p.kind}/{p.layout.type}" for p in prims]
    header = [f"# {name}: {n} drones, {', '.join(kinds)}; {timing.mode} timing, {radii_name} radii",
              f"# written by bench/shows.py (seed {seed}, show {index}); plan it with: swarmchoreo plan "
              f"{name}.yaml -o {name}-plan/"]
    path = folder / f"{name}.yaml"
    path.write_text("\n".join([*header, *emit(top)]) + "\n")
    return GeneratedShow(seed=seed, index=index, name=name, path=path, song=song_path, n_drones=n,
                         radii=radii_name, timing=timing.mode, kinds=kinds, features=sorted(features),
                         seconds=round(seconds, 3))


def _write_song(path: Path, kind: str, bpm: float, seconds: float, meter: int, seed: int) -> None:
    import soundfile as sf

    from swarmchoreo.music.synth import synthetic_song

    after = bpm * 1.15 if kind == "tempo-change" else None
    song = synthetic_song(kind, bpm=bpm, seconds=seconds, meter=meter, seed=seed, bpm_after=after)  # type: ignore[arg-type]
    sf.write(str(path), song.samples, song.rate, format="WAV", subtype="PCM_16")


# == running the command line =======================================================================
PROGRESS_LINE = re.compile(r"^[a-z][^:]*\.\.\.$|^replacing ")

WAY_OUT = re.compile(
    r"""(?ix)
    \b(?:lengthen|extend|longer|shorten|increase|raise|lower|reduce|decrease|slow(?:er)?|spread|widen|enlarge|
       shrink|try|use|give|set|allow|needs?|would\ need|requires?\ at\ least|at\ least|at\ most|instead)\b
    [^\n]{0,80}?(?<![\w.])\d+(?:\.\d+)?\s*
    (?:s\b|sec\b|seconds?\b|m/s\^?2|m/s²|m/s\b|m\b|cm\b|deg\b|°|N\b|Hz\b|bpm\b|beats?\b|bars?\b)
    |\b(?:duration|max_velocity|max_acceleration|max_tilt_deg|max_thrust|spacing|radius|radii|size)\b
     \s*(?::|=|to|of|>=|≥|at\ least)\s*\[?\d
    """
)
"""A message that names a concrete way out: a suggestion followed by a number with a unit (a
duration, a limit value, a spacing), or a field set to a value. Only for the benchmark's statistic:
a black-box user reads text."""

SYNC_KEPT = re.compile(r"kept|retain|keep", re.I)
SYNC_CONTEXT = re.compile(r"sync|correction|compens|command|given_up", re.I)


def cli_command() -> list[str]:
    exe = Path(sys.executable).with_name("swarmchoreo")
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from swarmchoreo.cli import main; main()"]


def run_cli(args: list[str], timeout: float) -> tuple[int | None, str, str, float]:
    """Run ``swarmchoreo ARGS`` in its own session (killed as a group on timeout): (exit code or
    ``None`` on timeout, stdout, stderr, wall seconds)."""
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env.setdefault(var, "1")
    env.pop("SWARMCHOREO_DEBUG", None)
    start = time.perf_counter()
    proc = subprocess.Popen([*cli_command(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
        code: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        out, err = proc.communicate()
        code = None
    return code, out, err, time.perf_counter() - start


def message_lines(stderr: str) -> list[str]:
    """The user-facing message of a run: stderr without the stage lines."""
    return [ln.rstrip() for ln in stderr.splitlines() if ln.strip() and not PROGRESS_LINE.match(ln.strip())]


def last_stage(stderr: str) -> str | None:
    """The last stage line a run printed (where a timeout caught it)."""
    stages = [ln.strip() for ln in stderr.splitlines() if PROGRESS_LINE.match(ln.strip())]
    return stages[-1] if stages else None


def way_out(text: str) -> bool:
    return WAY_OUT.search(text) is not None


VERDICT = re.compile(r"UNSAFE|NOT SAFE|^error:")
CHOSE = re.compile(r"duration auto chose (\d+(?:\.\d+)?) s")


def headline(lines: list[str], extra: int = 2) -> list[str]:
    """The lines worth printing of a message: its verdict and the ``extra`` lines after it (the first
    violations), and every line that offers a way out; the first lines when there is no verdict."""
    at = next((k for k, ln in enumerate(lines) if VERDICT.search(ln)), None)
    picked = list(range(min(3, len(lines)))) if at is None else list(range(at, min(at + 1 + extra, len(lines))))
    picked += [k for k, ln in enumerate(lines) if ln.lstrip().lower().startswith("way out") and k not in picked]
    return [lines[k] for k in sorted(picked)]


def sync_kept(safety: Any) -> float | None:
    """The smallest share of the sync correction kept that ``safety.json`` records (a numeric field
    whose key speaks of keeping, under a key about sync, correction, compensation or the command:
    today ``command.worst_kept`` and ``command.given_up[].kept``), or ``None``."""
    found: list[float] = []

    def walk(x: Any, path: str) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{path}.{k}")
        elif isinstance(x, list):
            for v in x:
                walk(v, path)
        elif isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x):
            key = path.rsplit(".", 1)[-1]
            if SYNC_KEPT.search(key) and SYNC_CONTEXT.search(path):
                found.append(float(x))

    walk(safety, "")
    return min(found) if found else None


@dataclass
class Row:
    seed: int
    index: int
    name: str
    drones: int
    radii: str
    timing: str
    kinds: list[str]
    check: str  # "ok" | "unsafe" | "invalid" | "other"
    check_reasons: list[str] = field(default_factory=list)
    check_message: list[str] = field(default_factory=list)
    outcome: str = ""  # "safe" | "refused" | "invalid" | "other" | "discarded"
    exit_code: int | None = None
    seconds: float | None = None
    message: list[str] = field(default_factory=list)
    way_out: bool | None = None
    auto_chosen: list[float] = field(default_factory=list)  # seconds `duration: auto` chose, as printed
    sync_kept: float | None = None
    min_separation: float | None = None
    flown_min_separation: float | None = None

    @property
    def label(self) -> str:
        return f"{self.seed}:{self.index}"


def check_show(gen: GeneratedShow, timeout: float) -> tuple[str, list[str], list[str]]:
    """``swarmchoreo check --json``: ("ok" | "unsafe" | "invalid" | "other", violation kinds, message)."""
    code, out, err, _ = run_cli(["check", "--json", str(gen.path)], timeout)
    lines = message_lines(err)
    if code == 0:
        return "ok", [], lines
    if code == 3:
        reasons: set[str] = set()
        first: list[str] = []
        try:
            doc = json.loads(out)
            for prim in doc["primitives"]:
                for v in prim.get("violations", []):
                    reasons.add(str(v.get("kind", "other")))
                    if len(first) < 2:
                        first.append(f"{prim['name']}: {v.get('message', '')}")
        except (ValueError, KeyError, TypeError):
            reasons.add("unparsed")
        return "unsafe", sorted(reasons) or ["unsafe"], first + lines[-1:]
    if code == 2:
        return "invalid", [], lines
    return "other", [], lines + ([f"timeout after {timeout:g} s"] if code is None else [f"exit {code}"])


def plan_show_cli(gen: GeneratedShow, plans: Path, timeout: float, row: Row) -> None:
    out = plans / gen.name
    args = ["plan", str(gen.path), "-o", str(out), "--workers", "1"]
    if (out / "manifest.json").exists():
        args.append("--overwrite")
    code, _, err, seconds = run_cli(args, timeout)
    row.exit_code, row.seconds = code, round(seconds, 2)
    lines = message_lines(err)
    if code == 0:
        row.outcome = "safe"
    elif code == 3:
        row.outcome = "refused"
        row.way_out = way_out("\n".join(lines))
    elif code == 2:
        row.outcome = "invalid"
    else:
        row.outcome = "other"
        stage = last_stage(err)
        lines = lines[-6:] + ([f"timeout after {timeout:g} s" + (f", in `{stage}`" if stage else "")]
                              if code is None else [f"exit {code}"])
    row.auto_chosen = [float(m.group(1)) for ln in lines for m in [CHOSE.search(ln)] if m]
    row.message = lines[:16]
    safety = out / "safety.json"
    if code is not None and safety.is_file():
        try:
            doc = json.loads(safety.read_text())
        except ValueError:
            return
        row.sync_kept = sync_kept(doc)
        sep = doc.get("min_separation")
        row.min_separation = sep if isinstance(sep, float) else None
        flown = doc.get("flown") or {}
        fsep = flown.get("min_separation") if isinstance(flown, dict) else None
        row.flown_min_separation = fsep if isinstance(fsep, float) else None


# == figures ========================================================================================
def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else math.nan


def share(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.0f} %)" if n else f"{k}/0 (n/a)"


def summarize(rows: list[Row]) -> dict[str, Any]:
    generated = len(rows)
    kept = [r for r in rows if r.check == "ok"]
    discarded = [r for r in rows if r.check == "unsafe"]
    by_reason: dict[str, int] = {}
    for r in discarded:
        for reason in r.check_reasons:
            by_reason[reason] = by_reason.get(reason, 0) + 1
    considered = [r for r in rows if r.check in ("ok", "invalid", "other")]
    outcomes = {k: sum(r.outcome == k for r in considered) for k in ("safe", "refused", "invalid", "other")}
    refused = [r for r in considered if r.outcome == "refused"]
    times = [r.seconds for r in kept if r.seconds is not None]
    safe_times = [r.seconds for r in kept if r.outcome == "safe" and r.seconds is not None]
    kept_sync = [r.sync_kept for r in kept if r.sync_kept is not None]
    safe_sync = [r.sync_kept for r in kept if r.sync_kept is not None and r.outcome == "safe"]
    return {
        "generated": generated,
        "kept": len(kept),
        "discarded": len(discarded),
        "discarded_by_reason": dict(sorted(by_reason.items(), key=lambda kv: -kv[1])),
        "invalid_at_check": sum(r.check == "invalid" for r in rows),
        "other_at_check": sum(r.check == "other" for r in rows),
        "considered": len(considered),
        "outcomes": outcomes,
        "share_safe": outcomes["safe"] / len(considered) if considered else None,
        "refused_with_way_out": sum(bool(r.way_out) for r in refused),
        "share_refused_with_way_out": (sum(bool(r.way_out) for r in refused) / len(considered)
                                       if considered else None),
        "plan_time_median_s": percentile(times, 50) if times else None,
        "plan_time_p95_s": percentile(times, 95) if times else None,
        "plan_time_safe_median_s": percentile(safe_times, 50) if safe_times else None,
        "sync_kept_median": percentile(kept_sync, 50) if kept_sync else None,
        "sync_kept_worst": min(kept_sync) if kept_sync else None,
        "sync_kept_shows": len(kept_sync),
        "auto_chosen_s": sorted(v for r in kept for v in r.auto_chosen),
        "sync_given_up_shows": sum(v < 1.0 for v in kept_sync),
        "sync_kept_safe_median": percentile(safe_sync, 50) if safe_sync else None,
        "sync_kept_safe_worst": min(safe_sync) if safe_sync else None,
    }


def report(rows: list[Row], config: dict[str, Any], verbose: bool) -> str:
    s = summarize(rows)
    out = [f"Shows a new user writes: seed {config['seed']}, {s['generated']} shows, {MIN_DRONES}-"
           f"{config['max_drones']} drones, plan --workers 1, timeout {config['timeout']:g} s"
           + (", transitions `duration: auto`" if config["duration_auto"] else "")]
    reasons = ", ".join(f"{k} {v}" for k, v in s["discarded_by_reason"].items()) or "-"
    out.append(f"generated {s['generated']}, kept {s['kept']} (passed `swarmchoreo check`); discarded {s['discarded']} "
               f"by the check (violations: {reasons}); invalid at check {s['invalid_at_check']}; "
               f"other at check {s['other_at_check']}")
    n = s["considered"]
    o = s["outcomes"]
    out.append(f"outcomes of the {n} show(s) kept or invalid: proven and flown safe {share(o['safe'], n)}; "
               f"refused (exit 3) {share(o['refused'], n)}, with a way out {share(s['refused_with_way_out'], n)} "
               f"({s['refused_with_way_out']} of {o['refused']} refusals); invalid (exit 2) {o['invalid']}; "
               f"other (exit 1, crash, timeout) {o['other']}")
    if s["plan_time_median_s"] is not None:
        safe_med = s["plan_time_safe_median_s"]
        out.append(f"planning time (wall, plan subprocess): median {s['plan_time_median_s']:.1f} s, "
                   f"p95 {s['plan_time_p95_s']:.1f} s over {s['kept']} plan(s)"
                   + (f"; safe plans median {safe_med:.1f} s" if safe_med is not None else ""))
    else:
        out.append("planning time (wall): n/a (nothing planned)")
    if s["auto_chosen_s"]:
        chosen = s["auto_chosen_s"]
        out.append(f"durations `auto` chose ({len(chosen)}, as printed): median {percentile(chosen, 50):.2f} s, "
                   f"shortest {chosen[0]:.2f} s, longest {chosen[-1]:.2f} s; "
                   f"{sum(v < 3.0 for v in chosen)} below the 3 s a user would write")
    if s["sync_kept_median"] is not None:
        out.append(f"sync given up (share of the correction kept, safety.json): median {s['sync_kept_median']:.3f}, "
                   f"worst {s['sync_kept_worst']:.3f} over {s['sync_kept_shows']} plan(s); below 1 in "
                   f"{s['sync_given_up_shows']}"
                   + (f"; safe plans: median {s['sync_kept_safe_median']:.3f}, worst {s['sync_kept_safe_worst']:.3f}"
                      if s["sync_kept_safe_median"] is not None else ""))
    else:
        out.append("sync given up (share of the correction kept, safety.json): n/a (no such field)")
    for title, pick in (("refused (exit 3)", "refused"), ("invalid (exit 2)", "invalid"), ("other", "other")):
        chosen = [r for r in rows if r.outcome == pick]
        if chosen:
            out.append(f"{title}:")
            for r in chosen:
                lines = r.message or r.check_message
                tag = "" if r.way_out is None else (" [way out]" if r.way_out else " [no way out named]")
                out.append(f"  {r.label} ({r.drones} drones, {'+'.join(r.kinds)}){tag}:")
                out.extend(f"      {ln[:220]}" for ln in (lines[-4:] if pick == "other" else headline(lines)))
    if verbose:
        out.append("discarded by the check:" if s["discarded"] else "")
        for r in rows:
            if r.check == "unsafe":
                first = r.check_message[0][:200] if r.check_message else ""
                out.append(f"  {r.label}: {', '.join(r.check_reasons)}: {first}")
        out.append(f"{'show':>7} {'drones':>6} {'radii':>5} {'timing':>7} {'outcome':>9} {'seconds':>8} {'kept':>5}"
                   "  kinds")
        for r in rows:
            secs = f"{r.seconds:.1f}" if r.seconds is not None else "-"
            kept = f"{r.sync_kept:.2f}" if r.sync_kept is not None else "-"
            out.append(f"{r.label:>7} {r.drones:>6} {r.radii:>5} {r.timing:>7} {r.outcome:>9} {secs:>8} {kept:>5}  "
                       f"{', '.join(r.kinds)}")
    return "\n".join(line for line in out if line != "")


def progress(done: int, total: int, row: Row) -> None:
    secs = f" in {row.seconds:.1f} s" if row.seconds is not None else ""
    text = f"show {done}/{total} ({row.label}, {row.drones} drones): {row.outcome}{secs}"
    if sys.stderr.isatty():
        print(f"\r{text:<100}", end="" if done < total else "\n", file=sys.stderr, flush=True)
    else:
        print(text, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> list[Row]:
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="swarmchoreo-shows-"))
    shows_dir, plans_dir = root / "shows", root / "plans"
    plans_dir.mkdir(parents=True, exist_ok=True)
    indices = args.only if args.only else list(range(args.shows))
    rows: list[Row] = []
    try:
        for done, index in enumerate(indices, start=1):
            gen = generate_show(args.seed, index, shows_dir, max_drones=args.max_drones,
                                duration_auto=args.duration_auto)
            row = Row(seed=gen.seed, index=gen.index, name=gen.name, drones=gen.n_drones, radii=gen.radii,
                      timing=gen.timing, kinds=gen.kinds, check="")
            row.check, row.check_reasons, row.check_message = check_show(gen, min(args.timeout, 600.0))
            if row.check == "ok":
                plan_show_cli(gen, plans_dir, args.timeout, row)
            elif row.check == "unsafe":
                row.outcome = "discarded"
            else:
                row.outcome = row.check
                row.message = row.check_message[:8]
            rows.append(row)
            progress(done, len(indices), row)
    finally:
        if args.out is None:
            shutil.rmtree(root, ignore_errors=True)
    return rows


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shows", type=int, default=50, help="shows to generate (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="base seed; show k uses SeedSequence(seed, spawn_key=(k,))")
    parser.add_argument("--only", type=lambda t: [int(x) for x in t.split(",")], default=None, metavar="K[,K...]",
                        help="generate and plan only these show indices (re-create a show of a run)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where the shows (DIR/shows) and plans (DIR/plans) go; default a temporary directory, "
                        "removed at the end")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the figures and every row as JSON")
    parser.add_argument("--duration-auto", action="store_true",
                        help="write `duration: auto` for every transition instead of seconds")
    parser.add_argument("--max-drones", type=int, default=MAX_DRONES,
                        help=f"largest drone count drawn ({MIN_DRONES} to any; default {MAX_DRONES})")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per plan (default 600); a timeout fails")
    parser.add_argument("--verbose", action="store_true", help="a line per show")
    args = parser.parse_args(argv)
    if args.shows < 1 or args.seed < 0 or args.max_drones < MIN_DRONES or args.timeout <= 0:
        parser.error(f"--shows >= 1, --seed >= 0, --max-drones >= {MIN_DRONES}, --timeout > 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    config = {"seed": args.seed, "shows": args.shows, "only": args.only, "max_drones": args.max_drones,
              "timeout": args.timeout, "duration_auto": args.duration_auto, "command": cli_command()}
    started = time.perf_counter()
    rows = run(args)
    print(report(rows, config, args.verbose))
    print(f"total {time.perf_counter() - started:.0f} s" + (f"; shows and plans in {args.out}" if args.out else ""))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"config": config, "summary": summarize(rows), "rows": [asdict(r) for r in rows]}
        path.write_text(json.dumps(doc, indent=2, default=str, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
