"""The compiled chain kinematics against Pinocchio and against finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from app.core.model.kinematics import frames, point_jacobian
from app.core.model.robot import point_robot_2d


def _world_point(chain, q, joint, local):
    rot, pos = frames(chain, q)
    return local if joint < 0 else pos[joint] + rot[joint] @ local


def test_frames_match_pinocchio(robot):
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(11)
    for q in rng.uniform(robot.lower, robot.upper, size=(200, robot.nq)):
        rot, pos = frames(robot.chain, q)
        pin.forwardKinematics(model, data, q)
        for j in range(robot.nq):
            np.testing.assert_allclose(rot[j], data.oMi[j + 1].rotation, atol=1e-12, rtol=0)
            np.testing.assert_allclose(pos[j], data.oMi[j + 1].translation, atol=1e-12, rtol=0)


def test_point_jacobian_matches_finite_differences_and_pinocchio(robot):
    model, data = robot.model, robot.model.createData()
    chain = robot.chain
    rng = np.random.default_rng(12)
    h = 1e-6
    for _ in range(40):
        q = rng.uniform(robot.lower, robot.upper)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for joint in range(robot.nq):
            local = rng.uniform(-0.2, 0.2, 3)
            jac = point_jacobian(chain, q, joint, local)
            assert jac.shape == (3, robot.nq)
            # central differences of the world position
            fd = np.empty((3, robot.nq))
            for k in range(robot.nq):
                dq = np.zeros(robot.nq)
                dq[k] = h
                fd[:, k] = (
                    _world_point(chain, q + dq, joint, local) - _world_point(chain, q - dq, joint, local)
                ) / (2 * h)
            np.testing.assert_allclose(jac, fd, atol=1e-8, rtol=0)
            # Pinocchio: a frame fixed on joint+1 at `local`, LOCAL_WORLD_ALIGNED linear part
            frame_model = model.copy()
            fid = frame_model.addFrame(
                pin.Frame("probe", joint + 1, pin.SE3(np.eye(3), local), pin.FrameType.OP_FRAME)
            )
            fdata = frame_model.createData()
            pin.computeJointJacobians(frame_model, fdata, q)
            pin.updateFramePlacements(frame_model, fdata)
            jf = pin.getFrameJacobian(frame_model, fdata, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            np.testing.assert_allclose(jac, jf, atol=1e-12, rtol=0)
        # and at a joint origin, computeJointJacobian's linear part (expressed in the joint's
        # LOCAL frame) rotated to the world
        for joint in range(robot.nq):
            jl = pin.computeJointJacobian(model, data, q, joint + 1)[:3]
            jw = data.oMi[joint + 1].rotation @ jl
            np.testing.assert_allclose(point_jacobian(chain, q, joint, np.zeros(3)), jw, atol=1e-12, rtol=0)


def test_tool_point_jacobian_matches_pinocchio_tool_frame(robot):
    model, data = robot.model, robot.model.createData()
    chain = robot.chain
    tool = model.frames[robot.tool_frame_id]
    rng = np.random.default_rng(13)
    for q in rng.uniform(robot.lower, robot.upper, size=(30, robot.nq)):
        jf = pin.computeFrameJacobian(model, data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        jac = point_jacobian(chain, q, tool.parentJoint - 1, tool.placement.translation)
        np.testing.assert_allclose(jac, jf, atol=1e-12, rtol=0)


def test_base_point_has_zero_jacobian(robot):
    jac = point_jacobian(robot.chain, np.ones(6), -1, np.array([0.1, 0.2, 0.3]))
    assert np.array_equal(jac, np.zeros((3, 6)))


@pytest.mark.parametrize("q", [(0.0, 0.0), (3.5, -0.7), (10.0, 10.0)])
def test_point_robot_2d_is_identity(q):
    r = point_robot_2d()
    q = np.array(q)
    rot, pos = frames(r.chain, q)
    assert np.allclose(pos[-1], [q[0], q[1], 0.0], atol=1e-15)
    jac = point_jacobian(r.chain, q, 1, np.zeros(3))
    np.testing.assert_array_equal(jac, [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    # the x joint's own point moves with x only
    np.testing.assert_array_equal(point_jacobian(r.chain, q, 0, np.zeros(3)), [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    data = r.model.createData()
    jp = pin.computeFrameJacobian(r.model, data, q, r.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(jac, jp, atol=1e-15)


def test_tool_positions_match_pinocchio(robot):
    from app.core.model.kinematics import tool_positions

    qs = np.random.default_rng(11).uniform(robot.lower / 3, robot.upper / 3, (100, robot.nq))
    expected = np.array([robot.tool_pose(q).translation for q in qs])
    np.testing.assert_allclose(tool_positions(robot.chain, qs), expected, atol=1e-12)
