"""The composite collision CBF h1 of the paper, eqs. (13)-(17), derived from the chain.

With ``d_i = x - x_i`` and ``a = g e3 - (T/m) R e3`` (eq. 9b), the chain (13)-(14) is

    nu0 = |d|^2 - eps^2
    nu1 = 2 d.v - p0 nu0
    nu2 = 2|v|^2 + 2 d.a - 2 p0 d.v - p1 nu1
    Lf nu2 = 6 v.a - 2 p0 (|v|^2 + d.a) - p1 (2|v|^2 + 2 d.a - 2 p0 d.v)
    Lg nu2 = (2/m) d^T R [T [e3]x, -e3]          (a' = (1/m) R (T [e3]x Omega - e3 tau))

and the composition (15) with ``s_i = tanh(nu2_i / gamma)`` is

    h1 = -(gamma/kappa) log sum_i exp(-kappa s_i)
    w_i = softmax(-kappa s)_i * sech^2(nu2_i / gamma),   Lf h1 = sum w_i Lf nu2_i,
    Lg h1 = sum w_i Lg nu2_i = (2/m) (sum w_i d_i)^T R [T [e3]x, -e3].

The printed right-hand side of (16) is not used: it has slips (a factor T on the tau column,
weights that do not sum as written). Lg h1 is written with the virtual obstacle (17),
``x_hat = sum w_i x_i / sum w_i``, as ``(2 W/m) (x - x_hat)^T R [T [e3]x, -e3]``, W = sum w_i.

A known disturbance (beyond the paper). Model (9b) has no drag and no wind; a vehicle held
by a 2.8 m/s side wind against a pillar settled 0.40 m from it (eps 0.5), the barrier
crediting the tilt that only cancelled the wind as acceleration away from the surface. The
app's estimate of the unmodelled acceleration (``core/disturbance.py``) is added to ``a``:
``a = g e3 - (T/m) R e3 + d``, with d taken as constant over a tick (its derivative is not
in Lf h1; it is low-passed over 0.4 s and bounded).

Obstacles that appear to move (beyond the paper). The map is registered with PX4's estimate,
and the estimate drifts: in the estimate's frame a static trunk moves at the estimate's
velocity error (0.1-0.4 m/s rms on SIH, docs/px4.md, "Flying PX4"), and the model's acceleration
is off by the wind, the mass and the thrust curve. The paper's chain takes every x_i as
static, so an error of 0.3 m/s towards a surface is flown straight through eps. Each
obstacle is therefore taken as approaching along ``n_i = d_i / |d_i|`` at ``delta_v`` and
accelerating towards the vehicle at ``delta_a`` (the direction frozen over a tick): the chain
is written for the relative motion

    v_i = v - delta_v n_i,   a_i = a - delta_a n_i,
    d.v_i = d.v - delta_v |d|,          |v_i|^2 = |v|^2 - 2 delta_v d.v / |d| + delta_v^2,
    d.a_i = d.a - delta_a |d|,          v_i.a_i = v.a - (delta_a d.v + delta_v d.a) / |d|
                                                  + delta_v delta_a,

and nu0, nu1, nu2 and Lf nu2 above hold with v, a replaced by v_i, a_i (the relative
acceleration's derivative is still a', so Lg nu2 is unchanged). For nu1 this is exactly the
worst case over every obstacle velocity of norm <= delta_v (``d.v_i`` is smallest along
n_i); it keeps the vehicle where it could still stop if the surface came at it, e.g. at rest
beside a wall nu1 >= 0 needs ``|d|^2 - eps^2 >= 2 delta_v |d| / (-p0)``: 0.61 m instead of
0.5 at delta_v = 0.3. delta_v = delta_a = 0 is the paper's chain.

``|d|^2, d.v, d.a`` are affine in ``[xi; |xi|^2; 1]`` (prepared once per obstacle set), so
one (3 x 5) @ (5 x N) product gives them for every obstacle at once; the rest is elementwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .obstacles import ObstacleSet
from .params import CBFParams

Vec3f = tuple[float, float, float]

# cosh overflows float64 past |y| ~ 710; sech^2 is 0 to float64 precision long before 350.
_SECH_ARG_CLIP = 350.0


class CompositeCBFValue(NamedTuple):
    """h1 of (15) and its Lie derivatives along model (9) at one state.

    ``Lg_h`` has shape (4,) for ``u = [Omega_x, Omega_y, Omega_z, tau]``; its yaw-rate entry is
    exactly 0. For an empty obstacle set ``h`` is +inf and both derivatives are zero.
    (A NamedTuple: immutable, and a third of the cost of a frozen dataclass at 100 Hz.)
    """

    h: float
    Lf_h: float
    Lg_h: np.ndarray
    nu0_min: float
    nu1_min: float
    nu2_min: float
    weight_sum: float
    virtual_obstacle_ned: np.ndarray | None
    n_obstacles: int
    dropped_non_finite: int
    dropped_out_of_range: int


class CBFWorkspace:
    """Scratch buffers for :func:`composite_cbf`, reused between ticks of one caller.

    Large temporaries would otherwise be fresh ``mmap`` allocations on every call (a page-fault
    storm at 65,536 points). A workspace belongs to one thread.
    """

    def __init__(self) -> None:
        self._n = -1
        self.chains = np.empty((3, 0))
        self.s = np.empty(0)
        self.e = np.empty(0)
        self.c = np.empty(0)
        self._margin_n = -1

    def buffers(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if n != self._n:
            self._n = n
            self.chains = np.empty((3, n))
            self.s = np.empty(n)
            self.e = np.empty(n)
            self.c = np.empty(n)
        return self.chains, self.s, self.e, self.c

    def margin_buffers(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(base (3, n), lf (n), r (n), t (n))``, only for a chain with margins."""
        if n != self._margin_n:
            self._margin_n = n
            self.base, self.lf = np.empty((3, n)), np.empty(n)
            self.r, self.t = np.empty(n), np.empty(n)
        return self.base, self.lf, self.r, self.t


