"""The one certification kernel against independent computations.

Distances are checked against coal (boxes, the plane, capsules), the broad phase against the
exhaustive evaluation, the motion bound of every slot against dense sampling of the motion it
bounds, and certified motions (grazing ones included) against dense coal sampling of the full
model: the scene, the robot's surroundings and every enabled self pair.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from app.core.collision import certify as K
from app.core.collision.environment import Environment
from app.core.collision.geometry import capsule_box, capsule_plane, link_segments
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import SELF_MARGIN, collision_model
from app.core.model.robot import load_robot
from app.core.scenarios import random_canopy

_REQ = coal.DistanceRequest()


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def canopy():
    return random_canopy(5, 40, 12)


def _coal_capsule(a, b, r):
    length = float(np.linalg.norm(b - a))
    if length < 1e-12:
        return coal.Sphere(r), coal.Transform3s(np.eye(3), a.copy())
    rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), (b - a) / length).matrix()
    return coal.Capsule(r, length), coal.Transform3s(rot, 0.5 * (a + b))


def _random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return pin.Quaternion(q[3], q[0], q[1], q[2]).matrix()


def test_a_workspace_derives_its_bounds_from_its_world(robot, canopy):
    """The compiled ``_workspace_geometry`` gives what the numpy expressions give: each capsule
    obstacle's middle and bounding radius, each arm capsule's half length, and each slot's
    capsule (a self pair's later link); with the fruit held too, and with no obstacle."""
    for world in (collision_model(robot, canopy.scene, influence=np.inf).world,
                  collision_model(robot, canopy.scene, influence=np.inf, held_radius=0.04).world,
                  collision_model(robot, Scene.empty(), Environment()).world):
        ws = K.workspace(world)
        obs = world.obstacles
        m = len(obs)
        if m:
            np.testing.assert_allclose(ws.omid, 0.5 * (obs[:, 0:3] + obs[:, 3:6]), atol=1e-15)
            np.testing.assert_allclose(
                ws.orad, 0.5 * np.linalg.norm(obs[:, 3:6] - obs[:, 0:3], axis=1) + obs[:, 6],
                atol=1e-15)
        else:
            assert ws.omid.shape == (1, 3) and ws.orad.shape == (1,)
        np.testing.assert_allclose(
            ws.chalf, 0.5 * np.linalg.norm(world.cap_b - world.cap_a, axis=1), atol=1e-15)
        a, b = world.self_pairs[:, 0], world.self_pairs[:, 1]
        later = np.where(world.cap_joint[b] >= world.cap_joint[a], b, a)
        k = len(world.cap_radius)
        np.testing.assert_array_equal(ws.slot_cap, np.concatenate([np.arange(k), later]))


# -- the primitive distances -------------------------------------------------------------------


def test_capsule_box_distance_agrees_with_coal():
    rng = np.random.default_rng(7)
    outside = inside = 0
    for _ in range(400):
        rot = _random_rotation(rng)
        c = rng.uniform(-0.3, 0.3, 3)
        h = rng.uniform(0.01, 0.3, 3)
        boxes = np.concatenate([c, rot.reshape(-1), h])[None, :]
        a = rng.uniform(-0.6, 0.6, 3)
        b = a + rng.uniform(-0.4, 0.4, 3) * (rng.uniform() > 0.1)  # some spheres too
        r = rng.uniform(0.005, 0.08)
        d, px, py, pz, nx, ny, nz = capsule_box(*a, *b, r, boxes, 0)
        shape, tf = _coal_capsule(a, b, r)
        ref = coal.distance(shape, tf, coal.Box(2 * h), coal.Transform3s(rot, c), _REQ,
                            coal.DistanceResult())
        if ref > 1e-9:
            outside += 1
            assert d == pytest.approx(ref, abs=1e-7)
            # the reported point is on the capsule's surface and the normal a unit vector
            assert np.linalg.norm([nx, ny, nz]) == pytest.approx(1.0)
        else:
            inside += 1
            assert d <= 1e-9, "a capsule touching the box must not report clearance"
    assert outside > 100 and inside > 15


def test_capsule_plane_distance_agrees_with_coal():
    rng = np.random.default_rng(8)
    for _ in range(200):
        a, b = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        r, height = rng.uniform(0.01, 0.08), rng.uniform(-0.1, 0.1)
        d = capsule_plane(*a, *b, r, height)[0]
        shape, tf = _coal_capsule(a, b, r)
        ref = coal.distance(shape, tf, coal.Halfspace(np.array([0.0, 0.0, 1.0]), height),
                            coal.Transform3s(), _REQ, coal.DistanceResult())
        if ref > 0.0:
            assert d == pytest.approx(ref, abs=1e-9)
        else:
            assert d <= 1e-12


# -- the whole model --------------------------------------------------------------------------


def test_kernel_clearance_agrees_with_coal_on_the_full_model(robot, canopy):
    model = collision_model(robot, canopy.scene, influence=np.inf)
    checker = CollisionChecker(robot, model)
    rng = np.random.default_rng(9)
    signs = set()
    for q in rng.uniform(robot.lower, robot.upper, (150, robot.nq)):
        mine, ref = model.clearance(q), checker.clearance(q)
        if ref > 1e-9:
            # exact where it matters: a box beyond BOX_CAP counts as BOX_CAP
            assert mine == pytest.approx(min(ref, K.BOX_CAP), abs=1e-7) or mine == pytest.approx(ref, abs=1e-7)
        else:
            assert mine <= 1e-9
        by_kind = model.clearance_by_kind(q)
        assert min(by_kind.values()) == pytest.approx(mine, abs=1e-12)
        signs.add(ref > 0)
    assert signs == {True, False}


def test_broad_phase_never_changes_the_minimum(robot, canopy):
    """``MIN`` mode skips obstacles that cannot hold the least clearance: the result equals the
    exhaustive ``ALL`` evaluation."""
    model = collision_model(robot, canopy.scene, influence=np.inf)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-2.5, 2.5, (300, robot.nq)):
        exhaustive = K.evaluate(model.world, model.ws, q, K.ALL, -1.0, -1.0, -1.0)
        assert K.clearance(model.world, model.ws, q) == pytest.approx(exhaustive, abs=1e-12)


