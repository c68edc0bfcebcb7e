"""Independent path validation with coal on the URDF's collision geometry.

The planner certifies its own steps with its own kernel (``collision.certify``); this module
checks the result again with a second geometry engine (coal, through Pinocchio's
``computeDistances``) before anything is returned as a success. It checks the full model: the
URDF's link geometry against the scene (capsules, spheres, boxes), against the robot's
surroundings (the mounting plane as a coal half-space, the vehicle and storage box as boxes)
and against itself (every link pair the SRDF leaves enabled), a held fruit included. Only
which pairs to check is shared with the kernel (data: the allowed-collision matrix and the
exemptions); the shapes, placements and distances are coal's.

**How a segment is certified.** Along a straight joint move ``q_a -> q_b`` no point of the arm
travels farther than ``B = sum_j reach_j |q_b,j - q_a,j|`` (``Chain.reach``: for a revolute
joint, a bound on the distance of any point it moves from its axis). If the clearances at the
ends satisfy ``c_a + c_b > B``, no point can close both gaps at once, so the whole segment is
free; otherwise the midpoint is evaluated with coal and both halves are certified in turn.
This is exact in the limit and needs no fixed sampling resolution: a link cannot pass through
even the thinnest branch between two checks, because every check spans at most the clearance
it has measured.

**Thinning.** The field takes hundreds of sub-centimetre steps. After every one of them has
been evaluated with coal and every segment certified, the returned path keeps only the
iterates needed to stay within ``tolerance`` radians of the field's path (Douglas-Peucker in
joint space); each chord that replaces iterates is certified from the clearances already
known (see ``_thin``), so no returned segment goes unchecked.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from numba import njit

from app.core.collision import certify as K
from app.core.collision.environment import Environment
from app.core.collision.geometry import link_capsules
from app.core.collision.scene import Scene
from app.core.collision.world import CollisionModel, collision_model
from app.core.model.robot import RobotModel


_CHUNK = 128
"""Most obstacles (and boxes, plane) in one of the checker's pinocchio GeometryModels."""

_FILTER_SKIN = 0.05
"""Extra distance (m) beyond what the path needs at which the pre-filter still keeps an obstacle."""


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of checking one path."""

    valid: bool
    waypoints: np.ndarray
    """The (thinned) path that was certified, (W, n) radians."""
    min_clearance: float
    """Smallest coal clearance (any kind) at the path's configurations, metres."""
    checked: int
    """How many configurations coal evaluated."""
    failure: str | None = None


@njit(cache=True)
def _neighbour_travel(reach, path, w):
    """The most the arm's points move (m, by the motion bound ``reach``) from waypoint ``w`` to
    either neighbour along ``path``."""
    travel = 0.0
    for side in (w - 1, w + 1):
        if 0 <= side < path.shape[0]:
            t = 0.0
            for j in range(path.shape[1]):
                t += reach[j] * abs(path[side, j] - path[w, j])
            travel = max(travel, t)
    return travel


@njit(cache=True)
def _inflated_boxes(ca, cb, cap_radius, grow, lo, hi):
    """Each capsule's axis-aligned bounding box grown by its radius and ``grow`` m, into
    ``lo``/``hi`` (ncap, 3)."""
    for k in range(cap_radius.shape[0]):
        r = cap_radius[k] + grow
        for a in range(3):
            lo[k, a] = min(ca[k, a], cb[k, a]) - r
            hi[k, a] = max(ca[k, a], cb[k, a]) + r


@njit(cache=True)
def swept_filter(ch, cap_radius, reach, path, obstacles, margin, keep):
    """Mark obstacles whose box comes within reach of some capsule's inflated box at some
    waypoint.

    Only a pre-filter: an obstacle left out is farther than ``margin`` plus the arm's travel
    to the neighbouring waypoints from every capsule's bounding box at every waypoint, so it
    cannot touch the arm anywhere along the path. Coal decides on everything that is kept.
    Per capsule, not the whole arm's box: the base column must not drag the storage box
    behind it into every check.
    """
    n = path.shape[1]
    ncap = cap_radius.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    ca = np.empty((ncap, 3))
    cb = np.empty((ncap, 3))
    lo = np.empty((ncap, 3))
    hi = np.empty((ncap, 3))
    for w in range(path.shape[0]):
        link_capsules(ch, path[w], rot, pos, ca, cb)
        travel = _neighbour_travel(reach, path, w)
        _inflated_boxes(ca, cb, cap_radius, travel + margin, lo, hi)
        for i in range(obstacles.shape[0]):
            if keep[i]:
                continue
            o = obstacles[i]
            for k in range(ncap):
                inside = True
                for a in range(3):
                    olo = min(o[a], o[3 + a]) - o[6]
                    ohi = max(o[a], o[3 + a]) + o[6]
                    if ohi < lo[k, a] or olo > hi[k, a]:
                        inside = False
                        break
                if inside:
                    keep[i] = True
                    break


@njit(cache=True, inline="always")
def _self_pairs_near(ca, cb, cap_radius, pairs, travel, margin, keep):
    """Marks in ``keep`` each self pair whose capsules' boxes (ends ``ca``, ``cb``, grown by
    both radii, twice ``travel`` and ``margin``, m) overlap at this configuration."""
    for p in range(pairs.shape[0]):
        if keep[p]:
            continue
        k1, k2 = pairs[p, 0], pairs[p, 1]
        g = cap_radius[k1] + cap_radius[k2] + 2.0 * travel + margin
        inside = True
        for a in range(3):
            lo1, hi1 = min(ca[k1, a], cb[k1, a]), max(ca[k1, a], cb[k1, a])
            lo2, hi2 = min(ca[k2, a], cb[k2, a]), max(ca[k2, a], cb[k2, a])
            if lo2 - hi1 > g or lo1 - hi2 > g:
                inside = False
                break
        if inside:
            keep[p] = True


