"""The URDF model against the paper's modified-DH table, its limits, input checks and reach.

The DH chain below is written from docs/equations.md alone (numpy 4x4 products), never from the
URDF or Pinocchio, so a wrong origin, rpy or axis in ``robots/ec63m.urdf`` fails here.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from app.core.errors import JointLimitError, NonFiniteError, ShapeError

PI = math.pi
# alpha_{i-1} (rad), a_{i-1} (mm), d_i (mm), theta offset (rad): docs/equations.md, "The EC63 arm's kinematics"
DH = [
    (0.0, 0.0, 140.0, PI),
    (PI / 2, 0.0, 0.0, PI),
    (0.0, 270.0, 0.0, 0.0),
    (0.0, 256.0, 103.5, 0.0),
    (-PI / 2, 0.0, 98.0, PI),
    (PI / 2, 0.0, 89.0, PI),
]
TOOL_Z = 0.150  # m along the flange's z axis (URDF comment, gripper centre point)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """World 4x4 of frames 1..6: RotX(alpha) TransX(a) RotZ(theta + offset) TransZ(d), metres."""
    out, t = [], np.eye(4)
    for (alpha, a, d, off), qi in zip(DH, q):
        t = t @ _rot_x(alpha) @ _trans(a / 1000.0, 0, 0) @ _rot_z(qi + off) @ _trans(0, 0, d / 1000.0)
        out.append(t)
    return out


def _random_q(robot, rng, count: int) -> np.ndarray:
    return rng.uniform(robot.lower, robot.upper, size=(count, robot.nq))


def test_dh_self_check_at_zero():
    # a hand check of the independent DH code itself: the shoulder height (d_1 = 140 mm) and,
    # at q = 0, the elbow straight (270 + 256 mm along one line, 103.5 mm offset across it)
    f = dh_frames(np.zeros(6))
    assert np.allclose(f[0][:3, 3], [0, 0, 0.14])
    assert np.allclose(f[1][:3, 3], [0, 0, 0.14])
    assert math.isclose(np.linalg.norm(f[3][:3, 3] - f[1][:3, 3]), math.hypot(0.526, 0.1035))


def test_forward_kinematics_matches_dh_table(robot):
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(1)
    worst_p = worst_r = 0.0
    for q in _random_q(robot, rng, 250):
        pin.framesForwardKinematics(model, data, q)
        ref = dh_frames(q)
        for i in range(6):
            worst_p = max(worst_p, np.abs(data.oMi[i + 1].translation - ref[i][:3, 3]).max())
            worst_r = max(worst_r, np.abs(data.oMi[i + 1].rotation - ref[i][:3, :3]).max())
        # the flange orientation, named separately because the gripper hangs on it
        assert np.allclose(data.oMi[6].rotation, ref[5][:3, :3], atol=1e-9, rtol=0)
    assert worst_p <= 1e-9, f"joint origin off the DH table by {worst_p:.3g} m"
    assert worst_r <= 1e-9, f"joint rotation off the DH table by {worst_r:.3g}"


def test_tool_frame_is_150_mm_along_flange_z(robot):
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(2)
    for q in _random_q(robot, rng, 50):
        pin.framesForwardKinematics(model, data, q)
        flange = dh_frames(q)[5]
        tool = data.oMf[robot.tool_frame_id]
        assert np.allclose(tool.translation, flange[:3, 3] + TOOL_Z * flange[:3, 2], atol=1e-9, rtol=0)
        assert np.allclose(tool.rotation, flange[:3, :3], atol=1e-9, rtol=0)
        assert np.allclose(robot.tool_pose(q).translation, tool.translation, atol=1e-12, rtol=0)


def test_limits_present_and_finite(robot):
    assert robot.lower.shape == robot.upper.shape == (6,)
    assert np.all(np.isfinite(robot.lower)) and np.all(np.isfinite(robot.upper))
    assert np.all(robot.lower < robot.upper)
    assert np.all(robot.velocity_limit > 0) and np.all(np.isfinite(robot.velocity_limit))


def test_check_configuration_errors_name_the_field(robot):
    mid = 0.5 * (robot.lower + robot.upper)
    with pytest.raises(ShapeError) as e:
        robot.check_configuration(mid[:5], "start")
    assert e.value.field == "start"
    with pytest.raises(ShapeError) as e:
        robot.check_configuration(np.zeros((2, 6)), "goal")
    assert e.value.field == "goal"
    for bad in (math.nan, math.inf, -math.inf):
        q = mid.copy()
        q[3] = bad
        with pytest.raises(NonFiniteError) as e:
            robot.check_configuration(q, "goal")
        assert e.value.field == "goal"
    q = mid.copy()
    q[2] = robot.upper[2] + 0.01
    with pytest.raises(JointLimitError) as e:
        robot.check_configuration(q, "start", clamp_tol=1e-6)
    assert e.value.field == "start[2]"
    q = mid.copy()
    q[4] = robot.lower[4] - 2e-6
    with pytest.raises(JointLimitError) as e:
        robot.check_configuration(q, "goal", clamp_tol=1e-6)
    assert e.value.field == "goal[4]"


def test_check_configuration_clamps_within_tolerance(robot):
    mid = 0.5 * (robot.lower + robot.upper)
    q = mid.copy()
    q[2] = robot.upper[2] + 0.9e-6
    q[0] = robot.lower[0] - 0.9e-6
    out = robot.check_configuration(q, "start", clamp_tol=1e-6)
    assert out[2] == robot.upper[2] and out[0] == robot.lower[0]
    assert np.array_equal(out[[1, 3, 4, 5]], mid[[1, 3, 4, 5]])
    # without a tolerance the same values are refused
    with pytest.raises(JointLimitError):
        robot.check_configuration(q, "start")
    # values inside the limits come back unchanged
    assert np.array_equal(robot.check_configuration(list(mid), "q"), mid)


def _surface_points(geometry, rng, count: int) -> np.ndarray:
    """Random points (local frame) on a capsule's surface: cylinder wall and both caps."""
    h, r = geometry.halfLength, geometry.radius
    u = rng.standard_normal((count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    z = rng.uniform(-h, h, count)
    wall = count // 2
    # wall: radial direction perpendicular to the axis at a random height
    radial = u[:wall].copy()
    radial[:, 2] = 0.0
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    pts_wall = np.column_stack([np.zeros(wall), np.zeros(wall), z[:wall]]) + r * radial
    # caps: hemispheres beyond each end
    cap = u[wall:].copy()
    side = np.where(rng.random(len(cap)) < 0.5, -1.0, 1.0)
    cap[:, 2] = np.abs(cap[:, 2]) * side
    pts_cap = np.column_stack([np.zeros(len(cap)), np.zeros(len(cap)), side * h]) + r * cap
    return np.vstack([pts_wall, pts_cap])


def _world_points(robot, gdata, local_pts) -> list[np.ndarray]:
    return [
        (gdata.oMg[g].rotation @ local_pts[g].T).T + gdata.oMg[g].translation
        for g in range(robot.geom.ngeoms)
    ]


@pytest.mark.parametrize("scale", [1e-3, 3e-2, 0.5])
def test_reach_bounds_every_capsule_point_displacement(robot, scale):
    model, geom = robot.model, robot.geom
    data, gdata = model.createData(), geom.createData()
    rng = np.random.default_rng(int(scale * 1e4))
    reach = robot.chain.reach
    for _ in range(60):
        q = rng.uniform(robot.lower, robot.upper)
        dq = rng.uniform(-scale, scale, 6)
        local = [_surface_points(o.geometry, rng, 40) for o in geom.geometryObjects]
        pin.updateGeometryPlacements(model, data, geom, gdata, q)
        before = _world_points(robot, gdata, local)
        pin.updateGeometryPlacements(model, data, geom, gdata, q + dq)
        after = _world_points(robot, gdata, local)
        bound = float(reach @ np.abs(dq))
        for b, a in zip(before, after):
            assert np.linalg.norm(a - b, axis=1).max() <= bound * (1 + 1e-12) + 1e-15


def test_reach_bounds_each_joint_alone(robot):
    # one joint at a time, so a too-small reach[j] cannot hide behind the other joints' terms
    model, geom = robot.model, robot.geom
    data, gdata = model.createData(), geom.createData()
    rng = np.random.default_rng(7)
    reach = robot.chain.reach
    worst = np.zeros(6)
    eps = 1e-6
    for _ in range(40):
        q = rng.uniform(robot.lower, robot.upper)
        local = [_surface_points(o.geometry, rng, 60) for o in geom.geometryObjects]
        pin.updateGeometryPlacements(model, data, geom, gdata, q)
        before = np.vstack(_world_points(robot, gdata, local))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            pin.updateGeometryPlacements(model, data, geom, gdata, q + dq)
            after = np.vstack(_world_points(robot, gdata, local))
            worst[j] = max(worst[j], np.linalg.norm(after - before, axis=1).max() / eps)
    assert np.all(worst <= reach * (1 + 1e-6)), (worst, reach)
    # every joint moves something (reach is a path-length bound, so it may be loose: the
    # gripper is coaxial with joint 6 and turns at only its radius, 45 mm per radian)
    assert np.all(worst > 0.04), worst
