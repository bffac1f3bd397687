"""The deadline clock: no drift, skipped deadlines counted, bounded phase locking."""

from __future__ import annotations

import pytest

from companion.app.clock import DeadlineClock


def test_deadlines_do_not_drift_with_late_ticks():
    clock = DeadlineClock(0.01, 100.0)
    for k in range(1, 1001):
        deadline = clock.next_deadline()
        timing = clock.start_tick(deadline + 0.003)  # always 3 ms late
        assert timing.deadline_s == pytest.approx(100.0 + k * 0.01)
        assert timing.lateness_s == pytest.approx(0.003)


def test_missed_deadlines_are_skipped_and_counted():
    clock = DeadlineClock(0.01, 0.0)
    timing = clock.start_tick(0.0351)
    assert timing.skipped == 2
    assert timing.deadline_s == pytest.approx(0.03)
    assert clock.next_deadline() == pytest.approx(0.04)
    assert clock.skipped_total == 2


def test_phase_lock_converges_with_bounded_slew():
    clock = DeadlineClock(0.01, 0.0, phase_lock_offset_s=0.0005, max_slew_s=0.0002)
    arrival_phase = 0.0042  # odometry arrives 4.2 ms into each period
    previous = clock.next_deadline()
    for k in range(600):
        clock.start_tick(clock.next_deadline())
        clock.observe_arrival(k * 0.01 + arrival_phase)
        nxt = clock.next_deadline()
        assert abs((nxt - previous) - 0.01) <= 0.0002 + 1e-12  # the period moves by <= slew
        previous = nxt
    phase = (clock.next_deadline() - arrival_phase - 0.0005) % 0.01
    assert min(phase, 0.01 - phase) < 1e-5


def test_rejects_a_zero_period():
    with pytest.raises(ValueError, match="period"):
        DeadlineClock(0.0, 0.0)
