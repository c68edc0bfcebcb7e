"""Inverse kinematics of the picking configuration, checked against second computations.

Every solution is checked with Pinocchio's forward kinematics and with an independent
modified-DH chain written from docs/equations.md (numpy only); the closed form is checked against
the multi-start Levenberg-Marquardt solver (it must find nothing the closed form misses) and
against the configuration a pose was made from.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from app.core.errors import (
    FruitUnreachableError,
    GoalInCollisionError,
    InvalidGeometryError,
    NonFiniteError,
    ShapeError,
)
from app.core.model.ik import (
    DEFAULT_FRUIT_RADIUS,
    PickingSolution,
    fruit_target,
    picking_configuration,
    solve_pose,
)
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker

TWO_PI = 2.0 * math.pi
# alpha_{i-1} (rad), a_{i-1} (m), d_i (m), theta offset (rad): docs/equations.md, "The EC63 arm's kinematics"
DH = [
    (0.0, 0.0, 0.140, math.pi),
    (math.pi / 2, 0.0, 0.0, math.pi),
    (0.0, 0.270, 0.0, 0.0),
    (0.0, 0.256, 0.1035, 0.0),
    (-math.pi / 2, 0.0, 0.098, math.pi),
    (math.pi / 2, 0.0, 0.089, math.pi),
]
TOOL_Z = 0.150  # m along the flange's z axis (the URDF's gripper centre point)


def dh_tool(q: np.ndarray) -> np.ndarray:
    """4x4 tool pose from the DH table alone: RotX(alpha) TransX(a) RotZ(theta+off) TransZ(d)."""
    t = np.eye(4)
    for (alpha, a, d, off), qi in zip(DH, q):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(qi + off), math.sin(qi + off)
        t = t @ np.array([
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    tool = np.eye(4)
    tool[2, 3] = TOOL_Z
    return t @ tool


def pose_errors(robot, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    """(m, rad) of the tool at q from target, with Pinocchio."""
    M = robot.tool_pose(q)
    return (float(np.linalg.norm(M.translation - target.translation)),
            float(np.linalg.norm(pin.log3(target.rotation.T @ M.rotation))))


def turn_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest per-joint difference modulo 2 pi, for each row of a against b."""
    d = np.remainder(np.atleast_2d(a) - b + math.pi, TWO_PI) - math.pi
    return np.abs(d).max(axis=1)


def contains(configs: np.ndarray, q: np.ndarray, tol: float = 1e-6) -> bool:
    return bool(turn_distance(configs, q).min() < tol)


def check_solutions(robot, configs: np.ndarray, target: pin.SE3, start: np.ndarray) -> None:
    """The invariants every returned set satisfies (see ``solve_pose``)."""
    assert configs.ndim == 2 and configs.shape[1] == 6
    assert 1 <= len(configs) <= 8
    for q in configs:
        pos, rot = pose_errors(robot, q, target)
        assert pos < 1e-6 and rot < 1e-6
        dh = dh_tool(q)  # the independent chain agrees
        assert np.abs(dh[:3, 3] - target.translation).max() < 1e-6
        assert np.abs(dh[:3, :3] - target.rotation).max() < 1e-6
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        # each joint is the equivalent (whole turns) within the limits nearest to start
        for j in range(6):
            for k in (-2, -1, 1, 2):
                alt = q[j] + k * TWO_PI
                if robot.lower[j] <= alt <= robot.upper[j]:
                    assert abs(q[j] - start[j]) <= abs(alt - start[j]) + 1e-12
    dist = np.linalg.norm(configs - start, axis=1)
    assert np.all(np.diff(dist) >= 0.0)
    for i in range(len(configs)):  # distinct, also modulo whole turns
        others = np.delete(configs, i, axis=0)
        assert len(others) == 0 or turn_distance(others, configs[i]).min() > 1e-6


@pytest.fixture(scope="module")
def random_cases(robot):
    """(q*, start) pairs: random configurations within the limits, generic with probability 1."""
    rng = np.random.default_rng(20210)
    return [(rng.uniform(robot.lower, robot.upper), rng.uniform(robot.lower, robot.upper))
            for _ in range(60)]


# -- the target ---------------------------------------------------------------------------------