@njit(cache=True)
def swept_near(ch, cap_radius, reach, path, rows, pairs, margins, keep, keep_self):
    """The pairs that may come near along ``path``, per pair, in one pass, for each margin
    ``margins[m]`` (m): ``keep[m, i, k]`` when row i's box (rows as ``swept_filter`` reads
    them) comes within reach of capsule k's box, inflated by its radius, the margin and the
    travel to the neighbouring waypoints, at some waypoint; ``keep_self[m, p]`` when the boxes
    of self pair p's two capsules, each grown by its radius and that travel (and one by the
    margin), overlap at some waypoint.

    The arm's coal geometry is these very capsules (the URDF's), so a pair left out is farther
    than the margin plus the travel to the neighbouring waypoints at every waypoint: it cannot
    touch anywhere along the path (each end moves at most that travel), and coal still decides
    on every pair that can. One pass for capsule obstacles and boxes alike, per capsule, so
    that a base column far from the foliage does not bring every sphere's pair with it; the
    capsules are placed once per waypoint for both kinds and every margin (the forward
    kinematics was half of two separate filters' time on Table 6)."""
    placement, joint_type, axis, cap_joint, cap_a, cap_b = ch
    n = path.shape[1]
    ncap = cap_radius.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    ca = np.empty((ncap, 3))
    cb = np.empty((ncap, 3))
    lo = np.empty((ncap, 3))
    hi = np.empty((ncap, 3))
    arm_lo, arm_hi = np.empty(3), np.empty(3)
    olo = np.empty((rows.shape[0], 3))
    ohi = np.empty((rows.shape[0], 3))
    for i in range(rows.shape[0]):
        for a in range(3):
            olo[i, a] = min(rows[i, a], rows[i, 3 + a]) - rows[i, 6]
            ohi[i, a] = max(rows[i, a], rows[i, 3 + a]) + rows[i, 6]
    for w in range(path.shape[0]):
        # the kernel's allocation-free kinematics (the same arithmetic as link_capsules,
        # whose buffers and views per call were half of this filter's time)
        K._frames(placement, joint_type, axis, path[w], rot, pos)
        K._capsule_ends(rot, pos, cap_joint, cap_a, cap_b, ca, cb)
        travel = _neighbour_travel(reach, path, w)
        for m in range(margins.shape[0]):
            _inflated_boxes(ca, cb, cap_radius, travel + margins[m], lo, hi)
            for a in range(3):  # the whole arm's box: most rows are outside it
                arm_lo[a], arm_hi[a] = lo[:, a].min(), hi[:, a].max()
            for i in range(rows.shape[0]):
                apart = False
                for a in range(3):
                    if ohi[i, a] < arm_lo[a] or olo[i, a] > arm_hi[a]:
                        apart = True
                        break
                if apart:
                    continue
                for k in range(ncap):
                    if keep[m, i, k]:
                        continue
                    inside = True
                    for a in range(3):
                        if ohi[i, a] < lo[k, a] or olo[i, a] > hi[k, a]:
                            inside = False
                            break
                    if inside:
                        keep[m, i, k] = True
        for m in range(margins.shape[0]):
            _self_pairs_near(ca, cb, cap_radius, pairs, travel, margins[m], keep_self[m])


@njit(cache=True)
def _box_rows_into(boxes, out):
    """``box_rows`` of ``boxes`` (B, 15) into ``out`` (B, 7): one compiled call instead of
    einsum and stacking (~10 us a request)."""
    for b in range(boxes.shape[0]):
        for i in range(3):
            ext = 0.0
            for j in range(3):
                ext += abs(boxes[b, 3 + 3 * i + j]) * boxes[b, 12 + j]
            out[b, i] = boxes[b, i] - ext
            out[b, 3 + i] = boxes[b, i] + ext
        out[b, 6] = 0.0


def box_rows(boxes: np.ndarray) -> np.ndarray:
    """Box rows (B, 15) as the swept filters read a row (B, 7): ends at the world bounding
    box's corners, radius 0 (``_box_rows_into``)."""
    out = np.empty((len(boxes), 7))
    _box_rows_into(np.ascontiguousarray(boxes, dtype=float).reshape(-1, 15), out)
    return out


