"""``POST /plan``: the request a vision or control computer sends and the plan it gets back.

Units everywhere: metres, radians, the robot's base frame. Requests forbid unknown fields (a
typo such as ``"raduis"`` is an error, not a silently ignored option); responses ignore
unknown fields so that an older client keeps reading a newer service.
"""

from __future__ import annotations

import math
from typing import Literal

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from app.core import defaults  # pure Python constants: no numerics in the web process
from app.core.defaults import (  # re-exported by app.models
    DEFAULT_FRUIT_RADIUS,
    MAX_COORDINATE,
    MAX_PRIMITIVES,
    QUATERNION_TOLERANCE,
)
from app.models.common import Coordinate, Direction, Finite, Joints, Radius, Vec3
from app.models.examples import PAPER_TABLE6_EXAMPLE

MAX_TIME_BUDGET_MS = 60_000.0
"""Schema bound of ``planner.time_budget_ms``; the service may cap it lower (settings)."""


REQUEST_CONFIG = ConfigDict(extra="forbid", strict=True)
"""Every request model's: unknown fields are errors (a typo such as ``"raduis"`` never passes
silently), and nothing is coerced (``false`` or ``"0.5"`` is not a number, ``"true"`` not a
boolean, ``2.0`` not an integer: found by the schema fuzzer, tests/reliability/test_fuzz.py)."""


class _Request(BaseModel):
    model_config = REQUEST_CONFIG


class _Response(BaseModel):
    model_config = ConfigDict(extra="ignore")


# -- request -----------------------------------------------------------------------------------


class Sphere(_Request):
    """A canopy sphere of the partial spherical envelope (PSE)."""

    center: Vec3 = Field(description="Centre [x, y, z], metres, robot base frame.")
    radius: Radius = Field(description="Radius, metres, > 0.")


class Segment(_Request):
    """A branch near the fruit: a line segment swept by a sphere (a capsule)."""

    start: Vec3 = Field(description="One end [x, y, z], metres, robot base frame.")
    end: Vec3 = Field(description="The other end [x, y, z], metres, robot base frame.")
    radius: Radius = Field(description="Branch radius, metres, > 0.")


Quaternion = Annotated[list[Finite], Field(min_length=4, max_length=4)]
"""A rotation ``[x, y, z, w]`` (as ``geometry_msgs/Quaternion``); unit within
``QUATERNION_TOLERANCE`` (normalised), else refused."""

HalfExtents = Annotated[list[Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=MAX_COORDINATE)]],
                        Field(min_length=3, max_length=3)]
"""Half the box's size along its own x, y, z, metres, each > 0."""


class Box(_Request):
    """An oriented box: a crate, a post, a trellis frame."""

    center: Vec3 = Field(description="Centre [x, y, z], metres, robot base frame.")
    half_extents: HalfExtents = Field(description="Half-size along the box's own x, y, z, "
                                      "metres, each > 0.")
    quaternion: Quaternion | None = Field(
        default=None, description="Orientation [x, y, z, w] of the box in the base frame, unit "
        f"within {QUATERNION_TOLERANCE:g} (normalised); omitted: axis-aligned.")


class SceneSpec(_Request):
    """The obstacles: spheres for the canopy, segments for branches, boxes for structures.
    The fruit is not one."""

    spheres: list[Sphere] = Field(
        default_factory=list, max_length=MAX_PRIMITIVES, description="Canopy spheres."
    )
    segments: list[Segment] = Field(
        default_factory=list, max_length=MAX_PRIMITIVES, description="Branch segments."
    )
    boxes: list[Box] = Field(
        default_factory=list, max_length=MAX_PRIMITIVES, description="Oriented boxes."
    )

    @model_validator(mode="after")
    def _bounded(self) -> "SceneSpec":
        total = len(self.spheres) + len(self.segments) + len(self.boxes)
        if total > MAX_PRIMITIVES:
            raise PydanticCustomError(
                "too_many_primitives",
                "{total} primitives exceed the maximum of {maximum} (spheres, segments, boxes)",
                {"total": total, "maximum": MAX_PRIMITIVES},
            )
        return self


MAX_ENVIRONMENT_ENTRIES = 64
"""Most entries a request's ``environment`` may hold."""


