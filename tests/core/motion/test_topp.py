"""The compiled TOPP-RA (``motion.topp``) against toppra itself, the independent computation.

On many seeded paths (random polylines through the joint ranges, densified and splined as
``timing`` does, at several grid steps and limit scales) both solve the same problem; the
profiles ``x = sd^2`` and the durations must agree to rounding (the algorithm is the same:
toppra's seidel LPs there, exact elimination here). The spline is checked against scipy's
natural cubic spline (what toppra's ``SplineInterpolator`` builds).
"""

from __future__ import annotations

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint

from app.core.motion import timing, topp


def _toppra_x(breaks, knots, grid, vlim, alim):
    spline = toppra.SplineInterpolator(breaks, knots, bc_type="natural")
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-vlim, vlim])),
        toppra.constraint.JointAccelerationConstraint(np.column_stack([-alim, alim])),
    ]
    algo = toppra.algorithm.TOPPRA(constraints, spline, gridpoints=grid,
                                   parametrizer="ParametrizeConstAccel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    return None if sd is None else np.asarray(sd) ** 2, np.asarray(spline.cspl.c)


def _case(robot, seed):
    rng = np.random.default_rng(seed)
    path = rng.uniform(robot.lower, robot.upper, (int(rng.integers(2, 8)), robot.nq))
    path = path[0] + rng.uniform(0.05, 1.0) * (path - path[0])  # short and long moves
    knots, _ = timing._densify(path, 0.25)
    breaks = timing._chord_params(knots)
    step = float(rng.choice([0.005, 0.02, 0.05]))
    grid, piece, _ = timing._grid(breaks, min(step, breaks[-1] / 16))
    vlim = robot.velocity_limit * rng.uniform(0.05, 1.0)
    alim = robot.acceleration_limit * rng.uniform(0.05, 1.0)
    return knots, breaks, grid, piece, vlim, alim


@pytest.mark.parametrize("seed", range(40))
def test_profile_and_duration_equal_toppra(robot, seed):
    knots, breaks, grid, piece, vlim, alim = _case(robot, seed)
    expected, coef_scipy = _toppra_x(breaks, knots, grid, vlim, alim)
    coef = topp.spline_coefficients(breaks, knots)
    np.testing.assert_allclose(coef, coef_scipy, rtol=0, atol=1e-11)
    x = topp.profile(breaks, coef, grid, piece, vlim, alim)
    assert expected is not None and x is not None
    scale = float(expected.max())
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-9 * scale)
    x[0] = expected[0] = x[-1] = expected[-1] = 0.0
    t_mine = timing._times_of(grid, x)[0][-1]
    t_toppra = timing._times_of(grid, expected)[0][-1]
    assert t_mine == pytest.approx(t_toppra, rel=1e-8)


def test_the_controllable_sets_bound_the_profile(robot):
    """Every x of the forward pass lies in its controllable set, and the velocity bound."""
    knots, breaks, grid, piece, vlim, alim = _case(robot, 7)
    coef = topp.spline_coefficients(breaks, knots)
    d1 = np.empty((len(grid), robot.nq))
    d2 = np.empty_like(d1)
    topp.path_derivatives(breaks, coef, grid, piece, d1, d2)
    xs, K = np.empty(len(grid)), np.empty((len(grid), 2))
    assert topp.solve(grid, d1, d2, vlim, alim, xs, K)
    assert np.all(xs >= K[:, 0] - 1e-12) and np.all(xs <= K[:, 1] + 1e-12)
    assert np.all(np.sqrt(xs)[:, None] * np.abs(d1) <= vlim * (1 + 1e-6))
    # at grid points the acceleration holds (the constraint TOPP-RA enforces there)
    u = np.diff(xs) / (2 * np.diff(grid))
    qdd = d1[:-1] * u[:, None] + d2[:-1] * xs[:-1, None]
    assert np.all(np.abs(qdd) <= alim * (1 + 1e-6) + 1e-9)



def _position_violations(coef, breaks, lower, upper) -> np.ndarray:
    """Pieces (indices) on which some joint leaves its position limits (1e-9 rad of slack)."""
    bad = np.empty(coef.shape[1], dtype=np.bool_)
    topp.spline_position_flags(breaks, coef, np.asarray(lower, dtype=float),
                               np.asarray(upper, dtype=float), 1e-9, bad)
    return np.flatnonzero(bad)


def _numpy_refinement(robot, knots, vertex, max_dev, rounds):
    """The spline's refinement as numpy expressions (``timing``'s helpers, the loop
    ``refine_spline`` compiled): (ok, knots, vertex, breaks, coef, deviation, refinements)."""
    for refinements in range(rounds + 1):
        breaks = timing._chord_params(knots)
        coef = topp.spline_coefficients(breaks, knots)
        h = np.diff(breaks)
        dev = np.linalg.norm(h[:, None] ** 2 / 8.0 * timing._second_derivative_bound(coef, breaks),
                             axis=1)
        bad = np.union1d(np.flatnonzero(dev > max_dev),
                         _position_violations(coef, breaks, robot.lower, robot.upper))
        if not len(bad):
            return True, knots, vertex, breaks, coef, float(dev.max()), refinements
        vertex = vertex + np.searchsorted(bad, vertex)
        knots = np.insert(knots, bad + 1, 0.5 * (knots[bad] + knots[bad + 1]), axis=0)
    return False, knots, vertex, None, None, None, refinements


@pytest.mark.parametrize("seed", range(12))
def test_the_compiled_refinement_is_the_numpy_one(robot, seed):
    """``refine_spline`` against the same refinement in numpy on seeded polylines (sharp
    corners, runs near the joint limits): the same knots, waypoints' indices, spline, largest
    deviation and number of rounds, bit for bit; and the same refusal when the rounds do
    not suffice."""
    rng = np.random.default_rng(seed)
    span = robot.upper - robot.lower
    path = robot.lower + span * rng.uniform(0.02, 0.98, size=(int(rng.integers(2, 7)), robot.nq))
    if seed % 3 == 0:
        path[:, 1] = robot.upper[1] - 1e-3  # along a limit: the spline overshoots it
    knots, vertex = timing._densify(path, 0.25)
    for max_dev, rounds in ((0.05, 8), (1e-3, 8), (1e-4, 1)):
        want = _numpy_refinement(robot, knots, vertex, max_dev, rounds)
        got = topp.refine_spline(knots, vertex.astype(np.int64), robot.lower, robot.upper,
                                 max_dev, rounds)
        assert got[0] == want[0] and got[6] == want[6]
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[2], want[2])
        if want[0]:
            np.testing.assert_array_equal(got[3], want[3])
            np.testing.assert_array_equal(got[4], want[4])
            assert got[5] == want[5]