def test_default_approach_is_horizontal_from_the_base_to_the_fruit():
    T = fruit_target([0.4, 0.3, 0.5])
    np.testing.assert_allclose(T.translation, [0.4, 0.3, 0.5])
    np.testing.assert_allclose(T.rotation[:, 2], [0.8, 0.6, 0.0], atol=1e-15)
    np.testing.assert_allclose(T.rotation[:, 0], [0.0, 0.0, -1.0], atol=1e-15)  # x points down
    np.testing.assert_allclose(T.rotation[:, 1], np.cross([0.8, 0.6, 0.0], [0.0, 0.0, -1.0]),
                               atol=1e-15)
    # a fruit behind the base: the approach still points from the base to the fruit
    behind = fruit_target([-0.3, 0.0, 0.2]).rotation[:, 2]
    np.testing.assert_allclose(behind, [-1.0, 0.0, 0.0], atol=1e-15)


def test_roll_convention_puts_x_as_close_to_down_as_possible():
    rng = np.random.default_rng(3)
    for _ in range(50):
        approach = rng.normal(size=3)
        R = fruit_target([0.3, 0.1, 0.2], approach).rotation
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], approach / np.linalg.norm(approach), atol=1e-12)
        # brute force over every tool x perpendicular to z: none points further down
        z = R[:, 2]
        u = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(z, u)
        theta = np.linspace(0.0, TWO_PI, 3601)
        best_down = (-(np.outer(np.cos(theta), u) + np.outer(np.sin(theta), v))[:, 2]).max()
        assert -R[2, 0] >= best_down - 1e-6