def test_broad_phase_keeps_every_slot_exact(robot):
    """The certification adds each slot's travel bound to that slot's slack, so ``MIN`` mode
    (``slacks``) must give every capsule's own least clearance, not only the least of all: it
    equals the exhaustive ``ALL`` evaluation slot by slot on canopies, while it does skip
    obstacles (the broad phase is not vacuous). A bound on the least clearance alone, the
    broad phase before, let a capsule's slot leave out its nearest obstacle (29 of these
    1800 configurations, by up to 12 cm). The per-kind minima are exact too (the timed
    motion's report reads them in this mode): the surroundings' capsule is kept apart from the
    scene's, which a bound over both would let hide it."""
    skipped = 0
    # the surroundings as capsules only (the camera mast, and a rail along the deck), so that
    # their capsules hold the surroundings' minimum and the canopy is often nearer
    mast = Environment.parse([
        {"name": "camera_mast", "type": "capsule", "a": [-0.25, 0.4, -0.02],
         "b": [-0.25, 0.4, 0.9], "radius": 0.03},
        {"name": "rail", "type": "capsule", "a": [0.2, -0.45, 0.0], "b": [0.6, -0.45, 0.0],
         "radius": 0.02}])
    for seed in range(6):
        model = collision_model(robot, random_canopy(seed, n_spheres=40, n_segments=12).scene,
                                mast if seed % 2 else None, influence=np.inf)
        w, ws = model.world, model.ws
        out = np.empty(K.n_slots(w))
        rng = np.random.default_rng(seed)
        for q in rng.uniform(-2.5, 2.5, (300, robot.nq)):
            ws.near_min[:] = -1  # what the broad phase keeps is written over these
            K.slacks(w, ws, q, 0.0, out)
            skipped += int((ws.near_min < 0).sum())
            kinds = ws.kind_min.copy()
            K.evaluate(w, ws, q, K.ALL, -1.0, -1.0, -1.0)
            exhaustive = ws.slot_min.copy()
            exhaustive[len(w.cap_radius):] -= w.self_margin[0]
            np.testing.assert_allclose(out, exhaustive, rtol=0, atol=1e-12)
            np.testing.assert_allclose(kinds, ws.kind_min, rtol=0, atol=1e-12)
    assert skipped > 0


