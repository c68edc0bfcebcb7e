"""The picking cycle on the example tree: nine motions, the fruit rule, skips and the order.

Second computations: every path is re-checked with coal sampled every 2 mrad against a scene
the test builds itself from the rule (not the scene the cycle stored), picking motions end where
Pinocchio's forward kinematics puts the tool on the fruit, and the "shortest" order is checked
against every permutation.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pydantic import ValidationError

from app.api import convert
from app.core.cycle import (
    CyclePresets,
    Fruit,
    FruitStatus,
    MotionKind,
    cycle_presets,
    plan_cycle,
    run_joint_distance,
    shortest_order,
)
from app.core.errors import (
    GoalInCollisionError,
    InvalidGeometryError,
    JointLimitError,
    PlannerInputError,
    SettingsError,
    ShapeError,
    StartInCollisionError,
)
from app.core.model.ik import picking_configuration
from app.core.planning.planner import plan
from app.core.collision.scene import Scene
from app.core.settings import iapf_defaults, with_overrides
from app.core.collision.validate import CollisionChecker
from app.models.cycle import CycleRequest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CYCLE_FILE = EXAMPLES / "citrus_tree_cycle.json"
PLAN_FILE = EXAMPLES / "citrus_tree.json"
KINDS = (MotionKind.PICKING, MotionKind.RELEASING, MotionKind.INITIALIZATION)


@dataclass(frozen=True)
class Inputs:
    """The example request's inputs as the core's types (through the one mapping)."""

    scene: Scene
    start: np.ndarray
    fruits: tuple[Fruit, ...]
    order: str


@pytest.fixture(scope="module")
def request_():
    req = convert.load_cycle_request(CYCLE_FILE)
    return Inputs(convert.scene(req.scene), np.asarray(req.start),
                  tuple(convert.fruit(f, i) for i, f in enumerate(req.fruits)), req.order)


@pytest.fixture(scope="module")
def cycle(robot):
    """The paper's three-motion cycle on the example tree (``mode: "paper"``)."""
    req = convert.load_cycle_request(CYCLE_FILE).model_copy(update={"mode": "paper"})
    return convert.plan_cycle_request(robot, req)


@pytest.fixture(scope="module")
def direct(robot):
    """The default cycle on the example tree: no return between fruits."""
    return convert.plan_cycle_request(robot, convert.load_cycle_request(CYCLE_FILE))


def rule_scene(tree: Scene, fruits, on_tree) -> Scene:
    """The fruit rule, built independently: the tree plus the fruits in ``on_tree``."""
    spheres = [*tree.spheres().tolist(), *[[*fruits[i].position, fruits[i].radius] for i in on_tree]]
    return Scene.from_primitives(spheres, tree.segments())


def dense_min_clearance(robot, scene: Scene, path, step: float = 0.002) -> float:
    """Coal clearance sampled every ``step`` rad (joint-space norm) along a joint path."""
    checker = CollisionChecker(robot, scene)
    path = np.asarray(path, dtype=float)
    lowest = checker.clearance(path[0])
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


# -- the example tree ------------------------------------------------------------------------


def test_example_tree_is_modelled_the_paper_way(request_):
    tree = request_.scene
    assert tree.n_spheres >= 10 and tree.n_segments >= 10
    assert np.all((tree.segments()[:, 6] >= 0.005) & (tree.segments()[:, 6] <= 0.015))
    assert len(request_.fruits) == 3
    for f in request_.fruits:
        assert f.radius == pytest.approx(0.04)
        # near the top: above every sphere centre of the crown in front of the robot
        assert f.position[2] > tree.spheres()[:, 2].max()
    assert request_.order == "given"


def test_the_single_plan_example_is_the_same_tree_with_citrus_2(robot, request_):
    payload = json.loads(PLAN_FILE.read_text())
    cyc = json.loads(CYCLE_FILE.read_text())
    assert payload["fruit"] == cyc["fruits"][1]
    others = [{"center": f["position"], "radius": f["radius"]} for k, f in enumerate(cyc["fruits"]) if k != 1]
    assert payload["scene"]["spheres"] == cyc["scene"]["spheres"] + others
    assert payload["scene"]["segments"] == cyc["scene"]["segments"]
    scene = Scene.from_primitives([[*s["center"], s["radius"]] for s in payload["scene"]["spheres"]],
                                  [[*g["start"], *g["end"], g["radius"]] for g in payload["scene"]["segments"]])
    fruit = payload["fruit"]
    sol = picking_configuration(robot, scene, fruit["position"], fruit["approach"],
                                start=payload["start"], fruit_radius=fruit["radius"])
    assert plan(robot, scene, payload["start"], sol.goal, iapf_defaults()).reached