def _empty_value(obstacles: ObstacleSet) -> CompositeCBFValue:
    inf = math.inf
    return CompositeCBFValue(
        h=inf,
        Lf_h=0.0,
        Lg_h=np.zeros(4),
        nu0_min=inf,
        nu1_min=inf,
        nu2_min=inf,
        weight_sum=0.0,
        virtual_obstacle_ned=None,
        n_obstacles=0,
        dropped_non_finite=obstacles.dropped_non_finite,
        dropped_out_of_range=obstacles.dropped_out_of_range,
    )


def composite_cbf(
    x: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    T: float,
    obstacles: ObstacleSet | np.ndarray,
    params: CBFParams,
    workspace: CBFWorkspace | None = None,
    disturbance_ned_m_s2: np.ndarray | None = None,
) -> CompositeCBFValue:
    """Evaluate h1 (15), Lf h1, Lg h1 (16, re-derived) and the virtual obstacle (17).

    ``x, v`` NED [m, m/s], ``R`` body-to-NED, ``T`` thrust [N], ``obstacles`` an (N, 3) NED
    array or a prepared :class:`ObstacleSet` (non-finite rows are dropped and counted). The
    state is not validated here; :class:`~companion.core.filter.SafetyFilter` does that.
    ``disturbance_ned_m_s2``: an acceleration model (9b) does not have (wind, drag), added to
    ``a`` and taken as constant over the tick (module docstring, "A known disturbance").
    """
    obs = obstacles if isinstance(obstacles, ObstacleSet) else ObstacleSet.from_points(obstacles)
    n = obs.count
    # No-ops for float64 arrays; lets library callers pass lists or tuples.
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    if n == 0:
        return _empty_value(obs)
    ws = workspace if workspace is not None else CBFWorkspace()
    chain = _prepare(x, v, R, T, obs, params, ws, disturbance_ned_m_s2)
    return _compose(chain, obs, ws)


# The directions of the sectors, in the order sector_cbfs returns them.
SECTOR_NAMES = ("north", "east", "down", "south", "west", "up")


