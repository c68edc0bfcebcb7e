"""The one certification kernel: is this configuration, this straight joint motion, free?

Everything the planner judges goes through here: the field loop's steps, the exact finish,
the RRT fallback's edges and shortcuts, the smoothing, the approach line and the timed motion's
check. Coal (``collision.validate``) checks what is returned, independently.

**The model.** A ``World`` is the compiled collision model of one request, in the spirit of
Pinocchio's model/data split: immutable arrays of the arm's link capsules (and the fruit it
holds, if any), the obstacles of three kinds (the caller's scene, the robot's fixed
surroundings, the arm itself) and which pairs are checked. A ``Workspace`` holds the buffers
one evaluation reuses; make one per world (``workspace``) and pass it to every call.

- capsule obstacles (PSE spheres and branch segments, environment capsules): ``obstacles``;
- oriented boxes (crates, the vehicle, the storage box's walls): ``boxes``;
- the mounting plane, a half-space below ``plane[0]`` (``-inf``: none);
- self-collision: ``self_pairs``, the link-capsule pairs the allowed-collision matrix leaves
  enabled.

A bit ``k`` set in ``obstacle_skip[i]`` (``box_skip``, ``plane_skip``) exempts capsule ``k``
from that obstacle: the fruit being picked may touch the gripper, the base column stands on
the plane.

**Slack.** Each pair must keep a margin: ``m`` (the caller's: the field's safety margin, the
fallback's, the smoothing's) for the scene and the surroundings, ``World.self_margin`` for the
arm against itself (its capsules already cover the housings with about 5 mm to spare, and the
wrist holds some pairs 8 mm apart by construction, so a margin meant for foliage cannot apply
there). A pair's *slack* is its clearance less its margin; a configuration is free when every
slack is positive.

**The rule.** Pairs are grouped in *slots*: one per arm capsule for its pairs with obstacles
(the scene and the surroundings, which do not move), one per enabled self pair. Along a straight
joint move ``qa -> qb`` no point of capsule k travels farther than
``B_k = sum_j R[k, j] |qb_j - qa_j|`` (``robot.capsule_reach``: zero for the joints after it),
and, relative to a link ``a`` before it on the chain, no point of link ``b`` travels farther
than the same sum over only the joints between them (the distance between two links depends on
nothing else; this is never more than the sum of the two links' own bounds, and usually far
less: a wrist pair does not feel the shoulder). ``World.slot_weight`` holds each slot's
weights. Every clearance is 1-Lipschitz in that motion, so along the move a slot's slack is at
least ``(s_a + s_b - B_slot) / 2``. A move is **free with margin m** when that is positive for
every slot:

    s_a + s_b > B_slot        (for one obstacle pair: (c_a - m) + (c_b - m) > B_k)

otherwise the midpoint is evaluated and both halves are certified in turn, coarse to fine, up
to ``max_depth`` halvings. The margin holds along the whole motion, not only at the evaluated
configurations.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from app.core.collision.geometry import capsule_box, capsule_box_bound, capsule_plane, segment_pair
from app.core.model.kinematics import forward, to_world

SCENE, ENVIRONMENT, SELF = 0, 1, 2
"""Kinds of obstacle, the index of ``Workspace.kind_min``."""
KIND_NAMES = ("scene", "environment", "self")

OBSTACLE, BOX, PLANE, LINK = 0, 1, 2, 3
"""What ``Workspace.closest[3]`` says the closest pair's other body is: a capsule obstacle, a
box, the mounting plane, or another of the arm's capsules."""

ALL, NEAR, MIN = 0, 1, 2
"""Evaluation modes: every capsule obstacle (rebuilding the near list), only those on the
near list, or the exact minimum with a bounding-sphere broad phase (no contacts recorded)."""

BOX_CAP = 0.1
"""Metres: a box farther than this from a capsule (by a cheap bound) counts as this far. The
capped clearance is still 1-Lipschitz and below the true one, so every certificate stays
sound; only moves longer than ~2 BOX_CAP of travel split once more near boxes. Above the
field's influence distance plus its skin (0.09 m), so the repulsion sees every box it must."""

