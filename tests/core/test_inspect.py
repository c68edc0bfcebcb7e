"""Inspection (``app.core.inspect``) against second computations: forward kinematics against
Pinocchio on the URDF itself (a model of its own) and the DH table, the IK branches against the
solver's own enumerations (closed form, numerical, wider limits), clearances against
``coal.distance`` on hand-built shapes, contacts against spheres placed where the arm is."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from app.core import inspect as I
from app.core.collision.environment import Environment
from app.core.collision.scene import Scene
from app.core.defaults import NEAR_DISTANCE, ROBOTS_DIR
from app.core.errors import (
    InvalidGeometryError,
    JointLimitError,
    NonFiniteError,
    SettingsError,
    ShapeError,
)
from app.core.model.ik import fruit_target, picking_configuration, solve_pose
from app.core.model.robot import RobotModel
from tests.core.model.test_ik import dh_tool

URDF = ROBOTS_DIR / "ec63m.urdf"
TWO_PI = 2.0 * math.pi
NONE = Environment()  # no surroundings: only the scene and the arm itself


@pytest.fixture(scope="module")
def urdf():
    """The URDF through Pinocchio directly (not through RobotModel): model, data, geometry."""
    model = pin.buildModelFromUrdf(str(URDF))
    geom = pin.buildGeomFromUrdf(model, str(URDF), pin.COLLISION)
    return model, model.createData(), geom, geom.createData()


def rotation(quaternion) -> np.ndarray:
    """The rotation matrix of ``[x, y, z, w]``, written out (not Pinocchio's)."""
    x, y, z, w = quaternion
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def random_configurations(robot, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.lower, robot.upper, size=(n, robot.nq))


def same_modulo_turns(a, b, tol=1e-6) -> bool:
    d = np.remainder(np.asarray(a) - np.asarray(b) + math.pi, TWO_PI) - math.pi
    return bool(np.abs(d).max() < tol)


def sphere_scene(*spheres) -> Scene:
    return Scene.from_primitives([[*c, r] for c, r in spheres])


# -- forward kinematics ------------------------------------------------------------------------


def test_fk_agrees_with_pinocchio_on_the_urdf(robot, urdf):
    model, data, geom, gdata = urdf
    qs = np.vstack([random_configurations(robot, 20), [[7.0, -9.0, 3.0, 12.0, -5.0, 4.0]]])
    poses = I.forward(robot, qs)
    assert len(poses) == len(qs)
    for q, k in zip(qs, poses):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        tool = data.oMf[model.getFrameId("tool")]
        np.testing.assert_allclose(k.tool.position, tool.translation, atol=1e-9)
        np.testing.assert_allclose(rotation(k.tool.quaternion), tool.rotation, atol=1e-9)
        np.testing.assert_allclose(dh_tool(q)[:3, 3], k.tool.position, atol=1e-9)
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        assert [link.name for link in k.links] == links
        for link in k.links:
            M = data.oMf[model.getFrameId(link.name)]
            np.testing.assert_allclose(link.pose.position, M.translation, atol=1e-9)
            np.testing.assert_allclose(rotation(link.pose.quaternion), M.rotation, atol=1e-9)
        assert len(k.capsules) == geom.ngeoms
        for c, obj, M in zip(k.capsules, geom.geometryObjects, gdata.oMg):
            h = obj.geometry.halfLength  # coal's capsule: along its own z, half-length h
            ends = [M.act(np.array([0.0, 0.0, s * h])) for s in (-1.0, 1.0)]
            np.testing.assert_allclose(c.a, ends[0], atol=1e-9)
            np.testing.assert_allclose(c.b, ends[1], atol=1e-9)
            assert c.radius == pytest.approx(obj.geometry.radius, abs=1e-12)
            assert c.link == model.frames[obj.parentFrame].name


def test_capsules_ride_with_their_links_and_the_gripper_with_the_tool(robot):
    first, *others = I.forward(robot, random_configurations(robot, 12, seed=3))

    def local(k: I.Kinematics, c: I.CapsulePose, frame: I.Pose) -> np.ndarray:
        R = rotation(frame.quaternion)
        return np.array([R.T @ (c.a - frame.position), R.T @ (c.b - frame.position)])

    frames = lambda k: {f.name: f.pose for f in k.links}  # noqa: E731
    for k in others:
        for c0, c in zip(first.capsules, k.capsules):
            np.testing.assert_allclose(local(k, c, frames(k)[c.link]),
                                       local(first, c0, frames(first)[c0.link]), atol=1e-9)
        gripper = next(c for c in k.capsules if c.name == "gripper")
        g0 = next(c for c in first.capsules if c.name == "gripper")
        np.testing.assert_allclose(local(k, gripper, k.tool), local(first, g0, first.tool),
                                   atol=1e-9)
    # the gripper's axis lies on the tool's z axis, behind the tool point
    ends = local(first, next(c for c in first.capsules if c.name == "gripper"), first.tool)
    np.testing.assert_allclose(ends[:, :2], 0.0, atol=1e-9)
    assert (ends[:, 2] < 0.0).all()


def test_fk_names_the_bad_value(robot):
    with pytest.raises(ShapeError) as exc:
        I.forward(robot, [0.0] * 5, field="configuration")
    assert exc.value.field == "configuration"
    with pytest.raises(NonFiniteError) as exc:
        I.forward(robot, [[0.0] * 6, [0.0, 0.0, math.nan, 0.0, 0.0, 0.0]])
    assert exc.value.field == "configurations[1]"
    with pytest.raises(ShapeError):
        I.forward(robot, np.zeros((2001, 6)))


# -- IK branches -------------------------------------------------------------------------------


def fk_error(urdf, q, target: pin.SE3) -> tuple[float, float]:
    model, data, _, _ = urdf
    pin.framesForwardKinematics(model, data, np.asarray(q))
    M = data.oMf[model.getFrameId("tool")]
    return (float(np.linalg.norm(M.translation - target.translation)),
            float(np.linalg.norm(pin.log3(target.rotation.T @ M.rotation))))


def test_ik_returns_every_branch_of_a_reachable_fruit(robot, urdf):
    start = np.array([0.0, -math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0])
    report = I.ik_branches(robot, Scene.empty(), fruit={"position": [0.5, 0.02, 0.4]}, start=start)
    target = fruit_target([0.5, 0.02, 0.4])
    configs = np.array([b.configuration for b in report.branches])
    # the solver's own enumeration, in its order
    np.testing.assert_array_equal(configs, solve_pose(robot, target, start=start))
    assert len(configs) == 8 and all(b.within_limits for b in report.branches)
    assert report.reachable and report.reason is None
    # ... and the numerical solver (multi-start LM) finds nothing else
    for q in solve_pose(robot, target, start=start, method="numeric"):
        assert any(same_modulo_turns(q, c) for c in configs)
    for q in configs:
        pos, rot = fk_error(urdf, q, target)
        assert pos < 1e-6 and rot < 1e-6
    np.testing.assert_allclose(report.target.position, target.translation, atol=1e-12)
    np.testing.assert_allclose(rotation(report.target.quaternion), target.rotation, atol=1e-12)


def test_ik_reports_the_branches_outside_the_joint_limits(robot, urdf):
    position, approach = [0.188, -0.162, 0.02], [0.057, -0.43, -0.845]
    report = I.ik_branches(robot, Scene.empty(), NONE,
                           fruit={"position": position, "approach": approach})
    target = fruit_target(position, approach)
    within = [b for b in report.branches if b.within_limits]
    outside = [b for b in report.branches if not b.within_limits]
    assert len(within) == 6 and len(outside) == 2
    assert [b.within_limits for b in report.branches] == [True] * 6 + [False] * 2
    # the same arm with the elbow free to turn: its solver finds exactly these eight
    model = pin.buildModelFromUrdf(str(URDF))
    model.lowerPositionLimit = np.full(6, -TWO_PI)
    model.upperPositionLimit = np.full(6, TWO_PI)
    geom = pin.buildGeomFromUrdf(model, str(URDF), pin.COLLISION)
    wide = RobotModel(model, geom, "tool", "wide")
    free = solve_pose(wide, target)
    assert len(free) == 8
    for b in report.branches:
        assert sum(same_modulo_turns(b.configuration, q) for q in free) == 1
        pos, rot = fk_error(urdf, b.configuration, target)
        assert pos < 1e-6 and rot < 1e-6
    for b in outside:
        assert abs(b.configuration[2]) > robot.upper[2]  # the elbow's +-162 deg
        assert (np.abs(b.configuration) <= math.pi).all()


def test_ik_collision_status_is_the_pickers(robot, tree_request):
    scene, fruit, start = tree_request
    report = I.ik_branches(robot, scene, fruit=fruit, start=start)
    picking = picking_configuration(robot, scene, fruit["position"], start=start,
                                    fruit_radius=fruit["radius"])
    np.testing.assert_array_equal([b.configuration for b in report.branches],
                                  picking.configurations)
    assert [b.collision_free for b in report.branches] == picking.collision_free.tolist()
    touching = [b for b in report.branches if not b.collision_free]
    assert touching and all(b.state.worst.distance <= 0.0 for b in touching)
    assert all(b.state.min_clearance > 0.0 for b in report.branches if b.collision_free)


@pytest.fixture(scope="module")
def tree_request():
    from app.api import convert
    from app.models import PlanRequest
    from app.models.examples import SMALL_TREE_EXAMPLE

    req = PlanRequest.model_validate(SMALL_TREE_EXAMPLE)
    fruit = {"position": req.fruit.position, "radius": req.fruit.radius}
    return convert.scene(req.scene), fruit, np.array(req.start)


def test_ik_of_a_tool_pose_finds_the_configuration_it_came_from(robot, urdf):
    model, data, _, _ = urdf
    q = np.array([0.4, -1.2, 1.1, -0.5, 0.9, 0.3])
    pin.framesForwardKinematics(model, data, q)
    M = data.oMf[model.getFrameId("tool")]
    target = I.tool_target(M.translation, pin.Quaternion(M.rotation).coeffs())
    report = I.ik_branches(robot, Scene.empty(), tool_pose=target, start=q)
    np.testing.assert_allclose(report.branches[0].configuration, q, atol=1e-9)  # nearest first


def test_an_unreachable_fruit_or_one_inside_foliage_is_a_report_not_an_error(robot):
    far = I.ik_branches(robot, Scene.empty(), fruit={"position": [3.0, 0.0, 0.4]})
    assert far.branches == () and not far.reachable and far.reason == "no_ik_solution"
    assert "out of the arm's reach" in far.message
    # a sphere around the fruit bigger than the fruit: every grasp touches it
    bush = I.ik_branches(robot, sphere_scene(([0.5, 0.02, 0.4], 0.1)),
                         fruit={"position": [0.5, 0.02, 0.4]})
    assert bush.reachable and bush.reason == "goal_in_collision"
    assert not any(b.collision_free for b in bush.branches)
    assert "scene.spheres[0]" in bush.message


def test_a_tool_pose_quaternion_must_be_unit():
    with pytest.raises(InvalidGeometryError) as exc:
        I.tool_target([0.5, 0.0, 0.4], [0.0, 0.8, 0.0, 0.7])
    assert exc.value.field == "tool_pose.quaternion"


# -- checking configurations -------------------------------------------------------------------


Q0 = np.array([-0.367, -1.572, 1.221, 0.351, -1.978, -1.571])
"""The arm reaching out horizontally: the gripper along +x at 0.4 m height, the tool at about
(0.5, 0.02, 0.4) m (an IK branch of the small tree's fruit), nothing of the arm beyond it."""


def capsule_of(robot, q, name) -> I.CapsulePose:
    return next(c for c in I.forward(robot, q)[0].capsules if c.name == name)


def test_check_flags_a_sphere_placed_on_a_link(robot):
    forearm = capsule_of(robot, Q0, "forearm")
    centre = 0.5 * (forearm.a + forearm.b)
    report = I.check(robot, sphere_scene((centre, 0.01)), NONE, Q0)
    assert not report.valid and report.reason == "in_collision"
    st = report.states[0]
    assert not st.valid
    # the sphere's centre is on the forearm's axis: they overlap by both radii
    assert st.links["forearm"] == pytest.approx(-(forearm.radius + 0.01), abs=1e-9)
    assert st.clearance["scene"] == pytest.approx(-(forearm.radius + 0.01), abs=1e-9)
    assert (st.closest.link, st.closest.body, st.closest.kind) == ("forearm", "scene.spheres[0]", "scene")
    c = report.contact
    assert c.configuration_index == 0 and c.segment is None
    assert (c.pair.link, c.pair.body) == ("forearm", "scene.spheres[0]")
    # without the sphere the configuration is free
    assert I.check(robot, Scene.empty(), NONE, Q0).valid


def test_clearance_agrees_with_coal_distance_on_the_shapes(robot):
    gripper = capsule_of(robot, Q0, "gripper")
    axis = (gripper.b - gripper.a) / np.linalg.norm(gripper.b - gripper.a)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    centre = 0.5 * (gripper.a + gripper.b) + (gripper.radius + 0.03 + 0.004) * side
    report = I.check(robot, sphere_scene((centre, 0.03)), NONE, Q0)
    st = report.states[0]
    # coal on shapes built here: the capsule from the FK end points, the sphere from the scene
    length = float(np.linalg.norm(gripper.b - gripper.a))
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis).matrix()
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    d = coal.distance(coal.Capsule(gripper.radius, length),
                      coal.Transform3s(rot, 0.5 * (gripper.a + gripper.b)),
                      coal.Sphere(0.03), coal.Transform3s(np.eye(3), centre), request, result)
    assert d == pytest.approx(0.004, abs=1e-9)  # nearer than the wrist's 8 mm: the closest
    assert st.links["gripper"] == pytest.approx(d, abs=1e-9)
    assert st.clearance["scene"] == pytest.approx(d, abs=1e-9)
    assert report.valid and report.reason is None
    pair = st.closest
    assert (pair.link, pair.body, pair.kind) == ("gripper", "scene.spheres[0]", "scene")
    assert np.linalg.norm(pair.point_on_body - centre) == pytest.approx(0.03, abs=1e-9)
    assert np.linalg.norm(pair.point_on_body - pair.point_on_link) == pytest.approx(d, abs=1e-9)


