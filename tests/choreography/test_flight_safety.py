"""Flight-grade safety: the command proven against its envelope, the floor fade, floor contact, the
tracking margin and the flown verification that decides whether a show is called safe."""

from __future__ import annotations

import dataclasses
import itertools
import json
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import swarmchoreo as sc
from swarmchoreo.choreography import Choreography
from swarmchoreo.core.limits import THRUST_TO_WEIGHT
from swarmchoreo.core.proof import ViolationKind, check_trajectory
from swarmchoreo.core.types import SetpointPath, SyncMode
from swarmchoreo.planning import BernsteinTrajectory, TransitionPlan
from swarmchoreo.show import load_show, loads_show
from swarmchoreo.sim.flight import fly_verification
from swarmchoreo.sync.compensate import FLOOR_FADE, compensate
from swarmchoreo.workflows.plan import builtin_show_path

# Nine drones take off from a tight home grid, wave, and land: the show every new user writes.
SHOW = """
version: 1
name: lift
drones: 9
space: {min: [-2.0, -2.0, 0.0], max: [2.0, 2.0, 2.0]}
collision: {radii: [0.14, 0.14, 0.35]}
limits: {max_velocity: 2.0, max_acceleration: 6.0, max_tilt_deg: 35}
home: auto
takeoff: {duration: 3}
landing: {duration: 3}
sequence:
  - wave:
      name: bob
      duration: 6
      layout: {type: grid, rows: 3, cols: 3, size: [2, 2], center: [0, 0, 1.0]}
      modes:
        - {mu: [1, 1], sin: [0, 0, 0.12], frequency: {hz: 0.6}}
"""


@pytest.fixture(scope="module")
def full() -> Choreography:
    show = loads_show(SHOW, file="lift.yaml")
    assert show.sync_mode == "full"  # the default when a show names no sync mode
    return sc.plan_show(show, executor=ThreadPoolExecutor(2))


def test_sync_full_plans_a_home_auto_show_and_its_command_is_proven(full: Choreography) -> None:
    report = full.verify()
    assert full.sync is SyncMode.FULL and full.setpoints is SetpointPath.FULL
    assert report.proven and report.safe, [v.message for v in (*report.violations, *report.command.violations)]
    cmd = report.command
    assert cmd is not None and cmd.safe and cmd.sync == "full" and cmd.setpoints == "full"
    # the proven bounds hold over a dense sampling of the command
    t = np.linspace(full.start, full.end, 6001)
    command = full.command()
    assert np.linalg.norm(command.evaluate(t, 1), axis=-1).max() <= cmd.peak_speed + 1e-9
    assert np.linalg.norm(command.evaluate(t, 2), axis=-1).max() <= cmd.peak_acceleration + 1e-9
    thrust = full.limits.mass * np.linalg.norm(command.evaluate(t, 2) + np.array([0.0, 0.0, 9.81]), axis=-1)
    assert thrust.max() <= cmd.peak_thrust + 1e-9
    assert cmd.limits["max_thrust"] == pytest.approx(THRUST_TO_WEIGHT * full.limits.mass * 9.81)


def test_sync_full_commands_never_go_below_the_floor_and_leave_the_desired_motion_alone(full: Choreography) -> None:
    t = np.linspace(full.start, full.end, 8001)
    desired = full.evaluate(t)
    command = full.command().evaluate(t)
    floor = full.limits.box_min[2]
    assert command[..., 2].min() >= floor - 1e-6
    # the desired motion is the one planned without sync
    plain = full.desired_only()
    np.testing.assert_array_equal(plain.evaluate(t), desired)
    # within the fade's lower height of the floor the command is the desired motion itself
    low = desired[..., 2] <= floor + FLOOR_FADE[0] - 1e-3
    assert low.sum() > 100  # on the pads before takeoff and after landing
    np.testing.assert_allclose(command[low], desired[low], atol=2e-4)
    # and well above it the correction is really there
    high = desired[..., 2] > floor + FLOOR_FADE[1] + 0.1
    assert np.abs(command[high] - desired[high]).max() > 0.01


