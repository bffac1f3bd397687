"""The obstacles in the estimate's current frame across estimator resets (obstacle_source.py)."""

from __future__ import annotations

import math

import numpy as np

from companion.app.obstacle_source import ObstacleSource
from companion.core.obstacles import ObstacleSet

WALL = np.array([[3.0, y, -1.3] for y in np.linspace(-1.0, 1.0, 5)])


def test_a_reset_moves_the_set_in_force_at_once_and_keeps_its_stamp():
    source = ObstacleSource([])
    source.publish(ObstacleSet.from_points(WALL, stamp_s=12.5), frame=0)
    source.follow_reset(np.array([1.0, -2.0, 0.1]))
    moved = source.latest()
    np.testing.assert_allclose(moved.points_ned, WALL + np.array([1.0, -2.0, 0.1]))
    assert moved.stamp_s == 12.5  # as fresh as the map it came from, no fresher
    assert source.frame == 1


def test_a_set_mapped_before_the_reset_is_refused_and_one_after_it_taken():
    source = ObstacleSource([])
    source.publish(ObstacleSet.from_points(WALL, stamp_s=1.0), frame=0)
    source.follow_reset(np.array([1.0, 0.0, 0.0]))
    # Perception had not yet heard of the reset: its set is of the old frame.
    source.publish(ObstacleSet.from_points(WALL, stamp_s=1.1), frame=0)
    np.testing.assert_allclose(source.latest().points_ned, WALL + np.array([1.0, 0.0, 0.0]))
    assert source.refused_old_frame == 1
    # Its map moved: taken.
    source.publish(ObstacleSet.from_points(WALL + np.array([1.0, 0.0, 0.0]), stamp_s=1.2), frame=1)
    assert source.latest().stamp_s == 1.2
    assert source.refused_old_frame == 1


def test_static_points_move_with_a_reset_too():
    source = ObstacleSource(WALL.tolist())
    source.follow_reset(np.array([0.0, 0.5, 0.0]))
    np.testing.assert_allclose(source.latest().points_ned, WALL + np.array([0.0, 0.5, 0.0]))


def test_a_reset_that_turned_the_frame_empties_the_set_and_makes_it_stale():
    source = ObstacleSource([])
    source.publish(ObstacleSet.from_points(WALL, stamp_s=3.0), frame=0)
    source.follow_reset(None)
    assert source.latest().count == 0
    assert source.latest().stamp_s == -math.inf
