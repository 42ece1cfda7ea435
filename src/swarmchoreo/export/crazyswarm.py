"""Crazyswarm2 export: piecewise degree-7 trajectories (uav_trajectories CSV), crazyflies.yaml, fly.py.

Output directory layout::

    cf01.csv ... cfNN.csv           one trajectory per drone (a single upload), or
    cf01_part0.csv, cf01_part1.csv  one file per drone and upload when the show is split
    cf01_home.csv ...               two constant pieces per drone: the hold at its start position
    crazyflies.yaml                 Crazyswarm2 configuration (fileversion 3) for the cpp, cflib and sim backends
    fly.py                          flight script for Crazyswarm2's Python API (crazyflie_py); ``--dry-run``
    manifest.json                   pieces, errors, uploads, start scheme, boundary speeds; ``unverified`` flag
    UNVERIFIED                      only for unverified exports (with a loud banner in fly.py)

CSV format (Crazyswarm2 ``crazyflie_py/uav_trajectory.py``): a header line
``duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7``, then one row per piece: its
duration (s) and 4 x 8 polynomial coefficients, lowest power first, in local time ``s`` in
``[0, duration]`` seconds since the start of the piece; positions in metres, yaw 0 rad. Every file
has at least two rows: upstream ``Trajectory.loadcsv`` reads with ``np.loadtxt`` without
``ndmin=2``, so a one-row file would load as a 1-D array and fail (a single piece is written as its
two halves, the same polynomial).

Pieces are fitted by Hermite interpolation (derivatives 0..3 of the command at both ends), so
consecutive pieces join with continuous position, velocity, acceleration and jerk. The Crazyflie
stores 31 pieces (4096 bytes of trajectory memory, 132 bytes per piece); the error reported after
the firmware's own rounding stores and evaluates the coefficients in float32 as the firmware does.

Start scheme (why): Crazyswarm2's C++ backend sends every broadcast ``start_trajectory`` as a
relative start (crazyflie_cpp ``CrazyflieBroadcaster::startTrajectory`` has no ``relative``
argument) and repeats it ``all.broadcasts.num_repeats`` times ``delay_between_repeats_ms`` apart
(the export writes both: :data:`BROADCAST_REPEATS`, :data:`BROADCAST_DELAY_MS`); the firmware
(``planner.c: plan_start_trajectory``) shifts a relative trajectory by (last setpoint - trajectory
start), and while the high-level commander is idle the last setpoint is the state estimate
(``crtp_commander_high_level.c: crtpCommanderHighLevelGetSetpoint``). So fly.py

1. starts a two-piece hold at each drone's exact start position by UNICAST ``start_trajectory``
   with ``relative=False`` (honoured by every backend's unicast service): every planner's last
   setpoint becomes exactly (in float32) the first coefficient of its part-0 trajectory, so part
   0's relative start shifts by exactly zero;
2. starts each part by one BROADCAST with ``relative=True`` (what the C++ backend does anyway, so
   all backends behave alike), scheduled against one clock: show time is wall time since the first
   part's start, and each broadcast is sent :data:`START_LEAD` (the repeats' span) before its part's
   show time, so the last repeat lands on the boundary. Parts hand over in flight: the next part
   continues the previous one's motion (the fit is C3 across the boundary; no leading hold), and
   each repeat restarts it from where the drone's setpoint is, so the shifts of the repeats cancel
   to first order and what is left is the part's timing error times the change of velocity since
   the boundary (``jump_per_ms_of_timing_error_m``), never accumulated: every start is timed on the
   show clock, never by a sum of sleeps;
3. boundaries go where the fastest drone is slowest (the manifest states that worst speed).

Every drone of a radio starts on the same broadcast packet, so the start skew between drones is
that of the backend's broadcast (zero on one radio; the cflib backend sends one unicast per link
instead, a few milliseconds apart). A show that needs more pieces than one upload is split into
uploads that alternate between two memory regions (trajectory ids 1 and 2 at piece offsets 0 and
``(max_pieces - 2) // 2``; the home hold is trajectory 3 in the last two pieces). With
``split=False`` such a show is refused with ExportError; nothing is ever truncated.

Landing: upstream's ``land()`` advises a target a few centimetres above the floor, so fly.py hands
over to ``land(height=final height + LAND_CLEARANCE)`` at the instant the first drone's planned
descent reaches that height, instead of flying the trajectory down to the floor.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from swarmchoreo.core.errors import ExportError
from swarmchoreo.core.files import atomic_directory, check_destination
from swarmchoreo.core.text import comment_text
from swarmchoreo.export._common import (
    UNVERIFIED_TEXT,
    check_choreography,
    choreography_name,
    drone_names,
    dumps_json,
    generator,
    manifest_head,
    radio_uris,
)
from swarmchoreo.export._fit import (
    LAND_CLEARANCE,
    ChoreographyLike,
    DroneFit,
    choose_part_bounds,
    fit_pieces,
    initial_breaks,
    landing,
    max_speed,
    pieces_per_part,
    tau_to_local_time,
    velocity_change,
)
from swarmchoreo.export._scripts import FLY_SCRIPT, POSE_FREQUENCY_HZ, render

__all__ = ["CONSUMER_SETPOINTS", "CSV_HEADER", "PIECE_BYTES", "TRAJECTORY_MEMORY_BYTES", "CrazyswarmDrone",
           "CrazyswarmExport", "UploadPart", "write_crazyswarm"]

#: Header line of a uav_trajectories CSV (33 columns).
CSV_HEADER = ",".join(["duration"] + [f"{ax}^{j}" for ax in ("x", "y", "z", "yaw") for j in range(8)])
#: Crazyflie firmware trajectory memory and the size of one uncompressed degree-7 piece.
TRAJECTORY_MEMORY_BYTES = 4096
PIECE_BYTES = 132
MAX_PIECES = TRAJECTORY_MEMORY_BYTES // PIECE_BYTES  # 31
#: Trajectory ids used for the (at most two) memory regions, and for the hold at the start position.
TRAJECTORY_IDS = (1, 2)
HOME_HOLD_ID = 3
#: The setpoint path that flies this export: the firmware's high-level commander evaluates the
#: uploaded polynomials and feeds position, velocity, acceleration and body rates forward.
CONSUMER_SETPOINTS = "full"

HOME_HOLD = 1.0
"""Duration of the hold at the start position, s (the planner keeps holding after it ends)."""
HOME_HOLD_PIECES = 2
"""Pieces of the home hold (two, so that upstream's CSV reader can load it), in the last pieces of memory."""
BROADCAST_REPEATS = 15
BROADCAST_DELAY_MS = 1
"""``all.broadcasts`` of crazyflies.yaml (Crazyswarm2's defaults): the C++ server sends every
broadcast this many times, this many milliseconds apart."""
START_LEAD = (BROADCAST_REPEATS - 1) * BROADCAST_DELAY_MS * 1e-3
"""fly.py sends each part's broadcast this long before its show time, s: the last repeat lands on it."""
TIMING_ERROR = 0.005
"""Start timing error the manifest evaluates (early or late), s: a few milliseconds, what a host's
sleep and a radio's send add."""

MIN_PIECE_SECONDS = 1e-3
"""Shortest trajectory piece the fit produces (its time resolution), s: a shorter show cannot be written."""


@dataclass(frozen=True)
class UploadPart:
    """One trajectory upload: show times ``[start, end]`` (s), its trajectory id and piece offset,
    the fastest drone's planned speed at ``start`` and over the part (m/s, sampled every 10 ms) and
    the largest change of a drone's velocity from ``start`` over the part (m/s): a relative start
    ``d`` ms early leaves the drone up to ``velocity_change * d`` mm off the plan, one ``d`` ms late
    up to ``max_speed * d`` mm."""

    index: int
    start: float
    end: float
    trajectory_id: int
    piece_offset: int
    start_speed: float = 0.0
    max_speed: float = 0.0
    velocity_change: float = 0.0

    @property
    def duration(self) -> float:
        return self.end - self.start

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "start": self.start, "end": self.end, "duration": self.duration,
                "trajectory_id": self.trajectory_id, "piece_offset": self.piece_offset,
                "start_speed_m_s": self.start_speed, "max_speed_m_s": self.max_speed,
                "velocity_change_m_s": self.velocity_change,
                "error_per_ms_of_start_error_m": max(self.velocity_change, self.max_speed) * 1e-3}


