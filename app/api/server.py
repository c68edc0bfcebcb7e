"""The HTTP server's side of reliability: uvicorn's HTTP/1.1 protocol with bounds on idle and
slow connections (issue 15, item 3), and the uvicorn options ``citrus-planner serve`` uses.

uvicorn leaves three holes that no ASGI middleware can close, because they happen before a
request reaches the app:

- **slow headers** (slowloris): a connection that sends its request line and headers a byte at
  a time is held for ever; uvicorn's ``timeout_keep_alive`` only runs between requests (any
  byte cancels it) and ``h11_max_incomplete_event_size`` bounds the headers' size, not their
  time. ``GuardedH11Protocol`` gives every request ``read_timeout_s`` to arrive, headers and
  body, counted from the connection's opening or the end of the previous response; past it
  the connection gets a JSON 408 ``request_timeout`` and is closed. A request that has fully
  arrived is never cut, however long it plans.
- **idle connections**: a connection that never sends anything is closed at the same timeout;
  and at most ``max_connections`` are open at once: one more is answered a JSON 503
  ``too_many_connections`` with ``Retry-After`` and closed at once, so idle clients cannot
  exhaust the process's descriptors (the pool needs some to replace a worker: ``Pipe()``
  raised EMFILE in issue 15's run). uvicorn's own ``limit_concurrency`` was not used: it
  accepts the connection anyway and answers a text/plain 503.
- **malformed requests** get uvicorn's text/plain 400; here the JSON error shape, reason
  ``invalid_request``, type ``http_invalid``.

The class is h11's: ``citrus-planner serve`` names it as uvicorn's ``http`` protocol, so
httptools, if installed, is not used.
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from app.api.errors import error_body, error_item
from app.api.settings import ServiceSettings

log = logging.getLogger("citrus_planner.server")


def _raw_response(status: int, phrase: str, reason: str, msg: str,
                  headers: dict[str, str] | None = None) -> bytes:
    """A complete HTTP/1.1 response with the service's error JSON, closing the connection."""
    body = json.dumps(error_body([error_item([], msg, reason)]), separators=(",", ":")).encode()
    lines = [f"HTTP/1.1 {status} {phrase}", "content-type: application/json",
             f"content-length: {len(body)}", "connection: close"]
    lines += [f"{k}: {v}" for k, v in (headers or {}).items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode("latin-1") + body


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a read timeout per request and a cap on connections.

    Configure it by subclassing (``protocol_class``): uvicorn instantiates the class itself.
    """

    max_connections: int = 256
    read_timeout_s: float = 10.0
    retry_after_s: int = 1

    _read_timer: asyncio.TimerHandle | None = None
    _got_bytes: bool = False
    _answered: bool = False

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        if len(self.connections) > self.max_connections:
            log.warning("refused a connection: %d open, at most %d", len(self.connections) - 1,
                        self.max_connections)
            transport.write(_raw_response(
                503, "Service Unavailable", "too_many_connections",
                f"more than {self.max_connections} connections are open; retry later",
                {"retry-after": str(int(self.retry_after_s))}))
            transport.close()
            return
        self._arm()

    def data_received(self, data: bytes) -> None:
        self._got_bytes = True
        super().data_received(data)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._answered = True
        self._arm()  # the next request on this connection has its own read timeout

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def send_400_response(self, msg: str) -> None:
        # uvicorn's is text/plain; h11 has seen a protocol error, so write the bytes directly
        self._disarm()
        self.transport.write(_raw_response(400, "Bad Request", "invalid_request",
                                           f"not a valid HTTP/1.1 request ({msg})"))
        self.transport.close()

    # -- the read timeout -----------------------------------------------------------------

    def _arm(self) -> None:
        self._disarm()
        self._got_bytes = False
        if not self.transport.is_closing():
            self._read_timer = self.loop.call_later(self.read_timeout_s, self._read_timed_out)

    def _disarm(self) -> None:
        if self._read_timer is not None:
            self._read_timer.cancel()
            self._read_timer = None

    def _read_timed_out(self) -> None:
        """The request (headers, or its body) has not fully arrived in time: 408 and close.
        A request received in full (``their_state`` DONE) is left alone."""
        self._read_timer = None
        if self.transport.is_closing():
            return
        state = self.conn.their_state
        if state is h11.IDLE and not self._got_bytes:
            if not self._answered:
                self.transport.close()  # opened, and nothing sent since
            return  # idle after an answer: uvicorn's keep-alive timeout closes it
        if state not in (h11.IDLE, h11.SEND_BODY):
            return
        if self.cycle is not None and self.cycle.response_started:
            self.transport.close()
            return
        what = "headers" if state is h11.IDLE else "body"
        log.warning("closed a connection whose request %s did not arrive within %g s", what,
                    self.read_timeout_s)
        self.transport.write(_raw_response(
            408, "Request Timeout", "request_timeout",
            f"the request's {what} did not arrive within {self.read_timeout_s:g} s"))
        self.transport.close()


def protocol_class(settings: ServiceSettings) -> type[GuardedH11Protocol]:
    """``GuardedH11Protocol`` with the service's bounds."""
    return type("CitrusH11Protocol", (GuardedH11Protocol,), {
        "max_connections": settings.max_connections,
        "read_timeout_s": settings.request_read_timeout_s,
        "retry_after_s": settings.retry_after_s,
    })


def uvicorn_options(settings: ServiceSettings) -> dict[str, Any]:
    """The ``uvicorn.Config`` keywords of the service's connection handling (``serve`` passes
    them; a test server in a thread does too)."""
    return {
        "http": protocol_class(settings),
        "h11_max_incomplete_event_size": settings.max_header_bytes,
        "backlog": max(settings.max_connections, 64),
        "timeout_graceful_shutdown": settings.shutdown_grace_s,
    }


__all__ = ["GuardedH11Protocol", "protocol_class", "uvicorn_options"]