_QUEUE = 512
"""Pieces a certification may hold at once; a move needing more is refused (never assumed
free)."""

# Workspace.counts slots
C_NEAR, C_CONTACTS, C_EVALS = 0, 1, 2


class World(NamedTuple):
    """The compiled collision model of arm, surroundings and scene (metres, radians)."""

    placement: np.ndarray
    """(n, 4, 4) joint placements (``Chain.placement``)."""
    joint_type: np.ndarray
    axis: np.ndarray
    cap_joint: np.ndarray
    """(k,) joint carrying each capsule (-1: the base)."""
    cap_a: np.ndarray
    cap_b: np.ndarray
    cap_radius: np.ndarray
    reach: np.ndarray
    """(n,) motion bound per joint (``Chain.reach``, grown for a held fruit)."""
    obstacles: np.ndarray
    """(m, 7) capsules ``[ax, ay, az, bx, by, bz, r]``."""
    obstacle_kind: np.ndarray
    obstacle_skip: np.ndarray
    """(m,) int64 bit masks of exempt capsules."""
    boxes: np.ndarray
    """(b, 15) rows ``[cx, cy, cz, R (row-major, box to world), hx, hy, hz]``."""
    box_kind: np.ndarray
    box_skip: np.ndarray
    plane: np.ndarray
    """(1,) height of the mounting plane (``-inf``: none)."""
    plane_skip: np.ndarray
    """(1,) int64 bit mask of the capsules the plane does not apply to."""
    self_pairs: np.ndarray
    """(p, 2) int64 capsule pairs checked against each other."""
    self_margin: np.ndarray
    """(1,) margin (m) self pairs keep, whatever the caller's margin."""
    slot_weight: np.ndarray
    """(k + p, n) motion-bound weights: capsule k's own (rows 0..k-1), then each self pair's
    relative one (module docstring)."""


class Workspace(NamedTuple):
    """Buffers one world's evaluations reuse (never shared between threads)."""

    rot: np.ndarray
    pos: np.ndarray
    ca: np.ndarray
    cb: np.ndarray
    near: np.ndarray
    counts: np.ndarray
    """int64: near-list length, contacts recorded, evaluations made."""
    contacts: np.ndarray
    """(C, 8) rows ``[d, capsule, px, py, pz, nx, ny, nz]``: a point of a capsule's surface
    within the contact distance and the direction that increases its clearance (a self pair
    gives one row per link)."""
    kind_min: np.ndarray
    """(3,) least clearance per kind at the last evaluation."""
    cap_min: np.ndarray
    """(k,) least clearance per capsule at the last evaluation."""
    closest: np.ndarray
    """(4,) int64 ``[kind, capsule, other, body]`` of the least clearance: ``other`` indexes
    the obstacles, the boxes or the arm's capsules as ``body`` (``OBSTACLE``, ``BOX``,
    ``PLANE``, ``LINK``) says."""
    slot_min: np.ndarray
    """(k + p,) least clearance per slot at the last evaluation."""
    queue_t: np.ndarray
    queue_c: np.ndarray
    """(_QUEUE, 2, k + p) slack vectors at the ends of the pieces waiting."""
    queue_d: np.ndarray
    s_mid: np.ndarray
    dq: np.ndarray
    qm: np.ndarray
    omid: np.ndarray
    orad: np.ndarray
    lbs: np.ndarray
    chalf: np.ndarray


