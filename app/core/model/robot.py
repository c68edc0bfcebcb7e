"""The robot: a Pinocchio model loaded once from its URDF, and the arrays the kernels read.

``RobotModel`` owns the Pinocchio ``Model`` and collision ``GeometryModel`` (never mutated
after loading) and a ``Chain``: the same serial kinematics flattened into numpy arrays for the
compiled planning loop. Nothing here hard-codes a link length: every number comes from the
URDF (or, for the 2-D point robot of the paper's plane experiments, from ``point_robot_2d``).
"""

from __future__ import annotations

from dataclasses import dataclass
import tomllib
from functools import lru_cache
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from numba import njit

from app.core.arrays import kernel_array
from app.core.collision.environment import Environment
from app.core.defaults import ROBOTS_DIR  # requests choose among the robots there by name
from app.core.errors import JointLimitError, NonFiniteError, ShapeError
from app.core.model.acm import HELD_FRUIT, read_srdf

REVOLUTE, PRISMATIC = 0, 1


@dataclass(frozen=True)
class Chain:
    """A serial chain as flat arrays (joint ``j`` is the child of joint ``j - 1``).

    ``placement[j]`` (4x4) is joint j's fixed frame in its parent's frame (joint 0's in the
    base); the joint then turns (or slides) by ``q[j]`` about (along) ``axis[j]`` in its own
    frame. Capsules ``k`` are segments ``cap_a[k]``-``cap_b[k]`` (metres, in the frame of
    joint ``cap_joint[k]``, -1 for the base) swept by a sphere of radius ``cap_radius[k]``.
    ``point_joint``/``point_local`` are the points pulled by classic APF's attraction: every
    joint frame origin and the tool point.
    """

    placement: np.ndarray  # (n, 4, 4)
    joint_type: np.ndarray  # (n,) int64: REVOLUTE or PRISMATIC
    axis: np.ndarray  # (n, 3) unit vectors
    cap_joint: np.ndarray  # (k,) int64
    cap_a: np.ndarray  # (k, 3)
    cap_b: np.ndarray  # (k, 3)
    cap_radius: np.ndarray  # (k,)
    point_joint: np.ndarray  # (p,) int64
    point_local: np.ndarray  # (p, 3)
    reach: np.ndarray  # (n,) bound on |velocity| of any robot point per unit joint speed

    @property
    def nq(self) -> int:
        return len(self.joint_type)


def joint_reach(chain_without_reach: dict) -> np.ndarray:
    """For each joint, a bound on how fast any point of the bodies it moves can move.

    For a revolute joint the speed of a point is its distance to the axis times the joint
    speed; that distance is at most the path length along the chain from the joint's origin to
    the point (each hop is a fixed length inside one rigid body) plus the capsule's radius. A
    prismatic joint moves every point at the joint speed. Summing ``reach[j] * |dq_j|`` bounds
    the displacement of every robot point along a straight joint-space segment.
    """
    placement = chain_without_reach["placement"]
    joint_type = chain_without_reach["joint_type"]
    n = len(joint_type)
    hop = np.array([np.linalg.norm(placement[j][:3, 3]) for j in range(1, n)] + [0.0])
    reach = np.zeros(n)
    for j in range(n):
        if joint_type[j] == PRISMATIC:
            reach[j] = 1.0
            continue
        best = 0.0
        for c, a, b, r in zip(
            chain_without_reach["cap_joint"], chain_without_reach["cap_a"],
            chain_without_reach["cap_b"], chain_without_reach["cap_radius"],
        ):
            if c < j:
                continue
            along = hop[j:c].sum()
            best = max(best, along + max(np.linalg.norm(a), np.linalg.norm(b)) + r)
        for c, p in zip(chain_without_reach["point_joint"], chain_without_reach["point_local"]):
            if c >= j:
                best = max(best, hop[j:c].sum() + np.linalg.norm(p))
        reach[j] = best
    return reach


