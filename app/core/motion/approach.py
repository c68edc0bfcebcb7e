"""The straight approach into the fruit and the retreat from it.

A picker's hand meets a fruit from a little way off, moving along the approach direction, and
leaves the same way. Here (``docs/motion.md`` has the geometry and the figures):

- ``approach_pose``: the pre-grasp tool pose, ``distance`` (default 8 cm) back from the fruit
  along the approach direction, with the grasp's orientation (``ik.fruit_target``).
- ``cartesian_line``: joint waypoints that move the tool on the straight line from where it is
  to a target pose, orientation interpolated on SO(3) (constant for an approach). Each waypoint
  solves the pose at its point of the line by Gauss-Newton on ``log6`` with Pinocchio's frame
  Jacobian, started from the previous waypoint, so the solution stays on one IK branch; steps
  shrink where the solve fails, jumps or strays. **Proof of the 2 mm.** For revolute joints
  with axes ``z_j`` through points ``o_j``, ``dp/dq_j = z_j x (p - o_j)`` and, for ``i <= j``,
  ``d2p/dq_i dq_j = z_i x (z_j x (p - o_j))`` (Jacobi's identity), so
  ``|d2p/dq_i dq_j| <= |p - o_j| <= reach[max(i, j)]`` (``Chain.reach``). Along a straight
  joint move the tool's path ``p(lam)`` then has ``|p''| <= |dq|^T W |dq|`` with
  ``W[i, j] = reach[max(i, j)]``; along the executed motion ``|p_ddot| <= V^T W V + reach . A``
  with the exact per-interval peaks ``V``, ``A`` of the joint speeds and accelerations. Sampled
  at steps where that bound times ``step^2 / 8`` is at most ``tolerance`` (5e-5 m), the tool is
  within ``tolerance`` of the chords between its samples (linear interpolation error), and the
  distance to the line, a convex function, is on a chord at most its ends' larger: the bound
  is the largest sampled pair plus that term (``path_line_deviation``,
  ``trajectory_line_deviation``). A second-order bound: a few samples per 13 ms interval of
  the approach instead of one per 0.2 mm of the first-order motion bound (issue 14: about
  4000 FK samples per line).
- ``plan_approach``: for a fruit, the IK branches at the grasp (nearest the start first) and,
  when every branch's line is blocked, approach directions tilted away from the requested one
  (15 to 45 degrees, 8 azimuths each), until a branch has a grasp configuration, a straight line
  and a pre-grasp configuration that are collision-free. On the straight parts the fruit being
  picked and its stem (``allowed``) may touch the gripper and nothing else; primitives inside
  the fruit's sphere (its calyx) are ignored, as in ``ik.picking_configuration``. The
  pre-grasp configuration, where the transfer motion ends, must be clear of everything. Both
  straight parts come back timed (``timing.time_parameterize``), from rest to rest; the
  retreat is the approach played backwards, the same certified geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin
from numba import njit

from app.core.errors import (
    FruitUnreachableError,
    GoalInCollisionError,
    PlannerInputError,
    SettingsError,
)
from app.core.defaults import DEFAULT_APPROACH_DISTANCE, DEFAULT_FRUIT_RADIUS, MAX_MOTION_DURATION_S
from app.core.model.ik import tool_frame, cross3, fruit_target, solve_pose
from app.core.model.robot import REVOLUTE, RobotModel
from app.core.collision.scene import Scene
from app.core.model.kinematics import forward, to_world, tool_pose_solve, tool_positions
from app.core.collision import certify as K
from app.core.collision.environment import Environment
from app.core.collision.world import DEFAULT_MAX_DEPTH
from app.core.motion.quintic import peaks, subdivision
from app.core.motion.timing import MotionChecker, Trajectory, motion_is_free, time_parameterize


DEFAULT_MAX_DEVIATION = 0.002
"""Metres: the tool stays this close to the straight line on the approach and the retreat."""

POSE_TOL = 1e-10
"""Metres and radians: each waypoint of a line solves its pose at least this closely."""

SOLVE_ITERATIONS = 30
"""Gauss-Newton iterations a waypoint's solve may take from the previous waypoint."""

