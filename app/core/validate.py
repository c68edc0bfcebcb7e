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

**Thinning.** The field takes hundreds of sub-centimetre steps. The returned path keeps only
the iterates needed to stay within ``tolerance`` radians of the field's path (Douglas-Peucker
in joint space), and every kept segment is certified as above; a chord that fails is split at
its field iterates until each piece passes. Every returned waypoint and segment has been
checked by coal.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from numba import njit

from app.core.geometry import chain_arrays, link_capsules
from app.core.robot import RobotModel
from app.core.scene import Scene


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
    mutated). ``obstacle_mask`` restricts it to the obstacles that can matter.
    """

    def __init__(self, robot: RobotModel, scene: Scene, obstacle_mask: np.ndarray | None = None):
        self.robot = robot
        self.geom = robot.geom.copy()
        n_robot = robot.geom.ngeoms
        rows = scene.capsules if obstacle_mask is None else scene.capsules[obstacle_mask]
        for i, row in enumerate(rows):
            gid = self.geom.addGeometryObject(_obstacle_object(i, row))
            for r in range(n_robot):
                self.geom.addCollisionPair(pin.CollisionPair(r, gid))
        self.n_obstacles = len(rows)
        self.data = robot.model.createData()
        self.gdata = self.geom.createData()
        self.evaluations = 0

    def clearance(self, q: np.ndarray) -> float:
        """Smallest signed distance (m) between any link and any obstacle at ``q``."""
        self.evaluations += 1
        if self.n_obstacles == 0:
            return np.inf
        k = pin.computeDistances(self.robot.model, self.data, self.geom, self.gdata, q)
        return float(self.gdata.distanceResults[k].min_distance)


def _deviation(path: np.ndarray, i: int, j: int) -> tuple[float, int]:
    """Largest distance (rad) of iterates i+1..j-1 from the chord i-j, and where it is."""
    if j - i < 2:
        return 0.0, i
    a, b = path[i], path[j]
    ab = b - a
    inner = path[i + 1 : j]
    denom = float(ab @ ab)
    t = np.clip((inner - a) @ ab / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(inner))
    dist = np.linalg.norm(inner - (a + t[:, None] * ab), axis=1)
    m = int(np.argmax(dist))
    return float(dist[m]), i + 1 + m


def validate_path(
    robot: RobotModel,
    scene: Scene,
    path: np.ndarray,
    *,
    tolerance: float = 0.005,
    min_clearance: float = 0.0,
    max_depth: int = 24,
) -> ValidationReport:
    """Thin ``path`` (W, n) within ``tolerance`` rad and certify every kept segment with coal.

    A configuration passes when its coal clearance exceeds ``min_clearance`` metres (0: no
    contact). The report's ``waypoints`` keep the first and last configuration exactly.
    """
    path = np.ascontiguousarray(path, dtype=float)
    reach = robot.chain.reach
    keep = np.zeros(len(scene), dtype=bool)
    if len(scene):
        _swept_filter(chain_arrays(robot.chain), robot.chain.cap_radius, reach, path,
                      scene.capsules, 0.05, keep)
    checker = CollisionChecker(robot, scene, keep)
    cache: dict[int, float] = {}

    def at(i: int) -> float:
        if i not in cache:
            cache[i] = checker.clearance(path[i])
        return cache[i]

    lowest = [np.inf]

    def note(c: float) -> float:
        lowest[0] = min(lowest[0], c)
        return c

    def certify(qa: np.ndarray, ca: float, qb: np.ndarray, cb: float, depth: int) -> bool:
        # iterative bisection on the motion bound (see the module docstring)
        stack = [(qa, ca, qb, cb, depth)]
        while stack:
            qa, ca, qb, cb, d = stack.pop()
            if ca + cb - 2.0 * min_clearance > float(reach @ np.abs(qb - qa)):
                continue
            if d >= max_depth:
                return False
            qm = 0.5 * (qa + qb)
            cm = note(checker.clearance(qm))
            if cm <= min_clearance:
                return False
            stack.append((qa, ca, qm, cm, d + 1))
            stack.append((qm, cm, qb, cb, d + 1))
        return True

    kept = [0]
    failure = None
    stack = [(0, len(path) - 1)]
    # Douglas-Peucker, left to right, with certification of each accepted chord
    while stack:
        i, j = stack.pop()
        ci, cj = note(at(i)), note(at(j))
        if ci <= min_clearance or cj <= min_clearance:
            failure = f"configuration {i if ci <= min_clearance else j} is in collision (coal)"
            break
        dev, split = _deviation(path, i, j)
        if dev <= tolerance and certify(path[i], ci, path[j], cj, 0):
            kept.append(j)
            continue
        if j - i < 2:
            failure = f"segment {i}-{j} could not be certified collision-free (coal)"
            break
        if dev <= tolerance:
            split = (i + j) // 2
        stack.append((split, j))
        stack.append((i, split))
    waypoints = path[kept] if failure is None else path[:0]
    return ValidationReport(
        valid=failure is None,
        waypoints=waypoints,
        min_clearance=lowest[0],
        checked=checker.evaluations,
        failure=failure,
    )
