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

**Lever arms.** ``R[k, j]`` is the farthest capsule k's points can ever be from joint j's
axis; at a given configuration they are usually much nearer (a folded arm, a wrist turned
towards the base). A point p moves at ``|p'| <= sum_j r_j |qd_j|``, r_j its distance from axis
j, and that distance changes only with the joints after j (the joints before move p and the
axis together, joint j turns p about it), by at most ``E_j = sum_{i>j} R[k, i] |dq_i|`` over
the move. So along a piece whose ends have lever arms ``r_j(a)``, ``r_j(b)`` (``axis_radii``:
the larger of the capsule's two axis ends, distance to a line being convex along a segment),
``r_j <= min(R[k, j], (r_j(a) + r_j(b) + E_j) / 2)`` everywhere on it, and that replaces
``R[k, j]`` in ``B_k`` (``piece_bound_radii``; a self pair's slot takes its later link's arms,
over the joints between the two). The ends' arms cost a placement each, no distance; a move
whose whole-arm bound already passes never computes them. On random moves of the EC63 the
bound is about half the weights' on the wrist and the gripper (``tests/core/collision/
test_certify.py``); over the paper scene and 20 hard canopies the evaluations went 27 %
down (``docs/planner.md``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.core import types
from numba.extending import intrinsic

from app.core.collision.geometry import capsule_box, capsule_box_bound, capsule_plane, segment_pair
from app.core.model.robot import REVOLUTE

SCENE, ENVIRONMENT, SELF = 0, 1, 2
"""Kinds of obstacle, the index of ``Workspace.kind_min``."""
KIND_NAMES = ("scene", "environment", "self")

OBSTACLE, BOX, PLANE, LINK = 0, 1, 2, 3
"""What ``Workspace.closest[3]`` says the closest pair's other body is: a capsule obstacle, a
box, the mounting plane, or another of the arm's capsules."""

ALL, NEAR, MIN, FIRST = 0, 1, 2, 3
"""Evaluation modes: every capsule obstacle (rebuilding the near list), only those on the
near list, the exact minimum with a bounding-sphere broad phase (no contacts recorded), or
``MIN`` that stops at the first pair within its margin (``free_slacks``)."""

BOX_CAP = 0.1
"""Metres: a box farther than this from a capsule (by a cheap bound) counts as this far. The
capped clearance is still 1-Lipschitz and below the true one, so every certificate stays
sound; only moves longer than ~2 BOX_CAP of travel split once more near boxes. Above the
field's influence distance plus its skin (0.09 m), so the repulsion sees every box it must."""

_QUEUE = 512
"""Pieces a certification may hold at once; a move needing more is refused (never assumed
free)."""

# Workspace.counts slots
C_NEAR, C_CONTACTS, C_EVALS, C_NEAR_BOX = 0, 1, 2, 3

SELF_SKIN = 0.02
"""Metres: in ``NEAR`` mode a self pair whose clearance, by the motion bound from where it was
last computed, stays above the self-contact distance plus this is not computed again (its
lower bound stands for it). Twice it exceeds the relative travel of one field step (under
0.015 m for a 0.01 rad step of the EC63), so a step the exact clearance would certify is
never refused for it."""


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
    """int64: near-list length, contacts recorded, evaluations made, box near-list length."""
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
    cap_ub: np.ndarray
    """(k, 2) scratch of ``MIN`` mode's broad phase: an upper bound (m) on each capsule's least
    clearance to the scene's capsule obstacles (column 0) and the surroundings' (1)."""
    pair_lb: np.ndarray
    """(k, m) scratch of ``MIN`` mode's broad phase: a lower bound (m) on each capsule's
    clearance to each capsule obstacle."""
    chalf: np.ndarray
    """(k,) half length (m) of each capsule's axis."""
    near_min: np.ndarray
    """Capsule obstacles ``MIN`` mode's broad phase keeps (apart from ``near``, so an exact
    evaluation between two of the loop's never spoils its near list)."""
    near_box: np.ndarray
    """Box indices on the near list (``NEAR`` mode), ``counts[C_NEAR_BOX]`` of them."""
    q_ref: np.ndarray
    """(n,) where the near lists were last built (``evaluate``)."""
    self_ref: np.ndarray
    """(p,) each self pair's clearance (m) at ``q_ref`` (-inf: not built yet)."""
    queue_r: np.ndarray
    """(_QUEUE, 2, k, n) lever arms (``axis_radii``) at the ends of the pieces waiting."""
    r_mid: np.ndarray
    """(k, n) lever arms at the last midpoint evaluated."""
    slot_cap: np.ndarray
    """(k + p,) int64: the capsule whose motion each slot's weights bound (its own for a
    capsule slot; for a self pair the later link on the chain, which moves relative to the
    other)."""


def workspace(world: World) -> Workspace:
    """A fresh workspace for ``world``."""
    n, k = len(world.joint_type), len(world.cap_radius)
    m, b, p = len(world.obstacles), len(world.boxes), len(world.self_pairs)
    slots = k + p
    omid, orad = np.zeros((max(m, 1), 3)), np.zeros(max(m, 1))
    chalf, slot_cap = np.empty(k), np.empty(slots, dtype=np.int64)
    # one compiled pass: as numpy expressions these four cost ~40 us of a workspace's ~110
    _workspace_geometry(world.obstacles, world.cap_a, world.cap_b, world.cap_joint,
                        world.self_pairs, omid, orad, chalf, slot_cap)
    return Workspace(
        rot=np.empty((n, 3, 3)), pos=np.empty((n, 3)), ca=np.empty((k, 3)), cb=np.empty((k, 3)),
        near=np.zeros(max(m, 1), dtype=np.int64), counts=np.zeros(4, dtype=np.int64),
        contacts=np.empty((k * (m + b + 1) + 2 * p + 1, 8)), kind_min=np.empty(3),
        cap_min=np.empty(k), closest=np.zeros(4, dtype=np.int64), slot_min=np.empty(slots),
        queue_t=np.empty((_QUEUE, 2)), queue_c=np.empty((_QUEUE, 2, slots)),
        queue_d=np.empty(_QUEUE, dtype=np.int64), s_mid=np.empty(slots), dq=np.empty(n),
        qm=np.empty(n), omid=omid, orad=orad,
        cap_ub=np.empty((max(k, 1), 2)), pair_lb=np.empty((max(k, 1), max(m, 1))),
        chalf=chalf,
        near_min=np.zeros(max(m, 1), dtype=np.int64),
        near_box=np.zeros(max(b, 1), dtype=np.int64), q_ref=np.zeros(n),
        self_ref=np.full(max(p, 1), -np.inf),  # nothing skipped before a rebuild
        queue_r=np.empty((_QUEUE, 2, max(k, 1), n)), r_mid=np.empty((max(k, 1), n)),
        slot_cap=slot_cap,
    )


@njit(cache=True)
def _workspace_geometry(obstacles, cap_a, cap_b, cap_joint, self_pairs, omid, orad, chalf,
                        slot_cap):
    """What a workspace derives from its world: each capsule obstacle's middle and bounding
    radius (m), each arm capsule's half length (m), and ``Workspace.slot_cap`` (capsule k for
    slot k, then each self pair's later link)."""
    for i in range(obstacles.shape[0]):
        d = 0.0
        for j in range(3):
            omid[i, j] = 0.5 * (obstacles[i, j] + obstacles[i, 3 + j])
            d += (obstacles[i, 3 + j] - obstacles[i, j]) ** 2
        orad[i] = 0.5 * math.sqrt(d) + obstacles[i, 6]
    k = cap_a.shape[0]
    for c in range(k):
        d = 0.0
        for j in range(3):
            d += (cap_b[c, j] - cap_a[c, j]) ** 2
        chalf[c] = 0.5 * math.sqrt(d)
        slot_cap[c] = c
    for q in range(self_pairs.shape[0]):
        a, b = self_pairs[q, 0], self_pairs[q, 1]
        slot_cap[k + q] = b if cap_joint[b] >= cap_joint[a] else a


@intrinsic
def borrowed(typingctx, arr):
    """``arr`` without its reference count: the same data, shape and strides, no owner.

    For the compiled loops that evaluate thousands of times (``loop.run``): numba counts a
    reference (an atomic add, later its subtraction) for every array argument of every
    compiled call, which for ``evaluate_arrays``' 37 arrays was a third of a field-loop
    iteration (perf: NRT_incref/decref). A borrowed array's count is skipped (its owner is
    null). Only for arrays the caller keeps alive for as long as the borrowed view is used,
    and never returned or stored: ``loop.run`` and ``evaluate`` borrow the world's and the
    workspace's arrays, which arrive from Python as arguments and so are owned by the Python
    objects until the compiled call returns (never build a World inside compiled code)."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, args[0])
        out = context.make_array(sig.return_type)(context, builder)
        context.populate_array(out, data=src.data, shape=src.shape, strides=src.strides,
                               itemsize=src.itemsize, meminfo=None, parent=None)
        return out._getvalue()

    return arr(arr), codegen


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


@njit(cache=True)
def _frames(placement, joint_type, axis, q, rot, pos):
    """``kinematics.forward`` without its per-call buffers: each frame is composed from the
    previous one as it sits in ``rot``/``pos`` (scalars only, no allocation, no view), so the
    once-per-evaluation kinematics costs the arithmetic alone. Tested against ``forward``."""
    for j in range(q.shape[0]):
        if j == 0:
            p00, p01, p02, p10, p11, p12, p20, p21, p22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
            t0, t1, t2 = 0.0, 0.0, 0.0
        else:
            p00, p01, p02 = rot[j - 1, 0, 0], rot[j - 1, 0, 1], rot[j - 1, 0, 2]
            p10, p11, p12 = rot[j - 1, 1, 0], rot[j - 1, 1, 1], rot[j - 1, 1, 2]
            p20, p21, p22 = rot[j - 1, 2, 0], rot[j - 1, 2, 1], rot[j - 1, 2, 2]
            t0, t1, t2 = pos[j - 1, 0], pos[j - 1, 1], pos[j - 1, 2]
        mx, my, mz = placement[j, 0, 3], placement[j, 1, 3], placement[j, 2, 3]
        ox = t0 + p00 * mx + p01 * my + p02 * mz
        oy = t1 + p10 * mx + p11 * my + p12 * mz
        oz = t2 + p20 * mx + p21 * my + p22 * mz
        # m = parent rotation @ placement rotation
        m00 = p00 * placement[j, 0, 0] + p01 * placement[j, 1, 0] + p02 * placement[j, 2, 0]
        m01 = p00 * placement[j, 0, 1] + p01 * placement[j, 1, 1] + p02 * placement[j, 2, 1]
        m02 = p00 * placement[j, 0, 2] + p01 * placement[j, 1, 2] + p02 * placement[j, 2, 2]
        m10 = p10 * placement[j, 0, 0] + p11 * placement[j, 1, 0] + p12 * placement[j, 2, 0]
        m11 = p10 * placement[j, 0, 1] + p11 * placement[j, 1, 1] + p12 * placement[j, 2, 1]
        m12 = p10 * placement[j, 0, 2] + p11 * placement[j, 1, 2] + p12 * placement[j, 2, 2]
        m20 = p20 * placement[j, 0, 0] + p21 * placement[j, 1, 0] + p22 * placement[j, 2, 0]
        m21 = p20 * placement[j, 0, 1] + p21 * placement[j, 1, 1] + p22 * placement[j, 2, 1]
        m22 = p20 * placement[j, 0, 2] + p21 * placement[j, 1, 2] + p22 * placement[j, 2, 2]
        ux, uy, uz = axis[j, 0], axis[j, 1], axis[j, 2]
        if joint_type[j] == REVOLUTE:
            # Rodrigues: m @ (c I + s [u]x + (1 - c) u u^T), as kinematics.forward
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
            rot[j, 0, 0] = m00 * r00 + m01 * r10 + m02 * r20
            rot[j, 0, 1] = m00 * r01 + m01 * r11 + m02 * r21
            rot[j, 0, 2] = m00 * r02 + m01 * r12 + m02 * r22
            rot[j, 1, 0] = m10 * r00 + m11 * r10 + m12 * r20
            rot[j, 1, 1] = m10 * r01 + m11 * r11 + m12 * r21
            rot[j, 1, 2] = m10 * r02 + m11 * r12 + m12 * r22
            rot[j, 2, 0] = m20 * r00 + m21 * r10 + m22 * r20
            rot[j, 2, 1] = m20 * r01 + m21 * r11 + m22 * r21
            rot[j, 2, 2] = m20 * r02 + m21 * r12 + m22 * r22
        else:
            ox += q[j] * (m00 * ux + m01 * uy + m02 * uz)
            oy += q[j] * (m10 * ux + m11 * uy + m12 * uz)
            oz += q[j] * (m20 * ux + m21 * uy + m22 * uz)
            rot[j, 0, 0], rot[j, 0, 1], rot[j, 0, 2] = m00, m01, m02
            rot[j, 1, 0], rot[j, 1, 1], rot[j, 1, 2] = m10, m11, m12
            rot[j, 2, 0], rot[j, 2, 1], rot[j, 2, 2] = m20, m21, m22
        pos[j, 0], pos[j, 1], pos[j, 2] = ox, oy, oz


@njit(cache=True)
def _capsule_ends(rot, pos, cap_joint, cap_a, cap_b, ca, cb):
    """Every capsule's world end points from the joint frames (``to_world`` in scalars)."""
    for k in range(cap_joint.shape[0]):
        j = cap_joint[k]
        if j < 0:
            for a in range(3):
                ca[k, a] = cap_a[k, a]
                cb[k, a] = cap_b[k, a]
            continue
        ax, ay, az = cap_a[k, 0], cap_a[k, 1], cap_a[k, 2]
        bx, by, bz = cap_b[k, 0], cap_b[k, 1], cap_b[k, 2]
        for a in range(3):
            r0, r1, r2 = rot[j, a, 0], rot[j, a, 1], rot[j, a, 2]
            ca[k, a] = pos[j, a] + r0 * ax + r1 * ay + r2 * az
            cb[k, a] = pos[j, a] + r0 * bx + r1 * by + r2 * bz


@njit(cache=True, inline="always")
def place(world, ws, q):
    """Forward kinematics: joint frames and every capsule's world end points at ``q``."""
    _frames(world.placement, world.joint_type, world.axis, q, ws.rot, ws.pos)
    _capsule_ends(ws.rot, ws.pos, world.cap_joint, world.cap_a, world.cap_b, ws.ca, ws.cb)


@njit(cache=True, inline="always")
def _broad_phase(ca, cb, rad, obs, skips, kinds, omid, orad, chalf, cap_ub, pair_lb, near,
                 stop_at):
    """Near list for ``MIN`` mode into ``near`` (``Workspace.near_min``, never the loop's near
    list, which NEAR mode relies on): the capsule obstacles that can hold some capsule's least
    clearance; ``pair_lb[k, i]`` and ``cap_ub[k]`` for the evaluation's test per pair.

    With bounding spheres about each link axis and each obstacle, the gap between axis
    midpoints less the two radii bounds a pair's clearance from above, and its least over the
    obstacles of one kind, ``cap_ub[k, kind]``, capsule k's least clearance to that kind; the
    gap between the bounding spheres, ``pair_lb[k, i]``, bounds the pair's clearance from
    below. A pair with ``pair_lb[k, i] > cap_ub[k, kind_i]`` cannot be capsule k's nearest of
    its kind, and an obstacle with no other pair is left out. Per kind, so that the per-kind
    minima (``Workspace.kind_min``) are exact as well as the slots (the timed motion's report
    reads them so): the scene's and the surroundings' capsules are kept apart, and the
    surroundings have one or two. Exact per slot, not only for the least clearance: each capsule's slot
    slack is what the certification's rule adds its travel bound to, and a slot that left out
    an obstacle nearer to its capsule than the others would overstate it (a bound on the least
    of all clearances alone, the broad phase before, let a wrist's slot read up to 12 cm too
    much while the base held the minimum).

    The upper bound also proves a contact: a pair whose bound is within ``stop_at`` (m;
    ``-inf``: never) is at least that close, and the phase returns -1 at once (``FIRST``)."""
    ncap = rad.shape[0]
    for k in range(ncap):
        cap_ub[k, 0] = np.inf
        cap_ub[k, 1] = np.inf
    for i in range(obs.shape[0]):
        skip = skips[i]
        c = 0 if kinds[i] == SCENE else 1
        for k in range(ncap):
            if (skip >> k) & 1:
                continue
            dx = 0.5 * (ca[k, 0] + cb[k, 0]) - omid[i, 0]
            dy = 0.5 * (ca[k, 1] + cb[k, 1]) - omid[i, 1]
            dz = 0.5 * (ca[k, 2] + cb[k, 2]) - omid[i, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz) - rad[k]
            if d - obs[i, 6] <= stop_at:
                return -1
            if d - obs[i, 6] < cap_ub[k, c]:
                cap_ub[k, c] = d - obs[i, 6]
            pair_lb[k, i] = d - chalf[k] - orad[i]
    count = 0
    for i in range(obs.shape[0]):
        skip = skips[i]
        c = 0 if kinds[i] == SCENE else 1
        for k in range(ncap):
            if not (skip >> k) & 1 and pair_lb[k, i] <= cap_ub[k, c]:
                near[count] = i
                count += 1
                break
    return count


@njit(cache=True, inline="always")
def evaluate(world, ws, q, mode, d_contact, d_contact_self, d_near):
    """Least clearance (m) between the arm and everything it is checked against, at ``q``.

    ``mode``: ``ALL`` visits every capsule obstacle, box and self pair and, with
    ``d_near >= 0``, rebuilds the near lists: the capsule obstacles and boxes within
    ``d_near``, and each self pair's clearance with ``q`` as the reference (``ws.q_ref``);
    ``NEAR`` visits only the near lists (the caller guarantees the others are farther than what
    it needs: the field loop moves less than ``d_near - d_0`` from the reference before it
    rebuilds them) and, for each self pair, first bounds its clearance from below by its
    reference clearance less its travel since (``slot_weight``: the one motion bound); a pair
    whose bound exceeds ``d_contact_self + SELF_SKIN`` is not computed and counts as that bound
    (a lower bound, so every certificate made of it stays sound; nor can it repel). ``MIN``
    computes every slot and the least clearance exactly, leaving out the capsule-obstacle
    pairs that its broad phase shows cannot be their capsule's nearest of their kind (so the
    per-kind minima ``ws.kind_min`` are exact too). ``FIRST`` is ``MIN`` that returns
    ``-inf`` at the first pair within ``d_contact`` (self pairs: ``d_contact_self``), the
    margins of a free configuration: a configuration that is not free costs only the pairs
    visited until then, and one that is comes out exactly as ``MIN`` (``free_slacks``). The
    plane is
    always visited; a box beyond ``BOX_CAP`` counts as that far. Pairs within ``d_contact``
    (self pairs: within ``d_contact_self``; < 0: none) are recorded in ``ws.contacts`` for the
    repulsion; per-kind and per-capsule minima go to ``ws.kind_min`` and ``ws.cap_min``, the
    closest pair to ``ws.closest``. ``inf`` when nothing is checked.
    """
    # borrowed (no reference counts: see ``borrowed``). Sound because a World and a Workspace
    # are only ever made in Python (``collision_model``, ``workspace``) and reach compiled code
    # as arguments, so their Python objects own the arrays for the whole call
    b = borrowed
    return evaluate_arrays(
        b(world.placement), b(world.joint_type), b(world.axis), b(world.cap_joint),
        b(world.cap_a), b(world.cap_b), b(world.cap_radius), b(world.obstacles),
        b(world.obstacle_kind), b(world.obstacle_skip), b(world.boxes), b(world.box_kind),
        b(world.box_skip), b(world.plane), b(world.plane_skip), b(world.self_pairs),
        b(world.slot_weight),
        b(ws.rot), b(ws.pos), b(ws.ca), b(ws.cb), b(ws.counts), b(ws.near), b(ws.near_box),
        b(ws.near_min), b(ws.slot_min), b(ws.cap_min), b(ws.contacts), b(ws.q_ref),
        b(ws.self_ref), b(ws.kind_min), b(ws.closest), b(ws.omid), b(ws.orad), b(ws.cap_ub),
        b(ws.pair_lb), b(ws.chalf),
        # ``mode`` as a plain int64: the constants ``ALL``/``MIN`` passed from compiled code
        # are literals to numba, and each literal compiled evaluate_arrays anew (~8 s each)
        q, np.int64(mode), d_contact, d_contact_self, d_near)


@njit(cache=True)
def evaluate_arrays(placement, joint_type, axis, cap_joint, cap_a, cap_b, rad, obs, obs_kind,
                    obs_skip, boxes, box_kind, box_skip, plane, plane_skip, pairs, weight,
                    rot, pos, ca, cb, counts, near, near_box, near_min, slot_min, cap_min,
                    contacts, q_ref, self_ref, kind_min, closest, omid, orad, cap_ub, pair_lb,
                    chalf, q, mode, d_contact, d_contact_self, d_near):
    """``evaluate`` on the world's and the workspace's arrays, passed one by one (in the
    order ``evaluate`` passes them).

    Why positional: every read of a named tuple's field inside compiled code costs a
    reference count (an atomic add and, later, its subtraction), and handing a named tuple to
    an inlined helper counts every one of its arrays again. With World and Workspace read at
    each evaluation that was half of a field-loop iteration (perf: NRT_incref/decref). Array
    arguments of a compiled call cost nothing per use, so the loops that evaluate many times
    (``loop.run``, ``certify``) unpack the tuples once and call this."""
    height, plane_skip0 = plane[0], plane_skip[0]
    counts[C_EVALS] += 1
    _frames(placement, joint_type, axis, q, rot, pos)
    _capsule_ends(rot, pos, cap_joint, cap_a, cap_b, ca, cb)
    ncap = rad.shape[0]
    n = q.shape[0]
    for k in range(slot_min.shape[0]):
        slot_min[k] = np.inf
    kind_scene, kind_env, kind_self = np.inf, np.inf, np.inf
    best, b_kind, b_k, b_other, b_body = np.inf, 0, 0, 0, OBSTACLE
    nc = 0
    rebuild = mode == ALL and d_near >= 0.0
    stop = mode == FIRST  # return -inf at the first pair within its margin

    # capsule obstacles
    if mode == ALL:
        count = obs.shape[0]
    elif mode == NEAR:
        count = counts[C_NEAR]
    else:
        stop_at = d_contact if stop else -np.inf
        count = _broad_phase(ca, cb, rad, obs, obs_skip, obs_kind, omid, orad, chalf, cap_ub,
                             pair_lb, near_min, stop_at)
        if count < 0:
            return -np.inf
    n_near = 0
    exact = mode == MIN or stop
    for ii in range(count):
        i = ii if mode == ALL else (near[ii] if mode == NEAR else near_min[ii])
        skip = obs_skip[i]
        scene = obs_kind[i] == SCENE
        c = 0 if scene else 1
        omin = np.inf
        for k in range(ncap):
            if (skip >> k) & 1:
                continue
            if exact and pair_lb[k, i] > cap_ub[k, c]:
                # the broad phase's test per pair: one that cannot be capsule k's nearest of
                # its kind is not computed (nor can it be the least of all, nor a contact: MIN
                # records none)
                continue
            dist, px, py, pz, qx, qy, qz, nx, ny, nz = segment_pair(
                ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2],
                obs[i, 0], obs[i, 1], obs[i, 2], obs[i, 3], obs[i, 4], obs[i, 5])
            d = dist - rad[k] - obs[i, 6]
            if stop and d <= d_contact:
                return -np.inf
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
        if rebuild and omin <= d_near:
            near[n_near] = i
            n_near += 1
    if rebuild:
        counts[C_NEAR] = n_near

    # boxes
    count = counts[C_NEAR_BOX] if mode == NEAR else boxes.shape[0]
    n_near = 0
    for ii in range(count):
        i = near_box[ii] if mode == NEAR else ii
        skip = box_skip[i]
        scene = box_kind[i] == SCENE
        bmin = np.inf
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
            if stop and d <= d_contact:
                return -np.inf  # (FIRST records nothing: a contact row written just now is unread)
            if d < slot_min[k]:
                slot_min[k] = d
            if d < bmin:
                bmin = d
            if d < best:
                best, b_kind, b_k, b_other, b_body = d, (SCENE if scene else ENVIRONMENT), k, i, BOX
        if scene:
            if bmin < kind_scene:
                kind_scene = bmin
        elif bmin < kind_env:
            kind_env = bmin
        if rebuild and bmin <= d_near:
            near_box[n_near] = i
            n_near += 1
    if rebuild:
        counts[C_NEAR_BOX] = n_near

    # the mounting plane
    if height > -np.inf:
        for k in range(ncap):
            if (plane_skip0 >> k) & 1:
                continue
            d, px, py, pz, nx, ny, nz = capsule_plane(
                ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2], rad[k], height)
            if stop and d <= d_contact:
                return -np.inf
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
    if rebuild:
        for j in range(n):
            q_ref[j] = q[j]
    skip_above = max(d_contact_self, 0.0) + SELF_SKIN
    for p in range(pairs.shape[0]):
        k1, k2 = pairs[p, 0], pairs[p, 1]
        r1, r2 = rad[k1], rad[k2]
        if mode == NEAR:
            lb = self_ref[p]
            for j in range(n):
                lb -= weight[ncap + p, j] * abs(q[j] - q_ref[j])
            if lb > skip_above:
                # far by the motion bound from where it was computed: its lower bound stands
                # for it (no contact can be within d_contact_self)
                slot_min[ncap + p] = lb
                if lb < best:
                    best, b_kind, b_k, b_other, b_body = lb, SELF, k1, k2, LINK
                if lb < kind_self:
                    kind_self = lb
                if lb < cap_min[k1]:
                    cap_min[k1] = lb
                if lb < cap_min[k2]:
                    cap_min[k2] = lb
                continue
        dist, px, py, pz, qx, qy, qz, nx, ny, nz = segment_pair(
            ca[k1, 0], ca[k1, 1], ca[k1, 2], cb[k1, 0], cb[k1, 1], cb[k1, 2],
            ca[k2, 0], ca[k2, 1], ca[k2, 2], cb[k2, 0], cb[k2, 1], cb[k2, 2])
        d = dist - r1 - r2
        if stop and d <= d_contact_self:
            return -np.inf
        if rebuild:
            self_ref[p] = d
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
    counts[C_CONTACTS] = nc
    kind_min[SCENE], kind_min[ENVIRONMENT], kind_min[SELF] = kind_scene, kind_env, kind_self
    closest[0], closest[1], closest[2], closest[3] = b_kind, b_k, b_other, b_body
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
    return slacks_of_arrays(ws.slot_min, world.cap_radius.shape[0], world.self_margin[0], margin,
                            cap, out)


