"""Beat and downbeat times of a song.

:func:`beat_grid` finds the beats with ``librosa``'s dynamic-programming beat tracker on an onset
envelope with 5.8 ms frames, then refines each beat to the attack in the waveform (the steepest
rise of the amplitude envelope in 1 ms steps, within 60 ms before the onset peak: the envelope's
peak lags the attack by about 15 ms, and a lossy codec's quiet pre-echo does not move it). When
the refined beats keep one tempo (every beat within :data:`STEADY_TOLERANCE` of a straight line
through them), the grid is that line, which averages out the remaining jitter; otherwise (the
tempo drifts or changes) the grid is the refined beats themselves. Downbeats: every
``meter``-th beat, from the phase whose beats carry the most accent (bass energy and onset
strength). With ``bpm`` given (a click-perfect track), the grid is ``first_beat + k * 60 / bpm``
and the audio is only checked (readable, not silent).

Times are song times in seconds (0 = the first sample).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmchoreo.core.types import FloatArray
from swarmchoreo.music.audio import Audio, AudioError, audio_module, read_audio

__all__ = ["STEADY_TOLERANCE", "BeatGrid", "beat_grid", "track_beats"]

STEADY_TOLERANCE = 0.025
"""Largest distance (s) of a refined beat from the fitted straight line for a steady tempo."""

ANALYSIS_RATE = 22_050
"""Rate the song is analysed at, Hz."""

HOP = 128
"""Onset-envelope frame step at :data:`ANALYSIS_RATE` (5.8 ms)."""

MIN_BEATS = 4
"""Fewest beats a song must have."""


@dataclass(frozen=True, eq=False)
class BeatGrid:
    """The beats of a song: ``beats`` (K,) song times, s, increasing; ``downbeats`` the first beat of
    each bar; ``tempo`` bpm (the fitted one when ``steady``, else the median); ``meter`` beats per
    bar; ``steady`` whether one tempo fits every beat; ``source`` ``"audio"`` or ``"bpm"``;
    ``duration`` the song's length, s; ``path`` the song."""

    beats: FloatArray
    downbeats: FloatArray
    tempo: float
    meter: int
    steady: bool
    source: str
    duration: float
    path: Path

    def index_at(self, time: float) -> int:
        """Index of the beat nearest ``time`` (s, song time)."""
        k = int(np.searchsorted(self.beats, time))
        if k <= 0:
            return 0
        if k >= self.beats.size:
            return self.beats.size - 1
        return k if self.beats[k] - time < time - self.beats[k - 1] else k - 1

    def local_tempo(self, start: float, end: float) -> float:
        """Beats per minute between song times ``start`` and ``end`` (the grid's tempo when fewer than
        two beats lie between)."""
        inside = self.beats[(self.beats >= start - 1e-9) & (self.beats <= end + 1e-9)]
        if inside.size < 2:
            return self.tempo
        return 60.0 * (inside.size - 1) / float(inside[-1] - inside[0])


def _onset_envelope(y: np.ndarray, rate: int) -> FloatArray:
    librosa = audio_module("librosa", "<song>")
    return np.asarray(librosa.onset.onset_strength(y=y, sr=rate, hop_length=HOP), dtype=float)


