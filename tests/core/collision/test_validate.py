"""Path validation against an independent coal computation and dense sampling.

The reference here never goes through ``app.core.collision.validate``: it places the URDF's
capsules with ``pin.updateGeometryPlacements`` and calls ``coal.distance`` pair by pair, for the
full model: the scene, the robot's surroundings (read from ``robot.environment``: boxes, the
mounting plane as a half-space) and every link pair the SRDF leaves enabled.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from app.core.collision.environment import Environment
from app.core.collision.geometry import link_segments
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker, validate_path
from app.core.collision.world import collision_model

_REQ = coal.DistanceRequest()

# arm raised a little with the elbow bent: the forearm runs about 0.26-0.50 m out at z ~ 0.2 m
BASE = np.array([0.0, -0.3, 0.6, 0.0, 0.0, 0.0])


def _q(theta1: float, **joints: float) -> np.ndarray:
    q = BASE.copy()
    q[0] = theta1
    for name, value in joints.items():
        q[int(name[1:]) - 1] = value
    return q


def _coal_obstacle(row):
    a, b, r = row[0:3], row[3:6], float(row[6])
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        return coal.Sphere(r), coal.Transform3s(np.eye(3), a.copy())
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), (b - a) / length).matrix()
    return coal.Capsule(r, length), coal.Transform3s(rot, 0.5 * (a + b))


class Reference:
    """Independent clearance of the full model, with coal directly, pair by pair."""

    def __init__(self, robot, scene: Scene, *, world: bool = True):
        self.robot = robot
        self.data = robot.model.createData()
        self.gdata = robot.geom.createData()
        names = [o.name for o in robot.geom.geometryObjects]
        self.obstacles = [(_coal_obstacle(row), ()) for row in scene.capsules]
        self.self_pairs = []
        if world:
            for e in robot.environment.entries:
                exempt = tuple(names.index(n) for n in e.exempt)
                if e.type == "plane":
                    shape = coal.Halfspace(np.array([0.0, 0.0, 1.0]), e.height)
                    self.obstacles.append(((shape, coal.Transform3s()), exempt))
                elif e.type == "box":
                    rot, c, h = e.box[3:12].reshape(3, 3), e.box[0:3], e.box[12:15]
                    self.obstacles.append(((coal.Box(2 * h), coal.Transform3s(rot, c)), exempt))
                else:
                    self.obstacles.append((_coal_obstacle(e.capsule), exempt))
            # every pair of capsules on different links that the SRDF does not disable
            links = robot.capsule_links
            for a in range(len(links)):
                for b in range(a + 1, len(links)):
                    if links[a] != links[b] and frozenset((links[a], links[b])) not in robot.disabled_pairs:
                        self.self_pairs.append((a, b))

    def clearance(self, q) -> float:
        pin.updateGeometryPlacements(self.robot.model, self.data, self.robot.geom, self.gdata, np.asarray(q, float))
        tfs = [coal.Transform3s(m.rotation, m.translation) for m in self.gdata.oMg]
        objs = self.robot.geom.geometryObjects
        best = np.inf
        for k, obj in enumerate(objs):
            for (shape, otf), exempt in self.obstacles:
                if k not in exempt:
                    best = min(best, coal.distance(obj.geometry, tfs[k], shape, otf, _REQ,
                                                   coal.DistanceResult()))
        for a, b in self.self_pairs:
            best = min(best, coal.distance(objs[a].geometry, tfs[a], objs[b].geometry, tfs[b], _REQ,
                                           coal.DistanceResult()))
        return best

    def segment_min(self, qa, qb, samples: int = 300) -> float:
        return min(self.clearance(qa + t * (qb - qa)) for t in np.linspace(0.0, 1.0, samples))

    def path_min(self, path, samples_per_segment: int = 60) -> float:
        return min(self.segment_min(a, b, samples_per_segment) for a, b in zip(path[:-1], path[1:]))


def _alone(robot, scene: Scene):
    """The scene without the robot's surroundings and self-collision: what these tests of the
    validator's own logic (thinning, filtering, bisection) are about."""
    return collision_model(robot, scene, Environment(), influence=np.inf, self_collision=False)


def _far_scene() -> Scene:
    # canopy spheres and a branch away from the sweep of the forearm below
    return Scene.from_primitives(
        spheres=[[-0.45, 0.0, 0.3, 0.1], [0.1, -0.65, 0.5, 0.08], [0.0, 0.0, 0.85, 0.1]],
        segments=[[0.75, -0.4, 0.0, 0.75, 0.4, 0.0, 0.01]],
    )


