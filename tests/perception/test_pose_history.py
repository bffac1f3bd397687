from __future__ import annotations

import numpy as np
import pytest

from companion.perception.transform import PoseHistory


def test_a_stamp_a_nanosecond_past_the_newest_pose_is_that_pose() -> None:
    h = PoseHistory()
    h.add(1.0, np.zeros(3), np.eye(3))
    h.add(1.1, np.array([1.0, 0.0, 0.0]), np.eye(3))
    x, _R = h.at(1.1 + 1e-9)  # what a CDR nanosecond stamp gives back
    assert x == pytest.approx([1.0, 0.0, 0.0])
    assert h.at(1.05)[0] == pytest.approx([0.5, 0.0, 0.0])
    assert h.at(1.2) is None  # truly newer than anything known: no pose
    assert h.at(0.9) is None


def test_a_clock_that_jumps_back_starts_the_history_again() -> None:
    h = PoseHistory()
    assert h.add(10.0, np.zeros(3), np.eye(3)) == "next"
    assert h.add(10.0, np.ones(3), np.eye(3)) == "stale"  # a duplicate
    assert h.add(9.5, np.ones(3), np.eye(3)) == "stale"  # a little late: dropped
    assert h.add(float("nan"), np.ones(3), np.eye(3)) == "stale"
    assert h.add(3610.0, np.ones(3), np.eye(3)) == "next"  # one glitch an hour ahead
    assert h.add(10.1, np.array([2.0, 0.0, 0.0]), np.eye(3)) == "reset"
    assert h.add(10.2, np.array([3.0, 0.0, 0.0]), np.eye(3)) == "next"
    assert h.at(10.15)[0] == pytest.approx([2.5, 0.0, 0.0])
    assert h.at(3610.0) is None  # the glitch is gone with the old history


def test_a_shifted_history_places_an_older_stamp_in_the_new_frame() -> None:
    """An estimator reset moved the frame by J: a scan stamped before it (arriving after)
    is placed where the vehicle was, in the new frame."""
    h = PoseHistory()
    h.add(1.0, np.zeros(3), np.eye(3))
    h.add(1.1, np.array([1.0, 0.0, 0.0]), np.eye(3))
    h.shift(np.array([0.5, -2.0, 0.1]))
    h.add(1.2, np.array([2.5, -2.0, 0.1]), np.eye(3))  # the first pose of the new frame
    assert h.at(1.05)[0] == pytest.approx([1.0, -2.0, 0.1])
    assert h.at(1.15)[0] == pytest.approx([2.0, -2.0, 0.1])
