"""Periodic swarm motion primitives (paper section II)."""

from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.primitives.rotation import rigid_rotation, rotation_matrix
from swarmchoreo.primitives.waves import WaveMode, surface_wave

__all__ = ["MotionPrimitive", "WaveMode", "rigid_rotation", "rotation_matrix", "surface_wave"]