def capsule_reach(placement: np.ndarray, joint_type: np.ndarray, cap_joint: np.ndarray,
                  cap_a: np.ndarray, cap_b: np.ndarray, cap_radius: np.ndarray) -> np.ndarray:
    """(k, n): a bound on how fast capsule k's points move per unit speed of joint j.

    The same argument as ``joint_reach``, per capsule: zero for the joints after the one
    carrying the capsule (they do not move it), the hop length along the chain plus the
    capsule's extent for a revolute joint before it, 1 for a prismatic one. Summing
    ``R[k, j] |dq_j|`` bounds how far capsule k moves along a straight joint move; summed over
    only the joints between two links, it bounds how far one moves relative to the other.
    """
    n = len(joint_type)
    hop = np.array([np.linalg.norm(placement[j][:3, 3]) for j in range(1, n)] + [0.0])
    out = np.zeros((len(cap_joint), n))
    for k, (c, a, b, r) in enumerate(zip(cap_joint, cap_a, cap_b, cap_radius)):
        for j in range(int(c) + 1):
            if joint_type[j] == PRISMATIC:
                out[k, j] = 1.0
            else:
                out[k, j] = hop[j:c].sum() + max(np.linalg.norm(a), np.linalg.norm(b)) + r
    return out


def _axis_of(joint: pin.JointModel) -> tuple[int, np.ndarray]:
    short = joint.shortname()
    table = {
        "JointModelRX": (REVOLUTE, (1, 0, 0)), "JointModelRY": (REVOLUTE, (0, 1, 0)),
        "JointModelRZ": (REVOLUTE, (0, 0, 1)), "JointModelPX": (PRISMATIC, (1, 0, 0)),
        "JointModelPY": (PRISMATIC, (0, 1, 0)), "JointModelPZ": (PRISMATIC, (0, 0, 1)),
    }
    if short in table:
        kind, ax = table[short]
        return kind, np.array(ax, dtype=float)
    if short == "JointModelRevoluteUnaligned":
        return REVOLUTE, np.array(joint.axis, dtype=float)
    if short == "JointModelPrismaticUnaligned":
        return PRISMATIC, np.array(joint.axis, dtype=float)
    raise ValueError(f"unsupported joint type {short}: only 1-dof revolute/prismatic chains")


_OK, _NON_FINITE = -1, -2


@njit(cache=True)
def _check_limits(arr, lower, upper, clamp_tol, out):
    """``check_configuration``'s tests in one compiled pass (a dozen numpy calls cost ~13 us
    a configuration): ``_NON_FINITE`` when a value is not finite, else the first joint
    outside ``[lower - clamp_tol, upper + clamp_tol]``, else ``_OK`` with ``arr`` clipped onto
    the limits in ``out`` (as ``np.clip``)."""
    for j in range(arr.shape[0]):
        if not np.isfinite(arr[j]):
            return _NON_FINITE
    for j in range(arr.shape[0]):
        if arr[j] < lower[j] - clamp_tol or arr[j] > upper[j] + clamp_tol:
            return j
    for j in range(arr.shape[0]):
        out[j] = min(max(arr[j], lower[j]), upper[j])
    return _OK


