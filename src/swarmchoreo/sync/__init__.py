"""Motion synchronization (paper section IV): measured frequency responses and compensated references.

* :class:`FrequencyResponse` — per-axis gain/phase look-up table (paper), with a fitted
  :class:`ResponseModel` (second order with delay, third order with delay or rational; one
  :class:`AxisModel` per axis) and a CSV round trip.
* :class:`ResponseSet` — a response per drone name and the fleet's for the others.
* :func:`identify` — sinusoidal tests on a closed-loop simulator passed in (sync never imports sim);
  :func:`identify_from_log` — the same from a recorded flight log; :func:`identify_drones` — every
  drone of any flight log (a show rehearsal included), band by band (:mod:`~swarmchoreo.sync.flightlog`
  reads and writes the logs).
* :func:`learn` — the iterative learning update of each drone's response from its rehearsal.
* :func:`compensate` — the paper's amplitude scaling and phase shift of a motion primitive (eq. 7);
  :func:`compensate_reference` — band-limited, non-causal inversion of a whole reference, transitions
  included (:class:`CompensatedReference`).
"""

from importlib import resources

from swarmchoreo.core.errors import CompensationError
from swarmchoreo.core.types import SetpointPath
from swarmchoreo.sync.compensate import (
    CompensatedReference,
    CorrectionProfile,
    compensate,
    compensate_reference,
    compensation_factors,
    inverse_filter,
)
from swarmchoreo.sync.flightlog import LOG_COLUMNS, DroneRecord, FlightLog, read_flight_log, write_flight_log
from swarmchoreo.sync.identify import (
    DEFAULT_FREQUENCIES_HZ,
    AxisEstimate,
    DroneEstimate,
    SineTestReference,
    default_amplitudes,
    estimate_frequency,
    fit_phasors,
    identify,
    identify_drones,
    identify_from_log,
)
from swarmchoreo.sync.learn import BandUpdate, DroneUpdate, LearningStep, learn
from swarmchoreo.sync.model import MODEL_KINDS, AxisModel, ResponseModel
from swarmchoreo.sync.response import AXES, CSV_COLUMNS, FLEET, FrequencyResponse, TableModel, unwrap_phase
from swarmchoreo.sync.response_set import ResponseSet


def default_response(drone: str = "cf2x_L250", setpoints: SetpointPath | str = SetpointPath.FULL) -> FrequencyResponse:
    """The built-in closed-loop response of ``drone`` for the setpoint path ``setpoints``
    (:class:`~swarmchoreo.core.types.SetpointPath`: ``"full"``, the default, is what the firmware's
    high-level commander flies from an uploaded trajectory and a full-state stream sends;
    ``"position"`` position-only setpoints), identified on the simulator with a 20 ms delay by
    ``identify(drone=drone, setpoints=setpoints, frequencies_hz=0.1, 0.2, ..., 2.0)`` and shipped
    with the package (``swarmchoreo/data/<drone>_<setpoints>.csv``)."""
    path = SetpointPath.parse(setpoints)
    ref = resources.files("swarmchoreo") / "data" / f"{drone}_{path.value}.csv"
    if not ref.is_file():
        raise CompensationError(
            f"no built-in frequency response for drone {drone!r} with {path.value} setpoints; identify one with "
            f"`swarmchoreo identify --drone {drone} -o response.csv`"
        )
    with resources.as_file(ref) as csv_path:
        return FrequencyResponse.from_csv(csv_path)


__all__ = [
    "AXES",
    "CSV_COLUMNS",
    "DEFAULT_FREQUENCIES_HZ",
    "FLEET",
    "LOG_COLUMNS",
    "MODEL_KINDS",
    "AxisEstimate",
    "AxisModel",
    "BandUpdate",
    "CompensatedReference",
    "CorrectionProfile",
    "DroneEstimate",
    "DroneRecord",
    "DroneUpdate",
    "FlightLog",
    "FrequencyResponse",
    "LearningStep",
    "ResponseModel",
    "ResponseSet",
    "SineTestReference",
    "TableModel",
    "compensate",
    "compensate_reference",
    "compensation_factors",
    "default_amplitudes",
    "default_response",
    "estimate_frequency",
    "fit_phasors",
    "identify",
    "identify_drones",
    "identify_from_log",
    "inverse_filter",
    "learn",
    "read_flight_log",
    "unwrap_phase",
    "write_flight_log",
]
