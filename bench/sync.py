"""Motion synchronization on held-out drones (the paper's Fig. 7 and more; prints tables, not a test).

Protocol (paper section V-A): the frequency response is identified on one nominal drone (the built-in
``default_response()``, which is exactly ``identify()`` on the nominal cf2x_L250 with position-only
setpoints and a 20 ms delay, or ``--identify`` to re-run it) and evaluated on ``--drones`` (8) other
drones with +/- ``--variation`` (10 %) parameter variation (mass, thrust curve, drag; draw
``seed=--seed``, rows 0..7 of it), position-only setpoints and a 20 ms delay.

1. Frequency sweep: the same 8 drones fly, one after the other in time, smoothly ramped sinusoids at
   each frequency of ``--frequencies`` on each axis of ``--axes`` (amplitudes of ``identify``:
   ``min(0.3 m, 2 m/s^2 / w^2)``). Each test is flown uncompensated (``none``), compensated by the
   paper's eq. 7 from the look-up table (``primitives``: amplitude x 1/|H|, phase lead -arg H), and by
   the band-limited model inversion (``full``: ``compensate_reference``). Amplitude and phase error of
   the actual against the desired motion come from a least-squares sin/cos fit over whole cycles after
   a settle time (like ``sync.fit_phasors``); mean over the drones and worst drone are printed.
2. Show: a show is flown by all its drones with the same variation for sync none / primitives / full
   (``swarmchoreo.sim.tracking.simulate_show``): RMS tracking error over the primitives, the
   transitions and the whole show, amplitude/phase error per primitive, frequency and axis, minimum
   simulated separation. Default show: the built-in ``paper_performance`` (its desired motion, planned
   with sync none), wave amplitudes scaled by ``--amplitude-scale`` (default 1: its z waves run at
   0.5 Hz, where the compensated references stay feasible; faster z waves at the same amplitude need
   close to 1 g of downward acceleration once compensated, and flown unchecked the simulated drones
   flip and fall — try ``--show`` with your own). Compensated references are checked against relaxed limits
   (``Limits.command_envelope``: 4 m/s, 15 m/s^2, no tilt limit, the show's box grown by ``--box-margin`` 0.1 m:
   the full-show inversion leads the landing approach and dips up to a few cm under the floor).
   Shows fly full feed-forward (as every export does) and are compensated with
   ``default_response(setpoints="full")``.
3. Rehearsals (``--rehearsals`` 2, skip with ``--skip-rehearsals``): every drone's command learned
   from its own flight logs (``swarmchoreo.sync.identify_drones`` and ``learn``, logs with ``--noise``
   1 mm of measurement noise). The sweep of 1. flown by the held-out drones with full feed-forward,
   starting from the fleet's full-path response, then rehearsed: each drone's worst amplitude and
   phase error over ``--band`` after 0, 1 and 2 rehearsals, with the drones' closed loop as
   identified (20 ms delay) and unlike it (40 ms). Then the show (sync full) flown by one fleet and
   rehearsed with ``swarmchoreo.rehearse``: RMS tracking error per rehearsal and the flown check of
   the last plan (``--flown`` runs).

Usage: ``.venv/bin/python bench/sync.py [--json out.json] [--report DIR] [--quick]``
"""

from __future__ import annotations

import dataclasses
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: no BLAS threads (set before NumPy is imported)

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from importlib import resources  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import yaml  # noqa: E402

import swarmchoreo as sc  # noqa: E402
from swarmchoreo.core.errors import ChoreoError  # noqa: E402
from swarmchoreo.core.types import SyncMode, drone_name  # noqa: E402
from swarmchoreo.report.tracking import write_tracking_report  # noqa: E402
from swarmchoreo.show import loads_show  # noqa: E402
from swarmchoreo.sim import simulate  # noqa: E402
from swarmchoreo.sim.flight import fly_verification  # noqa: E402
from swarmchoreo.sim.tracking import ShowSimulation, simulate_show  # noqa: E402
from swarmchoreo.sync import (  # noqa: E402
    FrequencyResponse,
    ResponseSet,
    SineTestReference,
    compensate_reference,
    default_amplitudes,
    default_response,
    fit_phasors,
    identify,
    identify_drones,
    learn,
    read_flight_log,
    write_flight_log,
)

