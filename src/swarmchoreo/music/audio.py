"""Reading songs and compressing them for the viewer (``soundfile``: WAV, FLAC, OGG and MP3).

Every problem with a song raises :class:`AudioError` naming the file: not a regular file (a FIFO,
a device, a directory), larger than :data:`~swarmchoreo.core.inputs.MAX_SONG_BYTES`, unreadable or
not audio, empty, or silent. Samples are mono float32 in [-1, 1] (channels averaged), at the file's rate.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarmchoreo.core.errors import ChoreoError
from swarmchoreo.core.inputs import MAX_SONG_BYTES, InputFile, open_input

__all__ = ["AUDIO_SUFFIXES", "Audio", "AudioError", "ViewerAudio", "read_audio", "viewer_audio"]

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".oga", ".mp3")
"""File types a song may have."""

MAX_SONG_SECONDS = 3 * 3600.0
"""Longest song read, seconds."""

SILENCE_RMS = 1e-4
"""A song whose RMS level (full scale 1) stays below this is silence."""

VIEWER_RATE = 22_050
"""Sample rate of the song embedded in a viewer, Hz."""

_BLOCK = 16_384


class AudioError(ChoreoError, ValueError):
    """A song cannot be used: unreadable, not audio, silent, no beat, or shorter than the show.
    ``file`` is the song's path."""

    def __init__(self, message: str, *, file: str | Path) -> None:
        self.file = str(file)
        super().__init__(f"{file}: {message}")


@dataclass(frozen=True, eq=False)
class Audio:
    """A decoded song: ``samples`` (S,) mono float32, ``rate`` Hz, ``path``; ``duration`` s."""

    samples: NDArray[np.float32]
    rate: int
    path: Path

    @property
    def duration(self) -> float:
        return self.samples.size / float(self.rate)


def audio_module(name: str, file: str | Path) -> Any:
    """Import the optional audio library ``name`` (the ``audio`` extra), or an AudioError saying how
    to install it."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        raise AudioError(f"reading songs needs the {name} package: pip install 'swarmchoreo[audio]'",
                         file=file) from None


def read_audio(path: str | Path) -> Audio:
    """Decode the song at ``path`` (mono float32); :class:`AudioError` if it is not usable audio.

    The file is opened by :func:`swarmchoreo.core.inputs.open_input` before the decoder sees it:
    anything but a regular file (a FIFO, a device, a directory) is refused at once, as is a file
    larger than :data:`~swarmchoreo.core.inputs.MAX_SONG_BYTES`; the decoder reads the opened file,
    never the path."""
    source = Path(path)
    sf = audio_module("soundfile", source)
    try:
        handle = open_input(source, what="song", max_bytes=MAX_SONG_BYTES,
                            error=lambda message: AudioError(message.removeprefix(f"{source}: "), file=source))
    except FileNotFoundError:
        raise AudioError("no such file", file=source) from None
    except OSError as exc:
        raise AudioError(f"cannot be read ({exc.strerror or exc})", file=source) from None
    with handle:
        if source.suffix.lower() not in AUDIO_SUFFIXES:
            raise AudioError(f"not a song file ({source.suffix or 'no suffix'}); use one of "
                             f"{', '.join(AUDIO_SUFFIXES)}", file=source)
        song = _DecoderFile(handle)
        try:
            with sf.SoundFile(song) as decoder:
                if decoder.frames / max(decoder.samplerate, 1) > MAX_SONG_SECONDS:
                    raise AudioError(f"longer than {MAX_SONG_SECONDS / 3600:g} h", file=source)
                rate = decoder.samplerate
                data = decoder.read(dtype="float32", always_2d=True)
        except AudioError:
            raise
        except (RuntimeError, sf.LibsndfileError, OSError, ValueError) as exc:
            song.raise_refusal()
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise AudioError(f"cannot be read as audio ({detail})", file=source) from None
        song.raise_refusal()
    if data.size == 0 or rate <= 0:
        raise AudioError("has no audio samples", file=source)
    mono = np.ascontiguousarray(data.mean(axis=1), dtype=np.float32)
    if not np.all(np.isfinite(mono)):
        raise AudioError("has non-finite samples", file=source)
    rms = math.sqrt(float(np.mean(np.square(mono, dtype=np.float64))))
    if rms < SILENCE_RMS:
        raise AudioError(f"is silent (RMS level {rms:.1e}, {mono.size / rate:.1f} s)", file=source)
    return Audio(samples=mono, rate=int(rate), path=source)


class _DecoderFile:
    """The opened song as libsndfile reads it (through soundfile's virtual I/O callbacks). An
    exception raised inside a callback would only be printed, so a refusal of the guarded file (it
    grew past its cap while read) ends the data here and is raised afterwards by
    :meth:`raise_refusal`."""

    def __init__(self, handle: InputFile) -> None:
        self._handle = handle
        self.name = handle.path  # what soundfile calls the file
        self.refusal: AudioError | None = None

    def __repr__(self) -> str:  # soundfile's messages name the file by repr
        return repr(self.name)

    def readinto(self, buffer: Any) -> int:
        if self.refusal is not None:
            return 0
        try:
            return self._handle.readinto(buffer)
        except AudioError as exc:
            self.refusal = exc
            return 0

    def read(self, size: int = -1) -> bytes:
        if self.refusal is not None:
            return b""
        try:
            return self._handle.read(size)
        except AudioError as exc:
            self.refusal = exc
            return b""

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._handle.seek(offset, whence)

    def tell(self) -> int:
        return self._handle.tell()

    def raise_refusal(self) -> None:
        """Raise the refusal met while decoding, if any."""
        if self.refusal is not None:
            raise self.refusal


@dataclass(frozen=True)
class ViewerAudio:
    """A song as the viewer embeds it: ``data`` bytes of type ``mime``, ``duration`` s."""

    data: bytes
    mime: str
    duration: float


def viewer_audio(path: str | Path, *, quality: float = 0.45) -> ViewerAudio:
    """The song at ``path`` as compact OGG Vorbis (mono, 22.05 kHz; ``quality`` 0..1, libsndfile's
    compression level inverted) for embedding in a viewer. Raises :class:`AudioError`."""
    audio = read_audio(path)
    sf = audio_module("soundfile", path)
    samples = audio.samples
    if audio.rate != VIEWER_RATE:
        soxr = audio_module("soxr", path)
        samples = soxr.resample(samples, audio.rate, VIEWER_RATE).astype(np.float32)
    buffer = io.BytesIO()
    clipped = np.clip(samples, -1.0, 1.0)
    with sf.SoundFile(buffer, "w", samplerate=VIEWER_RATE, channels=1, format="OGG", subtype="VORBIS",
                      compression_level=float(np.clip(1.0 - quality, 0.0, 1.0))) as out:
        for k in range(0, clipped.size, _BLOCK):  # libsndfile's Vorbis encoder crashes on one long write
            out.write(clipped[k:k + _BLOCK])
    return ViewerAudio(data=buffer.getvalue(), mime="audio/ogg", duration=samples.size / VIEWER_RATE)
