"""plan_motion: the validated plan, smoothed and timed, and for a fruit the approach after it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.core.errors import SettingsError
from app.core.fruit import Fruit
from app.core.motion.pipeline import MotionOptions, plan_motion
from app.core.scenarios import paper_table6, random_canopy
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


def small_tree():
    body = json.loads((EXAMPLES / "small_tree.json").read_text())
    scene = Scene.from_primitives(
        [[*s["center"], s["radius"]] for s in body["scene"]["spheres"]],
        [[*g["start"], *g["end"], g["radius"]] for g in body["scene"]["segments"]],
    )
    return scene, np.array(body["start"]), np.array(body["fruit"]["position"])


def test_a_goal_motion_is_timed_through_its_waypoints(robot):
    case = paper_table6()
    motion = plan_motion(robot, case.scene, case.start, goal=case.goal)
    assert motion.reached and motion.approach is None
    traj = motion.trajectory
    np.testing.assert_array_equal(traj.waypoints[0], case.start)
    np.testing.assert_array_equal(traj.waypoints[-1], case.goal)
    assert len(traj.waypoints) <= len(motion.result.waypoints)  # smoothing only removes
    assert np.all(np.diff(traj.times) > 0) and traj.times[0] == 0.0
    t, q, qd, qdd = traj.sample_dense(0.002)
    assert np.abs(qd).max(axis=0) @ np.ones(6) > 0
    assert np.all(np.abs(qd) <= robot.velocity_limit * (1 + 1e-3))
    assert np.all(np.abs(qdd) <= robot.acceleration_limit * (1 + 1e-3))
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    checker = CollisionChecker(robot, case.scene)
    assert min(checker.clearance(x) for x in q) > 0.0
    assert motion.duration_s == pytest.approx(traj.duration)


def test_a_start_within_the_self_margin_is_left_and_timed(robot):
    """A hard canopy whose start holds two of the arm's links 1.3 mm apart (clear, but inside
    the kernel's 2 mm self margin): the planner leaves it, and so must the timing (it refused
    the path's first segment: ``not_reached`` / ``validation_failed``). The executed motion
    keeps the arm clear of itself, by coal every 2 ms."""
    from app.core.collision.world import SELF_MARGIN

    case = random_canopy(29, n_spheres=40, n_segments=12)
    own = CollisionChecker(robot, case.scene).clearance_by_kind(case.start)["self"]
    assert 0.0 < own < SELF_MARGIN
    motion = plan_motion(robot, case.scene, case.start, goal=case.goal)
    assert motion.reached and motion.trajectory is not None
    checker = CollisionChecker(robot, case.scene)
    q = motion.executed.sample_dense(0.002)[1]
    assert min(checker.clearance(x) for x in q) > 0.0


def test_scaling_slows_the_motion_down(robot):
    case = paper_table6()
    full = plan_motion(robot, case.scene, case.start, goal=case.goal)
    half = plan_motion(robot, case.scene, case.start, goal=case.goal,
                       options=MotionOptions(velocity_scale=0.5, acceleration_scale=0.5))
    # acceleration-bound motions take sqrt(2) longer at half the acceleration
    assert half.trajectory.duration > 1.3 * full.trajectory.duration
    _, _, qd, _ = half.trajectory.sample_dense(0.002)
    assert np.all(np.abs(qd) <= 0.5 * robot.velocity_limit * (1 + 1e-3))


def test_timing_can_be_left_to_the_caller(robot):
    case = paper_table6()
    motion = plan_motion(robot, case.scene, case.start, goal=case.goal,
                         options=MotionOptions(timing=False))
    assert motion.reached and motion.trajectory is None and motion.duration_s == 0.0


def test_a_fruit_is_approached_in_a_straight_line_after_the_transfer(robot):
    scene, start, fruit = small_tree()
    motion = plan_motion(robot, scene, start, fruit=Fruit(fruit))
    assert motion.reached
    ap = motion.approach
    np.testing.assert_allclose(motion.result.goal, ap.q_pregrasp)
    np.testing.assert_allclose(motion.trajectory.waypoints[-1], ap.q_pregrasp)
    np.testing.assert_allclose(robot.tool_pose(ap.q_grasp).translation, fruit, atol=1e-6)
    assert motion.duration_s == pytest.approx(motion.trajectory.duration + ap.approach.duration)


def test_without_an_approach_distance_the_plan_ends_at_the_grasp(robot):
    scene, start, fruit = small_tree()
    motion = plan_motion(robot, scene, start, fruit=Fruit(fruit),
                         options=MotionOptions(approach_distance=0.0))
    assert motion.reached and motion.approach is None and motion.picking is not None
    np.testing.assert_allclose(robot.tool_pose(motion.result.goal).translation, fruit, atol=1e-6)


@pytest.mark.parametrize("bad", [dict(velocity_scale=0.0), dict(acceleration_scale=1.5),
                                 dict(approach_distance=-0.01)])
def test_bad_options_name_their_field(bad):
    with pytest.raises(SettingsError) as exc:
        MotionOptions(**bad)
    assert exc.value.field.split(".")[-1] in bad
