"""Inverse kinematics for the picking configuration: the joint angles that put the tool at a fruit.

**The target.** ``fruit_target`` turns a fruit's centre and an approach direction into a tool
pose: the tool frame (the gripper's centre point, URDF frame ``tool``) at the fruit's centre,
its z axis along the approach (the direction the gripper moves *into* the fruit). The roll
about that axis is fixed by convention (see ``fruit_target``).

**The closed form.** The EC63 is UR-like: joint 1 vertical, joints 2-4 parallel and
perpendicular to it, joint 5 perpendicular to joint 4, and the axes of joints 5 and 6 meet in
one point, the wrist centre ``W``. Every number below is read from the Pinocchio model (joint
placements ``P_i``, each joint turning about its local z, ``T = P1 Rz(q1) P2 Rz(q2) ... P6
Rz(q6) P_tool``) and the structure is checked when the model is first used:

1. ``W`` sits at a fixed point of the tool frame (joint 6 turns about a line through it). Its
   offset ``D`` along the axis of joints 2-4 (measured from joint 1's axis) is the same for
   every ``q2, q3, q4``, so ``rho cos(q1 + alpha - phi) = D``, ``(rho, phi)`` the horizontal
   polar coordinates of ``W``: two shoulder branches.
2. The joint 6 axis (the tool z) makes an angle with the axis of joints 2-4 that depends on
   ``q5`` alone: ``cos(q5 - gamma5) = z_tool . axis2(q1)``: two wrist branches.
3. The axis of joints 2-4 seen in the tool frame depends on ``q5`` and ``q6`` alone: its
   azimuth about the tool z gives ``q6``. When ``sin`` of the wrist angle vanishes (the wrist
   singularity, axes 4 and 6 aligned) ``q6`` is free; it is then set to ``start``'s ``q6``.
4. Joints 2-4 form a planar 3R chain: the law of cosines on joint 4's origin gives ``q3``
   (two elbow branches), then ``q2``, and the frame's rotation gives ``q4``.

That gives up to 2 x 2 x 2 = 8 solutions, each checked against the pose with Pinocchio's
forward kinematics (refined by a few Levenberg-Marquardt steps if a round-off ever leaves it
above 1e-10; kept only within ``POSITION_TOL`` and ``ROTATION_TOL``).

**The numerical fallback.** A robot without that structure is solved by damped least squares
(Levenberg-Marquardt on ``log6`` of the frame error, ``Jlog6`` times the frame Jacobian) from
``start``, 8 "branch" seeds (shoulder front/back x elbow up/down x wrist flip) and random seeds
from a private ``np.random.default_rng(seed)``. Tests run it on the EC63 as the second
computation that shows the closed form misses no solution.

**Joint limits.** Solutions are angles modulo 2 pi. Each joint's value is moved by whole turns
into its limits, choosing the equivalent nearest to ``start`` (most EC63 joints have a +-2 pi
range, so one analytic branch has several equivalents; exactly one, the nearest, is returned).
A branch that no turn brings within the limits (the elbow's +-162 deg) is dropped.

**Collisions.** ``collision_free`` is coal's clearance > 0 between the arm's capsules and the
scene (obstacles only: the checker knows no self-collision and no ground). The fruit being
picked is the target, not an obstacle; the caller passes a scene without it. Primitives lying
entirely inside the fruit's sphere (``fruit_radius`` about the fruit centre: the fruit itself if
it was left in, its calyx) are ignored too: the gripper closes on them by design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin
from numba import njit

from app.core.defaults import DEFAULT_FRUIT_RADIUS  # noqa: F401  (re-exported: ik's default)
from app.core.errors import (
    FruitUnreachableError,
    GoalInCollisionError,
    InvalidGeometryError,
    NonFiniteError,
    ShapeError,
)
from app.core.model.kinematics import tool_pose_solve
from app.core.model.robot import RobotModel
from app.core.collision.scene import MAX_COORDINATE, Scene
from app.core.collision.validate import CollisionChecker


POSITION_TOL = 1e-6
"""Metres: every returned configuration puts the tool this close to the target."""

ROTATION_TOL = 1e-6
"""Radians: ... and within this angle of the target orientation (|log3|)."""

_TWO_PI = 2.0 * math.pi
_EZ = np.array([0.0, 0.0, 1.0])
_STRUCTURE_TOL = 1e-9  # how far from exact a "parallel", "perpendicular" or "meet" may be
_COS_SLACK = 1e-9  # |cos| up to 1 + this is clipped (the pose sits on a reach boundary)
_SINGULAR = 1e-10  # below this, the wrist is singular and q6 is free
_DUPLICATE = 1e-6  # rad (max over joints, modulo 2 pi): two solutions are the same
_LIMIT_SLACK = 1e-9  # rad past a limit that is clipped rather than rejected
_CLEAR_MARGIN = 1e-3  # m added to the boxes of the obstacle pre-filter


@dataclass(frozen=True)
class PickingSolution:
    """Every picking configuration for one fruit, and the one to plan to.

    The arrays are read-only.
    """

    target: pin.SE3
    """The tool pose solved for (base frame, metres)."""
    configurations: np.ndarray
    """(m, 6) distinct IK solutions within the joint limits, radians, sorted by joint distance
    (Euclidean norm over the joints) to ``start``."""
    collision_free: np.ndarray
    """(m,) bool: coal clearance > 0 against the scene (the fruit itself excluded)."""
    chosen: int
    """Index of the collision-free solution nearest to ``start``."""

    @property
    def goal(self) -> np.ndarray:
        """``configurations[chosen]`` (a writable copy)."""
        return self.configurations[self.chosen].copy()


# -- the target ---------------------------------------------------------------------------------


def cross3(a, b) -> np.ndarray:
    """``np.cross`` of two 3-vectors, bit for bit (each component ``a_i b_j - a_k b_l``, as
    numpy computes it): numpy 2's ``cross`` spends ~80 us on axis handling for 3 numbers, and
    a fruit's IK and approach directions take several."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def vector3(value, field: str) -> np.ndarray:
    """``value`` as 3 finite floats (a copy), or ``ShapeError``/``NonFiniteError`` naming ``field``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"must be 3 numbers ({exc})", field=field) from None
    if arr.shape != (3,):
        raise ShapeError(f"must be 3 numbers, got shape {arr.shape}", field=field)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError("coordinates must be finite numbers", field=field)
    return arr.copy()


def fruit_target(position, approach=None) -> pin.SE3:
    """The tool pose that picks a fruit at ``position`` (base frame, metres).

    The tool frame's origin is the fruit's centre and its z axis is ``approach`` normalised:
    the direction the gripper moves into the fruit. ``approach=None`` means horizontal, from
    the robot's base towards the fruit: ``(x, y, 0) / |(x, y)|``, or the base's +x axis for a
    fruit straight above or below the base's origin.

    Roll convention: the tool x axis is perpendicular to z and as close to world -z ("down") as
    possible, ``x = normalise(-e_z + (e_z . z) z)``; the y axis completes a right-handed frame
    (``y = z x x``). For a vertical approach "down" is undefined and x is the world +x axis
    made perpendicular to z instead. For a horizontal approach x points straight down.

    Raises ``ShapeError``/``NonFiniteError`` (field ``fruit.position`` or ``fruit.approach``),
    ``InvalidGeometryError`` for a coordinate beyond ``MAX_COORDINATE`` or a zero approach.
    """
    p = vector3(position, "fruit.position")
    if np.abs(p).max() > MAX_COORDINATE:
        raise InvalidGeometryError(
            f"a coordinate exceeds {MAX_COORDINATE} m (units are metres)", field="fruit.position"
        )
    if approach is None:
        horizontal = math.hypot(p[0], p[1])
        z = np.array([p[0] / horizontal, p[1] / horizontal, 0.0]) if horizontal > 1e-9 else (
            np.array([1.0, 0.0, 0.0])
        )
    else:
        a = vector3(approach, "fruit.approach")
        norm = float(np.linalg.norm(a))
        if norm < 1e-9:
            raise InvalidGeometryError("the approach direction must not be zero",
                                       field="fruit.approach")
        z = a / norm
    x = -_EZ + z[2] * z
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    y = cross3(z, x)
    return pin.SE3(np.column_stack([x, y, z]), p)


# -- the closed form ----------------------------------------------------------------------------


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _angle_of_rz(rotation: np.ndarray) -> float | None:
    """The angle of a rotation about z, or None when it is not one."""
    if np.abs(rotation @ _EZ - _EZ).max() > _STRUCTURE_TOL:
        return None
    return math.atan2(rotation[1, 0], rotation[0, 0])


@dataclass(frozen=True)
class _ClosedForm:
    """The EC63-type chain's constants, read from the model (see the module docstring)."""

    P: tuple  # pin.SE3 joint placements P1..P6
    tool: pin.SE3  # tool frame in joint 6's frame
    a2: np.ndarray  # axis of joints 2-4 in link 1's frame (horizontal)
    alpha: float  # its azimuth
    D: float  # wrist centre's offset along a2 from joint 1's axis (m)
    w_tool: np.ndarray  # wrist centre in the tool frame
    z6_tool: np.ndarray  # joint 6 axis in the tool frame
    r5: np.ndarray  # axis of joint 4 in joint 5's (unrotated) frame, z component 0
    k5: float  # |r5_xy| |c5_xy|
    gamma5: float  # angle(r5) - angle(c5), c5 = joint 6 axis in link 5's frame
    beta3: float
    beta4: float
    t3: np.ndarray  # xy of joint 3's origin in link 2
    t4: np.ndarray  # xy of joint 4's origin in link 3
    L3: float
    L4: float
    gamma34: float  # angle(t3) - angle(t4)


