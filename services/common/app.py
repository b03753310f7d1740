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

from services.common.errors import ErrorDetail, ErrorResponse, error_response, install_error_handlers
from services.common.logs import configure_logging
from services.common.metrics import render as render_metrics
from services.common.middleware import BodyLimitMiddleware, RequestContextMiddleware
from services.common.negotiation import BodyDoc, register_body_schemas
from services.common.redis_client import open_redis, redis_problem
from services.common.settings import ServiceSettings

log = logging.getLogger("ifr.app")

ReadyCheck = Callable[[FastAPI], Awaitable[str | None]]
"""Returns None when its dependency is fine, else a one-line reason."""
ServiceLifespan = Callable[[FastAPI], AbstractAsyncContextManager[None]]

_CHECK_TIMEOUT_S = 2.5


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
) -> FastAPI:
    """Build a service app. ``app.state`` gets ``settings``, ``auth_secret`` and ``redis`` (opened in
    the lifespan); ``ready_checks`` run in addition to the Redis check; ``ready_info`` adds facts to
    a ready answer (e.g. the loaded model version)."""
    configure_logging(service, settings.log_level)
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
        description=description,
        lifespan=_lifespan,
        responses={422: {"model": ErrorResponse}, 500: {"model": ErrorResponse}},
    )
    app.state.settings = settings
    app.state.auth_secret = settings.auth_secret.get_secret_value()
    app.state.service = service
    install_error_handlers(app)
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
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def _ops_router(
    service: str, version: str, checks: dict[str, ReadyCheck],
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
            return error_response(503, "not_ready", message, details)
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
