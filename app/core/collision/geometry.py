"""Capsule-to-capsule clearance: the one distance the planner needs.

Robot links are capsules (a segment swept by a sphere) and so are PSE obstacles (a sphere is a
segment of zero length), so every link-obstacle pair is the distance between two segments
minus two radii. The kernels below are compiled and loop over all pairs in one call; the tests
check them against coal on random cases.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from app.core.model.kinematics import forward, to_world
from app.core.model.robot import Chain, RobotModel
from app.core.collision.scene import Scene

_EPS = 1e-14

_SKIN = 0.05
"""Extra distance (m) at which ``relevant_obstacles`` still keeps an obstacle."""


@njit(cache=True)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(cache=True)
def _closest_scalar(p1x, p1y, p1z, d1x, d1y, d1z, p2x, p2y, p2z, d2x, d2y, d2z):
    """Parameters (s, t) in [0, 1] of the closest points of segments p1 + s d1 and p2 + t d2.

    The classic clamped solution (Ericson, Real-Time Collision Detection, 5.1.9), with the
    degenerate cases (either segment a point) handled first. Scalars only: no array views are
    made in the hot loop (each costs a reference count).
    """
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= _EPS and e <= _EPS:
        return 0.0, 0.0
    if a <= _EPS:
        return 0.0, _clamp01(f / e)
    c = d1x * rx + d1y * ry + d1z * rz
    if e <= _EPS:
        return _clamp01(-c / a), 0.0
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = _clamp01((b * f - c * e) / denom) if denom > _EPS * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        return _clamp01(-c / a), 0.0
    if t > 1.0:
        return _clamp01((b - c) / a), 1.0
    return s, t


@njit(cache=True)
def closest_params(p1, q1, p2, q2):
    """Parameters (s, t) in [0, 1] of the closest points of segments p1-q1 and p2-q2."""
    return _closest_scalar(
        p1[0], p1[1], p1[2], q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2],
        p2[0], p2[1], p2[2], q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2],
    )


@njit(cache=True)
def pair_scalar(ax, ay, az, bx, by, bz, r1, cx, cy, cz, dx, dy, dz, r2):
    """Signed clearance of capsule a-b (radius r1, a link) to capsule c-d (r2, an obstacle).

    Returns ``(clearance, px, py, pz, nx, ny, nz)``: clearance in metres (negative: the
    penetration depth), ``p`` the point of the link's surface nearest to the obstacle and ``n``
    the unit direction in which moving ``p`` increases the clearance. When the two axes touch
    the direction is undefined; ``n`` is then taken perpendicular to the link's axis (or +z),
    so forces stay finite.
    """
    ux, uy, uz = bx - ax, by - ay, bz - az
    s, t = _closest_scalar(ax, ay, az, ux, uy, uz, cx, cy, cz, dx - cx, dy - cy, dz - cz)
    px = ax + s * ux
    py = ay + s * uy
    pz = az + s * uz
    ex = px - (cx + t * (dx - cx))
    ey = py - (cy + t * (dy - cy))
    ez = pz - (cz + t * (dz - cz))
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dist > 1e-12:
        nx, ny, nz = ex / dist, ey / dist, ez / dist
    else:
        # any unit vector perpendicular to the link axis: cross with the least aligned axis
        if abs(ux) <= abs(uy) and abs(ux) <= abs(uz):
            nx, ny, nz = 0.0, -uz, uy
        elif abs(uy) <= abs(uz):
            nx, ny, nz = uz, 0.0, -ux
        else:
            nx, ny, nz = -uy, ux, 0.0
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        if nn < 1e-12:
            nx, ny, nz, nn = 0.0, 0.0, 1.0, 1.0
        nx, ny, nz = nx / nn, ny / nn, nz / nn
    return dist - r1 - r2, px - r1 * nx, py - r1 * ny, pz - r1 * nz, nx, ny, nz


@njit(cache=True)
def capsule_pair(a1, b1, r1, a2, b2, r2, on_link, normal):
    """Signed clearance (m) between capsules 1 (a link) and 2 (an obstacle), array form.

    Writes ``on_link``, the point of capsule 1's surface nearest to capsule 2, and ``normal``,
    the unit direction in which moving ``on_link`` increases the clearance (``pair_scalar``).
    """
    d, px, py, pz, nx, ny, nz = pair_scalar(
        a1[0], a1[1], a1[2], b1[0], b1[1], b1[2], r1, a2[0], a2[1], a2[2], b2[0], b2[1], b2[2], r2
    )
    on_link[0], on_link[1], on_link[2] = px, py, pz
    normal[0], normal[1], normal[2] = nx, ny, nz
    return d


@njit(cache=True)
def link_capsules(chain_arrays, q, rot, pos, ca, cb):
    """World endpoints ``ca[k]``, ``cb[k]`` of every link capsule at ``q`` (updates rot/pos)."""
    placement, joint_type, axis, cap_joint, cap_a, cap_b = chain_arrays
    forward(placement, joint_type, axis, q, rot, pos)
    for k in range(cap_joint.shape[0]):
        to_world(rot, pos, cap_joint[k], cap_a[k], ca[k])
        to_world(rot, pos, cap_joint[k], cap_b[k], cb[k])


@njit(cache=True)
def all_pairs(ca, cb, cap_radius, obstacles, clearance, points, normals):
    """Clearance, nearest link point and normal for every (link capsule, obstacle) pair."""
    for k in range(ca.shape[0]):
        for i in range(obstacles.shape[0]):
            o = obstacles[i]
            clearance[k, i] = capsule_pair(
                ca[k], cb[k], cap_radius[k], o[0:3], o[3:6], o[6], points[k, i], normals[k, i]
            )


def chain_arrays(chain: Chain) -> tuple:
    """The tuple of chain arrays the compiled kernels take (one argument instead of six)."""
    return (chain.placement, chain.joint_type, chain.axis, chain.cap_joint, chain.cap_a, chain.cap_b)


def link_segments(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints (k, 3), (k, 3) of the robot's link capsules at ``q`` (metres)."""
    n, k = chain.nq, len(chain.cap_joint)
    rot, pos = np.empty((n, 3, 3)), np.empty((n, 3))
    ca, cb = np.empty((k, 3)), np.empty((k, 3))
    link_capsules(chain_arrays(chain), np.asarray(q, dtype=float), rot, pos, ca, cb)
    return ca, cb


