"""The obstacles in the estimate's current frame across estimator resets (obstacle_source.py)."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from functools import partial

import numpy as np
import pytest

from companion.app.app import CompanionApp
from companion.app.obstacle_source import ObstacleSource
from companion.app.state_machine import State
from companion.config import parse_settings
from companion.core.obstacles import ObstacleSet
from companion.sim.fast import SimLink, _inline
from companion.sim.scenario import SIMULATED_APP_BASE, load_scenario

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


@pytest.mark.parametrize("jump_ned", [np.array([0.0, 0.5, 0.0]), None], ids=["jump", "turn"])
def test_static_points_stay_where_the_configuration_put_them(jump_ned):
    """They are in PX4's local frame, which a reset does not move (its origin stays)."""
    source = ObstacleSource(WALL.tolist())
    assert source.follow_reset(jump_ned) == "kept"
    np.testing.assert_array_equal(source.latest().points_ned, WALL)
    assert source.frame == 1
    # A map from perception, once in force, is the estimate's and follows the next one.
    source.publish(ObstacleSet.from_points(WALL, stamp_s=2.0), frame=1)
    assert source.follow_reset(np.array([0.0, 0.5, 0.0])) == "moved"
    np.testing.assert_allclose(source.latest().points_ned, WALL + np.array([0.0, 0.5, 0.0]))


def test_a_reset_that_turned_the_frame_empties_the_set_and_makes_it_stale():
    source = ObstacleSource([])
    source.publish(ObstacleSet.from_points(WALL, stamp_s=3.0), frame=0)
    assert source.follow_reset(None) == "dropped"
    assert source.latest().count == 0
    assert source.latest().stamp_s == -math.inf


def _yaw(R: np.ndarray, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


class AppBesideTheWall:
    """The app on the ground with ``WALL`` as its static points, no perception, ticked at
    100 Hz on a simulated clock; ``edit`` changes each odometry sample before the tick."""

    def __init__(self, tmp_path, noise_m: float = 0.002) -> None:
        config = {
            "px4": SIMULATED_APP_BASE["px4"],
            "teleop": {"source": "operator"},
            "flight_log": {"directory": str(tmp_path), "min_free_mb": 20},
            "obstacles": {"static_points_ned": WALL.tolist()},
        }
        self.clock = [0.0]
        self.link = SimLink(load_scenario("hallway"), self.clock, noise_m=noise_m)
        self.app = CompanionApp(parse_settings(config, "test"), self.link)
        self.app.blocking = _inline
        self.app.state = State.WAITING_ODOMETRY
        assert self.app.perception.process is None

    def tick(self, ticks: int, edit) -> None:
        async def ticking() -> None:  # on an event loop: the auto engage starts on it
            for _ in range(ticks):
                self.clock[0] += 0.01
                self.link.step(0.01)
                self.link.publish_odometry()
                self.link.odometry = edit(self.link.odometry)
                self.app.tick(self.clock[0])
                await asyncio.sleep(0)

        asyncio.run(ticking())


def test_the_heading_reset_px4_makes_at_start_keeps_the_configured_wall(tmp_path):
    """PX4 SITL resets its attitude on the ground as its heading aligns (``reset_counter``
    counts it; 0.2-1.8 deg on SIH). That once dropped the static points: the vehicle then flew
    through a configured wall (CI, ``test_stops_in_front_of_a_static_wall[px4]``)."""
    ground = AppBesideTheWall(tmp_path)
    app = ground.app

    def reset(counter: int, turn_deg: float):
        return lambda odo: dataclasses.replace(
            odo, reset_counter=counter, R_body_to_ned=_yaw(odo.R_body_to_ned, turn_deg)
        )

    ground.tick(50, reset(0, 0.0))
    assert app.obstacles.latest().count == len(WALL)
    ground.tick(20, reset(1, 5.0))  # the reset: the heading 5 deg on, and so it stays
    assert app.obstacles.frame == 1  # the reset was seen ...
    np.testing.assert_array_equal(app.obstacles.latest().points_ned, WALL)  # ... the wall kept


def test_the_static_points_are_kept_k_sigmas_of_the_estimate_beyond_eps(caplog):
    source = ObstacleSource(WALL.tolist(), estimate_sigmas=2.0, max_estimate_margin_m=1.0)
    # PX4's EKF on SIH: 0.21 m horizontally, 0.07 m vertically (the largest axis counts).
    assert source.eps_margin_m(np.array([0.0435, 0.0436, 0.0047])) == pytest.approx(0.4176, 1e-3)
    assert source.eps_margin_m(np.array([25.0, 25.0, 1.0])) == 1.0  # an EKF without GPS: capped
    assert "event=estimate_margin_capped sigma_m=5.00" in caplog.text
    assert source.eps_margin_m(None) == 0.0  # not said: eps alone, and the log says so once
    assert source.eps_margin_m(None) == 0.0
    assert caplog.text.count("event=estimate_margin_unknown") == 1
    # A map from perception is measured from the vehicle: no margin for the estimate.
    source.publish(ObstacleSet.from_points(WALL, stamp_s=1.0), frame=0)
    assert source.eps_margin_m(np.array([1.0, 1.0, 1.0])) == 0.0
    assert ObstacleSource([], 2.0, 1.0).eps_margin_m(np.array([1.0, 1.0, 1.0])) == 0.0


def test_the_app_flies_the_static_points_with_the_ekfs_margin(tmp_path):
    """The EKF's variance goes from ODOMETRY into the filter's eps (nu0 = |d|^2 - eps^2)."""
    ground = AppBesideTheWall(tmp_path, noise_m=0.0)
    app = ground.app
    nearest_m = float(np.min(np.linalg.norm(WALL - ground.link.physics.position_ned, axis=1)))
    k = app.settings.obstacles.estimate_sigmas  # 3 by default
    for variance, eps_m in ((None, 0.5), (np.full(3, 0.2**2), 0.5 + k * 0.2)):
        with_variance = partial(dataclasses.replace, position_variance_ned_m2=variance)
        ground.tick(30, with_variance)
        assert app.last_result.nu0_min == pytest.approx(nearest_m**2 - eps_m**2, abs=1e-6)