@njit(cache=True, inline="always")
def slacks_of_arrays(slot_min, ncap, self_margin, margin, cap, out):
    """``slacks_of`` on ``Workspace.slot_min``, the number of capsules and the self margin."""
    least = np.inf
    for k in range(out.shape[0]):
        if k < ncap:
            v = min(slot_min[k], cap) - margin
        else:
            v = slot_min[k] - self_margin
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
def free_slacks(world, ws, q, margin, out):
    """``slacks`` of a configuration that is free with ``margin`` (and the world's self
    margin); for one that is not, ``-inf`` as soon as a pair within its margin is found
    (``FIRST``: the rest is not computed, and ``out`` is left unspecified). Where only a free
    configuration's slacks are used (a tree's new node, a midpoint of a move being certified),
    a blocked one costs the pairs visited until the first contact instead of every pair."""
    if evaluate(world, ws, q, FIRST, margin, world.self_margin[0], -1.0) == -np.inf:
        return -np.inf
    return slacks_of(world, ws, margin, np.inf, out)


@njit(cache=True, inline="always")
def piece_bound(world, sa, sb, dq):
    """The least over slots of ``(s_a + s_b - B_slot) / 2``: a lower bound (m) on every
    pair's slack along the move dq whose ends have slack vectors ``sa``, ``sb``."""
    return piece_bound_arrays(world.slot_weight, sa, sb, dq)


