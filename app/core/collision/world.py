"""One request's collision model: the arm, its surroundings and the scene, compiled once.

``collision_model`` builds the ``certify.World`` the kernels read and keeps the names a
message needs ("gripper touches vehicle_deck"). Everything that judges a configuration or a
motion for one request uses the same model, so the loop, the fallback, the smoothing, the
approach and the timing all check the same pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from app.core.arrays import kernel_array
from app.core.collision import certify as K
from app.core.collision.environment import Environment
from app.core.collision.geometry import relevant_obstacles
from app.core.collision.scene import Scene
from app.core.errors import GoalInCollisionError, InvalidGeometryError, StartInCollisionError
from app.core.model.acm import HELD_FRUIT
from app.core.model.robot import RobotModel, joint_reach, capsule_reach

DEFAULT_MAX_DEPTH = 24
"""Most halvings when certifying one straight move (a move needing more is refused)."""

SELF_MARGIN = 0.002
"""Metres the arm's own capsules keep from each other. They already cover the housings with
about 5 mm to spare, and the EC63's wrist holds the elbow offset and wrist 2 at 8 mm by
construction, so the foliage margins (5-10 mm) cannot apply to self pairs."""


@dataclass
class CollisionModel:
    """A compiled ``World`` with its names and one workspace (one per request and thread).

    ``capsule_names`` name the arm's capsules (``held_fruit`` last when a fruit is held);
    ``obstacle_names`` the capsule obstacles (``scene.spheres[3]``, ``scene.segments[0]``, or an
    environment entry's name), ``box_names`` the boxes.
    """

    world: K.World
    ws: K.Workspace
    capsule_names: list[str]
    obstacle_names: list[str]
    box_names: list[str]
    plane_name: str | None
    covered: tuple = ()
    """``(name, box row, exempt bit mask)`` of the surroundings' boxes the kernel leaves to the
    mounting plane (wholly below it); coal checks them still."""

    # -- queries (Python convenience over the compiled kernel) ------------------------------

    def clearance(self, q) -> float:
        """Least clearance (m) at ``q`` over every checked pair (inf: nothing checked)."""
        return float(K.clearance(self.world, self.ws, kernel_array(q)))

    def clearance_by_kind(self, q) -> dict[str, float]:
        """Least clearance (m) per kind (``scene``, ``environment``, ``self``) at ``q``."""
        K.evaluate(self.world, self.ws, kernel_array(q), K.ALL, -1.0, -1.0, -1.0)
        return {name: float(self.ws.kind_min[i]) for i, name in enumerate(K.KIND_NAMES)}

    @property
    def n_slots(self) -> int:
        return K.n_slots(self.world)

    def slacks(self, q, margin: float = 0.0) -> np.ndarray:
        """Each slot's slack (m) at ``q``: clearance less margin (``certify``'s module
        docstring); all positive when free."""
        out = np.empty(self.n_slots)
        K.slacks(self.world, self.ws, kernel_array(q), margin, out)
        return out

    def slack(self, q, margin: float = 0.0) -> float:
        """The least slack (m) at ``q``; positive when every pair keeps its margin."""
        return float(self.slacks(q, margin).min(initial=np.inf))

    def certify(self, qa, qb, margin: float = 0.0, *, sa: np.ndarray | None = None,
                sb: np.ndarray | None = None,
                max_depth: int = DEFAULT_MAX_DEPTH) -> float | None:
        """Certified lower bound (> 0, m) on every pair's slack along the straight move
        ``qa -> qb`` with ``margin``, or None when the move is not free with it. ``sa``/``sb``:
        the end slack vectors (``slacks``) with the same margin, when known."""
        qa = kernel_array(qa)
        qb = kernel_array(qb)
        if sa is None and sb is None:
            sa, sb = np.empty(self.n_slots), np.empty(self.n_slots)
            lb = K.certify_ends(self.world, self.ws, qa, qb, margin, max_depth, sa, sb)
            return None if lb == -np.inf else float(lb)
        sa = self.slacks(qa, margin) if sa is None else kernel_array(sa)
        sb = self.slacks(qb, margin) if sb is None else kernel_array(sb)
        lb = K.certify(self.world, self.ws, qa, sa, qb, sb, margin, max_depth)
        return None if lb == -np.inf else float(lb)

    def leave_self_margin(self, ends=(), *, own: float | None = None) -> None:
        """Lower the self margin (``world.self_margin``, in place) to half the least self
        clearance of the configurations ``ends`` (or ``own``, m, when the caller knows it) when
        that is under twice the margin, so that a motion can leave them: a start clear of
        itself but within ``SELF_MARGIN`` (m) of it would otherwise be refused by every
        certification from it. Never raised."""
        if own is None:
            own = min(self.clearance_by_kind(q)["self"] for q in ends)
        if own < 2.0 * self.world.self_margin[0]:
            self.world.self_margin[0] = max(0.5 * own, 0.0)

    def closest(self, q) -> tuple[float, str, str, str]:
        """``(clearance, body, other, kind)`` of the closest pair at ``q`` (names)."""
        d = float(K.evaluate(self.world, self.ws, kernel_array(q), K.ALL, -1.0, -1.0, -1.0))
        kind, k, other, what = (int(v) for v in self.ws.closest)
        if not np.isfinite(d):
            return d, "", "", ""
        name = {K.OBSTACLE: lambda: self.obstacle_names[other], K.BOX: lambda: self.box_names[other],
                K.PLANE: lambda: self.plane_name or "plane",
                K.LINK: lambda: self.capsule_names[other]}[what]()
        return d, self.capsule_names[k], name, K.KIND_NAMES[kind]

    def refuse_if_touching(self, q, error: type, field: str, what: str) -> None:
        """Raise ``error`` (a ``PlannerInputError`` class) for ``field`` when ``q`` is not clear
        of everything, naming both bodies: "the start configuration is in collision: gripper
        touches vehicle_deck (clearance -3.0 mm)"."""
        if not self.clearance(q) > 0.0:
            raise error(f"{what} is in collision: {self.describe_contact(q)}", field=field)

    def check_ends(self, q_start, q_goal) -> None:
        """Refuse a start or goal in collision (``StartInCollisionError``,
        ``GoalInCollisionError``), naming both bodies."""
        self.refuse_if_touching(q_start, StartInCollisionError, "start", "the start configuration")
        self.refuse_if_touching(q_goal, GoalInCollisionError, "goal", "the goal configuration")

    def describe_contact(self, q) -> str:
        """``"gripper touches vehicle_deck (clearance -3.0 mm)"`` for the closest pair at ``q``."""
        d, body, other, _kind = self.closest(q)
        verb = "touches" if d <= 0.0 else "is closest to"
        return f"{body} {verb} {other} (clearance {d * 1000:.1f} mm)"


