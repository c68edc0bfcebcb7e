"""The executed motion: trajectory points and the quintic polynomial between each two.

A controller given points with positions, velocities and accelerations (ROS 2's
``joint_trajectory_controller``, any ``trajectory_msgs/JointTrajectory`` consumer) moves
between two consecutive points on the unique quintic polynomial that matches both points'
position, velocity and acceleration. ``Quintic`` is that motion, evaluated exactly as the
controller does, so that every check the planner makes (limits, collision) is made on what
the arm executes and not on another curve through the same points.

On one interval of length ``h`` with ``tau`` in ``[0, h]`` (per joint):

    q(tau) = c0 + c1 tau + c2 tau^2 + c3 tau^3 + c4 tau^4 + c5 tau^5
    c0 = p0, c1 = v0, c2 = a0 / 2, and with what the first three terms leave at tau = h,
    P = p1 - p0 - v0 h - a0 h^2 / 2,  V = v1 - v0 - a0 h,  A = a1 - a0:
    c3 h^3 = 10 P - 4 V h + A h^2 / 2,
    c4 h^4 = -15 P + 7 V h - A h^2,
    c5 h^5 = 6 P - 3 V h + A h^2 / 2
    (the solution of the three end conditions; tests/core/motion/test_quintic.py checks them).

Two facts the rest of ``app.core.motion`` relies on:

- **Exact peaks.** ``qdd`` is a cubic on each interval, so ``|qdd|`` peaks at an end or at a
  root of the jerk (a quadratic, closed form); ``qd`` is a quartic whose extrema are the roots
  of ``qdd`` (a cubic: Cardano's formula, all intervals in one compiled call); ``q`` peaks at
  an end or a root of ``qd``. ``peaks`` returns the velocity and acceleration maxima per
  interval, ``position_violations`` the intervals that leave the position limits.
- **Exact time scaling.** Stretching every time by ``k`` and dividing velocities by ``k`` and
  accelerations by ``k^2`` gives the same path, ``q_k(k t) = q(t)`` (the interpolant is
  unique), so a collision check made before the scaling holds after it, and the peaks scale
  as ``1/k`` and ``1/k^2``.

Units: seconds, radians, rad/s, rad/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from app.core.arrays import kernel_array


@dataclass(frozen=True, eq=False)
class Quintic:
    """Points ``(t, q, qd, qdd)`` and the quintic between each two. Arrays are read-only.

    ``t`` (K,) seconds, strictly increasing from 0; ``q``, ``qd``, ``qdd`` (K, n).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    coef: np.ndarray = field(init=False, repr=False)
    """(6, K-1, n): ``c0..c5`` of each interval, in ``tau`` from the interval's start."""

    def __post_init__(self) -> None:
        arrays = [np.ascontiguousarray(np.asarray(a, dtype=float))
                  for a in (self.t, self.q, self.qd, self.qdd)]
        t, q, qd, qdd = arrays
        if t.ndim != 1 or len(t) < 1 or q.shape != (len(t), q.shape[1]) or \
                qd.shape != q.shape or qdd.shape != q.shape:
            raise ValueError(f"points of inconsistent shapes: t {t.shape}, q {q.shape}, "
                             f"qd {qd.shape}, qdd {qdd.shape}")
        if len(t) > 1 and not np.all(np.diff(t) > 0.0):
            raise ValueError("point times must be strictly increasing")
        coef = _coefficients(t, q, qd, qdd)  # before the freeze: no copy for the kernel
        for name, a in zip(("t", "q", "qd", "qdd"), arrays):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        coef.setflags(write=False)
        object.__setattr__(self, "coef", coef)

    @cached_property
    def _peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """``peaks`` of this motion, computed once (read-only arrays: the motion is)."""
        vel, acc = interval_peaks(self.coef, self.intervals)
        vel.setflags(write=False)
        acc.setflags(write=False)
        return vel, acc

    def _known_peaks(self, vel: np.ndarray, acc: np.ndarray) -> "Quintic":
        """This motion with its peaks given (derived exactly from another's); returns it."""
        vel, acc = np.array(vel), np.array(acc)
        vel.setflags(write=False)
        acc.setflags(write=False)
        self.__dict__["_peaks"] = (vel, acc)  # cached_property's own slot
        return self

    @property
    def duration(self) -> float:
        """Seconds from the first point to the last."""
        return float(self.t[-1] - self.t[0])

    @property
    def intervals(self) -> np.ndarray:
        """(K-1,) seconds between consecutive points."""
        return np.diff(self.t)

    def sample(self, t):
        """``(q, qd, qdd)`` at time(s) ``t`` (s): (n,) each for a scalar, (m, n) for m times.

        Outside ``[t[0], t[-1]]`` the arm is at the first or last point, at rest."""
        scalar = np.ndim(t) == 0
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        if len(self.t) == 1:
            q = np.repeat(self.q, len(ts), axis=0)
            z = np.zeros_like(q)
            return (q[0], z[0], z[0]) if scalar else (q, z, z.copy())
        inside = (ts >= self.t[0]) & (ts <= self.t[-1])
        tc = np.clip(ts, self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, len(self.t) - 2)
        tau = (tc - self.t[i])[:, None]
        c = self.coef[:, i, :]
        q = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        qd = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
        qdd = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
        qd[~inside] = 0.0
        qdd[~inside] = 0.0
        if scalar:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd

    def sample_dense(self, dt: float):
        """``(t, q, qd, qdd)`` every ``dt`` seconds from the first point, the last sample at
        the last point."""
        t = np.arange(self.t[0], self.t[-1], dt)
        if len(t) == 0 or t[-1] < self.t[-1]:
            t = np.append(t, self.t[-1])
        return (t, *self.sample(t))

    def path_length(self, per_interval: int = 8) -> float:
        """Joint-space length of the motion, radians (each interval sampled ``per_interval``
        times: the points are ~13 ms apart, so this is the arc length to ~1e-6)."""
        if len(self.t) < 2:
            return 0.0
        return float(_path_length(self.t, self.coef, int(per_interval)))

    def peak_ratios(self, vlim, alim) -> tuple[float, float]:
        """Largest ``|qd_j| / vlim_j`` and ``|qdd_j| / alim_j`` over the motion (exact)."""
        if len(self.t) < 2:
            return 0.0, 0.0
        vel, acc = peaks(self)
        return (float(np.max(vel.max(axis=0) / np.asarray(vlim))),
                float(np.max(acc.max(axis=0) / np.asarray(alim))))

    def scaled(self, k: float) -> "Quintic":
        """The same path ``k`` times slower (``k`` > 0): times times ``k``, velocities over
        ``k``, accelerations over ``k^2`` (exact: module docstring)."""
        out = Quintic(self.t * k, self.q, self.qd / k, self.qdd / (k * k))
        if "_peaks" in self.__dict__:  # they scale as the velocities and accelerations do
            vel, acc = self._peaks
            out._known_peaks(vel / k, acc / (k * k))
        return out

    def reversed(self) -> "Quintic":
        """The same motion backwards in time, ``q_r(t) = q(T - t)``: the same geometry, the
        same peaks."""
        T = self.t[-1]
        out = Quintic(T - self.t[::-1], self.q[::-1], -self.qd[::-1], self.qdd[::-1])
        if "_peaks" in self.__dict__:  # the same intervals in the reverse order
            vel, acc = self._peaks
            out._known_peaks(vel[::-1], acc[::-1])
        return out

    def then(self, other: "Quintic") -> "Quintic":
        """This motion followed by ``other``, on one clock; ``other`` must start where this
        one ends, in the same state (the shared point appears once)."""
        end = np.stack([self.q[-1], self.qd[-1], self.qdd[-1]])
        start = np.stack([other.q[0], other.qd[0], other.qdd[0]])
        # np.allclose(end, start, atol=1e-9) in one expression (allclose is ~65 us a call)
        if not np.all(np.abs(end - start) <= 1e-9 + 1e-5 * np.abs(start)):
            raise ValueError("the second motion does not start where the first ends, at the "
                             "same velocity and acceleration")
        shift = self.t[-1] - other.t[0]
        return Quintic(np.concatenate([self.t, other.t[1:] + shift]),
                       np.vstack([self.q, other.q[1:]]), np.vstack([self.qd, other.qd[1:]]),
                       np.vstack([self.qdd, other.qdd[1:]]))

    def inserted(self, times, q, qd, qdd) -> "Quintic":
        """These points plus new ones at ``times`` (strictly inside intervals, none equal to an
        existing time), merged in time order."""
        t = np.concatenate([self.t, np.asarray(times, dtype=float)])
        order = np.argsort(t, kind="stable")
        return Quintic(t[order], np.vstack([self.q, q])[order], np.vstack([self.qd, qd])[order],
                       np.vstack([self.qdd, qdd])[order])


