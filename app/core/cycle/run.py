"""The picking cycle: fruit after fruit, pick and release over the box (Tang et al. 2021, §2.2).

**Modes.** ``mode="direct"`` (the default, issue 19): each fruit costs two motions, and the run
one more at its end:

1. **picking**: from where the arm is (the start, or the previous fruit's release pose) to the
   pre-grasp pose (``plan_approach``: the straight approach into the fruit and the retreat
   follow) or, without an approach distance, the grasp configuration
   (``picking_configuration``);
2. **releasing**: from there to a release pose over the box's opening chosen for this fruit
   (``release.best_release``: the quickest way on to the next fruit's pre-grasp pose);
3. after the last fruit picked, one **initialization** motion to the waiting pose.

``mode="paper"``: the paper's three motions per fruit (Figure 4, Table 8): picking, releasing
to the ``release`` preset, initialization to the waiting pose, every time.

Each motion is one ``app.core.planning.planner.plan`` call, timed under the robot's limits and
checked by coal along the timed motion. When the kernel certifies the straight joint line
between a reached path's ends free, that line is what is timed (the shortest shortcut).

**Presets.** The robot's (``robots/<name>.toml``, ``[presets]``) unless the call overrides them.
The waiting pose is the ``initial`` preset when it is clear of the tree and the fruits, else the
nearest clear configuration ``waiting.clear_pose`` finds (reported in ``CycleResult.waiting``);
the release preset likewise, with the largest fruit held. A given release preset is the only
release pose; otherwise direct mode chooses among the candidates over the box's opening
(``[cycle.release_box]``) that are clear with the largest fruit held.

**The fruit rule.** The scene of a fruit's motions is the tree plus every fruit still on it, as
a sphere of the fruit's radius, *except* the fruit being picked: it is the target of its own
picking motion, and from then on it is in the gripper, so it has left the tree for its later
motions and for every later fruit. (The motions of a fruit therefore share one scene.) Tree
primitives lying entirely inside a fruit's sphere (the fruit itself modelled in the scene, its
calyx) belong to that fruit and leave with it, the rule ``picking_configuration`` applies to
the fruit being picked. The held fruit is checked like a link on the releasing motion and the
retreat. ``fruit_obstacles=False`` drops the fruits from every scene.

**Failures are outcomes.** A fruit's motions are planned before any of them is executed and
are executed only as a whole. When the inverse kinematics fails (``fruit_unreachable``,
``goal_in_collision``) or a motion ends ``not_reached`` (its ``Reason``), the fruit is reported
as skipped with that reason and the motions planned so far. Nothing of it is executed: the arm
stays where it was, the fruit stays on the tree (an obstacle for the fruits after it), and the
next fruit is planned from that same configuration. Direct mode: when the final return does
not reach, the arm ends over the box (``CycleResult.return_reason``). Only bad input raises
(``PlannerInputError``): a malformed fruit, preset, order or mode, a start that touches the
tree or a fruit, or a preset that does with no clear configuration found near it.

**Order.** ``order="given"`` plans the fruits in the order of the call. In paper mode every
fruit's cycle ends on the waiting pose, so only the first fruit matters: ``"shortest"`` picks
first the fruit for which starting from ``start`` instead of the waiting pose saves the most
straight-line joint distance (``run_joint_distance``, ``shortest_order``: exact), ``"fastest"``
the most straight-line time. In direct mode the moves between fruits pass over the box, and
``order.cost_order`` minimises their sum (joint distance or straight-line time at the joint
limits through each pair's best release pose, ``_step_costs``), exactly up to 10 fruits. Each
fruit's pick is prepared once for this (against the tree and every other fruit, from the
waiting pose) and reused at its turn; a fruit it finds unreachable goes last and is tried
again at its turn.

**The floor.** ``FruitCycle.lower_bound_s``: the joint limits' floor (``bounds.joint_floor``)
of the motions the fruit executes, for the configurations the cycle chose (docs/cycle.md).

**Requests.** A ``/plan/cycle`` body (a file such as ``examples/citrus_tree_cycle.json``) is
parsed by one parser, the service's schema ``app.models.cycle.CycleRequest``, and
``app.api.convert.plan_cycle_request`` plans it with all of its options; this module knows
only its own types.

Units: metres (positions, radii), radians (configurations), milliseconds (times).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from enum import Enum
from typing import Mapping, Sequence

import numpy as np

from app.core import clock
from app.core.defaults import CLAMP_TOL
from app.core.errors import (
    FruitUnreachableError,
    GoalInCollisionError,
    PlannerInputError,
    SettingsError,
    ShapeError,
    StartInCollisionError,
)
from app.core.cycle.bounds import joint_floor, line_time
from app.core.cycle.order import cost_order
from app.core.cycle.release import (
    ReleaseBox,
    best_release,
    ranked_releases,
    release_box,
    release_candidates,
)
from app.core.cycle.waiting import PRESET, ClearPose, WaitingSearch, clear_pose
from app.core.defaults import DEFAULT_FRUIT_RADIUS
from app.core.fruit import Fruit, as_fruit
from app.core.motion.approach import ApproachPlan, plan_approach
from app.core.model.ik import PickingSolution, picking_configuration
from app.core.motion.pipeline import MotionOptions, time_path
from app.core.collision.environment import Environment
from app.core.collision.world import collision_model
from app.core.planning.planner import plan
from app.core.result import PlanMetrics, PlanResult, Reason, Status
from app.core.model.robot import RobotModel
from app.core.collision.scene import Scene
from app.core.settings import PlannerSettings, iapf_defaults
from app.core.motion.timing import TimeBudgetSpent, Trajectory

ORDERS = ("given", "shortest", "fastest")
"""The picking orders ``plan_cycle`` accepts (see the module docstring)."""
MODES = ("direct", "paper")
"""``direct``: no return to the waiting pose between fruits; ``paper``: the paper's three
motions per fruit (Table 8)."""

_INSIDE_TOL = 1e-9  # m: a primitive this far past a fruit's sphere still counts as inside


class MotionKind(str, Enum):
    """The motions of a cycle, named as in the paper's Table 8."""

    PICKING = "picking"
    """Current configuration -> picking configuration at the fruit."""
    RELEASING = "releasing"
    """Picking configuration -> a release pose over the storage box."""
    INITIALIZATION = "initialization"
    """Release pose -> the waiting pose (paper mode: every fruit; direct: the run's end)."""


