"""Named scenes and start/goal pairs: the paper's experiments and generated canopies.

Shared by the tests, the benchmarks, the reproduction and the examples, so that every one of
them plans the same problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.collision.geometry import link_segments
from app.core.model.robot import load_robot
from app.core.collision.scene import Scene
from app.core.collision.environment import Environment
from app.core.collision.validate import CollisionChecker


@dataclass(frozen=True)
class Scenario:
    """A planning problem: scene, start and goal configurations (radians).

    ``without``: names of the robot's surroundings (``robot.environment``) the problem is
    posed without, when the case predates them (``environment``)."""

    name: str
    scene: Scene
    start: np.ndarray
    goal: np.ndarray
    without: tuple[str, ...] = ()

    def environment(self, robot) -> Environment:
        """The robot's surroundings less the entries this case is posed without."""
        return robot.environment.merge([{"name": n, "enabled": False} for n in self.without])


PAPER_OBSTACLE_RADIUS = 0.12
"""Table 6: all seven obstacle spheres have radius 120 mm."""


def paper_table6() -> Scenario:
    """The paper's EC63M experiment (section 4.4, Table 6) in our reading of its lost signs.

    Printed: Theta_i = 0, Theta_g = [pi/3, pi/2, pi/3, 0, 0, 0], obstacles at (400, 100, z) mm
    for z = 300, 400, 450, 500, 550, then (400, 100, 300) and (400, 100, 500) again. Reading
    (docs/table6.md): theta_2 = -pi/2, the minus sign lost, which stands the upper arm up (with
    +pi/2 the arm would reach 0.26 m below its own base); the two repeated centres are the
    mirror images (400, -100, 300) and (400, -100, 500), a second column of foliage. With that
    reading the straight joint-space line from start to goal passes 0.14 m deep through the
    spheres, and the goal has 37 mm of clearance: a fruit close to the canopy.

    The paper models no surroundings. The case is valid in the robot's world except beneath
    the arm: at the start the wrist hangs 17 mm above the mounting plane, and the route the
    field takes around the spheres passes 75 mm below it (through the vehicle). So the case
    is posed without the plane and the deck (``without``); the rest of the surroundings and
    self-collision stay checked. With them, the field stalls and the fallback finds a route
    over the vehicle instead (``docs/table6.md``).
    """
    centres = [(0.4, 0.1, z) for z in (0.30, 0.40, 0.45, 0.50, 0.55)]
    centres += [(0.4, -0.1, 0.30), (0.4, -0.1, 0.50)]
    spheres = [(*c, PAPER_OBSTACLE_RADIUS) for c in centres]
    return Scenario(
        name="paper_table6",
        scene=Scene.from_primitives(spheres),
        start=np.zeros(6),
        goal=np.array([math.pi / 3, -math.pi / 2, math.pi / 3, 0.0, 0.0, 0.0]),
        without=("mounting_plane", "vehicle_deck"),
    )


# -- generated canopies -----------------------------------------------------------------------

CANOPY_BOX = ((0.25, 0.80), (-0.50, 0.50), (0.10, 0.90))
"""Where ``random_canopy`` puts its foliage: x, y, z ranges in the arm's base frame (metres).

The EC63's shoulder is 0.14 m above the base and the tool reaches about 0.78 m from it
(0.62 m of arm and wrist plus the 0.15 m tool), so this box is the front of a tree that the
arm can reach into, with its far side at the edge of reach.
"""

LARGE_CANOPY_BOX = ((0.25, 1.80), (-1.00, 1.00), (0.10, 1.60))
"""``large_canopy``'s volume: 4.65 m^3 (the small box is 0.44 m^3), most of it beyond reach."""

BRANCH_RADIUS_RANGE = (0.005, 0.015)
"""Radii of the branch segments, metres (thin twigs near the fruit: 5 to 15 mm)."""

WORK_RANGES = (
    (-math.pi / 2, math.pi / 2),
    (-math.pi, 0.0),
    (-2.827433388230814, 2.827433388230814),
    (-math.pi / 2, math.pi / 2),
    (-math.pi / 2, math.pi / 2),
    (-math.pi / 2, math.pi / 2),
)
"""Joint ranges (radians) that generated starts and goals are drawn from, per joint.

A picking posture, not the whole joint space: joint 1 within +-90 deg (the tree is in front,
+x; a basket at the side is still within range), joint 2 in [-180, 0] deg (the upper arm above
the shoulder's horizontal; -90 deg stands it up), the elbow over its +-162 deg limits, the
wrist joints 4 and 5 within +-90 deg, and joint 6 (the gripper's roll, which moves no collision
geometry) within +-90 deg. Drawn independently, two postures are then about 3 rad apart in
joint space, like the paper's Table 6 move (2.5 rad); uniform draws over [-pi, pi] on every
joint would make the average move 5 to 6 rad, most of it wrist spinning that a picking cycle
does not do.
"""


def _uniform_in(rng: np.random.Generator, box, n: int) -> np.ndarray:
    lo = np.array([b[0] for b in box])
    hi = np.array([b[1] for b in box])
    return lo + (hi - lo) * rng.random((n, 3))


