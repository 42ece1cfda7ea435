"""A show set to music: the resolved song and the beat-aligned timeline.

With ``music:`` every segment boundary after the show's start falls on a beat of the song (show
time ``t`` is song time ``t + offset``): an entry given in ``duration_beats`` (whole beats) or
``duration_bars`` (``meter`` beats each) ends that many beats after the beat its start is on; one
given in seconds (takeoff and landing too) ends on the beat nearest to that many seconds later.
Where the tempo drifts the detected beats are used as they are. Frequencies in ``beats`` follow the
song's tempo within their segment (beats in the segment over its duration). The song must be in the
show file's folder or below it (:func:`song_path`). Bad audio -- unreadable, silent, no beat, or a
song that ends before the show -- is a :class:`~swarmchoreo.core.errors.ShowFileError` naming the
song.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmchoreo.core.errors import ShowFileError
from swarmchoreo.core.types import FloatArray
from swarmchoreo.music import AudioError, BeatGrid, beat_grid
from swarmchoreo.show.loader import PathKey
from swarmchoreo.show.model import MusicSpec

__all__ = ["ShowMusic", "resolve_music", "song_path"]

Fail = Callable[[PathKey, str, str | None], ShowFileError]


@dataclass(frozen=True, eq=False)
class ShowMusic:
    """The song of a show: ``path`` the song file used (resolved against the show file's folder),
    ``file`` as the show file names it, ``offset`` the song time (s) at show time 0, ``meter`` beats
    per bar, ``grid`` its :class:`~swarmchoreo.music.BeatGrid` (song times)."""

    path: Path
    file: str
    offset: float
    meter: int
    grid: BeatGrid

    @property
    def tempo(self) -> float:
        """The song's tempo, bpm."""
        return self.grid.tempo

    def beats(self) -> FloatArray:
        """Beat times in show time, s."""
        return self.grid.beats - self.offset

    def downbeats(self) -> FloatArray:
        """Downbeat (bar) times in show time, s."""
        return self.grid.downbeats - self.offset

    def local_tempo(self, start: float, end: float) -> float:
        """Tempo (bpm) between show times ``start`` and ``end``."""
        return self.grid.local_tempo(start + self.offset, end + self.offset)

    def end_after(self, start: float, *, beats: int | None = None, seconds: float | None = None,
                  fail: Callable[[str, str | None], ShowFileError]) -> float:
        """Show time of the boundary ending an entry that starts at ``start``: ``beats`` beats after the
        beat nearest ``start``, or the beat nearest ``start + seconds`` (strictly after ``start``)."""
        grid = self.grid.beats
        song = start + self.offset
        if beats is not None:
            k = self.grid.index_at(song) + int(beats)
        else:
            assert seconds is not None
            k = self.grid.index_at(song + float(seconds))
            while k < grid.size and grid[k] <= song + 1e-6:
                k += 1
        if k >= grid.size:
            wanted = (f"{beats} beats after song time {song:.2f} s" if beats is not None
                      else f"at song time {song + float(seconds or 0):.2f} s")
            raise fail(f"the song {self.path} is shorter than the show: its last beat is at {grid[-1]:.2f} s "
                       f"(of {self.grid.duration:.2f} s), and this entry ends {wanted}",
                       "shorten the show, lower `music.offset`, or use a longer song")
        return float(grid[k]) - self.offset


def song_path(spec: MusicSpec, *, source: Path | None, fail: Fail) -> Path:
    """The path of the song a show file names: ``music.file`` relative to the folder of the show file
    ``source`` (the current directory for a show given as text), confined to that folder.

    A show file is data from anywhere, and its song is read, copied into the plan directory and
    embedded in the viewer and the ``.skyc``: so an absolute path (or ``~``) and a path that leaves
    the folder -- through ``..`` or a symbolic link, resolved -- are refused (ShowFileError at
    ``music.file``); a subfolder is fine."""
    named = spec.file
    base = source.parent if source is not None else Path.cwd()
    hint = "copy the song next to the show file (or into a subfolder) and name it relative to the show file"
    if Path(named).is_absolute() or named.startswith("~") or Path(named).drive:
        raise fail(("music", "file"), f"the song {named!r} is an absolute path: a show's song must be in the show "
                   "file's folder, named relative to it", hint)
    path = base / named
    try:
        folder = base.resolve(strict=False)
        target = path.resolve(strict=False)
    except (OSError, RuntimeError) as exc:  # a symlink loop
        raise fail(("music", "file"), f"the song {named!r} cannot be resolved: {exc}", hint) from None
    if not target.is_relative_to(folder):
        raise fail(("music", "file"), f"the song {named!r} resolves to {target}, outside the show file's folder "
                   f"{folder}: a show's song must be in that folder or below it", hint)
    return path


def resolve_music(spec: MusicSpec, *, source: Path | None, music_file: Path | None, fail: Fail) -> ShowMusic:
    """Find and analyse the show's song (``music_file`` replaces the file the show names, e.g. a plan
    directory's copy or the song given to ``swarmchoreo beats``: the caller's choice, not confined);
    the song the show file names must be in the show file's folder (:func:`song_path`). A
    ShowFileError at ``music.file`` naming the song for any problem."""
    if music_file is not None:
        path = Path(music_file)
    else:
        path = song_path(spec, source=source, fail=fail)
    try:
        grid = beat_grid(path, bpm=spec.bpm, first_beat=spec.first_beat or 0.0, meter=spec.meter)
    except AudioError as exc:
        hint = ("give the tempo as `bpm:` (and `first_beat:`) for a song without clear beats"
                if "no beat" in str(exc) else "the path is relative to the show file" if "no such file" in str(exc)
                else None)
        raise fail(("music", "file"), str(exc), hint) from None
    if not np.all(np.diff(grid.beats) > 0):  # pragma: no cover - the grid is increasing by construction
        raise fail(("music", "file"), f"{path}: the beats are not increasing", None)
    return ShowMusic(path=path, file=spec.file, offset=float(spec.offset), meter=int(spec.meter), grid=grid)