class FruitStatus(str, Enum):
    PICKED = "picked"
    """All its motions reached: the fruit's cycle is executed."""
    SKIPPED = "skipped"
    """IK failed or a motion did not reach: nothing of this fruit is executed."""


@dataclass(frozen=True)
class CyclePresets:
    """The cycle's fixed configurations, radians (checked against the joint limits)."""

    initial: np.ndarray
    """Where the arm waits for the next fruit; every fruit's cycle ends here."""
    release: np.ndarray
    """Over the storage box; every picked fruit is carried here."""


@dataclass(frozen=True)
class CycleMotion:
    """One motion of a fruit's cycle: the ``PlanResult`` and the scene it was planned in."""

    kind: MotionKind
    fruit_index: int
    """The fruit's index in the call's ``fruits``."""
    scene: Scene
    """The obstacles of this motion: the tree and the fruits still on it (the fruit rule)."""
    result: PlanResult
    trajectory: Trajectory | None = None
    """The motion timed (``motion.time_path``): through a smoothed subset of ``waypoints``
    (its first and last alone when their straight line is free), at rest at both ends; None
    when not reached or timing is off."""

    @property
    def duration_s(self) -> float:
        """Seconds the arm takes for this motion (0 when not timed)."""
        return 0.0 if self.trajectory is None else float(self.trajectory.duration)

    @property
    def start(self) -> np.ndarray:
        return self.result.start

    @property
    def goal(self) -> np.ndarray:
        return self.result.goal

    @property
    def status(self) -> Status:
        return self.result.status

    @property
    def reached(self) -> bool:
        return self.result.reached

    @property
    def waypoints(self) -> np.ndarray:
        """(W, n) radians, validated; empty when not reached."""
        return self.result.waypoints

    @property
    def metrics(self) -> PlanMetrics:
        return self.result.metrics

    @property
    def end(self) -> np.ndarray:
        """Where the arm is after the motion: the last waypoint (radians)."""
        return self.result.waypoints[-1]


@dataclass(frozen=True)
class FruitCycle:
    """The outcome for one fruit: its three motions (or why it was skipped) and their times."""

    index: int
    """The fruit's index in the call's ``fruits``."""
    fruit: Fruit
    status: FruitStatus
    reason: str | None
    """Why it was skipped: ``fruit_unreachable``, ``goal_in_collision``, ``start_in_collision``
    or a motion's ``Reason`` value (``local_minimum``, ...); None when picked."""
    message: str | None
    """The IK error's message, or which motion did not reach; None when picked."""
    failed_motion: MotionKind | None
    """The motion that did not reach or could not be planned (PICKING for IK failures)."""
    start: np.ndarray
    """The arm's configuration when this fruit's cycle began (radians)."""
    scene: Scene
    """The obstacles of this fruit's motions (and of its IK) under the fruit rule."""
    picking: PickingSolution | None
    """The IK result; None when the IK raised."""
    motions: tuple[CycleMotion, ...]
    """The motions planned, in order: all three when picked, up to the failed one otherwise."""
    ik_time_ms: float
    """Wall time of the picking configuration's IK (and approach line), milliseconds."""
    approach: ApproachPlan | None = None
    """The straight approach from the picking motion's end (the pre-grasp pose) into the fruit
    and the retreat back to it, after which the releasing motion starts; None without an
    approach distance (the picking motion then ends at the grasp itself)."""
    release: np.ndarray | None = None
    """Where the fruit was let go (radians): the releasing motion's goal; None when skipped."""
    lower_bound_s: float = 0.0
    """The joint limits' floor of this fruit's executed motions, seconds (docs/cycle.md,
    "The floor"); 0 when skipped."""

    @property
    def motion_time_s(self) -> float:
        """Seconds of executed motion: the three timed motions plus approach and retreat."""
        extra = 0.0 if self.approach is None else (self.approach.approach.duration
                                                    + self.approach.retreat.duration)
        return float(sum(m.duration_s for m in self.motions) + extra)

    @property
    def picked(self) -> bool:
        return self.status == FruitStatus.PICKED

    @property
    def planning_time_ms(self) -> float:
        """Sum of the motions' planning times, ms (the paper's 2.56 s "to pick single citrus")."""
        return float(sum(m.metrics.planning_time_ms for m in self.motions))

    @property
    def total_time_ms(self) -> float:
        """IK plus the motions' planning, milliseconds."""
        return self.ik_time_ms + self.planning_time_ms

    def motion(self, kind: MotionKind | str) -> CycleMotion | None:
        """The motion of that kind, or None if it was not planned."""
        kind = MotionKind(kind)
        return next((m for m in self.motions if m.kind == kind), None)


