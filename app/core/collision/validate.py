"""Independent path validation with coal on the URDF's collision geometry.

The planning loop certifies its own steps with its own capsule kernel; this module checks the
result again with a second geometry engine (coal, through Pinocchio's ``computeDistances``)
before anything is returned as a success.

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

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from numba import njit

from app.core.collision.geometry import chain_arrays, link_capsules
from app.core.model.robot import RobotModel
from app.core.collision.scene import Scene


_FILTER_SKIN = 0.05
"""Extra distance (m) beyond what the path needs at which the pre-filter still keeps an obstacle."""


@dataclass(frozen=True)
class ValidationReport:
    """Outcome of checking one path."""

    valid: bool
    waypoints: np.ndarray
    """The (thinned) path that was certified, (W, n) radians."""
    min_clearance: float
    """Smallest coal clearance among the configurations evaluated, metres."""
    checked: int
    """How many configurations coal evaluated."""
    failure: str | None = None


@njit(cache=True)
def _swept_filter(ch, cap_radius, reach, path, obstacles, margin, keep):
    """Mark obstacles whose box comes within reach of any waypoint's inflated arm box.

    Only a pre-filter: an obstacle left out is farther than ``margin`` plus the arm's travel
    to the neighbouring waypoints from the arm's bounding box at every waypoint, so it cannot
    touch the arm anywhere along the path. Coal decides on everything that is kept.
    """
    n = path.shape[1]
    ncap = cap_radius.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    ca = np.empty((ncap, 3))
    cb = np.empty((ncap, 3))
    lo = np.empty(3)
    hi = np.empty(3)
    for w in range(path.shape[0]):
        link_capsules(ch, path[w], rot, pos, ca, cb)
        travel = 0.0
        for side in (w - 1, w + 1):
            if 0 <= side < path.shape[0]:
                t = 0.0
                for j in range(n):
                    t += reach[j] * abs(path[side, j] - path[w, j])
                travel = max(travel, t)
        for a in range(3):
            lo[a] = np.inf
            hi[a] = -np.inf
        for k in range(ncap):
            for a in range(3):
                r = cap_radius[k] + travel + margin
                lo[a] = min(lo[a], min(ca[k, a], cb[k, a]) - r)
                hi[a] = max(hi[a], max(ca[k, a], cb[k, a]) + r)
        for i in range(obstacles.shape[0]):
            if keep[i]:
                continue
            o = obstacles[i]
            inside = True
            for a in range(3):
                olo = min(o[a], o[3 + a]) - o[6]
                ohi = max(o[a], o[3 + a]) + o[6]
                if ohi < lo[a] or olo > hi[a]:
                    inside = False
                    break
            keep[i] = inside


def _obstacle_object(index: int, row: np.ndarray) -> pin.GeometryObject:
    a, b, r = row[0:3], row[3:6], float(row[6])
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return pin.GeometryObject(f"obstacle_{index}", 0, pin.SE3(np.eye(3), a.copy()), coal.Sphere(r))
    z = axis / length
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    placement = pin.SE3(rot, 0.5 * (a + b))
    return pin.GeometryObject(f"obstacle_{index}", 0, placement, coal.Capsule(r, length))


class CollisionChecker:
    """Coal distances between the robot's collision geometry and a scene's obstacles.

    Built per request from a copy of the robot's ``GeometryModel`` (the shared one is never
    mutated). ``obstacle_mask`` restricts it to the obstacles that can matter. ``allowed``:
    indices of scene primitives (the fruit being picked, its stem) that may touch the tool's
    body (the collision geometry on the link carrying the tool frame: the gripper) and must
    keep clear of every other link.
    """

    def __init__(self, robot: RobotModel, scene: Scene, obstacle_mask: np.ndarray | None = None,
                 *, allowed=()):
        self.robot = robot
        self.reach = robot.chain.reach
        self.geom = robot.geom.copy()
        n_robot = robot.geom.ngeoms
        rows = np.arange(len(scene)) if obstacle_mask is None else np.flatnonzero(obstacle_mask)
        for i in rows:
            self.geom.addGeometryObject(_obstacle_object(int(i), scene.capsules[i]))
        # every link against every obstacle, set in one call (one Python call per pair costs
        # more than the distances themselves on small scenes)
        pairs = np.zeros((self.geom.ngeoms, self.geom.ngeoms), dtype=bool)
        pairs[:n_robot, n_robot:] = True
        allowed = set(int(i) for i in allowed)
        if allowed:
            tool_joint = robot.model.frames[robot.tool_frame_id].parentJoint
            tool_body = [g for g, obj in enumerate(robot.geom.geometryObjects)
                         if obj.parentJoint == tool_joint]
            for k, i in enumerate(rows):
                if int(i) in allowed:
                    pairs[tool_body, n_robot + k] = False
        self.geom.setCollisionPairs(pairs)
        self.n_obstacles = len(rows)
        self.n_pairs = int(pairs.sum())
        self.data = robot.model.createData()
        self.gdata = self.geom.createData()
        self.evaluations = 0

    def clearance(self, q: np.ndarray) -> float:
        """Smallest signed distance (m) over the checked link-obstacle pairs at ``q`` (inf when
        there are none)."""
        self.evaluations += 1
        if self.n_pairs == 0:
            return np.inf
        k = pin.computeDistances(self.robot.model, self.data, self.geom, self.gdata,
                                 np.asarray(q, dtype=float))
        return float(self.gdata.distanceResults[k].min_distance)

    def certify(self, qa: np.ndarray, qb: np.ndarray, margin: float = 0.0, *,
                ca: float | None = None, cb: float | None = None,
                max_depth: int = 24) -> float | None:
        """A certified lower bound (> ``margin``) on the clearance along the straight move
        ``qa -> qb``, or None when there is none (contact, or ``max_depth`` halvings).

        Bisection on the motion bound (module docstring): a piece whose end clearances satisfy
        ``(c_a + c_b - sum_j reach_j |dq_j|) / 2 > margin`` keeps more than that everywhere;
        otherwise its midpoint is evaluated. ``ca``/``cb``: the end clearances when known.
        """
        ca = self.clearance(qa) if ca is None else ca
        cb = self.clearance(qb) if cb is None else cb
        if ca <= margin or cb <= margin:
            return None
        if np.isinf(ca) and np.isinf(cb):
            return np.inf
        lowest = np.inf
        stack = [(qa, ca, qb, cb, 0)]
        while stack:
            qa, ca, qb, cb, depth = stack.pop()
            lb = 0.5 * (ca + cb - float(self.reach @ np.abs(qb - qa)))
            if lb > margin:
                lowest = min(lowest, lb)
                continue
            if depth >= max_depth:
                return None
            qm = 0.5 * (qa + qb)
            cm = self.clearance(qm)
            if cm <= margin:
                return None
            stack.append((qm, cm, qb, cb, depth + 1))
            stack.append((qa, ca, qm, cm, depth + 1))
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
    scene: Scene,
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
    end clearances do not suffice. A configuration passes when its clearance exceeds
    ``min_clearance`` metres (0: no contact). The report's ``waypoints`` are a subset of
    ``path`` (first and last kept exactly) whose chords are certified as well (``_thin``).
    """
    path = np.ascontiguousarray(path, dtype=float)
    reach = robot.chain.reach
    if spacing > 0.0 and len(path) > 2:
        # half the tolerance for the candidates, half for the thinning below
        chosen = np.empty(len(path), dtype=np.int64)
        path = path[chosen[: _spaced(path, reach, spacing, 0.5 * tolerance, chosen)]]
        tolerance *= 0.5
    keep = np.zeros(len(scene), dtype=bool)
    if len(scene):
        # An obstacle the filter drops is never seen by coal, so its margin must cover what
        # is asked of the path (min_clearance) and how far a thinned chord may stray from the
        # iterates (up to |reach|_2 * tolerance m of arm motion, see _thin); a fixed skin
        # alone let a chord through an obstacle beyond it, or a too-close one pass.
        margin = _FILTER_SKIN + max(min_clearance, 0.0) + float(np.linalg.norm(reach)) * tolerance
        _swept_filter(chain_arrays(robot.chain), robot.chain.cap_radius, reach, path,
                      scene.capsules, margin, keep)
    checker = CollisionChecker(robot, scene, keep)
    clear = np.array([checker.clearance(q) for q in path])

    def report(failure: str | None, waypoints=None) -> ValidationReport:
        return ValidationReport(
            valid=failure is None,
            waypoints=path[:0] if waypoints is None else waypoints,
            min_clearance=float(clear.min()) if len(clear) else np.inf,
            checked=checker.evaluations,
            failure=failure,
        )

    bad = np.flatnonzero(clear <= min_clearance)
    if len(bad):
        return report(f"configuration {bad[0]} is in collision (coal clearance {clear[bad[0]]:.4f} m)")
    if len(path) < 2:
        return report(None, path.copy())
    travel = np.abs(np.diff(path, axis=0)) @ reach
    with np.errstate(invalid="ignore"):  # inf - inf where a stretch has no obstacle near
        lower = 0.5 * (clear[:-1] + clear[1:] - travel)
    lower[~np.isfinite(lower)] = np.inf
    for k in np.flatnonzero(lower <= min_clearance):
        lb = checker.certify(path[k], path[k + 1], min_clearance, ca=clear[k], cb=clear[k + 1],
                             max_depth=max_depth)
        if lb is None:
            return report(f"segment {k}-{k + 1} could not be certified collision-free (coal)")
        lower[k] = lb
    kept = np.empty(len(path), dtype=np.int64)
    count = _thin(path, lower, float(np.linalg.norm(reach)), tolerance, min_clearance, kept)
    return report(None, path[kept[:count]])