def workspace(world: World) -> Workspace:
    """A fresh workspace for ``world``."""
    n, k = len(world.joint_type), len(world.cap_radius)
    m, b, p = len(world.obstacles), len(world.boxes), len(world.self_pairs)
    slots = k + p
    obs = world.obstacles
    omid = 0.5 * (obs[:, 0:3] + obs[:, 3:6]) if m else np.zeros((1, 3))
    orad = (0.5 * np.linalg.norm(obs[:, 3:6] - obs[:, 0:3], axis=1) + obs[:, 6]) if m else np.zeros(1)
    chalf = 0.5 * np.linalg.norm(world.cap_b - world.cap_a, axis=1)
    return Workspace(
        rot=np.empty((n, 3, 3)), pos=np.empty((n, 3)), ca=np.empty((k, 3)), cb=np.empty((k, 3)),
        near=np.zeros(max(m, 1), dtype=np.int64), counts=np.zeros(3, dtype=np.int64),
        contacts=np.empty((k * (m + b + 1) + 2 * p + 1, 8)), kind_min=np.empty(3),
        cap_min=np.empty(k), closest=np.zeros(4, dtype=np.int64), slot_min=np.empty(slots),
        queue_t=np.empty((_QUEUE, 2)), queue_c=np.empty((_QUEUE, 2, slots)),
        queue_d=np.empty(_QUEUE, dtype=np.int64), s_mid=np.empty(slots), dq=np.empty(n),
        qm=np.empty(n),
        omid=np.ascontiguousarray(omid), orad=np.ascontiguousarray(orad),
        lbs=np.empty(max(m, 1)), chalf=np.ascontiguousarray(chalf),
    )


@njit(cache=True)
def motion_bound(reach, dq):
    """Upper bound (m) on how far any robot point moves along the straight joint move dq."""
    s = 0.0
    for j in range(dq.shape[0]):
        s += reach[j] * abs(dq[j])
    return s


@njit(cache=True, inline="always")
def slot_bound(weight, slot, dq):
    """Upper bound (m) on the travel that matters to ``slot`` along the joint move dq."""
    s = 0.0
    for j in range(dq.shape[0]):
        s += weight[slot, j] * abs(dq[j])
    return s


@njit(cache=True, inline="always")
def place(world, ws, q):
    """Forward kinematics: joint frames and every capsule's world end points at ``q``."""
    forward(world.placement, world.joint_type, world.axis, q, ws.rot, ws.pos)
    for k in range(world.cap_joint.shape[0]):
        to_world(ws.rot, ws.pos, world.cap_joint[k], world.cap_a[k], ws.ca[k])
        to_world(ws.rot, ws.pos, world.cap_joint[k], world.cap_b[k], ws.cb[k])


