"""Timed trajectories: limits, rest, waypoint times, deviation and collisions, all re-measured.

Every trajectory here is sampled every millisecond and its velocities and accelerations are
checked against the limits (URDF velocity, robots/ec63m.toml acceleration, times the scales)
within 0.1 %; the sampled derivatives are checked against finite differences of the sampled
positions (a second computation), the closed-form peaks against the samples, and the motion
against coal (the validator's checker, not the module's own) and the polyline it must follow.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.errors import JointLimitError, PlannerInputError, SettingsError, ShapeError
from app.core.planning.planner import plan
from app.core.scenarios import WORK_RANGES, paper_table6, random_canopy
from app.core.collision.scene import Scene
from app.core.motion.timing import (
    SHORTCUT_RESOLUTION,
    SMOOTHING_S,
    STOP_AND_GO,
    TOPPRA_SPLINE,
    MotionChecker,
    smooth_path,
    time_parameterize,
)
from app.core.collision.environment import Environment
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import SELF_MARGIN

TOL = 1.001  # the 0.1 %
DT = 1e-3  # s: the dense sampling of every check


# -- fixtures -------------------------------------------------------------------------------------


def _plans(robot):
    """(name, scene, waypoints) for every reached plan of the scenarios the tests time."""
    out = []
    scenarios = [paper_table6()]
    scenarios += [random_canopy(seed) for seed in (0, 2, 5, 16, 17)]  # 16, 17: long zig-zags
    scenarios += [random_canopy(seed, n_spheres=25, n_segments=8, require_blocked=False)
                  for seed in (101, 102, 103)]
    for sc in scenarios:
        res = plan(robot, sc.scene, sc.start, sc.goal)
        if res.reached:
            out.append((sc.name, sc.scene, res.waypoints))
    return out


@pytest.fixture(scope="module")
def plans(robot):
    found = _plans(robot)
    assert len(found) >= 7, "the scenarios should mostly be reached"
    return found


@pytest.fixture(scope="module")
def timed(robot, plans):
    """name -> (scene, waypoints, trajectory) for raw and smoothed paths."""
    out = {}
    for name, scene, wp in plans:
        smooth = smooth_path(robot, scene, wp)
        out[name + " raw"] = (scene, wp, time_parameterize(robot, wp, scene=scene))
        out[name + " smoothed"] = (scene, smooth, time_parameterize(robot, smooth, scene=scene))
    return out


def _random_polyline(rng, n):
    lo = np.array([r[0] for r in WORK_RANGES])
    hi = np.array([r[1] for r in WORK_RANGES])
    return lo + (hi - lo) * rng.random((n, 6))


# -- the checks every trajectory must pass --------------------------------------------------------


def check_motion(robot, traj, waypoints, vlim=None, alim=None):
    """Limits within 0.1 % (1 ms samples), rest at both ends, one time per waypoint."""
    vlim = robot.velocity_limit if vlim is None else vlim
    alim = robot.acceleration_limit if alim is None else alim
    np.testing.assert_allclose(traj.velocity_limit, vlim)
    np.testing.assert_allclose(traj.acceleration_limit, alim)
    t, q, qd, qdd = traj.sample_dense(DT)
    assert t[0] == 0.0 and t[-1] == pytest.approx(traj.duration)
    v_ratio = np.max(np.abs(qd) / vlim)
    a_ratio = np.max(np.abs(qdd) / alim)
    assert v_ratio <= TOL, f"velocity {v_ratio:.4f} x the limit"
    assert a_ratio <= TOL, f"acceleration {a_ratio:.4f} x the limit"
    # the closed-form peaks bound the samples and respect the limits
    assert v_ratio <= traj.peak_velocity_ratio + 1e-9 <= 1.0 + 1e-6
    assert a_ratio <= traj.peak_acceleration_ratio + 1e-9 <= 1.0 + 1e-6
    # a second computation: finite differences of the sampled positions
    h = 1e-5
    for tm in np.linspace(0.0, traj.duration, 23)[1:-1]:
        q_m, _, _ = traj.sample(tm - h)
        q_0, qd_0, qdd_0 = traj.sample(tm)
        q_p, _, _ = traj.sample(tm + h)
        np.testing.assert_allclose((q_p - q_m) / (2 * h), qd_0, atol=1e-4)
    fd = np.diff(q, axis=0) / np.diff(t)[:, None]  # mean velocity over each 1 ms
    assert np.max(np.abs(fd) / vlim) <= TOL
    # rest at both ends, on the first and last waypoints
    q0, qd0, qdd0 = traj.sample(0.0)
    q1, qd1, _ = traj.sample(traj.duration)
    np.testing.assert_allclose(q0, waypoints[0], atol=1e-12)
    np.testing.assert_allclose(q1, waypoints[-1], atol=1e-9)
    assert np.abs(qd0).max() == 0.0 and np.abs(qd1).max() < 1e-9
    # one time per waypoint, monotonic; the executed quintic is there to within 1e-4 rad (it
    # interpolates the TOPP-RA profile, which passes through each waypoint exactly)
    assert traj.times.shape == (len(waypoints),)
    assert traj.times[0] == 0.0 and traj.times[-1] == pytest.approx(traj.duration)
    assert np.all(np.diff(traj.times) >= 0.0)
    q_at, _, _ = traj.sample(traj.times)
    np.testing.assert_allclose(q_at, waypoints, atol=1e-4)
    # within the joint position limits
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    return v_ratio, a_ratio


def polyline_distance(points, poly):
    """Joint-space distance of each point to the polyline (W, n)."""
    best = np.full(len(points), np.inf)
    for a, b in zip(poly[:-1], poly[1:]):
        d = b - a
        den = float(d @ d)
        t = np.clip((points - a) @ d / den, 0.0, 1.0) if den > 0 else np.zeros(len(points))
        best = np.minimum(best, np.linalg.norm(points - a - t[:, None] * d, axis=1))
    return best


def dense_clearance(robot, scene, traj, travel=0.002, environment=None):
    """Coal (the validator's checker, the full model) every ``travel`` m of arm motion along
    the timed path."""
    checker = CollisionChecker(robot, scene, environment=environment)
    _, q, _, _ = traj.sample_dense(DT)
    moves = np.abs(np.diff(q, axis=0)) @ robot.chain.reach
    lowest = checker.clearance(q[0])
    for a, b, m in zip(q[:-1], q[1:], moves):
        for s in np.linspace(0.0, 1.0, max(1, int(math.ceil(m / travel))) + 1)[1:]:
            lowest = min(lowest, checker.clearance(a + s * (b - a)))
    return lowest


# -- planned paths --------------------------------------------------------------------------------


def test_every_planned_motion_respects_the_limits(robot, timed):
    worst = [0.0, 0.0]
    for name, (_, wp, traj) in timed.items():
        v, a = check_motion(robot, traj, wp)
        worst = [max(worst[0], v), max(worst[1], a)]
    # TOPP-RA drives at least one limit: the motion is not needlessly slow
    assert max(worst) > 0.99


def test_timed_motions_stay_near_the_path_and_clear_of_the_scene(robot, timed):
    for name, (scene, wp, traj) in timed.items():
        _, q, _, _ = traj.sample_dense(DT)
        dev = polyline_distance(q, wp).max()
        assert dev <= traj.deviation_bound + 1e-9 <= 0.05 + 1e-9, name
        assert dense_clearance(robot, scene, traj) > 0.0, name


def test_smoothing_never_slows_a_planned_motion(robot, timed):
    for name in [n for n in timed if n.endswith(" raw")]:
        raw = timed[name][2]
        smooth = timed[name.replace(" raw", " smoothed")][2]
        assert smooth.duration <= raw.duration * 1.01, name


def test_smoothing_removes_zigzags(robot):
    """A field-like path: 120 small steps zig-zagging 0.02 rad about a free straight move
    (one leaf far off, so the certification runs). Followed as it is, the zig-zags cost most of
    the motion time; shortcut, the move is straight."""
    rng = np.random.default_rng(11)
    qa = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    qb = qa + np.array([1.0, 0.4, -0.5, 0.3, 0.2, 0.0])
    line = np.linspace(qa, qb, 121)
    wiggle = 0.02 * rng.standard_normal(line.shape)
    wiggle[[0, -1]] = 0.0
    wp = line + wiggle
    leaf = Scene.from_primitives([[-0.6, -0.6, 0.2, 0.05]])
    assert dense_clearance(robot, leaf, time_parameterize(robot, wp, method=STOP_AND_GO)) > 0.0
    raw = time_parameterize(robot, wp, scene=leaf)
    smooth_wp = smooth_path(robot, leaf, wp)
    np.testing.assert_array_equal(smooth_wp, wp[[0, -1]])
    smooth = time_parameterize(robot, smooth_wp, scene=leaf)
    check_motion(robot, raw, wp)
    check_motion(robot, smooth, smooth_wp)
    assert smooth.duration < 0.5 * raw.duration


def test_smoothed_segments_keep_their_clearance(robot, plans):
    for name, scene, wp in plans:
        smooth = smooth_path(robot, scene, wp, clearance=0.005)
        assert len(smooth) <= len(wp)
        np.testing.assert_array_equal(smooth[0], wp[0])
        np.testing.assert_array_equal(smooth[-1], wp[-1])
        # every new segment: coal every 2 mm of arm motion finds the 5 mm from obstacles and
        # the self margin between the arm's links (the kept segments are the planner's own,
        # certified > 0)
        checker = CollisionChecker(robot, scene)
        rows = {tuple(r) for r in wp}
        index = {tuple(r): i for i, r in enumerate(wp)}
        assert all(tuple(r) in rows for r in smooth)
        for a, b in zip(smooth[:-1], smooth[1:]):
            if index[tuple(b)] == index[tuple(a)] + 1:
                continue
            m = max(2, int(math.ceil(float(robot.chain.reach @ np.abs(b - a)) / 0.002)))
            for s in np.linspace(0.0, 1.0, m + 1):
                assert checker.slack(a + s * (b - a), 0.005, self_margin=SELF_MARGIN) > -1e-5, name


# -- random geometry ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_random_polylines_in_free_space(robot, seed):
    """Sharp random corners: the hardest case for the limit check between grid points."""
    rng = np.random.default_rng(seed)
    wp = _random_polyline(rng, int(rng.integers(3, 9)))
    traj = time_parameterize(robot, wp)
    assert traj.method == TOPPRA_SPLINE
    check_motion(robot, traj, wp)
    _, q, _, _ = traj.sample_dense(DT)
    assert polyline_distance(q, wp).max() <= 0.05 + 1e-9


def test_coarse_grid_overshoot_is_caught_and_removed(robot):
    """TOPP-RA holds the limits at grid points only. On a zig-zag with a coarse grid and no
    grid refinement its interiors exceed the acceleration limit; the exact time scale must
    bring the motion back within the limits."""
    rng = np.random.default_rng(7)
    base = np.linspace(_random_polyline(rng, 1)[0], _random_polyline(rng, 1)[0], 25)
    wp = base + 0.03 * rng.standard_normal(base.shape)
    traj = time_parameterize(robot, wp, grid_step=0.05, grid_rounds=0, knot_spacing=10.0)
    assert traj.time_scale > 1.001
    check_motion(robot, traj, wp)


# -- scales and golden cases ----------------------------------------------------------------------


def test_scales_are_respected(robot, timed):
    name = next(iter(timed))
    scene, wp, full = timed[name]
    slow = time_parameterize(robot, wp, scene=scene, velocity_scale=0.5, acceleration_scale=0.25)
    check_motion(robot, slow, wp, 0.5 * robot.velocity_limit, 0.25 * robot.acceleration_limit)
    # the same geometry at a quarter of the acceleration and half the speed takes about twice
    # as long (both limits scale time by 2; the smoothing's SMOOTHING_S does not scale, and
    # relative to a slower profile it averages less: the quintic's few % of slow-down shrink)
    assert slow.duration - SMOOTHING_S == pytest.approx(2.0 * (full.duration - SMOOTHING_S),
                                                        rel=0.04)
    only_v = time_parameterize(robot, wp, velocity_scale=0.3)
    check_motion(robot, only_v, wp, 0.3 * robot.velocity_limit, robot.acceleration_limit)
    assert only_v.duration > full.duration


@pytest.mark.parametrize("field", ["velocity_scale", "acceleration_scale"])
@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, math.nan, math.inf, "fast", None])
def test_bad_scales_are_rejected_by_name(robot, field, value):
    with pytest.raises(SettingsError) as err:
        time_parameterize(robot, np.zeros((2, 6)), **{field: value})
    assert err.value.field == field


def _trapezoid(distance, v, a):
    if distance <= v * v / a:
        return 2.0 * math.sqrt(distance / a)
    return distance / v + v / a


@pytest.mark.parametrize("method", [TOPPRA_SPLINE, STOP_AND_GO])
@pytest.mark.parametrize("joint, distance", [(0, 2.0), (0, 0.5), (4, 3.0)])
def test_one_joint_moves_take_the_trapezoid_time(robot, method, joint, distance):
    """Hand-computed: joint 1 at 2.618 rad/s and 5 rad/s^2 over 2 rad takes 1.2875 s."""
    wp = np.zeros((2, 6))
    wp[1, joint] = distance
    traj = time_parameterize(robot, wp, method=method)
    assert traj.method == method
    # the bang-bang trapezoid, then averaged over SMOOTHING_S for a continuous acceleration
    exact = _trapezoid(distance, robot.velocity_limit[joint], robot.acceleration_limit[joint])
    # (the quintic between points rounds the average's acceleration ramps: < 1 % slower)
    assert traj.duration == pytest.approx(exact + SMOOTHING_S, rel=0.01)
    assert traj.duration >= (exact + SMOOTHING_S) * (1 - 1e-9)  # nothing beats bang-bang
    check_motion(robot, traj, wp)


def test_stop_and_go_follows_the_polyline_exactly_and_rests_at_every_waypoint(robot):
    rng = np.random.default_rng(3)
    wp = _random_polyline(rng, 5)
    traj = time_parameterize(robot, wp, method=STOP_AND_GO)
    check_motion(robot, traj, wp)
    _, q, _, _ = traj.sample_dense(DT)
    assert polyline_distance(q, wp).max() < 1e-12
    for t in traj.times:
        assert np.abs(traj.sample(t)[1]).max() < 1e-9
    seg = [_trapezoid_along(robot, a, b) + SMOOTHING_S for a, b in zip(wp[:-1], wp[1:])]
    np.testing.assert_allclose(np.diff(traj.times), seg, rtol=0.01)
    assert np.all(np.diff(traj.times) >= np.array(seg) * (1 - 1e-9))


def _trapezoid_along(robot, a, b):
    """Rest-to-rest time of a straight joint move, computed joint by joint: the slowest joint's
    own trapezoid when every joint keeps the same proportion of the path."""
    d = np.abs(b - a)
    L = float(np.linalg.norm(b - a))
    e = d / L
    v = float(np.min(robot.velocity_limit[e > 0] / e[e > 0]))
    acc = float(np.min(robot.acceleration_limit[e > 0] / e[e > 0]))
    return _trapezoid(L, v, acc)


# -- edge cases and input errors ------------------------------------------------------------------


def test_single_waypoint_and_duplicates(robot):
    q = np.array([0.1, -1.0, 0.5, 0.0, 0.2, 0.0])
    still = time_parameterize(robot, q[None])
    assert still.duration == 0.0 and still.times.tolist() == [0.0]
    qq, qd, qdd = still.sample(0.3)
    np.testing.assert_array_equal(qq, q)
    assert not qd.any() and not qdd.any()
    wp = np.array([q, q, q + 0.3, q + 0.3, q + 0.6])
    traj = time_parameterize(robot, wp)
    assert traj.times[0] == traj.times[1] and traj.times[2] == traj.times[3]
    check_motion(robot, traj, wp)


def test_arrays_are_read_only_and_sampling_outside_is_rest(robot):
    traj = time_parameterize(robot, np.array([np.zeros(6), np.full(6, 0.4)]))
    with pytest.raises(ValueError):
        traj.times[0] = 1.0
    q, qd, qdd = traj.sample(np.array([-1.0, traj.duration + 1.0]))
    np.testing.assert_allclose(q, [np.zeros(6), np.full(6, 0.4)], atol=1e-12)
    assert not qd.any() and not qdd.any()


def test_bad_waypoints_are_rejected(robot):
    with pytest.raises(ShapeError):
        time_parameterize(robot, np.zeros((3, 5)))
    with pytest.raises(ShapeError):
        time_parameterize(robot, np.zeros((0, 6)))
    bad = np.zeros((2, 6))
    bad[1, 2] = 3.0  # the elbow's limit is 2.83 rad
    with pytest.raises(JointLimitError) as err:
        time_parameterize(robot, bad)
    assert err.value.field == "waypoints[1][2]"
    with pytest.raises(SettingsError) as err:
        time_parameterize(robot, np.zeros((2, 6)), method="ruckig")
    assert err.value.field == "method"


def test_when_toppra_fails_the_motion_stops_at_every_waypoint(robot, monkeypatch):
    from app.core.motion import timing

    monkeypatch.setattr(timing, "_toppra_profile", lambda *args: None)
    sc = paper_table6()
    wp = plan(robot, sc.scene, sc.start, sc.goal).waypoints
    traj = time_parameterize(robot, wp, scene=sc.scene)
    assert traj.method == STOP_AND_GO and traj.deviation_bound == 0.0
    check_motion(robot, traj, wp)
    assert dense_clearance(robot, sc.scene, traj) > 0.0


def test_a_path_through_an_obstacle_is_refused(robot):
    """The re-check is real: a polyline through a sphere is not timed as if it were free."""
    sc = paper_table6()
    wp = np.array([sc.start, sc.goal])  # the straight line passes 0.14 m deep (docs/table6.md)
    with pytest.raises(PlannerInputError) as err:
        time_parameterize(robot, wp, scene=sc.scene)
    assert err.value.field == "waypoints"


# -- the checker's allowed contacts ---------------------------------------------------------------


def test_allowed_contacts_are_for_the_gripper_only(robot):
    q = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    tool = robot.tool_pose(q).translation
    fruit = Scene.from_primitives([[*tool, 0.04]])
    assert MotionChecker(robot, fruit).clearance(q) < 0.0  # the fruit overlaps the gripper
    assert MotionChecker(robot, fruit, allowed=[0]).clearance(q) > 0.0
    # the same sphere on the forearm stays an obstacle even when allowed
    from app.core.collision.geometry import link_segments

    ca, cb = link_segments(robot.chain, q)
    mid = 0.5 * (ca[2] + cb[2])
    on_arm = Scene.from_primitives([[*mid, 0.02]])
    assert MotionChecker(robot, on_arm, allowed=[0]).clearance(q) < 0.0
    # ignored: only the robot's own world is left
    assert MotionChecker(robot, on_arm, ignored=[0]).clearance(q) == \
        MotionChecker(robot, Scene.empty()).clearance(q)
    # the certification agrees with dense coal on a move that sweeps through the sphere
    qa, qb = q.copy(), q.copy()
    qa[0], qb[0] = -0.6, 0.6
    free = CollisionChecker(robot, on_arm)
    assert free.clearance(qa) > 0 and free.clearance(qb) > 0
    assert MotionChecker(robot, on_arm).certify(qa, qb) is None


def test_a_spline_cutting_a_corner_through_an_obstacle_is_refined(robot):
    """A leaf where the spline would cut a right-angle corner but the polyline does not pass:
    without a scene the spline hits it; with the scene it must be refined around it."""
    qa = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    qb = qa + np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])  # the base turns, then the shoulder
    qc = qb + np.array([0.0, 1.2, 0.0, 0.0, 0.0, 0.0])
    wp = np.array([qa, qb, qc])
    loose = dict(max_deviation=0.5, knot_spacing=10.0)
    blind = time_parameterize(robot, wp, **loose)
    _, q, _, _ = blind.sample_dense(DT)
    cut = q[np.argmax(polyline_distance(q, wp))]
    leaf = Scene.from_primitives([[*robot.tool_pose(cut).translation, 0.01]])
    # the leaf alone (this motion's wrist dives 0.22 m under the mounting plane: not the point)
    none = Environment()
    straight = time_parameterize(robot, wp, method=STOP_AND_GO)
    assert dense_clearance(robot, leaf, straight, environment=none) > 0.0  # the polyline passes
    assert dense_clearance(robot, leaf, blind, environment=none) < 0.0  # the unchecked spline not
    checked = time_parameterize(robot, wp, checker=MotionChecker(robot, leaf, environment=none),
                                **loose)
    assert checked.refinements > 0
    assert dense_clearance(robot, leaf, checked, environment=none) > 0.0
    check_motion(robot, checked, wp)


def test_the_spline_is_certified_only_when_its_executed_motion_fails(robot, monkeypatch):
    """The spline is timed unchecked first: where its executed motion passes the kernel and
    coal (Table 6's path), the spline's own certification never runs and the motion is the one
    the certified spline gives; where it fails (the corner through a leaf), the spline is
    certified and refined, and the motion keeps clear."""
    from app.core.motion import timing
    calls = []
    real = timing._collision_failures
    monkeypatch.setattr(timing, "_collision_failures",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    case = paper_table6()
    res = plan(robot, case.scene, case.start, case.goal)
    fast = time_parameterize(robot, res.waypoints, scene=case.scene)
    assert calls == []
    assert fast.method == TOPPRA_SPLINE
    # the same spline certified first, as before: no refinement for collision, this motion
    checker = MotionChecker(robot, case.scene)
    profile = timing._spline_profile(robot, *timing._densify(res.waypoints, 0.25), checker,
                                     fast.velocity_limit, fast.acceleration_limit, 0.05, 0.02,
                                     0.0, 0.001, 8, 2)
    assert calls and profile.refinements == fast.refinements
    assert np.array_equal(profile.breaks, fast.breaks)
    qa = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    wp = np.array([qa, qa + [1.2, 0, 0, 0, 0, 0], qa + [1.2, 1.2, 0, 0, 0, 0]])
    loose = dict(max_deviation=0.5, knot_spacing=10.0)
    _, q, _, _ = time_parameterize(robot, wp, **loose).sample_dense(DT)
    leaf = Scene.from_primitives([[*robot.tool_pose(q[np.argmax(polyline_distance(q, wp))]
                                                    ).translation, 0.01]])
    calls.clear()
    none = Environment()
    checked = time_parameterize(robot, wp, checker=MotionChecker(robot, leaf, environment=none),
                                **loose)
    assert calls and checked.refinements > 0
    assert dense_clearance(robot, leaf, checked, environment=none) > 0.0


def test_reversed_is_the_same_motion_backwards(robot, timed):
    for name, (scene, wp, traj) in list(timed.items())[:4]:
        back = traj.reversed()
        check_motion(robot, back, wp[::-1])
        ts = np.linspace(0.0, traj.duration, 101)
        q, qd, qdd = traj.sample(ts)
        qb, qdb, qddb = back.sample(traj.duration - ts)
        np.testing.assert_allclose(qb, q, atol=1e-9)
        np.testing.assert_allclose(qdb, -qd, atol=1e-7)
        np.testing.assert_allclose(qddb[1:-1], qdd[1:-1], atol=1e-6)
        np.testing.assert_allclose(back.times, traj.duration - traj.times[::-1])
        # as fast as TOPP-RA on the reversed path
        again = time_parameterize(robot, wp[::-1], scene=scene)
        assert back.duration == pytest.approx(again.duration, rel=0.01), name


@pytest.mark.parametrize("move", [1e-6, 1e-3, 0.01, 0.019])
def test_a_tiny_motion_has_a_finite_bang_bang_duration(robot, move):
    """Inside one TOPP-RA grid step a move used to get an infinite duration (a 500 found by the
    schema fuzzer). Acceleration-bound: the optimum is 2 sqrt(d / a_max), then SMOOTHING_S."""
    wp = np.array([np.zeros(6), [0.0, 0.0, 0.0, move, 0.0, 0.0]])
    traj = time_parameterize(robot, wp)
    a_max = robot.acceleration_limit[3]
    assert traj.duration == pytest.approx(2.0 * np.sqrt(move / a_max) + SMOOTHING_S, rel=0.05)
    _, _, qd, qdd = traj.sample_dense(traj.duration / 200)
    assert np.all(np.abs(qdd) <= robot.acceleration_limit * 1.001)
    assert np.all(np.abs(qd) <= robot.velocity_limit * 1.001)


# -- coal near the motion -------------------------------------------------------------------------


def test_coal_near_the_motion_judges_as_coal_on_everything(robot, timed):
    """The near checker (``coal_near``) leaves out only obstacles farther than its margin all
    along the motion: on every certified configuration its clearance equals the full coal
    checker's wherever that is below the margin, every chord verdict is the same, and on a
    big scene it holds a small part of the obstacles."""
    from app.core.motion.quintic import chord_samples
    from app.core.motion.timing import _COAL_SKIN, quintic_failures

    margin = 0.001
    for name, (scene, wp, traj) in list(timed.items())[:6]:
        checker = MotionChecker(robot, scene, influence=0.06)
        qs = chord_samples(traj.executed, checker.reach, 0.001)[0]
        near = checker.coal_near(qs, margin)
        full = checker.coal()
        assert near.n_obstacles <= full.n_obstacles
        for q in qs[:: max(1, len(qs) // 40)]:
            c_full, c_near = full.clearance(q), near.clearance(q)
            assert c_near >= c_full - 1e-12
            if c_full < margin + _COAL_SKIN:  # what the filter's margin and skin promise
                assert c_near == pytest.approx(c_full, abs=1e-12), name
        for c in (near, full):
            assert quintic_failures(c, traj.executed, 0.0)[0] == [], name
        # reused while the motion stays where it was, grown for a motion elsewhere
        builds = checker.coal_builds
        assert checker.coal_near(qs[: len(qs) // 2], margin) is near
        assert checker.coal_builds == builds


def test_coal_near_catches_an_obstacle_on_the_motion(robot):
    """An obstacle put on the executed motion is in the near checker and fails it, while a
    wall of far obstacles is left out."""
    sc = paper_table6()
    wp = plan(robot, sc.scene, sc.start, sc.goal).waypoints
    traj = time_parameterize(robot, wp, scene=sc.scene)
    q_mid = traj.sample(0.5 * traj.duration)[0]
    from app.core.collision.geometry import link_segments

    ca, cb = link_segments(robot.chain, q_mid)
    hit = [*(0.5 * (ca[2] + cb[2])), 0.02]
    far = [[3.0 + 0.1 * i, 3.0, 0.5, 0.05] for i in range(200)]
    scene = Scene.from_primitives(np.vstack([sc.scene.spheres(), [hit], far]))
    checker = MotionChecker(robot, scene, influence=np.inf)
    from app.core.motion.quintic import chord_samples
    from app.core.motion.timing import quintic_failures

    qs = chord_samples(traj.executed, checker.reach, 0.001)[0]
    near = checker.coal_near(qs, 0.001)
    assert near.n_obstacles < 20 < checker.coal().n_obstacles
    assert quintic_failures(near, traj.executed, 0.0)[0]
    assert quintic_failures(checker.coal(), traj.executed, 0.0)[0]


@pytest.mark.parametrize("resolution", [0.0, SHORTCUT_RESOLUTION])
def test_the_compiled_shortcut_search_keeps_the_same_waypoints(robot, plans, resolution):
    """``smooth_path``'s compiled search against the same search in Python (the same kernel
    calls through ``MotionChecker.certify``): the goal, then the distance to it halved until a
    move is free, then bisection; the same waypoints kept, with the exact bisection
    (``resolution=0``) and with the default one, which stops once the last free and the first
    blocked candidates are ``resolution`` rad apart."""
    for name, scene, wp in plans:
        checker = MotionChecker(robot, scene, influence=0.005)
        slack = [checker.slacks(q, 0.005) for q in wp]

        def free(i, j):
            return j == i + 1 or checker.certify(wp[i], wp[j], 0.005, ca=slack[i],
                                                 cb=slack[j]) is not None

        keep, i, n = [0], 0, len(wp)
        while i < n - 1:
            if free(i, n - 1):
                keep.append(n - 1)
                break
            lo, hi, j = i + 1, n - 1, n - 1
            while (j := i + (j - i) // 2) > i + 1:  # halving towards i
                if free(i, j):
                    lo = j
                    break
                hi = j
            while hi - lo > 1 and np.linalg.norm(wp[hi] - wp[lo]) > resolution:
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if free(i, mid) else (lo, mid)
            keep.append(lo)
            i = lo
        np.testing.assert_array_equal(smooth_path(robot, checker, wp, resolution=resolution),
                                      wp[keep], err_msg=name)


def test_the_shortcut_resolution_saves_certifications_not_length(robot):
    """A field path of hundreds of small steps through a hard canopy: the default resolution
    certifies fewer candidates than the exact bisection and keeps a path as short within
    1 %, every new segment certified with the 5 mm margin."""
    from app.core.collision import certify as K
    from app.core.planning.planner import plan

    case = random_canopy(3, n_spheres=40, n_segments=12)
    res = plan(robot, case.scene, case.start, case.goal, validate=False)
    assert res.planner == "iapf" and len(res.waypoints) > 200
    checker = MotionChecker(robot, case.scene, influence=0.06)
    counts = checker.model.ws.counts
    out = {}
    for resolution in (0.0, SHORTCUT_RESOLUTION):
        before = int(counts[K.C_EVALS])
        path = smooth_path(robot, checker, res.waypoints, resolution=resolution)
        out[resolution] = (int(counts[K.C_EVALS]) - before,
                           float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), path)
    (exact_evals, exact_len, _), (evals, length, path) = out[0.0], out[SHORTCUT_RESOLUTION]
    assert evals < 0.8 * exact_evals
    assert length <= 1.01 * exact_len
    for a, b in zip(path[:-1], path[1:]):
        assert checker.certify(a, b, 0.005) is not None


def test_the_clearance_per_kind_is_exact_wherever_the_response_reports_one(robot):
    """The response gives each kind's least clearance below 0.1 m (``api.convert``): the
    kernel's world of the motion keeps every obstacle that can come that near, however narrow
    coal's own filter. A sphere 8-9 cm from the upper arm, the scene's only obstacle: coal's
    dense check (every millisecond of the executed motion, every pair) finds the same figure.
    (A 5 cm filter left such a sphere out and reported no scene clearance at all.)"""
    from app.core.collision.geometry import link_segments

    qa = np.array([1.047, -1.571, 1.047, 0.0, 0.0, 0.0])
    qb = np.array([1.25, -1.45, 1.15, 0.2, 0.1, 0.1])
    ca, cb = link_segments(robot.chain, 0.5 * (qa + qb))
    upper = 1  # the upper arm's capsule
    centre = 0.5 * (ca[upper] + cb[upper])
    centre[0] -= robot.chain.cap_radius[upper] + 0.085 + 0.02
    scene = Scene.from_primitives(np.array([[*centre, 0.02]]))
    coal = CollisionChecker(robot, scene)
    # as the service asks (its checker), and given the bare scene
    for traj in (time_parameterize(robot, np.stack([qa, qb]),
                                   checker=MotionChecker(robot, scene, influence=0.06)),
                 time_parameterize(robot, np.stack([qa, qb]), scene=scene)):
        t = np.arange(0.0, traj.duration, 0.001)
        dense = min(coal.clearance_by_kind(q)["scene"] for q in traj.executed.sample(t)[0])
        assert 0.05 < dense < 0.1
        assert traj.clearance_by_kind["scene"] == pytest.approx(dense, abs=1e-3)
        assert traj.min_clearance <= min(traj.clearance_by_kind.values())