# -- the cycle on it -------------------------------------------------------------------------


def test_all_nine_motions_reach_in_the_given_order(cycle):
    assert cycle.order == (0, 1, 2)
    assert cycle.picked == (0, 1, 2) and cycle.skipped == ()
    assert [f.index for f in cycle.fruits] == [0, 1, 2]
    for f in cycle.fruits:
        assert f.status == FruitStatus.PICKED and f.reason is None
        assert tuple(m.kind for m in f.motions) == KINDS
        assert all(m.reached for m in f.motions)
        assert f.planning_time_ms == pytest.approx(sum(m.metrics.planning_time_ms for m in f.motions))
    assert len(cycle.motions) == 9
    assert cycle.planning_time_ms == pytest.approx(sum(f.planning_time_ms for f in cycle.fruits))
    assert cycle.wall_time_ms >= cycle.planning_time_ms


def test_every_motion_starts_where_the_previous_ended(robot, cycle, request_):
    previous = request_.start
    for m in cycle.motions:
        np.testing.assert_array_equal(m.start, previous)
        np.testing.assert_array_equal(m.waypoints[0], m.start)
        previous = m.waypoints[-1]
    np.testing.assert_array_equal(cycle.end, previous)


def test_picking_ends_at_the_fruit_and_the_others_on_the_presets(robot, cycle, request_):
    presets = robot.presets
    for f in cycle.fruits:
        pick, release, back = f.motions
        ap = f.approach
        # the picking motion ends at the pre-grasp pose; the straight approach goes on into
        # the fruit, the retreat comes back, and the releasing motion starts there
        np.testing.assert_allclose(pick.waypoints[-1], ap.q_pregrasp, atol=1e-12)
        np.testing.assert_allclose(ap.approach_path[0], ap.q_pregrasp, atol=1e-12)
        np.testing.assert_allclose(ap.retreat_path[-1], release.waypoints[0], atol=1e-12)
        pose = robot.tool_pose(ap.q_grasp)
        assert np.linalg.norm(pose.translation - f.fruit.position) < 1e-6
        approach = f.fruit.approach / np.linalg.norm(f.fruit.approach)
        assert np.dot(pose.rotation[:, 2], ap.direction) > 1.0 - 1e-9  # the gripper moves into it
        assert np.dot(ap.direction, approach) > np.cos(np.radians(45.0)) - 1e-9
        # every motion is timed, and the fruit's motion time adds them and the straight parts
        assert all(m.trajectory is not None and m.duration_s > 0 for m in f.motions)
        total = sum(m.duration_s for m in f.motions) + ap.approach.duration + ap.retreat.duration
        assert f.motion_time_s == pytest.approx(total)
        np.testing.assert_allclose(release.waypoints[-1], presets["release"], atol=1e-12)
        np.testing.assert_allclose(back.waypoints[-1], presets["initial"], atol=1e-12)
        for m in f.motions:
            assert m.metrics.total_error_deg < 0.01  # exact finish on every goal
            assert np.all(m.waypoints >= robot.lower) and np.all(m.waypoints <= robot.upper)


def test_every_path_is_free_in_the_scene_the_rule_gives_that_motion(robot, cycle, request_):
    fruits = request_.fruits
    on_tree = [0, 1, 2]
    for f in cycle.fruits:
        expected = rule_scene(request_.scene, fruits, [k for k in on_tree if k != f.index])
        for m in f.motions:
            # the stored scene is the rule's (as a set of primitives) ...
            assert sorted(map(tuple, m.scene.capsules.round(12))) == sorted(map(tuple, expected.capsules.round(12)))
            # ... and an independent dense coal check finds the path free in it
            assert dense_min_clearance(robot, expected, m.waypoints) > 0.0, (f.index, m.kind)
        on_tree.remove(f.index)


def test_the_straight_motions_collide(robot, cycle):
    """The tree is dense enough that straight motions collide: the joint-space line from where
    each fruit's cycle starts to its grasp, and from the grasp to the release preset, hit the
    tree or a fruit still on it. (With the 8 cm retreat, the planned releasing motion starts
    from the pre-grasp pose, outside the branches; its straight line may then be free.)"""
    for f in cycle.fruits:
        pick, release = f.motions[:2]
        to_fruit = np.array([pick.start, f.approach.q_grasp])
        assert dense_min_clearance(robot, pick.scene, to_fruit) < -0.005, (f.index, "picking")
        from_fruit = np.array([f.approach.q_grasp, release.goal])
        assert dense_min_clearance(robot, release.scene, from_fruit) < -0.005, (f.index, "releasing")


