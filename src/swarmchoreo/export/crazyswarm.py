"""Crazyswarm2 export: piecewise degree-7 trajectories (uav_trajectories CSV), crazyflies.yaml, fly.py.

Output directory layout::

    cf01.csv ... cfNN.csv           one trajectory per drone (a single upload), or
    cf01_part0.csv, cf01_part1.csv  one file per drone and upload when the show is split
    crazyflies.yaml                 Crazyswarm2 ``robots:`` configuration (uri, initial_position, type)
    fly.py                          flight script for Crazyswarm2's Python API (crazyflie_py)
    manifest.json                   pieces, errors, uploads; ``unverified`` flag
    UNVERIFIED                      only for unverified exports (with a loud banner in fly.py)

CSV format (Crazyswarm2 ``crazyflie_py/uav_trajectory.py``): a header line
``duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7``, then one row per piece: its
duration (s) and 4 x 8 polynomial coefficients, lowest power first, in local time ``s`` in
``[0, duration]`` seconds since the start of the piece; positions in metres, yaw 0 rad. Time in a
file starts at 0 at the start of its upload.

Pieces are fitted by Hermite interpolation (derivatives 0..3 of the choreography at both ends),
so consecutive pieces join with continuous position, velocity, acceleration and jerk. The
Crazyflie stores 31 pieces (4096 bytes of trajectory memory, 132 bytes per piece). A show that
needs more is split into uploads of at most 15 pieces that alternate between two memory regions
(trajectory id 1 at piece offset 0, id 2 at offset 15): while one part flies, fly.py uploads the
next into the other region, then starts it with one broadcast when the current part ends. Part
boundaries are common to all drones and placed where the swarm moves slowest. The gap risk:
the next start is sent by the host clock; if it arrives late the drones hold the last setpoint
of the finished part (zero velocity) for that delay, a brief velocity step. With ``split=False``
such a show is refused with ExportError; nothing is ever truncated.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import PRODUCER, atomic_directory, check_destination
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    drone_names,
    dumps_json,
    generator,
)
from swarmchoreo.export._fit import ChoreographyLike, DroneFit, fit_pieces, initial_breaks, tau_to_local_time

__all__ = ["CSV_HEADER", "PIECE_BYTES", "TRAJECTORY_MEMORY_BYTES", "CrazyswarmDrone", "CrazyswarmExport", "UploadPart",
           "write_crazyswarm"]

#: Header line of a uav_trajectories CSV (33 columns).
CSV_HEADER = ",".join(["duration"] + [f"{ax}^{j}" for ax in ("x", "y", "z", "yaw") for j in range(8)])
#: Crazyflie firmware trajectory memory and the size of one uncompressed degree-7 piece.
TRAJECTORY_MEMORY_BYTES = 4096
PIECE_BYTES = 132
MAX_PIECES = TRAJECTORY_MEMORY_BYTES // PIECE_BYTES  # 31
#: Trajectory ids used for the (at most two) memory regions.
TRAJECTORY_IDS = (1, 2)

MIN_PIECE_SECONDS = 1e-3
"""Shortest trajectory piece the fit produces (its time resolution), s: a shorter show cannot be written."""


@dataclass(frozen=True)
class UploadPart:
    """One trajectory upload: show times ``[start, end]`` (s), its trajectory id and piece offset."""

    index: int
    start: float
    end: float
    trajectory_id: int
    piece_offset: int

    @property
    def duration(self) -> float:
        return self.end - self.start

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "start": self.start, "end": self.end, "duration": self.duration,
                "trajectory_id": self.trajectory_id, "piece_offset": self.piece_offset}


@dataclass(frozen=True)
class CrazyswarmDrone:
    """Per drone: name, radio uri, initial position (m), total pieces, pieces per upload, maximum
    sampled position error (m) and the CSV files (one per upload, paths inside the output dir)."""

    name: str
    uri: str
    initial_position: tuple[float, float, float]
    pieces: int
    pieces_per_part: tuple[int, ...]
    max_error: float
    files: tuple[Path, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "uri": self.uri, "initial_position": list(self.initial_position),
                "pieces": self.pieces, "pieces_per_part": list(self.pieces_per_part),
                "max_error_m": self.max_error, "files": [p.name for p in self.files]}


@dataclass(frozen=True)
class CrazyswarmExport:
    """Result of :func:`write_crazyswarm`. ``max_error`` is the largest sampled position error (m)
    over all drones and pieces (sampled every ``sample_step`` s, >= 33 samples per piece); ``tolerance`` is
    the requested bound."""

    out_dir: Path
    drones: tuple[CrazyswarmDrone, ...]
    parts: tuple[UploadPart, ...]
    max_error: float
    tolerance: float
    unverified: bool
    manifest: Path
    config: Path
    script: Path
    files: tuple[Path, ...] = field(default=())

    @property
    def n_pieces(self) -> int:
        return sum(d.pieces for d in self.drones)

    @property
    def max_pieces_per_upload(self) -> int:
        return max(max(d.pieces_per_part) for d in self.drones)

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "parts": [p.to_dict() for p in self.parts],
                "drones": [d.to_dict() for d in self.drones], "max_error_m": self.max_error,
                "tolerance_m": self.tolerance, "unverified": self.unverified}


# -- part planning ---------------------------------------------------------------------------------------


def _choose_part_bounds(choreo: ChoreographyLike, fits: Sequence[DroneFit], budget: int) -> list[float]:
    """Common upload boundaries (start, ..., end) so that no drone has more than ``budget`` pieces of
    ``fits`` (counting a piece cut by a boundary in both parts) in any part; each boundary is the
    time of slowest swarm motion among the candidate breaks in the last half of the feasible window."""
    start, end = float(choreo.start), float(choreo.end)
    breaks = [f.breaks[1:-1] for f in fits]
    all_breaks = np.unique(np.concatenate(breaks)) if breaks else np.zeros(0)
    bounds = [start]
    t_lo = start
    while True:
        t_max = end
        for br in breaks:
            after = br[br > t_lo + 1e-9]
            if after.size >= budget:
                t_max = min(t_max, float(after[budget - 1]))
        if t_max >= end:
            bounds.append(end)
            return bounds
        window_lo = t_lo + 0.5 * (t_max - t_lo)
        cands = all_breaks[(all_breaks > window_lo) & (all_breaks <= t_max)]
        cands = np.unique(np.concatenate([cands, [t_max]]))
        speed = np.linalg.norm(np.asarray(choreo.evaluate(cands, derivative=1)), axis=-1).max(axis=1)
        best = float(speed.min())
        # Latest candidate within a hair of the slowest: fewer parts for the same gap risk.
        t_b = float(cands[np.flatnonzero(speed <= best + 1e-6)[-1]])
        bounds.append(t_b)
        t_lo = t_b


def _pieces_per_part(fit: DroneFit, bounds: Sequence[float]) -> list[int]:
    mids = 0.5 * (fit.breaks[:-1] + fit.breaks[1:])
    return [int(np.count_nonzero((mids > a) & (mids < b))) for a, b in itertools.pairwise(bounds)]


def _fit_with_parts(
    choreo: ChoreographyLike, *, max_error: float, max_pieces: int, split: bool, names: Sequence[str],
    sample_step: float,
) -> tuple[list[DroneFit], list[float], int]:
    """Fit all drones and plan uploads; returns (fits, part boundaries, capacity per part)."""
    base = initial_breaks(choreo)
    cache: dict[Any, Any] = {}
    fits = fit_pieces(choreo, base, max_error=max_error, sample_step=sample_step, drone_names=names, cache=cache)
    worst = max(range(len(fits)), key=lambda d: fits[d].n_pieces)
    if fits[worst].n_pieces <= max_pieces:
        return fits, [float(choreo.start), float(choreo.end)], max_pieces
    if not split:
        raise ExportError(
            f"{names[worst]} needs {fits[worst].n_pieces} trajectory pieces for a {max_error * 1e3:g} mm fit, but a "
            f"Crazyflie holds {max_pieces} per upload ({TRAJECTORY_MEMORY_BYTES} bytes, {PIECE_BYTES} per piece). "
            "Allow splitting into several uploads (split=True), loosen max_error, or stream setpoints instead."
        )
    capacity = max_pieces // 2
    if capacity < 2:
        raise ExportError(f"max_pieces={max_pieces} leaves fewer than 2 pieces per memory region; cannot split")
    for budget in range(capacity, 0, -1):
        bounds = _choose_part_bounds(choreo, fits, budget)
        merged = np.unique(np.concatenate([base, bounds]))
        refit = fit_pieces(choreo, merged, max_error=max_error, sample_step=sample_step, drone_names=names,
                           cache=cache)
        if all(max(_pieces_per_part(f, bounds)) <= capacity for f in refit):
            return refit, bounds, capacity
    raise ExportError(f"cannot split the show into uploads of at most {capacity} pieces per drone")


# -- file contents ---------------------------------------------------------------------------------------


def _csv_text(fit: DroneFit, lo: float, hi: float) -> tuple[str, int]:
    """CSV for the pieces of ``fit`` inside [lo, hi]; returns (text, piece count)."""
    mids = 0.5 * (fit.breaks[:-1] + fit.breaks[1:])
    sel = np.flatnonzero((mids > lo) & (mids < hi))
    h = fit.durations[sel]
    local = tau_to_local_time(fit.coeffs[sel], h)  # (P, 3, 8)
    lines = [CSV_HEADER]
    zeros = ["0.0"] * 8
    for p in range(sel.size):
        row = [repr(float(h[p]))]
        for ax in range(3):
            row.extend(repr(float(v)) for v in local[p, ax])
        row.extend(zeros)  # yaw
        lines.append(",".join(row))
    return "\n".join(lines) + "\n", int(sel.size)


def default_uri(index: int) -> str:
    """Placeholder radio uri for drone ``index`` (0-based): address E7E7E7E7XX with XX = index + 1 in
    hex, 15 drones per Crazyradio (radio index = index // 15), channel 80, 2M. Edit to your setup."""
    ident = index + 1
    address = f"E7E7E7E7{ident:02X}" if ident < 256 else f"E7E7E7{ident:04X}"
    return f"radio://{index // 15}/80/2M/{address}"


def _yaml_text(names: Sequence[str], uris: Sequence[str], home: np.ndarray, robot_type: str, title: str) -> str:
    robots = {
        name: {"enabled": True, "uri": uri, "initial_position": [round(float(v), 6) for v in home[i]],
               "type": robot_type}
        for i, (name, uri) in enumerate(zip(names, uris, strict=True))
    }
    doc = {
        "fileversion": 3,
        "robots": robots,
        "robot_types": {
            robot_type: {
                "motion_capture": {"enabled": True, "marker": "default_single_marker", "dynamics": "default"},
                "big_quad": False,
                "battery": {"voltage_warning": 3.8, "voltage_critical": 3.7},
            }
        },
        "all": {
            "firmware_logging": {"enabled": False},
            "firmware_params": {
                "commander": {"enHighLevel": 1},
                "stabilizer": {"estimator": 2, "controller": 2},
                "locSrv": {"extPosStdDev": 1e-3, "extQuatStdDev": 0.05},
            },
            "broadcasts": {"num_repeats": 15, "delay_between_repeats_ms": 1},
        },
    }
    header = (
        f"# Crazyswarm2 configuration for '{title}' ({len(names)} drones), written by {generator()}.\n"
        "# initial_position: where each drone must stand before fly.py starts (metres, world frame).\n"
        "# The uri values are placeholders: edit them to match your radios and Crazyflie addresses.\n"
        "# Controller 2 (Mellinger) and the Kalman estimator (2) with motion capture, as in Crazyswarm2's default.\n"
    )
    return header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120)