@dataclass(frozen=True)
class CycleResult:
    """The whole run: one ``FruitCycle`` per fruit in the order they were planned."""

    fruits: tuple[FruitCycle, ...]
    order: tuple[int, ...]
    """Indices into the call's ``fruits``, in the order planned."""
    order_mode: str
    """``"given"`` or ``"shortest"``."""
    start: np.ndarray
    """The run's start configuration (radians)."""
    end: np.ndarray
    """Where the arm is after the run: the waiting pose if any fruit was picked, else
    ``start`` (direct mode: the last release pose when the return did not reach)."""
    presets: CyclePresets
    """The presets asked for (the robot's with the call's overrides)."""
    fruit_obstacles: bool
    wall_time_ms: float
    """Wall time of the whole ``plan_cycle`` call (order, IK, planning, validation), ms."""
    mode: str = "paper"
    """``"direct"`` or ``"paper"`` (``MODES``)."""
    waiting: ClearPose | None = None
    """The waiting pose: the ``initial`` preset, or its nearest clear substitute."""
    release_check: ClearPose | None = None
    """The ``release`` preset's check with the largest fruit held (its substitute if it
    touched)."""
    return_reason: str | None = None
    """Direct mode: why the final motion back to the waiting pose did not reach (the arm then
    ends at the last release pose); None when it reached or nothing was picked."""

    @property
    def lower_bound_s(self) -> float:
        """The joint limits' floor of the executed motions, seconds (``FruitCycle``'s summed)."""
        return float(sum(f.lower_bound_s for f in self.fruits if f.picked))

    @property
    def seconds_per_fruit(self) -> float | None:
        """Executed arm motion per picked fruit, seconds (None: none picked)."""
        k = len(self.picked)
        return self.motion_time_s / k if k else None

    @property
    def fruits_per_hour(self) -> float | None:
        """Picked fruits per hour of executed arm motion (None: none picked)."""
        k = len(self.picked)
        return 3600.0 * k / self.motion_time_s if k and self.motion_time_s > 0 else None

    @property
    def picked(self) -> tuple[int, ...]:
        """Indices of the picked fruits, in picking order."""
        return tuple(f.index for f in self.fruits if f.picked)

    @property
    def skipped(self) -> tuple[int, ...]:
        return tuple(f.index for f in self.fruits if not f.picked)

    @property
    def motions(self) -> tuple[CycleMotion, ...]:
        """The executed motions (of picked fruits), in execution order."""
        return tuple(m for f in self.fruits if f.picked for m in f.motions)

    @property
    def planning_time_ms(self) -> float:
        """Sum of every planned motion's planning time (skipped fruits' too), milliseconds."""
        return float(sum(f.planning_time_ms for f in self.fruits))

    @property
    def ik_time_ms(self) -> float:
        return float(sum(f.ik_time_ms for f in self.fruits))

    @property
    def motion_time_s(self) -> float:
        """Seconds the arm moves for the picked fruits: what the paper argues dominates the
        planning time."""
        return float(sum(f.motion_time_s for f in self.fruits if f.picked))

    def fruit(self, index: int) -> FruitCycle:
        """The outcome of the call's ``fruits[index]``."""
        for f in self.fruits:
            if f.index == index:
                return f
        raise KeyError(index)


# -- input ------------------------------------------------------------------------------------


def cycle_presets(robot: RobotModel, overrides: Mapping[str, Sequence[float]] | CyclePresets | None = None,
                  *, clamp_tol: float = 0.0) -> CyclePresets:
    """The robot's ``initial`` and ``release`` presets with ``overrides`` applied (radians);
    an override outside a joint limit by at most ``clamp_tol`` is clamped onto it, like a
    start (issue 15: presets were refused for encoder noise the start was allowed).

    Raises ``PlannerInputError`` (field ``presets.<name>``) when a preset is neither on the robot
    nor given, ``ShapeError``/``NonFiniteError``/``JointLimitError`` for a bad override, and
    ``ShapeError`` for an unknown preset name.
    """
    if isinstance(overrides, CyclePresets):
        overrides = {"initial": overrides.initial, "release": overrides.release}
    overrides = dict(overrides or {})
    unknown = set(overrides) - {"initial", "release"}
    if unknown:
        raise ShapeError(f"unknown preset(s) {sorted(unknown)}; the cycle uses initial and release",
                         field="presets")
    out = {}
    for name in ("initial", "release"):
        if name in overrides and overrides[name] is not None:
            out[name] = robot.check_configuration(overrides[name], f"presets.{name}",
                                                  clamp_tol=clamp_tol)
        elif name in robot.presets:
            out[name] = robot.presets[name].copy()
        else:
            raise PlannerInputError(
                f"robot {robot.name!r} has no {name!r} preset (robots/{robot.name}.toml); give one",
                field=f"presets.{name}",
            )
        out[name].setflags(write=False)
    return CyclePresets(**out)


# -- scenes under the fruit rule --------------------------------------------------------------


