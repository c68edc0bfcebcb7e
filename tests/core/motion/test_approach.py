"""The straight approach and retreat: the line, its end pose, its clearances, its timing.

The 2 mm is re-measured by dense forward kinematics (every 0.2 mm of tool motion along the
joint segments, every millisecond along the timed motions); the collisions with coal through
the validator's checker on the scene without the fruit and its stem, and with the planning
kernel's per-capsule distances for the fruit and stem against every link but the gripper.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from app.core.motion.approach import (
    DEFAULT_APPROACH_DISTANCE,
    approach_pose,
    cartesian_line,
    path_line_deviation,
    plan_approach,
    trajectory_line_deviation,
)
from app.core.errors import (
    FruitUnreachableError,
    GoalInCollisionError,
    InvalidGeometryError,
    SettingsError,
)
from app.core.collision.geometry import clearances
from app.core.model.ik import fruit_target, solve_pose
from app.core.scenarios import random_canopy
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker

LINE_TOL = 0.002  # m: the 2 mm
POSE_TOL = 1e-6


def segment_distance(points, p0, p1):
    d = p1 - p0
    t = np.clip((points - p0) @ d / float(d @ d), 0.0, 1.0)
    return np.linalg.norm(points - p0 - t[:, None] * d, axis=1)


def tool_points(robot, qs):
    data = robot.model.createData()
    out = []
    for q in qs:
        pin.framesForwardKinematics(robot.model, data, q)
        out.append(data.oMf[robot.tool_frame_id].translation.copy())
    return np.array(out)


def dense_joint_segments(path, per=60):
    return np.concatenate([a + np.linspace(0.0, 1.0, per)[:, None] * (b - a)
                           for a, b in zip(path[:-1], path[1:])])


def pose_error(robot, q, target):
    M = robot.tool_pose(q)
    return (float(np.linalg.norm(M.translation - target.translation)),
            float(np.linalg.norm(pin.log3(M.rotation.T @ target.rotation))))


def fruit_case(seed):
    """A canopy whose goal puts the tool at a fruit: the fruit (a sphere) and its stem (a thin
    segment up from the fruit's top) are added to the scene; returns (scene, fruit, approach,
    start, [fruit index, stem index])."""
    sc = random_canopy(seed)
    from app.core.model.robot import load_robot

    M = load_robot().tool_pose(sc.goal)
    fruit = np.array(M.translation)
    approach = np.array(M.rotation[:, 2])
    spheres = np.vstack([sc.scene.spheres(), [[*fruit, 0.04]]])
    top = fruit + [0.0, 0.0, 0.04]
    segments = np.vstack([sc.scene.segments(), [[*top, *(top + [0.01, 0.0, 0.08]), 0.004]]])
    scene = Scene.from_primitives(spheres, segments)
    return scene, fruit, approach, sc.start, [len(spheres) - 1, len(scene) - 1]


@pytest.fixture(scope="module")
def cases():
    return {seed: fruit_case(seed) for seed in (0, 1, 3, 5, 6)}


@pytest.fixture(scope="module")
def plans(robot, cases):
    return {seed: plan_approach(robot, c[0], c[1], c[2], c[3], allowed=c[4])
            for seed, c in cases.items()}


# -- the pose and the line in free space ----------------------------------------------------------


def test_approach_pose_is_back_along_the_approach(robot):
    fruit = np.array([0.5, 0.1, 0.5])
    a = np.array([1.0, 0.2, -0.3])
    grasp = fruit_target(fruit, a)
    pre = approach_pose(fruit, a)
    np.testing.assert_allclose(pre.rotation, grasp.rotation)
    np.testing.assert_allclose(fruit - pre.translation,
                               DEFAULT_APPROACH_DISTANCE * a / np.linalg.norm(a), atol=1e-15)
    near = approach_pose(fruit, a, distance=0.03)
    assert np.linalg.norm(near.translation - fruit) == pytest.approx(0.03)
    with pytest.raises(SettingsError) as err:
        approach_pose(fruit, a, distance=-0.1)
    assert err.value.field == "approach_distance"


@pytest.mark.parametrize("q_fruit", [
    (-0.513, -1.684, 1.107, 0.577, -2.083, -1.571),  # the initial preset's pose
    (0.4, -1.2, 1.4, -1.0, -1.2, 0.3),
    (-0.8, -2.0, 0.6, 0.9, 1.1, -0.5),
    (0.2, -0.9, 1.8, -2.4, -1.57, 0.0),  # approach nearly straight down
])
def test_cartesian_line_is_straight_and_ends_on_the_fruit(robot, q_fruit):
    M = robot.tool_pose(np.array(q_fruit))
    position, approach = M.translation, M.rotation[:, 2]
    target = fruit_target(position, approach)
    pre = approach_pose(position, approach)
    for q_pre in solve_pose(robot, pre)[:3]:
        path = cartesian_line(robot, q_pre, target)
        np.testing.assert_array_equal(path[0], q_pre)
        pos, rot = pose_error(robot, path[-1], target)
        assert pos < POSE_TOL and rot < POSE_TOL
        dense = dense_joint_segments(path)
        dist = segment_distance(tool_points(robot, dense), pre.translation, target.translation)
        assert dist.max() <= LINE_TOL / 2
        assert path_line_deviation(robot, path, pre.translation, target.translation) >= dist.max()
        # the orientation is the grasp's all along (an approach is a pure translation)
        for q in path:
            R = robot.tool_pose(q).rotation
            assert np.linalg.norm(pin.log3(R.T @ target.rotation)) < 1e-6
        # one branch: no joint jumps between waypoints
        assert np.abs(np.diff(path, axis=0)).max() < 0.2


def test_a_line_through_the_reach_boundary_cannot_be_followed(robot):
    """From a pose near full stretch, a target beyond reach along the line fails, it is not
    approximated."""
    q = np.array([0.0, -0.3, 0.05, 0.0, 1.5, 0.0])
    M = robot.tool_pose(q)
    outward = M.translation / np.linalg.norm(M.translation)
    far = pin.SE3(M.rotation, M.translation + 0.5 * outward)
    with pytest.raises(FruitUnreachableError) as err:
        cartesian_line(robot, q, far)
    assert err.value.field == "fruit.approach"


# -- plans in canopies ----------------------------------------------------------------------------


def test_plans_end_on_the_fruit_and_start_at_the_pregrasp(robot, plans):
    for seed, p in plans.items():
        pos, rot = pose_error(robot, p.approach_path[-1], p.grasp_pose)
        assert pos < POSE_TOL and rot < POSE_TOL, seed
        pos, rot = pose_error(robot, p.approach_path[0], p.pregrasp_pose)
        assert pos < POSE_TOL and rot < POSE_TOL, seed
        assert np.linalg.norm(p.pregrasp_pose.translation - p.grasp_pose.translation) == (
            pytest.approx(DEFAULT_APPROACH_DISTANCE))
        np.testing.assert_allclose(p.grasp_pose.rotation[:, 2], p.direction, atol=1e-12)
        np.testing.assert_array_equal(p.retreat_path, p.approach_path[::-1])
        np.testing.assert_array_equal(p.q_grasp, p.approach_path[-1])


def test_timed_approach_and_retreat_stay_on_the_line(robot, plans):
    for seed, p in plans.items():
        p0, p1 = p.pregrasp_pose.translation, p.grasp_pose.translation
        for traj, ends in ((p.approach, (p0, p1)), (p.retreat, (p1, p0))):
            t, q, qd, qdd = traj.sample_dense(1e-3)
            tool = tool_points(robot, q)
            assert segment_distance(tool, p0, p1).max() <= LINE_TOL, seed
            np.testing.assert_allclose(tool[0], ends[0], atol=POSE_TOL)
            np.testing.assert_allclose(tool[-1], ends[1], atol=POSE_TOL)
            assert np.max(np.abs(qd) / robot.velocity_limit) <= 1.001
            assert np.max(np.abs(qdd) / robot.acceleration_limit) <= 1.001
            assert np.abs(traj.sample(0.0)[1]).max() == 0.0
            assert np.abs(traj.sample(traj.duration)[1]).max() < 1e-9
            assert traj.times.shape == (len(traj.waypoints),)
            assert np.all(np.diff(traj.times) >= 0.0)
        assert trajectory_line_deviation(robot, p.approach, p0, p1) <= p.line_deviation + 1e-12
        assert p.line_deviation <= LINE_TOL


def test_only_the_fruit_and_its_stem_touch_and_only_the_gripper(robot, cases, plans):
    gripper = len(robot.chain.cap_radius) - 1  # the capsule on the tool's link (link 6)
    assert robot.chain.cap_joint[gripper] == robot.nq - 1
    for seed, p in plans.items():
        scene, fruit, _, _, allowed = cases[seed]
        keep = np.ones(len(scene), dtype=bool)
        keep[allowed] = False
        rest = Scene(np.ascontiguousarray(scene.capsules[keep]),
                     int(keep[: scene.n_spheres].sum()))
        own = Scene(np.ascontiguousarray(scene.capsules[allowed]), 1)
        coal = CollisionChecker(robot, rest)
        for traj in (p.approach, p.retreat):
            _, q, _, _ = traj.sample_dense(2e-3)
            for qi in q:
                assert coal.clearance(qi) > 0.0, seed
                per_link = clearances(robot.chain, own, qi)[0]
                assert np.delete(per_link, gripper, axis=0).min() > 0.0, seed
        # where the transfer motion ends, nothing touches (the fruit and stem included)
        assert CollisionChecker(robot, scene).clearance(p.q_pregrasp) > 0.0


def test_the_fruit_does_touch_the_gripper_at_the_grasp(robot, cases, plans):
    """The allowance is used: the contact the checker forgives is real (so the test above is
    not passing because the fruit is far)."""
    seed = next(iter(plans))
    scene, _, _, _, allowed = cases[seed]
    own = Scene(np.ascontiguousarray(scene.capsules[allowed[:1]]), 1)
    assert CollisionChecker(robot, own).clearance(plans[seed].q_grasp) < 0.0


# -- alternatives and failures --------------------------------------------------------------------


def test_a_blocked_approach_takes_another_branch_or_direction(robot, cases, plans):
    seed = next(iter(plans))
    scene, fruit, approach, start, allowed = cases[seed]
    first = plans[seed]
    # a leaf on the requested axis, 0.26 m back from the fruit: where the wrist is at the
    # pre-grasp
    leaf = np.array([[*(fruit - 0.26 * first.direction), 0.02]])
    blocked = Scene.from_primitives(np.vstack([scene.spheres(), leaf]), scene.segments())
    allowed = [i if i < scene.n_spheres else i + 1 for i in allowed]
    p = plan_approach(robot, blocked, fruit, approach, start, allowed=allowed)
    assert p.rejected, "the requested candidate must have been rejected"
    assert p.candidates_tried > 1
    assert not (p.branch == first.branch and np.allclose(p.direction, first.direction))
    coal = CollisionChecker(robot, Scene(blocked.capsules[scene.n_spheres:scene.n_spheres + 1], 1))
    _, q, _, _ = p.approach.sample_dense(2e-3)
    assert min(coal.clearance(qi) for qi in q) > 0.0
    with pytest.raises(GoalInCollisionError) as err:
        plan_approach(robot, blocked, fruit, approach, start, allowed=allowed,
                      alternative_tilts_deg=(), distance=0.08)
    assert err.value.field == "fruit.position"


def _pebble_on_the_way(robot, path):
    """A 2 mm sphere on a link's surface at the middle of the line, clear of the arm at both
    ends: only a check of the motion between the ends can find it."""
    from app.core.collision.geometry import link_segments

    mid = path[len(path) // 2]
    ca, cb = link_segments(robot.chain, mid)
    rng = np.random.default_rng(0)
    for k in range(len(ca) - 1):
        axis = cb[k] - ca[k]
        for _ in range(200):
            n = rng.standard_normal(3)
            n -= (n @ axis) / (axis @ axis + 1e-12) * axis
            n /= np.linalg.norm(n)
            p = ca[k] + rng.random() * axis + (robot.chain.cap_radius[k] - 0.001) * n
            coal = CollisionChecker(robot, Scene.from_primitives([[*p, 0.002]]))
            if coal.clearance(path[0]) > 0.001 and coal.clearance(path[-1]) > 0.001:
                return p
    raise AssertionError("no point swept only in the middle of the line")


def test_a_line_blocked_between_free_ends_takes_the_next_candidate(robot, cases, plans):
    seed = next(iter(plans))
    scene, fruit, approach, start, allowed = cases[seed]
    first = plans[seed]
    pebble = _pebble_on_the_way(robot, first.approach_path)
    blocked = Scene.from_primitives(np.vstack([scene.spheres(), [[*pebble, 0.002]]]),
                                    scene.segments())
    allowed = [i if i < scene.n_spheres else i + 1 for i in allowed]
    p = plan_approach(robot, blocked, fruit, approach, start, allowed=allowed)
    assert any("straight line is blocked" in r for r in p.rejected), p.rejected
    assert not (p.branch == first.branch and np.allclose(p.direction, first.direction))
    coal = CollisionChecker(robot, Scene.from_primitives([[*pebble, 0.002]]))
    for traj in (p.approach, p.retreat):
        _, q, _, _ = traj.sample_dense(1e-3)
        assert min(coal.clearance(qi) for qi in q) > 0.0


def test_a_fruit_out_of_reach_is_unreachable(robot):
    with pytest.raises(FruitUnreachableError) as err:
        plan_approach(robot, Scene.empty(), [1.5, 0.0, 0.5], None)
    assert err.value.field == "fruit.position"


def test_bad_allowed_indices_and_settings_are_rejected(robot, cases):
    scene, fruit, approach, start, _ = cases[0]
    with pytest.raises(InvalidGeometryError) as err:
        plan_approach(robot, scene, fruit, approach, start, allowed=[len(scene)])
    assert err.value.field == "allowed_contacts"
    with pytest.raises(SettingsError) as err:
        plan_approach(robot, scene, fruit, approach, start, max_deviation=0.0)
    assert err.value.field == "max_deviation"
    with pytest.raises(SettingsError) as err:
        plan_approach(robot, scene, fruit, approach, start, velocity_scale=2.0)
    assert err.value.field == "velocity_scale"


def test_slower_approach_with_scales(robot, cases, plans):
    scene, fruit, approach, start, allowed = cases[0]
    slow = plan_approach(robot, scene, fruit, approach, start, allowed=allowed,
                         velocity_scale=0.25, acceleration_scale=0.25)
    assert slow.approach.duration > plans[0].approach.duration * 1.5
    _, _, qd, qdd = slow.approach.sample_dense(1e-3)
    assert np.max(np.abs(qd) / (0.25 * robot.velocity_limit)) <= 1.001
    assert np.max(np.abs(qdd) / (0.25 * robot.acceleration_limit)) <= 1.001
    assert slow.line_deviation <= LINE_TOL


# -- the second-order line-deviation bound -------------------------------------------------------


def test_the_tool_curvature_bound_holds(robot):
    """|d2p/dlam2| <= |dq|^T W |dq| along straight joint moves (W: reach of the later joint),
    against central finite differences of Pinocchio's tool position."""
    from app.core.motion.approach import _curvature

    W = _curvature(robot)
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(robot.lower, robot.upper)
        dq = rng.normal(size=robot.nq) * rng.uniform(0.01, 1.0)
        h = 1e-3
        p = tool_points(robot, [q - h * dq, q, q + h * dq])
        second = np.linalg.norm(p[0] - 2 * p[1] + p[2]) / h ** 2
        bound = float(np.abs(dq) @ W @ np.abs(dq))
        worst = max(worst, second / bound)
    assert worst <= 1.0 + 1e-4, worst