@njit(cache=True, inline="always")
def piece_bound_arrays(weight, sa, sb, dq):
    """``piece_bound`` on ``World.slot_weight``."""
    low = np.inf
    for k in range(sa.shape[0]):
        v = 0.5 * (sa[k] + sb[k] - slot_bound(weight, k, dq))
        if v < low:
            low = v
    return low


@njit(cache=True)
def axis_radii(joint_type, axis, cap_joint, rot, pos, ca, cb, out):
    """Per capsule k and joint j, the larger distance (m) of capsule k's two axis ends from
    joint j's axis, at the placement in ``rot``/``pos``/``ca``/``cb`` (the last ``place`` or
    evaluation), into ``out`` (k, n): the lever arm with which joint j moves the capsule
    there (distance to a line is convex along a segment, so the ends hold its largest). inf
    where the joint does not turn the capsule (prismatic, or after it): the weight alone
    bounds those."""
    for j in range(joint_type.shape[0]):
        revolute = joint_type[j] == REVOLUTE
        ux, uy, uz = axis[j, 0], axis[j, 1], axis[j, 2]
        wx = rot[j, 0, 0] * ux + rot[j, 0, 1] * uy + rot[j, 0, 2] * uz
        wy = rot[j, 1, 0] * ux + rot[j, 1, 1] * uy + rot[j, 1, 2] * uz
        wz = rot[j, 2, 0] * ux + rot[j, 2, 1] * uy + rot[j, 2, 2] * uz
        ox, oy, oz = pos[j, 0], pos[j, 1], pos[j, 2]
        for k in range(cap_joint.shape[0]):
            if not revolute or cap_joint[k] < j:
                out[k, j] = np.inf
                continue
            arm = 0.0
            for e in range(2):
                if e == 0:
                    vx, vy, vz = ca[k, 0] - ox, ca[k, 1] - oy, ca[k, 2] - oz
                else:
                    vx, vy, vz = cb[k, 0] - ox, cb[k, 1] - oy, cb[k, 2] - oz
                cx, cy, cz = vy * wz - vz * wy, vz * wx - vx * wz, vx * wy - vy * wx
                d = math.sqrt(cx * cx + cy * cy + cz * cz)
                if d > arm:
                    arm = d
            out[k, j] = arm