class _CycleScenes:
    """The tree, the fruits as spheres, and which tree primitives belong to which fruit."""

    def __init__(self, tree: Scene, fruits: Sequence[Fruit], fruit_obstacles: bool):
        self.tree = tree
        self.fruit_obstacles = fruit_obstacles
        self.fruit_rows = np.array([[*f.position, f.radius] for f in fruits], dtype=float).reshape(-1, 4)
        # belongs[i, k]: tree primitive k lies entirely inside fruit i's sphere
        self.belongs = np.zeros((len(fruits), len(tree.capsules)), dtype=bool)
        for i, f in enumerate(fruits):
            self.belongs[i] = tree.inside_sphere(f.position, f.radius, _INSIDE_TOL)

    def scene(self, on_tree: Sequence[int], gone: Sequence[int]) -> Scene:
        """The tree without the primitives of the fruits in ``gone``, plus the fruits in
        ``on_tree`` as spheres (when fruits are obstacles)."""
        keep = np.ones(len(self.tree), dtype=bool)
        for i in gone:
            keep &= ~self.belongs[i]
        ns = self.tree.n_spheres
        spheres = self.tree.spheres()[keep[:ns]]
        segments = self.tree.segments()[keep[ns:]]
        if self.fruit_obstacles and len(on_tree):
            spheres = np.vstack([spheres, self.fruit_rows[list(on_tree)]])
        built = Scene.from_primitives(spheres, segments)
        return Scene(built.capsules, built.n_spheres, self.tree.boxes)  # the tree's boxes stay


# -- the order --------------------------------------------------------------------------------


def _joint_distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


def run_joint_distance(
    start: np.ndarray,
    presets: CyclePresets,
    picks_from_start: Sequence[np.ndarray | None],
    picks_from_initial: Sequence[np.ndarray | None],
    order: Sequence[int],
) -> float:
    """Straight-line joint distance (radians) of the run that picks the fruits in ``order``.

    ``picks_from_start[i]`` / ``picks_from_initial[i]``: fruit i's picking configuration as
    chosen from ``start`` / from the ``initial`` preset (None: unreachable, skipped, the arm
    does not move). The arm starts at ``start``; each picked fruit adds
    ``|from - pick| + |pick - release| + |release - initial|`` and leaves the arm at
    ``initial``.
    """
    current_is_start = True
    total = 0.0
    back = _joint_distance(presets.release, presets.initial)
    for i in order:
        pick = picks_from_start[i] if current_is_start else picks_from_initial[i]
        if pick is None:
            continue
        origin = start if current_is_start else presets.initial
        total += _joint_distance(origin, pick) + _joint_distance(pick, presets.release) + back
        current_is_start = False
    return total


def _order_picks(robot, scenes: _CycleScenes, fruits, start, presets, seed, duplicates=()):
    """Each fruit's picking configuration from ``start`` and from ``initial``, solved against
    the tree and every other fruit (None where the IK fails, and for ``duplicates``)."""
    n = len(fruits)
    from_start: list[np.ndarray | None] = []
    from_initial: list[np.ndarray | None] = []
    for i, f in enumerate(fruits):
        if i in duplicates:
            from_start.append(None)
            from_initial.append(None)
            continue
        sc = scenes.scene([k for k in range(n) if k != i and k not in duplicates], [i])
        for origin, out in ((start, from_start), (presets.initial, from_initial)):
            try:
                sol = picking_configuration(robot, sc, f.position, f.approach, start=origin,
                                            fruit_radius=f.radius, seed=seed)
                out.append(sol.goal)
            except (FruitUnreachableError, GoalInCollisionError):
                out.append(None)
    return from_start, from_initial


def shortest_order(start, presets, picks_from_start, picks_from_initial) -> tuple[int, ...]:
    """The order minimising ``run_joint_distance`` (exact; see the module docstring).

    A fruit is unreachable when either pick is None (reachability does not depend on where
    the arm comes from: the IK fails for the pose, or every solution touches an obstacle).
    Every order of the reachable fruits costs the first one's cycle from ``start`` plus the
    others' cycles from ``initial``, so only the first fruit matters: each candidate first
    fruit is tried with the others behind it in index order, unreachable fruits last; the
    cheapest wins, ties to the lower index.
    """
    n = len(picks_from_start)
    reachable = [i for i in range(n)
                 if picks_from_start[i] is not None and picks_from_initial[i] is not None]
    unreachable = [i for i in range(n) if i not in reachable]
    best, best_total = tuple(reachable + unreachable), math.inf
    for first in reachable:
        candidate = tuple([first] + [k for k in reachable if k != first] + unreachable)
        total = run_joint_distance(start, presets, picks_from_start, picks_from_initial, candidate)
        if total < best_total - 1e-12:
            best, best_total = candidate, total
    return best


# -- the cycle --------------------------------------------------------------------------------


def _skipped(index, fruit, start, scene, picking, motions, ik_ms, reason, message, failed):
    return FruitCycle(index=index, fruit=fruit, status=FruitStatus.SKIPPED, reason=reason,
                      message=message, failed_motion=failed, start=start, scene=scene,
                      picking=picking, motions=tuple(motions), ik_time_ms=ik_ms)


DUPLICATE_FRUIT = "duplicate_fruit"
"""A skipped fruit's reason when it is an earlier fruit of the call given again."""


def duplicate_fruits(fruits: Sequence[Fruit]) -> dict[int, int]:
    """Each fruit that is an earlier one given again -> that earlier one's index.

    Two fruits are one when either centre lies inside the other's sphere (their distance is
    less than the smaller radius): two real fruits cannot overlap that much, a detection
    reported twice does. Issue 15: 20 copies of one fruit were all "picked", twenty cycles
    for one orange. The duplicates are skipped (``DUPLICATE_FRUIT``) and are no obstacle;
    the first of them is planned as usual.
    """
    out: dict[int, int] = {}
    for i, f in enumerate(fruits):
        for k in range(i):
            g = fruits[k]
            if k not in out and np.linalg.norm(np.asarray(f.position) - np.asarray(g.position)) \
                    < min(f.radius, g.radius):
                out[i] = k
                break
    return out


