"""From a plan to a motion the controller executes: smoothed, timed, and into the fruit.

``plan_motion`` is what one ``/plan`` request runs in a worker: for an explicit goal, the
planner's validated path; for a fruit, the path to the pre-grasp pose followed by the straight
approach into the fruit (``app.core.motion.approach``). Every reached path is then shortened by
certified shortcuts and time-parameterised under the URDF's velocity and the TOML's
acceleration limits (``app.core.motion.timing``), so the waypoints a caller gets come with a time each.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from app.core import defaults
from app.core.collision.environment import Environment
from app.core.defaults import CLAMP_TOL, MAX_APPROACH_DISTANCE
from app.core.errors import PlannerInputError, SettingsError
from app.core.fruit import Fruit, as_fruit
from app.core.model.ik import PickingSolution, picking_configuration
from app.core.motion.approach import ApproachPlan, plan_approach
from app.core.planning.planner import plan
from app.core.result import PlanResult, Reason, Status
from app.core.model.robot import RobotModel
from app.core.collision.scene import Scene
from app.core.settings import PlannerSettings
from app.core.motion.quintic import Quintic
from app.core.motion.timing import (
    MotionChecker,
    TimeBudgetSpent,
    Trajectory,
    kind_minima,
    merge_kinds,
    smooth_path,
    time_parameterize,
)


@dataclass(frozen=True)
class MotionOptions:
    """How a reached path becomes a motion. Scales are fractions of the robot's limits."""

    velocity_scale: float = defaults.VELOCITY_SCALE
    """Fraction (0, 1] of the URDF's joint velocity limits the motion may use."""
    acceleration_scale: float = defaults.ACCELERATION_SCALE
    """Fraction (0, 1] of ``robots/<name>.toml``'s acceleration limits the motion may use."""
    timing: bool = defaults.TIMING
    """Time-parameterise reached paths (``trajectory``); False saves its ~5-10 ms for a
    caller that times the waypoints itself."""
    smooth: bool = defaults.SMOOTH
    """Shorten the field's path by certified shortcuts before timing it (its small zig-zags
    would otherwise make the motion slow: 35 s instead of 2 s on one canopy)."""
    approach_distance: float = defaults.DEFAULT_APPROACH_DISTANCE
    """For a fruit whose own ``approach_distance`` is None: plan to a pre-grasp pose this far
    back along the approach (metres), then move straight into the fruit. 0: plan to the grasp
    configuration directly."""
    max_duration_s: float = defaults.MAX_MOTION_DURATION_S
    """Longest a timed motion may last, seconds; longer at these scales is refused
    (``MotionTooSlowError``, 422 ``motion_too_slow``)."""

    def __post_init__(self) -> None:
        for name in ("velocity_scale", "acceleration_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= 1.0):
                raise SettingsError(f"must be in (0, 1], got {v!r}", field=f"motion.{name}")
        d = self.approach_distance
        if not (math.isfinite(d) and 0.0 <= d <= MAX_APPROACH_DISTANCE):
            raise SettingsError(f"must be in [0, {MAX_APPROACH_DISTANCE}] m, got {d!r}",
                                field="fruit.approach_distance")


@dataclass(frozen=True)
class Motion:
    """A planned motion: the planner's result and, when reached, its timed trajectory.

    ``trajectory.waypoints`` (a subset of ``result.waypoints`` after smoothing) is what the
    arm passes through, with ``trajectory.times``; ``approach`` (fruit requests with an
    approach distance) is the straight move into the fruit that follows, and its retreat.
    """

    result: PlanResult
    trajectory: Trajectory | None
    approach: ApproachPlan | None = None
    picking: PickingSolution | None = None
    ik_time_ms: float = 0.0
    smoothing_time_ms: float = 0.0
    timing_time_ms: float = 0.0
    clearance_by_kind: dict | None = None
    """m per kind (``scene``, ``environment``, ``self``) of what is executed: the timed motion
    at its certified configurations (the approach's, allowed contacts excepted, included), or
    the untimed path at its waypoints (None: not reached)."""

    @property
    def reached(self) -> bool:
        return self.result.reached

    @property
    def executed(self) -> Quintic | None:
        """The motion the controller runs, start to goal on one clock: the transfer, then (for
        a fruit with an approach) the straight approach into the fruit; both certified, joined
        at the pre-grasp pose where both are at rest. None unless reached and timed."""
        if self.trajectory is None:
            return None
        if self.approach is None:
            return self.trajectory.executed
        return self.trajectory.executed.then(self.approach.approach.executed)

    @property
    def retreat(self) -> Quintic | None:
        """The retreat from the grasp, run after the gripper closes (None without approach)."""
        if self.trajectory is None or self.approach is None:
            return None
        return self.approach.retreat.executed

    @property
    def path(self) -> np.ndarray:
        """(W, n) the certified joint path the motion follows, start to goal: the transfer's
        waypoints, then the approach line's (empty unless reached)."""
        wp = self.result.waypoints if self.trajectory is None else self.trajectory.waypoints
        if len(wp) == 0 or self.approach is None:
            return np.asarray(wp)
        return np.vstack([wp, self.approach.approach_path[1:]])

    @property
    def duration_s(self) -> float:
        """Seconds of the executed motion, the approach included (0 if not reached)."""
        executed = self.executed
        return 0.0 if executed is None else executed.duration


def time_path(robot: RobotModel, scene: Scene, waypoints: np.ndarray,
              options: MotionOptions, *, environment: Environment | None = None,
              held_radius: float | None = None) -> tuple[Trajectory, float, float]:
    """``(trajectory, smoothing_ms, timing_ms)`` of a certified path, at rest at both ends.

    The smoothing and the timing judge motions in one model of the arm, its surroundings
    (``environment``, default the robot's) and the scene, a fruit held at the tool with
    ``held_radius``; coal checks the timed motion that is returned (``time_parameterize``).
    Raises ``PlannerInputError`` (field ``waypoints``) if no timed motion passes, and its
    subclass ``TimeBudgetSpent`` once the job's budget (``app.core.clock``) is spent: both
    stages read the clock, so a spent budget is never answered late.

    One ``MotionChecker`` judges both stages; its coal checker (built once, from the
    obstacles near the timed motion: ``MotionChecker.coal_near``) checks what is executed."""
    t0 = time.perf_counter()
    checker = MotionChecker(robot, scene, environment=environment, held_radius=held_radius,
                            influence=0.06)
    # as the planner did: ends clear of the arm itself but within its self margin can be left
    checker.model.leave_self_margin((waypoints[0], waypoints[-1]))
    path = smooth_path(robot, checker, waypoints, budget=True) if options.smooth else waypoints
    t1 = time.perf_counter()
    traj = time_parameterize(robot, path, checker=checker, velocity_scale=options.velocity_scale,
                             acceleration_scale=options.acceleration_scale,
                             max_duration=options.max_duration_s, budget=True)
    t2 = time.perf_counter()
    return traj, (t1 - t0) * 1e3, (t2 - t1) * 1e3


def plan_motion(
    robot: RobotModel,
    scene: Scene,
    start,
    *,
    goal=None,
    fruit: Fruit | None = None,
    settings: PlannerSettings | None = None,
    options: MotionOptions | None = None,
    clamp_tol: float = CLAMP_TOL,
    seed: int = 0,
    environment: Environment | None = None,
) -> Motion:
    """Plan from ``start`` to ``goal`` (radians) or to ``fruit``, and time the result.

    Every stage judges the whole robot: the scene, its surroundings (``environment``, default
    the robot's; a request's entries merged by the caller) and its own links. With timing on,
    coal checks the timed motion (what the controller executes) instead of the planner's path.

    For a fruit with an approach distance > 0 (its own, else ``options.approach_distance``)
    the planner goes to the pre-grasp configuration of ``plan_approach`` (which tries every
    IK branch and tilted approach directions before the fruit is reported unreachable); with 0
    it goes to the nearest collision-free IK solution (``picking_configuration``). A fruit's
    ``stem`` joins the scene as a branch that only the gripper's straight approach and retreat
    may touch. ``fruit`` may be anything ``as_fruit`` takes. Raises the core's input errors.
    """
    options = options or MotionOptions()
    settings = settings or PlannerSettings()
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    approach = picking = None
    ik_ms = 0.0
    if fruit is not None:
        fruit = as_fruit(fruit)
        allowed: tuple[int, ...] = ()
        if fruit.stem is not None:
            scene = scene.with_segment(fruit.stem)
            allowed = (len(scene) - 1,)  # segments come after the spheres: the stem is last
        distance = options.approach_distance if fruit.approach_distance is None \
            else fruit.approach_distance
        t_ik = time.perf_counter()
        if distance > 0.0:
            approach = plan_approach(
                robot, scene, fruit.position, fruit.approach, q_start,
                allowed=allowed, distance=distance,
                fruit_radius=fruit.radius, velocity_scale=options.velocity_scale,
                acceleration_scale=options.acceleration_scale, environment=environment,
                max_duration=options.max_duration_s,
            )
            goal = approach.q_pregrasp
        else:
            picking = picking_configuration(robot, scene, fruit.position, fruit.approach,
                                            start=q_start, fruit_radius=fruit.radius, seed=seed,
                                            environment=environment)
            goal = picking.goal
        ik_ms = (time.perf_counter() - t_ik) * 1e3
        left = settings.time_budget_s - ik_ms / 1e3
        if left <= 0.0:
            left = 1e-3  # the planner then answers time_budget at once
        settings = replace(settings, time_budget_s=left)
    result = plan(robot, scene, q_start, goal, settings, clamp_tol=clamp_tol,
                  environment=environment, validate=not options.timing)
    if not result.reached:
        return Motion(result, None, approach, picking, ik_ms)
    if not options.timing:
        checker = MotionChecker(robot, scene, environment=environment, influence=0.06)
        kinds = kind_minima(checker, result.waypoints)
        return Motion(result, None, approach, picking, ik_ms, clearance_by_kind=kinds)
    try:
        traj, smooth_ms, timing_ms = time_path(robot, scene, result.waypoints, options,
                                               environment=environment)
    except TimeBudgetSpent:
        # the planner's own outcome when the budget runs out: nothing late is returned
        spent = replace(result, status=Status.NOT_REACHED, reason=Reason.TIME_BUDGET,
                        waypoints=np.zeros((0, robot.nq)))
        return Motion(spent, None, approach, picking, ik_ms)
    except PlannerInputError as exc:
        if isinstance(exc, SettingsError):
            raise
        # no timed motion passed coal's check: never returned as reached
        failed = replace(result, status=Status.NOT_REACHED, reason=Reason.VALIDATION_FAILED,
                         waypoints=np.zeros((0, robot.nq)))
        return Motion(failed, None, approach, picking, ik_ms)
    metrics = replace(result.metrics, min_clearance_m=float(traj.min_clearance))
    kinds = merge_kinds(traj.clearance_by_kind,
                        None if approach is None else approach.approach.clearance_by_kind)
    return Motion(replace(result, metrics=metrics), traj, approach, picking, ik_ms, smooth_ms,
                  timing_ms, kinds)
