# Generated from app/models/errors.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""The one error shape of every non-2xx response.

It extends FastAPI's validation error (``{"detail": [{"loc", "msg", "type"}]}``) with a
machine-readable ``reason`` per item and at the top level, so a client reads the same codes
whether pydantic or the planning core refused the request.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class ErrorItem(BaseModel):
    """One problem: where (``loc``), what (``msg``) and its code."""

    model_config = ConfigDict(extra="allow")

    loc: list[str | int] = Field(description='Path to the field, e.g. ["body", "start", 2].')
    msg: str = Field(description="Human-readable message.")
    type: str = Field(description="Pydantic's error type, or the reason code for core errors.")
    reason: str = Field(description="Machine-readable reason code (see docs/service.md).")
    moveit_error_code: int = Field(description="The reason as moveit_msgs/MoveItErrorCodes "
                                   "(docs/integration.md has the table).")


class ErrorResponse(BaseModel):
    """Body of every error response."""

    model_config = ConfigDict(extra="allow")

    detail: list[ErrorItem]
    reason: str = Field(
        description="Reason code of the first problem: non_finite, wrong_shape, joint_limits, "
        "invalid_geometry, start_in_collision, goal_in_collision, fruit_unreachable, "
        "invalid_settings, invalid_request, body_too_large, queue_full, worker_died, "
        "worker_timeout, unavailable, internal_error, not_found, method_not_allowed."
    )
    moveit_error_code: int = Field(description="The first problem's moveit_msgs/"
                                   "MoveItErrorCodes value (docs/integration.md).")