def test_vertical_approach_takes_world_x_as_tool_x():
    R = fruit_target([0.3, 0.1, 0.2], [0.0, 0.0, -2.0]).rotation
    np.testing.assert_allclose(R, [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-15)


@pytest.mark.parametrize(
    ("position", "approach", "error", "field"),
    [
        ([0.3, float("nan"), 0.2], None, NonFiniteError, "fruit.position"),
        ([0.3, 0.2], None, ShapeError, "fruit.position"),
        ("abc", None, ShapeError, "fruit.position"),
        ([0.3, 0.1, 0.2], [1.0, float("inf"), 0.0], NonFiniteError, "fruit.approach"),
        ([0.3, 0.1, 0.2], [[1.0, 0.0, 0.0]], ShapeError, "fruit.approach"),
        ([0.3, 0.1, 0.2], [0.0, 0.0, 0.0], InvalidGeometryError, "fruit.approach"),
        ([0.3, 0.1, 500.0], None, InvalidGeometryError, "fruit.position"),
    ],
)
def test_bad_fruit_vectors_are_rejected(robot, position, approach, error, field):
    with pytest.raises(error) as exc:
        fruit_target(position, approach)
    assert exc.value.field == field
    with pytest.raises(error):
        picking_configuration(robot, Scene.empty(), position, approach)


@pytest.mark.parametrize("radius", [0.0, -0.01, float("nan")])
def test_bad_fruit_radius_is_rejected(robot, radius):
    with pytest.raises(InvalidGeometryError) as exc:
        picking_configuration(robot, Scene.empty(), [0.4, 0.1, 0.3], fruit_radius=radius)
    assert exc.value.field == "fruit.radius"


# -- the closed form ----------------------------------------------------------------------------


def test_closed_form_recovers_the_configuration_a_pose_came_from(robot, random_cases):
    counts = []
    for q_star, start in random_cases:
        target = robot.tool_pose(q_star)
        configs = solve_pose(robot, target, start=start)
        check_solutions(robot, configs, target, start)
        assert contains(configs, q_star)
        counts.append(len(configs))
    assert min(counts) > 1  # a generic pose has several solutions
    assert max(counts) == 8  # and most have all eight (the elbow's limits drop some)


def test_numeric_solver_finds_nothing_the_closed_form_misses(robot, random_cases):
    found = total = 0
    for i, (q_star, start) in enumerate(random_cases[:8]):
        target = robot.tool_pose(q_star)
        closed = solve_pose(robot, target, start=start, method="closed_form")
        numeric = solve_pose(robot, target, start=start, method="numeric", seed=i)
        check_solutions(robot, numeric, target, start)
        for q in numeric:
            assert contains(closed, q)
        found += sum(contains(numeric, q) for q in closed)
        total += len(closed)
    assert found >= 0.9 * total  # and, from 49 seeds, it finds (nearly) all of them


@pytest.mark.parametrize("q5", [0.0, math.pi, 1e-7])
def test_wrist_singularity(robot, q5):
    q_star = np.array([0.3, -1.0, 1.2, 0.4, q5, 0.7])
    target = robot.tool_pose(q_star)
    configs = solve_pose(robot, target, start=q_star)  # q6 is free: start's is taken
    check_solutions(robot, configs, target, q_star)
    assert contains(configs, q_star)


def test_solutions_beyond_the_elbow_limits_are_dropped(robot):
    # q3 = 3.05 rad folds the elbow past its +-162 deg: that branch has no equivalent in limits
    q_star = np.array([0.0, -0.3, 3.05, 0.2, 1.0, 0.0])
    target = robot.tool_pose(q_star)
    configs = solve_pose(robot, target)
    check_solutions(robot, configs, target, np.zeros(6))
    assert not contains(configs, q_star)
    assert len(configs) < 8


# -- the picking configuration -----------------------------------------------------------------


def test_picking_recovers_the_configuration_under_the_roll_convention(robot, random_cases):
    # a solution is collision-free when the whole robot is: its surroundings and itself too
    world = CollisionChecker(robot, Scene.empty())
    checked = 0
    for q_star, start in random_cases:
        if world.clearance(q_star) <= 0.0:
            continue  # q* itself folds into the arm or under the plane: no grasp to recover
        M = robot.tool_pose(q_star)
        sol = picking_configuration(robot, Scene.empty(), M.translation, M.rotation[:, 2],
                                    start=start)
        assert isinstance(sol, PickingSolution)
        # the tool z is joint 6's axis: the convention's roll is q*'s q6 plus the roll angle
        roll = M.rotation.T @ sol.target.rotation
        q_conv = q_star.copy()
        q_conv[5] += math.atan2(roll[1, 0], roll[0, 0])
        assert contains(sol.configurations, q_conv)
        check_solutions(robot, sol.configurations, sol.target, start)
        expected = np.array([world.clearance(q) > 0.0 for q in sol.configurations])
        np.testing.assert_array_equal(sol.collision_free, expected)
        assert sol.chosen == int(np.flatnonzero(expected)[0])
        np.testing.assert_array_equal(sol.goal, sol.configurations[sol.chosen])
        checked += 1
    assert checked >= 8  # 10 of the 60 random configurations are free in the robot's world


def test_chosen_is_the_nearest_collision_free_solution(robot):
    fruit = np.array([0.4, 0.1, 0.3])
    free = picking_configuration(robot, Scene.empty(), fruit)
    assert len(free.configurations) > 2
    # put a branch through the elbow of the two nearest solutions
    elbows = []
    for q in free.configurations[:2]:
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, q)
        elbows.append(data.oMi[3].translation.copy())
    scene = Scene.from_primitives(segments=[np.r_[elbows[0], elbows[1], 0.02]])
    sol = picking_configuration(robot, scene, fruit)
    np.testing.assert_array_equal(sol.configurations, free.configurations)
    # against the full scene, without the solver's pre-filter
    checker = CollisionChecker(robot, scene)
    expected = np.array([checker.clearance(q) > 0.0 for q in sol.configurations])
    np.testing.assert_array_equal(sol.collision_free, expected)
    assert not sol.collision_free[0] and not sol.collision_free[1]
    assert sol.chosen == int(np.flatnonzero(expected)[0])
    assert sol.collision_free[sol.chosen]
    np.testing.assert_array_equal(sol.goal, sol.configurations[sol.chosen])
    dist = np.linalg.norm(sol.configurations - np.zeros(6), axis=1)
    assert dist[sol.chosen] == dist[sol.collision_free].min()
    with pytest.raises(ValueError):
        sol.configurations[0, 0] = 1.0  # read-only


def test_far_fruit_is_unreachable(robot):
    with pytest.raises(FruitUnreachableError) as exc:
        picking_configuration(robot, Scene.empty(), [2.0, 0.0, 0.3])
    assert exc.value.reason == "fruit_unreachable"
    assert exc.value.field == "fruit.position"
    # the message says how far: the wrist centre is 2 - 0.239 m out, the arm spans 0.526 m
    shortfall = float(exc.value.message.split("reach by ")[1].split(" m")[0])
    assert 1.0 < shortfall < 1.5


