# Generated from app/models/plan.py by clients/python/sync_models.py: edit the service's schema, then run it.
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

from citrus_planner_client.models import _defaults as defaults  # pure Python constants: no numerics in the web process
from citrus_planner_client.models._defaults import (  # re-exported by citrus_planner_client.models
    DEFAULT_FRUIT_RADIUS,
    MAX_COORDINATE,
    MAX_PRIMITIVES,
    QUATERNION_TOLERANCE,
)
from citrus_planner_client.models.common import Coordinate, Direction, Finite, Joints, Radius, Vec3
from citrus_planner_client.models.examples import PAPER_TABLE6_EXAMPLE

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
        description="Time the motion (times, trajectory). false: the validated waypoints only, "
        "~5-10 ms sooner, for a controller that times them itself.",
    )
    smooth: bool = Field(
        default=defaults.SMOOTH,
        description="Shorten the field's path by certified shortcuts before timing it.",
    )
    include_derivatives: bool = Field(
        default=False,
        description="Also return joint velocities and accelerations at every waypoint.",
    )
    sample_dt: float | None = Field(
        default=None, ge=0.001, le=1.0, allow_inf_nan=False,
        description="Also return the motion sampled every sample_dt seconds (t, q, qd, qdd): "
        "between waypoints the motion is a spline, not a straight line.",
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

    @model_validator(mode="after")
    def _one_target(self) -> "PlanRequest":
        if (self.fruit is None) == (self.goal is None):
            raise PydanticCustomError(
                "fruit_or_goal", "give exactly one of 'fruit' and 'goal'"
            )
        return self


# -- response ----------------------------------------------------------------------------------


SERVICE_METRICS = ("worker_time_ms", "motion_duration_s", "smoothing_time_ms", "timing_time_ms",
                   "clearance_m")
"""What the response's ``PlanMetrics`` adds to the core's (``app.core.result.PlanMetrics``,
whose fields it carries one for one): the worker's own time and the timed motion's figures,
filled in by ``app.api.convert``. ``tests/api/test_health.py`` holds the two to exactly this."""


class ClearanceByKind(_Response):
    """Least clearance per kind of obstacle, metres; null when none of that kind is near."""

    scene: float | None = Field(description="To the request's scene (canopy, branches, boxes).")
    environment: float | None = Field(description="To the robot's surroundings: the mounting "
                                      "plane, the vehicle, the storage box.")
    self: float | None = Field(description="Between the arm's own links (and the held fruit).")


class PlanMetrics(_Response):
    """Numbers of one plan: the core's ``PlanMetrics`` field for field, plus ``SERVICE_METRICS``."""

    iterations: int = Field(description="Iterations of the field loop.")
    planning_time_ms: float = Field(
        description="Core time until a validated path was in hand (loop, exact finish, validation)."
    )
    loop_time_ms: float = Field(description="Time of the field loop alone, ms.")
    validation_time_ms: float = Field(description="Time of the coal validation, ms.")
    joint_error_deg: list[float] = Field(
        description="Per-joint error of the last waypoint against the goal, degrees."
    )
    total_error_deg: float = Field(description="Euclidean norm of joint_error_deg, degrees.")
    field_joint_error_deg: list[float] = Field(
        description="Per-joint error where the field itself stopped, degrees."
    )
    field_total_error_deg: float = Field(description="Norm of field_joint_error_deg, degrees.")
    exact_finish: bool = Field(description="The last move went straight onto the goal, certified.")
    min_clearance_m: float | None = Field(
        description="Smallest link-obstacle clearance along the path, metres; null when no "
        "obstacle is within the arm's reach."
    )
    path_length_rad: float = Field(description="Joint-space length of the path, radians.")
    lmt_escapes: int = Field(description="Times the temporary force F_t was triggered.")
    checked_configurations: int = Field(description="Configurations checked with coal.")
    worker_time_ms: float | None = Field(
        default=None,
        description="Time in the worker for the whole request: scene, IK, plan, timing, "
        "conversion, ms (null for the motions of a cycle: see the cycle's own).",
    )
    motion_duration_s: float | None = Field(
        default=None,
        description="Seconds the arm takes for the returned waypoints (the transfer), at rest at "
        "both ends; the approach's duration is in approach.duration_s. Null unless reached.",
    )
    smoothing_time_ms: float = Field(default=0.0, description="Time of the path smoothing, ms.")
    timing_time_ms: float = Field(default=0.0, description="Time of the parameterisation, ms.")
    clearance_m: ClearanceByKind | None = Field(
        default=None,
        description="Least clearance of what is executed, per kind, metres: the timed motion at "
        "the configurations where it was certified (the untimed path at its waypoints). Null "
        "unless reached.",
    )


class PickingInfo(_Response):
    """How the picking configuration was chosen (only for a request with ``fruit``)."""

    chosen: int = Field(description="Index of the planned-to solution among the IK solutions.")
    solutions: int = Field(description="IK solutions found within the joint limits.")
    collision_free: int = Field(description="How many of them are free of the scene.")
    configurations: list[list[float]] = Field(
        description="All IK solutions found, radians (goal = configurations[chosen])."
    )
    fruit_radius: float = Field(description="Fruit radius used, metres.")
    ik_time_ms: float = Field(description="Time of the inverse kinematics, ms.")


class Samples(_Response):
    """The motion sampled at a fixed step."""

    t: list[float] = Field(description="Seconds from the start of the motion.")
    q: list[list[float]] = Field(description="Joint positions, radians.")
    qd: list[list[float]] = Field(description="Joint velocities, rad/s.")
    qdd: list[list[float]] = Field(description="Joint accelerations, rad/s^2.")


class TrajectoryInfo(_Response):
    """How the waypoints were timed: within the limits, at rest at both ends."""

    duration_s: float = Field(description="Duration of the motion, seconds.")
    method: str = Field(description="toppra_spline (TOPP-RA on a certified spline) or "
                        "stop_and_go (straight segments, at rest at every waypoint).")
    time_scale: float = Field(description="Slow-down applied after TOPP-RA to keep every "
                              "limit between grid points (1: none).")
    peak_velocity_ratio: float = Field(description="Largest |velocity| / limit over the motion.")
    peak_acceleration_ratio: float = Field(description="Largest |acceleration| / limit.")
    velocity_limit: list[float] = Field(description="Limits used (scaled), rad/s.")
    acceleration_limit: list[float] = Field(description="Limits used (scaled), rad/s^2.")
    velocities: list[list[float]] | None = Field(default=None, description="At each waypoint, rad/s.")
    accelerations: list[list[float]] | None = Field(default=None, description="At each waypoint, rad/s^2.")
    samples: Samples | None = Field(default=None, description="With motion.sample_dt.")


class TimedPath(_Response):
    """A straight move of the tool: joint waypoints and their times."""

    waypoints: list[list[float]] = Field(description="Joint waypoints, radians.")
    times: list[float] = Field(description="Seconds from the start of this move, one per waypoint.")
    duration_s: float = Field(description="Duration, seconds (from rest to rest).")


class ApproachInfo(_Response):
    """The straight approach into the fruit that follows the waypoints, and the retreat."""

    direction: list[float] = Field(description="Unit approach direction used (tool z at the grasp).")
    requested_direction: list[float] = Field(description="The direction asked for (or the default).")
    distance_m: float = Field(description="Pre-grasp tool position to fruit centre, metres.")
    q_pregrasp: list[float] = Field(description="Where the waypoints end, radians.")
    q_grasp: list[float] = Field(description="The picking configuration at the fruit, radians.")
    approach: TimedPath = Field(description="Pre-grasp to grasp, the tool on a straight line.")
    retreat: TimedPath = Field(description="Grasp back to pre-grasp along the same line.")
    line_deviation_m: float = Field(description="Bound on the tool's distance from the line.")
    min_clearance_m: float | None = Field(description="Least clearance on the straight parts, "
                                          "allowed contacts (fruit, stem) excepted, metres.")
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


class PlanResponse(_Response):
    """A plan: reached with validated waypoints, or not reached with the reason."""

    status: Literal["reached", "not_reached"] = Field(description="Outcome of the plan.")
    reason: Reason | None = Field(description="Why the goal was not reached; null when reached.")
    method: Literal["iapf", "apf"] = Field(description="The field method requested.")
    planner: Literal["iapf", "apf", "iapf+rrt_connect"] = Field(
        description="What produced the path: the field alone, or the field then the "
        "RRT-Connect fallback (when the field stopped short)."
    )
    stages: dict[str, StageMetrics] = Field(
        description="Each stage's figures, keyed 'iapf'/'apf' and (when it ran) 'rrt_connect'; "
        "the field's carry the metrics above for that stage alone, the fallback's its search, "
        "shortcut and validation times, tree nodes and path lengths."
    )
    seed: int = Field(description="Seed used (echo of planner.seed or the default).")
    start: list[float] = Field(description="Start planned from (after clamping), radians.")
    goal: list[float] = Field(description="The configuration the waypoints end at, radians: the "
                              "goal, or for a fruit the picking (or, with an approach, the "
                              "pre-grasp) configuration.")
    waypoints: list[list[float]] = Field(
        description="Joint waypoints from start to goal, radians; empty unless reached. The "
        "timed motion passes through each (a spline between them, certified collision-free "
        "with coal, within 0.05 rad of the validated straight path)."
    )
    times: list[float] | None = Field(
        default=None,
        description="Seconds from the start of the motion, one per waypoint; null unless reached.",
    )
    trajectory: TrajectoryInfo | None = Field(default=None, description="Timing details.")
    approach: ApproachInfo | None = Field(
        default=None, description="For a fruit with approach_distance > 0: the straight approach "
        "from the waypoints' end into the fruit, and the retreat."
    )
    metrics: PlanMetrics
    picking: PickingInfo | None = Field(
        default=None, description="IK details when the request gave a fruit; null for a goal."
    )
