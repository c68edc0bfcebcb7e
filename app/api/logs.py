"""One structured (JSON) log line per request, and the request id that ties it together.

``RequestLog`` is the outermost ASGI middleware. For every HTTP request it

- takes the client's ``X-Request-ID`` when it is sane (1-128 characters of ``A-Za-z0-9._:-``,
  starting with a letter or digit) or makes a fresh one (32 hex digits), returns it as the
  ``X-Request-ID`` response header on every answer, errors included, and keeps it in the
  request's state (``request_id(request)``);
- after the response, writes one line to the ``citrus_planner.access`` logger:

      {"ts": "2025-01-01T12:00:00.123Z", "level": "info", "logger": "citrus_planner.access",
       "msg": "request", "request_id": "...", "method": "POST", "path": "/plan",
       "status": 200, "duration_ms": 7.9, "client": "127.0.0.1", "plan_status": "reached",
       "planning_time_ms": 1.6, "worker_time_ms": 1.8}

  with ``reason`` (the error body's code) on refusals. Never the body, the query string or a
  header value: a request body is the customer's scene, and a header may carry the API key.

Routes and error handlers add fields with ``note(request, ...)``. The line goes to stderr
through its own handler (``install_access_log``), whatever the rest of the logging setup is.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import time
import uuid
from datetime import datetime, timezone
from typing import Any

from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

ACCESS_LOGGER = "citrus_planner.access"
REQUEST_ID_HEADER = "X-Request-ID"

_HEADER = REQUEST_ID_HEADER.lower().encode()
_SANE_ID = re.compile(rb"^[A-Za-z0-9][A-Za-z0-9._:-]{0,127}$")
_STATE_KEY = "citrus_log"
_HANDLER_MARK = "_citrus_access_handler"

access_log = logging.getLogger(ACCESS_LOGGER)


class JsonFormatter(logging.Formatter):
    """A record as one JSON object: time, level, logger, message and the record's ``fields``."""

    def format(self, record: logging.LogRecord) -> str:
        ts = datetime.fromtimestamp(record.created, tz=timezone.utc)
        line: dict[str, Any] = {
            "ts": ts.strftime("%Y-%m-%dT%H:%M:%S.") + f"{ts.microsecond // 1000:03d}Z",
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        line.update(getattr(record, "fields", None) or {})
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return json.dumps(line, separators=(",", ":"), default=str)


class RepeatFilter(logging.Filter):
    """Let the first of identical log lines through, then hold back the same line for
    ``window_s`` seconds and count it; the first one after the window carries the count
    (``repeated`` in its JSON, and in its message). Identical: same logger, level, message
    and exception type. Issue 15: with descriptors exhausted, the accept loop wrote the same
    traceback 190 000 times (77 MB) in minutes. ``clock``: seconds, monotonic (a test's own)."""

    def __init__(self, window_s: float = 10.0, max_lines: int = 1024,
                 clock=time.monotonic) -> None:
        super().__init__()
        self.window_s = window_s
        self.max_lines = max_lines
        self._clock = clock
        self._seen: dict[tuple, list] = {}  # key -> [window start, held back]

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[0].__name__ if record.exc_info and record.exc_info[0] else None
        try:
            text = record.getMessage()
        except Exception:  # a malformed record: let the handler report it
            return True
        key = (record.name, record.levelno, text, exc)
        now = self._clock()
        seen = self._seen.get(key)
        if seen is not None and now - seen[0] < self.window_s:
            seen[1] += 1
            return False
        held = seen[1] if seen is not None else 0
        if len(self._seen) >= self.max_lines:
            self._seen = {k: v for k, v in self._seen.items() if now - v[0] < self.window_s}
            if len(self._seen) >= self.max_lines:
                self._seen.clear()
        self._seen[key] = [now, 0]
        if held:
            record.msg, record.args = f"{text} (and {held} identical lines in the last " \
                f"{self.window_s:g} s, held back)", ()
            fields = dict(getattr(record, "fields", None) or {})
            fields["repeated"] = held
            record.fields = fields
        return True


def install_access_log(enabled: bool) -> None:
    """Give the access logger its own JSON handler on stderr (once per process), or mute it."""
    access_log.propagate = False
    if not any(getattr(h, _HANDLER_MARK, False) for h in access_log.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(JsonFormatter())
        setattr(handler, _HANDLER_MARK, True)
        access_log.addHandler(handler)
    access_log.setLevel(logging.INFO if enabled else logging.CRITICAL + 1)


def request_id_of(headers: list[tuple[bytes, bytes]]) -> str:
    """The client's request id when it is sane, else a fresh one."""
    for name, value in headers:
        if name == _HEADER:
            if _SANE_ID.match(value):
                return value.decode("ascii")
            break
    return uuid.uuid4().hex


def _fields(scope: Scope) -> dict[str, Any]:
    state = scope.setdefault("state", {})
    return state.setdefault(_STATE_KEY, {})


def note(request: Request, **fields: Any) -> None:
    """Add ``fields`` to this request's log line (a route's planning time, a handler's reason)."""
    _fields(request.scope).update(fields)


def note_scope(scope: Scope, **fields: Any) -> None:
    """``note`` for ASGI middleware, which has the scope and no ``Request``."""
    _fields(scope).update(fields)


def request_id(request: Request) -> str | None:
    """The id ``RequestLog`` gave this request (None outside the middleware, e.g. in a unit test)."""
    return _fields(request.scope).get("request_id")


class RequestLog:
    """ASGI middleware: request id in and out, one JSON log line per HTTP request."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        rid = request_id_of(scope.get("headers") or [])
        fields = _fields(scope)
        fields["request_id"] = rid
        status: int | None = None

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != _HEADER]
                headers.append((_HEADER, rid.encode("ascii")))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except BaseException:
            if status is None:
                status = 500  # the server-error handler outside us answered (or nobody could)
                # and with it the reason its body gives (issue 15: the line had none)
                fields.setdefault("reason", "internal_error")
            raise
        finally:
            if access_log.isEnabledFor(logging.INFO):
                client = scope.get("client")
                line = {
                    "request_id": rid,
                    "method": scope.get("method"),
                    "path": scope.get("path"),
                    "status": status,
                    "duration_ms": round((time.perf_counter() - t0) * 1e3, 3),
                    "client": client[0] if client else None,
                }
                line.update((k, v) for k, v in fields.items() if k not in line)
                access_log.info("request", extra={"fields": line})


def document_request_id(schema: dict[str, Any]) -> None:
    """Declare the optional ``X-Request-ID`` request header and its echo on every operation."""
    parameter = {
        "name": REQUEST_ID_HEADER,
        "in": "header",
        "required": False,
        "description": "Your id for this request (1-128 of A-Za-z0-9._:-, starting with a "
        "letter or digit), echoed in the response header and the service log; anything else "
        "is replaced by a fresh id.",
        "schema": {"type": "string"},
    }
    echo = {"description": "The request's id (yours when sane, else a fresh one).",
            "schema": {"type": "string"}}
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            operation.setdefault("parameters", []).append(dict(parameter))
            for response in operation.get("responses", {}).values():
                response.setdefault("headers", {})[REQUEST_ID_HEADER] = dict(echo)