def test_fruit_engulfed_with_the_wrist_is_goal_in_collision(robot):
    fruit = [0.4, 0.1, 0.3]
    scene = Scene.from_primitives(spheres=[(0.4, 0.1, 0.3, 0.3)])
    with pytest.raises(GoalInCollisionError) as exc:
        picking_configuration(robot, scene, fruit)
    assert exc.value.reason == "goal_in_collision"


def test_the_fruit_itself_is_not_an_obstacle(robot):
    fruit = [0.4, 0.1, 0.3]
    # the caller forgot to remove the fruit: it lies inside the fruit's sphere and is ignored
    left_in = Scene.from_primitives(spheres=[(*fruit, DEFAULT_FRUIT_RADIUS)])
    alone = picking_configuration(robot, Scene.empty(), fruit).collision_free
    assert alone.any() and not alone.all()  # two branches fold into the robot's own world
    np.testing.assert_array_equal(picking_configuration(robot, left_in, fruit).collision_free,
                                  alone)
    # a sphere larger than the fruit touches the gripper in every solution ...
    larger = Scene.from_primitives(spheres=[(*fruit, 0.05)])
    with pytest.raises(GoalInCollisionError):
        picking_configuration(robot, larger, fruit)
    # ... unless the fruit is that large
    np.testing.assert_array_equal(
        picking_configuration(robot, larger, fruit, fruit_radius=0.05).collision_free, alone)


def test_start_is_checked(robot):
    with pytest.raises(ShapeError):
        picking_configuration(robot, Scene.empty(), [0.4, 0.1, 0.3], start=np.zeros(5))


def test_collision_flags_match_coal_on_the_whole_scene(robot):
    # the solver checks only the obstacles near the arm; the flags must equal coal's on all
    rng = np.random.default_rng(11)
    centres = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 0.7], size=(60, 3))
    scene = Scene.from_primitives(spheres=np.c_[centres, rng.uniform(0.02, 0.06, 60)])
    checker = CollisionChecker(robot, scene)
    mixed = 0
    for q_star in rng.uniform(robot.lower, robot.upper, size=(15, 6)):
        M = robot.tool_pose(q_star)
        try:
            sol = picking_configuration(robot, scene, M.translation, M.rotation[:, 2])
        except GoalInCollisionError:
            continue
        expected = np.array([checker.clearance(q) > 0.0 for q in sol.configurations])
        np.testing.assert_array_equal(sol.collision_free, expected)
        mixed += not expected.all()
    assert mixed > 0  # the scene does make some solutions collide


def _levenberg_marquardt_pinocchio(robot, target, q, iterations, damping, tolerance):
    """The Pinocchio loop ``ik.levenberg_marquardt`` compiled (as it was before issue 14)."""
    model, data, fid = robot.model, robot.model.createData(), robot.tool_frame_id
    q = q.copy()
    norm = np.inf
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, fid)
        iMd = data.oMf[fid].actInv(target)
        err = pin.log6(iMd).vector
        norm = float(np.linalg.norm(err))
        if norm < tolerance:
            break
        J = -pin.Jlog6(iMd.inverse()) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)
        q -= J.T @ np.linalg.solve(J @ J.T + (damping * norm * norm + 1e-12) * np.eye(6), err)
    return q, norm


def test_compiled_log6_and_jlog6_match_pinocchio():
    from app.core.model.kinematics import _jlog6, _log6

    rng = np.random.default_rng(21)
    # generic rotations, tiny ones (the Taylor branch), near half turns and exact ones
    angles = np.concatenate([rng.uniform(0.0, math.pi, 60), 10.0 ** rng.uniform(-12, -2, 40),
                             math.pi - 10.0 ** rng.uniform(-9, -2, 30), [0.0, math.pi]])
    for theta in angles:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        M = pin.SE3(pin.exp3(theta * axis), rng.uniform(-0.5, 0.5, 3))
        R, p = np.ascontiguousarray(M.rotation), np.ascontiguousarray(M.translation)
        out = np.empty(6)
        _log6(R, p, out)
        ref = pin.log6(M).vector
        if theta > math.pi - 1e-6:  # axis and -axis: the same rotation
            assert np.allclose(out[3:], ref[3:], atol=1e-7) or np.allclose(out[3:], -ref[3:],
                                                                            atol=1e-7)
            continue
        np.testing.assert_allclose(out, ref, atol=1e-9, rtol=0)
        J = np.empty((6, 6))
        _jlog6(R, p, J)
        if not 1e-4 < theta < 1e-2:
            np.testing.assert_allclose(J, pin.Jlog6(M), atol=1e-9, rtol=0)
            continue
        # there Pinocchio's own Jlog6 loses up to ~5e-6 to cancellation (just above its
        # Taylor threshold), the compiled one does not: against central differences of
        # Pinocchio's log6 instead (Jlog6 = d log6(M exp6(v)) / dv at v = 0)
        h = 1e-6
        fd = np.column_stack([(pin.log6(M * pin.exp6(h * e)).vector
                               - pin.log6(M * pin.exp6(-h * e)).vector) / (2.0 * h)
                              for e in np.eye(6)])
        np.testing.assert_allclose(J, fd, atol=1e-8, rtol=0)


