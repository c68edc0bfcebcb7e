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


def test_tpnr_headline_goal_lies_inside_o3s_influence():
    """The paper's premise: an obstacle near the target whose repulsion reaches the goal."""
    case = tpnr.CASE
    assert case.obstacles == ((2.0, 4.0), (5.0, 7.0), (2.0, 2.0)) and case.d_0 == 2.0  # Table 4
    assert case.goal_obstacle_distance == pytest.approx(2 * np.sqrt(2) - case.radius)
    assert case.goal_obstacle_distance < case.d_0


def test_tpnr_apf_is_held_short_of_the_goal(tpnr_runs):
    """TPNR in this loop: APF's field has its minimum short of the goal, the loop calls the
    stop a local minimum (no endless oscillation: the stall test ends it)."""
    run = tpnr_runs[Method.APF]
    res = run.result
    assert res.status == Status.NOT_REACHED and res.reason == Reason.LOCAL_MINIMUM
    assert res.planner == "apf"
    tol = plane_loop(Method.APF).goal_tolerance
    assert tol < run.final_goal_distance < 0.05
    # where it rests O3's repulsion balances the attraction: it is pushed off the goal away
    # from O3, so it rests farther from O3 than the goal is
    o3 = np.asarray(tpnr.CASE.obstacles[2])
    assert np.linalg.norm(run.points[-1] - o3) > np.linalg.norm(np.asarray(tpnr.CASE.goal) - o3)


def test_tpnr_iapf_field_alone_arrives(tpnr_runs):
    run = tpnr_runs[Method.IAPF]
    res = run.result
    assert res.status == Status.REACHED and res.planner == "iapf"  # no RRT fallback
    assert run.final_goal_distance < 1e-9  # its last step is capped at the remaining error
    assert run.arrival_iteration is not None and run.arrival_iteration <= 60
    assert res.metrics.lmt_escapes == 0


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


def test_tpnr_variant_goal_outside_every_influence_lets_apf_arrive():
    """The documented variant (radius 0.5): the goal 2.33 from O3, outside d_0 = 2."""
    runs = tpnr.run_variant()
    assert tpnr.VARIANT.goal_obstacle_distance > tpnr.VARIANT.d_0
    assert runs[Method.APF].result.status == Status.REACHED
    assert runs[Method.IAPF].result.status == Status.REACHED


def test_table3_d0_is_accepted_and_its_tpnr_field_fails_without_a_fallback():
    """Table 3's d_0 = 5 on Table 4: the settings take it, and IAPF's field spends its escapes
    and says so (a fallback would have hidden it behind ``reached``)."""
    runs = run_both(replace(tpnr.CASE, d_0=5.0))
    iapf = runs[Method.IAPF].result
    assert iapf.status == Status.NOT_REACHED and iapf.reason == Reason.LOCAL_MINIMUM
    assert iapf.planner == "iapf"
    assert iapf.metrics.lmt_escapes == plane_loop(Method.IAPF).max_escapes


def test_tpnr_forces_at_the_goal_explain_both_outcomes():
    f = tpnr.forces_at_goal()
    # APF: attraction vanishes at the goal while the repulsion does not
    assert f["apf"]["attraction"] < 1e-6 < f["apf"]["repulsion"]
    # IAPF: the sigmoid's pull peaks at k_a2/k_a1 = 2 from the goal, not at it
    assert f["iapf"]["attraction_peak_at"] == 2.0
    assert f["iapf"]["attraction"] < f["iapf"]["repulsion"] < f["iapf"]["attraction_peak"]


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
    assert not apf.fallback and not iapf.fallback  # the field alone, as in the paper