@dataclass(frozen=True)
class CrazyswarmDrone:
    """Per drone: name, radio uri, initial position (m), total plan pieces, pieces per upload,
    maximum sampled position error (m; float64 and after float32 storage) and the
    CSV files (one per upload, then the home hold; paths inside the output dir)."""

    name: str
    uri: str
    initial_position: tuple[float, float, float]
    pieces: int
    pieces_per_part: tuple[int, ...]
    max_error: float
    files: tuple[Path, ...]
    max_error_float32: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "uri": self.uri, "initial_position": list(self.initial_position),
                "pieces": self.pieces, "pieces_per_part": list(self.pieces_per_part),
                "max_error_m": self.max_error, "max_error_float32_m": self.max_error_float32,
                "files": [p.name for p in self.files[:-1]], "home_hold_file": self.files[-1].name}


@dataclass(frozen=True)
class CrazyswarmExport:
    """Result of :func:`write_crazyswarm`. ``max_error`` is the largest sampled position error (m)
    over all drones and pieces (sampled every ``sample_step`` s, >= 33 samples per piece);
    ``max_error_float32`` the same after the firmware's float32 storage and evaluation;
    ``tolerance`` the requested bound; ``worst_boundary_speed`` the fastest drone's planned speed at
    the worst part boundary (m/s, 0 without boundaries)."""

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
    max_error_float32: float = 0.0
    worst_boundary_speed: float = 0.0

    @property
    def n_pieces(self) -> int:
        return sum(d.pieces for d in self.drones)

    @property
    def max_pieces_per_upload(self) -> int:
        return max(max(d.pieces_per_part) for d in self.drones)

    def to_dict(self) -> dict[str, Any]:
        return {"out_dir": str(self.out_dir), "parts": [p.to_dict() for p in self.parts],
                "drones": [d.to_dict() for d in self.drones], "max_error_m": self.max_error,
                "max_error_float32_m": self.max_error_float32, "tolerance_m": self.tolerance,
                "worst_boundary_speed_m_s": self.worst_boundary_speed, "unverified": self.unverified}