@njit(cache=True)
def _path_length(t, coef, per_interval):
    """``Quintic.path_length``: the sum of the joint-space chords between the positions at
    ``t[i] + (k / per_interval) h_i`` (every interval, ``k < per_interval``) and the end, each
    evaluated on its own interval's polynomial as ``sample`` does (one compiled pass instead
    of ``sample``'s (6, 8K, n) gather)."""
    M, n = coef.shape[1], coef.shape[2]
    prev = np.empty(n)
    cur = np.empty(n)
    total = 0.0
    first = True
    for i in range(M + 1):
        last = i == M
        ii = M - 1 if last else i
        for k in range(1 if last else per_interval):
            if last:
                tau = t[M] - t[M - 1]
            else:
                tau = (t[i] + (k / per_interval) * (t[i + 1] - t[i])) - t[i]
            for j in range(n):
                cur[j] = coef[0, ii, j] + tau * (coef[1, ii, j] + tau * (coef[2, ii, j] + tau * (
                    coef[3, ii, j] + tau * (coef[4, ii, j] + tau * coef[5, ii, j]))))
            if not first:
                d = 0.0
                for j in range(n):
                    d += (cur[j] - prev[j]) ** 2
                total += math.sqrt(d)
            first = False
            prev[:] = cur
    return total


