"""Texts of the flight scripts the exporters write (fly.py for uploaded trajectories, stream.py for
the full-state setpoint stream). ``@NAME@`` tokens are replaced by the writers (:func:`render`); the
scripts run with the Python that runs Crazyswarm2 (crazyflie_py) and need nothing else, and
``--dry-run`` runs them without it.

Untrusted text stays data: every value a writer passes is Python source it made with ``repr`` (or
a number or fixed text of its own), and the show's name appears once, as the module constant
``TITLE``; no docstring or comment of the scripts holds free text.
"""

from __future__ import annotations

import re

from swarmchoreo.core.errors import ExportError

POSE_FREQUENCY_HZ = 10
"""Rate of the firmware pose log that publishes /cfXX/pose (read by the scripts' position check), Hz."""

#: Argument parsing shared by fly.py and stream.py (``--backend``, ``--dry-run``, ``--skip-position-check``,
#: ``--unverified-ok``).
SHARED_ARGS = r'''def parse_args(argv):
    opts = {"backend": "cpp", "dry_run": False, "skip_position_check": False, "unverified_ok": False, "log": None}
    args = list(argv)
    while args:
        arg = args.pop(0)
        if arg in ("--backend", "--log") and args:
            opts[arg[2:]] = args.pop(0)
        elif arg.startswith("--backend=") or arg.startswith("--log="):
            key, value = arg[2:].split("=", 1)
            opts[key] = value
        elif arg in ("--dry-run", "--skip-position-check", "--unverified-ok"):
            opts[arg[2:].replace("-", "_")] = True
        else:
            raise SystemExit(f"unknown argument {arg!r} (options: --backend cpp|cflib|sim, --dry-run, "
                             "--skip-position-check, --unverified-ok, --log LOG.csv)")
    if opts["log"] is not None and Path(opts["log"]).exists():
        raise SystemExit(f"--log: {opts['log']} exists; choose a new file (a flight log is never overwritten)")
    if opts["backend"] not in BACKENDS:
        raise SystemExit(f"--backend must be one of {', '.join(BACKENDS)}, got {opts['backend']!r}")
    return opts


'''

#: The position check shared by fly.py and stream.py: wait for every /cfXX/pose (cpp, cflib), say
#: exactly what to enable if none arrives, refuse a drone farther than MAX_START_OFFSET from its start.
SHARED_CHECK = r'''def check_positions(allcfs, time_helper, backend):
    if backend == "sim":
        print("position check: the sim backend publishes no /cfXX/pose; its drones start at crazyflies.yaml's "
              "initial_position, which is each drone's planned start", file=sys.stderr)
        return 0
    cfs = {name: allcfs.crazyfliesByName[name] for name in START_POSITIONS}
    waited = 0.0
    while waited < POSE_TIMEOUT and not all(cf.get_pose() for cf in cfs.values()):
        time_helper.sleep(0.1)
        waited += 0.1
    silent = [name for name, cf in cfs.items() if not cf.get_pose()]
    if silent:
        print(f"no pose received from {', '.join(silent)} within {POSE_TIMEOUT} s on /<name>/pose: the {backend} "
              "backend publishes it only with firmware pose logging; set all.firmware_logging.enabled: true and "
              "all.firmware_logging.default_topics.pose.frequency: @POSE_FREQUENCY@ in crazyflies.yaml (this "
              "export's file does) and relaunch, or pass --skip-position-check (the sim backend publishes no "
              "pose: pass --backend sim)", file=sys.stderr)
        return 1
    for name, planned in START_POSITIONS.items():
        measured = [float(v) for v in cfs[name].get_position()]
        offset = sum((m - p) ** 2 for m, p in zip(measured, planned)) ** 0.5
        if offset > MAX_START_OFFSET:
            print(f"{name} stands {offset:.2f} m from its start position {planned}; not starting", file=sys.stderr)
            return 1
    return 0


'''

#: The flight-log recorder shared by fly.py and stream.py (``--log LOG.csv``): the layout that
#: ``swarmchoreo rehearse`` learns from (swarmchoreo.sync.flightlog), written when the show ends.
SHARED_LOG = r'''LOG_RATE_HZ = @POSE_FREQUENCY@  # samples per second in --log (the /cfXX/pose rate of crazyflies.yaml)


def one_line(text):
    """``text`` on one line of printable characters (others replaced by ``?``), for the log's comment."""
    return "".join(c if c.isprintable() else "?" for c in " ".join(str(text).split()))


class FlightLog:
    """--log: per sample and drone the show time t (s), the position the drone was commanded (x_d,
    y_d, z_d: its uploaded trajectory or streamed setpoint, m) and its measured position (x, y, z:
    the latest /cfXX/pose, m)."""

    def __init__(self, path, allcfs, names, dry_run):
        self.path, self.names, self.dry_run = Path(path), list(names), dry_run
        self.cfs = allcfs.crazyfliesByName
        self.rows = []
        self.next_t = None

    def due(self, show_t):
        """Whether a sample is due at show time ``show_t`` (every 1 / LOG_RATE_HZ s of show time)."""
        if self.next_t is not None and show_t < self.next_t - 1e-6:
            return False
        self.next_t = self.after(show_t)
        return True

    def after(self, show_t):
        """The first sample time after ``show_t``, on the grid of 1 / LOG_RATE_HZ s of show time."""
        return (int(show_t * LOG_RATE_HZ + 1e-6) + 1) / LOG_RATE_HZ

    def sample(self, show_t, commanded):
        for name, cmd in zip(self.names, commanded):
            measured = cmd if self.dry_run else [float(v) for v in self.cfs[name].get_position()]
            self.rows.append((show_t, name, *[float(v) for v in cmd], *measured))

    def write(self):
        part = self.path.with_name(self.path.name + ".part")
        with open(part, "w", encoding="utf-8") as fh:
            fh.write("# flight log of " + one_line(TITLE) + ": t show time (s); x_d, y_d, z_d the position each "
                     "drone was commanded (m); x, y, z its measured position (m, /cfXX/pose)"
                     + (" -- DRY RUN: measured = commanded, nothing flew" if self.dry_run else "") + "\n")
            fh.write("t,drone,x_d,y_d,z_d,x,y,z\n")
            for row in self.rows:
                fh.write(f"{row[0]:.6f},{row[1]}," + ",".join(f"{v:.6f}" for v in row[2:]) + "\n")
        part.replace(self.path)
        print(f"wrote the flight log {self.path} ({len(self.rows)} rows): learn from it with "
              "`swarmchoreo rehearse PLAN_DIR --log " + str(self.path) + " -o NEW_DIR`", file=sys.stderr)


'''