def _thin_branch_scene(robot) -> tuple[Scene, np.ndarray]:
    """A vertical 5 mm branch through the forearm's midpoint at theta1 = 0."""
    ca, cb = link_segments(robot.chain, _q(0.0))
    forearm_mid = 0.5 * (ca[2] + cb[2])
    a = forearm_mid - [0.0, 0.0, 0.12]
    b = forearm_mid + [0.0, 0.0, 0.12]
    return Scene.from_primitives(segments=[np.concatenate([a, b, [0.005]])]), forearm_mid


def test_known_free_path_is_accepted(robot):
    scene = _far_scene()
    path = np.linspace(_q(-0.6), _q(0.6), 40)
    path[:, 1] += 0.05 * np.sin(np.linspace(0, np.pi, 40))  # not a straight line
    ref = Reference(robot, scene, world=False)
    assert ref.path_min(path, 20) > 0.02, "the scenario itself must be free"
    report = validate_path(robot, _alone(robot, scene), path)
    assert report.valid, report.failure
    assert report.failure is None and report.checked > 0
    # the clearance it reports was measured at configurations of the path, so it is no lower
    # than the true minimum along it (obstacles its filter dropped are not counted: here all
    # are farther than its skin, and it reports inf)
    assert report.min_clearance >= ref.path_min(path, 20) - 1e-6


def test_waypoint_in_collision_is_rejected(robot):
    path = np.linspace(_q(-0.6), _q(0.6), 30)
    ca, cb = link_segments(robot.chain, path[12])
    forearm_mid = 0.5 * (ca[2] + cb[2])
    scene = Scene.from_primitives(spheres=[np.concatenate([forearm_mid, [0.02]])])
    ref = Reference(robot, scene, world=False)
    assert ref.clearance(path[0]) > 0 and ref.clearance(path[-1]) > 0
    assert ref.clearance(path[12]) < 0
    report = validate_path(robot, _alone(robot, scene), path)
    assert not report.valid
    assert "collision" in report.failure
    assert len(report.waypoints) == 0


def test_thin_branch_between_two_free_waypoints_is_rejected(robot):
    scene, mid = _thin_branch_scene(robot)
    qa, qb = _q(-0.45), _q(0.45)
    ref = Reference(robot, scene, world=False)
    # both ends are well clear: a validator that only looked at the waypoints would pass it
    assert ref.clearance(qa) > 0.05 and ref.clearance(qb) > 0.05
    # dense sampling shows the straight joint-space move cuts through the branch
    samples = [ref.clearance(qa + t * (qb - qa)) for t in np.linspace(0, 1, 401)]
    assert min(samples) < -0.02
    assert ref.clearance(0.5 * (qa + qb)) < 0
    report = validate_path(robot, _alone(robot, scene), np.array([qa, qb]))
    assert not report.valid
    assert "segment 0-1" in report.failure, "rejected for the sweep, not for a waypoint"
    assert len(report.waypoints) == 0
    # the same move in coarse steps, every waypoint free: the middle step still crosses it
    coarse = np.array([qa, _q(-0.2), _q(0.2), qb])
    assert min(ref.clearance(q) for q in coarse) > 0.01
    report = validate_path(robot, _alone(robot, scene), coarse)
    assert not report.valid and "segment 1-2" in report.failure


def _polyline_distance(p, poly) -> float:
    best = np.inf
    for a, b in zip(poly[:-1], poly[1:]):
        ab = b - a
        den = float(ab @ ab)
        t = 0.0 if den == 0 else min(1.0, max(0.0, float((p - a) @ ab) / den))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


