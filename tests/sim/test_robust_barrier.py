"""The robust chain's measured delta_a (docs/design.md, "One robust barrier"), flown: a vehicle
pushed up into a ceiling with a hover throttle believed 6% high and not learnt. Inside the
bound (the error measured) the truth keeps eps; outside it (not measured) the vehicle settles
where the derivation says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from companion.config import parse_settings
from companion.flightlog.log import read_log
from companion.sim.fast import run_fast
from companion.sim.scenario import Scenario

EPS_M = 0.5
TRUE_HOVER, BELIEVED_HOVER = 0.47, 0.50


def _ceiling(measured: bool) -> Scenario:
    return Scenario(
        name="ceiling",
        duration_s=12.0,
        altitude_m=1.3,
        operator={"type": "constant", "velocity_ned_m_s": [0.0, 0.0, -0.6]},
        truth={"hover_throttle": TRUE_HOVER},
        scene=[
            {"type": "plane", "z": 0.0, "size": 40},
            {"type": "box", "center": [0.0, 0.0, -3.1], "size": [20.0, 20.0, 0.2]},
        ],
        app={
            "px4": {"hover_throttle": BELIEVED_HOVER, "hover_throttle_from_px4": False,
                    "adapt_hover_throttle": False, "hover_throttle_uncertainty": 0.0},
            "cbf": {} if measured else {"model_error_window_s": None},
        },
    )  # fmt: skip


def _settled(summary: dict) -> dict:
    """The app's view over the last 2 s: distance, the soft-min's offset nu2 - h1, delta_a."""
    ticks = [m for m in read_log(summary["flight_log"])["/control"] if m["state"] == "flying"]
    end = ticks[-200:]
    return {
        "r": float(np.median([math.sqrt(m["nu0_min"] + EPS_M**2) for m in end])),
        "offset": float(np.median([m["nu2_min"] - m["h1"] for m in end])),
        "delta_a": float(np.median([m["accel_margin_m_s2"] for m in end])),
    }


def _at_rest_unmeasured(error: float, offset: float, poles, alpha) -> float:
    """The distance at which a vehicle pushed at a surface settles when the model believes it
    accelerates away at ``error`` and the barrier does not know: at rest nu1 = P0 nu0,
    nu2 = 2 r e + P0 P1 nu0, h1 = nu2 - offset, and the top condition, met with equality, is
    off by the error's share of Lf nu2, 2 (P0 + P1) r e: alpha(h1) = -2 (P0 + P1) r e."""
    p0, p1 = poles

    def residual(r: float) -> float:
        h1 = 2 * r * error + p0 * p1 * (r * r - EPS_M**2) - offset
        return alpha(h1) + 2 * (p0 + p1) * r * error

    return brentq(residual, 0.05, 3.0)


@pytest.mark.flight
def test_inside_the_measured_bound_eps_holds_and_outside_it_degrades_as_derived(tmp_path):
    cbf = parse_settings({}).settings.cbf  # the defaults this test flies with
    p0, p1 = -cbf.p0, -cbf.p1
    a1, a_rec, below = cbf.alpha1, cbf.alpha1_recovery, cbf.recovery_below_h1

    def alpha(h: float) -> float:
        return a1 * h if h >= below else a1 * below + a_rec * (h - below)

    error = 9.81 * (1.0 - TRUE_HOVER / BELIEVED_HOVER)  # 0.59 m/s^2, believed away
    inside = run_fast(_ceiling(measured=True), tmp_path / "inside")
    outside = run_fast(_ceiling(measured=False), tmp_path / "outside")
    flown_in, flown_out = _settled(inside), _settled(outside)
    # The bound measured is the error made (the window's mean, up to the velocity's noise).
    assert flown_in["delta_a"] == pytest.approx(error, rel=0.1)
    assert flown_out["delta_a"] == 0.0
    # Inside: the robust chain cancels the error at rest, h1 -> 0, r = sqrt(eps^2 + o/(P0 P1)).
    assert inside["min_distance_m"] >= EPS_M
    expected_in = math.sqrt(EPS_M**2 + flown_in["offset"] / (p0 * p1))
    assert flown_in["r"] == pytest.approx(expected_in, abs=0.03)
    # Outside: inside eps, by what the derivation says.
    expected_out = _at_rest_unmeasured(error, flown_out["offset"], (p0, p1), alpha)
    assert expected_out < EPS_M - 0.05
    assert flown_out["r"] == pytest.approx(expected_out, abs=0.03)
    assert outside["min_distance_m"] < EPS_M - 0.05