def test_compiled_levenberg_marquardt_matches_pinocchio(robot):
    """The compiled solve against the Pinocchio loop it replaced: the approach line's light
    damping from a nearby configuration, and the numeric fallback's from far seeds."""
    from app.core.model.ik import levenberg_marquardt

    rng = np.random.default_rng(22)
    for k in range(120):
        q_true = rng.uniform(np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0))
        target = robot.tool_pose(q_true)
        near = k % 2 == 0
        q0 = q_true + rng.normal(scale=0.02 if near else 0.8, size=robot.nq)
        its, damping, tol = (30, 1e-6, 1e-13) if near else (60, 1.0, 1e-12)
        q, err = levenberg_marquardt(robot, None, target, q0, its, damping=damping,
                                     tolerance=tol)
        q_ref, err_ref = _levenberg_marquardt_pinocchio(robot, target, q0, its, damping, tol)
        assert (err < 1e-10) == (err_ref < 1e-10)
        if err_ref < 1e-10:
            np.testing.assert_allclose(q, q_ref, atol=1e-9, rtol=0)
            M = robot.tool_pose(q)
            assert np.linalg.norm(pin.log6(M.actInv(target)).vector) < 1e-10


def test_cross3_is_numpys_cross_bit_for_bit():
    from app.core.model.ik import cross3

    rng = np.random.default_rng(23)
    for _ in range(2000):
        a, b = rng.normal(size=3) * 10.0 ** rng.uniform(-8, 3), rng.normal(size=3)
        np.testing.assert_array_equal(cross3(a, b), np.cross(a, b))


def test_vectorised_limits_and_duplicates_match_the_per_joint_loops(robot):
    """``_into_limits`` and ``_duplicate`` (numpy over the joints / the kept rows) against
    the per-joint loop and the per-row test they replaced, on the wraps a branch meets:
    several turns off, exact half turns from ``start`` (rounding half to even) and limits."""
    from app.core.model.ik import _LIMIT_SLACK, _duplicate, _into_limits, _same_modulo_turns

    def into_limits_loop(q, start):
        out = np.empty_like(q)
        for j in range(len(q)):
            lo, hi = robot.lower[j] - _LIMIT_SLACK, robot.upper[j] + _LIMIT_SLACK
            k_lo = math.ceil((lo - q[j]) / TWO_PI)
            k_hi = math.floor((hi - q[j]) / TWO_PI)
            if k_lo > k_hi:
                return None
            k = min(max(round((start[j] - q[j]) / TWO_PI), k_lo), k_hi)
            out[j] = min(max(q[j] + k * TWO_PI, robot.lower[j]), robot.upper[j])
        return out

    rng = np.random.default_rng(24)
    none = 0
    for i in range(3000):
        q = rng.uniform(-3.0, 3.0, robot.nq) * TWO_PI / 2.0 + rng.integers(-3, 4, robot.nq) * TWO_PI
        start = rng.uniform(robot.lower, robot.upper)
        if i % 3 == 0:
            start = q + rng.integers(-2, 3, robot.nq) * (TWO_PI / 2.0)  # half turns away
        got, ref = _into_limits(robot, q, start), into_limits_loop(q, start)
        if ref is None:
            none += 1
            assert got is None
        else:
            np.testing.assert_array_equal(got, ref)
        kept = [q + rng.integers(-1, 2, robot.nq) * TWO_PI + rng.normal(scale=1e-6, size=robot.nq)
                for _ in range(int(rng.integers(0, 4)))]
        assert _duplicate(q, kept) == any(_same_modulo_turns(q, k) for k in kept)
    assert none > 0
