"""Behaviour of ``plan``: the paper's EC63M case, exact arrival, outcomes and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.planning import planner as planner_module
from app.core.errors import (
    GoalInCollisionError,
    JointLimitError,
    NonFiniteError,
    ShapeError,
    StartInCollisionError,
)
from app.core.planning.planner import plan
from app.core.result import Reason, Status
from app.core.model.robot import load_robot, point_robot_2d
from app.core.scenarios import paper_table6
from app.core.collision.scene import Scene
from app.core.settings import Method, apf_defaults, iapf_defaults, with_overrides
from app.core.collision.validate import CollisionChecker, ValidationReport


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def table6():
    return paper_table6()


@pytest.fixture(scope="module")
def world(robot, table6):
    """Table 6's world: the robot's surroundings less what lies beneath the arm (the paper's
    route passes below the mounting plane, ``scenarios.paper_table6``)."""
    return table6.environment(robot)


@pytest.fixture(scope="module")
def results(robot, table6, world):
    return {
        name: plan(robot, table6.scene, table6.start, table6.goal, settings, environment=world)
        for name, settings in (("iapf", iapf_defaults()), ("apf", apf_defaults()))
    }


def dense_min_clearance(robot, scene, path, step=0.002, environment=None):
    """Coal clearance of the full model (scene, ``environment`` or the robot's surroundings,
    self) sampled every ``step`` rad along a joint path (independent of the planner)."""
    checker = CollisionChecker(robot, scene, environment=environment)
    lowest = np.inf
    for a, b in zip(path[:-1], path[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


def test_table6_straight_line_collides(robot, table6):
    line = np.array([table6.start, table6.goal])
    assert dense_min_clearance(robot, table6.scene, line) < -0.05


@pytest.mark.parametrize("method", ["iapf", "apf"])
def test_table6_both_planners_return_collision_free_paths(robot, table6, world, results, method):
    res = results[method]
    assert res.status == Status.REACHED, res.reason
    wp = res.waypoints
    np.testing.assert_array_equal(wp[0], table6.start)
    np.testing.assert_array_equal(wp[-1], table6.goal)
    assert np.all(wp >= robot.lower) and np.all(wp <= robot.upper)
    assert dense_min_clearance(robot, table6.scene, wp, environment=world) > 0.0
    assert res.metrics.min_clearance_m > 0.0


def test_table6_in_the_full_world_never_passes_under_the_plane(robot, table6):
    """With the mounting plane the field's route below it is gone: the field alone stalls
    (and says so), the fallback goes over the vehicle, and coal finds the answer clear of the
    plane, the vehicle, the storage box and the arm itself at every 2 mrad."""
    alone = plan(robot, table6.scene, table6.start, table6.goal,
                 with_overrides(iapf_defaults(), fallback=False))
    assert not alone.reached and alone.reason == Reason.LOCAL_MINIMUM
    res = plan(robot, table6.scene, table6.start, table6.goal, iapf_defaults())
    assert res.reached and res.planner == "iapf+rrt_connect"
    assert dense_min_clearance(robot, table6.scene, res.waypoints) > 0.0


def test_iapf_needs_fewer_iterations_than_apf(results):
    iapf, apf = results["iapf"].metrics, results["apf"].metrics
    ratio = iapf.iterations / apf.iterations
    print(f"IAPF {iapf.iterations} / APF {apf.iterations} iterations = {ratio:.0%} (paper: 238/549 = 43%)")
    assert ratio < 0.8


def test_field_stops_inside_tolerance_and_exact_finish_lands_on_goal(results):
    m = results["iapf"].metrics
    assert m.field_total_error_deg <= 1.0 + 1e-9
    assert m.field_total_error_deg > 0.0  # the field alone does not land exactly
    assert m.exact_finish
    assert m.total_error_deg < 0.01
    assert math.isclose(m.total_error_deg, float(np.linalg.norm(m.joint_error_deg)), abs_tol=1e-12)


def test_without_exact_finish_the_error_is_the_fields(robot, table6, world):
    s = with_overrides(iapf_defaults(), loop={"exact_finish": False})
    res = plan(robot, table6.scene, table6.start, table6.goal, s, environment=world)
    assert res.reached and not res.metrics.exact_finish
    assert res.metrics.total_error_deg == pytest.approx(res.metrics.field_total_error_deg)
    assert 0.0 < res.metrics.total_error_deg <= 1.0


def test_metrics_are_consistent(results):
    res = results["iapf"]
    m = res.metrics
    length = float(np.linalg.norm(np.diff(res.waypoints, axis=0), axis=1).sum())
    assert m.path_length_rad == pytest.approx(length)
    # the straight distance is a lower bound on any path
    assert m.path_length_rad >= np.linalg.norm(res.goal - res.start) - 1e-9
    assert m.planning_time_ms >= m.loop_time_ms > 0.0
    assert m.checked_configurations >= len(res.waypoints)  # every returned waypoint, at least
    assert len(res.trace["goal_error"]) == len(res.trace["iterates"])


def test_time_budget_is_a_reason_not_an_exception(robot, table6):
    s = with_overrides(iapf_defaults(), time_budget_s=1e-4)  # too short for a fallback too
    res = plan(robot, table6.scene, table6.start, table6.goal, s)
    assert res.status == Status.NOT_REACHED
    assert res.reason == Reason.TIME_BUDGET
    assert len(res.waypoints) == 0


def test_iteration_limit(robot, table6):
    s = with_overrides(iapf_defaults(), fallback=False, loop={"max_iterations": 20})
    res = plan(robot, table6.scene, table6.start, table6.goal, s)
    assert (res.status, res.reason) == (Status.NOT_REACHED, Reason.ITERATION_LIMIT)
    assert res.metrics.iterations == 20


def test_failed_validation_is_never_a_success(robot, table6, world, monkeypatch):
    def reject(robot, scene, path, **kw):
        return ValidationReport(False, path[:0], 0.0, 1, "forced")

    monkeypatch.setattr(planner_module, "validate_path", reject)
    res = plan(robot, table6.scene, table6.start, table6.goal,
               with_overrides(iapf_defaults(), fallback=False), environment=world)
    assert res.status == Status.NOT_REACHED
    assert res.reason == Reason.VALIDATION_FAILED
    assert len(res.waypoints) == 0


def test_local_minimum_trap_on_the_plane():
    """An obstacle on the start-goal line: APF stalls, IAPF's temporary force gets round it."""
    body = point_robot_2d()
    scene = Scene.from_primitives([[5.0, 5.0, 0.0, 0.5]])
    loop = {"eta": 0.05, "max_step": 0.5, "goal_tolerance": 0.05, "safety_margin": 0.01}
    apf = with_overrides(apf_defaults(), apf={"k_a": 1.0, "k_r": 1.0, "d_0": 2.0}, loop=loop)
    iapf = with_overrides(
        iapf_defaults(),
        iapf={"k_a": 1.0, "u_a_max": 50.0, "k_a1": 5.0, "k_a2": 10.0, "u_r_max": 50.0,
              "k_r1": 4.0, "k_r2": 8.0, "d_0": 2.0},
        loop=loop,
    )
    start, goal = np.array([10.0, 10.0]), np.array([0.0, 0.0])
    stuck = plan(body, scene, start, goal, apf)
    assert (stuck.status, stuck.reason) == (Status.NOT_REACHED, Reason.LOCAL_MINIMUM)
    escaped = plan(body, scene, start, goal, iapf)
    assert escaped.status == Status.REACHED, escaped.reason
    assert escaped.metrics.lmt_escapes >= 1
    np.testing.assert_allclose(escaped.waypoints[-1], goal)


