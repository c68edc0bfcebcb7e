"""``POST /v1/fk``, ``/v1/ik``, ``/v1/check``: what the arm's frames are at a configuration,
every IK branch of a fruit or a tool pose, and whether configurations or a path are free.

Units: metres, radians, the robot's base frame; quaternions ``[x, y, z, w]`` (as
``geometry_msgs/Quaternion``). Requests are strict and forbid unknown fields like ``/plan``'s
(``plan.REQUEST_CONFIG``); responses ignore unknown fields. A clearance is coal's signed
distance; one larger than ``NEAR_DISTANCE`` is null ("nothing near"), never a cap.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from app.core import defaults  # pure Python constants: no numerics in the web process
from app.models.common import Joints, Vec3
from app.models.inspect_examples import CHECK_EXAMPLE, FK_EXAMPLE, IK_EXAMPLE
from app.models.plan import (
    REQUEST_CONFIG,
    ClearanceByKind,
    Environment,
    Fruit,
    Quaternion,
    SceneSpec,
)

MAX_CONFIGURATIONS = defaults.MAX_INSPECT_CONFIGURATIONS


class _Request(BaseModel):
    model_config = REQUEST_CONFIG


class _Response(BaseModel):
    model_config = ConfigDict(extra="ignore")


def _exactly_one(model: BaseModel, first: str, second: str) -> None:
    if (getattr(model, first) is None) == (getattr(model, second) is None):
        raise PydanticCustomError(
            f"{first}_or_{second}", "give exactly one of '{first}' and '{second}'",
            {"first": first, "second": second})


Configurations = list[Joints]


# -- shared response parts ---------------------------------------------------------------------


class Pose(_Response):
    """A frame in the base frame."""

    position: list[float] = Field(description="Origin [x, y, z], metres.")
    quaternion: list[float] = Field(description="Orientation [x, y, z, w], unit.")


class ClosestPair(_Response):
    """Two bodies and their clearance, with coal's witness points."""

    link: str = Field(description="The arm's capsule (the URDF's collision name, e.g. gripper), "
                      "or held_fruit.")
    body: str = Field(description="The other body: scene.spheres[i], scene.segments[i], "
                      "scene.boxes[i], a surroundings entry (vehicle_deck), or another capsule.")
    kind: Literal["scene", "environment", "self"] = Field(description="What the other body is.")
    distance_m: float = Field(description="Signed clearance, metres (negative: penetration).")
    point_on_link: list[float] | None = Field(
        description="Witness point on the link, metres, base frame (null where coal gives none: "
        "degenerate shapes).")
    point_on_body: list[float] | None = Field(description="Witness point on the body, metres.")


class State(_Response):
    """One configuration's clearances, metres; null: nothing within ``NEAR_DISTANCE`` (0.2 m)."""

    valid: bool = Field(description="Every scene and surroundings pair keeps more than "
                        "safety_margin, and no two links touch.")
    clearance_m: ClearanceByKind = Field(description="Least clearance per kind, metres.")
    min_clearance_m: float | None = Field(description="Least of clearance_m, metres.")
    links: dict[str, float | None] = Field(
        description="Least clearance of each capsule (by its URDF collision name, and "
        "held_fruit) to anything, metres.")
    closest: ClosestPair | None = Field(description="The closest pair; null: nothing near.")


# -- /v1/fk ------------------------------------------------------------------------------------


class FKRequest(_Request):
    """Forward kinematics of one configuration or many (any finite joint values)."""

    model_config = ConfigDict(**REQUEST_CONFIG, json_schema_extra={"examples": [FK_EXAMPLE]})

    configuration: Joints | None = Field(default=None, description="One configuration, radians. "
                                         "Exactly one of configuration and configurations.")
    configurations: Configurations | None = Field(
        default=None, min_length=1, max_length=MAX_CONFIGURATIONS,
        description=f"Several configurations, radians (1 to {MAX_CONFIGURATIONS}).")

    @model_validator(mode="after")
    def _one(self) -> "FKRequest":
        _exactly_one(self, "configuration", "configurations")
        return self


class LinkFrame(_Response):
    """A link frame (the URDF's <link>) in the base frame."""

    name: str = Field(description="The URDF link name.")
    position: list[float] = Field(description="Origin, metres.")
    quaternion: list[float] = Field(description="Orientation [x, y, z, w].")


class Capsule(_Response):
    """A collision capsule in the base frame: the segment a-b swept by a sphere of radius."""

    name: str = Field(description="The URDF's collision name.")
    link: str = Field(description="The link carrying it.")
    a: list[float] = Field(description="One end of its axis, metres.")
    b: list[float] = Field(description="The other end, metres.")
    radius: float = Field(description="Metres.")


class FKPose(_Response):
    """Where everything is at one configuration."""

    tool: Pose = Field(description="The tool frame (the gripper's centre point, z along the "
                       "approach).")
    links: list[LinkFrame] = Field(description="Every link frame, base to tool.")
    capsules: list[Capsule] = Field(description="Every collision capsule.")


class FKResponse(_Response):
    """One pose per configuration, in the request's order."""

    joint_names: list[str] = Field(description="The URDF's joint names, in configuration order.")
    tool_frame: str = Field(description="The URDF frame of the tool.")
    poses: list[FKPose]


# -- /v1/ik ------------------------------------------------------------------------------------


class ToolPose(_Request):
    """A pose of the tool frame."""

    position: Vec3 = Field(description="Origin [x, y, z], metres, base frame.")
    quaternion: Quaternion = Field(description=f"Orientation [x, y, z, w], unit within "
                                   f"{defaults.QUATERNION_TOLERANCE:g} (normalised).")