FLY_SCRIPT = r'''#!/usr/bin/env python3
"""Fly the choreography named TITLE (@N@ drones, @DURATION@ s) with Crazyswarm2's Python API.
@BANNER@
Written by @GENERATOR@. Files: the trajectory CSVs next to this script, crazyflies.yaml, manifest.json.

Try it first in Crazyswarm2's simulator, then on the drones:
    ros2 launch crazyflie launch.py crazyflies_yaml_file:=$PWD/crazyflies.yaml backend:=sim
    python3 fly.py --backend sim@RUN_FLAG@
    ros2 launch crazyflie launch.py crazyflies_yaml_file:=$PWD/crazyflies.yaml backend:=cpp
    python3 fly.py --backend cpp@RUN_FLAG@          (or cflib; put every drone at its initial_position first)
    python3 fly.py --dry-run                         prints the service calls below, needs no ROS

The sequence of service calls (every start of every backend flies the plan in absolute coordinates):
 1. position check (cpp, cflib): wait until every /cfXX/pose has arrived (published by the firmware
    pose log that crazyflies.yaml enables), refuse if a drone stands more than MAX_START_OFFSET from
    its start. The sim backend publishes no pose; its drones start at crazyflies.yaml's positions.
 2. cfXX/upload_trajectory: the hold at the start position (trajectory HOME_HOLD_ID, last two
    pieces of memory) and the first one or two parts, per drone.
 3. cfXX/start_trajectory(HOME_HOLD_ID, relative=False), per drone (unicast honours relative on all
    backends): every planner's last setpoint becomes exactly its trajectory's start. (cflib writes
    every upload at the start of memory, over whatever is there, so it gets no hold: its part 0 is
    started with relative=False, which the cflib backend passes on, and a show of several uploads
    is refused.)
 4. all/start_trajectory(part 0, relative=True), one broadcast: the C++ backend always starts a
    broadcast relative and repeats it (crazyflies.yaml: all.broadcasts); the relative shift is
    exactly zero (the planner holds the start). Show time is wall time since this start.
 5. for each next part: upload it while the current part flies (cfXX/upload_trajectory, other
    memory region), then all/start_trajectory(next part, relative=True) at its show time by that
    one clock (never a sum of sleeps; on cpp START_LEAD before it, so the last repeat lands on the
    boundary): the
    next part continues the motion in flight (no hold, no pause, no drift), and each repeat's
    relative start takes the drone on from where its setpoint is.
 6. all/land (or cfXX/land if the heights differ) to LAND_CLEARANCE above each drone's final
    height, when the planned descent reaches that height; the motors stop when it is done.
If an upload is not done UPLOAD_MARGIN before it is needed, all drones land at once instead.
Options: --backend cpp|cflib|sim (default cpp), --dry-run, --skip-position-check, --unverified-ok,
--log LOG.csv (record each drone's commanded and measured position at LOG_RATE_HZ while the show
flies, for `swarmchoreo rehearse`; t is show time).
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
TITLE = @TITLE@  # the show's name, as its show file gives it
UNVERIFIED = @UNVERIFIED@
BACKENDS = ("cpp", "cflib", "sim")
# name -> planned position at the start of the show (m)
START_POSITIONS = {
@START_POSITIONS@
}
# name -> height of the final land command (m): final planned height + LAND_CLEARANCE
LAND_HEIGHTS = {
@LAND_HEIGHTS@
}
# One upload per part: (CSV suffix, show start s, show end s, trajectory id, piece offset)
PARTS = [
@PARTS@
]
HOME_HOLD_ID = @HOME_HOLD_ID@  # trajectory id of the hold at the start position
HOME_HOLD_OFFSET = @HOME_HOLD_OFFSET@  # its piece offset (the last two pieces of trajectory memory)
START_LEAD = @START_LEAD@  # s: the C++ server's broadcast repeats span this (crazyflies.yaml all.broadcasts)
LAND_AT = @LAND_AT@  # show time (s) at which the land command takes over the descent
LAND_CLEARANCE = @LAND_CLEARANCE@  # m above the final height
MUSIC_OFFSET = @MUSIC_OFFSET@  # show time (s) at which the song starts, None without one
LAND_DURATION = 1.0  # s
MAX_START_OFFSET = 0.10  # m: refuse to start if a drone stands farther than this from its start
POSE_TIMEOUT = 3.0  # s to wait for every drone's first /cfXX/pose
UPLOAD_MARGIN = 0.25  # s: the next part must be uploaded at least this long before it is needed
SETTLE = 1.0  # s between the unicast hold starts and the first broadcast: crazyflie_py sends them
#   without waiting for the replies, and the broadcast must not overtake any of them


class DryRun:
    """Stands in for crazyflie_py: prints every service call with its time, flies nothing."""

    class Clock:
        def __init__(self):
            self.now = 0.0

        def time(self):
            return self.now

        def sleep(self, duration):
            self.now += max(0.0, duration)

    class Trajectory:
        def loadcsv(self, path):
            lines = [ln for ln in Path(path).read_text().splitlines()[1:] if ln.strip()]
            self.polynomials = lines
            self.file = Path(path).name

    class Cf:
        def __init__(self, name, say):
            self.name, self.say = name, say

        def uploadTrajectory(self, trajectoryId, pieceOffset, trajectory):
            self.say(f"{self.name}/upload_trajectory(trajectory_id={trajectoryId}, piece_offset={pieceOffset}, "
                     f"pieces={len(trajectory.polynomials)})  # {trajectory.file}")

        def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True, groupMask=0):
            self.say(f"{self.name}/start_trajectory(trajectory_id={trajectoryId}, timescale={timescale}, "
                     f"reversed={reverse}, relative={relative}, group_mask={groupMask})")

        def land(self, targetHeight, duration, groupMask=0):
            self.say(f"{self.name}/land(height={targetHeight}, duration={duration}, group_mask={groupMask})")

        def get_pose(self):
            return {}

    class Server:
        def __init__(self, say):
            self.say = say
            self.crazyfliesByName = {n: DryRun.Cf(n, say) for n in START_POSITIONS}

        def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True, groupMask=0):
            self.say(f"all/start_trajectory(trajectory_id={trajectoryId}, timescale={timescale}, "
                     f"reversed={reverse}, relative={relative}, group_mask={groupMask})")

        def land(self, targetHeight, duration, groupMask=0):
            self.say(f"all/land(height={targetHeight}, duration={duration}, group_mask={groupMask})")

    def __init__(self):
        self.timeHelper = DryRun.Clock()
        self.allcfs = DryRun.Server(lambda text: print(f"t={self.timeHelper.now:+9.3f} s  {text}"))


@SHARED_ARGS@@SHARED_LOG@def read_pieces(path):
    """The pieces of a trajectory CSV: (duration, x, y, z coefficients, lowest power first)."""
    pieces = []
    for line in Path(path).read_text().splitlines()[1:]:
        if line.strip():
            v = [float(c) for c in line.split(",")]
            pieces.append((v[0], v[1:9], v[9:17], v[17:25]))
    return pieces


def evaluate(pieces, tau):
    """Position of a piecewise polynomial at ``tau`` s from its start (held after its end)."""
    for duration, *coefs in pieces:
        if tau <= duration or (duration, *coefs) == pieces[-1]:
            u = min(max(tau, 0.0), duration)
            return [sum(c * u**j for j, c in enumerate(axis)) for axis in coefs]
        tau -= duration
    return [0.0, 0.0, 0.0]


def wait(time_helper, until, log=None, k=None, t0=None):
    """Sleep until wall time ``until``; with a log, sample it meanwhile at its show times while part
    ``k`` flies (show time ``t`` is wall time ``t0 + t - PARTS[0][1]``)."""
    while log is not None and k is not None:
        _suffix, start, end, _tid, _offset = PARTS[k]
        show_t = start if log.next_t is None else max(log.next_t, start)
        wall = t0 + (show_t - PARTS[0][1])
        if show_t > end or wall > until:
            break
        time_helper.sleep(max(0.0, wall - time_helper.time()))
        log.due(show_t)
        log.sample(show_t, [evaluate(log.pieces[name][k], show_t - start) for name in log.names])
    time_helper.sleep(max(0.0, until - time_helper.time()))


def load_trajectories(Trajectory):
    trajectories = {}
    for name in START_POSITIONS:
        home = Trajectory()
        home.loadcsv(HERE / (name + "_home.csv"))
        parts = []
        for suffix, *_rest in PARTS:
            traj = Trajectory()
            traj.loadcsv(HERE / (name + suffix + ".csv"))
            parts.append(traj)
        trajectories[name] = (home, parts)
    return trajectories


def memory_offset(offset, backend):
    """The piece offset to request. The cflib backend writes every upload at the start of the
    trajectory memory and defines it at ``offset`` BYTES (crazyflie_server_py
    _upload_trajectory_callback: write_data_sync() then define_trajectory(id, offset, n)), so only
    offset 0 is right there."""
    return 0 if backend == "cflib" else offset


def upload(allcfs, trajectories, k, backend):
    _suffix, _start, _end, tid, offset = PARTS[k]
    for name in START_POSITIONS:
        allcfs.crazyfliesByName[name].uploadTrajectory(tid, memory_offset(offset, backend), trajectories[name][1][k])


def land(allcfs):
    heights = set(LAND_HEIGHTS.values())
    if len(heights) == 1:
        allcfs.land(targetHeight=heights.pop(), duration=LAND_DURATION)
    else:
        for name, height in LAND_HEIGHTS.items():
            allcfs.crazyfliesByName[name].land(targetHeight=height, duration=LAND_DURATION)


@SHARED_CHECK@def fly(swarm, trajectories, opts):
    time_helper = swarm.timeHelper
    allcfs = swarm.allcfs
    missing = [name for name in START_POSITIONS if name not in allcfs.crazyfliesByName]
    if missing:
        print("these drones are not in the running Crazyswarm2 server: " + ", ".join(missing), file=sys.stderr)
        return 1
    if opts["backend"] == "cflib" and len(PARTS) > 1:
        print(f"this show needs {len(PARTS)} uploads, each while the previous one flies; the cflib backend writes "
              "every upload at the start of the trajectory memory (over the part in flight): fly it with "
              "--backend cpp (or try it with --backend sim)", file=sys.stderr)
        return 1
    if opts["dry_run"]:
        print("position check: not in a dry run", file=sys.stderr)
    elif not opts["skip_position_check"]:
        rc = check_positions(allcfs, time_helper, opts["backend"])
        if rc:
            return rc
    cflib = opts["backend"] == "cflib"
    if not cflib:
        for name in START_POSITIONS:
            allcfs.crazyfliesByName[name].uploadTrajectory(HOME_HOLD_ID, HOME_HOLD_OFFSET, trajectories[name][0])
    # Parts 0 and 1 use different memory regions, so both fit before the start.
    for k in range(1 if cflib else min(2, len(PARTS))):
        upload(allcfs, trajectories, k, opts["backend"])
    if not cflib:
        for name in START_POSITIONS:
            allcfs.crazyfliesByName[name].startTrajectory(HOME_HOLD_ID, timescale=1.0, reverse=False, relative=False)
        time_helper.sleep(SETTLE)

    log = None
    if opts["log"] is not None:
        log = FlightLog(opts["log"], allcfs, START_POSITIONS, opts["dry_run"])
        log.pieces = {name: [read_pieces(HERE / (name + part[0] + ".csv")) for part in PARTS]
                      for name in START_POSITIONS}
    try:
        return fly_parts(time_helper, allcfs, trajectories, opts, log)
    finally:
        if log is not None:
            log.write()


def fly_parts(time_helper, allcfs, trajectories, opts, log):
    # One clock: show time PARTS[0][1] is wall time t0, when the last repeat of part 0's start lands.
    # Each broadcast is sent `lead` before its show time: on cpp the last repeat lands on it.
    lead = START_LEAD if opts["backend"] == "cpp" else 0.0
    # relative from the exact hold (a shift of zero); cflib has no hold and starts absolute
    allcfs.startTrajectory(PARTS[0][3], timescale=1.0, reverse=False, relative=opts["backend"] != "cflib")
    t0 = time_helper.time() + lead
    show_start = PARTS[0][1]
    print(f"show time 0 at wall clock {wall_clock(time_helper, t0)}", file=sys.stderr)
    if MUSIC_OFFSET is not None:
        print(f"the song starts at show time {MUSIC_OFFSET:.3f} s: at {wall_clock(time_helper, t0 + MUSIC_OFFSET)}",
              file=sys.stderr)
    for k in range(len(PARTS)):
        _suffix, start, end, _tid, _offset = PARTS[k]
        if LAND_AT <= end or k + 1 == len(PARTS):
            # the land command takes over within this part: later parts are never started
            wait(time_helper, t0 + (LAND_AT - show_start), log, k, t0)
            land(allcfs)
            break
        part_end = t0 + (end - show_start)
        if k >= 1:
            # Part k flies from the other region; part k + 1 replaces part k - 1.
            upload(allcfs, trajectories, k + 1, opts["backend"])
        if time_helper.time() > part_end - lead - UPLOAD_MARGIN:
            print(f"upload of part {k + 1} finished too late; landing now", file=sys.stderr)
            land(allcfs)
            time_helper.sleep(LAND_DURATION + 0.5)
            return 1
        wait(time_helper, part_end - lead, log, k, t0)
        allcfs.startTrajectory(PARTS[k + 1][3], timescale=1.0, reverse=False, relative=True)
    time_helper.sleep(LAND_DURATION + 0.5)
    return 0


def wall_clock(time_helper, t):
    """``t`` of the time helper as a UTC clock time (the helper's clock is the ROS clock, in seconds
    since the epoch on every backend; a dry run's starts at 0)."""
    import datetime

    return datetime.datetime.fromtimestamp(t, datetime.timezone.utc).strftime("%H:%M:%S.%f")[:-3] + " UTC"


def main():
    opts = parse_args(sys.argv[1:])
    if UNVERIFIED and not opts["unverified_ok"] and not opts["dry_run"]:
        print("REFUSING TO FLY: this export is UNVERIFIED (its safety report did not pass).", file=sys.stderr)
        print("Pass --unverified-ok only if you accept that separation and limits are not guaranteed.",
              file=sys.stderr)
        return 2
    if opts["dry_run"]:
        swarm = DryRun()
        trajectories = load_trajectories(DryRun.Trajectory)
    else:
        from crazyflie_py import Crazyswarm
        from crazyflie_py.uav_trajectory import Trajectory

        trajectories = load_trajectories(Trajectory)
        swarm = Crazyswarm()
    return fly(swarm, trajectories, opts)


if __name__ == "__main__":
    sys.exit(main())
'''