def test_without_fruit_obstacles_only_the_tree_is_in_the_scenes(robot, request_):
    res = plan_cycle(robot, request_.scene, request_.start, request_.fruits[1:2], fruit_obstacles=False)
    assert res.picked == (0,)
    for m in res.motions:
        np.testing.assert_array_equal(m.scene.capsules, request_.scene.capsules)


def test_an_unreachable_fruit_is_skipped_and_the_others_are_planned(robot, request_):
    far = Fruit(np.array([1.6, 0.0, 0.6]), None, 0.04)
    fruits = [request_.fruits[0], far, request_.fruits[1]]
    res = plan_cycle(robot, request_.scene, request_.start, fruits, mode="paper")
    assert res.picked == (0, 2) and res.skipped == (1,)
    skipped = res.fruit(1)
    assert skipped.status == FruitStatus.SKIPPED
    assert skipped.reason == "fruit_unreachable"
    assert skipped.failed_motion == MotionKind.PICKING
    assert skipped.motions == () and skipped.picking is None and skipped.message
    # the arm stayed where it was: the next fruit starts from the same configuration
    np.testing.assert_array_equal(res.fruit(2).start, skipped.start)
    np.testing.assert_array_equal(res.fruit(2).motions[0].start, skipped.start)
    # and the skipped fruit is still on the tree for the fruit after it
    assert any(np.allclose(row[:3], far.position) for row in res.fruit(2).scene.spheres())
    assert len(res.motions) == 6 and all(m.reached for m in res.motions)


def test_a_fruit_given_again_is_skipped_once_planned_and_never_an_obstacle(robot, request_):
    """Issue 15: the same fruit twenty times was "picked" twenty times. A fruit whose centre
    lies within the smaller radius of an earlier one's is that fruit again: skipped as
    ``duplicate_fruit`` naming the first, which is planned as usual; neither copy is an
    obstacle of the other fruits' motions."""
    from dataclasses import replace as dc_replace

    from app.core.cycle import DUPLICATE_FRUIT, duplicate_fruits

    first, other = request_.fruits[0], request_.fruits[1]
    nudged = dc_replace(first, position=np.asarray(first.position) + [0.01, 0.0, 0.0])
    fruits = [first, first, other, nudged]
    assert duplicate_fruits(fruits) == {1: 0, 3: 0}
    assert duplicate_fruits([first, other]) == {}
    res = plan_cycle(robot, request_.scene, request_.start, fruits)
    assert res.picked == (0, 2) and res.skipped == (1, 3)
    for i in (1, 3):
        dup = res.fruit(i)
        assert dup.reason == DUPLICATE_FRUIT and "fruits[0]" in dup.message
        assert dup.motions == () and dup.failed_motion is None
    assert "10.0 mm apart" in res.fruit(3).message
    spheres = res.fruit(2).scene.spheres()
    assert not any(np.allclose(row[:3], nudged.position) for row in spheres)
    shortest = plan_cycle(robot, request_.scene, request_.start, fruits, order="shortest")
    assert set(shortest.picked) == {0, 2} and set(shortest.skipped) == {1, 3}


def test_a_motion_that_does_not_reach_skips_its_fruit_and_nothing_moves(robot, request_):
    # releasing needs ~540 iterations of 0.01 rad (a 5.5 rad move), picking ~110: cap at 300
    settings = with_overrides(iapf_defaults(), fallback=False, loop={"max_iterations": 300})
    res = plan_cycle(robot, request_.scene, request_.start, request_.fruits[:2], settings=settings,
                     mode="paper")
    assert res.picked == ()
    for f in res.fruits:
        assert f.reason == "iteration_limit"
        assert f.failed_motion == MotionKind.RELEASING
        assert [m.kind for m in f.motions] == [MotionKind.PICKING, MotionKind.RELEASING]
        assert f.motions[0].reached and not f.motions[1].reached
        np.testing.assert_array_equal(f.start, request_.start)
    np.testing.assert_array_equal(res.end, request_.start)
    assert res.motions == ()
    # citrus 1 was not picked, so it is still an obstacle for citrus 2
    assert any(np.allclose(row[:3], request_.fruits[0].position) for row in res.fruit(1).scene.spheres())


def test_presets_can_be_overridden(robot, request_):
    release = robot.presets["release"].copy()
    release[0] -= 0.3  # the box a little to the side
    res = plan_cycle(robot, request_.scene, request_.start, request_.fruits[1:2],
                     presets={"release": release})
    assert res.presets.release.tolist() == release.tolist()
    np.testing.assert_array_equal(res.presets.initial, robot.presets["initial"])
    np.testing.assert_allclose(res.fruits[0].motion("releasing").waypoints[-1], release, atol=1e-12)


