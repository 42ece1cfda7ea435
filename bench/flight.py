"""Flight-grade safety of the built-in show: proof, command envelope and flown runs, side by side.

Plans the built-in show (its default ``sync: full``, compensated for full feed-forward setpoints, the
default tracking margin), proves it, and flies it ``--runs`` times (default 16) with +-10 % drones and
10-40 ms per-drone setpoint delays. In the same run, as baselines on the same drones: the show without
compensation (sync none) flown through full setpoints and through position-only setpoints (the paper's
experiments), and the show planned without a tracking margin. Prints medians and worst cases; it is a
benchmark, not a timed test.

    .venv/bin/python bench/flight.py               # 16 runs, about 3-5 minutes on 2 cores
    .venv/bin/python bench/flight.py --runs 4
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from importlib import resources

import numpy as np

from swarmchoreo.choreography import plan_show
from swarmchoreo.show import load_show
from swarmchoreo.sim.flight import fly_verification
from swarmchoreo.workflows.plan import builtin_show_path


def _row(name: str, check: object, seconds: float) -> str:
    runs = check.runs  # type: ignore[attr-defined]
    seps = np.array([r.min_separation for r in runs])
    rms = np.array([r.rms for r in runs])
    return (f"| {name} | {int(np.sum(seps >= 1.0))}/{seps.size} | {seps.min():.3f} | {np.median(seps):.3f} | "
            f"{100 * np.median(rms):.2f} | {100 * rms.max():.2f} | {seconds:.1f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with resources.as_file(builtin_show_path()) as path:
        show = load_show(path)
    print(f"built-in show {show.name!r}: {show.n_drones} drones, {show.duration:g} s, sync {show.sync_mode}")

    t0 = time.perf_counter()
    choreo = plan_show(show)
    t_plan = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = choreo.verify()
    t_prove = time.perf_counter() - t0
    cmd = report.command
    assert cmd is not None
    print(f"plan {t_plan:.1f} s, proof {t_prove:.1f} s: proven {report.proven}; desired (proven bounds): "
          "min separation "
          f"{report.min_separation:.3f}, peak thrust {report.peak_thrust:.3f} N; command (proven bounds, "
          f"{cmd.setpoints} setpoints): peak speed {cmd.peak_speed:.2f} m/s, acceleration {cmd.peak_acceleration:.2f} "
          f"m/s^2, tilt {cmd.peak_tilt_deg:.1f} deg, thrust {cmd.peak_thrust:.3f} N (envelope "
          f"{cmd.limits['max_thrust']:.3f}), box margin {cmd.box_margin:.4f} m")

    rows = []
    none = choreo.desired_only()
    cases = [
        ("sync full, full setpoints (default)", choreo),
        ("sync none, full setpoints", none),
        ("sync none, position setpoints", plan_show(dataclasses.replace(show, sync_mode="none"), setpoints="position")),
        ("sync full, full setpoints, no tracking margin", plan_show(show, tracking_margin=0.0)),
    ]
    results = {}
    for name, c in cases:
        t0 = time.perf_counter()
        check = fly_verification(c, runs=args.runs, seed=args.seed, baseline=False)
        results[name] = check
        rows.append(_row(name, check, time.perf_counter() - t0))
        print(f"  flown: {name}", flush=True)
    print()
    print(f"Flown, measured ({args.runs} runs, +-10 % mass/thrust/drag, per-drone delays 10-40 ms, same drones in "
          f"every case, seed {args.seed}):")
    print()
    print("| case | runs >= 1 | worst separation | median separation | median RMS (cm) | worst RMS (cm) | time (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(r)
    full = np.median([r.rms for r in results[cases[0][0]].runs])
    for name, _ in cases[1:3]:
        base = np.median([r.rms for r in results[name].runs])
        print(f"\nwhole-show RMS: sync full {100 * full:.2f} cm vs {name} {100 * base:.2f} cm: "
              f"{base / full:.1f}x better")


if __name__ == "__main__":
    main()