def _landing(z_end: float) -> BernsteinTrajectory:
    """Two drones descending from 1 m to ``z_end`` and resting there (zero end derivatives)."""
    cp = np.zeros((2, 8, 3))
    cp[1, :, 0] = 1.0
    cp[:, :4, 2] = 1.0
    cp[:, 4:, 2] = z_end
    return BernsteinTrajectory(cp, start=0.0, end=4.0)


def test_a_drone_on_the_floor_is_inside_and_a_real_dip_is_refused() -> None:
    limits = sc.Limits((-2, -2, 0), (2, 2, 2), max_velocity=3, max_acceleration=10)
    on_floor = check_trajectory(_landing(-1.55e-13), limits=limits, collision=None)
    assert on_floor.safe, [v.message for v in on_floor.violations]
    dip = check_trajectory(_landing(-1e-3), limits=limits, collision=None)
    box = [v for v in dip.violations if v.kind is ViolationKind.BOX]
    assert box and box[0].measured and box[0].axis == 2 and box[0].value == pytest.approx(-1e-3, abs=1e-6)


def test_a_command_outside_the_envelope_is_not_proven_and_names_the_segment() -> None:
    show = loads_show(SHOW, file="lift.yaml")
    tight = show.limits.command_envelope(thrust_to_weight=1.02)  # barely more than hover
    choreo = sc.plan_show(show, executor=ThreadPoolExecutor(2), command_limits=tight)
    report = choreo.verify()
    assert not report.proven and not report.safe and not report.violations  # the desired motion is fine
    thrust = [v for v in report.command.violations if v.kind is ViolationKind.THRUST]
    assert thrust and thrust[0].context.startswith("command, ")
    assert "OUTSIDE the envelope" in report.to_markdown()
    assert json.loads(report.to_json())["command"]["safe"] is False


def test_a_command_that_would_leave_the_envelope_keeps_the_part_of_the_correction_that_is_proven(
    tmp_path: Path,
) -> None:
    from swarmchoreo.io.planfile import read_plan, write_plan
    from swarmchoreo.sync import default_response

    show = loads_show(SHOW, file="lift.yaml")
    # 1.18 g: the desired motion fits (the wave needs 1.17 g), the fully compensated takeoff does not
    tight = show.limits.command_envelope(thrust_to_weight=1.18)
    choreo = sc.plan_show(show, executor=ThreadPoolExecutor(2), command_limits=tight)
    full = sc.choreography.with_full_sync(choreo.desired_only(), default_response())
    refuted = check_trajectory(full.reference.over(full.segments[0].start, full.segments[0].end),
                               limits=tight, collision=None)
    assert ViolationKind.THRUST in refuted.failed()  # the full correction leaves the envelope at takeoff
    report = choreo.verify()
    assert report.proven and report.command is not None and report.command.safe
    given = {g.segment: g for g in report.command.given_up}
    assert set(given) == {"takeoff"} and 0.0 < given["takeoff"].kept < 1.0 and given["takeoff"].limits == ("thrust",)
    assert 0.0 < given["takeoff"].predicted_error < 0.05
    assert report.command.peak_thrust <= tight.max_thrust
    assert "correction kept" in report.to_markdown() and json.loads(report.to_json())["command"]["worst_kept"] < 1
    # the plan directory keeps the profile: read back, the command is the same and proven again
    (tmp_path / "lift.yaml").write_text(SHOW)
    write_plan(choreo, tmp_path / "plan", report=report, show_source=tmp_path / "lift.yaml",
               response=default_response())
    again = read_plan(tmp_path / "plan", response=default_response())
    t = np.linspace(choreo.start, choreo.end, 97)
    assert np.array_equal(again.command().evaluate(t), choreo.command().evaluate(t))


def test_the_desired_motion_is_proven_within_the_vehicles_thrust_when_the_show_names_none() -> None:
    # 0.12 m at 0.75 Hz needs 1.27 g; the show names no max_thrust, the vehicle has 1.25 g. With sync
    # none the command is the desired motion, so only the desired proof can refuse it.
    text = SHOW.replace("frequency: {hz: 0.6}", "frequency: {hz: 0.75}").replace("version: 1",
                                                                                  "version: 1\nsync: {mode: none}")
    show = loads_show(text, file="lift.yaml")
    assert show.limits.max_thrust is None
    report = sc.plan_show(show, executor=ThreadPoolExecutor(2)).verify()
    assert not report.proven
    thrust = [v for v in report.violations if v.kind is ViolationKind.THRUST]
    # the wave, and the landing where it meets the wave (same acceleration at the boundary)
    assert thrust and "bob" in {v.context for v in thrust} and len(thrust) == len(report.violations)
    assert report.limits["max_thrust"] == pytest.approx(show.limits.vehicle_thrust())