# -- the shortest order ----------------------------------------------------------------------


def _picks(robot, request_, origin):
    """Each fruit's picking configuration from ``origin``, against the tree and the others."""
    out = []
    for i, f in enumerate(request_.fruits):
        scene = rule_scene(request_.scene, request_.fruits, [k for k in range(3) if k != i])
        out.append(picking_configuration(robot, scene, f.position, f.approach, start=origin,
                                         fruit_radius=f.radius).goal)
    return out


def test_shortest_order_is_the_best_permutation_and_plans(robot, request_):
    presets = cycle_presets(robot)
    start = presets.initial.copy()
    start[0] += 0.35  # the arm turned towards citrus 3 (+y)
    from_start, from_initial = _picks(robot, request_, start), _picks(robot, request_, presets.initial)
    order = shortest_order(start, presets, from_start, from_initial)
    assert sorted(order) == [0, 1, 2]
    cost = {p: run_joint_distance(start, presets, from_start, from_initial, p)
            for p in itertools.permutations(range(3))}
    assert cost[order] == pytest.approx(min(cost.values()), abs=1e-12)
    assert cost[order] <= cost[(0, 1, 2)]
    assert order[0] == 2  # turned towards citrus 3, it goes first
    res = plan_cycle(robot, request_.scene, start, request_.fruits, order="shortest", mode="paper")
    assert res.order == order and res.order_mode == "shortest"
    assert res.picked == order


def test_shortest_order_keeps_the_given_order_when_the_arm_starts_on_initial():
    presets = CyclePresets(np.zeros(6), np.ones(6))
    picks = [np.full(6, v) for v in (0.3, 0.1, 0.2)]
    assert shortest_order(presets.initial, presets, picks, picks) == (0, 1, 2)
    # unreachable fruits go last
    assert shortest_order(presets.initial, presets, [None, *picks[1:]], [None, *picks[1:]]) == (1, 2, 0)


def test_run_joint_distance_by_hand():
    presets = CyclePresets(np.zeros(6), np.r_[1.0, np.zeros(5)])
    start = np.r_[0.0, 2.0, np.zeros(4)]
    pick = np.r_[0.0, 0.0, 3.0, np.zeros(3)]
    # from start: |start - pick| = sqrt(13), |pick - release| = sqrt(10), |release - initial| = 1
    one = math.sqrt(13) + math.sqrt(10) + 1.0
    assert run_joint_distance(start, presets, [pick], [pick], [0]) == pytest.approx(one)
    # a second fruit from initial: 3 + sqrt(10) + 1; an unreachable one adds nothing
    two = one + 3.0 + math.sqrt(10) + 1.0
    assert run_joint_distance(start, presets, [pick, None, pick], [pick, None, pick], [1, 0, 2]) == pytest.approx(two)


# -- bad input -------------------------------------------------------------------------------


def test_bad_input_raises_with_the_field(robot, request_):
    tree, start, fruits = request_.scene, request_.start, request_.fruits
    with pytest.raises(SettingsError) as exc:
        plan_cycle(robot, tree, start, fruits, order="random")
    assert exc.value.field == "order"
    with pytest.raises(SettingsError) as exc:
        plan_cycle(robot, tree, start, fruits, mode="fast")
    assert exc.value.field == "mode"
    with pytest.raises(InvalidGeometryError) as exc:
        plan_cycle(robot, tree, start, [fruits[0], ([0.5, 0.0, 0.6], [0, 0, 0], 0.04)])
    assert exc.value.field == "fruits[1].approach"
    with pytest.raises(InvalidGeometryError) as exc:
        plan_cycle(robot, tree, start, [{"position": [0.5, 0.0, 0.6], "radius": -1.0}])
    assert exc.value.field == "fruits[0].radius"
    with pytest.raises(ShapeError) as exc:
        plan_cycle(robot, tree, start, fruits, presets={"release": [0.0] * 5})
    assert exc.value.field == "presets.release"
    with pytest.raises(ShapeError):
        plan_cycle(robot, tree, start, fruits, presets={"storage": [0.0] * 6})
    with pytest.raises(JointLimitError):
        plan_cycle(robot, tree, start, fruits, presets={"initial": [0, 0, 3.0, 0, 0, 0]})
    # the start touching a fruit (citrus 2's picking configuration is inside citrus 2)
    pick = _picks(robot, request_, robot.presets["initial"])[1]
    with pytest.raises(StartInCollisionError):
        plan_cycle(robot, tree, pick, fruits)
    # a preset inside the tree with no clear configuration found near it (a search that
    # looks only 1 mrad away): refused naming the preset
    from app.core.cycle import WaitingSearch

    tool = robot.tool_pose(robot.presets["initial"]).translation
    crowded = Scene.from_primitives([*tree.spheres().tolist(), [*tool, 0.05]], tree.segments())
    with pytest.raises(GoalInCollisionError) as exc:
        plan_cycle(robot, crowded, robot.presets["release"], fruits,
                   waiting_search=WaitingSearch(radii=(1e-3,), samples=4))
    assert exc.value.field == "presets.initial"