def test_a_clearance_beyond_the_near_distance_is_none_not_a_cap(robot):
    gripper = capsule_of(robot, Q0, "gripper")
    tip = gripper.b + (gripper.b - gripper.a) / np.linalg.norm(gripper.b - gripper.a) * 0.5
    far = I.check(robot, sphere_scene((tip, 0.01)), NONE, Q0).states[0]
    assert far.clearance["scene"] == math.inf and far.clearance["environment"] == math.inf
    assert math.isfinite(far.clearance["self"])  # the arm's own pairs are always near
    near_tip = gripper.b + (gripper.b - gripper.a) / np.linalg.norm(gripper.b - gripper.a) * (
        gripper.radius + 0.01 + NEAR_DISTANCE - 0.01)
    near = I.check(robot, sphere_scene((near_tip, 0.01)), NONE, Q0).states[0]
    assert near.clearance["scene"] == pytest.approx(NEAR_DISTANCE - 0.01, abs=1e-9)


def test_the_margin_applies_to_obstacles_not_to_the_arms_own_links(robot):
    gripper = capsule_of(robot, Q0, "gripper")
    axis = (gripper.b - gripper.a) / np.linalg.norm(gripper.b - gripper.a)
    centre = gripper.b + axis * (gripper.radius + 0.02 + 0.005)  # 5 mm beyond the tip
    scene = sphere_scene((centre, 0.02))
    assert I.check(robot, scene, NONE, Q0).valid
    tight = I.check(robot, scene, NONE, Q0, margin=0.01)
    assert not tight.valid and tight.contact.pair.kind == "scene"
    assert tight.contact.pair.distance == pytest.approx(0.005, abs=1e-9)
    # the wrist's 8 mm between elbow offset and wrist 2 is by construction: still free
    st = I.check(robot, Scene.empty(), NONE, Q0, margin=0.05).states[0]
    assert st.clearance["self"] < 0.05 and st.valid
    with pytest.raises(SettingsError):
        I.check(robot, Scene.empty(), NONE, Q0, margin=-0.001)


