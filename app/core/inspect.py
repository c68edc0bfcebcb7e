"""Inspection: what the arm's frames are at a configuration, every IK branch of a target, and
whether given configurations (or the straight joint moves between them) are free.

Nothing here plans: it reports on what the caller gives (``/v1/fk``, ``/v1/ik``, ``/v1/check``
map onto ``forward``, ``ik_branches`` and ``check``). Metres, radians, the robot's base frame;
quaternions ``[x, y, z, w]``.

**Kinematics** are Pinocchio's (``forwardKinematics``, ``updateFramePlacements``) on the
robot's own model; a capsule's end points are the ones the kernels use (``Chain.cap_a``,
``cap_b``, in the frame of the joint that carries it), placed by Pinocchio's joint placement.

**Clearances** are coal's signed distances on the URDF's collision geometry (the independent
checker, ``collision.validate.CollisionChecker``) over the pairs the planner checks
(``collision.world.collision_model``: the scene, the robot's surroundings, the link pairs the
SRDF leaves enabled, a held fruit). Bodies farther than ``NEAR_DISTANCE`` from the arm are left
out before coal runs (the swept pre-filter of ``validate``), so every figure up to that
distance is exact and every figure beyond it is reported as ``inf`` (JSON null: nothing near),
never as a cap.

**Validity.** A configuration is free when every pair with the scene or the surroundings keeps
more than ``margin`` and no two of the arm's own links touch (its capsules hold some pairs 8 mm
apart by construction, so a foliage margin cannot apply to them; the planner itself keeps
``world.SELF_MARGIN``). A straight joint move is free when the certification kernel
(``CollisionModel.certify``) and then coal (``CollisionChecker.certify``) both certify it; where
one does not, the move is sampled every ``CONTACT_STEP_M`` of arm travel to find where the
contact begins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from app.core.collision import certify as K
from app.core.collision.environment import Environment, box_rotation
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker, swept_filter
from app.core.collision.world import CollisionModel, collision_model
from app.core.defaults import MAX_COORDINATE, MAX_INSPECT_CONFIGURATIONS, NEAR_DISTANCE
from app.core.errors import (
    FruitUnreachableError,
    InvalidGeometryError,
    NonFiniteError,
    SettingsError,
    ShapeError,
)
from app.core.fruit import Fruit, as_fruit
from app.core.model.ik import branches_outside_limits, fruit_target, solve_pose, vector3
from app.core.model.robot import RobotModel

CONTACT_STEP_M = 5e-4
"""Metres of arm travel (the motion bound) between the samples that locate a contact inside a
move: a penetration deeper than half of it is never missed (clearance is 1-Lipschitz in the
travel)."""

_MAX_SAMPLES = 20_000
"""Most samples one move's contact search takes (a longer move is sampled more coarsely)."""


# -- kinematics ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """A frame in the base frame: ``position`` (3,) m, ``quaternion`` (4,) ``[x, y, z, w]``."""

    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class LinkPose:
    """A link frame (the URDF's ``<link>``) and its pose."""

    name: str
    pose: Pose


@dataclass(frozen=True)
class CapsulePose:
    """A collision capsule in the base frame: segment ``a``-``b`` (m) swept by ``radius`` (m)."""

    name: str
    """The URDF's ``<collision name>`` (``gripper``)."""
    link: str
    """The link carrying it (``link6``)."""
    a: np.ndarray
    b: np.ndarray
    radius: float


@dataclass(frozen=True)
class Kinematics:
    """Where everything is at one configuration."""

    tool: Pose
    links: tuple[LinkPose, ...]
    capsules: tuple[CapsulePose, ...]


def _pose(M: pin.SE3) -> Pose:
    return Pose(np.array(M.translation), np.array(pin.Quaternion(M.rotation).coeffs()))


