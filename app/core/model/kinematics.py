"""Compiled forward kinematics and Jacobian-transpose products on a ``Chain``.

These are the planning loop's kinematics: the same chain Pinocchio reads from the URDF,
flattened into arrays (``robot.Chain``) and evaluated without a Python call per joint. The
tests check them against Pinocchio (positions and Jacobians) at random configurations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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
    forward(chain.placement, chain.joint_type, chain.axis, np.asarray(q, dtype=float), rot, pos)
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
    qs = np.ascontiguousarray(qs, dtype=float).reshape(-1, chain.nq)
    out = np.empty((len(qs), 3))
    _points_along(chain.placement, chain.joint_type, chain.axis, int(chain.point_joint[-1]),
                  chain.point_local[-1], qs, out)
    return out