class RobotModel:
    """A serial robot loaded from a URDF: Pinocchio model, collision geometry, kernel arrays.

    Load it once per process (``load_robot`` caches); algorithms take it read-only and keep
    their own workspaces (``pin.Data``), so it is safe to share.
    """

    def __init__(
        self,
        model: pin.Model,
        geom: pin.GeometryModel,
        tool_frame: str,
        name: str,
        *,
        apf_points: str = "frames",
    ):
        """``apf_points``: where classic APF pulls: ``"frames"`` (every joint origin and the
        tool, the paper's ETS frame origins) or ``"tool"`` (the tool point only: a point robot)."""
        if apf_points not in ("frames", "tool"):
            raise ValueError("apf_points must be 'frames' or 'tool'")
        self.apf_points = apf_points
        if model.nq != model.nv or model.njoints - 1 != model.nq:
            raise ValueError("only chains of 1-dof joints are supported")
        for j in range(2, model.njoints):
            if model.parents[j] != j - 1:
                raise ValueError("only serial chains are supported")
        if not model.existFrame(tool_frame):
            raise ValueError(f"no frame {tool_frame!r} in the model")
        self.name = name
        self.model = model
        self.geom = geom
        self.tool_frame_id = model.getFrameId(tool_frame)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self.acceleration_limit: np.ndarray | None = None
        """Joint acceleration limits (rad/s^2) from ``robots/<name>.toml``, if it gives them."""
        self.presets: dict[str, np.ndarray] = {}
        """Named configurations (rad), e.g. the cycle's ``initial`` and ``release``."""
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]
        self.controller_joint_names = list(self.joint_names)
        """The names the robot's controller knows its joints by, in ``joint_names``' order
        (``[controller] joint_names`` of ``robots/<name>.toml``; default the URDF's)."""
        self.chain = self._build_chain()
        self.max_reach = self._max_reach()
        self.capsule_links = [model.frames[o.parentFrame].name if o.parentFrame < model.nframes
                              else model.names[o.parentJoint] for o in geom.geometryObjects]
        """The link carrying each collision capsule (chain order)."""
        self.capsule_names = [o.name for o in geom.geometryObjects]
        """Each capsule's name: the URDF's ``<collision name>`` where it gives one."""
        self.disabled_pairs: dict[frozenset, str] = {}
        """Link pairs never checked against each other (``robots/<name>.srdf``), with the
        reason; every other pair of links is checked for self-collision."""
        self.environment = Environment()
        """The robot's fixed surroundings (``[[environment]]`` of ``robots/<name>.toml``)."""
        tool_joint = model.frames[self.tool_frame_id].parentJoint
        self.tool_capsules = [k for k, o in enumerate(geom.geometryObjects)
                              if o.parentJoint == tool_joint]
        """Capsules of the body that carries the tool frame (the gripper)."""

    @property
    def nq(self) -> int:
        """Number of joints."""
        return self.model.nq

    def set_motion_settings(self, table: dict, source: str = "motion settings") -> None:
        """Acceleration limits and presets from a parsed ``robots/<name>.toml`` table.

        Presets are checked against the joint limits here, once, so a bad file fails at load.
        """
        acc = table.get("limits", {}).get("acceleration")
        if acc is not None:
            acc = np.asarray(acc, dtype=float)
            if acc.shape != (self.nq,) or not np.all(np.isfinite(acc)) or np.any(acc <= 0):
                raise ValueError(f"{source}: limits.acceleration must be {self.nq} positive numbers")
            self.acceleration_limit = acc
        for name, q in table.get("presets", {}).items():
            self.presets[name] = self.check_configuration(q, f"{source}: presets.{name}")
        names = table.get("controller", {}).get("joint_names")
        if names is not None:
            if (not isinstance(names, list) or len(names) != self.nq
                    or not all(isinstance(n, str) and n for n in names)
                    or len(set(names)) != self.nq):
                raise ValueError(f"{source}: controller.joint_names must be {self.nq} distinct"
                                 " non-empty names, one per URDF joint in order")
            self.controller_joint_names = list(names)
        if "environment" in table:
            self.environment = Environment.parse(table["environment"], f"{source}: environment")
            for entry in self.environment.entries:
                for name in entry.exempt:
                    if name not in self.capsule_names:
                        raise ValueError(f"{source}: {entry.name} exempts {name!r}, which is no"
                                         f" capsule of {self.name} ({self.capsule_names})")

    def self_pairs(self, held: bool = False) -> np.ndarray:
        """(p, 2) capsule index pairs checked for self-collision: every pair of capsules on
        different links whose link pair the SRDF does not disable. With ``held``, the held
        fruit is capsule ``len(capsule_names)`` (pseudo-link ``held_fruit``)."""
        links = list(self.capsule_links) + ([HELD_FRUIT] if held else [])
        out = []
        for a in range(len(links)):
            for b in range(a + 1, len(links)):
                if links[a] != links[b] and frozenset((links[a], links[b])) not in self.disabled_pairs:
                    out.append((a, b))
        return np.array(out, dtype=np.int64).reshape(-1, 2)

    def _max_reach(self) -> float:
        """Bound (m) on the distance of any robot point from joint 1's origin, any q."""
        ch = self.chain
        if (ch.joint_type != REVOLUTE).any():
            return float("inf")
        origin = ch.placement[0][:3, 3]
        hop = np.array([np.linalg.norm(ch.placement[j][:3, 3]) for j in range(1, ch.nq)] + [0.0])
        best = 0.0
        for c, a, b, r in zip(ch.cap_joint, ch.cap_a, ch.cap_b, ch.cap_radius):
            if c < 0:
                far = max(np.linalg.norm(a - origin), np.linalg.norm(b - origin))
            else:
                far = hop[:c].sum() + max(np.linalg.norm(a), np.linalg.norm(b))
            best = max(best, far + r)
        return float(best)

    def _build_chain(self) -> Chain:
        m = self.model
        n = m.nq
        placement = np.stack([m.jointPlacements[j].homogeneous for j in range(1, n + 1)])
        kinds, axes = zip(*(_axis_of(m.joints[j]) for j in range(1, n + 1)))
        cap_joint, cap_a, cap_b, cap_r = [], [], [], []
        for obj in self.geom.geometryObjects:
            g = obj.geometry
            M = obj.placement.homogeneous
            if isinstance(g, coal.Capsule):
                h, r = g.halfLength, g.radius
            elif isinstance(g, coal.Sphere):
                h, r = 0.0, g.radius
            else:
                raise ValueError(
                    f"collision shape of {obj.name} is {type(g).__name__}: the planner models"
                    " the arm with capsules (declare them under <collision_checking>)"
                )
            cap_joint.append(obj.parentJoint - 1)
            cap_a.append(M[:3, :3] @ [0.0, 0.0, -h] + M[:3, 3])
            cap_b.append(M[:3, :3] @ [0.0, 0.0, h] + M[:3, 3])
            cap_r.append(r)
        point_joint = list(range(n)) if self.apf_points == "frames" else []
        point_local = [np.zeros(3)] * len(point_joint)
        tool = m.frames[self.tool_frame_id]
        point_joint.append(tool.parentJoint - 1)
        point_local.append(np.array(tool.placement.translation))
        arrays = dict(
            placement=np.ascontiguousarray(placement),
            joint_type=np.array(kinds, dtype=np.int64),
            axis=np.array(axes, dtype=float),
            cap_joint=np.array(cap_joint, dtype=np.int64),
            cap_a=np.array(cap_a, dtype=float).reshape(-1, 3),
            cap_b=np.array(cap_b, dtype=float).reshape(-1, 3),
            cap_radius=np.array(cap_r, dtype=float),
            point_joint=np.array(point_joint, dtype=np.int64),
            point_local=np.array(point_local, dtype=float).reshape(-1, 3),
        )
        return Chain(**arrays, reach=joint_reach(arrays))

    # -- input checks -------------------------------------------------------------------------

    def check_configuration(self, q, field: str, *, clamp_tol: float = 0.0) -> np.ndarray:
        """``q`` as a float array after checking length, finiteness and joint limits.

        Values outside a limit by at most ``clamp_tol`` radians (encoder noise) are clamped;
        anything further raises ``JointLimitError`` naming the joint.
        """
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise ShapeError(f"expected {self.nq} joint values, got shape {arr.shape}", field=field)
        out = np.empty(self.nq)
        j = _check_limits(kernel_array(arr), self.lower, self.upper, float(clamp_tol), out)
        if j == _OK:
            return out
        if j == _NON_FINITE:
            raise NonFiniteError("joint values must be finite numbers", field=field)
        excess = max(self.lower[j] - arr[j], arr[j] - self.upper[j])
        raise JointLimitError(
            f"{self.joint_names[j]} = {arr[j]:.6g} rad is outside"
            f" [{self.lower[j]:.6g}, {self.upper[j]:.6g}] by {excess:.3g} rad"
            f" (at most {clamp_tol:g} rad is clamped onto a limit)",
            field=f"{field}[{j}]",
        )

    # -- kinematics (Pinocchio) ---------------------------------------------------------------

    def tool_pose(self, q: np.ndarray, data: pin.Data | None = None) -> pin.SE3:
        """The tool frame's pose in the base frame at ``q`` (metres)."""
        data = data or self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[self.tool_frame_id].copy()


