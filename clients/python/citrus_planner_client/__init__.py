"""citrus-planner-client: the typed HTTP client of the citrus-planner service (httpx, pydantic).

    from citrus_planner_client import PlannerClient
    with PlannerClient("http://127.0.0.1:8000") as planner:
        plan = planner.plan({"start": [0.0] * 6, "fruit": {"position": [0.5, 0.02, 0.4]}})
"""

from citrus_planner_client.client import (
    DEFAULT_DEADLINE_S,
    DEFAULT_TIMEOUT,
    AsyncPlannerClient,
    PlannerClient,
    PlannerError,
)

__version__ = "0.1.0"

__all__ = ["DEFAULT_DEADLINE_S", "DEFAULT_TIMEOUT", "AsyncPlannerClient", "PlannerClient",
           "PlannerError"]