def _duplicate(index, fruit, start, scene, first: int, fruits) -> FruitCycle:
    """The skipped outcome of a fruit that repeats ``fruits[first]``."""
    mm = 1e3 * float(np.linalg.norm(np.asarray(fruit.position) - np.asarray(fruits[first].position)))
    return _skipped(index, fruit, start, scene, None, (), 0.0, DUPLICATE_FRUIT,
                    f"the same fruit as fruits[{first}] (centres {mm:.1f} mm apart); "
                    f"it is planned once, as fruits[{first}]", None)


def _out_of_time(index, fruit, start, scene) -> FruitCycle | None:
    """A fruit's outcome when the job's budget (``app.core.clock``: a service cycle's total
    budget) is spent before its turn: skipped, ``time_budget``, nothing planned (None while
    there is time left). Issue 15: without it every fruit left still paid its IK, approach
    line and three plans after the deadline."""
    if clock.left() > 0.0:
        return None
    return _skipped(index, fruit, start, scene, None, (), 0.0, Reason.TIME_BUDGET.value,
                    "the cycle's time budget was spent before this fruit's turn", None)


_ROBOT_BOX = "robot"


def _prepare(robot, sc, f: Fruit, origin, options: MotionOptions, settings, environment):
    """Where the picking motion of ``f`` ends, from ``origin`` in ``sc``: ``(goal, approach,
    picking)`` with the approach line (pre-grasp pose) or, without an approach distance, the
    grasp configuration itself. Raises ``FruitUnreachableError``/``GoalInCollisionError``."""
    distance = options.approach_distance if f.approach_distance is None else f.approach_distance
    if distance > 0.0:
        approach = plan_approach(
            robot, sc, f.position, f.approach, origin, distance=distance,
            fruit_radius=f.radius, velocity_scale=options.velocity_scale,
            acceleration_scale=options.acceleration_scale, environment=environment,
            max_duration=options.max_duration_s)
        return approach.q_pregrasp, approach, None
    picking = picking_configuration(robot, sc, f.position, f.approach, start=origin,
                                    fruit_radius=f.radius, seed=settings.loop.seed,
                                    environment=environment)
    return picking.goal, None, picking


def _limits(robot: RobotModel, options: MotionOptions) -> tuple[np.ndarray, np.ndarray]:
    """The joint limits the motions are timed at (rad/s, rad/s^2)."""
    acc = robot.acceleration_limit if robot.acceleration_limit is not None \
        else np.full(robot.nq, np.inf)
    return (options.velocity_scale * np.asarray(robot.velocity_limit),
            options.acceleration_scale * np.asarray(acc))


def _release_poses(robot, everything_held, pre: CyclePresets, overridden: bool, mode: str,
                   box, radius: float, search: WaitingSearch) -> tuple[np.ndarray, ClearPose]:
    """The release configurations the cycle may use (rows) and the release preset's check.

    Paper mode, or a release preset the request gives: that preset alone (its nearest clear
    substitute when it touches the world with the fruit held). Otherwise the candidates over
    the box's opening (``release.release_candidates``) that are clear in the whole world with
    the largest fruit held, and the preset when it is clear."""
    preset = clear_pose(robot, everything_held, pre.release, search)
    if preset is None:
        raise GoalInCollisionError(
            "the release preset is in collision and no clear configuration was found near it: "
            f"{everything_held.describe_contact(pre.release)}", field="presets.release")
    if mode == "paper" or overridden or box is None:
        return preset.configuration[None, :].copy(), preset
    cands = release_candidates(robot, box, radius)
    clear = [c for c in cands if everything_held.clearance(c) > 0.0]
    rows = ([pre.release] if preset.source == PRESET else []) + clear
    return np.array(rows, dtype=float).reshape(-1, robot.nq), preset


def _step_costs(targets, releases, start, end, vlim, alim, lower, upper, metric, roll):
    """``cost_order``'s arrays for targets ``targets[i]`` (None: unreachable) over the box."""
    n = len(targets)
    first, last = np.zeros(n), np.zeros(n)
    step = np.zeros((n, n))
    for i, a in enumerate(targets):
        first[i] = _leg(start, a, vlim, alim, metric)
        last[i] = best_release(releases, a, end, vlim, alim, lower, upper, metric, roll)[1]
        for j, b in enumerate(targets):
            if i != j:
                step[i, j] = best_release(releases, a, b, vlim, alim, lower, upper, metric,
                                          roll)[1]
    return first, step, last


def _leg(a, b, vlim, alim, metric) -> float:
    if metric == "distance":
        return _joint_distance(a, b)
    return float(line_time(a, b, vlim, alim))