def test_the_first_contact_mode_agrees_with_the_exact_slacks(robot):
    """``free_slacks`` stops at the first pair within its margin (``FIRST``, the broad phase's
    upper bound included): it must call a configuration free exactly when ``slacks`` does,
    with the same slack in every slot, over worlds with every kind of body (the canopy's
    spheres and branches, the surroundings' boxes and plane, capsule surroundings, the arm's
    own pairs) and several margins, on configurations of every outcome."""
    mast = Environment.parse([
        {"name": "camera_mast", "type": "capsule", "a": [-0.25, 0.4, -0.02],
         "b": [-0.25, 0.4, 0.9], "radius": 0.03}])
    seen = {"free": 0, "scene": 0, "environment": 0, "self": 0}
    for seed in range(4):
        model = collision_model(robot, random_canopy(seed, n_spheres=40, n_segments=12).scene,
                                mast if seed % 2 else None, influence=np.inf)
        w, ws = model.world, model.ws
        exact, first = np.empty(K.n_slots(w)), np.empty(K.n_slots(w))
        rng = np.random.default_rng(seed)
        lo, hi = robot.lower, robot.upper
        for q in rng.uniform(lo, hi, (400, robot.nq)):
            for margin in (0.0, 0.002, 0.01, 0.05):
                least = K.slacks(w, ws, q, margin, exact)
                kinds = ws.kind_min.copy()
                got = K.free_slacks(w, ws, q, margin, first)
                if least > 0.0:
                    assert got == least
                    np.testing.assert_array_equal(first, exact)
                    seen["free"] += 1
                else:
                    assert got == -np.inf
                    # which kind was within its margin (the self pairs keep their own)
                    if kinds[K.SELF] - w.self_margin[0] <= 0.0:
                        seen["self"] += 1
                    elif kinds[K.SCENE] <= margin:
                        seen["scene"] += 1
                    else:
                        seen["environment"] += 1
    assert min(seen.values()) > 50, seen


def test_every_slot_bound_holds_against_dense_sampling(robot):
    """The stated motion bounds: a capsule's points move no farther than its slot's bound, and
    a self pair's distance changes by no more than the relative bound of its slot (the joints
    between the two links only), along random straight moves sampled 200 times each."""
    model = collision_model(robot, Scene.empty(), influence=np.inf)
    w = model.world
    ncap = len(w.cap_radius)
    rng = np.random.default_rng(11)
    tight = 0
    for _ in range(40):
        qa = rng.uniform(robot.lower, robot.upper)
        dq = rng.normal(0.0, 0.4, robot.nq)
        ca0, cb0 = link_segments(robot.chain, qa)
        d0 = _pair_distances(model, qa)
        for t in np.linspace(0.0, 1.0, 200)[1:]:
            q = qa + t * dq
            ca, cb = link_segments(robot.chain, q)
            bound = w.slot_weight @ np.abs(t * dq)
            moved = np.maximum(np.linalg.norm(ca - ca0, axis=1), np.linalg.norm(cb - cb0, axis=1))
            assert np.all(moved <= bound[:ncap] + 1e-12)
            change = np.abs(_pair_distances(model, q) - d0)
            assert np.all(change <= bound[ncap:] + 1e-12)
            tight = max(tight, float((change / np.maximum(bound[ncap:], 1e-12)).max()))
    assert tight > 0.3, "the relative bound is not vacuous"


def _lever_arm_bounds(model, qa, qb, dq):
    """Each slot's travel bound along a move of per-joint travel ``|dq|`` between ``qa`` and
    ``qb`` by the lever arms at the two ends (``certify.piece_bound_radii``, read slot by slot:
    with every other slot's slack huge, the bound returns ``-B_slot / 2``)."""
    w, ws = model.world, model.ws
    ra, rb = np.empty_like(ws.r_mid), np.empty_like(ws.r_mid)
    K._radii_at(w, ws, qa, ra)
    K._radii_at(w, ws, qb, rb)
    slots = w.slot_weight.shape[0]
    out = np.empty(slots)
    for s in range(slots):
        sa = np.full(slots, 1e9)
        sa[s] = 0.0
        out[s] = -2.0 * K.piece_bound_radii(w.slot_weight, ws.slot_cap, sa, sa, ra, rb,
                                            np.abs(dq))
    return out


