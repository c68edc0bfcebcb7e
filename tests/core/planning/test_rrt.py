"""The RRT-Connect fallback: paths on hard canopies, shortcuts, honest failures, determinism.

Every path is checked against a second computation: coal (``CollisionChecker``, the
validator's engine, not the planner's capsule kernel) at samples at most 2 mrad apart on every
segment.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.core.planning import rrt as fallback
from app.core.errors import PlannerInputError, SettingsError, StartInCollisionError
from app.core.planning.rrt import (
    FallbackReason,
    RRTSettings,
    plan_fallback,
    rrt_connect,
    shortcut,
)
from app.core.collision.geometry import clearances, link_segments
from app.core.result import Status
from app.core.model.robot import point_robot_2d
from app.core.scenarios import random_canopy
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker, ValidationReport

HARD_SEEDS = (0, 5, 20, 37)
"""Issue 8's hard canopies (40 spheres, 12 branches, straight line blocked); IAPF alone ends
``local_minimum`` on all four, and 20 and 37 are among the slower ones for RRT-Connect."""

DENSE_STEP = 0.002


@pytest.fixture(scope="module")
def hard():
    return {seed: random_canopy(seed, n_spheres=40, n_segments=12) for seed in HARD_SEEDS}


@pytest.fixture(scope="module")
def found(robot, hard):
    return {seed: rrt_connect(robot, sc.scene, sc.start, sc.goal, RRTSettings(), 2.0)
            for seed, sc in hard.items()}


def dense_min_clearance(robot, scene, path, step=DENSE_STEP) -> float:
    """Smallest coal clearance at samples at most ``step`` rad apart along ``path``."""
    checker = CollisionChecker(robot, scene)
    lowest = checker.clearance(path[0])
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, k + 1)[1:]:
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


def length(path) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


# -- the problems are hard ----------------------------------------------------------------------


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_straight_line_collides(robot, hard, seed):
    sc = hard[seed]
    assert dense_min_clearance(robot, sc.scene, np.array([sc.start, sc.goal])) < 0.0


# The clearance and the edge certification the search runs on are the one kernel's, tested
# in tests/core/collision/test_certify.py against coal and dense sampling.

# -- rrt_connect --------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_rrt_connect_finds_a_free_path(robot, hard, found, seed):
    sc, res = hard[seed], found[seed]
    assert res.status == Status.REACHED and res.reason is None
    path = res.path
    assert path.shape[1] == robot.nq and len(path) >= 3  # the straight line is blocked
    assert np.array_equal(path[0], sc.start) and np.array_equal(path[-1], sc.goal)
    assert np.all(path >= robot.lower) and np.all(path <= robot.upper)
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= RRTSettings().step + 1e-12
    # every point of every edge keeps the margin, by coal
    assert dense_min_clearance(robot, sc.scene, path) >= res.margin_m - 1e-9
    assert res.margin_m == RRTSettings().margin
    assert res.nodes >= len(path) and res.evaluations > 0
    assert res.path_length_rad == pytest.approx(length(path))


def test_rrt_connect_is_deterministic_per_seed(robot, hard, found):
    sc = hard[20]
    again = rrt_connect(robot, sc.scene, sc.start, sc.goal, RRTSettings(), 2.0)
    assert np.array_equal(again.path, found[20].path)
    assert again.iterations == found[20].iterations and again.seed == 0
    other = rrt_connect(robot, sc.scene, sc.start, sc.goal, RRTSettings(seed=7), 2.0)
    assert other.reached and other.seed == 7
    assert not np.array_equal(other.path, found[20].path)


def test_straight_move_when_it_is_free(robot):
    scene = Scene.from_primitives([[0.6, 0.6, 0.8, 0.05]])
    start, goal = np.zeros(6), np.array([0.3, -0.4, 0.5, 0.0, 0.2, 0.0])
    res = rrt_connect(robot, scene, start, goal)
    assert res.reached and res.iterations == 0
    assert np.array_equal(res.path, np.array([start, goal]))


def test_margin_lowered_for_an_end_close_to_an_obstacle(robot, hard):
    """A start 1 mm from a twig is still planned from: the margin drops to half of that."""
    sc = hard[0]
    ca, cb = link_segments(robot.chain, sc.start)
    axis = (cb[-1] - ca[-1]) / np.linalg.norm(cb[-1] - ca[-1])
    twig = cb[-1] + (robot.chain.cap_radius[-1] + 0.001 + 0.005) * axis  # 1 mm beyond the tool
    scene = Scene.from_primitives(np.vstack([sc.scene.spheres(), [[*twig, 0.005]]]),
                                  sc.scene.segments())
    assert clearances(robot.chain, scene, sc.start)[0].min() == pytest.approx(0.001)
    res = rrt_connect(robot, scene, sc.start, sc.goal, RRTSettings(), 2.0)
    assert res.reached and res.margin_m == pytest.approx(0.0005)
    assert dense_min_clearance(robot, scene, res.path) >= res.margin_m - 1e-9


# -- not reached is an outcome, never a colliding path ------------------------------------------


@pytest.fixture(scope="module")
def caged():
    """The 2-D point robot with its goal inside a closed ring of overlapping discs."""
    body = point_robot_2d()
    centre, ring = np.array([5.0, 5.0]), 1.0
    angles = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
    discs = [[centre[0] + ring * np.cos(a), centre[1] + ring * np.sin(a), 0.0, 0.1] for a in angles]
    return body, Scene.from_primitives(discs), np.array([1.0, 1.0]), centre


def test_enclosed_goal_ends_at_the_node_limit(caged):
    body, scene, start, goal = caged
    res = rrt_connect(body, scene, start, goal, RRTSettings(max_nodes=3000, step=0.5), 10.0)
    assert res.status == Status.NOT_REACHED and res.reason == FallbackReason.NODE_LIMIT
    assert res.path.size == 0 and res.nodes == 3000


def test_enclosed_goal_ends_at_the_time_budget(caged):
    body, scene, start, goal = caged
    res = plan_fallback(body, scene, start, goal, RRTSettings(step=0.5, max_nodes=10**6), 0.05)
    assert res.status == Status.NOT_REACHED and res.reason == FallbackReason.TIME_BUDGET
    assert res.path.size == 0
    assert res.planning_time_ms < 50.0 + 25.0  # the clock is read every 16 iterations


def test_tiny_budget_on_a_hard_scene(robot, hard):
    sc = hard[37]
    res = plan_fallback(robot, sc.scene, sc.start, sc.goal, RRTSettings(check_every=1), 1e-5)
    assert res.reason == FallbackReason.TIME_BUDGET and res.path.size == 0
    res = rrt_connect(robot, sc.scene, sc.start, sc.goal, RRTSettings(max_nodes=6), 2.0)
    assert res.reason == FallbackReason.NODE_LIMIT and res.path.size == 0


def test_start_in_collision_is_bad_input(robot, hard):
    sc = hard[0]
    inside = Scene.from_primitives(np.vstack([sc.scene.spheres(), [[0.0, 0.0, 0.2, 0.1]]]))
    with pytest.raises(StartInCollisionError):
        rrt_connect(robot, inside, sc.start, sc.goal)


def test_validation_failure_is_never_returned(robot, hard, monkeypatch):
    sc = hard[5]

    def refuse(robot, scene, path, **kwargs):
        return ValidationReport(False, path[:0], 0.0, 0, "refused for the test")

    monkeypatch.setattr(fallback, "validate_path", refuse)
    res = plan_fallback(robot, sc.scene, sc.start, sc.goal, RRTSettings(), 2.0)
    assert res.status == Status.NOT_REACHED and res.reason == FallbackReason.VALIDATION_FAILED
    assert res.path.size == 0


# -- shortcut and the full fallback ---------------------------------------------------------------


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_shortcut_shortens_and_stays_free(robot, hard, found, seed):
    sc, raw = hard[seed], found[seed].path
    settings = RRTSettings(shortcut_iterations=60)
    short = shortcut(robot, sc.scene, raw, settings, 2.0)
    assert np.array_equal(short[0], raw[0]) and np.array_equal(short[-1], raw[-1])
    assert length(short) <= length(raw) + 1e-12
    assert length(short) < length(raw)  # on these paths some shortcut always helps
    assert dense_min_clearance(robot, sc.scene, short) >= settings.margin - 1e-9
    assert np.array_equal(short, shortcut(robot, sc.scene, raw, settings, 2.0))  # seeded


def test_shortcut_refuses_a_colliding_path(robot, hard):
    sc = hard[0]
    with pytest.raises(PlannerInputError, match="segment 0-1"):
        shortcut(robot, sc.scene, np.array([sc.start, sc.goal]))


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_plan_fallback_returns_a_validated_path(robot, hard, found, seed):
    sc = hard[seed]
    res = plan_fallback(robot, sc.scene, sc.start, sc.goal, RRTSettings(), 2.0)
    assert res.reached
    assert np.array_equal(res.path[0], sc.start) and np.array_equal(res.path[-1], sc.goal)
    assert np.all(res.path >= robot.lower) and np.all(res.path <= robot.upper)
    assert res.path_length_rad <= res.raw_length_rad + 1e-12
    assert res.raw_length_rad == pytest.approx(found[seed].path_length_rad)
    assert dense_min_clearance(robot, sc.scene, res.path) > 0.0
    assert res.min_clearance_m > 0.0 and res.validation_time_ms > 0.0


# -- settings ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [("step", 0.0), ("goal_bias", 1.5), ("max_nodes", 1), ("margin", -0.001),
     ("sample_padding", -1.0), ("shortcut_iterations", -1), ("seed", -1), ("max_nodes", 10.5)],
)
def test_settings_are_checked(field, value):
    with pytest.raises(SettingsError, match=field):
        RRTSettings(**{field: value})


def test_settings_are_frozen_and_budget_checked(robot, hard):
    with pytest.raises(dataclasses.FrozenInstanceError):
        RRTSettings().step = 1.0  # type: ignore[misc]
    sc = hard[0]
    with pytest.raises(SettingsError, match="time_budget_s"):
        rrt_connect(robot, sc.scene, sc.start, sc.goal, RRTSettings(), 0.0)