def _coefficients(t, q, qd, qdd) -> np.ndarray:
    """(6, K-1, n) coefficients of the quintic on each interval between the points (module
    docstring; one compiled pass: numpy's two dozen temporaries cost ~0.2 ms a motion, and a
    request builds several)."""
    K, n = q.shape
    out = np.empty((6, max(K - 1, 0), n))
    if K >= 2:
        _interval_coefficients(kernel_array(t), kernel_array(q), kernel_array(qd),
                               kernel_array(qdd), out)
    return out


@njit(cache=True)
def _interval_coefficients(t, q, qd, qdd, out):
    """``c0..c5`` of each interval between the points ``(t, q, qd, qdd)`` into ``out``."""
    for i in range(q.shape[0] - 1):
        h = t[i + 1] - t[i]
        h3 = h * h * h
        for j in range(q.shape[1]):
            p0, v0, a0 = q[i, j], qd[i, j], qdd[i, j]
            P = q[i + 1, j] - p0 - v0 * h - 0.5 * a0 * h * h
            V = (qd[i + 1, j] - v0 - a0 * h) * h
            A = (qdd[i + 1, j] - a0) * h * h
            out[0, i, j] = p0
            out[1, i, j] = v0
            out[2, i, j] = 0.5 * a0
            out[3, i, j] = (10.0 * P - 4.0 * V + 0.5 * A) / h3
            out[4, i, j] = (-15.0 * P + 7.0 * V - A) / (h3 * h)
            out[5, i, j] = (6.0 * P - 3.0 * V + 0.5 * A) / (h3 * h * h)