# -- bad input --------------------------------------------------------------------------------


def test_start_in_collision(robot):
    scene = Scene.from_primitives([[0.4, 0.0, 0.14, 0.05]])  # on the forearm at q = 0
    with pytest.raises(StartInCollisionError) as exc:
        plan(robot, scene, np.zeros(6), np.array([1.0, -1.5, 1.0, 0, 0, 0]))
    assert exc.value.field == "start" and exc.value.reason == "start_in_collision"


def test_goal_in_collision(robot, table6):
    goal = np.zeros(6)
    scene = Scene.from_primitives([[0.4, 0.0, 0.14, 0.05]])
    with pytest.raises(GoalInCollisionError):
        plan(robot, scene, table6.goal, goal)


@pytest.mark.parametrize(
    "start, error, field",
    [
        (np.zeros(5), ShapeError, "start"),
        (np.array([0, 0, np.nan, 0, 0, 0]), NonFiniteError, "start"),
        (np.array([0, 0, 3.0, 0, 0, 0]), JointLimitError, "start[2]"),
    ],
)
def test_bad_start(robot, table6, start, error, field):
    with pytest.raises(error) as exc:
        plan(robot, table6.scene, start, table6.goal)
    assert exc.value.field == field


def test_encoder_noise_outside_a_limit_is_clamped(robot, table6):
    start = table6.start.copy()
    goal = table6.goal.copy()
    goal[0] = robot.upper[0] + 5e-7  # the base joint's limit + float noise
    res = plan(robot, Scene.empty(), start, goal)
    assert res.reached
    assert res.goal[0] == robot.upper[0]


def test_settings_are_validated():
    from app.core.errors import SettingsError

    with pytest.raises(SettingsError) as exc:
        with_overrides(iapf_defaults(), loop={"max_step": -1.0})
    assert exc.value.field == "max_step"
    with pytest.raises(SettingsError) as exc:
        with_overrides(iapf_defaults(), loop={"max_stepp": 0.1})
    assert exc.value.field == "loop.max_stepp"
    assert iapf_defaults().method == Method.IAPF


# -- the global fallback ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def hard_case():
    """A canopy where the straight line collides and IAPF alone stalls (bench/bench_hard.py)."""
    from app.core.scenarios import random_canopy

    for seed in range(40):
        case = random_canopy(seed, 40, 12)
        alone = plan(load_robot(), case.scene, case.start, case.goal,
                     with_overrides(iapf_defaults(), fallback=False))
        if alone.reason == Reason.LOCAL_MINIMUM:
            return case, alone
    pytest.fail("no canopy among 40 seeds stalls IAPF")


