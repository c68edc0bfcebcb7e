"""The named scenarios: Table 6 and the generated canopies are the problems they claim to be.

Every claim is checked with coal (``CollisionChecker``), the validator's engine, not with the
planner's own kernel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.model.robot import RobotModel, load_robot
from app.core.scenarios import (
    BRANCH_RADIUS_RANGE,
    CANOPY_BOX,
    Scenario,
    large_canopy,
    paper_table6,
    random_canopy,
)
from app.core.collision.environment import Environment
from app.core.collision.validate import CollisionChecker

SEEDS = (0, 1, 2, 7)


@pytest.fixture(scope="module")
def ec63() -> RobotModel:
    return load_robot()


@pytest.fixture(scope="module")
def canopies() -> dict[int, Scenario]:
    return {seed: random_canopy(seed) for seed in SEEDS}


def line_min_clearance(robot: RobotModel, sc: Scenario, step: float = 0.002) -> float:
    """Smallest coal clearance on the straight joint move start -> goal.

    Samples are spaced so that no point of the arm moves more than ``step`` metres between
    two of them (``Chain.reach`` bounds the motion).
    """
    checker = CollisionChecker(robot, sc.scene, environment=Environment(), self_collision=False)
    travel = float(robot.chain.reach @ np.abs(sc.goal - sc.start))
    n = max(2, math.ceil(travel / step) + 1)
    return min(checker.clearance(sc.start + t * (sc.goal - sc.start)) for t in np.linspace(0, 1, n))


def assert_ends_valid(robot: RobotModel, sc: Scenario, min_clearance: float) -> None:
    """Both ends keep ``min_clearance`` from the canopy and are free in the robot's world."""
    canopy = CollisionChecker(robot, sc.scene, environment=Environment(), self_collision=False)
    world = CollisionChecker(robot, sc.scene, environment=sc.environment(robot))
    for name, q in (("start", sc.start), ("goal", sc.goal)):
        assert q.shape == (robot.nq,), name
        assert np.all(np.isfinite(q)), name
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper), f"{name} outside the limits"
        assert canopy.clearance(q) > min_clearance, f"{name} clearance not above {min_clearance} m"
        assert world.clearance(q) > 0.0, f"{name} collides with the robot's world"


# -- paper Table 6 ------------------------------------------------------------------------------


def test_table6_ends_are_free_and_straight_line_collides(ec63):
    sc = paper_table6()
    assert_ends_valid(ec63, sc, 0.0)
    assert line_min_clearance(ec63, sc) < 0.0


# -- random_canopy ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_canopy_is_deterministic_per_seed(canopies, seed):
    again = random_canopy(seed)
    first = canopies[seed]
    assert again.name == first.name
    np.testing.assert_array_equal(again.scene.capsules, first.scene.capsules)
    assert again.scene.n_spheres == first.scene.n_spheres
    np.testing.assert_array_equal(again.start, first.start)
    np.testing.assert_array_equal(again.goal, first.goal)


def test_canopy_seeds_differ(canopies):
    a, b = canopies[SEEDS[0]], canopies[SEEDS[1]]
    assert not np.array_equal(a.scene.capsules, b.scene.capsules)
    assert not np.array_equal(a.goal, b.goal)


def test_canopy_does_not_touch_global_random_state(canopies):
    np.random.seed(123)
    expected = np.random.random(3)
    np.random.seed(123)
    random_canopy(SEEDS[0])
    np.testing.assert_array_equal(np.random.random(3), expected)


@pytest.mark.parametrize("seed", SEEDS)
def test_canopy_geometry_is_as_documented(canopies, seed):
    scene = canopies[seed].scene
    assert scene.n_spheres == 60 and scene.n_segments == 20
    spheres, segments = scene.spheres(), scene.segments()
    for axis, (lo, hi) in enumerate(CANOPY_BOX):
        assert np.all((spheres[:, axis] >= lo) & (spheres[:, axis] <= hi))
        for col in (axis, 3 + axis):
            assert np.all((segments[:, col] >= lo) & (segments[:, col] <= hi))
    assert np.all((spheres[:, 3] >= 0.03) & (spheres[:, 3] <= 0.10))
    lo_r, hi_r = BRANCH_RADIUS_RANGE
    assert np.all((segments[:, 6] >= lo_r) & (segments[:, 6] <= hi_r))
    assert np.all(np.linalg.norm(segments[:, 3:6] - segments[:, 0:3], axis=1) > 0.01)


@pytest.mark.parametrize("seed", SEEDS)
def test_canopy_ends_within_limits_and_free_by_coal(ec63, canopies, seed):
    assert_ends_valid(ec63, canopies[seed], 0.01)


@pytest.mark.parametrize("seed", SEEDS)
def test_canopy_goal_at_a_fruit_and_start_outside(ec63, canopies, seed):
    sc = canopies[seed]

    def inside(p):
        return all(lo <= p[a] <= hi for a, (lo, hi) in enumerate(CANOPY_BOX))

    assert inside(ec63.tool_pose(sc.goal).translation)
    assert not inside(ec63.tool_pose(sc.start).translation)


@pytest.mark.parametrize("seed", SEEDS)
def test_canopy_straight_line_collides_when_required(ec63, canopies, seed):
    assert line_min_clearance(ec63, canopies[seed]) < 0.0


def test_canopy_without_blocking_requirement_still_valid(ec63):
    sc = random_canopy(3, require_blocked=False)
    assert_ends_valid(ec63, sc, 0.01)


def test_canopy_sizes_and_radii_are_parameters():
    sc = random_canopy(5, n_spheres=10, n_segments=3, radius_range=(0.04, 0.05))
    assert sc.scene.n_spheres == 10 and sc.scene.n_segments == 3
    r = sc.scene.spheres()[:, 3]
    assert np.all((r >= 0.04) & (r <= 0.05))


def test_impossible_canopy_raises():
    # a wall of big spheres filling the box leaves no free fruit
    with pytest.raises(ValueError, match="no blocked start/goal pair"):
        random_canopy(0, n_spheres=400, radius_range=(0.15, 0.2), max_samples=300)


# -- large_canopy -------------------------------------------------------------------------------


def test_large_canopy_mostly_out_of_reach_and_valid(ec63):
    from app.core.collision.geometry import relevant_obstacles

    sc = large_canopy(0)
    assert len(sc.scene) == 500 and sc.scene.n_segments == 50
    assert_ends_valid(ec63, sc, 0.01)
    assert line_min_clearance(ec63, sc) < 0.0
    kept = relevant_obstacles(ec63, sc.scene, 0.08)
    assert kept.sum() < 0.5 * len(sc.scene)
    np.testing.assert_array_equal(large_canopy(0).scene.capsules, sc.scene.capsules)