def test_sync_primitives_keeps_the_part_of_each_primitives_correction_that_fits(tmp_path: Path) -> None:
    from swarmchoreo.io.planfile import read_plan, write_plan
    from swarmchoreo.sync import default_response

    text = SHOW.replace("frequency: {hz: 0.6}", "frequency: {hz: 0.7}").replace("version: 1", "version: 1\nsync: "
                                                                                  "{mode: primitives}")
    show = loads_show(text, file="lift.yaml")
    # gain < 1 at 0.7 Hz: the correction amplifies the wave (the desired one needs 1.24 g, the vehicle 1.25 g)
    slow = default_response(setpoints="position")
    tight = show.limits.command_envelope(thrust_to_weight=1.3)
    choreo = sc.plan_show(show, executor=ThreadPoolExecutor(2), command_limits=tight, sync_response=slow,
                          setpoints="position")
    report = choreo.verify()
    assert report.proven, [v.message for v in report.command.violations]
    assert [(g.segment, g.limits) for g in report.command.given_up] == [("bob", ("thrust",))]
    assert 0.0 < report.command.given_up[0].kept < 1.0
    (tmp_path / "lift.yaml").write_text(text)
    write_plan(choreo, tmp_path / "plan", report=report, show_source=tmp_path / "lift.yaml", response=slow)
    again = read_plan(tmp_path / "plan")
    assert [s.kept for s in again.segments] == [s.kept for s in choreo.segments]


