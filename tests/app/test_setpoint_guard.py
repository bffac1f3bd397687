"""What leaves for PX4 is finite and flyable, whatever came before (issue 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.app.setpoint_guard import RATE_LIMIT_RAD_S, guard_setpoint


@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3),
    st.floats(allow_nan=True, allow_infinity=True),
)
def test_whatever_comes_in_what_goes_out_is_finite_and_in_limits(rates, throttle):
    out, thr, problem = guard_setpoint(np.array(rates), throttle, 0.5)
    assert np.isfinite(out).all()
    assert np.abs(out).max() <= RATE_LIMIT_RAD_S
    assert 0.0 <= thr <= 1.0
    finite = all(math.isfinite(v) for v in [*rates, throttle])
    assert (problem is None) == finite


def test_a_nan_becomes_level_at_the_hover_throttle_and_says_why():
    out, thr, problem = guard_setpoint(np.array([math.nan, 0.0, 0.0]), 0.7, 0.45)
    assert out.tolist() == [0.0, 0.0, 0.0]
    assert thr == pytest.approx(0.45)
    assert problem.startswith("non-finite setpoint")