STREAM_SCRIPT = r'''#!/usr/bin/env python3
"""Stream the full-state setpoints of the choreography named TITLE (@N@ drones, @DURATION@ s) with
Crazyswarm2's cmdFullState.

Written by @GENERATOR@. Files: setpoints.npz next to this script, manifest.json.

Try it first in Crazyswarm2's simulator (a crazyflies.yaml with these drone names at their start
positions: the Crazyswarm2 export writes one), then on the drones:
    ros2 launch crazyflie launch.py crazyflies_yaml_file:=$PWD/crazyflies.yaml backend:=sim
    python3 stream.py --backend sim@RUN_FLAG@
    python3 stream.py --dry-run          prints the calls below, needs no ROS

The sequence:
 0. position check (cpp, cflib), as fly.py's: wait for every /cfXX/pose (firmware pose logging),
    refuse a drone farther than MAX_START_OFFSET from its first setpoint; the sim backend has none;
 1. every tick, at RATE_HZ: cfXX cmd_full_state(pos, vel, acc, yaw, omega) for every drone (a topic);
    on cpp and cflib the values are the nearest thousandth plus 0.4 thousandths away from zero,
    because the full-state packet truncates 1000 * value to an int16 (crazyflie_cpp
    crtpFullStateSetpointRequest); the sim backend gets them unrounded;
 2. at LAND_AT (the planned descent reaches LAND_CLEARANCE above the final height):
    cfXX/notify_setpoints_stop(remain_valid_millisecs=100) for every drone, which hands control back
    to the high-level commander;
 3. all/land (or cfXX/land if the heights differ) to LAND_CLEARANCE above each drone's final height.
Options: --backend cpp|cflib|sim (default cpp), --dry-run, --skip-position-check, --unverified-ok,
--log LOG.csv (record each drone's streamed and measured position at LOG_RATE_HZ, for `swarmchoreo rehearse`).
"""

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TITLE = @TITLE@  # the show's name, as its show file gives it
UNVERIFIED = @UNVERIFIED@
RATE_HZ = @RATE@
LAND_AT = @LAND_AT@  # show time (s) of the last setpoint streamed
LAND_CLEARANCE = @LAND_CLEARANCE@  # m above the final height
LAND_DURATION = 1.0  # s
# name -> height of the final land command (m)
LAND_HEIGHTS = {
@LAND_HEIGHTS@
}
# name -> first setpoint (m): where each drone must stand before the stream starts
START_POSITIONS = {
@START_POSITIONS@
}
BACKENDS = ("cpp", "cflib", "sim")
MAX_START_OFFSET = 0.10  # m: refuse to start if a drone stands farther than this from its first setpoint
POSE_TIMEOUT = 3.0  # s to wait for every drone's first /cfXX/pose


def packet_values(v):
    """Nearest thousandth plus 0.4 thousandths away from zero: survives the packet's truncation."""
    k = np.round(np.asarray(v, dtype=float) * 1000.0)
    return (k + 0.4 * np.sign(k)) / 1000.0


class DryRun:
    """Stands in for crazyflie_py: prints the calls with their times, flies nothing."""

    class Clock:
        def __init__(self):
            self.now = 0.0
            self.next = None

        def time(self):
            return self.now

        def sleep(self, duration):
            self.now += max(0.0, duration)

        def sleepForRate(self, rate):
            self.now += 1.0 / rate

    class Cf:
        def __init__(self, name, say):
            self.name, self.say = name, say
            self.count = 0

        def cmdFullState(self, pos, vel, acc, yaw, omega):
            self.count += 1
            if self.count == 1:
                def fmt(v):
                    return [round(float(x), 4) for x in v]

                self.say(f"{self.name}/cmd_full_state(pos={fmt(pos)}, vel={fmt(vel)}, acc={fmt(acc)}, yaw={yaw}, "
                         f"omega={fmt(omega)})  # first of {self.total} messages at {RATE_HZ} Hz")

        def notifySetpointsStop(self, remainValidMillisecs=100, groupMask=0):
            self.say(f"{self.name}/notify_setpoints_stop(remain_valid_millisecs={remainValidMillisecs}, "
                     f"group_mask={groupMask})  # after {self.count} cmd_full_state messages")

        def land(self, targetHeight, duration, groupMask=0):
            self.say(f"{self.name}/land(height={targetHeight}, duration={duration}, group_mask={groupMask})")

    class Server:
        def __init__(self, names, say):
            self.crazyfliesByName = {n: DryRun.Cf(n, say) for n in names}

        def land(self, targetHeight, duration, groupMask=0):
            print(f"t={DryRun.clock.now:+9.3f} s  all/land(height={targetHeight}, duration={duration}, "
                  f"group_mask={groupMask})")

    clock = None

    def __init__(self, names, total):
        self.timeHelper = DryRun.Clock()
        DryRun.clock = self.timeHelper
        self.allcfs = DryRun.Server(names, lambda text: print(f"t={self.timeHelper.now:+9.3f} s  {text}"))
        for cf in self.allcfs.crazyfliesByName.values():
            cf.total = total


def land(allcfs):
    heights = set(LAND_HEIGHTS.values())
    if len(heights) == 1:
        allcfs.land(targetHeight=heights.pop(), duration=LAND_DURATION)
    else:
        for name, height in LAND_HEIGHTS.items():
            allcfs.crazyfliesByName[name].land(targetHeight=height, duration=LAND_DURATION)


@SHARED_ARGS@@SHARED_CHECK@@SHARED_LOG@def stream(swarm, data, opts):
    time_helper, allcfs = swarm.timeHelper, swarm.allcfs
    names = [str(n) for n in data["names"]]
    missing = [name for name in names if name not in allcfs.crazyfliesByName]
    if missing:
        print("these drones are not in the running Crazyswarm2 server: " + ", ".join(missing), file=sys.stderr)
        return 1
    if opts["dry_run"]:
        print("position check: not in a dry run", file=sys.stderr)
    elif not opts["skip_position_check"]:
        rc = check_positions(allcfs, time_helper, opts["backend"])
        if rc:
            return rc
    t = data["t"]
    last = int(np.searchsorted(t, LAND_AT + 1e-9))
    # cpp and cflib pack thousandths by truncation (crazyflie_cpp crtpFullStateSetpointRequest, cflib
    # send_full_state_setpoint); the sim backend takes the values as they are
    prepare = (lambda v: np.asarray(v, dtype=float)) if opts["backend"] == "sim" else packet_values
    pos = prepare(data["position"][:last])
    vel = prepare(data["velocity"][:last])
    acc = prepare(data["acceleration"][:last])
    omega = prepare(data["omega"][:last])
    yaw = data["yaw"][:last]
    cfs = [allcfs.crazyfliesByName[name] for name in names]
    log = None if opts["log"] is None else FlightLog(opts["log"], allcfs, names, opts["dry_run"])
    try:
        for k in range(last):
            for d, cf in enumerate(cfs):
                cf.cmdFullState(pos[k, d], vel[k, d], acc[k, d], float(yaw[k, d]), omega[k, d])
            if log is not None and log.due(float(t[k])):
                log.sample(float(t[k]), [[float(v) for v in data["position"][k, d]] for d in range(len(names))])
            time_helper.sleepForRate(RATE_HZ)
        for cf in cfs:
            cf.notifySetpointsStop(remainValidMillisecs=100)
        land(allcfs)
        time_helper.sleep(LAND_DURATION + 0.5)
    finally:
        if log is not None:
            log.write()
    return 0


def main():
    opts = parse_args(sys.argv[1:])
    if UNVERIFIED and not opts["unverified_ok"] and not opts["dry_run"]:
        print("REFUSING TO FLY: this export is UNVERIFIED (its safety report did not pass).", file=sys.stderr)
        return 2
    with np.load(HERE / "setpoints.npz") as npz:
        data = {key: npz[key] for key in ("t", "names", "position", "velocity", "acceleration", "yaw", "omega")}
    if opts["dry_run"]:
        total = int(np.searchsorted(data["t"], LAND_AT + 1e-9))
        swarm = DryRun([str(n) for n in data["names"]], total)
    else:
        from crazyflie_py import Crazyswarm

        swarm = Crazyswarm()
    return stream(swarm, data, opts)


if __name__ == "__main__":
    sys.exit(main())
'''