def test_lever_arm_bounds_hold_against_dense_sampling(robot):
    """The certification's tighter bound (each joint's lever arm at the move's two ends,
    grown by what the joints after it can change it): a capsule's points move no farther, and
    a self pair's distance changes by no more, than its slot's bound, on random straight moves
    sampled 200 times each, with the fruit held too; and it is tighter than the whole arm's
    weights (about half on the wrist), or it would not be worth its kinematics."""
    ratios = []
    for held in (None, 0.04):
        model = collision_model(robot, Scene.empty(), influence=np.inf, held_radius=held)
        w = model.world
        ncap = len(w.cap_radius)
        rng = np.random.default_rng(12)
        for _ in range(40):
            qa = rng.uniform(robot.lower, robot.upper)
            dq = rng.normal(0.0, 0.3, robot.nq)
            ends0 = _ends(model, qa)
            d0 = _pair_distances(model, qa)
            bound_full = _lever_arm_bounds(model, qa, qa + dq, dq)
            weights = w.slot_weight @ np.abs(dq)
            live = weights > 0
            ratios += list(bound_full[live] / weights[live])
            assert np.all(bound_full <= weights + 1e-12)
            for t in np.linspace(0.0, 1.0, 200)[1:]:
                q = qa + t * dq
                # the bound of the part qa -> q (its own far end's lever arms)
                bound = _lever_arm_bounds(model, qa, q, t * dq)
                ca, cb = _ends(model, q)
                moved = np.maximum(np.linalg.norm(ca - ends0[0], axis=1),
                                   np.linalg.norm(cb - ends0[1], axis=1))
                assert np.all(moved <= bound[:ncap] + 1e-12)
                change = np.abs(_pair_distances(model, q) - d0)
                assert np.all(change <= bound[ncap:] + 1e-12)
    assert np.median(ratios) < 0.8, "the lever arms should be tighter than the weights"


def _ends(model, q):
    """The capsule axis ends (world, m) of ``model``'s arm at ``q``, held fruit included."""
    K.place(model.world, model.ws, np.asarray(q, dtype=float))
    return model.ws.ca.copy(), model.ws.cb.copy()


def _pair_distances(model, q):
    K.evaluate(model.world, model.ws, q, K.ALL, -1.0, -1.0, -1.0)
    return model.ws.slot_min[len(model.world.cap_radius):].copy()


def _dense_slack(checker, qa, qb, margin, step=0.001):
    """Coal's least slack (obstacles keep ``margin``, self pairs ``SELF_MARGIN``) sampled every
    ``step`` m of the motion bound along qa -> qb."""
    n = max(2, int(np.ceil(float(checker.reach @ np.abs(qb - qa)) / step)) + 1)
    return min(checker.slack(qa + t * (qb - qa), margin, self_margin=SELF_MARGIN)
               for t in np.linspace(0.0, 1.0, n))


