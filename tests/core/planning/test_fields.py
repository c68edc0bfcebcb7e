"""Every potential against its force (central differences) and against docs/equations.md.

Sign convention of ``app.core.planning.fields``: functions return the force's magnitude ``f``; the force
is ``-dU/dd * grad(d)``, so for attraction (U grows with d) ``f = dU/dd`` and for repulsion
(U falls with d) ``f = -dU/dd``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.planning import fields as F
from app.core.settings import IAPFFieldSettings

# Table 3 (the plane experiments)
T3 = dict(k_a=1.0, k_r=1.0, d_0=5.0, u_a_max=50.0, k_a1=5.0, k_a2=10.0, u_r_max=50.0, k_r1=4.0, k_r2=8.0)
ARM = IAPFFieldSettings()


def _fd(u, d: float, h: float) -> float:
    return (u(d + h) - u(d - h)) / (2.0 * h)


def _grid(lo: float, hi: float, n: int, avoid=(), margin: float = 0.0) -> np.ndarray:
    g = np.linspace(lo, hi, n)
    for a in avoid:
        g = g[np.abs(g - a) > margin]
    return g


def _check_derivative(u, f, grid, h, sign: float, rtol=1e-6, atol=1e-7):
    """Assert f(d) == sign * dU/dd at every grid point (sign +1 attraction, -1 repulsion)."""
    for d in grid:
        d = float(d)
        fd = sign * _fd(u, d, h)
        assert abs(f(d) - fd) <= atol + rtol * abs(fd), (d, f(d), fd)


# --- classic APF ------------------------------------------------------------------------------


@pytest.mark.parametrize("k_a", [T3["k_a"], 5.0])
def test_apf_attraction(k_a):
    u = lambda d: F.apf_attractive_potential(d, k_a)
    f = lambda d: F.apf_attractive_force(d, k_a)
    _check_derivative(u, f, _grid(0.01, 15.0, 200), 1e-5, +1.0)
    assert f(0.0) == 0.0 and u(0.0) == 0.0
    assert f(3.0) == pytest.approx(3.0 * k_a) and u(3.0) == pytest.approx(4.5 * k_a)


@pytest.mark.parametrize("k_r, d_0", [(T3["k_r"], T3["d_0"]), (0.0005, 0.08)])
def test_apf_repulsion(k_r, d_0):
    u = lambda d: F.apf_repulsive_potential(d, k_r, d_0)
    f = lambda d: F.apf_repulsive_force(d, k_r, d_0)
    h = 1e-7 * d_0
    _check_derivative(u, f, _grid(0.05 * d_0, 1.5 * d_0, 300, avoid=[d_0], margin=3 * h), h, -1.0)
    # Khatib's formula, written out
    for d in _grid(0.01 * d_0, d_0, 50)[:-1]:
        assert f(d) == pytest.approx(k_r * (1 / d - 1 / d_0) / d**2, rel=1e-12)
        assert u(d) == pytest.approx(0.5 * k_r * (1 / d - 1 / d_0) ** 2, rel=1e-12)
    for d in (d_0, d_0 * (1 + 1e-12), 2 * d_0, 1e6):
        assert f(d) == 0.0 and u(d) == 0.0
    # continuous at d_0 (potential and force both tend to 0)
    assert u(d_0 * (1 - 1e-6)) < 1e-9 * k_r / d_0**2 and f(d_0 * (1 - 1e-6)) < 1e-5 * k_r / d_0**3
    # unbounded at contact
    values = [f(d_0 * 10.0**-k) for k in range(1, 8)]
    assert all(b > a for a, b in zip(values, values[1:])) and values[-1] > 1e12 * k_r / d_0**3
    assert f(0.0) == math.inf and u(0.0) == math.inf and f(-1e-3) == math.inf


# --- IAPF attraction ---------------------------------------------------------------------------


def _iapf_att_params():
    return [
        ("table3", T3["k_a"], T3["u_a_max"], T3["k_a1"], T3["k_a2"], 15.0),
        ("arm", ARM.k_a, ARM.u_a_max, ARM.k_a1, ARM.k_a2, 3.0),
    ]


def _paper_attraction_force(d, k_a, u_max, k_a1, k_a2):
    e = math.exp(-(k_a1 * d - k_a2))
    return k_a1 * u_max * e / (1 + e) ** 2 + k_a * d


def _paper_attraction_potential(d, k_a, u_max, k_a1, k_a2):
    return u_max / (1 + math.exp(-(k_a1 * d - k_a2))) + 0.5 * k_a * d * d


@pytest.mark.parametrize("name, k_a, u_max, k_a1, k_a2, d_max", _iapf_att_params())
@pytest.mark.parametrize("blend_kind", ["none", "default", "wide"])
def test_iapf_attraction_force_is_derivative(name, k_a, u_max, k_a1, k_a2, d_max, blend_kind):
    blend = {"none": 0.0, "default": ARM.goal_blend, "wide": 0.3 * k_a2 / k_a1}[blend_kind]
    u = lambda d: F.iapf_attractive_potential(d, k_a, u_max, k_a1, k_a2, blend)
    f = lambda d: F.iapf_attractive_force(d, k_a, u_max, k_a1, k_a2, blend)
    h = 1e-7 * d_max
    grid = np.concatenate([_grid(2 * h, 3 * k_a2 / k_a1, 300), _grid(0.0, d_max, 200)[1:]])
    if blend > 0:
        grid = np.concatenate([grid, _grid(2 * h, 3 * blend, 100)])
        grid = grid[np.abs(grid - blend) > 3 * h]
    _check_derivative(u, f, grid, h, +1.0, rtol=1e-6, atol=1e-6)
    assert u(0.0) == 0.0
    # outside the blend the force is the paper's, and the potential the paper's up to a constant
    for d in grid[grid > max(blend, 1e-3)][::7]:
        assert f(d) == pytest.approx(_paper_attraction_force(d, k_a, u_max, k_a1, k_a2), rel=1e-12)
        const = u(d) - _paper_attraction_potential(d, k_a, u_max, k_a1, k_a2)
        const_far = u(d_max) - _paper_attraction_potential(d_max, k_a, u_max, k_a1, k_a2)
        assert const == pytest.approx(const_far, abs=1e-9 * max(1.0, u_max))


@pytest.mark.parametrize("name, k_a, u_max, k_a1, k_a2, d_max", _iapf_att_params())
def test_iapf_attraction_vanishes_at_goal_with_blend(name, k_a, u_max, k_a1, k_a2, d_max):
    blend = ARM.goal_blend
    f = lambda d: F.iapf_attractive_force(d, k_a, u_max, k_a1, k_a2, blend)
    u = lambda d: F.iapf_attractive_potential(d, k_a, u_max, k_a1, k_a2, blend)
    assert f(0.0) == 0.0
    # continuous: |f(d)| <= (max slope of the step / blend + k_a) d near the goal
    lip = k_a1 * u_max / 4.0 / blend + k_a
    for d in [blend * 10.0**-k for k in range(0, 12)]:
        assert 0.0 <= f(d) <= lip * d * (1 + 1e-12)
    # without the blend the paper's force jumps at the goal by k_a1 U e^-k_a2 / (1+e^-k_a2)^2
    jump = F.iapf_attractive_force(0.0, k_a, u_max, k_a1, k_a2, 0.0)
    assert jump == pytest.approx(k_a1 * u_max * math.exp(-k_a2) / (1 + math.exp(-k_a2)) ** 2, rel=1e-12)
    assert jump > 0.0
    # potentials continuous at the blend radius, with and without the blend both 0 at the goal
    for eps in (1e-9, 1e-12):
        assert abs(u(blend + eps) - u(blend - eps)) <= 4 * eps * f(blend) + 1e-13
        assert abs(f(blend + eps) - f(blend - eps)) <= 1e-6 * max(1.0, f(blend))
    assert F.iapf_attractive_potential(0.0, k_a, u_max, k_a1, k_a2, 0.0) == 0.0


def test_iapf_attraction_step_profile_table3():
    # the step sits at k_a2 / k_a1 = 2 and saturates at U_a,max beyond
    p = (T3["k_a"], T3["u_a_max"], T3["k_a1"], T3["k_a2"], 0.0)
    step = lambda d: F.iapf_attractive_potential(d, *p) - 0.5 * T3["k_a"] * d * d
    assert step(2.0) == pytest.approx(T3["u_a_max"] * (0.5 - 1 / (1 + math.exp(10))), rel=1e-12)
    # saturates at U_a,max less the constant U_a,max s(-k_a2) that zeroes the goal
    assert step(10.0) == pytest.approx(T3["u_a_max"] * (1 - 1 / (1 + math.exp(10))), rel=1e-12)
    slopes = [F.iapf_attractive_force(d, *p) - T3["k_a"] * d for d in np.linspace(0, 4, 401)]
    assert np.argmax(slopes) == 200  # steepest at d = 2
    assert max(slopes) == pytest.approx(T3["k_a1"] * T3["u_a_max"] / 4, rel=1e-12)


# --- IAPF repulsion ----------------------------------------------------------------------------


def _iapf_rep_params():
    return [
        ("table3", T3["u_r_max"], T3["k_r1"], T3["k_r2"], T3["d_0"]),
        ("arm", ARM.u_r_max, ARM.k_r1, ARM.k_r2, ARM.d_0),
    ]


@pytest.mark.parametrize("name, u_max, k_r1, k_r2, d_0", _iapf_rep_params())
def test_iapf_repulsion(name, u_max, k_r1, k_r2, d_0):
    k_r3 = F.iapf_k_r3(u_max, k_r1, k_r2, d_0)
    u = lambda d: F.iapf_repulsive_potential(d, u_max, k_r1, k_r2, k_r3, d_0)
    f = lambda d: F.iapf_repulsive_force(d, u_max, k_r1, k_r2, d_0)
    h = 1e-7 * d_0
    _check_derivative(u, f, _grid(-0.2 * d_0, d_0, 400, avoid=[d_0], margin=3 * h), h, -1.0,
                      rtol=1e-6, atol=1e-7 * u_max)
    # the paper's anti-S force, written out
    for d in _grid(-0.1 * d_0, d_0, 60):
        assert f(d) == pytest.approx(u_max / (1 + math.exp(k_r1 * d - k_r2)), rel=1e-12)
        ref_u = -u_max * d + u_max * math.log(math.exp(k_r1 * d - k_r2) + 1) / k_r1 + k_r3
        assert u(d) == pytest.approx(ref_u, rel=1e-9, abs=1e-9 * u_max * d_0)
    # bounded by U_r,max everywhere, half of it at k_r2 / k_r1
    for d in np.concatenate([_grid(-10 * d_0, 10 * d_0, 2001), [-1e300, 0.0, 1e300]]):
        assert 0.0 <= f(float(d)) <= u_max
    assert f(k_r2 / k_r1) == pytest.approx(u_max / 2, rel=1e-12)
    # zero beyond d_0, potential continuous there (k_r3 makes U_r(d_0) = 0)
    assert f(d_0 * (1 + 1e-12)) == 0.0 and u(d_0 * (1 + 1e-12)) == 0.0 and f(10 * d_0) == 0.0
    assert abs(u(d_0)) <= 1e-12 * u_max * d_0
    assert abs(u(d_0 * (1 - 1e-9)) - u(d_0 * (1 + 1e-9))) <= 1e-9 * u_max * d_0
    # the force it leaves at d_0 is tiny: the cut-off is no real jump
    assert f(d_0) <= 1e-2 * u_max


def test_k_r3_reproduces_table3s_printed_value():
    """Table 3 prints k_r3 = 100 for U_r,max = 50, k_r1 = 4, k_r2 = 8, d_0 = 5: the paper's own
    number, which confirms the signs of the restored potential (docs/equations.md (E11))."""
    assert F.iapf_k_r3(50.0, 4.0, 8.0, 5.0) == pytest.approx(100.0, abs=1e-3)


@pytest.mark.parametrize("name, u_max, k_r1, k_r2, d_0", _iapf_rep_params())
def test_the_repulsive_potential_is_the_work_of_its_force_out_to_d_0(name, u_max, k_r1, k_r2, d_0):
    """With k_r3 (the settings' own for the arm), U_r(d) is the work the force does from d out
    to d_0, integrated numerically from the force alone: the closed-form antiderivative and
    its constant agree with the force they are meant to have, and U_r(d_0) = 0."""
    k_r3 = ARM.k_r3 if name == "arm" else F.iapf_k_r3(u_max, k_r1, k_r2, d_0)
    for d in (0.0, 0.25 * d_0, 0.5 * d_0, 0.9 * d_0):
        s = np.linspace(d, d_0, 20_001)
        force = np.array([F.iapf_repulsive_force(float(x), u_max, k_r1, k_r2, d_0) for x in s])
        work = float(np.sum((force[1:] + force[:-1]) * np.diff(s)) / 2.0)  # trapezoid rule
        u = F.iapf_repulsive_potential(d, u_max, k_r1, k_r2, k_r3, d_0)
        assert u == pytest.approx(work, rel=1e-6, abs=1e-9 * u_max * d_0), (name, d)


def test_numerically_stable_for_extreme_arguments():
    # logistic and softplus must neither overflow nor return NaN far from their centres
    for d in (-1e6, -1e3, 0.0, 1e3, 1e6):
        vals = [
            F.iapf_attractive_force(abs(d), 1.0, 50.0, 5.0, 10.0, 0.0),
            F.iapf_attractive_potential(abs(d), 1.0, 50.0, 5.0, 10.0, 0.01),
            F.iapf_repulsive_force(d, 50.0, 4.0, 8.0, 1e7),
            F.iapf_repulsive_potential(d, 50.0, 4.0, 8.0, 0.0, 1e7),
        ]
        assert all(math.isfinite(v) for v in vals), (d, vals)