def test_the_deviation_bounds_hold_and_are_tight(robot, plans):
    """The bounds are never below the densely sampled distance (every 0.05 ms of the executed
    motion, 2000 points per joint segment), and at most their tolerance above it; they take
    far fewer FK samples than the first-order bound (one per 0.2 mm of motion) did."""
    tol = 5e-5
    for seed, p in plans.items():
        p0, p1 = p.pregrasp_pose.translation, p.grasp_pose.translation
        counts = {}
        bound = trajectory_line_deviation(robot, p.approach, p0, p1, tolerance=tol,
                                          counts=counts)
        _, q, _, _ = p.approach.sample_dense(5e-5)
        dense = segment_distance(tool_points(robot, q), p0, p1).max()
        assert dense <= bound <= dense + tol + 1e-9, seed
        # the first-order bound needed a sample per 0.2 mm of sum_j reach_j |dq_j| of motion
        travel = np.abs(np.diff(q, axis=0)) @ robot.chain.reach
        assert counts["samples"] < 0.25 * travel.sum() / 2e-4, seed
        path = p.approach_path
        seg = path_line_deviation(robot, path, p0, p1, tolerance=tol)
        dense_path = segment_distance(tool_points(robot, dense_joint_segments(path, 2000)),
                                      p0, p1).max()
        assert dense_path <= seg <= dense_path + tol + 1e-9, seed