SOLVE_DAMPING = 1e-6
"""The waypoint solve's damping (``ik.levenberg_marquardt``): light, a nearby target."""

SOLVE_TOL = 1e-13
"""Metres and radians (twist norm): a waypoint's solve stops below this error."""

ROTATION_STEP = 0.05
"""Radians of tool rotation per waypoint at most (a line that turns the tool)."""

MIN_LINE_STEP = 1e-5
"""Metres (or radians) of the line: a waypoint step halved below this gives the line up."""

_TRACE_REASONS = (
    None,
    "the pose does not solve near the previous waypoint (singular or out of reach)",
    "the line leaves the joint limits",
    "a joint jumps (the line passes near a singularity)",
    "the joints cannot follow the line within {mm:g} mm",
)
"""``_trace_kernel``'s reason codes (0: followed) as ``_trace`` reports them."""


def _positive(value, name: str, hi: float, *, lo_open: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and (v > 0.0 if lo_open else v >= 0.0) and v <= hi):
        bracket = "(" if lo_open else "["
        raise SettingsError(f"must be a number in {bracket}0, {hi:g}], got {value!r}", field=name)
    return v


def approach_pose(fruit_position, approach_dir=None,
                  distance: float = DEFAULT_APPROACH_DISTANCE) -> pin.SE3:
    """The pre-grasp tool pose: the grasp pose (``ik.fruit_target``) moved ``distance`` metres
    back along the approach direction (its z axis), same orientation."""
    d = _positive(distance, "approach_distance", 1.0, lo_open=False)
    target = fruit_target(fruit_position, approach_dir)
    return pin.SE3(target.rotation.copy(), target.translation - d * target.rotation[:, 2])


# -- the line -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Line:
    p0: np.ndarray
    p1: np.ndarray
    R0: np.ndarray
    omega: np.ndarray  # R(lam) = R0 exp(lam omega)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (m) of each point (m, 3) from the segment p0-p1."""
        d = self.p1 - self.p0
        den = float(d @ d)
        if den == 0.0:
            return np.linalg.norm(points - self.p0, axis=1)
        t = np.clip((points - self.p0) @ d / den, 0.0, 1.0)
        return np.linalg.norm(points - self.p0 - t[:, None] * d, axis=1)


def _tool_positions(robot: RobotModel, data: pin.Data, qs: np.ndarray) -> np.ndarray:
    # the compiled FK of the chain (tested against Pinocchio), one call for all samples
    return tool_positions(robot.chain, qs)


@lru_cache(maxsize=8)
def _curvature(robot: RobotModel) -> np.ndarray:
    """(n, n) ``W[i, j] = reach[max(i, j)]``: ``|d2 p / dq_i dq_j| <= W[i, j]`` for any point
    ``p`` of the arm (proof: module docstring), so ``|p''| <= |qd|^T W |qd| + reach . |qdd|``.
    Read-only, one per robot (a line's trace asks for it at every waypoint)."""
    if np.any(robot.chain.joint_type != REVOLUTE):
        raise ValueError("the line-deviation bound is proven for revolute joints only")
    idx = np.arange(robot.nq)
    W = np.ascontiguousarray(robot.chain.reach[np.maximum.outer(idx, idx)])
    W.setflags(write=False)
    return W


@njit(cache=True)
def _segment_distance(p, p0, p1) -> float:
    """Distance (m) of the point ``p`` from the segment p0-p1 (``_Line.distance``)."""
    d0, d1, d2 = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    r0, r1, r2 = p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]
    den = d0 * d0 + d1 * d1 + d2 * d2
    if den > 0.0:
        t = min(max((r0 * d0 + r1 * d1 + r2 * d2) / den, 0.0), 1.0)
        r0, r1, r2 = r0 - t * d0, r1 - t * d1, r2 - t * d2
    return math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)


