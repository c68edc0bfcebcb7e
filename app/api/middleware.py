"""The service's own ASGI middleware: the body size limit and the admission gate.

Both answer before FastAPI parses a body, so they are ASGI middleware, not dependencies; the
error bodies they send come from ``app.api.errors`` (the same JSON as every other error).
Their order, and that of the others (request log, CORS, bearer key), is set in
``app.api.main.create_app``.
"""

from __future__ import annotations

import asyncio
import email.message
import json
from collections.abc import Callable, Coroutine
from typing import Any

import jiter
from fastapi import Request, Response
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import body_too_large_body, error_body, error_item, overload
from app.api.logs import note_scope
from app.api.pool import PoolBusy, PoolUnavailable, current_admission


# -- the body size limit ------------------------------------------------------------------------


class BodySizeLimit:
    """ASGI middleware: refuse a request body over ``max_bytes`` with 413 ``body_too_large``.

    A declared ``Content-Length`` over the limit is refused before reading; a chunked body is
    read up to the limit and refused as soon as it passes it. The body read is replayed to the
    app, so memory stays bounded by ``max_bytes``.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            await self._refuse(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                break  # a disconnect: let the app see it
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(scope, receive, send)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        note_scope(scope, reason="body_too_large")
        response = JSONResponse(
            status_code=413,
            content=body_too_large_body(self.max_bytes),
            headers={"Connection": "close"},
        )
        await response(scope, receive, send)


# -- shedding load before the body is read --------------------------------------------------------


class AdmissionGate:
    """ASGI middleware: every POST (every planning route) takes its pool admission slot as soon
    as its body has been read (``BodySizeLimit`` sits outside), before it is parsed or
    validated; at capacity it gets 503 ``queue_full`` with ``Retry-After`` at once. A burst
    of requests is then shed for the cost of reading their bodies, and the admitted ones keep
    their latency. ``WorkerPool.run`` takes the slot over (it finds it in
    ``current_admission``, so a new planning route needs nothing for it); a request refused
    before that (422, 413) gives it back here when it ends.

    The slot is taken after the body is complete, so a client that trickles its body in slowly
    cannot hold one.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        pool = None
        if scope["type"] == "http" and scope.get("method") == "POST" and "app" in scope:
            pool = getattr(scope["app"].state, "pool", None)
        if pool is None:
            await self.app(scope, receive, send)
            return
        try:
            admission = pool.admit()
        except (PoolBusy, PoolUnavailable) as exc:
            reason, body, headers = overload(exc)
            note_scope(scope, reason=reason)
            await JSONResponse(status_code=503, content=body, headers=headers)(scope, receive, send)
            return
        token = current_admission.set(admission)
        try:
            await self.app(scope, receive, send)
        finally:
            current_admission.reset(token)
            if not admission.owned_by_pool:
                admission.release()


# -- duplicate keys --------------------------------------------------------------------------------


class _Twice(dict):
    """A JSON object in which ``key`` appeared more than once."""

    key: str


def _unique_pairs(pairs: list[tuple[str, object]]) -> dict:
    out = dict(pairs)
    if len(out) == len(pairs):
        return out
    seen: set[str] = set()
    twice = _Twice(out)
    for k, _ in pairs:
        if k in seen:
            twice.key = k
            break
        seen.add(k)
    return twice


def _first_twice(value: object, path: list) -> list | None:
    """The path (document order) to the first key given twice, or None."""
    if isinstance(value, dict):
        if isinstance(value, _Twice):
            return [*path, value.key]
        for k, v in value.items():
            found = _first_twice(v, [*path, k])
            if found is not None:
                return found
    elif isinstance(value, list):
        for i, v in enumerate(value):
            found = _first_twice(v, [*path, i])
            if found is not None:
                return found
    return None


def duplicate_key(body: bytes) -> list | None:
    """Where a JSON ``body`` gives one object a key twice (the path to it), else None (also
    when it is not JSON at all: FastAPI's parser reports that with its position). One parse
    with an ``object_pairs_hook``, as fast as a plain ``json.loads`` (3.7 ms both for a
    2000-sphere scene); the walk for the path runs only when there is a duplicate."""
    twice = False

    def hook(pairs):
        nonlocal twice
        out = _unique_pairs(pairs)
        twice = twice or isinstance(out, _Twice)
        return out

    try:
        value = json.loads(body, object_pairs_hook=hook)
    except (ValueError, RecursionError):
        return None
    return _first_twice(value, []) if twice else None


def _is_json(headers: list[tuple[bytes, bytes]]) -> bool:
    """Whether FastAPI will parse the body as JSON (its own test: application/json or
    application/*+json, in any case)."""
    for name, value in headers:
        if name == b"content-type":
            message = email.message.Message()
            message["content-type"] = value.decode("latin-1")
            subtype = message.get_content_subtype()
            return message.get_content_maintype() == "application" and (
                subtype == "json" or subtype.endswith("+json"))
    return False