#: fly_cflib.py of the cflib export: show.json's compressed trajectories uploaded and flown with cflib.
FLY_CFLIB_SCRIPT = r'''#!/usr/bin/env python3
"""Fly the choreography of show.json with Bitcraze's cflib (pip install cflib), with no ROS.

Files: show.json (every drone's compressed trajectories, radio uri, start position and land
height), manifest.json. Put every drone on its start_position (show.json), then:
    python3 fly_cflib.py --dry-run               prints every call below with its time, needs no cflib
    python3 fly_cflib.py                          flies (edit the uris in show.json to your drones first)
Options: --dry-run, --skip-position-check, --unverified-ok, --log LOG.csv (each drone's commanded
and estimated position at LOG_RATE_HZ of show time, for `swarmchoreo rehearse`), --start-at
HH:MM:SS[.sss] (local wall-clock time at which show time 0 must be; the script waits for it).

The calls, every drone over its own link, the links in parallel threads (cflib has no broadcast):
 1. open every link (SyncCrazyflie), log stateEstimate.x, .y, .z at LOG_RATE_HZ; refuse if a drone
    stands more than MAX_START_OFFSET from its start position (--skip-position-check skips it);
 2. arm (supervisor.send_arming_request(True)), as the firmware requires on some platforms;
 3. upload part 0 (and part 1): the trajectory memory element's trajectory = CompressedStart, the
    segments, a 0 ms segment that ends the trajectory; write_data_sync(start_addr=offset); then
    high_level_commander.define_trajectory(id, offset, segments, TRAJECTORY_TYPE_POLY4D_COMPRESSED);
 4. high_level_commander.start_trajectory(id, 1.0, relative_position=False) on every link: show
    time 0 is the instant these starts are sent (the spread of their send times is printed);
 5. for each next part: upload it into the other region while the current part flies, then start
    it on every link at its show time, by the one clock: it begins at the previous part's last
    point, so the swarm flies on without a stop, and nothing drifts;
 6. at LAND_AT (the planned descent reaches land_clearance above the final height) land(height,
    LAND_DURATION) on every link, then stop().
If an upload is not done UPLOAD_MARGIN before it is needed, every drone lands at once instead.
"""

import datetime
import json
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SHOW = json.loads((HERE / "show.json").read_text(encoding="utf-8"))
TITLE = SHOW["title"]  # the show's name, as its show file gives it
UNVERIFIED = SHOW["unverified"]
DRONES = SHOW["drones"]
PARTS = SHOW["parts"]  # show times s, trajectory id and byte offset of each upload
START_POSITIONS = {d["name"]: d["start_position"] for d in DRONES}
LAND_AT = SHOW["land_at"]  # show time (s) at which the land command takes over the descent
LAND_DURATION = 1.0  # s
MAX_START_OFFSET = 0.10  # m: refuse to start if a drone stands farther than this from its start
POSE_TIMEOUT = 3.0  # s to wait for every drone's first position estimate
UPLOAD_MARGIN = 0.25  # s: the next part must be uploaded at least this long before it is needed


def parse_args(argv):
    opts = {"dry_run": False, "skip_position_check": False, "unverified_ok": False, "log": None, "start_at": None}
    args = list(argv)
    while args:
        arg = args.pop(0)
        if arg in ("--log", "--start-at") and args:
            opts[arg[2:].replace("-", "_")] = args.pop(0)
        elif arg in ("--dry-run", "--skip-position-check", "--unverified-ok"):
            opts[arg[2:].replace("-", "_")] = True
        else:
            raise SystemExit(f"unknown argument {arg!r} (options: --dry-run, --skip-position-check, --unverified-ok, "
                             "--log LOG.csv, --start-at HH:MM:SS[.sss])")
    if opts["log"] is not None and Path(opts["log"]).exists():
        raise SystemExit(f"--log: {opts['log']} exists; choose a new file (a flight log is never overwritten)")
    if opts["start_at"] is not None:
        opts["start_at"] = start_time(opts["start_at"], datetime.datetime.now())
    return opts


def start_time(text, now):
    """``HH:MM:SS[.sss]`` today, local time, as seconds since the epoch; SystemExit if malformed or past."""
    try:
        at = datetime.datetime.strptime(text, "%H:%M:%S.%f" if "." in text else "%H:%M:%S")
    except ValueError:
        raise SystemExit(f"--start-at must be HH:MM:SS or HH:MM:SS.sss, got {text!r}") from None
    when = now.replace(hour=at.hour, minute=at.minute, second=at.second, microsecond=at.microsecond)
    if when < now:
        raise SystemExit(f"--start-at {text} has passed")
    return when.timestamp()


@SHARED_LOG@class Clock:
    """Wall-clock time (s since the epoch) and a sleep that wakes within a millisecond of its target."""

    def time(self):
        return time.time()

    def sleep_until(self, t):
        while True:
            left = t - time.time()
            if left <= 0:
                return
            time.sleep(left - 0.002 if left > 0.004 else 0.0002)


class Cflib:
    """The cflib names this script uses."""

    def __init__(self):
        import cflib.crtp
        from cflib.crazyflie.high_level_commander import HighLevelCommander
        from cflib.crazyflie.mem import MemoryElement
        from cflib.crazyflie.mem.trajectory_memory import CompressedSegment, CompressedStart

        self.crtp = cflib.crtp
        self.CompressedStart, self.CompressedSegment = CompressedStart, CompressedSegment
        self.TYPE_TRAJ = MemoryElement.TYPE_TRAJ
        self.COMPRESSED = HighLevelCommander.TRAJECTORY_TYPE_POLY4D_COMPRESSED


class Link:
    """One drone's radio link (cflib SyncCrazyflie) and its latest position estimate."""

    def __init__(self, name, uri):
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.log import LogConfig
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

        self.name, self.uri = name, uri
        self.scf = SyncCrazyflie(uri, cf=Crazyflie(rw_cache=str(HERE / ".cflib-cache")))
        self.scf.open_link()
        self.cf = self.scf.cf
        self.position = None
        conf = LogConfig(name="position", period_in_ms=int(1000 / LOG_RATE_HZ))
        for axis in "xyz":
            conf.add_variable("stateEstimate." + axis, "float")
        self.cf.log.add_config(conf)
        conf.data_received_cb.add_callback(self._on_position)
        conf.start()

    def _on_position(self, _timestamp, data, _conf):
        self.position = [data["stateEstimate." + axis] for axis in "xyz"]

    def get_position(self):
        return self.position

    def arm(self):
        supervisor = getattr(self.cf, "supervisor", None)
        (supervisor or self.cf.platform).send_arming_request(True)

    def close(self):
        self.scf.close_link()


def trajectory(lib, part):
    """The memory element's trajectory for one upload: its start point, its segments and the 0 ms
    segment that ends it (cflib writes no end; the firmware stops at the first 0 ms segment)."""
    x, y, z, yaw = part["start"]
    elements = [lib.CompressedStart(x, y, z, yaw)]
    elements += [lib.CompressedSegment(d, px, py, pz, pyaw) for d, px, py, pz, pyaw in part["segments"]]
    elements.append(lib.CompressedSegment(0.0, [], [], [], []))
    return elements


def upload(lib, link, k):
    part, slot = link.drone["parts"][k], PARTS[k]
    mem = link.cf.mem.get_mems(lib.TYPE_TRAJ)[0]
    mem.trajectory = trajectory(lib, part)
    if not mem.write_data_sync(start_addr=slot["offset"]):
        raise RuntimeError(f"the upload of part {k} failed")
    link.cf.high_level_commander.define_trajectory(slot["trajectory_id"], slot["offset"],
                                                   min(len(part["segments"]), 255), type=lib.COMPRESSED)


def in_parallel(links, action):
    """``action(link)`` on every link at once, one thread per link; returns each link's send time
    (a dry run, whose links print, sets EACH to :func:`in_order`)."""
    sent, errors = {}, []

    def run(link):
        try:
            sent[link.name] = time.time()
            action(link)
        except Exception as exc:  # reported after every thread has ended
            errors.append(f"{link.name}: {exc}")

    threads = [threading.Thread(target=run, args=(link,)) for link in links]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise RuntimeError("; ".join(sorted(errors)))
    return sent


def in_order(links, action):
    """:func:`in_parallel`, one link after the other."""
    sent = {}
    for link in links:
        sent[link.name] = time.time()
        action(link)
    return sent


EACH = in_parallel


def bezier(points, u):
    """De Casteljau: the point at ``u`` in [0, 1] of a Bezier curve (one axis)."""
    points = list(points)
    while len(points) > 1:
        points = [a + (b - a) * u for a, b in zip(points, points[1:])]
    return points[0]


def commanded(part, tau):
    """Position of one upload at ``tau`` s after its start (held after its end)."""
    pos = list(part["start"][:3])
    for d, *axes in part["segments"]:
        if tau < d:
            return [bezier([pos[i], *axes[i]], tau / d) if axes[i] else pos[i] for i in range(3)]
        pos = [axes[i][-1] if axes[i] else pos[i] for i in range(3)]
        tau -= d
    return pos


def check_positions(links, clock):
    waited = 0.0
    while waited < POSE_TIMEOUT and not all(link.get_position() for link in links):
        clock.sleep_until(clock.time() + 0.1)
        waited += 0.1
    silent = [link.name for link in links if not link.get_position()]
    if silent:
        print(f"no position estimate from {', '.join(silent)} within {POSE_TIMEOUT} s; not starting", file=sys.stderr)
        return 1
    for link in links:
        measured, planned = link.get_position(), START_POSITIONS[link.name]
        offset = sum((m - p) ** 2 for m, p in zip(measured, planned)) ** 0.5
        if offset > MAX_START_OFFSET:
            print(f"{link.name} stands {offset:.2f} m from its start position {planned}; not starting", file=sys.stderr)
            return 1
    return 0


def wall_clock(t):
    return datetime.datetime.fromtimestamp(t).strftime("%H:%M:%S.%f")[:-3]


class Fleet:
    """The links by name, as the flight log reads them."""

    def __init__(self, links):
        self.crazyfliesByName = {link.name: link for link in links}


def fly(lib, links, clock, opts):
    by_name = {d["name"]: d for d in DRONES}
    for link in links:
        link.drone = by_name[link.name]
    if not opts["skip_position_check"] and check_positions(links, clock):
        return 1
    EACH(links, lambda link: link.arm())
    for k in range(min(2, len(PARTS))):  # two regions: parts 0 and 1 fit side by side
        EACH(links, lambda link, k=k: upload(lib, link, k))
    if opts["start_at"] is not None:
        clock.sleep_until(opts["start_at"])
    log = None
    if opts["log"] is not None:
        log = FlightLog(opts["log"], Fleet(links), START_POSITIONS, opts["dry_run"])
    t0 = clock.time()
    print(f"show time 0 at {wall_clock(t0)} (local time)", file=sys.stderr)
    if SHOW["music_offset"] is not None:
        print(f"the song starts at show time {SHOW['music_offset']:.3f} s: at {wall_clock(t0 + SHOW['music_offset'])}",
              file=sys.stderr)
    try:
        return fly_parts(lib, links, clock, t0, log)
    finally:
        if log is not None:
            log.write()


def start(links, k):
    tid = PARTS[k]["trajectory_id"]
    sent = EACH(links, lambda link: link.cf.high_level_commander.start_trajectory(tid, 1.0, False))
    spread = max(sent.values()) - min(sent.values())
    print(f"part {k} started on {len(sent)} links within {spread * 1e3:.1f} ms", file=sys.stderr)


def land(links):
    EACH(links, lambda link: link.cf.high_level_commander.land(link.drone["land_height"], LAND_DURATION))


def stop(links, clock):
    clock.sleep_until(clock.time() + LAND_DURATION + 0.5)
    EACH(links, lambda link: link.cf.high_level_commander.stop())


def wait(clock, until, t0, k, links, log):
    """Sleep until wall time ``until``, sampling the log at its show times while part ``k`` flies."""
    while log is not None:
        show_t = PARTS[k]["start"] if log.next_t is None else max(log.next_t, PARTS[k]["start"])
        if show_t > PARTS[k]["end"] or t0 + show_t > until:
            break
        clock.sleep_until(t0 + show_t)
        log.due(show_t)
        log.sample(show_t, [commanded(link.drone["parts"][k], show_t - PARTS[k]["start"]) for link in links])
    clock.sleep_until(until)


def fly_parts(lib, links, clock, t0, log):
    start(links, 0)
    for k, part in enumerate(PARTS):
        if LAND_AT <= part["end"] or k + 1 == len(PARTS):
            wait(clock, t0 + LAND_AT, t0, k, links, log)
            land(links)
            break
        if k >= 1:
            EACH(links, lambda link, k=k: upload(lib, link, k + 1))  # into the region part k - 1 used
        if clock.time() > t0 + part["end"] - UPLOAD_MARGIN:
            print(f"the upload of part {k + 1} finished too late; landing now", file=sys.stderr)
            land(links)
            stop(links, clock)
            return 1
        wait(clock, t0 + part["end"], t0, k, links, log)
        start(links, k + 1)
    stop(links, clock)
    return 0


class DryRun:
    """Stands in for cflib and the links: prints every call with its show-clock time, flies nothing."""

    class Clock:
        def __init__(self):
            self.now = 0.0

        def time(self):
            return self.now

        def sleep_until(self, t):
            self.now = max(self.now, t)

    class Element:
        def __init__(self, *args):
            self.args = args

        def size(self):
            return 8 if len(self.args) == 4 else 3 + 2 * sum(len(a) for a in self.args[1:])

    class Memory:
        def __init__(self, say):
            self.say, self.trajectory = say, []

        def write_data_sync(self, start_addr=0):
            size = sum(e.size() for e in self.trajectory)
            self.say(f"write trajectory memory at byte {start_addr}: {size} bytes ({len(self.trajectory) - 2} "
                     "segments and a 0 ms end)")
            return True

    class Commander:
        def __init__(self, say):
            self.say = say

        def define_trajectory(self, trajectory_id, offset, n_pieces, type=0):
            self.say(f"define_trajectory(trajectory_id={trajectory_id}, offset={offset}, n_pieces={n_pieces}, "
                     f"type={type})")

        def start_trajectory(self, trajectory_id, time_scale=1.0, relative_position=False):
            self.say(f"start_trajectory(trajectory_id={trajectory_id}, time_scale={time_scale}, "
                     f"relative_position={relative_position})")

        def land(self, absolute_height_m, duration_s):
            self.say(f"land(absolute_height_m={absolute_height_m}, duration_s={duration_s})")

        def stop(self):
            self.say("stop()")

    class Cf:
        def __init__(self, say):
            self.memory = DryRun.Memory(say)
            self.mem = self
            self.high_level_commander = DryRun.Commander(say)

        def get_mems(self, _kind):
            return [self.memory]

    class Link:
        def __init__(self, name, clock):
            def say(text):
                print(f"t={clock.now:+9.3f} s  {name}: {text}")

            self.name = name
            self.cf = DryRun.Cf(say)
            self.arm = lambda: say("supervisor.send_arming_request(True)")
            self.get_position = lambda: START_POSITIONS[name]

    def __init__(self):
        self.clock = DryRun.Clock()
        self.lib = type("Lib", (), {"CompressedStart": DryRun.Element, "CompressedSegment": DryRun.Element,
                                    "TYPE_TRAJ": 0x12, "COMPRESSED": 1})()
        self.links = [DryRun.Link(d["name"], self.clock) for d in DRONES]


def main():
    global EACH
    opts = parse_args(sys.argv[1:])
    if UNVERIFIED and not opts["unverified_ok"] and not opts["dry_run"]:
        print("REFUSING TO FLY: this export is UNVERIFIED (its safety report did not pass).", file=sys.stderr)
        print("Pass --unverified-ok only if you accept that separation and limits are not guaranteed.",
              file=sys.stderr)
        return 2
    if opts["dry_run"]:
        dry = DryRun()
        EACH = in_order  # the dry run prints in order
        return fly(dry.lib, dry.links, dry.clock, {**opts, "skip_position_check": True})
    lib = Cflib()
    lib.crtp.init_drivers()
    links = []
    try:
        for d in DRONES:
            links.append(Link(d["name"], d["uri"]))
        return fly(lib, links, Clock(), opts)
    finally:
        for link in links:
            link.close()


if __name__ == "__main__":
    sys.exit(main())
'''


