"""The robust chain's measured delta_a (docs/design.md, "One robust barrier"), flown: a vehicle
pushed up into a ceiling with a hover throttle believed 6% high and not learnt
(scripts/scenarios/unlearnt-hover.yaml). Inside the bound (the error measured) the truth keeps
eps; outside it (not measured) the vehicle settles where the derivation says."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest

from companion.config import parse_settings
from companion.core.filter import class_k
from companion.core.model_error import settled_distance_m
from companion.flightlog.log import read_log
from companion.sim.fast import run_fast
from companion.sim.scenario import load_scenario

EPS_M = 0.5
SCENARIO = Path(__file__).parents[2] / "scripts" / "scenarios" / "unlearnt-hover.yaml"


def _settled(summary: dict) -> dict:
    """The app's view over the last 2 s: distance, the soft-min's offset nu2 - h1, delta_a."""
    ticks = [m for m in read_log(summary["flight_log"])["/control"] if m["state"] == "flying"]
    end = ticks[-200:]
    return {
        "r": float(np.median([math.sqrt(m["nu0_min"] + EPS_M**2) for m in end])),
        "offset": float(np.median([m["nu2_min"] - m["h1"] for m in end])),
        "delta_a": float(np.median([m["accel_margin_m_s2"] for m in end])),
    }


@pytest.mark.flight
def test_inside_the_measured_bound_eps_holds_and_outside_it_degrades_as_derived(tmp_path):
    scenario = load_scenario(str(SCENARIO))
    core = parse_settings({})  # the defaults this test flies with
    poles = (-core.cbf.p0, -core.cbf.p1)
    k = functools.partial(class_k, core.filter)
    believed = scenario.app["px4"]["hover_throttle"]
    error = 9.81 * (1.0 - scenario.truth.hover_throttle / believed)  # 0.59 m/s^2, away
    unmeasured = scenario.with_changes(app={**scenario.app, "cbf": {"model_error_window_s": None}})
    inside = run_fast(scenario, tmp_path / "inside")
    outside = run_fast(unmeasured, tmp_path / "outside")
    flown_in, flown_out = _settled(inside), _settled(outside)
    # The bound measured is the error made (the window's mean, up to the velocity's noise).
    assert flown_in["delta_a"] == pytest.approx(error, rel=0.1)
    assert flown_out["delta_a"] == 0.0
    # Inside: the robust terms cancel the error at rest, h1 -> 0.
    assert inside["min_distance_m"] >= EPS_M
    lag = core.settings.px4.actuation_lag_s
    uncovered = error - flown_in["delta_a"]
    expected_in = settled_distance_m(
        uncovered, uncovered * lag, flown_in["offset"], poles, k, EPS_M
    )
    # Outside: inside eps, by what the derivation says (the error, and the velocity the
    # prediction over the actuation lag makes of it).
    expected_out = settled_distance_m(error, error * lag, flown_out["offset"], poles, k, EPS_M)
    assert expected_out < EPS_M - 0.05
    assert outside["min_distance_m"] < EPS_M - 0.05
    assert flown_in["r"] == pytest.approx(expected_in, abs=0.02)
    assert flown_out["r"] == pytest.approx(expected_out, abs=0.02)