class EnvironmentEntry(_Request):
    """One body of the robot's fixed surroundings, merged with the robot's own by ``name``.

    A known name replaces the robot's entry, ``enabled: false`` removes it (the mounting plane
    only goes this way, explicitly), a new name adds one. The fields a ``type`` needs: ``plane``:
    ``height`` (m; the half-space below is solid) and ``exempt`` (link capsules standing on
    it); ``box``: ``center``, ``half_extents``, optional ``quaternion`` and ``exempt``;
    ``sphere``: ``center``, ``radius``; ``capsule``: ``a``, ``b``, ``radius``. The robot's own
    entries are in ``robots/<name>.toml`` (``docs/planner.md`` lists the EC63M's).
    """

    name: str = Field(min_length=1, max_length=64, description="The entry's name.")
    type: Literal["plane", "box", "sphere", "capsule"] | None = Field(
        default=None, description="What it is; may be omitted only with enabled: false.")
    enabled: bool = Field(default=True, description="false: remove the robot's entry of this name.")
    height: Coordinate | None = Field(default=None, description="plane: metres, base frame z.")
    exempt: list[Annotated[str, Field(max_length=64)]] | None = Field(
        default=None, max_length=32,
        description="plane, box: link capsules it does not apply to (e.g. base_column).")
    center: Vec3 | None = Field(default=None, description="box, sphere: metres.")
    half_extents: HalfExtents | None = Field(default=None, description="box: metres, each > 0.")
    quaternion: Quaternion | None = Field(default=None, description="box: [x, y, z, w].")
    radius: Radius | None = Field(default=None, description="sphere, capsule: metres, > 0.")
    a: Vec3 | None = Field(default=None, description="capsule: one end, metres.")
    b: Vec3 | None = Field(default=None, description="capsule: the other end, metres.")

    @model_validator(mode="after")
    def _typed(self) -> "EnvironmentEntry":
        if self.enabled and self.type is None:
            raise PydanticCustomError("missing_type", "an enabled entry needs a type")
        return self


Environment = Annotated[
    list[EnvironmentEntry] | None,
    Field(default=None, max_length=MAX_ENVIRONMENT_ENTRIES,
          description="Changes to the robot's fixed surroundings (the mounting plane, the "
          "vehicle, the storage box), merged by name; omitted: the robot's own."),
]


class Fruit(_Request):
    """The fruit to pick; the service finds the picking configuration by inverse kinematics."""

    position: Vec3 = Field(description="Fruit centre [x, y, z], metres, robot base frame.")
    approach: Direction | None = Field(
        default=None,
        description=(
            "Direction the gripper moves into the fruit (any non-zero length). "
            "Omitted: the planner's default approach, from the robot's side."
        ),
    )
    radius: float = Field(
        default=DEFAULT_FRUIT_RADIUS,
        gt=0.0,
        le=defaults.MAX_FRUIT_RADIUS,
        allow_inf_nan=False,
        description=f"Fruit radius, metres, (0, {defaults.MAX_FRUIT_RADIUS:g}].",
    )

    approach_distance: float = Field(
        default=defaults.DEFAULT_APPROACH_DISTANCE,
        ge=0.0,
        le=defaults.MAX_APPROACH_DISTANCE,
        allow_inf_nan=False,
        description="The arm is planned to a pre-grasp pose this far back along the approach, "
        "metres, then moves in a straight line into the fruit (and retreats along it). "
        "0: plan to the grasp configuration directly.",
    )
    stem: Segment | None = Field(
        default=None,
        description="The fruit's own stem: an obstacle like any branch, except that it may "
        "touch the gripper on the straight approach and retreat.",
    )

    @model_validator(mode="after")
    def _approach_nonzero(self) -> "Fruit":
        if self.approach is not None and math.hypot(*self.approach) < 1e-9:
            raise PydanticCustomError("zero_approach", "approach must be a non-zero vector")
        return self


