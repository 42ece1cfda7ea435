"""A planned show on disk: the directory ``swarmchoreo plan`` writes and later commands read.

Layout of a plan directory::

    manifest.json   what is here: format marker, show name, drones, duration, sync mode, the planner's
                    safe flag (informative only), segments, files, and the sha256 of the evidence files
    plan.npz        the choreography itself: per segment its kind, times, drone order and desired
                    trajectory (a motion primitive's coefficients or a transition's Bernstein control
                    points) and, with sync primitives, its command (``s<k>_command_*``); with sync
                    full the command is the deterministic inversion of the desired motion through
                    ``response.csv``, rebuilt on reading
    show.yaml       a copy of the show file it was planned from
    response.csv    the frequency response used for synchronization (sync modes other than none): one
                    response, or a response per drone and the fleet's (``ResponseSet``)
    music/<song>    a copy of the show's song, when it has ``music:`` (show.yaml is read with it)
    safety.json     the safety proof at planning time (``safety.md`` is the human report)
    figures/        PNG figures

:func:`plan_arrays` stores a :class:`~swarmchoreo.choreography.Choreography` exactly (arrays are
saved bit for bit, so a reloaded plan evaluates identically), :func:`write_plan` writes the
directory and :func:`read_plan` restores the choreography.

Plan files are evidence, not trust. :func:`read_plan` accepts a directory only when its files
belong together, and otherwise raises :class:`~swarmchoreo.core.errors.PlanMismatchError` (exit 3)
naming each difference:

- the sha256 of ``plan.npz``, ``show.yaml`` (and ``response.csv``, ``music/<song>``) equal those of the manifest
  (manifest key ``sha256``);
- the limits and collision radii stored in ``plan.npz`` equal those of ``show.yaml`` as loaded by
  :func:`~swarmchoreo.show.load_show`, and the returned choreography carries the show's;
- the segments (names, kinds, spans) equal the show's timeline and the manifest's, are contiguous,
  and every stored trajectory window covers its segment's span.

Malformed files (an unreadable, truncated or empty ``plan.npz``, missing keys, wrong shapes,
non-finite values, drone indices that are not a permutation of the drones) raise
:class:`~swarmchoreo.core.errors.PlanFileError` (exit 2) naming the file and the problem. The
safety verdict is never read from the manifest: callers prove the loaded choreography again with
:meth:`~swarmchoreo.choreography.Choreography.verify`.

Manifest format (``format: swarmchoreo-plan``, ``version: 2``, ``producer: swarmchoreo``): version 2
added the ``producer`` marker and the ``sha256`` table; version-1 plans are refused (plan again).
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from swarmchoreo.choreography import Choreography, PlannedSegment, with_full_sync
from swarmchoreo.choreography.flown import FlownCheck
from swarmchoreo.core.errors import ChoreoError, PlanFileError, PlanMismatchError
from swarmchoreo.core.files import MANIFEST, PRODUCER, atomic_directory, is_temporary
from swarmchoreo.core.inputs import (
    MAX_PLAN_ARRAYS_BYTES,
    MAX_PLAN_TEXT_BYTES,
    MAX_RESPONSE_BYTES,
    MAX_SHOW_BYTES,
    MAX_SONG_BYTES,
    read_input,
)
from swarmchoreo.core.jsonio import dumps
from swarmchoreo.core.limits import Ellipsoid, Limits
from swarmchoreo.core.types import SetpointPath, SyncMode
from swarmchoreo.planning.outcome import FailureReason
from swarmchoreo.planning.plan import TransitionPlan, TransitionReport
from swarmchoreo.planning.trajectory import BernsteinTrajectory
from swarmchoreo.primitives.motion import MotionPrimitive
from swarmchoreo.sync.compensate import CorrectionProfile

__all__ = [
    "FORMAT",
    "VERSION",
    "PlanFileError",
    "PlanMismatchError",
    "command_sha256",
    "plan_arrays",
    "plan_music_file",
    "read_manifest",
    "read_plan",
    "write_plan",
]

FORMAT = "swarmchoreo-plan"
VERSION = 2
EVIDENCE = ("plan.npz", "show.yaml", "response.csv", "safety.json")
"""The files whose sha256 the manifest records (``response.csv`` only when present; ``safety.json``
for its record of the flown runs, which no later command can re-derive without flying again)."""

REQUIRED_EVIDENCE = ("plan.npz", "show.yaml", "safety.json")
"""Evidence files every plan directory has: a manifest that does not record one is refused."""

MAX_MAGNITUDE = 1e6
"""Largest absolute value a stored float may have (m, rad/s, s): far beyond any flight, and small enough
that every derivative bound of the proof stays finite. A larger one is a malformed plan (exit 2)."""

MAX_CONTROL_POINTS = 64
"""Most Bernstein control points per drone a stored transition may have (degree 63; the planner writes
degree 14 to 22): more is a malformed plan (exit 2), not an overflow in the proof."""

SPAN_TOLERANCE = 1e-9
"""Largest gap (s) accepted between consecutive segments and between a window and its span."""



def sha256(data: bytes) -> str:
    """Hex sha256 of ``data`` (the manifest's ``sha256`` values)."""
    return hashlib.sha256(data).hexdigest()


def plan_arrays(choreo: Choreography, durations: dict[str, float] | None = None) -> bytes:
    """The ``plan.npz`` bytes of ``choreo`` (deterministic: same plan, same bytes). ``durations`` (s, by
    entry path) are the durations the planner chose for the show's entries (``duration: auto``):
    :func:`read_plan` applies them to ``show.yaml`` (:meth:`~swarmchoreo.show.Show.with_durations`)."""
    arrays: dict[str, np.ndarray] = {}
    lim = choreo.limits
    meta: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "name": choreo.name,
        "sync": choreo.sync,
        "setpoints": choreo.setpoints,
        "limits": lim.to_dict(),
        "collision": list(choreo.collision.radii),
        "segments": [],
    }
    if durations:
        meta["durations"] = {str(k): float(v) for k, v in sorted(durations.items())}
    if choreo.home is not None:
        arrays["home"] = choreo.home
    for k, seg in enumerate(choreo.segments):
        entry: dict[str, Any] = {"name": seg.name, "kind": seg.kind, "start": seg.start, "end": seg.end}
        arrays[f"s{k}_order"] = seg.order
        entry.update(_store_trajectory(seg.trajectory, f"s{k}_", arrays))
        if seg.plan is not None:
            entry["plan"] = _plan_entry(seg.plan)
            arrays[f"s{k}_assignment"] = seg.plan.assignment
        if seg.command is not None:  # sync primitives: the command over this segment
            entry["command"] = _store_trajectory(seg.command, f"s{k}_command_", arrays)
            if seg.kept < 1.0:  # the part of the correction it keeps
                entry["command"].update(kept=seg.kept, kept_limits=list(seg.kept_limits))
        if seg.command_plan is not None:
            entry["command_plan"] = _plan_entry(seg.command_plan)
        meta["segments"].append(entry)
    profile = getattr(choreo.reference, "correction", None)
    if profile is not None and not profile.full:  # sync full keeping part of the correction: rebuilt on reading
        meta["correction"] = {"kept": list(profile.kept), "limits": [list(v) for v in profile.limits],
                              "predicted_error": list(profile.predicted_error), "fade": profile.fade}
    arrays["meta"] = np.frombuffer(dumps(meta, indent=None, sort_keys=True).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def _plan_entry(plan: TransitionPlan) -> dict[str, Any]:
    """A plan's outcome as stored: success, the typed failure (its enum value) and its words."""
    failure = plan.report.failure
    return {
        "success": plan.success,
        "failure": None if failure is None else failure.value,
        "reason": plan.report.reason,
    }


def _store_trajectory(traj: Any, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Put ``traj``'s arrays into ``arrays`` under ``prefix``; returns its metadata entry."""
    if isinstance(traj, MotionPrimitive):
        for field in ("points", "center", "sin_amplitudes", "cos_amplitudes", "frequencies"):
            arrays[f"{prefix}{field}"] = getattr(traj, field)
        return {"trajectory": "primitive", "primitive_name": traj.name, "window": [traj.start, traj.end]}
    arrays[f"{prefix}control_points"] = traj.control_points
    return {"trajectory": "bernstein", "window": [traj.start, traj.end]}


# -- reading: malformed files are PlanFileError (exit 2) ------------------------------------------------
_UNREADABLE = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)


class _PlanData:
    """The arrays and metadata of one ``plan.npz``, each read through a check that names the file,
    the key and the problem."""

    def __init__(self, path: Path, data: bytes) -> None:
        self.path = path
        if not data:
            raise self.error("the file is empty")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                self.arrays = {k: npz[k] for k in npz.files}
        except _UNREADABLE as exc:
            raise self.error(f"not a readable plan archive (truncated or damaged?): {exc}") from None
        raw = self.arrays.get("meta")
        if raw is None:
            raise self.error("missing key 'meta'")
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise self.error("'meta' is not UTF-8 JSON bytes")
        try:
            meta = json.loads(raw.tobytes().decode("utf-8"))
        except ValueError as exc:
            raise self.error(f"'meta' is not valid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise self.error("'meta' is not a JSON object")
        self.meta: dict[str, Any] = meta

    def error(self, problem: str) -> PlanFileError:
        return PlanFileError(f"{self.path}: {problem} (plan the show again with `swarmchoreo plan`)")

    def field(self, obj: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str = "meta") -> Any:
        if not isinstance(obj, dict) or key not in obj:
            raise self.error(f"{where}: missing key {key!r}")
        value = obj[key]
        if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float, (int, float))):
            raise self.error(f"{where}.{key}: expected {_kind_name(kind)}, got {type(value).__name__}")
        return value

    def number(self, obj: dict[str, Any], key: str, where: str) -> float:
        value = float(self.field(obj, key, (int, float), where))
        if not math.isfinite(value):
            raise self.error(f"{where}.{key}: not a finite number ({value})")
        return value

    def array(self, key: str, shape: tuple[int | None, ...], *, integer: bool = False) -> np.ndarray:
        """The array ``key`` with the given shape (``None``: any length) of finite floats or integers."""
        if key not in self.arrays:
            raise self.error(f"missing key {key!r}")
        arr = self.arrays[key]
        want = "integer" if integer else "floating-point"
        if arr.dtype.kind not in (("i", "u") if integer else ("f", "i", "u")):
            raise self.error(f"{key}: expected {want} values, got dtype {arr.dtype}")
        if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)):
            text = ", ".join("*" if s is None else str(s) for s in shape)
            raise self.error(f"{key}: expected shape ({text}), got {arr.shape}")
        if not integer:
            arr = arr.astype(float)
            if not np.all(np.isfinite(arr)):
                raise self.error(f"{key}: contains non-finite values")
            if arr.size and float(np.max(np.abs(arr))) > MAX_MAGNITUDE:
                raise self.error(f"{key}: a value of {float(np.max(np.abs(arr))):.3g} is beyond {MAX_MAGNITUDE:g}, "
                                 "the largest a plan holds")
        return arr

    def permutation(self, key: str, n: int) -> np.ndarray:
        """The array ``key`` as drone indices: a permutation of ``0..n-1``."""
        arr = self.array(key, (n,), integer=True)
        bad = np.flatnonzero((arr < 0) | (arr >= n))
        if bad.size:
            k = int(bad[0])
            raise self.error(f"{key}: drone index {int(arr[k])} at position {k} is out of range 0..{n - 1}")
        counts = np.bincount(arr.astype(np.intp), minlength=n)
        if np.any(counts != 1):
            twice = int(np.flatnonzero(counts > 1)[0])
            raise self.error(
                f"{key}: not a permutation of the {n} drones (index {twice} appears {counts[twice]} times)"
            )
        return arr.astype(np.intp)


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {int: "a number", float: "a number", str: "a string", list: "a list", dict: "an object", bool: "true/false"}
    return " or ".join(dict.fromkeys(names.get(k, k.__name__) for k in kinds))