AXES = "xyz"
MODES: tuple[str, ...] = tuple(m.value for m in SyncMode)
TARGET_AMP = 0.03  # residual amplitude error, fraction
TARGET_PHASE_DEG = 3.0
TARGET_PRIMITIVES = 5.0  # RMS reduction over the primitives
TARGET_SHOW = 3.0  # RMS reduction over the whole show with full compensation
TARGET_REHEARSED = {1: (0.03, 3.0), 2: (0.015, 1.5)}  # worst drone after 1 and 2 rehearsals: amplitude, deg
TARGET_REHEARSED_OTHER_LOOP = {2: (0.03, 3.0)}  # logs from a closed loop unlike the fleet response's
TARGET_REHEARSED_SHOW_RMS = 0.02  # m, whole built-in show after two rehearsals


# --------------------------------------------------------------------------------------------------
# Frequency sweep on held-out drones
# --------------------------------------------------------------------------------------------------
class SumReference:
    """``centers`` (N, 3) plus a signed sum of SineTestReference pieces (their centres zero):
    ``evaluate(t (T,), derivative=k) -> (T, N, 3)``, analytic in every derivative."""

    def __init__(self, centers: np.ndarray, pieces: list[tuple[float, SineTestReference]]) -> None:
        self.centers = centers
        self.pieces = pieces

    def evaluate(self, t: Any, derivative: int = 0) -> np.ndarray:
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((tt.size, self.centers.shape[0], 3))
        if derivative == 0:
            out += self.centers
        for sign, piece in self.pieces:
            out += sign * piece.evaluate(tt, derivative)
        return out


def sweep_schedule(freqs: np.ndarray, axes: str, *, settle: float, min_cycles: int, min_seconds: float,
                   gap: float) -> list[dict[str, float]]:
    """One window per (axis, frequency), sequential in time: ramp in, settle, measure whole cycles,
    ramp out (the ramp-out piece starts a whole number of cycles after the ramp-in one)."""
    out = []
    t = 1.0
    for a in axes:
        for f in freqs:
            ramp = min(2.0, 2.0 / f)
            cycles = max(min_cycles, math.ceil(min_seconds * f))
            t_meas = t + ramp + settle
            # ramp-out start: whole cycles after `t`, >= 0.6 s after the fit window (room for a phase lead)
            t_stop = t + math.ceil((ramp + settle + cycles / f + 0.6) * f - 1e-9) / f
            out.append({"axis": AXES.index(a), "f": float(f), "start": t, "ramp": ramp, "meas_start": t_meas,
                        "meas_end": t_meas + cycles / f, "stop": t_stop, "cycles": cycles})
            t = t_stop + ramp + gap
    return out


def sweep_reference(schedule: list[dict[str, float]], centers: np.ndarray, amp: dict[float, float],
                    response: FrequencyResponse | None) -> SumReference:
    """Desired (``response=None``) or eq.-7 compensated sweep reference for all drones."""
    n = centers.shape[0]
    pieces: list[tuple[float, SineTestReference]] = []
    zero = np.zeros((n, 3))
    for w in schedule:
        f, i = w["f"], int(w["axis"])
        a, lead = amp[f], 0.0
        if response is not None:
            gain, phase = response.gain_phase(f, axis=i)
            a = a / float(gain)
            lead = -float(phase) / (2 * math.pi * f)  # phase lead phi = -arg H as a time shift, s
        # ramped in at `start`; the same sinusoid ramped in at `stop` (whole cycles later) is subtracted
        for start, sign in ((w["start"], 1.0), (w["stop"], -1.0)):
            pieces.append((sign, SineTestReference(centers=zero, axes=np.full(n, i), amplitudes=np.full(n, a),
                                                   frequencies_hz=np.full(n, f), ramp=w["ramp"], start=start - lead)))
    return SumReference(centers, pieces)