class PlannerOptions(_Request):
    """Optional overrides of the planner's tuned defaults. Omit a field to keep the default."""

    method: Literal["iapf", "apf"] = Field(
        default="iapf",
        description="iapf: the improved APF (Tang et al. 2021); apf: classic APF baseline.",
    )
    time_budget_ms: float | None = Field(
        default=None,
        gt=0.0,
        le=MAX_TIME_BUDGET_MS,
        allow_inf_nan=False,
        description=(
            "Wall-clock budget for inverse kinematics plus the planning loop, milliseconds. "
            "Spent: status not_reached, reason time_budget. Default and cap: service settings."
        ),
    )
    max_iterations: int | None = Field(
        default=None, ge=1, le=100_000,
        description=f"Iteration limit of the field loop (default {defaults.MAX_ITERATIONS}).",
    )
    goal_tolerance_deg: float | None = Field(
        default=None,
        gt=0.0,
        le=10.0,
        allow_inf_nan=False,
        description="Stop when the joint error norm is at most this, degrees "
        f"(default {defaults.GOAL_TOLERANCE_DEG:g}).",
    )
    max_step: float | None = Field(
        default=None,
        gt=0.0,
        le=0.1,
        allow_inf_nan=False,
        description=f"Cap on one step's joint-space norm, radians (default {defaults.MAX_STEP:g}).",
    )
    d_0: float | None = Field(
        default=None,
        gt=0.0,
        le=0.5,
        allow_inf_nan=False,
        description="Obstacle influence distance, metres, surface to surface "
        f"(default {defaults.INFLUENCE_DISTANCE:g}).",
    )
    safety_margin: float | None = Field(
        default=None,
        ge=0.0,
        le=0.05,
        allow_inf_nan=False,
        description="Least clearance a step may leave to any obstacle, metres "
        f"(default {defaults.SAFETY_MARGIN:g}).",
    )
    exact_finish: bool | None = Field(
        default=None,
        description="Finish exactly on the goal when the straight last move is certified free "
        f"(default {str(defaults.EXACT_FINISH).lower()}).",
    )
    fallback: bool | None = Field(
        default=None,
        description="iapf only: when the field stops short of the goal, spend the rest of the "
        "time budget on RRT-Connect on the same collision geometry "
        f"(default {str(defaults.FALLBACK).lower()}). false: the "
        "field alone, as in the paper (for research). Ignored for apf, the baseline.",
    )
    seed: int | None = Field(
        default=None,
        ge=0,
        le=2**63 - 1,
        description="Seed of the escape directions and the IK seeds "
        f"(default {defaults.SEED}): same request, same seed, same path.",
    )


class MotionSpec(_Request):
    """How the validated path is timed for the controller."""

    velocity_scale: float = Field(
        default=defaults.VELOCITY_SCALE, gt=0.0, le=1.0, allow_inf_nan=False,
        description="Fraction (0, 1] of the URDF's joint velocity limits the motion may use.",
    )
    acceleration_scale: float = Field(
        default=defaults.ACCELERATION_SCALE, gt=0.0, le=1.0, allow_inf_nan=False,
        description="Fraction (0, 1] of the robot's joint acceleration limits the motion may use.",
    )
    timing: bool = Field(
        default=defaults.TIMING,
        description="Time the motion (trajectory, retreat). false: the validated waypoints "
        "only, a few ms sooner, for a controller that times them itself.",
    )
    smooth: bool = Field(
        default=defaults.SMOOTH,
        description="Shorten the field's path by certified shortcuts before timing it.",
    )
    sample_dt: float | None = Field(
        default=None, ge=0.001, le=1.0, allow_inf_nan=False,
        description="Also return the executed motion sampled every sample_dt seconds (t, q, "
        "qd, qdd) in diagnostics.samples, for plots; the trajectory's points are what a "
        "controller needs.",
    )


class PlanRequest(_Request):
    """Plan a collision-free joint path from ``start`` to a fruit (or an explicit goal)."""

    model_config = ConfigDict(**REQUEST_CONFIG, json_schema_extra={"examples": [PAPER_TABLE6_EXAMPLE]})

    start: Joints = Field(description="Current joint configuration, radians (6 values). Values "
                          "outside a joint limit by at most the service's clamp_tol_rad "
                          f"(default {defaults.CLAMP_TOL:g} rad, encoder noise) are clamped.")
    fruit: Fruit | None = Field(
        default=None, description="The fruit to pick. Exactly one of fruit and goal."
    )
    goal: Joints | None = Field(
        default=None,
        description="An explicit target configuration, radians, instead of fruit.",
    )
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Obstacles.")
    environment: Environment
    planner: PlannerOptions = Field(default_factory=PlannerOptions, description="Overrides.")
    motion: MotionSpec = Field(default_factory=MotionSpec, description="Timing of the motion.")
    diagnostics: bool = Field(default=False, description="Also return the per-stage figures of "
                              "the planner, the IK solutions and the timing (diagnostics); "
                              "motion.sample_dt implies it.")

    @property
    def wants_diagnostics(self) -> bool:
        """Whether the answer carries ``diagnostics``: asked for, or samples asked for."""
        return self.diagnostics or self.motion.sample_dt is not None

    @model_validator(mode="after")
    def _one_target(self) -> "PlanRequest":
        if (self.fruit is None) == (self.goal is None):
            raise PydanticCustomError(
                "fruit_or_goal", "give exactly one of 'fruit' and 'goal'"
            )
        return self


# -- response ----------------------------------------------------------------------------------