@njit(cache=True, inline="always")
def _broad_phase(world, ws):
    """Near list for ``MIN`` mode: the capsule obstacles that can hold the least clearance.

    With bounding spheres about each link axis and each obstacle, ``lb_o`` (the sphere gap)
    bounds obstacle o's clearance from below and the gap between axis midpoints minus the two
    radii bounds some clearance from above (``ub``); an obstacle with ``lb_o > ub`` cannot be
    the nearest. Exact: the minimum is unchanged."""
    obs = world.obstacles
    ncap = world.cap_radius.shape[0]
    ub = np.inf
    for i in range(obs.shape[0]):
        lb = np.inf
        for k in range(ncap):
            if (world.obstacle_skip[i] >> k) & 1:
                continue
            dx = 0.5 * (ws.ca[k, 0] + ws.cb[k, 0]) - ws.omid[i, 0]
            dy = 0.5 * (ws.ca[k, 1] + ws.cb[k, 1]) - ws.omid[i, 1]
            dz = 0.5 * (ws.ca[k, 2] + ws.cb[k, 2]) - ws.omid[i, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            u = d - world.cap_radius[k] - obs[i, 6]
            if u < ub:
                ub = u
            v = d - ws.chalf[k] - world.cap_radius[k] - ws.orad[i]
            if v < lb:
                lb = v
        ws.lbs[i] = lb
    count = 0
    for i in range(obs.shape[0]):
        if ws.lbs[i] <= ub:
            ws.near[count] = i
            count += 1
    return count


@njit(cache=True, inline="always")
def evaluate(world, ws, q, mode, d_contact, d_contact_self, d_near):
    """Least clearance (m) between the arm and everything it is checked against, at ``q``.

    ``mode``: ``ALL`` visits every capsule obstacle and, with ``d_near >= 0``, rebuilds the
    near list with those within ``d_near``; ``NEAR`` visits only the near list (the caller
    guarantees the others are farther than what it needs); ``MIN`` uses the exact broad phase.
    Boxes, the plane and self pairs are always visited (they are few; a box beyond
    ``BOX_CAP`` counts as that far). Pairs within ``d_contact`` (self pairs: within
    ``d_contact_self``; < 0: none) are recorded in ``ws.contacts`` for the repulsion; per-kind and
    per-capsule minima go to ``ws.kind_min`` and ``ws.cap_min``, the closest pair to
    ``ws.closest``. ``inf`` when nothing is checked.
    """
    # Hot loop hygiene: the workspace's arrays are bound to locals once and the per-pair
    # bookkeeping is written out here, not in helpers: a call that takes the workspace
    # tuple (or several of its arrays) costs a reference count per array, more than the
    # distance it records.
    ws.counts[C_EVALS] += 1
    place(world, ws, q)
    ncap = world.cap_radius.shape[0]
    ca, cb, rad = ws.ca, ws.cb, world.cap_radius
    obs, boxes = world.obstacles, world.boxes
    slot_min, cap_min, contacts = ws.slot_min, ws.cap_min, ws.contacts
    for k in range(slot_min.shape[0]):
        slot_min[k] = np.inf
    kind_scene, kind_env, kind_self = np.inf, np.inf, np.inf
    best, b_kind, b_k, b_other, b_body = np.inf, 0, 0, 0, OBSTACLE
    nc = 0

    # capsule obstacles
    if mode == ALL:
        count = obs.shape[0]
    elif mode == NEAR:
        count = ws.counts[C_NEAR]
    else:
        count = _broad_phase(world, ws)
    near = ws.near
    n_near = 0
    for ii in range(count):
        i = ii if mode == ALL else near[ii]
        skip = world.obstacle_skip[i]
        scene = world.obstacle_kind[i] == SCENE
        omin = np.inf
        for k in range(ncap):
            if (skip >> k) & 1:
                continue
            dist, px, py, pz, qx, qy, qz, nx, ny, nz = segment_pair(
                ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2],
                obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5])
            d = dist - rad[k] - obs[i, 6]
            if d < slot_min[k]:
                slot_min[k] = d
            if d < omin:
                omin = d
            if d < best:
                best, b_kind, b_k, b_other, b_body = d, (SCENE if scene else ENVIRONMENT), k, i, OBSTACLE
            if d <= d_contact:
                r = rad[k]
                contacts[nc, 0], contacts[nc, 1] = d, k
                contacts[nc, 2], contacts[nc, 3], contacts[nc, 4] = px - r * nx, py - r * ny, pz - r * nz
                contacts[nc, 5], contacts[nc, 6], contacts[nc, 7] = nx, ny, nz
                nc += 1
        if scene:
            if omin < kind_scene:
                kind_scene = omin
        elif omin < kind_env:
            kind_env = omin
        if mode == ALL and d_near >= 0.0 and omin <= d_near:
            near[n_near] = i
            n_near += 1
    if mode == ALL and d_near >= 0.0:
        ws.counts[C_NEAR] = n_near

    # boxes
    for i in range(boxes.shape[0]):
        skip = world.box_skip[i]
        scene = world.box_kind[i] == SCENE
        for k in range(ncap):
            if (skip >> k) & 1:
                continue
            if capsule_box_bound(ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2],
                                 rad[k], boxes, i) > BOX_CAP:
                d = BOX_CAP
            else:
                d, px, py, pz, nx, ny, nz = capsule_box(
                    ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2], rad[k], boxes, i)
                if d <= d_contact:
                    contacts[nc, 0], contacts[nc, 1] = d, k
                    contacts[nc, 2], contacts[nc, 3], contacts[nc, 4] = px, py, pz
                    contacts[nc, 5], contacts[nc, 6], contacts[nc, 7] = nx, ny, nz
                    nc += 1
            if d < slot_min[k]:
                slot_min[k] = d
            if d < best:
                best, b_kind, b_k, b_other, b_body = d, (SCENE if scene else ENVIRONMENT), k, i, BOX
            if scene:
                if d < kind_scene:
                    kind_scene = d
            elif d < kind_env:
                kind_env = d

    # the mounting plane
    height = world.plane[0]
    if height > -np.inf:
        skip = world.plane_skip[0]
        for k in range(ncap):
            if (skip >> k) & 1:
                continue
            d, px, py, pz, nx, ny, nz = capsule_plane(
                ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2], rad[k], height)
            if d < slot_min[k]:
                slot_min[k] = d
            if d < kind_env:
                kind_env = d
            if d < best:
                best, b_kind, b_k, b_other, b_body = d, ENVIRONMENT, k, 0, PLANE
            if d <= d_contact:
                contacts[nc, 0], contacts[nc, 1] = d, k
                contacts[nc, 2], contacts[nc, 3], contacts[nc, 4] = px, py, pz
                contacts[nc, 5], contacts[nc, 6], contacts[nc, 7] = nx, ny, nz
                nc += 1

    # per capsule: its obstacle slot so far, then its self pairs
    for k in range(ncap):
        cap_min[k] = slot_min[k]

    # the arm against itself
    pairs = world.self_pairs
    for p in range(pairs.shape[0]):
        k1, k2 = pairs[p, 0], pairs[p, 1]
        dist, px, py, pz, qx, qy, qz, nx, ny, nz = segment_pair(
            ca[k1, 0], ca[k1, 1], ca[k1, 2], cb[k1, 0], cb[k1, 1], cb[k1, 2],
            ca[k2, 0], ca[k2, 1], ca[k2, 2], cb[k2, 0], cb[k2, 1], cb[k2, 2])
        r1, r2 = rad[k1], rad[k2]
        d = dist - r1 - r2
        slot_min[ncap + p] = d
        if d < best:
            best, b_kind, b_k, b_other, b_body = d, SELF, k1, k2, LINK
        if d < kind_self:
            kind_self = d
        if d < cap_min[k1]:
            cap_min[k1] = d
        if d < cap_min[k2]:
            cap_min[k2] = d
        if d <= d_contact_self:
            contacts[nc, 0], contacts[nc, 1] = d, k1
            contacts[nc, 2], contacts[nc, 3], contacts[nc, 4] = px - r1 * nx, py - r1 * ny, pz - r1 * nz
            contacts[nc, 5], contacts[nc, 6], contacts[nc, 7] = nx, ny, nz
            contacts[nc + 1, 0], contacts[nc + 1, 1] = d, k2
            contacts[nc + 1, 2], contacts[nc + 1, 3], contacts[nc + 1, 4] = \
                qx + r2 * nx, qy + r2 * ny, qz + r2 * nz
            contacts[nc + 1, 5], contacts[nc + 1, 6], contacts[nc + 1, 7] = -nx, -ny, -nz
            nc += 2
    ws.counts[C_CONTACTS] = nc
    ws.kind_min[SCENE], ws.kind_min[ENVIRONMENT], ws.kind_min[SELF] = kind_scene, kind_env, kind_self
    ws.closest[0], ws.closest[1], ws.closest[2], ws.closest[3] = b_kind, b_k, b_other, b_body
    return best