@lru_cache(maxsize=8)
def _closed_form(robot: RobotModel) -> _ClosedForm | None:
    """The closed form's constants, or None when the robot is not of the EC63/UR type."""
    m = robot.model
    if m.nq != 6 or any(m.joints[j].shortname() != "JointModelRZ" for j in range(1, 7)):
        return None
    frame = m.frames[robot.tool_frame_id]
    if frame.parentJoint != 6:
        return None
    P = tuple(m.jointPlacements[j].copy() for j in range(1, 7))
    R = [p.rotation for p in P]
    t = [np.array(p.translation) for p in P]
    tool = frame.placement.copy()
    a2 = R[1] @ _EZ
    beta3, beta4 = _angle_of_rz(R[2]), _angle_of_rz(R[3])
    r5 = R[4].T @ _EZ
    c5 = R[5] @ _EZ
    t6_dir = np.cross(t[5], c5)
    if (
        abs(a2[2]) > _STRUCTURE_TOL  # joint 2 not perpendicular to joint 1
        or beta3 is None or beta4 is None  # joints 2, 3, 4 not parallel
        or abs(r5[2]) > _STRUCTURE_TOL  # joint 5 not perpendicular to joint 4
        or np.abs(t6_dir).max() > _STRUCTURE_TOL  # axis 6 misses joint 5's origin
    ):
        return None
    k5 = math.hypot(r5[0], r5[1]) * math.hypot(c5[0], c5[1])
    L3, L4 = math.hypot(t[2][0], t[2][1]), math.hypot(t[3][0], t[3][1])
    if k5 < 1e-6 or L3 < 1e-6 or L4 < 1e-6:
        return None
    w_joint6 = -R[5].T @ t[5]  # joint 5's origin (the wrist centre) in joint 6's frame
    w_tool = tool.rotation.T @ (w_joint6 - tool.translation)
    return _ClosedForm(
        P=P,
        tool=tool,
        a2=a2,
        alpha=math.atan2(a2[1], a2[0]),
        D=float(a2 @ t[1] + t[2][2] + t[3][2] + t[4][2]),
        w_tool=w_tool,
        z6_tool=tool.rotation.T @ _EZ,
        r5=np.array([r5[0], r5[1], 0.0]),
        k5=k5,
        gamma5=math.atan2(r5[1], r5[0]) - math.atan2(c5[1], c5[0]),
        beta3=beta3,
        beta4=beta4,
        t3=t[2][:2].copy(),
        t4=t[3][:2].copy(),
        L3=L3,
        L4=L4,
        gamma34=math.atan2(t[2][1], t[2][0]) - math.atan2(t[3][1], t[3][0]),
    )


