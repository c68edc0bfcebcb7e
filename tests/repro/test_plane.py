"""What the plane experiments show (sections 4.2-4.3) on the chosen parameters.

Outcomes, not numbers copied from earlier runs: each bound comes from the method (the step cap,
the stop rule, the influence distance) or from a second computation (the static balance of
attraction and repulsion, solved here in one dimension). If a change to the core moves the
outcomes, the reproduction's figures and ``docs/reproduction.md`` must be revisited.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from app.core.result import Reason, Status
from app.core.settings import Method
from app.repro import lmt, tpnr
from app.repro.plane import OBSTACLE_RADIUS, plane_loop, plane_robot, plane_settings, run_both


@pytest.fixture(scope="module")
def lmt_runs():
    return lmt.run()


@pytest.fixture(scope="module")
def tpnr_runs():
    return tpnr.run()


# -- LMT (Table 5) -------------------------------------------------------------------------------


def test_lmt_apf_comes_to_rest_in_front_of_the_obstacle(lmt_runs):
    run = lmt_runs[Method.APF]
    res = run.result
    assert res.status == Status.NOT_REACHED
    assert res.reason == Reason.LOCAL_MINIMUM
    assert res.metrics.lmt_escapes == 0
    # it never leaves the start-goal diagonal (attraction and repulsion are collinear there)
    np.testing.assert_allclose(run.points[:, 0], run.points[:, 1], atol=1e-12)
    # and stops on the start's side of the obstacle, far from the goal
    assert run.points[-1, 0] > 5.0 + OBSTACLE_RADIUS
    goal_to_obstacle = math.hypot(*run.case.obstacles[0])
    assert run.final_goal_distance > goal_to_obstacle + OBSTACLE_RADIUS
    # where the repulsion acts: outside d_0 the attraction alone moves it on, so it cannot
    # stall there, and the safety margin keeps it off the surface
    clearance = run.obstacle_distance[-1].min()
    assert plane_loop(Method.APF).safety_margin <= clearance <= run.case.d_0


def test_lmt_iapf_escapes_with_the_temporary_force_and_arrives(lmt_runs):
    run = lmt_runs[Method.IAPF]
    res = run.result
    assert res.status == Status.REACHED
    assert res.metrics.lmt_escapes >= 1
    assert run.final_goal_distance <= plane_loop(Method.IAPF).goal_tolerance
    assert run.arrival_iteration is not None and run.arrival_iteration <= 60
    # it went around the obstacle, not through it
    assert run.obstacle_distance.min() > 0.0


# -- TPNR (Table 4) ------------------------------------------------------------------------------


def test_tpnr_apf_reaches_the_goal_with_these_obstacles(tpnr_runs):
    """Unlike the paper's Figure 9: with radius 0.5 the goal is outside every influence."""
    run = tpnr_runs[Method.APF]
    loop = plane_loop(Method.APF)
    assert run.result.status == Status.REACHED
    assert run.final_goal_distance <= loop.goal_tolerance  # the stop rule
    # every step is capped at max_step: the path is at least the straight line, and it takes
    # at least path length / max_step iterations to walk it
    length = float(np.linalg.norm(np.diff(run.points, axis=0), axis=1).sum())
    straight = math.dist(run.case.start, run.case.goal)
    assert length >= straight - loop.goal_tolerance
    assert run.arrival_iteration >= math.ceil(length / loop.max_step - 1e-9)
    assert run.arrival_iteration <= loop.max_iterations


def test_tpnr_iapf_lands_on_the_goal_within_60_iterations(tpnr_runs):
    run = tpnr_runs[Method.IAPF]
    assert run.result.status == Status.REACHED
    assert run.final_goal_distance < 1e-9  # its last step is capped at the remaining error
    assert run.arrival_iteration is not None and run.arrival_iteration <= 60
    assert run.result.metrics.lmt_escapes == 0


def test_tpnr_goal_inside_an_influence_holds_apf_short_of_it():
    """With radius 1 the goal sits 1.83 from O3's surface, inside d_0 = 2: APF's field has its
    minimum 0.013 short of the goal (TPNR in its static form); IAPF's capped step lands."""
    case = replace(tpnr.CASE, radius=1.0)
    runs = run_both(case)
    apf, iapf = runs[Method.APF], runs[Method.IAPF]
    assert apf.result.status == Status.NOT_REACHED
    assert apf.result.reason == Reason.LOCAL_MINIMUM
    # a second computation: APF's static minimum lies on the line from O3's centre through
    # the goal, beyond the goal, where k_a delta = k_r (1/d - 1/d_0) / d^2 (d: the point's
    # distance to O3's surface); only O3 reaches the goal's neighbourhood
    fields = plane_settings(Method.APF).apf
    centre = np.asarray(case.obstacles[2]) - np.asarray(case.goal)
    surface = float(np.linalg.norm(centre)) - case.radius - plane_robot().chain.cap_radius[0]

    def imbalance(delta: float) -> float:
        d = surface + delta
        return fields.k_a * delta - fields.k_r * (1.0 / d - 1.0 / fields.d_0) / (d * d)

    lo, hi = 0.0, 0.5
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if imbalance(mid) < 0.0 else (lo, mid)
    assert 0.0 < lo < plane_loop(Method.APF).max_step
    assert apf.final_goal_distance == pytest.approx(lo, rel=1e-3)
    direction = apf.points[-1] - np.asarray(case.goal)
    assert float(np.dot(direction, centre)) < 0.0  # pushed away from O3
    assert iapf.result.status == Status.REACHED


# -- the curves are what they claim to be ---------------------------------------------------------


@pytest.mark.parametrize("case", ["tpnr", "lmt"])
@pytest.mark.parametrize("method", [Method.APF, Method.IAPF])
def test_curves_agree_with_a_second_computation(case, method, tpnr_runs, lmt_runs):
    run = (tpnr_runs if case == "tpnr" else lmt_runs)[method]
    goal = np.asarray(run.case.goal)
    np.testing.assert_allclose(run.goal_distance, np.linalg.norm(run.points - goal, axis=1), atol=1e-12)
    # the loop's own clearance trace (row 0 is not traced) against |p - c| - r
    loop_clear = run.result.trace["link_clearance"][1:, 0]
    point_radius = plane_robot().chain.cap_radius[0]
    np.testing.assert_allclose(loop_clear, run.obstacle_distance[1:].min(axis=1) - point_radius, atol=1e-9)
    # the start's force is the attraction alone, |F_a| = k_a d at the start for APF
    if method == Method.APF:
        assert run.attraction[0] == pytest.approx(np.hypot(10.0, 10.0))


def test_both_planners_share_one_loop_but_for_the_temporary_force():
    apf, iapf = plane_settings(Method.APF), plane_settings(Method.IAPF)
    assert replace(iapf.loop, escape=False) == apf.loop
    assert not apf.loop.escape and iapf.loop.escape
    assert apf.apf.d_0 == iapf.iapf.d_0 == 2.0
