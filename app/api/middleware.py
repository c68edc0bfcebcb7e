"""The service's own ASGI middleware: the body size limit and the admission gate.

Both answer before FastAPI parses a body, so they are ASGI middleware, not dependencies; the
error bodies they send come from ``app.api.errors`` (the same JSON as every other error).
Their order, and that of the others (request log, CORS, bearer key), is set in
``app.api.main.create_app``.
"""

from __future__ import annotations

from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import body_too_large_body, overload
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


__all__ = ["AdmissionGate", "BodySizeLimit"]