class JointTrajectoryPoint(_Response):
    """One point of a ``trajectory_msgs/JointTrajectoryPoint``, with seconds as a number."""

    positions: list[float] = Field(description="Joint positions, radians, in joint_names' order.")
    velocities: list[float] = Field(description="Joint velocities, rad/s.")
    accelerations: list[float] = Field(description="Joint accelerations, rad/s^2.")
    time_from_start: float = Field(description="Seconds from the trajectory's start (ROS: "
                                   "builtin_interfaces/Duration sec + nanosec).")


class JointTrajectory(_Response):
    """A timed motion as ``trajectory_msgs/JointTrajectory``, ready for a controller.

    Points are strictly increasing in time from 0, at rest (zero velocity and acceleration) at
    the first and the last. Between two points the motion is the quintic polynomial through
    both points' positions, velocities and accelerations (what ROS 2's
    joint_trajectory_controller interpolates when all three are given), and that motion is the
    one the service certified collision-free and within the limits (docs/integration.md)."""

    joint_names: list[str] = Field(description="The controller's joint names (the robot's "
                                   "description maps the URDF's onto them), in order.")
    points: list[JointTrajectoryPoint] = Field(description="At least one point.")


SERVICE_METRICS = ("duration_s", "path_length_rad", "min_clearance_m", "clearance_m",
                   "peak_velocity_ratio", "peak_acceleration_ratio", "goal_error_deg",
                   "planning_time_ms", "worker_time_ms")
"""The response's ``PlanMetrics``: the executed motion and the times an integrator watches."""


class ClearanceByKind(_Response):
    """Least clearance per kind of obstacle, metres; null when nothing of that kind comes
    within 0.1 m (beyond it the kernel does not measure boxes exactly)."""

    scene: float | None = Field(description="To the request's scene (canopy, branches, boxes).")
    environment: float | None = Field(description="To the robot's surroundings: the mounting "
                                      "plane, the vehicle, the storage box.")
    self: float | None = Field(description="Between the arm's own links (and the held fruit).")


class PlanMetrics(_Response):
    """The executed motion (``trajectory``, else the untimed ``waypoints``) and its times.
    A figure that was not measured is null (e.g. every motion figure of a not_reached plan)."""

    duration_s: float | None = Field(description="Seconds of the trajectory, from rest to rest "
                                     "(the retreat not included: its own last time_from_start).")
    path_length_rad: float | None = Field(description="Joint-space length of what is executed, "
                                          "radians.")
    min_clearance_m: float | None = Field(description="Least clearance of what is executed to "
                                          "anything (the least of clearance_m), metres; null "
                                          "when nothing comes within 0.1 m.")
    clearance_m: ClearanceByKind | None = Field(description="The least clearance per kind, "
                                                "metres, where the motion was certified.")
    peak_velocity_ratio: float | None = Field(description="Largest |velocity| / limit over the "
                                              "executed motion (exact; at most 1).")
    peak_acceleration_ratio: float | None = Field(description="Largest |acceleration| / limit.")
    goal_error_deg: float | None = Field(description="Joint-space distance of the motion's end "
                                         "from the goal, degrees (0 with an exact finish).")
    planning_time_ms: float = Field(description="Core planning time: the field, the fallback "
                                    "and its validation (IK and timing apart), ms.")
    worker_time_ms: float | None = Field(default=None, description="Time in the worker for the "
                                         "whole request: scene, IK, plan, timing, conversion, "
                                         "ms (null for the motions of a cycle).")


class ApproachInfo(_Response):
    """The straight approach into the fruit at the end of ``trajectory`` (and the retreat)."""

    direction: list[float] = Field(description="Unit approach direction used (tool z at the grasp).")
    requested_direction: list[float] = Field(description="The direction asked for (or the default).")
    distance_m: float = Field(description="Pre-grasp tool position to fruit centre, metres.")
    q_pregrasp: list[float] = Field(description="Where the transfer ends and the straight "
                                    "approach begins, radians.")
    pregrasp_time_s: float | None = Field(description="trajectory's time_from_start at the "
                                          "pre-grasp pose (the arm is at rest there); null "
                                          "when not timed.")
    line_deviation_m: float = Field(description="Bound on the tool's distance from the line "
                                    "over the executed approach and retreat, metres.")
    candidates_tried: int = Field(description="IK branches and directions tried.")


Reason = Literal[
    "local_minimum", "iteration_limit", "time_budget", "validation_failed", "node_limit"
]


class StageMetrics(_Response):
    """One planning stage's outcome and figures (the field's, or the fallback's)."""

    model_config = ConfigDict(extra="allow")

    status: Literal["reached", "not_reached"] = Field(description="Outcome of this stage.")
    reason: Reason | None = Field(description="Why this stage did not reach; null if it did.")
    planning_time_ms: float = Field(description="Wall time of this stage, ms.")


