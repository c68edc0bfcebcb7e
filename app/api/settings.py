"""The service's settings, from ``CITRUS_*`` environment variables (pydantic-settings).

Read once per process through ``get_settings`` (cached); tests pass their own to
``create_app(settings)`` (the app's ``app.state.settings``) instead of touching the environment.
"""

from __future__ import annotations

import json
import re
from functools import lru_cache
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from app.core.defaults import CLAMP_TOL, MAX_MOTION_DURATION_S, ROBOTS_DIR  # pure Python: the
# web process stays light

_ROBOT_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


class ServiceSettings(BaseSettings):
    """Every knob of the service. Environment: ``CITRUS_<NAME>``, e.g. ``CITRUS_WORKERS=4``."""

    model_config = SettingsConfigDict(
        env_prefix="CITRUS_",
        extra="ignore",
        frozen=True,
        hide_input_in_errors=True,  # a refused CITRUS_API_KEY is never echoed to the log
    )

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
    max_error_items: int = Field(
        default=20, ge=1, le=10_000,
        description="Most problems one error body lists (the first ones); ``omitted`` counts "
        "the rest.",
    )
    max_connections: int = Field(
        default=256, ge=1, le=65_536,
        description="Most HTTP connections open at once; one more is answered 503 "
        "too_many_connections and closed (app.api.server): idle clients cannot exhaust the "
        "descriptors the pool needs.",
    )
    request_read_timeout_s: float = Field(
        default=10.0, gt=0.0, le=3600.0,
        description="Seconds a request's headers and body have to arrive, from the "
        "connection's opening or its previous answer; then 408 request_timeout and the "
        "connection is closed (slow clients, slowloris). A request received in full is never cut.",
    )
    shutdown_grace_s: float = Field(
        default=10.0, gt=0.0, le=3600.0,
        description="After a stop signal, how long the requests already planning may take to "
        "finish; new and queued ones get 503 unavailable at once, and those still running at "
        "the end too.",
    )
    max_header_bytes: int = Field(
        default=16_384, ge=1024, le=1_048_576,
        description="Largest request line plus headers, bytes (h11); beyond it 400.",
    )
    clamp_tol_rad: float = Field(
        default=CLAMP_TOL, ge=0.0, le=1e-3,
        description="A start or goal outside a joint limit by at most this is clamped, radians.",
    )
    max_fruits: int = Field(
        default=20, ge=1, le=1000,
        description="Most fruits one /plan/cycle request may carry; beyond it 422 wrong_shape "
        "on fruits.",
    )
    cycle_time_budget_ms: float = Field(
        default=10_000.0, gt=0.0, le=600_000.0,
        description="Default budget of a whole /plan/cycle request (total_time_budget_ms), ms: "
        "its IK, plans and timing all spend it; the fruits left when it is spent are skipped "
        "with time_budget.",
    )
    max_cycle_time_budget_ms: float = Field(
        default=30_000.0, gt=0.0, le=600_000.0,
        description="Largest total_time_budget_ms a cycle may ask for, ms; beyond it 422 "
        "invalid_settings at once.",
    )
    cycle_fruit_extra_ms: float = Field(
        default=1000.0, gt=0.0, le=600_000.0,
        description="Hard timeout of a cycle on top of its total budget, ms: what the fruit in "
        "progress when the budget runs out may still take (its IK, approach line, timing "
        "cannot stop half-way). The cycle's timeout is total budget + this + "
        "timeout_margin_ms.",
    )
    max_samples: int = Field(
        default=20_000, ge=1, le=1_000_000,
        description="Most dense samples (motion.sample_dt) one motion of a response carries: "
        "20 s of motion at 1 ms is ~8 MB of JSON; beyond it 422 invalid_settings on "
        "motion.sample_dt.",
    )
    max_response_bytes: int = Field(
        default=32 * 1024 * 1024, ge=64 * 1024, le=1024 * 1024 * 1024,
        description="Largest answer the service sends, bytes, estimated from the planned motions "
        "before anything is serialised; larger: 422 response_too_large naming the option "
        "(motion.sample_dt, the scales, fruits).",
    )
    max_motion_s: float = Field(
        default=MAX_MOTION_DURATION_S, gt=0.0, le=86_400.0,
        description="Longest a planned motion may last, seconds; slower scales are refused with "
        "422 motion_too_slow naming the scale.",
    )
    robot: str = Field(
        default="ec63m",
        description="Shipped robot model the workers load: a name under app/robots/, never a path.",
    )
    startup_timeout_s: float = Field(
        default=300.0, gt=0.0,
        description="Longest a worker may take to load the robot and warm the compiled kernels.",
    )
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = Field(
        default="info", description="Log level of uvicorn and the service."
    )
    access_log: bool = Field(
        default=True,
        description="The service's one JSON line per request on stderr (request id, method, path, "
        "status, duration, planning time; never the body).",
    )
    api_key: SecretStr | None = Field(
        default=None,
        description="When set, every route but /health, /docs and /openapi.json requires "
        "'Authorization: Bearer <key>' (else 401). Unset or empty: no authentication.",
    )
    metrics_require_key: bool = Field(
        default=False,
        description="GET /metrics needs the API key (when one is set) like a planning route; "
        "false: open like /health, for a scraper inside the cluster.",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Origins a browser may call the service from (comma-separated or a JSON "
        "list; '*' for any). Empty: no CORS headers at all, browsers refuse cross-origin calls.",
    )

    @field_validator("robot")
    @classmethod
    def _shipped_robot(cls, name: str) -> str:
        if not _ROBOT_NAME.match(name) or not (ROBOTS_DIR / f"{name}.urdf").is_file():
            shipped = sorted(p.stem for p in ROBOTS_DIR.glob("*.urdf"))
            raise ValueError(f"not a shipped robot (a name, not a path): one of {shipped}")
        return name

    @field_validator("api_key", mode="before")
    @classmethod
    def _empty_key_is_none(cls, value: object) -> object:
        if isinstance(value, str) and not value.strip():
            return None
        return value

    @field_validator("api_key")
    @classmethod
    def _usable_key(cls, value: SecretStr | None) -> SecretStr | None:
        if value is not None:
            key = value.get_secret_value()
            if len(key) < 16 or not re.fullmatch(r"[\x21-\x7e]+", key):
                raise ValueError("must be at least 16 visible ASCII characters (no spaces)")
        return value

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [part.strip() for part in text.split(",") if part.strip()]
        return value

    @field_validator("cors_origins")
    @classmethod
    def _origins_are_origins(cls, origins: list[str]) -> list[str]:
        for origin in origins:
            if origin != "*" and not re.match(r"^https?://[^/\s]+$", origin):
                raise ValueError(f"{origin!r} is not an origin like https://host[:port] (or '*')")
        return origins


@lru_cache(maxsize=1)
def get_settings() -> ServiceSettings:
    """The process's settings (read from the environment once)."""
    return ServiceSettings()
