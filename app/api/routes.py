"""The routes: validate, hand the job to the pool, return the typed response. Nothing else.

Handlers are ``async`` only to await the pool; no planning ever runs on the event loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request, Response

from app import __version__
from app.api.jobs import job_from_request, run_plan_job
from app.api.pool import WorkerPool
from app.api.settings import ServiceSettings, get_settings
from app.models import ErrorResponse, HealthResponse, PlanRequest, PlanResponse
from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

router = APIRouter()


def get_pool(request: Request) -> WorkerPool:
    """The app's worker pool (created in the lifespan)."""
    return request.app.state.pool


def get_plan_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /plan`` (tests override it with a slow one)."""
    return run_plan_job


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
)
async def post_plan(
    body: Annotated[PlanRequest, Body(openapi_examples=_EXAMPLES)],
    settings: Annotated[ServiceSettings, Depends(get_settings)],
    pool: Annotated[WorkerPool, Depends(get_pool)],
    job_fn: Annotated[Callable[..., Any], Depends(get_plan_job)],
) -> PlanResponse:
    """Metres, radians, the robot's base frame. `status` is `reached` (with validated
    `waypoints` from `start` to `goal`) or `not_reached` (with `reason`); bad input is a 422
    whose `reason` names the problem."""
    job = job_from_request(body, settings)
    result = await pool.run(
        job_fn,
        job,
        timeout_s=job.time_budget_s + settings.timeout_margin_ms / 1000.0,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    )
    return PlanResponse.model_validate(result)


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