def _acos_pair(c: float) -> tuple[float, ...] | None:
    """``(+acos c, -acos c)``, one value when they coincide, None when |c| > 1 (+ slack)."""
    if abs(c) > 1.0 + _COS_SLACK:
        return None
    a = math.acos(max(-1.0, min(1.0, c)))
    return (a, -a) if a > 0.0 else (a,)


def _closed_form_branches(cf: _ClosedForm, target: pin.SE3, q6_free: float):
    """All analytic solutions (angles, not yet wrapped) and, when there are none, how far (m)
    the wrist centre is from the nearest reachable place."""
    R, p = target.rotation, target.translation
    P1, P2, P3, P4, P5, P6 = cf.P
    W = p + R @ cf.w_tool
    Wb = P1.rotation.T @ (W - P1.translation)
    rho = math.hypot(Wb[0], Wb[1])
    shortfalls: list[float] = []
    if rho < 1e-12:
        return [], [abs(cf.D)]
    shoulder = _acos_pair(cf.D / rho)
    if shoulder is None:
        return [], [abs(cf.D) - rho]
    phi = math.atan2(Wb[1], Wb[0])
    z6 = R @ cf.z6_tool
    out = []
    for b1 in shoulder:
        q1 = phi - cf.alpha + b1
        link1 = P1 * pin.SE3(_rz(q1), np.zeros(3))
        axis2 = link1.rotation @ cf.a2
        # atan2 of (|cross|, dot), not acos of the dot: exact at the wrist singularity
        cos5 = float(z6 @ axis2) / cf.k5
        if abs(cos5) > 1.0 + _COS_SLACK:  # only on a robot whose axes 5 and 6 are oblique
            shortfalls.append(0.0)
            continue
        if cf.k5 > 1.0 - 1e-12:
            b = math.atan2(float(np.linalg.norm(cross3(z6, axis2))), float(z6 @ axis2))
            wrist = (b, -b) if b > 0.0 else (b,)
        else:
            wrist = _acos_pair(cos5)
        frame2 = link1 * P2
        h = cf.tool.rotation @ (R.T @ axis2)
        for b5 in wrist:
            q5 = cf.gamma5 + b5
            g = P6.rotation.T @ (_rz(-q5) @ cf.r5)
            if math.hypot(g[0], g[1]) < _SINGULAR:
                q6 = q6_free
            else:
                q6 = math.atan2(g[1], g[0]) - math.atan2(h[1], h[0])
            tail = P5 * pin.SE3(_rz(q5), np.zeros(3)) * P6 * pin.SE3(_rz(q6), np.zeros(3)) * cf.tool
            Y = frame2.actInv(target * tail.inverse())
            px, py = Y.translation[0], Y.translation[1]
            dist = math.hypot(px, py)
            elbow = _acos_pair((dist * dist - cf.L3**2 - cf.L4**2) / (2.0 * cf.L3 * cf.L4))
            if elbow is None:
                shortfalls.append(max(dist - (cf.L3 + cf.L4), abs(cf.L3 - cf.L4) - dist))
                continue
            yaw = math.atan2(Y.rotation[1, 0], Y.rotation[0, 0])
            for b3 in elbow:
                q3 = cf.gamma34 - cf.beta3 + b3
                v = cf.t3 + _rz(cf.beta3 + q3)[:2, :2] @ cf.t4
                q2 = math.atan2(py, px) - math.atan2(v[1], v[0])
                q4 = yaw - q2 - cf.beta3 - q3 - cf.beta4
                out.append(np.array([q1, q2, q3, q4, q5, q6]))
    return out, shortfalls


