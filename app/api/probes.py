"""Probes for an orchestrator: ``/livez`` (restart me?) and ``/readyz`` (send me traffic?), and
``HEAD /health``.

- ``GET|HEAD /livez``: 200 while the process serves and its pool has not failed to start; 503
  once it has (restarting the process is then the remedy). A slow start is alive, not dead.
- ``GET|HEAD /readyz``: 200 once every worker has warmed up (the first request pays no
  compilation) and while at least one can plan; 503 while starting, when none is left, and
  while shutting down, so a load balancer stops sending before the pool closes.
- ``HEAD /health``: ``GET /health``'s status code without its body (FastAPI answers 405 to
  HEAD on a GET route; curl -I and some balancers probe with HEAD).

Like ``/health`` they are open (no API key) and cheap: no worker is involved.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel, Field

from app.api.lifecycle import lifecycle_of

PROBE_PATHS = frozenset({"/livez", "/readyz"})

router = APIRouter()


class ProbeResponse(BaseModel):
    """What a probe found."""

    status: Literal["alive", "ready", "starting", "unavailable", "stopping", "failed"] = Field(
        description="alive (/livez ok), ready (/readyz ok), starting (workers warming up), "
        "unavailable (no worker can plan), stopping (shutting down), failed (the pool could "
        "not start)."
    )
    workers_alive: int = Field(description="Worker processes alive and warm.")
    workers: int = Field(description="Configured number of worker processes.")


def _pool_counts(request: Request) -> tuple[int, int, bool]:
    pool = getattr(request.app.state, "pool", None)
    if pool is None:
        return 0, 0, False
    stats = pool.stats()
    return stats.alive, stats.size, stats.running


def readiness(request: Request) -> str:
    """``ready``, or why not: ``starting``, ``unavailable``, ``stopping``, ``failed``."""
    phase = lifecycle_of(request.app).phase
    if phase != "ready":
        return phase
    alive, _, running = _pool_counts(request)
    return "ready" if running and alive > 0 else "unavailable"


_PROBE_RESPONSES = {503: {"model": ProbeResponse, "description": "Not (or no longer) so."}}


@router.head("/livez", include_in_schema=False)
@router.get("/livez", response_model=ProbeResponse, responses=_PROBE_RESPONSES,
            summary="Liveness: is the process worth keeping (HEAD too)")
async def livez(request: Request, response: Response) -> ProbeResponse:
    alive, size, _ = _pool_counts(request)
    failed = lifecycle_of(request.app).phase == "failed"
    if failed:
        response.status_code = 503
    return ProbeResponse(status="failed" if failed else "alive", workers_alive=alive,
                         workers=size)


@router.head("/readyz", include_in_schema=False)
@router.get("/readyz", response_model=ProbeResponse, responses=_PROBE_RESPONSES,
            summary="Readiness: may it receive requests (HEAD too)")
async def readyz(request: Request, response: Response) -> ProbeResponse:
    alive, size, _ = _pool_counts(request)
    status = readiness(request)
    if status != "ready":
        response.status_code = 503
    return ProbeResponse(status=status, workers_alive=alive, workers=size)  # type: ignore[arg-type]


@router.head("/health", include_in_schema=False)
async def head_health(request: Request) -> Response:
    # the status code GET /health gives: 503 exactly when no worker can plan
    alive, _, running = _pool_counts(request)
    return Response(status_code=200 if running and alive > 0 else 503)