def _window(data: _PlanData, entry: dict[str, Any], where: str) -> tuple[float, float]:
    window = data.field(entry, "window", list, where)
    if len(window) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in window):
        raise data.error(f"{where}.window: expected [start, end], got {window!r}")
    t0, t1 = float(window[0]), float(window[1])
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise data.error(f"{where}.window: expected finite start < end, got {window!r}")
    return t0, t1


def _trajectory(data: _PlanData, entry: dict[str, Any], prefix: str, n: int | None, where: str) -> Any:
    """The trajectory stored under ``prefix`` (a motion primitive or Bernstein control points) of
    ``n`` drones (``None``: any number), every array checked."""
    t0, t1 = _window(data, entry, where)
    kind = data.field(entry, "trajectory", str, where)
    try:
        if kind == "primitive":
            points = data.array(f"{prefix}points", (n, 3))
            m = data.array(f"{prefix}frequencies", (None,)).shape[0]
            nk = points.shape[0]
            return MotionPrimitive(
                points,
                center=data.array(f"{prefix}center", (nk, 3)),
                sin_amplitudes=data.array(f"{prefix}sin_amplitudes", (m, nk, 3)),
                cos_amplitudes=data.array(f"{prefix}cos_amplitudes", (m, nk, 3)),
                frequencies=data.array(f"{prefix}frequencies", (m,)),
                start=t0,
                end=t1,
                name=data.field(entry, "primitive_name", str, where),
            )
        if kind == "bernstein":
            points = data.array(f"{prefix}control_points", (n, None, 3))
            if not 2 <= points.shape[1] <= MAX_CONTROL_POINTS:
                raise data.error(f"{prefix}control_points: {points.shape[1]} control points per drone; a plan holds "
                                 f"2 to {MAX_CONTROL_POINTS}")
            return BernsteinTrajectory(points, start=t0, end=t1)
    except PlanFileError:
        raise
    except ChoreoError as exc:
        raise data.error(f"{where}: {exc}") from None
    raise data.error(f"{where}.trajectory: unknown kind {kind!r} (primitive or bernstein)")