@njit(cache=True, inline="always")
def clearance(world, ws, q):
    """Least clearance (m) at ``q`` over every checked pair (exact; ``inf``: nothing checked)."""
    return evaluate(world, ws, q, MIN, -1.0, -1.0, -1.0)


@njit(cache=True, inline="always")
def slacks_of(world, ws, margin, cap, out):
    """Each slot's slack (m) at the last evaluation into ``out``; the least of them.

    Capsule slots keep ``margin`` from obstacles (their clearance first capped at ``cap``:
    what the caller knows, e.g. d_0 behind a near list), self slots ``world.self_margin``."""
    ncap = world.cap_radius.shape[0]
    least = np.inf
    for k in range(out.shape[0]):
        if k < ncap:
            v = min(ws.slot_min[k], cap) - margin
        else:
            v = ws.slot_min[k] - world.self_margin[0]
        out[k] = v
        if v < least:
            least = v
    return least


@njit(cache=True, inline="always")
def slacks(world, ws, q, margin, out):
    """Evaluate ``q`` exactly and write each slot's slack (m) to ``out``; the least of them
    (positive: every pair keeps its margin)."""
    evaluate(world, ws, q, MIN, -1.0, -1.0, -1.0)
    return slacks_of(world, ws, margin, np.inf, out)