def _attack(y: np.ndarray, rate: int, peak: float) -> float:
    """The steepest rise of the amplitude envelope (1 ms steps, 4 ms windows) in [peak - 60 ms, peak + 15 ms]."""
    step, width = max(1, rate // 1000), max(4, rate // 250)
    lo = max(0, int((peak - 0.060) * rate))
    hi = min(y.size, int((peak + 0.015) * rate) + width)
    if hi - lo < 3 * width:
        return peak
    seg = y[lo:hi].astype(float)
    seg = np.diff(seg, prepend=seg[0])  # a first difference favours the attack's high frequencies
    energy = np.convolve(seg**2, np.ones(width) / width, mode="valid")[::step]
    if energy.size < 3:
        return peak
    level = np.sqrt(energy)  # amplitude: a lossy codec's quiet pre-echo does not outrun the attack
    rise = level[2:] - level[:-2]
    k = int(np.argmax(rise)) + 1
    return (lo + k * step + width / 2) / rate


MIN_ONSET_DB = 1.0
"""Onsets must change the spectrum by at least this much (dB, 99th percentile) for beats to exist."""

MIN_SALIENCE = 2.0
"""The onset strength at the beats must be at least this many times its mean over the song."""


def _salient(env: FloatArray, frames: np.ndarray) -> bool:
    """Whether tracked beats stand out: onsets change the sound audibly (MIN_ONSET_DB) and the beats
    sit on them (MIN_SALIENCE); a steady tone or plain noise has neither."""
    at = np.array([env[max(0, f - 4): f + 5].max() for f in frames])
    return float(np.percentile(env, 99)) >= MIN_ONSET_DB and float(at.mean()) >= MIN_SALIENCE * float(env.mean())


def track_beats(audio: Audio) -> tuple[FloatArray, FloatArray]:
    """Refined beat times (s) of ``audio`` and the accent of each (bass energy and onset strength, for
    downbeats)."""
    librosa = audio_module("librosa", audio.path)
    y = audio.samples
    if audio.rate != ANALYSIS_RATE:
        soxr = audio_module("soxr", audio.path)
        y = soxr.resample(y, audio.rate, ANALYSIS_RATE).astype(np.float32)
    rate = ANALYSIS_RATE
    env = _onset_envelope(y, rate)
    _, frames = librosa.beat.beat_track(onset_envelope=env, sr=rate, hop_length=HOP, trim=True)
    frames = np.asarray(frames, dtype=int)
    if frames.size and not _salient(env, frames):
        frames = frames[:0]  # a tracker finds "beats" in anything: these stand out from nothing
    beats = []
    for f in frames:
        a, b = max(0, f - 4), min(env.size, f + 5)
        k = a + int(np.argmax(env[a:b]))
        offset = 0.0
        if 0 < k < env.size - 1:
            den = env[k - 1] - 2 * env[k] + env[k + 1]
            offset = 0.5 * (env[k - 1] - env[k + 1]) / den if den < 0 else 0.0
        peak = (k + offset) * HOP / rate
        beats.append(_attack(y, rate, peak))
    times = np.unique(np.round(np.asarray(beats, dtype=float), 6))
    # bass energy around each beat (downbeats carry the bar's strongest kick)
    spec = np.abs(librosa.stft(y, n_fft=2048, hop_length=HOP)) ** 2
    freqs = librosa.fft_frequencies(sr=rate, n_fft=2048)
    bass = spec[freqs < 160].sum(axis=0)
    idx = np.clip(np.round(times * rate / HOP).astype(int), 0, bass.size - 1)
    if idx.size == 0:
        return times, np.empty(0)
    lows = np.array([bass[max(0, i - 2): i + 6].max() for i in idx])
    peaks = np.array([env[max(0, i - 2): i + 6].max() for i in idx])
    # accent: bass energy and onset strength, each relative to its median over the song
    accent = lows / max(float(np.median(lows)), 1e-12) + peaks / max(float(np.median(peaks)), 1e-12)
    return times, accent


def _steady_fit(times: FloatArray) -> tuple[FloatArray, float] | None:
    """The straight-line grid through ``times`` when every beat lies within STEADY_TOLERANCE of it."""
    period = float(np.median(np.diff(times)))
    k = np.round((times - times[0]) / period)
    if np.any(np.diff(k) <= 0):
        return None
    A = np.stack([np.ones_like(k), k], axis=1)
    (a, p), *_ = np.linalg.lstsq(A, times, rcond=None)
    resid = times - (a + p * k)
    if float(np.max(np.abs(resid))) > STEADY_TOLERANCE:
        return None
    grid = a + p * np.arange(int(k[-1]) + 1)
    return grid, float(p)


def beat_grid(
    path: str | Path,
    *,
    bpm: float | None = None,
    first_beat: float = 0.0,
    meter: int = 4,
    progress: Callable[[str], None] | None = None,
) -> BeatGrid:
    """The :class:`BeatGrid` of the song at ``path`` (module docstring). Raises :class:`AudioError`
    naming the file when it cannot be read, is silent or has no beat.

    Results are kept for the process, keyed by the file's path, size and modification time and the
    arguments (planning a show and reading its plan back analyse the song once)."""
    source = Path(path)
    try:
        stat = source.stat()
        key = (str(source.resolve()), stat.st_size, stat.st_mtime_ns, bpm, first_beat, meter)
    except OSError:
        key = None
    if key is not None and key in _CACHE:
        cached = _CACHE[key]
        return cached if cached.path == source else dataclasses.replace(cached, path=source)
    grid = _beat_grid(source, bpm=bpm, first_beat=first_beat, meter=meter, progress=progress)
    if key is not None:
        if len(_CACHE) >= 32:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = grid
    return grid


_CACHE: dict[tuple[object, ...], BeatGrid] = {}


def _beat_grid(
    path: Path,
    *,
    bpm: float | None,
    first_beat: float,
    meter: int,
    progress: Callable[[str], None] | None,
) -> BeatGrid:
    if isinstance(meter, bool) or not isinstance(meter, int) or not 1 <= meter <= 32:
        raise AudioError(f"meter must be an integer from 1 to 32, got {meter!r}", file=path)
    if progress is not None:
        progress("reading")
    audio = read_audio(path)
    duration = audio.duration
    if bpm is not None:
        if not (isinstance(bpm, (int, float)) and math.isfinite(bpm) and 0 < bpm <= 1000):
            raise AudioError(f"bpm must be a positive number up to 1000, got {bpm!r}", file=path)
        period = 60.0 / float(bpm)
        if not 0.0 <= first_beat < duration:
            raise AudioError(f"first_beat {first_beat:g} s lies outside the song (0 to {duration:.2f} s)", file=path)
        ticks = first_beat + period * np.arange(math.floor((duration - first_beat) / period + 1e-9) + 1)
        grid: FloatArray = np.asarray(ticks[ticks < duration], dtype=np.float64)
        return BeatGrid(beats=grid, downbeats=np.asarray(grid[::meter], dtype=np.float64), tempo=float(bpm),
                        meter=meter, steady=True, source="bpm", duration=duration, path=audio.path)
    if progress is not None:
        progress("tracking beats")
    times, lows = track_beats(audio)
    if times.size < MIN_BEATS:
        raise AudioError(f"no beat found ({times.size} beat-like onsets in {duration:.1f} s); give the tempo as "
                         "`bpm:` for a song without clear beats", file=path)
    fit = _steady_fit(times)
    if fit is not None:
        grid, period = fit
        steady, tempo = True, 60.0 / period
        # bass energy at the grid's beats: from the nearest tracked beat
        nearest = np.argmin(np.abs(times[None, :] - grid[:, None]), axis=1)
        lows_grid = lows[nearest]
    else:
        grid, steady = times, False
        tempo = 60.0 / float(np.median(np.diff(times)))
        lows_grid = lows
    phase = int(np.argmax([lows_grid[p::meter].mean() if lows_grid[p::meter].size else -1.0
                           for p in range(meter)])) if meter > 1 else 0
    return BeatGrid(beats=np.asarray(grid, dtype=float), downbeats=np.asarray(grid[phase::meter], dtype=float),
                    tempo=float(tempo), meter=meter, steady=steady, source="audio", duration=duration,
                    path=audio.path)