def _foliage(rng: np.random.Generator, box, n: int, radius_range) -> np.ndarray:
    """``n`` spheres (S, 4), centres uniform in ``box``, radii uniform in ``radius_range``."""
    centres = _uniform_in(rng, box, n)
    radii = rng.uniform(radius_range[0], radius_range[1], n)
    return np.concatenate([centres, radii[:, None]], axis=1)


def _branches(rng: np.random.Generator, box, n: int, radius_range, length_range) -> np.ndarray:
    """``n`` thin segments (G, 7) growing from the far half of ``box`` towards the robot.

    Each branch starts at a point uniform in the far half (in x) of the box and grows by a
    length uniform in ``length_range`` along a direction pointing back towards the robot
    (-x) with a random sideways and vertical spread of up to 45 degrees; its end is clipped
    to the box.
    """
    lo = np.array([b[0] for b in box])
    hi = np.array([b[1] for b in box])
    far = [(0.5 * (box[0][0] + box[0][1]), box[0][1]), box[1], box[2]]
    a = _uniform_in(rng, far, n)
    d = np.column_stack([-np.ones(n), rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    b = np.clip(a + rng.uniform(length_range[0], length_range[1], n)[:, None] * d, lo, hi)
    r = rng.uniform(radius_range[0], radius_range[1], n)
    return np.concatenate([a, b, r[:, None]], axis=1)


def _in_box(p: np.ndarray, box) -> bool:
    return all(box[a][0] <= p[a] <= box[a][1] for a in range(3))


def _point_clearance(scene: Scene, p: np.ndarray) -> float:
    """Distance (m) from point ``p`` to the nearest obstacle surface (negative inside)."""
    a, b, r = scene.capsules[:, 0:3], scene.capsules[:, 3:6], scene.capsules[:, 6]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1) - r))


def _line_collides(checker, qa: np.ndarray, qb: np.ndarray, reach: np.ndarray, step: float) -> bool:
    """True when coal finds contact at one of the samples of the straight move qa -> qb.

    Samples are spaced so that no point of the arm moves more than ``step`` metres between
    two of them (``Chain.reach`` bounds the motion), so a contact deeper than about ``step``
    cannot fall between samples; a shallower graze may, which only makes the answer
    conservative (a line called blocked is blocked).
    """
    n = max(2, int(math.ceil(float(reach @ np.abs(qb - qa)) / step)) + 1)
    for t in np.linspace(0.0, 1.0, n)[1:-1]:
        if checker.clearance(qa + t * (qb - qa)) <= 0.0:
            return True
    return False


def _sample_ends(
    rng: np.random.Generator,
    scene: Scene,
    box,
    *,
    min_clearance: float,
    fruit_distance: float,
    start_standoff: float,
    require_blocked: bool,
    max_samples: int,
    name: str,
):
    """Rejection-sample a goal (tool at a fruit in the canopy) and a start (tool outside).

    Candidates are drawn uniformly in ``WORK_RANGES`` (clipped to the URDF limits). A
    candidate is rejected when any link capsule's axis dips below the base plane (z < 0), when
    coal finds no more than ``min_clearance`` between the arm and an obstacle of the canopy,
    or when the arm is not free in the robot's own world (its surroundings and itself). The goal
    (drawn first) also needs the tool point, the fruit's centre, inside ``box`` and within
    ``fruit_distance`` of an obstacle surface: a fruit hanging among the leaves. The start
    needs the tool point outside ``box`` and at least ``start_standoff`` from every obstacle.
    With ``require_blocked`` a start is kept only when coal finds contact on the straight
    joint-space line to the goal (sampled every 5 mm of arm motion); otherwise the next start
    is drawn for the same goal. Raises ``ValueError`` when ``max_samples`` candidates (goal
    and start draws together) were not enough.
    """
    robot = load_robot()
    ranges = np.array(WORK_RANGES, dtype=float)
    lo = np.maximum(robot.lower, ranges[:, 0])
    hi = np.minimum(robot.upper, ranges[:, 1])
    # the canopy alone decides clearance and blocking; the robot's world only validity
    checker = CollisionChecker(robot, scene, environment=Environment(), self_collision=False)
    world = CollisionChecker(robot, Scene.empty())
    data = robot.model.createData()
    moving = robot.chain.cap_joint >= 0

    def candidate(kind: str) -> np.ndarray | None:
        q = rng.uniform(lo, hi)
        ca, cb = link_segments(robot.chain, q)
        if min(ca[moving, 2].min(), cb[moving, 2].min()) < 0.0:
            return None
        tool = robot.tool_pose(q, data).translation
        if kind == "goal":
            if not _in_box(tool, box) or _point_clearance(scene, tool) > fruit_distance:
                return None
        elif _in_box(tool, box) or _point_clearance(scene, tool) < start_standoff:
            return None
        if checker.clearance(q) <= min_clearance or world.clearance(q) <= 0.0:
            return None
        return q

    goal = None
    for _ in range(max_samples):
        if goal is None:
            goal = candidate("goal")
            continue
        start = candidate("start")
        if start is None:
            continue
        if not require_blocked or _line_collides(checker, start, goal, robot.chain.reach, 0.005):
            return start, goal
    raise ValueError(
        f"{name}: no {'blocked ' if require_blocked else ''}start/goal pair within"
        f" {max_samples} samples (canopy too dense or too sparse for the arm)"
    )