# -- numerical solving ------------------------------------------------------------------------


def _pose_error(robot: RobotModel, data: pin.Data, target: pin.SE3,
                q: np.ndarray) -> tuple[float, float]:
    """(metres, radians) between the tool at ``q`` and ``target``."""
    pin.framesForwardKinematics(robot.model, data, q)
    M = data.oMf[robot.tool_frame_id]
    pos = float(np.linalg.norm(M.translation - target.translation))
    rot = float(np.linalg.norm(pin.log3(target.rotation.T @ M.rotation)))
    return pos, rot


@lru_cache(maxsize=8)
def tool_frame(robot: RobotModel) -> tuple[int, np.ndarray, np.ndarray]:
    """(chain index of the joint carrying the tool frame, the frame's rotation (3, 3) and
    origin (3,) m in that joint's frame), for the compiled solve."""
    frame = robot.model.frames[robot.tool_frame_id]
    return (int(frame.parentJoint) - 1, np.ascontiguousarray(frame.placement.rotation),
            np.ascontiguousarray(frame.placement.translation))


def levenberg_marquardt(
    robot: RobotModel, data: pin.Data | None, target: pin.SE3, q: np.ndarray, iterations: int,
    *, damping: float = 1.0, tolerance: float = 1e-12,
) -> tuple[np.ndarray, float]:
    """Damped least squares on ``log6(tool^-1 target)`` from ``q``; returns q (a new array) and
    the last |error| evaluated (the 6-D twist norm, m and rad; with every iteration used, the
    error before the last step).

    Damping ``damping |e|^2 + 1e-12`` (Sugihara's choice at 1): Gauss-Newton near a solution,
    quadratic convergence, and bounded steps far from it and at singularities; a small
    ``damping`` tracks a nearby target (the approach line) almost as plain Gauss-Newton.

    One compiled call (``kinematics.tool_pose_solve``: the chain's kinematics, ``log6``,
    ``Jlog6`` and the tool's local Jacobian, tested against Pinocchio's): the Pinocchio loop
    cost ~40 us per iteration in Python calls, and a line's failed solves run 30 each (issue
    14). ``data`` is not used (kept for the callers' signature).
    """
    ch = robot.chain
    joint, rot, pos = tool_frame(robot)
    out = np.array(q, dtype=float)
    norm = tool_pose_solve(ch.placement, ch.joint_type, ch.axis, joint, rot, pos,
                           np.ascontiguousarray(target.rotation, dtype=float),
                           np.ascontiguousarray(target.translation, dtype=float), out,
                           int(iterations), float(damping), float(tolerance))
    return out, float(norm)