class PickingInfo(_Response):
    """How the picking configuration was chosen (only for a request with ``fruit``)."""

    chosen: int = Field(description="Index of the planned-to solution among the IK solutions.")
    solutions: int = Field(description="IK solutions found within the joint limits.")
    collision_free: int = Field(description="How many of them are free of the scene.")
    configurations: list[list[float]] = Field(
        description="All IK solutions found, radians (goal = configurations[chosen])."
    )
    fruit_radius: float = Field(description="Fruit radius used, metres.")


class Samples(_Response):
    """The executed motion sampled at a fixed step."""

    t: list[float] = Field(description="Seconds from the start of the motion.")
    q: list[list[float]] = Field(description="Joint positions, radians.")
    qd: list[list[float]] = Field(description="Joint velocities, rad/s.")
    qdd: list[list[float]] = Field(description="Joint accelerations, rad/s^2.")


class TimingDiagnostics(_Response):
    """How the path was timed."""

    method: str = Field(description="toppra_spline (TOPP-RA on a certified spline) or "
                        "stop_and_go (straight segments, at rest at every waypoint).")
    time_scale: float = Field(description="Slow-down applied to keep every limit between "
                              "points (1: none).")
    points: int = Field(description="Points of the trajectory.")
    velocity_limit: list[float] = Field(description="Limits used (scaled), rad/s.")
    acceleration_limit: list[float] = Field(description="Limits used (scaled), rad/s^2.")


class PlanDiagnostics(_Response):
    """What the planner did, for debugging and research (``diagnostics: true``)."""

    model_config = ConfigDict(extra="allow")

    stages: dict[str, StageMetrics] = Field(
        description="Each stage's figures, keyed 'iapf'/'apf' and (when it ran) 'rrt_connect'.")
    iterations: int = Field(description="Iterations of the field loop.")
    lmt_escapes: int = Field(description="Times the temporary force F_t was triggered.")
    loop_time_ms: float = Field(description="Time of the field loop alone, ms.")
    validation_time_ms: float = Field(description="Time of the coal validation of the path, ms.")
    checked_configurations: int = Field(description="Configurations checked with coal.")
    field_joint_error_deg: list[float] = Field(description="Per-joint error where the field "
                                               "itself stopped, degrees (the paper's Table 7).")
    exact_finish: bool = Field(description="The last move went straight onto the goal, certified.")
    ik_time_ms: float = Field(description="IK and the approach line, ms.")
    smoothing_time_ms: float = Field(description="Time of the path smoothing, ms.")
    timing_time_ms: float = Field(description="Time of the parameterisation and its checks, ms.")
    picking: PickingInfo | None = Field(default=None, description="IK solutions (fruit only).")
    timing: TimingDiagnostics | None = Field(default=None, description="Null unless timed.")
    samples: Samples | None = Field(default=None, description="With motion.sample_dt.")


class PlanResponse(_Response):
    """A plan: reached with a certified motion, or not reached with the reason."""

    status: Literal["reached", "not_reached"] = Field(description="Outcome of the plan.")
    reason: Reason | None = Field(description="Why the goal was not reached; null when reached.")
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes of the outcome: "
                                   "1 SUCCESS, else the reason's (docs/integration.md).")
    planner: Literal["iapf", "apf", "iapf+rrt_connect"] = Field(
        description="What produced the path: the field method requested (planner.method) "
        "alone, or the field then the RRT-Connect fallback (when the field stopped short)."
    )
    seed: int = Field(description="Seed used (echo of planner.seed or the default).")
    start: list[float] = Field(description="Start planned from (after clamping), radians.")
    goal: list[float] = Field(description="Where the motion ends, radians: the goal, or for a "
                              "fruit the grasp configuration.")
    waypoints: list[list[float]] = Field(
        description="The certified joint path from start to goal (for a fruit: through the "
        "pre-grasp pose and the straight approach to the grasp), radians; empty unless "
        "reached. The straight joint moves between them are collision-free; trajectory "
        "passes through each. For a controller that times the path itself."
    )
    trajectory: JointTrajectory | None = Field(
        default=None, description="The motion to execute, start to goal on one clock; null "
        "unless reached and timed.")
    retreat: JointTrajectory | None = Field(
        default=None, description="For a fruit: from the grasp back out along the approach, "
        "with the fruit held; run after the gripper closes. Null otherwise.")
    approach: ApproachInfo | None = Field(
        default=None, description="For a fruit with approach_distance > 0: the straight "
        "approach that ends the trajectory.")
    metrics: PlanMetrics
    diagnostics: PlanDiagnostics | None = Field(
        default=None, description="With diagnostics: true in the request.")
