"""``create_app``: the FastAPI application, its lifespan (the worker pool) and middleware.

Run it with ``citrus-planner serve`` (one uvicorn process; the pool is sized by ``--workers``)
or ``uvicorn --factory app.api.main:create_app``. Never run several uvicorn workers on top of
the pool: each would start its own pool and oversubscribe the cores.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from app import __version__
from app.api.access import OPEN_PATHS, BearerAuth, document_security, install_cors
from app.api.deps import app_settings
from app.api.errors import install_handlers
from app.api.inspect_routes import router as inspect_router
from app.api.lifecycle import fields, lifecycle_of, start_pool
from app.api.middleware import AdmissionGate, BodySizeLimit, DuplicateKeys, ShutdownGuard
from app.api.logs import RequestLog, document_request_id, install_access_log
from app.api.metrics import METRICS_PATH, install_metrics
from app.api.openapi_examples import restore_nulls
from app.api.pool import WorkerPool
from app.api.probes import PROBE_PATHS
from app.api.probes import router as probes_router
from app.api.routes import API_PREFIX, health_router, router
from app.api.settings import ServiceSettings, get_settings
from app.api.static_docs import asset_paths, install_offline_docs
from app.api.viewer import open_paths as viewer_paths
from app.api.viewer import router as viewer_router

log = logging.getLogger("citrus_planner.service")

DESCRIPTION = """\
Collision-free motion planning for the EC63 arm of a citrus-picking robot (IAPF, Tang et al.
2021). POST a scene of spheres and branch segments, the arm's start and a fruit (or a goal
configuration) to `/v1/plan`; get a certified, timed joint trajectory (trajectory_msgs/
JointTrajectory semantics) and a MoveIt error code. Metres, radians, seconds, the robot's base
frame. The unversioned planning paths are deprecated aliases of `/v1`. See docs/service.md and
docs/integration.md.
"""


def open_paths(settings: ServiceSettings) -> frozenset[str]:
    """Routes that never need the API key: the docs and their assets, the viewer's page and
    assets, the probes, and ``/metrics`` unless ``metrics_require_key``."""
    paths = OPEN_PATHS | PROBE_PATHS | asset_paths() | viewer_paths()
    return paths if settings.metrics_require_key else paths | {METRICS_PATH}


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the worker pool in the background (each worker loads the robot and warms up),
    stop it at the end (``app.api.lifecycle``).

    The server listens at once; ``/readyz`` and ``/health`` say 200 only once every worker is
    warm, so a ready service still means the first request pays no compilation.
    """
    settings = app_settings(app)
    # again here: a server's logging setup (uvicorn's dictConfig) runs after create_app and
    # strips the handlers of every logger below the ones it configures
    install_access_log(settings.access_log)
    state = lifecycle_of(app)
    state.phase, state.error, state.ready_after_s = "starting", None, None
    state.started_at = time.monotonic()
    log.info("citrus-planner %s starting: robot %s, %d workers, queue %d", __version__,
             settings.robot, settings.workers, settings.queue_size,
             extra=fields(event="starting", version=__version__, robot=settings.robot,
                          workers=settings.workers, queue_size=settings.queue_size))
    pool = WorkerPool(
        settings.workers,
        settings.queue_size,
        robot=settings.robot,
        retry_after_s=settings.retry_after_s,
    )
    app.state.pool = pool  # not running yet: planning routes answer 503 unavailable
    warmup = asyncio.create_task(_start(app, pool, settings.startup_timeout_s))
    try:
        yield
    finally:
        if state.phase != "failed":
            state.phase = "stopping"
        log.info("stopping: closing the worker pool", extra=fields(event="stopping"))
        warmup.cancel()
        await asyncio.gather(warmup, return_exceptions=True)
        await pool.close()
        log.info("stopped", extra=fields(event="stopped"))


async def _start(app: FastAPI, pool: WorkerPool, timeout_s: float) -> None:
    """``start_pool``; once ready, the process's start-up objects are put out of the garbage
    collector's sight (``gc.freeze``, as each worker does after its warm-up): a full
    collection during a request then scans what requests made, not the ~60 000 objects of
    the imports and the app (20-70 ms, once, before the first request instead of during one)."""
    await start_pool(app, pool, timeout_s)
    if lifecycle_of(app).phase == "ready":
        gc.collect()
        gc.freeze()


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The service. ``settings`` (default: ``CITRUS_*`` environment, ``get_settings``) are the
    app's (``app.state.settings``, read by the ``Settings`` dependency; not a
    ``dependency_overrides`` entry, which would slow every request: ``app.api.deps``).

    Middleware, outermost first: ``MetricsMiddleware`` (counts and times every request),
    ``RequestLog`` (request id, one JSON line per request), ``ShutdownGuard`` (the JSON 503 of a
    request cut off by the end of a graceful shutdown), CORS
    (only with ``cors_origins``), ``BearerAuth`` (only with ``api_key``; before the body is
    read), ``BodySizeLimit`` (413 before parsing), ``AdmissionGate`` (takes the request's pool
    slot, or 503 at capacity, before parsing), ``DuplicateKeys`` (422 for a JSON key given
    twice), then FastAPI's routing and validation.
    """
    app = FastAPI(
        title="citrus-planner",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # served from the package instead of a CDN (app.api.static_docs)
        redoc_url=None,
    )
    settings = get_settings() if settings is None else settings
    app.state.settings = settings
    app.state.max_error_items = settings.max_error_items  # read by the 422 handler
    install_handlers(app)
    app.include_router(router, prefix=API_PREFIX)
    app.include_router(router, deprecated=True)  # the unversioned paths of before /v1
    app.include_router(inspect_router, prefix=API_PREFIX)
    app.include_router(health_router)
    app.include_router(probes_router)
    app.include_router(viewer_router)
    install_offline_docs(app, "citrus-planner")
    # add_middleware puts each one outside the ones before it
    app.add_middleware(DuplicateKeys)  # inside the gate: a shed request is never parsed
    app.add_middleware(AdmissionGate)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    if settings.api_key is not None:
        app.add_middleware(BearerAuth, api_key=settings.api_key.get_secret_value(),
                           open_paths=open_paths(settings))
    install_cors(app, settings.cors_origins)
    app.add_middleware(ShutdownGuard)  # inside the log: a cut-off request is logged as its 503
    app.add_middleware(RequestLog)
    install_metrics(app, settings.robot)  # outermost: counts what every layer answered
    install_access_log(settings.access_log)
    _document(app, secured=settings.api_key is not None, open_paths=open_paths(settings))
    return app


def _document(app: FastAPI, *, secured: bool, open_paths: frozenset[str]) -> None:
    """The OpenAPI document with what the middleware adds: X-Request-ID, and the bearer scheme
    with its 401 when a key is configured."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = build()
            restore_nulls(schema)
            document_request_id(schema)
            if secured:
                document_security(schema, open_paths)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