@pytest.mark.parametrize("tolerance", [0.002, 0.005, 0.02])
def test_thinning_stays_within_tolerance_and_keeps_ends(robot, tolerance):
    scene = _far_scene()
    t = np.linspace(0.0, 1.0, 150)[:, None]
    wiggle = np.zeros((1, 6))
    wiggle[0, [1, 2, 4]] = (0.03, -0.05, 0.2)
    path = _q(-0.6) + t * (_q(0.6, q4=0.5) - _q(-0.6)) + np.sin(3 * np.pi * t) * wiggle
    report = validate_path(robot, _alone(robot, scene), path, tolerance=tolerance)
    assert report.valid, report.failure
    w = report.waypoints
    assert np.array_equal(w[0], path[0]) and np.array_equal(w[-1], path[-1])
    assert 2 <= len(w) < len(path)
    # every kept waypoint is one of the input's, in order
    idx = [int(np.flatnonzero((path == row).all(axis=1))[0]) for row in w]
    assert idx == sorted(idx) and len(set(idx)) == len(idx)
    # every input iterate lies within tolerance of the returned polyline
    worst = max(_polyline_distance(p, w) for p in path)
    assert worst <= tolerance * (1 + 1e-9)
    # and the returned polyline is collision-free by dense sampling
    assert Reference(robot, scene, world=False).path_min(w, 40) > 0


def test_single_segment_path_keeps_both_ends(robot):
    path = np.array([_q(-0.2), _q(0.2)])
    report = validate_path(robot, _alone(robot, _far_scene()), path)
    assert report.valid
    assert np.array_equal(report.waypoints, path)


def test_min_clearance_is_enforced_for_obstacles_beyond_the_filter_skin(robot):
    # a sphere 70 mm above the arm's highest point: free, but closer than a required 100 mm
    q = _q(0.0)
    ca, cb = link_segments(robot.chain, q)
    top_k = int(np.argmax(np.maximum(ca[:, 2], cb[:, 2]) + robot.chain.cap_radius))
    top = ca[top_k] if ca[top_k, 2] >= cb[top_k, 2] else cb[top_k]
    z_top = top[2] + robot.chain.cap_radius[top_k]
    scene = Scene.from_primitives(spheres=[[top[0], top[1], z_top + 0.07 + 0.03, 0.03]])
    true_clearance = Reference(robot, scene, world=False).clearance(q)
    assert 0.06 < true_clearance < 0.1
    path = np.array([q, _q(0.01)])
    assert validate_path(robot, _alone(robot, scene), path, min_clearance=0.05).valid
    report = validate_path(robot, _alone(robot, scene), path, min_clearance=0.1)
    assert not report.valid, "a configuration 70 mm from the sphere passed a 100 mm requirement"
    assert report.min_clearance == pytest.approx(true_clearance, abs=1e-6)


def _lift_turn_lower_path() -> np.ndarray:
    """Iterates that lift the arm nearly upright at theta1 = -1.45, turn it to +1.45 and lower
    it again: every iterate keeps the arm's bounding box short of the thin branch in front."""
    low_a, low_b = _q(-1.45), _q(1.45)
    up_a, up_b = _q(-1.45, q2=-1.5, q3=0.0), _q(1.45, q2=-1.5, q3=0.0)
    return np.vstack([np.linspace(low_a, up_a, 60), np.linspace(up_a, up_b, 60)[1:],
                      np.linspace(up_b, low_b, 60)[1:]])


def test_large_tolerance_chord_is_checked_against_every_obstacle(robot):
    # With a tolerance larger than the lift, the thinned chord from the first to the last
    # iterate swings the lowered arm straight through the branch. Whatever the tolerance,
    # what comes back must be free.
    path = _lift_turn_lower_path()
    scene, _ = _thin_branch_scene(robot)
    ref = Reference(robot, scene, world=False)
    assert ref.path_min(path, 6) > 0.05, "the iterates themselves keep well clear"
    assert ref.segment_min(path[0], path[-1], 101) < 0, "the chord between the ends collides"
    report = validate_path(robot, _alone(robot, scene), path, tolerance=1.8)
    assert report.valid, report.failure
    assert ref.path_min(report.waypoints, 60) > 0, "a returned segment cuts the branch"


