# Generated from app/models/moveit.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""``moveit_msgs/MoveItErrorCodes``: the numeric code beside every ``reason`` the service gives.

A ROS integrator maps our answers onto MoveIt's with this one table: every refusal (an error
body's items and its top level) and every planning outcome (``reached``, or ``not_reached``
with its reason) carries ``moveit_error_code``. The values are MoveIt's own
(``moveit_msgs/msg/MoveItErrorCodes.msg``); ``docs/integration.md`` lists the table.
"""

from __future__ import annotations

SUCCESS = 1
FAILURE = 99999
PLANNING_FAILED = -1
INVALID_MOTION_PLAN = -2
TIMED_OUT = -6
START_STATE_IN_COLLISION = -10
GOAL_IN_COLLISION = -12
INVALID_GOAL_CONSTRAINTS = -16
INVALID_ROBOT_STATE = -17
COMMUNICATION_FAILURE = -25
START_STATE_INVALID = -26
GOAL_STATE_INVALID = -27
CRASH = -29
ABORT = -30
NO_IK_SOLUTION = -31

NAMES = {
    SUCCESS: "SUCCESS", FAILURE: "FAILURE", PLANNING_FAILED: "PLANNING_FAILED",
    INVALID_MOTION_PLAN: "INVALID_MOTION_PLAN", TIMED_OUT: "TIMED_OUT",
    START_STATE_IN_COLLISION: "START_STATE_IN_COLLISION", GOAL_IN_COLLISION: "GOAL_IN_COLLISION",
    INVALID_GOAL_CONSTRAINTS: "INVALID_GOAL_CONSTRAINTS", INVALID_ROBOT_STATE: "INVALID_ROBOT_STATE",
    COMMUNICATION_FAILURE: "COMMUNICATION_FAILURE", START_STATE_INVALID: "START_STATE_INVALID",
    GOAL_STATE_INVALID: "GOAL_STATE_INVALID", CRASH: "CRASH", ABORT: "ABORT",
    NO_IK_SOLUTION: "NO_IK_SOLUTION",
}
"""Each code's name in ``MoveItErrorCodes.msg``."""

BY_REASON: dict[str | None, int] = {
    None: SUCCESS,  # reached
    # a plan that ended short (200 not_reached), and a cycle's skipped fruit
    "local_minimum": PLANNING_FAILED,
    "iteration_limit": PLANNING_FAILED,
    "node_limit": PLANNING_FAILED,
    "time_budget": TIMED_OUT,
    "validation_failed": INVALID_MOTION_PLAN,
    # refusals (4xx, 5xx)
    "start_in_collision": START_STATE_IN_COLLISION,
    "goal_in_collision": GOAL_IN_COLLISION,
    "fruit_unreachable": NO_IK_SOLUTION,
    "joint_limits": INVALID_ROBOT_STATE,
    "non_finite": INVALID_ROBOT_STATE,
    "wrong_shape": INVALID_ROBOT_STATE,
    "invalid_geometry": INVALID_GOAL_CONSTRAINTS,
    "invalid_settings": FAILURE,
    "invalid_request": FAILURE,
    "motion_too_slow": INVALID_MOTION_PLAN,
    "response_too_large": FAILURE,
    "body_too_large": FAILURE,
    "unauthorized": FAILURE,
    "not_found": FAILURE,
    "method_not_allowed": FAILURE,
    "queue_full": ABORT,
    "queue_timeout": TIMED_OUT,
    "unavailable": COMMUNICATION_FAILURE,
    "worker_died": CRASH,
    "worker_timeout": TIMED_OUT,
    "internal_error": FAILURE,
    "in_collision": INVALID_MOTION_PLAN,
    "duplicate_fruit": FAILURE,
}
"""The code of each reason the service gives. A state's own errors are more specific by where
they are: see ``code_for``."""


def code_for(reason: str | None, loc: list | tuple = ()) -> int:
    """The ``MoveItErrorCodes`` value of ``reason``; a non-finite, misshapen or out-of-limit
    ``start`` is START_STATE_INVALID, a ``goal``'s or a preset's GOAL_STATE_INVALID. An
    unknown reason is FAILURE."""
    where = [p for p in loc if isinstance(p, str) and p != "body"]
    if reason in ("joint_limits", "non_finite", "wrong_shape") and where:
        if where[0] == "start":
            return START_STATE_INVALID
        if where[0] in ("goal", "presets"):
            return GOAL_STATE_INVALID
    return BY_REASON.get(reason, FAILURE)


__all__ = ["BY_REASON", "NAMES", "code_for"]