def _below(box: np.ndarray, height: float) -> bool:
    """Whether the box row lies wholly below z = ``height`` (its highest corner)."""
    rot = box[3:12].reshape(3, 3)
    return float(box[2] + np.abs(rot[2]) @ box[12:15]) <= height


def _bits(indices) -> int:
    out = 0
    for k in indices:
        out |= 1 << int(k)
    return out


def _indices(scene: Scene, values, name: str) -> set[int]:
    out = set()
    for i in values:
        try:
            out.add(range(len(scene))[int(i)])
        except (IndexError, TypeError, ValueError):
            raise InvalidGeometryError(
                f"{i!r} is not the index of a scene primitive (0..{len(scene) - 1})", field=name,
            ) from None
    return out


_ARMS: dict = {}


def _arm(robot: RobotModel, held_radius: float | None, self_collision: bool) -> tuple:
    """The robot's side of a world, computed once per robot, held fruit and self flag (they
    do not depend on the request): capsules, motion bounds, self pairs, slot weights."""
    key = (id(robot), held_radius, self_collision)
    cached = _ARMS.get(key)
    if cached is not None and cached[0] is robot:
        return cached[1]
    ch = robot.chain
    cap_joint, cap_a, cap_b, cap_r, reach = ch.cap_joint, ch.cap_a, ch.cap_b, ch.cap_radius, ch.reach
    if held_radius is not None:
        tool = robot.model.frames[robot.tool_frame_id]
        p = np.array(tool.placement.translation)
        cap_joint = np.append(cap_joint, tool.parentJoint - 1).astype(np.int64)
        cap_a = np.vstack([cap_a, p])
        cap_b = np.vstack([cap_b, p])
        cap_r = np.append(cap_r, held_radius)
        reach = joint_reach(dict(placement=ch.placement, joint_type=ch.joint_type,
                                   cap_joint=cap_joint, cap_a=cap_a, cap_b=cap_b,
                                   cap_radius=cap_r, point_joint=ch.point_joint,
                                   point_local=ch.point_local))
    pairs = (robot.self_pairs(held_radius is not None) if self_collision
             else np.zeros((0, 2), dtype=np.int64))
    own = capsule_reach(ch.placement, ch.joint_type, cap_joint, cap_a, cap_b, cap_r)
    relative = np.zeros((len(pairs), len(ch.joint_type)))
    for p, (a, b) in enumerate(pairs):
        if cap_joint[a] > cap_joint[b]:
            a, b = b, a
        # link b relative to link a: only the joints between them move it
        relative[p, int(cap_joint[a]) + 1:int(cap_joint[b]) + 1] = \
            own[b, int(cap_joint[a]) + 1:int(cap_joint[b]) + 1]
    arrays = tuple(np.ascontiguousarray(a) for a in (
        np.asarray(cap_joint, dtype=np.int64), np.asarray(cap_a, dtype=float).reshape(-1, 3),
        np.asarray(cap_b, dtype=float).reshape(-1, 3), np.asarray(cap_r, dtype=float),
        np.asarray(reach, dtype=float), np.asarray(pairs, dtype=np.int64).reshape(-1, 2),
        np.vstack([own, relative]).astype(float)))
    if len(_ARMS) > 64:
        _ARMS.clear()
    _ARMS[key] = (robot, arrays)
    return arrays


