"""An exact, brute-force solver of the small QP (23), used as the oracle for OSQP.

min (u - u_ref)^T W (u - u_ref)  s.t.  lo <= A u <= hi,  W diagonal > 0, few rows.
Every choice of active rows (each at its lower or upper bound, at most 4 of them) is solved
as an equality-constrained QP; the KKT point (feasible, multipliers of the right sign) is the
unique optimum because the problem is strictly convex.
"""

from __future__ import annotations

import itertools

import numpy as np


def solve_exact(
    W: np.ndarray,
    u_ref: np.ndarray,
    A: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    tol: float = 1e-9,
) -> np.ndarray | None:
    """The optimiser, or None when the constraints are infeasible."""
    Winv = 1.0 / W
    m = A.shape[0]
    choices = []
    for k in range(m):
        options = [None]
        if np.isfinite(lo[k]):
            options.append("lo")
        if np.isfinite(hi[k]):
            options.append("hi")
        choices.append(options)
    best = None
    for combo in itertools.product(*choices):
        active = [(k, side) for k, side in enumerate(combo) if side is not None]
        if len(active) > 4:
            continue
        if active:
            rows = np.array([A[k] for k, _ in active])
            b = np.array([lo[k] if side == "lo" else hi[k] for k, side in active])
            M = rows @ (Winv[:, None] * rows.T)
            if np.linalg.matrix_rank(M) < len(active):
                continue
            lam = 2.0 * np.linalg.solve(M, b - rows @ u_ref)
            u = u_ref + 0.5 * Winv * (rows.T @ lam)
            signs_ok = all(
                (lam[i] >= -tol if side == "lo" else lam[i] <= tol)
                for i, (_, side) in enumerate(active)
            )
            if not signs_ok:
                continue
        else:
            u = u_ref.copy()
        Au = A @ u
        if np.all(Au >= lo - tol * (1 + np.abs(lo))) and np.all(Au <= hi + tol * (1 + np.abs(hi))):
            cost = float((u - u_ref) @ (W * (u - u_ref)))
            if best is None or cost < best[0]:
                best = (cost, u)
    return None if best is None else best[1]
