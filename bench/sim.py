"""Speed of the closed-loop swarm simulator (prints figures; not a test).

Flies a 25-drone 5 x 5 grid through a 60 s two-mode wave show (position-only setpoints, 20 ms
delay, 10 % parameter variation) and reports the median wall time of three runs and the real-time
factor (simulated seconds per wall second), plus the process CPU time (less sensitive to other load
on the machine). ``--profile`` adds a cProfile summary of one run.

Usage: ``.venv/bin/python bench/sim.py [--drones 25] [--seconds 60] [--repeats 3] [--profile]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: no BLAS threads (set before NumPy is imported)

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import swarmchoreo as sc  # noqa: E402
from swarmchoreo.sim import simulate  # noqa: E402


def show(n_side: int, seconds: float) -> sc.MotionPrimitive:
    """A grid of ``n_side**2`` drones carrying a two-mode standing wave (0.5 Hz and 0.8 Hz)."""
    pts = sc.layouts.grid(rows=n_side, cols=n_side, size=(4.0, 4.0), center=(0.0, 0.0, 1.0))
    u = (pts[:, 0] + 2.0) / 4.0
    v = (pts[:, 1] + 2.0) / 4.0
    sin_amp = np.zeros((2, pts.shape[0], 3))
    sin_amp[0, :, 2] = 0.3 * np.sin(np.pi * u) * np.sin(np.pi * v)
    sin_amp[1, :, 0] = 0.15 * np.cos(np.pi * v)
    return sc.MotionPrimitive(
        pts, center=pts, sin_amplitudes=sin_amp, cos_amplitudes=np.zeros_like(sin_amp),
        frequencies=[2 * np.pi * 0.5, 2 * np.pi * 0.8], start=0.0, end=seconds,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, nargs="+", default=[25], help="swarm sizes (rounded to squares)")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()

    rows = []
    for n in args.drones:
        side = max(1, round(n**0.5))
        ref = show(side, args.seconds)
        simulate(ref, t_start=0.0, t_end=1.0)  # warm-up (imports, parameter files)
        walls, cpus = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            simulate(ref, t_start=0.0, t_end=args.seconds, variation=0.1, seed=1)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        wall = statistics.median(walls)
        rows.append((side * side, args.seconds, wall, args.seconds / wall, statistics.median(cpus), walls))
        if args.profile:
            prof = cProfile.Profile()
            prof.enable()
            simulate(ref, t_start=0.0, t_end=args.seconds, variation=0.1, seed=1)
            prof.disable()
            buf = io.StringIO()
            pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
            print(buf.getvalue())

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{'drones':>6} {'sim s':>7} {'wall s (median)':>16} {'real-time x':>12} {'CPU s (median)':>15}   wall runs")
    for n, sim_s, wall, rtf, cpu, walls in rows:
        print(f"{n:>6} {sim_s:>7.1f} {wall:>16.3f} {rtf:>12.1f} {cpu:>15.3f}   {', '.join(f'{w:.2f}' for w in walls)}")
    print(f"(1-minute load average at the end: {load:.2f}; one process, NumPy fast path)")


if __name__ == "__main__":
    main()
