"""Where a picked fruit is let go: release poses over the storage box's opening.

The robot's description says where the opening is (``robots/<name>.toml``,
``[cycle.release_box]``: the inside of the box's walls, base frame, metres). A held fruit's
centre is the tool point (``collision.world``'s held fruit), so a fruit of radius r drops
cleanly when its centre lies over the opening shrunk by r, at a height above the rim. The
candidates are a grid of such centres, the tool pointing down or tilted up to
``max_tilt_deg`` at ``azimuths`` azimuths (its roll about its axis left free, ``free_roll``), each with every
IK branch within the joint limits (``ik.solve_pose``); they do not depend on the tree and are
solved once per robot, box and radius. ``best_release`` picks, for one fruit, the candidate
clear in the request's world that makes the arm's way from the fruit's pre-grasp pose over the
box and on to the next target quickest (``bounds.line_time`` of the two straight joint lines,
each joint taking the turn of the candidate, modulo 2 pi, that suits it best).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from app.core.cycle.bounds import joint_times, line_time
from app.core.errors import FruitUnreachableError
from app.core.model.ik import solve_pose
from app.core.defaults import ROBOTS_DIR
from app.core.model.robot import RobotModel


@dataclass(frozen=True)
class ReleaseBox:
    """The storage box's opening and how a fruit is let go over it (metres, degrees)."""

    opening_min: tuple[float, float]
    """(x, y) of the opening's corner nearest -x, -y: the inside of the walls, base frame."""
    opening_max: tuple[float, float]
    rim_height: float
    """z of the walls' top, base frame."""
    drop_heights: tuple[float, ...] = (0.08, 0.14)
    """Heights of the fruit's bottom above the rim at which it may be let go."""
    max_tilt_deg: float = 30.0
    """The tool may lean this far from pointing straight down (the fruit still drops)."""
    grid: int = 3
    """Fruit centres per side of the opening."""
    azimuths: int = 6
    rolls: int = 1
    """Rolls about the tool axis solved by IK (with ``free_roll``, one is enough)."""
    free_roll: bool = True
    """The gripper and the held fruit are round about the tool axis and the last joint turns
    about it (the EC63M's gripper capsule lies on the axis; checked once by forward
    kinematics), so the roll at the release is free: the last joint takes whichever of its
    values before and after, or their midpoint, costs least."""

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.opening_min, float), np.asarray(self.opening_max, float)
        if lo.shape != (2,) or hi.shape != (2,) or not np.all(hi > lo):
            raise ValueError("release_box: opening_min must be below opening_max in x and y")
        if not self.drop_heights or min(self.drop_heights) <= 0.0:
            raise ValueError("release_box: drop_heights must be positive metres")
        if not 0.0 <= self.max_tilt_deg < 90.0 or self.grid < 1 or self.azimuths < 1 \
                or self.rolls < 1:
            raise ValueError("release_box: max_tilt_deg in [0, 90), grid, azimuths, rolls >= 1")

    def centres(self, radius: float) -> np.ndarray:
        """(k, 3) fruit centres (m) over the opening for a fruit of ``radius`` (empty when the
        fruit does not fit through it)."""
        lo = np.asarray(self.opening_min) + radius
        hi = np.asarray(self.opening_max) - radius
        if np.any(hi < lo):
            return np.zeros((0, 3))
        xs = np.linspace(lo[0], hi[0], self.grid) if self.grid > 1 else [(lo[0] + hi[0]) / 2]
        ys = np.linspace(lo[1], hi[1], self.grid) if self.grid > 1 else [(lo[1] + hi[1]) / 2]
        return np.array([(x, y, self.rim_height + radius + h)
                         for h in self.drop_heights for x in xs for y in ys])

    def tool_axes(self) -> list[np.ndarray]:
        """Unit tool z axes: straight down, then tilted by ``max_tilt_deg`` at each azimuth."""
        out = [np.array([0.0, 0.0, -1.0])]
        if self.max_tilt_deg > 0.0:
            t = math.radians(self.max_tilt_deg)
            for k in range(self.azimuths):
                phi = 2.0 * math.pi * k / self.azimuths
                out.append(np.array([math.sin(t) * math.cos(phi), math.sin(t) * math.sin(phi),
                                     -math.cos(t)]))
        return out


def release_box(robot: RobotModel) -> ReleaseBox | None:
    """The robot's ``[cycle.release_box]`` (``robots/<name>.toml``), or None when it has none
    (the cycle then releases at the ``release`` preset alone)."""
    return _box_of(robot.name)


@lru_cache(maxsize=None)
def _box_of(name: str) -> ReleaseBox | None:
    path = ROBOTS_DIR / f"{name}.toml"
    if not path.exists():
        return None
    table = tomllib.loads(path.read_text()).get("cycle", {}).get("release_box")
    if table is None:
        return None
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    return ReleaseBox(**fields)


_CANDIDATES: dict = {}
RADIUS_STEP = 0.005
"""Metres: candidates are solved for the fruit radius rounded up to a multiple of this."""


