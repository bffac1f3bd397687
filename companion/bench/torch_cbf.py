"""The composite CBF in PyTorch, as the paper's Table I timed it (analytic and autograd).

Only the benchmark uses this, to compare against the numpy core on the same machine in the
same run. Both variants compute exactly what ``companion.core.cbf.composite_cbf`` computes
(``tests/bench/test_torch_cbf.py`` checks that to 1e-9), in float64 on the CPU.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:  # torch is an optional extra
    import torch
except ImportError:  # pragma: no cover - depends on the environment
    torch = None  # type: ignore[assignment]

from ..core.params import CBFParams


def available() -> bool:
    return torch is not None


def set_threads(count: int) -> None:
    torch.set_num_threads(count)


def _hat_basis() -> Any:
    basis = torch.zeros(3, 3, 3, dtype=torch.float64)
    for k in range(3):
        e = torch.zeros(3, dtype=torch.float64)
        e[k] = 1.0
        basis[k] = torch.tensor(
            [[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]], dtype=torch.float64
        )
    return basis


class TorchCompositeCBF:
    """h1 (15), Lf h1 and Lg h1 in torch, for a fixed obstacle tensor."""

    def __init__(self, obstacles_ned: np.ndarray, params: CBFParams) -> None:
        if torch is None:
            raise RuntimeError("PyTorch is not installed (pip install 'companion[torch]')")
        self.p = params
        self.obs = torch.as_tensor(np.ascontiguousarray(obstacles_ned), dtype=torch.float64)
        self.e3 = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
        self.hat = _hat_basis()

    def _chain(self, x: Any, v: Any, R: Any, T: Any) -> tuple[Any, Any, Any, Any]:
        p = self.p
        a = p.g * self.e3 - (T / p.mass) * R[:, 2]
        d = x - self.obs
        dd = (d * d).sum(dim=1)
        dv = d @ v
        da = d @ a
        vv = v @ v
        nu0 = dd - p.eps**2
        nu1 = 2.0 * dv - p.p0 * nu0
        nu2 = 2.0 * vv + 2.0 * da - 2.0 * p.p0 * dv - p.p1 * nu1
        return d, a, nu2, (dv, da, vv)

    def _h1(self, nu2: Any) -> Any:
        p = self.p
        return -(p.gamma / p.kappa) * torch.logsumexp(-p.kappa * torch.tanh(nu2 / p.gamma), 0)

    def analytic(self, x: np.ndarray, v: np.ndarray, R: np.ndarray, T: float) -> tuple:
        """Closed-form Lie derivatives, as the core derives them."""
        p = self.p
        with torch.no_grad():
            xt, vt, Rt = (torch.from_numpy(np.asarray(a, dtype=np.float64)) for a in (x, v, R))
            d, a, nu2, (dv, da, vv) = self._chain(
                xt, vt, Rt, torch.tensor(float(T), dtype=torch.float64)
            )
            y = nu2 / p.gamma
            s = torch.tanh(y)
            h = -(p.gamma / p.kappa) * torch.logsumexp(-p.kappa * s, 0)
            w = torch.softmax(-p.kappa * s, 0) / torch.cosh(torch.clamp(y.abs(), max=350.0)) ** 2
            va = vt @ a
            lf_nu2 = (
                6.0 * va - 2.0 * p.p0 * (vv + da) - p.p1 * (2.0 * vv + 2.0 * da - 2.0 * p.p0 * dv)
            )
            lf = w @ lf_nu2
            r = (2.0 / p.mass) * (Rt.T @ (w @ d))
            zero = torch.zeros((), dtype=torch.float64)
            lg = torch.stack((float(T) * r[1], -float(T) * r[0], zero, -r[2]))
            return float(h), float(lf), lg.numpy()

    def autograd(self, x: np.ndarray, v: np.ndarray, R: np.ndarray, T: float) -> tuple:
        """Lie derivatives from the gradient of h1 w.r.t. the state (the paper's "numeric")."""
        xt = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        vt = torch.tensor(v, dtype=torch.float64, requires_grad=True)
        Rt = torch.tensor(R, dtype=torch.float64, requires_grad=True)
        Tt = torch.tensor(float(T), dtype=torch.float64, requires_grad=True)
        _, a, nu2, _ = self._chain(xt, vt, Rt, Tt)
        h = self._h1(nu2)
        gx, gv, gR, gT = torch.autograd.grad(h, (xt, vt, Rt, Tt))
        with torch.no_grad():
            # X' = f + g u: x' = v, v' = a (drift); R' = R [Omega]x, T' = tau (input).
            lf = gx @ vt + gv @ a
            lg_rates = torch.einsum("ij,kij->k", gR, Rt @ self.hat)
            lg = torch.cat((lg_rates, gT.reshape(1)))
        return float(h.detach()), float(lf), lg.numpy()
