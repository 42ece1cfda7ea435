"""A planned show on disk: the directory ``swarmchoreo plan`` writes and later commands read.

Layout of a plan directory::

    manifest.json   what is here: show name, drones, duration, sync mode, safe flag, segments, files
    plan.npz        the choreography itself: per segment its kind, times, drone order and desired
                    trajectory (a motion primitive's coefficients or a transition's Bernstein control
                    points) and, with sync primitives, its command (``s<k>_command_*``); with sync
                    full the command is the deterministic inversion of the desired motion through
                    ``response.csv``, rebuilt on reading
    show.yaml       a copy of the show file it was planned from
    response.csv    the frequency response used for synchronization (sync modes other than none)
    safety.json     the independent safety proof (``safety.md`` is the human report)
    figures/        PNG figures

:func:`write_plan_data` stores a :class:`~swarmchoreo.choreography.Choreography` exactly (arrays are
saved bit for bit, so a reloaded plan evaluates identically) and :func:`read_plan` restores it.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.choreography import Choreography, PlannedSegment, with_full_sync
from swarmchoreo.core.errors import ChoreoError
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.planning.plan import TransitionPlan, TransitionReport
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.primitives.motion import MotionPrimitive

FORMAT = "swarmchoreo-plan"
VERSION = 1


class PlanFileError(ChoreoError, ValueError):
    """A plan directory is missing, incomplete or from an incompatible version."""


def plan_arrays(choreo: Choreography) -> bytes:
    """The ``plan.npz`` bytes of ``choreo`` (deterministic: same plan, same bytes)."""
    arrays: dict[str, np.ndarray] = {}
    lim = choreo.limits
    meta: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "name": choreo.name,
        "sync": choreo.sync,
        "limits": lim.to_dict(),
        "collision": list(choreo.collision.radii),
        "segments": [],
    }
    if choreo.home is not None:
        arrays["home"] = choreo.home
    for k, seg in enumerate(choreo.segments):
        entry: dict[str, Any] = {"name": seg.name, "kind": seg.kind, "start": seg.start, "end": seg.end}
        arrays[f"s{k}_order"] = seg.order
        entry.update(_store_trajectory(seg.trajectory, f"s{k}_", arrays))
        if seg.plan is not None:
            entry["plan"] = {"success": seg.plan.success, "reason": seg.plan.report.reason}
            arrays[f"s{k}_assignment"] = seg.plan.assignment
        if seg.command is not None:  # sync primitives: the command over this segment
            entry["command"] = _store_trajectory(seg.command, f"s{k}_command_", arrays)
        if seg.command_plan is not None:
            entry["command_plan"] = {"success": seg.command_plan.success, "reason": seg.command_plan.report.reason}
        meta["segments"].append(entry)
    arrays["meta"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _store_trajectory(traj: Any, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Put ``traj``'s arrays into ``arrays`` under ``prefix``; returns its metadata entry."""
    if isinstance(traj, MotionPrimitive):
        for field in ("points", "center", "sin_amplitudes", "cos_amplitudes", "frequencies"):
            arrays[f"{prefix}{field}"] = getattr(traj, field)
        return {"trajectory": "primitive", "primitive_name": traj.name, "window": [traj.start, traj.end]}
    arrays[f"{prefix}control_points"] = traj.control_points
    return {"trajectory": "bernstein", "window": [traj.start, traj.end]}


def _load_trajectory(entry: dict[str, Any], prefix: str, arrays: dict[str, np.ndarray]) -> Any:
    t0, t1 = entry["window"]
    if entry["trajectory"] == "primitive":
        return MotionPrimitive(
            arrays[f"{prefix}points"],
            center=arrays[f"{prefix}center"],
            sin_amplitudes=arrays[f"{prefix}sin_amplitudes"],
            cos_amplitudes=arrays[f"{prefix}cos_amplitudes"],
            frequencies=arrays[f"{prefix}frequencies"],
            start=t0,
            end=t1,
            name=entry["primitive_name"],
        )
    return BernsteinTrajectory(arrays[f"{prefix}control_points"], start=t0, end=t1)


def _load_plan(traj: Any, info: dict[str, Any], assignment: Any) -> TransitionPlan:
    ok, reason = bool(info["success"]), info["reason"]
    return TransitionPlan(traj, assignment=assignment, success=ok, report=TransitionReport(success=ok, reason=reason))


