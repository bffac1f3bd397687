"""Hypothesis strategies and small helpers shared by the core tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from companion.core.frames import rotation_from_euler_frd
from companion.core.model import VehicleState


def finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


vec3 = st.tuples(finite(-5, 5), finite(-5, 5), finite(-5, 5)).map(np.array)
velocity = st.tuples(finite(-4, 4), finite(-4, 4), finite(-4, 4)).map(np.array)
attitude = st.tuples(finite(-1.0, 1.0), finite(-1.0, 1.0), finite(-3.14, 3.14)).map(
    lambda e: rotation_from_euler_frd(*e)
)
thrust = finite(5.0, 60.0)
u_input = st.tuples(finite(-3, 3), finite(-3, 3), finite(-3, 3), finite(-60, 60)).map(np.array)


@st.composite
def states(draw: st.DrawFn) -> VehicleState:
    return VehicleState(draw(vec3), draw(velocity), draw(attitude), draw(thrust))


@st.composite
def obstacle_arrays(draw: st.DrawFn, max_n: int = 200) -> np.ndarray:
    n = draw(st.integers(1, max_n))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    return rng.uniform(-8.0, 8.0, size=(n, 3))


@st.composite
def near_obstacle_offsets(draw: st.DrawFn, max_n: int = 100) -> np.ndarray:
    """Offsets (N, 3) from the vehicle with norms in [0.6, 3] m."""
    n = draw(st.integers(1, max_n))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return directions * rng.uniform(0.6, 3.0, size=(n, 1))


def state_args(state: VehicleState) -> tuple:
    """(x, v, R, T) of a state, as the library functions take them."""
    return state.position_ned, state.velocity_ned, state.R_body_to_ned, state.thrust_n