def configurations(robot: RobotModel, qs, field: str, *, clamp_tol: float | None = None,
                   most: int = MAX_INSPECT_CONFIGURATIONS) -> np.ndarray:
    """``qs`` (one configuration or a list of them, rad) as an (N, nq) array.

    One configuration's errors name ``field[j]``, a list's ``field[i][j]``. With ``clamp_tol``
    each is checked against the joint limits (``check_configuration``: clamped within the
    tolerance, else ``JointLimitError``); without, only shape and finiteness are.
    """
    try:
        arr = np.asarray(qs, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"must be joint configurations of {robot.nq} numbers",
                         field=field) from None
    single = arr.ndim == 1
    rows = arr.reshape(1, -1) if single else arr
    if rows.ndim != 2 or rows.shape[1] != robot.nq or len(rows) == 0:
        raise ShapeError(f"must be configurations of {robot.nq} joint values, got shape "
                         f"{arr.shape}", field=field)
    if len(rows) > most:
        raise ShapeError(f"{len(rows)} configurations; at most {most}", field=field)
    out = np.empty_like(rows)
    for i, q in enumerate(rows):
        name = field if single else f"{field}[{i}]"
        if clamp_tol is not None:
            out[i] = robot.check_configuration(q, name, clamp_tol=clamp_tol)
        elif not np.all(np.isfinite(q)):
            raise NonFiniteError("joint values must be finite numbers", field=name)
        else:
            out[i] = q
    return out


def forward(robot: RobotModel, qs, *, field: str = "configurations") -> list[Kinematics]:
    """For each configuration of ``qs`` (rad; one or many, any finite values: forward
    kinematics needs no joint limits): the tool frame, every link frame and every collision
    capsule, in the base frame."""
    rows = configurations(robot, qs, field)
    model = robot.model
    data = model.createData()
    bodies = [f for f, frame in enumerate(model.frames) if frame.type == pin.FrameType.BODY]
    objects = robot.geom.geometryObjects
    ch = robot.chain
    out = []
    for q in rows:
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        capsules = []
        for k, obj in enumerate(objects):
            M = data.oMi[obj.parentJoint]  # the universe's is the identity: a base capsule
            capsules.append(CapsulePose(robot.capsule_names[k], robot.capsule_links[k],
                                        M.act(ch.cap_a[k]), M.act(ch.cap_b[k]),
                                        float(ch.cap_radius[k])))
        out.append(Kinematics(
            tool=_pose(data.oMf[robot.tool_frame_id]),
            links=tuple(LinkPose(model.frames[f].name, _pose(data.oMf[f])) for f in bodies),
            capsules=tuple(capsules),
        ))
    return out


# -- clearances with coal -----------------------------------------------------------------------


@dataclass(frozen=True)
class Pair:
    """Two bodies and their clearance (m, negative: penetration)."""

    link: str
    """The arm's capsule (or ``held_fruit``)."""
    body: str
    """The other body: ``scene.spheres[3]``, a surroundings entry, or another capsule."""
    kind: str
    """``scene``, ``environment`` or ``self``."""
    distance: float
    point_on_link: np.ndarray | None
    """(3,) coal's witness point on ``link``, base frame, metres (None where coal gives none:
    degenerate shapes)."""
    point_on_body: np.ndarray | None
    """(3,) ... and on ``body``."""


@dataclass(frozen=True)
class State:
    """One configuration's clearances (m; ``inf``: nothing within ``NEAR_DISTANCE``)."""

    clearance: dict[str, float]
    """Per kind: ``scene``, ``environment``, ``self``."""
    links: dict[str, float]
    """Per capsule name, to anything."""
    closest: Pair | None
    """The closest pair (None: nothing near)."""
    valid: bool
    """Every scene and surroundings pair keeps more than the margin; no two links touch."""
    worst: Pair | None
    """The pair with the least slack (clearance less its margin): what makes it invalid."""

    @property
    def min_clearance(self) -> float:
        return min(self.clearance.values())


def describe(pair: Pair) -> str:
    """``"gripper touches scene.spheres[0] (clearance -3.0 mm)"`` (``is closest to`` when the
    pair is apart)."""
    verb = "touches" if pair.distance <= 0.0 else "is closest to"
    if pair.distance < -1e3:  # coal's -DBL_MAX: a penetration it could not measure
        return f"{pair.link} {verb} {pair.body} (penetration not measurable)"
    mm = round(pair.distance * 1000.0, 1) + 0.0  # + 0.0: no "-0.0 mm" where a contact begins
    return f"{pair.link} {verb} {pair.body} (clearance {mm:.1f} mm)"


def _near(value: float) -> float:
    return value if value <= NEAR_DISTANCE else math.inf


def _box_bounds(boxes: np.ndarray) -> np.ndarray:
    """Box rows as ``swept_filter`` reads obstacles: their world bounding boxes, as the two
    corners of a capsule of radius 0."""
    rot = boxes[:, 3:12].reshape(-1, 3, 3)
    ext = np.einsum("bij,bj->bi", np.abs(rot), boxes[:, 12:15])
    return np.ascontiguousarray(np.hstack([boxes[:, 0:3] - ext, boxes[:, 0:3] + ext,
                                           np.zeros((len(ext), 1))]))


