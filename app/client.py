"""The typed HTTP client, re-exported: it is its own distribution, ``citrus-planner-client``
(``clients/python/``: httpx and pydantic only), so a controller can install it without the
planner's numeric stack. ``from app.client import PlannerClient`` keeps working here.
"""

from __future__ import annotations

# the client's modules look these up at call time; kept as attributes for code (and tests)
# that reach them through this module
import asyncio  # noqa: F401
import time  # noqa: F401

from citrus_planner_client import (
    DEFAULT_DEADLINE_S,
    DEFAULT_TIMEOUT,
    AsyncPlannerClient,
    PlannerClient,
    PlannerError,
)

__all__ = ["DEFAULT_DEADLINE_S", "DEFAULT_TIMEOUT", "AsyncPlannerClient", "PlannerClient",
           "PlannerError"]