def test_certified_motions_keep_their_margins_under_dense_coal(robot, canopy):
    """Random moves the kernel certifies keep the margin from the canopy and the surroundings
    and the self margin between the links, every millimetre; grazing moves (an obstacle placed
    just inside the margin of the motion's midpoint) are refused."""
    margin = 0.01
    model = collision_model(robot, canopy.scene, influence=np.inf)
    checker = CollisionChecker(robot, model)
    rng = np.random.default_rng(4)
    certified = refused = 0
    for _ in range(60):
        qa = canopy.start + rng.uniform() * (canopy.goal - canopy.start) + rng.normal(0, 0.2, 6)
        qb = qa + rng.normal(0.0, 0.3, robot.nq)
        if model.certify(qa, qb, margin) is not None:
            certified += 1
            assert _dense_slack(checker, qa, qb, margin) >= -1e-9
        else:
            refused += 1
    assert certified >= 10 and refused >= 5  # both branches were exercised

    # grazing: a sphere just inside the margin of the gripper at the midpoint
    grazed = 0
    empty = collision_model(robot, Scene.empty(), influence=np.inf)
    for _ in range(200):
        qa = rng.uniform(robot.lower, robot.upper)
        qb = qa + rng.normal(0.0, 0.2, robot.nq)
        if empty.certify(qa, qb, margin) is None:
            continue
        qm = 0.5 * (qa + qb)
        ca, cb = link_segments(robot.chain, qm)
        tip, r = cb[-1], robot.chain.cap_radius[-1]
        away = np.array([0.0, 0.0, 1.0])
        for depth, expect_free in ((-0.0005, False), (0.0005, None)):
            centre = tip + away * (r + 0.01 + margin + depth)
            scene = Scene.from_primitives([[*centre, 0.01]])
            graze = collision_model(robot, scene, influence=np.inf)
            if CollisionChecker(robot, graze).slack(qm, margin) > 0.0005 + 1e-6:
                continue  # another capsule is nearer the sphere than the tip: not a graze
            lb = graze.certify(qa, qb, margin)
            if expect_free is False:
                assert lb is None, "a move whose midpoint is inside the margin was certified"
                grazed += 1
            elif lb is not None:
                assert _dense_slack(CollisionChecker(robot, graze), qa, qb, margin) >= -1e-9
        if grazed >= 10:
            break
    assert grazed >= 10


def test_a_margin_does_not_apply_between_the_links(robot):
    """The wrist holds the elbow offset 8 mm from wrist 2 by construction: a 10 mm margin for
    foliage must not make every configuration unfree."""
    model = collision_model(robot, Scene.empty(), influence=np.inf)
    q = np.zeros(robot.nq)
    assert model.clearance_by_kind(q)["self"] == pytest.approx(0.008, abs=1e-6)
    assert model.slack(q, 0.01) > 0.0
    assert model.slack(q, 0.02) < 0.0  # the plane is 17 mm below the wrist


# -- the field loop's cheap evaluations ------------------------------------------------------


def test_the_kernels_kinematics_agree_with_forward(robot):
    """``certify``'s allocation-free frames and capsule ends are ``kinematics.forward`` and
    ``geometry.link_segments`` (the ones tested against Pinocchio)."""
    from app.core.model.kinematics import frames

    model = collision_model(robot, Scene.empty(), influence=np.inf)
    w, ws = model.world, model.ws
    rng = np.random.default_rng(4)
    for q in rng.uniform(robot.lower, robot.upper, (50, robot.nq)):
        K._frames(w.placement, w.joint_type, w.axis, q, ws.rot, ws.pos)
        rot, pos = frames(robot.chain, q)
        assert np.allclose(ws.rot, rot, atol=1e-12) and np.allclose(ws.pos, pos, atol=1e-12)
        K._capsule_ends(ws.rot, ws.pos, w.cap_joint, w.cap_a, w.cap_b, ws.ca, ws.cb)
        ca, cb = link_segments(robot.chain, q)
        assert np.allclose(ws.ca, ca, atol=1e-12) and np.allclose(ws.cb, cb, atol=1e-12)


def test_near_mode_bounds_every_slot_from_below(robot, canopy):
    """Between near-list rebuilds (``ALL`` with ``d_near``) the loop's ``NEAR`` evaluations
    skip far obstacles and boxes and stand a far self pair's motion-bound lower bound in for
    it: every slot they report is at most its exact clearance (capped where the loop caps
    it, at d_0), the self pairs within the self-contact distance are computed, and some pair
    was in fact skipped."""
    model = collision_model(robot, canopy.scene, influence=np.inf)
    w, ws = model.world, model.ws
    ncap = len(w.cap_radius)
    d0, d_self, d_near = 0.04, 0.005, 0.09
    rng = np.random.default_rng(8)
    skipped = 0
    for _ in range(30):
        q_ref = rng.uniform(robot.lower, robot.upper)
        K.evaluate(w, ws, q_ref, K.ALL, d0, d_self, d_near)
        for _ in range(10):
            dq = rng.normal(0.0, 1.0, robot.nq)
            dq *= 0.99 * 0.05 / K.motion_bound(w.reach, np.abs(dq))  # within the skin
            q = q_ref + dq
            K.evaluate(w, ws, q, K.NEAR, d0, d_self, -1.0)
            near = ws.slot_min.copy()
            contacts = ws.counts[K.C_CONTACTS]
            K.evaluate(w, ws, q, K.MIN, -1.0, -1.0, -1.0)
            exact = ws.slot_min.copy()
            assert np.all(np.minimum(near[:ncap], d0) <= np.minimum(exact[:ncap], d0) + 1e-12)
            assert np.all(near[ncap:] <= exact[ncap:] + 1e-12)
            close = exact[ncap:] <= d_self
            assert np.all(near[ncap:][close] == exact[ncap:][close])
            skipped += int(np.sum(near[ncap:] < exact[ncap:] - 1e-9))
            assert contacts >= 2 * int(close.sum())
    assert skipped > 0, "no self pair was ever bounded instead of computed"


