"""A small typed client for the planning service, for the control computer (httpx).

    from citrus_planner_client import PlannerClient
    with PlannerClient("http://127.0.0.1:8000", api_key=None) as planner:
        plan = planner.plan({"start": [0.0] * 6, "fruit": {"position": [0.5, 0.02, 0.4]}})
    if plan.status == "reached":
        send_to_arm(plan.trajectory)   # a JointTrajectory: joint_names, points
        close_gripper()
        send_to_arm(plan.retreat)

``plan`` returns a ``PlanResponse`` (``/v1/plan``); a refused request raises ``PlannerError``
carrying the HTTP ``status_code``, the ``reason`` code, its ``moveit_error_code`` and the
``detail`` items. ``api_key``: sent as ``Authorization: Bearer <key>`` when the service has one.

Retries, at most ``max_retries`` of them and none that would end past ``deadline_s`` seconds
after the call began: a 503 (queue full, worker warming up) after its ``Retry-After`` seconds
(each wait capped at ``max_retry_wait_s``); a connection that failed before any answer came
(refused, reset, closed without a response: a replica that died or restarts) and a gateway's
502 (a load balancer whose replica went away) after an exponential back-off from
``backoff_s``. Re-sending a plan is safe: the service keeps no state between requests and
the same request (and seed) gives the same path. A read timeout is not retried (the plan may
still be running; ``timeout`` bounds it). ``AsyncPlannerClient`` is the same for asyncio.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import httpx

from pydantic import BaseModel

from citrus_planner_client.models import HealthResponse, PlanRequest, PlanResponse
from citrus_planner_client.models.cycle import CycleRequest, CycleResponse

DEFAULT_TIMEOUT = httpx.Timeout(30.0, connect=5.0)
"""Seconds: a plan's own budget is 1 s by default; the rest is room for queueing."""

API_PREFIX = "/v1"
"""The versioned planning routes the client calls."""

DEFAULT_DEADLINE_S = 60.0
"""Seconds from a call's start after which no retry is begun."""

_RETRIED_STATUS = frozenset({502, 503})
"""503: the service (or its worker pool) is full or not ready yet; 502: a gateway lost its
upstream. The service itself never answers 502: it means no answer came through (planned or
not, re-sending is safe)."""

_RETRIED_TRANSPORT = (httpx.ConnectError, httpx.RemoteProtocolError, httpx.ReadError,
                      httpx.WriteError)
"""Transport failures that end a connection without an answer (not timeouts)."""


class PlannerError(Exception):
    """The service refused or failed a request.

    ``status_code`` is the HTTP status (None when no response arrived), ``reason`` the
    machine-readable code (``start_in_collision``, ``fruit_unreachable``, ``queue_full``,
    ``worker_died``, ``connection_error``, ``timeout``, ``transport_error``...), ``detail`` the
    error items.
    """

    def __init__(
        self,
        message: str,
        *,
        status_code: int | None,
        reason: str,
        detail: list[dict] | None = None,
        retry_after_s: float | None = None,
        moveit_error_code: int | None = None,
    ) -> None:
        super().__init__(message)
        self.status_code = status_code
        self.reason = reason
        self.detail = detail or []
        self.retry_after_s = retry_after_s
        self.moveit_error_code = moveit_error_code
        """``moveit_msgs/MoveItErrorCodes`` of the refusal (None when no answer came)."""

    def __repr__(self) -> str:
        return f"PlannerError(status_code={self.status_code}, reason={self.reason!r}, {str(self)!r})"


def _payload(request: PlanRequest | CycleRequest | BaseModel | dict) -> dict:
    # any pydantic model, so the service's own app.models instances work as well as ours
    if isinstance(request, BaseModel):
        return request.model_dump(mode="json", exclude_none=True)
    return request


def _retry_after(response: httpx.Response) -> float | None:
    value = response.headers.get("Retry-After")
    try:
        return max(float(value), 0.0) if value is not None else None
    except ValueError:
        return None  # an HTTP date: not sent by this service; fall back to the back-off


def _error(response: httpx.Response) -> PlannerError:
    try:
        body = response.json()
    except ValueError:
        body = None
    reason, detail, message, code = "http_error", [], response.text[:200], None
    if isinstance(body, dict):
        reason = str(body.get("reason", reason))
        code = body.get("moveit_error_code") if isinstance(body.get("moveit_error_code"), int) \
            else None
        raw = body.get("detail")
        if isinstance(raw, list):
            detail = [d for d in raw if isinstance(d, dict)]
            if detail:
                first = detail[0]
                where = ".".join(str(p) for p in first.get("loc", []))
                message = f"{where}: {first.get('msg', '')}" if where else str(first.get("msg", ""))
        elif isinstance(raw, str):
            message = raw
    return PlannerError(
        f"HTTP {response.status_code} {reason}: {message}",
        status_code=response.status_code,
        reason=reason,
        detail=detail,
        retry_after_s=_retry_after(response),
        moveit_error_code=code,
    )


def _transport_error(exc: httpx.HTTPError) -> PlannerError:
    """``connection_error`` (retried) when the connection ended without an answer, ``timeout``
    (final) when one did not come in time, ``transport_error`` (final) for anything else."""
    if isinstance(exc, httpx.TimeoutException):
        reason = "timeout"
    elif isinstance(exc, _RETRIED_TRANSPORT):
        reason = "connection_error"
    else:
        reason = "transport_error"
    return PlannerError(f"{reason}: {exc!r}", status_code=None, reason=reason)