@njit(cache=True, inline="always")
def at(coef, i, tau, out):
    """The configuration (rad) at ``tau`` into interval ``i`` of the piecewise polynomial
    ``coef`` (d + 1, M, n), lowest power first, into ``out`` (n,) (Horner)."""
    d = coef.shape[0] - 1
    for j in range(coef.shape[2]):
        v = coef[d, i, j]
        for k in range(d - 1, -1, -1):
            v = coef[k, i, j] + tau * v
        out[j] = v


@njit(cache=True)
def positions_at(coef, interval, tau, out):
    """``at`` for each ``tau[p]`` into interval ``interval[p]``, into ``out`` (P, n)."""
    for p in range(interval.shape[0]):
        at(coef, interval[p], tau[p], out[p])


# -- exact peaks ----------------------------------------------------------------------------------


def _real_roots_in(poly: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Real roots in (0, h) of the polynomials ``poly`` (d+1, M), highest power first, for M
    intervals of lengths ``h`` (M,): an (M, d) array with NaN where there is none.

    Roots of a polynomial with a vanishing leading coefficient are those of the lower degree
    (the leading term is dropped until one is not negligible)."""
    d = poly.shape[0] - 1
    M = poly.shape[1]
    out = np.full((M, d), np.nan)
    scale = np.max(np.abs(poly), axis=0)
    for deg in range(d, 0, -1):
        lead = poly[d - deg]
        sel = (np.abs(lead) > 1e-12 * scale) & np.isnan(out[:, 0]) & (scale > 0)
        if deg < d:
            higher = np.abs(poly[: d - deg]).max(axis=0)
            sel &= higher <= 1e-12 * scale
        if not np.any(sel):
            continue
        p = poly[d - deg:, sel] / lead[sel]  # monic, (deg+1, m)
        m = p.shape[1]
        comp = np.zeros((m, deg, deg))
        comp[:, 0, :] = -p[1:].T
        if deg > 1:
            comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        roots = np.linalg.eigvals(comp)
        real = np.where(np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real)),
                        roots.real, np.nan)
        hh = h[sel][:, None]
        real = np.where((real > 0.0) & (real < hh), real, np.nan)
        block = np.full((m, d), np.nan)
        block[:, :deg] = real
        out[sel] = block
    return out


def peaks(qu: Quintic) -> tuple[np.ndarray, np.ndarray]:
    """Per interval and joint, exact ``(max |qd|, max |qdd|)``: (K-1, n) each.

    ``qdd`` is a cubic: its extrema are at the ends or the roots of the jerk (a quadratic);
    ``qd`` is a quartic: its extrema are at the ends or the roots of ``qdd`` (a cubic, by
    Cardano's formula polished with Newton steps), all intervals and joints in one compiled
    call (``_peaks_kernel``). Computed once per motion (read-only arrays); a scaled or reversed
    motion derives its own."""
    return qu._peaks


def interval_peaks(coef: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``peaks`` of quintic coefficients ``coef`` (6, M, n) on intervals of lengths ``h`` (M,)."""
    M, n = coef.shape[1], coef.shape[2]
    vel = np.empty((M, n))
    acc = np.empty((M, n))
    if M:
        _peaks_kernel(np.ascontiguousarray(coef, dtype=float),
                      np.ascontiguousarray(h, dtype=float), vel, acc)
    return vel, acc


# The kernel below evaluates, per interval and joint, the same candidates with the arithmetic
# of the array formulas it replaced (issue 14: those took ~3-6 ms a request in numpy
# temporaries), except the cube root (polar form) and the cubes (products), which move
# Cardano's estimates by rounding only, before the Newton steps (the examples' and six
# canopies' served motions came out bit for bit the same). Its error model is numpy's: a
# division by zero gives inf or NaN, which the candidate filter drops, as before.

_XI = (-0.5, math.sqrt(3.0) / 2.0)
"""A primitive cube root of unity (real, imaginary part): Cardano's three roots are
``C xi^k``."""
_XI2 = (_XI[0] * _XI[0] - _XI[1] * _XI[1], _XI[0] * _XI[1] + _XI[1] * _XI[0])
_THIRD = 1.0 / 3.0


@njit(cache=True, error_model="numpy")
def _bigger(out, value):
    """``np.maximum(out, value)``: NaN when either is (a NaN coefficient gives a NaN peak)."""
    if out != out or value != value:
        return math.nan
    return out if out >= value else value


@njit(cache=True, error_model="numpy")
def _quintic_vel(c1, c2, c3, c4, c5, t):
    """``qd(t)`` of one interval's quintic (rad/s; ``t`` s from its start)."""
    return c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))


