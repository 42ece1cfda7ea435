"""Scale of the pipeline: an N-drone show of S seconds planned, proven, flown and exported, its
``check``, and the planner on 1 vs 2 workers, side by side in one run.

The show is written here in the show format (``version: 1``; see ``examples/mixed-show.yaml``):
takeoff from a ground grid, then a repeating cycle of a rolling wave on a grid, a tilted spinning
disc, a rippling wave on a sunflower disc and a disc spinning about the vertical, with planned transitions
between them, then landing. Every length of the 25-drone example scales with ``sqrt(N / 25)``
(the density stays that of the example), speeds stay within the limits (the spin rates fall as
the radius grows), and the cycle repeats until the show lasts about ``--duration`` seconds.

Stages, each timed (wall clock, ``time.perf_counter``) with the process's peak resident memory
after it (``ru_maxrss``, the high-water mark of this process; worker processes report their own
peak separately):

1. ``check``: the show file validated and every primitive proven (``swarmchoreo check``);
2. ``plan (1 worker)`` / ``plan (2 workers)``: ``plan_show`` on a process pool of 1 and of 2
   workers (the same plans: asserted byte for byte), and the speed-up;
3. ``prove``: the whole-show proof of the desired motion and the command (``verify``);
4. ``fly``: the flown verification (``--flown`` runs, default 4, plus the baseline), on 2 local
   worker processes (or the ``--scheduler`` cluster);
5. ``export``: the plan directory written and exported (``--export``, default ``skyc,crazyswarm``;
   ``setpoints`` writes the 100 Hz stream, about 150 bytes of CSV per drone and tick).

    .venv/bin/python bench/scale.py --drones 100 --duration 60      # a few minutes
    .venv/bin/python bench/scale.py                                  # 1000 drones, 300 s
    .venv/bin/python bench/scale.py --show-only -o show.yaml         # write the show file only

It prints tables; it is a benchmark, not a timed test.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any


def _rows_cols(n: int) -> tuple[int, int]:
    rows = max(d for d in range(1, math.isqrt(n) + 1) if n % d == 0)
    return rows, n // rows


def show_yaml(n: int, duration: float) -> str:
    """The benchmark show of ``n`` drones lasting about ``duration`` s, as show-file text."""
    s = math.sqrt(n / 25.0)
    rows, cols = _rows_cols(n)
    half = 2.5 * s
    grid_w, grid_d = 4.0 * s * cols / max(rows, cols), 4.0 * s * rows / max(rows, cols)
    transition = round(4.0 + 1.2 * s, 1)
    lift = round(4.0 + 0.5 * s, 1)
    disc_r = 1.6 * s
    spin_hz = round(min(0.16, 0.8 / (2 * math.pi * disc_r)), 4)  # rim speed <= 0.8 m/s
    tilt = round(min(10.0, math.degrees(math.asin(min(1.0, 0.9 / disc_r)))), 2)  # the rim within 0.9 m of 1.3 m
    cycle = [
        ("wave", f"""  - wave:
      name: rolling-wave-{{k}}
      duration: {{d}}
      layout: {{{{type: grid, rows: {rows}, cols: {cols}, size: [{grid_w:.3f}, {grid_d:.3f}], center: [0, 0, 1.2]}}}}
      modes:
        - {{{{mu: [1, 2], sin: [0, 0, 0.4], frequency: {{{{hz: 0.25}}}}}}}}
"""),
        ("rotation", f"""  - rotation:
      name: tilted-disc-{{k}}
      duration: {{d}}
      layout: {{{{type: disc, radius: {disc_r:.3f}, center: [0, 0, 0]}}}}
      origin: [0, 0, 1.3]
      rate: {{{{hz: {-spin_hz}}}}}
      tilt_deg: {tilt}
"""),
        ("wave", f"""  - wave:
      name: ripple-{{k}}
      duration: {{d}}
      layout: {{{{type: disc, radius: {1.8 * s:.3f}, center: [0, 0, 1.2]}}}}
      surface: {{{{size: [{4 * s:.3f}, {4 * s:.3f}]}}}}
      modes:
        - {{{{mu: [1, 1], sin: [0, 0, 0.3], frequency: {{{{hz: 0.25}}}}}}}}
"""),
        ("rotation", f"""  - rotation:
      name: flat-disc-{{k}}
      duration: {{d}}
      layout: {{{{type: disc, radius: {disc_r:.3f}, center: [0, 0, 0]}}}}
      origin: [0, 0, 1.3]
      rate: {{{{hz: {spin_hz}}}}}
"""),
    ]
    budget = max(8.0, duration - 2 * lift)
    segment = 20.0 if budget >= 4 * (20.0 + transition) else max(4.0, budget / 4 - transition)
    parts: list[str] = []
    used, k = 0.0, 0
    while True:
        kind, text = cycle[k % len(cycle)]
        if parts:
            parts.append(f"  - transition: {{name: to-{kind}-{k}, duration: {transition}}}\n")
            used += transition
        parts.append(text.format(k=k, d=segment))
        used += segment
        k += 1
        if used + transition + segment > budget:
            break
    header = f"""version: 1
