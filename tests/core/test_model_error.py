"""The measured bound on model (9b)'s acceleration error (core/model_error.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.model_error import AccelerationErrorBound

DT_S = 0.01


def _fly(bound, errors_ned, a_model_of_t=lambda t: np.zeros(3), t0=0.0, v0=None, noise=None):
    """Feed samples whose true acceleration is the model's plus ``errors_ned[k]``."""
    v = np.zeros(3) if v0 is None else v0.copy()
    t = t0
    rng = np.random.default_rng(1)
    for error in errors_ned:
        a_model = a_model_of_t(t)
        measured = v if noise is None else v + rng.normal(0.0, noise, 3)
        bound.update(t, measured, a_model)
        v = v + (a_model + error) * DT_S  # exact for a constant acceleration over the step
        t += DT_S
    return t, v


@given(
    bias=st.tuples(*[st.floats(-2.5, 2.5)] * 3),
    model=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
)
@settings(max_examples=40, deadline=None)
def test_a_constant_error_is_measured_whatever_the_model_says(bias, model) -> None:
    bound = AccelerationErrorBound(window_s=0.5, hold_s=1.0)
    _fly(bound, [np.array(bias)] * 100, lambda t: np.array(model))
    assert bound.bound_m_s2 == pytest.approx(min(math.hypot(*bias), 3.0), abs=1e-9)
    if math.hypot(*bias) < 3.0:
        np.testing.assert_allclose(bound.mean_error_ned_m_s2, bias, atol=1e-9)


def test_a_model_that_changes_within_the_window_is_integrated() -> None:
    bound = AccelerationErrorBound(window_s=0.5)
    # The vehicle's acceleration is the model's, which swings at 2 Hz by 3 m/s^2.
    _fly(bound, [np.zeros(3)] * 300, lambda t: np.array([3.0 * math.sin(4 * math.pi * t), 0, 0]))
    assert bound.bound_m_s2 < 0.05  # the trapezoid rule's error, not the swing


def test_velocity_noise_costs_about_its_differenced_share() -> None:
    bound = AccelerationErrorBound(window_s=0.5, hold_s=1.0)
    _fly(bound, [np.zeros(3)] * 1000, noise=0.01)
    # sqrt(2) sigma / W per axis is 0.028 m/s^2; the magnitude's peak over a second is a
    # few of those, never the per-sample difference's ~1.4 m/s^2.
    assert bound.bound_m_s2 < 0.2


def test_the_bound_holds_a_peak_then_decays() -> None:
    bound = AccelerationErrorBound(window_s=0.5, hold_s=1.0)
    t, v = _fly(bound, [np.array([0.0, 0.0, -1.0])] * 100)
    assert bound.bound_m_s2 == pytest.approx(1.0)
    # The error stops: the window's mean falls to 0 within W, slower than the held peak
    # decays, so 1 s later the bound is the peak decayed for 1 s.
    t, v = _fly(bound, [np.zeros(3)] * 100, t0=t, v0=v)
    assert bound.bound_m_s2 == pytest.approx(math.exp(-1.0), rel=0.02)
    _fly(bound, [np.zeros(3)] * 400, t0=t, v0=v)
    assert bound.bound_m_s2 < 0.02


def test_a_gap_restarts_the_window_and_bad_samples_are_ignored() -> None:
    bound = AccelerationErrorBound(window_s=0.5)
    t, v = _fly(bound, [np.zeros(3)] * 60)
    # 1 s without samples while the vehicle's velocity changed: not an acceleration error
    # of this window (the difference spans what the model never saw).
    bound.update(t + 1.0, v + np.array([5.0, 0.0, 0.0]), np.zeros(3))
    assert bound.bound_m_s2 < 1e-9
    before = bound.bound_m_s2
    assert bound.update(t + 1.01, np.array([math.nan, 0.0, 0.0]), np.zeros(3)) == before
    assert bound.update(t + 1.02, v, np.array([0.0, math.inf, 0.0])) == before
    bound.reset()
    assert bound.bound_m_s2 == 0.0


def test_invalid_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="must all be > 0"):
        AccelerationErrorBound(window_s=0.0)
    with pytest.raises(ValueError, match="must all be > 0"):
        AccelerationErrorBound(hold_s=-1.0)