_SCRIPT = '''#!/usr/bin/env python3
"""Fly the choreography {title!r} ({n} drones, {duration:.3f} s) with Crazyswarm2's Python API.
{banner}
Written by {generator}. Files: the trajectory CSVs next to this script, crazyflies.yaml, manifest.json.

1. Start the Crazyswarm2 server with the configuration next to this script:
       ros2 launch crazyflie launch.py crazyflies_yaml_file:=$PWD/crazyflies.yaml
2. Put every drone on the ground at its initial_position (see crazyflies.yaml).
3. Run:  python3 fly.py{run_flag}

The takeoff and the landing are part of the trajectories, so no separate takeoff is sent: all
trajectories are uploaded, then one broadcast starts them on every drone at once (absolute
coordinates: relative=False). {parts_doc}
At the end a land command ends the high-level trajectory and stops the motors.
Options: --skip-position-check (do not compare the measured start positions with the plan).
"""

import sys
from pathlib import Path

import numpy as np
from crazyflie_py import Crazyswarm
from crazyflie_py.uav_trajectory import Trajectory

HERE = Path(__file__).resolve().parent
UNVERIFIED = {unverified}
# name -> planned position at the start of the show (m)
START_POSITIONS = {{
{start_positions}
}}
# One upload per part: (CSV suffix, show start time s, show end time s, trajectory id, piece offset)
PARTS = [
{parts}
]
MAX_START_OFFSET = 0.10  # m: refuse to start if a drone stands farther than this from its start
UPLOAD_MARGIN = 0.25  # s: the next part must be uploaded at least this long before it is needed
LAND_HEIGHT = {land_height!r}  # m: lowest final height of the choreography
LAND_DURATION = 1.0  # s


def load_trajectories():
    trajectories = {{}}
    for name in START_POSITIONS:
        trajectories[name] = []
        for suffix, _start, _end, _tid, _offset in PARTS:
            traj = Trajectory()
            traj.loadcsv(HERE / (name + suffix + ".csv"))
            trajectories[name].append(traj)
    return trajectories


def upload(allcfs, trajectories, k):
    _suffix, _start, _end, tid, offset = PARTS[k]
    for name in START_POSITIONS:
        allcfs.crazyfliesByName[name].uploadTrajectory(tid, offset, trajectories[name][k])


def main():
    if UNVERIFIED and "--unverified-ok" not in sys.argv:
        print("REFUSING TO FLY: this export is UNVERIFIED (its safety report did not pass).", file=sys.stderr)
        print("Pass --unverified-ok only if you accept that separation and limits are not guaranteed.",
              file=sys.stderr)
        return 2
    trajectories = load_trajectories()
    swarm = Crazyswarm()
    time_helper = swarm.timeHelper
    allcfs = swarm.allcfs

    missing = [name for name in START_POSITIONS if name not in allcfs.crazyfliesByName]
    if missing:
        print("these drones are not in the running Crazyswarm2 server: " + ", ".join(missing), file=sys.stderr)
        return 1
    if "--skip-position-check" not in sys.argv:
        for name, planned in START_POSITIONS.items():
            cf = allcfs.crazyfliesByName[name]
            measured = np.asarray(cf.get_position(), dtype=float)
            offset = float(np.linalg.norm(measured - np.asarray(planned)))
            if offset > MAX_START_OFFSET:
                print(f"{{name}} stands {{offset:.2f}} m from its start position {{planned}}; not starting",
                      file=sys.stderr)
                return 1

    # Parts 0 and 1 use different memory regions, so both fit before the start.
    for k in range(min(2, len(PARTS))):
        upload(allcfs, trajectories, k)

    t0 = time_helper.time()
    allcfs.startTrajectory(PARTS[0][3], timescale=1.0, reverse=False, relative=False)
    for k in range(len(PARTS)):
        part_end = t0 + PARTS[k][2] - PARTS[0][1]
        if k + 1 < len(PARTS):
            if k >= 1:
                # Part k flies from the other region; part k + 1 replaces part k - 1.
                upload(allcfs, trajectories, k + 1)
            if time_helper.time() > part_end - UPLOAD_MARGIN:
                print(f"upload of part {{k + 1}} finished too late; landing now", file=sys.stderr)
                allcfs.land(targetHeight=LAND_HEIGHT, duration=3.0)
                time_helper.sleep(3.5)
                return 1
        time_helper.sleep(max(0.0, part_end - time_helper.time()))
        if k + 1 < len(PARTS):
            allcfs.startTrajectory(PARTS[k + 1][3], timescale=1.0, reverse=False, relative=False)

    allcfs.land(targetHeight=LAND_HEIGHT, duration=LAND_DURATION)
    time_helper.sleep(LAND_DURATION + 0.5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
'''