def _numeric_branches(robot: RobotModel, data: pin.Data, target: pin.SE3, start: np.ndarray,
                      rng: np.random.Generator, n_random: int) -> list[np.ndarray]:
    """Solutions from ``start``, 8 branch seeds and ``n_random`` random seeds (not deduplicated)."""
    low = np.maximum(robot.lower, -math.pi)
    high = np.minimum(robot.upper, math.pi)
    p = target.translation
    heading = math.atan2(p[1], p[0])
    seeds = [start]
    for shoulder in (heading, heading + math.pi):
        for elbow in (1.0, -1.0):
            for wrist in (math.pi / 2, -math.pi / 2):
                seeds.append(np.clip([shoulder, 0.0, elbow, 0.0, wrist, 0.0], low, high))
    seeds.extend(rng.uniform(low, high, size=(n_random, robot.nq)))
    out = []
    for seed in seeds:
        q, err = levenberg_marquardt(robot, data, target, np.asarray(seed, dtype=float), 60)
        if err < 1e-9:
            out.append(q)
    return out


# -- limits, deduplication, sorting --------------------------------------------------------------


@njit(cache=True)
def _into_limits_kernel(q, start, lower, upper, slack, out) -> bool:
    """``_into_limits`` into ``out``; False when a joint has no equivalent in its limits.
    ``np.rint`` rounds half to even, as Python's ``round`` did in the Python loop."""
    for j in range(q.shape[0]):
        lo, hi = lower[j] - slack, upper[j] + slack
        k_lo = math.ceil((lo - q[j]) / _TWO_PI)
        k_hi = math.floor((hi - q[j]) / _TWO_PI)
        if k_lo > k_hi:
            return False
        k = min(max(np.rint((start[j] - q[j]) / _TWO_PI), k_lo), k_hi)
        out[j] = min(max(q[j] + k * _TWO_PI, lower[j]), upper[j])
    return True