class IKRequest(_Request):
    """Every inverse-kinematics branch of a fruit or a tool pose, with its collision status."""

    model_config = ConfigDict(**REQUEST_CONFIG, json_schema_extra={"examples": [IK_EXAMPLE]})

    fruit: Fruit | None = Field(default=None, description="A fruit: the tool at its centre, z "
                                "along its approach (as /plan). Exactly one of fruit and "
                                "tool_pose. Primitives inside its sphere are ignored; its stem "
                                "may touch the gripper; approach_distance is not used.")
    tool_pose: ToolPose | None = Field(default=None, description="A tool pose instead of a fruit.")
    start: Joints | None = Field(default=None, description="Solutions are sorted by joint "
                                 "distance to this configuration and each joint's turn chosen "
                                 "nearest to it; default all zeros.")
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Obstacles.")
    environment: Environment

    @model_validator(mode="after")
    def _one(self) -> "IKRequest":
        _exactly_one(self, "fruit", "tool_pose")
        return self


class IKSolution(State):
    """One IK branch: its configuration and its clearances (margin 0)."""

    configuration: list[float] = Field(description="Radians. Within the limits: each joint's "
                                       "turn nearest start; outside: each in [-pi, pi).")
    within_limits: bool = Field(description="The joint limits hold it.")
    collision_free: bool = Field(description="No contact (the same as valid).")


class IKResponse(_Response):
    """The branches within the joint limits first (nearest start first), then the others."""

    reachable: bool = Field(description="Some branch lies within the joint limits.")
    reason: Literal["no_ik_solution", "goal_in_collision"] | None = Field(
        description="null: a branch within the limits is free; no_ik_solution: none within the "
        "limits; goal_in_collision: every one within the limits touches something.")
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes: SUCCESS 1, "
                                   "NO_IK_SOLUTION -31, GOAL_IN_COLLISION -12.")
    message: str | None = Field(description="Why, when reason is not null.")
    target: Pose = Field(description="The tool pose solved for.")
    solutions: list[IKSolution]


# -- /v1/check ---------------------------------------------------------------------------------


class CheckRequest(_Request):
    """Is a configuration, or a path of straight joint moves, free of the scene, the robot's
    surroundings and itself?"""

    model_config = ConfigDict(**REQUEST_CONFIG, json_schema_extra={"examples": [CHECK_EXAMPLE]})

    configuration: Joints | None = Field(default=None, description="One configuration, radians, "
                                         "within the joint limits. Exactly one of configuration "
                                         "and path.")
    path: Configurations | None = Field(
        default=None, min_length=2, max_length=MAX_CONFIGURATIONS,
        description=f"2 to {MAX_CONFIGURATIONS} configurations, radians: every one and every "
        "straight joint move between consecutive ones is checked.")
    scene: SceneSpec = Field(default_factory=SceneSpec, description="Obstacles.")
    environment: Environment
    safety_margin: float = Field(default=0.0, ge=0.0, le=0.05, allow_inf_nan=False,
                                 description="Least clearance to keep from the scene and the "
                                 "surroundings, metres (0: touching is a contact). The arm's "
                                 "own links must not touch.")
    held_fruit_radius: float | None = Field(
        default=None, gt=0.0, le=defaults.MAX_FRUIT_RADIUS, allow_inf_nan=False,
        description="A fruit of this radius, metres, held at the tool point (checked against "
        "everything but the gripper).")

    @model_validator(mode="after")
    def _one(self) -> "CheckRequest":
        _exactly_one(self, "configuration", "path")
        return self


class Contact(_Response):
    """Where the configuration or the path first stops being free, in path order."""

    configuration_index: int | None = Field(description="The configuration that is in contact "
                                            "(null: inside a move).")
    segment: int | None = Field(description="Inside the move from path[segment] to "
                                "path[segment + 1] (null: at a configuration).")
    t: float | None = Field(description="Where along that move, in [0, 1].")
    configuration: list[float] = Field(description="The configuration in contact, radians.")
    link: str | None = Field(description="The arm's capsule of the pair with the least slack.")
    body: str | None = Field(description="The other body.")
    kind: Literal["scene", "environment", "self"] | None = Field(description="Its kind.")
    distance_m: float | None = Field(description="Their clearance, metres.")
    point_on_link: list[float] | None = Field(description="Witness point on the link, metres.")
    point_on_body: list[float] | None = Field(description="Witness point on the body, metres.")


class CheckResponse(_Response):
    """The verdict and each configuration's clearances."""

    valid: bool = Field(description="Every configuration, and for a path every move, is free.")
    reason: Literal["in_collision", "start_state_in_collision", "not_certified"] | None = Field(
        description="null when valid; start_state_in_collision: the path's first configuration; "
        "in_collision: a configuration or a move (contact says where); not_certified: a move "
        "that could be neither certified free nor found in contact (contact: its least slack).")
    moveit_error_code: int = Field(description="moveit_msgs/MoveItErrorCodes: SUCCESS 1, "
                                   "INVALID_MOTION_PLAN -2 (in_collision), "
                                   "START_STATE_IN_COLLISION -10, FAILURE 99999 (not_certified).")
    message: str | None = Field(description="What touches what, where; null when valid.")
    clearance_m: ClearanceByKind = Field(description="Least clearance per kind over the "
                                         "configurations, metres.")
    min_clearance_m: float | None = Field(description="Least of clearance_m, metres.")
    contact: Contact | None = Field(description="The first contact; null when valid.")
    states: list[State] = Field(description="One per configuration, in order.")


__all__ = [
    "Capsule", "CheckRequest", "CheckResponse", "ClosestPair", "Contact", "FKPose",
    "FKRequest", "FKResponse", "IKRequest", "IKResponse", "IKSolution", "LinkFrame",
    "MAX_CONFIGURATIONS", "Pose", "State", "ToolPose",
]