def test_a_robot_without_presets_needs_them_given(robot):
    class Bare:
        name, presets = "bare", {}
        check_configuration = robot.check_configuration

    with pytest.raises(PlannerInputError) as exc:
        cycle_presets(Bare())
    assert exc.value.field == "presets.initial"
    given = cycle_presets(Bare(), {"initial": np.zeros(6), "release": np.zeros(6)})
    assert not given.initial.flags.writeable


def test_the_request_parser_refuses_what_it_does_not_know():
    """One parser for cycle requests, the service's schema: unknown keys, a single ``fruit``
    in place of ``fruits`` and unknown fruit fields are refused, naming the field."""
    body = json.loads(CYCLE_FILE.read_text())
    for bad, loc in (({**body, "fruitz": []}, ("fruitz",)),
                     ({**body, "fruit": body["fruits"][0]}, ("fruit",)),
                     ({**body, "fruits": [{"position": [0.5, 0, 0.6], "colour": "orange"}]},
                      ("fruits", 0, "colour"))):
        with pytest.raises(ValidationError) as exc:
            CycleRequest.model_validate(bad)
        assert loc in [e["loc"] for e in exc.value.errors()]
    req = CycleRequest.model_validate({**body, "presets": {"release": [0.1] * 6}})
    assert req.presets.release == [0.1] * 6 and req.presets.initial is None


def test_a_requests_planner_options_reach_every_motion(robot):
    """``plan_cycle_request`` applies the request's ``planner`` block (it used to drop it):
    one iteration of the field without the fallback cannot reach the first fruit, which is
    skipped with ``iteration_limit``; the same request without the block picks it."""
    body = json.loads(CYCLE_FILE.read_text())
    body["fruits"] = body["fruits"][:1]
    body["motion"] = {"timing": False}
    plain = convert.plan_cycle_request(robot, CycleRequest.model_validate(body))
    assert plain.picked == (0,)
    body["planner"] = {"max_iterations": 1, "fallback": False, "exact_finish": False}
    res = convert.plan_cycle_request(robot, CycleRequest.model_validate(body))
    assert res.skipped == (0,)
    assert res.fruits[0].reason == "iteration_limit"
    assert res.fruits[0].motions[0].metrics.iterations <= 1


def test_the_time_budget_of_a_request_is_per_motion(robot):
    body = json.loads(CYCLE_FILE.read_text())
    req = CycleRequest.model_validate({**body, "planner": {"time_budget_ms": 250.0}})
    assert convert.planner_settings(req.planner).time_budget_s == pytest.approx(0.25)
    assert convert.planner_settings(req.planner, 0.1).time_budget_s == pytest.approx(0.1)
    assert convert.planner_settings(CycleRequest.model_validate(body).planner).time_budget_s \
        == iapf_defaults().time_budget_s


def test_every_motion_of_the_tree_cycle_keeps_the_joint_limits(robot, cycle):
    """Issue 7's check on the example tree: each timed motion, sampled every millisecond
    (not only at its waypoints), stays within the velocity and acceleration limits (0.1 %)."""
    vmax, amax = robot.velocity_limit * 1.001, robot.acceleration_limit * 1.001
    for f in cycle.fruits:
        timed = [m.trajectory for m in f.motions] + [f.approach.approach, f.approach.retreat]
        for traj in timed:
            t, q, qd, qdd = traj.sample_dense(0.001)
            assert np.all(np.abs(qd) <= vmax), f.index
            assert np.all(np.abs(qdd) <= amax), f.index
            np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)  # at rest at both ends


# -- issue 19: the direct cycle, the release over the box, the waiting pose, the floor --------

OPENING_MIN, OPENING_MAX, RIM = np.array([-0.49, -0.14]), np.array([-0.21, 0.14]), 0.20
"""The storage box's inside, read here from its four walls in robots/ec63m.toml (not from the
cycle's [cycle.release_box])."""