_BANNER = '''
##############################################################################################
#  UNVERIFIED EXPORT: the safety report of this choreography did not pass (or was not run).  #
#  Separation, geofence and dynamic limits are NOT guaranteed. This script refuses to run    #
#  unless given --unverified-ok.                                                             #
##############################################################################################
'''


def _script_text(
    *, title: str, names: Sequence[str], home: np.ndarray, parts: Sequence[UploadPart], suffixes: Sequence[str],
    duration: float, land_height: float, unverified: bool,
) -> str:
    starts = "\n".join(
        f"    {name!r}: ({float(home[i, 0])!r}, {float(home[i, 1])!r}, {float(home[i, 2])!r}),"
        for i, name in enumerate(names)
    )
    part_lines = "\n".join(
        f"    ({suffixes[p.index]!r}, {p.start!r}, {p.end!r}, {p.trajectory_id}, {p.piece_offset}),"
        for p in parts
    )
    if len(parts) == 1:
        parts_doc = "The whole show fits one upload."
    else:
        parts_doc = (
            f"The show is split into {len(parts)} uploads that alternate between two\n"
            "trajectory memory regions: while one part flies, the next is uploaded into the other region and\n"
            "started by broadcast when the current part ends. Gap risk: if that start arrives late, the drones\n"
            "hold the final setpoint of the finished part (zero velocity) until it does. If an upload is not\n"
            "done in time the script lands all drones instead of continuing."
        )
    return _SCRIPT.format(
        title=title, n=len(names), duration=duration, banner=_BANNER if unverified else "", generator=generator(),
        run_flag=" --unverified-ok" if unverified else "", parts_doc=parts_doc, unverified=bool(unverified),
        start_positions=starts, parts=part_lines, land_height=round(float(land_height), 4),
    )


