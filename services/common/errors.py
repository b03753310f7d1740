"""The one JSON error shape of every service:
``{"error": {"code": "budget_exhausted", "message": "...", "request_id": "...", "details": [...]}}``.

Handlers are installed by ``app.create_service_app``; no route ever returns HTML or a bare 500.
Clients raise the same ``ApiError`` when they receive this shape.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from redis.exceptions import ClusterDownError, RedisClusterUnreachableError
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import TimeoutError as RedisTimeoutError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from services.common.logs import request_id_var

log = logging.getLogger("ifr.errors")


class ErrorDetail(BaseModel):
    field: str
    message: str


class ErrorBody(BaseModel):
    code: str
    message: str
    request_id: str
    details: list[ErrorDetail] = []


class ErrorResponse(BaseModel):
    """The body of every non-2xx response."""

    error: ErrorBody


class ApiError(Exception):
    """Raise in a route (or receive from a client) for any non-2xx outcome."""

    def __init__(self, status: int, code: str, message: str, details: list[ErrorDetail] | None = None) -> None:
        super().__init__(f"{status} {code}: {message}")
        self.status = status
        self.code = code
        self.message = message
        self.details = details or []

    @property
    def headers(self) -> dict[str, str] | None:
        """Extra response headers (``Retry-After`` of a 429)."""
        return None

    @classmethod
    def for_field(cls, status: int, code: str, field: str, message: str, *, detail: str | None = None) -> ApiError:
        """An error about one input field: the message starts with the field, ``details`` names it
        (with ``detail`` as its message, default ``message``)."""
        return cls(status, code, f"{field}: {message}", [ErrorDetail(field=field, message=detail or message)])


RETRY_AFTER_S = 5
"""What a 503 for an unavailable dependency tells the client to wait, in seconds."""

_DEFAULT_CODES = {
    400: "bad_request",
    401: "unauthenticated",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "validation_error",
    429: "too_many_requests",
    503: "not_ready",
}


REDIS_OUTAGES = (RedisConnectionError, RedisTimeoutError, RedisClusterUnreachableError, ClusterDownError)
"""Redis errors that mean an outage (no node answers, a slot's master is down), not a bug: a 503."""


def error_response(
    status: int,
    code: str,
    message: str,
    details: list[ErrorDetail] | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    body = ErrorResponse(
        error=ErrorBody(code=code, message=message, request_id=request_id_var.get(), details=details or [])
    )
    return JSONResponse(status_code=status, content=body.model_dump(), headers=headers)


def _field_name(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in {"body", "query", "path", "header"}:
        parts = parts[1:] or parts
    return ".".join(parts)


def validation_details(errors: list[dict[str, Any]]) -> list[ErrorDetail]:
    """One detail per field named: a rule over several fields (``schemas.strict.fields_error``) names
    each of them, prefixed by where the model sits in the body."""
    details = []
    for error in errors:
        loc, message = tuple(error.get("loc", ())), str(error.get("msg", ""))
        named = (error.get("ctx") or {}).get("fields")
        if isinstance(named, str) and named:
            details += [ErrorDetail(field=_field_name((*loc, name)), message=message) for name in named.split(",")]
        else:
            details.append(ErrorDetail(field=_field_name(loc), message=message))
    return details


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route of the app takes on this path (Starlette names only the first route
    matching the path, so a GET and a DELETE declared apart would answer ``Allow: GET``). Probed per
    method, since routers nest routes in their own wrappers."""
    routes = request.app.router.routes
    return [
        method
        for method in _METHODS
        if any(route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes)
    ]


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        return api_error_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        details = validation_details(list(exc.errors()))
        fields = ", ".join(d.field for d in details) or "request"
        return error_response(422, "validation_error", f"invalid input in: {fields}", details)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = _DEFAULT_CODES.get(exc.status_code, "http_error")
        message = exc.detail if isinstance(exc.detail, str) else code
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 404 and message == "Not Found":
            message = "no such route"
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(allowed_methods(request))
            message = f"{request.method} is not allowed here; use {headers['Allow']}"
        return error_response(exc.status_code, code, message, headers=headers)

    for outage in REDIS_OUTAGES:
        app.add_exception_handler(outage, _redis_down)

    @app.exception_handler(Exception)
    async def _unhandled(_: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error: %s", exc)
        return error_response(500, "internal_error", "internal error; quote the request id when reporting it")


def api_error_response(exc: ApiError) -> JSONResponse:
    return error_response(exc.status, exc.code, exc.message, exc.details, headers=exc.headers)


def redis_down_response(exc: Exception) -> JSONResponse:
    """An outage of a dependency, not a bug: one line in the log, and a 503 the client may retry."""
    log.warning("redis unavailable: %s: %s", exc.__class__.__name__, exc)
    return error_response(
        503,
        "redis_unavailable",
        "the service's Redis does not answer; retry later",
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


async def _redis_down(_: Request, exc: Exception) -> JSONResponse:
    return redis_down_response(exc)