def load_urdf(path: Path, tool_frame: str = "tool") -> RobotModel:
    """Load a robot from a URDF file with Pinocchio (kinematics and collision capsules).

    A TOML file of the same stem beside it (``ec63m.toml``) adds what a URDF cannot say:
    ``[limits] acceleration`` (rad/s^2) and ``[presets]`` (named configurations, rad).
    """
    path = Path(path)
    model = pin.buildModelFromUrdf(str(path))
    geom = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION)
    _name_collisions(path, model, geom)
    robot = RobotModel(model, geom, tool_frame, path.stem)
    srdf = path.with_suffix(".srdf")
    if srdf.exists():
        robot.disabled_pairs = read_srdf(srdf)
    extra = path.with_suffix(".toml")
    if extra.exists():
        robot.set_motion_settings(tomllib.loads(extra.read_text()), source=str(extra))
    return robot


def _name_collisions(path: Path, model: pin.Model, geom: pin.GeometryModel) -> None:
    """Give each geometry object its URDF ``<collision name>`` (Pinocchio names them
    ``<link>_<i>``), so messages say "gripper" rather than "link6_0"."""
    import xml.etree.ElementTree as ET

    names = {}
    for link in ET.parse(path).getroot().iter("link"):
        for i, col in enumerate(link.findall("collision")):
            if col.get("name"):
                names[f"{link.get('name')}_{i}"] = col.get("name")
    for obj in geom.geometryObjects:
        obj.name = names.get(obj.name, obj.name)