def test_checker_clearance_matches_coal(robot):
    rng = np.random.default_rng(41)
    centre = np.array([0.3, 0.0, 0.3])
    sph = np.column_stack([centre + rng.uniform(-0.5, 0.5, (8, 3)), rng.uniform(0.01, 0.1, 8)])
    a = centre + rng.uniform(-0.5, 0.5, (5, 3))
    seg = np.column_stack([a, a + rng.uniform(-0.3, 0.3, (5, 3)), rng.uniform(0.003, 0.02, 5)])
    scene = Scene.from_primitives(sph, seg)
    checker = CollisionChecker(robot, scene)
    ref = Reference(robot, scene)
    mask = np.zeros(len(scene), dtype=bool)
    mask[[1, 4, 9, 12]] = True
    masked = CollisionChecker(robot, scene, mask)
    ref_masked = Reference(robot, Scene(scene.capsules[mask], 0))
    alone = CollisionChecker(robot, scene, environment=Environment(), self_collision=False)
    ref_alone = Reference(robot, scene, world=False)
    signs = set()
    for q in rng.uniform(robot.lower, robot.upper, size=(40, 6)):
        c = checker.clearance(q)
        assert c == pytest.approx(ref.clearance(q), abs=1e-6)
        assert masked.clearance(q) == pytest.approx(ref_masked.clearance(q), abs=1e-6)
        assert alone.clearance(q) == pytest.approx(ref_alone.clearance(q), abs=1e-6)
        signs.add(c > 0)
    assert signs == {True, False}, "both free and colliding configurations were compared"
    assert checker.evaluations == 40
    nothing = CollisionChecker(robot, Scene.empty(), environment=Environment(), self_collision=False)
    assert nothing.clearance(np.zeros(6)) == np.inf


@pytest.mark.serial  # its build is timed: alone on the machine (`make test`'s second run)
def test_checker_in_chunks_matches_coal_and_builds_in_linear_time(robot):
    """More obstacles than one of the checker's GeometryModels holds (issue 15: one model of
    2000 spheres took 2-4 s to build, pinocchio's addGeometryObject being quadratic in the
    model's size): the least distance, every pair's distance and its kind still agree with coal
    pair by pair, and 2000 spheres build in well under a second."""
    from app.core.collision import certify as K
    from app.core.collision.validate import _CHUNK

    rng = np.random.default_rng(43)
    n = 3 * _CHUNK + 7
    centre = np.array([0.3, 0.0, 0.3])
    sph = np.column_stack([centre + rng.uniform(-0.6, 0.6, (n, 3)), rng.uniform(0.005, 0.02, n)])
    scene = Scene.from_primitives(sph)
    checker = CollisionChecker(robot, scene)
    assert len(checker._chunks) == 4
    ref = Reference(robot, scene)
    for q in rng.uniform(robot.lower, robot.upper, size=(10, 6)):
        assert checker.clearance(q) == pytest.approx(ref.clearance(q), abs=1e-6)
        d = checker.distances(q)
        assert len(d) == checker.n_pairs == len(checker.kinds)
        scene_pairs = d[checker.kinds == K.SCENE]
        assert len(scene_pairs) == n * robot.geom.ngeoms
        # ``pairs`` numbers the others as one model would: the last obstacle is n_arm + n - 1
        last = Reference(robot, Scene.from_primitives(sph[-1:]), world=False)
        of_last = [i for i, (_a, b) in enumerate(checker.pairs) if b == robot.geom.ngeoms + n - 1]
        assert len(of_last) == robot.geom.ngeoms
        assert d[of_last].min() == pytest.approx(last.clearance(q), abs=1e-6)

    import time
    big = Scene.from_primitives(np.column_stack([rng.uniform(-0.8, 0.8, (2000, 3)),
                                                 rng.uniform(0.02, 0.05, 2000)]))
    model = collision_model(robot, big, influence=np.inf)
    t0 = time.perf_counter()
    CollisionChecker(robot, model)
    assert time.perf_counter() - t0 < 1.0, "2000 obstacles took seconds: quadratic build again"


@pytest.mark.parametrize("self_collision", [True, False])
def test_path_slacks_are_each_configurations_slacks(robot, self_collision):
    """``CollisionChecker.path_slacks`` (the validator's loop over its configurations) gives
    row by row exactly what ``slacks`` gives, the least clearance among them and one
    evaluation per row, with the self pairs (its bound loop) and without (``slacks`` itself)."""
    from app.core.scenarios import paper_table6

    sc = paper_table6()
    model = collision_model(robot, sc.scene, sc.environment(robot), influence=np.inf,
                            self_collision=self_collision)
    checker = CollisionChecker(robot, model)
    path = np.ascontiguousarray(np.linspace(sc.start, sc.goal, 12))
    slack, least = checker.path_slacks(path, 0.003)
    evaluations = checker.evaluations
    rows, clearances = [], []
    for q in path:
        rows.append(checker.slacks(q, 0.003))
        clearances.append(checker.last_clearance)
    assert np.array_equal(slack, np.array(rows))
    assert least == min(clearances)
    assert evaluations == len(path) and checker.evaluations == 2 * len(path)