# -- part planning ---------------------------------------------------------------------------------------


def _fit_with_parts(
    choreo: ChoreographyLike, *, max_error: float, max_pieces: int, split: bool, names: Sequence[str],
    sample_step: float,
) -> tuple[list[DroneFit], list[float], int]:
    """Fit all drones and plan uploads; returns (fits, part boundaries, memory region size in pieces).

    The last :data:`HOME_HOLD_PIECES` pieces of memory hold the hold at the start position, so one
    upload carries ``max_pieces - 2`` plan pieces and a split show's two regions
    ``(max_pieces - 2) // 2`` each."""
    base = initial_breaks(choreo)
    cache: dict[Any, Any] = {}
    fits = fit_pieces(choreo, base, max_error=max_error, sample_step=sample_step, drone_names=names, cache=cache)
    worst = max(range(len(fits)), key=lambda d: fits[d].n_pieces)
    single = max_pieces - HOME_HOLD_PIECES
    if fits[worst].n_pieces <= single:
        return fits, [float(choreo.start), float(choreo.end)], single
    if not split:
        raise ExportError(
            f"{names[worst]} needs {fits[worst].n_pieces} trajectory pieces for a {max_error * 1e3:g} mm fit, but a "
            f"Crazyflie holds {single} per upload ({TRAJECTORY_MEMORY_BYTES} bytes, {PIECE_BYTES} per piece, two "
            "of them for the hold that makes the first start exact). Allow splitting into several uploads "
            "(split=True), loosen max_error, or stream setpoints instead."
        )
    region = (max_pieces - HOME_HOLD_PIECES) // 2
    capacity = region
    if capacity < 2:
        raise ExportError(f"max_pieces={max_pieces} leaves fewer than 2 pieces per memory region; cannot split")
    for budget in range(capacity, 0, -1):
        bounds = choose_part_bounds(choreo, fits, budget)
        merged = np.unique(np.concatenate([base, bounds]))
        refit = fit_pieces(choreo, merged, max_error=max_error, sample_step=sample_step, drone_names=names,
                           cache=cache)
        if all(max(pieces_per_part(f, bounds)) <= capacity for f in refit):
            return refit, bounds, region
    raise ExportError(f"cannot split the show into uploads of at most {capacity} pieces per drone")


