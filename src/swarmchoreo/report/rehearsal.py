"""The rehearsal report: what a rehearsal log showed of each drone and what the learning step changed.

:func:`write_rehearsal_report` writes, into a plan directory being made by ``swarmchoreo rehearse``,

* ``rehearsal.md`` and ``rehearsal.json``: per drone the RMS tracking error in the log (flown,
  measured), the worst amplitude and phase error against the desired motion over the bands the
  log excites well and the steady error of its airborne flight (before: measured on the log;
  after: predicted by the update law, not yet flown), the bands used and the axes the log did not
  excite;
* ``figures/response-<drone>.png``: each drone's Bode plot (log frequency axis, gain in dB, phase in
  degrees, one colour per axis, the drone's name in the title): its learned response, the
  response it was commanded with (dashed) and the log's estimates (hollow markers).

The log's path and the drone names are text from outside: the markdown escapes them
(:func:`~swarmchoreo.core.text.markdown_text`) and ``<drone>`` in a file name is the name's
:func:`~swarmchoreo.core.text.slug`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from swarmchoreo.choreography.rehearsal import Rehearsal
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.text import markdown_text, slug
from swarmchoreo.report.plots import plot_bode

BAND_HZ = (0.2, 1.2)
"""The band of the per-drone table's worst figures (Hz)."""


def rehearsal_dict(rehearsal: Rehearsal) -> dict[str, Any]:
    """The rehearsal as JSON data (the figures of the report)."""
    drones = []
    for upd, trk in zip(rehearsal.step.drones, rehearsal.tracking, strict=True):
        amp_b, ph_b = upd.worst(band_hz=BAND_HZ)
        amp_a, ph_a = upd.worst(band_hz=BAND_HZ, after=True)
        drones.append({
            "drone": upd.drone,
            "rms_error_m": trk.rms_error,
            "command_rms_m": trk.command_rms,
            "worst_amplitude_error": {"before": amp_b, "after_predicted": amp_a},
            "worst_phase_error_deg": {"before": ph_b, "after_predicted": ph_a},
            "steady_error_m": {"before": list(upd.steady_before), "after_predicted": list(upd.steady_after)},
            "offset_m": list(rehearsal.step.responses.offset(upd.drone)),
            "unexcited_axes": list(upd.unexcited),
            "bands": [{"axis": "xyz"[b.axis], "frequency_hz": b.frequency_hz, "weight": b.weight,
                       "rel_error": b.rel_error if math.isfinite(b.rel_error) else None,
                       "amplitude_error": list(b.amplitude_error), "phase_error_deg": list(b.phase_error_deg)}
                      for b in upd.bands],
        })
    return {
        "log": rehearsal.log,
        "clock_offset_s": rehearsal.offset,
        "learning_gain": rehearsal.step.gain,
        "band_hz": list(BAND_HZ),
        "units": {"rms_error_m": "flown (the log), measured: RMS of measured - desired over the show",
                  "before": "measured on the log, against the desired motion",
                  "after_predicted": "predicted by the update law E_k (1 - gain w); flown only at the next rehearsal"},
        "drones": drones,
    }


def rehearsal_markdown(rehearsal: Rehearsal, figures: dict[str, str]) -> str:
    """``rehearsal.md``: the per-drone before/after table and the Bode plots (``figures``: drone name ->
    image path relative to the report); the log's path and the drone names escaped."""
    lo, hi = BAND_HZ
    lines = [
        "# Rehearsal",
        "",
        f"Learned from {markdown_text(rehearsal.log)} (log time = show time {rehearsal.offset:+.3f} s), learning gain "
        f"{rehearsal.step.gain:g}. Before: measured on the log against the desired motion (flown). After: what the "
        "update law predicts for the next flight (predicted, not flown); fly again and rehearse to measure it.",
        "",
        f"| drone | RMS error (flown, measured) | worst amplitude error {lo:g}-{hi:g} Hz before / after "
        "| worst phase error before / after | steady z error before / after | bands used | not excited |",
        "|---|---|---|---|---|---|---|",
    ]
    for upd, trk in zip(rehearsal.step.drones, rehearsal.tracking, strict=True):
        amp_b, ph_b = upd.worst(band_hz=BAND_HZ)
        amp_a, ph_a = upd.worst(band_hz=BAND_HZ, after=True)
        used = sum(1 for b in upd.bands if b.weight > 0)
        unexcited = markdown_text(", ".join(upd.unexcited)) or "-"
        lines.append(f"| {markdown_text(upd.drone)} | {100 * trk.rms_error:.2f} cm | {100 * amp_b:.2f} % / "
                     f"{100 * amp_a:.2f} % | {ph_b:.2f} deg / {ph_a:.2f} deg | {100 * upd.steady_before[2]:+.2f} cm / "
                     f"{100 * upd.steady_after[2]:+.2f} cm | {used} | {unexcited} |")
    lines += ["", "## Responses", ""]
    for drone, rel in figures.items():
        lines.append(f"![{markdown_text(drone)}]({rel})")
    return "\n".join(lines) + "\n"


def write_rehearsal_report(rehearsal: Rehearsal, directory: str | Path) -> list[Path]:
    """Write the report (module docstring) into ``directory``; returns the files written."""
    d = Path(directory)
    (d / "figures").mkdir(parents=True, exist_ok=True)
    figures: dict[str, str] = {}
    written: list[Path] = []
    previous = rehearsal.previous
    for est in rehearsal.identified:
        rel = f"figures/response-{slug(est.drone, default='drone')}.png"
        written.append(plot_bode(rehearsal.step.responses.for_drone(est.drone), d / rel, model=False,
                                 title=f"{est.drone}: closed-loop response learned from the rehearsal",
                                 compare=previous.for_drone(est.drone), compare_label="commanded with",
                                 estimates=est.axes))
        figures[est.drone] = rel
    (d / "rehearsal.json").write_text(dumps(rehearsal_dict(rehearsal), indent=2) + "\n", encoding="utf-8")
    (d / "rehearsal.md").write_text(rehearsal_markdown(rehearsal, figures), encoding="utf-8")
    return [d / "rehearsal.md", d / "rehearsal.json", *written]
