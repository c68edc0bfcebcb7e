"""The routes: validate, hand the job to the pool, return the typed response. Nothing else.

Handlers are ``async`` only to await the pool; no planning ever runs on the event loop.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Annotated, Any, TypeVar

from fastapi import APIRouter, Body, Depends, Request, Response
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from app import __version__
from app.api.errors import ClientDisconnected
from app.api.jobs import cycle_job_from_request, job_from_request, run_cycle_job, run_plan_job
from app.api.logs import note
from app.api.metrics import observe
from app.api.pool import WorkerPool
from app.api.settings import ServiceSettings, get_settings
from app.models import ErrorResponse, HealthResponse, PlanRequest, PlanResponse
from app.models.cycle import CycleRequest, CycleResponse
from app.models.examples import CYCLE_EXAMPLE, PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

router = APIRouter()

T = TypeVar("T")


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


def get_pool(request: Request) -> WorkerPool:
    """The app's worker pool (created in the lifespan)."""
    return request.app.state.pool


def get_plan_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /plan`` (tests override it with a slow one)."""
    return run_plan_job


def strict_body(model: type) -> Callable[[Request], Awaitable[None]]:
    """A dependency refusing what pydantic's lax mode would quietly coerce into ``model``:
    ``false`` or ``"0.5"`` where the schema says number, ``"true"`` where it says boolean,
    ``2.0`` where it says integer.

    Found by the schema fuzzer (tests/reliability/test_fuzz.py). It runs before FastAPI's own
    validation of the same body, which it makes redundant for anything it lets through; it can
    go once the request models themselves are strict (``ConfigDict(strict=True)``).
    """

    async def check(request: Request) -> None:
        if "json" not in request.headers.get("content-type", ""):
            return  # FastAPI refuses it (or parses it) by its own rules
        try:
            payload = await request.json()
        except (ValueError, RecursionError):
            return  # malformed JSON: FastAPI's parser reports it with its position
        try:
            model.model_validate(payload, strict=True)
        except ValidationError as exc:
            errors = [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]
            raise RequestValidationError(errors) from None

    return check


strict_plan_body = strict_body(PlanRequest)


def get_cycle_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /plan/cycle``."""
    return run_cycle_job


_ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": ErrorResponse, "description": "Request body over the size limit (body_too_large)."},
    422: {"model": ErrorResponse, "description": "Invalid request; `reason` says why."},
    500: {"model": ErrorResponse, "description": "worker_died or internal_error."},
    503: {"model": ErrorResponse, "description": "queue_full, queue_timeout or unavailable; "
          "retry after the `Retry-After` header's seconds."},
    504: {"model": ErrorResponse, "description": "worker_timeout: past the hard timeout."},
}

_EXAMPLES = {
    "paper_table6": {
        "summary": "The paper's EC63M scene (Table 6), explicit goal",
        "value": PAPER_TABLE6_EXAMPLE,
    },
    "small_tree": {
        "summary": "A small PSE tree, plan to a fruit (IK picks the configuration)",
        "value": SMALL_TREE_EXAMPLE,
    },
}


@router.post(
    "/plan",
    response_model=PlanResponse,
    responses=_ERRORS,
    summary="Plan a collision-free path to a fruit or a goal configuration",
    dependencies=[Depends(strict_plan_body)],
)
async def post_plan(
    request: Request,
    body: Annotated[PlanRequest, Body(openapi_examples=_EXAMPLES)],
    settings: Annotated[ServiceSettings, Depends(get_settings)],
    pool: Annotated[WorkerPool, Depends(get_pool)],
    job_fn: Annotated[Callable[..., Any], Depends(get_plan_job)],
) -> PlanResponse:
    """Metres, radians, the robot's base frame. `status` is `reached` (with validated
    `waypoints` from `start` to `goal`) or `not_reached` (with `reason`); bad input is a 422
    whose `reason` names the problem."""
    job = job_from_request(body, settings)
    result = await unless_disconnected(request, pool.run(
        job_fn,
        job,
        timeout_s=job.time_budget_s + settings.timeout_margin_ms / 1000.0,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    ))
    response = PlanResponse.model_validate(result)
    note(request, plan_status=response.status, plan_reason=response.reason,
         planning_time_ms=round(response.metrics.planning_time_ms, 3),
         worker_time_ms=round(response.metrics.worker_time_ms, 3))
    observe(request, response)
    return response


@router.post(
    "/plan/cycle",
    response_model=CycleResponse,
    responses=_ERRORS,
    summary="Plan the picking cycle of one fruit or several: pick, release, return",
    dependencies=[Depends(strict_body(CycleRequest))],
)
async def post_plan_cycle(
    request: Request,
    body: Annotated[CycleRequest, Body(openapi_examples={"citrus_tree": {
        "summary": "The example PSE tree, three fruits near the top", "value": CYCLE_EXAMPLE}})],
    settings: Annotated[ServiceSettings, Depends(get_settings)],
    pool: Annotated[WorkerPool, Depends(get_pool)],
    job_fn: Annotated[Callable[..., Any], Depends(get_cycle_job)],
) -> CycleResponse:
    """For each fruit, in the given or the shortest order: the picking motion to the pre-grasp
    pose, the straight approach and retreat, the releasing motion to the release preset and
    the initialization motion back to the initial preset, each with the metrics of `/plan`
    and its timing. Fruits that cannot be reached are reported and skipped. The time budget
    (`planner.time_budget_ms`) applies to each motion."""
    job = cycle_job_from_request(body, settings)
    motions = 3 * len(job.fruits)
    result = await unless_disconnected(request, pool.run(
        job_fn,
        job,
        timeout_s=motions * job.time_budget_s + len(job.fruits) * _CYCLE_FRUIT_EXTRA_S
        + settings.timeout_margin_ms / 1000.0,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    ))
    response = CycleResponse.model_validate(result)
    note(request, cycle_picked=len(response.picked), cycle_skipped=len(response.skipped),
         planning_time_ms=round(response.planning_time_ms, 3),
         worker_time_ms=round(response.worker_time_ms, 3))
    observe(request, response)
    return response


_CYCLE_FRUIT_EXTRA_S = 1.0
"""Seconds a fruit may take on top of its motions' budgets (IK, approach line, timing)."""


@router.get(
    "/health",
    response_model=HealthResponse,
    responses={503: {"model": HealthResponse, "description": "No worker can plan."}},
    summary="Readiness and load",
)
async def get_health(
    response: Response,
    settings: Annotated[ServiceSettings, Depends(get_settings)],
    pool: Annotated[WorkerPool, Depends(get_pool)],
) -> HealthResponse:
    stats = pool.stats()
    if not stats.running or stats.alive == 0:
        status = "unavailable"
    elif stats.alive < stats.size:
        status = "degraded"
    else:
        status = "ok"
    if status == "unavailable":
        response.status_code = 503
    return HealthResponse(
        status=status,
        version=__version__,
        robot=settings.robot,
        robot_loaded=stats.robot_loaded,
        workers=stats.size,
        workers_alive=stats.alive,
        workers_busy=stats.busy,
        queue_depth=stats.waiting,
        in_flight=stats.in_flight,
        capacity=stats.capacity,
        worker_restarts=stats.restarts,
    )
