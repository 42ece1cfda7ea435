"""The Crazyflie timeline: what the firmware is commanded at every wall-clock instant, against the
verified command at show time, for the built-in show's exports.

fly.py (Crazyswarm2) runs against the tests' fake crazyflie_py over their model of the firmware's
planner (``tests/export/test_export_crazyswarm.py``: relative starts, the C++ server's 15 broadcast
repeats 1.1 ms apart, Crazyswarm2's own ``uav_trajectory.py`` reading the CSVs), on the cpp and sim
backends, every drone 5 cm off its pad in a random direction, every start on time or 5 ms early or
late; fly_cflib.py runs against cflib's own classes with the radio replaced and the tests' float32
model of ``pptraj_compressed.c``. Printed per case: the worst distance between the firmware's
setpoint and the command after the first second (measured), the bound the manifest states, how far
the starts were sent from the show clock and the drift of the land command against it.

Run: `.venv/bin/python bench/handover.py [--plan DIR]` (default: plans the built-in show first).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "export"))

from test_export_cflib import Clock as CflibClock  # noqa: E402
from test_export_cflib import fly as fly_cflib  # noqa: E402
from test_export_crazyswarm import _run_fly  # noqa: E402

import swarmchoreo as sc  # noqa: E402
from swarmchoreo.export import write_cflib, write_crazyswarm  # noqa: E402
from swarmchoreo.io.planfile import read_plan  # noqa: E402


class _Patch:
    """The bits of pytest's monkeypatch that _run_fly uses, undone after each run."""

    def __init__(self) -> None:
        self.undo: list[tuple[object, object, object]] = []

    def setitem(self, d, k, v) -> None:  # type: ignore[no-untyped-def]
        self.undo.append((d, k, d.get(k)))
        d[k] = v

    def setattr(self, o, n, v) -> None:  # type: ignore[no-untyped-def]
        self.undo.append((o, n, getattr(o, n)))
        setattr(o, n, v)

    def restore(self) -> None:
        for o, n, v in reversed(self.undo):
            if isinstance(o, dict):
                o[n] = v
            else:
                setattr(o, n, v)


def crazyswarm_case(command, out: Path, backend: str, late: float) -> str:
    manifest = json.loads((out / "manifest.json").read_text())
    cfg = yaml.safe_load((out / "crazyflies.yaml").read_text())
    rng = np.random.default_rng(0)
    pads = {}
    for name, robot in cfg["robots"].items():
        p = np.array(robot["initial_position"], dtype=float)
        angle = rng.uniform(0, 2 * np.pi)
        p[:2] += 0.05 * np.array([np.cos(angle), np.sin(angle)])
        pads[name] = list(p)
    patch = _Patch()
    try:
        rc, events = _run_fly(out, patch, positions=pads, backend=backend, latencies=(late,))
        drones = _run_fly.drones  # type: ignore[attr-defined]
    finally:
        patch.restore()
    assert rc == 0
    parts = manifest["parts"]
    lead = manifest["start_scheme"]["start_lead_s"] if backend == "cpp" else 0.0
    starts = [e for e in events if e[0] == "start"]
    t0, show0 = starts[0][1] + lead, parts[0]["start"]
    worst, where = 0.0, ("", 0.0)
    for d, entry in enumerate(manifest["drones"]):
        for _tid, _begin, times, pos in drones[entry["name"]].flown[1:]:
            keep = times >= t0 + 1.0
            if keep.any():
                tau = np.clip(show0 + times[keep] - t0, command.start, command.end)
                err = np.linalg.norm(pos[keep] - command.sample(tau, np.full(tau.size, d)), axis=1)
                if err.max() > worst:
                    worst, where = float(err.max()), (entry["name"], float(tau[err.argmax()]))
    # every start sent at its part's show time (less the lead) by the one clock
    off_clock = max(abs(e[1] - (t0 - lead + p["start"] - show0)) for e, p in zip(starts, parts, strict=False))
    land = next(e for e in events if e[0] == "land")
    drift = land[1] - (t0 + manifest["landing"]["land_at"] - show0)
    timing = abs(late) * 1e3 + (14 * 0.1 if backend == "cpp" else 0.0)
    stated = 1e-3 + manifest["start_scheme"]["jump_per_ms_of_timing_error_m"] * timing
    return (f"crazyswarm {backend:5s} start {late * 1e3:+.0f} ms: worst after 1 s {worst * 1e3:6.2f} mm "
            f"({where[0]} at {where[1]:.2f} s; stated bound {stated * 1e3:.1f} mm), {len(parts)} parts, "
            f"starts off the clock by {off_clock * 1e3:.3f} ms, drift {drift * 1e3:.3f} ms")


def cflib_case(command, out: Path, late: float) -> str:
    manifest = json.loads((out / "manifest.json").read_text())
    first = manifest["drones"][0]["name"]
    clock = CflibClock()
    rc, drones, _ = fly_cflib(out, clock, latencies={first: late})
    assert rc == 0
    t0 = min(d.flights[0][0] for d in drones.values()) - min(late, 0.0)
    worst = 0.0
    for d, drone in enumerate(drones.values()):
        t = np.arange(t0 + 1.0, drone.landed[0], 0.01)
        got = np.array([drone.commanded(v) for v in t])
        want = command.sample(np.clip(command.start + t - t0, command.start, command.end), np.full(t.size, d))
        worst = max(worst, float(np.linalg.norm(got - want, axis=1).max()))
    land = list(drones.values())[-1].landed[0]  # a drone whose packets come on time
    drift = land - (t0 + manifest["landing"]["land_at"] - command.start)
    stated = 1e-3 + manifest["start_scheme"]["error_per_ms_of_start_error_m"] * abs(late) * 1e3
    return (f"cflib      start {late * 1e3:+.0f} ms ({first} only): worst after 1 s {worst * 1e3:6.2f} mm (stated "
            f"bound {stated * 1e3:.1f} mm), {len(manifest['parts'])} part(s), max "
            f"{manifest['max_bytes_per_upload']} of 4096 bytes, drift {drift * 1e3:.3f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", type=Path, help="a plan directory (default: the built-in show, planned now)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.plan is None:
            print("planning the built-in show ...", file=sys.stderr)
            choreo = sc.plan_show(sc.load_show(Path(sc.__file__).parent / "data" / "paper_performance.yaml"))
        else:
            choreo = read_plan(args.plan)
        command = choreo.command()
        cs, cl = Path(tmp) / "cs", Path(tmp) / "cl"
        write_crazyswarm(command, cs)
        write_cflib(command, cl)
        for backend in ("cpp", "sim"):
            for late in (0.0, -0.005, 0.005):
                print(crazyswarm_case(command, cs, backend, late), flush=True)
        for late in (0.0, -0.005, 0.005):
            print(cflib_case(command, cl, late), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
