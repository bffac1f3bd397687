"""A small handle on one OSQP problem whose data are updated every control tick.

``osqp.OSQP.solve()`` builds a results namespace from every info field on each call, which
costs more Python time (~40 us) than the solve of this 4-variable QP itself. The handle
talks to the extension's solver object that the public class wraps when it is there (osqp
1.x) and falls back to the public API otherwise; ``tests/core/test_osqp_handle.py`` checks
that both paths agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

OSQP_INFTY = 1.0e30


@dataclass(frozen=True)
class QPSolution:
    status: osqp.SolverStatus
    x: np.ndarray
    y: np.ndarray
    iterations: int


class OSQPHandle:
    """Set up once with fixed sparsity; then ``update`` vectors/matrix values and ``solve``."""

    def __init__(
        self,
        P: sp.csc_matrix,
        q: np.ndarray,
        A: sp.csc_matrix,
        lower: np.ndarray,
        upper: np.ndarray,
        use_extension: bool = True,
        **settings: object,
    ) -> None:
        self._public = osqp.OSQP()
        self._public.setup(
            P, q, A, np.maximum(lower, -OSQP_INFTY), np.minimum(upper, OSQP_INFTY), **settings
        )
        ext = getattr(self._public, "_solver", None)
        self._ext = (
            ext
            if use_extension
            and all(hasattr(ext, n) for n in ("solve", "update_data_vec", "update_data_mat"))
            else None
        )

    @property
    def uses_extension(self) -> bool:
        return self._ext is not None

    def update(
        self,
        q: np.ndarray | None = None,
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        A_values: np.ndarray | None = None,
    ) -> None:
        """New data for the next solve; ``lower``/``upper`` may hold +-inf (clipped here)."""
        if lower is not None:
            lower = np.maximum(lower, -OSQP_INFTY)
        if upper is not None:
            upper = np.minimum(upper, OSQP_INFTY)
        if self._ext is None:
            kwargs: dict[str, np.ndarray] = {}
            for key, value in (("q", q), ("l", lower), ("u", upper), ("Ax", A_values)):
                if value is not None:
                    kwargs[key] = value
            self._public.update(**kwargs)
            return
        if q is not None or lower is not None or upper is not None:
            self._ext.update_data_vec(q=q, l=lower, u=upper)
        if A_values is not None:
            self._ext.update_data_mat(P_x=None, P_i=None, A_x=A_values, A_i=None)

    def solve(self) -> QPSolution:
        if self._ext is None:
            result = self._public.solve(raise_error=False)
            return QPSolution(
                osqp.SolverStatus(result.info.status_val),
                np.array(result.x, dtype=np.float64),
                np.array(result.y, dtype=np.float64),
                int(result.info.iter),
            )
        self._ext.solve()
        info = self._ext.info
        solution = self._ext.solution
        return QPSolution(
            osqp.SolverStatus(info.status_val),
            np.array(solution.x, dtype=np.float64),
            np.array(solution.y, dtype=np.float64),
            int(info.iter),
        )