def random_canopy(
    seed: int,
    n_spheres: int = 60,
    n_segments: int = 20,
    *,
    radius_range: tuple[float, float] = (0.03, 0.10),
    branch_radius_range: tuple[float, float] = BRANCH_RADIUS_RANGE,
    branch_length_range: tuple[float, float] = (0.15, 0.35),
    box=CANOPY_BOX,
    min_clearance: float = 0.01,
    fruit_distance: float = 0.08,
    start_standoff: float = 0.05,
    require_blocked: bool = True,
    max_samples: int = 200_000,
) -> Scenario:
    """A seeded PSE citrus canopy in front of the EC63, with a start and a fruit to reach.

    Construction (everything drawn from the private ``np.random.default_rng(seed)``, in this
    order, so a seed always gives the same scenario):

    1. Foliage: ``n_spheres`` spheres, centres uniform in ``box`` (``CANOPY_BOX``: x 0.25 to
       0.8 m in front of the base, y +-0.5 m, z 0.1 to 0.9 m), radii uniform in
       ``radius_range`` (metres).
    2. Branches: ``n_segments`` segments of radius in ``branch_radius_range`` (5 to 15 mm),
       rooted in the far half of the box and growing ``branch_length_range`` metres back
       towards the robot with up to 45 degrees of spread (see ``_branches``).
    3. Goal and start by rejection sampling (``_sample_ends``): joints uniform in the picking
       ranges ``WORK_RANGES`` (3 to 3.5 rad between two draws), the arm above its base plane
       and more than ``min_clearance`` (1 cm) from every obstacle by coal. The goal puts the
       tool point inside the box within ``fruit_distance`` of foliage or a branch (a fruit
       among the leaves); the start puts it outside the box and ``start_standoff`` clear of
       everything. With ``require_blocked`` (default) the pair is kept only when the straight
       joint-space line from start to goal hits an obstacle (coal, sampled every 5 mm of arm
       motion), so the planner must go round.

    Raises ``ValueError`` when no such pair turns up within ``max_samples`` candidates.
    """
    rng = np.random.default_rng(seed)
    spheres = _foliage(rng, box, n_spheres, radius_range)
    segments = _branches(rng, box, n_segments, branch_radius_range, branch_length_range)
    scene = Scene.from_primitives(spheres, segments)
    name = f"random_canopy(seed={seed}, {n_spheres}+{n_segments})"
    start, goal = _sample_ends(
        rng, scene, box, min_clearance=min_clearance, fruit_distance=fruit_distance,
        start_standoff=start_standoff, require_blocked=require_blocked,
        max_samples=max_samples, name=name,
    )
    return Scenario(name=name, scene=scene, start=start, goal=goal)


def large_canopy(
    seed: int,
    n_primitives: int = 500,
    *,
    segment_share: float = 0.1,
    radius_range: tuple[float, float] = (0.03, 0.10),
    box=LARGE_CANOPY_BOX,
    require_blocked: bool = True,
    max_samples: int = 200_000,
) -> Scenario:
    """A seeded canopy of ``n_primitives`` obstacles over a volume mostly beyond the arm's reach.

    The construction is ``random_canopy``'s over ``LARGE_CANOPY_BOX`` (x 0.25 to 1.8 m,
    y +-1 m, z 0.1 to 1.6 m: a stretch of hedgerow, 10 times the small box's volume): a share
    ``segment_share`` of the primitives are thin branches (5 to 15 mm, 0.15 to 0.5 m long),
    the rest foliage spheres with radii in ``radius_range``. The density is about 0.6 times the
    small canopy's, and most obstacles lie farther from the shoulder than the arm's reach plus
    the influence distance, so a planner that drops them pays only for the ones nearby. Start
    and goal are sampled as in ``random_canopy`` (goal: tool at a fruit inside the box and
    within reach; start: tool outside the box).
    """
    rng = np.random.default_rng(seed)
    n_segments = int(round(segment_share * n_primitives))
    n_spheres = n_primitives - n_segments
    spheres = _foliage(rng, box, n_spheres, radius_range)
    segments = _branches(rng, box, n_segments, BRANCH_RADIUS_RANGE, (0.15, 0.5))
    scene = Scene.from_primitives(spheres, segments)
    name = f"large_canopy(seed={seed}, {n_primitives})"
    start, goal = _sample_ends(
        rng, scene, box, min_clearance=0.01, fruit_distance=0.08, start_standoff=0.05,
        require_blocked=require_blocked, max_samples=max_samples, name=name,
    )
    return Scenario(name=name, scene=scene, start=start, goal=goal)
