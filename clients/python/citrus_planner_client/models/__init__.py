# Generated from app/models/__init__.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""The service's pydantic v2 schemas: plain JSON types, bounds and descriptions, no numpy."""

from citrus_planner_client.models.errors import ErrorItem, ErrorResponse
from citrus_planner_client.models.health import HealthResponse
from citrus_planner_client.models.plan import (
    DEFAULT_FRUIT_RADIUS,
    MAX_PRIMITIVES,
    PAPER_TABLE6_EXAMPLE,
    Fruit,
    PickingInfo,
    PlanMetrics,
    PlannerOptions,
    PlanRequest,
    PlanResponse,
    SceneSpec,
    Segment,
    Sphere,
)

__all__ = [
    "DEFAULT_FRUIT_RADIUS",
    "MAX_PRIMITIVES",
    "PAPER_TABLE6_EXAMPLE",
    "ErrorItem",
    "ErrorResponse",
    "Fruit",
    "HealthResponse",
    "PickingInfo",
    "PlanMetrics",
    "PlanRequest",
    "PlanResponse",
    "PlannerOptions",
    "SceneSpec",
    "Segment",
    "Sphere",
]