def test_the_release_box_is_the_inside_of_the_storage_box_walls(robot):
    import tomllib

    from app.core.cycle import release_box
    from app.core.defaults import ROBOTS_DIR

    table = tomllib.loads((ROBOTS_DIR / "ec63m.toml").read_text())
    boxes = {e["name"]: (np.asarray(e["center"]), np.asarray(e["half_extents"]))
             for e in table["environment"] if e["name"].startswith("storage_box_")}
    inner_x = (boxes["storage_box_back"][0][0] + boxes["storage_box_back"][1][0],
               boxes["storage_box_front"][0][0] - boxes["storage_box_front"][1][0])
    inner_y = (boxes["storage_box_right"][0][1] + boxes["storage_box_right"][1][1],
               boxes["storage_box_left"][0][1] - boxes["storage_box_left"][1][1])
    box = release_box(robot)
    np.testing.assert_allclose(box.opening_min, [inner_x[0], inner_y[0]], atol=1e-12)
    np.testing.assert_allclose(box.opening_max, [inner_x[1], inner_y[1]], atol=1e-12)
    top = boxes["storage_box_front"][0][2] + boxes["storage_box_front"][1][2]
    assert box.rim_height == pytest.approx(top)
    np.testing.assert_allclose([inner_x[0], inner_y[0]], OPENING_MIN)
    np.testing.assert_allclose([inner_x[1], inner_y[1]], OPENING_MAX)


def test_the_direct_cycle_goes_from_release_to_the_next_fruit_and_returns_once(robot, direct,
                                                                              request_):
    assert direct.mode == "direct" and direct.picked == (0, 1, 2)
    for k, f in enumerate(direct.fruits):
        kinds = [m.kind for m in f.motions]
        tail = [MotionKind.INITIALIZATION] if k == 2 else []
        assert kinds == [MotionKind.PICKING, MotionKind.RELEASING, *tail]
        assert all(m.reached and m.trajectory is not None for m in f.motions)
    previous = request_.start
    for m in direct.motions:  # continuous: each starts where the one before ended
        np.testing.assert_array_equal(m.start, previous)
        previous = m.waypoints[-1]
    np.testing.assert_allclose(direct.end, robot.presets["initial"], atol=1e-12)
    assert direct.waiting.source == "preset"


def test_each_fruit_is_let_go_over_the_box_opening(robot, direct):
    """Pinocchio's forward kinematics puts the held fruit's centre (the tool point) over the
    opening shrunk by the fruit's radius, above the rim, the tool leaning at most 30 degrees
    from down; the release configuration is clear by coal with the fruit held."""
    from app.core.collision.validate import CollisionChecker
    from app.core.collision.world import collision_model

    for f in direct.fruits:
        pose = robot.tool_pose(f.release)
        p, r = pose.translation, f.fruit.radius
        assert np.all(p[:2] >= OPENING_MIN + r - 1e-9) and np.all(p[:2] <= OPENING_MAX - r + 1e-9)
        assert p[2] - r > RIM
        assert -pose.rotation[2, 2] >= np.cos(np.radians(30.0)) - 1e-9
        np.testing.assert_allclose(f.motion(MotionKind.RELEASING).goal, f.release)
        held = CollisionChecker(robot, collision_model(robot, f.scene, None, influence=np.inf,
                                                       held_radius=r))
        assert held.clearance(f.release) > 0.0
        assert np.all(f.release >= robot.lower) and np.all(f.release <= robot.upper)


def test_every_direct_motion_as_executed_is_free_and_keeps_the_limits(robot, direct):
    """What the controller runs, sampled every millisecond, is clear by coal in the motion's
    scene (the fruit held on the releasing motion) and within the joint limits; a motion
    timed along its ends' straight line (``_straight_if_free``) included."""
    from app.core.collision.validate import CollisionChecker
    from app.core.collision.world import collision_model

    vmax, amax = robot.velocity_limit * 1.001, robot.acceleration_limit * 1.001
    straight = 0
    for f in direct.fruits:
        for m in f.motions:
            held = f.fruit.radius if m.kind == MotionKind.RELEASING else None
            coal = CollisionChecker(robot, collision_model(robot, m.scene, None,
                                                           influence=np.inf, held_radius=held))
            t, q, qd, qdd = m.trajectory.sample_dense(0.001)
            assert min(coal.clearance(x) for x in q) > 0.0, (f.index, m.kind)
            assert np.all(np.abs(qd) <= vmax) and np.all(np.abs(qdd) <= amax)
            np.testing.assert_allclose(q[[0, -1]], [m.start, m.end], atol=1e-9)
            straight += len(m.trajectory.waypoints) == 2
    assert straight >= 1