@njit(cache=True, error_model="numpy")
def _quintic_acc(c2, c3, c4, c5, t):
    """``qdd(t)`` of one interval's quintic (rad/s^2)."""
    return 2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))


@njit(cache=True, error_model="numpy")
def _quadratic_roots(a, b, c, out, at):
    """The three candidate roots of ``a x^2 + b x + c`` into ``out[at:at + 3]``: the two of
    the quadratic (NaN or inf where there are none) and the linear case's ``-c / b`` (for a
    vanishing ``a``); the caller keeps those that are finite and inside the interval."""
    disc = b * b - 4.0 * a * c
    root = math.sqrt(disc) if disc >= 0.0 else math.nan
    qq = -0.5 * (b + (root if b >= 0.0 else -root))
    out[at] = qq / a
    out[at + 1] = c / qq
    out[at + 2] = -c / b


_COS_THIRD_PI = math.cos(math.pi / 3.0)
_SIN_THIRD_PI = math.sin(math.pi / 3.0)


@njit(cache=True, error_model="numpy")
def _cube_root(re, im):
    """The principal cube root ``(re, im)`` of ``re + i im`` (``z ** (1/3)``), in polar
    form: one real cube root and, off the positive real axis, the angle's third (the complex
    power's logarithm and exponential cost several times as much)."""
    if im == 0.0:
        if re >= 0.0:
            return np.cbrt(re), 0.0
        r = np.cbrt(-re)  # the angle is pi
        return r * _COS_THIRD_PI, r * _SIN_THIRD_PI
    r = np.cbrt(math.hypot(re, im))
    phi = math.atan2(im, re) / 3.0
    return r * math.cos(phi), r * math.sin(phi)


@njit(cache=True, error_model="numpy")
def _cubic_roots(a, b, c, d, out):
    """The real roots of ``a x^3 + b x^2 + c x + d`` into ``out[0:6]`` (NaN where none):
    Cardano's formula then two Newton steps (``out[0:3]``); where ``a`` is negligible, the
    quadratic's candidates (``out[3:6]``). The complex arithmetic is written out in real and
    imaginary parts, as numpy computes it (its division is Smith's). Ill-conditioned when
    ``|a|`` is within ~1e-9..1e-6 of the largest coefficient (a far spurious root): there two
    Newton steps need not reach the roots inside the interval, as with the formulas before."""
    scale = max(abs(a), abs(b), abs(c), abs(d))
    cubic = abs(a) > 1e-9 * scale
    A = a if cubic else 1.0
    B, C, D = b / A, c / A, d / A  # monic: x^3 + B x^2 + C x + D
    d0 = B * B - 3.0 * C
    d1 = 2.0 * (B * B * B) - 9.0 * B * C + 27.0 * D
    disc = d1 * d1 - 4.0 * (d0 * d0 * d0)
    if disc >= 0.0:  # sqrt(disc) is real: the larger of d1 +- it has d1's sign
        sq = math.sqrt(disc)
        big = d1 + sq if abs(d1 + sq) >= abs(d1 - sq) else d1 - sq
        Cr, Ci = _cube_root(0.5 * big, 0.0)
    else:  # sqrt(disc) = i sqrt(-disc): d1 +- it are as large
        Cr, Ci = _cube_root(0.5 * d1, 0.5 * math.sqrt(-disc))
    for k in range(3):
        wr, wi = (1.0, 0.0) if k == 0 else (_XI if k == 1 else _XI2)
        cr, ci = Cr * wr - Ci * wi, Cr * wi + Ci * wr  # C xi^k
        if math.hypot(cr, ci) > 0.0:
            if abs(cr) >= abs(ci):  # d0 / ck
                rat = ci / cr
                scl = 1.0 / (cr + ci * rat)
                qr, qi = d0 * scl, -(d0 * rat) * scl
            else:
                rat = cr / ci
                scl = 1.0 / (ci + cr * rat)
                qr, qi = (d0 * rat) * scl, -d0 * scl
            xr, xi = -(B + cr + qr) * _THIRD, -(ci + qi) * _THIRD  # -(B + ck + d0/ck) / 3
        else:
            xr, xi = -B / 3.0, 0.0
        real = abs(xi) <= 1e-6 * max(1.0, abs(xr))
        r = xr
        for _ in range(2):  # Newton polish
            f = ((r + B) * r + C) * r + D
            df = (3.0 * r + 2.0 * B) * r + C
            if abs(df) > 0.0:
                r = r - f / df
        out[k] = r if cubic and real else math.nan
    _quadratic_roots(b, c, d, out, 3)
    if cubic:
        out[3] = out[4] = out[5] = math.nan