def read_plan(directory: str | Path, *, response: Any = None) -> Choreography:
    """Load the choreography of a plan directory (see the module docstring).

    With ``sync: full`` the compensated reference is rebuilt from ``response.csv`` (deterministic).
    Raises :class:`PlanFileError` when the directory is not a plan.
    """
    d = Path(directory)
    path = d / "plan.npz"
    if not d.is_dir():
        raise PlanFileError(f"{d}: no such plan directory (write one with `swarmchoreo plan SHOW -o {d}`)")
    if not path.is_file():
        raise PlanFileError(f"{d}: not a plan directory: plan.npz is missing (write one with `swarmchoreo plan`)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(arrays["meta"].tobytes().decode())
    except (OSError, ValueError, KeyError) as exc:
        raise PlanFileError(f"{path}: unreadable plan data ({exc})") from None
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise PlanFileError(f"{path}: not a version-{VERSION} swarmchoreo plan")
    limits = Limits(**meta["limits"])
    segments = []
    for k, entry in enumerate(meta["segments"]):
        traj = _load_trajectory(entry, f"s{k}_", arrays)
        assignment = arrays.get(f"s{k}_assignment")
        plan = None if "plan" not in entry else _load_plan(traj, entry["plan"], assignment)
        command = None if "command" not in entry else _load_trajectory(entry["command"], f"s{k}_command_", arrays)
        command_plan = None
        if "command_plan" in entry:  # the command keeps the desired motion's assignment
            command_plan = _load_plan(command, entry["command_plan"], assignment)
        order = np.asarray(arrays[f"s{k}_order"], dtype=np.intp)
        segments.append(
            PlannedSegment(entry["name"], entry["kind"], entry["start"], entry["end"], traj, order, plan, command,
                           command_plan)
        )
    full = meta["sync"] == "full"
    choreo = Choreography(
        segments,
        limits=limits,
        collision=Ellipsoid(meta["collision"]),
        name=meta["name"],
        home=arrays.get("home"),
        sync="none" if full else meta["sync"],
    )
    if full:
        from swarmchoreo.sync import FrequencyResponse

        resp = response if response is not None else FrequencyResponse.from_csv(d / "response.csv")
        choreo = with_full_sync(choreo, resp)
    return choreo


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The ``manifest.json`` of a plan directory."""
    path = Path(directory) / "manifest.json"
    try:
        return dict(json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        raise PlanFileError(f"{directory}: not a plan directory (manifest.json is missing)") from None
    except (OSError, ValueError) as exc:
        raise PlanFileError(f"{path}: unreadable ({exc})") from None


def write_plan(
    choreo: Choreography,
    out_dir: str | Path,
    *,
    report: Any,
    show_source: str | Path | None = None,
    response: Any = None,
    figures: Callable[[Choreography, Path, Any], dict[str, str]] | None = None,
    overwrite: bool = False,
    extra: Callable[[Path], None] | None = None,
) -> Path:
    """Write a plan directory (module docstring) atomically: everything appears at once, or nothing.

    ``report`` is the :class:`~swarmchoreo.choreography.proof.SafetyReport`; ``response`` the frequency response
    used by the sync mode (saved as ``response.csv``). ``figures(choreo, figures_dir, report)`` draws the
figures into ``figures/`` and returns {caption: path relative to the plan} (e.g.
:func:`swarmchoreo.report.figures.write_figures`; none without it). ``extra(tmp_dir)`` may add more files (exports,
    a viewer) before the directory appears. An existing ``out_dir`` is replaced only with
    ``overwrite`` and only if it is an earlier plan (it has a ``manifest.json``)."""
    from swarmchoreo.core.files import atomic_directory

    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        (tmp / "plan.npz").write_bytes(plan_arrays(choreo))
        files = ["plan.npz", "safety.json", "safety.md"]
        if show_source is not None:
            (tmp / "show.yaml").write_bytes(Path(show_source).read_bytes())
            files.append("show.yaml")
        if response is not None:
            response.to_csv(tmp / "response.csv")
            files.append("response.csv")
        captions = figures(choreo, tmp / "figures", report) if figures is not None else {}
        (tmp / "safety.json").write_text(report.to_json() + "\n", encoding="utf-8")
        (tmp / "safety.md").write_text(report.to_markdown(captions), encoding="utf-8")
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "name": choreo.name,
            "drones": choreo.n_drones,
            "duration": choreo.duration,
            "sync": choreo.sync,
            "safe": bool(report.safe),
            "min_separation": report.to_dict()["min_separation"],
            "segments": [{"name": s.name, "kind": s.kind, "start": s.start, "end": s.end} for s in choreo.segments],
            "files": sorted(files),
            "figures": captions,
        }
        if extra is not None:
            extra(tmp)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return Path(out_dir)