class _Coal:
    """Coal's distance of every checked pair of one request's model, near the configurations.

    ``travel``: keep what the arm can reach moving between consecutive configurations too (a
    path, whose moves coal certifies); otherwise each configuration on its own.
    """

    def __init__(self, robot: RobotModel, model: CollisionModel, qs: np.ndarray, travel: bool):
        w = model.world
        reach = w.reach if travel else np.zeros_like(w.reach)
        arm = (w.placement, w.joint_type, w.axis, w.cap_joint, w.cap_a, w.cap_b)
        keep = np.zeros(len(w.obstacles), dtype=bool)
        if len(w.obstacles):
            swept_filter(arm, w.cap_radius, reach, qs, w.obstacles, NEAR_DISTANCE, keep)
        boxes = np.zeros(len(w.boxes), dtype=bool)
        if len(w.boxes):
            swept_filter(arm, w.cap_radius, reach, qs, _box_bounds(w.boxes), NEAR_DISTANCE, boxes)
        self.checker = CollisionChecker(robot, model, keep, box_mask=boxes)
        pairs = np.array(self.checker.pairs, dtype=np.int64).reshape(-1, 2)
        self.first, self.second = pairs[:, 0], pairs[:, 1]
        self.kinds = self.checker.kinds
        self.own = self.kinds == K.SELF
        self.names = self.checker.names
        self.capsules = list(model.capsule_names)

    def _pair(self, k: int, d: np.ndarray) -> Pair:
        r = self.checker.result(k)
        on_link, on_body = np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2())
        if not (np.isfinite(on_link).all() and np.isfinite(on_body).all()):
            on_link = on_body = None  # coal gives none on degenerate shapes (a box of 1e-300 m)
        return Pair(self.names[self.first[k]], self.names[self.second[k]],
                    K.KIND_NAMES[self.kinds[k]], float(d[k]), on_link, on_body)

    def state(self, q: np.ndarray, margin: float) -> State:
        """Clearances of ``q``; valid with ``margin`` (m) for the scene and the surroundings."""
        # coal answers -DBL_MAX where it cannot measure a penetration (degenerate shapes) and
        # never NaN, but a NaN would make every comparison below false: count it as that too
        d = np.nan_to_num(self.checker.distances(q), nan=-np.finfo(float).max, posinf=math.inf)
        kinds = {name: _near(float(d[self.kinds == i].min(initial=math.inf)))
                 for i, name in enumerate(K.KIND_NAMES)}
        per = np.full(len(self.capsules), math.inf)
        np.minimum.at(per, self.first, d)
        np.minimum.at(per, self.second[self.own], d[self.own])
        slack = d - np.where(self.own, 0.0, margin)
        closest = worst = None
        if len(d):
            k = int(np.argmin(d))
            if d[k] <= NEAR_DISTANCE:
                closest = self._pair(k, d)
            s = int(np.argmin(slack))
            if d[s] <= NEAR_DISTANCE:
                worst = self._pair(s, d)
        return State(kinds, {n: _near(float(v)) for n, v in zip(self.capsules, per)}, closest,
                     bool(np.all(slack > 0.0)), worst)


# -- checking configurations and paths ---------------------------------------------------------


@dataclass(frozen=True)
class Contact:
    """Where a checked path (or configuration) first stops being free."""

    configuration: np.ndarray
    """(nq,) rad: the configuration in contact."""
    pair: Pair | None
    """The pair with the least slack there (for a move refused but found nowhere in contact:
    at its least slack); None when nothing is within ``NEAR_DISTANCE``."""
    configuration_index: int | None = None
    """The given configuration that is in contact, or None (inside a move)."""
    segment: int | None = None
    """Inside the move from configuration ``segment`` to ``segment + 1``, or None."""
    t: float | None = None
    """Where along that move, in [0, 1]."""


@dataclass(frozen=True)
class CheckReport:
    """The verdict on configurations or a path, and each configuration's clearances."""

    valid: bool
    reason: str | None
    """None, ``in_collision``, ``start_state_in_collision`` (a path's first configuration) or
    ``not_certified`` (a move neither found in contact nor certified free)."""
    states: tuple[State, ...]
    contact: Contact | None

    @property
    def clearance(self) -> dict[str, float]:
        """Per kind, the least over the configurations (m; ``inf``: nothing near)."""
        return {k: min(s.clearance[k] for s in self.states) for k in K.KIND_NAMES}

    @property
    def min_clearance(self) -> float:
        return min(self.clearance.values())


