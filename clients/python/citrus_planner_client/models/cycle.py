# Generated from app/models/cycle.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""``POST /plan/cycle``: fruit after fruit, pick and release over the box (docs/cycle.md).

For every fruit: the picking motion from where the arm is to the pre-grasp pose (then the
straight approach into the fruit and the retreat along it) and the releasing motion to a
release pose over the storage box's opening chosen for this fruit; after the last fruit, one
motion back to the waiting pose (``mode: "direct"``, the default). ``mode: "paper"`` plans the
paper's three motions per fruit (§2.2, Figure 4: releasing to the release preset,
initialization back to the waiting pose every time), as its Table 8 does. The waiting pose is
the initial preset when it is clear of the tree, else the nearest clear configuration found.
Fruits still on the tree are obstacles for every motion but their own picking; a picked fruit
leaves the scene (it is in the gripper). A fruit that cannot be reached is reported with its
reason and skipped; the others are still planned.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from citrus_planner_client.models.common import Joints
from citrus_planner_client.models.examples import CYCLE_EXAMPLE
from citrus_planner_client.models.plan import (
    Environment,
    REQUEST_CONFIG,
    ApproachInfo,
    Fruit,
    JointTrajectory,
    MotionSpec,
    PlanDiagnostics,
    PlanMetrics,
    PlannerOptions,
    Reason,
    SceneSpec,
)

MAX_CYCLE_TIME_BUDGET_MS = 600_000.0
"""Schema bound of ``total_time_budget_ms``; the service caps it lower (settings)."""


class CyclePresetsSpec(BaseModel):
    """Overrides of the robot's presets (robots/ec63m.toml), radians."""

    model_config = REQUEST_CONFIG

    initial: Joints | None = Field(default=None, description="Where the arm waits for the next fruit.")
    release: Joints | None = Field(default=None, description="Over the storage box.")


class CycleRequest(BaseModel):
    """Plan the picking cycle of one fruit or several."""

    model_config = ConfigDict(**REQUEST_CONFIG, json_schema_extra={"examples": [CYCLE_EXAMPLE]})

    start: Joints = Field(description="Current joint configuration, radians (6 values).")
    scene: SceneSpec = Field(default_factory=SceneSpec, description="The tree, without the fruits.")
    environment: Environment
    fruits: list[Fruit] = Field(min_length=1,
                                description="The fruits to pick, at most the service's "
                                "max_fruits (CITRUS_MAX_FRUITS). A stem given with a fruit is "
                                "an obstacle throughout the cycle (unlike /plan, it may not "
                                "touch the gripper on the approach).")
    order: Literal["given", "shortest", "fastest"] = Field(
        default="given",
        description="given: the fruits' order; shortest: the order that shortens the whole run "
        "in straight-line joint distance; fastest: the order whose moves between fruits (over "
        "the box) take least time at the joint limits along straight joint lines. Exact up to "
        "10 fruits (paper mode: only the first fruit matters, every cycle ending on the "
        "waiting pose).",
    )
    mode: Literal["direct", "paper"] = Field(
        default="direct",
        description="direct: after a release the arm goes straight to the next fruit, and back "
        "to the waiting pose only at the end, each fruit released over the box where its moves "
        "are quickest; paper: the paper's three motions per fruit (picking, releasing to the "
        "release preset, initialization to the waiting pose), as its Table 8.",
    )
    presets: CyclePresetsSpec | None = Field(
        default=None, description="Preset overrides. A release preset given is the only "
        "release pose (no choice over the box).")
    fruit_obstacles: bool = Field(
        default=True, description="Fruits still on the tree are sphere obstacles (the rule above)."
    )
    planner: PlannerOptions = Field(default_factory=PlannerOptions,
                                    description="Overrides, applied to every motion; the time "
                                    "budget is per motion.")
    motion: MotionSpec = Field(default_factory=MotionSpec, description="Timing of every motion.")
    diagnostics: bool = Field(default=False, description="Also return each motion's planner "
                              "figures (diagnostics).")
    # issue 15: the whole cycle's budget, beside the per-motion planner.time_budget_ms
    total_time_budget_ms: float | None = Field(
        default=None, gt=0.0, le=MAX_CYCLE_TIME_BUDGET_MS, allow_inf_nan=False,
        description="Wall-clock budget of the whole cycle, milliseconds: its IK, plans and "
        "timing all spend it; fruits whose turn comes after it are skipped with reason "
        "time_budget. Default and cap: service settings (CITRUS_CYCLE_TIME_BUDGET_MS, "
        "CITRUS_MAX_CYCLE_TIME_BUDGET_MS).",
    )


class _Response(BaseModel):
    model_config = ConfigDict(extra="ignore")


MotionKind = Literal["picking", "retreat", "releasing", "initialization"]


class PoseCheck(_Response):
    """A preset as the cycle used it: itself when clear, else the nearest clear configuration."""

    configuration: list[float] = Field(description="What the cycle used, radians.")
    preset: list[float] = Field(description="The preset asked for, radians.")
    source: Literal["preset", "nearest_clear"] = Field(
        description="preset: it was clear; nearest_clear: it touched the tree, a fruit or the "
        "robot's surroundings, and this is the nearest clear configuration found.")
    distance_rad: float = Field(description="Joint distance from the preset (Euclidean), rad.")
    clearance_m: float | None = Field(description="Clearance of the configuration used, m.")
    contact: str | None = Field(default=None, description="What the preset touched, if it did.")