def clearances(chain: Chain, scene: Scene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each link capsule k and obstacle i at configuration ``q``:

    - ``clearance[k, i]``: signed surface-to-surface distance, metres (negative: penetration);
    - ``points[k, i]``: the point of link k's surface nearest to obstacle i (base frame, m);
    - ``normals[k, i]``: unit direction in which that point must move to increase the clearance.
    """
    ca, cb = link_segments(chain, q)
    k, m = len(ca), len(scene)
    clearance = np.empty((k, m))
    points = np.empty((k, m, 3))
    normals = np.empty((k, m, 3))
    all_pairs(ca, cb, chain.cap_radius, scene.capsules, clearance, points, normals)
    return clearance, points, normals


def relevant_obstacles(robot: RobotModel, scene: Scene, influence: float) -> np.ndarray:
    """Mask of obstacles the arm could come within ``influence`` (m) of in any configuration.

    Every robot point lies within ``robot.max_reach`` of the first joint's origin, whatever the
    joints do; an obstacle farther than that plus the influence can never exert a force or be
    touched, so it costs nothing from here on.
    """
    if len(scene) == 0:
        return np.zeros(0, dtype=bool)
    centre = robot.chain.placement[0][:3, 3]
    a, b, r = scene.capsules[:, 0:3], scene.capsules[:, 3:6], scene.capsules[:, 6]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.where(denom > 0, np.einsum("ij,ij->i", centre - a, ab) / np.where(denom > 0, denom, 1), 0)
    t = np.clip(t, 0.0, 1.0)
    dist = np.linalg.norm(a + t[:, None] * ab - centre, axis=1) - r
    return dist <= robot.max_reach + influence + _SKIN


def min_clearance(robot: RobotModel, scene: Scene, q: np.ndarray) -> float:
    """Smallest link-obstacle clearance at ``q``, metres (inf without obstacles)."""
    if len(scene) == 0:
        return float("inf")
    return float(clearances(robot.chain, scene, q)[0].min())