def plan_cycle(
    robot: RobotModel,
    scene: Scene,
    start,
    fruits: Sequence,
    *,
    settings: PlannerSettings | None = None,
    presets: Mapping[str, Sequence[float]] | CyclePresets | None = None,
    order: str = "given",
    mode: str = "direct",
    fruit_obstacles: bool = True,
    clamp_tol: float = CLAMP_TOL,
    options: MotionOptions | None = None,
    environment: Environment | None = None,
    box: ReleaseBox | None | str = _ROBOT_BOX,
    waiting_search: WaitingSearch | None = None,
) -> CycleResult:
    """Plan the picking cycle of every fruit.

    ``mode="direct"`` (default): per fruit the picking motion (from where the arm is: the
    start, or the previous fruit's release pose) and the releasing motion to a release pose
    chosen for this fruit over the box's opening (``box``, default the robot's
    ``[cycle.release_box]``; None: the release preset only), then at the end one motion back
    to the waiting pose. ``mode="paper"``: the paper's three motions per fruit (picking,
    releasing to the release preset, initialization to the waiting pose), as Table 8 plans.

    The waiting pose is the ``initial`` preset when it is clear of the tree and the fruits,
    else the nearest clear configuration ``waiting.clear_pose`` finds
    (``CycleResult.waiting`` says which); the release preset likewise (with the fruit held).

    Every motion is judged for the whole robot: the tree, the robot's surroundings
    (``environment``, default the robot's: the mounting plane, the vehicle, the storage box's
    walls) and its own links; on the releasing motion (and the retreat) the picked fruit is
    held in the gripper and checked like a link.

    ``options`` (default ``MotionOptions()``): with an approach distance, the picking motion
    ends at the pre-grasp pose, the gripper moves straight into the fruit and back
    (``FruitCycle.approach``), and the releasing motion starts there; every reached motion is
    timed under the robot's limits (``CycleMotion.trajectory``).

    ``scene``: the tree (metres, base frame), without the fruits. ``start``: the arm's current
    configuration (radians; values outside a limit by at most ``clamp_tol`` rad are clamped).
    ``fruits``: ``Fruit`` objects, ``(position, approach | None, radius)`` tuples or mappings
    of ``Fruit``'s fields (``as_fruit``); a fruit's ``stem`` is a branch of the tree for the
    whole cycle. ``settings``: the planner's for every motion (default ``iapf_defaults()``; its
    ``loop.seed`` also seeds the IK). ``presets``: overrides of the robot's ``initial`` and
    ``release`` presets (a release given is the only release pose). ``order``: ``"given"``,
    ``"shortest"`` (least straight-line joint distance of the run) or ``"fastest"`` (least
    straight-line time of the run's moves between fruits at the joint limits).

    Returns a ``CycleResult``; unreachable fruits and motions that do not reach are skipped
    fruits in it, never exceptions. Raises a ``PlannerInputError`` subclass for bad input:
    a malformed fruit (``fruits[i].…``), preset (``presets.…``), order or mode
    (``SettingsError``), ``StartInCollisionError`` when ``start`` touches the tree or a fruit,
    and ``GoalInCollisionError`` (field ``presets.<name>``) when a preset does and no clear
    configuration is found near it.
    """
    t0 = time.perf_counter()
    settings = settings or iapf_defaults()
    options = options or MotionOptions()
    if order not in ORDERS:
        raise SettingsError(f"must be one of {ORDERS}, got {order!r}", field="order")
    if mode not in MODES:
        raise SettingsError(f"must be one of {MODES}, got {mode!r}", field="mode")
    search = waiting_search or WaitingSearch(seed=settings.loop.seed)
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    fruit_list = tuple(as_fruit(f, i) for i, f in enumerate(fruits))
    overridden = isinstance(presets, CyclePresets) or bool(
        presets and presets.get("release") is not None)
    pre = cycle_presets(robot, presets, clamp_tol=clamp_tol)
    n = len(fruit_list)
    for stem in (f.stem for f in fruit_list if f.stem is not None):
        scene = scene.with_segment(stem)
    scenes = _CycleScenes(scene, fruit_list, fruit_obstacles)
    duplicates = duplicate_fruits(fruit_list)  # skipped below, and never obstacles
    unique = [k for k in range(n) if k not in duplicates]
    everything = collision_model(robot, scenes.scene(unique, []), environment,
                                 influence=np.inf)
    everything.refuse_if_touching(q_start, StartInCollisionError, "start",
                                  "the start configuration")
    radius = max((f.radius for f in fruit_list), default=DEFAULT_FRUIT_RADIUS)
    held = collision_model(robot, scenes.scene(unique, []), environment, influence=np.inf,
                           held_radius=radius)
    box = release_box(robot) if isinstance(box, str) else box
    releases, release_check = _release_poses(robot, held, pre, overridden, mode, box, radius,
                                             search)
    waiting = clear_pose(robot, everything, pre.initial, search)
    if waiting is None:
        raise GoalInCollisionError(
            "the initial preset is in collision and no clear configuration was found near it: "
            f"{everything.describe_contact(pre.initial)}", field="presets.initial")
    home = waiting.configuration
    fixed = mode == "paper" or overridden or box is None  # one release pose, as given
    roll = not fixed and box.free_roll
    vlim, alim = _limits(robot, options)
    lower, upper = robot.lower, robot.upper
    used = CyclePresets(initial=_frozen(home), release=_frozen(release_check.configuration))

    # direct mode: every fruit's pick prepared once, against the tree and every other fruit
    # (a subset of the obstacles it will meet), from the waiting pose; reused at its turn
    prepared: dict[int, tuple] = {}
    if mode == "direct":
        for i in unique:
            if clock.left() <= 0.0:
                break
            sc = scenes.scene([k for k in unique if k != i], [i])
            t_ik = time.perf_counter()
            try:
                goal, approach, picking = _prepare(robot, sc, fruit_list[i], home, options,
                                                   settings, environment)
                prepared[i] = (goal, approach, picking, (time.perf_counter() - t_ik) * 1e3)
            except (FruitUnreachableError, GoalInCollisionError):
                continue

    if order != "given" and n > 1 and mode == "paper":
        if order == "shortest":
            from_start, from_initial = _order_picks(robot, scenes, fruit_list, q_start, used,
                                                    settings.loop.seed, duplicates)
            sequence = shortest_order(q_start, used, from_start, from_initial)
        else:
            # fastest: every fruit's cycle ends on the waiting pose, so only the first fruit
            # matters: the one whose picking motion saves most by starting from ``start``
            from_start, from_initial = _order_picks(robot, scenes, fruit_list, q_start, used,
                                                    settings.loop.seed, duplicates)
            ok = [i for i in range(n) if from_start[i] is not None and from_initial[i] is not None]
            first = max(ok, key=lambda i: (_leg(home, from_initial[i], vlim, alim, "time")
                                           - _leg(q_start, from_start[i], vlim, alim, "time"), -i),
                        default=None)
            sequence = tuple(([] if first is None else [first]) + [i for i in ok if i != first]
                             + [i for i in range(n) if i not in ok])
    elif order != "given" and n > 1:
        reach = [i for i in unique if i in prepared]
        metric = "distance" if order == "shortest" else "time"
        targets = [prepared[i][0] for i in reach]
        f_c, s_c, l_c = _step_costs(targets, releases, q_start, home, vlim, alim, lower, upper,
                                    metric, not fixed and box.free_roll)
        best = cost_order(f_c, s_c, l_c)
        sequence = tuple([reach[k] for k in best] + [i for i in range(n) if i not in reach])
    else:
        sequence = tuple(range(n))

    on_tree = list(unique)
    gone: list[int] = []
    current = q_start
    outcomes: list[FruitCycle] = []
    for pos, i in enumerate(sequence):
        f = fruit_list[i]
        sc = scenes.scene([k for k in on_tree if k != i], gone + [i])
        if i in duplicates:
            outcomes.append(_duplicate(i, f, current, sc, duplicates[i], fruit_list))
            continue
        late = _out_of_time(i, f, current, sc)
        if late is not None:
            outcomes.append(late)
            continue
        t_ik = time.perf_counter()
        try:
            if i in prepared:
                pick_goal, approach, picking, ik_ms = prepared[i]
            else:
                pick_goal, approach, picking = _prepare(
                    robot, sc, f, current if mode == "paper" else home, options, settings,
                    environment)
                ik_ms = (time.perf_counter() - t_ik) * 1e3
        except (FruitUnreachableError, GoalInCollisionError) as exc:
            ik_ms = (time.perf_counter() - t_ik) * 1e3
            outcomes.append(_skipped(i, f, current, sc, None, (), ik_ms, exc.reason, exc.message,
                                     MotionKind.PICKING))
            continue
        if mode == "paper":
            release = used.release
            legs = ((MotionKind.PICKING, pick_goal), (MotionKind.RELEASING, release),
                    (MotionKind.INITIALIZATION, home))
        else:
            after = next((prepared[k][0] for k in sequence[pos + 1:] if k in prepared), home)
            release = releases[0] if fixed else _release_for(
                robot, sc, environment, f.radius, releases, pick_goal, after, vlim, alim,
                roll)
            legs = ((MotionKind.PICKING, pick_goal), (MotionKind.RELEASING, release))
        motions, failure = _plan_legs(robot, sc, current, legs, f, i, settings, options,
                                      clamp_tol, environment)
        if failure is not None:
            outcomes.append(_skipped(i, f, current, sc, picking, motions, ik_ms, *failure))
            continue
        outcomes.append(FruitCycle(index=i, fruit=f, status=FruitStatus.PICKED, reason=None,
                                   message=None, failed_motion=None, start=current, scene=sc,
                                   picking=picking, motions=tuple(motions), ik_time_ms=ik_ms,
                                   approach=approach, release=_frozen(release)))
        on_tree.remove(i)
        gone.append(i)
        current = motions[-1].end

    return_reason = None
    last = max((k for k, o in enumerate(outcomes) if o.picked), default=None)
    if mode == "direct" and last is not None:
        # one motion back to the waiting pose, after the last fruit's release
        sc = scenes.scene(on_tree, gone)
        back, failure = _plan_legs(robot, sc, current, ((MotionKind.INITIALIZATION, home),),
                                   None, outcomes[last].index, settings, options, clamp_tol,
                                   environment)
        if failure is None:
            outcomes[last] = replace(outcomes[last], motions=outcomes[last].motions + tuple(back))
            current = back[-1].end
        else:
            return_reason = failure[0]
    outcomes = _with_floors(outcomes, q_start, home, releases, mode, fixed, roll, vlim, alim,
                            lower, upper, returned=return_reason is None)
    return CycleResult(
        fruits=tuple(outcomes),
        order=tuple(sequence),
        order_mode=order,
        start=q_start,
        end=current,
        presets=pre,
        fruit_obstacles=fruit_obstacles,
        wall_time_ms=(time.perf_counter() - t0) * 1e3,
        mode=mode,
        waiting=waiting,
        release_check=release_check,
        return_reason=return_reason,
    )


