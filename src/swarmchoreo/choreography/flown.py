"""What the swarm did when the command was flown: the records of the flown verification.

The proof (:mod:`swarmchoreo.choreography.proof`) certifies the DESIRED motion and the COMMAND; the
FLOWN motion is what closed-loop simulations of imperfect drones do with that command.
:func:`swarmchoreo.sim.fly_verification` flies a show ``K`` times (every drone with its own mass,
thrust and drag, every drone with its own setpoint delay) and returns a :class:`FlownCheck`; the
safety report carries it (:meth:`~swarmchoreo.choreography.proof.SafetyReport.with_flown`), and a
show whose flown separation falls below 1 in any run is not reported safe.

Every figure here is MEASURED on samples of simulated flights (not a bound): separations in
ellipsoid units of the show's collision radii over every pair at the simulation rate, box excursions
and tracking errors in metres against the desired motion. Drone ids are 0-based show ids; reports
name them ``cf01``..
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from swarmchoreo.core.jsonio import jsonable
from swarmchoreo.core.text import markdown_text
from swarmchoreo.core.types import drone_name


def viewer_link(t: float) -> str:
    """The link from a report in the plan directory to its viewer at show time ``t``."""
    return f"viewer.html#t={t:.3f}"


@dataclass(frozen=True)
class FlownSegment:
    """Tracking error ``||flown - desired||`` (m) over one segment of one run: RMS and max."""

    name: str
    kind: str
    rms: float
    max: float


@dataclass(frozen=True)
class FlownRun:
    """One simulated flight of the whole show.

    ``run`` (0-based) is its index (run ``k`` of a check with seed ``s`` drew its drones from
    ``SeedSequence(s, spawn_key=(k,))``); ``delay_range`` (s) the smallest and largest
    setpoint delay of its drones; ``min_separation`` the smallest flown separation over every pair and
    sample with its ``closest`` drones, ``time`` and the ``segment`` (name) and ``segment_kind`` it falls
    in; ``box_excursion`` (m, >= 0) the farthest any drone
    flew outside the flight box (``box_drone`` at ``box_time``; 0 inside); ``rms``/``max`` the
    tracking error over the whole show and ``segments`` per segment."""

    run: int
    delay_range: tuple[float, float]
    min_separation: float
    closest: tuple[int, int]
    time: float
    segment: str
    segment_kind: str
    box_excursion: float
    box_drone: int
    box_time: float
    rms: float
    max: float
    segments: tuple[FlownSegment, ...]

    def to_dict(self, n_drones: int) -> dict[str, Any]:
        return {
            "run": self.run + 1, "delay_range": list(self.delay_range),
            "min_separation": self.min_separation,
            "closest": [drone_name(d, n_drones) for d in self.closest], "closest_indices": list(self.closest),
            "time": self.time, "segment": self.segment, "segment_kind": self.segment_kind,
            "box_excursion": self.box_excursion, "box_drone": drone_name(self.box_drone, n_drones),
            "box_drone_index": self.box_drone,
            "box_time": self.box_time, "rms": self.rms, "max": self.max,
            "segments": [vars(s) for s in self.segments],
        }


@dataclass(frozen=True)
class FlownCheck:
    """The flown verification of a show: ``runs`` (:class:`FlownRun`), flown through the setpoint
    path ``setpoints`` with per-drone parameters scaled by up to ``variation`` (fraction) and per-drone
    setpoint delays drawn uniformly from ``delay_range`` (s), sampled at ``rate_hz``; ``baseline`` is
    the RMS tracking error (m) of the uncompensated desired motion flown by the drones of run 0
    (``None`` when not flown), the figure the compensation is compared with."""

    runs: tuple[FlownRun, ...]
    setpoints: str
    variation: float
    delay_range: tuple[float, float]
    rate_hz: float
    n_drones: int
    seed: int
    baseline_rms: float | None = None

    @property
    def worst(self) -> FlownRun:
        """The run with the smallest flown separation."""
        return min(self.runs, key=lambda r: r.min_separation)

    @property
    def min_separation(self) -> float:
        return self.worst.min_separation

    @property
    def safe(self) -> bool:
        """Every run keeps every pair at least 1 apart."""
        return all(r.min_separation >= 1.0 for r in self.runs)

    @property
    def rms(self) -> float:
        """The worst run's whole-show RMS tracking error (m)."""
        return max(r.rms for r in self.runs)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> FlownCheck:
        """Rebuild a check from :meth:`to_dict` (KeyError/TypeError/ValueError when malformed)."""
        runs = tuple(
            FlownRun(run=int(r["run"]) - 1, delay_range=(float(r["delay_range"][0]), float(r["delay_range"][1])),
                     min_separation=float(r["min_separation"]),
                     closest=(int(r["closest_indices"][0]), int(r["closest_indices"][1])), time=float(r["time"]),
                     segment=str(r["segment"]), segment_kind=str(r["segment_kind"]),
                     box_excursion=float(r["box_excursion"]), box_drone=int(r.get("box_drone_index", 0)),
                     box_time=float(r["box_time"]), rms=float(r["rms"]), max=float(r["max"]),
                     segments=tuple(FlownSegment(str(s["name"]), str(s["kind"]), float(s["rms"]), float(s["max"]))
                                    for s in r["segments"]))
            for r in doc["runs"]
        )
        if not runs:
            raise ValueError("no runs")
        base = doc.get("baseline_rms")
        return cls(runs=runs, setpoints=str(doc["setpoints"]), variation=float(doc["variation"]),
                   delay_range=(float(doc["delay_range"][0]), float(doc["delay_range"][1])),
                   rate_hz=float(doc["rate_hz"]), n_drones=int(doc["n_drones"]), seed=int(doc["seed"]),
                   baseline_rms=None if base is None else float(base))

    def describe_worst(self) -> str:
        w = self.worst
        i, j = w.closest
        return (f"flown separation {w.min_separation:.3f} ({drone_name(i, self.n_drones)} and "
                f"{drone_name(j, self.n_drones)} at t = {w.time:.2f} s, run {w.run + 1} of {len(self.runs)})")

    def to_dict(self) -> dict[str, Any]:
        return dict(jsonable({
            "runs": [r.to_dict(self.n_drones) for r in self.runs],
            "setpoints": self.setpoints, "variation": self.variation, "delay_range": list(self.delay_range),
            "rate_hz": self.rate_hz, "seed": self.seed, "n_drones": self.n_drones, "safe": self.safe,
            "min_separation": self.min_separation,
            "worst_run": self.worst.run, "rms": self.rms, "baseline_rms": self.baseline_rms,
            "units": "measured on simulated flights: separations in ellipsoid units (>= 1 separated), "
                     "errors and excursions in m",
        }))

    def markdown(self, accepted: bool = False) -> list[str]:
        """The report's section on the flown runs (markdown lines; segment names and the other text
        of the records escaped with :func:`~swarmchoreo.core.text.markdown_text`)."""
        n = self.n_drones
        verdict = ("every run keeps separation >= 1" if self.safe else
                   f"**separation below 1**: {self.describe_worst()}"
                   + (" — accepted by the user (--accept-flown)" if accepted else ""))
        lines = [
            f"## Flown ({len(self.runs)} simulated runs, measured)",
            "",
            f"The command flown in closed loop through {markdown_text(self.setpoints)} setpoints by drones whose mass, "
            f"thrust and drag are each scaled by up to ±{100 * self.variation:g} % and whose setpoint delays are drawn "
            f"from {1e3 * self.delay_range[0]:g}–{1e3 * self.delay_range[1]:g} ms, sampled at {self.rate_hz:g} Hz "
            f"(measured values, not bounds): {verdict}.",
            "",
        ]
        if self.baseline_rms is not None:
            lines += [f"Uncompensated (sync none) on the drones of run 1: RMS tracking error "
                      f"{100 * self.baseline_rms:.1f} cm over the whole show.", ""]
        lines += [
            "| run | min separation | drones | at t (s) | box excursion (m) | RMS error (cm) | max error (cm) |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in self.runs:
            i, j = r.closest
            lines.append(
                f"| {r.run + 1} | {r.min_separation:.3f} | {drone_name(i, n)}, {drone_name(j, n)} | "
                f"[{r.time:.2f}]({viewer_link(r.time)}) | "
                f"{r.box_excursion:.3f} | {100 * r.rms:.2f} | {100 * r.max:.1f} |"
            )
        w = self.worst
        if not self.safe and w.segment_kind == "primitive":
            need = 1.0 / max(w.min_separation, 1e-9) - 1.0
            lines += ["", f"The closest flown approach is in the primitive **{markdown_text(w.segment)}**, whose "
                          "spacing is the design's (transitions are planned with a tracking margin, primitives are "
                          f"flown as designed): space its drones about {100 * need:.0f} % farther apart, or slow it "
                          "down."]
        lines += ["", f"Tracking error per segment in run {w.run + 1} (the closest run):", "",
                  "| segment | kind | RMS (cm) | max (cm) |", "| --- | --- | --- | --- |"]
        lines += [f"| {markdown_text(s.name)} | {markdown_text(s.kind)} | {100 * s.rms:.2f} | {100 * s.max:.1f} |"
                  for s in w.segments]
        lines.append("")
        return lines


__all__ = ["FlownCheck", "FlownRun", "FlownSegment"]
