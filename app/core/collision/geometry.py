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
def segment_pair(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """Closest points of segments a-b and c-d and the unit direction from the second to the
    first: ``(dist, px, py, pz, qx, qy, qz, nx, ny, nz)`` (metres). When the axes touch the
    direction is undefined; ``n`` is then taken perpendicular to a-b (or +z), so forces stay
    finite."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    s, t = _closest_scalar(ax, ay, az, ux, uy, uz, cx, cy, cz, dx - cx, dy - cy, dz - cz)
    px, py, pz = ax + s * ux, ay + s * uy, az + s * uz
    qx, qy, qz = cx + t * (dx - cx), cy + t * (dy - cy), cz + t * (dz - cz)
    ex, ey, ez = px - qx, py - qy, pz - qz
    dist = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dist > 1e-12:
        return dist, px, py, pz, qx, qy, qz, ex / dist, ey / dist, ez / dist
    # any unit vector perpendicular to the first axis: cross with its least aligned axis
    if abs(ux) <= abs(uy) and abs(ux) <= abs(uz):
        nx, ny, nz = 0.0, -uz, uy
    elif abs(uy) <= abs(uz):
        nx, ny, nz = uz, 0.0, -ux
    else:
        nx, ny, nz = -uy, ux, 0.0
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    if nn < 1e-12:
        return dist, px, py, pz, qx, qy, qz, 0.0, 0.0, 1.0
    return dist, px, py, pz, qx, qy, qz, nx / nn, ny / nn, nz / nn


@njit(cache=True)
def pair_scalar(ax, ay, az, bx, by, bz, r1, cx, cy, cz, dx, dy, dz, r2):
    """Signed clearance of capsule a-b (radius r1, a link) to capsule c-d (r2, an obstacle).

    Returns ``(clearance, px, py, pz, nx, ny, nz)``: clearance in metres (negative: the
    penetration depth), ``p`` the point of the link's surface nearest to the obstacle and ``n``
    the unit direction in which moving ``p`` increases the clearance (``segment_pair``).
    """
    dist, px, py, pz, _qx, _qy, _qz, nx, ny, nz = segment_pair(ax, ay, az, bx, by, bz,
                                                               cx, cy, cz, dx, dy, dz)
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
    keep = np.empty(len(scene), dtype=bool)
    _within_reach(np.ascontiguousarray(scene.capsules, dtype=float), robot.chain.placement[0][:3, 3],
                  robot.max_reach + influence + _SKIN, keep)
    return keep


@njit(cache=True)
def _within_reach(capsules, centre, bound, keep):
    """``keep[i]``: capsule row i's surface lies within ``bound`` (m) of ``centre`` (the
    closest point of its axis, clamped to the segment, less its radius). One compiled pass in
    the order of the numpy expression it replaced (ten array calls, ~30 us a plan)."""
    c0, c1, c2 = centre[0], centre[1], centre[2]
    for i in range(capsules.shape[0]):
        a0, a1, a2 = capsules[i, 0], capsules[i, 1], capsules[i, 2]
        u0, u1, u2 = capsules[i, 3] - a0, capsules[i, 4] - a1, capsules[i, 5] - a2
        denom = u0 * u0 + u1 * u1 + u2 * u2
        t = 0.0
        if denom > 0:
            t = ((c0 - a0) * u0 + (c1 - a1) * u1 + (c2 - a2) * u2) / denom
        t = min(max(t, 0.0), 1.0)
        d0 = a0 + t * u0 - c0
        d1 = a1 + t * u1 - c1
        d2 = a2 + t * u2 - c2
        keep[i] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - capsules[i, 6] <= bound


# -- boxes and the mounting plane -------------------------------------------------------------


@njit(cache=True)
def _box_terms(a0, a1, a2, u0, u1, u2, h0, h1, h2, t):
    """Squared distance from the box-frame point a + t u to the box [-h, h] and its derivative
    in t (the squared distance to a convex set is C1, so the derivative is continuous)."""
    f, g = 0.0, 0.0
    x = a0 + t * u0
    e = abs(x) - h0
    if e > 0.0:
        f += e * e
        g += 2.0 * e * (u0 if x > 0.0 else -u0)
    x = a1 + t * u1
    e = abs(x) - h1
    if e > 0.0:
        f += e * e
        g += 2.0 * e * (u1 if x > 0.0 else -u1)
    x = a2 + t * u2
    e = abs(x) - h2
    if e > 0.0:
        f += e * e
        g += 2.0 * e * (u2 if x > 0.0 else -u2)
    return f, g


@njit(cache=True)
def _candidate(j, a0, a1, a2, u0, u1, u2, h0, h1, h2):
    """Breakpoint j (0..7) of the pieces: 0 and 1, then where x_i(t) = -h_i or +h_i (-1 when
    it is not inside (0, 1))."""
    if j == 0:
        return 0.0
    if j == 1:
        return 1.0
    i = (j - 2) // 2
    sgn = -1.0 if (j - 2) % 2 == 0 else 1.0
    a = a0 if i == 0 else (a1 if i == 1 else a2)
    u = u0 if i == 0 else (u1 if i == 1 else u2)
    h = h0 if i == 0 else (h1 if i == 1 else h2)
    if abs(u) <= 1e-15:
        return -1.0
    t = (sgn * h - a) / u
    return t if 0.0 < t < 1.0 else -1.0


@njit(cache=True)
def _inside_depth(a0, a1, a2, u0, u1, u2, h0, h1, h2, t):
    """Signed distance (<= 0 inside) of the box-frame point a + t u, the face axis and side."""
    depth, axis, sgn = -np.inf, 0, 1.0
    for i in range(3):
        a = a0 if i == 0 else (a1 if i == 1 else a2)
        u = u0 if i == 0 else (u1 if i == 1 else u2)
        h = h0 if i == 0 else (h1 if i == 1 else h2)
        x = a + t * u
        e = abs(x) - h
        if e > depth:
            depth, axis, sgn = e, i, (1.0 if x >= 0.0 else -1.0)
    return depth, axis, sgn


@njit(cache=True)
def segment_box(ax, ay, az, bx, by, bz, boxes, i):
    """Closest approach of segment a-b (world, m) to an oriented box.

    ``boxes[i]`` is a row ``[cx, cy, cz, R (9, row-major, box to world), hx, hy, hz]``. Returns
    ``(d, t, px, py, pz, nx, ny, nz)``: ``d`` the distance from the segment to the box's
    surface (negative inside: an estimate of the depth, exact in sign), ``t`` in [0, 1] the
    segment parameter of the closest point, ``p`` that point (world), ``n`` the world unit
    direction in which moving it increases ``d``.

    Exact outside: in the box frame the squared distance ``f(t) = sum_i (|x_i(t)| - h_i)_+^2``
    is a convex, C1, piecewise quadratic of ``t`` whose pieces change where ``x_i(t) = +-h_i``.
    Its derivative is monotone, so the piece holding the minimum lies between the last
    breakpoint where ``f' <= 0`` and the first where ``f' > 0``, and the minimum on that piece is
    closed-form: no iteration, no sorting, no allocation.
    """
    c0, c1, c2 = boxes[i, 0], boxes[i, 1], boxes[i, 2]
    h0, h1, h2 = boxes[i, 12], boxes[i, 13], boxes[i, 14]
    px0, py0, pz0 = ax - c0, ay - c1, az - c2
    ux, uy, uz = bx - ax, by - ay, bz - az
    # into the box frame: x = R^T (p - c)
    a0 = boxes[i, 3] * px0 + boxes[i, 6] * py0 + boxes[i, 9] * pz0
    a1 = boxes[i, 4] * px0 + boxes[i, 7] * py0 + boxes[i, 10] * pz0
    a2 = boxes[i, 5] * px0 + boxes[i, 8] * py0 + boxes[i, 11] * pz0
    u0 = boxes[i, 3] * ux + boxes[i, 6] * uy + boxes[i, 9] * uz
    u1 = boxes[i, 4] * ux + boxes[i, 7] * uy + boxes[i, 10] * uz
    u2 = boxes[i, 5] * ux + boxes[i, 8] * uy + boxes[i, 11] * uz
    t_lo, t_hi = 0.0, 1.0
    for j in range(8):
        t = _candidate(j, a0, a1, a2, u0, u1, u2, h0, h1, h2)
        if t < 0.0:
            continue
        _f, g = _box_terms(a0, a1, a2, u0, u1, u2, h0, h1, h2, t)
        if g <= 0.0:
            if t > t_lo:
                t_lo = t
        elif t < t_hi:
            t_hi = t
    if t_hi < t_lo:  # f' <= 0 everywhere up to 1: the minimum is at the end
        t_hi = t_lo
    # the piece (t_lo, t_hi): its active faces are fixed; minimise the quadratic
    tm = 0.5 * (t_lo + t_hi)
    num, den = 0.0, 0.0
    for axis in range(3):  # not ``i``: that is the box's row
        a = a0 if axis == 0 else (a1 if axis == 1 else a2)
        u = u0 if axis == 0 else (u1 if axis == 1 else u2)
        h = h0 if axis == 0 else (h1 if axis == 1 else h2)
        x = a + tm * u
        if x > h:
            num += (a - h) * u
            den += u * u
        elif x < -h:
            num += (a + h) * u
            den += u * u
    t = tm if den <= 0.0 else min(max(-num / den, t_lo), t_hi)
    f, _g = _box_terms(a0, a1, a2, u0, u1, u2, h0, h1, h2, t)
    for tc in (t_lo, t_hi):
        fc, _g = _box_terms(a0, a1, a2, u0, u1, u2, h0, h1, h2, tc)
        if fc < f:
            f, t = fc, tc
    n0, n1, n2 = 0.0, 0.0, 0.0
    if f > 1e-24:
        d = math.sqrt(f)
        x0, x1, x2 = a0 + t * u0, a1 + t * u1, a2 + t * u2
        n0 = (x0 - min(max(x0, -h0), h0)) / d
        n1 = (x1 - min(max(x1, -h1), h1)) / d
        n2 = (x2 - min(max(x2, -h2), h2)) / d
    else:
        # inside (or on) the box: the least deep of the candidates, pushed out through the
        # face nearest to it (the depth is an estimate; its sign is exact)
        d, axis, sgn = _inside_depth(a0, a1, a2, u0, u1, u2, h0, h1, h2, t)
        for j in range(8):
            tc = _candidate(j, a0, a1, a2, u0, u1, u2, h0, h1, h2)
            if tc < 0.0:
                continue
            dc, ac, sc = _inside_depth(a0, a1, a2, u0, u1, u2, h0, h1, h2, tc)
            if dc < d:
                d, axis, sgn, t = dc, ac, sc, tc
        d = min(d, 0.0)
        if axis == 0:
            n0 = sgn
        elif axis == 1:
            n1 = sgn
        else:
            n2 = sgn
    px, py, pz = ax + t * ux, ay + t * uy, az + t * uz
    nx = boxes[i, 3] * n0 + boxes[i, 4] * n1 + boxes[i, 5] * n2
    ny = boxes[i, 6] * n0 + boxes[i, 7] * n1 + boxes[i, 8] * n2
    nz = boxes[i, 9] * n0 + boxes[i, 10] * n1 + boxes[i, 11] * n2
    return d, t, px, py, pz, nx, ny, nz


@njit(cache=True)
def capsule_box_bound(ax, ay, az, bx, by, bz, r, boxes, i):
    """A cheap lower bound (m) on the clearance of capsule a-b (radius r) to ``boxes[i]``: the
    gap between the segment's box-frame bounding box and the box, less ``r``."""
    c0, c1, c2 = boxes[i, 0], boxes[i, 1], boxes[i, 2]
    s = 0.0
    for k in range(3):
        ea = boxes[i, 3 + k] * (ax - c0) + boxes[i, 6 + k] * (ay - c1) + boxes[i, 9 + k] * (az - c2)
        eb = boxes[i, 3 + k] * (bx - c0) + boxes[i, 6 + k] * (by - c1) + boxes[i, 9 + k] * (bz - c2)
        h = boxes[i, 12 + k]
        gap = max(min(ea, eb) - h, -h - max(ea, eb), 0.0)
        s += gap * gap
    return math.sqrt(s) - r


@njit(cache=True)
def capsule_box(ax, ay, az, bx, by, bz, r, boxes, i):
    """Signed clearance (m) of capsule a-b (radius r) to the oriented box ``boxes[i]``, with the point of the
    capsule's surface nearest to the box and the direction that increases the clearance:
    ``(clearance, px, py, pz, nx, ny, nz)``, as ``pair_scalar``."""
    d, _t, px, py, pz, nx, ny, nz = segment_box(ax, ay, az, bx, by, bz, boxes, i)
    return d - r, px - r * nx, py - r * ny, pz - r * nz, nx, ny, nz


@njit(cache=True)
def capsule_plane(ax, ay, az, bx, by, bz, r, height):
    """Signed clearance (m) of capsule a-b (radius r) above the plane z = ``height`` (the
    half-space below it is solid), as ``(clearance, px, py, pz, nx, ny, nz)``."""
    if az < bz:
        px, py, pz = ax, ay, az
    elif bz < az:
        px, py, pz = bx, by, bz
    else:
        px, py, pz = 0.5 * (ax + bx), 0.5 * (ay + by), az
    return pz - r - height, px, py, pz - r, 0.0, 0.0, 1.0
