"""``POST /fk``, ``/ik``, ``/check`` (mounted under ``/v1``): validate, hand the job to the pool,
return the typed response, as ``app.api.routes`` does for ``/plan``. No numerics run here.

Each route's worker function is a dependency (``get_fk_job`` ...) so that tests can replace
it, like ``deps.get_plan_job``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends

from app.api.deps import Runner, Settings
from app.api.inspect_jobs import check_job_from_request, fk_job_from_request, ik_job_from_request
from app.api.inspect_tasks import run_check_job, run_fk_job, run_ik_job
from app.api.middleware import ParsedBodyRoute
from app.models import ErrorResponse
from app.models.inspect import (
    CheckRequest,
    CheckResponse,
    FKRequest,
    FKResponse,
    IKRequest,
    IKResponse,
)
from app.models.inspect_examples import (
    CHECK_EXAMPLE,
    CHECK_RESPONSE_EXAMPLE,
    FK_EXAMPLE,
    FK_RESPONSE_EXAMPLE,
    IK_EXAMPLE,
    IK_RESPONSE_EXAMPLE,
)

router = APIRouter(route_class=ParsedBodyRoute)  # the body DuplicateKeys parsed, not again

ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": ErrorResponse, "description": "Request body over the size limit (body_too_large)."},
    422: {"model": ErrorResponse, "description": "Invalid request; `reason` says why, `loc` where."},
    500: {"model": ErrorResponse, "description": "worker_died or internal_error."},
    503: {"model": ErrorResponse, "description": "queue_full, queue_timeout or unavailable; "
          "retry after the `Retry-After` header's seconds."},
    504: {"model": ErrorResponse, "description": "worker_timeout: past the hard timeout."},
}


def _responses(example: dict) -> dict[int | str, dict[str, Any]]:
    return {200: {"content": {"application/json": {"example": example}}}, **ERRORS}


def get_fk_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /v1/fk``."""
    return run_fk_job


def get_ik_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /v1/ik``."""
    return run_ik_job


def get_check_job() -> Callable[..., Any]:
    """The function a worker runs for ``POST /v1/check``."""
    return run_check_job


FKJobFn = Annotated[Callable[..., Any], Depends(get_fk_job)]
IKJobFn = Annotated[Callable[..., Any], Depends(get_ik_job)]
CheckJobFn = Annotated[Callable[..., Any], Depends(get_check_job)]


@router.post("/fk", response_model=FKResponse, responses=_responses(FK_RESPONSE_EXAMPLE),
             summary="Forward kinematics: the tool, the link frames and the collision capsules")
async def post_fk(
    body: Annotated[FKRequest, Body(openapi_examples={
        "upright": {"summary": "One configuration", "value": FK_EXAMPLE}})],
    settings: Settings,
    run: Runner,
    job_fn: FKJobFn,
) -> FKResponse:
    """For each configuration (radians, any finite values), the tool pose, every link frame and
    every collision capsule in the base frame (metres, quaternions [x, y, z, w])."""
    return FKResponse.model_validate(await run(job_fn, fk_job_from_request(body, settings)))


@router.post("/ik", response_model=IKResponse, responses=_responses(IK_RESPONSE_EXAMPLE),
             summary="Every IK branch of a fruit or a tool pose, with its collision status")
async def post_ik(
    body: Annotated[IKRequest, Body(openapi_examples={
        "fruit": {"summary": "The small tree's fruit, one foliage sphere", "value": IK_EXAMPLE}})],
    settings: Settings,
    run: Runner,
    job_fn: IKJobFn,
) -> IKResponse:
    """Every branch of the closed-form inverse kinematics: within the joint limits first
    (nearest `start` first), then those outside them; each with its clearances per kind and
    closest pair. An unreachable target is a 200 with `reachable: false` and `reason`."""
    return IKResponse.model_validate(await run(job_fn, ik_job_from_request(body, settings)))


@router.post("/check", response_model=CheckResponse, responses=_responses(CHECK_RESPONSE_EXAMPLE),
             summary="Is a configuration or a path free? Clearances and the first contact")
async def post_check(
    body: Annotated[CheckRequest, Body(openapi_examples={
        "path": {"summary": "The paper's start to its goal, straight, past a sphere",
                 "value": CHECK_EXAMPLE}})],
    settings: Settings,
    run: Runner,
    job_fn: CheckJobFn,
) -> CheckResponse:
    """`valid` when every configuration keeps `safety_margin` from the scene and the
    surroundings with no two links touching, and for a `path` every straight joint move
    between consecutive configurations is certified so (the planner's kernel, then coal).
    `contact` is the first place, in path order, that is not; `states` each configuration's
    clearances."""
    return CheckResponse.model_validate(await run(job_fn, check_job_from_request(body, settings)))