def _plan(data: _PlanData, entry: dict[str, Any], key: str, traj: Any, assignment: Any, where: str) -> TransitionPlan:
    info = data.field(entry, key, dict, where)
    ok = bool(data.field(info, "success", bool, f"{where}.{key}"))
    reason = data.field(info, "reason", (str, type(None)), f"{where}.{key}")
    failure = data.field(info, "failure", (str, type(None)), f"{where}.{key}")
    if failure is not None and failure not in {f.value for f in FailureReason}:
        raise data.error(f"{where}.{key}.failure: unknown failure {failure!r}")
    report = TransitionReport(success=ok, failure=None if failure is None else FailureReason(failure), reason=reason)
    return TransitionPlan(traj, assignment=assignment, success=ok, report=report)


def _segments(data: _PlanData) -> list[PlannedSegment]:
    entries = data.field(data.meta, "segments", list)
    if not entries:
        raise data.error("meta.segments: the plan has no segments")
    n: int | None = None
    segments = []
    for k, entry in enumerate(entries):
        where = f"meta.segments[{k}]"
        if not isinstance(entry, dict):
            raise data.error(f"{where}: expected an object")
        name = data.field(entry, "name", str, where)
        kind = data.field(entry, "kind", str, where)
        start, end = data.number(entry, "start", where), data.number(entry, "end", where)
        traj = _trajectory(data, entry, f"s{k}_", n, where)
        if n is None:
            n = int(traj.n_drones)
            if n < 1:
                raise data.error(f"{where}: the plan has no drones")
        order = data.permutation(f"s{k}_order", n)
        assignment = data.permutation(f"s{k}_assignment", n) if "plan" in entry else None
        plan = None if assignment is None else _plan(data, entry, "plan", traj, assignment, where)
        command = command_plan = None
        kept_info: tuple[float, tuple[str, ...]] = (1.0, ())
        if "command" in entry:  # sync primitives: the command over this segment
            info = data.field(entry, "command", dict, where)
            command = _trajectory(data, info, f"s{k}_command_", n, f"{where}.command")
            if "kept" in info:
                kept = data.number(info, "kept", f"{where}.command")
                why = data.field(info, "kept_limits", list, f"{where}.command")
                if not 0.0 <= kept <= 1.0 or not all(isinstance(v, str) for v in why):
                    raise data.error(f"{where}.command: kept must be in [0, 1] and kept_limits a list of names")
                kept_info = (kept, tuple(why))
        if "command_plan" in entry:  # the command keeps the desired motion's assignment
            if command is None or assignment is None:
                raise data.error(f"{where}.command_plan: needs a command and a plan")
            command_plan = _plan(data, entry, "command_plan", command, assignment, where)
        segments.append(PlannedSegment(name, kind, start, end, traj, order, plan, command, command_plan,
                                       kept=kept_info[0], kept_limits=kept_info[1]))
    return segments