_TOKEN = re.compile(r"@([A-Z][A-Z0-9_]*)@")
_SHARED = {"@SHARED_ARGS@": SHARED_ARGS, "@SHARED_CHECK@": SHARED_CHECK, "@SHARED_LOG@": SHARED_LOG}


def _substitute(text: str, values: dict[str, str]) -> str:
    """``text`` with every ``@NAME@`` token replaced by ``values[token]`` in ONE pass: a value is
    never scanned again, so a value holding a token stays as it is. A token without a value raises
    ExportError (internal: a script is never written with a placeholder left in it)."""

    def value(match: re.Match[str]) -> str:
        try:
            return values[match.group(0)]
        except KeyError:
            raise ExportError(f"internal: no value for the script token {match.group(0)}") from None

    return _TOKEN.sub(value, text)


def render(template: str, values: dict[str, str]) -> str:
    """``template`` with the shared functions inserted and then, in one pass, every ``@NAME@`` token
    replaced by its entry of ``values`` (and ``@POSE_FREQUENCY@``). Each value must be Python source
    made by the caller (``repr`` of the data, or fixed text); it is inserted as it is and never
    substituted again."""
    text = _TOKEN.sub(lambda m: _SHARED.get(m.group(0), m.group(0)), template)
    return _substitute(text, {"@POSE_FREQUENCY@": str(POSE_FREQUENCY_HZ), **values})