class _Surroundings(NamedTuple):
    """The surroundings' side of a world, for one arm's capsule names and exemptions."""

    capsules: np.ndarray
    """(E, 7) capsule rows."""
    capsule_names: list[str]
    boxes: np.ndarray
    """(B, 15) rows of the boxes the kernel checks."""
    box_names: list[str]
    box_skip: list[int]
    height: float
    """The mounting plane (-inf: none)."""
    plane_skip: int
    plane_name: str | None
    covered: tuple
    """``CollisionModel.covered``."""


_SURROUNDINGS: dict = {}


def _surroundings(env: Environment, names: tuple[str, ...], exempt_arm: int) -> _Surroundings:
    """What ``env`` adds to a world whose capsules are ``names`` (``exempt_arm``: capsule bits
    exempt from everything), computed once per environment and arm (~90 us a model: the
    robot's own surroundings serve every request, a request's merged ones its few models)."""
    key = (id(env), names, exempt_arm)
    cached = _SURROUNDINGS.get(key)
    if cached is not None and cached[0] is env:
        return cached[1]

    def bits(entry) -> int:
        return _bits(names.index(n) for n in entry.exempt if n in names) | exempt_arm

    caps = env.capsules
    plane = env.plane
    plane_exempt = set(plane.exempt) if plane is not None else set()
    # A box wholly below the mounting plane (the vehicle's body) can never be nearer a
    # capsule than the plane is: the kernel leaves it to the plane, for every capsule the
    # plane checks. Coal's independent check still has it.
    covered = [e for e in env.boxes
               if plane is not None and _below(e.box, plane.height) and plane_exempt <= set(e.exempt)]
    boxes = [e for e in env.boxes if e not in covered]
    out = _Surroundings(
        capsules=np.array([e.capsule for e in caps], dtype=float).reshape(-1, 7),
        capsule_names=[e.name for e in caps],
        boxes=np.array([e.box for e in boxes], dtype=float).reshape(-1, 15),
        box_names=[e.name for e in boxes], box_skip=[bits(e) for e in boxes],
        height=-np.inf if plane is None else float(plane.height),
        plane_skip=(bits(plane) if plane is not None else 0) | exempt_arm,
        plane_name=plane.name if plane is not None else None,
        covered=tuple((e.name, e.box, bits(e)) for e in covered),
    )
    if len(_SURROUNDINGS) > 64:
        _SURROUNDINGS.clear()
    _SURROUNDINGS[key] = (env, out)
    return out