def swept_masks(model: CollisionModel, path: np.ndarray, margin: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """``swept_near`` of every obstacle of ``model`` along ``path`` (W, n) with ``margin`` (m):
    the (R, capsules) pair mask over its capsule obstacles, boxes and covered boxes in turn
    (``CollisionChecker``'s ``pair_mask`` rows), and the mask over its self pairs."""
    return swept_masks_at(model, path, (margin,))[0]


def swept_masks_at(model: CollisionModel, path: np.ndarray, margins
                   ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``swept_masks`` for each of ``margins`` (m), in one pass along ``path``."""
    w = model.world
    m, nb, nc = len(w.obstacles), len(w.boxes), len(model.covered)
    rows = np.empty((m + nb + nc, 7))
    rows[:m] = w.obstacles
    _box_rows_into(w.boxes, rows[m:m + nb])
    if nc:
        _box_rows_into(np.array([row for _name, row, _skip in model.covered]).reshape(-1, 15),
                       rows[m + nb:])
    margins = np.array(margins, dtype=float).reshape(-1)
    near = np.zeros((len(margins), len(rows), len(w.cap_radius)), dtype=bool)
    near_self = np.zeros((len(margins), len(w.self_pairs)), dtype=bool)
    if len(rows) or len(w.self_pairs):
        arm = (w.placement, w.joint_type, w.axis, w.cap_joint, w.cap_a, w.cap_b)
        swept_near(arm, w.cap_radius, w.reach, np.ascontiguousarray(path, dtype=float), rows,
                   w.self_pairs, margins, near, near_self)
    return [(near[i], near_self[i]) for i in range(len(margins))]


@njit(cache=True)
def _all_positive(s):
    """Whether every slack of ``s`` is > 0 (NaN is not; empty: True), as ``np.all(s > 0)``
    in one compiled call (numpy's all() costs ~3.5 us on a dozen numbers)."""
    for x in s:
        if not x > 0.0:
            return False
    return True


@njit(cache=True)
def _piece_bound(weight, sa, sb, qa, qb):
    """The kernel's rule on coal's slacks for the straight move ``qa -> qb``: the least over
    slots of ``(s_a + s_b - B_slot) / 2`` (slots with nothing to check, infinite slack, do
    not count). One compiled call, its joint differences taken here (the same arithmetic as
    ``qb - qa`` in numpy, without an array per bisection step): in numpy it is six calls of a
    microsecond each on a dozen numbers."""
    low = np.inf
    for k in range(sa.shape[0]):
        if sa[k] == np.inf or sb[k] == np.inf:
            continue
        b = 0.0
        for j in range(qa.shape[0]):
            b += weight[k, j] * abs(qb[j] - qa[j])
        v = 0.5 * (sa[k] + sb[k] - b)
        if v < low:
            low = v
    return low


@njit(cache=True)
def _first_touching(slack):
    """Index of the first row of ``slack`` whose least slot is <= 0, or -1: ``clear <= 0`` on
    ``slack.min(axis=1)`` without the array (a row holding NaN has a NaN least, as numpy's,
    and is not counted)."""
    for i in range(slack.shape[0]):
        low = np.inf
        nan = False
        for k in range(slack.shape[1]):
            x = slack[i, k]
            if np.isnan(x):
                nan = True
            elif x < low:
                low = x
        if not nan and low <= 0.0:
            return i
    return -1


@njit(cache=True)
def _path_piece_bounds(weight, slack, path, out):
    """``_piece_bound`` of every segment of ``path`` (W, n) from its vertices' slack rows."""
    for k in range(path.shape[0] - 1):
        out[k] = _piece_bound(weight, slack[k], slack[k + 1], path[k], path[k + 1])


_IDENTITY = np.eye(3)
"""A sphere's orientation (``pin.SE3`` copies what it is given, so one array serves all)."""


def _obstacle_object(name: str, row: np.ndarray) -> pin.GeometryObject:
    a, b, r = row[0:3], row[3:6], float(row[6])
    if row[0] == row[3] and row[1] == row[4] and row[2] == row[5]:
        # a sphere, told apart without numpy's norm (a third of this function's time); a
        # capsule shorter than 1e-12 m still becomes a sphere below
        return pin.GeometryObject(name, 0, pin.SE3(_IDENTITY, a), coal.Sphere(r))
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return pin.GeometryObject(name, 0, pin.SE3(np.eye(3), a.copy()), coal.Sphere(r))
    z = axis / length
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    placement = pin.SE3(rot, 0.5 * (a + b))
    return pin.GeometryObject(name, 0, placement, coal.Capsule(r, length))


_FIXED: dict = {}
"""Coal's box and plane objects by what defines them (``_fixed``): a GeometryObject is copied
into each model it is added to and its shape is shared, so one serves every checker."""


def _fixed(key: tuple, make) -> pin.GeometryObject:
    """The object ``make()`` builds for ``key``, built once: the surroundings' boxes and plane
    are the same in every request, and building one cost ~10 us (seven of them, a tenth of a
    Table 6 checker)."""
    obj = _FIXED.get(key)
    if obj is None:
        if len(_FIXED) > 256:  # a scene's own boxes come and go
            _FIXED.clear()
        obj = _FIXED[key] = make()
    return obj


def _box_object(name: str, row: np.ndarray) -> pin.GeometryObject:
    """The box of ``row`` (``certify.World.boxes``: centre, rotation, half extents, m) as a
    coal object."""
    return _fixed((name, row.tobytes()), lambda: pin.GeometryObject(
        name, 0, pin.SE3(row[3:12].reshape(3, 3), row[0:3].copy()), coal.Box(2.0 * row[12:15])))


def _plane_object(name: str, height: float) -> pin.GeometryObject:
    """The mounting plane ``z = height`` (m) as a coal half-space object."""
    return _fixed((name, height), lambda: pin.GeometryObject(
        name, 0, pin.SE3.Identity(), coal.Halfspace(np.array([0.0, 0.0, 1.0]), height)))


_ARM_SIDE: dict = {}
"""Per robot, held fruit and self pairs: the arm's geometry objects and its self-collision
GeometryModel (read-only once built; every checker makes its own data)."""


def _arm_side(robot: RobotModel, held_radius: float | None, self_pairs: np.ndarray) -> tuple:
    """``(arm objects, self GeometryModel)`` for ``robot`` holding a fruit of ``held_radius``
    (None: none) with ``self_pairs`` checked, built once: copying the robot's geometry and
    adding its pairs cost a fifth of a Table 6 validation when done for every request."""
    key = (id(robot), held_radius, self_pairs.tobytes())
    cached = _ARM_SIDE.get(key)
    if cached is not None and cached[0] is robot:
        return cached[1]
    n_arm = robot.geom.ngeoms
    arm_objects = list(robot.geom.geometryObjects)
    if held_radius is not None:  # the held fruit, a sphere at the tool point
        tool = robot.model.frames[robot.tool_frame_id]
        arm_objects.append(pin.GeometryObject(
            "held_fruit", tool.parentJoint, tool.placement, coal.Sphere(float(held_radius))))
    geom_self = robot.geom.copy()
    if len(arm_objects) > n_arm:
        geom_self.addGeometryObject(arm_objects[n_arm].copy())
    for k1, k2 in self_pairs:
        geom_self.addCollisionPair(pin.CollisionPair(int(k1), int(k2)))
    if len(_ARM_SIDE) > 64:
        _ARM_SIDE.clear()
    _ARM_SIDE[key] = (robot, (arm_objects, geom_self))
    return arm_objects, geom_self


def _bits(indices) -> int:
    out = 0
    for k in indices:
        out |= 1 << int(k)
    return out


@njit(cache=True)
def _row_bits(mask):
    """Each row of the bool matrix ``mask`` as the int with bit k set where column k is True
    (the checker's exempt bits from a pair mask; an integer matrix product cost ~5 us)."""
    out = np.zeros(mask.shape[0], dtype=np.int64)
    for r in range(mask.shape[0]):
        for k in range(mask.shape[1]):
            if mask[r, k]:
                out[r] |= np.int64(1) << k
    return out


class _Proxies(dict):
    """Coal's ``DistanceResult`` proxies of one ``GeometryData`` by pair index, each taken on
    first use and kept (they read the results vector, updated in place by every
    ``computeDistances``). Taking all of them when the checker is built cost ~0.5 us a pair,
    while an evaluation reads only the least pair, and the same few pairs come back."""

    def __init__(self, gdata: pin.GeometryData):
        super().__init__()
        self._vector = gdata.distanceResults
        self.size = len(self._vector)

    def __missing__(self, k: int):
        proxy = self[k] = self._vector[k]
        return proxy

    def all(self) -> list:
        """Every pair's proxy, in pair order."""
        return [self[k] for k in range(self.size)]


_THREAD = threading.local()


def _thread_buffers(robot: RobotModel, geom_self: pin.GeometryModel) -> tuple:
    """This thread's ``(Data, self GeometryData, its result proxies)`` for ``robot`` and its
    self model (``_arm_side``), created once per thread: creating them cost ~60 us a check."""
    cache = getattr(_THREAD, "buffers", None)
    if cache is None:
        cache = _THREAD.buffers = {}
    key = (id(robot), id(geom_self))
    hit = cache.get(key)
    if hit is not None and hit[0] is robot and hit[1] is geom_self:
        return hit[2]
    gdata = geom_self.createData()
    buffers = (robot.model.createData(), gdata, list(gdata.distanceResults))
    if len(cache) > 64:
        cache.clear()
    cache[key] = (robot, geom_self, buffers)
    return buffers


class CollisionChecker:
    """Coal distances over the full collision model of one request.

    Built from a ``CollisionModel`` (which pairs to check: the exemptions and the
    allowed-collision matrix) or, for convenience, from a bare ``Scene`` with the robot's
    default surroundings (``environment``: pass ``Environment()`` for none; ``self_collision``
    False leaves the arm's own pairs out). ``obstacle_mask`` (over the model's capsule
    obstacles, or the scene's rows when a scene is given) restricts the capsule obstacles that
    are checked, ``box_mask`` the boxes (a pre-filter's verdict: these cannot come near);
    ``pair_mask`` (rows: the model's capsule obstacles, boxes, covered boxes; columns: the
    arm's capsules) leaves out single pairs that cannot come near (``swept_near``),
    ``self_mask`` (over ``world.self_pairs``) the arm's own (``swept_near`` too). The
    robot's shared ``GeometryModel`` is copied, never mutated. ``allowed``:
    scene indices (the fruit being picked, its stem) that may touch the gripper and nothing
    else.
    """

    def __init__(self, robot: RobotModel, scene: Scene | CollisionModel,
                 obstacle_mask: np.ndarray | None = None, *, allowed=(),
                 environment: Environment | None = None, self_collision: bool = True,
                 box_mask: np.ndarray | None = None, covered_mask: np.ndarray | None = None,
                 pair_mask: np.ndarray | None = None, self_mask: np.ndarray | None = None):
        if isinstance(scene, CollisionModel):
            model = scene
        else:
            ignored = () if obstacle_mask is None else np.flatnonzero(~np.asarray(obstacle_mask))
            model = collision_model(robot, scene, environment, influence=np.inf,
                                    allowed=allowed, ignored=ignored,
                                    self_collision=self_collision)
            obstacle_mask = None
        w = model.world
        self.robot = robot
        self.model = model
        self.reach = w.reach
        n_arm = robot.geom.ngeoms
        held = float(w.cap_radius[-1]) if len(w.cap_radius) > n_arm else None
        self_pairs = w.self_pairs if self_mask is None else w.self_pairs[np.asarray(self_mask)]
        self_slots = w.slot_weight[len(w.cap_radius):]
        if self_mask is not None:
            self_slots = self_slots[np.asarray(self_mask)]
        arm_objects, self.geom_self = _arm_side(robot, held, np.ascontiguousarray(self_pairs))
        arm = list(range(len(arm_objects)))
        rows = (np.arange(len(w.obstacles)) if obstacle_mask is None
                else np.flatnonzero(obstacle_mask))
        # what the arm is checked against: (object, exempt arm capsules as bits, kind); a
        # pair_mask row (obstacles, boxes, covered boxes in turn, one column per arm capsule)
        # exempts the capsules it says cannot come near too
        # (as bits, all rows in one compiled pass: a generator per row cost ~5 us each)
        if pair_mask is None:
            masked = [0] * (len(w.obstacles) + len(w.boxes) + len(model.covered))
        else:
            masked = _row_bits(~np.asarray(pair_mask, dtype=bool)).tolist()

        m, nb = len(w.obstacles), len(w.boxes)
        others: list[tuple[pin.GeometryObject, int, int]] = []
        # Python ints read once (a numpy scalar per field per row cost ~1 us a row)
        skips, kinds, names = w.obstacle_skip.tolist(), w.obstacle_kind.tolist(), model.obstacle_names
        for i in rows.tolist():
            others.append((_obstacle_object(names[i], w.obstacles[i]), skips[i] | masked[i],
                           kinds[i]))
        for i in range(nb):
            if box_mask is None or box_mask[i]:
                others.append((_box_object(model.box_names[i], w.boxes[i]),
                               int(w.box_skip[i]) | masked[m + i], int(w.box_kind[i])))
        # boxes the kernel leaves to the plane (wholly below it): coal checks them still
        for c, (name, row, skip) in enumerate(model.covered):
            if covered_mask is None or covered_mask[c]:
                others.append((_box_object(name, row), int(skip) | masked[m + nb + c],
                               K.ENVIRONMENT))
        if np.isfinite(w.plane[0]):
            others.append((_plane_object(model.plane_name or "plane", float(w.plane[0])),
                           int(w.plane_skip[0]), K.ENVIRONMENT))
        # The obstacles go into several GeometryModels of at most _CHUNK objects each, every
        # one with its own copy of the arm: pinocchio's addGeometryObject resizes an N x N pair
        # mapping on every call, so one model of N obstacles costs O(N^3) to build (2000
        # spheres: 2.2-4.2 s, issue 15; in chunks of 128: 0.03 s). One computeDistances per
        # chunk reports its least pair (its index); the obstacle slot is the least of them.
        self._chunks: list[tuple[pin.GeometryModel, pin.GeometryData, _Proxies]] = []
        pair_lists = []
        n_arm_objects = len(arm)
        arm_bit = np.arange(n_arm_objects, dtype=np.int64)[:, None]
        for lo in range(0, len(others), _CHUNK):
            block = others[lo:lo + _CHUNK]
            # which (arm object, other) pairs are checked, all at once: a pair is left out when
            # the other's exempt bits name the arm object (a Python test per pair cost ~20 us)
            skips = np.array([skip for _o, skip, _k in block], dtype=np.int64)
            free = ((skips[None, :] >> arm_bit) & 1) == 0
            if not free.any():
                continue
            geom = pin.GeometryModel()
            for obj in arm_objects:
                geom.addGeometryObject(obj)
            for obj, _skip, _kind in block:
                geom.addGeometryObject(obj)
            # one call for all pairs (a Python call per pair costs more than small scenes'
            # distances)
            active = np.zeros((geom.ngeoms, geom.ngeoms), dtype=bool)
            active[:n_arm_objects, n_arm_objects:] = free
            geom.setCollisionPairs(active)
            kinds = np.array([kind for _o, _s, kind in block], dtype=np.int64)
            pair_lists.append((geom, lo, kinds, int(free.sum())))
            gdata = geom.createData()
            self._chunks.append((geom, gdata, _Proxies(gdata)))
        ncap = len(w.cap_radius)
        # the arm against itself in a model of its own: its dozen distances are read one by
        # one (each pair has its own motion bound), while of the hundreds of obstacle pairs only
        # the least is read (computeDistances returns its index; reading them all back into
        # Python would cost three times the distances themselves)
        self._pair_lists = pair_lists
        self._self_pairs = self_pairs
        self._objects = (arm_objects, [o for o, _s, _k in others])
        self._pairs = self._kinds = None
        self.n_obstacle_pairs = sum(count for _g, _lo, _kinds, count in pair_lists)
        self.n_self_pairs = len(self_pairs)
        self.n_obstacles = len(rows)
        self.n_pairs = self.n_obstacle_pairs + self.n_self_pairs
        self.n_slots = 1 + self.n_self_pairs
        """Coal's slots: every obstacle pair in one (the global motion bound), then each self
        pair in its own (its relative bound, the kernel's)."""
        self.weight = np.concatenate((w.reach[None, :], self_slots))
        # this thread's buffers for the arm's side (a checker lives in one thread; each
        # evaluation reads what it computed before returning, so checkers may share them)
        self.data, self.gdata_self, self._results_self = _thread_buffers(robot, self.geom_self)
        self.evaluations = 0
        self.last_clearance = np.inf
        """The least clearance (m) of the last ``slacks`` evaluation, all kinds."""

    def _list_pairs(self) -> None:
        pairs, kinds = [], []
        n_arm = len(self._objects[0])
        for geom, lo, chunk_kinds, _count in self._pair_lists:
            chunk_pairs = [(cp.first, cp.second) for cp in geom.collisionPairs]  # its order
            pairs += [(a, b + lo) for a, b in chunk_pairs]  # numbered as in one model
            kinds += [int(chunk_kinds[b - n_arm]) for _a, b in chunk_pairs]
        self._pairs = pairs + [(int(k1), int(k2)) for k1, k2 in self._self_pairs]
        self._kinds = np.array(kinds + [K.SELF] * self.n_self_pairs, dtype=np.int64)

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """Every checked pair, ``(arm geometry, other)``: the others numbered after the arm's
        geometries in the order they were added (obstacles, boxes, covered boxes, plane), then
        the self pairs; the order of ``distances`` (listed on first use: reading the pair
        proxies costs as much as a tenth of a validation)."""
        if self._pairs is None:
            self._list_pairs()
        return self._pairs

    @property
    def kinds(self) -> np.ndarray:
        """The kind (``certify.SCENE``, ``ENVIRONMENT``, ``SELF``) of each of ``pairs``."""
        if self._kinds is None:
            self._list_pairs()
        return self._kinds

    def _obstacle_distance(self, q: np.ndarray) -> float:
        """The least distance (m) of the arm to anything but itself at ``q`` (inf: none)."""
        chunks = self._chunks
        if not chunks:
            return np.inf
        model, data = self.robot.model, self.data
        if len(chunks) == 1:
            geom, gdata, results = chunks[0]
            return results[pin.computeDistances(model, data, geom, gdata, q)].min_distance
        pin.forwardKinematics(model, data, q)  # once for every chunk
        least = np.inf
        for geom, gdata, results in chunks:
            pin.updateGeometryPlacements(model, data, geom, gdata)
            least = min(least, results[pin.computeDistances(geom, gdata)].min_distance)
        return least

    def _evaluate(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """(least obstacle distance, each self pair's distance) at ``q``, metres."""
        self.evaluations += 1
        q = np.asarray(q, dtype=float)
        obstacle = self._obstacle_distance(q)
        own = np.empty(self.n_self_pairs)
        if self.n_self_pairs:
            pin.computeDistances(self.robot.model, self.data, self.geom_self,
                                 self.gdata_self, q)
            for i, r in enumerate(self._results_self):
                own[i] = r.min_distance
        return obstacle, own

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance (m) of every checked pair at ``q`` (order of ``pairs``)."""
        self._evaluate(q)
        obstacles = [r.min_distance for _g, _d, results in self._chunks for r in results.all()]
        return np.array(obstacles + [r.min_distance for r in self._results_self], dtype=float)

    @property
    def names(self) -> list[str]:
        """The name of each geometry as ``pairs`` number them (the arm's, then the others';
        read on use: a name is a call into pinocchio, and validation needs none)."""
        arm, others = self._objects
        return [o.name for o in arm] + [o.name for o in others]

    def result(self, k: int):
        """Coal's ``DistanceResult`` of pair ``k`` (order of ``pairs``) at the configuration
        evaluated last (read it before the next evaluation: the arm's buffers are shared per
        thread): its witness points, in the world frame."""
        if k < self.n_obstacle_pairs:
            for _g, _d, results in self._chunks:
                if k < results.size:
                    return results[k]
                k -= results.size
        return self._results_self[k - self.n_obstacle_pairs]

    def clearance(self, q: np.ndarray) -> float:
        """Smallest signed distance (m) over the checked pairs at ``q`` (inf when there are
        none)."""
        obstacle, own = self._evaluate(q)
        return float(min(obstacle, own.min(initial=np.inf)))

    def clearance_by_kind(self, q: np.ndarray) -> dict[str, float]:
        """Smallest signed distance (m) per kind (``scene``, ``environment``, ``self``)."""
        d = self.distances(q)
        return {name: float(d[self.kinds == i].min()) if np.any(self.kinds == i) else np.inf
                for i, name in enumerate(K.KIND_NAMES)}

    def slacks(self, q: np.ndarray, margin: float = 0.0, *,
               self_margin: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """Per slot, the least clearance less its margin (m): ``margin`` for the scene and the
        surroundings, ``self_margin`` (default none: coal checks that the arm's own links do not
        touch) for self pairs; into ``out`` (a row of ``n_slots``) when given. Sets
        ``last_clearance``."""
        # the validator's inner loop: plain floats, one list and one array write
        self.evaluations += 1
        model = self.robot.model
        chunks = self._chunks
        if len(chunks) == 1:
            geom, gdata, results = chunks[0]
            obstacle = results[pin.computeDistances(model, self.data, geom, gdata, q)].min_distance
            fk = True  # self.data holds q's frames
        else:
            obstacle = self._obstacle_distance(q)
            fk = len(chunks) > 1
        row = np.empty(self.n_slots) if out is None else out
        row[0] = obstacle - margin
        least = obstacle
        if self.n_self_pairs:
            # the frames the obstacle check computed serve the self pairs too
            if fk:
                pin.updateGeometryPlacements(model, self.data, self.geom_self, self.gdata_self)
                pin.computeDistances(self.geom_self, self.gdata_self)
            else:
                pin.computeDistances(model, self.data, self.geom_self, self.gdata_self, q)
            own = [r.min_distance for r in self._results_self]
            row[1:] = own
            if self_margin:
                row[1:] -= self_margin
            least = min(least, min(own))
        self.last_clearance = least
        return row

    def path_slacks(self, path: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, float]:
        """``slacks(q, margin)`` of every row of ``path`` (W, n), as a (W, n_slots) array, and
        the least clearance (m, all kinds) among them: the same coal calls and values, in one
        loop with its calls bound once (the validator's ~120 configurations paid ~2 us each of
        attribute look-ups and array writes around ~4 us of coal)."""
        chunks = self._chunks
        if len(chunks) != 1:
            slack = np.empty((len(path), self.n_slots))
            least = np.inf
            for i, q in enumerate(path):
                self.slacks(q, margin, out=slack[i])
                least = min(least, self.last_clearance)
            return slack, least
        # one chunk: its computeDistances places the frames the self pairs read (as slacks)
        distances, place = pin.computeDistances, pin.updateGeometryPlacements
        model, data = self.robot.model, self.data
        geom, gdata, results = chunks[0]
        geom_self, gdata_self, own = self.geom_self, self.gdata_self, self._results_self
        if self.n_self_pairs:
            rows = []
            for q in path:
                obstacle = results[distances(model, data, geom, gdata, q)].min_distance
                place(model, data, geom_self, gdata_self)
                distances(geom_self, gdata_self)
                rows.append([obstacle] + [r.min_distance for r in own])
        else:  # no self pair near (a held fruit's own pairs, far from the arm's links)
            rows = [results[distances(model, data, geom, gdata, q)].min_distance for q in path]
        self.evaluations += len(rows)
        slack = np.array(rows, dtype=float).reshape(len(rows), self.n_slots)
        least = float(slack.min(initial=np.inf))
        self.last_clearance = float(slack[-1].min()) if len(rows) else self.last_clearance
        slack[:, 0] -= margin
        return slack, least

    def slack(self, q: np.ndarray, margin: float = 0.0, *, self_margin: float = 0.0) -> float:
        """The least of ``slacks`` (m): positive when every pair keeps its margin."""
        return float(self.slacks(q, margin, self_margin=self_margin).min(initial=np.inf))

    def certify(self, qa: np.ndarray, qb: np.ndarray, margin: float = 0.0, *,
                ca: np.ndarray | None = None, cb: np.ndarray | None = None,
                max_depth: int = 24, self_margin: float = 0.0) -> float | None:
        """A certified lower bound (> 0) on every pair's slack with ``margin`` along the
        straight move ``qa -> qb``, or None when there is none (contact, or ``max_depth``
        halvings).

        The kernel's rule (``collision.certify``) on coal's distances: a piece whose end slacks
        satisfy ``(s_a + s_b - B_slot) / 2 > 0`` in every slot keeps its margins everywhere;
        otherwise its midpoint is evaluated. ``ca``/``cb``: the end slack vectors (``slacks``
        with these margins) when known.
        """
        sa = self.slacks(qa, margin, self_margin=self_margin) if ca is None else np.asarray(ca)
        sb = self.slacks(qb, margin, self_margin=self_margin) if cb is None else np.asarray(cb)
        if not (_all_positive(sa) and _all_positive(sb)):
            return None
        qa = np.asarray(qa, dtype=float)
        qb = np.asarray(qb, dtype=float)
        weight = self.weight
        lowest = np.inf
        stack = [(qa, sa, qb, sb, 0)]
        # each step is one compiled bound and one coal evaluation; numpy's all() and an array
        # of joint differences per step cost as much as the evaluation on Table 6
        while stack:
            qa, sa, qb, sb, depth = stack.pop()
            lb = _piece_bound(weight, sa, sb, qa, qb)
            if lb > 0.0:
                lowest = min(lowest, lb)
                continue
            if depth >= max_depth:
                return None
            qm = 0.5 * (qa + qb)
            sm = self.slacks(qm, margin, self_margin=self_margin)
            if not _all_positive(sm):
                return None
            stack.append((qm, sm, qb, sb, depth + 1))
            stack.append((qa, sa, qm, sm, depth + 1))
        return lowest


@njit(cache=True)
def _chord_deviation(path, i, j):
    """Largest distance (rad) of iterates i+1..j-1 from the chord i-j, and the iterate's index."""
    dim = path.shape[1]
    denom = 0.0
    for d in range(dim):
        denom += (path[j, d] - path[i, d]) ** 2
    dev, far = 0.0, i + 1
    for m in range(i + 1, j):
        t = 0.0
        if denom > 0.0:
            for d in range(dim):
                t += (path[m, d] - path[i, d]) * (path[j, d] - path[i, d])
            t = min(max(t / denom, 0.0), 1.0)
        e = 0.0
        for d in range(dim):
            e += (path[m, d] - path[i, d] - t * (path[j, d] - path[i, d])) ** 2
        e = np.sqrt(e)
        if e > dev:
            dev, far = e, m
    return dev, far


@njit(cache=True)
def _spaced(path, reach, spacing, tolerance, chosen):
    """Indices of iterates about ``spacing`` m of travel apart; returns how many were written.

    A run ends before the travel bound from its first iterate reaches ``spacing``, or before an
    iterate inside it would lie more than ``tolerance`` rad from the chord; the first and last
    iterates are always chosen.
    """
    n, dim = path.shape
    count = 1
    chosen[0] = 0
    i = 0
    k = 1
    while k < n:
        travel = 0.0
        for d in range(dim):
            travel += reach[d] * abs(path[k, d] - path[i, d])
        ok = travel <= spacing
        if ok and k - i >= 2:
            ok = _chord_deviation(path, i, k)[0] <= tolerance
        if ok and k < n - 1:
            k += 1
            continue
        # close the run at the last iterate that kept it within bounds (at least one step)
        end = k if (ok or k == i + 1) else k - 1
        chosen[count] = end
        count += 1
        i = end
        k = end + 1
    return count


@njit(cache=True)
def _thin(path, lower_bound, reach_norm, tolerance, min_clearance, kept):
    """Douglas-Peucker over the certified path; returns how many indices were written to kept.

    A chord i-j replaces the iterates between them when they all lie within ``tolerance`` rad
    of it and it is certified free from what is already known: every chord point is within
    ``dev`` (the iterates' largest distance from the chord) of some point of the field's path,
    whose clearance is at least ``min(lower_bound[i:j])``, and a joint move of norm ``dev``
    moves no robot point farther than ``|reach|_2 dev`` (Cauchy-Schwarz on the motion bound).
    """
    n = path.shape[0]
    stack = np.empty((2 * n + 2, 2), dtype=np.int64)
    top = 0
    stack[0, 0], stack[0, 1] = 0, n - 1
    top = 1
    count = 1
    kept[0] = 0
    while top > 0:
        top -= 1
        i, j = stack[top, 0], stack[top, 1]
        if j - i < 2:
            kept[count] = j
            count += 1
            continue
        dev, far = _chord_deviation(path, i, j)
        lb = np.inf
        for m in range(i, j):
            lb = min(lb, lower_bound[m])
        if dev <= tolerance and lb - reach_norm * dev > min_clearance:
            kept[count] = j
            count += 1
            continue
        stack[top, 0], stack[top, 1] = far, j
        top += 1
        stack[top, 0], stack[top, 1] = i, far
        top += 1
    return count


def validate_path(
    robot: RobotModel,
    scene: Scene | CollisionModel,
    path: np.ndarray,
    *,
    tolerance: float = 0.005,
    min_clearance: float = 0.0,
    max_depth: int = 24,
    spacing: float = 0.03,
) -> ValidationReport:
    """Certify ``path`` (W, n) with coal, then thin it within ``tolerance`` rad.

    With ``spacing > 0`` (metres of arm travel by the motion bound) only iterates about that
    far apart are candidates, as long as the skipped ones stay within half the tolerance of
    the chords (``_spaced``): the field's sub-centimetre steps would otherwise cost one coal
    evaluation each. The candidates are then what is certified and thinned.

    Every configuration of ``path`` is evaluated with coal; each segment between consecutive
    ones is certified by the motion bound, bisected with further coal evaluations where the
    end clearances do not suffice. A configuration passes when its clearance to the scene and
    the surroundings exceeds ``min_clearance`` metres (0: no contact) and the arm's own links
    do not touch. ``scene``: the request's ``CollisionModel`` (a bare ``Scene`` is checked with
    the robot's default surroundings and self-collision). The report's ``waypoints`` are a subset of
    ``path`` (first and last kept exactly) whose chords are certified as well (``_thin``).
    """
    path = np.ascontiguousarray(path, dtype=float)
    model = scene if isinstance(scene, CollisionModel) else collision_model(
        robot, scene, influence=np.inf)
    w = model.world
    reach = w.reach
    if spacing > 0.0 and len(path) > 2:
        # half the tolerance for the candidates, half for the thinning below
        chosen = np.empty(len(path), dtype=np.int64)
        path = path[chosen[: _spaced(path, reach, spacing, 0.5 * tolerance, chosen)]]
        tolerance *= 0.5
    # An obstacle the filter drops is never seen by coal, so its margin must cover what is
    # asked of the path (min_clearance) and how far a thinned chord may stray from the
    # iterates (up to |reach|_2 * tolerance m of arm motion, see _thin); a fixed skin alone let
    # a chord through an obstacle beyond it, or a too-close one pass.
    reach_norm = float(np.linalg.norm(reach))
    margin = _FILTER_SKIN + max(min_clearance, 0.0) + reach_norm * tolerance
    # one swept pass over the capsule obstacles, the boxes and the covered boxes, per pair
    near, near_self = swept_masks(model, path, margin)
    m, nb = len(w.obstacles), len(w.boxes)
    checker = CollisionChecker(robot, model, near[:m].any(axis=1), box_mask=near[m:m + nb].any(axis=1),
                               covered_mask=near[m + nb:].any(axis=1), pair_mask=near,
                               self_mask=near_self)
    slack, least = checker.path_slacks(path, min_clearance)

    def report(failure: str | None, waypoints=None) -> ValidationReport:
        return ValidationReport(
            valid=failure is None,
            waypoints=path[:0] if waypoints is None else waypoints,
            min_clearance=float(least),
            checked=checker.evaluations,
            failure=failure,
        )

    bad = _first_touching(slack)
    if bad >= 0:
        return report(f"configuration {bad} is in collision (coal slack {slack[bad].min():.4f} m)")
    if len(path) < 2:
        return report(None, path.copy())
    lower = np.empty(len(path) - 1)
    _path_piece_bounds(checker.weight, slack, path, lower)  # one compiled call, not W
    for k in np.flatnonzero(lower <= 0.0):
        lb = checker.certify(path[k], path[k + 1], min_clearance, ca=slack[k], cb=slack[k + 1],
                             max_depth=max_depth)
        if lb is None:
            return report(f"segment {k}-{k + 1} could not be certified collision-free (coal)")
        lower[k] = lb
    kept = np.empty(len(path), dtype=np.int64)
    count = _thin(path, lower, reach_norm, tolerance, 0.0, kept)
    return report(None, path[kept[:count]])