name: scale-{n}-drones
drones: {n}
space: {{min: [{-half:.3f}, {-half:.3f}, 0.0], max: [{half:.3f}, {half:.3f}, 2.6]}}
collision: {{radii: [0.14, 0.14, 0.35]}}
limits: {{max_velocity: 3.0, max_acceleration: 12.0, max_tilt_deg: 35, max_thrust: 0.40}}
home: {{type: grid, rows: {rows}, cols: {cols}, size: [{grid_w:.3f}, {grid_d:.3f}], center: [0, 0, 0]}}
takeoff: {{duration: {lift}}}
landing: {{duration: {lift}}}
sequence:
"""
    return header + "".join(parts)


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _children_peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


class Stages:
    """Times stages and prints a progress line as each starts and ends."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float, float, str]] = []
        self.t0 = time.perf_counter()

    def run(self, name: str, func: Callable[[], Any], note: Callable[[Any], str] = lambda _: "") -> Any:
        print(f"[{time.perf_counter() - self.t0:8.1f} s] {name} ...", flush=True)
        start = time.perf_counter()
        out = func()
        took = time.perf_counter() - start
        self.rows.append((name, took, _peak_mib(), _children_peak_mib(), note(out)))
        print(f"[{time.perf_counter() - self.t0:8.1f} s] {name}: {took:.1f} s, peak RSS {_peak_mib():.0f} MiB "
              f"(workers {_children_peak_mib():.0f} MiB) {self.rows[-1][4]}", flush=True)
        return out

    def table(self) -> str:
        lines = ["| stage | wall time (s) | peak RSS after (MiB) | worker peak (MiB) | notes |",
                 "| --- | --- | --- | --- | --- |"]
        lines += [f"| {n} | {t:.1f} | {m:.0f} | {c:.0f} | {x} |" for n, t, m, c, x in self.rows]
        return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drones", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=300.0, help="show length (s), about")
    parser.add_argument("--flown", type=int, default=4, help="flown runs (0 skips the flight)")
    parser.add_argument("--scheduler", default=None,
                        help="fly on a Dask cluster at ADDRESS, or local:K for a LocalCluster of K workers")
    parser.add_argument("--no-speedup", action="store_true", help="plan once, on 2 workers")
    parser.add_argument("--export", default="skyc,crazyswarm",
                        help="comma-separated export formats (skyc, crazyswarm, setpoints)")
    parser.add_argument("--show-only", action="store_true", help="write the show file and stop")
    parser.add_argument("-o", "--out", type=Path, default=None, help="directory (or show file with --show-only)")
    args = parser.parse_args(argv)

    text = show_yaml(args.drones, args.duration)
    if args.show_only:
        if args.out is None:
            sys.stdout.write(text)
        else:
            args.out.write_text(text)
        return 0

    from swarmchoreo.choreography import plan_show
    from swarmchoreo.io.planfile import write_plan
    from swarmchoreo.show import loads_show
    from swarmchoreo.sim.flight import fly_verification
    from swarmchoreo.workflows import export
    from swarmchoreo.workflows.plan import load_response, planning_executor

    out = args.out or Path(tempfile.mkdtemp(prefix="scale-"))
    out.mkdir(parents=True, exist_ok=True)
    source = out / "show.yaml"
    source.write_text(text)
    st = Stages()
    show = st.run("load", lambda: loads_show(text, file=str(source)),
                  lambda s: f"{s.n_drones} drones, {s.duration:.0f} s, {len(s.timeline())} segments")
    st.run("check (every primitive proven)", show.check,
           lambda c: f"{sum(x.safe for x in c)}/{len(c)} primitives safe; min separation "
                     f"{min(x.min_separation for x in c):.3f} (proven bound)")

    response = load_response(None, "full") if show.sync_mode != "none" else None

    def plan_on(workers: int) -> Any:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return plan_show(show, executor=pool, sync_response=response)

    def plan_note(c: Any) -> str:
        return f"{len(c.plans)} plans, success {c.success}"

    times = {}
    if not args.no_speedup:
        one = st.run("plan (1 worker)", lambda: plan_on(1), plan_note)
        times[1] = st.rows[-1][1]
    choreo = st.run("plan (2 workers)", lambda: plan_on(2), plan_note)
    times[2] = st.rows[-1][1]
    if not args.no_speedup:
        import pickle

        same = pickle.dumps([s.trajectory for s in one.segments]) == pickle.dumps(
            [s.trajectory for s in choreo.segments])
        print(f"plans on 1 and 2 workers identical: {same}; speed-up {times[1] / times[2]:.2f}x", flush=True)
        del one
    report = st.run("prove (desired + command)", choreo.verify,
                    lambda r: f"proven {r.proven}; min separation {r.min_separation:.3f} (proven bound), "
                              f"command safe {r.command.safe if r.command else None}")
    if args.flown:
        def fly() -> Any:
            with planning_executor(scheduler=args.scheduler, workers=None if args.scheduler else 2) as ex:
                return fly_verification(choreo, runs=args.flown, executor=ex)

        flown = st.run(f"fly ({args.flown} runs + baseline)", fly,
                       lambda f: f"flown min separation {f.min_separation:.3f} (measured), "
                                 f"worst RMS {100 * f.rms:.2f} cm (measured)")
        report = report.with_flown(flown)
    st.run("write plan", lambda: write_plan(choreo, out / "plan", report=report, show_source=source,
                                            response=response, overwrite=True))
    for fmt in filter(None, args.export.split(",")):
        st.run(f"export {fmt}", lambda fmt=fmt: export(out / "plan", fmt, out=out / fmt, overwrite=True),
               lambda r: "refused" if r.refused else "written")
    print()
    print(f"## Scale: {show.n_drones} drones, {show.duration:.0f} s ({out})")
    print()
    print(st.table())
    if len(times) == 2:
        print()
        print(f"Planner speed-up 1 -> 2 workers: {times[1]:.1f} s -> {times[2]:.1f} s = {times[1] / times[2]:.2f}x")
    print(f"Total wall time {time.perf_counter() - st.t0:.1f} s; peak RSS {_peak_mib():.0f} MiB "
          f"(this process), {_children_peak_mib():.0f} MiB (largest worker)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
