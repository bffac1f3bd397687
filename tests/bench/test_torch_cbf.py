"""The PyTorch variants timed by the benchmark compute what the numpy core computes."""

from __future__ import annotations

import numpy as np
import pytest

from companion.bench import torch_cbf
from companion.core.cbf import composite_cbf
from companion.core.frames import rotation_from_euler_frd
from companion.core.params import CBFParams

pytestmark = pytest.mark.skipif(not torch_cbf.available(), reason="PyTorch not installed")


@pytest.mark.parametrize("n", [1, 50, 2000])
def test_torch_analytic_and_autograd_match_the_core(n):
    rng = np.random.default_rng(n)
    params = CBFParams()
    x = np.array([0.3, -0.2, -1.4])
    v = np.array([1.5, 0.4, -0.3])
    R = rotation_from_euler_frd(0.2, -0.1, 0.7)
    T = 23.0
    points = x + rng.uniform(-4, 4, size=(n, 3))
    core = composite_cbf(x, v, R, T, points, params)
    impl = torch_cbf.TorchCompositeCBF(points, params)
    for h, lf, lg in (impl.analytic(x, v, R, T), impl.autograd(x, v, R, T)):
        assert h == pytest.approx(core.h, rel=1e-10, abs=1e-10)
        assert lf == pytest.approx(core.Lf_h, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(lg, core.Lg_h, rtol=1e-9, atol=1e-9)
