"""The engage sequence: one request at a time, each confirmed by PX4's reports, retried
with backoff, failed with PX4's reason."""

from __future__ import annotations

import itertools

from companion.app.engage import (
    AUTO_STEPS,
    OFFBOARD_ONLY,
    EngageSequence,
    EngageSettings,
    Px4View,
    Request,
)

GROUND = Px4View(False, True, False, False, False, "HOLD")
READY = Px4View(True, True, False, False, False, "HOLD")
ARMED = Px4View(True, True, True, False, False, "HOLD")
TAKING_OFF = Px4View(True, True, True, False, True, "TAKEOFF")
AIRBORNE_HOLD = Px4View(True, True, True, True, False, "HOLD")
OFFBOARD = Px4View(True, True, True, True, False, "OFFBOARD")


def test_nothing_is_asked_until_px4_is_armable():
    seq = EngageSequence(AUTO_STEPS, EngageSettings(), 0.0)
    for k in range(50):
        assert seq.update(k * 0.1, GROUND) is None
    assert seq.update(5.1, READY) == Request.ARM


def test_the_whole_sequence_one_request_at_a_time_confirmed_by_px4():
    seq = EngageSequence(AUTO_STEPS, EngageSettings(), 0.0)
    assert seq.update(0.0, READY) == Request.ARM
    assert seq.update(0.01, READY) is None  # outstanding: never re-sent per tick
    seq.on_result(Request.ARM, 0.02, None)
    for k in range(20):  # accepted, but PX4's heartbeat has not said armed yet
        assert seq.update(0.03 + k * 0.05, READY) is None
    assert seq.update(1.1, ARMED) == Request.TAKE_OFF
    seq.on_result(Request.TAKE_OFF, 1.12, None)
    for k in range(100):  # a long takeoff is under way, not a lost request
        assert seq.update(1.2 + k * 0.1, TAKING_OFF) is None
    assert seq.update(11.5, AIRBORNE_HOLD) == Request.START_OFFBOARD
    seq.on_result(Request.START_OFFBOARD, 11.52, None)
    assert seq.update(11.6, AIRBORNE_HOLD) is None
    assert not seq.done
    seq.update(12.4, OFFBOARD)
    assert seq.done
    assert seq.failed is None


def test_a_denied_request_is_retried_with_a_doubling_backoff_and_px4s_reason():
    seq = EngageSequence(AUTO_STEPS, EngageSettings(timeout_s=100.0), 0.0)
    sent = []
    t = 0.0
    while t < 40.0:
        request = seq.update(t, READY)
        if request is not None:
            sent.append(t)
            seq.note_px4_text("Preflight Fail: heading estimate not stable")
            seq.on_result(request, t, "COMMAND_DENIED")
        t += 0.01
    gaps = [round(b - a, 1) for a, b in itertools.pairwise(sent)]
    assert gaps[:4] == [1.0, 2.0, 4.0, 8.0]
    assert max(gaps) == 8.0  # max_backoff_s
    assert "heading estimate not stable" in seq.last_reason


def test_an_engage_that_takes_too_long_fails_with_the_reason():
    seq = EngageSequence(AUTO_STEPS, EngageSettings(timeout_s=10.0), 0.0)
    t = 0.0
    while t < 12.0 and seq.failed is None:
        request = seq.update(t, READY)
        if request is not None:
            seq.note_px4_text("Arming denied: throttle above center")
            seq.on_result(request, t, "COMMAND_DENIED")
        t += 0.05
    assert seq.failed is not None
    assert seq.failed.startswith("arm not done in 10 s")
    assert "throttle above center" in seq.failed
    assert seq.update(t + 1.0, ARMED) is None  # failed is final; an explicit engage restarts


def test_a_request_px4_never_confirms_is_sent_again_after_the_confirm_timeout():
    seq = EngageSequence(OFFBOARD_ONLY, EngageSettings(confirm_timeout_s=2.0), 0.0)
    assert seq.update(0.0, AIRBORNE_HOLD) == Request.START_OFFBOARD
    seq.on_result(Request.START_OFFBOARD, 0.01, None)
    requests = [seq.update(k * 0.01, AIRBORNE_HOLD) for k in range(1, 500)]
    assert requests.count(Request.START_OFFBOARD) == 1  # once more, after 2 s + 1 s backoff
    assert requests.index(Request.START_OFFBOARD) * 0.01 >= 3.0 - 0.02