def test_a_held_fruit_is_checked_like_a_link(robot):
    k = I.forward(robot, Q0)[0]
    z = rotation(k.tool.quaternion)[:, 2]
    centre = k.tool.position + 0.07 * z  # ahead of the tool point, along the approach
    scene = sphere_scene((centre, 0.035))
    assert I.check(robot, scene, NONE, Q0).valid  # the gripper alone is 30 mm away
    held = I.check(robot, scene, NONE, Q0, held_radius=0.04)
    assert not held.valid and held.contact.pair.link == "held_fruit"
    assert held.states[0].links["held_fruit"] == pytest.approx(0.07 - 0.04 - 0.035, abs=1e-9)


def test_limits_are_checked_and_named(robot):
    with pytest.raises(JointLimitError) as exc:
        I.check(robot, Scene.empty(), None, [[0.0] * 6, [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]],
                path=True, field="path")
    assert exc.value.field == "path[1][2]"
    with pytest.raises(ShapeError) as exc:
        I.check(robot, Scene.empty(), None, [0.0] * 6, path=True, field="path")
    assert exc.value.field == "path"


# -- checking paths ----------------------------------------------------------------------------


PATH = Q0 + np.outer([0.0, 0.4, 0.8, 1.2], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
"""The outstretched arm swept about joint 1: the tool moves about 0.2 m per move."""


def test_a_path_through_a_sphere_is_invalid_at_the_right_segment(robot):
    middle = 0.5 * (PATH[1] + PATH[2])
    tool = I.forward(robot, middle)[0].tool.position
    scene = sphere_scene((tool, 0.02))
    # the configurations themselves are clear of it (only the move between 1 and 2 is not)
    assert all(s.valid for s in I.check(robot, scene, NONE, PATH).states)
    report = I.check(robot, scene, NONE, PATH, path=True)
    assert not report.valid and report.reason == "in_collision"
    c = report.contact
    assert c.segment == 1 and c.configuration_index is None and 0.0 < c.t < 0.5
    np.testing.assert_allclose(c.configuration, PATH[1] + c.t * (PATH[2] - PATH[1]), atol=1e-12)
    assert c.pair.body == "scene.spheres[0]" and abs(c.pair.distance) < 1e-6  # where it begins
    # just before it the arm is free, just after it is not (coal, at both sides)
    before = I.check(robot, scene, NONE, PATH[1] + (c.t - 1e-4) * (PATH[2] - PATH[1]))
    after = I.check(robot, scene, NONE, PATH[1] + (c.t + 1e-4) * (PATH[2] - PATH[1]))
    assert before.valid and not after.valid
    assert I.check(robot, Scene.empty(), NONE, PATH, path=True).valid


def test_a_path_starting_in_contact_says_so(robot):
    forearm = capsule_of(robot, PATH[0], "forearm")
    scene = sphere_scene((0.5 * (forearm.a + forearm.b), 0.01))
    report = I.check(robot, scene, NONE, PATH, path=True)
    assert report.reason == "start_state_in_collision"
    assert report.contact.configuration_index == 0 and report.contact.segment is None
    # a later configuration in contact: the move into it touches first, and says where
    tool = I.forward(robot, PATH[3])[0].tool.position
    last = I.check(robot, sphere_scene((tool, 0.01)), NONE, PATH, path=True)
    assert last.reason == "in_collision" and not last.states[3].valid
    c = last.contact
    assert c.segment == 2 and c.configuration_index is None and 0.5 < c.t < 1.0
    assert c.pair.link == "gripper"


def test_the_robots_surroundings_count_and_can_be_left_out(robot):
    down = np.array([0.0, 0.9, 0.6, 0.0, 0.0, 0.0])  # the arm reaching below its base
    default = I.check(robot, Scene.empty(), None, down)
    bare = I.check(robot, Scene.empty(), NONE, down)
    assert not default.valid and default.contact.pair.kind == "environment"
    assert bare.valid and bare.clearance["environment"] == math.inf
