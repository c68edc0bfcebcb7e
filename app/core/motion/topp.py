"""TOPP-RA compiled: the algorithm ``toppra`` 0.6 runs for ``timing``, in one numba call.

``timing`` needs one thing from TOPP-RA (Pham & Pham 2018): the fastest path speed on a grid
``s_0 < ... < s_N`` along a path ``q(s)``, from rest to rest, under joint velocity limits
``|q'(s_i) sd| <= v`` and joint acceleration limits ``|q'(s) u + q''(s) x| <= a`` (``x = sd^2``,
``u = sdd``). ``toppra`` builds it in Python around a Cython LP solver: about 20 us per grid
stage plus a millisecond of constraint formatting per call (issue 14), several times what the
rest of the timing costs. This module computes the same thing with the same discretisation:

- **Velocity** (toppra's ``JointVelocityConstraint``): ``x_i <= min_j (v_j / |q'_j(s_i)|)^2``,
  capped at ``sd <= 100`` and rounded through single precision as toppra's Cython does.
- **Acceleration** (``JointAccelerationConstraint``, its default *interpolation* scheme): on
  stage ``i`` both ``|q'(s_i) u + q''(s_i) x| <= a`` and, with ``x_{i+1} = x + 2 D_i u``,
  ``|(q'(s_{i+1}) + 2 D_i q''(s_{i+1})) u + q''(s_{i+1}) x| <= a``.
- **Controllable sets** by a backward pass from ``K_N = [0, 0]``: ``K_i`` is the range of ``x``
  over the polygon of ``(u, x)`` that satisfies stage ``i``'s rows and lands in ``K_{i+1}``.
  toppra solves two 2-variable LPs per stage (Seidel); here the polygon's projection on ``x``
  is computed exactly, by eliminating ``u`` (Fourier-Motzkin over the row pairs: every lower
  bound on ``u`` must stay below every upper bound). The same bounds on ``u`` and ``x``
  (+-1e8) as toppra's solver.
- **Greedy forward pass** from ``x_0 = 0``: the largest ``u`` whose ``x_{i+1}`` is
  controllable, then toppra's guard ``x_{i+1} = max(x - 1e-8, 0.9999 x)`` clipped to
  ``K_{i+1}``; a stage with no feasible ``u`` lowers ``x_i`` by 0.1 % and tries again (at most
  10 times), as toppra does.

``tests/core/motion/test_topp.py`` compares the profiles and durations with toppra's on many
seeded paths (toppra stays a test dependency for that). Units: ``s`` in radians of joint
travel, ``x`` in (rad/s)^2 per rad^2 of ``s``, limits in rad/s and rad/s^2.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_MAXSD = 100.0
"""toppra's cap on the path speed from the velocity constraint (``_CythonUtils.MAXSD``)."""
_VAR = 1e8
"""toppra's Seidel solver bounds every ``u`` and ``x`` to +-this (``VAR_MIN``/``VAR_MAX``)."""
_TINY = 1e-8
_SMALL = 1e-5
_MAX_TRIES = 10


