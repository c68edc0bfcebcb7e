"""The capsule distance kernel against coal, on random, parallel and degenerate pairs.

Coal computes capsule/capsule and sphere/capsule distances analytically and signed, so it is
the reference for clearance; nearest points and normals are checked by elementary geometry and
by finite differences of coal's distance.
"""

from __future__ import annotations

from fractions import Fraction

import coal
import numpy as np
import pinocchio as pin
import pytest

from app.core.collision.geometry import capsule_pair, clearances, link_segments
from app.core.collision.scene import Scene

_REQ = coal.DistanceRequest()


def coal_shape(a, b, r):
    """A coal shape and placement for the segment a-b swept by radius r (a sphere if a == b)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        return coal.Sphere(r), coal.Transform3s(np.eye(3), a)
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), (b - a) / length).matrix()
    return coal.Capsule(r, length), coal.Transform3s(rot, 0.5 * (a + b))


def coal_distance(c1, c2) -> float:
    s1, t1 = coal_shape(*c1)
    s2, t2 = coal_shape(*c2)
    res = coal.DistanceResult()
    return coal.distance(s1, t1, s2, t2, _REQ, res)


def point_segment_distance(p, a, b) -> float:
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / den))
    return float(np.linalg.norm(p - (a + t * ab)))


def exact_segment_distance(a1, b1, a2, b2) -> float:
    """Segment-to-segment distance in exact rational arithmetic (then one rounding).

    The minimum is at an endpoint against the other segment or at the interior stationary
    point; with fractions no near-parallel cancellation can bite. Coal's analytic capsule
    distance errs by up to ~7e-7 m on nearly parallel pairs, so this is the tight reference.
    """
    p1, q1, p2, q2 = ([Fraction(float(x)) for x in v] for v in (a1, b1, a2, b2))

    def dot(u, v):
        return sum(x * y for x, y in zip(u, v))

    def sub(u, v):
        return [x - y for x, y in zip(u, v)]

    def point_seg2(p, a, b):
        ab = sub(b, a)
        den = dot(ab, ab)
        t = Fraction(0) if den == 0 else min(Fraction(1), max(Fraction(0), dot(sub(p, a), ab) / den))
        d = sub(p, [x + t * y for x, y in zip(a, ab)])
        return dot(d, d)

    best = min(point_seg2(p1, p2, q2), point_seg2(q1, p2, q2),
               point_seg2(p2, p1, q1), point_seg2(q2, p1, q1))
    d1, d2, r = sub(q1, p1), sub(q2, p2), sub(p1, p2)
    a, e, b, c, f = dot(d1, d1), dot(d2, d2), dot(d1, d2), dot(d1, r), dot(d2, r)
    den = a * e - b * b
    if den != 0:
        s, t = (b * f - c * e) / den, (a * f - b * c) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            d = [x + s * y - (z + t * w) for x, y, z, w in zip(p1, d1, p2, d2)]
            best = min(best, dot(d, d))
    return float(best) ** 0.5


def _exact_tol(link, obst) -> float:
    """Kernel vs exact: rounding, plus what the kernel's two thresholds allow by design.

    A link shorter than 1e-7 m is treated as a point (error <= its length); axes with
    sin^2 of their angle <= 1e-14 are treated as parallel (Ericson's fallback s = 0 then
    costs at most the link's length times sin, <= 1e-7 * length).
    """
    d1 = np.asarray(link[1], float) - np.asarray(link[0], float)
    d2 = np.asarray(obst[1], float) - np.asarray(obst[0], float)
    l1, l2 = float(np.linalg.norm(d1)), float(np.linalg.norm(d2))
    tol = 1e-12
    if l1 <= 1e-7:
        tol += l1
    elif l2 > 1e-7 and float(np.linalg.norm(np.cross(d1, d2))) ** 2 <= 1e-14 * (l1 * l2) ** 2 * 1.01:
        tol += 1e-7 * l1
    return tol


def kernel(c1, c2):
    on_link, normal = np.empty(3), np.empty(3)
    (a1, b1, r1), (a2, b2, r2) = c1, c2
    c = capsule_pair(np.asarray(a1, float), np.asarray(b1, float), float(r1),
                     np.asarray(a2, float), np.asarray(b2, float), float(r2), on_link, normal)
    return c, on_link, normal


def _unit(rng):
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def _perp(rng, d):
    v = rng.standard_normal(3)
    v -= (v @ d) * d
    return v / np.linalg.norm(v)


def make_cases(seed: int, count: int) -> list[tuple[str, tuple, tuple]]:
    """(kind, link, obstacle) triples; each capsule is (a, b, r) in metres."""
    rng = np.random.default_rng(seed)
    out = []
    kinds = ["general", "parallel", "antiparallel", "collinear", "nearly_parallel",
             "crossing", "obstacle_sphere", "link_sphere", "both_spheres", "tiny_link"]
    for i in range(count):
        kind = kinds[i % len(kinds)]
        r1, r2 = rng.uniform(0.005, 0.08, 2)
        a1 = rng.uniform(-0.5, 0.5, 3)
        d = _unit(rng)
        l1 = rng.uniform(0.02, 0.4)
        b1 = a1 + l1 * d
        if kind == "general":
            a2 = rng.uniform(-0.5, 0.5, 3)
            b2 = a2 + rng.uniform(0.0, 0.4) * _unit(rng)
        elif kind in ("parallel", "antiparallel", "nearly_parallel"):
            off = _perp(rng, d) * rng.uniform(0.0, 0.3)
            a2 = a1 + off + d * rng.uniform(-0.5, 0.5)
            e = d if kind != "antiparallel" else -d
            if kind == "nearly_parallel":
                e = e + _perp(rng, d) * 10.0 ** rng.uniform(-10, -5)
                e /= np.linalg.norm(e)
            b2 = a2 + rng.uniform(0.01, 0.4) * e
        elif kind == "collinear":
            a2 = b1 + d * rng.uniform(0.0, 0.3) * (1 if rng.random() < 0.5 else -1)
            b2 = a2 + d * rng.uniform(0.01, 0.3) * (1 if rng.random() < 0.5 else -1)
        elif kind == "crossing":
            # perpendicular axes whose common normal meets both segments' interiors
            e = _perp(rng, d)
            n = np.cross(d, e)
            mid = a1 + d * l1 * rng.uniform(0.1, 0.9) + n * rng.uniform(-0.3, 0.3)
            l2 = rng.uniform(0.02, 0.4)
            a2 = mid - e * l2 * rng.uniform(0.1, 0.9)
            b2 = a2 + e * l2
        elif kind == "obstacle_sphere":
            a2 = a1 + rng.uniform(-0.4, 0.4, 3)
            b2 = a2.copy()
        elif kind == "link_sphere":
            b1 = a1.copy()
            a2 = a1 + rng.uniform(-0.4, 0.4, 3)
            b2 = a2 + rng.uniform(0.0, 0.3) * _unit(rng)
        elif kind == "both_spheres":
            b1 = a1.copy()
            a2 = a1 + rng.uniform(-0.3, 0.3, 3)
            b2 = a2.copy()
        else:  # tiny_link: below the kernel's degeneracy threshold (1e-7 m)
            b1 = a1 + 1e-9 * d
            a2 = a1 + rng.uniform(-0.4, 0.4, 3)
            b2 = a2 + rng.uniform(0.0, 0.3) * _unit(rng)
        out.append((kind, (a1, b1, r1), (a2, b2, r2)))
    return out


CASES = make_cases(seed=21, count=1500)
FREE = [c for c in CASES if coal_distance(c[1], c[2]) > 1e-5]
PENETRATING = [c for c in CASES if coal_distance(c[1], c[2]) < -1e-5]


def test_case_mix_is_rich():
    kinds = {k for k, _, _ in FREE}
    assert len(FREE) >= 300 and len(PENETRATING) >= 100
    assert kinds == {k for k, _, _ in CASES}, "every kind of pair has free cases"
    assert sum(k in ("parallel", "antiparallel", "collinear", "nearly_parallel") for k, _, _ in FREE) >= 60


def test_free_clearance_point_and_normal_match_coal():
    eps = 1e-6
    for kind, link, obst in FREE:
        c, on_link, normal = kernel(link, obst)
        ref = coal_distance(link, obst)
        assert abs(c - ref) <= 1e-6, (kind, c, ref)
        a1, b1, r1 = link
        a2, b2, r2 = obst
        exact = exact_segment_distance(a1, b1, a2, b2) - r1 - r2
        assert abs(c - exact) <= _exact_tol(link, obst), (kind, c, exact)
        # the reported point is on the link's surface, and it is the nearest one: its distance
        # to the obstacle's surface is the clearance
        assert abs(point_segment_distance(on_link, a1, b1) - r1) <= 1e-9, kind
        assert abs(point_segment_distance(on_link, a2, b2) - r2 - c) <= 1e-9, kind
        assert abs(np.linalg.norm(normal) - 1.0) <= 1e-12
        # the normal is the gradient of the clearance w.r.t. translating the link
        grad = np.empty(3)
        for ax in range(3):
            step = np.zeros(3)
            step[ax] = eps
            up = coal_distance((a1 + step, b1 + step, r1), obst)
            down = coal_distance((a1 - step, b1 - step, r1), obst)
            grad[ax] = (up - down) / (2 * eps)
        assert np.allclose(grad, normal, atol=1e-5), (kind, grad, normal)
        moved = coal_distance((a1 + eps * normal, b1 + eps * normal, r1), obst)
        assert abs((moved - ref) - eps) <= 1e-8, kind


def test_penetrating_clearance_is_coal_signed_distance():
    for kind, link, obst in PENETRATING:
        c, on_link, normal = kernel(link, obst)
        ref = coal_distance(link, obst)
        assert c < 0.0, kind
        assert abs(c - ref) <= 1e-6, (kind, c, ref)
        exact = exact_segment_distance(*link[:2], *obst[:2]) - link[2] - obst[2]
        assert abs(c - exact) <= _exact_tol(link, obst), (kind, c, exact)
        assert abs(point_segment_distance(on_link, link[0], link[1]) - link[2]) <= 1e-9
        assert np.isfinite(normal).all() and abs(np.linalg.norm(normal) - 1.0) <= 1e-12


@pytest.mark.parametrize(
    "link, obst",
    [
        # axes cross: the normal is undefined, the kernel must still return a finite unit one
        (((0, 0, -0.1), (0, 0, 0.1), 0.02), ((-0.1, 0, 0), (0.1, 0, 0), 0.01)),
        # both spheres at the same centre
        (((0.1, 0.2, 0.3), (0.1, 0.2, 0.3), 0.02), ((0.1, 0.2, 0.3), (0.1, 0.2, 0.3), 0.01)),
        # sphere centre on the link's axis
        (((0, 0, 0), (0.3, 0, 0), 0.05), ((0.1, 0, 0), (0.1, 0, 0), 0.01)),
    ],
)
def test_touching_axes_give_finite_unit_normal(link, obst):
    c, on_link, normal = kernel(link, obst)
    assert c == pytest.approx(-(link[2] + obst[2]), abs=1e-12)
    assert c == pytest.approx(coal_distance(link, obst), abs=1e-9)
    assert abs(np.linalg.norm(normal) - 1.0) <= 1e-12
    a, b = np.asarray(link[0], float), np.asarray(link[1], float)
    assert abs(point_segment_distance(on_link, a, b) - link[2]) <= 1e-12


def _random_scene(rng, n_spheres: int, n_segments: int) -> Scene:
    centre = np.array([0.3, 0.0, 0.4])
    sph = np.column_stack([centre + rng.uniform(-0.6, 0.6, (n_spheres, 3)),
                           rng.uniform(0.005, 0.12, n_spheres)])
    a = centre + rng.uniform(-0.6, 0.6, (n_segments, 3))
    b = a + rng.uniform(-0.3, 0.3, (n_segments, 3))
    seg = np.column_stack([a, b, rng.uniform(0.005, 0.03, n_segments)])
    return Scene.from_primitives(sph, seg)


def test_link_segments_match_pinocchio_geometry(robot):
    model, geom = robot.model, robot.geom
    data, gdata = model.createData(), geom.createData()
    rng = np.random.default_rng(31)
    for q in rng.uniform(robot.lower, robot.upper, size=(50, 6)):
        ca, cb = link_segments(robot.chain, q)
        pin.updateGeometryPlacements(model, data, geom, gdata, q)
        for k, obj in enumerate(geom.geometryObjects):
            m = gdata.oMg[k]
            h = obj.geometry.halfLength
            np.testing.assert_allclose(ca[k], m.act(np.array([0, 0, -h])), atol=1e-12)
            np.testing.assert_allclose(cb[k], m.act(np.array([0, 0, h])), atol=1e-12)
            assert robot.chain.cap_radius[k] == obj.geometry.radius


def test_robot_clearances_match_pinocchio_compute_distances(robot):
    rng = np.random.default_rng(32)
    model = robot.model
    negatives = 0
    for trial in range(30):
        scene = _random_scene(rng, 6, 4)
        geom = robot.geom.copy()
        n_robot = robot.geom.ngeoms
        ids = []
        for i, (a, b, r) in enumerate(zip(scene.capsules[:, 0:3], scene.capsules[:, 3:6], scene.capsules[:, 6])):
            shape, tf = coal_shape(a, b, r)
            ids.append(geom.addGeometryObject(
                pin.GeometryObject(f"obs{i}", 0, pin.SE3(tf.getRotation(), tf.getTranslation()), shape)))
        for k in range(n_robot):
            for gid in ids:
                geom.addCollisionPair(pin.CollisionPair(k, gid))
        data, gdata = model.createData(), geom.createData()
        for q in rng.uniform(robot.lower, robot.upper, size=(5, 6)):
            clear, points, normals = clearances(robot.chain, scene, q)
            assert clear.shape == (n_robot, len(scene))
            best = pin.computeDistances(model, data, geom, gdata, q)
            ref = np.array([r.min_distance for r in gdata.distanceResults]).reshape(n_robot, len(ids))
            np.testing.assert_allclose(clear, ref, atol=1e-6, rtol=0)
            assert abs(clear.min() - gdata.distanceResults[best].min_distance) <= 1e-6
            negatives += int((ref < 0).any())
            # every nearest point lies on its link's capsule surface
            ca, cb = link_segments(robot.chain, q)
            for k in range(n_robot):
                for i in range(len(scene)):
                    assert abs(point_segment_distance(points[k, i], ca[k], cb[k])
                               - robot.chain.cap_radius[k]) <= 1e-9
    assert negatives > 0, "the random scenes include penetrating configurations"


def test_clearances_empty_scene(robot):
    clear, points, normals = clearances(robot.chain, Scene.empty(), np.zeros(6))
    assert clear.shape == (robot.geom.ngeoms, 0) and points.shape == (robot.geom.ngeoms, 0, 3)
