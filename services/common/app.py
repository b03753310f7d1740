"""The factory every service's ``create_app()`` calls: the same health, readiness, metrics, request
ids, error shape and body limit everywhere; the service adds its routers, its readiness checks and
what its lifespan opens. Nothing heavy happens at import time."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from typing import Any

from fastapi import APIRouter, FastAPI, Request, Response
from pydantic import BaseModel
from starlette.types import ASGIApp

from services.common.codec import BINARY_MEDIA_TYPE
from services.common.docs import install_offline_docs
from services.common.errors import RETRY_AFTER_S, ErrorDetail, ErrorResponse, error_response, install_error_handlers
from services.common.logs import configure_logging
from services.common.metrics import render as render_metrics
from services.common.middleware import BodyLimitMiddleware, RequestContextMiddleware
from services.common.negotiation import BINARY_LAYOUT, BodyDoc, register_body_schemas
from services.common.redis_client import open_redis, redis_problem
from services.common.schemas.frame import FRAME_DESCRIPTION
from services.common.settings import ServiceSettings

log = logging.getLogger("ifr.app")

ReadyCheck = Callable[[FastAPI], Awaitable[str | None]]
"""Returns None when its dependency is fine, else a one-line reason."""
ServiceLifespan = Callable[[FastAPI], AbstractAsyncContextManager[None]]

_CHECK_TIMEOUT_S = 2.5

CONVENTIONS = f"""## Conventions
- **Coordinate frame.** {FRAME_DESCRIPTION}
- **Arrays** travel as `{{datatype, shape, data}}` (row-major, flat). {BINARY_LAYOUT}
- **Errors** are `{{"error": {{"code", "message", "request_id", "details": [{{field, message}}]}}}}`: 401/403 for
  tokens, 404 for an unknown id, 409 for a state conflict, 413 for a body over the limit, 422 for invalid
  input naming each field, 429 with `Retry-After` over a rate limit, 503 with `Retry-After` while a
  dependency is down.
- **Bodies are strict**: unknown fields are refused, and no value is coerced (`"5"` is not 5)."""


class Health(BaseModel):
    status: str
    service: str
    version: str


class Readiness(BaseModel):
    status: str
    service: str
    checks: dict[str, str]
    info: dict[str, Any] = {}


async def check_redis(app: FastAPI) -> str | None:
    return await redis_problem(app.state.redis)


def create_service_app(
    *,
    service: str,
    version: str,
    settings: ServiceSettings,
    description: str,
    routers: Sequence[APIRouter] = (),
    ready_checks: dict[str, ReadyCheck] | None = None,
    lifespan: ServiceLifespan | None = None,
    ready_info: Callable[[FastAPI], dict[str, Any]] | None = None,
    inner_middleware: Sequence[Callable[[ASGIApp], ASGIApp]] = (),
) -> FastAPI:
    """Build a service app. ``app.state`` gets ``settings``, ``auth_secret`` and ``redis`` (opened in
    the lifespan); ``ready_checks`` run in addition to the Redis check; ``ready_info`` adds facts to
    a ready answer (e.g. the loaded model version); ``inner_middleware`` (ASGI classes taking the app)
    run inside the request context and the body limit, next to the routes (a service's fast lane)."""
    configure_logging(service, settings.log_level, settings.log_file)
    checks: dict[str, ReadyCheck] = {"redis": check_redis, **(ready_checks or {})}

    @asynccontextmanager
    async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.redis = open_redis(settings.redis_url.get_secret_value())
        try:
            if lifespan is None:
                yield
            else:
                async with lifespan(app):
                    yield
        finally:
            await app.state.redis.aclose()

    app = FastAPI(
        title=f"IFR-Explore {service} service",
        version=version,
        description=f"{description}\n\n{CONVENTIONS}",
        lifespan=_lifespan,
        responses={422: {"model": ErrorResponse}, 500: {"model": ErrorResponse}},
        docs_url=None,
        redoc_url=None,
    )
    install_offline_docs(app)
    app.state.settings = settings
    app.state.auth_secret = settings.auth_secret.get_secret_value()
    app.state.service = service
    install_error_handlers(app)
    for middleware in inner_middleware:
        app.add_middleware(middleware)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestContextMiddleware, service=service)
    app.include_router(_ops_router(service, version, checks, ready_info))
    for router in routers:
        app.include_router(router)
    _document_parsed_bodies(app, routers)
    return app


def _document_parsed_bodies(app: FastAPI, routers: Sequence[APIRouter]) -> None:
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = build()
            extras = [getattr(route, "openapi_extra", None) for router in routers for route in router.routes]
            register_body_schemas(spec, [extra.model for extra in extras if isinstance(extra, BodyDoc)])
            binary_answers_under_their_status(spec)
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def binary_answers_under_their_status(spec: dict[str, Any]) -> None:
    """Routes that answer 201 document their binary form under 201, not under a 200 they never send."""
    for operations in spec.get("paths", {}).values():
        for operation in operations.values():
            responses = operation.get("responses", {})
            success = [code for code in responses if code.startswith("2") and code != "200"]
            binary_only = responses.get("200", {}).get("content", {}).keys() == {BINARY_MEDIA_TYPE}
            if success and binary_only:
                responses[success[0]].setdefault("content", {}).update(responses.pop("200")["content"])


def _ops_router(
    service: str,
    version: str,
    checks: dict[str, ReadyCheck],
    ready_info: Callable[[FastAPI], dict[str, Any]] | None,
) -> APIRouter:
    router = APIRouter(tags=["operations"])

    @router.get("/healthz", response_model=Health, summary="Liveness: the process answers")
    async def healthz() -> Health:
        return Health(status="alive", service=service, version=version)

    @router.get(
        "/readyz",
        response_model=Readiness,
        summary="Readiness: 200 only when every dependency answers",
        responses={503: {"model": ErrorResponse}},
    )
    async def readyz(request: Request) -> Any:
        app = request.app
        results = await asyncio.gather(*(_run_check(c, app) for c in checks.values()))
        problems = {name: r for name, r in zip(checks, results, strict=True) if r is not None}
        if problems:
            details = [ErrorDetail(field=name, message=reason) for name, reason in problems.items()]
            message = "; ".join(f"{n}: {r}" for n, r in problems.items())
            return error_response(503, "not_ready", message, details, headers={"Retry-After": str(RETRY_AFTER_S)})
        info = ready_info(app) if ready_info else {}
        return Readiness(status="ready", service=service, checks={n: "ok" for n in checks}, info=info)

    @router.get("/metrics", summary="Prometheus metrics", response_class=Response)
    async def metrics() -> Response:
        body, content_type = render_metrics()
        return Response(content=body, media_type=content_type)

    return router


async def _run_check(check: ReadyCheck, app: FastAPI) -> str | None:
    try:
        return await asyncio.wait_for(check(app), _CHECK_TIMEOUT_S)
    except TimeoutError:
        return f"no answer within {_CHECK_TIMEOUT_S} s"
    except Exception as exc:  # a readiness check must report, never raise
        return f"{exc.__class__.__name__}: {exc}"