@njit(cache=True)
def _chord_deviation_kernel(placement, joint_type, axis, tool_joint, tool_pos, W, p0, p1, qa,
                            qb, tolerance) -> float:
    """``_chord_deviation`` in one compiled call (the FK samples included)."""
    n = qa.shape[0]
    dq = np.abs(qb - qa)
    Q = 0.0
    for k in range(n):
        v = 0.0
        for i in range(n):
            v += dq[i] * W[i, k]
        Q += v * dq[k]
    m = max(1, int(math.ceil(math.sqrt(Q / (8.0 * tolerance)))))
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    p = np.empty(3)
    q = np.empty(n)
    step = 1.0 / m
    prev = 0.0
    worst = -np.inf
    for i in range(m + 1):
        f = 1.0 if i == m else i * step  # numpy's linspace(0, 1, m + 1)
        for j in range(n):
            q[j] = qa[j] + f * (qb[j] - qa[j])
        forward(placement, joint_type, axis, q, rot, pos)
        to_world(rot, pos, tool_joint, tool_pos, p)
        dist = _segment_distance(p, p0, p1)
        if i > 0:
            worst = max(worst, max(prev, dist))
        prev = dist
    return worst + Q / (8.0 * m * m)


def _chord_deviation(robot, line: _Line, qa, qb, tolerance: float) -> float:
    """Bound (m) on the tool's distance from the line along the straight joint move qa -> qb:
    the tool's path p(lam), lam in [0, 1], has |p''| <= Q = |dq|^T W |dq| (``_curvature``), so
    on m equal pieces it is within Q / (8 m^2) <= ``tolerance`` of the chords between its
    samples, and on a chord the (convex) distance to the line is at most its ends' larger.
    One compiled call (``_chord_deviation_kernel``)."""
    ch = robot.chain
    joint, _, pos = tool_frame(robot)
    return float(_chord_deviation_kernel(
        ch.placement, ch.joint_type, ch.axis, joint, pos, _curvature(robot),
        np.ascontiguousarray(line.p0, dtype=float), np.ascontiguousarray(line.p1, dtype=float),
        np.ascontiguousarray(qa, dtype=float), np.ascontiguousarray(qb, dtype=float),
        float(tolerance)))


def path_line_deviation(robot: RobotModel, path, p0, p1, *, tolerance: float = 5e-5) -> float:
    """A bound (m) on the tool's distance from the segment p0-p1 along the joint path ``path``
    (W, n) followed segment by segment in joint space (proof: module docstring); at most
    ``tolerance`` m above the largest sampled distance."""
    path = np.asarray(path, dtype=float)
    line = _Line(np.asarray(p0, float), np.asarray(p1, float), np.eye(3), np.zeros(3))
    data = robot.model.createData()
    if len(path) == 1:
        return float(line.distance(_tool_positions(robot, data, path))[0])
    return max(_chord_deviation(robot, line, a, b, tolerance)
               for a, b in zip(path[:-1], path[1:]))