@njit(cache=True, error_model="numpy")
def _peaks_kernel(coef, h, vel, acc):
    """``interval_peaks`` into ``vel``, ``acc`` (M, n): the largest ``|qdd|`` over the ends
    and the roots of the jerk inside the interval; the largest ``|qd|`` over the ends and the
    real roots of ``qdd`` inside it.

    ``qdd`` is monotone between the jerk's roots, so when it has one strict sign at the ends
    and at those roots it has no root inside, ``qd`` is monotone and peaks at an end: Cardano
    (most of the cost) runs only for the other intervals (a few percent of a motion's)."""
    M, n = coef.shape[1], coef.shape[2]
    roots = np.empty(6)
    for i in range(M):
        hi = h[i]
        for j in range(n):
            c1, c2, c3, c4, c5 = (coef[1, i, j], coef[2, i, j], coef[3, i, j], coef[4, i, j],
                                  coef[5, i, j])
            q0 = _quintic_acc(c2, c3, c4, c5, 0.0)
            q1 = _quintic_acc(c2, c3, c4, c5, hi)
            a = _bigger(abs(q0), abs(q1))
            lo, up = min(q0, q1), max(q0, q1)  # NaN: no sign, the roots are looked for
            _quadratic_roots(60 * c5, 24 * c4, 6 * c3, roots, 0)
            for k in range(3):
                t = roots[k]
                if math.isfinite(t) and t > 0.0 and t < hi:
                    qt = _quintic_acc(c2, c3, c4, c5, t)
                    a = _bigger(a, abs(qt))
                    lo, up = min(lo, qt), max(up, qt)
            acc[i, j] = a
            v = _bigger(abs(_quintic_vel(c1, c2, c3, c4, c5, 0.0)),
                        abs(_quintic_vel(c1, c2, c3, c4, c5, hi)))
            if not (lo > 0.0 or up < 0.0):  # qdd may vanish inside: its roots
                _cubic_roots(20 * c5, 12 * c4, 6 * c3, 2 * c2, roots)
                for k in range(6):
                    t = roots[k]
                    if math.isfinite(t) and t > 0.0 and t < hi:
                        v = _bigger(v, abs(_quintic_vel(c1, c2, c3, c4, c5, t)))
            vel[i, j] = v