def _check_margin(margin: float) -> float:
    margin = float(margin)
    if not (math.isfinite(margin) and 0.0 <= margin <= NEAR_DISTANCE):
        raise SettingsError(f"must be in [0, {NEAR_DISTANCE:g}] m, got {margin!r}",
                            field="safety_margin")
    return margin


def _first_contact(model: CollisionModel, qa: np.ndarray, qb: np.ndarray,
                   margin: float) -> tuple[float, bool]:
    """``(t, found)``: the first ``t`` in [0, 1] where the kernel's slack along ``qa -> qb`` is
    not positive (bisected to 1e-9), or, when no sample is, the ``t`` of the least slack."""
    dq = qb - qa
    travel = float(model.world.reach @ np.abs(dq))
    n = int(min(_MAX_SAMPLES, max(1, math.ceil(travel / CONTACT_STEP_M))))
    least, t_least, prev = math.inf, 0.0, 0.0
    for t in np.linspace(0.0, 1.0, n + 1):
        s = model.slack(qa + t * dq, margin)
        if s <= 0.0:
            lo, hi = prev, float(t)
            while hi - lo > 1e-9:
                mid = 0.5 * (lo + hi)
                if model.slack(qa + mid * dq, margin) <= 0.0:
                    hi = mid
                else:
                    lo = mid
            return hi, True
        if s < least:
            least, t_least = s, float(t)
        prev = float(t)
    return t_least, False


def check(robot: RobotModel, scene: Scene, environment: Environment | None, qs, *,
          path: bool = False, margin: float = 0.0, held_radius: float | None = None,
          field: str = "configurations", clamp_tol: float = 0.0) -> CheckReport:
    """Check configurations ``qs`` (rad; one, or a list) in ``scene`` and the surroundings
    (``environment``, default the robot's), ``margin`` (m) kept from the scene and the
    surroundings, a fruit of ``held_radius`` (m) in the gripper if given.

    With ``path``, ``qs`` is a path (at least 2 configurations) and each straight joint move
    between consecutive configurations is certified too; ``contact`` is the first place along
    it, in order, that is not free. Raises ``ShapeError``/``NonFiniteError``/
    ``JointLimitError`` naming ``field[i][j]``, ``SettingsError`` for a bad margin.
    """
    rows = configurations(robot, qs, field, clamp_tol=clamp_tol)
    if path and len(rows) < 2:
        raise ShapeError("a path needs at least 2 configurations", field=field)
    margin = _check_margin(margin)
    if held_radius is not None and not (math.isfinite(held_radius) and held_radius > 0.0):
        raise InvalidGeometryError(f"must be a finite radius > 0 m, got {held_radius!r}",
                                   field="held_fruit_radius")
    model = collision_model(robot, scene, environment, influence=math.inf,
                            held_radius=held_radius, self_margin=0.0)
    coal = _Coal(robot, model, rows, travel=path)
    states = tuple(coal.state(q, margin) for q in rows)
    contact, reason = None, None
    for i, st in enumerate(states):
        if not st.valid:
            contact = Contact(rows[i].copy(), st.worst, configuration_index=i)
            reason = "start_state_in_collision" if path and i == 0 else "in_collision"
            break
        if not path or i + 1 == len(rows):
            continue
        qa, qb = rows[i], rows[i + 1]
        if (model.certify(qa, qb, margin) is not None
                and coal.checker.certify(qa, qb, margin, self_margin=0.0) is not None):
            continue
        t, found = _first_contact(model, qa, qb, margin)
        if found and t >= 1.0 and not states[i + 1].valid:
            contact = Contact(rows[i + 1].copy(), states[i + 1].worst, configuration_index=i + 1)
        else:
            q = qa + t * (qb - qa)
            contact = Contact(q, coal.state(q, margin).worst, segment=i, t=t)
        reason = "in_collision" if found else "not_certified"
        break
    return CheckReport(contact is None, reason, states, contact)


# -- every IK branch ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Branch:
    """One IK solution: its configuration (rad), whether the joint limits hold it, its state."""

    configuration: np.ndarray
    within_limits: bool
    state: State

    @property
    def collision_free(self) -> bool:
        return self.state.valid


