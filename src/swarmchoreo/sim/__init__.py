"""Closed-loop Crazyflie swarm simulation on ``drone-models`` + ``drone-controllers``.

``simulate(reference, t_start=..., t_end=...)`` flies any object with ``evaluate(t, derivative)``
returning (T, N, 3) (a motion primitive, a transition plan, a choreography) on N simulated
Crazyflies: first-principles dynamics with rotor dynamics and the fitted parameters of
``drone_models``, the firmware Mellinger controller of ``drone_controllers`` (position loop 100 Hz,
attitude loop 500 Hz), a setpoint transport delay, rotor saturation and per-drone parameter variation.
The result is a :class:`SimResult` sampled at 100 Hz. Conventions: SI units, rotor speeds in RPM,
quaternions ``xyzw`` (scalar last) body -> world.

Importing this package imports ``drone_models``, which needs ``SCIPY_ARRAY_API=1`` when scipy is
imported: see :mod:`swarmchoreo.sim._deps` for how this works even after scipy was imported.
"""

from __future__ import annotations

import os

os.environ.setdefault("SCIPY_ARRAY_API", "1")  # before scipy is first imported (see _deps for the other case)

from swarmchoreo.sim._deps import available_drones
from swarmchoreo.sim.simulate import (
    COMMAND_PERIOD,
    SetpointDelay,
    SimResult,
    run_simulation,
    simulate,
)
from swarmchoreo.sim.tracking import (
    PhasorError,
    SegmentError,
    Separation,
    ShowSimulation,
    min_separation,
    simulate_show,
)

__all__ = [
    "COMMAND_PERIOD",
    "PhasorError",
    "SegmentError",
    "Separation",
    "SetpointDelay",
    "ShowSimulation",
    "SimResult",
    "available_drones",
    "min_separation",
    "run_simulation",
    "simulate",
    "simulate_show",
]