def sector_labels(obstacles: ObstacleSet, x: np.ndarray) -> np.ndarray:
    """Each obstacle's sector (an index into SECTOR_NAMES): the face of the NED cube around
    the vehicle at ``x`` that the direction towards it leaves through (its largest component
    and that component's sign)."""
    x_rel = np.asarray(x, dtype=np.float64) - obstacles.center_ned
    towards = obstacles.augmented_rows[0:3] - x_rel[:, None]  # x_i - x
    return np.argmax(np.concatenate((towards, -towards)), axis=0)


def sector_cbfs(
    x: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    T: float,
    obstacles: ObstacleSet,
    params: CBFParams,
    workspace: CBFWorkspace | None = None,
    disturbance_ned_m_s2: np.ndarray | None = None,
) -> tuple[CompositeCBFValue, ...]:
    """The composite (15)-(17) once per sector of directions around the vehicle (beyond the
    paper), in the order of SECTOR_NAMES; an empty sector's h is +inf.

    Why: h1's gradient is the weighted sum of the obstacles' ``d_i``, and between surfaces on
    opposite sides at similar nu2 those cancel. In a window (sill 0.9 m below, lintel 0.5 m
    above) the generated-world campaign found Lg h1 = [0.08, -0.03, 0, -0.001]: the singular
    set of Prop. 1, reached in an ordinary opening. Meeting (16) there took an 18 rad/s roll
    command; one tick later the tilt had made the sill the heavier side, the reference's
    +300 N/s thrust rate met (16) as written, and the vehicle climbed into the lintel. One row
    per sector keeps surfaces on opposite sides in different rows (within a sector the
    directions are at most 109 deg apart, so their terms cannot cancel), and every row is a
    CBF of its own: ``h_k <= gamma min tanh(nu2_i / gamma)`` over its obstacles, so all rows
    >= 0 still means every nu2_i >= 0, the paper's guarantee point by point. With one sector
    this is the paper's h1.
    """
    obs = obstacles
    if obs.count == 0:
        return tuple(_empty_value(obs) for _ in SECTOR_NAMES)
    x = np.asarray(x, dtype=np.float64)
    ws = workspace if workspace is not None else CBFWorkspace()
    v, R = np.asarray(v, dtype=np.float64), np.asarray(R, dtype=np.float64)
    chain = _prepare(x, v, R, T, obs, params, ws, disturbance_ned_m_s2)
    return tuple(_compose_sectors(chain, obs, sector_labels(obs, x)))


