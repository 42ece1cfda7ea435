"""The tracking report of simulated flights (:class:`~swarmchoreo.sim.ShowSimulation`): Markdown
tables, the paper's Fig. 7 style figure (desired, commanded, actual) and the error over time, and
:func:`write_tracking_report`, which writes them (``tracking.json``, ``tracking.md``, PNGs).

Names (the show's, its segments' and primitives') are free text from the show file: the markdown
escapes them (:func:`~swarmchoreo.core.text.markdown_text`) and the figures draw them as plain text
(no mathtext).
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from swarmchoreo.core.errors import SimulationError
from swarmchoreo.core.files import write_bytes_atomic, write_text_atomic
from swarmchoreo.core.text import markdown_text
from swarmchoreo.core.types import drone_name
from swarmchoreo.sim.tracking import GROUPS, ShowSimulation

AXES = "xyz"


def _fmt(v: float, digits: int = 4) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"


def _md(value: Any) -> str:
    """``value`` for the markdown: a number as it prints, anything else escaped as text."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    return markdown_text(str(value))


def tracking_markdown(sims: Sequence[ShowSimulation]) -> str:
    """Markdown tables for one or more :class:`ShowSimulation` of the same show (e.g. one per mode);
    every name and text value is escaped (:func:`~swarmchoreo.core.text.markdown_text`)."""
    lines = [f"# Tracking: {_md(sims[0].name)}", ""]
    s0 = sims[0]
    md = s0.metadata
    n = s0.desired_choreography.n_drones
    lines += [
        f"Drones flown: {s0.drones.size}; setpoints {_md(md.get('setpoints'))}; delay {_md(md.get('delay'))} s; "
        f"parameter variation +/-{100 * float(md.get('variation', 0)):g} % (seed {_md(md.get('seed'))}); response: "
        f"{_md(md.get('response'))}. Error = ||actual - desired|| (m), desired = the planned desired motion. "
        "Separation: simulated positions sampled at 100 Hz, ellipsoid units (desired motion, same sampling: "
        f"{_fmt(float(md.get('desired_min_separation', {}).get('value', float('nan'))), 3)}).", "",
        "## RMS tracking error (m)", "",
        "| sync | primitives | primitives (settled) | transitions | whole show | max (show) | min separation |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in sims:
        sep = s.min_separation
        lines.append(
            f"| {_md(s.sync)} | {_fmt(s.rms['primitives'])} | {_fmt(s.rms['primitives_settled'])} | "
            f"{_fmt(s.rms['transitions'])} | {_fmt(s.rms['show'])} | {_fmt(s.max['show'])} | "
            f"{_fmt(sep.value, 3)} ({drone_name(sep.drones[0], n)}-{drone_name(sep.drones[1], n)} "
            f"at {sep.time:.2f} s) |"
        )
    base = next((s for s in sims if s.sync == "none"), None)
    if base is not None and len(sims) > 1:
        lines += ["", "Reduction against sync none (ratio of RMS):", "",
                  "| sync | primitives | primitives (settled) | transitions | whole show |",
                  "| --- | --- | --- | --- | --- |"]
        for s in sims:
            if s is base:
                continue
            cells = [_fmt(base.rms[g] / s.rms[g], 3) if s.rms[g] > 0 else "n/a" for g in GROUPS]
            lines.append(f"| {_md(s.sync)} | " + " | ".join(cells) + " |")
    lines += ["", "## RMS per segment (m)", "", "| segment | kind | " + " | ".join(_md(s.sync) for s in sims) + " |",
              "| --- | --- | " + " | ".join("---" for _ in sims) + " |"]
    for k, seg in enumerate(s0.segments):
        lines.append(f"| {_md(seg.name)} | {_md(seg.kind)} | " + " | ".join(_fmt(s.segments[k].rms) for s in sims)
                     + " |")
    lines += ["", "## Amplitude / phase error per primitive, frequency and axis", "",
              "Signed mean over drones (max |.| in brackets); amplitude error in %, phase error in degrees.", "",
              "| primitive | f (Hz) | axis | drones | "
              + " | ".join(f"{_md(s.sync)} amp | {_md(s.sync)} phase" for s in sims)
              + " |", "| --- | --- | --- | --- | " + " | ".join("--- | ---" for _ in sims) + " |"]
    for k, p in enumerate(s0.phasors):
        cells = []
        for s in sims:
            q = s.phasors[k] if k < len(s.phasors) else None
            if q is None:
                cells.append("n/a | n/a")
            else:
                cells.append(f"{100 * q.amplitude_error_mean:+.1f} ({100 * q.amplitude_error_max:.1f}) | "
                             f"{q.phase_error_deg_mean:+.1f} ({q.phase_error_deg_max:.1f})")
        lines.append(f"| {_md(p.primitive)} | {p.frequency_hz:.3g} | {_md(p.axis)} | {p.drones} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _png(fig: Any) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def _pick_primitive(sim: ShowSimulation, primitive: str | None) -> Any:
    segs = [s for s in sim.desired_choreography.segments if s.kind == "primitive"]
    if not segs:
        raise SimulationError("the show has no primitive to plot")
    if primitive is not None:
        for s in segs:
            if s.name == primitive:
                return s
        raise SimulationError(f"no primitive named {primitive!r}; primitives: {', '.join(s.name for s in segs)}")
    return segs[0]


def figure_primitive(sim: ShowSimulation, *, baseline: ShowSimulation | None = None, primitive: str | None = None,
                     axis: str | int | None = None, n_drones: int = 3) -> Any:
    """Matplotlib Figure like the paper's Fig. 7 over one primitive and axis for a few drones:
    desired (yellow), commanded reference (green), actual with ``sim``'s sync (blue) and, with
    ``baseline`` (a sync-none run of the same drones and times; ignored otherwise), the actual motion
    without compensation (red)."""
    seg = _pick_primitive(sim, primitive)
    m = (sim.t >= seg.start) & (sim.t <= seg.end)
    amp = np.ptp(sim.desired[m], axis=0)  # (K, 3)
    if axis is None:
        i = int(np.argmax(amp.max(axis=0)))
    else:
        i = AXES.index(axis) if isinstance(axis, str) else int(axis)
    order = np.argsort(-amp[:, i], kind="stable")[: max(1, n_drones)]
    same_flight = (baseline is not None and baseline.t.shape == sim.t.shape
                   and np.array_equal(baseline.drones, sim.drones))
    fig = Figure(figsize=(8, 2.2 * order.size + 0.6), layout="constrained")
    axs = fig.subplots(order.size, 1, sharex=True, squeeze=False)[:, 0]
    for ax, k in zip(axs, order, strict=True):
        tt = sim.t[m]
        ax.plot(tt, sim.desired[m, k, i], color="#e6b800", lw=2.2, label="desired")
        if sim.sync != "none":
            ax.plot(tt, sim.commanded[m, k, i], color="#2ca02c", lw=1.2, label="compensated reference")
        if same_flight:
            assert baseline is not None
            ax.plot(baseline.t[m], baseline.actual[m, k, i], color="#d62728", lw=1.2, label="actual, no sync")
        ax.plot(tt, sim.actual[m, k, i], color="#1f77b4", lw=1.4, label=f"actual, sync {sim.sync}")
        ax.set_ylabel(f"{drone_name(int(sim.drones[k]), sim.desired_choreography.n_drones)}: {AXES[i]} (m)")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=8, ncol=2)
    axs[-1].set_xlabel("show time (s)")
    fig.suptitle(f"{sim.name}: primitive {seg.name!r}, axis {AXES[i]} (sync {sim.sync})", parse_math=False)
    return fig


def figure_error(sims: Sequence[ShowSimulation]) -> Any:
    """Matplotlib Figure: RMS over drones of ``||actual - desired||`` against time for each run, with
    the segments shaded (primitives light, transitions white)."""
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    ax = fig.subplots()
    for seg in sims[0].desired_choreography.segments:
        if seg.kind == "primitive":
            ax.axvspan(seg.start, seg.end, color="#dddddd", alpha=0.6, lw=0)
            ax.text(0.5 * (seg.start + seg.end), 1.0, seg.name, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=7, parse_math=False)
    for s in sims:
        ax.plot(s.t, np.sqrt(np.mean(s.error_norm**2, axis=1)), lw=1.2,
                label=f"sync {s.sync} (show RMS {s.rms['show']:.3g} m)")
    ax.set_xlabel("show time (s)")
    ax.set_ylabel("RMS over drones of ||actual - desired|| (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def write_tracking_report(
    sim: ShowSimulation | Sequence[ShowSimulation],
    out_dir: str | Path,
    *,
    baseline: ShowSimulation | None = None,
    primitive: str | None = None,
    axis: str | int | None = None,
    n_drones: int = 3,
    overwrite: bool = False,
) -> list[Path]:
    """Write ``tracking.json``, ``tracking.md``, ``tracking_primitive.png`` (Fig. 7 style, for the
    compensated run if any: desired, commanded, actual, and the sync-none actual when available) and
    ``tracking_error.png`` (error over time with segment bands) into ``out_dir`` (created if missing).
    ``sim`` is one run or several of the same show (e.g. none / primitives / full). Files are written
    atomically; existing ones are replaced only with ``overwrite``. Returns the paths."""
    sims = [sim] if isinstance(sim, ShowSimulation) else list(sim)
    if not sims:
        raise SimulationError("write_tracking_report needs at least one ShowSimulation")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = baseline if baseline is not None else next((s for s in sims if s.sync == "none"), None)
    shown = next((s for s in reversed(sims) if s.sync != "none"), sims[-1])
    doc = {"runs": [s.to_dict() for s in sims]}
    paths = [
        write_text_atomic(out / "tracking.json", json.dumps(doc, indent=2, allow_nan=False) + "\n",
                          overwrite=overwrite),
        write_text_atomic(out / "tracking.md", tracking_markdown(sims), overwrite=overwrite),
        write_bytes_atomic(out / "tracking_primitive.png",
                           _png(figure_primitive(shown, baseline=base if base is not shown else None,
                                                 primitive=primitive, axis=axis, n_drones=n_drones)),
                           overwrite=overwrite),
        write_bytes_atomic(out / "tracking_error.png", _png(figure_error(sims)), overwrite=overwrite),
    ]
    return [Path(p) for p in paths]


__all__ = ["figure_error", "figure_primitive", "tracking_markdown", "write_tracking_report"]
