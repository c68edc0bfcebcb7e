"""The executed motion's quintic: end conditions, exact peaks, exact time scaling."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.motion.quintic import Quintic, chord_samples, peaks, position_violations


def _random(seed: int, k: int = 40, n: int = 6) -> Quintic:
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.08, k - 1))])
    return Quintic(t, rng.normal(size=(k, n)), rng.normal(size=(k, n)),
                   10.0 * rng.normal(size=(k, n)))


@pytest.mark.parametrize("seed", range(3))
def test_each_interval_matches_both_points_state(seed):
    qu = _random(seed)
    for i in range(len(qu.t) - 1):
        # from the right of the start and the left of the end: the polynomial of interval i
        h = qu.t[i + 1] - qu.t[i]
        c = qu.coef[:, i]
        tau = np.array([0.0, h])
        q = sum(c[k] * tau[:, None] ** k for k in range(6))
        qd = sum(k * c[k] * tau[:, None] ** (k - 1) for k in range(1, 6))
        qdd = sum(k * (k - 1) * c[k] * tau[:, None] ** (k - 2) for k in range(2, 6))
        np.testing.assert_allclose(q, qu.q[i:i + 2], atol=1e-9)
        np.testing.assert_allclose(qd, qu.qd[i:i + 2], atol=1e-7)
        np.testing.assert_allclose(qdd, qu.qdd[i:i + 2], atol=1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_peaks_are_the_dense_maxima(seed):
    qu = _random(seed)
    vel, acc = peaks(qu)
    for i in range(len(qu.t) - 1):
        tt = np.linspace(qu.t[i], qu.t[i + 1], 4001)
        _, qd, qdd = qu.sample(tt)
        # never below the dense maximum, and attained (within the sampling's resolution)
        assert np.all(np.abs(qd).max(axis=0) <= vel[i] * (1 + 1e-12))
        assert np.all(np.abs(qdd).max(axis=0) <= acc[i] * (1 + 1e-12))
        np.testing.assert_allclose(np.abs(qd).max(axis=0), vel[i], rtol=1e-5)
        np.testing.assert_allclose(np.abs(qdd).max(axis=0), acc[i], rtol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_peaks_are_the_maxima_at_the_ends_and_the_roots(seed):
    # the compiled kernel against numpy's polynomial roots: |qd| at the ends and the real roots
    # of qdd inside each interval, |qdd| at the ends and the roots of the jerk (also for
    # intervals where qdd has one sign, which the kernel settles without Cardano, and for
    # motions at rest or with joints that do not move)
    qu = _random(seed)
    if seed == 3:
        q = qu.q.copy()
        q[:, :2] = q[0, :2]
        qu = Quintic(qu.t, q, np.where(np.arange(6) < 2, 0.0, qu.qd), np.where(
            np.arange(6) < 2, 0.0, qu.qdd))
    vel, acc = peaks(qu)
    for i, h in enumerate(qu.intervals):
        for j in range(6):
            c = qu.coef[:, i, j]
            d1 = np.polynomial.Polynomial(c).deriv()
            best = []
            for f in (d1, d1.deriv()):
                r = f.deriv().roots() if f.deriv().degree() > 0 else np.zeros(0)
                r = r.real[(np.abs(r.imag) < 1e-9) & (r.real > 0) & (r.real < h)]
                best.append(np.abs(f(np.concatenate([[0.0, h], r]))).max())
            np.testing.assert_allclose([vel[i, j], acc[i, j]], best, rtol=1e-9, atol=1e-12)


def test_scaling_keeps_the_path_and_scales_the_peaks_exactly():
    qu = _random(7)
    k = 1.37
    slow = qu.scaled(k)
    ts = np.linspace(0.0, qu.duration, 997)
    np.testing.assert_allclose(slow.sample(k * ts)[0], qu.sample(ts)[0], atol=1e-9)
    v, a = peaks(qu)
    vs, as_ = peaks(slow)
    np.testing.assert_allclose(vs, v / k, rtol=1e-9)
    np.testing.assert_allclose(as_, a / k**2, rtol=1e-9)


def test_reversed_and_concatenated_motions():
    qu = _random(11)
    back = qu.reversed()
    ts = np.linspace(0.0, qu.duration, 501)
    q, qd, qdd = qu.sample(ts)
    qb, qdb, qddb = back.sample(qu.duration - ts)
    np.testing.assert_allclose(qb, q, atol=1e-9)
    np.testing.assert_allclose(qdb, -qd, atol=1e-7)
    np.testing.assert_allclose(qddb, qdd, atol=1e-5)
    # a motion that ends at rest followed by one that starts there: one clock, one shared point
    z = np.zeros((2, 6))
    a = Quintic(np.array([0.0, 1.0]), np.array([np.zeros(6), np.ones(6)]), z, z)
    b = Quintic(np.array([0.0, 0.5]), np.array([np.ones(6), np.full(6, 2.0)]), z, z)
    ab = a.then(b)
    assert ab.t.tolist() == [0.0, 1.0, 1.5] and np.all(np.diff(ab.t) > 0)
    with pytest.raises(ValueError):
        b.then(a)  # b ends at 2, a starts at 0


def test_times_must_increase_strictly():
    z = np.zeros((2, 6))
    with pytest.raises(ValueError):
        Quintic(np.array([0.0, 0.0]), z, z, z)


def test_chords_stay_within_the_gap():
    qu = _random(5)
    reach = np.full(6, 0.2)
    gap = 1e-3
    qs, owner, g = chord_samples(qu, reach, gap)
    assert np.all(g <= gap * (1 + 1e-12))
    # the motion between consecutive samples is within g of their chord (a fine sampling)
    times = np.concatenate([[0.0], np.cumsum(np.repeat(qu.intervals, np.bincount(owner)) /
                                              np.repeat(np.bincount(owner), np.bincount(owner)))])
    for k in range(0, len(owner), 7):
        tt = np.linspace(times[k], times[k + 1], 51)
        q = qu.sample(tt)[0]
        lam = np.linspace(0.0, 1.0, 51)[:, None]
        chord = qs[k] + lam * (qs[k + 1] - qs[k])
        assert float((np.abs(q - chord) @ reach).max()) <= g[k] * (1 + 1e-9) + 1e-12


def test_position_violations_are_exact():
    # one joint swings past 1.0 inside the interval although both ends are inside
    t = np.array([0.0, 1.0])
    q = np.array([[0.9] + [0.0] * 5, [0.9] + [0.0] * 5])
    qd = np.array([[1.0] + [0.0] * 5, [-1.0] + [0.0] * 5])
    qu = Quintic(t, q, qd, np.zeros((2, 6)))
    top = float(qu.sample(np.linspace(0, 1, 10001))[0][:, 0].max())
    acc = peaks(qu)[1]
    assert position_violations(qu, np.full(6, -3.0), np.full(6, top + 1e-6), acc).size == 0
    assert position_violations(qu, np.full(6, -3.0), np.full(6, top - 1e-6), acc).tolist() == [0]
