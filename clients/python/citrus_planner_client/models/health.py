# Generated from app/models/health.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""``GET /health``: is the service able to plan, and how loaded is it."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class HealthResponse(BaseModel):
    """Readiness and load. HTTP 200 while at least one worker is alive, 503 otherwise."""

    model_config = ConfigDict(extra="ignore")

    status: Literal["ok", "degraded", "unavailable"] = Field(
        description="ok: every worker alive and warm; degraded: some are being replaced; "
        "unavailable: none can plan."
    )
    version: str = Field(description="citrus-planner version.")
    robot: str = Field(description="Name of the robot model the workers loaded.")
    robot_loaded: bool = Field(description="Every live worker has loaded the robot and warmed up.")
    workers: int = Field(description="Configured number of worker processes.")
    workers_alive: int = Field(description="Worker processes alive and warm.")
    workers_busy: int = Field(description="Workers planning right now.")
    queue_depth: int = Field(description="Requests admitted and waiting for a worker.")
    in_flight: int = Field(description="Requests admitted (waiting plus planning).")
    capacity: int = Field(description="Most requests admitted at once (workers + queue_size); "
                          "beyond it: 503 with Retry-After.")
    worker_restarts: int = Field(description="Workers replaced since start (died or timed out).")
