"""Every failure as HTTP, in one place: ``{"detail": [{"loc", "msg", "type", "reason"}], "reason"}``.

- pydantic's validation errors keep FastAPI's 422 shape; each item and the body gain a
  ``reason`` code, the same codes the planning core uses (``non_finite``, ``wrong_shape``,
  ``invalid_geometry``, ``invalid_settings``), ``invalid_request`` for the rest;
- the core's ``PlannerInputError`` subclasses: 422 with their ``reason`` and ``field`` as ``loc``;
- the pool: 503 ``queue_full``/``queue_timeout``/``unavailable`` with ``Retry-After``,
  500 ``worker_died``, 504 ``worker_timeout``, 500 ``internal_error``;
- a body over ``max_body_bytes``: 413 ``body_too_large`` (built here, sent by
  ``app.api.middleware.BodySizeLimit``).

The body builders are plain functions so that ``citrus-planner plan`` and the middleware
(``app.api.middleware``) send the same JSON.
"""

from __future__ import annotations

import logging
import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.pool import (
    PoolBusy,
    PoolUnavailable,
    QueueTimeout,
    WorkerDied,
    WorkerError,
    WorkerTimeout,
)
from app.api.logs import REQUEST_ID_HEADER, note, request_id
from app.core.errors import PlannerInputError, SettingsError
from app.models import moveit

log = logging.getLogger("citrus_planner.api")

CLIENT_CLOSED_REQUEST = 499
"""Status logged for a request whose client left before the answer (nginx's convention); the
client never sees it."""


class ClientDisconnected(Exception):
    """The client closed the connection before its answer was ready."""


def error_body(items: list[dict]) -> dict:
    """The error JSON: the items, each with its ``moveit_error_code`` beside its reason, and
    the first one's reason and code at the top level."""
    for item in items:
        item.setdefault("moveit_error_code", moveit.code_for(item["reason"], item.get("loc", ())))
    reason = items[0]["reason"] if items else "invalid_request"
    code = items[0]["moveit_error_code"] if items else moveit.code_for(reason)
    return {"detail": items, "reason": reason, "moveit_error_code": code}


def error_item(loc: list, msg: str, reason: str, type_: str | None = None) -> dict:
    return {"loc": loc, "msg": msg, "type": type_ or reason, "reason": reason}


# -- pydantic's errors ----------------------------------------------------------------------

_SHAPE_TYPES = {"too_short", "too_long"}
_BOUND_TYPES = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}
_CUSTOM_REASONS = {
    "too_many_primitives": "invalid_geometry",
    "zero_approach": "invalid_geometry",
    "fruit_or_goal": "invalid_request",
}


def _reason_for(error: dict) -> str:
    """Our reason code for one pydantic error (by its type and where it is)."""
    kind, loc = error["type"], [p for p in error["loc"] if isinstance(p, str)]
    if kind in _CUSTOM_REASONS:
        return _CUSTOM_REASONS[kind]
    if kind == "finite_number":
        return "non_finite"
    if kind in _SHAPE_TYPES:
        if loc and loc[-1] in ("spheres", "segments"):
            return "invalid_geometry"  # more primitives than the documented maximum
        return "wrong_shape"
    if kind in _BOUND_TYPES:
        if "planner" in loc:
            return "invalid_settings"
        if "scene" in loc or "fruit" in loc:
            return "invalid_geometry"
    return "invalid_request"


def validation_items(errors: list[dict]) -> list[dict]:
    """pydantic's error list in our shape: loc, msg, type, ctx kept; input and url dropped."""
    items = []
    for e in errors:
        item = {"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"], "reason": _reason_for(e)}
        if e.get("ctx"):
            item["ctx"] = jsonable_encoder(e["ctx"], custom_encoder={Exception: str})
        items.append(item)
    return items


def validation_error_body(exc: ValidationError | RequestValidationError, prefix: tuple = ()) -> dict:
    errors = exc.errors()
    if prefix:
        errors = [{**e, "loc": (*prefix, *e["loc"])} for e in errors]
    return error_body(validation_items(errors))


# -- the core's errors --------------------------------------------------------------------------

_SETTINGS_NAMES = {
    "goal_tolerance": "goal_tolerance_deg",
    "time_budget_s": "time_budget_ms",
}
_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def core_loc(exc: PlannerInputError) -> list:
    """The request path of a core error's ``field``: ``spheres[3].radius`` ->
    ``["body", "scene", "spheres", 3, "radius"]``, ``loop.max_step`` -> ``["body", "planner",
    "max_step"]``."""
    if not exc.field:
        return ["body"]
    parts: list[str | int] = [
        name if name else int(index) for name, index in _TOKEN.findall(exc.field)
    ]
    if isinstance(exc, SettingsError) and parts and parts[0] == "motion":
        return ["body", *parts]  # the request's own motion group, not a planner setting
    if isinstance(exc, SettingsError):
        name = str(parts[-1])
        return ["body", "planner", _SETTINGS_NAMES.get(name, name)]
    if parts and parts[0] in ("spheres", "segments"):
        parts = ["scene", *parts]
    return ["body", *parts]