def _float32_errors(choreo: ChoreographyLike, fit: DroneFit, drone: int, sample_step: float) -> float:
    """Largest position error (m) of ``fit`` against the command when its local-time coefficients are
    stored as float32 and evaluated by Horner's rule in float32, as the firmware does
    (``pptraj.c: poly4d_eval``), on the error sampling grid (>= 33 samples per piece)."""
    h = fit.durations
    c = max(math.ceil(float(h.max()) / sample_step - 1e-9) + 1, 33)
    tau = np.linspace(0.0, 1.0, c)
    local = tau_to_local_time(fit.coeffs, h).astype(np.float32)  # (P, 3, 8)
    s = (tau[None, :] * h[:, None]).astype(np.float32)  # (P, c)
    acc = np.zeros((*s.shape, 3), dtype=np.float32)
    for j in range(local.shape[-1] - 1, -1, -1):
        acc = acc * s[..., None] + local[:, None, :, j]
    t = np.clip(fit.breaks[:-1, None] + tau[None, :] * h[:, None], choreo.start, choreo.end)
    ref = np.asarray(choreo.sample(t.ravel(), np.full(t.size, drone), derivative=0)).reshape(*t.shape, 3)
    return float(np.sqrt(np.max(np.sum((acc.astype(float) - ref) ** 2, axis=-1))))


def _boundary_shift(fit: DroneFit, hold_position: np.ndarray, part_end: float) -> float:
    """|end of the finished part - start of the next| in the firmware's float32 (m): the shift a
    relative start adds at a part boundary when the planner holds the finished part's end
    (``pptraj.c: piecewise_eval`` evaluates the last piece at its duration after the end)."""
    k = int(np.flatnonzero(fit.breaks[1:] >= part_end - 1e-9)[0])
    h = float(fit.breaks[k + 1] - fit.breaks[k])
    local = tau_to_local_time(fit.coeffs[k:k + 1], np.array([h])).astype(np.float32)[0]
    s = np.float32(h)
    acc = np.zeros(3, dtype=np.float32)
    for j in range(local.shape[-1] - 1, -1, -1):
        acc = acc * s + local[:, j]
    return float(np.linalg.norm(acc.astype(float) - np.asarray(hold_position, dtype=np.float32).astype(float)))


# -- file contents ---------------------------------------------------------------------------------------


def _row(duration: float, local: np.ndarray | None, constant: np.ndarray | None = None) -> str:
    row = [repr(float(duration))]
    for ax in range(3):
        if local is not None:
            row.extend(repr(float(v)) for v in local[ax])
        else:
            row.extend([repr(float(constant[ax])), *["0.0"] * 7])  # type: ignore[index]
    row.extend(["0.0"] * 8)  # yaw
    return ",".join(row)


def _part_pieces(fit: DroneFit, lo: float, hi: float) -> np.ndarray:
    mids = 0.5 * (fit.breaks[:-1] + fit.breaks[1:])
    return np.asarray(np.flatnonzero((mids > lo) & (mids < hi)))


