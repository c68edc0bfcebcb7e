"""The robot's fixed surroundings and its allowed-collision matrix, as data beside the URDF."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.collision.environment import Environment, box_rotation
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import collision_model
from app.core.errors import InvalidGeometryError, NonFiniteError, ShapeError
from app.core.model import acm
from app.core.model.ik import DEFAULT_FRUIT_RADIUS
from app.core.model.robot import ROBOTS_DIR, load_robot
from app.core.scenarios import paper_table6


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_the_shipped_srdf_is_what_the_generator_makes():
    """Deterministic: regenerating from the URDF gives the file that ships, byte for byte."""
    shipped = (ROBOTS_DIR / "ec63m.srdf").read_text()
    assert acm.srdf_text(ROBOTS_DIR / "ec63m.urdf", DEFAULT_FRUIT_RADIUS) == shipped


def test_only_adjacent_or_always_touching_pairs_are_disabled(robot):
    reasons = set(robot.disabled_pairs.values())
    assert reasons <= {"Adjacent", "Always"}
    # the rare folds stay checked: the gripper against the base column and the upper arm
    pairs = {tuple(sorted(p)) for p in robot.disabled_pairs}
    assert ("base_link", "link6") not in pairs and ("link2", "link6") not in pairs
    names = robot.capsule_names
    enabled = {(names[a], names[b]) for a, b in robot.self_pairs()}
    assert ("base_column", "gripper") in enabled and ("upper_arm", "gripper") in enabled
    # the held fruit is checked against every link but the gripper that holds it
    held = {names[b] if b < len(names) else "held_fruit" for a, b in robot.self_pairs(True)
            if b == len(names)} | {names[a] for a, b in robot.self_pairs(True) if b == len(names)}
    assert "gripper" not in held and "base_column" in held


def test_the_paper_start_and_the_presets_are_free_in_the_robots_world(robot):
    """At q = 0 (Table 6's start) the wrist capsules dip to z = -0.003 m: the plane at
    -0.02 m keeps 17 mm under them; both presets are free of the surroundings and of the arm."""
    model = collision_model(robot, Scene.empty(), influence=np.inf)
    checker = CollisionChecker(robot, model)
    by_kind = checker.clearance_by_kind(np.zeros(6))
    assert by_kind["environment"] == pytest.approx(0.017, abs=1e-6)
    assert by_kind["self"] > 0.0
    for name in ("initial", "release"):
        assert checker.clearance(robot.presets[name]) > 0.0, name


def test_the_release_preset_holds_the_fruit_over_the_storage_box(robot):
    tool = robot.tool_pose(robot.presets["release"]).translation
    walls = {e.name: e.box for e in robot.environment.boxes if e.name.startswith("storage_box")}
    assert len(walls) == 4
    lo = np.min([b[0:3] - b[12:15] for b in walls.values()], axis=0)
    hi = np.max([b[0:3] + b[12:15] for b in walls.values()], axis=0)
    assert lo[0] < tool[0] < hi[0] and lo[1] < tool[1] < hi[1]  # over the opening
    assert tool[2] - DEFAULT_FRUIT_RADIUS > hi[2]  # the held fruit above the rim
    held = collision_model(robot, Scene.empty(), influence=np.inf, held_radius=DEFAULT_FRUIT_RADIUS)
    assert held.clearance(robot.presets["release"]) > 0.0


def test_a_request_merges_with_the_robots_environment_by_name(robot):
    env = robot.environment
    assert {"mounting_plane", "vehicle_deck", "control_cabinet"} <= set(env.names())
    merged = env.merge([
        {"name": "mounting_plane", "type": "plane", "height": -0.05, "exempt": ["base_column"]},
        {"name": "control_cabinet", "enabled": False},
        {"name": "camera_mast", "type": "capsule", "a": [-0.25, 0.4, 0.0], "b": [-0.25, 0.4, 0.9],
         "radius": 0.03},
    ])
    assert merged.plane.height == -0.05
    assert "control_cabinet" not in merged.names()
    assert "camera_mast" in merged.names()
    # the rest is untouched, and the robot's own environment did not change
    assert "vehicle_deck" in merged.names() and env.plane.height == -0.02
    # the plane goes only when asked, explicitly
    assert env.merge([{"name": "mounting_plane", "enabled": False}]).plane is None


def test_a_camera_mast_is_an_obstacle_once_added(robot):
    q = robot.presets["initial"]
    tool = robot.tool_pose(q).translation
    mast = [{"name": "camera_mast", "type": "capsule", "a": list(tool - [0, 0, 0.3]),
             "b": list(tool + [0, 0, 0.3]), "radius": 0.02}]
    model = collision_model(robot, Scene.empty(), robot.environment.merge(mast))
    assert model.clearance(q) < 0.0
    assert "camera_mast" in model.describe_contact(q)


@pytest.mark.parametrize(
    "entry, error, field",
    [
        ({"name": "crate", "type": "box", "center": [0, 0, 0], "half_extents": [0.1, 0.0, 0.1]},
         InvalidGeometryError, "environment[0].half_extents[1]"),
        ({"name": "crate", "type": "box", "center": [0, float("nan"), 0],
          "half_extents": [0.1, 0.1, 0.1]}, NonFiniteError, "environment[0].center"),
        ({"name": "crate", "type": "box", "center": [0, 0, 0], "half_extents": [0.1, 0.1, 0.1],
          "quaternion": [0, 0, 0, 2]}, InvalidGeometryError, "environment[0].quaternion"),
        ({"name": "crate", "type": "cone"}, ShapeError, "environment[0].type"),
        ({"type": "box"}, ShapeError, "environment[0].name"),
        ({"name": "crate", "type": "sphere", "center": [0, 0, 0], "radius": -1},
         InvalidGeometryError, "environment[0].radius"),
        ({"name": "crate", "type": "box", "center": [0, 0, 0], "half_extents": [1, 1, 1],
          "colour": "red"}, ShapeError, "environment[0].colour"),
    ],
)
def test_bad_environment_entries_name_the_field(robot, entry, error, field):
    with pytest.raises(error) as exc:
        robot.environment.merge([entry])
    assert exc.value.field == field


def test_quaternions_are_normalised_within_a_tolerance():
    q = np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)]) * (1 + 5e-7)
    rot = box_rotation(q, "q")
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rot[:2, :2], [[np.cos(0.6), -np.sin(0.6)], [np.sin(0.6), np.cos(0.6)]])
    with pytest.raises(InvalidGeometryError):
        box_rotation(q * 1.001, "q")


def test_scene_boxes_are_obstacles_and_bad_ones_are_refused(robot):
    q = robot.presets["initial"]
    tool = robot.tool_pose(q).translation
    crate = Scene.from_primitives(boxes=[(tool, [0.05, 0.05, 0.05], [0, 0, 0.3826834, 0.9238795])])
    model = collision_model(robot, crate)
    assert model.clearance(q) < 0.0 and "scene.boxes[0]" in model.describe_contact(q)
    with pytest.raises(InvalidGeometryError) as exc:
        Scene.from_primitives(boxes=[([0, 0, 0], [0.1, -0.1, 0.1])])
    assert exc.value.field == "boxes[0].half_extents[1]"


def test_an_environment_that_swallows_the_start_is_refused_naming_both_bodies(robot):
    from app.core import plan
    from app.core.errors import StartInCollisionError

    case = paper_table6()
    slab = robot.environment.merge([{"name": "workbench", "type": "box", "center": [0.4, 0, 0.1],
                                     "half_extents": [0.3, 0.3, 0.05]}])
    with pytest.raises(StartInCollisionError) as exc:
        plan(robot, case.scene, case.start, case.goal, environment=slab)
    assert exc.value.field == "start"
    assert "workbench" in exc.value.message and "touches" in exc.value.message