@njit(cache=True)
def natural_spline(breaks, knots, out):
    """Coefficients of the natural cubic spline through ``knots`` (K+1, n) at ``breaks``
    (K+1,) into ``out`` (4, K, n): ``q(s) = ((c0 t + c1) t + c2) t + c3``, ``t = s - breaks[p]``
    (scipy's ``CubicSpline(..., bc_type="natural")`` layout). Second derivatives at the knots
    from the tridiagonal system (Thomas algorithm; it is diagonally dominant), zero at both
    ends."""
    K = breaks.shape[0] - 1
    n = knots.shape[1]
    h = np.empty(K)
    for p in range(K):
        h[p] = breaks[p + 1] - breaks[p]
    M = np.zeros((K + 1, n))
    if K >= 2:
        m = K - 1  # unknowns M_1..M_{K-1}
        diag = np.empty(m)
        sup = np.empty(m)
        rhs = np.empty((m, n))
        for r in range(m):
            i = r + 1
            diag[r] = 2.0 * (h[i - 1] + h[i])
            sup[r] = h[i]
            for j in range(n):
                rhs[r, j] = 6.0 * ((knots[i + 1, j] - knots[i, j]) / h[i]
                                   - (knots[i, j] - knots[i - 1, j]) / h[i - 1])
        # forward elimination: the sub-diagonal of row r is h[r] (= h_{i-1})
        for r in range(1, m):
            w = h[r] / diag[r - 1]
            diag[r] -= w * sup[r - 1]
            for j in range(n):
                rhs[r, j] -= w * rhs[r - 1, j]
        for j in range(n):
            M[m, j] = rhs[m - 1, j] / diag[m - 1]
        for r in range(m - 2, -1, -1):
            for j in range(n):
                M[r + 1, j] = (rhs[r, j] - sup[r] * M[r + 2, j]) / diag[r]
    for p in range(K):
        for j in range(n):
            out[0, p, j] = (M[p + 1, j] - M[p, j]) / (6.0 * h[p])
            out[1, p, j] = 0.5 * M[p, j]
            out[2, p, j] = ((knots[p + 1, j] - knots[p, j]) / h[p]
                            - h[p] * (2.0 * M[p, j] + M[p + 1, j]) / 6.0)
            out[3, p, j] = knots[p, j]