@dataclass(frozen=True)
class IKReport:
    """Every branch of a target, those within the limits first (nearest ``start`` first)."""

    target: Pose
    branches: tuple[Branch, ...]
    reason: str | None
    """None (a branch within the limits is free), ``no_ik_solution`` (none within the limits)
    or ``goal_in_collision`` (every one within the limits touches something)."""
    message: str | None

    @property
    def reachable(self) -> bool:
        """Some branch lies within the joint limits."""
        return any(b.within_limits for b in self.branches)


def tool_target(position, quaternion, field: str = "tool_pose") -> pin.SE3:
    """A tool pose from ``position`` (m) and a unit quaternion ``[x, y, z, w]`` (normalised
    within ``QUATERNION_TOLERANCE``, else refused), errors naming ``field.position`` etc."""
    p = vector3(position, f"{field}.position")
    if np.abs(p).max() > MAX_COORDINATE:
        raise InvalidGeometryError(f"a coordinate exceeds {MAX_COORDINATE} m (units are metres)",
                                   field=f"{field}.position")
    return pin.SE3(box_rotation(quaternion, f"{field}.quaternion"), p)


def ik_branches(robot: RobotModel, scene: Scene, environment: Environment | None = None, *,
                fruit: Fruit | dict | None = None, tool_pose: pin.SE3 | None = None,
                start=None, clamp_tol: float = 0.0) -> IKReport:
    """Every IK branch for ``fruit`` (anything ``as_fruit`` takes: the tool at its centre, z
    along its approach, ``ik.fruit_target``) or for ``tool_pose`` (``tool_target``), each
    with its collision state (margin 0).

    Within the limits: ``ik.solve_pose``'s solutions (sorted by joint distance to ``start``,
    default all zeros); then the closed form's branches outside them
    (``ik.branches_outside_limits``). For a fruit, primitives inside its sphere are ignored
    and its stem (a scene segment) may touch the gripper, as at the grasp of ``/plan``. An
    unreachable target is a report with no branch (or none within the limits), not an error.
    """
    if (fruit is None) == (tool_pose is None):
        raise ValueError("give exactly one of fruit and tool_pose")
    allowed: tuple[int, ...] = ()
    ignored: list[int] = []
    if fruit is not None:
        f = as_fruit(fruit)
        target = fruit_target(f.position, f.approach)
        if f.stem is not None:
            scene = scene.with_segment(f.stem)
            allowed = (len(scene) - 1,)  # segments come after the spheres: the stem is last
        # primitives inside its sphere (its calyx) are no obstacles, as on the approach line
        inside = np.flatnonzero(scene.inside_sphere(f.position, f.radius)).tolist()
        ignored = [i for i in inside if i not in allowed]
    else:
        target = tool_pose
    start = (np.zeros(robot.nq) if start is None
             else robot.check_configuration(start, "start", clamp_tol=clamp_tol))
    message = None
    try:
        inside = solve_pose(robot, target, start=start)
    except FruitUnreachableError as exc:
        inside, message = np.zeros((0, robot.nq)), exc.message
    outside = branches_outside_limits(robot, target, start=start)
    rows = np.vstack([inside, outside])
    within = [True] * len(inside) + [False] * len(outside)
    states: list[State] = []
    if len(rows):
        model = collision_model(robot, scene, environment, influence=math.inf, allowed=allowed,
                                ignored=ignored, self_margin=0.0)
        coal = _Coal(robot, model, rows, travel=False)
        states = [coal.state(q, 0.0) for q in rows]
    branches = tuple(Branch(q.copy(), w, s) for q, w, s in zip(rows, within, states))
    reason = None
    if not len(inside):
        reason = "no_ik_solution"
    elif not any(b.collision_free for b in branches[: len(inside)]):
        reason = "goal_in_collision"
        worst = branches[0].state.worst
        what = "" if worst is None else f"; at the one nearest start, {describe(worst)}"
        message = f"all {len(inside)} configurations within the joint limits touch something{what}"
    return IKReport(_pose(target), branches, reason, message)


__all__ = [
    "CONTACT_STEP_M", "Branch", "CapsulePose", "CheckReport", "Contact", "IKReport",
    "Kinematics", "LinkPose", "Pair", "Pose", "State", "check", "configurations", "describe",
    "forward", "ik_branches", "tool_target",
]
