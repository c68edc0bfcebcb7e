"""Exceptions the core raises for bad input.

Every one carries a machine-readable ``reason`` code and the ``field`` it concerns, so the
service maps them to HTTP 422 without parsing messages. A normal planning outcome (a local
minimum, a spent time budget) is never an exception: it is a ``PlanResult`` with a reason.
"""

from __future__ import annotations


class PlannerInputError(ValueError):
    """Base class: the caller handed the core something it cannot plan with."""

    reason: str = "invalid_input"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.message = message

    def __str__(self) -> str:
        return f"{self.field}: {self.message}" if self.field else self.message


class NonFiniteError(PlannerInputError):
    """A number is NaN or infinite."""

    reason = "non_finite"


class ShapeError(PlannerInputError):
    """An array has the wrong length or shape (e.g. five joint values for a six-joint arm)."""

    reason = "wrong_shape"


class JointLimitError(PlannerInputError):
    """A configuration lies outside the URDF's joint position limits."""

    reason = "joint_limits"


class InvalidGeometryError(PlannerInputError):
    """An obstacle is malformed: a negative or zero radius, too many primitives."""

    reason = "invalid_geometry"


class StartInCollisionError(PlannerInputError):
    """The start configuration already touches an obstacle."""

    reason = "start_in_collision"


class GoalInCollisionError(PlannerInputError):
    """The goal configuration touches an obstacle."""

    reason = "goal_in_collision"


class SettingsError(PlannerInputError):
    """A planner setting is out of its documented range."""

    reason = "invalid_settings"


class FruitUnreachableError(PlannerInputError):
    """No configuration within the joint limits puts the tool at the fruit."""

    reason = "fruit_unreachable"


class ResponseTooLargeError(SettingsError):
    """The answer would be larger than the service sends; the field names the option that
    makes it so."""

    reason = "response_too_large"


class MotionTooSlowError(SettingsError):
    """At the requested velocity and acceleration scales the motion would last longer than
    the service allows (or for ever)."""

    reason = "motion_too_slow"
