"""Import ``drone_models`` and ``drone_controllers`` safely, whatever was imported before.

Both packages refuse to import (``RuntimeError``) when ``scipy`` is already in ``sys.modules`` and the
environment variable ``SCIPY_ARRAY_API`` is not ``"1"``; when scipy is not yet imported they set the
variable themselves and import scipy, so that scipy's array-API dispatch is switched on for the whole
process (scipy reads the variable once, when ``scipy._lib._array_api_override`` is first imported).

The rest of swarmchoreo (planning, certification) may import scipy first, so a plain
``os.environ.setdefault`` is not always enough: it does not help when the variable was set to
something else (e.g. ``"0"``) and the check still sees scipy loaded. The robust fix used here:

* scipy not imported yet: ``setdefault("SCIPY_ARRAY_API", "1")`` and import the packages (the
  documented path: scipy then loads with the flag on);
* scipy already imported with the flag off: set the variable to ``"1"`` only for the duration of the
  import, then restore the caller's environment. The flag only changes how scipy dispatches
  *non-NumPy* arrays (JAX, torch, CuPy); swarmchoreo passes NumPy arrays only, for which scipy's
  ``Rotation`` and the packages' functions behave identically with the flag on or off (the test suite
  runs the package path in a subprocess that imports scipy first to check this).
"""

from __future__ import annotations

import os
import sys
from functools import lru_cache
from types import ModuleType


def _import_packages() -> tuple[ModuleType, ModuleType]:
    scipy_loaded = "scipy" in sys.modules
    previous = os.environ.get("SCIPY_ARRAY_API")
    if not scipy_loaded:
        os.environ.setdefault("SCIPY_ARRAY_API", "1")
    elif previous != "1":
        os.environ["SCIPY_ARRAY_API"] = "1"
    try:
        import drone_controllers
        import drone_models
    finally:
        if scipy_loaded and previous != "1":
            if previous is None:
                os.environ.pop("SCIPY_ARRAY_API", None)
            else:
                os.environ["SCIPY_ARRAY_API"] = previous
    return drone_models, drone_controllers


drone_models, drone_controllers = _import_packages()

# Submodules used by the simulator (imported after the guard above has passed).
from drone_controllers.mellinger import params as mellinger_params  # noqa: E402
from drone_controllers.mellinger.control import (  # noqa: E402
    attitude2force_torque,
    force_torque2rotor_vel,
    state2attitude,
)
from drone_models.core import load_params  # noqa: E402
from drone_models.drones import available_drones as _model_drones  # noqa: E402
from drone_models.first_principles import dynamics as first_principles_dynamics  # noqa: E402


@lru_cache(maxsize=1)
def available_drones() -> tuple[str, ...]:
    """Drone names that have both fitted first-principles parameters and Mellinger gains."""
    names = []
    for name in _model_drones:
        try:
            load_params("first_principles", name)
            mellinger_params.StateParams.load(name)
            mellinger_params.AttitudeParams.load(name)
            mellinger_params.ForceTorqueParams.load(name)
        except (KeyError, ValueError):
            continue
        names.append(name)
    return tuple(names)


__all__ = [
    "attitude2force_torque",
    "available_drones",
    "drone_controllers",
    "drone_models",
    "first_principles_dynamics",
    "force_torque2rotor_vel",
    "load_params",
    "mellinger_params",
    "state2attitude",
]