# -- the compiled trace against the Python loop it replaced ---------------------------------------


def _chord_deviation_python(robot, p0, p1, qa, qb, tolerance):
    """``approach._chord_deviation`` as it was in Python (numpy, ``tool_positions``)."""
    from app.core.model.kinematics import tool_positions
    from app.core.motion.approach import _curvature

    dq = np.abs(qb - qa)
    Q = float(dq @ _curvature(robot) @ dq)
    m = max(1, int(np.ceil(np.sqrt(Q / (8.0 * tolerance)))))
    qs = qa + np.linspace(0.0, 1.0, m + 1)[:, None] * (qb - qa)
    dist = segment_distance(tool_positions(robot.chain, qs), p0, p1)
    return float(np.maximum(dist[:-1], dist[1:]).max()) + Q / (8.0 * m * m)


def _trace_python(robot, q_start, target, max_deviation, step, max_joint_step, tolerance):
    """``approach._trace`` as it was: the loop in Python, a solve per waypoint."""
    from app.core.model.ik import levenberg_marquardt

    M0 = robot.tool_pose(q_start)
    p0, p1, R0 = M0.translation.copy(), target.translation.copy(), M0.rotation.copy()
    omega = pin.log3(R0.T @ target.rotation)
    length, angle = float(np.linalg.norm(p1 - p0)), float(np.linalg.norm(omega))
    d_lam = min(1.0, step / length if length > 0 else 1.0, 0.05 / angle if angle > 0 else 1.0)
    lam, q, out = 0.0, q_start.copy(), [q_start.copy()]
    while lam < 1.0:
        nxt = min(1.0, lam + d_lam)
        pose = pin.SE3(R0 @ pin.exp3(nxt * omega), p0 + nxt * (p1 - p0))
        q_new, err = levenberg_marquardt(robot, None, pose, q, 30, damping=1e-6,
                                         tolerance=1e-13)
        reason = None
        if err > 1e-10:
            reason = "solve"
        elif np.any(q_new < robot.lower) or np.any(q_new > robot.upper):
            reason = "limits"
        elif np.max(np.abs(q_new - q)) > max_joint_step:
            reason = "jump"
        elif _chord_deviation_python(robot, p0, p1, q, q_new, tolerance) > 0.5 * max_deviation:
            reason = "deviation"
        if reason is not None:
            d_lam *= 0.5
            if d_lam * max(length, angle, 1e-9) < 1e-5:
                return None, reason
            continue
        lam, q = nxt, q_new
        out.append(q.copy())
        d_lam = min(1.5 * d_lam, step / length if length > 0 else 1.0, 1.0)
    return np.array(out), None