def obstacle_weights(
    x: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    T: float,
    obstacles: ObstacleSet,
    params: CBFParams,
    disturbance_ned_m_s2: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(lambda (N,), labels (N,))``: each obstacle's weight in its row's h1 and its row.

    ``lambda_i = w_i / W`` with ``w_i = softmax(-kappa s)_i sech^2(nu2_i / gamma)`` and W the
    sum over the obstacles of the same row (one row, or one per sector with ``params.sectors``
    6): the weights of the virtual obstacle (17), ``x_hat = sum lambda_i x_i``, and the share
    each obstacle has of Lf h1 and Lg h1 (16). For the flight log, not the loop: it prepares
    the chain again.
    """
    n = obstacles.count
    labels = np.zeros(n, dtype=np.intp)
    if n == 0:
        return np.zeros(0), labels
    x, v, R = (np.asarray(a, dtype=np.float64) for a in (x, v, R))
    chain = _prepare(x, v, R, T, obstacles, params, CBFWorkspace(), disturbance_ned_m_s2)
    if params.sectors != 1:
        labels = sector_labels(obstacles, x)
    s = np.tanh(chain.chains[2])
    s_min = np.full(len(SECTOR_NAMES), np.inf)
    np.minimum.at(s_min, labels, s)
    c = np.empty(n)
    _sech_squared(chain.chains[2], c)
    w = np.exp(params.kappa * (s_min[labels] - s)) / c
    totals = np.bincount(labels, weights=w, minlength=len(SECTOR_NAMES))
    return w / np.where(totals[labels] > 0.0, totals[labels], 1.0), labels


def _prepare(
    x: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    T: float,
    obs: ObstacleSet,
    params: CBFParams,
    ws: CBFWorkspace,
    disturbance_ned_m_s2: np.ndarray | None,
) -> _Chain:
    """The chain (13)-(14) of every obstacle at one state, into ``ws``'s buffers."""
    chains = ws.buffers(obs.count)[0]
    m, g, eps = params.mass, params.g, params.eps
    p0, p1, gamma = params.p0, params.p1, params.gamma
    cx, cy, cz = obs.center_ned.tolist()
    x0, x1, x2 = x.tolist()
    xr0, xr1, xr2 = x0 - cx, x1 - cy, x2 - cz
    v0, v1, v2 = v.tolist()
    t_m = float(T) / m
    r02, r12, r22 = R[:, 2].tolist()
    a0, a1, a2 = -t_m * r02, -t_m * r12, g - t_m * r22
    if disturbance_ned_m_s2 is not None:
        d0, d1, d2 = np.asarray(disturbance_ned_m_s2, dtype=np.float64).tolist()
        a0, a1, a2 = a0 + d0, a1 + d1, a2 + d2
    xx = xr0 * xr0 + xr1 * xr1 + xr2 * xr2
    xv = xr0 * v0 + xr1 * v1 + xr2 * v2
    xa = xr0 * a0 + xr1 * a1 + xr2 * a2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    va = v0 * a0 + v1 * a1 + v2 * a2

    # Rows of coefficients over [xi_0, xi_1, xi_2, |xi|^2, 1], from d = (x - c) - xi:
    #   |d|^2 = [-2 xr, 1, |xr|^2],  d.v = [-v, 0, xr.v],  d.a = [-a, 0, xr.a]
    # pushed through nu0 = |d|^2 - eps^2, nu1 = 2 d.v - p0 nu0,
    # nu2 = 2|v|^2 + 2 d.a - 2 p0 d.v - p1 nu1 (divided by gamma),
    # Lf nu2 = 6 v.a - 2 p0 (|v|^2 + d.a) - p1 (2|v|^2 + 2 d.a - 2 p0 d.v).
    nu0_c = xx - eps * eps
    nu1_c = 2.0 * xv - p0 * nu0_c
    inv_g = 1.0 / gamma
    k_nu1 = [2.0 * (p0 * xr0 - v0), 2.0 * (p0 * xr1 - v1), 2.0 * (p0 * xr2 - v2), -p0, nu1_c]
    k_nu2 = [
        inv_g * (-2.0 * a0 + 2.0 * p0 * v0 - p1 * k_nu1[0]),
        inv_g * (-2.0 * a1 + 2.0 * p0 * v1 - p1 * k_nu1[1]),
        inv_g * (-2.0 * a2 + 2.0 * p0 * v2 - p1 * k_nu1[2]),
        inv_g * p0 * p1,
        inv_g * (2.0 * vv + 2.0 * xa - 2.0 * p0 * xv - p1 * nu1_c),
    ]
    lf_a, lf_v = 2.0 * (p0 + p1), -2.0 * p0 * p1
    k_lf = (
        lf_a * a0 + lf_v * v0,
        lf_a * a1 + lf_v * v1,
        lf_a * a2 + lf_v * v2,
        0.0,
        6.0 * va - 2.0 * (p0 + p1) * vv - lf_a * xa - lf_v * xv,
    )
    K = np.array(((-2.0 * xr0, -2.0 * xr1, -2.0 * xr2, 1.0, nu0_c), k_nu1, k_nu2))
    np.matmul(K, obs.augmented_rows, out=chains)
    lf_extra = None
    if params.delta_v > 0.0 or params.delta_a > 0.0:
        lf_extra = _add_margins(chains, obs, ws, (xr0, xr1, xr2), (v0, v1, v2), (a0, a1, a2),
                                (xx, xv, xa), params)  # fmt: skip
    return _Chain(chains, lf_extra, k_lf, (xr0, xr1, xr2), R, float(T), params)


class _Chain(NamedTuple):
    """One tick's per-obstacle chain (3, N) = [nu0, nu1, nu2 / gamma] and what composing needs."""

    chains: np.ndarray
    lf_extra: np.ndarray | None  # each obstacle's change of Lf nu2 from the margins
    k_lf: tuple[float, float, float, float, float]  # Lf nu2 over [xi; |xi|^2; 1]
    xr: Vec3f  # x - c
    R: np.ndarray
    T: float
    params: CBFParams


def _compose(chain: _Chain, obs: ObstacleSet, ws: CBFWorkspace) -> CompositeCBFValue:
    """(15)-(17) over every obstacle of a prepared chain."""
    params = chain.params
    kappa = params.kappa
    chains, rows = chain.chains, obs.augmented_rows
    _, s, e, c = ws.buffers(obs.count)
    nu0_min, nu1_min, y_min = chains.min(axis=1).tolist()
    y = chains[2]  # nu2 / gamma
    np.tanh(y, out=s)
    s_min = math.tanh(y_min)
    # Shifted log-sum-exp: every exponent is <= 0 (up to rounding), exact for any kappa, N.
    np.subtract(s_min, s, out=e)
    e *= kappa
    np.exp(e, out=e)
    total = float(e.sum())
    _sech_squared(y, c)
    np.divide(e, c, out=e)  # e_i sech^2_i, the unnormalised weights
    # Sums [sum w xi, sum w |xi|^2, sum w]: everything per-obstacle left in h1's derivatives
    # is affine in [xi; |xi|^2; 1], so these five numbers carry all of it.
    sums = (rows @ e).tolist()
    extra = None if chain.lf_extra is None else float(chain.lf_extra @ e)
    return _value(chain, obs, obs.count, (nu0_min, nu1_min, y_min), total, sums, extra)


def _compose_sectors(chain: _Chain, obs: ObstacleSet, labels: np.ndarray) -> list:
    """(15)-(17) once per sector label (0 .. len(SECTOR_NAMES) - 1), all sectors in one
    pass over the obstacles: each sector's log-sum-exp is shifted by its own minimum."""
    params = chain.params
    k = len(SECTOR_NAMES)
    chains, rows = chain.chains, obs.augmented_rows
    counts = np.bincount(labels, minlength=k)
    minima = np.full((3, k), np.inf)
    for row in range(3):
        np.minimum.at(minima[row], labels, chains[row])
    y = chains[2]
    s = np.tanh(y)
    s_min = np.tanh(minima[2])
    e = np.exp(params.kappa * (s_min[labels] - s))
    totals = np.bincount(labels, weights=e, minlength=k)
    c = np.empty_like(y)
    _sech_squared(y, c)
    e /= c
    sums = np.stack([np.bincount(labels, weights=rows[r] * e, minlength=k) for r in range(5)])
    extras = None
    if chain.lf_extra is not None:
        extras = np.bincount(labels, weights=chain.lf_extra * e, minlength=k)
    values = []
    for j in range(k):
        if counts[j] == 0:
            values.append(_empty_value(obs))
            continue
        extra = None if extras is None else float(extras[j])
        minimum = tuple(minima[:, j].tolist())
        values.append(_value(chain, obs, int(counts[j]), minimum, float(totals[j]),
                             sums[:, j].tolist(), extra))  # fmt: skip
    return values


def _sech_squared(y: np.ndarray, out: np.ndarray) -> None:
    np.abs(y, out=out)
    np.minimum(out, _SECH_ARG_CLIP, out=out)
    np.cosh(out, out=out)
    out *= out


def _value(
    chain: _Chain,
    obs: ObstacleSet,
    n: int,
    minima: tuple[float, float, float],
    total: float,
    sums: list[float],
    lf_extra_sum: float | None,
) -> CompositeCBFValue:
    """h1, its derivatives and the virtual obstacle from the weighted sums of one set:
    ``total = sum e_i`` (shifted by the set's minimum s), ``sums`` = sum e_i sech^2_i
    [xi; |xi|^2; 1], ``lf_extra_sum`` the same of the margins' Lf terms."""
    params = chain.params
    gamma, kappa, m = params.gamma, params.kappa, params.mass
    nu0_min, nu1_min, y_min = minima
    inv_total = 1.0 / total
    w_xi0, w_xi1, w_xi2, w_xi_sq, w_total = (value * inv_total for value in sums)
    k_lf = chain.k_lf
    h = gamma * math.tanh(y_min) - (gamma / kappa) * math.log(total)
    lf_h = (
        k_lf[0] * w_xi0 + k_lf[1] * w_xi1 + k_lf[2] * w_xi2 + k_lf[3] * w_xi_sq + k_lf[4] * w_total
    )
    if lf_extra_sum is not None:
        lf_h += lf_extra_sum * inv_total
    # sum_i w_i d_i = W (x - c) - sum_i w_i xi_i, expressed in the body frame.
    xr0, xr1, xr2 = chain.xr
    sd0 = w_total * xr0 - w_xi0
    sd1 = w_total * xr1 - w_xi1
    sd2 = w_total * xr2 - w_xi2
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = chain.R.tolist()
    scale = 2.0 / m
    rb0 = scale * (r00 * sd0 + r10 * sd1 + r20 * sd2)
    rb1 = scale * (r01 * sd0 + r11 * sd1 + r21 * sd2)
    rb2 = scale * (r02 * sd0 + r12 * sd1 + r22 * sd2)
    # r^T [e3]x Omega = Omega . (r x e3) = r_y Omega_x - r_x Omega_y.
    T = chain.T
    lg_h = np.array((T * rb1, -T * rb0, 0.0, -rb2))

    virtual = None
    if w_total > 0.0:
        cx, cy, cz = obs.center_ned.tolist()
        virtual = np.array((cx + w_xi0 / w_total, cy + w_xi1 / w_total, cz + w_xi2 / w_total))
    return CompositeCBFValue(
        h=h,
        Lf_h=lf_h,
        Lg_h=lg_h,
        nu0_min=nu0_min,
        nu1_min=nu1_min,
        nu2_min=gamma * y_min,
        weight_sum=w_total,
        virtual_obstacle_ned=virtual,
        n_obstacles=n,
        dropped_non_finite=obs.dropped_non_finite,
        dropped_out_of_range=obs.dropped_out_of_range,
    )


def _add_margins(
    chains: np.ndarray,
    obs: ObstacleSet,
    ws: CBFWorkspace,
    xr: Vec3f,
    v: Vec3f,
    a: Vec3f,
    dots: Vec3f,
    params: CBFParams,
) -> np.ndarray:
    """The chain's change for obstacles approaching at delta_v, delta_a (module docstring):
    added in place to nu1 and nu2 / gamma; returns each obstacle's change of Lf nu2.

    ``xr`` is x - c, ``dots`` = (|xr|^2, xr.v, xr.a). With ``r = |d|`` and the paper's
    ``d.v, d.a``: change of d.v = -delta_v r, of |v|^2 = -2 delta_v d.v / r + delta_v^2, of
    d.a = -delta_a r, of v.a = -(delta_a d.v + delta_v d.a) / r + delta_v delta_a, pushed
    through (14).
    """
    (xr0, xr1, xr2), (v0, v1, v2), (a0, a1, a2), (xx, xv, xa) = xr, v, a, dots
    dv_m, da_m, p0, p1 = params.delta_v, params.delta_a, params.p0, params.p1
    base, lf, r, t = ws.margin_buffers(obs.count)
    K = np.array(
        (
            (-2.0 * xr0, -2.0 * xr1, -2.0 * xr2, 1.0, xx),
            (-v0, -v1, -v2, 0.0, xv),
            (-a0, -a1, -a2, 0.0, xa),
        )
    )
    np.matmul(K, obs.augmented_rows, out=base)
    dd, dv, da = base  # |d|^2, d.v, d.a per obstacle
    np.sqrt(dd, out=r)
    np.maximum(r, 1e-9, out=r)
    np.divide(dv, r, out=dv)  # d.v / r
    np.divide(da, r, out=da)  # d.a / r
    # Changes: t <- d|v|^2, dd <- d(d.v) (r kept), dv <- d(v.a), da <- d(d.a).
    np.multiply(dv, -2.0 * dv_m, out=t)
    t += dv_m * dv_m
    np.multiply(dv, -da_m, out=dv)
    dv -= dv_m * da
    dv += dv_m * da_m
    np.multiply(r, -dv_m, out=dd)
    np.multiply(r, -da_m, out=da)
    d_vv, d_dv, d_va, d_da = t, dd, dv, da
    # nu1 = 2 d.v - p0 nu0: d_nu1 = 2 d(d.v). nu2 = 2|v|^2 + 2 d.a - 2 p0 d.v - p1 nu1.
    # Lf nu2 = 6 v.a - 2 p0 (|v|^2 + d.a) - p1 (2|v|^2 + 2 d.a - 2 p0 d.v).
    chains[1] += 2.0 * d_dv
    np.multiply(d_vv, 2.0, out=r)  # r <- 2 d|v|^2 + 2 d(d.a) - 2 p0 d(d.v)
    r += 2.0 * d_da
    r -= (2.0 * p0) * d_dv
    np.multiply(d_va, 6.0, out=lf)
    lf -= (2.0 * p0) * d_vv
    lf -= (2.0 * p0) * d_da
    lf -= p1 * r
    r -= (2.0 * p1) * d_dv  # - p1 d_nu1
    r *= 1.0 / params.gamma
    chains[2] += r
    return lf


@dataclass(frozen=True)
class NuChain:
    """Per-obstacle chain (13)-(14) and the Lie derivatives of nu2, computed directly."""

    nu0: np.ndarray
    nu1: np.ndarray
    nu2: np.ndarray
    Lf_nu2: np.ndarray
    Lg_nu2: np.ndarray  # (N, 4)


def nu_chain(
    x: np.ndarray,
    v: np.ndarray,
    R: np.ndarray,
    T: float,
    points_ned: np.ndarray,
    params: CBFParams,
    directions: np.ndarray | None = None,
    disturbance_ned_m_s2: np.ndarray | None = None,
) -> NuChain:
    """Eqs. (13)-(14) obstacle by obstacle from ``d_i = x - x_i`` (the plain, slow reference),
    with each obstacle's relative velocity and acceleration written out as vectors; the
    obstacles approach along ``directions`` (unit rows; default ``d_i / |d_i|``)."""
    m, g, p0, p1 = params.mass, params.g, params.p0, params.p1
    a = np.array([0.0, 0.0, g]) - (T / m) * R[:, 2]
    if disturbance_ned_m_s2 is not None:
        a = a + np.asarray(disturbance_ned_m_s2, dtype=np.float64)
    d = x[None, :] - np.asarray(points_ned, dtype=np.float64)
    n = d / np.linalg.norm(d, axis=1, keepdims=True) if directions is None else directions
    v_rel = v[None, :] - params.delta_v * n
    a_rel = a[None, :] - params.delta_a * n
    dd = np.einsum("ij,ij->i", d, d)
    dv = np.einsum("ij,ij->i", d, v_rel)
    da = np.einsum("ij,ij->i", d, a_rel)
    vv = np.einsum("ij,ij->i", v_rel, v_rel)
    va = np.einsum("ij,ij->i", v_rel, a_rel)
    nu0 = dd - params.eps**2
    nu1 = 2.0 * dv - p0 * nu0
    nu2 = 2.0 * vv + 2.0 * da - 2.0 * p0 * dv - p1 * nu1
    lf_nu2 = 6.0 * va - 2.0 * p0 * (vv + da) - p1 * (2.0 * vv + 2.0 * da - 2.0 * p0 * dv)
    body = d @ R  # rows: (R^T d_i)^T
    scale = 2.0 / m
    lg = np.column_stack(
        (scale * T * body[:, 1], -scale * T * body[:, 0], np.zeros(len(d)), -scale * body[:, 2])
    )
    return NuChain(nu0, nu1, nu2, lf_nu2, lg)
