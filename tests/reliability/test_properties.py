"""Properties of the planning core on random scenes and configurations (hypothesis).

For every example whose start and goal are free (the others raise Start/GoalInCollisionError,
which is the core's documented answer, and are skipped):

- a ``reached`` plan's waypoints lie within the joint limits, start exactly at the start and
  end at the goal (exactly with an exact finish, else within the goal tolerance), and pass an
  independent dense check: coal's clearance sampled every 2 mrad (largest joint change) along
  every segment stays positive;
- a ``not_reached`` plan has no waypoints and a documented reason;
- the compiled capsule clearances (``app.core.collision.geometry.clearances``) agree with coal, link
  by link's minimum and obstacle by obstacle, at random configurations.

Example counts scale with ``RELIABILITY_SCALE``; in CI (``CI`` set) the examples are
derandomised, so a run is repeatable; elsewhere every run explores new ones.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st

from app.core.errors import GoalInCollisionError, StartInCollisionError
from app.core.collision.geometry import clearances
from app.core.planning.planner import plan
from app.core.result import Reason, Status
from app.core.model.robot import load_robot
from app.core.collision.scene import Scene
from app.core.settings import iapf_defaults, with_overrides
from app.core.collision.environment import Environment
from app.core.collision.validate import CollisionChecker
from tests.reliability.conftest import scaled

ROBOT = load_robot()
DENSE_STEP_RAD = 0.002
SIMPLIFY_TOLERANCE_RAD = 0.005  # plan()'s default simplify_tolerance
GOAL_TOLERANCE_RAD = iapf_defaults().loop.goal_tolerance
# 1 s: the few random scenes the fallback cannot solve spent their whole budget (5 s spent ~30 s
# of the suite on them); a plan a slower machine does not finish in time is not_reached, and
# every reached one must still keep every property below
PLAN_SETTINGS = with_overrides(iapf_defaults(), time_budget_s=1.0)
COAL_AGREEMENT_M = 1e-6

CI_RUN = bool(os.environ.get("CI"))
COMMON = dict(deadline=None, derandomize=CI_RUN,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                     HealthCheck.data_too_large])

coordinate = st.floats(-0.8, 0.8, allow_nan=False)
height = st.floats(-0.1, 1.1, allow_nan=False)
point = st.tuples(coordinate, coordinate, height)


@st.composite
def scenes(draw, max_spheres: int = 10, max_segments: int = 4) -> Scene:
    """Canopy spheres and branch segments around the arm (most within its reach)."""
    spheres = [(*draw(point), draw(st.floats(0.02, 0.15)))
               for _ in range(draw(st.integers(0, max_spheres)))]
    segments = []
    for _ in range(draw(st.integers(0, max_segments))):
        a = np.array(draw(point))
        direction = np.array(draw(st.tuples(*[st.floats(-1, 1)] * 3)))
        if np.linalg.norm(direction) < 1e-3:
            direction = np.array([1.0, 0.0, 0.0])
        b = a + direction / np.linalg.norm(direction) * draw(st.floats(0.02, 0.4))
        segments.append((*a, *b, draw(st.floats(0.005, 0.03))))
    return Scene.from_primitives(spheres, segments)


configurations = st.tuples(*[st.floats(float(lo), float(hi), allow_nan=False)
                             for lo, hi in zip(ROBOT.lower, ROBOT.upper)]).map(np.array)


def dense_min_clearance(checker: CollisionChecker, path: np.ndarray) -> float:
    """Coal clearance at samples no more than DENSE_STEP_RAD apart (largest joint change)."""
    lowest = np.inf
    for a, b in zip(path[:-1], path[1:]):
        n = max(2, int(np.ceil(np.max(np.abs(b - a)) / DENSE_STEP_RAD)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


def test_reached_plans_are_within_limits_from_start_to_goal_and_collision_free():
    outcomes: list[str] = []
    stats = {"rejected": 0, "obstacles": 0, "dense_samples": 0, "by_fallback": 0, "escapes": 0}

    @settings(max_examples=scaled(80), **COMMON)
    @given(scene=scenes(), start=configurations, goal=configurations,
           blocker=st.none() | st.floats(0.03, 0.12))
    def check(scene, start, goal, blocker):
        if blocker is not None:
            # a sphere where the tool passes halfway along the straight joint-space line, so
            # that the straight move is (usually) blocked and the planner has to go round
            centre = ROBOT.tool_pose((start + goal) / 2).translation
            scene = Scene.from_primitives([*scene.spheres(), (*centre, blocker)], scene.segments())
        try:
            result = plan(ROBOT, scene, start, goal, PLAN_SETTINGS)
        except (StartInCollisionError, GoalInCollisionError):
            stats["rejected"] += 1
            reject()
        outcomes.append(result.status.value)
        stats["obstacles"] += len(scene)
        w = result.waypoints
        if result.status != Status.REACHED:
            assert len(w) == 0 and result.reason in set(Reason)
            return
        assert result.reason is None and w.ndim == 2 and w.shape[1] == ROBOT.nq and len(w) >= 1
        assert np.all(w >= ROBOT.lower) and np.all(w <= ROBOT.upper)
        np.testing.assert_array_equal(w[0], start)  # within the limits: nothing was clamped
        if result.metrics.exact_finish:
            np.testing.assert_array_equal(w[-1], goal)
        else:
            assert np.linalg.norm(w[-1] - goal) <= GOAL_TOLERANCE_RAD + 1e-12
        checker = CollisionChecker(ROBOT, scene)
        dense = dense_min_clearance(checker, w)
        stats["dense_samples"] += checker.evaluations
        stats["by_fallback"] += "rrt" in getattr(result, "planner", "")
        stats["escapes"] += result.metrics.lmt_escapes
        assert dense > 0.0, f"the path touches an obstacle: coal clearance {dense} m"
        # the reported clearance is coal's at configurations of the planner's own path, from
        # which the returned (thinned) path deviates by at most SIMPLIFY_TOLERANCE_RAD: along
        # it, something at least as close must show up, up to the arm's motion over that
        # deviation and over half a sampling step
        reported = result.metrics.min_clearance_m
        if np.isfinite(reported) and np.isfinite(dense):
            slack = (np.linalg.norm(ROBOT.chain.reach) * SIMPLIFY_TOLERANCE_RAD
                     + ROBOT.chain.reach.sum() * DENSE_STEP_RAD / 2 + COAL_AGREEMENT_M)
            assert 0.0 < reported and dense <= reported + slack, (dense, reported)

    check()
    print(f"\nproperties: {len(outcomes)} plans, {outcomes.count('reached')} reached, {stats}")
    assert outcomes.count("reached") >= max(1, len(outcomes) // 4), outcomes


@settings(max_examples=scaled(500), **COMMON)
@given(scene=scenes(max_spheres=8, max_segments=4), q=configurations)
def test_capsule_clearances_agree_with_coal(scene, q):
    clearance, points, normals = clearances(ROBOT.chain, scene, q)
    if len(scene) == 0:
        assert clearance.shape == (len(ROBOT.chain.cap_radius), 0)
        return
    # the capsule kernel's pairs are the scene's: compare coal on the scene alone
    whole = CollisionChecker(ROBOT, scene, environment=Environment(), self_collision=False).clearance(q)
    assert clearance.min() == pytest.approx(whole, abs=COAL_AGREEMENT_M)
    for i in range(len(scene)):
        alone = np.zeros(len(scene), dtype=bool)
        alone[i] = True
        coal_i = CollisionChecker(ROBOT, scene, obstacle_mask=alone, environment=Environment(),
                                  self_collision=False).clearance(q)
        assert clearance[:, i].min() == pytest.approx(coal_i, abs=COAL_AGREEMENT_M), i
    # the nearest points and directions are finite, the directions unit length
    assert np.all(np.isfinite(points)) and np.all(np.isfinite(normals))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=2), 1.0, atol=1e-9)