def test_compiled_trace_matches_the_python_loop(robot):
    """Lines into fruits and back out, turning lines and lines through the reach boundary:
    the same waypoints (1e-9 rad) or the same reason, and the compiled chord bound equals
    the numpy one."""
    from app.core.motion.approach import _Line, _chord_deviation, _trace

    short = {"solve": "does not solve", "limits": "joint limits", "jump": "jumps",
             "deviation": "cannot follow"}
    rng = np.random.default_rng(31)
    followed = failed = 0
    for k in range(40):
        q0 = rng.uniform(np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0))
        M = robot.tool_pose(q0)
        turn = pin.exp3(rng.normal(scale=0.3, size=3)) if k % 4 == 3 else np.eye(3)
        shift = rng.normal(size=3)
        shift *= rng.uniform(0.02, 0.4 if k % 5 else 1.0) / np.linalg.norm(shift)
        target = pin.SE3(M.rotation @ turn, M.translation + shift)
        got, why = _trace(robot, q0, target, 0.002, 0.01, 0.2, 5e-5)
        ref, ref_why = _trace_python(robot, q0, target, 0.002, 0.01, 0.2, 5e-5)
        if ref is None:
            failed += 1
            assert got is None and short[ref_why] in why, (k, why, ref_why)
            continue
        followed += 1
        assert got is not None, (k, why)
        assert got.shape == ref.shape, k
        np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)
        line = _Line(M.translation.copy(), target.translation.copy(), np.eye(3), np.zeros(3))
        for a, b in zip(ref[:-1], ref[1:]):
            assert abs(_chord_deviation(robot, line, a, b, 5e-5) - _chord_deviation_python(
                robot, line.p0, line.p1, a, b, 5e-5)) < 1e-12
    assert followed >= 10 and failed >= 3, (followed, failed)


