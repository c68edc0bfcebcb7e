# Generated from app/models/cycle.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""``POST /plan/cycle``: fruit after fruit, three motions each (the paper's §2.2, Figure 4).

For every fruit: the picking motion from the arm's current configuration to the pre-grasp pose
(then the straight approach into the fruit and the retreat along it), the releasing motion to
the release preset over the storage box, and the initialization motion back to the initial
preset. Fruits still on the tree are obstacles for every motion but their own picking; a
picked fruit leaves the scene (it is in the gripper). A fruit that cannot be reached is
reported with its reason and skipped; the others are still planned.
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
    order: Literal["given", "shortest"] = Field(
        default="given",
        description="given: the fruits' order; shortest: the order that shortens the whole run "
        "in joint space (every fruit's cycle ends on the initial preset, so only the first "
        "choice matters; it is made exactly).",
    )
    presets: CyclePresetsSpec | None = Field(default=None, description="Preset overrides.")
    fruit_obstacles: bool = Field(
        default=True, description="Fruits still on the tree are sphere obstacles (the rule above)."
    )
    planner: PlannerOptions = Field(default_factory=PlannerOptions,
                                    description="Overrides, applied to every motion; the time "
                                    "budget is per motion.")
    motion: MotionSpec = Field(default_factory=MotionSpec, description="Timing of every motion.")
    diagnostics: bool = Field(default=False, description="Also return each motion's planner "
                              "figures (diagnostics).")


class _Response(BaseModel):
    model_config = ConfigDict(extra="ignore")


MotionKind = Literal["picking", "retreat", "releasing", "initialization"]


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
                               "goal_in_collision, a motion's reason); null when picked.")
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes of the fruit's "
                                   "outcome (1 when picked).")
    message: str | None
    failed_motion: MotionKind | None
    start: list[float] = Field(description="The arm's configuration when this fruit's cycle began.")
    approach: ApproachInfo | None = Field(description="The straight approach that ends the "
                                          "picking motion (and that the retreat reverses).")
    steps: list[CycleStep] = Field(description="In execution order: picking, gripper close, "
                                   "retreat, releasing, gripper open, initialization (a "
                                   "skipped fruit: the motions planned until one failed, "
                                   "none of them executed).")
    planning_time_ms: float = Field(description="Sum of the motions' planning times, ms.")
    ik_time_ms: float = Field(description="IK and approach line, ms.")
    motion_time_s: float = Field(description="Seconds of executed motion for this fruit.")


class CycleResponse(_Response):
    """The whole run: one entry per fruit, in the order planned."""

    order: list[int] = Field(description="Fruit indices in the order planned.")
    order_mode: Literal["given", "shortest"]
    picked: list[int]
    skipped: list[int]
    start: list[float]
    end: list[float] = Field(description="Where the arm is after the run (initial if any fruit "
                             "was picked, else start).")
    presets: dict[str, list[float]] = Field(description="The initial and release presets used.")
    fruits: list[CycleFruitResponse]
    planning_time_ms: float = Field(description="Sum of every motion's planning time, ms.")
    ik_time_ms: float
    wall_time_ms: float = Field(description="The whole cycle in the worker (order, IK, plans, "
                                "validation, timing), ms.")
    motion_time_s: float = Field(description="Seconds the arm moves for the picked fruits: what "
                                 "the paper argues dominates planning time.")
    worker_time_ms: float