def command_sha256(hashes: dict[str, str]) -> str:
    """The sha256 that binds a flown record to the command it flew: of the sha256 of ``plan.npz`` and of
    ``response.csv`` (empty without one) as a manifest records them (``hashes``), everything the
    command is built from (with sync full the command is the inversion of the desired motion through
    the response, rebuilt on reading)."""
    text = f"plan.npz {hashes.get('plan.npz', '')}\nresponse.csv {hashes.get('response.csv', '')}\n"
    return sha256(text.encode())


def recorded_flown(directory: str | Path) -> tuple[FlownCheck, bool] | None:
    """The flown runs recorded in a plan directory's ``safety.json`` and whether the user accepted a
    shortfall (``flown_accepted``), or ``None`` when the show was not flown. Read it after
    :func:`read_plan`, which checks the file against the manifest's sha256.

    The record is evidence of the command it flew only: its ``command_sha256`` must be
    :func:`command_sha256` of the manifest's hashes, else :class:`PlanMismatchError` (exit 3: these
    runs flew another command). The figures of the runs themselves cannot be re-derived without
    flying again; the exports say so in their manifests."""
    d = Path(directory)
    path = d / "safety.json"
    doc = _read_json(path, "the safety report with the flown runs")
    flown = doc.get("flown") if isinstance(doc, dict) else None
    if flown is None:
        return None
    try:
        check = FlownCheck.from_dict(flown)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise PlanFileError(f"{path}: field 'flown' is malformed ({exc!r})") from None
    expected = command_sha256(read_manifest(d)["sha256"])
    if flown.get("command_sha256") != expected:
        raise PlanMismatchError(
            f"{path}: the flown runs recorded here were not flown with this plan's command (flown.command_sha256 "
            "does not match plan.npz and response.csv); refusing them (plan the show again with `swarmchoreo plan`)",
            differences=("safety.json: flown.command_sha256 does not match the plan's command",),
        )
    return check, bool(doc.get("flown_accepted", False)) and not check.safe


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The ``manifest.json`` of a plan directory, checked to be one this version writes
    (:class:`PlanFileError` otherwise). Its ``safe`` flag is informative only: never trust it."""
    d = Path(directory)
    _check_directory(d)
    path = d / MANIFEST
    if not path.exists():
        raise PlanFileError(f"{d}: not a plan directory ({MANIFEST} is missing; write one with `swarmchoreo plan`)")
    doc = _read_json(path, "the plan's manifest")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("producer") != PRODUCER:
        raise PlanFileError(f"{path}: not the manifest of a swarmchoreo plan")
    if doc.get("version") != VERSION:
        raise PlanFileError(
            f"{path}: plan format version {doc.get('version')!r}, this swarmchoreo reads version {VERSION} "
            "(plan the show again with `swarmchoreo plan`)"
        )
    hashes = doc.get("sha256")
    if not isinstance(hashes, dict) or not all(isinstance(v, str) for v in hashes.values()):
        raise PlanFileError(f"{path}: missing or malformed 'sha256' table")
    return dict(doc)


def _check_directory(d: Path) -> None:
    if is_temporary(d):
        raise PlanFileError(f"{d}: a temporary directory of an interrupted or running write, not a plan")
    if not d.is_dir():
        raise PlanFileError(f"{d}: no such plan directory (write one with `swarmchoreo plan SHOW -o {d}`)")


_CAPS = {"plan.npz": MAX_PLAN_ARRAYS_BYTES, "response.csv": MAX_RESPONSE_BYTES, "show.yaml": MAX_SHOW_BYTES}


def _read_bytes(path: Path, what: str) -> bytes:
    """A plan file, through the one guarded reader (:func:`~swarmchoreo.core.inputs.read_input`: regular
    files only, a FIFO or device refused at once, each kind of file within its cap)."""
    if not path.exists():
        raise PlanFileError(f"{path}: missing ({what}; plan the show again with `swarmchoreo plan`)")
    cap = MAX_SONG_BYTES if path.parent.name == "music" else _CAPS.get(path.name, MAX_PLAN_TEXT_BYTES)
    try:
        return read_input(path, what=f"plan file ({what})", max_bytes=cap,
                          error=lambda text: PlanFileError(f"{text} (plan the show again with `swarmchoreo plan`)"))
    except OSError as exc:
        raise PlanFileError(f"{path}: unreadable ({exc.strerror or exc})") from None


def _read_json(path: Path, what: str) -> Any:
    try:
        return json.loads(_read_bytes(path, what).decode("utf-8"))
    except ValueError as exc:
        raise PlanFileError(f"{path}: unreadable ({exc})") from None


# -- reading: files that do not belong together are PlanMismatchError (exit 3) ---------------------------
def read_plan(directory: str | Path, *, response: Any = None) -> Choreography:
    """Load the choreography of a plan directory, checked as evidence (see the module docstring).

    The result carries the limits and collision radii of the directory's ``show.yaml``; with
    ``sync: full`` the compensated reference is rebuilt from ``response.csv`` (or ``response``, when
    given, instead). Raises :class:`PlanFileError` when the directory is not a readable plan and
    :class:`PlanMismatchError` when its files do not belong together. Prove it with ``verify()``.
    """
    from swarmchoreo.show import load_show

    d = Path(directory)
    manifest = read_manifest(d)
    npz_path = d / "plan.npz"
    blobs = {"plan.npz": _read_bytes(npz_path, "the choreography")}
    data = _PlanData(npz_path, blobs["plan.npz"])
    meta = data.meta
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise data.error(f"not a version-{VERSION} swarmchoreo plan")
    try:
        stored_limits = Limits(**data.field(meta, "limits", dict))
        stored_collision = Ellipsoid(data.field(meta, "collision", list))
    except (TypeError, ChoreoError) as exc:
        raise data.error(f"meta.limits / meta.collision: {exc}") from None
    name = data.field(meta, "name", str)
    sync = data.field(meta, "sync", str)
    if sync not in {m.value for m in SyncMode}:
        raise data.error(f"meta.sync: unknown sync mode {sync!r}")
    # plans written before the setpoint path was recorded were compensated for position setpoints
    setpoints = meta.get("setpoints", SetpointPath.POSITION.value)
    if setpoints not in {m.value for m in SetpointPath}:
        raise data.error(f"meta.setpoints: unknown setpoint path {setpoints!r}")
    segments = _segments(data)
    n = int(segments[0].order.shape[0])
    home = None
    if "home" in data.arrays:
        home = data.array("home", (n, 3))

    show_path = d / "show.yaml"
    blobs["show.yaml"] = _read_bytes(show_path, "the show file the plan was made from")
    song = plan_music_file(d)
    show = load_show(show_path, music_file=song)
    chosen = meta.get("durations")
    if chosen is not None:  # durations the planner chose (duration: auto), part of the plan
        numbers = isinstance(chosen, dict) and all(
            isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) for k, v in chosen.items())
        if not numbers:
            raise data.error("meta.durations: expected an object of entry paths and seconds")
        try:
            show = show.with_durations({k: float(v) for k, v in chosen.items()})
        except ChoreoError as exc:
            raise data.error(f"meta.durations: {exc}") from None
    if song is not None:
        blobs[f"music/{song.name}"] = _read_bytes(song, "the show's song")
    if (d / "response.csv").is_file() or "response.csv" in manifest["sha256"]:
        blobs["response.csv"] = _read_bytes(d / "response.csv", "the frequency response of the sync mode")
    blobs["safety.json"] = _read_bytes(d / "safety.json", "the safety report with the flown runs")

    differences: list[str] = []
    for fname, blob in blobs.items():
        recorded = manifest["sha256"].get(fname)
        if recorded is None:
            differences.append(f"{fname} is not recorded in {MANIFEST}")
        elif recorded != sha256(blob):
            differences.append(f"{fname} differs from the file the plan was written with (sha256 mismatch)")
    differences += [f"{MANIFEST} records {f}, which is missing" for f in manifest["sha256"] if f not in blobs]
    if sync != SyncMode.NONE and "response.csv" not in blobs:
        differences.append(f"response.csv is missing: sync {sync} needs the frequency response it was compensated with")
    if stored_limits != show.limits:
        differences += _limit_differences(stored_limits, show.limits)
    if stored_collision != show.collision:
        differences.append(
            f"collision radii: plan.npz has {list(stored_collision.radii)}, show.yaml has {list(show.collision.radii)}"
        )
    if n != show.n_drones:
        differences.append(f"drones: plan.npz has {n}, show.yaml has {show.n_drones}")
    if manifest.get("name") != name:
        differences.append(f"name: plan.npz has {name!r}, {MANIFEST} says {manifest.get('name')!r}")
    if manifest.get("drones") != n:
        differences.append(f"drones: plan.npz has {n}, {MANIFEST} says {manifest.get('drones')!r}")
    differences += _span_differences(segments, show.timeline(), manifest.get("segments"))
    differences += _home_differences(home, show.home_points())
    if differences:
        raise PlanMismatchError(
            f"{d}: the plan's files do not belong together, refusing it: " + "; ".join(differences)
            + " (plan the show again with `swarmchoreo plan`)",
            differences=tuple(differences),
        )
    full = sync == SyncMode.FULL
    try:
        choreo = Choreography(
            segments,
            limits=show.limits,
            collision=show.collision,
            name=name,
            home=home,
            sync=SyncMode.NONE if full else SyncMode(sync),
            setpoints=setpoints,
        )
    except ChoreoError as exc:
        raise data.error(str(exc)) from None
    if full:  # the command is the deterministic inversion of the desired motion
        from swarmchoreo.sync import ResponseSet

        resp = response if response is not None else ResponseSet.from_csv(d / "response.csv")
        choreo = with_full_sync(choreo, resp, correction=_correction(data, segments))
    return choreo


def _correction(data: _PlanData, segments: list[PlannedSegment]) -> CorrectionProfile | None:
    """The part of the correction a sync-full plan keeps per segment (``meta.correction``), or ``None``."""
    info = data.meta.get("correction")
    if info is None:
        return None
    where = "meta.correction"
    if not isinstance(info, dict):
        raise data.error(f"{where}: expected an object")
    kept = data.field(info, "kept", list, where)
    limits = data.field(info, "limits", list, where)
    errors = data.field(info, "predicted_error", list, where)
    fade = data.number(info, "fade", where)
    numbers = [*kept, *errors]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in numbers):
        raise data.error(f"{where}: kept and predicted_error must be finite numbers")
    if not (len(kept) == len(limits) == len(errors) == len(segments)) or not all(0.0 <= v <= 1.0 for v in kept):
        raise data.error(f"{where}: needs one kept fraction in [0, 1] per segment ({len(segments)})")
    if not (0.0 < fade <= MAX_MAGNITUDE) or not all(isinstance(v, list) and all(isinstance(x, str) for x in v)
                                                   for v in limits):
        raise data.error(f"{where}: malformed fade or limits")
    return CorrectionProfile(tuple(s.start for s in segments), tuple(s.end for s in segments),
                             tuple(float(v) for v in kept), tuple(tuple(v) for v in limits),
                             tuple(float(v) for v in errors), float(fade))


def _limit_differences(stored: Limits, shown: Limits) -> list[str]:
    a, b = stored.to_dict(), shown.to_dict()
    return [f"limits.{k}: plan.npz has {a[k]!r}, show.yaml has {b[k]!r}" for k in a if a[k] != b[k]]


def _home_differences(stored: np.ndarray | None, shown: np.ndarray | None) -> list[str]:
    """The stored home positions (drone order) must be the show's home slots, in some order."""
    if stored is None and shown is None:
        return []
    if stored is None or shown is None:
        return [f"home: plan.npz has {'none' if stored is None else 'home positions'}, show.yaml has "
                f"{'none' if shown is None else 'home positions'}"]

    def rows(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        return a[np.lexsort(a.T[::-1])]

    if stored.shape != np.shape(shown) or not np.array_equal(rows(stored), rows(shown)):
        return ["home: the home positions in plan.npz are not the home slots of show.yaml"]
    return []


def _text(value: Any) -> str:
    """An enum's value or a string, as stored in the plan's JSON."""
    return str(getattr(value, "value", value))


def _span_differences(segments: list[PlannedSegment], timeline: list[Any], listed: Any) -> list[str]:
    """What differs between the stored segments, the show's timeline and the manifest's segment list,
    plus gaps between segments and trajectory windows that do not cover their segment's span."""
    out: list[str] = []
    stored = [(s.name, _text(s.kind), s.start, s.end) for s in segments]
    expected = [(s.name, _text(s.kind), s.start, s.end) for s in timeline]
    if stored != expected:
        pairs = enumerate(zip(stored, expected, strict=False))
        diff = next(
            (f"segment {k}: plan.npz has {a}, show.yaml has {b}" for k, (a, b) in pairs if a != b),
            f"plan.npz has {len(stored)} segments, show.yaml's timeline {len(expected)}",
        )
        out.append(f"segments: {diff}")
    manifest_segments = None
    if isinstance(listed, list):
        try:
            manifest_segments = [(e["name"], e["kind"], float(e["start"]), float(e["end"])) for e in listed]
        except (TypeError, KeyError, ValueError):
            manifest_segments = None
    if manifest_segments != stored:
        out.append(f"segments: {MANIFEST} lists other segments than plan.npz")
    for a, b in itertools.pairwise(segments):
        if abs(a.end - b.start) > SPAN_TOLERANCE:
            out.append(f"segments {a.name!r} [{a.start:g}, {a.end:g}] and {b.name!r} [{b.start:g}, {b.end:g}] "
                       "are not contiguous")
    for s in segments:
        t0, t1 = float(s.trajectory.start), float(s.trajectory.end)
        if t0 > s.start + SPAN_TOLERANCE or t1 < s.end - SPAN_TOLERANCE:
            out.append(f"segment {s.name!r}: its trajectory window [{t0:g}, {t1:g}] does not cover the span "
                       f"[{s.start:g}, {s.end:g}] it is flown over")
    return out


def plan_music_file(directory: str | Path) -> Path | None:
    """The copy of the show's song in a plan directory (``music/<song>``), or ``None``."""
    folder = Path(directory) / "music"
    songs = sorted(p for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []
    return songs[0] if len(songs) == 1 else None


# -- writing ------------------------------------------------------------------------------------------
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
    music: str | Path | None = None,
    durations: dict[str, float] | None = None,
) -> Path:
    """Write a plan directory (module docstring) atomically: everything appears at once, or nothing.

    ``report`` is the :class:`~swarmchoreo.choreography.proof.SafetyReport`; ``show_source`` the show
    file planned (copied as ``show.yaml``: :func:`read_plan` needs it); ``response`` the frequency
    response used by the sync mode (saved as ``response.csv``). ``figures(choreo, figures_dir, report)``
    draws the figures into ``figures/`` and returns {caption: path relative to the plan} (e.g.
    :func:`swarmchoreo.report.figures.write_figures`; none without it). ``extra(tmp_dir)`` may add
    more files (exports, a viewer) before the directory appears; ``music`` the show's song, copied as
    ``music/<its name>``; ``durations`` the durations the planner chose (:func:`plan_arrays`). An
    existing ``out_dir`` is replaced only with ``overwrite`` and only if it is an earlier swarmchoreo
    output (its ``manifest.json`` carries the ``producer`` marker)."""
    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        (tmp / "plan.npz").write_bytes(plan_arrays(choreo, durations))
        files = ["plan.npz", "safety.json", "safety.md"]
        if show_source is not None:
            (tmp / "show.yaml").write_bytes(_read_bytes(Path(show_source), "the show file"))
            files.append("show.yaml")
        songs: list[str] = []
        if music is not None:
            song = Path(music)
            (tmp / "music").mkdir()
            (tmp / "music" / song.name).write_bytes(_read_bytes(song, "the show's song"))
            songs.append(f"music/{song.name}")
            files.extend(songs)
        if response is not None:
            response.to_csv(tmp / "response.csv")
            files.append("response.csv")
        captions = figures(choreo, tmp / "figures", report) if figures is not None else {}
        doc = report.to_dict()
        if doc.get("flown") is not None:  # bound to the command it flew (recorded_flown checks it)
            doc["flown"]["command_sha256"] = command_sha256(
                {f: sha256((tmp / f).read_bytes()) for f in ("plan.npz", "response.csv") if (tmp / f).is_file()})
        (tmp / "safety.json").write_text(dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        (tmp / "safety.md").write_text(report.to_markdown(captions), encoding="utf-8")
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "producer": PRODUCER,
            "name": choreo.name,
            "drones": choreo.n_drones,
            "duration": choreo.duration,
            "sync": choreo.sync,
            "setpoints": choreo.setpoints,
            "safe": bool(report.safe),
            "min_separation": report.to_dict()["min_separation"],
            "segments": [{"name": s.name, "kind": s.kind, "start": s.start, "end": s.end} for s in choreo.segments],
            "files": sorted(files),
            "figures": captions,
            "sha256": {f: sha256((tmp / f).read_bytes()) for f in (*EVIDENCE, *songs) if (tmp / f).is_file()},
        }
        if extra is not None:
            extra(tmp)
        (tmp / MANIFEST).write_text(dumps(manifest, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return Path(out_dir)
