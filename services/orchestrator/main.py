"""The orchestrator app. It calls the env and model services with a token it mints for itself
(subject ``orchestrator``, scope ``evaluator``: it reads ground truth to score evaluations, and an
``admin`` one used only to promote the model versions its runs train). It serves the system's status
and the explore-train runs (``/v1/runs``), which a worker task in this process drives (worker.py)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import httpx
from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from services.common.app import create_service_app
from services.common.auth import ParticipantDep, issue_token
from services.common.clients.env import AsyncEnvClient
from services.common.clients.model import AsyncModelClient
from services.common.errors import RETRY_AFTER_S, error_response
from services.common.http_client import AsyncServiceClient
from services.common.tasks import cancel_and_wait
from services.orchestrator.api.runs import router as runs_router
from services.orchestrator.config import OrchestratorSettings
from services.orchestrator.loop import RunDeps
from services.orchestrator.runs import RunStore
from services.orchestrator.worker import RunWorker

log = logging.getLogger("ifr.orchestrator")

VERSION = "0.1.0"
DEPENDENCIES = ("env", "model")


class DependencyStatus(BaseModel):
    url: str
    ready: bool
    problem: str | None = None
    info: dict[str, Any] = {}


class SystemStatus(BaseModel):
    orchestrator: str
    dependencies: dict[str, DependencyStatus]


def _client(app: FastAPI, name: str) -> AsyncServiceClient:
    client: AsyncServiceClient = app.state.clients[name]
    return client


async def _dependency_status(client: AsyncServiceClient) -> DependencyStatus:
    problem = await client.ready_problem()
    info: dict[str, Any] = {}
    if problem is None:
        answer = await client.request("GET", "/readyz")
        info = answer.get("info", {}) if isinstance(answer, dict) else {}
    return DependencyStatus(url=client.base_url, ready=problem is None, problem=problem, info=info)


status_router = APIRouter(prefix="/v1", tags=["status"])


@status_router.get("/status", response_model=SystemStatus, summary="Readiness of every service it calls")
async def system_status(request: Request, _: ParticipantDep) -> SystemStatus:
    app = request.app
    answers = await asyncio.gather(*(_dependency_status(_client(app, n)) for n in DEPENDENCIES))
    return SystemStatus(orchestrator=VERSION, dependencies=dict(zip(DEPENDENCIES, answers, strict=True)))


def create_app(settings: OrchestratorSettings | None = None) -> FastAPI:
    settings = settings or OrchestratorSettings()  # type: ignore[call-arg]

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        token = issue_token(app.state.auth_secret, "orchestrator", ["evaluator"])
        admin = issue_token(app.state.auth_secret, "orchestrator", ["admin"])
        app.state.clients = {
            "env": AsyncEnvClient(settings.env_url, token, timeout=120.0),
            "model": AsyncModelClient(settings.model_url, token, timeout=120.0),
            "admin": AsyncModelClient(settings.model_url, admin, timeout=120.0),
        }
        app.state.runs = RunStore(app.state.redis)
        deps = RunDeps(
            store=app.state.runs,
            env=app.state.clients["env"],
            model=app.state.clients["model"],
            admin=app.state.clients["admin"],
            policy_dir=settings.policy_store,
            poll_s=settings.run_poll_s,
        )
        app.state.run_worker = RunWorker(
            deps, lease_s=settings.run_lease_s, poll_s=settings.run_poll_s, concurrency=settings.run_concurrency
        )
        worker = asyncio.create_task(app.state.run_worker.serve()) if settings.run_worker else None
        try:
            yield
        finally:
            if worker is not None and (error := await cancel_and_wait(worker)) is not None:
                log.error("the run worker had ended with an error", exc_info=error)
            await asyncio.gather(*(c.aclose() for c in app.state.clients.values()))

    def ready_check(name: str):  # noqa: ANN202
        async def check(app: FastAPI) -> str | None:
            return await _client(app, name).ready_problem()

        return check

    app = create_service_app(
        service="orchestrator",
        version=VERSION,
        settings=settings,
        description="PPO exploration, the explore-train loop and test-time adaptation over the env and model services "
        "(the explore-train runs). Remote evaluation of submitted policies is the evaluator service's.",
        routers=[status_router, runs_router],
        ready_checks={name: ready_check(name) for name in DEPENDENCIES},
        lifespan=lifespan,
    )

    @app.exception_handler(httpx.TransportError)
    async def _dependency_down(_: Request, exc: httpx.TransportError) -> JSONResponse:
        # a route that calls a dependency (/v1/status) while it goes down: the dependency's outage, not a bug
        return error_response(
            503,
            "dependency_unavailable",
            f"a service this one calls does not answer ({exc.__class__.__name__})",
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )

    return app
