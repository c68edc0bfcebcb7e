"""The routes: validate, hand the job to the pool, return the typed response. Nothing else.

Validation is the request models' own (strict by configuration, ``app.models.plan``); the
job and its timeouts come from ``app.api.jobs``; the dependencies are the aliases of
``app.api.deps``. Handlers are ``async`` only to await the pool; no planning ever runs on the
event loop. Answers arrive validated and serialised by the worker (``app.api.jobs.Answer``):
the route forwards the bytes.
"""

from __future__ import annotations

from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Body, Request, Response

from app import __version__
from app.api import openapi_examples
from app.api.deps import CycleJobFn, PlanJobFn, Pool, Runner, Settings
from app.api.jobs import Answer, cycle_job_from_request, job_from_request
from app.api.logs import note
from app.api.metrics import observe
from app.api.middleware import ParsedBodyRoute
from app.models import ErrorResponse, HealthResponse, PlanRequest, PlanResponse
from app.models.cycle import CycleRequest, CycleResponse
from app.models.examples import CYCLE_EXAMPLE, PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

router = APIRouter(route_class=ParsedBodyRoute)  # the body DuplicateKeys parsed, not again
"""The planning routes; ``create_app`` mounts them under ``API_PREFIX`` and, deprecated, at
the root (the same handlers: the unversioned paths answer exactly as ``/v1`` does)."""

health_router = APIRouter()
"""``/health``: at the root, with the probes, ``/metrics`` and the docs."""

API_PREFIX = "/v1"


_ANSWERS = openapi_examples.load()
"""Real answers of the service (``app.api.openapi_examples``), shown as the examples."""


def _examples(kind: str) -> dict[str, Any]:
    return {"content": {"application/json": {"examples": _ANSWERS[kind]}}}


_ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": ErrorResponse, "description": "Request body over the size limit (body_too_large)."},
    422: {"model": ErrorResponse, "description": "Invalid request; `reason` says why.",
          **_examples("errors")},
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
    responses={200: _examples("plan"), **_ERRORS},
    summary="Plan a collision-free path to a fruit or a goal configuration",
)
async def post_plan(
    request: Request,
    body: Annotated[PlanRequest, Body(openapi_examples=_EXAMPLES)],
    settings: Settings,
    run: Runner,
    job_fn: PlanJobFn,
) -> Response:
    """Metres, radians, the robot's base frame. `status` is `reached` (with the certified
    `waypoints` and, timed, the `trajectory` to execute from `start` to `goal`, and for a fruit
    the `retreat`) or `not_reached` (with `reason`); bad input is a 422 whose `reason` names
    the problem. Every outcome carries its `moveit_error_code`."""
    result = await run(job_fn, job_from_request(body, settings))
    response, content = await _answer(PlanResponse, result,
                                      keep_diagnostics=body.wants_diagnostics)
    note(request, plan_status=response.status, plan_reason=response.reason,
         planning_time_ms=round(response.metrics.planning_time_ms, 3),
         worker_time_ms=round(response.metrics.worker_time_ms, 3))
    observe(request, response)
    return Response(content, media_type="application/json")


@router.post(
    "/plan/cycle",
    response_model=CycleResponse,
    responses={200: _examples("cycle"), **_ERRORS},
    summary="Plan the picking cycle of one fruit or several: pick, release, return",
)
async def post_plan_cycle(
    request: Request,
    body: Annotated[CycleRequest, Body(openapi_examples={"citrus_tree": {
        "summary": "The example PSE tree, three fruits near the top", "value": CYCLE_EXAMPLE}})],
    settings: Settings,
    run: Runner,
    job_fn: CycleJobFn,
) -> Response:
    """For each fruit, in the `order` asked (`given`, `shortest`, `fastest`), its `steps` in
    execution order: the picking motion (to the pre-grasp pose and straight into the fruit,
    one trajectory), the gripper closing, the retreat, the releasing motion over the box, the
    gripper opening and, in `mode: "paper"` after every fruit (the default `direct` mode: once,
    after the last), the initialization motion to the waiting pose; each motion with the
    metrics of `/plan`, each fruit and the cycle with the joint limits' floor beside the
    executed seconds. Fruits that cannot be picked are reported and skipped; an `initial`
    preset inside the tree is replaced by the nearest clear pose (`waiting`). The time budget
    (`planner.time_budget_ms`) applies to each motion, `total_time_budget_ms` to the cycle."""
    result = await run(job_fn, cycle_job_from_request(body, settings))
    response, content = await _answer(CycleResponse, result)
    note(request, cycle_picked=len(response.picked), cycle_skipped=len(response.skipped),
         planning_time_ms=round(response.planning_time_ms, 3),
         worker_time_ms=round(response.worker_time_ms, 3))
    observe(request, response)
    return Response(content, media_type="application/json")


async def _answer(model, result: Answer | dict, *, keep_diagnostics: bool = True):
    """``(what to log and count, JSON bytes)`` of a job's result: an ``Answer`` (the service's
    job functions: validated and serialised in the worker) as it is, no thread, no copy; plain
    JSON types (a job function that returns them, as the service's did before issue 14)
    through ``_typed``."""
    if isinstance(result, Answer):
        return result.summary, result.content
    return await _typed(model, result, keep_diagnostics=keep_diagnostics)


async def _typed(model, result: dict, *, keep_diagnostics: bool = True):
    """``(response, JSON bytes)``: the worker's answer validated as ``model`` and serialised in
    a thread, never on the event loop (an answer may be tens of MB: the probes and every other
    request would wait). The diagnostics the worker always sends for the metrics are dropped
    from the bytes unless the request asked for them."""

    def build():
        response = model.model_validate(result)
        sent = response if keep_diagnostics else response.model_copy(update={"diagnostics": None})
        return response, sent.model_dump_json().encode()

    return await anyio.to_thread.run_sync(build)


@health_router.get(
    "/health",
    response_model=HealthResponse,
    responses={503: {"model": HealthResponse, "description": "No worker can plan."}},
    summary="Readiness and load",
)
async def get_health(response: Response, settings: Settings, pool: Pool) -> HealthResponse:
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