def test_a_command_transition_that_cannot_be_planned_lowers_its_neighbours_correction(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import swarmchoreo.choreography.model as model
    from swarmchoreo.sync import default_response

    text = SHOW.replace("version: 1", "version: 1\nsync: {mode: primitives}")
    show = loads_show(text, file="lift.yaml")
    envelope = show.limits.command_envelope()
    wave = show.primitives()[0]
    response = default_response(setpoints="position")
    correction = float(np.abs(compensate(wave, response).sin_amplitudes - wave.sin_amplitudes).max())
    real = model.plan_transition
    asked: list[float] = []

    def planner(mp1, mp2, **kw):  # type: ignore[no-untyped-def]
        # the command's transitions fail while the wave keeps more than 60 % of its correction
        plan = real(mp1, mp2, **kw)
        if kw["limits"] is not envelope:
            return plan
        kept = max(float(np.abs(mp.sin_amplitudes - wave.sin_amplitudes).max()) for mp in (mp1, mp2) if mp.n_modes)
        asked.append(kept / correction)
        if kept <= 0.6 * correction:
            return plan
        return TransitionPlan(plan.trajectory, assignment=plan.assignment, success=False, report=plan.report)

    monkeypatch.setattr(model, "plan_transition", planner)
    choreo = sc.plan_show(show, executor=ThreadPoolExecutor(2), command_limits=envelope, sync_response=response,
                          setpoints="position")
    bob = next(s for s in choreo.segments if s.name == "bob")
    assert bob.kept == 0.5 and "command transition" in bob.kept_limits
    # tried first at what the envelope let the wave keep, then lowered a level at a time to 0.5
    levels = sorted({round(k, 6) for k in asked}, reverse=True)
    assert levels[0] > 0.6 and levels[-1] == 0.5
    assert all(a - b == pytest.approx(0.25) for a, b in itertools.pairwise(levels))
    report = choreo.verify()
    assert report.proven, [v.message for v in (*report.violations, *report.command.violations)]
    assert any(g.segment == "bob" and "command transition" in g.limits for g in report.command.given_up)


@pytest.mark.slow
def test_the_flown_runs_decide_and_the_tracking_margin_keeps_the_flown_separation(tmp_path: Path) -> None:
    from swarmchoreo.io.planfile import write_plan
    from swarmchoreo.sync import default_response
    from swarmchoreo.workflows import FlownEvidence, export

    with resources.as_file(builtin_show_path()) as path:
        show = load_show(path)
        source = tmp_path / "show.yaml"
        source.write_bytes(path.read_bytes())
    # Without a tracking margin the fully compensated command (it leads and overshoots) brings two drones
    # closer than 1 on transition-3 (proven 0.80), so the command gives up the correction there (kept 0,
    # bound by separation) and is proven; but the drones, lagging the desired motion there, fly closer
    # than 1 (measured 0.85 in run 2 on this machine's simulator): the flown runs decide.
    bare = sc.plan_show(show, tracking_margin=0.0)
    report = bare.verify()
    assert not report.violations and report.min_separation >= 1.0
    assert report.proven and report.command is not None and report.command.min_separation >= 1.0
    given = report.command.given_up
    assert [g.segment for g in given] == ["transition-3"] and given[0].limits == ("separation",)
    assert given[0].kept == 0.0
    assert "minimum separation, command" in report.to_markdown()
    flown = fly_verification(bare, runs=2, seed=0)
    assert not flown.safe and flown.min_separation < 1.0
    # With the default margin the command keeps its separation, proven, and so do the drones.
    margined = sc.plan_show(show)
    assert all(s.margin > 0 for s in margined.segments if s.plan is not None)
    proven = margined.verify()
    assert proven.proven and proven.command is not None and proven.command.min_separation >= 1.0
    kept = fly_verification(margined, runs=2, seed=0)
    assert kept.safe and kept.min_separation >= 1.0
    assert kept.rms < 0.05 and kept.baseline_rms is not None and kept.baseline_rms > kept.rms
    # The flown runs decide: a proven show whose runs fall short (here the bare plan's runs) is not safe.
    judged = proven.with_flown(flown)
    assert not judged.safe and judged.verdict().startswith("NOT SAFE (proven, but flown separation")
    assert "run 2 of 2" in judged.verdict() and "cf" in judged.verdict()
    accepted = proven.with_flown(flown, accepted=True)
    assert accepted.safe and accepted.flown_accepted and "accepted by the user" in accepted.to_markdown()
    assert not accepted.verified and proven.with_flown(kept).verified
    doc = json.loads(judged.to_json())
    assert doc["flown"]["safe"] is False and doc["proven"] is True and len(doc["flown"]["runs"]) == 2
    # a plan whose recorded flown runs fell short is not exported; one accepted when it was planned is
    # exported stamped UNVERIFIED, never as verified
    for name, rep_ in (("short", judged), ("accepted", accepted), ("kept", proven.with_flown(kept))):
        write_plan(margined, tmp_path / name, report=rep_, show_source=source, response=default_response())
    assert export(tmp_path / "short", "setpoints").refused
    done = export(tmp_path / "accepted", "setpoints")
    assert not done.refused and done.unverified and done.flown is FlownEvidence.ACCEPTED
    good = export(tmp_path / "kept", "setpoints")
    assert not good.unverified and good.flown is FlownEvidence.FLOWN


def test_flown_runs_are_reproducible_and_measure_each_run_on_its_own(full: Choreography) -> None:
    a = fly_verification(full, runs=2, seed=3, baseline=False)
    b = fly_verification(full, runs=1, seed=3, baseline=False)
    # run 0 draws the same drones whether or not run 1 flies beside it
    assert a.runs[0] == b.runs[0]
    assert a.runs[0] != a.runs[1]
    assert all(0.01 <= r.delay_range[0] <= r.delay_range[1] <= 0.04 for r in a.runs)
    assert [s.name for s in a.runs[0].segments] == [s.name for s in full.segments]
    with pytest.raises(sc.SimulationError, match="at least 1 run"):
        fly_verification(full, runs=0)


def test_the_plan_workflow_flies_the_show_and_records_it(tmp_path: Path) -> None:
    from swarmchoreo.workflows import plan_and_prove

    src = tmp_path / "lift.yaml"
    src.write_text(SHOW)
    result = plan_and_prove(src, out=tmp_path / "plan", flown=2)
    assert result.safe and result.report.flown is not None and len(result.report.flown.runs) == 2
    doc = json.loads((tmp_path / "plan" / "safety.json").read_text())
    assert doc["flown"]["safe"] is True and doc["verdict"].startswith("SAFE (proven, and flown in 2 runs)")
    md = (tmp_path / "plan" / "safety.md").read_text()
    assert "## Flown (2 simulated runs, measured)" in md and "## Command (sync full" in md
    skipped = plan_and_prove(dataclasses.replace(load_show(src)), flown=0)
    assert skipped.report.flown is None and skipped.report.verdict() == "SAFE (proven; not flown)"


def _recorded_figures(choreo: Choreography, runs: int, seed: int) -> list[tuple[float, tuple[int, int], float, float]]:
    """The flown figures the one-batch flight records: every run flown side by side in one simulator
    call, the closest pair brute force over every recorded sample and pair (first in time, then in
    pair order), the RMS over every sample and drone."""
    from swarmchoreo.sim.plant import parameter_scales
    from swarmchoreo.sim.simulate import run_simulation

    n = choreo.n_drones
    scales, delays = [], []
    for k in range(runs):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
        scales.append(parameter_scales(n, 0.1, rng))
        delays.append(rng.uniform(0.01, 0.04, n))
    command = choreo.command()

    class Side:
        def evaluate(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
            return np.tile(command.evaluate(t, derivative), (1, runs, 1))

    res = run_simulation(Side(), t_start=choreo.start, t_end=choreo.end, setpoints=choreo.setpoints.value,
                         delay=np.concatenate(delays), parameter_scale=np.concatenate(scales))
    desired = choreo.evaluate(res.t)
    iu, ju = np.triu_indices(n, 1)
    out = []
    for k in range(runs):
        q = res.positions[:, k * n:(k + 1) * n] * choreo.collision.inverse
        d = np.linalg.norm(q[:, iu] - q[:, ju], axis=-1)
        ti, p = np.unravel_index(int(np.argmin(d)), d.shape)
        rms = float(np.sqrt(np.mean(np.sum((res.positions[:, k * n:(k + 1) * n] - desired) ** 2, axis=-1))))
        out.append((float(d[ti, p]), (int(iu[p]), int(ju[p])), float(res.t[ti]), rms))
    return out


def test_flown_figures_are_those_of_every_recorded_pair_and_sample_whatever_the_batches(full: Choreography) -> None:
    expected = _recorded_figures(full, 2, seed=5)
    whole = fly_verification(full, runs=2, seed=5, baseline=False)
    for run, (sep, pair, when, rms) in zip(whole.runs, expected, strict=True):
        # one batch, as recorded: the same flights, so the same separation bit for bit
        assert (run.min_separation, run.closest, run.time) == (sep, pair, when)
        assert run.rms == pytest.approx(rms, rel=1e-12)
    # a budget of a few drones per batch: each run flown alone, its drones in batches of 2
    from swarmchoreo.sim.flight import SIM_BYTES_PER_DRONE_SAMPLE, flight_groups

    n_samples = round((full.end - full.start) * 100) + 1
    small = 2 * SIM_BYTES_PER_DRONE_SAMPLE * n_samples
    assert flight_groups(full, 2, False, small) == [[0], [1]]
    split = fly_verification(full, runs=2, seed=5, baseline=False, batch_bytes=small)
    for run, (sep, pair, when, rms) in zip(split.runs, expected, strict=True):
        assert run.closest == pair and run.time == when
        assert run.min_separation == pytest.approx(sep, rel=1e-9) and run.rms == pytest.approx(rms, rel=1e-9)


def test_flown_runs_on_an_executor_give_the_same_figures(full: Choreography) -> None:
    from swarmchoreo.sim.flight import SIM_BYTES_PER_DRONE_SAMPLE

    n_samples = round((full.end - full.start) * 100) + 1
    budget = 9 * SIM_BYTES_PER_DRONE_SAMPLE * n_samples  # one flight per group: the groups fly in parallel
    here = fly_verification(full, runs=2, seed=1, batch_bytes=budget)
    with ThreadPoolExecutor(2) as pool:
        there = fly_verification(full, runs=2, seed=1, batch_bytes=budget, executor=pool)
    assert json.dumps(there.to_dict(), sort_keys=True) == json.dumps(here.to_dict(), sort_keys=True)
