"""A run that did not do what it was for is void, never a pass."""

from __future__ import annotations

from companion.analysis.verdict import start_reason, verdict, void_reasons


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


def test_a_run_that_starts_closer_than_eps_is_void_unless_it_came_closer_still():
    """PX4's takeoff left the vehicle 0.389 m from a wall (room 7000016): the run cannot show
    that eps is kept, only that the filter does not let it come closer."""
    reason = start_reason(0.389, 0.5)
    assert reason is not None
    assert "0.389 m" in reason
    assert start_reason(0.5, 0.5) is None
    # Never closer than where it started: void, not a breach.
    assert verdict(False, 0.389, 0.5, [reason], start_distance_m=0.389) == "void"
    assert verdict(False, 0.375, 0.5, [reason], start_distance_m=0.389) == "void"
    # Closer still, by more than the 2 cm tolerance: a breach, whatever the start.
    assert verdict(False, 0.36, 0.5, [reason], start_distance_m=0.389) == "below eps"
    assert verdict(True, 0.36, 0.5, [reason], start_distance_m=0.389) == "collision"
    # Started clear of eps: the usual eps.
    assert verdict(False, 0.49, 0.5, [], start_distance_m=1.2) == "below eps"