def release_candidates(robot: RobotModel, box: ReleaseBox, radius: float) -> np.ndarray:
    """(m, n) configurations holding a fruit of ``radius`` (or less) over ``box``'s opening
    (every IK branch of every centre and tool axis of the module docstring), radians; cached
    per robot, box and ``radius`` rounded up to ``RADIUS_STEP``."""
    # the radius rounded up to RADIUS_STEP: a few cache entries however the fruits vary (each
    # costs ~0.4 s of IK here), the centres kept over the opening for any smaller fruit
    radius = RADIUS_STEP * math.ceil(float(radius) / RADIUS_STEP - 1e-9)
    key = (id(robot), box, round(radius, 6))
    hit = _CANDIDATES.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1]
    start = robot.presets.get("release")
    rows = []
    for centre in box.centres(radius):
        for z in box.tool_axes():
            ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = ref - (ref @ z) * z
            x /= np.linalg.norm(x)
            y = np.cross(z, x)
            for k in range(box.rolls):
                c, s = math.cos(2 * math.pi * k / box.rolls), math.sin(2 * math.pi * k / box.rolls)
                rot = np.column_stack([c * x + s * y, -s * x + c * y, z])
                try:
                    rows.extend(solve_pose(robot, pin.SE3(rot, centre), start=start))
                except FruitUnreachableError:
                    continue
    out = np.array(rows, dtype=float).reshape(-1, robot.nq)
    if box.free_roll and len(out):
        _check_free_roll(robot, out[0])
    out.setflags(write=False)
    _CANDIDATES[key] = (robot, out)
    return out


def _check_free_roll(robot: RobotModel, q: np.ndarray) -> None:
    """Refuse ``free_roll`` for a robot whose last joint does not turn the tool about its own
    axis (the tool point or the axis would move)."""
    turned = q.copy()
    turned[-1] += 1.0
    a, b = robot.tool_pose(q), robot.tool_pose(turned)
    if np.linalg.norm(a.translation - b.translation) > 1e-9 or \
            np.linalg.norm(a.rotation[:, 2] - b.rotation[:, 2]) > 1e-9:
        raise ValueError(f"release_box.free_roll: {robot.name}'s last joint does not turn the"
                         " tool about its axis")


def ranked_releases(candidates: np.ndarray, q_from, q_to, vlim, alim, lower, upper,
                    metric: str = "time", free_roll: bool = False
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate (a row of ``candidates``, each joint turned by a multiple of 2 pi within
    ``lower``/``upper`` where that is quicker) with the cost of the way from ``q_from`` to it
    plus from it to ``q_to`` (``q_to`` None: the first leg alone), cheapest first: ``(configs
    (m, n), costs (m,))``. ``metric``: ``"time"`` (``bounds.line_time`` of the straight joint
    lines, s), ``"floor"`` (``bounds.joint_floor``, s) or ``"distance"`` (Euclidean joint
    distance, rad). ``free_roll``: the last joint is free (``ReleaseBox.free_roll``): it takes
    its value at ``q_from``, at ``q_to`` or their midpoint, whichever costs least."""
    if metric not in ("time", "floor", "distance"):
        raise ValueError(f"metric must be time, floor or distance, got {metric!r}")
    if len(candidates) == 0:
        return np.zeros((0, len(lower))), np.zeros(0)
    q_from = np.asarray(q_from, dtype=float)
    turns = np.array([0.0, -2.0 * math.pi, 2.0 * math.pi])
    reps = candidates[:, :, None] + turns  # (m, n, 3)
    inside = (reps >= np.asarray(lower)[None, :, None] - 1e-12) & \
             (reps <= np.asarray(upper)[None, :, None] + 1e-12)
    v = np.asarray(vlim)[None, :, None]
    a = np.asarray(alim)[None, :, None]
    ends = [q_from] + ([] if q_to is None else [np.asarray(q_to, dtype=float)])
    if metric == "distance":
        cost = sum(np.abs(reps - e[None, :, None]) for e in ends)
    else:
        cost = sum(joint_times(reps - e[None, :, None], v, a) for e in ends)
    cost = np.where(inside, cost, np.inf)
    pick = np.argmin(cost, axis=2)
    chosen = np.take_along_axis(reps, pick[:, :, None], axis=2)[:, :, 0]

    def totals(c):
        legs = [(q_from, c)] + ([] if q_to is None else [(c, ends[1])])
        if metric == "distance":
            return sum(np.linalg.norm(b - a, axis=-1) for a, b in legs)
        if metric == "floor":
            return sum(joint_times(b - a, vlim, alim).max(axis=-1) for a, b in legs)
        return sum(line_time(a, b, vlim, alim) for a, b in legs)

    total = totals(chosen)
    if free_roll:
        last = [e[-1] for e in ends] + ([0.5 * (ends[0][-1] + ends[1][-1])] if q_to is not None
                                        else [])
        for value in last:
            rolled = chosen.copy()
            rolled[:, -1] = np.clip(value, lower[-1], upper[-1])
            t = totals(rolled)
            better = t < total
            chosen[better], total = rolled[better], np.where(better, t, total)
    order = np.argsort(total, kind="stable")
    return chosen[order], np.asarray(total)[order]


def best_release(candidates: np.ndarray, q_from, q_to, vlim, alim, lower, upper,
                 metric: str = "time", free_roll: bool = False) -> tuple[np.ndarray, float] | None:
    """The cheapest of ``ranked_releases`` with its cost; None without candidates."""
    configs, costs = ranked_releases(candidates, q_from, q_to, vlim, alim, lower, upper, metric,
                                     free_roll)
    if len(configs) == 0:
        return None
    return configs[0].copy(), float(costs[0])


__all__ = ["ReleaseBox", "best_release", "ranked_releases", "release_box", "release_candidates"]