def shipped_robots() -> list[str]:
    """Names of the robots shipped under ``robots/`` (the only ones a request may choose)."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.urdf"))


@lru_cache(maxsize=None)
def load_robot(name: str = "ec63m") -> RobotModel:
    """A shipped robot by name, loaded once per process."""
    if name not in shipped_robots():
        raise ValueError(f"unknown robot {name!r}; shipped: {shipped_robots()}")
    return load_urdf(ROBOTS_DIR / f"{name}.urdf")


def point_robot_2d(lower=(-1.0, -1.0), upper=(11.0, 11.0)) -> RobotModel:
    """The paper's plane experiments' body: a point on the x-y plane (two prismatic joints).

    Its configuration is its position, its Jacobian the identity and its one collision shape a
    sphere of radius 1e-9 m (a point), so the arm's planning loop runs on it unchanged.
    """
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "y")
    model.addJointFrame(jx)
    model.addJointFrame(jy)
    model.addFrame(pin.Frame("tool", jy, model.getFrameId("y"), pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.lowerPositionLimit = np.array(lower, dtype=float)
    model.upperPositionLimit = np.array(upper, dtype=float)
    model.velocityLimit = np.ones(2)
    geom = pin.GeometryModel()
    geom.addGeometryObject(pin.GeometryObject("point", jy, pin.SE3.Identity(), coal.Sphere(1e-9)))
    return RobotModel(model, geom, "tool", "point2d", apf_points="tool")