class CycleMotionStep(_Response):
    """A motion of the cycle, in execution order, with the metrics of ``/plan``."""

    type: Literal["motion"] = "motion"
    kind: MotionKind = Field(description="picking (to the pre-grasp pose and straight into "
                             "the fruit, one clock), retreat (back out with the fruit held), "
                             "releasing (to the release preset over the box), initialization "
                             "(back to the initial preset).")
    status: Literal["reached", "not_reached"]
    reason: Reason | None
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes of the outcome.")
    planner: str = Field(description="What produced the path (iapf, iapf+rrt_connect, apf, "
                         "or line for the straight retreat).")
    start: list[float] = Field(description="Radians.")
    goal: list[float] = Field(description="Radians.")
    waypoints: list[list[float]] = Field(description="The certified joint path, radians; empty "
                                         "unless reached.")
    trajectory: JointTrajectory | None = Field(description="The motion to execute; null unless "
                                               "reached and timed.")
    metrics: PlanMetrics
    diagnostics: PlanDiagnostics | None = None


class GripperStep(_Response):
    """A gripper action between two motions: ``close`` at the grasp, ``open`` over the box."""

    type: Literal["gripper"] = "gripper"
    action: Literal["close", "open"]


CycleStep = Annotated[CycleMotionStep | GripperStep, Field(discriminator="type")]


class CycleFruitResponse(_Response):
    """What happened to one fruit."""

    index: int = Field(description="The fruit's index in the request's fruits.")
    status: Literal["picked", "skipped"]
    reason: str | None = Field(description="Why it was skipped (fruit_unreachable, "
                               "goal_in_collision, a motion's reason; duplicate_fruit: an "
                               "earlier fruit given again; time_budget also when the cycle's "
                               "total budget ran out before its turn); null when picked.")
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes of the fruit's "
                                   "outcome (1 when picked).")
    message: str | None
    failed_motion: MotionKind | None
    start: list[float] = Field(description="The arm's configuration when this fruit's cycle began.")
    approach: ApproachInfo | None = Field(description="The straight approach that ends the "
                                          "picking motion (and that the retreat reverses).")
    steps: list[CycleStep] = Field(description="In execution order: picking, gripper close, "
                                   "retreat, releasing, gripper open, then initialization "
                                   "(paper mode: every fruit; direct mode: the last fruit "
                                   "picked, the return to the waiting pose). A skipped "
                                   "fruit: the motions planned until one failed, none of "
                                   "them executed.")
    release: list[float] | None = Field(default=None, description="Where the fruit was let "
                                        "go over the box, radians; null when skipped.")
    planning_time_ms: float = Field(description="Sum of the motions' planning times, ms.")
    ik_time_ms: float = Field(description="IK and approach line, ms.")
    motion_time_s: float = Field(description="Seconds of executed motion for this fruit.")
    lower_bound_s: float = Field(default=0.0, description="The least time the joint limits "
                                 "allow for the same motions (each motion's slowest joint at "
                                 "its speed and acceleration limits, from rest to rest; "
                                 "docs/cycle.md); 0 when skipped.")


class CycleResponse(_Response):
    """The whole run: one entry per fruit, in the order planned."""

    order: list[int] = Field(description="Fruit indices in the order planned.")
    order_mode: Literal["given", "shortest", "fastest"]
    mode: Literal["direct", "paper"] = "direct"
    picked: list[int]
    skipped: list[int]
    start: list[float]
    end: list[float] = Field(description="Where the arm is after the run: the waiting pose if "
                             "any fruit was picked, else start (direct mode: the last release "
                             "pose if the return did not reach, return_reason says why).")
    presets: dict[str, list[float]] = Field(description="The initial and release presets asked "
                                            "for (the robot's, with the request's overrides).")
    waiting: PoseCheck | None = Field(default=None, description="The waiting pose used.")
    release_preset: PoseCheck | None = Field(default=None, description="The release preset's "
                                             "check with the largest fruit held.")
    return_reason: str | None = Field(default=None, description="Direct mode: why the final "
                                      "return to the waiting pose did not reach; null otherwise.")
    fruits: list[CycleFruitResponse]
    planning_time_ms: float = Field(description="Sum of every motion's planning time, ms.")
    ik_time_ms: float
    wall_time_ms: float = Field(description="The whole cycle in the worker (order, IK, plans, "
                                "validation, timing), ms.")
    motion_time_s: float = Field(description="Seconds the arm moves for the picked fruits: what "
                                 "the paper argues dominates planning time.")
    lower_bound_s: float = Field(default=0.0, description="The joint limits' floor for the "
                                 "same fruits and box, seconds: motion_time_s can approach, "
                                 "never beat it (docs/cycle.md).")
    seconds_per_fruit: float | None = Field(default=None, description="motion_time_s per "
                                            "picked fruit; null when none.")
    lower_bound_per_fruit_s: float | None = Field(default=None, description="lower_bound_s "
                                                  "per picked fruit; null when none.")
    fruits_per_hour: float | None = Field(default=None, description="Picked fruits per hour "
                                          "of executed arm motion (3600 x picked / "
                                          "motion_time_s); null when none.")
    worker_time_ms: float