@njit(cache=True)
def _radii_at(world, ws, q, out):
    """``axis_radii`` at ``q`` (kinematics only, no distance), into ``out``."""
    place(world, ws, q)
    axis_radii(world.joint_type, world.axis, world.cap_joint, ws.rot, ws.pos, ws.ca, ws.cb, out)


@njit(cache=True)
def piece_bound_radii(weight, slot_cap, sa, sb, ra, rb, dq):
    """``piece_bound_arrays`` with each joint's lever arm taken from the piece's ends instead
    of the whole arm's (``ra``, ``rb``: ``axis_radii`` there): never looser, and about half
    the travel bound of a wrist capsule (see the module docstring, "Lever arms")."""
    n = dq.shape[0]
    low = np.inf
    for s in range(weight.shape[0]):
        c = slot_cap[s]
        tail = 0.0  # sum over the joints after j of W[s, i] |dq_i|
        bound = 0.0
        for j in range(n - 1, -1, -1):
            w = weight[s, j]
            if w == 0.0:
                continue
            a = abs(dq[j])
            arm = 0.5 * (ra[c, j] + rb[c, j] + tail)
            if arm > w:
                arm = w
            bound += a * arm
            tail += w * a
        v = 0.5 * (sa[s] + sb[s] - bound)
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
    qr, rm, weight, slot_cap = ws.queue_r, ws.r_mid, world.slot_weight, ws.slot_cap
    qt[0, 0], qt[0, 1] = 0.0, 1.0
    for k in range(slots):
        qc[0, 0, k], qc[0, 1, k] = sa[k], sb[k]
    qd[0] = 0
    head, size = 0, 1
    lowest = np.inf
    arms = False  # the lever arms are known at the ends of every piece waiting
    while size > 0:
        h = head
        head = (head + 1) % _QUEUE
        size -= 1
        t0, t1 = qt[h, 0], qt[h, 1]
        depth = qd[h]
        for j in range(n):
            dq[j] = (t1 - t0) * (qb[j] - qa[j])
        if arms:
            lb = piece_bound_radii(weight, slot_cap, qc[h, 0], qc[h, 1], qr[h, 0], qr[h, 1], dq)
        else:
            # the whole move, by the whole arm's lever arms first: a short move in open space
            # passes without kinematics; else its ends' own (two placements, no distance)
            lb = piece_bound(world, qc[h, 0], qc[h, 1], dq)
            if not lb > 0.0:
                _radii_at(world, ws, qa, qr[h, 0])
                _radii_at(world, ws, qb, qr[h, 1])
                arms = True
                lb = piece_bound_radii(weight, slot_cap, qc[h, 0], qc[h, 1], qr[h, 0],
                                       qr[h, 1], dq)
        if lb > 0.0:
            if lb < lowest:
                lowest = lb
            continue
        if depth >= max_depth or size + 2 > _QUEUE:
            return -np.inf
        tm = 0.5 * (t0 + t1)
        for j in range(n):
            qm[j] = qa[j] + tm * (qb[j] - qa[j])
        if not free_slacks(world, ws, qm, margin, sm) > 0.0:
            return -np.inf
        axis_radii(world.joint_type, world.axis, world.cap_joint, ws.rot, ws.pos, ws.ca, ws.cb,
                   rm)
        # both halves to the back of the queue (coarse to fine); the first half is written
        # first, since the second may reuse the popped piece's place
        ta = (head + size) % _QUEUE
        qt[ta, 0], qt[ta, 1] = t0, tm
        qd[ta] = depth + 1
        for k in range(slots):
            qc[ta, 0, k] = qc[h, 0, k]
            qc[ta, 1, k] = sm[k]
        qr[ta, 0] = qr[h, 0]
        qr[ta, 1] = rm
        tb = (ta + 1) % _QUEUE
        qt[tb, 0], qt[tb, 1] = tm, t1
        qd[tb] = depth + 1
        for k in range(slots):
            qc[tb, 1, k] = qc[h, 1, k]
            qc[tb, 0, k] = sm[k]
        qr[tb, 1] = qr[h, 1]
        qr[tb, 0] = rm
        size += 2
    return lowest


