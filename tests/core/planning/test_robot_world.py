"""Collision-free means the whole robot: the plane it stands on, its vehicle and box, itself.

What a new user found before (issue 12): random clear start and goal configurations planned in
an empty scene swept the wrist under the mounting plane or folded it into the arm. Every
answer here is checked densely with coal on the full model, independently of the planner.
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from app.core import plan
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import collision_model
from app.core.errors import GoalInCollisionError, StartInCollisionError
from app.core.model.robot import load_robot
from app.core.motion.pipeline import MotionOptions, plan_motion

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def world(robot):
    return CollisionChecker(robot, Scene.empty())


def dense_min(checker, path, step=0.002):
    """Coal's least clearance (every kind) every ``step`` m of arm motion along a polyline."""
    lowest = checker.clearance(path[0])
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(float(checker.reach @ np.abs(b - a)) / step)))
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


def _diving_pairs(robot, world, count):
    """Seeded clear start/goal pairs whose straight joint line dives under the mounting plane.

    The shoulder stays in (-pi, 0), the upper arm above it: a pair across q2 = pi/2 (the upper
    arm pointing straight down, into the vehicle) has no route at all, since the joint must
    pass through that value."""
    plane = collision_model(robot, Scene.empty(), influence=np.inf)
    rng = np.random.default_rng(12)
    lo = np.array([-np.pi, -np.pi, -2.5, -np.pi, -np.pi, -np.pi])
    hi = np.array([np.pi, 0.0, 2.5, np.pi, np.pi, np.pi])
    out = []
    for _ in range(20000):
        qa, qb = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if world.clearance(qa) <= 0.0 or world.clearance(qb) <= 0.0:
            continue
        line = [qa + t * (qb - qa) for t in np.linspace(0, 1, 41)]
        if min(plane.clearance_by_kind(q)["environment"] for q in line) < -0.05:
            out.append((qa, qb))
            if len(out) == count:
                return out
    pytest.fail("no diving pair found")


def test_a_line_that_dives_under_the_plane_is_routed_above_it_or_refused(robot, world):
    reached = 0
    for qa, qb in _diving_pairs(robot, world, 6):
        res = plan(robot, Scene.empty(), qa, qb)
        if res.reached:
            reached += 1
            assert dense_min(world, res.waypoints) > 0.0
    assert reached == 6  # the field (and where it stalls, the fallback) goes round


def test_the_timed_motion_stays_above_the_plane_too(robot, world):
    qa, qb = _diving_pairs(robot, world, 1)[0]
    motion = plan_motion(robot, Scene.empty(), qa, goal=qb)
    assert motion.reached
    _, q, _, _ = motion.trajectory.sample_dense(0.002)
    assert dense_min(world, q, step=0.004) > 0.0
    kinds = motion.clearance_by_kind
    assert kinds["environment"] > 0.0 and kinds["self"] > 0.0 and kinds["scene"] == np.inf


def test_a_wrist_folded_into_the_base_is_refused_naming_both_bodies(robot):
    model = collision_model(robot, Scene.empty(), influence=np.inf)
    rng = np.random.default_rng(5)
    for q in rng.uniform(robot.lower, robot.upper, (5000, robot.nq)):
        d, body, other, kind = model.closest(q)
        if kind == "self" and d < -0.01 and "base_column" in (body, other) and \
                {"gripper", "wrist2", "wrist1"} & {body, other} and \
                model.clearance_by_kind(q)["environment"] > 0.0:
            break
    else:
        pytest.fail("no fold into the base column among 5000 configurations")
    with pytest.raises(StartInCollisionError) as exc:
        plan(robot, Scene.empty(), q, np.zeros(6))
    assert "base_column" in exc.value.message and other in exc.value.message
    with pytest.raises(GoalInCollisionError) as exc:
        plan(robot, Scene.empty(), robot.presets["initial"], q)
    assert exc.value.field == "goal" and "base_column" in exc.value.message


def test_the_cycle_never_enters_the_storage_box(robot):
    """Every motion of the example tree's cycle, sampled densely: no link, and no held fruit,
    inside the storage box (walls and the volume they enclose up to the rim)."""
    from app.api.convert import load_cycle_request, plan_cycle_request

    request = load_cycle_request(EXAMPLES / "citrus_tree_cycle.json")
    result = plan_cycle_request(robot, request)
    assert result.picked, "the example tree has pickable fruits"
    walls = [e.box for e in robot.environment.boxes if e.name.startswith("storage_box")]
    lo = np.min([b[0:3] - b[12:15] for b in walls], axis=0)
    hi = np.max([b[0:3] + b[12:15] for b in walls], axis=0)
    inside = coal.Box(hi - lo)
    where = coal.Transform3s(np.eye(3), 0.5 * (lo + hi))
    data, gdata = robot.model.createData(), robot.geom.createData()
    fruit = coal.Sphere(request.fruits[0].radius)
    checked = 0
    for f in result.fruits:
        for m in f.motions:
            if m.trajectory is None:
                continue
            holding = m.kind.value == "releasing"
            _, q, _, _ = m.trajectory.sample_dense(0.01)
            for qi in q:
                pin.updateGeometryPlacements(robot.model, data, robot.geom, gdata, qi)
                for k, obj in enumerate(robot.geom.geometryObjects):
                    tf = coal.Transform3s(gdata.oMg[k].rotation, gdata.oMg[k].translation)
                    assert coal.distance(obj.geometry, tf, inside, where, coal.DistanceRequest(),
                                         coal.DistanceResult()) > 0.0, (m.kind, obj.name)
                if holding:
                    pin.framesForwardKinematics(robot.model, data, qi)
                    p = data.oMf[robot.tool_frame_id].translation
                    assert coal.distance(fruit, coal.Transform3s(np.eye(3), p), inside, where,
                                         coal.DistanceRequest(), coal.DistanceResult()) > 0.0
                checked += 1
    assert checked > 500
