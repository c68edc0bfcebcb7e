"""The service's settings, from ``CITRUS_*`` environment variables (pydantic-settings).

Read once per process through ``get_settings`` (cached); tests and ``create_app(settings)``
override the dependency instead of touching the environment.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class ServiceSettings(BaseSettings):
    """Every knob of the service. Environment: ``CITRUS_<NAME>``, e.g. ``CITRUS_WORKERS=4``."""

    model_config = SettingsConfigDict(env_prefix="CITRUS_", extra="ignore", frozen=True)

    host: str = Field(default="127.0.0.1", description="Address uvicorn binds.")
    port: int = Field(default=8000, ge=1, le=65535, description="Port uvicorn binds.")
    workers: int = Field(
        default=2, ge=1, le=64, description="Planning worker processes (size it to the cores)."
    )
    queue_size: int = Field(
        default=8,
        ge=0,
        le=10_000,
        description="Requests that may wait for a busy worker; beyond workers + queue_size "
        "the service answers 503 with Retry-After.",
    )
    time_budget_ms: float = Field(
        default=1000.0, gt=0.0, le=60_000.0,
        description="Default per-request budget for IK plus the planning loop, ms.",
    )
    max_time_budget_ms: float = Field(
        default=10_000.0, gt=0.0, le=60_000.0,
        description="Largest planner.time_budget_ms a request may ask for, ms.",
    )
    timeout_margin_ms: float = Field(
        default=2000.0, gt=0.0, le=600_000.0,
        description="Hard wall-clock timeout of a request in its worker = budget + this margin; "
        "a worker past it is killed and replaced (504 worker_timeout).",
    )
    queue_timeout_ms: float = Field(
        default=10_000.0, gt=0.0, le=600_000.0,
        description="Longest an admitted request waits for a worker before 503 queue_timeout.",
    )
    retry_after_s: int = Field(
        default=1, ge=0, le=3600, description="Retry-After sent with 503, seconds."
    )
    max_body_bytes: int = Field(
        default=1_048_576, ge=1024, le=64 * 1_048_576,
        description="Largest request body, bytes; beyond it 413 body_too_large.",
    )
    clamp_tol_rad: float = Field(
        default=1e-6, ge=0.0, le=1e-3,
        description="A start or goal outside a joint limit by at most this is clamped, radians.",
    )
    robot: str = Field(default="ec63m", description="Shipped robot model the workers load.")
    startup_timeout_s: float = Field(
        default=300.0, gt=0.0,
        description="Longest a worker may take to load the robot and warm the compiled kernels.",
    )
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = Field(default="info", description="Log level of uvicorn and the service.")
    access_log: bool = Field(default=True, description="uvicorn's one line per request.")


@lru_cache(maxsize=1)
def get_settings() -> ServiceSettings:
    """The process's settings (read from the environment once)."""
    return ServiceSettings()