@njit(cache=True)
def certify_ends(world, ws, qa, qb, margin, max_depth, sa, sb):
    """``certify`` of ``qa -> qb`` with the end slack vectors computed here (``slacks`` with
    ``margin``, into ``sa`` and ``sb``): one compiled call instead of three, each of which
    unboxes the world's and the workspace's 43 arrays (Table 6's exact finish: 23 -> 16 us)."""
    slacks(world, ws, qa, margin, sa)
    slacks(world, ws, qb, margin, sb)
    return certify(world, ws, qa, sa, qb, sb, margin, max_depth)


@njit(cache=True)
def certify_path(world, ws, path, margin, max_depth, out):
    """Slot slacks of every vertex of ``path`` into ``out`` (W, slots); the index of the first
    vertex or segment that is not free with ``margin`` (vertex k: 2k, segment k-k+1: 2k+1),
    -1 if none."""
    for i in range(path.shape[0]):
        if not free_slacks(world, ws, path[i], margin, out[i]) > 0.0:
            return 2 * i
    for i in range(path.shape[0] - 1):
        if certify(world, ws, path[i], out[i], path[i + 1], out[i + 1], margin,
                   max_depth) == -np.inf:
            return 2 * i + 1
    return -1


def n_slots(world: World) -> int:
    """How many slots (slack entries) a configuration of ``world`` has."""
    return len(world.cap_radius) + len(world.self_pairs)