def test_the_line_check_is_the_per_segment_certification(robot, cases):
    """``_line_is_free`` (one compiled call) against the per-waypoint slacks and per-segment
    certifications it replaced, on lines through canopies, free and blocked."""
    from app.core.motion.approach import _line_is_free
    from app.core.motion.timing import MotionChecker

    rng = np.random.default_rng(41)
    outcomes = set()
    for seed, (scene, fruit, approach, start, allowed) in cases.items():
        checker = MotionChecker(robot, scene, allowed=allowed, influence=0.05)
        q_goal = solve_pose(robot, fruit_target(fruit, approach), start=start)[0]
        for _ in range(12):
            ends = [q_goal, q_goal + rng.normal(scale=0.4, size=robot.nq)]
            path = np.array(ends[0] + np.linspace(0.0, 1.0, 6)[:, None] * (ends[1] - ends[0]))
            for margin in (0.0, 0.01):
                slack = [checker.slacks(q, margin) for q in path]
                expected = all(checker.certify(a, b, margin, ca=ca, cb=cb) is not None
                               for a, b, ca, cb in zip(path[:-1], path[1:], slack[:-1],
                                                       slack[1:]))
                assert _line_is_free(checker, path, margin) == expected, seed
                outcomes.add(expected)
    assert outcomes == {True, False}