def trajectory_line_deviation(robot: RobotModel, trajectory: Trajectory, p0, p1, *,
                              tolerance: float = 5e-5, counts: dict | None = None) -> float:
    """A bound (m) on the tool's distance from the segment p0-p1 along the executed motion.

    On an interval of the executed quintic (``trajectory.executed``) with exact per-joint
    peaks ``V_j = max|qd_j|`` and ``A_j = max|qdd_j|`` (``quintic.peaks``), the tool's
    acceleration is at most ``P = V^T W V + reach . A`` (``_curvature``). Cut into ``m`` pieces
    of ``d <= sqrt(8 tolerance / P)`` seconds, the tool is within ``P d^2 / 8 <= tolerance`` of
    the straight chords between its sampled positions, and on each chord the distance to the
    line (a convex function) is at most its ends' larger: the bound is that plus ``P d^2/8``,
    at most ``tolerance`` above the largest sampled distance. ``counts``: receives the number
    of FK samples (``"samples"``).
    """
    line = _Line(np.asarray(p0, float), np.asarray(p1, float), np.eye(3), np.zeros(3))
    data = robot.model.createData()
    reach = robot.chain.reach
    qu = trajectory.executed
    worst = float(line.distance(_tool_positions(robot, data, qu.q[:1]))[0])
    if len(qu.t) < 2:
        return worst
    vel, acc = peaks(qu)
    h = qu.intervals
    P = np.einsum("ij,jk,ik->i", vel, _curvature(robot), vel) + acc @ reach
    m = np.maximum(1, np.ceil(h * np.sqrt(P / (8.0 * tolerance)))).astype(int)
    owner, frac = subdivision(m)
    times = np.append(qu.t[:-1][owner] + frac * h[owner], qu.t[-1])
    qs = qu.sample(times)[0]
    if counts is not None:
        counts["samples"] = len(qs)
    dist = line.distance(_tool_positions(robot, data, qs))
    gap = P[owner] * (h[owner] / m[owner]) ** 2 / 8.0
    return max(worst, float(np.max(np.maximum(dist[:-1], dist[1:]) + gap)))


_EXP3_TAYLOR = 1e-4
"""Radians: below this angle ``_exp3`` takes ``sin t / t`` and ``(1 - cos t) / t^2`` from
their Taylor series (dropped terms ~1e-17), which the closed forms lose to cancellation."""

_TRACE_ROWS = 64
"""Waypoint rows ``_trace_kernel`` allocates first (doubled when a line needs more)."""