class _Base:
    def __init__(
        self,
        base_url: str,
        *,
        timeout: float | httpx.Timeout = DEFAULT_TIMEOUT,
        max_retries: int = 3,
        max_retry_wait_s: float = 5.0,
        backoff_s: float = 0.05,
        deadline_s: float = DEFAULT_DEADLINE_S,
        api_key: str | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.headers = {} if not api_key else {"Authorization": f"Bearer {api_key}"}
        self.timeout = timeout
        self.max_retries = max_retries
        self.max_retry_wait_s = max_retry_wait_s
        self.backoff_s = backoff_s
        self.deadline_s = deadline_s

    def _wait(self, error: PlannerError, attempt: int, started: float) -> float | None:
        """Seconds to wait before retrying ``error`` (``started``: the call's
        ``time.monotonic()``), or None when it is final."""
        retriable = error.status_code in _RETRIED_STATUS or error.reason == "connection_error"
        if not retriable or attempt >= self.max_retries:
            return None
        if error.status_code == 503 and error.retry_after_s is not None:
            wait = error.retry_after_s
        else:
            wait = self.backoff_s * 2**attempt
        wait = min(wait, self.max_retry_wait_s)
        if time.monotonic() + wait - started > self.deadline_s:
            return None
        return wait


class PlannerClient(_Base):
    """Synchronous client. Use it as a context manager or call ``close()``.

    ``transport`` lets tests plug in an ``httpx.MockTransport`` (or any httpx transport).
    """

    def __init__(self, base_url: str = "http://127.0.0.1:8000", *, transport: httpx.BaseTransport | None = None,
                 **options: Any) -> None:
        super().__init__(base_url, **options)
        self._http = httpx.Client(base_url=self.base_url, timeout=self.timeout,
                                  transport=transport, headers=self.headers)

    def plan(self, request: PlanRequest | dict) -> PlanResponse:
        """Plan; returns the typed response or raises ``PlannerError``."""
        response = self._send("POST", API_PREFIX + "/plan", json=_payload(request))
        return PlanResponse.model_validate_json(response.content)

    def plan_cycle(self, request: CycleRequest | dict) -> CycleResponse:
        """``POST /v1/plan/cycle``: the picking cycle of one fruit or several."""
        response = self._send("POST", API_PREFIX + "/plan/cycle", json=_payload(request))
        return CycleResponse.model_validate_json(response.content)

    def health(self) -> HealthResponse:
        """``GET /health`` (a 503 "unavailable" is returned, not raised)."""
        try:
            response = self._http.get("/health")
        except httpx.HTTPError as exc:
            raise _transport_error(exc) from exc
        if response.status_code not in (200, 503):
            raise _error(response)
        return HealthResponse.model_validate_json(response.content)

    def _send(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        attempt, started = 0, time.monotonic()
        while True:
            try:
                response = self._http.request(method, path, **kwargs)
            except httpx.HTTPError as exc:
                error = _transport_error(exc)
                error.__cause__ = exc
            else:
                if response.is_success:
                    return response
                error = _error(response)
            wait = self._wait(error, attempt, started)
            if wait is None:
                raise error
            time.sleep(wait)
            attempt += 1

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> "PlannerClient":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class AsyncPlannerClient(_Base):
    """asyncio client: ``async with AsyncPlannerClient(url) as planner: await planner.plan(...)``."""

    def __init__(self, base_url: str = "http://127.0.0.1:8000", *,
                 transport: httpx.AsyncBaseTransport | None = None, **options: Any) -> None:
        super().__init__(base_url, **options)
        self._http = httpx.AsyncClient(base_url=self.base_url, timeout=self.timeout,
                                       transport=transport, headers=self.headers)

    async def plan(self, request: PlanRequest | dict) -> PlanResponse:
        """Plan; returns the typed response or raises ``PlannerError``."""
        response = await self._send("POST", API_PREFIX + "/plan", json=_payload(request))
        return PlanResponse.model_validate_json(response.content)

    async def plan_cycle(self, request: CycleRequest | dict) -> CycleResponse:
        """``POST /v1/plan/cycle``: the picking cycle of one fruit or several."""
        response = await self._send("POST", API_PREFIX + "/plan/cycle", json=_payload(request))
        return CycleResponse.model_validate_json(response.content)

    async def health(self) -> HealthResponse:
        try:
            response = await self._http.get("/health")
        except httpx.HTTPError as exc:
            raise _transport_error(exc) from exc
        if response.status_code not in (200, 503):
            raise _error(response)
        return HealthResponse.model_validate_json(response.content)

    async def _send(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        attempt, started = 0, time.monotonic()
        while True:
            try:
                response = await self._http.request(method, path, **kwargs)
            except httpx.HTTPError as exc:
                error = _transport_error(exc)
                error.__cause__ = exc
            else:
                if response.is_success:
                    return response
                error = _error(response)
            wait = self._wait(error, attempt, started)
            if wait is None:
                raise error
            await asyncio.sleep(wait)
            attempt += 1

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> "AsyncPlannerClient":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()


__all__ = ["AsyncPlannerClient", "PlannerClient", "PlannerError"]