@njit(cache=True, inline="always")
def piece_bound(world, sa, sb, dq):
    """The least over slots of ``(s_a + s_b - B_slot) / 2``: a lower bound (m) on every
    pair's slack along the move dq whose ends have slack vectors ``sa``, ``sb``."""
    low = np.inf
    for k in range(sa.shape[0]):
        v = 0.5 * (sa[k] + sb[k] - slot_bound(world.slot_weight, k, dq))
        if v < low:
            low = v
    return low


@njit(cache=True)
def certify(world, ws, qa, sa, qb, sb, margin, max_depth):
    """Certified lower bound (m) on every pair's slack along the straight move ``qa -> qb``,
    or ``-inf`` when the move is not free with ``margin`` (see the module docstring).

    ``sa``, ``sb``: the slot slack vectors at the ends (``slacks`` with the same margin), often
    known already. Pieces are taken coarse to fine (a FIFO queue), so a blocked move is refused
    after few evaluations; a move that needs more than ``max_depth`` halvings or ``_QUEUE``
    pieces at once is refused.
    """
    slots = sa.shape[0]
    for k in range(slots):
        if not (sa[k] > 0.0 and sb[k] > 0.0):
            return -np.inf
    n = qa.shape[0]
    qt, qc, qd, dq, qm, sm = ws.queue_t, ws.queue_c, ws.queue_d, ws.dq, ws.qm, ws.s_mid
    qt[0, 0], qt[0, 1] = 0.0, 1.0
    for k in range(slots):
        qc[0, 0, k], qc[0, 1, k] = sa[k], sb[k]
    qd[0] = 0
    head, size = 0, 1
    lowest = np.inf
    while size > 0:
        h = head
        head = (head + 1) % _QUEUE
        size -= 1
        t0, t1 = qt[h, 0], qt[h, 1]
        depth = qd[h]
        for j in range(n):
            dq[j] = (t1 - t0) * (qb[j] - qa[j])
        lb = piece_bound(world, qc[h, 0], qc[h, 1], dq)
        if lb > 0.0:
            if lb < lowest:
                lowest = lb
            continue
        if depth >= max_depth or size + 2 > _QUEUE:
            return -np.inf
        tm = 0.5 * (t0 + t1)
        for j in range(n):
            qm[j] = qa[j] + tm * (qb[j] - qa[j])
        if not slacks(world, ws, qm, margin, sm) > 0.0:
            return -np.inf
        # both halves to the back of the queue (coarse to fine); the first half is written
        # first, since the second may reuse the popped piece's place
        ta = (head + size) % _QUEUE
        qt[ta, 0], qt[ta, 1] = t0, tm
        qd[ta] = depth + 1
        for k in range(slots):
            qc[ta, 0, k] = qc[h, 0, k]
            qc[ta, 1, k] = sm[k]
        tb = (ta + 1) % _QUEUE
        qt[tb, 0], qt[tb, 1] = tm, t1
        qd[tb] = depth + 1
        for k in range(slots):
            qc[tb, 1, k] = qc[h, 1, k]
            qc[tb, 0, k] = sm[k]
        size += 2
    return lowest


@njit(cache=True)
def certify_path(world, ws, path, margin, max_depth, out):
    """Slot slacks of every vertex of ``path`` into ``out`` (W, slots); the index of the first
    vertex or segment that is not free with ``margin`` (vertex k: 2k, segment k-k+1: 2k+1),
    -1 if none."""
    for i in range(path.shape[0]):
        if not slacks(world, ws, path[i], margin, out[i]) > 0.0:
            return 2 * i
    for i in range(path.shape[0] - 1):
        if certify(world, ws, path[i], out[i], path[i + 1], out[i + 1], margin,
                   max_depth) == -np.inf:
            return 2 * i + 1
    return -1


def n_slots(world: World) -> int:
    """How many slots (slack entries) a configuration of ``world`` has."""
    return len(world.cap_radius) + len(world.self_pairs)
