"""Forward invariance in closed loop: with the filter nu0 >= 0 (distance >= eps to every
point) and h2 >= 0 hold at every 1 ms step; without it the same runs collide."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.controller import Reference
from companion.core.model import VehicleState
from companion.core.params import CBFParams

from . import scenes
from .closed_loop import fly

CBF = CBFParams()
HOVER_T = CBF.mass * CBF.g
START_DISTANCE_M = 4.0


def hover_at(position_ned) -> VehicleState:
    return VehicleState(np.array(position_ned, dtype=float), np.zeros(3), np.eye(3), HOVER_T)


def scenario(name: str, speed: float):
    """(points, start state, velocity reference) pushing at `speed` into the obstacle."""
    if name == "wall":
        return scenes.wall_north(START_DISTANCE_M), hover_at([0, 0, -1.5]), [speed, 0, 0]
    if name == "pillar":
        return scenes.pillar(START_DISTANCE_M, 0.05), hover_at([0, 0, -1.5]), [speed, 0, 0]
    if name == "corner":
        s = speed / math.sqrt(2.0)
        return scenes.corner(START_DISTANCE_M), hover_at([0, 0, -1.5]), [s, s, 0]
    if name == "floor":
        return scenes.horizontal_plane(0.0), hover_at([0, 0, -START_DISTANCE_M]), [0, 0, speed]
    if name == "ceiling":
        points = scenes.horizontal_plane(-1.5 - START_DISTANCE_M)
        return points, hover_at([0, 0, -1.5]), [0, 0, -speed]
    raise ValueError(name)


SCENES = ["wall", "pillar", "corner", "floor", "ceiling"]
SPEEDS = [1.0, 2.0, 3.0]


def duration_for(name: str, speed: float) -> float:
    # Long enough for the unfiltered run to reach and pass the obstacle.
    travel = START_DISTANCE_M * (math.sqrt(2.0) if name == "corner" else 1.0)
    return travel / speed + 2.5


def push(name: str, speed: float, with_filter: bool):
    points, start, velocity = scenario(name, speed)
    reference = Reference(velocity_ned=np.array(velocity, float))
    return fly(points, start, reference, duration_for(name, speed), with_filter=with_filter)


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("name", SCENES)
def test_filter_keeps_distance_and_thrust(name, speed):
    outcome = push(name, speed, with_filter=True)
    assert outcome.min_nu0 >= 0.0, f"distance {outcome.min_distance_m:.3f} m < eps"
    assert outcome.min_h2 >= 0.0
    assert outcome.interventions > 0


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("name", SCENES)
def test_without_filter_the_same_run_collides(name, speed):
    assert push(name, speed, with_filter=False).min_distance_m < CBF.eps


def test_dead_end_ends_in_a_hover_in_front_of_the_wall():
    points, start, velocity = scenario("wall", 1.0)
    outcome = fly(
        points, start, Reference(velocity_ned=np.array(velocity, float)), 12.0, with_filter=True
    )
    assert outcome.min_nu0 >= 0.0
    assert np.linalg.norm(outcome.final_state.velocity_ned) < 0.2
    assert outcome.final_state.position_ned[0] < START_DISTANCE_M - CBF.eps


@pytest.mark.parametrize("name", ["wall", "floor"])
def test_an_estimate_slow_by_delta_v_keeps_eps_only_with_the_speed_margin(name):
    """The estimate believes the vehicle approaches 0.5 m/s slower than it does (PX4's EKF
    on SIH was 0.2-0.9 m/s off for seconds): the paper's chain flies inside eps, the chain
    with ``delta_v`` = 0.5 m/s (core/cbf.py) keeps it."""
    points, start, velocity = scenario(name, 2.0)
    direction = np.array(velocity) / np.linalg.norm(velocity)
    reference = Reference(velocity_ned=np.array(velocity, float))
    error = -0.5 * direction

    def run(cbf: CBFParams):
        return fly(points, start, reference, 8.0, True, cbf=cbf, velocity_error_ned=error)

    assert run(CBFParams()).min_distance_m < CBF.eps - 0.02
    margin = run(CBFParams(delta_v=0.5))
    assert margin.min_nu0 >= 0.0, f"distance {margin.min_distance_m:.3f} m < eps"
    assert margin.final_state.position_ned @ direction > -START_DISTANCE_M + 1.0  # it flew