@njit(cache=True)
def _duplicate_kernel(q, kept, count, tol) -> bool:
    """Whether ``q`` is within ``tol`` (rad, every joint, modulo whole turns) of one of the
    first ``count`` rows of ``kept``; float ``%`` is Python's (numpy's ``remainder``)."""
    for r in range(count):
        worst = 0.0
        for j in range(q.shape[0]):
            d = abs((q[j] - kept[r, j] + math.pi) % _TWO_PI - math.pi)
            if d > worst:
                worst = d
        if worst < tol:
            return True
    return False


def _into_limits(robot: RobotModel, q: np.ndarray, start: np.ndarray) -> np.ndarray | None:
    """``q`` moved by whole turns per joint into the limits, nearest to ``start``; None if a
    joint has no equivalent within its limits (one compiled call, ``_into_limits_kernel``:
    the per-joint Python loop was a fifth of ``solve_pose``)."""
    out = np.empty(len(q))
    ok = _into_limits_kernel(np.asarray(q, dtype=float), np.asarray(start, dtype=float),
                             robot.lower, robot.upper, _LIMIT_SLACK, out)
    return out if ok else None


def _same_modulo_turns(a: np.ndarray, b: np.ndarray) -> bool:
    d = np.remainder(a - b + math.pi, _TWO_PI) - math.pi
    return bool(np.abs(d).max() < _DUPLICATE)


def _duplicate(q: np.ndarray, kept) -> bool:
    """Whether ``q`` is ``_same_modulo_turns`` as any row of ``kept`` (a list of rows or an
    array; one compiled call, ``_duplicate_kernel``)."""
    if len(kept) == 0:
        return False
    rows = np.asarray(kept, dtype=float).reshape(len(kept), -1)
    return bool(_duplicate_kernel(np.asarray(q, dtype=float), rows, len(rows), _DUPLICATE))


def _limit_violation(robot: RobotModel, q: np.ndarray) -> str:
    wrapped = np.remainder(q + math.pi, _TWO_PI) - math.pi
    outside = (wrapped < robot.lower - _LIMIT_SLACK) | (wrapped > robot.upper + _LIMIT_SLACK)
    j = int(np.flatnonzero(outside)[0]) if outside.any() else 0
    return (f"{robot.joint_names[j]} = {math.degrees(wrapped[j]):.1f} deg, limits"
            f" [{math.degrees(robot.lower[j]):.1f}, {math.degrees(robot.upper[j]):.1f}] deg")


def solve_pose(robot: RobotModel, target: pin.SE3, *, start=None, seed: int = 0,
               method: str = "auto") -> np.ndarray:
    """Every distinct configuration within the limits that puts the tool at ``target``.

    Returns an (m, nq) array sorted by joint distance to ``start`` (default: all zeros), each
    row reproducing ``target`` within ``POSITION_TOL`` and ``ROTATION_TOL``. ``method``:
    ``"closed_form"`` (EC63/UR-type chains), ``"numeric"`` (multi-start Levenberg-Marquardt,
    seeded from ``np.random.default_rng(seed)``) or ``"auto"`` (the closed form when the robot
    has the structure). Raises ``FruitUnreachableError`` (field ``fruit.position``) when there is
    none, saying how far out of reach the pose is.
    """
    if robot.nq != 6:
        raise ValueError(f"a 6-D tool pose needs a 6-joint arm; {robot.name} has {robot.nq}")
    if method not in ("auto", "closed_form", "numeric"):
        raise ValueError("method must be 'auto', 'closed_form' or 'numeric'")
    start = np.zeros(robot.nq) if start is None else robot.check_configuration(start, "start")
    cf = _closed_form(robot) if method != "numeric" else None
    if method == "closed_form" and cf is None:
        raise ValueError(f"{robot.name} is not of the EC63/UR type the closed form solves")
    data = robot.model.createData()
    if cf is not None:
        raw, shortfalls = _closed_form_branches(cf, target, float(start[5]))
    else:
        raw = _numeric_branches(robot, data, target, start, np.random.default_rng(seed), 40)
        shortfalls = []

    kept = np.empty((len(raw), robot.nq))  # the first ``count`` rows
    count = 0
    violations: list[str] = []
    inaccurate = 0
    for q in raw:
        if _duplicate_kernel(q, kept, count, _DUPLICATE):
            continue
        wrapped = _into_limits(robot, q, start)
        if wrapped is None:
            violations.append(_limit_violation(robot, q))
            continue
        pos, rot = _pose_error(robot, data, target, wrapped)
        if pos > 1e-10 or rot > 1e-10:
            refined, _ = levenberg_marquardt(robot, data, target, wrapped, 10)
            refined = _into_limits(robot, refined, start)
            if refined is not None:
                wrapped = refined
                pos, rot = _pose_error(robot, data, target, wrapped)
        if pos > POSITION_TOL or rot > ROTATION_TOL:
            inaccurate += 1
            continue
        if _duplicate_kernel(wrapped, kept, count, _DUPLICATE):
            continue
        kept[count] = wrapped
        count += 1

    if not count:
        raise FruitUnreachableError(
            _unreachable_message(robot, target, shortfalls, violations, inaccurate, cf is None),
            field="fruit.position",
        )
    configs = kept[:count].copy()
    order = np.argsort(np.linalg.norm(configs - start, axis=1), kind="stable")
    return configs[order]


