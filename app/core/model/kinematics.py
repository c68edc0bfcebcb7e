"""Compiled forward kinematics and Jacobian-transpose products on a ``Chain``.

These are the planning loop's kinematics: the same chain Pinocchio reads from the URDF,
flattened into arrays (``robot.Chain``) and evaluated without a Python call per joint. The
tests check them against Pinocchio (positions and Jacobians) at random configurations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from app.core.arrays import kernel_array
from app.core.model.robot import REVOLUTE, Chain


@njit(cache=True)
def forward(placement, joint_type, axis, q, rot, pos):
    """World rotation ``rot[j]`` (3x3) and origin ``pos[j]`` (m) of every joint frame at ``q``."""
    n = q.shape[0]
    pr = np.eye(3)
    pp = np.zeros(3)
    m = np.empty((3, 3))
    for j in range(n):
        mr = placement[j, :3, :3]
        mt = placement[j, :3, 3]
        for a in range(3):
            pos[j, a] = pp[a] + pr[a, 0] * mt[0] + pr[a, 1] * mt[1] + pr[a, 2] * mt[2]
            for b in range(3):
                m[a, b] = pr[a, 0] * mr[0, b] + pr[a, 1] * mr[1, b] + pr[a, 2] * mr[2, b]
        ux, uy, uz = axis[j, 0], axis[j, 1], axis[j, 2]
        if joint_type[j] == REVOLUTE:
            # Rodrigues: m @ (c I + s [u]x + (1 - c) u u^T)
            c = math.cos(q[j])
            s = math.sin(q[j])
            t = 1.0 - c
            r00 = c + t * ux * ux
            r01 = t * ux * uy - s * uz
            r02 = t * ux * uz + s * uy
            r10 = t * ux * uy + s * uz
            r11 = c + t * uy * uy
            r12 = t * uy * uz - s * ux
            r20 = t * ux * uz - s * uy
            r21 = t * uy * uz + s * ux
            r22 = c + t * uz * uz
            for a in range(3):
                m0, m1, m2 = m[a, 0], m[a, 1], m[a, 2]
                rot[j, a, 0] = m0 * r00 + m1 * r10 + m2 * r20
                rot[j, a, 1] = m0 * r01 + m1 * r11 + m2 * r21
                rot[j, a, 2] = m0 * r02 + m1 * r12 + m2 * r22
        else:
            for a in range(3):
                pos[j, a] += q[j] * (m[a, 0] * ux + m[a, 1] * uy + m[a, 2] * uz)
                for b in range(3):
                    rot[j, a, b] = m[a, b]
        pr = rot[j]
        pp = pos[j]


@njit(cache=True)
def to_world(rot, pos, joint, local, out):
    """World coordinates of point ``local`` fixed to joint ``joint`` (-1: the base)."""
    if joint < 0:
        for a in range(3):
            out[a] = local[a]
        return
    for a in range(3):
        out[a] = pos[joint, a] + rot[joint, a, 0] * local[0] + rot[joint, a, 1] * local[1] + rot[joint, a, 2] * local[2]


@njit(cache=True)
def add_jacobian_transpose(rot, pos, joint_type, axis, joint, point, force, tau):
    """``tau += J_P^T force`` for world point ``point`` moving with joint ``joint``.

    Column j of the point Jacobian is ``z_j x (P - o_j)`` for a revolute joint and ``z_j`` for a
    prismatic one (``z_j`` the joint's world axis), so ``(J^T F)_j = z_j . ((P - o_j) x F)``
    or ``z_j . F``: no Jacobian is ever formed.
    """
    for j in range(joint + 1):
        zx = rot[j, 0, 0] * axis[j, 0] + rot[j, 0, 1] * axis[j, 1] + rot[j, 0, 2] * axis[j, 2]
        zy = rot[j, 1, 0] * axis[j, 0] + rot[j, 1, 1] * axis[j, 1] + rot[j, 1, 2] * axis[j, 2]
        zz = rot[j, 2, 0] * axis[j, 0] + rot[j, 2, 1] * axis[j, 1] + rot[j, 2, 2] * axis[j, 2]
        if joint_type[j] == REVOLUTE:
            rx = point[0] - pos[j, 0]
            ry = point[1] - pos[j, 1]
            rz = point[2] - pos[j, 2]
            cx = ry * force[2] - rz * force[1]
            cy = rz * force[0] - rx * force[2]
            cz = rx * force[1] - ry * force[0]
            tau[j] += zx * cx + zy * cy + zz * cz
        else:
            tau[j] += zx * force[0] + zy * force[1] + zz * force[2]


def frames(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Python convenience: joint frames' world rotations (n, 3, 3) and origins (n, 3) at q."""
    n = chain.nq
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    forward(chain.placement, chain.joint_type, chain.axis, kernel_array(q), rot, pos)
    return rot, pos


def point_jacobian(chain: Chain, q: np.ndarray, joint: int, local: np.ndarray) -> np.ndarray:
    """The 3 x n positional Jacobian of a point fixed to ``joint`` (for tests and tools)."""
    rot, pos = frames(chain, q)
    p = np.empty(3)
    to_world(rot, pos, joint, np.asarray(local, dtype=float), p)
    jac = np.zeros((3, chain.nq))
    for a in range(3):
        e = np.zeros(3)
        e[a] = 1.0
        tau = np.zeros(chain.nq)
        add_jacobian_transpose(rot, pos, chain.joint_type, chain.axis, joint, p, e, tau)
        jac[a] = tau
    return jac


@njit(cache=True)
def _points_along(placement, joint_type, axis, joint, local, qs, out):
    n = qs.shape[1]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    for i in range(qs.shape[0]):
        forward(placement, joint_type, axis, qs[i], rot, pos)
        to_world(rot, pos, joint, local, out[i])


def tool_positions(chain: Chain, qs: np.ndarray) -> np.ndarray:
    """World positions (N, 3) m of the tool point at each configuration of ``qs`` (N, n).

    One compiled call for all of them: sampling a path densely through Pinocchio costs a
    Python call per sample (~2 us each, thousands per approach line).
    """
    qs = kernel_array(np.reshape(qs, (-1, chain.nq)))
    out = np.empty((len(qs), 3))
    _points_along(chain.placement, chain.joint_type, chain.axis, int(chain.point_joint[-1]),
                  chain.point_local[-1], qs, out)
    return out


# -- the tool pose's damped least squares (``ik.levenberg_marquardt``) ----------------------------

_TAYLOR_ANGLE = 1e-4
"""Radians: below this rotation angle the SO(3)/SE(3) log coefficients are taken from their
Taylor series (dropped terms ~1e-16 there) instead of their closed forms, which cancel."""

_HALF_TURN_COS = -1.0 + 1e-6
"""Below this ``cos`` of the rotation angle (within ~1.4 mrad of a half turn) ``log3`` reads
the axis from the matrix's symmetric part: the antisymmetric part, ``sin`` times the axis,
vanishes there."""


@njit(cache=True)
def _log3(R, w):
    """``w`` (3,) := log of the rotation ``R`` (axis times angle, angle in [0, pi]); returns the
    angle (rad)."""
    s0 = 0.5 * (R[2, 1] - R[1, 2])
    s1 = 0.5 * (R[0, 2] - R[2, 0])
    s2 = 0.5 * (R[1, 0] - R[0, 1])
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    ns = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if c >= _HALF_TURN_COS:
        theta = math.atan2(ns, c)
        # theta / sin(theta), sin(theta) = ns
        f = 1.0 + theta * theta / 6.0 if theta < _TAYLOR_ANGLE else theta / ns
        w[0], w[1], w[2] = f * s0, f * s1, f * s2
        return theta
    # near a half turn: the unit quaternion from the largest diagonal entry
    i0 = 0
    if R[1, 1] > R[i0, i0]:
        i0 = 1
    if R[2, 2] > R[i0, i0]:
        i0 = 2
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    # the largest quaternion component near a half turn is at least 1/sqrt(3): s is far
    # from 0, the floor only guards round-off
    s = math.sqrt(max(2.0 * R[i0, i0] - tr + 1.0, 0.0) + 1e-300)
    if R[i2, i1] < R[i1, i2]:
        s = -s  # the quaternion's scalar part non-negative
    ax = np.empty(3)
    ax[i0] = 0.5 * s
    ax[i1] = (R[i1, i0] + R[i0, i1]) / (2.0 * s)
    ax[i2] = (R[i2, i0] + R[i0, i2]) / (2.0 * s)
    qw = (R[i2, i1] - R[i1, i2]) / (2.0 * s)
    na = math.sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
    theta = 2.0 * math.atan2(na, qw)
    for a in range(3):
        w[a] = theta * ax[a] / na
    return theta


@njit(cache=True)
def _log6_coefficients(theta):
    """``(alpha, beta, beta' / theta)`` of SE(3)'s log and its Jacobian at rotation angle
    ``theta``: ``alpha = theta sin / (2 (1 - cos))``, ``beta = 1/theta^2 - sin / (2 theta
    (1 - cos))``."""
    t2 = theta * theta
    if theta < _TAYLOR_ANGLE:
        return 1.0 - t2 / 12.0, 1.0 / 12.0 + t2 / 720.0, 1.0 / 360.0 + t2 / 7560.0
    st = math.sin(theta)
    half = math.sin(0.5 * theta)
    omc = 2.0 * half * half  # 1 - cos, without the cancellation
    inv = 1.0 / (2.0 * omc)
    beta = 1.0 / t2 - st * inv / theta
    beta_dot = -2.0 / (t2 * t2) + (1.0 + st / theta) * inv / t2
    return theta * st * inv, beta, beta_dot


@njit(cache=True)
def _log6(R, p, out):
    """``out`` (6,) := log of the rigid motion (R, p), linear part first (Pinocchio's order)."""
    w = np.empty(3)
    theta = _log3(R, w)
    alpha, beta, _ = _log6_coefficients(theta)
    wp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    c0 = w[1] * p[2] - w[2] * p[1]
    c1 = w[2] * p[0] - w[0] * p[2]
    c2 = w[0] * p[1] - w[1] * p[0]
    out[0] = alpha * p[0] - 0.5 * c0 + beta * wp * w[0]
    out[1] = alpha * p[1] - 0.5 * c1 + beta * wp * w[1]
    out[2] = alpha * p[2] - 0.5 * c2 + beta * wp * w[2]
    out[3], out[4], out[5] = w[0], w[1], w[2]


@njit(cache=True)
def _add_skew(v, scale, M, r0, c0):
    """``M[r0:r0+3, c0:c0+3] += scale [v]x``."""
    M[r0, c0 + 1] -= scale * v[2]
    M[r0, c0 + 2] += scale * v[1]
    M[r0 + 1, c0] += scale * v[2]
    M[r0 + 1, c0 + 2] -= scale * v[0]
    M[r0 + 2, c0] -= scale * v[1]
    M[r0 + 2, c0 + 1] += scale * v[0]


@njit(cache=True)
def _jlog6(R, p, out):
    """``out`` (6, 6) := the Jacobian of SE(3)'s log at (R, p) (Pinocchio's ``Jlog6``):
    ``[[A, B], [0, A]]``, ``A = Jlog3``."""
    w = np.empty(3)
    theta = _log3(R, w)
    st = math.sin(theta)
    t2 = theta * theta
    if theta < _TAYLOR_ANGLE:
        a3 = 1.0 / 12.0 + t2 / 720.0
        diag = 1.0 - t2 / 12.0
    else:
        half = math.sin(0.5 * theta)
        st_1mct = st / (2.0 * half * half)
        a3 = 1.0 / t2 - st_1mct / (2.0 * theta)
        diag = 0.5 * theta * st_1mct
    _, beta, beta_dot = _log6_coefficients(theta)
    A = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            A[a, b] = a3 * w[a] * w[b]
        A[a, a] += diag
    _add_skew(w, 0.5, A, 0, 0)
    wp = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    C = np.empty((3, 3))
    for a in range(3):
        v = beta_dot * wp * w[a] - (t2 * beta_dot + 2.0 * beta) * p[a]
        for b in range(3):
            C[a, b] = v * w[b] + beta * w[a] * p[b]
        C[a, a] += wp * beta
    _add_skew(p, 0.5, C, 0, 0)
    out[:, :] = 0.0
    for a in range(3):
        for b in range(3):
            out[a, b] = A[a, b]
            out[a + 3, b + 3] = A[a, b]
            acc = 0.0
            for k in range(3):
                acc += C[a, k] * A[k, b]
            out[a, b + 3] = acc


@njit(cache=True)
def tool_pose_solve(placement, joint_type, axis, tool_joint, tool_rot, tool_pos, target_rot,
                    target_pos, q, iterations, damping, tolerance):
    """Damped least squares on ``log6(tool^-1 target)`` from ``q`` (updated in place); returns
    the last |error| evaluated (``ik.levenberg_marquardt``, whose Pinocchio version this is
    tested against). The tool frame is ``(tool_rot, tool_pos)`` in joint ``tool_joint``'s."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    Rf = np.empty((3, 3))
    pf = np.empty(3)
    Rm = np.empty((3, 3))
    pm = np.empty(3)
    Ri = np.empty((3, 3))
    pi_ = np.empty(3)
    err = np.empty(6)
    Jl = np.zeros((6, n))
    Jlog = np.empty((6, 6))
    eye = np.eye(6)
    norm = np.inf
    for _ in range(iterations):
        forward(placement, joint_type, axis, q, rot, pos)
        Rj = rot[tool_joint]
        for a in range(3):
            pf[a] = pos[tool_joint, a]
            for b in range(3):
                pf[a] += Rj[a, b] * tool_pos[b]
                acc = 0.0
                for k in range(3):
                    acc += Rj[a, k] * tool_rot[k, b]
                Rf[a, b] = acc
        # the target in the tool frame: Rm = Rf^T Rt, pm = Rf^T (pt - pf)
        for a in range(3):
            acc = 0.0
            for k in range(3):
                acc += Rf[k, a] * (target_pos[k] - pf[k])
            pm[a] = acc
            for b in range(3):
                acc = 0.0
                for k in range(3):
                    acc += Rf[k, a] * target_rot[k, b]
                Rm[a, b] = acc
        _log6(Rm, pm, err)
        norm = math.sqrt((err * err).sum())
        if norm < tolerance:
            break
        # the frame Jacobian in the tool frame (Pinocchio's LOCAL): column j is the tool's
        # twist per unit q_j, expressed in the tool's axes
        for j in range(n):
            for a in range(6):
                Jl[a, j] = 0.0
            if j > tool_joint:
                continue
            z = rot[j] @ axis[j]
            if joint_type[j] == REVOLUTE:
                r = pf - pos[j]
                lin = np.array([z[1] * r[2] - z[2] * r[1], z[2] * r[0] - z[0] * r[2],
                                z[0] * r[1] - z[1] * r[0]])
                for a in range(3):
                    Jl[a, j] = Rf[0, a] * lin[0] + Rf[1, a] * lin[1] + Rf[2, a] * lin[2]
                    Jl[a + 3, j] = Rf[0, a] * z[0] + Rf[1, a] * z[1] + Rf[2, a] * z[2]
            else:
                for a in range(3):
                    Jl[a, j] = Rf[0, a] * z[0] + Rf[1, a] * z[1] + Rf[2, a] * z[2]
        # Jlog6 of the inverse motion (the tool in the target's frame)
        for a in range(3):
            acc = 0.0
            for k in range(3):
                Ri[a, k] = Rm[k, a]
                acc -= Rm[k, a] * pm[k]
            pi_[a] = acc
        _jlog6(Ri, pi_, Jlog)
        J = -(Jlog @ Jl)
        lam = damping * norm * norm + 1e-12
        step = J.T @ np.linalg.solve(J @ J.T + lam * eye, err)
        for j in range(n):
            q[j] -= step[j]
    return norm