def sweep_setup(freqs: np.ndarray, axes: str, n_drones: int, settle: float) -> tuple[
    list[dict[str, float]], dict[float, float], np.ndarray, SumReference, float
]:
    """The sweep's schedule, amplitudes per frequency, drone centres (a grid at 1.2 m), desired
    reference and duration (s)."""
    schedule = sweep_schedule(freqs, axes, settle=settle, min_cycles=3, min_seconds=4.0, gap=1.0)
    amp = dict(zip(freqs.tolist(), default_amplitudes(freqs).tolist(), strict=True))
    cols = math.ceil(math.sqrt(n_drones))
    k = np.arange(n_drones)
    centers = np.stack([(k % cols - (cols - 1) / 2) * 1.5, (k // cols - 0.5) * 1.5, np.full(n_drones, 1.2)], axis=1)
    desired = sweep_reference(schedule, centers, amp, None)
    return schedule, amp, centers, desired, schedule[-1]["stop"] + schedule[-1]["ramp"] + 1.0


def run_sweep(response: FrequencyResponse, *, freqs: np.ndarray, axes: str, n_drones: int, variation: float,
              seed: int, delay: float, settle: float) -> dict[str, Any]:
    """Fly the sweep for each mode on the same held-out drones; per (axis, f) errors over the drones."""
    schedule, amp, centers, desired, t_end = sweep_setup(freqs, axes, n_drones, settle)
    refs: dict[str, Any] = {"none": desired, "primitives": sweep_reference(schedule, centers, amp, response)}
    refs["full"] = compensate_reference(desired, response, t_start=0.0, t_end=t_end, axes=axes,
                                        pad_mode="reference")
    results: dict[str, Any] = {"schedule": schedule, "seconds": t_end, "amplitudes": amp, "modes": {},
                               "bandwidth_hz_full": refs["full"].bandwidth_hz}
    for mode in MODES:
        t0 = time.perf_counter()
        sim = simulate(refs[mode], t_start=0.0, t_end=t_end, setpoints="position", delay=delay, variation=variation,
                       seed=seed)
        rows = sweep_errors(sim, desired, schedule, response if mode == "none" else None)
        results["modes"][mode] = {"rows": rows, "wall_s": time.perf_counter() - t0,
                                  "parameter_scale": sim.metadata["parameter_scale"].tolist()}
    return results


def sweep_errors(sim: Any, desired: SumReference, schedule: list[dict[str, float]],
                 branch: FrequencyResponse | None) -> list[dict[str, Any]]:
    """Per sweep window: each drone's amplitude and phase error of the flown against the desired
    motion (least-squares sin/cos fit over the window's whole cycles). ``branch``: the phase is taken
    on the branch nearest this response's unwrapped phase (for uncompensated flights), else near 0."""
    want = desired.evaluate(sim.t)
    n_drones = want.shape[1]
    rows = []
    for w in schedule:
        i = int(w["axis"])
        m = (sim.t >= w["meas_start"] - 1e-9) & (sim.t <= w["meas_end"] + 1e-9)
        y = np.concatenate([want[m, :, i], sim.positions[m, :, i]], axis=1)
        p, _ = fit_phasors(sim.t[m], y, [w["f"]])
        ratio = p[0, n_drones:] / p[0, :n_drones]
        amp_err = np.abs(ratio) - 1.0
        ref = float(branch.gain_phase(w["f"], axis=i)[1]) if branch is not None else 0.0
        ph_err = np.degrees(np.angle(ratio * np.exp(-1j * ref)) + ref)
        rows.append({"axis": AXES[i], "f": w["f"], "amplitude_error": amp_err.tolist(),
                     "phase_error_deg": ph_err.tolist(), "amp_mean": float(amp_err.mean()),
                     "amp_worst": float(amp_err[np.argmax(np.abs(amp_err))]), "phase_mean": float(ph_err.mean()),
                     "phase_worst": float(ph_err[np.argmax(np.abs(ph_err))])})
    return rows


# --------------------------------------------------------------------------------------------------
# Rehearsals: every drone's command learned from its own flight logs
# --------------------------------------------------------------------------------------------------
def rehearse_sweep(response: FrequencyResponse, *, freqs: np.ndarray, axes: str, n_drones: int, variation: float,
                   seed: int, delay: float, settle: float, rehearsals: int, noise: float,
                   band: tuple[float, float], log_dir: Path) -> dict[str, Any]:
    """The sweep flown by the held-out drones with full feed-forward, compensated with the fleet
    ``response`` (the one identified on the nominal drone with a 20 ms delay), then ``rehearsals``
    times: log (with ``noise`` m of measurement noise), identify every drone from its log, learn
    (gain 1), compensate drone by drone, fly again. Per iteration each drone's worst amplitude and
    phase error over ``band``."""
    schedule, _, _, desired, t_end = sweep_setup(freqs, axes, n_drones, settle)
    names = [drone_name(d, n_drones) for d in range(n_drones)]
    grid = np.unique(np.concatenate([response.measured(axis=i)[0] for i in range(3)]))
    responses = ResponseSet.of(response)
    out: list[dict[str, Any]] = []
    for it in range(rehearsals + 1):
        t0 = time.perf_counter()
        command = compensate_reference(desired, responses, t_start=0.0, t_end=t_end, axes="xyz", pad_mode="reference")
        sim = simulate(command, t_start=0.0, t_end=t_end, setpoints="full", delay=delay, variation=variation,
                       seed=seed)
        rows = [r for r in sweep_errors(sim, desired, schedule, None) if band[0] - 1e-9 <= r["f"] <= band[1] + 1e-9]
        amp_w = np.max(np.abs([r["amplitude_error"] for r in rows]), axis=0)
        ph_w = np.max(np.abs([r["phase_error_deg"] for r in rows]), axis=0)
        out.append({"rehearsals": it, "worst_amplitude": amp_w.tolist(), "worst_phase_deg": ph_w.tolist(),
                    "wall_s": time.perf_counter() - t0})
        if it == rehearsals:
            break
        want = desired.evaluate(sim.t)
        measured = sim.positions + np.random.default_rng(seed + 100 + it).normal(0.0, noise, sim.positions.shape)
        path = write_flight_log(log_dir / f"sweep-{it}.csv", sim.t, names, command.evaluate(sim.t), measured)
        log = read_flight_log(path)
        plant = identify_drones(log, grid_hz=grid)
        tracking = identify_drones(log, grid_hz=grid, against={d: want[:, n] for n, d in enumerate(names)})
        steady = {d: np.mean(measured[:, n] - want[:, n], axis=0) for n, d in enumerate(names)}
        responses = learn(responses, plant, tracking, steady=steady).responses
    return {"iterations": out, "seconds": t_end, "delay": delay, "noise": noise}


def print_rehearsed_sweep(label: str, res: dict[str, Any], band: tuple[float, float],
                          targets: dict[int, tuple[float, float]]) -> dict[str, Any]:
    n = len(res["iterations"][0]["worst_amplitude"])
    print(f"\n## Rehearsals, {label}: {n} held-out drones, full feed-forward, {1e3 * res['delay']:g} ms delay, "
          f"{1e3 * res['noise']:g} mm measurement noise in the logs; each drone's worst |error| over {band[0]:g}-"
          f"{band[1]:g} Hz (flown, measured)")
    heads = " ".join(f"{drone_name(d, n):>13}" for d in range(n))
    print(f"{'rehearsals':>10} {heads} {'worst drone':>16}  target")
    verdicts = {}
    for it in res["iterations"]:
        pairs = zip(it["worst_amplitude"], it["worst_phase_deg"], strict=True)
        cells = [f"{100 * a:5.2f}%/{p:5.2f}d" for a, p in pairs]
        wa, wp = max(it["worst_amplitude"]), max(it["worst_phase_deg"])
        target = targets.get(it["rehearsals"])
        verdict = "-"
        if target is not None:
            ok = wa <= target[0] and wp <= target[1]
            verdict = f"<= {100 * target[0]:g} % / {target[1]:g} deg: {'met' if ok else 'MISSED'}"
            verdicts[it["rehearsals"]] = ok
        print(f"{it['rehearsals']:>10} " + " ".join(f"{c:>13}" for c in cells) + f" {100 * wa:6.2f}%/{wp:5.2f}d  "
              f"{verdict}")
    return verdicts


def rehearse_show(show: Any, response: FrequencyResponse, *, variation: float, seed: int, delay: float,
                  rehearsals: int, noise: float, log_dir: Path, flown_runs: int) -> dict[str, Any]:
    """The show planned with sync full, flown by one simulated fleet (+-variation, ``seed``), then
    ``rehearsals`` times: log, ``swarmchoreo.rehearse``, fly again. RMS tracking per iteration; the
    last plan's flown check."""
    choreo = sc.plan_show(dataclasses.replace(show, sync_mode="full"), sync_response=response)
    out = []
    for it in range(rehearsals + 1):
        run = simulate_show(choreo, variation=variation, seed=seed, delay=delay)
        per_drone = np.sqrt(np.mean(run.error_norm**2, axis=0))
        worst = int(np.argmax(per_drone))
        out.append({"rehearsals": it, "rms_show": run.rms["show"], "rms_primitives": run.rms["primitives"],
                    "worst_drone": drone_name(worst, choreo.n_drones),
                    "worst_drone_rms": float(per_drone[worst]),
                    "min_separation_sampled": run.min_separation.value})
        if it == rehearsals:
            break
        log = run.write_log(log_dir / f"show-{it}.csv", noise=noise, seed=seed + it, overwrite=True)
        choreo = sc.rehearse(choreo, log).choreography
    flown = fly_verification(choreo, runs=flown_runs, seed=seed) if flown_runs else None
    return {"iterations": out, "flown": None if flown is None else flown.to_dict()}


def print_sweep(res: dict[str, Any], band: tuple[float, float]) -> dict[str, Any]:
    print(f"\n## Frequency sweep: {len(res['modes']['none']['rows'][0]['amplitude_error'])} held-out drones, "
          f"{res['seconds']:.0f} s of flight per mode (full: band-limited to {res['bandwidth_hz_full']:.2f} Hz)")
    print("amplitude error = |actual/desired| - 1 (%), phase error = arg(actual/desired) (deg, - = lag); "
          "mean over drones [worst drone]")
    head = f"{'axis':>4} {'f Hz':>5} {'A m':>6} | " + " | ".join(
        f"{m + ' amp %':>17} {m + ' phase':>17}" for m in MODES)
    print(head)
    print("-" * len(head))
    worst: dict[str, Any] = {m: dict.fromkeys(("amp_mean", "phase_mean", "amp_worst", "phase_worst"), 0.0)
                             for m in MODES}
    for k, row in enumerate(res["modes"]["none"]["rows"]):
        cells = []
        for m in MODES:
            r = res["modes"][m]["rows"][k]
            cells.append(f"{100 * r['amp_mean']:+7.2f} [{100 * r['amp_worst']:+7.2f}] "
                         f"{r['phase_mean']:+7.2f} [{r['phase_worst']:+7.2f}]")
            if band[0] - 1e-9 <= row["f"] <= band[1] + 1e-9:
                w = worst[m]
                w["amp_mean"] = max(w["amp_mean"], abs(r["amp_mean"]))
                w["phase_mean"] = max(w["phase_mean"], abs(r["phase_mean"]))
                w["amp_worst"] = max(w["amp_worst"], abs(r["amp_worst"]))
                w["phase_worst"] = max(w["phase_worst"], abs(r["phase_worst"]))
        print(f"{row['axis']:>4} {row['f']:5.2f} {res['amplitudes'][row['f']]:6.3f} | " + " | ".join(cells))
    print(f"\nLargest |error| over {band[0]:g}-{band[1]:g} Hz (target after compensation: amplitude <= "
          f"{100 * TARGET_AMP:g} %, phase <= {TARGET_PHASE_DEG:g} deg):")
    print(f"{'mode':>11} {'amp % (mean)':>13} {'phase (mean)':>13} {'amp % (worst drone)':>20} "
          f"{'phase (worst drone)':>20}  target (mean / worst drone)")
    for m in MODES:
        w = worst[m]
        ok_mean = w["amp_mean"] <= TARGET_AMP and w["phase_mean"] <= TARGET_PHASE_DEG
        ok_all = w["amp_worst"] <= TARGET_AMP and w["phase_worst"] <= TARGET_PHASE_DEG
        verdict = "-" if m == "none" else f"{'met' if ok_mean else 'MISSED'} / {'met' if ok_all else 'MISSED'}"
        print(f"{m:>11} {100 * w['amp_mean']:13.2f} {w['phase_mean']:13.2f} {100 * w['amp_worst']:20.2f} "
              f"{w['phase_worst']:20.2f}  {verdict}")
    return worst


# --------------------------------------------------------------------------------------------------
# Show
# --------------------------------------------------------------------------------------------------
def bench_show(path: str | None, scale: float) -> sc.show.Show:
    """The show to fly: ``path`` or the built-in one, with every wave/fourier amplitude x ``scale``."""
    text = Path(path).read_text() if path else (resources.files("swarmchoreo") / "data" / "paper_performance.yaml"
                                                  ).read_text()
    if scale == 1.0:
        return loads_show(text, file=path or "paper_performance.yaml")
    doc = yaml.safe_load(text)
    for entry in doc["sequence"]:
        for kind in ("wave", "fourier"):
            if kind in entry:
                for mode in entry[kind].get("modes", []):
                    for key in ("sin", "cos"):
                        if key in mode:
                            mode[key] = [scale * float(v) for v in mode[key]]
    doc["name"] = f"{doc.get('name', 'show')}-x{scale:g}"
    return loads_show(yaml.safe_dump(doc, sort_keys=False), file=f"{path or 'paper_performance.yaml'} (x{scale:g})")


def run_show(show: Any, response: FrequencyResponse, *, limits: Any, variation: float, seed: int,
             delay: float, settle: float) -> dict[str, ShowSimulation | str]:
    print(f"\n## Show {show.name!r}: {show.n_drones} drones, {show.duration:g} s")
    out: dict[str, ShowSimulation | str] = {}
    for mode in MODES:
        t0 = time.perf_counter()
        try:
            # the one builder: the same desired motion in every mode, the command of that mode
            choreo = sc.plan_show(dataclasses.replace(show, sync_mode=mode), sync_response=response,
                                  command_limits=limits)
            out[mode] = simulate_show(choreo, variation=variation, seed=seed, delay=delay, settle=settle,
                                      response_source=response.source)
            print(f"  sync {mode}: {time.perf_counter() - t0:.1f} s")
        except ChoreoError as exc:
            out[mode] = f"{type(exc).__name__}: {exc}"
            print(f"  sync {mode}: FAILED: {out[mode]}")
    return out


def print_show(runs: dict[str, ShowSimulation | str]) -> dict[str, Any]:
    sims = {m: s for m, s in runs.items() if isinstance(s, ShowSimulation)}
    groups = ("primitives", "primitives_settled", "transitions", "show")
    print("\nRMS of ||actual - desired|| (m); desired = the sync-none show; in brackets the reduction vs none")
    print(f"{'sync':>11} " + " ".join(f"{g:>22}" for g in groups) + f" {'max (show)':>11} {'min sep (sampled)':>24}")
    base = sims.get("none")
    summary: dict[str, Any] = {}
    for m, s in sims.items():
        cells = []
        for g in groups:
            red = base.rms[g] / s.rms[g] if base is not None and s.rms[g] > 0 else float("nan")
            cells.append(f"{s.rms[g]:11.4f} [{red:6.2f}x]" if m != "none" else f"{s.rms[g]:11.4f}          ")
        sep = s.min_separation
        n_drones = s.desired_choreography.n_drones
        pair = "-".join(drone_name(d, n_drones) for d in sep.drones)
        print(f"{m:>11} " + " ".join(f"{c:>22}" for c in cells) + f" {s.max['show']:11.3f} "
              f"{sep.value:7.3f} ({pair} {sep.time:6.2f} s)")
        summary[m] = {"rms": s.rms, "max": s.max, "min_separation": s.min_separation.to_dict(n_drones),
                      "reduction": {g: (base.rms[g] / s.rms[g]) if base is not None else None for g in groups}}
    print("\nRMS per segment (m):")
    names = [seg for seg in next(iter(sims.values())).segments] if sims else []
    print(f"{'segment':>14} {'kind':>10} " + " ".join(f"{m:>11}" for m in sims))
    for k, seg in enumerate(names):
        print(f"{seg.name:>14} {seg.kind:>10} " + " ".join(f"{s.segments[k].rms:11.4f}" for s in sims.values()))
    if sims:
        print("\nAmplitude (%) / phase (deg) error per primitive, frequency and axis: mean over drones [worst]")
        print(f"{'primitive':>10} {'f Hz':>5} {'ax':>2} {'n':>3} " + " ".join(f"{m:>28}" for m in sims))
        first = next(iter(sims.values()))
        for k, p in enumerate(first.phasors):
            cells = []
            for s in sims.values():
                q = s.phasors[k]
                cells.append(f"{100 * q.amplitude_error_mean:+6.1f}[{100 * q.amplitude_error_max:5.1f}] "
                             f"{q.phase_error_deg_mean:+6.1f}[{q.phase_error_deg_max:5.1f}]")
            print(f"{p.primitive:>10} {p.frequency_hz:5.3f} {p.axis:>2} {p.drones:>3} "
                  + " ".join(f"{c:>28}" for c in cells))
    for m, run in runs.items():
        if isinstance(run, str):
            summary[m] = {"error": run}
    if base is not None:
        verdicts = []
        for m in ("primitives", "full"):
            if m in sims:
                r = base.rms["primitives"] / sims[m].rms["primitives"]
                verdicts.append(f"primitives RMS reduced {r:.2f}x with sync {m} (target >= {TARGET_PRIMITIVES:g}x: "
                                f"{'met' if r >= TARGET_PRIMITIVES else 'MISSED'})")
        if "full" in sims:
            r = base.rms["show"] / sims["full"].rms["show"]
            verdicts.append(f"whole-show RMS reduced {r:.2f}x with sync full (target >= {TARGET_SHOW:g}x: "
                            f"{'met' if r >= TARGET_SHOW else 'MISSED'})")
        print("\n" + "\n".join(verdicts))
    bias = {m: float(np.sqrt(np.mean(np.sum(s.error.mean(axis=0) ** 2, axis=-1)))) for m, s in sims.items()}
    print("RMS over drones of each drone's mean error vector over the show (includes the steady offsets that no "
          "compensation removes, mostly z from the mass / thrust variation): "
          + ", ".join(f"{m} {v:.4f} m" for m, v in bias.items()))
    run0 = next(iter(sims.values()), None)
    if run0 is not None and "desired_min_separation" in run0.metadata:
        d = run0.metadata["desired_min_separation"]
        print(f"min separation of the desired motion, same 100 Hz sampling: {d['value']:.3f} "
              f"(drones {d['drones'][0]}-{d['drones'][1]} at {d['time']:.2f} s)")
    summary["bias"] = bias
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, default=8, help="held-out drones in the sweep (default 8)")
    parser.add_argument("--variation", type=float, default=0.1, help="parameter variation, fraction (default 0.1)")
    parser.add_argument("--seed", type=int, default=1, help="parameter draw of the held-out drones (default 1)")
    parser.add_argument("--delay", type=float, default=0.02, help="setpoint delay, s (default 0.02)")
    parser.add_argument("--frequencies", type=float, nargs="+",
                        default=[0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2])
    parser.add_argument("--axes", default="xz", help="sweep axes (default xz, as in the paper; y = x in the model)")
    parser.add_argument("--band", type=float, nargs=2, default=[0.2, 1.2], help="band of the sweep targets, Hz")
    parser.add_argument("--settle", type=float, default=2.0, help="settle time before fitting, s (sweep)")
    parser.add_argument("--show", default=None, help="show file (default: the built-in paper_performance)")
    parser.add_argument("--amplitude-scale", type=float, default=1.0, help="scale of the show's wave amplitudes")
    parser.add_argument("--box-margin", type=float, default=0.1, help="box growth for the relaxed limits, m")
    parser.add_argument("--no-check", action="store_true", help="do not check compensated references feasible")
    parser.add_argument("--identify", action="store_true", help="identify on the nominal drone instead of the "
                        "built-in response (identical by construction)")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-show", action="store_true")
    parser.add_argument("--skip-rehearsals", action="store_true")
    parser.add_argument("--rehearsals", type=int, default=2, help="rehearsals per loop (default 2)")
    parser.add_argument("--noise", type=float, default=0.001, help="measurement noise of the logs, m (default 0.001)")
    parser.add_argument("--flown", type=int, default=4, help="flown-check runs of the rehearsed show (default 4)")
    parser.add_argument("--quick", action="store_true", help="sweep 0.2/0.5/0.8/1.2 Hz on x only")
    parser.add_argument("--json", type=Path, default=None, help="write all figures to this JSON file")
    parser.add_argument("--report", type=Path, default=None, help="write the show tracking report (JSON, "
                        "Markdown, PNG) into this directory (replacing earlier report files)")
    args = parser.parse_args()
    t_all = time.perf_counter()

    if args.identify:
        t0 = time.perf_counter()
        response = identify(frequencies_hz=np.round(np.arange(0.1, 2.01, 0.1), 10), simulator=simulate,
                            setpoints="position")
        print(f"identified on the nominal drone in {time.perf_counter() - t0:.1f} s: {response.source}")
    else:
        response = default_response(setpoints="position")
        print(f"sweep response: built-in default_response(setpoints='position') = {response.source}")
    show_response = default_response(setpoints="full")  # shows fly full feed-forward, as their exports do
    print(f"held-out drones: +/-{100 * args.variation:g} % parameter variation (seed {args.seed}), "
          f"{1e3 * args.delay:g} ms delay; the sweep flies position-only setpoints, shows full feed-forward")
    report: dict[str, Any] = {"response": response.source, "variation": args.variation, "seed": args.seed,
                              "delay": args.delay}

    if not args.skip_sweep:
        freqs = np.array([0.2, 0.5, 0.8, 1.2] if args.quick else sorted(args.frequencies), dtype=float)
        axes = "x" if args.quick else args.axes
        res = run_sweep(response, freqs=freqs, axes=axes, n_drones=args.drones, variation=args.variation,
                        seed=args.seed, delay=args.delay, settle=args.settle)
        worst = print_sweep(res, (args.band[0], args.band[1]))
        report["sweep"] = {"frequencies_hz": freqs.tolist(), "axes": axes, "band_hz": args.band,
                           "seconds": res["seconds"], "bandwidth_hz_full": res["bandwidth_hz_full"],
                           "modes": {m: {"rows": v["rows"], "wall_s": v["wall_s"],
                                         "parameter_scale": v["parameter_scale"]} for m, v in res["modes"].items()},
                           "largest_in_band": worst, "targets": {"amplitude": TARGET_AMP,
                                                                 "phase_deg": TARGET_PHASE_DEG}}

    if not args.skip_show:
        show = bench_show(args.show, args.amplitude_scale)
        limits = show.limits.command_envelope(margin=args.box_margin)
        if args.no_check:  # an envelope nothing leaves
            limits = show.limits.command_envelope(max_velocity=1e6, max_acceleration=1e9, margin=1e3)
        print(f"\ncommands checked against: {'nothing (--no-check)' if args.no_check else limits}")
        runs = run_show(show, show_response, limits=limits, variation=args.variation, seed=args.seed, delay=args.delay,
                        settle=1.0)
        report["show"] = {"name": show.name, "amplitude_scale": args.amplitude_scale, "checked": not args.no_check,
                          "limits": str(limits), **print_show(runs)}
        sims = [s for s in runs.values() if isinstance(s, ShowSimulation)]
        if args.report is not None and sims:
            paths = write_tracking_report(sims, args.report, overwrite=True)
            print("report: " + ", ".join(str(p) for p in paths))
    if not args.skip_rehearsals:
        band = (args.band[0], args.band[1])
        freqs = np.array([0.2, 0.5, 0.8, 1.2] if args.quick else sorted(args.frequencies), dtype=float)
        axes = "x" if args.quick else args.axes
        fleet = show_response
        log_dir = Path(tempfile.mkdtemp(prefix="swarmchoreo-rehearsals-"))
        report["rehearsals"] = {"response": fleet.source, "logs": str(log_dir)}
        for label, delay, targets in (("closed loop as identified (20 ms)", args.delay, TARGET_REHEARSED),
                                      ("closed loop unlike the fleet response (40 ms)", 0.04,
                                       TARGET_REHEARSED_OTHER_LOOP)):
            res = rehearse_sweep(fleet, freqs=freqs, axes=axes, n_drones=args.drones, variation=args.variation,
                                 seed=args.seed, delay=delay, settle=args.settle, rehearsals=args.rehearsals,
                                 noise=args.noise, band=band, log_dir=log_dir)
            res["targets_met"] = print_rehearsed_sweep(label, res, band, targets)
            report["rehearsals"][f"sweep_{round(1e3 * delay)}ms"] = res
        if not args.skip_show:
            show = bench_show(args.show, args.amplitude_scale)
            t0 = time.perf_counter()
            res = rehearse_show(show, fleet, variation=args.variation, seed=args.seed, delay=args.delay,
                                rehearsals=args.rehearsals, noise=args.noise, log_dir=log_dir,
                                flown_runs=args.flown)
            print(f"\n## Rehearsals of the show {show.name!r} (sync full, one simulated fleet: +/-"
                  f"{100 * args.variation:g} %, seed {args.seed}; logs with {1e3 * args.noise:g} mm noise; "
                  f"{time.perf_counter() - t0:.0f} s)")
            print(f"{'rehearsals':>10} {'RMS show':>9} {'RMS prims':>9} {'worst drone RMS':>17} "
                  f"{'min sep (sampled)':>18}")
            for it in res["iterations"]:
                print(f"{it['rehearsals']:>10} {100 * it['rms_show']:7.2f}cm {100 * it['rms_primitives']:7.2f}cm "
                      f"{100 * it['worst_drone_rms']:8.2f}cm {it['worst_drone']:>6} "
                      f"{it['min_separation_sampled']:18.3f}")
            last = res["iterations"][-1]
            ok = last["rms_show"] <= TARGET_REHEARSED_SHOW_RMS
            print(f"whole-show RMS after {last['rehearsals']} rehearsals (flown, measured): "
                  f"{100 * last['rms_show']:.2f} cm (target <= {100 * TARGET_REHEARSED_SHOW_RMS:g} cm: "
                  f"{'met' if ok else 'MISSED'})")
            if res["flown"] is not None:
                f = res["flown"]
                print(f"flown check of the rehearsed plan ({len(f['runs'])} runs of +/-10 % drones, 10-40 ms delays, "
                      f"measured): min separation {f['min_separation']:.3f} (target >= 1.0 in every run: "
                      f"{'met' if f['min_separation'] >= 1.0 else 'MISSED'})")
            report["rehearsals"]["show"] = res
    report["wall_s"] = time.perf_counter() - t_all
    print(f"\ntotal wall time {report['wall_s']:.1f} s")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2, default=float) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