def collision_model(
    robot: RobotModel,
    scene: Scene,
    environment: Environment | None = None,
    *,
    influence: float = 0.05,
    allowed=(),
    ignored=(),
    held_radius: float | None = None,
    held_only: bool = False,
    self_collision: bool = True,
    self_margin: float = SELF_MARGIN,
) -> CollisionModel:
    """The collision model of ``robot`` in ``scene`` and its surroundings.

    ``environment``: the robot's fixed surroundings (default ``robot.environment``; pass
    ``Environment()`` for none). Scene capsules that no configuration brings within
    ``influence`` metres are dropped (``relevant_obstacles``). ``allowed``: scene indices (the
    fruit being picked, its stem) that may touch the gripper and nothing else; ``ignored``:
    scene indices left out. ``held_radius`` (m): a fruit of that radius is held at the tool
    point, checked against everything but the gripper. ``held_only``: only the held fruit's
    pairs are checked (every other capsule exempt from every obstacle, only its self pairs),
    for a motion whose other pairs were certified without the fruit: a retreat that retraces
    its approach. ``self_collision``: check the arm's link pairs that the SRDF leaves enabled
    (off only for a body with one link, or research).
    """
    env = robot.environment if environment is None else environment
    ch = robot.chain
    allowed_set = _indices(scene, allowed, "allowed_contacts")
    ignored_set = _indices(scene, ignored, "ignored")
    held = held_radius is not None
    arm = _arm(robot, None if held_radius is None else float(held_radius), bool(self_collision))
    cap_joint, cap_a, cap_b, cap_r, reach, pairs, weight = arm
    names = list(robot.capsule_names) + ([HELD_FRUIT] if held else [])
    gripper = _bits(robot.tool_capsules) | (_bits([len(names) - 1]) if held else 0)
    # the arm's own capsules exempt from every obstacle, box and the plane: ``held_only``
    exempt_arm = 0
    if held_only:
        if not held:
            raise ValueError("held_only needs a held_radius")
        exempt_arm = _bits(range(len(names) - 1))
        fruit_pairs = (pairs == len(names) - 1).any(axis=1)
        pairs = np.ascontiguousarray(pairs[fruit_pairs])
        weight = np.ascontiguousarray(np.vstack([weight[:len(names)],
                                                 weight[len(names):][fruit_pairs]]))

    keep = relevant_obstacles(robot, scene, influence) if len(scene) else np.zeros(0, bool)
    if ignored_set:
        keep[list(ignored_set)] = False
    rows = np.flatnonzero(keep)
    env_side = _surroundings(env, tuple(names), exempt_arm)
    n_env = len(env_side.capsule_names)
    obstacles = np.vstack([scene.capsules[rows].reshape(-1, 7), env_side.capsules])
    kinds = np.array([K.SCENE] * len(rows) + [K.ENVIRONMENT] * n_env, dtype=np.int64)
    rows_list = rows.tolist()  # Python ints once (a numpy scalar per row cost ~1 us)
    skip = np.array([(gripper if i in allowed_set else 0) | exempt_arm for i in rows_list]
                    + [exempt_arm] * n_env, dtype=np.int64)
    scene_names = scene.names
    obstacle_names = [scene_names[i] for i in rows_list] + env_side.capsule_names

    n_boxes = len(scene.boxes)
    boxes = np.vstack([scene.boxes.reshape(-1, 15), env_side.boxes])
    box_kinds = np.array([K.SCENE] * n_boxes + [K.ENVIRONMENT] * len(env_side.box_names),
                         dtype=np.int64)
    box_names = [f"scene.boxes[{i}]" for i in range(n_boxes)] + env_side.box_names
    box_skip = np.array([exempt_arm] * n_boxes + env_side.box_skip, dtype=np.int64)

    world = K.World(
        placement=ch.placement, joint_type=ch.joint_type, axis=ch.axis,
        cap_joint=np.ascontiguousarray(cap_joint, dtype=np.int64),
        cap_a=np.ascontiguousarray(cap_a, dtype=float).reshape(-1, 3),
        cap_b=np.ascontiguousarray(cap_b, dtype=float).reshape(-1, 3),
        cap_radius=np.ascontiguousarray(cap_r, dtype=float),
        reach=np.ascontiguousarray(reach, dtype=float),
        obstacles=np.ascontiguousarray(obstacles, dtype=float).reshape(-1, 7),
        obstacle_kind=kinds, obstacle_skip=skip,
        boxes=np.ascontiguousarray(boxes, dtype=float).reshape(-1, 15),
        box_kind=box_kinds, box_skip=box_skip,
        plane=np.array([env_side.height], dtype=float),
        plane_skip=np.array([env_side.plane_skip], dtype=np.int64),
        self_pairs=np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2),
        self_margin=np.array([self_margin], dtype=float),
        slot_weight=weight,
    )
    return CollisionModel(world, K.workspace(world), names, obstacle_names, box_names,
                          env_side.plane_name, env_side.covered)