def test_a_grasp_where_the_held_fruit_touches_is_refused_before_its_line(robot):
    """Canopy 19's fruit cannot be held at any grasp (the held fruit touches a branch): every
    candidate is refused by one evaluation at the grasp, where the timed line's retreat check
    with the fruit held (which fails at its first point) used to refuse it after its trace
    and timing."""
    from app.core.motion.timing import MotionChecker, motion_is_free, time_parameterize

    scene, fruit, approach, start, allowed = fruit_case(19)
    with pytest.raises(GoalInCollisionError) as err:
        plan_approach(robot, scene, fruit, approach, start, allowed=allowed)
    assert "fruit held at the grasp configuration touches" in str(err.value)
    calyx = np.flatnonzero(scene.inside_sphere(fruit, 0.04)).tolist()
    touching = MotionChecker(robot, scene, allowed=allowed, ignored=calyx, influence=0.05)
    holding = MotionChecker(robot, scene, allowed=allowed, ignored=calyx, influence=0.05,
                            held_radius=0.04)
    pre = approach_pose(fruit, approach)
    timed = 0
    for q in solve_pose(robot, fruit_target(fruit, approach), start=start):
        if touching.clearance(q) <= 0.0:
            continue
        assert holding.slack(q) <= 0.0
        try:
            path = cartesian_line(robot, q, pre)[::-1].copy()
            motion = time_parameterize(robot, path, checker=touching, max_deviation=1e-3)
        except Exception:  # noqa: BLE001  (a line that cannot be followed or timed)
            continue
        timed += 1
        assert not motion_is_free(motion, holding)  # the old order's verdict, the same
        if timed == 6:
            break  # six candidates' lines make the point; all 102 took 20 s of the suite
    assert timed > 0
