"""Pure-ASGI middleware (cheaper than BaseHTTPMiddleware on the hot interaction path): a request id on
every response, metrics, and a JSON 500 for anything that escapes the routes' handlers."""

from __future__ import annotations

import logging
import re
import time
import uuid
from typing import Any

from starlette.exceptions import HTTPException
from starlette.requests import ClientDisconnect
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from services.common.errors import error_response
from services.common.logs import request_id_var
from services.common.metrics import LATENCY, REQUESTS

log = logging.getLogger("ifr.http")
_VALID_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
CLIENT_CLOSED_REQUEST = 499  # nginx's status for a request its client abandoned (never sent: it is gone)


class RequestContextMiddleware:
    def __init__(self, app: ASGIApp, service: str) -> None:
        self.app = app
        self.service = service

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        incoming = _header(scope, b"x-request-id")
        request_id = incoming if incoming and _VALID_ID.match(incoming) else uuid.uuid4().hex
        token = request_id_var.set(request_id)
        started = time.perf_counter()
        status = {"code": 500, "sent": False}

        async def send_with_id(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                status["sent"] = True
                headers = list(message.get("headers", []))
                headers.append((b"x-request-id", request_id.encode()))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except ClientDisconnect:
            # the client went away mid-body: its doing, not a server error; nobody is left to answer
            status["code"] = CLIENT_CLOSED_REQUEST
            log.info("client went away during %s %s", scope.get("method"), scope.get("path"))
        except Exception as exc:
            log.exception("unhandled error on %s %s: %s", scope.get("method"), scope.get("path"), exc)
            if status["sent"]:
                raise
            response = error_response(500, "internal_error", "internal error; quote the request id when reporting it")
            await response(scope, receive, send_with_id)
        finally:
            route, method = _route_template(scope), scope.get("method", "")
            REQUESTS.labels(self.service, method, route, str(status["code"])).inc()
            LATENCY.labels(self.service, method, route).observe(time.perf_counter() - started)
            request_id_var.reset(token)


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", []):
        if key == name:
            return value.decode("latin-1")
    return None


def _route_template(scope: Scope) -> str:
    # label by route template, never by raw path: ids in paths would explode the metric's cardinality
    route: Any = scope.get("route")
    return getattr(route, "path", None) or "unmatched"


class BodyLimitMiddleware:
    """413 for bodies over the limit, counted as they arrive, so a chunked upload can't slip past
    a Content-Length check and an honest one is refused before it is read."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _header(scope, b"content-length")
        if declared and declared.isascii() and declared.isdigit() and int(declared) > self.max_bytes:
            await self._refuse(scope, receive, send)
            return
        seen = 0

        async def counting_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise _TooLarge(self.max_bytes)
            return message

        try:
            await self.app(scope, counting_receive, send)
        except _TooLarge:
            await self._refuse(scope, receive, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = error_response(413, "payload_too_large", _too_large_message(self.max_bytes))
        await response(scope, receive, send)


def _too_large_message(max_bytes: int) -> str:
    return f"request body exceeds the limit of {max_bytes} bytes"


class _TooLarge(HTTPException):
    """Raised from ``receive``: an HTTPException, so FastAPI's body parser passes it on as the 413 it
    is (it turns any other exception while reading the body into a 400)."""

    def __init__(self, max_bytes: int) -> None:
        super().__init__(413, _too_large_message(max_bytes))
