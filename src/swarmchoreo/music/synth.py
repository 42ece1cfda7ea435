"""Synthetic songs with known beats, for tests and benchmarks of the beat tracker (nothing is
downloaded): drum kits built from decaying noise and sine bursts over a bass line.

:func:`synthetic_song` returns the samples, the rate and the true beat and downbeat times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from swarmchoreo.core.types import FloatArray

__all__ = ["SONG_KINDS", "SyntheticSong", "synthetic_song"]

SongKind = Literal["steady", "tempo-change", "quiet-intro", "syncopated", "click"]
SONG_KINDS: tuple[SongKind, ...] = ("steady", "tempo-change", "quiet-intro", "syncopated", "click")


@dataclass(frozen=True, eq=False)
class SyntheticSong:
    """``samples`` (S,) mono float32 at ``rate`` Hz; ``beats`` and ``downbeats`` the true times, s;
    ``bpm`` the tempo (the first section's for ``tempo-change``, whose second is ``bpm_after``)."""

    samples: NDArray[np.float32]
    rate: int
    beats: FloatArray
    downbeats: FloatArray
    bpm: float
    bpm_after: float
    meter: int

    @property
    def duration(self) -> float:
        return self.samples.size / float(self.rate)


def _beat_times(kind: SongKind, bpm: float, seconds: float, intro: float, bpm_after: float) -> FloatArray:
    if kind != "tempo-change":
        return np.arange(intro, seconds - 0.5, 60.0 / bpm)
    first = np.arange(0.0, seconds / 2, 60.0 / bpm)
    second = first[-1] + 60.0 / bpm + np.arange(0.0, seconds / 2 - 0.5, 60.0 / bpm_after)
    return np.concatenate([first, second])


def synthetic_song(
    kind: SongKind = "steady",
    *,
    bpm: float = 120.0,
    seconds: float = 30.0,
    meter: int = 4,
    rate: int = 22_050,
    seed: int = 0,
    bpm_after: float | None = None,
    intro: float = 8.0,
) -> SyntheticSong:
    """A song of ``kind`` at ``bpm``: ``steady`` (kick on every beat, snare on 2 and 4, eighth-note
    hats, a bass line), ``tempo-change`` (the tempo jumps to ``bpm_after``, default 1.2 x ``bpm``, half
    way), ``quiet-intro`` (``intro`` s of a soft pad before the drums start), ``syncopated`` (kick on
    1, the "and" of 2 and 3, snare on 2 and 4, accented off-beat hats) or ``click`` (a click track).
    Deterministic for a ``seed``."""
    if kind not in SONG_KINDS:
        raise ValueError(f"kind must be one of {', '.join(SONG_KINDS)}, got {kind!r}")
    rng = np.random.default_rng(seed)
    after = float(bpm_after) if bpm_after is not None else 1.2 * bpm
    start = intro if kind == "quiet-intro" else 0.0
    beats = _beat_times(kind, bpm, seconds, start, after)
    n = round(seconds * rate)
    t = np.arange(n) / rate
    y = np.zeros(n)

    def hit(at: float, wave: FloatArray, gain: float) -> None:
        k = round(at * rate)
        if 0 <= k < n:
            m = min(wave.size, n - k)
            y[k:k + m] += gain * wave[:m]

    def burst(length: float, freq: float | None, decay: float, sweep: float = 0.0) -> FloatArray:
        tt = np.arange(int(length * rate)) / rate
        env = np.exp(-tt / decay)
        if freq is None:
            return env * rng.standard_normal(tt.size)
        phase = 2 * np.pi * (freq * tt - 0.5 * sweep * tt**2)
        return env * np.sin(phase)

    kick = burst(0.25, 110.0, 0.06, sweep=200.0)
    snare = 0.6 * burst(0.18, None, 0.05) + 0.4 * burst(0.18, 190.0, 0.05)
    hat = np.diff(burst(0.05, None, 0.012), prepend=0.0)
    click = burst(0.03, 1500.0, 0.006)
    periods = np.diff(beats, append=beats[-1] + (beats[-1] - beats[-2] if beats.size > 1 else 0.5))
    for k, (b, p) in enumerate(zip(beats, periods, strict=True)):
        pos = k % meter
        if kind == "click":
            hit(b, click, 0.9 if pos == 0 else 0.55)
            continue
        if kind == "syncopated":
            if pos in (0, 2):
                hit(b, kick, 0.9 if pos == 0 else 0.75)
            if pos == 1:
                hit(b + p / 2, kick, 0.7)
        else:
            hit(b, kick, 0.95 if pos == 0 else 0.7)
        if pos in (1, 3):
            hit(b, snare, 0.6)
        hit(b, hat, 0.25 if kind != "syncopated" else 0.2)
        hit(b + p / 2, hat, 0.18 if kind != "syncopated" else 0.3)
    if kind != "click":  # a bass line: one note per bar, its root moving
        roots = (55.0, 55.0 * 2 ** (5 / 12), 55.0 * 2 ** (7 / 12), 55.0 * 2 ** (3 / 12))
        for bar, b in enumerate(beats[::meter]):
            length = float(np.sum(periods[bar * meter:(bar + 1) * meter]))
            tt = np.arange(int(length * rate)) / rate
            hit(b, np.sin(2 * np.pi * roots[bar % 4] * tt) * np.minimum(1.0, 30 * tt) * np.exp(-tt / 1.5), 0.25)
    if kind == "quiet-intro":
        pad = 0.05 * np.sin(2 * np.pi * 220.0 * t) * np.sin(np.pi * np.clip(t / start, 0, 1)) * (t < start)
        y += pad
    y += 1e-3 * rng.standard_normal(n)
    y *= 0.8 / max(float(np.max(np.abs(y))), 1e-9)
    downbeats = beats[::meter].copy()
    return SyntheticSong(samples=y.astype(np.float32), rate=rate, beats=beats, downbeats=downbeats, bpm=float(bpm),
                         bpm_after=after if kind == "tempo-change" else float(bpm), meter=meter)
