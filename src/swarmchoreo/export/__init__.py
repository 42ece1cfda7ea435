"""Exporters: Crazyswarm2 trajectories, streamed setpoints, Skybrush shows.

Every writer fits or samples a choreography (anything with ``n_drones``, ``start``, ``end``,
``segments``, ``evaluate(t, derivative)`` and ``sample(t, drones, derivative)``), writes its output
atomically (temporary sibling, then rename), refuses to overwrite existing output unless
``overwrite=True`` (OutputExistsError), and returns a result object describing what it wrote.
``unverified=True`` marks an export of a choreography whose safety report did not pass; the
writers themselves do not check safety (that is ``choreo.verify()``).
"""

from swarmchoreo.export.crazyswarm import CrazyswarmDrone, CrazyswarmExport, UploadPart, write_crazyswarm
from swarmchoreo.export.setpoints import SetpointsExport, write_setpoints
from swarmchoreo.export.skyc import SkycDrone, SkycExport, write_skyc

__all__ = [
    "CrazyswarmDrone",
    "CrazyswarmExport",
    "SetpointsExport",
    "SkycDrone",
    "SkycExport",
    "UploadPart",
    "write_crazyswarm",
    "write_setpoints",
    "write_skyc",
]
