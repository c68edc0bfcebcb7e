"""``create_app``: the FastAPI application, its lifespan (the worker pool) and middleware.

Run it with ``citrus-planner serve`` (one uvicorn process; the pool is sized by ``--workers``)
or ``uvicorn --factory app.api.main:create_app``. Never run several uvicorn workers on top of
the pool: each would start its own pool and oversubscribe the cores.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from app import __version__
from app.api.errors import BodySizeLimit, install_handlers
from app.api.pool import WorkerPool
from app.api.routes import router
from app.api.settings import ServiceSettings, get_settings

DESCRIPTION = """\
Collision-free motion planning for the EC63 arm of a citrus-picking robot (IAPF, Tang et al.
2021). POST a scene of spheres and branch segments, the arm's start and a fruit (or a goal
configuration); get validated joint waypoints. Metres, radians, the robot's base frame.
See docs/service.md.
"""


def _settings_of(app: FastAPI) -> ServiceSettings:
    return app.dependency_overrides.get(get_settings, get_settings)()


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the worker pool (each worker loads the robot and warms up), stop it at the end.

    The server accepts connections only once every worker is warm, so a ready ``/health`` means
    the first request pays no compilation.
    """
    settings = _settings_of(app)
    pool = WorkerPool(
        settings.workers,
        settings.queue_size,
        robot=settings.robot,
        retry_after_s=settings.retry_after_s,
    )
    await pool.start(timeout_s=settings.startup_timeout_s)
    app.state.pool = pool
    try:
        yield
    finally:
        await pool.close()


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The service. ``settings`` (default: ``CITRUS_*`` environment) override the
    ``get_settings`` dependency for this app."""
    app = FastAPI(
        title="citrus-planner",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
    )
    if settings is not None:
        app.dependency_overrides[get_settings] = lambda: settings
    install_handlers(app)
    app.include_router(router)
    app.add_middleware(BodySizeLimit, max_bytes=_settings_of(app).max_body_bytes)
    return app