def _halves(local: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One local-time piece (3, 8) on ``[0, h]`` as two on ``[0, h/2]``: the same polynomial, the second
    half Taylor-shifted by ``h/2`` (``q_j = sum_i p_i C(i, j) (h/2)^(i-j)``)."""
    u = 0.5 * h
    shift = np.array([[math.comb(i, j) * u ** (i - j) if i >= j else 0.0 for j in range(8)] for i in range(8)])
    return local, local @ shift


def _csv_text(fit: DroneFit, lo: float, hi: float) -> tuple[str, int]:
    """CSV for one upload: the pieces of ``fit`` inside [lo, hi] (a single piece as its two halves, so
    that every file has two rows); returns (text, piece count)."""
    sel = _part_pieces(fit, lo, hi)
    h = fit.durations[sel]
    local = tau_to_local_time(fit.coeffs[sel], h)  # (P, 3, 8)
    if sel.size == 1:
        first, second = _halves(local[0], float(h[0]))
        rows = [_row(0.5 * float(h[0]), first), _row(0.5 * float(h[0]), second)]
    else:
        rows = [_row(float(h[p]), local[p]) for p in range(sel.size)]
    return "\n".join([CSV_HEADER, *rows]) + "\n", len(rows)


def config_document(names: Sequence[str], uris: Sequence[str], home: np.ndarray, robot_type: str) -> dict[str, Any]:
    """The crazyflies.yaml document (Crazyswarm2 fileversion 3, as ``crazyflie/config/crazyflies.yaml``
    and ``crazyflie/launch/launch.py: parse_yaml`` read it): ``robots`` with uri, initial_position
    and type; the type's ``motion_capture.tracking: librigidbodytracker`` (launch.py builds the
    motion capture rigid bodies from it); ``all.firmware_logging`` enabled with the ``pose`` default
    topic, so the cpp and cflib servers publish ``/cfXX/pose`` (fly.py's position check reads it;
    the sim backend publishes none and fly.py says so)."""
    robots = {
        name: {"enabled": True, "uri": uri, "initial_position": [round(float(v), 6) for v in home[i]],
               "type": robot_type}
        for i, (name, uri) in enumerate(zip(names, uris, strict=True))
    }
    return {
        "fileversion": 3,
        "robots": robots,
        "robot_types": {
            robot_type: {
                "motion_capture": {"tracking": "librigidbodytracker", "marker": "default_single_marker",
                                   "dynamics": "default"},
                "big_quad": False,
                "battery": {"voltage_warning": 3.8, "voltage_critical": 3.7},
            }
        },
        "all": {
            "firmware_logging": {"enabled": True, "default_topics": {"pose": {"frequency": POSE_FREQUENCY_HZ}}},
            "firmware_params": {
                "commander": {"enHighLevel": 1},
                "stabilizer": {"estimator": 2, "controller": 2},
                "locSrv": {"extPosStdDev": 1e-3, "extQuatStdDev": 0.05},
            },
            "reference_frame": "world",
            "broadcasts": {"num_repeats": BROADCAST_REPEATS, "delay_between_repeats_ms": BROADCAST_DELAY_MS},
        },
    }


def _yaml_text(names: Sequence[str], uris: Sequence[str], home: np.ndarray, robot_type: str, title: str) -> str:
    """crazyflies.yaml: a header comment (the show's name on one line, :func:`comment_text`) and the
    document of :func:`config_document` written by the YAML emitter."""
    header = (
        f"# Crazyswarm2 configuration for '{comment_text(title)}' ({len(names)} drones), written by {generator()}.\n"
        "# Launch: ros2 launch crazyflie launch.py crazyflies_yaml_file:=$PWD/crazyflies.yaml backend:=cpp\n"
        "#         (backend:=cflib or backend:=sim work with the same file).\n"
        "# initial_position: where each drone must stand before fly.py starts (metres, world frame).\n"
        "# The uri values are placeholders: edit them to match your radios and Crazyflie addresses.\n"
        "# firmware_logging.default_topics.pose publishes /cfXX/pose, which fly.py's position check reads.\n"
        "# Controller 2 (Mellinger) and the Kalman estimator (2) with motion capture, as in Crazyswarm2's default.\n"
    )
    return header + yaml.safe_dump(config_document(names, uris, home, robot_type), sort_keys=False,
                                   default_flow_style=None, width=120)



_BANNER = """
##############################################################################################
#  UNVERIFIED EXPORT: the safety report of this choreography did not pass (or was not run).  #
#  Separation, geofence and dynamic limits are NOT guaranteed. This script refuses to run    #
#  unless given --unverified-ok.                                                             #
##############################################################################################
"""


def _script_text(
    *, title: str, names: Sequence[str], home: np.ndarray, parts: Sequence[UploadPart], suffixes: Sequence[str],
    duration: float, land_at: float, land_heights: np.ndarray, home_offset: int, unverified: bool,
    music_offset: float | None,
) -> str:
    starts = "\n".join(
        f"    {name!r}: ({float(home[i, 0])!r}, {float(home[i, 1])!r}, {float(home[i, 2])!r}),"
        for i, name in enumerate(names)
    )
    heights = "\n".join(f"    {name!r}: {round(float(land_heights[i]), 4)!r}," for i, name in enumerate(names))
    part_lines = "\n".join(
        f"    ({suffixes[p.index]!r}, {p.start!r}, {p.end!r}, {p.trajectory_id}, {p.piece_offset}),"
        for p in parts
    )
    values = {
        "@TITLE@": repr(title), "@N@": str(len(names)), "@DURATION@": f"{duration:.3f}",
        "@BANNER@": _BANNER if unverified else "", "@GENERATOR@": generator(),
        "@RUN_FLAG@": " --unverified-ok" if unverified else "", "@UNVERIFIED@": repr(bool(unverified)),
        "@START_POSITIONS@": starts, "@LAND_HEIGHTS@": heights, "@PARTS@": part_lines,
        "@HOME_HOLD_ID@": str(HOME_HOLD_ID), "@HOME_HOLD_OFFSET@": str(home_offset),
        "@START_LEAD@": repr(START_LEAD), "@LAND_AT@": repr(float(land_at)),
        "@LAND_CLEARANCE@": repr(LAND_CLEARANCE),
        "@MUSIC_OFFSET@": repr(None if music_offset is None else float(music_offset)),
    }
    return render(FLY_SCRIPT, values)


# -- the writer ------------------------------------------------------------------------------------------


def write_crazyswarm(
    choreo: ChoreographyLike,
    out_dir: str | os.PathLike[str],
    *,
    unverified: bool = False,
    evidence: Mapping[str, Any] | None = None,
    max_error: float = 1e-3,
    max_pieces: int = MAX_PIECES,
    split: bool = True,
    names: Sequence[str] | None = None,
    uris: Sequence[str] | None = None,
    robot_type: str = "cf21",
    overwrite: bool = False,
    sample_step: float = 0.01,
    music_offset: float | None = None,
) -> CrazyswarmExport:
    """Write a Crazyswarm2 export of ``choreo`` (the command) into the directory ``out_dir`` (see the
    module doc).

    ``max_error`` (m) bounds each drone's position error against ``choreo.evaluate``, sampled every
    ``sample_step`` s (at least 33 samples per piece); the manifest also states the error after
    float32 storage. ``max_pieces`` is the Crazyflie's piece capacity (31): the last two pieces
    hold the start position, and a show that needs more than ``max_pieces - 2`` pieces is split
    into uploads of ``(max_pieces - 2) // 2`` pieces when ``split`` (else ExportError). ``names``
    (default cf01, cf02, ...) and ``uris`` (default :func:`~swarmchoreo.export._common.default_uri`)
    go to crazyflies.yaml with ``robot_type``. ``unverified=True`` marks the export (manifest flag, UNVERIFIED file,
    banner and refusal to run in fly.py). The directory is written atomically; an existing
    non-empty ``out_dir`` raises OutputExistsError unless ``overwrite``. ``music_offset`` (s, show
    time at which the song starts) makes fly.py print the wall-clock instant to start the song. This
    function does not check safety: that is ``choreo.verify()``'s job.
    """
    n, start, end = check_choreography(choreo)
    if end - start < MIN_PIECE_SECONDS:
        raise ExportError(
            f"the show lasts {end - start:.3g} s, shorter than one trajectory piece of the Crazyswarm export "
            f"({MIN_PIECE_SECONDS * 1e3:g} ms time resolution); make it longer"
        )
    if not (np.isfinite(max_error) and max_error > 0):
        raise ExportError(f"max_error must be a positive number of metres, got {max_error!r}")
    if max_pieces < HOME_HOLD_PIECES + 2:
        raise ExportError(f"max_pieces must be >= 4 (two hold pieces and two of the show), got {max_pieces}")
    drone_ids = drone_names(n, names)
    radio = radio_uris(n, uris)
    dest = check_destination(out_dir, overwrite=overwrite, directory=True, marker="manifest.json")

    fits, bounds, region = _fit_with_parts(
        choreo, max_error=max_error, max_pieces=max_pieces, split=split, names=drone_ids, sample_step=sample_step
    )
    multi = len(bounds) > 2
    capacity = region  # pieces per upload
    bound_arr = np.asarray(bounds, dtype=float)
    at_bounds = np.asarray(choreo.evaluate(bound_arr, derivative=0), dtype=float)  # (B, N, 3)
    speeds = max_speed(choreo, bound_arr)
    parts = tuple(
        UploadPart(index=k, start=float(a), end=float(b), trajectory_id=TRAJECTORY_IDS[k % 2] if multi else 1,
                   piece_offset=(k % 2) * region if multi else 0, start_speed=float(speeds[k]),
                   max_speed=float(max_speed(choreo, np.append(np.arange(a, b, 0.01), b)).max()),
                   velocity_change=velocity_change(choreo, float(a), float(b)))
        for k, (a, b) in enumerate(itertools.pairwise(bounds))
    )
    home_offset = max_pieces - HOME_HOLD_PIECES
    suffixes = [f"_part{k}" if multi else "" for k in range(len(parts))]
    home = at_bounds[0]
    home_end = at_bounds[-1]
    land_at, land_heights = landing(choreo, home_end)
    title = choreography_name(choreo)
    worst_boundary = max((p.start_speed for p in parts[1:]), default=0.0)
    shifts = [_boundary_shift(fits[d], fits[d].coeffs[_part_pieces(fits[d], parts[k + 1].start,
                                                                   parts[k + 1].end)[0], :, 0], parts[k].end)
              for k in range(len(parts) - 1) for d in range(n)]
    # A relative start t_e early leaves the part shifted by v(boundary) t_e while it runs t_e ahead of
    # the clock, off by (v(t) - v(boundary)) t_e; one t_e late holds the boundary for t_e and runs
    # t_e behind, off by v(t) t_e. Both until the next start, which is on the clock again.
    jump_per_ms = max(max(p.velocity_change, p.max_speed) for p in parts) * 1e-3

    drones: list[CrazyswarmDrone] = []
    with atomic_directory(dest, overwrite=overwrite) as tmp:
        for d, fit in enumerate(fits):
            files: list[Path] = []
            counts: list[int] = []
            for part, suffix in zip(parts, suffixes, strict=True):
                text, count = _csv_text(fit, part.start, part.end)
                if count > capacity:
                    raise ExportError(f"internal: {drone_ids[d]} part {part.index} has {count} pieces")
                fname = f"{drone_ids[d]}{suffix}.csv"
                (tmp / fname).write_text(text, encoding="utf-8")
                files.append(dest / fname)
                counts.append(count)
            hold_name = f"{drone_ids[d]}_home.csv"
            first = fit.coeffs[0, :, 0]  # the part-0 trajectory's start, bit for bit
            hold = [_row(HOME_HOLD / HOME_HOLD_PIECES, None, first)] * HOME_HOLD_PIECES
            (tmp / hold_name).write_text("\n".join([CSV_HEADER, *hold]) + "\n", encoding="utf-8")
            files.append(dest / hold_name)
            drones.append(CrazyswarmDrone(
                name=drone_ids[d], uri=radio[d], initial_position=tuple(float(v) for v in home[d]),  # type: ignore[arg-type]
                pieces=fit.n_pieces, pieces_per_part=tuple(counts), max_error=fit.max_error, files=tuple(files),
                max_error_float32=_float32_errors(choreo, fit, d, sample_step),
            ))
        (tmp / "crazyflies.yaml").write_text(_yaml_text(drone_ids, radio, home, robot_type, title), encoding="utf-8")
        (tmp / "fly.py").write_text(
            _script_text(title=title, names=drone_ids, home=home, parts=parts, suffixes=suffixes,
                         duration=end - start, land_at=land_at, land_heights=land_heights, home_offset=home_offset,
                         unverified=unverified, music_offset=music_offset),
            encoding="utf-8",
        )
        measured = max(d.max_error for d in drones)
        measured32 = max(d.max_error_float32 for d in drones)
        manifest = {
            **manifest_head("crazyswarm2-uav-trajectories", choreo, unverified=unverified, evidence=evidence,
                            consumer=CONSUMER_SETPOINTS),
            "csv_header": CSV_HEADER,
            "polynomial": {"degree": 7, "time": "local to each piece, seconds", "continuity": "C3 (Hermite)"},
            "tolerance_m": float(max_error),
            "max_error_m": measured,
            "max_error_after_rounding_m": measured32,
            "rounding": "float32 coefficients evaluated in float32, as the Crazyflie firmware stores them",
            "error_sample_step_s": sample_step,
            "max_pieces_per_upload": max_pieces,
            "memory": {"home_hold": {"trajectory_id": HOME_HOLD_ID, "piece_offset": home_offset,
                                     "pieces": HOME_HOLD_PIECES,
                                     "duration_s": HOME_HOLD},
                       "region_pieces": region, "plan_pieces_per_upload": capacity},
            "split": multi,
            "parts": [p.to_dict() for p in parts],
            "start_scheme": {
                "home_hold": "unicast start_trajectory(home hold, relative=False) per drone",
                "parts": "one broadcast start_trajectory(part, relative=True) per part at its show time (cpp: "
                         "start_lead_s before it, so that the last of the C++ server's repeats lands on it); show "
                         "time is wall time since the first part's start, and every start is timed on that clock",
                "broadcasts": {"num_repeats": BROADCAST_REPEATS, "delay_between_repeats_ms": BROADCAST_DELAY_MS},
                "start_lead_s": START_LEAD,
                "handover": "in flight: each part continues the previous one's motion (C3 across the boundary), "
                            "no hold, no pause",
                # the repeats of the first start restart it from the hold: a shift of the start speed
                # times their span (zero for a show that starts at rest, as a takeoff does)
                "first_start_shift_m": parts[0].start_speed * START_LEAD,
                "max_boundary_shift_m": max(shifts, default=0.0),
                "pauses": 0,
                "drift_s": 0.0,
                "worst_boundary_speed_m_s": worst_boundary,
                "jump_per_ms_of_timing_error_m": jump_per_ms,
                "timing_error_s": TIMING_ERROR,
                "error_at_timing_error_m": jump_per_ms * TIMING_ERROR * 1e3,
                "flown_check": "the plan's flown runs fly the continuous command: a start off the show clock "
                               "(error_at_timing_error_m at timing_error_s) is stated here, not flown",
                "start_skew": {
                    "cpp": "one broadcast packet per radio: no skew between the drones of a radio; radios are "
                           "sent to one after the other",
                    "cflib": "one unicast per link in turn: a few ms between consecutive drones",
                    "sim": "none",
                    "error_per_ms_of_skew_m": jump_per_ms,
                    "first_start": "every drone holds its start position until the first broadcast",
                },
            },
            "landing": {"land_at": land_at, "heights_m": [float(h) for h in land_heights],
                        "clearance_m": LAND_CLEARANCE},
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
        script=dest / "fly.py", files=tuple(all_files), max_error_float32=measured32,
        worst_boundary_speed=worst_boundary,
    )
