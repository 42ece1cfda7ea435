"""Exporters: Crazyswarm2 trajectories, streamed setpoints, Skybrush shows, cflib compressed trajectories.

Every writer fits or samples a choreography (anything with ``n_drones``, ``start``, ``end``,
``segments``, ``evaluate(t, derivative)`` and ``sample(t, drones, derivative)``), writes its output
atomically (temporary sibling, then rename), refuses to overwrite existing output unless
``overwrite=True`` (OutputExistsError), and returns a result object describing what it wrote.
``unverified=True`` marks an export of a choreography whose safety report did not pass; the
writers themselves do not check safety (that is ``choreo.verify()``). ``evidence`` (a JSON object
from the workflow: what the verdict rests on, and what of it could not be re-derived when the export
was written) goes into every manifest (``.skyc``: its ``meta``) as ``evidence``.

Every manifest records ``compensated_for_setpoints`` (the setpoint path the command was
compensated for: its ``setpoints`` attribute, ``"position"`` where it has none) and
``consumer_setpoints`` (the path that flies the export), and :data:`CONSUMER_SETPOINTS` gives the
latter per format name, so a workflow can compensate each export for its consumer.
"""

from types import MappingProxyType

from swarmchoreo.export import cflib as _cflib
from swarmchoreo.export import crazyswarm as _crazyswarm
from swarmchoreo.export import setpoints as _setpoints
from swarmchoreo.export import skyc as _skyc
from swarmchoreo.export.cflib import CflibDrone, CflibExport, CflibPart, write_cflib
from swarmchoreo.export.crazyswarm import CrazyswarmDrone, CrazyswarmExport, UploadPart, write_crazyswarm
from swarmchoreo.export.setpoints import SetpointsExport, write_setpoints
from swarmchoreo.export.skyc import SkycDrone, SkycExport, write_skyc

#: The setpoint path each export format's consumer flies, by format name: uploaded Crazyswarm2
#: trajectories and Skybrush shows are flown by the firmware's high-level commander (position,
#: velocity, acceleration and body rates fed forward); the stream is sent as full-state setpoints.
CONSUMER_SETPOINTS = MappingProxyType({
    "crazyswarm": _crazyswarm.CONSUMER_SETPOINTS,
    "setpoints": _setpoints.CONSUMER_SETPOINTS,
    "skyc": _skyc.CONSUMER_SETPOINTS,
    "cflib": _cflib.CONSUMER_SETPOINTS,
})


def consumer_setpoints(fmt: str) -> str:
    """The setpoint path (``"position"`` or ``"full"``) that flies export format ``fmt``."""
    try:
        return CONSUMER_SETPOINTS[str(fmt)]
    except KeyError:
        raise ValueError(f"unknown export format {fmt!r}; expected one of {', '.join(CONSUMER_SETPOINTS)}") from None


__all__ = [
    "CONSUMER_SETPOINTS",
    "CflibDrone",
    "CflibExport",
    "CflibPart",
    "CrazyswarmDrone",
    "CrazyswarmExport",
    "SetpointsExport",
    "SkycDrone",
    "SkycExport",
    "UploadPart",
    "consumer_setpoints",
    "write_cflib",
    "write_crazyswarm",
    "write_setpoints",
    "write_skyc",
]