def position_violations(qu: Quintic, lower: np.ndarray, upper: np.ndarray,
                        acc_max: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Intervals on which some joint leaves ``[lower - tol, upper + tol]`` (rad).

    Between its ends a joint is within ``h^2/8 max|qdd|`` of its chord, which clears most
    intervals at once; the few this bound cannot clear get the exact extrema, at the real
    roots of ``qd`` (a quartic: companion-matrix eigenvalues)."""
    if len(qu.t) < 2:
        return np.zeros(0, dtype=np.int64)
    h = qu.intervals[:, None]
    dev = h * h / 8.0 * acc_max
    lo = np.minimum(qu.q[:-1], qu.q[1:]) - dev
    hi = np.maximum(qu.q[:-1], qu.q[1:]) + dev
    maybe = (lo < lower - tol) | (hi > upper + tol)
    ii, jj = np.nonzero(maybe)
    if len(ii) == 0:
        return np.zeros(0, dtype=np.int64)
    c = qu.coef[:, ii, jj]  # (6, m)
    roots = _real_roots_in(np.array([5 * c[5], 4 * c[4], 3 * c[3], 2 * c[2], c[1]]),
                           qu.intervals[ii])
    taus = np.concatenate([np.zeros((len(ii), 1)), qu.intervals[ii][:, None], roots], axis=1)
    ok = ~np.isnan(taus)
    tau = np.where(ok, taus, 0.0)
    val = np.zeros_like(tau)
    for k in range(5, -1, -1):
        val = val * tau + c[k][:, None]
    out = ok & ((val < lower[jj][:, None] - tol) | (val > upper[jj][:, None] + tol))
    return np.unique(ii[out.any(axis=1)])


def overshoot(vel: np.ndarray, acc: np.ndarray, vlim: np.ndarray, alim: np.ndarray) -> np.ndarray:
    """(M,) time factor each interval needs to be within the limits (<= 1: within them)."""
    return np.maximum((vel / vlim).max(axis=1), np.sqrt((acc / alim).max(axis=1)))


def subdivision(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval ``i`` cut into ``m[i]`` equal pieces: each piece's interval and where it starts
    (the fraction of its interval, ``k / m[i]``), (sum m,) each, in order."""
    m = np.asarray(m, dtype=np.int64)
    owner = np.repeat(np.arange(len(m)), m)
    first = np.repeat(np.cumsum(m) - m, m)  # each interval's first piece
    return owner, (np.arange(len(owner)) - first) / m[owner]


def chord_samples(qu: Quintic, reach: np.ndarray, gap: float,
                  acc_max: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Configurations along the motion so that it stays within ``gap`` metres of arm motion of
    the straight joint chords between consecutive samples.

    On a sub-interval of length ``d`` a joint's deviation from its chord is at most
    ``d^2/8 max|qdd_j|`` (linear interpolation error), so interval ``i`` is cut into
    ``m_i = ceil(h_i sqrt(G_i / (8 gap)))`` pieces, ``G_i = sum_j reach_j max|qdd_j|`` (m per
    radian of joint j; ``acc_max``: the interval maxima of ``peaks``, computed when omitted).
    Returns ``(qs, interval, g)``: the (S, n) samples from the first point to the last, the
    interval of each chord (S-1,) and each chord's own bound (S-1,) metres, at most ``gap``.
    """
    if len(qu.t) < 2:
        return qu.q.copy(), np.zeros(0, dtype=np.int64), np.zeros(0)
    if acc_max is None:
        acc_max = peaks(qu)[1]
    h = qu.intervals
    G = acc_max @ np.asarray(reach, dtype=float)
    m = np.maximum(1, np.ceil(h * np.sqrt(np.maximum(G, 0.0) / (8.0 * gap)))).astype(np.int64)
    owner, frac = subdivision(m)
    qs = np.empty((len(owner) + 1, qu.q.shape[1]))
    positions_at(qu.coef, owner, frac * h[owner], qs[:-1])  # each on its own interval
    qs[-1] = qu.q[-1]
    g = G[owner] * (h[owner] / m[owner]) ** 2 / 8.0
    return qs, owner, g


__all__ = ["Quintic", "chord_samples", "subdivision", "interval_peaks", "overshoot",
           "at", "positions_at",
           "peaks", "position_violations"]
