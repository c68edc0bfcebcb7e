"""Start-up and shutdown of a service process: the pool warms up in the background, while the
server already listens, and every step is logged as JSON.

Why in the background: uvicorn binds its socket only after the lifespan's start-up has
returned, and warming the workers takes ~1 s from numba's cache but minutes on a fresh machine
or a new CPU (the kernels compile: 169 s for two workers on a 2-core machine). Blocking the
lifespan meant "connection refused" all that time, which an orchestrator reads as a dead
process. Now the socket is open at once, and until every worker is warm ``/readyz`` and
``/health`` answer 503 and planning routes answer 503 ``unavailable`` with ``Retry-After``
(which the client retries).

A pool that cannot start at all (a worker fails to load the robot, or the start-up timeout
passes) is fatal: it is logged, ``/livez`` turns 503, and ``citrus-planner serve`` exits with
status 1 (``on_fatal``) rather than serving 503s forever.
"""

from __future__ import annotations

import asyncio
import copy
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fastapi import FastAPI

from app.api.pool import WorkerPool

log = logging.getLogger("citrus_planner.service")


@dataclass
class Lifecycle:
    """Where the process is: ``starting`` -> ``ready`` -> ``stopping``, or ``failed``."""

    phase: str = "starting"
    started_at: float = field(default_factory=time.monotonic)
    ready_after_s: float | None = None
    error: str | None = None
    on_fatal: Callable[[], None] | None = None
    """Called once when the pool cannot start (``serve`` stops the server)."""


def lifecycle_of(app: FastAPI) -> Lifecycle:
    """The app's ``Lifecycle`` (a fresh ``starting`` one before the lifespan has run)."""
    state = getattr(app.state, "lifecycle", None)
    if state is None:
        state = app.state.lifecycle = Lifecycle()
    return state


def fields(**values: Any) -> dict[str, Any]:
    """``extra=`` for a log call: the values become keys of the JSON line."""
    return {"fields": values}


async def start_pool(app: FastAPI, pool: WorkerPool, timeout_s: float) -> None:
    """Warm the pool up (a task of the lifespan); record and log how it went."""
    state = lifecycle_of(app)
    log.info("compiling kernels... (starting %d planning workers: each loads the robot and "
             "plans the examples once; ~1 s from numba's cache, minutes when it compiles)",
             pool.size, extra=fields(event="warmup_start", workers=pool.size))
    t0 = time.monotonic()
    try:
        await pool.start(timeout_s=timeout_s)
    except asyncio.CancelledError:
        raise  # shutdown during start-up: the lifespan closes the pool
    except BaseException as exc:
        state.phase = "failed"
        state.error = f"{type(exc).__name__}: {exc}"
        log.error("the planning workers could not start: %s", state.error,
                  extra=fields(event="warmup_failed", error=state.error,
                               after_s=round(time.monotonic() - t0, 3)))
        if state.on_fatal is not None:
            state.on_fatal()
        return
    state.phase = "ready"
    state.ready_after_s = time.monotonic() - state.started_at
    warmup_s = time.monotonic() - t0
    log.info("kernels ready: %d workers warm in %.1f s; ready to plan", pool.size, warmup_s,
             extra=fields(event="ready", workers=pool.size, warmup_s=round(warmup_s, 3),
                          ready_after_s=round(state.ready_after_s, 3)))


def begin_shutdown(app: FastAPI) -> None:
    """A stop signal arrived (``citrus-planner serve`` calls this from uvicorn's
    ``handle_exit``): not ready any more (``/readyz`` 503 ``stopping``), and the pool refuses new
    work and the requests waiting in its queue at once with 503 ``unavailable`` and
    ``Retry-After`` (issue 15: they used to wait out the graceful window), while the jobs
    already planning finish within it. A request still running when the window ends gets the
    same JSON 503 (``app.api.middleware.ShutdownGuard``). Safe in a signal handler."""
    state = lifecycle_of(app)
    if state.phase != "failed":
        state.phase = "stopping"
    pool = getattr(app.state, "pool", None)
    if pool is not None:
        pool.stop_admitting()


def uvicorn_log_config(level: str) -> dict[str, Any]:
    """uvicorn's logging set-up with every line in the access log's JSON (one object a line
    on stderr), the service's own loggers included."""
    import uvicorn.config

    config = copy.deepcopy(uvicorn.config.LOGGING_CONFIG)
    config["formatters"]["json"] = {"()": "app.api.logs.JsonFormatter"}
    # identical lines (a traceback per failed accept, a warning per refused connection) are
    # written once per 10 s with a count (issue 15)
    config.setdefault("filters", {})["repeats"] = {"()": "app.api.logs.RepeatFilter"}
    for handler in config["handlers"].values():
        handler["formatter"] = "json"
        handler["stream"] = "ext://sys.stderr"
        handler.setdefault("filters", []).append("repeats")
    config["loggers"]["citrus_planner"] = {
        "handlers": ["default"], "level": level.upper(), "propagate": False,
    }
    # the event loop's own errors (a failed accept() with its traceback) through the same
    # handler, so they are JSON and held back when repeated
    config["loggers"]["asyncio"] = {"handlers": ["default"], "level": "WARNING",
                                    "propagate": False}
    return config
