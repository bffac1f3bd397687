"""A run that did not do what it was for is void, never a pass."""

from __future__ import annotations

from companion.analysis.verdict import verdict, void_reasons


def test_the_verdicts():
    assert verdict(True, 0.1, 0.5, []) == "collision"
    assert verdict(False, 0.4, 0.5, []) == "below eps"
    assert verdict(False, 0.8, 0.5, ["held"]) == "void"
    assert verdict(False, 0.8, 0.5, []) == "pass"


def test_a_run_that_held_or_flew_too_little_is_void():
    held = [
        {"event": "state", "detail": {"new": "holding", "reason": "odometry stale (0.105 s old)"}}
    ]
    reasons = void_reasons(held, 3000, 30.0, 100.0, collided=False)
    assert reasons
    assert "odometry stale" in reasons[0]
    assert void_reasons([], 0, 30.0, 100.0, collided=False)  # never flew
    assert void_reasons([], 2990, 30.0, 100.0, collided=False) == []
    assert void_reasons([], 500, 30.0, 100.0, collided=True) == []  # stopped by a collision