PARSED_BODY = "citrus.parsed_body"
"""Scope key: ``(body, value)``, the JSON body ``DuplicateKeys`` parsed, for ``ParsedBodyRoute``."""

_UNPARSED = object()


def parse_body(body: bytes) -> tuple[Any, list | None]:
    """``(value, None)`` for a JSON ``body`` whose objects give each key once; ``(_UNPARSED,
    path)`` when one gives a key twice (the path to it, ``duplicate_key``); ``(_UNPARSED,
    None)`` for the rest of what jiter does not take, left to FastAPI's parser
    (``json.loads``), which then answers as it would have: its error with the position, or
    the value.

    jiter is the parser of pydantic's core: it finds a repeated key as it parses, ~50 us for a
    hard canopy's 6.7 kB where ``json.loads`` with a Python hook per object took ~280 us, and
    FastAPI's own ``json.loads`` (~200 us) is not run again (``ParsedBodyRoute``). Whatever it
    parses, it parses as ``json.loads`` does (``tests/api/test_middleware.py``); what it refuses
    that ``json.loads`` takes (a UTF-8 byte order mark, nesting past 200, a lone surrogate) goes
    the old way."""
    try:
        return jiter.from_json(body, catch_duplicate_keys=True, cache_mode="keys"), None
    except ValueError:
        # a repeated key, or a body jiter does not take: the old check (whatever jiter's
        # message says), which finds a repeated key in what json.loads takes too
        return _UNPARSED, duplicate_key(body)


class ParsedBodyRoute(APIRoute):
    """An ``APIRoute`` whose handler reads the JSON body ``DuplicateKeys`` parsed (FastAPI's
    custom request class pattern) instead of parsing it a second time."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def parsed(request: Request) -> Response:
            return await handler(_ParsedRequest(request.scope, request.receive))

        return parsed


class _ParsedRequest(Request):
    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            body = await self.body()
            hit = self.scope.get(PARSED_BODY)
            if hit is not None and hit[0] == body:
                self._json = hit[1]
            else:
                self._json = json.loads(body)
        return self._json


class DuplicateKeys:
    """ASGI middleware: a JSON body that gives one object the same key twice is refused with 422
    ``invalid_request`` (type ``duplicate_key``) naming the key, where ``json.loads`` would keep
    the last one silently (issue 15: ``{"start": [...], "start": [...]}`` planned from the
    second). It reads the body ``BodySizeLimit`` has already bounded, parses it once
    (``parse_body``: the value is left in the scope for ``ParsedBodyRoute``) and replays it."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in ("POST", "PUT", "PATCH") \
                or not _is_json(scope.get("headers") or []):
            await self.app(scope, receive, send)
            return
        chunks: list[bytes] = []
        more = True
        first: Message | None = None
        while more:
            message = await receive()
            if message["type"] != "http.request":
                first = message  # a disconnect: let the app see it
                break
            chunks.append(message.get("body", b""))
            more = message.get("more_body", False)
        body = b"".join(chunks)
        value, where = parse_body(body) if first is None else (_UNPARSED, None)
        if value is not _UNPARSED:
            scope[PARSED_BODY] = (body, value)
        if where is not None:
            key = where[-1]
            note_scope(scope, reason="invalid_request")
            item = error_item(["body", *where], f"the key {key!r} is given twice in one object; "
                              "each key may appear once (which one counts would be a guess)",
                              "invalid_request", "duplicate_key")
            await JSONResponse(status_code=422, content=error_body([item]))(scope, receive, send)
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                if first is not None:
                    return first
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


# -- the end of the graceful window ---------------------------------------------------------------


class ShutdownGuard:
    """ASGI middleware: a request still running when uvicorn's graceful shutdown window ends is
    cancelled by uvicorn, which then answers a text/plain 500; this answers the service's JSON
    503 ``unavailable`` with ``Retry-After`` and ``Connection: close`` instead (issue 15).

    uvicorn cancels a request's task for nothing else (a client that leaves is an
    ``http.disconnect`` message, not a cancellation), so a cancellation before the response
    has started is the end of the window. The cancellation is not passed on: the task ends
    with the answer sent, and its work (the pool's job) has been cancelled on the way out.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def watch(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, watch)
        except asyncio.CancelledError:
            if started:
                raise
            pool = getattr(getattr(scope.get("app"), "state", None), "pool", None)
            exc = PoolUnavailable("the service stopped before this request was answered",
                                  getattr(pool, "retry_after_s", 1))
            reason, body, headers = overload(exc)
            note_scope(scope, reason=reason)
            await JSONResponse(status_code=503, content=body,
                               headers={**headers, "Connection": "close"})(scope, receive, send)


__all__ = ["AdmissionGate", "BodySizeLimit", "DuplicateKeys", "ParsedBodyRoute", "ShutdownGuard",
           "duplicate_key", "parse_body"]
