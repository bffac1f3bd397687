"""Each obstacle's weight in h1 (core/cbf.py, ``obstacle_weights``), as the flight log shows it.

The weights are checked against what the composite itself computes: per row they sum to 1
and weigh the obstacles into the virtual obstacle (17) that ``composite_cbf`` and
``sector_cbfs`` report.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.cbf import composite_cbf, obstacle_weights, sector_cbfs
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams

from .strategies import states

HOVER_R = np.eye(3)


def _cloud(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, size=(n, 3))


@settings(max_examples=60, deadline=None)
@given(states(), st.integers(0, 2**31), st.integers(1, 60), st.sampled_from([1, 6]))
def test_weights_sum_to_one_per_row_and_make_the_virtual_obstacle(state, seed, n, sectors):
    params = CBFParams(kappa=50.0, sectors=sectors)
    obs = ObstacleSet.from_points(_cloud(seed, n))
    x, v, R, T = state.position_ned, state.velocity_ned, state.R_body_to_ned, state.thrust_n
    weights, labels = obstacle_weights(x, v, R, T, obs, params)
    assert weights.shape == labels.shape == (obs.count,)
    assert np.all(weights >= 0.0)
    values = (
        sector_cbfs(x, v, R, T, obs, params)
        if sectors == 6
        else (composite_cbf(x, v, R, T, obs, params),)
    )
    for row, value in enumerate(values):
        mine = labels == row
        assert mine.sum() == value.n_obstacles
        if value.virtual_obstacle_ned is None:
            continue
        assert abs(weights[mine].sum() - 1.0) < 1e-9
        x_hat = weights[mine] @ obs.points_ned[mine]
        np.testing.assert_allclose(x_hat, value.virtual_obstacle_ned, atol=1e-6)


def test_the_nearest_surface_carries_the_weight():
    """A wall 0.8 m north and one 3 m south: in one row, the near wall has nearly all of it."""
    params = CBFParams(kappa=50.0, sectors=1)
    grid = np.arange(-1.0, 1.01, 0.2)
    e, d = np.meshgrid(grid, grid)
    near = np.column_stack((np.full(e.size, 0.8), e.ravel(), d.ravel() - 1.0))
    far = near * np.array([-3.75, 1.0, 1.0])
    obs = ObstacleSet.from_points(np.vstack((near, far)))
    x = np.array([0.0, 0.0, -1.0])
    weights, _ = obstacle_weights(x, np.zeros(3), HOVER_R, params.mass * params.g, obs, params)
    assert weights[: len(near)].sum() > 0.99


def test_an_empty_set_has_no_weights():
    params = CBFParams()
    weights, labels = obstacle_weights(
        np.zeros(3), np.zeros(3), HOVER_R, 10.0, ObstacleSet.from_points(np.zeros((0, 3))), params
    )
    assert weights.shape == labels.shape == (0,)