def test_fallback_reaches_where_the_field_stalls(robot, hard_case):
    case, alone = hard_case
    assert alone.planner == "iapf" and not alone.reached
    res = plan(robot, case.scene, case.start, case.goal, iapf_defaults())
    assert res.status == Status.REACHED, res.reason
    assert res.planner == "iapf+rrt_connect"
    assert set(res.stages) == {"iapf", "rrt_connect"}
    assert res.stages["iapf"]["reason"] == "local_minimum"
    assert res.stages["rrt_connect"]["status"] == "reached"
    np.testing.assert_array_equal(res.waypoints[0], case.start)
    np.testing.assert_array_equal(res.waypoints[-1], case.goal)
    assert np.all(res.waypoints >= robot.lower) and np.all(res.waypoints <= robot.upper)
    assert dense_min_clearance(robot, case.scene, res.waypoints) > 0.0
    assert res.metrics.total_error_deg == 0.0
    assert res.metrics.planning_time_ms <= 1000.0 * iapf_defaults().time_budget_s


def test_the_budget_bounds_field_and_fallback_together(robot, hard_case):
    case, _ = hard_case
    s = with_overrides(iapf_defaults(), time_budget_s=0.02, field_budget_share=0.5)
    res = plan(robot, case.scene, case.start, case.goal, s)
    # everything but coal's validation stops on the clock (the field at its share, the search
    # and the shortcuts at the budget's end, each within a clock check); the validation is
    # never cut, since nothing unvalidated is returned, so it is left out of the bound: its
    # 13-23 ms on this path, with this 2-core machine's load, made a bound on the sum flaky
    fallback = res.stages.get("rrt_connect", {})
    assert res.metrics.planning_time_ms - fallback.get("validation_time_ms", 0.0) < 20.0 + 5.0
    assert res.stages["iapf"]["planning_time_ms"] < 10.0 + 5.0


def test_a_search_the_budget_cannot_hold_stops_on_the_clock(robot):
    """A narrow passage RRT-Connect needs 100-450 ms for (bench_hard's canopy seed 37, by its
    seed) under a 20 ms budget: the field stalls, the search stops at the budget (nothing is
    found, so nothing is validated) and the answer is ``time_budget`` soon after it."""
    from app.core.scenarios import random_canopy

    case = random_canopy(37, n_spheres=40, n_segments=12)
    s = with_overrides(iapf_defaults(), time_budget_s=0.02)
    res = plan(robot, case.scene, case.start, case.goal, s)
    assert res.status == Status.NOT_REACHED and res.reason == Reason.TIME_BUDGET
    assert res.stages["rrt_connect"]["reason"] == "time_budget"
    assert res.metrics.planning_time_ms < 20.0 + 5.0


def test_apf_never_falls_back(robot, hard_case):
    case, _ = hard_case
    res = plan(robot, case.scene, case.start, case.goal, apf_defaults())
    assert res.planner == "apf" and set(res.stages) == {"apf"}


_NRT_PROBE = r"""
import numpy as np
from numba.core.runtime import rtsys
from app.core.collision.world import collision_model
from app.core.model.robot import load_robot
from app.core.planning import loop as L
from app.core.planning.planner import _probes
from app.core.scenarios import paper_table6
from app.core.settings import iapf_defaults
robot, sc, s = load_robot(), paper_table6(), iapf_defaults()
m = collision_model(robot, sc.scene, sc.environment(robot), influence=0.1)
n_buf = s.loop.max_iterations + 2
path, clear = np.empty((n_buf, 6)), np.empty(n_buf)
tr = np.full((n_buf, L.TRACE_FIXED + len(m.world.cap_radius)), np.nan)
probes = _probes(s.loop.seed, s.loop.max_escapes, 6)
def plan(max_iterations):
    prm = L.loop_params(s, 10.0)._replace(max_iterations=max_iterations)
    return L.run(m.world, m.ws, prm, robot.chain.point_joint, robot.chain.point_local,
                 robot.lower, robot.upper, sc.start, sc.goal, probes, False, path, tr, clear)
def counted(max_iterations):
    a = rtsys.get_allocation_stats()  # (numba's runtime is up once a kernel has run)
    out = plan(max_iterations)
    b = rtsys.get_allocation_stats()
    return out[3], b.alloc - a.alloc, b.free - a.free
plan(5)
print(counted(20), counted(10000))
"""


def test_the_field_loop_allocates_nothing_per_iteration():
    """numba's allocation counts (``NUMBA_NRT_STATS``, in a fresh process): a run of 20
    iterations and Table 6's whole run of 245 allocate the same buffers, and free all of
    them (the kernels borrow the world's arrays: ``certify.borrowed``)."""
    import ast
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", _NRT_PROBE], env=env, capture_output=True,
                         text=True, timeout=600, check=True).stdout.strip().splitlines()[-1]
    (it_short, alloc_short, free_short), (it_long, alloc_long, free_long) = ast.literal_eval(
        out.replace(") (", "), ("))
    assert it_short == 20 and it_long == 245
    assert alloc_short == alloc_long and free_long == alloc_long and free_short == alloc_short