def _plan_legs(robot, sc, q_from, legs, f: Fruit | None, index, settings, options, clamp_tol,
               environment):
    """Plan and time the motions ``legs`` (``(kind, goal)``) one after the other from
    ``q_from``: ``(motions, None)``, or ``(motions so far, (reason, message, kind))`` at the
    first that does not reach. The fruit ``f`` is held on the releasing motion."""
    motions: list[CycleMotion] = []
    for kind, goal in legs:
        held = f.radius if (f is not None and kind == MotionKind.RELEASING) else None
        try:
            res = plan(robot, sc, q_from, goal, settings, clamp_tol=clamp_tol,
                       environment=environment, held_radius=held,
                       validate=not options.timing)
            traj = None
            if res.reached and options.timing:
                traj = _straight_if_free(robot, sc, res.waypoints, options, environment, held)
                if traj is None:
                    traj = time_path(robot, sc, res.waypoints, options,
                                     environment=environment, held_radius=held)[0]
        except (StartInCollisionError, GoalInCollisionError) as exc:
            return motions, (exc.reason, f"{kind.value}: {exc.message}", kind)
        except TimeBudgetSpent:
            # the budget ran out while the motion was timed: no motion, as a spent planner
            res = replace(res, status=Status.NOT_REACHED, reason=Reason.TIME_BUDGET,
                          waypoints=np.zeros((0, robot.nq)))
        except PlannerInputError as exc:
            if isinstance(exc, SettingsError):
                raise
            # no timed motion passed coal's check: never returned as reached
            res = replace(res, status=Status.NOT_REACHED, reason=Reason.VALIDATION_FAILED,
                          waypoints=np.zeros((0, robot.nq)))
        if not res.reached:
            motions.append(CycleMotion(kind, index, sc, res))
            reason = res.reason.value if res.reason is not None else Reason.LOCAL_MINIMUM.value
            return motions, (reason, f"the {kind.value} motion did not reach ({reason})", kind)
        motions.append(CycleMotion(kind, index, sc, res, traj))
        # with an approach, the retreat brings the arm back to where the picking motion
        # ended, so the next motion starts there
        q_from = res.waypoints[-1]
    return motions, None