# -- the writer ------------------------------------------------------------------------------------------


def write_crazyswarm(
    choreo: ChoreographyLike,
    out_dir: str | os.PathLike[str],
    *,
    unverified: bool = False,
    max_error: float = 1e-3,
    max_pieces: int = MAX_PIECES,
    split: bool = True,
    names: Sequence[str] | None = None,
    uris: Sequence[str] | None = None,
    robot_type: str = "cf21",
    overwrite: bool = False,
    sample_step: float = 0.01,
) -> CrazyswarmExport:
    """Write a Crazyswarm2 export of ``choreo`` into the directory ``out_dir`` (see the module doc).

    ``max_error`` (m) bounds each drone's position error against ``choreo.evaluate``, sampled every
    ``sample_step`` s (at least 33 samples per piece). ``max_pieces`` is the Crazyflie's piece
    capacity per upload (31); a longer show is split into uploads of ``max_pieces // 2`` pieces when
    ``split`` (else ExportError). ``names`` (default cf01, cf02, ...) and ``uris`` (default
    :func:`default_uri`) go to crazyflies.yaml with ``robot_type``. ``unverified=True`` marks the
    export (manifest flag, UNVERIFIED file, banner and refusal to run in fly.py). The directory is
    written atomically; an existing non-empty ``out_dir`` raises OutputExistsError unless
    ``overwrite``. This function does not check safety: that is ``choreo.verify()``'s job.
    """
    n, start, end = check_choreography(choreo)
    if end - start < MIN_PIECE_SECONDS:
        raise ExportError(
            f"the show lasts {end - start:.3g} s, shorter than one trajectory piece of the Crazyswarm export "
            f"({MIN_PIECE_SECONDS * 1e3:g} ms time resolution); make it longer"
        )
    if not (np.isfinite(max_error) and max_error > 0):
        raise ExportError(f"max_error must be a positive number of metres, got {max_error!r}")
    if max_pieces < 1:
        raise ExportError(f"max_pieces must be >= 1, got {max_pieces}")
    drone_ids = drone_names(n, names)
    radio = [default_uri(i) for i in range(n)] if uris is None else [str(u) for u in uris]
    if len(radio) != n:
        raise ExportError(f"need {n} uris, got {len(radio)}")
    dest = check_destination(out_dir, overwrite=overwrite, directory=True, marker="manifest.json")

    fits, bounds, capacity = _fit_with_parts(
        choreo, max_error=max_error, max_pieces=max_pieces, split=split, names=drone_ids, sample_step=sample_step
    )
    multi = len(bounds) > 2
    parts = tuple(
        UploadPart(index=k, start=float(a), end=float(b), trajectory_id=TRAJECTORY_IDS[k % 2] if multi else 1,
                   piece_offset=(k % 2) * capacity if multi else 0)
        for k, (a, b) in enumerate(itertools.pairwise(bounds))
    )
    suffixes = [f"_part{k}" if multi else "" for k in range(len(parts))]
    t_ends = np.array([start, end])
    home = np.asarray(choreo.evaluate(t_ends, derivative=0), dtype=float)  # (2, N, 3)
    title = choreography_name(choreo)

    drones: list[CrazyswarmDrone] = []
    with atomic_directory(dest, overwrite=overwrite) as tmp:
        for d, fit in enumerate(fits):
            files: list[Path] = []
            counts: list[int] = []
            for part, suffix in zip(parts, suffixes, strict=True):
                text, count = _csv_text(fit, part.start, part.end)
                if count > (capacity if multi else max_pieces):
                    raise ExportError(f"internal: {drone_ids[d]} part {part.index} has {count} pieces")
                fname = f"{drone_ids[d]}{suffix}.csv"
                (tmp / fname).write_text(text, encoding="utf-8")
                files.append(dest / fname)
                counts.append(count)
            drones.append(CrazyswarmDrone(
                name=drone_ids[d], uri=radio[d], initial_position=tuple(float(v) for v in home[0, d]),  # type: ignore[arg-type]
                pieces=fit.n_pieces, pieces_per_part=tuple(counts), max_error=fit.max_error, files=tuple(files),
            ))
        (tmp / "crazyflies.yaml").write_text(_yaml_text(drone_ids, radio, home[0], robot_type, title), encoding="utf-8")
        (tmp / "fly.py").write_text(
            _script_text(title=title, names=drone_ids, home=home[0], parts=parts, suffixes=suffixes,
                         duration=end - start, land_height=float(home[1, :, 2].min()), unverified=unverified),
            encoding="utf-8",
        )
        measured = max(d.max_error for d in drones)
        manifest = {
            "format": "crazyswarm2-uav-trajectories",
            "producer": PRODUCER,
            "generator": generator(),
            "choreography": title,
            "unverified": bool(unverified),
            "n_drones": n,
            "start": start,
            "end": end,
            "duration": end - start,
            "csv_header": CSV_HEADER,
            "polynomial": {"degree": 7, "time": "local to each piece, seconds", "continuity": "C3 (Hermite)"},
            "tolerance_m": float(max_error),
            "max_error_m": measured,
            "error_sample_step_s": sample_step,
            "max_pieces_per_upload": max_pieces,
            "split": multi,
            "parts": [p.to_dict() for p in parts],
            "drones": [dr.to_dict() for dr in drones],
            "files": {"config": "crazyflies.yaml", "script": "fly.py"},
        }
        (tmp / "manifest.json").write_text(dumps_json(manifest), encoding="utf-8")
        if unverified:
            (tmp / "UNVERIFIED").write_text(UNVERIFIED_TEXT, encoding="utf-8")
    all_files = [f for dr in drones for f in dr.files]
    all_files += [dest / "crazyflies.yaml", dest / "fly.py", dest / "manifest.json"]
    if unverified:
        all_files.append(dest / "UNVERIFIED")
    return CrazyswarmExport(
        out_dir=dest, drones=tuple(drones), parts=parts, max_error=measured, tolerance=float(max_error),
        unverified=bool(unverified), manifest=dest / "manifest.json", config=dest / "crazyflies.yaml",
        script=dest / "fly.py", files=tuple(all_files),
    )
