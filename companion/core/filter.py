"""The safety filter QP (23), solved with OSQP, with an explicit relaxation order.

    u_safe = argmin (u - u_ref)^T P (u - u_ref)
      s.t.  Lg h1 u >= -Lf h1 - alpha1 h1          (16)  collision barrier
            tau     >= -alpha2 h2                    (19)  thrust barrier
            |Omega_i| <= rate_limit_i                      optional rate bounds
            T_min <= T + tau dt <= T_max                   optional thrust bounds

The OSQP problem is built once (4 variables, 6 rows, fixed sparsity) and only its data change
per tick; a row that is not in force has infinite bounds. The returned input is verified
against every kept row and, if OSQP's answer misses one by more than the tolerance, repaired by
P-metric projection. When the rows cannot all hold (the singular set of Prop. 1, or bounds in
conflict), the filter gives up, in this order, the rate bounds, the thrust bounds, the thrust
barrier, and the collision barrier last, and says so in ``relaxed``. It never returns NaN and
never raises for a valid state; a non-finite state or reference raises (the caller must see it).

Smoothing (beyond the paper, ``FilterParams.smoothing`` = lambda > 0). When ``u_ref`` violates
a row, the answer minimises ``(u - u_ref)^T P (u - u_ref) + lambda (u - u_prev)^T P (u - u_prev)``
with ``u_prev`` the last answer, which is ``(1 + lambda) (u - u_bar)^T P (u - u_bar)`` plus a
constant, ``u_bar = (u_ref + lambda u_prev) / (1 + lambda)``: the same QP about ``u_bar``.
Why: against a vehicle whose rates lag the command (PX4: 0.05 s dead time, then 0.04 s), the
paper's answer, optimal tick by tick, alternated at about 12 Hz between rate corrections of
opposite sign that the vehicle then flew only in part; replayed in the forest, the attitude
the vehicle reached cost h1 two thirds of the gain the QP had counted on. The rows are kept
exactly as before (a feasible ``u_ref`` is still returned unchanged); only the choice among
the inputs that meet them changes.

Recovery (beyond the paper, ``FilterParams.alpha1_recovery``). (16) holds with any extended
class-K function of h1; the paper's is ``alpha1 h1``. The filter uses ``alpha1 h1`` for
``h1 >= 0`` and ``alpha1_recovery h1`` below: still strictly increasing through 0, so the set
``h1 >= 0`` keeps its forward invariance, and the same constraint inside it. Why: h1 jumps
whenever the map does (a 1 cm wire is hit by a beam only once the vehicle is near it; the
campaign's world 6000194 saw its nearest part appear at 1.27 m with h1 going 3.6 -> -1.2 in
one publication), and from h1 < 0 the paper's function asks only that h1 climb back at
``alpha1 |h1|`` per second: 1 s time constant, in which the vehicle kept flying at the wire
at about 1 m/s and came to 0.35 m of it (eps 0.5). A larger slope below zero asks the
recovery at once, within the same rate authority as any other correction.

Iterations (``FilterParams.max_qp_iterations``, 1000 per solve). Rows that are nearly opposite
(a floor and a ceiling: both bound tau, and are met together only through the small roll and
pitch terms) leave a thin feasible set on which ADMM converges slowly: a step captured in a
generated room flown with the SITL margin needed 185,000 iterations, and at 4,000 a solve the
step then ran up to 24,000 in all (about 1 us each). A solve stopped at the limit is repaired
onto its rows (``_repair``) and, if that fails, the next relaxation is tried, so a stopped
solve costs optimality or the least critical row, never the nearest surface's
(``tests/core/test_sectors.py``). On ten generated worlds of seed 7 in the fast mode with the
margin, 1000 instead of 4000 cut the largest step from up to 24,060 to at most 6,100
iterations, with the same verdicts and each minimum distance within -0.3/+3.5 cm.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from .cbf import SECTOR_NAMES, CBFWorkspace, composite_cbf, obstacle_weights, sector_cbfs
from .model import InvalidStateError, VehicleState, validate_state
from .obstacles import ObstacleSet
from .osqp_handle import OSQPHandle
from .params import CBFParams, FilterParams
from .thrust_barrier import thrust_barrier

# Rows of A: one collision row per sector (CBFParams.sectors; 1 is the paper's h1), then
# the thrust barrier, the three rate bounds, the thrust bounds and the roll and pitch rate
# authority.
N_OTHER_ROWS = 7
# A correction of u_ref larger than this (P-norm, ~rad/s) means Lg h1 is numerically zero.
MAX_CORRECTION_NORM = 1.0e6
LG_NOISE_RELATIVE = 1.0e-9

COLLISION = "collision_barrier"
THRUST_BARRIER = "thrust_barrier"
RATE_BOUNDS = "rate_bounds"
THRUST_BOUNDS = "thrust_bounds"
RATE_AUTHORITY = "rate_authority"

# Constraint groups in the order they are given up when the QP is infeasible.
RELAXATION_ORDER = (RATE_BOUNDS, THRUST_BOUNDS, THRUST_BARRIER, COLLISION)


def group_rows(sectors: int) -> dict[str, tuple[int, ...]]:
    """The rows of each constraint group with ``sectors`` collision rows."""
    k = sectors
    return {
        COLLISION: tuple(range(k)),
        THRUST_BARRIER: (k,),
        RATE_BOUNDS: (k + 1, k + 2, k + 3),
        THRUST_BOUNDS: (k + 4,),
        RATE_AUTHORITY: (k + 5, k + 6),
    }


_SOLVED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INFEASIBLE = (
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
    osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
)


class InvalidInputError(ValueError):
    """``u_ref`` or ``dt`` handed to the filter is non-finite or malformed."""


class FilterResult(NamedTuple):
    """One step of the safety filter with the diagnostics a flight engineer needs."""

    u_safe: np.ndarray
    u_ref: np.ndarray
    intervention: np.ndarray  # u_safe - u_ref
    qp_cost: float  # (u_safe - u_ref)^T P (u_safe - u_ref)
    h1: float
    h2: float
    Lf_h1: float
    Lg_h1: np.ndarray
    nu0_min: float
    nu1_min: float
    nu2_min: float
    virtual_obstacle_ned: np.ndarray | None
    active: tuple[str, ...]
    relaxed: tuple[str, ...]
    solver_status: str
    qp_iterations: int
    max_violation: float  # of the kept constraints, after repair
    n_obstacles: int
    dropped_obstacles: int  # non-finite or out-of-range rows of the obstacle input
    compute_time_s: float


class SafetyFilter:
    """The QP (23) with its OSQP problem built once; ``step`` updates the data and solves.

    ``timer`` is only used to report the compute time (injected so that the core stays free of
    clocks in tests). One instance belongs to one control loop (it keeps buffers).
    """

    def __init__(
        self,
        cbf_params: CBFParams,
        filter_params: FilterParams,
        timer: Callable[[], float] = time.perf_counter,
        use_osqp_extension: bool = True,
    ) -> None:
        self.cbf_params = cbf_params
        self.params = filter_params
        self._timer = timer
        self._workspace = CBFWorkspace()
        self._last_u: np.ndarray | None = None
        self._last_barrier_inputs: tuple | None = None  # for last_obstacle_weights
        self._weights = np.array(filter_params.weights, dtype=np.float64)
        self._inv_weights = 1.0 / self._weights
        self._inv_sqrt_weights = 1.0 / np.sqrt(self._weights)
        self._groups = group_rows(cbf_params.sectors)
        self._collision_rows = self._groups[COLLISION]
        names = SECTOR_NAMES if cbf_params.sectors > 1 else ("all",)
        self._sector_names = dict(zip(self._collision_rows, names, strict=True))
        self._sector_drop_order: list[int] = []
        self._n_rows = n_rows = cbf_params.sectors + N_OTHER_ROWS
        (self._row_thrust_barrier,) = self._groups[THRUST_BARRIER]
        self._rows_rate = self._groups[RATE_BOUNDS]
        (self._row_thrust_bounds,) = self._groups[THRUST_BOUNDS]
        # Constant rows of A; the collision rows (Lg h1 per sector) are written every tick.
        self._A_rows = np.zeros((n_rows, 4))
        self._A_rows[self._row_thrust_barrier, 3] = 1.0
        for k, row in enumerate(self._rows_rate):
            self._A_rows[row, k] = 1.0
        self._A_rows[self._row_thrust_bounds, 3] = 1.0
        self._rows_authority = self._groups[RATE_AUTHORITY]
        for k, row in enumerate(self._rows_authority):
            self._A_rows[row, k] = 1.0
        # Sparsity of A: a collision row holds Omega_x, Omega_y and tau (yaw's column is 0).
        pattern = self._A_rows != 0.0
        for row in self._collision_rows:
            pattern[row, [0, 1, 3]] = True
        rows, cols = np.nonzero(pattern)
        A = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(n_rows, 4))
        A.sort_indices()
        # OSQP solves (23) in the whitened step z = sqrt(P) (u - u_ref): min |z|^2 over rows of
        # unit norm. That is the same problem, but well conditioned whatever the weights and the
        # size of Lg h1, so ADMM converges in tens of iterations instead of thousands.
        self._ax = np.array([self._A_rows[r, c] for r, c in self._csc_entries(A)])
        entries = self._csc_entries(A)
        self._ax_collision = {
            row: [entries.index((row, c)) for c in (0, 1, 3)] for row in self._collision_rows
        }
        # Norm of each row of A sqrt(P)^-1; the constant rows are unit vectors of u.
        self._row_norms = np.ones(n_rows)
        for row in range(cbf_params.sectors, n_rows):
            (col,) = np.nonzero(self._A_rows[row])[0]
            self._row_norms[row] = self._inv_sqrt_weights[col]
        self._qp = OSQPHandle(
            sp.csc_matrix(2.0 * np.eye(4)),
            np.zeros(4),
            A,
            np.full(n_rows, -np.inf),
            np.full(n_rows, np.inf),
            use_extension=use_osqp_extension,
            verbose=False,
            # Polishing makes the answer exact once ADMM has found the active set; the verify
            # step below guarantees the constraints to constraint_tolerance either way.
            eps_abs=1e-6,
            eps_rel=1e-6,
            eps_prim_inf=1e-7,
            eps_dual_inf=1e-7,
            max_iter=filter_params.max_qp_iterations,
            # Measured on random active sets: rho=1 and a check every 10 iterations halve the
            # median iterations of a cold solve against the defaults (0.1, 25).
            rho=1.0,
            check_termination=10,
            polishing=True,
            polish_refine_iter=5,
            warm_starting=True,
            adaptive_rho=True,
        )

    @staticmethod
    def _csc_entries(A: sp.csc_matrix) -> list[tuple[int, int]]:
        return [
            (int(A.indices[k]), col)
            for col in range(A.shape[1])
            for k in range(A.indptr[col], A.indptr[col + 1])
        ]

    def step(
        self,
        state: VehicleState,
        u_ref: np.ndarray,
        obstacles: ObstacleSet,
        dt_s: float,
        accel_margin_m_s2: float = 0.0,
        disturbance_ned_m_s2: np.ndarray | None = None,
        eps_margin_m: float = 0.0,
        speed_margin_m_s: float = 0.0,
    ) -> FilterResult:
        """Filter ``u_ref`` for ``state`` among ``obstacles``; ``dt_s`` is the control period.

        ``accel_margin_m_s2``: this tick's bound on the model's acceleration error (e.g.
        while the hover throttle is learnt, ``ThrustInterface.acceleration_error_bound_m_s2``);
        the barrier then takes every obstacle as accelerating towards the vehicle at the
        larger of it and ``CBFParams.delta_a`` (``core/cbf.py``, "Obstacles that appear to
        move"). ``disturbance_ned_m_s2``: the estimated acceleration model (9b) lacks (wind,
        drag), added to the barrier's model (``core/cbf.py``, "A known disturbance").
        ``eps_margin_m``: how far the vehicle's position relative to ``obstacles`` may be off
        this tick (obstacles given in the autopilot's frame are as far off as its position
        estimate, ``app/obstacle_source.py``): the barrier keeps ``eps + eps_margin_m``.
        ``speed_margin_m_s``: this tick's bound on the state's velocity error (e.g. a state
        predicted over the actuation lag with an acceleration off by up to delta_a is off by
        delta_a times the lag); every obstacle is taken as approaching at the larger of it
        and ``CBFParams.delta_v``."""
        t_start = self._timer()
        x, v, R, T = state.position_ned, state.velocity_ned, state.R_body_to_ned, state.thrust_n
        validate_state(x, v, R, T)
        u_ref = np.asarray(u_ref, dtype=np.float64)
        if u_ref.shape != (4,) or not math.isfinite(float(u_ref @ u_ref)):
            raise InvalidInputError(f"u_ref must be 4 finite numbers, got {u_ref!r}")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise InvalidInputError(f"dt_s must be a positive finite period, got {dt_s!r}")

        fp = self.params
        cbf_params = self.cbf_params
        # This tick's margins, in one copy of the parameters (it validates them; a tick pays
        # for it once, not per margin).
        margins: dict[str, float] = {}
        if accel_margin_m_s2 > cbf_params.delta_a:
            margins["delta_a"] = float(accel_margin_m_s2)
        if speed_margin_m_s > cbf_params.delta_v:
            margins["delta_v"] = float(speed_margin_m_s)
        if eps_margin_m > 0.0:
            if not math.isfinite(eps_margin_m):
                raise InvalidInputError(f"eps_margin_m must be finite, got {eps_margin_m!r}")
            margins["eps"] = cbf_params.eps + eps_margin_m
        if margins:
            cbf_params = dataclasses.replace(cbf_params, **margins)
        self._last_barrier_inputs = (x, v, R, T, obstacles, cbf_params, disturbance_ned_m_s2)
        if cbf_params.sectors == 1:
            value = composite_cbf(
                x, v, R, T, obstacles, cbf_params, self._workspace, disturbance_ned_m_s2
            )
            values = (value,)
        else:
            values = sector_cbfs(
                x, v, R, T, obstacles, cbf_params, self._workspace, disturbance_ned_m_s2
            )
        # What is reported as h1: the most critical row's composite.
        cbf = min(values, key=lambda value: value.h)
        h2 = thrust_barrier(T, fp.eps_T_n, fp.alpha2)

        inf = math.inf
        lower = [-inf] * self._n_rows
        upper = [inf] * self._n_rows
        A_rows = self._A_rows
        in_force: list[str] = []
        for row, value in zip(self._collision_rows, values, strict=True):
            # Entries below 1e-9 of the row's norm are rounding noise of a symmetric sum (e.g.
            # the tau column in front of a wall centred on the vehicle); left in, they would
            # let the QP "meet" (16) with a thrust rate of 1e15 N/s instead of reporting it.
            lg = value.Lg_h.tolist()
            noise = LG_NOISE_RELATIVE * max(abs(entry) for entry in lg)
            A_rows[row] = [entry if abs(entry) >= noise else 0.0 for entry in lg]
            if value.n_obstacles == 0:
                continue
            b1 = -value.Lf_h - self._class_k(value.h)
            if not (math.isfinite(b1) and math.isfinite(float(value.Lg_h @ value.Lg_h))):
                raise InvalidStateError(
                    f"collision barrier is not finite at this state (h1={value.h}, "
                    f"Lf_h1={value.Lf_h}, Lg_h1={lg})"
                )
            lower[row] = b1
        if any(lower[row] > -inf for row in self._collision_rows):
            in_force.append(COLLISION)
        # The order in which conflicting sector rows are given up: the least critical first.
        critical = sorted(
            ((value.h, row) for row, value in zip(self._collision_rows, values, strict=True)
             if value.n_obstacles > 0),
            reverse=True,
        )  # fmt: skip
        self._sector_drop_order = [row for _, row in critical]
        lower[self._row_thrust_barrier] = h2.lower_bound_tau
        in_force.append(THRUST_BARRIER)
        if fp.rate_limit_rad_s is not None:
            for row, limit in zip(self._rows_rate, fp.rate_limit_rad_s, strict=True):
                lower[row], upper[row] = -limit, limit
            in_force.append(RATE_BOUNDS)
        if fp.max_rate_rad_s is not None:
            # Never beyond what the reference itself asks: the box only limits corrections.
            for k, row in enumerate(self._rows_authority):
                limit = max(fp.max_rate_rad_s, abs(float(u_ref[k])))
                lower[row], upper[row] = -limit, limit
            in_force.append(RATE_AUTHORITY)
        if fp.thrust_limits_n is not None:
            t_min, t_max = fp.thrust_limits_n
            lower[self._row_thrust_bounds] = (t_min - T) / dt_s
            upper[self._row_thrust_bounds] = (t_max - T) / dt_s
            in_force.append(THRUST_BOUNDS)
        kept_all = tuple(in_force)

        if _max_violation(u_ref, A_rows, lower, upper) <= 0.0:
            # u_ref is feasible, hence the unique minimiser of (23): no QP to solve.
            u_safe, status, iterations, relaxed = u_ref.copy(), "inactive", 0, ()
            kept, opened = kept_all, ()
        else:
            ax = self._ax
            for row in self._collision_rows:
                scaled = A_rows[row] * self._inv_sqrt_weights
                norm = math.sqrt(float(scaled @ scaled))
                self._row_norms[row] = norm if norm > 0.0 else 1.0
                unit = scaled / self._row_norms[row]
                for k, col in zip(self._ax_collision[row], (0, 1, 3), strict=True):
                    ax[k] = unit[col]
            self._qp.update(A_values=ax)
            lam = fp.smoothing
            centre = u_ref if lam == 0.0 or self._last_u is None else (
                (u_ref + lam * self._last_u) / (1.0 + lam)
            )  # fmt: skip
            u_safe, status, iterations, relaxed, kept, opened = self._solve_with_relaxation(
                centre, A_rows, lower, upper, kept_all, self._collision_is_singular(centre, lower)
            )
        self._last_u = u_safe
        lo_kept, hi_kept = self._bounds_for(kept, lower, upper, opened)
        violation, active = self._report(u_safe, A_rows, lo_kept, hi_kept, kept)
        delta = u_safe - u_ref
        return FilterResult(
            u_safe=u_safe,
            u_ref=u_ref,
            intervention=delta,
            qp_cost=float(delta @ (self._weights * delta)),
            h1=cbf.h,
            h2=h2.h,
            Lf_h1=cbf.Lf_h,
            Lg_h1=cbf.Lg_h.copy(),
            nu0_min=min(value.nu0_min for value in values),
            nu1_min=min(value.nu1_min for value in values),
            nu2_min=min(value.nu2_min for value in values),
            virtual_obstacle_ned=cbf.virtual_obstacle_ned,
            active=active,
            relaxed=relaxed,
            solver_status=status,
            qp_iterations=iterations,
            max_violation=violation,
            n_obstacles=sum(value.n_obstacles for value in values),
            dropped_obstacles=cbf.dropped_non_finite + cbf.dropped_out_of_range,
            compute_time_s=self._timer() - t_start,
        )

    def last_obstacle_weights(self) -> tuple[ObstacleSet, np.ndarray, np.ndarray]:
        """The last step's obstacles, each one's weight in its row's h1 and its row
        (``core/cbf.py``, ``obstacle_weights``): for the flight log, off the loop's budget."""
        if self._last_barrier_inputs is None:
            empty = ObstacleSet.from_points(np.zeros((0, 3)))
            return empty, np.zeros(0), np.zeros(0, dtype=np.intp)
        x, v, R, T, obstacles, params, disturbance = self._last_barrier_inputs
        weights, rows = obstacle_weights(x, v, R, T, obstacles, params, disturbance)
        return obstacles, weights, rows

    def _solve_with_relaxation(
        self,
        u_ref: np.ndarray,
        A_rows: np.ndarray,
        lower: Bounds,
        upper: Bounds,
        in_force: tuple[str, ...],
        collision_singular: bool,
    ) -> tuple[np.ndarray, str, int, tuple[str, ...], tuple[str, ...], tuple[int, ...]]:
        """Solve with every group in force, then give groups up per :meth:`_attempts`."""
        iterations = 0
        tolerance = self.params.constraint_tolerance
        Au_ref = (A_rows @ u_ref).tolist()
        norms = self._row_norms.tolist()
        for relaxed, opened in self._attempts(in_force):
            kept = tuple(n for n in in_force if n not in relaxed)
            if collision_singular and COLLISION in kept:
                continue
            lo, hi = self._bounds_for(kept, lower, upper, opened)
            # u_ref here is the QP's centre: the caller's u_ref, known to violate the full set
            # (a relaxed set may admit it), or the smoothing's blend, which may meet every row
            # and is then the optimum itself. OSQP is not asked: it would say so on stdout
            # (osqp/osqp#785: "Polishing not needed" is printed whatever `verbose` says).
            relaxed = relaxed + tuple(f"{COLLISION}:{self._sector_names[r]}" for r in opened)
            if _max_violation(u_ref, A_rows, lo, hi) <= 0.0:
                status = "inactive" if relaxed else "solved"
                return u_ref.copy(), status, iterations, relaxed, kept, opened
            # Row bounds for z: A u = A u_ref + (A sqrt(P)^-1) z, rows divided by their norms.
            self._qp.update(
                lower=np.array([(b - c) / n for b, c, n in zip(lo, Au_ref, norms, strict=True)]),
                upper=np.array([(b - c) / n for b, c, n in zip(hi, Au_ref, norms, strict=True)]),
            )
            solution = self._qp.solve()
            iterations += solution.iterations
            if solution.status in _INFEASIBLE:
                continue
            u = u_ref + self._inv_sqrt_weights * solution.x
            if solution.status not in _SOLVED or not math.isfinite(float(u @ u)):
                u = u_ref.copy()
            if _max_violation(u, A_rows, lo, hi) > 0.01 * tolerance:
                u = self._repair(u, A_rows, lo, hi)
                if _max_violation(u, A_rows, lo, hi) > tolerance:
                    continue
            return u, _status_name(solution.status), iterations, relaxed, kept, opened
        # The last attempt keeps nothing and returns above; this line is never reached.
        raise AssertionError("relaxation sequence exhausted")

    def _attempts(self, in_force: tuple[str, ...]):
        """(groups given up, collision rows opened) in the order tried: the groups of
        :func:`relaxation_sequence`, the rate authority kept; then, before the collision
        barrier is given up as a whole, its sector rows one by one, the least critical
        (largest h) first, still within the rate authority; then the most critical row alone
        at any rate. Sectors can conflict (a window too low for the speed the vehicle brings
        into it, a floor and a ceiling while the hover throttle is learnt): the nearest
        surface then keeps its row, met by rates the vehicle can fly, rather than every row
        going at once or being met at 390 rad/s."""
        authority = (RATE_AUTHORITY,) if RATE_AUTHORITY in in_force else ()
        for relaxed in relaxation_sequence(tuple(n for n in in_force if n != RATE_AUTHORITY)):
            if relaxed == (COLLISION,):
                others = tuple(n for n in RELAXATION_ORDER if n in in_force and n != COLLISION)
                order = self._sector_drop_order
                for k in range(1, len(order)):
                    yield others, tuple(order[:k])
                if authority:  # the most critical row alone, at any rate
                    yield (*others, *authority), tuple(order[:-1])
            yield (relaxed + authority if COLLISION in relaxed else relaxed), ()

    def _class_k(self, h1: float) -> float:
        return class_k(self.params, h1)

    def _collision_is_singular(self, u_ref: np.ndarray, lower: Bounds) -> bool:
        """True on (or numerically at) the singular set of Prop. 1 in some row: Lg h1 ~ 0
        while u_ref violates (16), so meeting it would take a correction no airframe can fly."""
        for row in self._collision_rows:
            if lower[row] == -math.inf:
                continue
            a = self._A_rows[row]
            shortfall = lower[row] - float(a @ u_ref)
            if shortfall <= 0.0:
                continue
            metric = float(a @ (self._inv_weights * a))
            if metric <= 0.0 or shortfall / math.sqrt(metric) > MAX_CORRECTION_NORM:
                return True
        return False

    def _bounds_for(
        self, kept: tuple[str, ...], lower: Bounds, upper: Bounds, opened: tuple[int, ...] = ()
    ) -> tuple[Bounds, Bounds]:
        """The row bounds with every group not in ``kept``, and the rows ``opened``, opened
        to (-inf, inf)."""
        lo = [-math.inf] * self._n_rows
        hi = [math.inf] * self._n_rows
        for name in kept:
            for row in self._groups[name]:
                if row not in opened:
                    lo[row] = lower[row]
                    hi[row] = upper[row]
        return lo, hi

    def _repair(self, u: np.ndarray, A_rows: np.ndarray, lo: Bounds, hi: Bounds) -> np.ndarray:
        """Project ``u`` (P-metric) onto the kept rows it misses by more than a hair.

        OSQP's polished answers are exact to ~1e-12; this only acts after an inaccurate solve
        (or none: an attempt stopped at ``max_qp_iterations``). Cyclic projections onto one
        row at a time, at most 20 sweeps; plain floats, since on 4-vectors numpy's per-call
        overhead cost more than the arithmetic (2.2 ms a call in a corridor flown with the
        SITL margin, where a third of the steps needed it).
        """
        target = 0.01 * self.params.constraint_tolerance
        w = self._inv_weights.tolist()
        rows = [
            (a, low, high, a[0] * a[0] * w[0] + a[1] * a[1] * w[1] + a[2] * a[2] * w[2]
             + a[3] * a[3] * w[3])
            for a, low, high in zip(A_rows.tolist(), lo, hi, strict=True)
        ]  # fmt: skip
        x0, x1, x2, x3 = u.tolist()
        for _ in range(20):
            worst = 0.0
            for a, low, high, metric in rows:
                value = a[0] * x0 + a[1] * x1 + a[2] * x2 + a[3] * x3
                if value < low - target:
                    goal = low + target
                elif value > high + target:
                    goal = high - target
                else:
                    continue
                if metric <= 0.0:
                    continue
                step = (goal - value) / metric
                x0 += step * w[0] * a[0]
                x1 += step * w[1] * a[1]
                x2 += step * w[2] * a[2]
                x3 += step * w[3] * a[3]
                worst = max(worst, abs(goal - value))
            if worst == 0.0:
                break
        return np.array([x0, x1, x2, x3])

    def _report(
        self,
        u: np.ndarray,
        A_rows: np.ndarray,
        lo: Bounds,
        hi: Bounds,
        kept: tuple[str, ...],
    ) -> tuple[float, tuple[str, ...]]:
        """The largest violation of the kept rows, and the groups with a row at a bound."""
        tol = 10.0 * self.params.constraint_tolerance
        worst = 0.0
        at_bound = []
        for value, low, high in zip((A_rows @ u).tolist(), lo, hi, strict=True):
            worst = max(worst, low - value, value - high)
            margin = tol * (1.0 + abs(value))
            at_bound.append(abs(value - low) <= margin or abs(value - high) <= margin)
        active = tuple(name for name in kept if any(at_bound[r] for r in self._groups[name]))
        return worst, active