RELEASE_TRIES = 24
"""Release candidates (cheapest first) whose straight lines are tried before the cheapest is
taken regardless."""


def _release_for(robot, sc, environment, radius, releases, pick, after, vlim, alim, free_roll):
    """The release pose for a fruit picked at ``pick`` before moving on to ``after``: the
    cheapest candidate (``ranked_releases``) among the first ``RELEASE_TRIES`` whose straight
    joint lines there (the fruit held) and on to ``after`` the kernel certifies free in
    ``sc``, so that both transfers can be timed along their lines (``_straight_if_free``);
    else the cheapest. Issue 19: transfers with a corner cost 25 % over their line."""
    configs, costs = ranked_releases(releases, pick, after, vlim, alim, robot.lower, robot.upper,
                                     free_roll=free_roll)
    held = collision_model(robot, sc, environment, held_radius=radius)
    empty = collision_model(robot, sc, environment)
    for q, c in zip(configs[:RELEASE_TRIES], costs[:RELEASE_TRIES]):
        if c > 1.05 * costs[0]:
            break  # a free line is worth a few per cent, not more
        if held.certify(pick, q) is not None and empty.certify(q, after) is not None:
            return q
    return configs[0]


def _straight_if_free(robot, sc, waypoints, options: MotionOptions, environment, held):
    """The motion timed along the straight joint line from the path's first waypoint to its
    last (the shortest shortcut of the path, the one the smoothing may miss) when the
    kernel certifies that line free of everything, the fruit held if ``held``; None when it
    is not, or when the timed line fails ``time_path``'s checks (coal on the executed motion),
    the path is then timed as planned. Issue 19: half the transfers that the smoothing left
    with a corner had a free straight line, and their corners cost 16 % over it."""
    ends = np.asarray(waypoints)[[0, -1]]
    if len(waypoints) <= 2 or not options.smooth:
        return None
    model = collision_model(robot, sc, environment, held_radius=held)
    if model.certify(ends[0], ends[1]) is None:
        return None
    try:
        return time_path(robot, sc, ends, replace(options, smooth=False),
                         environment=environment, held_radius=held)[0]
    except PlannerInputError as exc:
        if isinstance(exc, (SettingsError, TimeBudgetSpent)):
            raise
        return None


def _with_floors(outcomes, q_start, home, releases, mode, fixed, roll, vlim, alim, lower, upper,
                 *, returned: bool):
    """Each picked fruit with ``lower_bound_s``: the joint-limit floor (``bounds.joint_floor``)
    of the motions it executes, for the configurations the cycle chose (picking and grasp)
    and the best release pose over the box for the same neighbours (docs/cycle.md)."""
    picked = [k for k, o in enumerate(outcomes) if o.picked]
    out = list(outcomes)
    prev = q_start
    for p, k in enumerate(picked):
        f = outcomes[k]
        pick = f.motion(MotionKind.PICKING).goal
        floor = joint_floor(prev, pick, vlim, alim)
        if f.approach is not None:
            floor += 2.0 * joint_floor(f.approach.q_pregrasp, f.approach.q_grasp, vlim, alim)
        nxt = outcomes[picked[p + 1]].motion(MotionKind.PICKING).goal if p + 1 < len(picked) \
            else (home if returned else None)
        if mode == "paper":
            rel = releases[0]
            floor += joint_floor(pick, rel, vlim, alim)
            if f.motion(MotionKind.INITIALIZATION) is not None:
                floor += joint_floor(rel, home, vlim, alim)
            prev = home
        else:
            rel = releases[0] if fixed else \
                best_release(releases, pick, nxt, vlim, alim, lower, upper, "floor", roll)[0]
            floor += joint_floor(pick, rel, vlim, alim)
            if nxt is not None and p + 1 == len(picked):
                floor += joint_floor(rel, home, vlim, alim)
            prev = rel
        out[k] = replace(f, lower_bound_s=float(floor))
    return out


def _frozen(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


__all__ = [
    "DUPLICATE_FRUIT", "MODES", "ORDERS", "CycleMotion", "CyclePresets", "CycleResult", "Fruit",
    "FruitCycle", "FruitStatus", "MotionKind", "as_fruit", "cycle_presets", "duplicate_fruits",
    "plan_cycle", "run_joint_distance", "shortest_order",
]
