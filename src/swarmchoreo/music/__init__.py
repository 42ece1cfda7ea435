"""Songs for shows: decoding (``soundfile``), beat and downbeat times (``librosa``'s beat tracker,
refined on the onset envelope), and the compact copy a viewer embeds.

Layer: above ``core`` only; ``show`` builds beat-aligned timelines with it, ``report`` embeds songs.
"""

from swarmchoreo.music.audio import AUDIO_SUFFIXES, Audio, AudioError, ViewerAudio, read_audio, viewer_audio
from swarmchoreo.music.beats import BeatGrid, beat_grid

__all__ = ["AUDIO_SUFFIXES", "Audio", "AudioError", "BeatGrid", "ViewerAudio", "beat_grid", "read_audio",
           "viewer_audio"]
