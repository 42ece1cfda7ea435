"""The beats figure: a song's waveform with its beats, downbeats and (optionally) a show's segments."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.core.files import check_destination, write_stream_atomic
from swarmchoreo.music.audio import read_audio
from swarmchoreo.music.beats import BeatGrid

__all__ = ["plot_beats"]


def plot_beats(
    grid: BeatGrid,
    path: str | os.PathLike[str],
    *,
    segments: Sequence[Any] = (),
    offset: float = 0.0,
    overwrite: bool = False,
    dpi: int = 110,
) -> Path:
    """Draw the waveform of ``grid``'s song with its beats (thin) and downbeats (thick), and the
    show's ``segments`` (objects with ``name``, ``start``, ``end`` in show time, placed at song time
    ``t + offset``) as coloured bands; write a PNG to ``path`` atomically (``overwrite=False``
    refuses an existing file) and return it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = check_destination(path, overwrite=overwrite, directory=False)
    audio = read_audio(grid.path)
    y = audio.samples
    width = 2400
    step = max(1, y.size // width)
    trimmed = y[: (y.size // step) * step].reshape(-1, step)
    times = (np.arange(trimmed.shape[0]) + 0.5) * step / audio.rate
    fig = Figure(figsize=(14, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.fill_between(times, trimmed.min(axis=1), trimmed.max(axis=1), color="0.55", lw=0)
    for b in grid.beats:
        ax.axvline(float(b), color="tab:blue", lw=0.5, alpha=0.6)
    for b in grid.downbeats:
        ax.axvline(float(b), color="tab:blue", lw=1.6, alpha=0.9)
    colours = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#b07aa1", "#76b7b2", "#edc948", "#ff9da7",
               "#9c755f", "#bab0ac")
    for k, seg in enumerate(segments):
        a, b = float(seg.start) + offset, float(seg.end) + offset
        ax.axvspan(a, b, ymin=0.9, ymax=1.0, color=colours[k % len(colours)], alpha=0.85 if k % 2 == 0 else 0.6)
        ax.text((a + b) / 2, 1.02, str(seg.name), ha="center", va="bottom", fontsize=7, clip_on=False,
                transform=ax.get_xaxis_transform(), rotation=0 if b - a > 3 else 90)
    kind = "steady" if grid.steady else "drifting"
    ax.set_title(f"{grid.path.name}: {grid.tempo:.2f} bpm ({kind}, {grid.source}), {grid.beats.size} beats, "
                 f"meter {grid.meter}", fontsize=10, pad=22 if len(segments) else 6)
    ax.set_xlabel("song time [s]")
    ax.set_ylabel("amplitude")
    ax.set_xlim(0.0, audio.duration)
    ax.set_ylim(-1.05, 1.3 if len(segments) else 1.05)
    fig.tight_layout()
    write_stream_atomic(out, lambda fh: fig.savefig(fh, format="png", dpi=dpi, metadata={"Software": None}),
                        overwrite=overwrite)
    return out