def _unreachable_message(robot, target, shortfalls, violations, inaccurate, numeric) -> str:
    p = target.translation
    z = target.rotation[:, 2]
    where = (f"fruit at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, approach"
             f" ({z[0]:.3f}, {z[1]:.3f}, {z[2]:.3f})")
    if violations:
        return f"{where}: reachable only outside the joint limits ({violations[0]})"
    if shortfalls:
        return (f"{where}: out of the arm's reach by {min(shortfalls):.3f} m for this approach"
                f" (how far the wrist centre is from the nearest place the arm can put it)")
    if inaccurate:
        return f"{where}: on the edge of the arm's reach, no solution within {POSITION_TOL:g} m"
    if numeric:
        return f"{where}: no configuration found that reaches this pose"
    return f"{where}: out of the arm's reach"


# -- collisions and the picking configuration --------------------------------------------------


def _obstacle_mask(robot: RobotModel, scene: Scene, configs: np.ndarray, fruit: np.ndarray,
                   fruit_radius: float) -> np.ndarray:
    """Obstacles coal must check: not inside the fruit, and overlapping the arm's bounding box
    (grown by ``_CLEAR_MARGIN``) at some configuration. Obstacles outside every box are farther
    than the margin from the arm, so leaving them out cannot change ``clearance > 0``."""
    caps = scene.capsules
    if len(caps) == 0:
        return np.zeros(0, dtype=bool)
    far_end = np.maximum(np.linalg.norm(caps[:, 0:3] - fruit, axis=1),
                         np.linalg.norm(caps[:, 3:6] - fruit, axis=1))
    inside_fruit = far_end + caps[:, 6] <= fruit_radius + 1e-9
    o_lo = np.minimum(caps[:, 0:3], caps[:, 3:6]) - caps[:, 6:7]
    o_hi = np.maximum(caps[:, 0:3], caps[:, 3:6]) + caps[:, 6:7]
    ch = robot.chain
    a_loc = np.c_[ch.cap_a, np.ones(len(ch.cap_a))]
    b_loc = np.c_[ch.cap_b, np.ones(len(ch.cap_b))]
    data = robot.model.createData()
    near = np.zeros(len(caps), dtype=bool)
    for q in configs:
        pin.forwardKinematics(robot.model, data, q)
        world = [data.oMi[int(j) + 1].homogeneous if j >= 0 else np.eye(4) for j in ch.cap_joint]
        a = np.array([w @ v for w, v in zip(world, a_loc)])[:, :3]
        b = np.array([w @ v for w, v in zip(world, b_loc)])[:, :3]
        r = ch.cap_radius[:, None] + _CLEAR_MARGIN
        lo = (np.minimum(a, b) - r).min(axis=0)
        hi = (np.maximum(a, b) + r).max(axis=0)
        near |= ((o_hi >= lo) & (o_lo <= hi)).all(axis=1)
    return near & ~inside_fruit


