"""Transitions are planned for the flight: a takeoff, transition or landing whose flown runs bring two
drones closer than 1 is planned again with its radii grown by what they lacked, and flown again."""

from __future__ import annotations

from importlib import resources

import pytest

from swarmchoreo.workflows import builtin_show_path, plan_and_prove


@pytest.mark.slow
def test_a_transition_that_flies_below_1_is_planned_again_and_flies_at_least_1() -> None:
    with resources.as_file(builtin_show_path()) as path:
        # Without a tracking margin the built-in show flies cf11 and cf12 0.85 apart in transition-3
        # (run 2): that transition alone is planned again with grown radii.
        result = plan_and_prove(path, flown=2, tracking_margin=0.0)
    assert result.replans, "the flown shortfall was not re-planned"
    first = result.replans[0]
    assert first.segment == "transition-3" and first.flown_separation < 1.0 and first.margin > 0.1
    report = result.report
    assert report.proven and report.flown is not None and report.flown.safe and report.flown.min_separation >= 1.0
    assert result.safe
    grown = {s.name: s.margin for s in result.choreography.segments if s.plan is not None}
    assert grown["transition-3"] > 0.1 and grown["transition-1"] == 0.0  # only the one that flew short