def test_validation_leaves_out_only_pairs_that_stay_far(robot, canopy):
    """The validator's per-pair pre-filter (``swept_near``), at two margins in one pass: every
    pair it leaves out keeps more than that margin along the whole path, by coal sampled
    densely; it does leave some out, more at the smaller margin, whose pairs are among the
    larger's."""
    from app.core.collision import validate as V

    model = collision_model(robot, canopy.scene, influence=np.inf)
    w = model.world
    rng = np.random.default_rng(2)
    path = np.cumsum(rng.normal(0.0, 0.02, (40, robot.nq)), axis=0) + canopy.start
    path = np.clip(path, robot.lower, robot.upper)
    arm = (w.placement, w.joint_type, w.axis, w.cap_joint, w.cap_a, w.cap_b)
    margins = np.array([0.05, 0.01])
    rows = np.ascontiguousarray(np.vstack([w.obstacles, V.box_rows(w.boxes)]))
    near = np.zeros((2, len(rows), len(w.cap_radius)), dtype=bool)
    near_self = np.zeros((2, len(w.self_pairs)), dtype=bool)
    V.swept_near(arm, w.cap_radius, w.reach, path, rows, w.self_pairs, margins, near, near_self)
    assert np.all(near[1] <= near[0]) and np.all(near_self[1] <= near_self[0])
    assert near[1].sum() < near[0].sum()
    full = CollisionChecker(robot, model)
    full_pairs = full.pairs
    m = len(w.obstacles)
    for mi, margin in enumerate(margins):
        assert 0 < near[mi].sum() < near[mi].size
        left_out = []
        for p, (a, b) in enumerate(full_pairs):
            other = b - full.geom_self.ngeoms if p < full.n_obstacle_pairs else None
            if p < full.n_obstacle_pairs:
                if other < len(rows) and not near[mi, other, a]:
                    left_out.append(p)
            elif not near_self[mi, p - full.n_obstacle_pairs]:
                left_out.append(p)
        assert left_out
        for k in range(len(path) - 1):
            for t in np.linspace(0.0, 1.0, 8):
                d = full.distances(path[k] + t * (path[k + 1] - path[k]))
                assert np.all(d[left_out] > margin - 1e-9)
    assert 0 < near_self[0].sum() < near_self[0].size
    assert m == full.n_obstacles


def test_a_borrowed_array_is_the_same_array_without_its_count():
    """``certify.borrowed`` (what the field loop passes its kernels): the same data, shape and
    strides, so reads and writes go to the owner's memory, strided views included; many calls
    leave the owner's Python reference count as it was."""
    import sys

    from numba import njit

    @njit
    def write_through(a, i, j, v):
        b = K.borrowed(a)
        b[i, j] = v
        return b.shape[0], b.shape[1], b.strides[0], b.strides[1], b[i, j], b[:, j].sum()

    base = np.arange(24.0).reshape(4, 6)
    view = base[::2, 1::2]  # not contiguous
    for a in (base, view):
        before = sys.getrefcount(a)
        for _ in range(1000):
            out = write_through(a, 1, 2, -5.0)
        assert sys.getrefcount(a) == before
        assert out[:4] == (a.shape[0], a.shape[1], a.strides[0], a.strides[1])
        assert out[4] == -5.0 == a[1, 2]
        assert out[5] == a[:, 2].sum()
    assert base[2, 5] == -5.0  # the view's write landed in its base
