"""The executed motion certified on its own curve (``motion.motion_check``), re-measured.

The travel bound against the travel summed from dense samples of the quintic; the kernel's and
coal's verdicts against coal's distances every millisecond of the motion (an independent
computation: the validator's checker on the full model, not the filtered one that certified);
a motion through an obstacle refused by both.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.core.collision.geometry import link_segments
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker
from app.core.motion import motion_check
from app.core.motion.quintic import Quintic, chord_samples, positions_at
from app.core.motion.timing import MotionChecker, time_parameterize
from app.core.planning.planner import plan
from app.core.scenarios import paper_table6, random_canopy


def _dense_travel(qu: Quintic, i: int, ta: float, tb: float, samples: int = 4000):
    t = qu.t[i] + np.linspace(ta, tb, samples)
    return np.abs(np.diff(qu.sample(t)[0], axis=0)).sum(axis=0)


def test_the_travel_bound_covers_the_sampled_travel_and_is_tight_on_short_intervals(robot):
    """On random quintic intervals (states as the executed motion has them, 5-40 ms apart)
    the bound is at least each joint's travel summed over 4000 samples, and on intervals of
    the executed motion's spacing it is within 10 % of it."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        h = rng.uniform(0.005, 0.04)
        q = rng.uniform(-2, 2, (2, 6))
        qd = rng.uniform(-2, 2, (2, 6))
        qdd = rng.uniform(-8, 8, (2, 6))
        q[1] = q[0] + qd[0] * h + rng.normal(0, 0.01, 6)
        qu = Quintic(np.array([0.0, h]), q, qd, qdd)
        pieces = [(0.0, h), (0.3 * h, 0.7 * h), (0.5 * h, h)]
        for ta, tb in pieces:
            out = np.empty((1, 6))
            positions_at(qu.coef, np.array([0]), np.array([tb]), out)
            assert np.allclose(out[0], qu.sample(tb)[0], atol=1e-12)
            bound = np.empty(1)
            # the bound itself, read back through a one-slot weight per joint
            for j in range(6):
                w = np.zeros((1, 6))
                w[0, j] = 1.0
                s = np.zeros((1, 1))
                motion_check.piece_bounds(w, qu.coef, np.array([0]), np.array([ta]),
                                          np.array([tb]), s, np.array([0]), np.array([0]), bound)
                travel = -2.0 * bound[0]  # (0 + 0 - B) / 2
                sampled = _dense_travel(qu, 0, ta, tb)[j]
                assert travel >= sampled - 1e-12
    # on the executed motion's own intervals the bound is close to the travel
    robot_case = paper_table6()
    wp = plan(robot, robot_case.scene, robot_case.start, robot_case.goal).waypoints
    qu = time_parameterize(robot, wp, scene=robot_case.scene).executed
    full, pre = motion_check.interval_travel(qu.coef, np.diff(qu.t))
    sampled = np.array([_dense_travel(qu, i, 0.0, qu.t[i + 1] - qu.t[i], 200)
                        for i in range(len(qu.t) - 1)])
    assert np.all(full >= sampled - 1e-12)
    assert full.sum() <= 1.1 * sampled.sum()
    assert np.allclose(pre[-1], full.sum(axis=0))


@pytest.fixture(scope="module")
def motions(robot):
    """(name, scene, executed quintic) of timed plans on Table 6 and three canopies."""
    out = []
    for sc in [paper_table6()] + [random_canopy(s) for s in (0, 2, 5)]:
        res = plan(robot, sc.scene, sc.start, sc.goal)
        if res.reached:
            traj = time_parameterize(robot, res.waypoints, scene=sc.scene)
            out.append((sc.name, sc.scene, traj.executed))
    assert len(out) >= 3
    return out


def test_certified_motions_keep_the_margin_under_dense_coal(robot, motions):
    """Motions the kernel and coal certify with a margin keep it at every millisecond by coal
    on the full model (scene and surroundings at least the margin, no self contact), and the
    least clearance coal evaluated is within 5 mm of the dense minimum."""
    margin = 0.001
    for name, scene, qu in motions:
        checker = MotionChecker(robot, scene)
        rows = chord_samples(qu, checker.reach, 0.001)[0]
        kernel = checker.kernel_near(rows, margin + 0.001)
        coal = checker.coal_near(rows, margin + 0.001)
        assert motion_check.kernel_failures(kernel.model, qu.t, qu.q, qu.coef, margin) == [], name
        failed, lowest, mids, mid_t = motion_check.coal_failures(coal, qu, margin)
        assert failed == [], name
        assert np.all((mid_t > qu.t[0]) & (mid_t < qu.t[-1]))
        full = CollisionChecker(robot, checker.model)
        t = np.arange(qu.t[0], qu.t[-1], 1e-3)
        dense = np.array([full.clearance_by_kind(q) for q in qu.sample(t)[0]])
        scene_env = np.array([[d["scene"], d["environment"]] for d in dense])
        own = np.array([d["self"] for d in dense])
        assert scene_env.min() > margin, name
        assert own.min() > 0.0, name
        # coal's least evaluated clearance is a clearance of the motion, near its minimum
        least = min(scene_env.min(), own.min())
        assert margin < lowest <= least + 0.005, name


def test_a_motion_through_an_obstacle_is_refused_where_it_passes(robot, motions):
    """A sphere put on the arm's wrist at the middle of a certified motion: the kernel and
    coal both refuse the motion, at intervals around that time, and nothing far from it."""
    name, scene, qu = motions[0]
    i = len(qu.t) // 2
    ca, cb = link_segments(robot.chain, qu.q[i])
    hit = [*(0.5 * (ca[4] + cb[4])), 0.02]
    scene = Scene.from_primitives(np.vstack([scene.spheres(), [hit]]))
    checker = MotionChecker(robot, scene, influence=np.inf)
    rows = chord_samples(qu, checker.reach, 0.001)[0]
    k = motion_check.kernel_failures(checker.kernel_near(rows, 0.001).model, qu.t, qu.q,
                                     qu.coef, 0.0)
    c = motion_check.coal_failures(checker.coal_near(rows, 0.001), qu, 0.0)[0]
    for failed in (k, c):
        assert failed and (i - 1 in failed or i in failed)
        times = qu.t[np.array(failed)]
        assert np.all(np.abs(times - qu.t[i]) < 0.5)