def test_the_direct_cycle_is_quicker_than_the_papers_and_above_its_floor(direct, cycle):
    assert direct.motion_time_s < 0.8 * cycle.motion_time_s
    for res in (direct, cycle):
        assert 0.0 < res.lower_bound_s <= res.motion_time_s
        for f in res.fruits:
            assert 0.0 < f.lower_bound_s <= f.motion_time_s + 1e-9
        assert res.lower_bound_s == pytest.approx(sum(f.lower_bound_s for f in res.fruits))
    assert direct.seconds_per_fruit == pytest.approx(direct.motion_time_s / 3)
    assert direct.fruits_per_hour == pytest.approx(3600 * 3 / direct.motion_time_s)


def test_the_floor_of_each_executed_motion_is_below_its_duration(robot, direct, cycle):
    """The floor is a lower bound: every timed motion (and each approach line) lasts at least
    the slowest joint's bang-bang time between its ends."""
    from app.core.cycle import joint_floor

    v, a = robot.velocity_limit, robot.acceleration_limit
    for res in (direct, cycle):
        for f in res.fruits:
            for m in f.motions:
                assert joint_floor(m.start, m.end, v, a) <= m.duration_s + 1e-9
            ap = f.approach
            assert joint_floor(ap.q_pregrasp, ap.q_grasp, v, a) <= ap.approach.duration + 1e-9


def test_joint_floor_by_hand_and_against_toppra(robot):
    """Golden values (the issue's joint 1 to the box: 2.84 rad at 2.618 rad/s, 5 rad/s^2 is
    1.6095 s), and TOPP-RA's time-optimal timing of the straight line, one joint moving and
    several."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from app.core.cycle import joint_floor, joint_times, line_time

    assert joint_times(2.84, 2.618, 5.0) == pytest.approx(2.84 / 2.618 + 2.618 / 5.0)
    assert joint_times(0.5, 2.618, 5.0) == pytest.approx(2.0 * math.sqrt(0.5 / 5.0))
    v, a = robot.velocity_limit, robot.acceleration_limit
    rng = np.random.default_rng(3)
    for d in (np.r_[2.84, np.zeros(5)], np.r_[0, 0.3, 0, 0, 0, 0], rng.uniform(-2, 2, 6)):
        q0 = rng.uniform(-1, 1, 6)
        q1 = q0 + d
        path = ta.SplineInterpolator([0.0, 1.0], np.vstack([q0, q1]))
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.c_[-v, v]),
                            constraint.JointAccelerationConstraint(np.c_[-a, a])], path,
                           gridpoints=np.linspace(0.0, 1.0, 2001))
        t_toppra = inst.compute_trajectory(0.0, 0.0).duration
        assert line_time(q0, q1, v, a) == pytest.approx(t_toppra, rel=5e-3)
        assert joint_floor(q0, q1, v, a) <= line_time(q0, q1, v, a) + 1e-12
        if np.count_nonzero(d) == 1:
            assert joint_floor(q0, q1, v, a) == pytest.approx(t_toppra, rel=5e-3)


def test_a_preset_in_the_tree_is_replaced_by_the_nearest_clear_pose(robot, request_):
    """Issue 19: a leaf cluster round the initial preset's tool no longer sinks the cycle. The
    waiting pose is a clear configuration near the preset (coal: 20 mm from the tree and the
    fruits), reported, and the cycle ends there."""
    from app.core.collision.validate import CollisionChecker

    tool = robot.tool_pose(robot.presets["initial"]).translation
    crowded = Scene.from_primitives([*request_.scene.spheres().tolist(), [*tool, 0.05]],
                                    request_.scene.segments())
    res = plan_cycle(robot, crowded, robot.presets["release"], request_.fruits[1:2])
    w = res.waiting
    assert w.source == "nearest_clear" and "scene.spheres" in w.contact
    assert 0.0 < w.distance_rad == pytest.approx(np.linalg.norm(w.configuration - w.preset))
    np.testing.assert_array_equal(w.preset, robot.presets["initial"])
    everything = rule_scene(crowded, request_.fruits[1:2], [0])
    kinds = CollisionChecker(robot, everything).clearance_by_kind(w.configuration)
    assert min(kinds["scene"], kinds["environment"]) > 0.02 - 1e-9 and kinds["self"] > 0.0
    assert res.picked == (0,)
    np.testing.assert_allclose(res.end, w.configuration, atol=1e-12)
    paper = plan_cycle(robot, crowded, robot.presets["release"], request_.fruits[1:2],
                       mode="paper")
    np.testing.assert_allclose(paper.fruits[0].motion("initialization").goal, w.configuration)


def test_the_order_by_cost_is_the_best_permutation():
    from app.core.cycle.order import cost_order, order_cost

    rng = np.random.default_rng(7)
    for n in (2, 4, 6):
        first, last = rng.uniform(0, 3, n), rng.uniform(0, 3, n)
        step = rng.uniform(0, 3, (n, n))
        best = min(itertools.permutations(range(n)), key=lambda p: order_cost(p, first, step, last))
        got = cost_order(first, step, last)
        assert sorted(got) == list(range(n))
        assert order_cost(got, first, step, last) == pytest.approx(order_cost(best, first, step, last))
    n = 14  # beyond the exact size: a permutation no worse than nearest neighbour's
    first, last, step = rng.uniform(0, 3, n), rng.uniform(0, 3, n), rng.uniform(0, 3, (n, n))
    assert sorted(cost_order(first, step, last)) == list(range(n))


def test_the_fastest_order_plans_the_order_its_costs_choose(robot, request_):
    res = plan_cycle(robot, request_.scene, request_.start, request_.fruits, order="fastest")
    assert res.order_mode == "fastest" and sorted(res.order) == [0, 1, 2]
    assert res.picked == res.order


def test_the_paper_cycles_floor_adds_its_motions_floors(robot, cycle):
    """Paper mode, computed again from the configurations: from where the fruit's cycle began
    to its pre-grasp pose, the approach and the retreat, to the release preset and back to the
    initial preset, each the slowest joint's bang-bang time (formula written out here)."""
    v, a = robot.velocity_limit, robot.acceleration_limit

    def floor(q0, q1):
        d = np.abs(np.asarray(q1) - np.asarray(q0))
        return max(2 * math.sqrt(x / aa) if x <= vv * vv / aa else x / vv + vv / aa
                   for x, vv, aa in zip(d, v, a))

    rel, init = robot.presets["release"], robot.presets["initial"]
    for f in cycle.fruits:
        ap = f.approach
        expected = (floor(f.start, ap.q_pregrasp) + 2 * floor(ap.q_pregrasp, ap.q_grasp)
                    + floor(ap.q_pregrasp, rel) + floor(rel, init))
        assert f.lower_bound_s == pytest.approx(expected, rel=1e-12)