def core_error_body(exc: PlannerInputError) -> dict:
    return error_body([error_item(core_loc(exc), exc.message, exc.reason)])


# -- handlers -----------------------------------------------------------------------------------


def _json(request: Request, status: int, body: dict,
          headers: dict[str, str] | None = None) -> JSONResponse:
    note(request, reason=body.get("reason"))
    return JSONResponse(status_code=status, content=body, headers=headers)


def _retry(seconds: int) -> dict[str, str]:
    return {"Retry-After": str(int(seconds))}


async def _on_validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    return _json(request, 422, validation_error_body(exc))


async def _on_input(request: Request, exc: PlannerInputError) -> JSONResponse:
    return _json(request, 422, core_error_body(exc))


def overload(exc: PoolBusy | PoolUnavailable) -> tuple[str, dict, dict[str, str]]:
    """``(reason, body, headers)`` of the 503 for a pool that cannot take a request: the one
    builder for the handlers here and for ``app.api.middleware.AdmissionGate``."""
    if isinstance(exc, QueueTimeout):
        reason = "queue_timeout"
    elif isinstance(exc, PoolBusy):
        reason = "queue_full"
    else:
        reason = "unavailable"
    return reason, error_body([error_item([], str(exc), reason)]), _retry(exc.retry_after_s)


async def _on_overload(request: Request, exc: PoolBusy | PoolUnavailable) -> JSONResponse:
    _, body, headers = overload(exc)
    return _json(request, 503, body, headers)


async def _on_died(request: Request, exc: WorkerDied) -> JSONResponse:
    msg = f"{exc}; it is being replaced, other requests are unaffected"
    return _json(request, 500, error_body([error_item([], msg, "worker_died")]))


async def _on_timeout(request: Request, exc: WorkerTimeout) -> JSONResponse:
    return _json(request, 504, error_body([error_item([], str(exc), "worker_timeout")]))


async def _on_worker_error(request: Request, exc: WorkerError) -> JSONResponse:
    msg = f"unexpected error in the planner ({exc.type_name}); see the service log"
    return _json(request, 500, error_body([error_item([], msg, "internal_error")]))


_UNPARSABLE = (UnicodeDecodeError, RecursionError, ValueError)
"""What FastAPI's body parser raises besides JSONDecodeError: bytes that are not UTF-8, arrays
nested past the recursion limit, an integer of more than 4300 digits. FastAPI turns them into
a bare 400; they are malformed JSON like any other, so they get its 422."""


async def _on_http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400 and isinstance(exc.__cause__, _UNPARSABLE):
        msg = f"the body is not valid JSON ({type(exc.__cause__).__name__})"
        return _json(request, 422, error_body([
            error_item(["body"], msg, "invalid_request", "json_invalid")]))
    reason = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    return _json(request, exc.status_code, error_body([error_item([], str(exc.detail), reason)]),
                 getattr(exc, "headers", None))


async def _on_disconnected(request: Request, exc: ClientDisconnected) -> JSONResponse:
    body = error_body([error_item([], "the client closed the connection", "client_disconnected")])
    return _json(request, CLIENT_CLOSED_REQUEST, body)


async def _on_unexpected(request: Request, exc: Exception) -> JSONResponse:
    rid = request_id(request)
    log.exception("unhandled error on %s %s (request %s)", request.method, request.url.path, rid)
    msg = f"unexpected error in the service ({type(exc).__name__}); see the service log"
    # this handler answers from outside the middleware, so it sets the request id itself
    headers = {REQUEST_ID_HEADER: rid} if rid else None
    return _json(request, 500, error_body([error_item([], msg, "internal_error")]), headers)


def install_handlers(app: FastAPI) -> None:
    """Register every handler above on ``app``."""
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(PlannerInputError, _on_input)
    app.add_exception_handler(PoolBusy, _on_overload)
    app.add_exception_handler(PoolUnavailable, _on_overload)
    app.add_exception_handler(WorkerDied, _on_died)
    app.add_exception_handler(WorkerTimeout, _on_timeout)
    app.add_exception_handler(WorkerError, _on_worker_error)
    app.add_exception_handler(StarletteHTTPException, _on_http)
    app.add_exception_handler(ClientDisconnected, _on_disconnected)
    app.add_exception_handler(Exception, _on_unexpected)


def body_too_large_body(max_bytes: int) -> dict[str, Any]:
    msg = f"request body exceeds {max_bytes} bytes (CITRUS_MAX_BODY_BYTES)"
    return error_body([error_item(["body"], msg, "body_too_large")])
