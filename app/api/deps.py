"""Every FastAPI dependency of the routes, as an ``Annotated`` alias a handler names as a type.

- ``Settings``: the app's ``ServiceSettings`` (``app.state.settings``: ``create_app(settings)``,
  else ``get_settings`` from the environment);
- ``Pool``: the app's ``WorkerPool`` (started in the lifespan);
- ``PlanJobFn`` / ``CycleJobFn``: the function a worker runs for ``/plan`` and ``/plan/cycle``
  (tests override ``get_plan_job`` with a slow or failing one);
- ``Runner``: runs a job in the pool for the request being handled, with the job's timeouts,
  and gives up (``ClientDisconnected``) when the client leaves first.

A route is then: validate (FastAPI, strict models), make the job (``app.api.jobs``), ``await
runner(job_fn, job)``, send the answer.

Every dependency is ``async def`` (issue 14): none blocks, and FastAPI runs a plain ``def``
dependency in its thread pool, a round trip through another thread per dependency and request
(four of them per ``/plan``, each a wake-up and a GIL hand-over: on a loaded 2-core machine
they cost more than the request's own validation). A test's override may still be a plain
function (it then runs in the thread pool, as any sync dependency).

The settings are the app's, not a ``dependency_overrides`` entry: while that dictionary is not
empty FastAPI rebuilds every dependency of a route from its signature (``inspect``) on every
request; it stays empty in service.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request

from app.api.errors import ClientDisconnected
from app.api.pool import WorkerPool
from app.api.settings import ServiceSettings, get_settings
from app.api.tasks import run_cycle_job, run_plan_job

T = TypeVar("T")


def app_settings(app: Any) -> ServiceSettings:
    """The settings of ``app`` (a FastAPI app): ``create_app``'s, else the environment's."""
    settings = getattr(app.state, "settings", None)
    return get_settings() if settings is None else settings


async def get_app_settings(request: Request) -> ServiceSettings:
    """The settings of the app serving the request (``app_settings``)."""
    return app_settings(request.app)


async def get_pool(request: Request) -> WorkerPool:
    """The app's worker pool (created in the lifespan)."""
    return request.app.state.pool


async def get_plan_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /plan`` (tests override it with a slow one)."""
    return run_plan_job


async def get_cycle_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /plan/cycle``."""
    return run_cycle_job


async def _client_gone(request: Request) -> None:
    """Return once the client has closed the connection (the body has already been read, so
    the next ASGI message is ``http.disconnect``; it comes when the client leaves, or when the
    response is complete, by which time this watcher has been cancelled)."""
    while (await request.receive())["type"] != "http.disconnect":
        await asyncio.sleep(0.1)  # a server that replays the body: do not spin


async def unless_disconnected(request: Request, work: Awaitable[T]) -> T:
    """Await ``work`` unless the client leaves first: then cancel it and raise
    ``ClientDisconnected``. A request still waiting for a worker gives its place back at once;
    one already planning lets its worker finish (the pool keeps its hard timeout) and its
    answer is dropped."""
    task = asyncio.ensure_future(work)
    watcher = asyncio.ensure_future(_client_gone(request))
    try:
        await asyncio.wait({task, watcher}, return_when=asyncio.FIRST_COMPLETED)
    except BaseException:  # this handler was cancelled (shutdown): take the work with us
        task.cancel()
        raise
    finally:
        watcher.cancel()
    if not task.done():
        task.cancel()
        try:
            await task
        except BaseException:
            pass
        raise ClientDisconnected()
    return task.result()


class JobRunner:
    """Runs jobs in the pool for one request: ``await runner(fn, job)``.

    The job carries its own hard timeout and queue timeout (``app.api.jobs`` computes both),
    so the route does no arithmetic; the run is abandoned when the client disconnects.
    """

    def __init__(self, request: Request, pool: WorkerPool) -> None:
        self.request = request
        self.pool = pool

    async def __call__(self, fn: Callable[..., Any], job: Any) -> Any:
        return await unless_disconnected(self.request, self.pool.run(
            fn, job, timeout_s=job.timeout_s, queue_timeout_s=job.queue_timeout_s))


async def get_runner(request: Request,
                     pool: Annotated[WorkerPool, Depends(get_pool)]) -> JobRunner:
    """A ``JobRunner`` for the request being handled."""
    return JobRunner(request, pool)


Settings = Annotated[ServiceSettings, Depends(get_app_settings)]
Pool = Annotated[WorkerPool, Depends(get_pool)]
PlanJobFn = Annotated[Callable[..., Any], Depends(get_plan_job)]
CycleJobFn = Annotated[Callable[..., Any], Depends(get_cycle_job)]
Runner = Annotated[JobRunner, Depends(get_runner)]

__all__ = [
    "CycleJobFn", "JobRunner", "PlanJobFn", "Pool", "Runner", "Settings", "app_settings",
    "get_app_settings", "get_cycle_job", "get_plan_job", "get_pool", "get_runner",
    "unless_disconnected",
]
