"""The service's pydantic v2 schemas: plain JSON types, bounds and descriptions, no numpy."""

from app.models.errors import ErrorItem, ErrorResponse
from app.models.health import HealthResponse
from app.models.plan import (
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
