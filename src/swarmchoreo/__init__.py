"""swarmchoreo: fast, safe and synchronized quadrotor swarm performances.

The pipeline (one stage per subpackage, data flows one way)::

    show/ -> primitives/ -> planning/ -> sync/ -> sim/ -> verify/ -> export/ -> viz/

Conventions: SI units (m, s, rad); absolute show time ``t``; positions (..., N, 3); evaluating at
times (T,) returns (T, N, 3); ``derivative=k`` gives the k-th time derivative from coefficients.
Collision model: drones i, j are separated iff ``||E^-1 (p_i - p_j)|| >= 1`` with
``E = diag(radii)``.
"""

from __future__ import annotations

import importlib
from typing import Any

from swarmchoreo.core.errors import (
    ChoreoError,
    CompensationError,
    ExportError,
    LimitsError,
    LogFormatError,
    OutputExistsError,
    PlanFileError,
    PlanMismatchError,
    PlanningError,
    PrimitiveError,
    ShowFileError,
    SimulationError,
    UnsafeError,
)
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.primitives import MotionPrimitive, WaveMode, rigid_rotation, surface_wave

__version__ = "0.1.0"

# Heavier stages load on first use so that `import swarmchoreo` (and the CLI) start fast.
_LAZY: dict[str, str] = {
    "layouts": "swarmchoreo.primitives.layouts",
    "check_primitive": "swarmchoreo.primitives.checks",
    "PrimitiveCheck": "swarmchoreo.primitives.checks",
    "load_show": "swarmchoreo.show",
    "loads_show": "swarmchoreo.show",
    "Show": "swarmchoreo.show",
    "plan_transition": "swarmchoreo.planning",
    "TransitionPlan": "swarmchoreo.planning",
    "plan_show": "swarmchoreo.choreography",
    "Choreography": "swarmchoreo.choreography",
    "SafetyReport": "swarmchoreo.choreography.proof",
    "simulate": "swarmchoreo.sim",
    "SimResult": "swarmchoreo.sim",
    "FrequencyResponse": "swarmchoreo.sync",
    "ResponseSet": "swarmchoreo.sync",
    "identify_drones": "swarmchoreo.sync",
    "read_flight_log": "swarmchoreo.sync",
    "rehearse": "swarmchoreo.choreography.rehearsal",
    "Rehearsal": "swarmchoreo.choreography.rehearsal",
    "ResponseModel": "swarmchoreo.sync",
    "identify": "swarmchoreo.sync",
    "identify_from_log": "swarmchoreo.sync",
    "compensate": "swarmchoreo.sync",
    "compensate_reference": "swarmchoreo.sync",
    "CompensatedReference": "swarmchoreo.sync",
    "default_response": "swarmchoreo.sync",
    "verify_choreography": "swarmchoreo.choreography.proof",
    "write_crazyswarm": "swarmchoreo.export",
    "write_setpoints": "swarmchoreo.export",
    "write_skyc": "swarmchoreo.export",
    "write_plan": "swarmchoreo.io.planfile",
    "read_plan": "swarmchoreo.io.planfile",
    "preview_primitive": "swarmchoreo.report.preview",
    "write_viewer": "swarmchoreo.report.viewer",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'swarmchoreo' has no attribute {name!r}")
    mod = importlib.import_module(module)
    value = mod if module.endswith("." + name) else getattr(mod, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ChoreoError",
    "CompensationError",
    "Ellipsoid",
    "ExportError",
    "Limits",
    "LimitsError",
    "LogFormatError",
    "MotionPrimitive",
    "OutputExistsError",
    "PlanFileError",
    "PlanMismatchError",
    "PlanningError",
    "PrimitiveError",
    "ShowFileError",
    "SimulationError",
    "UnsafeError",
    "WaveMode",
    "__version__",
    "rigid_rotation",
    "surface_wave",
    *_LAZY,
]