@njit(cache=True)
def _exp3(w, out):
    """``out`` (3, 3) := the rotation ``exp([w]x)`` (Rodrigues; ``_EXP3_TAYLOR``)."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    t = math.sqrt(t2)
    if t < _EXP3_TAYLOR:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    K2 = K @ K
    for i in range(3):
        for j in range(3):
            out[i, j] = a * K[i, j] + b * K2[i, j]
        out[i, i] += 1.0


@njit(cache=True)
def _trace_kernel(placement, joint_type, axis, tool_joint, tool_rot, tool_pos, lower, upper, W,
                  p0, p1, R0, omega, q_start, length, angle, step, max_joint_step, tolerance,
                  budget, pose_tol, iterations, damping, solve_tol, rotation_step, min_step):
    """``_trace``'s loop in one compiled call: (waypoints (K, n), reason code), code 0 when
    the line is followed (``_TRACE_REASONS``)."""
    n = q_start.shape[0]
    cap = _TRACE_ROWS
    buf = np.empty((cap, n))
    buf[0] = q_start
    k = 1
    d_lam = min(1.0, step / length if length > 0 else 1.0,
                rotation_step / angle if angle > 0 else 1.0)
    lam = 0.0
    q = q_start.copy()
    q_new = np.empty(n)
    Rl = np.empty((3, 3))
    Rt = np.empty((3, 3))
    pt = np.empty(3)
    scale = max(length, angle, 1e-9)
    while lam < 1.0:
        nxt = min(1.0, lam + d_lam)
        _exp3(nxt * omega, Rl)
        for a in range(3):
            pt[a] = p0[a] + nxt * (p1[a] - p0[a])
            for b in range(3):
                Rt[a, b] = R0[a, 0] * Rl[0, b] + R0[a, 1] * Rl[1, b] + R0[a, 2] * Rl[2, b]
        q_new[:] = q
        err = tool_pose_solve(placement, joint_type, axis, tool_joint, tool_rot, tool_pos, Rt,
                              pt, q_new, iterations, damping, solve_tol)
        reason = 0
        if err > pose_tol:
            reason = 1
        elif np.any(q_new < lower) or np.any(q_new > upper):
            reason = 2
        elif np.max(np.abs(q_new - q)) > max_joint_step:
            reason = 3
        elif _chord_deviation_kernel(placement, joint_type, axis, tool_joint, tool_pos, W, p0,
                                     p1, q, q_new, tolerance) > budget:
            reason = 4
        if reason != 0:
            d_lam *= 0.5
            if d_lam * scale < min_step:
                return buf[:k].copy(), reason
            continue
        lam = nxt
        q[:] = q_new
        if k == cap:
            grown = np.empty((2 * cap, n))
            grown[:cap] = buf
            buf = grown
            cap *= 2
        buf[k] = q
        k += 1
        d_lam = min(1.5 * d_lam, step / length if length > 0 else 1.0, 1.0)
    return buf[:k].copy(), 0


def _trace(robot: RobotModel, q_start: np.ndarray, target: pin.SE3, max_deviation: float,
           step: float, max_joint_step: float, tolerance: float):
    """(waypoints, None) along the line from the tool at ``q_start`` to ``target``, or
    (None, reason).

    Waypoints about ``step`` metres (or ``ROTATION_STEP`` rad) apart, each solving its pose by
    lightly damped Gauss-Newton from the previous one (``ik.levenberg_marquardt``) within
    ``POSE_TOL``; a step is halved where the solve fails, leaves the limits, jumps more than
    ``max_joint_step`` rad or strays (``_chord_deviation`` over half of ``max_deviation``:
    the other half is the timed motion's); one compiled call (``_trace_kernel``)."""
    M0 = robot.tool_pose(q_start)
    line = _Line(np.array(M0.translation), np.array(target.translation), np.array(M0.rotation),
                 pin.log3(M0.rotation.T @ target.rotation))
    length = float(np.linalg.norm(line.p1 - line.p0))
    angle = float(np.linalg.norm(line.omega))
    ch = robot.chain
    joint, rot, pos = tool_frame(robot)
    path, code = _trace_kernel(
        ch.placement, ch.joint_type, ch.axis, joint, rot, pos, robot.lower, robot.upper,
        _curvature(robot), line.p0, line.p1, np.ascontiguousarray(line.R0),
        np.ascontiguousarray(line.omega, dtype=float),
        np.ascontiguousarray(q_start, dtype=float), length, angle, float(step),
        float(max_joint_step), float(tolerance), 0.5 * max_deviation, POSE_TOL,
        SOLVE_ITERATIONS, SOLVE_DAMPING, SOLVE_TOL, ROTATION_STEP, MIN_LINE_STEP)
    if code != 0:
        return None, _TRACE_REASONS[code].format(mm=max_deviation * 1e3)
    return path, None


def cartesian_line(robot: RobotModel, q_pregrasp, target_pose: pin.SE3, *,
                   max_deviation: float = DEFAULT_MAX_DEVIATION, step: float = 0.01,
                   max_joint_step: float = 0.2, tolerance: float = 5e-5) -> np.ndarray:
    """Joint waypoints (K, n) moving the tool straight from its pose at ``q_pregrasp`` to
    ``target_pose``, first row ``q_pregrasp``, last row solving ``target_pose`` within
    ``POSE_TOL``.

    Followed segment by segment in joint space, the tool stays within ``max_deviation / 2``
    metres of the line (the other half is left for the timed motion's spline); waypoints are
    about ``step`` metres apart, closer where the joints curve. Raises
    ``FruitUnreachableError`` (field ``fruit.approach``) when the line cannot be followed on
    this IK branch (a singularity, the joint limits).
    """
    q0 = robot.check_configuration(q_pregrasp, "q_pregrasp")
    dev = _positive(max_deviation, "max_deviation", 0.1)
    path, reason = _trace(robot, q0, target_pose, dev, _positive(step, "step", 1.0),
                          _positive(max_joint_step, "max_joint_step", 3.2),
                          _positive(tolerance, "tolerance", 0.01))
    if path is None:
        raise FruitUnreachableError(f"the straight line cannot be followed: {reason}",
                                    field="fruit.approach")
    return path


# -- the plan -------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ApproachPlan:
    """How the gripper meets one fruit and leaves it. Arrays are read-only."""

    fruit: np.ndarray
    """(3,) the fruit's centre, metres."""
    direction: np.ndarray
    """(3,) unit approach direction used (the tool z axis at the grasp)."""
    requested_direction: np.ndarray
    """(3,) the direction asked for (the default one when none was)."""
    distance: float
    """Metres from the pre-grasp tool position to the fruit's centre."""
    grasp_pose: pin.SE3
    pregrasp_pose: pin.SE3
    q_grasp: np.ndarray
    q_pregrasp: np.ndarray
    """Where the transfer motion ends: clear of every obstacle (the fruit and stem included)."""
    approach_path: np.ndarray
    """(K, n) joint waypoints from ``q_pregrasp`` to ``q_grasp`` along the straight line."""
    retreat_path: np.ndarray
    """``approach_path`` reversed."""
    approach: Trajectory
    """The approach timed from rest to rest (``times`` one per row of ``approach_path``)."""
    retreat: Trajectory
    """The retreat timed from rest to rest: the approach backwards in time (``reversed``)."""
    line_deviation: float
    """Metres: bound on the tool's distance from the line over both timed motions."""
    min_clearance: float
    """Metres: smallest coal clearance evaluated on the straight parts (allowed contacts
    excluded)."""
    branch: int
    """Index of the grasp configuration among ``ik.solve_pose``'s solutions (sorted by joint
    distance to the start)."""
    candidates_tried: int
    rejected: tuple[str, ...]
    """Why each candidate before the chosen one was rejected."""
    configurations: np.ndarray = None
    """(m, n) every IK solution at the chosen direction (``branch`` indexes it), radians."""
    collision_free: int = 0
    """How many of ``configurations`` are free at the grasp (allowed contacts excepted)."""


def _directions(requested: np.ndarray, tilts_deg, azimuths: int) -> list[np.ndarray]:
    """The requested direction, then directions tilted from it by each angle in ``tilts_deg``
    at ``azimuths`` evenly spaced azimuths (starting from the one that tilts towards world
    up, i.e. coming more from below)."""
    z = requested / np.linalg.norm(requested)
    ref = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = ref - (ref @ z) * z
    e1 /= np.linalg.norm(e1)
    e2 = cross3(z, e1)
    out = [z]
    for tilt in tilts_deg:
        t = math.radians(tilt)
        for k in range(azimuths):
            phi = 2.0 * math.pi * k / azimuths
            out.append(math.cos(t) * z + math.sin(t) * (math.cos(phi) * e1 + math.sin(phi) * e2))
    return out


def plan_approach(
    robot: RobotModel,
    scene: Scene,
    fruit,
    approach=None,
    start=None,
    *,
    allowed=(),
    distance: float = DEFAULT_APPROACH_DISTANCE,
    fruit_radius: float = DEFAULT_FRUIT_RADIUS,
    max_deviation: float = DEFAULT_MAX_DEVIATION,
    min_clearance: float = 0.0,
    alternative_tilts_deg=(15.0, 30.0, 45.0),
    alternative_azimuths: int = 8,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    environment: Environment | None = None,
    max_duration: float = MAX_MOTION_DURATION_S,
) -> ApproachPlan:
    """The straight approach into the fruit at ``fruit`` (3,) m and the retreat from it.

    ``approach``: the direction the gripper moves into the fruit (default and roll convention:
    ``ik.fruit_target``). ``start``: the arm's configuration before the transfer (default all
    zeros); IK branches nearer to it are tried first. ``allowed``: indices of scene primitives
    (the fruit, if the scene has it, and its stem) that may touch the gripper on the straight
    parts. Candidates are tried in order: every collision-free IK branch at the requested
    direction, then the same at each alternative direction (``alternative_tilts_deg`` from the
    requested one, ``alternative_azimuths`` around it; ``()`` for none). A candidate is taken
    when its grasp configuration (also with the fruit held: checked before its line is
    traced), its straight line (every segment certified to keep ``min_clearance``) and its
    pre-grasp configuration are free of the scene, the robot's
    surroundings (``environment``, default the robot's) and its own links, the line can be
    followed within ``max_deviation`` m, the timed motions stay within it too, and the retreat
    is free with the fruit held in the gripper.

    Raises ``FruitUnreachableError`` (field ``fruit.position``) when no direction has an IK
    solution within the joint limits, ``GoalInCollisionError`` (field ``fruit.position``) when
    solutions exist but every candidate is blocked, and the input errors of
    ``ik.fruit_target``, ``MotionChecker`` (field ``allowed_contacts``) and the settings.
    """
    requested = fruit_target(fruit, approach)
    centre = np.array(requested.translation)
    z_req = np.array(requested.rotation[:, 2])
    d = _positive(distance, "approach_distance", 1.0)
    radius = _positive(fruit_radius, "fruit.radius", 1.0)
    dev = _positive(max_deviation, "max_deviation", 0.1)
    clear_min = _positive(min_clearance, "min_clearance", 1.0, lo_open=False)
    _positive(velocity_scale, "velocity_scale", 1.0)
    _positive(acceleration_scale, "acceleration_scale", 1.0)
    if int(alternative_azimuths) < 1:
        raise SettingsError("must be at least 1", field="alternative_azimuths")
    for t in alternative_tilts_deg:
        _positive(t, "alternative_tilts_deg", 90.0)
    q_start = np.zeros(robot.nq) if start is None else robot.check_configuration(start, "start")
    calyx = np.flatnonzero(scene.inside_sphere(centre, radius)).tolist()
    touching = MotionChecker(robot, scene, allowed=allowed, ignored=calyx,
                             influence=clear_min + 0.05, environment=environment)
    # after the gripper closes the fruit moves with it: the retreat carries it. The retreat
    # retraces the approach, whose every other pair ``touching`` certifies (the same model
    # without the fruit), so only the fruit's own pairs are left to check (with the whole
    # holding model the small tree's retreat check took 2.7 ms, now 2.1)
    holding = MotionChecker(robot, scene, allowed=allowed, ignored=calyx,
                            influence=clear_min + 0.05, environment=environment,
                            held_radius=radius, held_only=True)
    strict = MotionChecker(robot, scene, ignored=calyx, influence=0.05, environment=environment)

    directions = _directions(z_req, alternative_tilts_deg, int(alternative_azimuths))
    rejected: list[str] = []
    any_solution = False
    unreachable_reason = ""
    tried = 0
    for direction in directions:
        target = fruit_target(centre, direction)
        pre = pin.SE3(target.rotation.copy(), target.translation - d * target.rotation[:, 2])
        label = f"approach ({direction[0]:.3f}, {direction[1]:.3f}, {direction[2]:.3f})"
        try:
            configs = solve_pose(robot, target, start=q_start)
        except FruitUnreachableError as exc:
            unreachable_reason = exc.message
            rejected.append(f"{label}: no IK solution ({exc.message})")
            continue
        any_solution = True
        # every branch's grasp clearance in one compiled call (the same kernel evaluation as
        # ``clearance``); ``collision_free`` counts them too
        grasp_clear = touching.clearances(configs)
        for branch, q_grasp in enumerate(configs):
            tried += 1
            where = f"{label}, branch {branch}"
            if grasp_clear[branch] <= clear_min:
                rejected.append(f"{where}: the grasp configuration touches an obstacle")
                continue
            # the retreat starts here with the fruit held: where that touches, its check
            # (``motion_is_free`` with ``holding``, the kernel's slacks at the motion's points)
            # fails at its first point, after the line's trace and timing; one evaluation
            # tells it before them (canopy 19's 65 timed lines all failed so)
            if holding.slack(q_grasp, clear_min) <= 0.0:
                rejected.append(f"{where}: the fruit held at the grasp configuration touches"
                                " an obstacle (the retreat cannot start)")
                continue
            back, reason = _trace(robot, q_grasp, pre, dev, 0.01, 0.2, 5e-5)
            if back is None:
                rejected.append(f"{where}: {reason}")
                continue
            q_pre = back[-1]
            c_pre = strict.clearance(q_pre)
            if c_pre <= clear_min:
                rejected.append(f"{where}: the pre-grasp configuration touches an obstacle")
                continue
            path = back[::-1].copy()
            clear = touching.clearances(path)
            if not _line_is_free(touching, path, clear_min):
                rejected.append(f"{where}: the straight line is blocked")
                continue
            timed = _time_line(robot, path, touching, pre.translation, target.translation, dev,
                               clear_min, velocity_scale, acceleration_scale, max_duration)
            if timed is None:
                rejected.append(f"{where}: the timed motion leaves the line or its clearance")
                continue
            if not motion_is_free(timed[0], holding, clear_min):
                rejected.append(f"{where}: the retreat with the fruit held is blocked")
                continue
            forward, backward, line_dev = timed
            path.setflags(write=False)
            retreat_path = path[::-1]
            return ApproachPlan(
                fruit=_frozen(centre), direction=_frozen(direction),
                requested_direction=_frozen(z_req), distance=d, grasp_pose=target,
                pregrasp_pose=pre, q_grasp=_frozen(path[-1]), q_pregrasp=_frozen(path[0]),
                approach_path=path, retreat_path=retreat_path, approach=forward,
                retreat=backward, line_deviation=line_dev,
                min_clearance=float(min(clear.min(), forward.min_clearance,
                                        backward.min_clearance)),
                branch=branch, candidates_tried=tried, rejected=tuple(rejected),
                configurations=_frozen(configs),
                collision_free=int(np.count_nonzero(grasp_clear > clear_min)),
            )
    p = centre
    where = f"fruit at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"
    if not any_solution:
        raise FruitUnreachableError(
            f"{where}: no approach direction tried has an IK solution ({unreachable_reason})",
            field="fruit.position")
    raise GoalInCollisionError(
        f"{where}: every one of the {tried} grasp configurations over {len(directions)}"
        f" approach directions is blocked; first: {rejected[0] if rejected else '-'}",
        field="fruit.position")


def _line_is_free(checker: MotionChecker, path: np.ndarray, margin: float) -> bool:
    """Whether every straight joint move between consecutive rows of ``path`` (K >= 2, n) is
    certified to keep ``margin`` (m) in ``checker``'s model: its waypoints' slacks and the
    kernel's certification of each move (``certify.certify_path``, one compiled call; a
    waypoint that does not keep the margin blocks the moves from and to it)."""
    m = checker.model
    slack = np.empty((len(path), m.n_slots))
    return K.certify_path(m.world, m.ws, np.ascontiguousarray(path, dtype=float), float(margin),
                          DEFAULT_MAX_DEPTH, slack) == -1


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _time_line(robot, path, checker, p0, p1, max_deviation, min_clearance, vs, acs,
               max_duration):
    """The approach timed and the retreat as its time reversal (the same geometry, so the
    same checks), with the tool's line deviation proven on the timed motion; None when the
    spline cannot be brought within ``max_deviation``."""
    joint_dev = 1e-3
    for _ in range(4):
        try:
            forward = time_parameterize(robot, path, velocity_scale=vs, acceleration_scale=acs,
                                        checker=checker, max_deviation=joint_dev,
                                        min_clearance=min_clearance, max_duration=max_duration)
        except PlannerInputError as exc:
            if isinstance(exc, SettingsError):
                raise
            return None
        worst = trajectory_line_deviation(robot, forward, p0, p1)
        if worst <= max_deviation:
            return forward, forward.reversed(), worst
        joint_dev *= 0.25
    return None


__all__ = [
    "ApproachPlan",
    "DEFAULT_APPROACH_DISTANCE",
    "DEFAULT_MAX_DEVIATION",
    "approach_pose",
    "cartesian_line",
    "path_line_deviation",
    "plan_approach",
    "trajectory_line_deviation",
]