def test_ranked_releases_are_cheapest_first_and_beat_the_preset(robot, direct):
    """Over the box's candidates, ranked by the straight-line time from a fruit's pre-grasp
    pose to the box and on to the next fruit's: ascending, each cost recomputed from its two
    legs, joints kept within their limits, and the cheapest no dearer than the release
    preset's way (the preset being one pose over the opening)."""
    from app.core.cycle import line_time, release_box, release_candidates
    from app.core.cycle.release import best_release, ranked_releases

    v, a = robot.velocity_limit, robot.acceleration_limit
    cands = release_candidates(robot, release_box(robot), 0.04)
    assert len(cands) > 100
    pre = [f.approach.q_pregrasp for f in direct.fruits]
    for p, q in zip(pre, pre[1:]):
        configs, costs = ranked_releases(cands, p, q, v, a, robot.lower, robot.upper)
        assert np.all(np.diff(costs) >= 0.0)
        for r, c in zip(configs[:5], costs[:5]):
            assert c == pytest.approx(line_time(p, r, v, a) + line_time(r, q, v, a))
        assert np.all(configs >= robot.lower - 1e-12) and np.all(configs <= robot.upper + 1e-12)
        best, cost = best_release(cands, p, q, v, a, robot.lower, robot.upper)
        np.testing.assert_array_equal(best, configs[0])
        preset = robot.presets["release"]
        assert cost <= line_time(p, preset, v, a) + line_time(preset, q, v, a)


def test_a_budget_spent_while_a_motion_is_timed_skips_its_fruit_as_time_budget(
        robot, request_, monkeypatch):
    """The request's clock ran out during the timing (``TimeBudgetSpent``, issue 15): the fruit
    is skipped with the planner's own reason, ``time_budget``, not as a failed validation, and
    no motion is executed."""
    from app.core.cycle import run
    from app.core.motion.timing import TimeBudgetSpent

    def spent(*args, **kwargs):
        raise TimeBudgetSpent("the time budget was spent during timing", field="time_budget")

    monkeypatch.setattr(run, "time_path", spent)
    res = plan_cycle(robot, request_.scene, request_.start, request_.fruits[:1], mode="paper")
    assert res.picked == ()
    assert res.fruits[0].reason == "time_budget"
    assert res.motions == ()