Bounds = list[float]


def class_k(params: FilterParams, h1: float) -> float:
    """(16)'s class-K function of ``h1`` (module docstring, "Recovery"): ``alpha1 h1``, and
    below ``recovery_below_h1`` the steeper ``alpha1_recovery`` on the excess."""
    value = params.alpha1 * h1
    if params.alpha1_recovery is not None and h1 < params.recovery_below_h1:
        value += (params.alpha1_recovery - params.alpha1) * (h1 - params.recovery_below_h1)
    return value


def _max_violation(u: np.ndarray, A_rows: np.ndarray, lo: Bounds, hi: Bounds) -> float:
    """Largest amount by which ``u`` misses a row bound (0 when all hold)."""
    worst = 0.0
    for value, low, high in zip((A_rows @ u).tolist(), lo, hi, strict=True):
        worst = max(worst, low - value, value - high)
    return worst


@functools.lru_cache(maxsize=64)
def relaxation_sequence(in_force: tuple[str, ...]) -> tuple[tuple[str, ...], ...]:
    """The sets of constraint groups to give up, tried in this order until the QP is feasible.

    First nothing, then the groups of RELAXATION_ORDER cumulatively (rate bounds, thrust bounds,
    thrust barrier). If even the collision barrier alone cannot hold (the singular set), it is
    given up by itself and the lower-priority groups are brought back, then dropped again in order.
    """
    present = [name for name in RELAXATION_ORDER if name in in_force and name != COLLISION]
    sequence: list[tuple[str, ...]] = [tuple(present[:k]) for k in range(len(present) + 1)]
    if COLLISION in in_force:
        sequence += [(COLLISION, *present[:k]) for k in range(len(present) + 1)]
    return tuple(sequence)


def _status_name(status: osqp.SolverStatus) -> str:
    return status.name.removeprefix("OSQP_").lower()
