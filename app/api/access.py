"""Who may call the service: an optional bearer API key, and CORS only when configured.

- ``CITRUS_API_KEY`` set: every route except the open ones (``/health``, the docs and the
  OpenAPI document) requires ``Authorization: Bearer <key>``; anything else gets 401
  ``unauthorized`` with ``WWW-Authenticate: Bearer`` before the body is read or a route is
  looked up (so a future ``/plan/cycle`` is protected without a line of its own, and an
  unknown path answers 401, not 404: a stranger learns nothing about the routes). The key is
  compared in constant time (``hmac.compare_digest`` on SHA-256 digests, so not even its length
  leaks). The OpenAPI document then declares the bearer scheme on the protected operations.
- ``CITRUS_CORS_ORIGINS`` empty (the default): no CORS middleware at all, so a browser on
  another origin cannot read any answer. Set: Starlette's ``CORSMiddleware`` for exactly those
  origins, methods GET and POST, headers ``Authorization``, ``Content-Type``, ``X-Request-ID``.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI
from fastapi.responses import JSONResponse
from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

from app.api.logs import REQUEST_ID_HEADER, note_scope
from app.models import moveit

OPEN_PATHS = frozenset({"/health", "/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json"})
"""Routes that never need the key: readiness probes and the API's own description."""

SCHEME_NAME = "bearerAuth"


def _digest(value: bytes) -> bytes:
    return hashlib.sha256(value).digest()


def unauthorized_body(msg: str) -> dict[str, Any]:
    code = moveit.code_for("unauthorized")
    item = {"loc": ["header", "Authorization"], "msg": msg, "type": "unauthorized",
            "reason": "unauthorized", "moveit_error_code": code}
    return {"detail": [item], "reason": "unauthorized", "moveit_error_code": code}


class BearerAuth:
    """ASGI middleware: refuse any request to a protected path without the right bearer key."""

    def __init__(self, app: ASGIApp, api_key: str, open_paths: Iterable[str] = OPEN_PATHS) -> None:
        self.app = app
        self._key_digest = _digest(api_key.encode("ascii"))
        self.open_paths = frozenset(open_paths)

    def _authorized(self, scope: Scope) -> tuple[bool, bool]:
        """(authorized, a credential was offered)."""
        for name, value in scope.get("headers") or []:
            if name == b"authorization":
                scheme, _, token = value.strip().partition(b" ")
                if scheme.lower() != b"bearer":
                    return False, True
                return hmac.compare_digest(_digest(token.strip()), self._key_digest), True
        return False, False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("path") in self.open_paths:
            await self.app(scope, receive, send)
            return
        ok, offered = self._authorized(scope)
        if ok:
            await self.app(scope, receive, send)
            return
        if offered:  # RFC 6750 section 3.1
            challenge = 'Bearer realm="citrus-planner", error="invalid_token"'
            msg = "the bearer token is not valid for this service"
        else:
            challenge = 'Bearer realm="citrus-planner"'
            msg = "this service requires 'Authorization: Bearer <API key>'"
        note_scope(scope, reason="unauthorized")
        response = JSONResponse(
            status_code=401, content=unauthorized_body(msg),
            headers={"WWW-Authenticate": challenge},
        )
        await response(scope, receive, send)


def install_cors(app: FastAPI, origins: list[str]) -> None:
    """Browsers on ``origins`` may call the service (nothing is added when it is empty)."""
    if not origins:
        return
    app.add_middleware(
        CORSMiddleware,
        allow_origins=origins,
        allow_methods=["GET", "POST"],
        allow_headers=["Authorization", "Content-Type", REQUEST_ID_HEADER],
        expose_headers=[REQUEST_ID_HEADER, "Retry-After"],
        allow_credentials=False,  # bearer keys, not cookies
        max_age=600,
    )


def document_security(schema: dict[str, Any], open_paths: Iterable[str] = OPEN_PATHS) -> None:
    """Declare the bearer scheme, and a 401, on every protected operation of an OpenAPI dict."""
    open_paths = frozenset(open_paths)
    components = schema.setdefault("components", {})
    components.setdefault("securitySchemes", {})[SCHEME_NAME] = {
        "type": "http",
        "scheme": "bearer",
        "description": "The service's API key (CITRUS_API_KEY).",
    }
    for path, operations in schema.get("paths", {}).items():
        if path in open_paths:
            continue
        for operation in operations.values():
            operation["security"] = [{SCHEME_NAME: []}]
            operation.setdefault("responses", {})["401"] = {
                "description": "Missing or wrong API key (unauthorized); see WWW-Authenticate.",
                "content": {"application/json": {
                    "schema": {"$ref": "#/components/schemas/ErrorResponse"}}},
            }