def spline_coefficients(breaks: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(4, K, n) natural cubic spline through ``knots`` at ``breaks`` (``natural_spline``)."""
    out = np.empty((4, len(breaks) - 1, knots.shape[1]))
    natural_spline(np.ascontiguousarray(breaks, dtype=float),
                   np.ascontiguousarray(knots, dtype=float), out)
    return out


@njit(cache=True)
def path_derivatives(breaks, coef, grid, piece, d1, d2):
    """``q'(grid)`` and ``q''(grid)`` (N+1, n) into ``d1``, ``d2``; grid point ``i < N`` on
    piece ``piece[i]``, the last on the last piece (its right end)."""
    N = grid.shape[0] - 1
    n = coef.shape[2]
    for i in range(N + 1):
        p = piece[i] if i < N else piece[N - 1]
        t = grid[i] - breaks[p]
        for j in range(n):
            c0, c1, c2 = coef[0, p, j], coef[1, p, j], coef[2, p, j]
            d1[i, j] = (3.0 * c0 * t + 2.0 * c1) * t + c2
            d2[i, j] = 6.0 * c0 * t + 2.0 * c1


@njit(cache=True)
def _velocity_bound(d1, vlim, out):
    """toppra's ``_create_velocity_constraint``: x <= sdmax^2 with sdmax held in single
    precision (its Cython declares it ``float``), at most ``_MAXSD``."""
    for i in range(d1.shape[0]):
        sdmax = np.float32(_MAXSD)
        for j in range(d1.shape[1]):
            g = d1[i, j]
            if g > 0.0:
                sdmax = np.float32(min(vlim[j] / g, np.float64(sdmax)))
            elif g < 0.0:
                sdmax = np.float32(min(-vlim[j] / g, np.float64(sdmax)))
        out[i] = np.float64(sdmax * sdmax)  # squared in single precision too


@njit(cache=True)
def _stage_rows(d1, d2, alim, delta, i, a, b, c):
    """Stage ``i``'s acceleration rows ``a u + b x + c <= 0`` (4n of them, the interpolation
    scheme) into ``a``, ``b``, ``c``; returns how many."""
    n = d1.shape[1]
    k = 0
    for j in range(n):
        a1, b1 = d1[i, j], d2[i, j]
        a2 = d1[i + 1, j] + 2.0 * delta * d2[i + 1, j]
        b2 = d2[i + 1, j]
        for aa, bb in ((a1, b1), (-a1, -b1), (a2, b2), (-a2, -b2)):
            a[k] = aa
            b[k] = bb
            c[k] = -alim[j]
            k += 1
    return k


@njit(cache=True)
def _x_range(a, b, c, rows, xlo, xhi):
    """``[min x, max x]`` over the polygon ``{(u, x): a u + b x + c <= 0, |u| <= _VAR,
    xlo <= x <= xhi}`` by eliminating ``u``; ``(nan, nan)`` when it is empty."""
    lo, hi = xlo, xhi
    # u <= alpha + beta x (a > 0) and u >= alpha + beta x (a < 0); the u box is one of each
    for p in range(rows + 1):
        if p < rows:
            if not a[p] > 0.0:
                if a[p] == 0.0:  # a bound on x alone: b x + c <= 0
                    if b[p] > 0.0:
                        hi = min(hi, -c[p] / b[p])
                    elif b[p] < 0.0:
                        lo = max(lo, -c[p] / b[p])
                    elif c[p] > 0.0:
                        return np.nan, np.nan
                continue
            ap, bp = -c[p] / a[p], -b[p] / a[p]
        else:
            ap, bp = _VAR, 0.0
        for m in range(rows + 1):
            if m < rows:
                if not a[m] < 0.0:
                    continue
                am, bm = -c[m] / a[m], -b[m] / a[m]
            else:
                am, bm = -_VAR, 0.0
            # am + bm x <= ap + bp x
            beta = bm - bp
            gamma = ap - am
            if beta > 0.0:
                hi = min(hi, gamma / beta)
            elif beta < 0.0:
                lo = max(lo, gamma / beta)
            elif gamma < 0.0:
                return np.nan, np.nan
    if lo > hi:
        return np.nan, np.nan
    return lo, hi


@njit(cache=True)
def _u_max(a, b, c, rows, x):
    """The largest ``u`` with ``a u + b x + c <= 0`` for every row and ``|u| <= _VAR``, or nan
    when there is none."""
    lo, hi = -_VAR, _VAR
    for r in range(rows):
        rest = b[r] * x + c[r]
        if a[r] > 0.0:
            hi = min(hi, -rest / a[r])
        elif a[r] < 0.0:
            lo = max(lo, -rest / a[r])
        elif rest > 0.0:
            return np.nan
    if lo > hi:
        return np.nan
    return hi


@njit(cache=True)
def solve(grid, d1, d2, vlim, alim, xs, K):
    """TOPP-RA from rest to rest: ``x = sd^2`` at the grid points into ``xs`` (N+1,) and the
    controllable sets into ``K`` (N+1, 2); returns True, or False when the path is not
    controllable or the forward pass fails (toppra's ``None``)."""
    N = grid.shape[0] - 1
    n = d1.shape[1]
    xbound = np.empty(N + 1)
    _velocity_bound(d1, vlim, xbound)
    rows = 4 * n + 2
    a = np.empty(rows)
    b = np.empty(rows)
    c = np.empty(rows)
    K[N, 0] = 0.0
    K[N, 1] = 0.0
    for i in range(N - 1, -1, -1):
        delta = grid[i + 1] - grid[i]
        k = _stage_rows(d1, d2, alim, delta, i, a, b, c)
        # K_{i+1,lo} <= x + 2 D u <= K_{i+1,hi}
        a[k], b[k], c[k] = -2.0 * delta, -1.0, K[i + 1, 0]
        a[k + 1], b[k + 1], c[k + 1] = 2.0 * delta, 1.0, -K[i + 1, 1]
        lo, hi = _x_range(a, b, c, k + 2, max(-_VAR, 0.0), min(_VAR, xbound[i]))
        if np.isnan(lo):
            return False
        K[i, 0] = max(lo, 0.0)
        K[i, 1] = hi
    xs[0] = 0.0
    if xs[0] + _SMALL < K[0, 0] or K[0, 1] + _SMALL < xs[0]:
        return False
    tries = 0
    i = 0
    while i < N:
        delta = grid[i + 1] - grid[i]
        x = xs[i]
        u = np.nan
        if x <= xbound[i] and x >= 0.0:
            k = _stage_rows(d1, d2, alim, delta, i, a, b, c)
            a[k], b[k], c[k] = -2.0 * delta, -1.0, K[i + 1, 0]
            a[k + 1], b[k + 1], c[k + 1] = 2.0 * delta, 1.0, -K[i + 1, 1]
            u = _u_max(a, b, c, k + 2, x)
        if np.isnan(u):
            if tries < _MAX_TRIES:
                xs[i] = max(x - _TINY, 0.999 * x)
                tries += 1
                continue
            return False
        tries = 0
        x_next = x + 2.0 * delta * u
        x_next = max(x_next - _TINY, 0.9999 * x_next)
        xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
        i += 1
    return True


@njit(cache=True)
def _integral(gt, gs, sd, gu, cum, t):
    """``int_0^t s`` (rad s) of the profile (``timing._integral_of_s``, one time)."""
    if t <= 0.0:
        return 0.0
    N = gu.shape[0]
    T = gt[N]
    tc = min(t, T)
    i = min(max(np.searchsorted(gt, tc, side="right") - 1, 0), N - 1)
    tau = tc - gt[i]
    inside = cum[i] + gs[i] * tau + sd[i] * tau * tau / 2 + gu[i] * tau ** 3 / 6
    return inside + max(t - T, 0.0) * gs[N]


@njit(cache=True, inline="always")
def _speed_and_integral(gt, gs, gx, gu):
    """The path speed at the grid points (``sqrt(gx)``) and ``int_0^{gt[i]} s dt`` at each
    (rad s), the running sums ``_integral`` starts from."""
    N = gu.shape[0]
    sd = np.sqrt(gx)
    cum = np.zeros(N + 1)
    for i in range(N):
        h = gt[i + 1] - gt[i]
        cum[i + 1] = cum[i] + gs[i] * h + sd[i] * h * h / 2 + gu[i] * h ** 3 / 6
    return sd, cum


@njit(cache=True)
def smoothed_times(gt, gs, gx, gu, w, targets, out):
    """Times (s) at which the profile averaged over ``w`` seconds, ``(1/w) int_{t-w}^t s``,
    reaches each path parameter of ``targets`` (``timing._time_at``): bisection on that
    monotone function, 36 halvings of ``[0, T + w]`` (below a nanosecond)."""
    N = gu.shape[0]
    sd, cum = _speed_and_integral(gt, gs, gx, gu)
    for k in range(targets.shape[0]):
        lo, hi = 0.0, gt[N] + w
        for _ in range(36):
            mid = 0.5 * (lo + hi)
            if (_integral(gt, gs, sd, gu, cum, mid)
                    - _integral(gt, gs, sd, gu, cum, mid - w)) / w < targets[k]:
                lo = mid
            else:
                hi = mid
        out[k] = 0.5 * (lo + hi)


@njit(cache=True, inline="always")
def _path_state(gt, gs, sd, gu, t):
    """``(s, sd)`` of the profile at time ``t`` (s): at rest before 0 and after the end."""
    N = gu.shape[0]
    tc = min(max(t, 0.0), gt[N])
    i = min(max(np.searchsorted(gt, tc, side="right") - 1, 0), N - 1)
    tau = tc - gt[i]
    s = min(max(gs[i] + sd[i] * tau + 0.5 * gu[i] * tau * tau, gs[i]), gs[i + 1])
    v = max(sd[i] + gu[i] * tau, 0.0) if 0.0 < t < gt[N] else 0.0
    return s, v


@njit(cache=True)
def smoothed_states(gt, gs, gx, gu, breaks, coef, w, t, q, qd, qdd):
    """``(q, qd, qdd)`` at the times ``t`` of the profile averaged over ``w`` seconds on the
    path ``coef`` (the cubic pieces on ``breaks``), into ``q``, ``qd``, ``qdd`` (m, n): the
    path speed and acceleration are the profile's averaged, ``sd~(t) = (s(t) - s(t-w)) / w``,
    ``sdd~(t) = (sd(t) - sd(t-w)) / w`` (``timing.SMOOTHING_S``)."""
    N = gu.shape[0]
    sd, cum = _speed_and_integral(gt, gs, gx, gu)
    P = breaks.shape[0] - 1
    for k in range(t.shape[0]):
        tk = t[k]
        s_t = (_integral(gt, gs, sd, gu, cum, tk) - _integral(gt, gs, sd, gu, cum, tk - w)) / w
        s_t = min(max(s_t, breaks[0]), breaks[P])
        s1, v1 = _path_state(gt, gs, sd, gu, tk)
        s0, v0 = _path_state(gt, gs, sd, gu, tk - w)
        if tk - w <= 0.0:
            s0 = 0.0
        speed = (s1 - s0) / w
        accel = (v1 - v0) / w
        p = min(max(np.searchsorted(breaks, s_t, side="right") - 1, 0), P - 1)
        sig = s_t - breaks[p]
        for j in range(coef.shape[2]):
            c0, c1, c2, c3 = coef[0, p, j], coef[1, p, j], coef[2, p, j], coef[3, p, j]
            d1 = (3.0 * c0 * sig + 2.0 * c1) * sig + c2
            q[k, j] = ((c0 * sig + c1) * sig + c2) * sig + c3
            qd[k, j] = d1 * speed
            qdd[k, j] = (6.0 * c0 * sig + 2.0 * c1) * speed * speed + d1 * accel


# -- the spline's and the profile's closed forms, for ``timing`` ---------------------------------
# Each kernel computes, per piece or grid interval and joint, what the numpy array formulas
# it replaced computed, operation for operation (issue 14: those temporaries cost ~2 ms a
# request); divisions by zero give inf or NaN (numpy's error model), which the candidate
# filters drop as before.


@njit(cache=True, error_model="numpy")
def grid_points(breaks, step, grid, piece, knot_at, fill):
    """``timing._grid``: every piece ``p`` cut into ``m_p = max(1, ceil(h_p / step))`` equal
    intervals (``np.linspace``'s points: ``start + k (h_p / m_p)``, the last the piece's end).
    With ``fill`` False only counts; returns the number of intervals ``N``. ``grid`` (N+1,),
    ``piece`` (N,) and ``knot_at`` (K+1,) are filled when ``fill``."""
    K = breaks.shape[0] - 1
    N = 0
    if fill:
        grid[0] = breaks[0]
        knot_at[0] = 0
    for p in range(K):
        a, b = breaks[p], breaks[p + 1]
        m = max(1, int(math.ceil((b - a) / step)))
        if fill:
            delta = b - a
            stride = delta / m
            for k in range(1, m):
                if stride == 0.0:  # linspace's path for denormal steps
                    grid[N + k] = k / m * delta + a
                else:
                    grid[N + k] = k * stride + a
            grid[N + m] = b
            for k in range(m):
                piece[N + k] = p
            knot_at[p + 1] = N + m
        N += m
    return N


@njit(cache=True, error_model="numpy")
def spline_position_flags(breaks, coef, lower, upper, tol, bad):
    """``bad[p]`` when a joint of piece ``p`` of the spline ``coef`` leaves
    ``[lower - tol, upper + tol]`` at an end or an extremum (the roots of ``q'``, a quadratic,
    and its linear case)."""
    K = coef.shape[1]
    n = coef.shape[2]
    cands = np.empty(5)
    for p in range(K):
        h = breaks[p + 1] - breaks[p]
        out = False
        for j in range(n):
            c0, c1, c2, c3 = coef[0, p, j], coef[1, p, j], coef[2, p, j], coef[3, p, j]
            disc = 4.0 * c1 * c1 - 12.0 * c0 * c2
            root = math.sqrt(disc) if disc >= 0.0 else math.nan
            cands[0] = 0.0
            cands[1] = h
            cands[2] = (-2.0 * c1 + root) / (6.0 * c0)
            cands[3] = (-2.0 * c1 - root) / (6.0 * c0)
            cands[4] = -c2 / (2.0 * c1)
            for k in range(5):
                t = cands[k]
                if not (math.isfinite(t) and t >= 0.0 and t <= h):
                    t = 0.0
                q = ((c0 * t + c1) * t + c2) * t + c3
                if q < lower[j] - tol or q > upper[j] + tol:
                    out = True
        bad[p] = out


@njit(cache=True, error_model="numpy")
def _largest(values):
    """``np.maximum.reduce`` of a few numbers: NaN when one is."""
    out = values[0]
    for k in range(1, values.shape[0]):
        v = values[k]
        if out != out or v != v:
            return math.nan
        if v > out:
            out = v
    return out


@njit(cache=True, error_model="numpy")
def grid_peaks(breaks, coef, piece, grid, x, u, vel, acc):
    """``timing._peaks``: the largest ``|qd_j|`` and ``|qdd_j|`` (N, n) on every grid interval
    of the profile ``x`` (sd^2 at the grid points), ``u`` (sdd per interval). On interval
    ``i`` with ``tau`` in ``[0, D]``: ``qdd = al + be tau + ga tau^2`` peaks at an end or its
    vertex, ``qd = q'(tau) sqrt(x_i + 2 u tau)`` at an end or a root of ``qdd``."""
    N = grid.shape[0] - 1
    n = coef.shape[2]
    a3 = np.empty(3)
    v5 = np.empty(5)
    ts = np.empty(5)
    for i in range(N):
        p = piece[i]
        sig = grid[i] - breaks[p]
        D = grid[i + 1] - grid[i]
        xi = x[i]
        uu = u[i]
        for j in range(n):
            c0, c1, c2 = coef[0, p, j], coef[1, p, j], coef[2, p, j]
            A = 6.0 * c0 * sig + 2.0 * c1  # q'' at the interval's start
            C = (3.0 * c0 * sig + 2.0 * c1) * sig + c2  # q' at the interval's start
            al = A * xi + uu * C
            be = 3.0 * uu * A + 6.0 * c0 * xi
            ga = 15.0 * c0 * uu
            disc = be * be - 4.0 * al * ga
            root = math.sqrt(disc) if disc >= 0.0 else math.nan
            qq = -0.5 * (be + (root if be >= 0.0 else -root))
            ts[0] = 0.0
            ts[1] = D
            ts[2] = qq / ga
            ts[3] = al / qq
            ts[4] = -al / be  # the linear case (ga = 0)
            vertex = -be / (2.0 * ga)
            if not (math.isfinite(vertex) and vertex > 0.0 and vertex < D):
                vertex = 0.0
            for k in range(3):
                t = ts[k] if k < 2 else vertex
                a3[k] = abs(al + (be + ga * t) * t)
            for k in range(5):
                t = ts[k]
                if k >= 2 and not (math.isfinite(t) and t > 0.0 and t < D):
                    t = 0.0
                w = xi + 2.0 * uu * t
                if w < 0.0:
                    w = 0.0
                v5[k] = abs((C + (A + 3.0 * c0 * t) * t) * math.sqrt(w))
            acc[i, j] = _largest(a3)
            vel[i, j] = _largest(v5)


def profile(breaks: np.ndarray, coef: np.ndarray, grid: np.ndarray, piece: np.ndarray,
            vlim: np.ndarray, alim: np.ndarray) -> np.ndarray | None:
    """``x = sd^2`` (N+1,) at ``grid`` for the spline ``coef`` on ``breaks`` (grid interval
    ``i`` inside piece ``piece[i]``), or None when TOPP-RA finds no profile."""
    grid = np.ascontiguousarray(grid, dtype=float)
    N = len(grid) - 1
    n = coef.shape[2]
    d1 = np.empty((N + 1, n))
    d2 = np.empty((N + 1, n))
    path_derivatives(np.ascontiguousarray(breaks, dtype=float), np.ascontiguousarray(coef),
                     grid, np.ascontiguousarray(piece, dtype=np.int64), d1, d2)
    xs = np.empty(N + 1)
    K = np.empty((N + 1, 2))
    ok = solve(grid, d1, d2, np.ascontiguousarray(vlim, dtype=float),
               np.ascontiguousarray(alim, dtype=float), xs, K)
    return xs if ok else None


@njit(cache=True, error_model="numpy")
def refine_spline(knots, vertex, lower, upper, max_dev, rounds):
    """``timing._spline_profile``'s geometry without a collision check, in one call: the
    natural cubic spline through ``knots`` (K+1, n) at their chord lengths, refined until every
    piece is within ``max_dev`` (rad) of the polyline (``h^2 / 8`` times the piece's largest
    ``|q''|``, per joint, Euclidean over the joints) and inside ``[lower, upper]``
    (``spline_position_flags``, 1e-9 rad of slack), every failing piece split at its middle
    (a point of the polyline) in each round, ``rounds`` refinements at most. ``vertex``: the
    index of each waypoint among the knots (moved up by the middles inserted before it).

    Returns ``(ok, knots, vertex, breaks, coef, largest deviation, refinements)``; ``ok``
    False when ``rounds`` refinements did not suffice. The same arithmetic as the numpy
    expressions it replaced, which paid ~0.3 ms of Python a round."""
    n = knots.shape[1]
    refinements = 0
    for refinements in range(rounds + 1):
        K = knots.shape[0] - 1
        breaks = np.empty(K + 1)
        breaks[0] = 0.0
        for i in range(K):
            s = 0.0
            for j in range(n):
                d = knots[i + 1, j] - knots[i, j]
                s += d * d
            breaks[i + 1] = breaks[i] + math.sqrt(s)
        coef = np.empty((4, K, n))
        natural_spline(breaks, knots, coef)
        bad = np.empty(K, dtype=np.bool_)
        spline_position_flags(breaks, coef, lower, upper, 1e-9, bad)
        dev = np.empty(K)
        nbad = 0
        for p in range(K):
            h = breaks[p + 1] - breaks[p]
            s = 0.0
            for j in range(n):
                a = abs(2.0 * coef[1, p, j])
                b = abs(6.0 * coef[0, p, j] * h + 2.0 * coef[1, p, j])
                g = h ** 2 / 8.0 * (b if (b > a or b != b) else a)
                s += g * g
            dev[p] = math.sqrt(s)
            if dev[p] > max_dev:
                bad[p] = True
            if bad[p]:
                nbad += 1
        if nbad == 0:
            return True, knots, vertex, breaks, coef, _largest(dev), refinements
        moved = np.empty_like(vertex)
        for v in range(vertex.shape[0]):
            before = 0
            for p in range(min(vertex[v], K)):
                if bad[p]:
                    before += 1
            moved[v] = vertex[v] + before
        more = np.empty((K + 1 + nbad, n))
        r = 0
        for p in range(K + 1):
            more[r] = knots[p]
            r += 1
            if p < K and bad[p]:
                for j in range(n):
                    more[r, j] = 0.5 * (knots[p, j] + knots[p + 1, j])
                r += 1
        knots, vertex = more, moved
    return False, knots, vertex, np.empty(0), np.empty((4, 0, n)), math.nan, refinements


__all__ = ["grid_peaks", "grid_points", "natural_spline", "path_derivatives", "profile",
           "refine_spline", "smoothed_states", "smoothed_times", "solve", "spline_coefficients",
           "spline_position_flags"]