def picking_configuration(
    robot: RobotModel,
    scene: Scene,
    position,
    approach=None,
    *,
    start=None,
    fruit_radius: float = DEFAULT_FRUIT_RADIUS,
    seed: int = 0,
    environment=None,
) -> PickingSolution:
    """The configurations that pick the fruit at ``position`` (metres, base frame).

    ``approach``: the direction the gripper moves into the fruit (default and roll convention:
    ``fruit_target``). ``start`` (default all zeros): the current configuration; solutions are
    sorted by joint distance to it and ``chosen`` is the nearest collision-free one.
    ``fruit_radius`` (m): primitives entirely inside the fruit's sphere are not obstacles.
    ``seed``: for the numerical solver (robots without the closed form; the EC63's closed form is
    deterministic and does not use it). A candidate is collision-free when the whole robot is:
    against the scene, its surroundings (``environment``, default the robot's) and itself (a
    grasp in self-collision is no candidate); coal decides.

    Raises ``NonFiniteError``/``ShapeError`` (fields ``fruit.position``, ``fruit.approach``,
    ``start``), ``InvalidGeometryError`` (a zero approach, a bad ``fruit.radius``),
    ``FruitUnreachableError`` when no solution within the limits exists (the message says how far
    out of reach), ``GoalInCollisionError`` (field ``fruit.position``) when every solution
    touches an obstacle.
    """
    target = fruit_target(position, approach)
    try:
        radius = float(fruit_radius)
    except (TypeError, ValueError):
        radius = math.nan
    if not (math.isfinite(radius) and radius > 0.0):
        raise InvalidGeometryError(f"must be a finite radius > 0 m, got {fruit_radius!r}",
                                   field="fruit.radius")
    start = np.zeros(robot.nq) if start is None else robot.check_configuration(start, "start")
    configs = solve_pose(robot, target, start=start, seed=seed)
    mask = _obstacle_mask(robot, scene, configs, target.translation, radius)
    checker = CollisionChecker(robot, scene, mask, environment=environment)
    free = np.array([checker.clearance(q) > 0.0 for q in configs])
    if not free.any():
        raise GoalInCollisionError(
            f"all {len(configs)} configurations that pick the fruit touch an obstacle",
            field="fruit.position",
        )
    configs.setflags(write=False)
    free.setflags(write=False)
    return PickingSolution(target=target, configurations=configs, collision_free=free,
                           chosen=int(np.flatnonzero(free)[0]))


def branches_outside_limits(robot: RobotModel, target: pin.SE3, *, start=None) -> np.ndarray:
    """The closed form's solutions for ``target`` that ``solve_pose`` drops for the joint limits.

    Returns an (m, nq) array, radians, each joint wrapped into [-pi, pi), each row reproducing
    ``target`` within ``POSITION_TOL`` and ``ROTATION_TOL`` (m may be 0); no turn of any joint
    brings one within the limits. Together with ``solve_pose``'s they are every branch of the
    pose (inspection: ``app.core.inspect.ik_branches``). A robot without the closed form has
    none to report (its numerical solver only finds solutions within the limits).
    """
    cf = _closed_form(robot)
    if cf is None:
        return np.zeros((0, robot.nq))
    start = np.zeros(robot.nq) if start is None else robot.check_configuration(start, "start")
    raw, _ = _closed_form_branches(cf, target, float(start[5]))
    data = robot.model.createData()
    out: list[np.ndarray] = []
    for q in raw:
        if _into_limits(robot, q, start) is not None:
            continue  # within the limits: solve_pose's
        wrapped = np.remainder(q + math.pi, _TWO_PI) - math.pi
        if _duplicate(wrapped, out):
            continue
        pos, rot = _pose_error(robot, data, target, wrapped)
        if pos <= POSITION_TOL and rot <= ROTATION_TOL:
            out.append(wrapped)
    return np.array(out).reshape(-1, robot.nq)
